"""Kharitonov's theorem for real interval polynomials (Ackermann et al. 1993, ch. 4).

p(s) = q_0 + q_1 s + ... + q_n s^n with every q_i in [q_i^-, q_i^+] (and q_n^- > 0) is Hurwitz
for every choice of the coefficients if and only if the four Kharitonov polynomials are. Their
bounds repeat with period four in the power of s:

    K1: (-, -, +, +)   K2: (+, +, -, -)   K3: (+, -, -, +)   K4: (-, +, +, -)

for q_0, q_1, q_2, q_3, then again for q_4 ... Paper 002 (eq. 14) names them by the bounds taken
for its two highest free coefficients (alpha_9, alpha_8) of a degree-10 polynomial: P++ = K2,
P-- = K1, P+- = K4, P-+ = K3. (Its printed lists pair alpha_8 and alpha_0 with opposite bounds
in P++ and P--, and alpha_8 with alpha_7 inconsistently in P+- and P-+; indices 8 and 0 are
congruent mod 4 and always share a bound, so the printed patterns are typos; these are the
theorem's polynomials.)
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

_PATTERNS = {"K1": (0, 0, 1, 1), "K2": (1, 1, 0, 0), "K3": (1, 0, 0, 1), "K4": (0, 1, 1, 0)}


@dataclass(frozen=True)
class KharitonovResult:
    """lower, upper: coefficient bounds, ascending powers, shape (n + 1,).
    polynomials: name -> ascending coefficients (n + 1,); roots: name -> complex roots (n,);
    max_real_part: name -> largest root real part; robustly_stable: all four Hurwitz."""

    lower: np.ndarray
    upper: np.ndarray
    polynomials: dict
    roots: dict
    max_real_part: dict
    robustly_stable: bool

    @property
    def worst_real_part(self) -> float:
        """Largest root real part over the four polynomials (< 0: robustly stable)."""
        return max(self.max_real_part.values())


def kharitonov_polynomials(lower, upper) -> dict[str, np.ndarray]:
    """The four Kharitonov polynomials of an interval polynomial, ascending coefficients.

    lower, upper: shape (n + 1,), ascending powers, lower <= upper elementwise.
    """
    lower = np.asarray(lower, dtype=float)
    upper = np.asarray(upper, dtype=float)
    if lower.shape != upper.shape or lower.ndim != 1 or lower.size < 2:
        raise ValueError("lower and upper must be 1-D arrays of the same length >= 2, got "
                         f"shapes {lower.shape} and {upper.shape}")
    if np.any(lower > upper):
        raise ValueError("lower must be <= upper for every coefficient")
    powers = np.arange(lower.size)
    return {name: np.where(np.array(pattern)[powers % 4] == 1, upper, lower)
            for name, pattern in _PATTERNS.items()}


def kharitonov_test(lower, upper) -> KharitonovResult:
    """Roots of the four Kharitonov polynomials and the robust-stability verdict.

    The verdict requires a positive leading coefficient over its whole interval (degree
    invariance) and every root of every polynomial in the open left half plane.
    """
    polys = kharitonov_polynomials(lower, upper)
    roots = {name: np.roots(p[::-1]) for name, p in polys.items()}
    max_real = {name: float(np.max(r.real)) for name, r in roots.items()}
    stable = bool(np.asarray(lower)[-1] > 0 and all(v < 0 for v in max_real.values()))
    return KharitonovResult(lower=np.asarray(lower, dtype=float),
                            upper=np.asarray(upper, dtype=float), polynomials=polys,
                            roots=roots, max_real_part=max_real, robustly_stable=stable)


#: the paper's names (bounds of alpha_9, alpha_8) for the degree-10 polynomial of eq. 14
PAPER_NAMES = {"K2": "P++", "K1": "P--", "K4": "P+-", "K3": "P-+"}


#: Eq. 14 as printed: which bound (1 upper, 0 lower) each polynomial takes at the powers it
#: shows, alpha_9, alpha_8, alpha_7 and alpha_0 ("..." hides alpha_6 ... alpha_1).
PRINTED_EQ14 = {"P++": {9: 1, 8: 1, 7: 0, 0: 0}, "P--": {9: 0, 8: 0, 7: 1, 0: 1},
                "P+-": {9: 1, 8: 0, 7: 1, 0: 0}, "P-+": {9: 0, 8: 1, 7: 0, 0: 1}}
#: the footnote of eq. 14: alpha_i^+ = max alpha_i(q), alpha_i^- = min alpha_i(q), i = 1 ~ 9
PRINTED_BOUND_INDICES = tuple(range(1, 10))
#: the degree of eq. 12's characteristic polynomial (its s^10 coefficient is 1)
EQ12_DEGREE = 10


def theorem_bounds(degree: int = EQ12_DEGREE) -> dict[str, np.ndarray]:
    """The bound (1 upper, 0 lower) each Kharitonov polynomial takes at every power 0 ... degree,
    by the paper's names: the theorem's polynomials built from symbolic bounds 0 and 1."""
    polynomials = kharitonov_polynomials(np.zeros(degree + 1), np.ones(degree + 1))
    return {PAPER_NAMES[name]: polynomial.astype(int) for name, polynomial in polynomials.items()}


def printed_eq14_deviations() -> dict[str, list[int]]:
    """The powers at which each polynomial of eq. 14 as printed takes the other bound than
    the theorem's polynomial of the same name."""
    theorem = theorem_bounds()
    return {name: [power for power, bound in printed.items() if theorem[name][power] != bound]
            for name, printed in PRINTED_EQ14.items()}


def printed_eq14_polynomials(lower, upper) -> dict[str, np.ndarray]:
    """Eq. 14 taken as printed, by the paper's names, ascending coefficients: the theorem's
    polynomials with the printed bounds put in at alpha_9, alpha_8, alpha_7 and alpha_0 (the
    powers "..." hides keep the theorem's bounds)."""
    lower, upper = np.asarray(lower, dtype=float), np.asarray(upper, dtype=float)
    polynomials = {}
    for name, pattern in theorem_bounds(lower.size - 1).items():
        pattern = pattern.copy()
        for power, bound in PRINTED_EQ14[name].items():
            pattern[power] = bound
        polynomials[name] = np.where(pattern == 1, upper, lower)
    return polynomials
