"""Paper 002's contouring loop written directly in numpy, without FMUs: the baseline the FMU
co-simulation of ``loops.contour.ccc_loop`` on the polygon is benchmarked against, and must equal
sample for sample.

    commanded point on the R-circle's N-gon at the feedrate -> cross-coupled controller (eqs. 6-8,
    backward Euler) -> two axes n/(s + m) with their integrals (exact zero-order hold)
"""
from __future__ import annotations

from typing import Mapping

import numpy as np
from scipy.linalg import expm

#: Table 3's optimal gains (the CrossCoupledController FMU's start values)
PAPER_OPTIMAL_GAINS = {"Kpx": 135.43, "Kix": 0.09222, "Kdx": 0.14559, "tau_dx": 0.01,
                       "Kpy": 135.21, "Kiy": 0.32086, "Kdy": 0.07940, "tau_dy": 0.01,
                       "Kpc": 82.77675, "Kic": 0.00051, "Kdc": 0.5106, "tau_dc": 0.01}


def polygon_command(time: np.ndarray, radius: float = 50.0, sides: int = 1024,
                    feedrate: float = 3.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The commanded point on the counter-clockwise N-gon inscribed in the circle of centre
    (0, R) through the origin, moving at ``feedrate`` (m/min) from t = 0 and stopping after one lap.

    time: shape (n,), s; radius in mm. Returns x_c, y_c (mm) and theta, the direction of the
    current side (rad, [0, 2 pi)), each of shape (n,).
    """
    angles = 2.0 * np.pi * np.arange(sides + 1) / sides
    vertices = np.column_stack([radius * np.sin(angles), radius - radius * np.cos(angles)])
    vertices[-1] = vertices[0]
    steps = np.diff(vertices, axis=0)
    lengths = np.hypot(steps[:, 0], steps[:, 1])
    starts = np.concatenate([[0.0], np.cumsum(lengths)])
    s = np.clip(feedrate * 1000.0 / 60.0 * np.asarray(time, dtype=float), 0.0, starts[-1])
    side = np.minimum(np.searchsorted(starts, s, side="right") - 1, sides - 1)
    point = vertices[side] + (s - starts[side])[:, None] * (steps / lengths[:, None])[side]
    theta = np.mod(np.arctan2(steps[:, 1], steps[:, 0]), 2.0 * np.pi)[side]
    return point[:, 0], point[:, 1], theta


def _axis_step(n: float, m: float, h: float) -> tuple[np.ndarray, np.ndarray]:
    augmented = np.zeros((3, 3))
    augmented[0, 1], augmented[1, 1], augmented[1, 2] = 1.0, -m, n
    exponential = expm(augmented * h)
    return exponential[:2, :2], exponential[:2, 2]


def ccc_polygon_loop(steps: int, h: float = 1e-3, gains: Mapping[str, float] | None = None,
                     x_axis: tuple[float, float] = (613.4, 701.0),
                     y_axis: tuple[float, float] = (488.3, 534.5), radius: float = 50.0,
                     sides: int = 1024, feedrate: float = 3.0) -> tuple[np.ndarray, np.ndarray]:
    """The cross-coupled loop on the polygon; returns x_p, y_p (mm) at t_0 ... t_steps.

    gains: the twelve CCC gains by name (over PAPER_OPTIMAL_GAINS); x_axis, y_axis: (n, m) of
    G_m = n/(s + m). Per sample: e = command - position; eps = -sin(theta) e_x + cos(theta) e_y;
    u_x = P_x(e_x) - sin(theta) C_c(eps), u_y = P_y(e_y) + cos(theta) C_c(eps) with every PID
    I_k = I_(k-1) + h e_k, D_k = (tau D_(k-1) + Kd (e_k - e_(k-1))) / (tau + h),
    u = Kp e_k + Ki I_k + D_k; then both axes step over h with u held.
    """
    g = {**PAPER_OPTIMAL_GAINS, **(gains or {})}
    pids = [(g[f"Kp{a}"], g[f"Ki{a}"], g[f"Kd{a}"], g[f"tau_d{a}"]) for a in ("x", "y", "c")]
    xc, yc, theta = polygon_command(h * np.arange(steps + 1), radius, sides, feedrate)
    sin_theta, cos_theta = np.sin(theta), np.cos(theta)
    (Ax, Bx), (Ay, By) = _axis_step(*x_axis, h), _axis_step(*y_axis, h)
    state_x, state_y = np.zeros(2), np.zeros(2)
    integral, derivative, last = [0.0] * 3, [0.0] * 3, [0.0] * 3
    xp, yp = np.zeros(steps + 1), np.zeros(steps + 1)
    for k in range(steps + 1):
        xp[k], yp[k] = state_x[0], state_y[0]
        e_x, e_y = xc[k] - xp[k], yc[k] - yp[k]
        errors = (e_x, e_y, -sin_theta[k] * e_x + cos_theta[k] * e_y)
        u = [0.0] * 3
        for i, ((kp, ki, kd, tau), e) in enumerate(zip(pids, errors)):
            derivative[i] = (tau * derivative[i] + kd * (e - last[i])) / (tau + h)
            integral[i] += h * e
            last[i] = e
            u[i] = kp * e + ki * integral[i] + derivative[i]
        state_x = Ax @ state_x + Bx * (u[0] - sin_theta[k] * u[2])
        state_y = Ay @ state_y + By * (u[1] + cos_theta[k] * u[2])
    return xp, yp
