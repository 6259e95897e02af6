"""The two-mass-spring plant of paper 000 (Fig. 3, eqs. 17-23, Table 1).

Two carts on a line: wall -k1/c1- m1 -k2/c2- m2 -k3/c3- wall; the motor pushes m1 through a
pinion and rack with force F = M u (u: driver input voltage in V). State x = [x1, v1, x2, v2]
(m, m/s), input u (V), output x1 (m).

The parameter dict used across the project (SI units)::

    {"m1": kg, "m2": kg, "k1": N/m (wall-m1), "k2": N/m (m1-m2), "k3": N/m (m2-wall),
     "c1": N s/m (m1-wall), "c2": N s/m (m1-m2), "c3": N s/m (m2-wall), "M": N/V}

Notes on the printed equations:

- Eq. 21's B is garbled in the text (five rows: 0, M, M/m1, 0, 0). Eqs. 17 and F = M v fix it
  as B = [0, M/m1, 0, 0]^T.
- Eq. 22 prints the discrete plant not in the physical coordinates but in controllable
  companion form: Phi_p's first row holds minus the coefficients of det(zI - Phi_p) and
  Psi_p = [1, 0, 0, 0]^T (eq. 23); the numerator (C_p) is not printed. Only the characteristic
  polynomial can therefore be compared with ours.
"""
from __future__ import annotations

import math

import control as ct
import numpy as np

PARAMETER_NAMES = ("m1", "m2", "k1", "k2", "k3", "c1", "c2", "c3", "M")

#: Table 1 as printed (SI units), no viscous friction (the text: C1 = C2 = 0).
TABLE1 = {"m1": 2.5, "m2": 2.3449, "k1": 196.0, "k2": 196.0, "k3": 784.0,
          "c1": 0.0, "c2": 0.0, "c3": 0.0, "M": 5.59}

#: Eq. 22: the printed discrete plant matrix (T = 1 ms), a companion form.
PRINTED_PHI_P = np.array([[3.9992, -5.9984, 3.9992, -1.0],
                          [1.0, 0.0, 0.0, 0.0],
                          [0.0, 1.0, 0.0, 0.0],
                          [0.0, 0.0, 1.0, 0.0]])
#: Eq. 23: the printed discrete input matrix.
PRINTED_PSI_P = np.array([[1.0], [0.0], [0.0], [0.0]])


def check_params(params: dict) -> None:
    """Raise ValueError unless ``params`` is a complete, physical plant parameter dict.

    Masses and M must be finite and > 0; springs and dampers finite and >= 0.
    """
    missing = [name for name in PARAMETER_NAMES if name not in params]
    unknown = [name for name in params if name not in PARAMETER_NAMES]
    if missing or unknown:
        raise ValueError(f"plant parameters: missing {missing}, unknown {unknown}; "
                         f"expected exactly {list(PARAMETER_NAMES)}")
    for name in PARAMETER_NAMES:
        value = params[name]
        positive = name in ("m1", "m2", "M")
        if not (isinstance(value, (int, float, np.floating)) and math.isfinite(value)
                and (value > 0 if positive else value >= 0)):
            allowed = "> 0" if positive else ">= 0"
            raise ValueError(f"plant parameter {name}={value!r}: must be a finite number {allowed}")


def continuous_plant(params: dict) -> ct.StateSpace:
    """The continuous plant of eqs. 17-21 with the three dampers.

    m1 x1'' = -k1 x1 - k2 (x1 - x2) - c1 v1 - c2 (v1 - v2) + M u
    m2 x2'' = -k3 x2 - k2 (x2 - x1) - c3 v2 - c2 (v2 - v1)

    Returns a StateSpace with states x1, v1, x2, v2 (m, m/s), input u (V), output x1 (m).
    """
    check_params(params)
    m1, m2 = params["m1"], params["m2"]
    k1, k2, k3 = params["k1"], params["k2"], params["k3"]
    c1, c2, c3 = params["c1"], params["c2"], params["c3"]
    A = np.array([[0.0, 1.0, 0.0, 0.0],
                  [-(k1 + k2) / m1, -(c1 + c2) / m1, k2 / m1, c2 / m1],
                  [0.0, 0.0, 0.0, 1.0],
                  [k2 / m2, c2 / m2, -(k2 + k3) / m2, -(c2 + c3) / m2]])
    B = np.array([[0.0], [params["M"] / m1], [0.0], [0.0]])
    C = np.array([[1.0, 0.0, 0.0, 0.0]])
    return ct.ss(A, B, C, 0.0, states=["x1", "v1", "x2", "v2"], inputs=["u"], outputs=["x1"],
                 name="two_mass")


def discrete_plant(params: dict, dt: float = 1e-3) -> ct.StateSpace:
    """The plant discretised with a zero-order hold on u at sampling time ``dt`` (s, > 0).

    Same states, input and output as ``continuous_plant``; exact for piecewise-constant u.
    """
    if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0):
        raise ValueError(f"dt={dt!r}: the sampling time must be a finite number > 0 (s)")
    return ct.c2d(continuous_plant(params), dt, method="zoh")


def characteristic_polynomial(sys) -> np.ndarray:
    """Coefficients of det(sI - A) (or det(zI - A)), highest power first, leading 1.

    sys: a StateSpace, or a 2-D square array taken as A.
    """
    A = np.asarray(sys.A if isinstance(sys, ct.StateSpace) else sys, dtype=float)
    if A.ndim != 2 or A.shape[0] != A.shape[1]:
        raise ValueError(f"characteristic_polynomial: A must be square, got shape {A.shape}")
    return np.real(np.poly(A))


#: det(zI - Phi_p) of eq. 22: [1, -3.9992, 5.9984, -3.9992, 1].
PRINTED_CHARPOLY = characteristic_polynomial(PRINTED_PHI_P)
