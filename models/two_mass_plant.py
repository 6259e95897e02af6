"""TwoMassPlant: two masses between three springs and dampers, driven by a voltage (papers 000, 001).

    wall --k1,c1-- m1 --k2,c2-- m2 --k3,c3-- wall,    force on m1: F = M * u

State x = [x1, v1, x2, v2] (m, m/s). The step is exact for an input held over it (zero-order hold):
the matrix exponential of the augmented system [[A, B], [0, 0]] * h, recomputed whenever a
parameter or the step size changes. k1 = k3 = 0 gives the free rigid-body mode of paper 001.
"""
from __future__ import annotations

import numpy as np
from scipy.linalg import expm

from fmu_glue import ServoSlave, State, Var, experiment


def plant_matrices(m1, m2, k1, k2, k3, c1, c2, c3, M):
    """Continuous model dx/dt = A x + B u of eqs. 17-21 (paper 000) with dampers.

    Returns A (4x4, 1/s and 1/s^2) and B (4,, m/(s^2 V)) for the state [x1, v1, x2, v2].
    """
    A = np.array([[0.0, 1.0, 0.0, 0.0],
                  [-(k1 + k2) / m1, -(c1 + c2) / m1, k2 / m1, c2 / m1],
                  [0.0, 0.0, 0.0, 1.0],
                  [k2 / m2, c2 / m2, -(k2 + k3) / m2, -(c2 + c3) / m2]])
    B = np.array([0.0, M / m1, 0.0, 0.0])
    return A, B


def zoh_step_matrices(A, B, h):
    """Exact zero-order-hold discretisation over a step h (s): x+ = Ad x + Bd u."""
    n = A.shape[0]
    augmented = np.zeros((n + 1, n + 1))
    augmented[:n, :n] = A
    augmented[:n, n] = B
    exponential = expm(augmented * h)
    return exponential[:n, :n], exponential[:n, n]


def limit_input(u, enabled, u_max):
    """The motor driver's saturation: u clipped to +/- u_max (V) when enabled."""
    return float(np.clip(u, -u_max, u_max)) if enabled else u


class TwoMassPlant(ServoSlave):
    description = "Two-mass-spring plant with exact zero-order-hold step (Shin, An, Byun, Table 1)"
    default_experiment = experiment(stop_time=2.0)
    variables = (
        Var("u", "input", 0.0, "V", "Motor driver input voltage"),
        Var("x1", "output", 0.0, "m", "Position of mass 1 (the measured output)"),
        Var("v1", "output", 0.0, "m/s", "Velocity of mass 1"),
        Var("x2", "output", 0.0, "m", "Position of mass 2"),
        Var("v2", "output", 0.0, "m/s", "Velocity of mass 2"),
        Var("u_applied", "output", 0.0, "V", "Input voltage after the optional limit",
            depends_on=("u",)),
        Var("m1", "parameter", 2.5, "kg", "Mass 1 including the rack", 0.0, exclusive_minimum=True),
        Var("m2", "parameter", 2.3449, "kg", "Mass 2", 0.0, exclusive_minimum=True),
        Var("k1", "parameter", 196.0, "N/m", "Spring between the wall and mass 1", 0.0),
        Var("k2", "parameter", 196.0, "N/m", "Spring between mass 1 and mass 2", 0.0),
        Var("k3", "parameter", 784.0, "N/m", "Spring between mass 2 and the wall", 0.0),
        Var("c1", "parameter", 0.0, "N.s/m", "Damper between the wall and mass 1", 0.0),
        Var("c2", "parameter", 0.0, "N.s/m", "Damper between mass 1 and mass 2", 0.0),
        Var("c3", "parameter", 0.0, "N.s/m", "Damper between mass 2 and the wall", 0.0),
        Var("M", "parameter", 5.59, "N/V", "Force per input voltage of motor and driver"),
        Var("x1_start", "parameter", 0.0, "m", "Initial position of mass 1"),
        Var("x2_start", "parameter", 0.0, "m", "Initial position of mass 2"),
        Var("limit_enabled", "parameter", False, "", "Clip u to +/- u_max (off in the paper)"),
        Var("u_max", "parameter", 5.0, "V", "Motor driver input limit", 0.0, exclusive_minimum=True),
    )
    state = (State("x", 4, description="[x1, v1, x2, v2] (m, m/s)"),)

    def prepare(self):
        self._A, self._B = plant_matrices(self.m1, self.m2, self.k1, self.k2, self.k3,
                                          self.c1, self.c2, self.c3, self.M)
        self._step_size = None
        self._x = np.array([self.x1_start, 0.0, self.x2_start, 0.0])

    def publish(self, time):
        self.x1, self.v1, self.x2, self.v2 = self._x.tolist()

    def _get_u_applied(self):
        return limit_input(self.u, self.limit_enabled, self.u_max)

    def step(self, current_time, step_size):
        if step_size != self._step_size:
            self._Ad, self._Bd = zoh_step_matrices(self._A, self._B, step_size)
            self._step_size = step_size
        self._x = self._Ad @ self._x + self._Bd * self._get_u_applied()
