"""Paper 002's loop on whole paths in continuous time: the paper's model of the circle and corner.

The co-simulation samples every controller at 1 ms (backward Euler) and holds the axis inputs;
the paper's analysis (eq. 11) is continuous. This module runs the continuous loop of Fig. 3 on
a path made of straight segments traversed at the feedrate: the 1024-gon of assumption 1 and the
90 deg corner. On each segment the CCC uses eq. 8 with that segment's direction theta_k (the law
the CrossCoupledController FMU applies on the polygon), so between vertices the loop is linear
and time invariant with a command moving at constant velocity, and it is integrated exactly: one
matrix exponential of the loop augmented with the command's position and velocity.

States, in this order (mm, mm/s, mm s)::

    x_p, v_x, y_p, v_y,            the axes: p' = v, v' = -m v + n u (eq. 10)
    I_x, F_x, I_y, F_y, I_c, F_c   each PID's integral of its error and its derivative filter
                                   state, F' = (e - F) / tau, so Kd s / (tau s + 1) e = Kd (e - F) / tau
    x_c, y_c, vx_c, vy_c           the command and its velocity (constant on a segment)

Laws (eqs. 1, 6-8): e_x = x_c - x_p, e_y = y_c - y_p, eps = -e_x sin(theta) + e_y cos(theta);
u_x = P_x(e_x) - sin(theta) C_c(eps), u_y = P_y(e_y) + cos(theta) C_c(eps) (as eq. 11 prints).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .ccc import PLANT, CCCGains, XYPlant, expm_stack

#: output grid of the continuous runs (s): 10x finer than the co-simulation's step
SAMPLE_S = 1e-4
_N = 14  # states, see the module docstring
_XP, _VX, _YP, _VY, _IX, _FX, _IY, _FY, _IC, _FC, _XC, _YC, _VXC, _VYC = range(_N)


def loop_matrix(gains: CCCGains, theta: float, plant: XYPlant = PLANT) -> np.ndarray:
    """The augmented loop matrix (14 x 14, see the module docstring) for a segment of direction
    ``theta`` (rad, any value: the polygon goes all the way round)."""
    sin, cos = math.sin(theta), math.cos(theta)
    # errors as rows over the states: e_x, e_y, eps
    e_x, e_y = np.zeros(_N), np.zeros(_N)
    e_x[[_XC, _XP]] = 1.0, -1.0
    e_y[[_YC, _YP]] = 1.0, -1.0
    eps = -sin * e_x + cos * e_y

    def pid(error, kp, ki, kd, tau, integral, filtered):
        """The output row of Kp e + Ki I + Kd (e - F) / tau."""
        row = (kp + kd / tau) * error
        row[integral] += ki
        row[filtered] -= kd / tau
        return row

    coupling = pid(eps, gains.Kpc, gains.Kic, gains.Kdc, gains.tau_dc, _IC, _FC)
    u_x = pid(e_x, gains.Kpx, gains.Kix, gains.Kdx, gains.tau_dx, _IX, _FX) - sin * coupling
    u_y = pid(e_y, gains.Kpy, gains.Kiy, gains.Kdy, gains.tau_dy, _IY, _FY) + cos * coupling
    A = np.zeros((_N, _N))
    A[_XP, _VX] = A[_YP, _VY] = 1.0
    A[_VX] = plant.n_x * u_x
    A[_VX, _VX] -= plant.m_x
    A[_VY] = plant.n_y * u_y
    A[_VY, _VY] -= plant.m_y
    for integral, filtered, error, tau in ((_IX, _FX, e_x, gains.tau_dx), (_IY, _FY, e_y, gains.tau_dy),
                                           (_IC, _FC, eps, gains.tau_dc)):
        A[integral] = error
        A[filtered] = error / tau
        A[filtered, filtered] -= 1.0 / tau
    A[_XC, _VXC] = A[_YC, _VYC] = 1.0
    return A


@dataclass(frozen=True)
class Segment:
    """A straight piece of a path: from ``start`` (x, y in mm) in direction ``theta`` (rad) for
    ``duration`` s at ``speed`` mm/s (0: the command stands still at ``start``)."""

    start: tuple[float, float]
    theta: float
    duration: float
    speed: float


def polygon_segments(radius: float = 50.0, sides: int = 1024,
                     feedrate_m_per_min: float = 3.0) -> list[Segment]:
    """The circle of eq. 3 as a regular polygon (the ContourReference's path 1): counter-clockwise
    from (0, 0) around the centre (0, R), vertices on the circle, one lap."""
    speed = feedrate_m_per_min * 1000.0 / 60.0
    angles = 2 * np.pi * np.arange(sides + 1) / sides
    vertices = np.column_stack([radius * np.sin(angles), radius - radius * np.cos(angles)])
    steps = np.diff(vertices, axis=0)
    return [Segment((float(x), float(y)), math.atan2(dy, dx), math.hypot(dx, dy) / speed, speed)
            for (x, y), (dx, dy) in zip(vertices[:-1], steps)]


def corner_segments(leg: float = 20.0, feedrate_m_per_min: float = 3.0,
                    settle_s: float = 0.2) -> list[Segment]:
    """The 90 deg corner (the ContourReference's path 3): ``leg`` mm along +X, ``leg`` mm along
    +Y, then ``settle_s`` at rest at the end."""
    speed = feedrate_m_per_min * 1000.0 / 60.0
    return [Segment((0.0, 0.0), 0.0, leg / speed, speed),
            Segment((leg, 0.0), math.pi / 2, leg / speed, speed),
            Segment((leg, leg), math.pi / 2, settle_s, 0.0)]


@dataclass
class PathRun:
    """A continuous run on samples every SAMPLE_S: time (s), the command and the table (mm)."""

    time: np.ndarray
    xc: np.ndarray
    yc: np.ndarray
    xp: np.ndarray
    yp: np.ndarray


def run_path(gains: CCCGains, segments: list[Segment], plant: XYPlant = PLANT) -> PathRun:
    """The continuous loop from rest at the first segment's start, sampled every SAMPLE_S and
    at no other instant; exact at the samples (no integration error beyond rounding).

    An unstable gain set gives growing, possibly non-finite numbers (the caller judges them).
    """
    # Where each segment's samples fall depends on the durations alone: plan them first, so
    # that every matrix exponential of the path is computed in one stacked pass
    plans, exponents = [], []
    t, next_sample = 0.0, 0
    for segment in segments:
        A = loop_matrix(gains, segment.theta, plant)
        end = t + segment.duration
        first, count = next_sample, 0
        while (first + count) * SAMPLE_S <= end + 1e-12:
            count += 1
        last = (first + count - 1) * SAMPLE_S if count else t
        # to the first sample instant, whole sample steps, then from the last sample to the end
        exponents += [A * ((first * SAMPLE_S - t) if count else 0.0), A * SAMPLE_S, A * (end - last)]
        plans.append((segment, first, count))
        t, next_sample = end, first + count
    exponentials = expm_stack(np.array(exponents)).reshape(len(segments), 3, _N, _N)

    state = np.zeros(_N)
    state[_XC], state[_YC] = segments[0].start
    state[_XP], state[_YP] = segments[0].start
    samples = []
    with np.errstate(over="ignore", invalid="ignore"):
        for (segment, first, count), (to_first, step, to_end) in zip(plans, exponentials):
            # the command restarts exactly at the segment's start with its velocity
            state[_XC], state[_YC] = segment.start
            state[_VXC] = segment.speed * math.cos(segment.theta)
            state[_VYC] = segment.speed * math.sin(segment.theta)
            if count:
                trajectory = (to_first @ state)[None]
                # doubling: step^L applied to the first L samples gives the next L
                while len(trajectory) < count:
                    missing = count - len(trajectory)
                    trajectory = np.concatenate([trajectory, trajectory[:missing] @ step.T])
                    step = step @ step
                samples.append(trajectory)
                state = trajectory[-1]
            state = to_end @ state
    data = np.concatenate(samples)
    return PathRun(np.arange(len(data)) * SAMPLE_S, data[:, _XC], data[:, _YC], data[:, _XP],
                   data[:, _YP])
