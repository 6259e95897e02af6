"""PeriodicReference: the repetitive reference of paper 000, eq. 27.

    r(t) = A [sin(w t) + 0.4 (sin(2 w t) + cos(2 w t))],   w = 2 pi / L
"""
from __future__ import annotations

import math

from fmu_glue import ServoSlave, Var, experiment


def periodic_reference(t, period, amplitude=1.0):
    """r (m) at time t (s) for the period L (s) of eq. 27."""
    w = 2.0 * math.pi / period
    return amplitude * (math.sin(w * t) + 0.4 * (math.sin(2 * w * t) + math.cos(2 * w * t)))


class PeriodicReference(ServoSlave):
    description = "Periodic reference r = sin(wt) + 0.4 (sin 2wt + cos 2wt), w = 2 pi / L (eq. 27)"
    variables = (
        Var("r", "output", 0.4, "m", "Reference position at the current time"),
        Var("L", "parameter", 2.0, "s", "Period of the reference", 0.0, exclusive_minimum=True),
        Var("amplitude", "parameter", 1.0, "m", "Scale of the whole pattern"),
    )

    default_experiment = experiment(stop_time=4.0)
    def publish(self, time):
        self.r = periodic_reference(time, self.L, self.amplitude)

    def step(self, current_time, step_size):
        """A function of time: nothing to advance."""
