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
