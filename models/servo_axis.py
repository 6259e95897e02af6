"""ServoAxis: one axis of the x-y table of paper 002 (Bae, Chung), eq. 10.

    V(s) / U(s) = G_m(s) = n / (s + m),   p = integral of v

u: command voltage of the velocity-controlled drive (V); v: table velocity (mm/s); p: table
position (mm). The paper identifies G_m with positions in mm: x axis m = 701 1/s, n = 613.4,
y axis m = 534.5, n = 488.3, so the static gain n / m is 0.875 (mm/s)/V for x and 0.914 for y.

State [p, v]. The step is exact for an input held over it (zero-order hold): the matrix
exponential of the augmented system [[A, B], [0, 0]] h, recomputed whenever the step changes.
"""
from __future__ import annotations

import numpy as np
from scipy.linalg import expm

from fmu_glue import ServoSlave, State, Var, experiment


def axis_matrices(n, m):
    """Continuous model d/dt [p, v] = A [p, v] + B u of eq. 10 with its integral.

    n: gain (mm/s^2 per V), m: pole (1/s). Returns A (2x2) and B (2,).
    """
    return np.array([[0.0, 1.0], [0.0, -m]]), np.array([0.0, n])


def axis_step_matrices(n, m, h):
    """Exact zero-order-hold step over h (s): [p, v]+ = Ad [p, v] + Bd u; Ad (2x2), Bd (2,)."""
    A, B = axis_matrices(n, m)
    augmented = np.zeros((3, 3))
    augmented[:2, :2] = A
    augmented[:2, 2] = B
    exponential = expm(augmented * h)
    return exponential[:2, :2], exponential[:2, 2]


class ServoAxis(ServoSlave):
    description = "One x-y table axis G_m(s) = n/(s + m), voltage to velocity, exact ZOH step (paper 002)"
    default_experiment = experiment(stop_time=0.05)
    variables = (
        Var("u", "input", 1.0, "V",
            "Drive command voltage (start value 1 V: alone, the axis runs up to n/m mm/s)"),
        Var("p", "output", 0.0, "mm", "Table position"),
        Var("v", "output", 0.0, "mm/s", "Table velocity"),
        Var("n", "parameter", 613.4, "mm/(s2.V)", "Gain of G_m = n/(s + m) (x axis of the paper)",
            0.0, exclusive_minimum=True),
        Var("m", "parameter", 701.0, "1/s", "Pole of G_m = n/(s + m) (x axis of the paper)", 0.0),
    )
    state = (State("x", 2, description="[p, v] (mm, mm/s)"),)

    def prepare(self):
        self._step_size = None
        self._x = np.zeros(2)

    def publish(self, time):
        self.p, self.v = self._x.tolist()

    def step(self, current_time, step_size):
        if step_size != self._step_size:
            self._Ad, self._Bd = axis_step_matrices(self.n, self.m, step_size)
            self._step_size = step_size
        self._x = self._Ad @ self._x + self._Bd * self.u
