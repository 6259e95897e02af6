"""The backward-Euler PID law shared by PIDController and CrossCoupledController, with the
sample-time parameter both declare.

Packed, identical, into both FMUs (a shared helper module, like fmu_glue); pid_controller.py says
why backward Euler.
"""
from __future__ import annotations

from fmu_glue import Var

SAMPLE_TIME = Var("sample_time", "parameter", 0.001, "s",
                  "Step the law is discretised at; must equal the communication step",
                  0.0, exclusive_minimum=True)


class PIDLaw:
    """The PID's state and backward-Euler difference equations, one sample per ``advance``.

    kp (V/mm), ki (V/(mm s)), kd (V s/mm), tau (s, >= 0): the gains of eq. 6; h: sample time (s).
    The initial state is zero (e_(-1) = 0).
    """

    def __init__(self, kp, ki, kd, tau, h):
        self.kp, self.ki, self.kd, self.tau, self.h = kp, ki, kd, tau, h
        self.integral = 0.0     # I_(k-1), s * mm
        self.derivative = 0.0   # D_(k-1), V
        self.last_error = 0.0   # e_(k-1), mm

    def _derivative(self, error):
        return (self.tau * self.derivative + self.kd * (error - self.last_error)) / (self.tau + self.h)

    def output(self, error):
        """The PID term at sample k from e_k and the state (V); no state change."""
        return self.kp * error + self.ki * (self.integral + self.h * error) + self._derivative(error)

    def advance(self, error):
        """Move from sample k to k+1 given e_k."""
        self.derivative = self._derivative(error)
        self.integral += self.h * error
        self.last_error = error


def check_step(step_size, sample_time):
    """Refuse a communication step other than the sample time the law is discretised at."""
    if abs(step_size - sample_time) > 1e-9 * sample_time:
        raise ValueError(f"communication step {step_size:g} s differs from sample_time = "
                         f"{sample_time:g} s, the step the controller is discretised at; "
                         "set sample_time to the communication step")
