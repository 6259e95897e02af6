"""LQController: full-state feedback with a reference prefilter, u = Nbar r - K x (paper 000)."""
from __future__ import annotations

from fmu_glue import ServoSlave, Var


def lq_law(r, state, gains, nbar):
    """u (V) from the reference r (m), the state [x1, v1, x2, v2] and K (4,), Nbar (V/m)."""
    return nbar * r - sum(k * x for k, x in zip(gains, state))


class LQController(ServoSlave):
    description = "State feedback u = Nbar r - K x; the paper's printed K and prefilter as defaults"
    variables = (
        Var("r", "input", 0.0, "m", "Reference position"),
        Var("x1", "input", 0.0, "m", "Position of mass 1"),
        Var("v1", "input", 0.0, "m/s", "Velocity of mass 1"),
        Var("x2", "input", 0.0, "m", "Position of mass 2"),
        Var("v2", "input", 0.0, "m/s", "Velocity of mass 2"),
        Var("u", "output", 0.0, "V", "Control voltage",
            depends_on=("r", "x1", "v1", "x2", "v2")),
        Var("e", "output", 0.0, "m", "Tracking error r - x1", depends_on=("r", "x1")),
        Var("K1", "tunable", 452.02, "V/m", "Gain on x1"),
        Var("K2", "tunable", 20.1076, "V.s/m", "Gain on v1"),
        Var("K3", "tunable", -240.8398, "V/m", "Gain on x2"),
        Var("K4", "tunable", 14.149, "V.s/m", "Gain on v2"),
        Var("Nbar", "tunable", 721.03, "V/m", "Reference prefilter gain"),
    )

    def _get_u(self):
        return lq_law(self.r, (self.x1, self.v1, self.x2, self.v2),
                      (self.K1, self.K2, self.K3, self.K4), self.Nbar)

    def _get_e(self):
        return self.r - self.x1

    def step(self, current_time, step_size):
        """A static law: nothing to advance."""
