"""Cross-coupled contour control of an x-y table: the linear model of paper 002 (Bae, Chung).

Units are the paper's: positions in mm, time in s, controller gains in V/mm (the paper writes
V/V), angles in degrees at the interface.

Plant (eq. 10): each axis G_m(s) = n / (s + m) from voltage to velocity, position its integral.
Axis controllers (eq. 6): P(s) = Kp + Ki/s + Kd s / (tau_d s + 1); cross-coupling controller
(eq. 7): C_c(s) of the same form on the linear contour error (eq. 1)
``eps = -e_x sin(theta) + e_y cos(theta)`` with the coupling gains of eq. 8,
``C_x = sin(theta)``, ``C_y = cos(theta)``.

How the CCC output enters the axes is fixed by the printed coefficients of eq. 11
(a_0 = n_x {K_ix + K_ic (1 - cos^2 theta)} / ..., b_0 = -n_x K_ic sin cos / ...,
e_0 = n_y (K_iy + K_ic cos^2 theta) / ...):

    u_x = P_x e_x - C_x C_c eps,     u_y = P_y e_y + C_y C_c eps

so the x axis sees the extra loop gain sin^2(theta) C_c and the y axis cos^2(theta) C_c.

Eq. 11 multiplies each axis equation by its own common denominator s (tau_dx s + 1)(tau_dc s + 1)
(resp. y): x-row  A(s) x_p + B(s) y_p = C(s) x_c + D(s) y_c,  y-row  F(s) x_p + E(s) y_p =
H(s) x_c + G(s) y_c, with A, E monic of degree 5 and B, C, D, F, G, H of degree 3, and the
characteristic polynomial (eq. 12) is A(s) E(s) - B(s) F(s). Every coefficient is derived here
from those products (the paper prints only the first and last of each family; the tests check
the printed ones).
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields, replace

import control as ct
import numpy as np
from scipy.linalg import matrix_balance

from cosim.design.kharitonov import KharitonovResult, kharitonov_test


@dataclass(frozen=True)
class XYPlant:
    """The identified mechanical subsystem, eq. 10: G_m(s) = n / (s + m) per axis.

    n_x, n_y: gain in (mm/s)/V / s, i.e. 1/s^2 per (V/mm) of loop gain; m_x, m_y: pole in 1/s.
    """

    n_x: float = 613.4
    m_x: float = 701.0
    n_y: float = 488.3
    m_y: float = 534.5

    def __post_init__(self):
        for item in fields(self):
            value = getattr(self, item.name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"plant parameter {item.name} must be in (0, inf), got {value!r}")


PLANT = XYPlant()


@dataclass(frozen=True)
class CCCGains:
    """Axis PIDs (eq. 6), the cross-coupling PID (eq. 7) and their derivative filters.

    Gains in V/mm, V/(mm s), V s/mm (the paper writes V/V); time constants tau_* in s.
    Any finite gain is accepted (unstable loops are a result, not an error); time constants
    must be positive.
    """

    Kpx: float
    Kix: float
    Kdx: float
    Kpy: float
    Kiy: float
    Kdy: float
    Kpc: float = 0.0
    Kic: float = 0.0
    Kdc: float = 0.0
    tau_dx: float = 0.01
    tau_dy: float = 0.01
    tau_dc: float = 0.01

    def __post_init__(self):
        for item in fields(self):
            value = getattr(self, item.name)
            if not (isinstance(value, (int, float)) and math.isfinite(value)):
                raise ValueError(f"{item.name} must be a finite number, got {value!r}")
            if item.name.startswith("tau") and value <= 0:
                raise ValueError(f"{item.name} must be in (0, inf) s, got {value!r}")

    #: the paper's design-variable order of eq. 18
    DESIGN_VARIABLES = ("Kpx", "Kdx", "Kix", "Kpy", "Kdy", "Kiy", "Kpc", "Kdc", "Kic")

    def design_vector(self) -> np.ndarray:
        """The nine gains in the order of eq. 18, shape (9,)."""
        return np.array([getattr(self, name) for name in self.DESIGN_VARIABLES])

    def with_design_vector(self, x) -> "CCCGains":
        """A copy with the nine gains of eq. 18 set from ``x`` (same order); time constants kept."""
        return replace(self, **{name: float(v) for name, v in zip(self.DESIGN_VARIABLES, x)})


#: Table 3 and section 7.1 of the paper.
GAIN_SETS: dict[str, CCCGains] = {
    "uncoupled": CCCGains(Kpx=140.0, Kix=0.1, Kdx=0.1, Kpy=130.0, Kiy=0.1, Kdy=0.1),
    "trial": CCCGains(Kpx=140.0, Kix=0.1, Kdx=0.1, Kpy=130.0, Kiy=0.1, Kdy=0.1,
                      Kpc=200.0, Kic=0.5, Kdc=0.5),
    "paper_optimal": CCCGains(Kpx=135.43, Kix=0.09222, Kdx=0.14559, Kpy=135.21, Kiy=0.32086,
                              Kdy=0.07940, Kpc=82.77675, Kic=0.00051, Kdc=0.5106),
}

#: Table 2 operating conditions
TUNING_ANGLE_DEG = 45.0
OVERSHOOT_ANGLE_X_DEG = 85.0
OVERSHOOT_ANGLE_Y_DEG = 5.0
FEEDRATE_M_PER_MIN = 3.0
PLANT_UNCERTAINTY = 0.07

#: response grid of the time-domain metrics: 0.2 s is eight times the printed settling time
TIME_STEP_S = 1e-4
HORIZON_S = 0.2
#: the overshoot steps (eq. 17, g5 and g6 of eq. 18) run longer: their peak is the slow
#: pole-zero pair's, at 0.26-0.33 s for the paper's gain sets and ours, past 0.2 s. 0.5 s is
#: 1.5 times the latest of those peaks; the tests check that the maximum over 0.5 s equals the
#: maximum over 20 s for every gain set (after its peak the response falls monotonically).
OVERSHOOT_HORIZON_S = 0.5


def _check_angle(theta_deg) -> None:
    values = np.atleast_1d(np.asarray(theta_deg, dtype=float))
    if not np.all(np.isfinite(values)) or np.any(values < 0) or np.any(values > 90):
        raise ValueError(f"theta_deg must be in [0, 90] deg, got {theta_deg!r}")


def _check_feedrate(feedrate_m_per_min) -> None:
    if not (math.isfinite(feedrate_m_per_min) and feedrate_m_per_min > 0):
        raise ValueError("feedrate_m_per_min must be in (0, inf) m/min, got "
                         f"{feedrate_m_per_min!r}")


@dataclass(frozen=True)
class Eq11Coefficients:
    """Coefficients of eq. 11, ascending powers of s, index [..., i] is the coefficient i.

    a, e: shape (..., 5), a_0..a_4 and e_0..e_4 (A(s), E(s) are monic of degree 5);
    b, c, d, f, g, h: shape (..., 4), index 0..3. Leading axes broadcast over plant samples and
    angles (used by the Kharitonov bounds).
    """

    a: np.ndarray
    b: np.ndarray
    c: np.ndarray
    d: np.ndarray
    e: np.ndarray
    f: np.ndarray
    g: np.ndarray
    h: np.ndarray


def _axis_rows(n, m, kp, ki, kd, tau, gains: CCCGains, weight, cross):
    """One axis row of eq. 11: (monic 5-vector, own-input 4-vector, cross 4-vector).

    weight: sin^2 (x) or cos^2 (y) of the path angle; cross: sin cos. Arrays broadcast.
    """
    tc = gains.tau_dc
    # numerators over s (tau s + 1) of eq. 6 and eq. 7, ascending powers of s
    pid = [ki, kp + ki * tau, kp * tau + kd]
    ccc = [gains.Kic, gains.Kpc + gains.Kic * tc, gains.Kpc * tc + gains.Kdc]
    # bring both to the common denominator s (tau s + 1)(tau_dc s + 1)
    pid_common = [pid[0], pid[1] + tc * pid[0], pid[2] + tc * pid[1], tc * pid[2]]
    ccc_common = [ccc[0], ccc[1] + tau * ccc[0], ccc[2] + tau * ccc[1], tau * ccc[2]]
    scale = n / (tau * tc)
    own = np.stack(np.broadcast_arrays(
        *[scale * (p + weight * q) for p, q in zip(pid_common, ccc_common)]), axis=-1)
    coupling = np.stack(np.broadcast_arrays(
        *[-scale * cross * q for q in ccc_common]), axis=-1)
    # s^2 (s + m)(tau s + 1)(tau_dc s + 1) / (tau tau_dc): the open loop, then plus the feedback
    open_loop = np.stack(np.broadcast_arrays(
        0 * m, 0 * m, m / (tau * tc), (1 + m * (tau + tc)) / (tau * tc),
        m + (tau + tc) / (tau * tc)), axis=-1)
    monic = open_loop + np.concatenate([own, np.zeros(own.shape[:-1] + (1,))], axis=-1)
    return monic, own, coupling


def eq11_coefficients(gains: CCCGains, theta_deg, plant: XYPlant = PLANT, *,
                      n_x=None, m_x=None, n_y=None, m_y=None) -> Eq11Coefficients:
    """The coefficients a_i ... h_i of eq. 11 at path angle ``theta_deg`` (deg, in [0, 90]).

    n_x, m_x, n_y, m_y: optional arrays overriding the plant (broadcast with ``theta_deg``),
    used to evaluate the coefficients over the uncertainty box.
    """
    _check_angle(theta_deg)
    theta = np.radians(np.asarray(theta_deg, dtype=float))
    nx = plant.n_x if n_x is None else np.asarray(n_x, dtype=float)
    mx = plant.m_x if m_x is None else np.asarray(m_x, dtype=float)
    ny = plant.n_y if n_y is None else np.asarray(n_y, dtype=float)
    my = plant.m_y if m_y is None else np.asarray(m_y, dtype=float)
    sin2, cos2, sincos = np.sin(theta) ** 2, np.cos(theta) ** 2, np.sin(theta) * np.cos(theta)
    a, c, b = _axis_rows(nx, mx, gains.Kpx, gains.Kix, gains.Kdx, gains.tau_dx, gains,
                         sin2, sincos)
    e, g, f = _axis_rows(ny, my, gains.Kpy, gains.Kiy, gains.Kdy, gains.tau_dy, gains,
                         cos2, sincos)
    # the cross terms of the references equal those of the outputs: d = b, h = f (as printed)
    return Eq11Coefficients(a=a, b=b, c=c, d=b.copy(), e=e, f=f, g=g, h=f.copy())


def printed_alpha(k: Eq11Coefficients) -> np.ndarray:
    """alpha_0 ... alpha_9 of eq. 12 exactly as printed, shape (..., 10), ascending.

    The characteristic polynomial is s^10 + alpha_9 s^9 + ... + alpha_0.
    """
    a = [k.a[..., i] for i in range(5)]
    b = [k.b[..., i] for i in range(4)]
    e = [k.e[..., i] for i in range(5)]
    f = [k.f[..., i] for i in range(4)]
    alpha = [
        a[0] * e[0] - f[0] * b[0],
        a[0] * e[1] + a[1] * e[0] - f[0] * b[1] - f[1] * b[0],
        a[0] * e[2] + a[1] * e[1] + a[2] * e[0] - f[0] * b[2] - f[1] * b[1] - f[2] * b[0],
        a[0] * e[3] + a[1] * e[2] + a[2] * e[1] + a[3] * e[0]
        - f[0] * b[3] - f[1] * b[2] - f[2] * b[1] - f[3] * b[0],
        a[0] * e[4] + a[1] * e[3] + a[2] * e[2] + a[3] * e[1] + a[4] * e[0]
        - f[1] * b[3] - f[2] * b[2] - f[3] * b[1],
        a[0] + a[1] * e[4] + a[2] * e[3] + a[3] * e[2] + a[4] * e[1] + e[0]
        - f[2] * b[3] - f[3] * b[2],
        a[1] + a[2] * e[4] + a[3] * e[3] + a[4] * e[2] + e[1] - f[3] * b[3],
        a[2] + a[3] * e[4] + a[4] * e[3] + e[2],
        a[3] + a[4] * e[4] + e[3],
        a[4] + e[4],
    ]
    return np.stack(alpha, axis=-1)


def characteristic_polynomial(gains: CCCGains, theta_deg: float,
                              plant: XYPlant = PLANT) -> np.ndarray:
    """Eq. 12 at one angle, descending powers for ``np.roots``, shape (11,), leading 1."""
    alpha = printed_alpha(eq11_coefficients(gains, theta_deg, plant))
    return np.concatenate([[1.0], alpha[::-1]])


def eq11_matrices(k: Eq11Coefficients) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A_c (10, 10), B_c (10, 2), C_c (2, 10) of eq. 11 (observable canonical form per axis).

    States x_1 = x_p, x_6 = y_p; inputs (x_c, y_c); outputs (x_p, y_p).
    """
    A = np.zeros((10, 10))
    B = np.zeros((10, 2))
    # row r of an axis block carries the coefficients of s^(4 - r)
    for offset, monic, cross, from_xc, from_yc in ((0, k.a, k.b, k.c, k.d),
                                                   (5, k.e, k.f, k.h, k.g)):
        other = 5 - offset
        for row in range(5):
            power = 4 - row
            A[offset + row, offset] = -monic[power]
            if row < 4:
                A[offset + row, offset + row + 1] = 1.0
            if power <= 3:
                A[offset + row, other] = -cross[power]
                B[offset + row] = from_xc[power], from_yc[power]
    C = np.zeros((2, 10))
    C[0, 0] = C[1, 5] = 1.0
    return A, B, C


def eq11_system(gains: CCCGains, theta_deg: float, plant: XYPlant = PLANT) -> ct.StateSpace:
    """Eq. 11 as a python-control system: inputs (xc, yc) in mm, outputs (xp, yp) in mm."""
    A, B, C = eq11_matrices(eq11_coefficients(gains, theta_deg, plant))
    return ct.ss(A, B, C, np.zeros((2, 2)), inputs=["xc", "yc"], outputs=["xp", "yp"],
                 name="ccc_eq11")


def pid_block(kp: float, ki: float, kd: float, tau_d: float, inp: str, out: str,
              name: str) -> ct.StateSpace:
    """Eq. 6 / eq. 7: Kp + Ki/s + Kd s/(tau_d s + 1) as a 2-state system ``inp -> out``."""
    tf = ct.tf([kp * tau_d + kd, kp + ki * tau_d, ki], [tau_d, 1.0, 0.0])
    return ct.ss(tf, inputs=inp, outputs=out, name=name)


def servo_axis_block(n: float, m: float, axis: str) -> ct.StateSpace:
    """Eq. 10 with its integral: states (position mm, velocity mm/s), input u{axis} in V,
    outputs {axis}p (mm) and {axis}v (mm/s)."""
    return ct.ss([[0.0, 1.0], [0.0, -m]], [[0.0], [n]], np.eye(2), np.zeros((2, 1)),
                 inputs=f"u{axis}", outputs=[f"{axis}p", f"{axis}v"], name=f"axis_{axis}")


def closed_loop_blocks(gains: CCCGains, theta_deg: float,
                       plant: XYPlant = PLANT) -> ct.StateSpace:
    """Fig. 3 wired from its blocks with ``control.interconnect``: 10 states, one CCC.

    Inputs (xc, yc) mm, outputs (xp, yp) mm. Same transfer matrix as eq. 11, but not the same
    characteristic polynomial: this wiring integrates e_x, e_y and eps separately, and
    eps = -sin e_x + cos e_y makes one combination of the three integrators constant (a hidden
    mode at s = 0), whereas eq. 11 shares one integrator per axis and realises the CCC filter in
    both axis rows (a hidden mode at s = -1/tau_dc). Hence
    det(sI - A_blocks) (s + 1/tau_dc) = s * P_eq12(s).
    """
    _check_angle(theta_deg)
    theta = math.radians(theta_deg)
    sin, cos = math.sin(theta), math.cos(theta)
    contour = ct.ss(np.zeros((0, 0)), np.zeros((0, 4)), np.zeros((3, 0)),
                    [[1, 0, -1, 0], [0, 1, 0, -1], [-sin, cos, sin, -cos]],
                    inputs=["xc", "yc", "xp", "yp"], outputs=["ex", "ey", "eps"],
                    name="contour_error")
    coupling = ct.ss(np.zeros((0, 0)), np.zeros((0, 3)), np.zeros((2, 0)),
                     [[1, 0, -sin], [0, 1, cos]], inputs=["ux_pid", "uy_pid", "uc"],
                     outputs=["ux", "uy"], name="coupling")
    blocks = [
        servo_axis_block(plant.n_x, plant.m_x, "x"),
        servo_axis_block(plant.n_y, plant.m_y, "y"),
        pid_block(gains.Kpx, gains.Kix, gains.Kdx, gains.tau_dx, "ex", "ux_pid", "Px"),
        pid_block(gains.Kpy, gains.Kiy, gains.Kdy, gains.tau_dy, "ey", "uy_pid", "Py"),
        pid_block(gains.Kpc, gains.Kic, gains.Kdc, gains.tau_dc, "eps", "uc", "Cc"),
        contour, coupling,
    ]
    return ct.interconnect(blocks, inplist=["xc", "yc"], outlist=["xp", "yp"],
                           inputs=["xc", "yc"], outputs=["xp", "yp"], name="ccc_blocks",
                           check_unused=False)


def max_real_part(gains: CCCGains, theta_deg: float, plant: XYPlant = PLANT) -> float:
    """Largest real part (1/s) of the roots of eq. 12 at one angle: < 0 means stable."""
    return float(np.max(np.roots(characteristic_polynomial(gains, theta_deg, plant)).real))


# --- time responses -----------------------------------------------------------------------

def _expm(matrix: np.ndarray) -> np.ndarray:
    """Matrix exponential by scaling and squaring of a degree-18 Taylor polynomial.

    Not scipy.linalg.expm: its Pade step solves through OpenBLAS's threaded LU solve, measured
    at 16 ms per 14x14 call on this 2-core machine (0.015 ms single-threaded), and the optimiser
    needs three exponentials per evaluation. After scaling the 1-norm is <= 0.5, where the
    truncation error 0.5^19/19! is below double precision.
    """
    return expm_stack(matrix[None])[0]


def expm_stack(matrices: np.ndarray) -> np.ndarray:
    """``_expm`` of every matrix of a stack, shape (k, n, n), in one pass of stacked products
    (the continuous path runs need thousands of 14 x 14 exponentials: one at a time, the
    interpreter's overhead per product is most of their cost). Each matrix is scaled and
    squared by its own 1-norm, so every result is the one ``_expm`` gives it alone."""
    norms = np.abs(matrices).sum(axis=-2).max(axis=-1)
    squarings = np.array([max(0, int(math.ceil(math.log2(norm / 0.5)))) if norm > 0 else 0
                          for norm in norms], dtype=int)
    scaled = matrices / (2.0 ** squarings)[:, None, None]
    term = np.broadcast_to(np.eye(matrices.shape[-1]), matrices.shape).copy()
    result = term.copy()
    for k in range(1, 19):
        term = term @ scaled / k
        result += term
    for done in range(int(squarings.max(initial=0))):
        more = squarings > done
        result[more] = result[more] @ result[more]
    return result


def _sampled_outputs(A, B, C, u_start, u_slope, dt: float, n_samples: int) -> np.ndarray:
    """Outputs y(k dt), k = 0..n_samples-1, from rest, for inputs u(t) = u_start + u_slope t.

    Exact (the input is part of an augmented state, one matrix exponential). u_start, u_slope:
    shape (inputs, cases). Returns shape (n_samples, outputs, cases). Unstable systems give
    large finite numbers (clipped), never NaN.
    """
    # eq. 11's companion rows span ~1e10: a diagonal similarity scaling keeps expm accurate
    A, scaling = matrix_balance(A, permute=False, separate=True)
    scale = scaling[0]
    B = B / scale[:, None]
    C = C * scale[None, :]
    n, p = B.shape
    aug = np.zeros((n + 2 * p, n + 2 * p))
    aug[:n, :n] = A
    aug[:n, n:n + p] = B
    aug[n:n + p, n + p:] = np.eye(p)
    step = _expm(aug * dt)
    traj = np.concatenate([np.zeros((n, u_start.shape[1])), u_start, u_slope])[None]
    with np.errstate(over="ignore", invalid="ignore"):
        # doubling: traj holds z_0..z_{L-1}; appending step^L z_0..z_{L-1} doubles it (the last
        # round appends only the samples still missing)
        while traj.shape[0] < n_samples:
            missing = n_samples - traj.shape[0]
            traj = np.concatenate([traj, step @ traj[:missing]])
            step = step @ step
        y = np.einsum("ij,kjc->kic", C, traj[:n_samples, :n])
    return np.nan_to_num(y, nan=1e300, posinf=1e300, neginf=-1e300)


def _time_grid(horizon: float = HORIZON_S) -> np.ndarray:
    return np.arange(int(round(horizon / TIME_STEP_S)) + 1) * TIME_STEP_S


def step_responses(gains: CCCGains, theta_deg: float, plant: XYPlant = PLANT,
                   horizon: float = HORIZON_S):
    """Unit step on x_c alone and on y_c alone at path angle ``theta_deg``, over ``horizon`` s.

    Returns (t, x_p for the x_c step, y_p for the y_c step), each shape (N,), N = horizon /
    TIME_STEP_S + 1. The steady state of every stable loop is 1 mm (the plant integrates).
    """
    if not (math.isfinite(horizon) and horizon > 0):
        raise ValueError(f"horizon must be in (0, inf) s, got {horizon!r}")
    A, B, C = eq11_matrices(eq11_coefficients(gains, theta_deg, plant))
    t = _time_grid(horizon)
    y = _sampled_outputs(A, B, C, np.eye(2), np.zeros((2, 2)), TIME_STEP_S, t.size)
    return t, y[:, 0, 0], y[:, 1, 1]


def linear_contour_error(gains: CCCGains, theta_deg: float = TUNING_ANGLE_DEG,
                         feedrate_m_per_min: float = FEEDRATE_M_PER_MIN,
                         plant: XYPlant = PLANT):
    """Linear contour error (eq. 1) of a move from rest along ``theta_deg`` at the feedrate.

    x_c = v cos(theta) t, y_c = v sin(theta) t with v in mm/s. Returns (t, eps) in s, mm.
    """
    _check_feedrate(feedrate_m_per_min)
    speed = feedrate_m_per_min * 1000.0 / 60.0
    theta = math.radians(theta_deg)
    A, B, C = eq11_matrices(eq11_coefficients(gains, theta_deg, plant))
    t = _time_grid()
    direction = np.array([[math.cos(theta)], [math.sin(theta)]])
    y = _sampled_outputs(A, B, C, np.zeros((2, 1)), speed * direction, TIME_STEP_S, t.size)
    e_x = speed * math.cos(theta) * t - y[:, 0, 0]
    e_y = speed * math.sin(theta) * t - y[:, 1, 0]
    return t, -e_x * math.sin(theta) + e_y * math.cos(theta)


def settling_time(t: np.ndarray, y: np.ndarray, final: float = 1.0) -> float:
    """Eq. 15: the first time y reaches 98 % of ``final`` (s), linearly interpolated between
    samples; inf if it never does on the grid.

    This is the settling time for the monotone responses the paper has in mind; a response
    that dips below 98 % again settles later (see ``band_settling_time``).
    """
    above = np.nonzero(y >= 0.98 * final)[0]
    if above.size == 0:
        return math.inf
    k = int(above[0])
    if k == 0:
        return float(t[0])
    frac = (0.98 * final - y[k - 1]) / (y[k] - y[k - 1])
    return float(t[k - 1] + frac * (t[k] - t[k - 1]))


def band_settling_time(t: np.ndarray, y: np.ndarray, final: float = 1.0) -> float:
    """The usual 2 % settling time (s): the last time y is outside +/- 2 % of ``final``,
    linearly interpolated; inf if y is outside the band at the end of the grid. Equals eq. 15
    when y rises monotonically."""
    outside = np.abs(y - final) > 0.02 * abs(final)
    if outside[-1]:
        return math.inf
    if not outside.any():
        return float(t[0])
    k = int(np.nonzero(outside)[0][-1])
    edge = final + math.copysign(0.02 * abs(final), y[k] - final)
    frac = (edge - y[k]) / (y[k + 1] - y[k])
    return float(t[k] + frac * (t[k + 1] - t[k]))


def overshoot_pct(y: np.ndarray, final: float = 1.0) -> float:
    """Eq. 17: (max y - final) / final * 100 over the grid (%; negative if y stays below)."""
    return float((np.max(y) - final) / final * 100.0)


@dataclass(frozen=True)
class ModelMetrics:
    """The Table 4 performance of one gain set on the linear model (eq. 11).

    max_contour_error_mm: max |eps| of the 45 deg move at 3 m/min; settling_x_s, settling_y_s:
    eq. 15 for unit steps at 45 deg (over HORIZON_S); overshoot_x85_pct, overshoot_y5_pct:
    eq. 17 for unit steps on x at 85 deg and y at 5 deg (over OVERSHOOT_HORIZON_S). stable: every one of the three loops has all roots of eq. 12
    in the open left half plane; where not, the responses diverge and the metrics are inf.
    max_real_part: largest root real part over the three angles (1/s). band_settling_x_s,
    band_settling_y_s: the 2 % settling times of the same 45 deg steps (equal to eq. 15's where
    the response does not dip below 98 % again).
    """

    max_contour_error_mm: float
    settling_x_s: float
    settling_y_s: float
    overshoot_x85_pct: float
    overshoot_y5_pct: float
    stable: bool
    max_real_part: float
    band_settling_x_s: float
    band_settling_y_s: float

    def as_dict(self) -> dict:
        return asdict(self)


def model_metrics(gains: CCCGains, plant: XYPlant = PLANT,
                  feedrate_m_per_min: float = FEEDRATE_M_PER_MIN,
                  finite_horizon: bool = False) -> ModelMetrics:
    """Table 4 metrics of ``gains`` (see ``ModelMetrics``).

    finite_horizon: report the values measured on the finite grids even for unstable loops
    (what an optimiser needs: finite and continuous), instead of inf.
    """
    _check_feedrate(feedrate_m_per_min)
    angles = (TUNING_ANGLE_DEG, OVERSHOOT_ANGLE_X_DEG, OVERSHOOT_ANGLE_Y_DEG)
    worst = max(max_real_part(gains, angle, plant) for angle in angles)
    stable = worst < 0
    if not stable and not finite_horizon:
        return ModelMetrics(math.inf, math.inf, math.inf, math.inf, math.inf, False, worst,
                            math.inf, math.inf)
    _, eps = linear_contour_error(gains, TUNING_ANGLE_DEG, feedrate_m_per_min, plant)
    t, x45, y45 = step_responses(gains, TUNING_ANGLE_DEG, plant)
    _, x85, _ = step_responses(gains, OVERSHOOT_ANGLE_X_DEG, plant, OVERSHOOT_HORIZON_S)
    _, _, y5 = step_responses(gains, OVERSHOOT_ANGLE_Y_DEG, plant, OVERSHOOT_HORIZON_S)
    return ModelMetrics(
        max_contour_error_mm=float(np.max(np.abs(eps))),
        settling_x_s=settling_time(t, x45), settling_y_s=settling_time(t, y45),
        overshoot_x85_pct=overshoot_pct(x85), overshoot_y5_pct=overshoot_pct(y5),
        stable=stable, max_real_part=worst,
        band_settling_x_s=band_settling_time(t, x45), band_settling_y_s=band_settling_time(t, y45))


# --- Kharitonov ---------------------------------------------------------------------------

def alpha_bounds(gains: CCCGains, plant: XYPlant = PLANT,
                 uncertainty: float = PLANT_UNCERTAINTY,
                 theta_range_deg: tuple[float, float] = (0.0, 90.0)):
    """Exact bounds of alpha_0 ... alpha_9 (eq. 12) over the box of eq. 13.

    Box: n_x, m_x, n_y, m_y each within +/- ``uncertainty`` (fraction) of ``plant``, theta in
    ``theta_range_deg``. Returns (lower, upper), each shape (10,), ascending.

    Why vertices suffice: a_i, c_i are affine in (n_x, m_x) and b_i proportional to n_x (the
    same for the y row), so every alpha_i is multilinear in (n_x, m_x, n_y, m_y); in
    u = sin^2(theta) it is affine, because A E carries u (1 - u) n_x n_y N_c N_c exactly as
    B F does and the two cancel. A multilinear function on a box takes its extremes at the
    vertices, so the 32 vertices (theta at the two ends of its range) give each coefficient's
    exact minimum and maximum: every bound is attained by some plant in the box.
    """
    if not (math.isfinite(uncertainty) and 0 <= uncertainty < 1):
        raise ValueError(f"uncertainty must be in [0, 1), got {uncertainty!r}")
    lo_deg, hi_deg = theta_range_deg
    _check_angle([lo_deg, hi_deg])
    if lo_deg > hi_deg:
        raise ValueError(f"theta_range_deg must be (low, high) with low <= high, got "
                         f"{theta_range_deg!r}")
    corners = np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1], [-1, 1], [0, 1],
                                   indexing="ij")).reshape(5, -1)
    scale = 1 + uncertainty * corners[:4]
    theta = np.where(corners[4] == 0, lo_deg, hi_deg)
    alpha = printed_alpha(eq11_coefficients(
        gains, theta, plant, n_x=plant.n_x * scale[0], m_x=plant.m_x * scale[1],
        n_y=plant.n_y * scale[2], m_y=plant.m_y * scale[3]))
    return alpha.min(axis=0), alpha.max(axis=0)


def kharitonov_analysis(gains: CCCGains, plant: XYPlant = PLANT,
                        uncertainty: float = PLANT_UNCERTAINTY,
                        theta_range_deg: tuple[float, float] = (0.0, 90.0)) -> KharitonovResult:
    """Section 4: bounds of eq. 12 over the box, the four Kharitonov polynomials, their roots
    and the verdict (see ``kharitonov.kharitonov_test``)."""
    lower, upper = alpha_bounds(gains, plant, uncertainty, theta_range_deg)
    return kharitonov_test(np.append(lower, 1.0), np.append(upper, 1.0))
