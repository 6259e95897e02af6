"""The modified repetitive controller of paper 000 (Fig. 2, eqs. 3-9, 24-26) and its stability test.

Block diagram (Fig. 2), all signals sampled at T = 1 ms::

    e = r - y          tracking error (m)
    w = z^-N v         one period of delay, N = L / T = 2000
    f = e + w          input of the low-pass filter
    v = q f + C2 e
    u = C1 e + w       plant input (V)
    y = G u

The diagram adds e (m) and w (V) in f, so it is dimensionally mixed; like the paper we take every
signal's number in SI units (m, V).

Derivation. From the v equation, v (1 - q z^-N) = (q + C2) e, so
w = z^-N (q + C2) e / (1 - q z^-N) and u = [C1 (1 - q z^-N) + z^-N (q + C2)] e / (1 - q z^-N).
Putting e = r - G u::

    E/R = (1 - z^-N q) / (1 + C1 G - z^-N D1),   D1 = q (1 + C1 G) - (C2 + q) G
    Y/R = (z^-N G q + G N1) / (1 + C1 G - z^-N D1), N1 = C1 - z^-N q C1 + z^-N C2

which is eq. 4 and eq. 3 as printed, with the printed D1 and N1: both follow from the diagram.
The characteristic equation (eq. 5) gives z^N = D1 / (1 + C1 G) = q - (C2 + q) G / (1 + C1 G)
(eq. 6). The small-gain argument behind the theorem: if the roots of 1 + C1 G = 0 (eq. 7) are
inside the unit circle and the regeneration spectrum |q - (C2 + q) G / (1 + C1 G)| is < 1 on
the whole unit circle, every root of eq. 5 is inside the unit circle (a sufficient condition).
The regeneration spectrum is also the gain of the loop around the delay: with r = 0 it is v / w.
The theorem's text only asks |G / (1 + C1 G)| < 1 (eq. 9) with C2 = 0, which by itself does not
bound |q (1 - G / (1 + C1 G))| below 1; we evaluate the spectrum itself.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import control as ct
import numpy as np
from scipy.optimize import brentq, minimize_scalar

#: Sampling time of the paper (s).
DT = 1e-3
#: Samples in one period of the reference (L = 2 s at T = 1 ms).
PERIOD_SAMPLES = 2000
#: Eq. 24: discrete PD, C1 = 75637.5 - 75000 z^-1 (V/m) = 637.5 + 75 (1 - z^-1) / T.
C1 = ct.tf([75637.5, -75000.0], [1.0, 0.0], DT)
#: Eq. 25: first-order low-pass, q = 0.01559 z^-1 / (1 - 0.9844 z^-1).
Q_FILTER = ct.tf([0.01559], [1.0, -0.9844], DT)
#: Eq. 26: C2 = 1000 (V/m).
C2 = ct.tf([1000.0], [1.0], DT)
#: The low-pass cutoff stated in the text (rad/s).
PRINTED_Q_CUTOFF = 3.14


def _as_discrete(sys, dt: float, name: str):
    """A scalar becomes a static gain at ``dt``; a system must be discrete with that dt."""
    if isinstance(sys, (int, float, np.floating)):
        return ct.tf([float(sys)], [1.0], dt)
    if not ct.isdtime(sys, strict=True) or not math.isclose(sys.dt, dt):
        raise ValueError(f"{name}: must be a discrete-time system with dt = {dt} s, "
                         f"got dt = {sys.dt}")
    return sys


def _common_dt(G) -> float:
    if not ct.isdtime(G, strict=True) or G.dt is True:
        raise ValueError("G: must be a discrete-time plant with a numeric sampling time")
    return float(G.dt)


def _check_period(N) -> int:
    if not (isinstance(N, (int, np.integer)) and N >= 1):
        raise ValueError(f"N={N!r}: the period in samples must be an integer >= 1")
    return int(N)


def error_response(G, C1, q, C2, N: int, omegas) -> np.ndarray:
    """E/R of eq. 4 evaluated at z = exp(j omega T): complex, dimensionless, shaped like omegas.

    G: discrete plant u (V) -> y (m); C1, q, C2: discrete systems with G's dt (C2 may be a
    number); N: period in samples (>= 1); omegas: rad/s in [0, pi / T]. Evaluated pointwise
    because the transfer-function algebra of eq. 4 loses all precision (poles cluster at z = 1).
    """
    N = _check_period(N)
    g, c1, qz, c2, z = _responses(G, C1, q, C2, omegas)
    delay = z ** -N
    d1 = qz * (1 + c1 * g) - (c2 + qz) * g
    return ((1 - delay * qz) / (1 + c1 * g - delay * d1)).reshape(np.shape(omegas))


def _backward_polynomials(sys, dt: float, name: str) -> tuple[np.ndarray, np.ndarray]:
    """A SISO discrete system as (numerator, denominator) in ascending powers of z^-1, the
    denominator's leading coefficient 1 (the form of eqs. 3 and 4)."""
    tf = ct.tf(_as_discrete(sys, dt, name))
    numerator, denominator = (np.atleast_1d(np.ravel(p)).astype(float)
                              for p in (tf.num[0][0], tf.den[0][0]))
    numerator = np.concatenate([np.zeros(len(denominator) - len(numerator)), numerator])
    return numerator / denominator[0], denominator / denominator[0]


def _sum(*polynomials: np.ndarray) -> np.ndarray:
    total = np.zeros(max(len(p) for p in polynomials))
    for p in polynomials:
        total[:len(p)] += p
    return total


def _delayed(polynomial: np.ndarray, N: int) -> np.ndarray:
    """z^-N times a polynomial in z^-1."""
    return np.concatenate([np.zeros(N), polynomial])


def loop_filters(G, C1, q, C2, N: int) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Eqs. 3 and 4 as printed, as difference equations on r: {"E/R": (b, a), "Y/R": (b, a)},
    coefficients in ascending powers of z^-1 for ``scipy.signal.lfilter``.

    Each equation is multiplied through by the product of the denominators of G, C1, q and C2,
    with D1 and N1 exactly as printed; z^-N is N samples of delay. Filtering the reference with
    them is what eqs. 3 and 4 say the loop of Fig. 2 does, from rest.
    """
    N = _check_period(N)
    dt = _common_dt(G)
    (gn, gd), (cn, cd), (qn, qd), (c2n, c2d) = (
        _backward_polynomials(s, dt, n) for s, n in ((G, "G"), (C1, "C1"), (q, "q"), (C2, "C2")))
    conv = np.convolve
    one_plus_c1g = _sum(conv(gd, cd), conv(cn, gn))            # (1 + C1 G) gd cd
    # D1 = q (1 + C1 G) - (C2 + q) G, times gd cd qd c2d
    d1 = _sum(conv(conv(qn, c2d), one_plus_c1g),
              -conv(conv(_sum(conv(c2n, qd), conv(qn, c2d)), gn), cd))
    denominator = _sum(conv(conv(qd, c2d), one_plus_c1g), -_delayed(d1, N))
    error = conv(conv(_sum(qd, -_delayed(qn, N)), conv(gd, cd)), c2d)
    # z^-N G q + G N1 with N1 = C1 - z^-N q C1 + z^-N C2, times gd cd qd c2d
    output = _sum(conv(conv(gn, cn), conv(qd, c2d)),
                  _delayed(conv(gn, _sum(conv(conv(c2n, cd), qd),
                                         conv(conv(qn, c2d), _sum(cd, -cn)))), N))
    return {"E/R": (error, denominator), "Y/R": (output, denominator)}


def repetitive_loop(G, C1, q, C2, N: int) -> ct.StateSpace:
    """The closed loop of Fig. 2 wired block by block with ``control.interconnect``.

    Input r; outputs e, u, y. The delay z^-N is N states, so keep N small when this is
    simulated or converted to a transfer function.
    """
    dt = _common_dt(G)
    C1, q, C2 = (_as_discrete(s, dt, n) for s, n in ((C1, "C1"), (q, "q"), (C2, "C2")))
    blocks = [
        ct.ss(G, inputs="u", outputs="y", name="plant"),
        ct.ss(C1, inputs="e", outputs="uc", name="C1"),
        ct.ss(q, inputs="f", outputs="qf", name="q"),
        ct.ss(C2, inputs="e", outputs="c2e", name="C2"),
        ct.ss(ct.tf([1.0], [1.0] + [0.0] * _check_period(N), dt), inputs="v", outputs="w",
              name="delay"),
        ct.summing_junction(["r", "-y"], "e", name="error", dt=dt),
        ct.summing_junction(["e", "w"], "f", name="filter_input", dt=dt),
        ct.summing_junction(["qf", "c2e"], "v", name="memory_input", dt=dt),
        ct.summing_junction(["uc", "w"], "u", name="plant_input", dt=dt),
    ]
    return ct.interconnect(blocks, inplist=["r"], outlist=["e", "u", "y"], inputs=["r"],
                           outputs=["e", "u", "y"], name="repetitive_loop")


def _unit_circle(omegas, dt: float) -> np.ndarray:
    omegas = np.atleast_1d(np.asarray(omegas, dtype=float))
    nyquist = math.pi / dt
    if omegas.size == 0 or not np.all(np.isfinite(omegas)) or omegas.min() < 0 \
            or omegas.max() > nyquist * (1 + 1e-12):
        raise ValueError(f"omegas: must be finite frequencies in [0, {nyquist:.6g}] rad/s "
                         f"(0 to Nyquist at dt = {dt} s)")
    return np.exp(1j * omegas * dt)


def _evaluate(sys, z: np.ndarray) -> np.ndarray:
    """A SISO system's response C (zI - A)^-1 B + D at the points z, shape like z.

    One batched linear solve per point in the state-space form: exact like python-control's
    own evaluation, which loops over the points in Python (seconds for the 3e5-point grids of
    ``regeneration_spectrum_on_grid``)."""
    sys = ct.ss(sys)
    if sys.nstates == 0:
        return np.full(z.shape, complex(sys.D[0, 0]))
    identity = np.eye(sys.nstates)
    states = np.linalg.solve(z[:, None, None] * identity - sys.A, sys.B[None].astype(complex))
    return (sys.C @ states)[:, 0, 0] + sys.D[0, 0]


def _responses(G, C1, q, C2, omegas):
    """G, C1, q, C2 and z on the unit circle at ``omegas``, as flat complex arrays."""
    dt = _common_dt(G)
    C1, q, C2 = (_as_discrete(s, dt, n) for s, n in ((C1, "C1"), (q, "q"), (C2, "C2")))
    z = _unit_circle(omegas, dt).reshape(-1)
    return (*(_evaluate(s, z) for s in (G, C1, q, C2)), z)


def regeneration_spectrum(G, C1, q, C2, omegas) -> np.ndarray:
    """|q - (C2 + q) G / (1 + C1 G)| at z = exp(j omega T) (eq. 6), dimensionless.

    G: discrete plant u (V) -> y (m); C1, q, C2: discrete systems with G's dt (C2 may be a
    number); omegas: frequencies (rad/s) in [0, pi / T]. Returns an array shaped like omegas.
    """
    g, c1, qz, c2, _ = _responses(G, C1, q, C2, omegas)
    return np.abs(qz - (c2 + qz) * g / (1 + c1 * g)).reshape(np.shape(omegas))


def c1_loop_poles(G, C1) -> np.ndarray:
    """Roots of 1 + C1 G = 0 (eq. 7): the poles of the loop closed by C1 alone, in z."""
    dt = _common_dt(G)
    return ct.poles(ct.feedback(ct.ss(G), ct.ss(_as_discrete(C1, dt, "C1"))))


def regeneration_spectrum_max(G, C1, q, C2) -> tuple[float, float]:
    """Maximum of the regeneration spectrum over [0, Nyquist]: (max, omega at the max in rad/s).

    The spectrum can peak sharply where a root of 1 + C1 G nearly cancels a zero of G on the
    unit circle, so the grid includes those angles and every leading local maximum is refined.
    """
    dt = _common_dt(G)
    nyquist = math.pi / dt
    special = np.abs(np.angle(np.concatenate([c1_loop_poles(G, C1), ct.zeros(G)]))) / dt
    grid = np.unique(np.concatenate([np.linspace(0.0, nyquist, 4001),
                                     np.geomspace(1e-2, nyquist, 8001),
                                     special[np.isfinite(special)]]))
    values = regeneration_spectrum(G, C1, q, C2, grid)
    best_value, best_omega = float(values.max()), float(grid[values.argmax()])
    interior = np.flatnonzero((values[1:-1] >= values[:-2]) & (values[1:-1] >= values[2:])) + 1
    for i in interior[np.argsort(values[interior])[::-1][:8]]:
        found = minimize_scalar(lambda w: -regeneration_spectrum(G, C1, q, C2, [w])[0],
                                bounds=(grid[i - 1], grid[i + 1]), method="bounded",
                                options={"xatol": 1e-9 * max(grid[i], 1.0)})
        if -found.fun > best_value:
            best_value, best_omega = float(-found.fun), float(found.x)
    return best_value, best_omega


#: The stated grid of ``regeneration_spectrum_on_grid``: a uniform grid over [0, pi/T] at
#: COARSE_SPACING, plus RESONANCE_HALF_WIDTH either side of the C1 loop's least-damped pole
#: angle at the finer spacing given (rad/s). The spectrum's peak there is ~0.1 rad/s wide (the
#: pole's damping is ~0.04 1/s), so 1e-4 rad/s resolves it and 1e-5 rad/s shows it has converged.
COARSE_SPACING = 0.01
RESONANCE_HALF_WIDTH = 1.0


def regeneration_spectrum_on_grid(G, C1, q, C2, spacing: float) -> tuple[float, float]:
    """Largest regeneration spectrum value on a stated grid: (max, omega at it in rad/s).

    The grid: [0, pi/T] every COARSE_SPACING rad/s, and +/- RESONANCE_HALF_WIDTH rad/s about the
    angle of the least-damped root of 1 + C1 G every ``spacing`` rad/s (> 0). Plain grid values,
    no optimiser: refining ``spacing`` shows whether the maximum has converged.
    """
    if not (math.isfinite(spacing) and spacing > 0):
        raise ValueError(f"spacing={spacing!r}: must be a finite frequency step > 0 (rad/s)")
    dt = _common_dt(G)
    poles = c1_loop_poles(G, C1)
    centre = abs(np.angle(poles[np.argmax(np.abs(poles))])) / dt
    nyquist = math.pi / dt
    low, high = max(0.0, centre - RESONANCE_HALF_WIDTH), min(nyquist, centre + RESONANCE_HALF_WIDTH)
    grid = np.concatenate([np.linspace(0.0, nyquist, int(round(nyquist / COARSE_SPACING)) + 1),
                           np.linspace(low, high, int(round((high - low) / spacing)) + 1)])
    values = regeneration_spectrum(G, C1, q, C2, grid)
    return float(values.max()), float(grid[values.argmax()])


@dataclass
class TheoremCheck:
    """The two conditions of the stability theorem (eqs. 7 and 6) for one design.

    max_pole_magnitude: largest |z| among the roots of 1 + C1 G.
    regeneration_max: maximum of the regeneration spectrum; omega_at_max in rad/s.
    holds: both below 1, i.e. the sufficient condition proves the repetitive loop stable.
    """

    max_pole_magnitude: float
    regeneration_max: float
    omega_at_max: float

    @property
    def holds(self) -> bool:
        return self.max_pole_magnitude < 1.0 and self.regeneration_max < 1.0


def stability_theorem(G, C1, q, C2) -> TheoremCheck:
    """Check the theorem's sufficient stability condition for plant G and controller C1, q, C2."""
    peak, omega = regeneration_spectrum_max(G, C1, q, C2)
    return TheoremCheck(float(np.abs(c1_loop_poles(G, C1)).max()), peak, omega)


def lowpass_cutoff(q) -> float:
    """The -3 dB frequency of a discrete low-pass (rad/s): |q(e^{j w T})| = |q(1)| / sqrt(2)."""
    if not ct.isdtime(q, strict=True):
        raise ValueError("q: must be a discrete-time low-pass filter")
    dt = float(q.dt)
    dc = abs(complex(q(1.0)))
    gap = lambda w: abs(complex(q(np.exp(1j * w * dt)))) - dc / math.sqrt(2.0)
    nyquist = math.pi / dt
    if gap(nyquist) >= 0:
        raise ValueError("q: its gain does not fall 3 dB below the DC gain before Nyquist")
    return brentq(gap, 0.0, nyquist, xtol=1e-12)


def lowpass_pole_frequency(q) -> float:
    """-ln|p| / T for the pole p of a first-order discrete low-pass: its continuous pole (rad/s)."""
    poles = ct.poles(q)
    if len(poles) != 1:
        raise ValueError(f"q: must be first order, has {len(poles)} poles")
    return -math.log(abs(poles[0])) / float(q.dt)


def lowpass_pole_for_cutoff(cutoff: float, dt: float) -> float:
    """The pole p of the unit-DC-gain first-order low-pass (1 - p) z^-1 / (1 - p z^-1) whose
    -3 dB frequency is ``cutoff`` rad/s at sampling time ``dt`` s.

    |q|^2 = (1 - p)^2 / (1 - 2 p cos(w T) + p^2) = 1/2 gives p^2 - 2 (2 - c) p + 1 = 0 with
    c = cos(cutoff T), whose root inside the unit circle is p = (2 - c) - sqrt((2 - c)^2 - 1).
    With d = 1 - c = 2 sin^2(cutoff T / 2) that is 1 + d - sqrt(d (2 + d)), which keeps its
    digits where c is close to 1 (at 3.14 rad/s and 1 ms, d is 5e-6).
    """
    if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0):
        raise ValueError(f"dt={dt!r}: the sampling time must be a finite number > 0 (s)")
    if not (isinstance(cutoff, (int, float)) and math.isfinite(cutoff)
            and 0 < cutoff < math.pi / dt):
        raise ValueError(f"cutoff={cutoff!r}: must be in (0, {math.pi / dt:.6g}) rad/s "
                         f"(0 to Nyquist at dt = {dt} s)")
    d = 2.0 * math.sin(0.5 * cutoff * dt) ** 2
    return 1.0 + d - math.sqrt(d * (2.0 + d))
