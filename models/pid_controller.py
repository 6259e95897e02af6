"""PIDController: a PID with filtered derivative and a feedforward input (papers 001 and 002).

    u = P(s) (r - y) + uff,   P(s) = Kp + Ki / s + Kd s / (tau s + 1)       (paper 002, eq. 6)

Discretisation at the sample time h (the communication step): backward Euler, s -> (1 - z^-1)/h,
on every term (python-control's ``c2d(..., method="backward_diff")`` of P(s)):

    I_k = I_(k-1) + h e_k
    D_k = (tau D_(k-1) + Kd (e_k - e_(k-1))) / (tau + h)
    u_k = Kp e_k + Ki I_k + D_k + uff_k

Why backward Euler: it maps the stable s half plane inside the unit circle for every tau >= 0.
The derivative filter's pole tau / (tau + h) lies in [0, 1), so the derivative never rings, and
tau = 0 (paper 001's unfiltered Kp + Kd s + Ki/s) is a plain backward difference. Tustin puts
that pole at (2 tau - h) / (2 tau + h): -1 for tau = 0 (an undamped oscillation at the Nyquist
frequency) and negative for tau < h/2; forward Euler is unstable for tau < h. Backward Euler
keeps a direct feedthrough Kp + Ki h + Kd / (tau + h), so u_k responds to e_k at the same
instant. Its price is a phase error of about w h / 2 on the I and D terms (4 deg at 150 rad/s,
the crossover of paper 002's axes at h = 1 ms); the P term, which dominates there, is exact.

The state (I, D, last error) advances in doStep; u and e are computed from the current inputs.

Units: declared as in paper 002 (positions in mm, voltage in V, gains in V/mm; the paper writes
V/V), where two instances are the uncoupled axis controllers. The law is linear, so any
consistent units work: paper 001 feeds positions in m and gets a force in N (the shaped force
as uff) with the same FMU; only the declared unit labels then differ.
"""
from __future__ import annotations

from fmu_glue import SAMPLE_TIME, ServoSlave, State, Var, check_step, experiment
from pid_law import PIDLaw


class PIDController(ServoSlave):
    description = ("PID with filtered derivative Kp + Ki/s + Kd s/(tau s + 1), backward Euler, "
                   "plus feedforward (paper 002 eq. 6; paper 001)")
    default_experiment = experiment(stop_time=0.1)
    variables = (
        Var("r", "input", 1.0, "mm",
            "Reference position (start value 1 mm: alone, the FMU shows its step response)"),
        Var("y", "input", 0.0, "mm", "Measured position"),
        Var("uff", "input", 0.0, "V", "Feedforward added to the PID output"),
        Var("u", "output", 0.0, "V", "Control output u = PID(r - y) + uff",
            depends_on=("r", "y", "uff")),
        Var("e", "output", 0.0, "mm", "Tracking error r - y", depends_on=("r", "y")),
        Var("Kp", "parameter", 140.0, "V/mm", "Proportional gain (paper 002 Table 3, x axis)"),
        Var("Ki", "parameter", 0.1, "V/(mm.s)", "Integral gain (paper 002 Table 3, x axis)"),
        Var("Kd", "parameter", 0.1, "V.s/mm", "Derivative gain (paper 002 Table 3, x axis)"),
        Var("tau", "parameter", 0.01, "s", "Derivative filter time constant (0: unfiltered)", 0.0),
        SAMPLE_TIME,
    )
    state = (State("law", 3, path="_law.state", description="[I, D, e] of the last sample (mm s, V, mm)"),)

    def prepare(self):
        self._law = PIDLaw(self.Kp, self.Ki, self.Kd, self.tau, self.sample_time)

    def _get_e(self):
        return self.r - self.y

    def _get_u(self):
        return self._law.output(self._get_e()) + self.uff

    def step(self, current_time, step_size):
        check_step(step_size, self.sample_time)
        self._law.advance(self._get_e())
