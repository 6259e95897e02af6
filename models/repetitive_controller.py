"""RepetitiveController: the discrete repetitive controller of paper 000 (Fig. 2, eqs. 14-16).

    e = r - y,   w = z^-N v,   f = e + w,   v = q f + C2 e,   u = C1 e + w

with C1 = b0 + b1 z^-1 (a discrete PD), q = g z^-1 / (1 - p z^-1) (a first-order low-pass) and a
constant C2. u(k) depends on r(k) and y(k) through b0 (direct feedthrough); the delay line of N
samples, the filter state and the last error advance in doStep, whose step must be the sample
time the coefficients and N are meant for. With the repetitive path off, u = C1 e: plain PD
feedback for comparison.
"""
from __future__ import annotations

import numpy as np

from fmu_glue import SAMPLE_TIME, ServoSlave, State, Var, check_step


class RepetitiveLaw:
    """The controller's state and difference equations, one sample per ``advance``.

    b0, b1: C1 coefficients (V/m); gain, pole: q = gain z^-1 / (1 - pole z^-1); c2: C2 (V/m);
    period: N, the delay in samples; repetitive: False removes w (u = C1 e).
    """

    def __init__(self, b0, b1, gain, pole, c2, period, repetitive=True):
        self.b0, self.b1, self.gain, self.pole, self.c2 = b0, b1, gain, pole, c2
        self.repetitive = repetitive
        self.delay_line = np.zeros(period)  # v(k-N) ... v(k-1), a ring buffer
        self.head = 0                        # index of v(k-N)
        self.filter_output = 0.0             # (q f)(k), known one sample ahead: q is strictly proper
        self.last_error = 0.0

    def delayed(self):
        """w(k) = v(k - N), zero in the first period."""
        return self.delay_line[self.head] if self.repetitive else 0.0

    def output(self, error):
        """u(k) from e(k) and the state (V)."""
        return self.b0 * error + self.b1 * self.last_error + self.delayed()

    def advance(self, error):
        """Move from sample k to k+1 given e(k)."""
        w = self.delayed()
        v = self.filter_output + self.c2 * error
        self.filter_output = self.pole * self.filter_output + self.gain * (error + w)
        self.delay_line[self.head] = v
        self.head = (self.head + 1) % len(self.delay_line)
        self.last_error = error


class RepetitiveController(ServoSlave):
    description = "Discrete repetitive controller with low-pass q and compensators C1, C2 (paper 000)"
    variables = (
        Var("r", "input", 0.0, "m", "Reference position"),
        Var("y", "input", 0.0, "m", "Measured position x1"),
        Var("u", "output", 0.0, "V", "Control voltage u = C1 e + w", depends_on=("r", "y")),
        Var("e", "output", 0.0, "m", "Tracking error r - y", depends_on=("r", "y")),
        Var("c1_b0", "parameter", 75637.5, "V/m", "C1 coefficient of z^0"),
        Var("c1_b1", "parameter", -75000.0, "V/m", "C1 coefficient of z^-1"),
        Var("q_gain", "parameter", 0.01559, "1", "Low-pass q numerator coefficient of z^-1"),
        Var("q_pole", "parameter", 0.9844, "1", "Low-pass q pole (stable: |pole| < 1)", -1.0, 1.0),
        Var("c2", "parameter", 1000.0, "V/m", "Compensator C2"),
        Var("N", "parameter", 2000, "", "Period of the reference in samples", 1, 10_000_000),
        Var("repetitive", "parameter", True, "", "Repetitive path on (off: plain C1 feedback)"),
        SAMPLE_TIME,
    )
    state = (
        State("delay_line", "N", path="_law.delay_line", description="v(k-N) ... v(k-1), a ring buffer (V)"),
        State("head", path="_law.head", index_of="delay_line", description="Index of v(k-N)"),
        State("filter_output", path="_law.filter_output", description="(q f)(k), one sample ahead (V)"),
        State("last_error", path="_law.last_error", description="e(k-1) (m)"),
    )

    def prepare(self):
        self._law = RepetitiveLaw(self.c1_b0, self.c1_b1, self.q_gain, self.q_pole, self.c2,
                                  self.N, self.repetitive)

    def _get_e(self):
        return self.r - self.y

    def _get_u(self):
        return self._law.output(self._get_e())

    def step(self, current_time, step_size):
        check_step(step_size, self.sample_time)
        self._law.advance(self._get_e())
