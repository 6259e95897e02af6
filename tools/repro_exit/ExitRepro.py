"""Smallest FMU that shows pythonfmu 0.7.0's exit-time heap corruption.

Any pythonfmu FMU does it (valgrind shows the invalid access for an FMU that
imports nothing); importing scipy and calling it while initialising only
makes the heap busy enough for glibc to notice and abort more often.
"""
import numpy as np
from scipy.linalg import expm
from pythonfmu import Fmi2Causality, Fmi2Slave, Real


class ExitRepro(Fmi2Slave):
    """x' = -x + u, stepped exactly with expm."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.u = 1.0
        self.x = 0.0
        self.register_variable(Real("u", causality=Fmi2Causality.input))
        self.register_variable(Real("x", causality=Fmi2Causality.output))
        self._step = None

    def exit_initialization_mode(self):
        self._step = expm(np.array([[-1.0, 1.0], [0.0, 0.0]]) * 1e-3)

    def do_step(self, current_time, step_size):
        self.x = float(self._step[0] @ np.array([self.x, self.u]))
        return True
