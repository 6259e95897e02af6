"""Intelligent PID design by root locus for a two-mass plant (paper 001, sections 2-4).

Plant (eq. 1): slider m1 driven by the force u, end tool m2, spring k and damper b between them,
only x1 measured. Controller (eq. 12): Gc(s) = K_D (s - z)(s - conj z) / s with the zero z in the
left half plane. The loop (eq. 13) is Gl = K_L N(s) / D(s) with

    N(s) = (s^2 - 2 Re z s + |z|^2)(s^2 + (b/m2) s + k/m2),   D(s) = s^3 (s^2 + (1/m1 + 1/m2)(b s + k)),
    K_L = g K_D / m1   (eqs. 14-15, g the plant gain, 1 without gain error),

so the closed-loop poles are the roots of D(s) + K_L N(s). The design picks the smallest K_L
that (a) makes the closed loop stable for every larger gain, also for the plants with model
errors, and (b) puts the least-damped closed-loop pole within +/- gamma % of |Z_P| (eq. 19),
Z_P being the plant zero (the pole of X2/X1, eq. 3). K_D follows from the larger (eq. 14).

How the crossings are found:
- Imaginary axis (stability): s = j w is a closed-loop pole for a real gain K exactly when
  Im[D(jw) N(-jw)] = 0, a real polynomial in w. Its positive roots (polished with brentq) give
  w and K = -D(jw)/N(jw); roots where N(jw) = 0 (plant zeros on the axis when b = 0, reached
  only as K -> infinity) or K <= 0 (open-loop poles on the axis) are no crossings. Stability
  between consecutive crossing gains is read from the closed-loop poles at one gain inside.
- Magnitude and angle conditions (eqs. 19-20): on each boundary circle |s| = (1 -/+ gamma/100)|Z_P|
  in the upper-left quadrant, a point is a closed-loop pole for some K > 0 when the angle of
  N/D there is 180 deg, i.e. Im[D(s) conj N(s)] = 0 with Re < 0; sign changes of that function
  along the arc are bracketed on a grid and refined with brentq, and K = -D(s)/N(s). The
  closeness gain is the smallest such K at which the crossing pole is the least-damped pole,
  enters the band and the loop is stable; a gain scan then checks that the condition did not
  start to hold earlier through a change of which pole is least damped (located by bisection
  if it did).

The zero is given as its location (the paper's Z_C = -20 + 50i, -0.4 + 0.4i). The paper's
section 3.1 gains are m1 K_L = K_D (its benchmark has m1 = 1); design_rows says so per row.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Optional, Sequence

import control
import numpy as np
from scipy import optimize

from cosim.report import Row, printed_digits_verdict, verdict


class NoFeasibleGainError(ValueError):
    """No loop gain meets a design condition; the message says how close the best gain came.

    closest_gain: the loop gain K_L (1/s) that came closest. closest_value: the quantity that
    missed (spectral abscissa in 1/s, or |P_CL| / |Z_P|).
    """

    def __init__(self, message: str, closest_gain: float, closest_value: float):
        super().__init__(message)
        self.closest_gain = closest_gain
        self.closest_value = closest_value


def _check(name: str, value: float, low: float, high: float = np.inf, low_open: bool = True) -> float:
    value = float(value)
    above = value > low if low_open else value >= low
    if not (np.isfinite(value) and above and value < high):
        bracket = "(" if low_open else "["
        upper = "inf" if high == np.inf else f"{high:g}"
        raise ValueError(f"{name} must lie in {bracket}{low:g}, {upper}), got {value!r}")
    return value


def _check_zero(zero: complex) -> complex:
    zero = complex(zero)
    if not (np.isfinite(zero.real) and np.isfinite(zero.imag) and zero.real < 0.0):
        raise ValueError(f"zero must lie in the open left half plane (real part < 0), got {zero!r}")
    return complex(zero.real, abs(zero.imag))


def _check_gamma(gamma_pct: float) -> float:
    return _check("gamma_pct", gamma_pct, 0.0, 100.0)


@dataclass(frozen=True)
class TwoMassDesignPlant:
    """Two masses joined by a spring and a damper, force on m1, x1 measured (eq. 1).

    m1, m2: masses in kg (> 0). k: spring in N/m (> 0). b: damper in N s/m (>= 0).
    gain: plant gain g_a of eq. 4 (> 0), 1 for the model.
    """

    m1: float
    m2: float
    k: float
    b: float
    gain: float = 1.0

    def __post_init__(self):
        _check("m1", self.m1, 0.0)
        _check("m2", self.m2, 0.0)
        _check("k", self.k, 0.0)
        _check("b", self.b, 0.0, low_open=False)
        _check("gain", self.gain, 0.0)

    @property
    def mass_ratio(self) -> float:
        """M_r = m2 / m1."""
        return self.m2 / self.m1

    @property
    def omega_n(self) -> float:
        """Natural frequency of the flexible mode, sqrt((1/m1 + 1/m2) k), rad/s."""
        return float(np.sqrt((1.0 / self.m1 + 1.0 / self.m2) * self.k))

    @property
    def zeta(self) -> float:
        """Damping ratio of the flexible mode, b (1/m1 + 1/m2) / (2 omega_n)."""
        return self.b * (1.0 / self.m1 + 1.0 / self.m2) / (2.0 * self.omega_n)

    @property
    def zero(self) -> complex:
        """The plant zero Z_P (upper half plane): the pole of X2/X1, |Z_P| = omega_12."""
        return complex(max(np.roots([self.m2, self.b, self.k]), key=lambda r: r.imag))


def actual_plant(plant: TwoMassDesignPlant, frequency_error_pct: float = 0.0,
                 gain_error_pct: float = 0.0) -> TwoMassDesignPlant:
    """The "actual" plant of eqs. 4-5: omega_a = omega_n (1 + gamma/100), g_a = 1 + delta/100.

    M_r and zeta are kept, so k scales by (1 + gamma/100)^2 and b by (1 + gamma/100).
    frequency_error_pct in (-100, inf), gain_error_pct in (-100, inf).
    """
    scale = 1.0 + _check("frequency_error_pct", frequency_error_pct, -100.0) / 100.0
    gain = 1.0 + _check("gain_error_pct", gain_error_pct, -100.0) / 100.0
    return dataclasses.replace(plant, k=plant.k * scale ** 2, b=plant.b * scale,
                               gain=plant.gain * gain)


def two_mass_plant_parameters(plant: TwoMassDesignPlant) -> dict[str, float]:
    """The TwoMassPlant FMU parameter set: k1 = k3 = c1 = c3 = 0 (a free rigid-body mode).

    The gain error enters as the input gain M, so u stays the force command in N. That makes
    X1/U equal to eq. 5; X2/X1 stays eq. 3 (the 1/g_a of eq. 6 is what a gain error in the x1
    sensor would give; both put the same g_a into the loop, eq. 15).
    """
    return {"m1": plant.m1, "m2": plant.m2, "k1": 0.0, "k2": plant.k, "k3": 0.0,
            "c1": 0.0, "c2": plant.b, "c3": 0.0, "M": plant.gain}


def plant_transfer_functions(plant: TwoMassDesignPlant) -> tuple[control.TransferFunction,
                                                                 control.TransferFunction]:
    """(G_p1 = X1/U, G_p2 = X2/X1) of eqs. 2-3, with the plant gain g_a in G_p1 (eq. 5)."""
    tool = [plant.m2, plant.b, plant.k]
    denominator = [plant.m1 * plant.m2, (plant.m1 + plant.m2) * plant.b,
                   (plant.m1 + plant.m2) * plant.k, 0.0, 0.0]
    return (control.tf(plant.gain * np.asarray(tool), denominator),
            control.tf([plant.b, plant.k], tool))


def controller_transfer_function(kd: float, zero: complex) -> control.TransferFunction:
    """G_c(s) = K_D (s - z)(s - conj z) / s of eq. 12; kd in N s/m."""
    kp, ki, kd = pid_gains(kd, zero)
    return control.tf([kd, kp, ki], [1.0, 0.0])


def pid_gains(kd: float, zero: complex) -> tuple[float, float, float]:
    """(K_p, K_i, K_d) of eq. 7 for the eq. 12 form: K_p = -2 Re z K_D, K_i = |z|^2 K_D."""
    zero = _check_zero(zero)
    kd = _check("kd", kd, 0.0)
    return -2.0 * zero.real * kd, abs(zero) ** 2 * kd, kd


def _loop_polynomials(plant: TwoMassDesignPlant, zero: complex) -> tuple[np.ndarray, np.ndarray]:
    """Monic N(s), D(s) (highest power first) with G_l = K_L N / D."""
    zero = _check_zero(zero)
    zero_factor = np.array([1.0, -2.0 * zero.real, abs(zero) ** 2])
    tool_factor = np.array([1.0, plant.b / plant.m2, plant.k / plant.m2])
    coupling = 1.0 / plant.m1 + 1.0 / plant.m2
    numerator = np.polymul(zero_factor, tool_factor)
    denominator = np.polymul([1.0, 0.0, 0.0, 0.0], [1.0, coupling * plant.b, coupling * plant.k])
    return numerator, denominator


def loop_transfer_function(plant: TwoMassDesignPlant, zero: complex) -> control.TransferFunction:
    """N(s)/D(s) of eq. 13: G_c G_p1 = K_L N/D with K_L = g K_D / m1 (eq. 15)."""
    return control.tf(*_loop_polynomials(plant, zero))


def loop_gain(plant: TwoMassDesignPlant, kd: float) -> float:
    """K_L = g K_D / m1 (eqs. 14-15), 1/s."""
    return plant.gain * kd / plant.m1


def closed_loop_poles(plant: TwoMassDesignPlant, zero: complex, kl: float) -> np.ndarray:
    """Roots of D(s) + K_L N(s), shape (5,), rad/s."""
    numerator, denominator = _loop_polynomials(plant, zero)
    return np.roots(np.polyadd(denominator, kl * numerator))


def least_damped_pole(poles: np.ndarray) -> complex:
    """The pole of the upper half plane (or real axis) with the smallest -Re p / |p| (eq. 17)."""
    upper = poles[poles.imag >= -1e-12 * np.abs(poles).max()]
    damping = -upper.real / np.abs(upper)
    return complex(upper[int(np.argmin(damping))])


@dataclass(frozen=True)
class DominantPole:
    """Quantities of eqs. 16-17 for the least-damped closed-loop pole.

    pole: P_CL (rad/s). theta_deg: angle between the pole's ray and the negative real axis.
    zeta: cos theta. omega_c: |P_CL| in rad/s. omega_r: omega_c sqrt(1 - 2 zeta^2) (nan when
    zeta > 1/sqrt 2: no resonance).
    """

    pole: complex
    theta_deg: float
    zeta: float
    omega_c: float
    omega_r: float


def dominant_pole(plant: TwoMassDesignPlant, zero: complex, kl: float) -> DominantPole:
    """The least-damped closed-loop pole at loop gain kl and its eqs. 16-17 quantities."""
    pole = least_damped_pole(closed_loop_poles(plant, zero, kl))
    zeta = -pole.real / abs(pole)
    omega_r = abs(pole) * np.sqrt(1.0 - 2.0 * zeta ** 2) if zeta ** 2 <= 0.5 else float("nan")
    return DominantPole(pole=pole, theta_deg=float(np.degrees(np.arctan2(pole.imag, -pole.real))),
                        zeta=zeta, omega_c=abs(pole), omega_r=float(omega_r))


def _gain_scale(numerator: np.ndarray, denominator: np.ndarray) -> float:
    """A frequency typical of the locus (K_L has units of 1/s here): the largest open-loop root."""
    return float(np.abs(np.concatenate([np.roots(numerator), np.roots(denominator)])).max())


def _gain_grid(numerator: np.ndarray, denominator: np.ndarray, count: int = 1500) -> np.ndarray:
    scale = _gain_scale(numerator, denominator)
    return np.geomspace(1e-4 * scale, 1e4 * scale, count)


def _on_imaginary_axis(poly: np.ndarray) -> tuple[np.poly1d, np.poly1d]:
    """Real and imaginary parts of poly(j w) as real polynomials in w."""
    real, imag = np.poly1d([0.0]), np.poly1d([0.0])
    power = np.poly1d([1.0, 0.0])
    for exponent, coefficient in enumerate(poly[::-1]):
        term = coefficient * power ** exponent
        sign = (-1.0) ** (exponent // 2)
        if exponent % 2 == 0:
            real = real + sign * term
        else:
            imag = imag + sign * term
    return real, imag


def _polish_root(function, guess: float) -> float:
    """brentq on a small bracket around a simple root; the guess itself if it does not bracket."""
    width = 1e-6 * max(abs(guess), 1e-12)
    low, high = guess - width, guess + width
    if np.sign(function(low)) != np.sign(function(high)):
        return optimize.brentq(function, low, high, xtol=1e-15 * max(abs(guess), 1.0), rtol=1e-15)
    return guess


@dataclass(frozen=True)
class AxisCrossing:
    """A closed-loop pole pair on the imaginary axis: loop gain K_L (1/s) and frequency w (rad/s)."""

    gain: float
    omega: float


def stability_crossings(plant: TwoMassDesignPlant, zero: complex) -> list[AxisCrossing]:
    """Every loop gain K_L > 0 at which closed-loop poles sit on the imaginary axis, ascending."""
    numerator, denominator = _loop_polynomials(plant, zero)
    d_real, d_imag = _on_imaginary_axis(denominator)
    n_real, n_imag = _on_imaginary_axis(numerator)
    condition = d_imag * n_real - d_real * n_imag
    size = _gain_scale(numerator, denominator)
    crossings = []
    for root in condition.r:
        if abs(root.imag) > 1e-7 * max(abs(root), 1.0) or root.real <= 1e-9 * size:
            continue
        omega = _polish_root(condition, float(root.real))
        n_value = np.polyval(numerator, 1j * omega)
        if abs(n_value) <= 1e-9 * np.polyval(np.abs(numerator), omega):
            continue
        gain = -np.polyval(denominator, 1j * omega) / n_value
        if gain.real > 1e-9 * size and abs(gain.imag) <= 1e-6 * abs(gain):
            crossings.append(AxisCrossing(gain=float(gain.real), omega=omega))
    return sorted(crossings, key=lambda c: c.gain)


def _spectral_abscissa(plant: TwoMassDesignPlant, zero: complex, kl: float) -> float:
    return float(closed_loop_poles(plant, zero, kl).real.max())


def min_stable_gain(plant: TwoMassDesignPlant, zero: complex) -> float:
    """The smallest K_L above which the closed loop is stable for every larger gain, 1/s.

    It is the imaginary-axis crossing gain that opens the last, unbounded stable interval;
    0 when the loop is stable for every K_L > 0. Raises NoFeasibleGainError when large gains
    are unstable, naming the gain with the least unstable poles.
    """
    crossings = stability_crossings(plant, zero)
    edges = [c.gain for c in crossings]
    numerator, denominator = _loop_polynomials(plant, zero)
    if edges:
        probes = [0.5 * edges[0]] + [np.sqrt(a * b) for a, b in zip(edges, edges[1:])] + [2.0 * edges[-1]]
    else:
        probes = [_gain_scale(numerator, denominator)]
    stable = [_spectral_abscissa(plant, zero, k) < 0.0 for k in probes]
    if not stable[-1]:
        grid = _gain_grid(numerator, denominator)
        abscissa = np.array([_spectral_abscissa(plant, zero, k) for k in grid])
        best = int(np.argmin(abscissa))
        raise NoFeasibleGainError(
            f"no loop gain K_L > {edges[-1] if edges else 0:.6g} 1/s makes the loop stable for zero "
            f"{zero}: the closest, K_L = {grid[best]:.6g} 1/s, leaves a pole at real part "
            f"{abscissa[best]:.6g} 1/s", float(grid[best]), float(abscissa[best]))
    first_stable = len(stable) - 1
    while first_stable > 0 and stable[first_stable - 1]:
        first_stable -= 1
    return 0.0 if first_stable == 0 else edges[first_stable - 1]


def robust_min_stable_kd(plants: Sequence[TwoMassDesignPlant], zero: complex) -> float:
    """The smallest K_D (N s/m) that keeps every plant stable: max over plants of m1 K_Lmin / g."""
    return max(p.m1 * min_stable_gain(p, zero) / p.gain for p in plants)


@dataclass(frozen=True)
class CircleCrossing:
    """A closed-loop pole on a boundary circle of eq. 19.

    gain: K_L (1/s). pole: the crossing pole (rad/s). radius: the circle, rad/s.
    least_damped: whether it is the least-damped closed-loop pole at that gain.
    """

    gain: float
    pole: complex
    radius: float
    least_damped: bool


def closeness_band(plant: TwoMassDesignPlant, gamma_pct: float) -> tuple[float, float]:
    """The eq. 19 band of |P_CL|: ((1 - gamma/100)|Z_P|, (1 + gamma/100)|Z_P|), rad/s."""
    gamma = _check_gamma(gamma_pct) / 100.0
    size = abs(plant.zero)
    return (1.0 - gamma) * size, (1.0 + gamma) * size


def closeness_crossings(plant: TwoMassDesignPlant, zero: complex, gamma_pct: float,
                        arc_points: int = 4000) -> list[CircleCrossing]:
    """The points P_C1, P_C2, ... of Fig. 10: locus points on the eq. 19 circles.

    Numbered as in the paper: least damped (largest theta_c) first.
    """
    numerator, denominator = _loop_polynomials(plant, zero)
    crossings = []
    for radius in closeness_band(plant, gamma_pct):
        def angle_condition(phi: float, radius=radius) -> float:
            s = radius * np.exp(1j * phi)
            return float((np.polyval(denominator, s) * np.conj(np.polyval(numerator, s))).imag)

        # The upper-left quarter circle, stopping short of the real axis (where the
        # condition vanishes identically and every pole has zeta = 1).
        phis = np.linspace(np.pi / 2, np.pi * (1.0 - 1e-4), arc_points)
        values = np.array([angle_condition(p) for p in phis])
        for i in np.flatnonzero(np.sign(values[:-1]) * np.sign(values[1:]) < 0):
            phi = optimize.brentq(angle_condition, phis[i], phis[i + 1], xtol=1e-15)
            s = radius * np.exp(1j * phi)
            gain = -np.polyval(denominator, s) / np.polyval(numerator, s)
            if gain.real <= 0.0:
                continue
            least = least_damped_pole(closed_loop_poles(plant, zero, gain.real))
            crossings.append(CircleCrossing(gain=float(gain.real), pole=complex(s), radius=radius,
                                            least_damped=bool(abs(least - s) <= 1e-6 * radius)))
    return sorted(crossings, key=lambda c: -c.pole.real / abs(c.pole))


@dataclass(frozen=True)
class ClosenessGain:
    """The smallest K_L (1/s) meeting eqs. 19-20 with the least-damped pole.

    how: "circle crossing" (the least-damped pole crosses a boundary circle) or "damping swap"
    (another pole, already inside the band, becomes the least-damped one).
    """

    gain: float
    how: str


def _meets_closeness(plant: TwoMassDesignPlant, zero: complex, kl: float,
                     band: tuple[float, float]) -> bool:
    """The least-damped pole is stable (so is every pole) and |P_CL| lies in the eq. 19 band."""
    pole = least_damped_pole(closed_loop_poles(plant, zero, kl))
    return pole.real < 0.0 and band[0] * (1.0 - 1e-9) <= abs(pole) <= band[1] * (1.0 + 1e-9)


def min_closeness_gain(plant: TwoMassDesignPlant, zero: complex, gamma_pct: float,
                       at_least: float = 0.0) -> ClosenessGain:
    """The smallest K_L >= at_least at which the loop is stable and its least-damped pole meets
    eq. 19 (and, being a closed-loop pole, eq. 20).

    Raises NoFeasibleGainError when no gain of the scanned range (up to 1e4 times the largest
    open-loop root) does, with the gain at which |P_CL| / |Z_P| came closest to the band.
    """
    band = closeness_band(plant, gamma_pct)
    at_least = _check("at_least", at_least, 0.0, low_open=False)
    if at_least > 0.0 and _meets_closeness(plant, zero, at_least, band):
        return ClosenessGain(gain=at_least, how="met at the lower bound")
    candidate: Optional[float] = None
    for crossing in sorted(closeness_crossings(plant, zero, gamma_pct), key=lambda c: c.gain):
        if (crossing.gain >= at_least and crossing.least_damped
                and _meets_closeness(plant, zero, crossing.gain * (1.0 + 1e-7), band)):
            candidate = crossing.gain
            break
    numerator, denominator = _loop_polynomials(plant, zero)
    grid = _gain_grid(numerator, denominator)
    grid = grid[grid > at_least]
    if candidate is not None:
        grid = grid[grid < candidate]
    inside = [_meets_closeness(plant, zero, k, band) for k in grid]
    if any(inside):
        first = inside.index(True)
        if first == 0:
            return ClosenessGain(gain=float(grid[0]), how="inside the band at the smallest scanned gain")
        low, high = grid[first - 1], grid[first]
        for _ in range(100):
            middle = 0.5 * (low + high)
            low, high = (low, middle) if _meets_closeness(plant, zero, middle, band) else (middle, high)
        return ClosenessGain(gain=float(high), how="damping swap or stability change")
    if candidate is not None:
        return ClosenessGain(gain=candidate, how="circle crossing")
    poles = [least_damped_pole(closed_loop_poles(plant, zero, k)) for k in grid]
    ratios = np.abs(poles) / abs(plant.zero)
    stable = np.array([p.real < 0.0 for p in poles])
    gamma = gamma_pct / 100.0
    miss = np.where(stable, np.maximum(1.0 - gamma - ratios, ratios - 1.0 - gamma), np.inf)
    failure = (f"no loop gain in [{grid[0]:.3g}, {grid[-1]:.3g}] 1/s puts the least-damped pole "
               f"of a stable loop within +/-{gamma_pct:g} % of |Z_P| = {abs(plant.zero):.6g} rad/s "
               f"for zero {zero}")
    if not stable.any():
        raise NoFeasibleGainError(failure + ": the loop is unstable at every scanned gain",
                                  float("nan"), float("nan"))
    best = int(np.argmin(miss))
    raise NoFeasibleGainError(
        failure + f": the closest stable one, K_L = {grid[best]:.6g} 1/s, gives "
                  f"|P_CL|/|Z_P| = {ratios[best]:.6g}", float(grid[best]), float(ratios[best]))


@dataclass(frozen=True)
class PidDesign:
    """Result of design_pid.

    kl_stability: K_L (1/s) needed for stability of every plant considered. kl_closeness: K_L
    of the closeness condition (nominal plant). kl: the design loop gain, the smallest K_L >=
    kl_stability that meets the closeness condition (the larger of the two when it holds on).
    kp, ki, kd: eq. 7 gains (N/m, N/(m s), N s/m). dominant: eqs. 16-17 at kl.
    crossings: the eq. 19-20 circle points (P_C1, ...).
    """

    plant: TwoMassDesignPlant
    zero: complex
    gamma_pct: float
    kl_stability: float
    kl_closeness: ClosenessGain
    kl: float
    kp: float
    ki: float
    kd: float
    dominant: DominantPole
    crossings: tuple[CircleCrossing, ...]


def design_pid(plant: TwoMassDesignPlant, zero: complex, gamma_pct: float,
               error_plants: Sequence[TwoMassDesignPlant] = ()) -> PidDesign:
    """The section 3 design: K_D from the larger of the stability and closeness loop gains.

    plant: the model. zero: controller zero z (left half plane). gamma_pct: eq. 19 tolerance in
    (0, 100) %. error_plants: plants with model errors that must also be stable (section 3.1).
    """
    zero = _check_zero(zero)
    kd_stability = robust_min_stable_kd([plant, *error_plants], zero)
    kl_stability = loop_gain(plant, kd_stability)
    closeness = min_closeness_gain(plant, zero, gamma_pct)
    # The larger of the two (eq. 14), unless the closeness condition fails there again.
    kl = min_closeness_gain(plant, zero, gamma_pct, at_least=kl_stability).gain
    kp, ki, kd = pid_gains(plant.m1 * kl / plant.gain, zero)
    return PidDesign(plant=plant, zero=zero, gamma_pct=gamma_pct, kl_stability=kl_stability,
                     kl_closeness=closeness, kl=kl, kp=kp, ki=ki, kd=kd,
                     dominant=dominant_pole(plant, zero, kl),
                     crossings=tuple(closeness_crossings(plant, zero, gamma_pct)))


def gain_for_pole_frequency(plant: TwoMassDesignPlant, zero: complex, target: float,
                            bracket: tuple[float, float], quantity: str = "omega_c") -> float:
    """The loop gain K_L (1/s) in ``bracket`` at which the least-damped closed-loop pole's
    ``quantity`` ("omega_c" = |P_CL| or "omega_r", eq. 16) equals ``target`` rad/s (brentq).

    Raises ValueError when the quantity does not cross the target inside the bracket, or jumps
    across it there (the least-damped pole changing branch) instead of meeting it.
    """
    if quantity not in ("omega_c", "omega_r"):
        raise ValueError(f"quantity must be 'omega_c' or 'omega_r', got {quantity!r}")
    low, high = (_check("bracket", k, 0.0) for k in bracket)

    def gap(kl: float) -> float:
        return getattr(dominant_pole(plant, zero, kl), quantity) - target

    if not gap(low) * gap(high) < 0:
        raise ValueError(f"{quantity} of the least-damped pole does not cross {target:g} rad/s "
                         f"for K_L in [{low:g}, {high:g}] 1/s")
    gain = optimize.brentq(gap, low, high, xtol=1e-14, rtol=1e-14)
    if abs(gap(gain)) > 1e-9 * target:
        raise ValueError(f"{quantity} jumps across {target:g} rad/s at K_L = {gain:.6g} 1/s: "
                         "the least-damped pole changes branch there")
    return float(gain)


# The paper's cases.
LIGHT_TOOL = TwoMassDesignPlant(m1=0.2, m2=0.05, k=400.0, b=0.4)
HEAVY_TOOL = TwoMassDesignPlant(m1=0.05, m2=0.2, k=400.0, b=0.4)
BENCHMARK = TwoMassDesignPlant(m1=1.0, m2=1.0, k=1.0, b=0.0)
BENCHMARK_ZERO = complex(-0.4, 0.4)
BENCHMARK_GAMMA_PCT = 10.0
BENCHMARK_PAPER_KL = 4.70


def benchmark_design() -> PidDesign:
    """Section 4: zero -0.4 + 0.4i, gamma 10 %, stable also with the spring 10 % low."""
    return design_pid(BENCHMARK, BENCHMARK_ZERO, BENCHMARK_GAMMA_PCT,
                      error_plants=[dataclasses.replace(BENCHMARK, k=0.9 * BENCHMARK.k)])


#: Fig. 7's caption: "closed-loop poles at K_L = 5.834 when M_r = 4.0 and Z_C = -20+50i"
FIG7_CAPTION_KL = 5.834
FIG7_CAPTION_MASS_RATIO = 4.0


def _sec31_rows() -> list[Row]:
    rows = []

    def kd_row(metric, plant, zero, paper, note, tolerance=0.002, against_text=""):
        """A K_Lmin row on the paper's m1 K_L axis. against_text: how the reading follows the
        paper's own words; when it then misses the printed number, the paper contradicts
        itself and the row says so."""
        ours = plant.m1 * min_stable_gain(plant, zero) / plant.gain
        judged = verdict(paper, ours, tolerance)
        if against_text and judged.startswith("differs"):
            judged = f"paper inconsistent: {against_text} {judged.removeprefix('differs ')}"
        rows.append(Row(metric, "N s/m", paper, ours, judged, note))
        return ours

    as_kd = "the paper's gain axis is m1 K_L = K_D (eq. 14's K_L is 1/m1 times this)"
    zero_50, zero_120 = complex(-20, 50), complex(-20, 120)
    kd_light_50 = kd_row("pid.sec31.light_tool.zero_50.klmin", LIGHT_TOOL, zero_50, 20.0,
                         f"m1 = 0.2, m2 = 0.05, z = -20+50i; {as_kd}")
    kl_eq14 = kd_light_50 / LIGHT_TOOL.m1
    judged = verdict(20.0, kl_eq14, 0.002)
    rows.append(Row("pid.sec31.light_tool.zero_50.kl_eq14", "1/s", 20.0, kl_eq14,
                    judged if judged.startswith("matches")
                    else f"paper inconsistent: eq. 14's K_L is not the printed gain "
                         f"{judged.removeprefix('differs ')}",
                    "K_L = K_D / m1 of eq. 14 at the same crossing: the text calls its gains K_L "
                    f"(and eq. 14 defines K_L = K_D / m1), but the printed 20.0 is K_D = m1 K_L"))
    crossings = stability_crossings(LIGHT_TOOL, zero_120)
    rows.append(Row("pid.sec31.light_tool.zero_120.crossings", "", 3, len(crossings),
                    "matches (exactly)" if len(crossings) == 3 else "differs (not 3)",
                    "gains with closed-loop poles on the imaginary axis, z = -20+120i"))
    by_size = sorted(crossings, key=lambda c: c.gain, reverse=True)
    for name, paper, crossing in zip(["k1", "k2", "k3"], [57.4, 15.6, 49.1],
                                     [by_size[0], by_size[2], by_size[1]]):
        ours = LIGHT_TOOL.m1 * crossing.gain
        rows.append(Row(f"pid.sec31.light_tool.zero_120.{name}", "N s/m", paper, ours,
                        verdict(paper, ours, 0.002),
                        f"crossing at w = {crossing.omega:.4g} rad/s; {as_kd}"))
    rows.append(Row("pid.sec31.light_tool.zero_120.klmin", "N s/m", 57.4,
                    LIGHT_TOOL.m1 * min_stable_gain(LIGHT_TOOL, zero_120),
                    verdict(57.4, LIGHT_TOOL.m1 * min_stable_gain(LIGHT_TOOL, zero_120), 0.002),
                    "K1, the largest crossing, opens the unbounded stable range"))

    text_zero = "the text and Fig. 7 say z = -20+50i, but the printed gains follow from z = -20+120i"
    nominal = kd_row("pid.sec31.heavy_tool.zero_120.klmin", HEAVY_TOOL, zero_120, 30.8,
                     f"m1 = 0.05, m2 = 0.2, z = -20+120i; {text_zero}")
    kd_row("pid.sec31.heavy_tool.zero_50.klmin", HEAVY_TOOL, zero_50, 30.8,
           "z = -20+50i as the text says: not the printed number",
           against_text="the text's zero -20+50i does not give its printed gain")
    for sign, paper in [(1.0, 56.44), (-1.0, 15.04)]:
        tag = "p" if sign > 0 else "m"
        kd_row(f"pid.sec31.heavy_tool.freq_{tag}20.klmin", actual_plant(HEAVY_TOOL, 20.0 * sign),
               zero_120, paper, f"omega_a = {1 + 0.2 * sign:g} omega_n: the +/-20 % reading (Fig. 7 "
                                "caption and the text's omega_a = 1.2/0.8 omega_n), z = -20+120i")
        kd_row(f"pid.sec31.heavy_tool.freq_{tag}30.klmin", actual_plant(HEAVY_TOOL, 30.0 * sign),
               zero_120, paper, f"the +/-30 % reading (omega_a = {1 + 0.3 * sign:g} omega_n) "
                                "does not give the printed number",
               against_text=f"the text says {'+' if sign > 0 else '-'}30 % and omega_a = "
                            f"{1 + 0.2 * sign:g} omega_n in one sentence; 30 % misses the gain")
        kd_row(f"pid.sec31.heavy_tool.zero_50.freq_{tag}20.klmin",
               actual_plant(HEAVY_TOOL, 20.0 * sign), zero_50, paper,
               "z = -20+50i with the 20 % error: not the printed number either",
               against_text="the text's zero -20+50i does not give its printed gain")
    rule = nominal * 1.2
    exact = kd_row("pid.sec31.heavy_tool.gain_m20.klmin", actual_plant(HEAVY_TOOL, 0.0, -20.0),
                   zero_120, 36.95,
                   f"exact K_Lmin / g_a with g_a = 0.8, the paper's own rule; the printed 36.95 is "
                   f"1.2 K_Lmin = {rule:.4g} (row gain_m20.paper_rule)",
                   against_text="the paper's rule, K_Lmin times 1/g_a, does not give its 36.95")
    rows.append(Row("pid.sec31.heavy_tool.gain_m20.paper_rule", "N s/m", 36.95, rule,
                    verdict(36.95, rule, 0.002),
                    f"the printed number is K_Lmin (1 - delta/100) = 1.2 K_Lmin, not K_Lmin / g_a = "
                    f"{exact:.4g}: with g_a = 0.8 it gives a loop gain {0.8 * rule:.4g} below the "
                    f"crossing {nominal:.4g}, i.e. unstable"))
    rows += _fig7_caption_rows(zero_50, zero_120)
    return rows


def _fig7_caption_rows(zero_50: complex, zero_120: complex) -> list[Row]:
    """Fig. 7's caption, "K_L = 5.834 when M_r = 4.0 and Z_C = -20+50i", against the locus."""
    mass_ratio = HEAVY_TOOL.mass_ratio
    crossing_gains = {zero: [HEAVY_TOOL.m1 * c.gain for c in stability_crossings(HEAVY_TOOL, zero)]
                      for zero in (zero_50, zero_120)}
    listed = "; ".join(f"z = {z.real:g}+{z.imag:g}i: " + ", ".join(f"{g:.4g}" for g in gains)
                       for z, gains in crossing_gains.items())
    figure_gain = HEAVY_TOOL.m1 * min_stable_gain(HEAVY_TOOL, zero_120)
    readings = {(zero, axis): float(closed_loop_poles(
        HEAVY_TOOL, zero, FIG7_CAPTION_KL / (HEAVY_TOOL.m1 if axis == "K_D" else 1.0)).real.max())
        for zero in (zero_50, zero_120) for axis in ("K_L", "K_D")}
    caption = readings[zero_50, "K_L"]
    others = ", ".join(f"{axis} with z = {z.real:g}+{z.imag:g}i: {value:.3g}"
                       for (z, axis), value in readings.items() if (z, axis) != (zero_50, "K_L"))
    return [
        Row("pid.sec31.fig7_caption.mass_ratio", "", FIG7_CAPTION_MASS_RATIO, mass_ratio,
            printed_digits_verdict(FIG7_CAPTION_MASS_RATIO, mass_ratio, 1),
            "M_r = m2 / m1 of the text's Fig. 7 plant, m1 = 0.05, m2 = 0.2"),
        Row("pid.sec31.fig7_caption.kl", "N s/m", FIG7_CAPTION_KL, figure_gain,
            "paper inconsistent: the caption's K_L = 5.834 is none of the locus's gains",
            f"ours: the gain at which the text places the figure's poles, K_Lmin = 30.8 on its m1 "
            f"K_L axis (z = -20+120i, the zero its gains follow from); the gains with poles on "
            f"the imaginary axis are {listed} (m1 K_L; eq. 14's K_L is 20 times these): none is "
            f"5.834, nor is 5.834 / m1 = {FIG7_CAPTION_KL / HEAVY_TOOL.m1:.4g}",
            status="paper_inconsistent"),
        Row("pid.sec31.fig7_caption.largest_real_part", "1/s", None, caption,
            "unstable (a pole right of the axis)" if caption > 0 else "stable",
            f"largest real part of the closed-loop poles at the caption's K_L = 5.834 (eq. 14) with "
            f"its z = -20+50i; at 5.834 read as {others} 1/s: unstable in every reading"),
    ]


def _benchmark_rows() -> list[Row]:
    design = benchmark_design()
    spring_low = dataclasses.replace(BENCHMARK, k=0.9)
    kl_nominal = min_stable_gain(BENCHMARK, BENCHMARK_ZERO)
    kl_spring = min_stable_gain(spring_low, BENCHMARK_ZERO)
    kl_spring_high = min_stable_gain(dataclasses.replace(BENCHMARK, k=1.1), BENCHMARK_ZERO)
    kl_freq_low = min_stable_gain(actual_plant(BENCHMARK, -10.0), BENCHMARK_ZERO)
    paper_gain = BENCHMARK_PAPER_KL
    at_paper = dominant_pole(BENCHMARK, BENCHMARK_ZERO, paper_gain)
    ours = design.dominant
    gap = 100.0 * (ours.omega_c - ours.omega_r) / ours.omega_c

    def past_boundary(judged: str, why: str) -> str:
        """Our number at the eq. 19 boundary against the paper's, which is that of its 4.70: the
        paper contradicts its own condition wherever the two differ."""
        if judged.startswith("matches"):
            return judged
        return f"paper inconsistent: {why} {judged.removeprefix('differs ')}"

    follows = "follows from the paper's 4.70, past its own eq. 19 boundary"
    rows = [
        Row("pid.benchmark.klmin_stability", "1/s", 0.988, kl_nominal, verdict(0.988, kl_nominal, 0.001),
            "imaginary-axis crossing at w = 0.5657 rad/s, m1 = m2 = k = 1, b = 0, z = -0.4+0.4i"),
        Row("pid.benchmark.klmin_spring_error", "1/s", 1.021, kl_spring, verdict(1.021, kl_spring, 0.001),
            f"spring k 10 % low (k = 0.9); k 10 % high gives {kl_spring_high:.4g}, the natural "
            f"frequency 10 % low {kl_freq_low:.4g}: the printed value is the low spring"),
        Row("pid.benchmark.closeness_gain", "1/s", 4.70, design.kl_closeness.gain,
            past_boundary(verdict(4.70, design.kl_closeness.gain, 0.005),
                          "the paper's 4.70 is past the boundary its own eq. 19 sets"),
            f"exact {design.kl_closeness.how} of |P_CL| = 0.9 |Z_P|, the smallest gain meeting "
            f"eq. 19; the paper's 4.70 gives |P_C1| = {at_paper.omega_c:.4f} > 0.9, i.e. a gain "
            "past the boundary, and its printed P_C1 is that of 4.70 (rows at_paper_gain.*)"),
        Row("pid.benchmark.kd", "N s/m", 4.70, design.kd,
            past_boundary(verdict(4.70, design.kd, 0.005), follows),
            "K_D = m1 max(K_L stability, K_L closeness), m1 = 1"),
        Row("pid.benchmark.kp", "N/m", 3.76, design.kp,
            past_boundary(verdict(3.76, design.kp, 0.005), follows), "K_p = 0.8 K_D (eq. 22)"),
        Row("pid.benchmark.ki", "N/(m s)", 1.50, design.ki,
            past_boundary(verdict(1.50, design.ki, 0.005), follows), "K_i = 0.32 K_D (eq. 22)"),
    ]
    # the other readings of eq. 19 the text admits, each as the gain at which it is met
    bracket = (design.kl_stability, 4.0 * paper_gain)
    readings = [
        ("omega_r_0p9", "omega_r", 0.9,
         "the band read on the resonant frequency: omega_r = omega_c sqrt(1 - 2 zeta^2) = 0.9 "
         "(eq. 16), the frequency m1 rings at"),
        ("relative_to_pcl", "omega_c", abs(BENCHMARK.zero) / 1.1,
         "eq. 18's fraction taken of |P_CL| instead of |Z_P|: |Z_P| - |P_CL| < 0.1 |P_CL|, "
         "i.e. |P_CL| = 1/1.1"),
        ("printed_omega_c", "omega_c", 0.9048,
         "the gain whose least-damped pole has the printed omega_c = 0.9048"),
    ]
    for name, quantity, target, how in readings:
        gain = gain_for_pole_frequency(BENCHMARK, BENCHMARK_ZERO, target, bracket, quantity)
        rows.append(Row(f"pid.benchmark.closeness_gain.{name}", "1/s", paper_gain, gain,
                        printed_digits_verdict(paper_gain, gain, 2),
                        f"{how}: {quantity} = {target:.5g} rad/s at this K_L (brentq on the "
                        f"least-damped pole); ours at |P_CL| = 0.9: {design.kl_closeness.gain:.4g}"))
    # G_c at the paper's own gain, beside ours: the printed (4.70 s^2 + 3.76 s + 1.50)/s
    paper_kp, paper_ki, paper_kd = pid_gains(BENCHMARK.m1 * paper_gain / BENCHMARK.gain,
                                             BENCHMARK_ZERO)
    for name, unit, paper, value, decimals in (("kd", "N s/m", 4.70, paper_kd, 2),
                                               ("kp", "N/m", 3.76, paper_kp, 2),
                                               ("ki", "N/(m s)", 1.50, paper_ki, 2)):
        rows.append(Row(f"pid.benchmark.at_paper_gain.{name}", unit, paper, value,
                        printed_digits_verdict(paper, value, decimals),
                        f"G_c of eq. 12 at the paper's K_L = {paper_gain:.2f} (ours at "
                        f"{design.kl:.4g}: row pid.benchmark.{name})"))
    on_circle = "the printed pole is that of 4.70, off the |P| = 0.9 circle its P_C1 must lie on"
    for name, paper, value, unit, tolerance in [
            ("pc1_real", -0.0756, ours.pole.real, "rad/s", 0.005),
            ("pc1_imag", 0.9016, ours.pole.imag, "rad/s", 0.0005),
            ("theta_c", 85.2, ours.theta_deg, "deg", 0.0006),
            ("omega_c", 0.9048, ours.omega_c, "rad/s", 0.0005),
            ("omega_r", 0.8984, ours.omega_r, "rad/s", 0.0005)]:
        rows.append(Row(f"pid.benchmark.{name}", unit, paper, value,
                        past_boundary(verdict(paper, value, tolerance), on_circle),
                        f"least-damped closed-loop pole at our K_L = {design.kl:.4f}"))
    for name, paper, value, unit, tolerance in [
            ("pc1_real", -0.0756, at_paper.pole.real, "rad/s", 0.005),
            ("pc1_imag", 0.9016, at_paper.pole.imag, "rad/s", 0.0005),
            ("theta_c", 85.2, at_paper.theta_deg, "deg", 0.0006),
            ("omega_c", 0.9048, at_paper.omega_c, "rad/s", 0.0005),
            ("omega_r", 0.8984, at_paper.omega_r, "rad/s", 0.0005)]:
        rows.append(Row(f"pid.benchmark.at_paper_gain.{name}", unit, paper, value,
                        verdict(paper, value, tolerance),
                        "the same quantity at the paper's K_L = 4.70: its printed values follow"))
    paper_gap = 100.0 * (at_paper.omega_c - at_paper.omega_r) / at_paper.omega_c
    rows.append(Row("pid.benchmark.omega_gap", "%", 0.7, gap,
                    past_boundary(printed_digits_verdict(0.7, gap, 1), follows),
                    "(omega_c - omega_r) / omega_c at our K_L; judged to the printed digit"))
    rows.append(Row("pid.benchmark.at_paper_gain.omega_gap", "%", 0.7, paper_gap,
                    printed_digits_verdict(0.7, paper_gap, 1), "the same at the paper's K_L = 4.70"))
    for index, crossing in enumerate(design.crossings, start=1):
        rows.append(Row(f"pid.benchmark.pc{index}_gain", "1/s", None, crossing.gain, "",
                        f"P_C{index} = {crossing.pole.real:.4f}{crossing.pole.imag:+.4f}i on "
                        f"|s| = {crossing.radius:g}; least damped: {crossing.least_damped}"))
    return rows


def design_rows() -> list[Row]:
    """Every printed design number of sections 3.1 and 4, paper next to ours."""
    return _sec31_rows() + _benchmark_rows()


@dataclass(frozen=True)
class LocusCurve:
    """One root locus to draw: label, plant, controller zero, gains K_L (1/s) whose closed-loop
    poles are marked, and a matplotlib line style."""

    label: str
    plant: TwoMassDesignPlant
    zero: complex
    marked_gains: tuple[float, ...] = ()
    style: str = "-"


def plot_root_locus(curves: Sequence[LocusCurve], path, *, circles: Sequence[float] = (),
                    title: str = "", xlim=None, ylim=None, points: Sequence[tuple[str, complex]] = ()):
    """Draw the upper half of the root loci of curves (python-control's root_locus_map) to path (PNG).

    Open-loop poles are crosses, zeros circles, closed-loop poles at the marked gains rings drawn
    over everything (a pole that is also a labelled point stays visible) and listed in the legend
    when they fall outside the axes; circles: radii of dashed quarter circles (eq. 19); points:
    labelled points (P_C1 ...).
    """
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, axes = plt.subplots(figsize=(7, 7.5))
    for index, curve in enumerate(curves):
        color = f"C{index}"
        numerator, denominator = _loop_polynomials(curve.plant, curve.zero)
        gains = np.unique(np.concatenate([np.geomspace(1e-4, 1e4, 4000)
                                          * _gain_scale(numerator, denominator),
                                          np.asarray(curve.marked_gains, dtype=float)]))
        data = control.root_locus_map(control.tf(numerator, denominator), gains)
        loci = np.asarray(data.loci)
        for branch in range(loci.shape[1]):
            axes.plot(loci[:, branch].real, loci[:, branch].imag, curve.style, color=color,
                      label=curve.label if branch == 0 else None)
        axes.plot(np.roots(denominator).real, np.roots(denominator).imag, "x", color=color, ms=9)
        axes.plot(np.roots(numerator).real, np.roots(numerator).imag, "o", color=color,
                  mfc="none", ms=8)
        for gain in curve.marked_gains:
            poles = closed_loop_poles(curve.plant, curve.zero, gain)
            axes.plot(poles.real, poles.imag, "o", color=color, mfc="none", ms=11, mew=1.6, zorder=5)
            off = [pole for pole in poles if pole.imag >= 0 and not _inside(pole, xlim, ylim)]
            if off:
                axes.plot([], [], "o", color=color, mfc="none", ms=11, mew=1.6, ls="none",
                          label="closed-loop pole" + ("s" if len(off) > 1 else "") + " off the axes: "
                          + ", ".join(f"{pole.real:.3g}" + (f"{pole.imag:+.3g}i" if pole.imag else "")
                                      for pole in off))
    for radius in circles:
        phi = np.linspace(np.pi / 2, np.pi, 200)
        axes.plot(radius * np.cos(phi), radius * np.sin(phi), "k--", lw=0.8)
    for label, point in points:
        # hollow, so that a closed-loop pole on the same spot shows through
        axes.plot(point.real, point.imag, "ks", ms=9, mfc="none")
        axes.annotate(label, (point.real, point.imag), textcoords="offset points", xytext=(6, 6))
    axes.axvline(0.0, color="k", lw=0.5)
    axes.set_xlabel("real part of s [rad/s]")
    axes.set_ylabel("imaginary part of s [rad/s]")
    # what the markers are, once for all curves
    for marker, fill, size, text in (("x", "k", 9, "open-loop poles"),
                                     ("o", "none", 8, "open-loop zeros"),
                                     ("o", "none", 11, "closed-loop poles at the gains in the label")):
        axes.plot([], [], marker, color="k", mfc=fill, ms=size, ls="none", label=text)
    if circles:
        axes.plot([], [], "k--", lw=0.8, label="|s| = " + ", ".join(f"{r:.3g}" for r in circles)
                  + " rad/s (eq. 19 band)")
    if points:
        axes.plot([], [], "ks", ms=9, mfc="none", ls="none",
                  label="P_C: a closed-loop pole crossing an eq. 19 circle")
    if xlim is not None:
        axes.set_xlim(xlim)
    axes.set_ylim(ylim if ylim is not None else (0.0, None))
    axes.set_title(title)
    axes.grid(True, lw=0.3)
    # below the axes: inside, the legend covered a branch of the locus
    axes.legend(loc="upper center", bbox_to_anchor=(0.5, -0.1), ncol=2, fontsize=8)
    figure.tight_layout()
    figure.savefig(Path(path), dpi=120)
    plt.close(figure)


def _inside(point: complex, xlim, ylim) -> bool:
    """Whether point lies within the axes' limits (None: unlimited on that axis)."""
    return all(limits is None or limits[0] <= value <= limits[1]
               for value, limits in ((point.real, xlim), (point.imag, ylim)))


def figure_6(path) -> None:
    """Fig. 6: light tool, zero imaginary part 50 (below |Z_P|) and 120 (above), poles at the crossings."""
    curves = []
    for zero, style in [(complex(-20, 50), "-"), (complex(-20, 120), ":")]:
        gains = tuple(c.gain for c in stability_crossings(LIGHT_TOOL, zero))
        curves.append(LocusCurve(f"z = {zero.real:g}+{zero.imag:g}i, crossings m1 K_L = "
                                 + ", ".join(f"{LIGHT_TOOL.m1 * g:.1f}" for g in gains),
                                 LIGHT_TOOL, zero, gains, style))
    plot_root_locus(curves, path, title="Fig. 6: m1 = 0.2, m2 = 0.05, k = 400, b = 0.4",
                    xlim=(-80, 40), ylim=(0, 140))


def figure_7(path) -> None:
    """Fig. 7: heavy tool with frequency errors of 0 and +/-20 %, poles at each K_Lmin.

    Drawn with z = -20+120i, the zero that reproduces the printed gains (the caption says -20+50i
    and K_L = 5.834, a gain of none of the loci: rows pid.sec31.fig7_caption.*).
    """
    zero = complex(-20, 120)
    curves = []
    for pct, style in [(0.0, "-"), (20.0, "-."), (-20.0, ":")]:
        plant = actual_plant(HEAVY_TOOL, pct)
        gain = min_stable_gain(plant, zero)
        curves.append(LocusCurve(f"omega_a = {1 + pct / 100:g} omega_n, m1 K_Lmin = {plant.m1 * gain:.2f}",
                                 plant, zero, (gain,), style))
    plot_root_locus(curves, path,
                    title="Fig. 7 as we read it: m1 = 0.05, m2 = 0.2, z = -20+120i\n(the caption "
                          f"prints z = -20+50i, poles at K_L = {FIG7_CAPTION_KL:g}, "
                          f"M_r = {FIG7_CAPTION_MASS_RATIO:.1f})",
                    xlim=(-60, 30), ylim=(0, 140))


def figure_11(path) -> None:
    """Fig. 11: benchmark locus, the eq. 19 circles, P_C1..P_C3 and the poles at the design gain.

    The real axis is drawn to the leftmost closed-loop pole at that gain, so all five show
    (the upper half plane holds one of each conjugate pair)."""
    design = benchmark_design()
    low, high = closeness_band(BENCHMARK, BENCHMARK_GAMMA_PCT)
    leftmost = float(closed_loop_poles(BENCHMARK, BENCHMARK_ZERO, design.kl).real.min())
    plot_root_locus([LocusCurve(f"z = -0.4+0.4i, poles at K_L = {design.kl:.3f} (3 of 5: the upper half)", BENCHMARK,
                                BENCHMARK_ZERO, (design.kl,))],
                    path, circles=(low, high), title="Fig. 11: benchmark, m1 = m2 = k = 1, b = 0",
                    xlim=(min(-1.6, 1.1 * leftmost), 0.4), ylim=(-0.05, 1.6),
                    points=[(f"P_C{i}", c.pole) for i, c in enumerate(design.crossings, start=1)])
