"""The backward-Euler PID law shared by PIDController and CrossCoupledController.

Packed, identical, into both FMUs (a shared helper module, like fmu_glue); pid_controller.py says
why backward Euler.
"""
from __future__ import annotations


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

    @property
    def state(self) -> list:
        """[I_(k-1), D_(k-1), e_(k-1)]: what a saved state keeps of the law."""
        return [self.integral, self.derivative, self.last_error]

    @state.setter
    def state(self, values) -> None:
        self.integral, self.derivative, self.last_error = values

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
