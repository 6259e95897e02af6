"""Shaped reference force of Meckl & Seering (paper 001, eqs. 10-11) and its bang-bang rival.

The shaped force is a sum of ramped sinusoids (eq. 10)

    F(t) = sum_i (B_i / alpha_i^2) [alpha_i (1/2 - tau) + sin(alpha_i tau) - alpha_i/2 cos(alpha_i tau)],
    tau = t / T_f,

whose coefficients B_i minimise the index of eq. 11: the squared distance to the time-optimal
bang-bang force (+1 then -1, normalised time) plus rho times the spectral energy
(w_k T_f)^2 |Gamma(w_k T_f)|^2 at n frequencies spread evenly over omega_0 (1 -/+ gamma/100)
(the paper writes omega_0 -/+ gamma/100, the same for its omega_0 = 1; the band is read as
relative, as the dimensionless axis of its Fig. 5 is).
The index is quadratic in B, so the coefficients are a linear least-squares solution. The force is
then scaled to the peak force F_peak, and the move time T_f is the one for which the scaled
force, integrated twice over the moving mass, travels x_f.

The paper gives neither alpha_i nor the number of terms. Here alpha_i = 2 x_i with x_i the i-th
positive root of tan x = x: then every term is odd about T_f / 2 and it and its slope vanish at
t = 0 and t = T_f, so the force and the velocity are exactly zero at both ends of the move, for
any coefficients.

Only numpy and scipy are imported: this module is packed into the reference FMU.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from scipy import linalg, optimize

# The largest design initialisation finishes for in about 30 ms in C (100 frequencies, 20 terms),
# and past which the least-squares problem of eq. 11 is too ill-conditioned for the twins to agree.
_MAX_TERMS = 20
_MAX_FREQUENCIES = 100
_MAX_RHO = 1e6
_MAX_OMEGA = 1e4  # rad/s

# The paper gives neither; with the benchmark (omega_0 = 1, gamma = 10 %, n = 11, x_f = 10,
# F_peak = 0.05, m = 2) these take 50.5 s (bang-bang: 40 s) and leave at most 0.2 % of the
# bang-bang spectrum in the band. A larger rho deepens the notch and lengthens the move
# (rho = 1: 48.3 s, 1.2 %; rho = 1e4: 55.6 s, 0.01 %); more terms bring the force closer to
# bang-bang (shorter move) at the price of ripple (20 terms: 48.3 s).
DEFAULT_TERMS = 10
DEFAULT_RHO = 100.0


def _check_positive(name: str, value: float) -> float:
    value = float(value)
    if not (np.isfinite(value) and value > 0.0):
        raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
    return value


def _check_count(name: str, value: int, upper: int) -> int:
    whole = isinstance(value, (int, np.integer)) or (isinstance(value, float) and value.is_integer())
    if isinstance(value, bool) or not whole or not 1 <= int(value) <= upper:
        raise ValueError(f"{name} must be an integer in [1, {upper}], got {value!r}")
    return int(value)


def _check_gamma(gamma_pct: float) -> float:
    gamma_pct = float(gamma_pct)
    if not (np.isfinite(gamma_pct) and 0.0 < gamma_pct < 100.0):
        raise ValueError(f"gamma_pct must lie in (0, 100) %, got {gamma_pct!r}")
    return gamma_pct


def _check_rho(rho: float) -> float:
    rho = float(rho)
    if not (np.isfinite(rho) and 0.0 <= rho <= _MAX_RHO):
        raise ValueError(f"rho must be a finite number in [0, {_MAX_RHO:g}], got {rho!r}")
    return rho


def ramp_sine_alphas(n_terms: int) -> np.ndarray:
    """alpha_i = 2 x_i, x_i the i-th positive root of tan x = x, for i = 1..n_terms.

    These are the alpha_i for which each term of eq. 10 is zero, with zero slope and zero
    integral, at tau = 0 and tau = 1. Shape (n_terms,), dimensionless.
    """
    n_terms = _check_count("n_terms", n_terms, _MAX_TERMS)
    # x_i lies in (i pi, i pi + pi/2), where sin x - x cos x changes sign exactly once.
    roots = [optimize.brentq(lambda x: np.sin(x) - x * np.cos(x), i * np.pi, i * np.pi + np.pi / 2,
                             xtol=1e-14) for i in range(1, n_terms + 1)]
    return 2.0 * np.asarray(roots)


def _terms(alphas: np.ndarray, tau: np.ndarray, order: int) -> np.ndarray:
    """The eq. 10 terms (order 0) or their first or second integral from 0, shape tau.shape + alphas.shape."""
    a = alphas
    at = np.multiply.outer(tau, a)
    t = tau[..., None]
    if order == 0:
        body = a * (0.5 - t) + np.sin(at) - 0.5 * a * np.cos(at)
    elif order == 1:
        body = a * (0.5 * t - 0.5 * t ** 2) + (1.0 - np.cos(at)) / a - 0.5 * np.sin(at)
    else:
        body = (a * (t ** 2 / 4.0 - t ** 3 / 6.0) + t / a - np.sin(at) / a ** 2
                + (np.cos(at) - 1.0) / (2.0 * a))
    return body / a ** 2


@lru_cache(maxsize=8)
def _half_interval_nodes(count: int) -> tuple[np.ndarray, np.ndarray]:
    """Gauss-Legendre nodes and weights, count on each of [0, 1/2] and [1/2, 1] (the bang-bang
    target jumps at 1/2). Cached: leggauss costs count^3, and a design asks for one count."""
    x, w = np.polynomial.legendre.leggauss(count)
    half_x, half_w = 0.25 * (x + 1.0), 0.25 * w
    return np.concatenate([half_x, half_x + 0.5]), np.concatenate([half_w, half_w])


def _fit_node_count(alphas: np.ndarray) -> int:
    """Nodes enough that the fit's oscillatory integrands (up to alpha_L rad per unit tau) stay exact."""
    return 64 + int(np.ceil(alphas[-1]))


def _sinc(y: np.ndarray) -> np.ndarray:
    """sin(y) / y, 1 at 0."""
    safe = np.where(y == 0.0, 1.0, y)
    return np.where(y == 0.0, 1.0, np.sin(safe) / safe)


def _cubic_sinc(y: np.ndarray) -> np.ndarray:
    """(sin y - y cos y) / y^3, by its series below |y| = 0.1, where the difference cancels."""
    small = np.abs(y) < 0.1
    y2 = y * y
    series = 1.0 / 3.0 - y2 / 30.0 + y2 * y2 / 840.0 - y2 * y2 * y2 / 45360.0
    safe = np.where(small, 1.0, y)
    return np.where(small, series, (np.sin(safe) - safe * np.cos(safe)) / safe ** 3)


def _exp_moments(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """int_0^1 exp(-j x tau) dtau and int_0^1 tau exp(-j x tau) dtau, written about tau = 1/2 so
    that neither cancels near x = 0."""
    y = 0.5 * x
    phase = np.exp(-1j * y)
    return phase * _sinc(y), phase * (0.5 * _sinc(y) - 0.5j * y * _cubic_sinc(y))


def _term_transforms(alphas: np.ndarray, big_omega: np.ndarray) -> np.ndarray:
    """Gamma_i(Omega) = int_0^1 term_i(tau) exp(-j Omega tau) dtau, shape big_omega.shape + alphas.shape.

    In closed form from the moments of exp(-j x tau) (sin and cos as exponentials at Omega -/+
    alpha_i), so the cost does not grow with Omega: a quadrature would need nodes in proportion
    to it (and lost accuracy there: 3e-11 relative at Omega = 300, 2e-10 here at 2000).
    """
    omega = np.asarray(big_omega, dtype=float)[..., None]
    a = alphas
    zeroth, first = _exp_moments(omega)
    below, _ = _exp_moments(omega - a)
    above, _ = _exp_moments(omega + a)
    sine, cosine = -0.5j * (below - above), 0.5 * (below + above)
    return (a * (0.5 * zeroth - first) + sine - 0.5 * a * cosine) / a ** 2


def shape_coefficients(alphas: np.ndarray, big_omegas: np.ndarray, rho: float) -> np.ndarray:
    """Coefficients B_i minimising eq. 11 in normalised time, by linear least squares.

    alphas: shape (L,), from ramp_sine_alphas. big_omegas: dimensionless frequencies w_k T_f,
    shape (n,). rho: weight of the spectral term, >= 0. Returns B, shape (L,), for the force
    normalised to the bang-bang amplitude 1.
    """
    rho = _check_rho(rho)
    big_omegas = np.asarray(big_omegas, dtype=float)
    tau, w = _half_interval_nodes(_fit_node_count(alphas))
    sqrt_w = np.sqrt(w)[:, None]
    fit_rows = sqrt_w * _terms(alphas, tau, 0)
    fit_target = np.sqrt(w) * np.where(tau < 0.5, 1.0, -1.0)
    spectral = np.sqrt(rho) * big_omegas[:, None] * _term_transforms(alphas, big_omegas)
    matrix = np.vstack([fit_rows, spectral.real, spectral.imag])
    target = np.concatenate([fit_target, np.zeros(2 * big_omegas.size)])
    coefficients, *_ = linalg.lstsq(matrix, target)
    return coefficients


def _peak_abs(alphas: np.ndarray, coefficients: np.ndarray) -> float:
    """max over tau in [0, 1] of |sum B_i term_i(tau)|: dense grid, then a bounded local refinement."""
    grid = np.linspace(0.0, 1.0, 20 * alphas.size + 401)
    values = np.abs(_terms(alphas, grid, 0) @ coefficients)
    i = int(np.argmax(values))
    lo, hi = grid[max(i - 1, 0)], grid[min(i + 1, grid.size - 1)]
    result = optimize.minimize_scalar(
        lambda t: -abs(float(_terms(alphas, np.array([t]), 0)[0] @ coefficients)),
        bounds=(lo, hi), method="bounded", options={"xatol": 1e-12})
    return max(float(values[i]), -float(result.fun))


def _as_time(t):
    t = np.asarray(t, dtype=float)
    if not np.all(np.isfinite(t)):
        raise ValueError("t must be finite")
    return t


@dataclass(frozen=True, eq=False)
class ShapedInput:
    """A shaped force profile (eq. 10) scaled to its peak force and travel.

    alphas: eq. 10 alpha_i, shape (L,). coefficients: B_i scaled so that the force in N is
    sum_i coefficients_i term_i(t / move_time). move_time: T_f in s. mass: moving mass in kg.
    travel: x_f in m. peak_force: F_peak in N. band: the n suppressed frequencies in rad/s.
    rho: eq. 11 weight.
    """

    alphas: np.ndarray
    coefficients: np.ndarray
    move_time: float
    mass: float
    travel: float
    peak_force: float
    band: np.ndarray
    rho: float

    def _series(self, t, order: int, scale: float) -> np.ndarray:
        t = _as_time(t)
        tau = np.clip(t / self.move_time, 0.0, 1.0)
        return scale * (_terms(self.alphas, tau, order) @ self.coefficients)

    def force(self, t):
        """F_ref(t) in N (the feedforward), zero outside [0, move_time]; t scalar or array in s."""
        t = _as_time(t)
        inside = (t >= 0.0) & (t <= self.move_time)
        return np.where(inside, self._series(t, 0, 1.0), 0.0)

    def velocity(self, t):
        """Reference velocity in m/s: the force integrated once over the mass; 0 outside the move."""
        t = _as_time(t)
        inside = (t >= 0.0) & (t < self.move_time)
        return np.where(inside, self._series(t, 1, self.move_time / self.mass), 0.0)

    def position(self, t):
        """Reference position r(t) in m: the force integrated twice over the mass; x_f after the move."""
        t = _as_time(t)
        series = self._series(t, 2, self.move_time ** 2 / self.mass)
        return np.where(t >= self.move_time, self.travel, np.where(t >= 0.0, series, 0.0))

    def force_spectrum(self, omega):
        """|F(j omega)| in N s, the magnitude of the Fourier transform of the force; omega in rad/s."""
        omega = np.asarray(omega, dtype=float)
        transforms = _term_transforms(self.alphas, omega * self.move_time)
        return np.abs(self.move_time * (transforms @ self.coefficients))


@dataclass(frozen=True)
class BangBangInput:
    """The time-optimal force of the same peak force and travel: +F_peak, then -F_peak.

    move_time = 2 sqrt(x_f m / F_peak) in s.
    """

    move_time: float
    mass: float
    travel: float
    peak_force: float

    def force(self, t):
        """Force in N, zero outside [0, move_time)."""
        t = _as_time(t)
        half = 0.5 * self.move_time
        return np.where((t >= 0.0) & (t < half), self.peak_force,
                        np.where((t >= half) & (t < self.move_time), -self.peak_force, 0.0))

    def velocity(self, t):
        """Velocity in m/s: a triangle of peak F_peak T_f / (2 m)."""
        t = np.clip(_as_time(t), 0.0, self.move_time)
        half = 0.5 * self.move_time
        return self.peak_force / self.mass * np.where(t < half, t, self.move_time - t)

    def position(self, t):
        """Position in m, x_f after the move."""
        t = np.clip(_as_time(t), 0.0, self.move_time)
        half = 0.5 * self.move_time
        accel = self.peak_force / self.mass
        late = self.travel - 0.5 * accel * (self.move_time - t) ** 2
        return np.where(t < half, 0.5 * accel * t ** 2, late)

    def force_spectrum(self, omega):
        """|F(j omega)| = 4 F_peak sin^2(omega T_f / 4) / omega in N s; omega in rad/s."""
        quarter = 0.25 * self.move_time
        angle = np.asarray(omega, dtype=float) * quarter
        # Written with sinc so that omega = 0 gives the exact 0 (the force has zero mean).
        return 4.0 * self.peak_force * quarter * np.abs(np.sinc(angle / np.pi) * np.sin(angle))


def bang_bang_input(travel: float, peak_force: float, mass: float) -> BangBangInput:
    """Bang-bang force of peak_force (N) moving mass (kg) by travel (m) from rest to rest."""
    travel = _check_positive("travel", travel)
    peak_force = _check_positive("peak_force", peak_force)
    mass = _check_positive("mass", mass)
    return BangBangInput(move_time=2.0 * np.sqrt(travel * mass / peak_force), mass=mass,
                         travel=travel, peak_force=peak_force)


def suppressed_band(omega_0: float, gamma_pct: float, n_frequencies: int) -> np.ndarray:
    """The n frequencies of eq. 11, evenly spaced over omega_0 (1 -/+ gamma/100) inclusive, in rad/s."""
    omega_0 = _check_positive("omega_0", omega_0)
    if omega_0 > _MAX_OMEGA:
        raise ValueError(f"omega_0 must be at most {_MAX_OMEGA:g} rad/s, got {omega_0!r}")
    gamma_pct = _check_gamma(gamma_pct)
    n_frequencies = _check_count("n_frequencies", n_frequencies, _MAX_FREQUENCIES)
    if n_frequencies == 1:
        return np.array([omega_0])
    return omega_0 * (1.0 + gamma_pct / 100.0 * np.linspace(-1.0, 1.0, n_frequencies))


def shaped_input(omega_0: float, gamma_pct: float, n_frequencies: int, travel: float,
                 peak_force: float, mass: float, n_terms: int = DEFAULT_TERMS,
                 rho: float = DEFAULT_RHO) -> ShapedInput:
    """Design the eq. 10 force profile that minimises eq. 11, scaled to peak_force and travel.

    omega_0: centre of the suppressed band, rad/s, in (0, 1e4]. gamma_pct: band half-width in %
    of omega_0, in (0, 100). n_frequencies: n of eq. 11, in [1, 100]. travel: x_f in m (> 0).
    peak_force: F_peak in N (> 0). mass: moving mass in kg (> 0), m1 + m2 for the two-mass
    plant. n_terms: L of eq. 10, in [1, 20]. rho: eq. 11 weight, in [0, 1e6].

    The move time T_f enters eq. 11 through the dimensionless frequencies w_k T_f, so it is
    found as the shortest T_f at which the shaped, peak-scaled force travels x_f: a root of
    travel(T_f) - x_f bracketed from the bang-bang time upwards (no profile of the same peak
    force can be faster) and refined with brentq.
    """
    band = suppressed_band(omega_0, gamma_pct, n_frequencies)
    alphas = ramp_sine_alphas(n_terms)
    rho = _check_rho(rho)
    rival = bang_bang_input(travel, peak_force, mass)

    def normalised(move_time: float) -> tuple[np.ndarray, float]:
        """Peak-normalised coefficients and their travel factor int_0^1 (1 - tau) f(tau) dtau."""
        coefficients = shape_coefficients(alphas, band * move_time, rho)
        coefficients = coefficients / _peak_abs(alphas, coefficients)
        return coefficients, float(_terms(alphas, np.array([1.0]), 2)[0] @ coefficients)

    def travel_error(move_time: float) -> float:
        return peak_force * move_time ** 2 * normalised(move_time)[1] / mass - travel

    low = rival.move_time
    high = low
    for _ in range(200):
        high *= 1.05
        if travel_error(high) > 0.0:
            break
        low = high
    else:
        raise ValueError(f"no move time up to {high:.4g} s reaches travel {travel} m; "
                         f"rho = {rho} may be too large for n_terms = {n_terms}")
    move_time = optimize.brentq(travel_error, low, high, xtol=1e-12 * high, rtol=1e-13)
    coefficients, _ = normalised(move_time)
    return ShapedInput(alphas=alphas, coefficients=peak_force * coefficients, move_time=move_time,
                       mass=mass, travel=travel, peak_force=peak_force, band=band, rho=rho)
