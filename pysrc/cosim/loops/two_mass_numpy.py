"""The papers' closed loops written directly in numpy, without FMUs: the reference the FMU
co-simulation must equal sample for sample, and the baseline of the benchmarks."""
from __future__ import annotations

import numpy as np
from scipy.linalg import expm


def repetitive_loop(steps: int, h: float = 1e-3, m1=2.5, m2=2.3449, k1=196.0, k2=196.0, k3=784.0,
                    M=5.59, b0=75637.5, b1=-75000.0, g=0.01559, p=0.9844, c2=1000.0, N=2000,
                    period=2.0) -> tuple[np.ndarray, np.ndarray]:
    """Paper 000's repetitive loop on the undamped plant; returns x1 (m) and u (V) at t_0 ... t_steps.

    ZOH plant from the matrix exponential of the augmented system; controller difference
    equations e = r - y, w = v(k-N), u = b0 e + b1 e(k-1) + w, v = (q f)(k) + c2 e, f = e + w.
    """
    A = np.array([[0, 1, 0, 0], [-(k1 + k2) / m1, 0, k2 / m1, 0],
                  [0, 0, 0, 1], [k2 / m2, 0, -(k2 + k3) / m2, 0]])
    augmented = np.zeros((5, 5))
    augmented[:4, :4], augmented[1, 4] = A, M / m1
    Phi = expm(augmented * h)
    Ad, Bd = Phi[:4, :4], Phi[:4, 4]
    x = np.zeros(4)
    v = np.zeros(steps + 1 + N)      # v[k + N] holds v(k); v(k) = 0 for k < 0
    qf, e_prev = 0.0, 0.0            # (q f)(k) and e(k-1)
    y, u = np.zeros(steps + 1), np.zeros(steps + 1)
    w0 = 2 * np.pi / period
    for k in range(steps + 1):
        t = k * h
        r = np.sin(w0 * t) + 0.4 * (np.sin(2 * w0 * t) + np.cos(2 * w0 * t))
        e = r - x[0]
        w = v[k]
        u[k] = b0 * e + b1 * e_prev + w
        y[k] = x[0]
        v[k + N] = qf + c2 * e
        qf = p * qf + g * (e + w)
        e_prev = e
        x = Ad @ x + Bd * u[k]
    return y, u
