"""ShapedReference: the shaped force profile of paper 001 (eqs. 10-11) and the references it implies.

At initialisation the FMU designs the ramped-sinusoid force of eq. 10 whose coefficients minimise
the index of eq. 11 (a linear least-squares problem, ``shaped_input.shaped_input``): energy
removed at n frequencies over omega_0 (1 -/+ gamma/100), weight rho, scaled to the peak force
F_peak, with the move time T_f that makes the force, integrated twice over the moving mass, travel
x_f. With ``shaped`` false it gives instead the time-optimal bang-bang force of the same peak force
and travel (T_f = 2 sqrt(x_f m / F_peak)), the unshaped rival.

Outputs, from t = 0 (the start of the move): F_ref (N), the force profile, which paper 001 feeds
forward (u_target of its Fig. 13); r (m), the position reference, F_ref integrated twice over the
mass (x_f after the move); v_ref (m/s), its velocity; move_time (s), T_f.

The paper gives neither the alpha_i of eq. 10 nor the number of terms; the choices (alpha_i = 2 x_i,
tan x_i = x_i, so that the force and the velocity are exactly zero at both ends of the move; 10
terms; rho = 100) and their effect are described in ``shaped_input``.
"""
from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

from fmu_glue import COMMUNICATION_STEP, ServoSlave, State, Var, experiment
from shaped_input import DEFAULT_RHO, DEFAULT_TERMS, bang_bang_input, shaped_input

_BLOCK = 1000  # samples of the profile evaluated at once


class ProfileLookahead:
    """Force, velocity and position of a profile on a grid origin + spacing k, k < 1000.

    Why: evaluating the profile one sample at a time costs about 70 us of numpy overhead per
    step, twice what the rest of a closed loop costs; a block of the grid costs about 1 us per
    sample. A time within 1e-9 spacing of a grid point gets that point's values (hosts that step
    to start + n h pass times that differ in the last bits, and the bang-bang force jumps on the
    grid); a step to a time off the grid, or of another spacing, starts a new grid there.
    ``origin`` and ``spacing`` are the saved state; the block follows from them.
    """

    def __init__(self, profile, origin: float, spacing: float):
        self._profile = profile
        self.origin, self.spacing = origin, spacing
        self._block = None  # (origin, spacing, values) of the block evaluated last

    def _index(self, time: float):
        ratio = (time - self.origin) / self.spacing if self.spacing > 0.0 else math.nan
        if not -1.0 < ratio < _BLOCK:
            return None
        index = round(ratio)
        point = self.origin + self.spacing * index
        return index if 0 <= index < _BLOCK and abs(point - time) <= 1e-9 * self.spacing else None

    def follow(self, time: float, step: float) -> None:
        """The grid of a step to time (s) of this spacing (s)."""
        if abs(step - self.spacing) > 1e-9 * step or self._index(time) is None:
            self.origin, self.spacing = time, step

    def at(self, time: float) -> list[float]:
        """[F_ref (N), v_ref (m/s), r (m)] at time (s), or at its grid point."""
        index = self._index(time)
        if index is None:
            return self._evaluate(np.array([time]))[0]
        if self._block is None or self._block[:2] != (self.origin, self.spacing):
            self._block = (self.origin, self.spacing, self._evaluate(self.origin + self.spacing * np.arange(_BLOCK)))
        return self._block[2][index]

    def _evaluate(self, times):
        profile = self._profile
        return np.column_stack([profile.force(times), profile.velocity(times), profile.position(times)]).tolist()


@lru_cache(maxsize=16)
def design_profile(shaped, omega_0, gamma, n, n_terms, rho, x_f, F_peak, mass):
    """The shaped profile (eqs. 10-11) or the bang-bang one; arguments as the FMU's parameters.

    Cached because the design takes most of a second and every instance of one process runs in
    the same interpreter: runs that differ only in the plant or the controller reuse it.
    """
    if shaped:
        return shaped_input(omega_0, gamma, n, x_f, F_peak, mass, n_terms=n_terms, rho=rho)
    return bang_bang_input(x_f, F_peak, mass)


class ShapedReference(ServoSlave):
    description = ("Shaped force profile of Meckl & Seering (paper 001, eqs. 10-11) or bang-bang, "
                   "with its position and velocity references")
    default_experiment = experiment(stop_time=60.0)
    variables = (
        Var("F_ref", "output", 0.0, "N", "Reference force profile (the feedforward u_target)"),
        Var("r", "output", 0.0, "m", "Position reference: F_ref integrated twice over the mass"),
        Var("v_ref", "output", 0.0, "m/s", "Velocity reference: F_ref integrated once over the mass"),
        Var("move_time", "discrete_output", 0.0, "s",
            "Move time T_f that follows from F_peak and x_f (constant after initialisation)"),
        Var("shaped", "parameter", True, "",
            "true: shaped profile of eqs. 10-11; false: bang-bang of the same peak force and travel"),
        Var("omega_0", "parameter", 1.0, "rad/s", "Centre of the band emptied of energy",
            0.0, 1e4, exclusive_minimum=True),
        Var("gamma", "parameter", 10.0, "%", "Half-width of the band in % of omega_0, in (0, 100)",
            0.0, 100.0, exclusive_minimum=True, exclusive_maximum=True),
        Var("n", "parameter", 11, "", "Number of frequencies of eq. 11 spread evenly over the band",
            1, 100),
        Var("n_terms", "parameter", DEFAULT_TERMS, "", "Number L of ramped-sinusoid terms of eq. 10",
            1, 20),
        Var("rho", "parameter", DEFAULT_RHO, "1",
            "Weight of the band energy against time optimality in eq. 11", 0.0, 1e6),
        Var("x_f", "parameter", 10.0, "m", "Travel of the move", 0.0, exclusive_minimum=True),
        Var("F_peak", "parameter", 0.05, "N", "Peak force of the profile (F_max of the benchmark)",
            0.0, exclusive_minimum=True),
        Var("mass", "parameter", 2.0, "kg", "Moving mass, m1 + m2 for the two-mass plant",
            0.0, exclusive_minimum=True),
    )

    state = (State("grid_origin", path="_lookahead.origin", description="Time of the grid's first point (s)"),
             State("grid_spacing", path="_lookahead.spacing", description="Spacing of the grid (s)"))

    def prepare(self):
        profile = design_profile(bool(self.shaped), float(self.omega_0), float(self.gamma), int(self.n),
                                 int(self.n_terms), float(self.rho), float(self.x_f),
                                 float(self.F_peak), float(self.mass))
        self.move_time = float(profile.move_time)
        self._lookahead = ProfileLookahead(profile, self._start_time, COMMUNICATION_STEP)

    def publish(self, time):
        self.F_ref, self.v_ref, self.r = self._lookahead.at(time)

    def step(self, current_time, step_size):
        self._lookahead.follow(current_time + step_size, step_size)
