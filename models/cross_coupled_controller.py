"""CrossCoupledController: two axis PIDs and a cross-coupling PID on the contour error (paper 002).

Fig. 3 and eqs. 1-9 of Bae and Chung, with e_x = x_c - x_p, e_y = y_c - y_p (mm):

    eps = -C_x e_x + C_y e_y                           estimated contour error
    u_x = P_x(e_x) - C_x C_c(eps),   u_y = P_y(e_y) + C_y C_c(eps)

    P_x,y(s) = Kp + Ki/s + Kd s/(tau_d s + 1)  (eq. 6),   C_c(s) the same with Kpc, Kic, Kdc (eq. 7)

and the coupling gains chosen by the path the reference is on:

    line   (eq. 8):  C_x = sin(theta),              C_y = cos(theta)             eps = eq. 1
    circle (eq. 9):  C_x = sin(theta) - e_x/(2R),   C_y = cos(theta) + e_y/(2R)  eps = eq. 5

theta is the angle between the X axis and the path at the commanded point (the direction of a
line segment; the tangent of a counter-clockwise circle, on which eq. 3 puts the commanded point
at (x0 + R sin(theta), y0 - R cos(theta))).

How C_c enters each axis is read from eq. 11: a_0 = n_x {K_ix + K_ic (1 - cos^2 theta)} / ... and
b_0 = -n_x K_ic sin(theta) cos(theta) / ... say that the x axis acts on
K_ix e_x + K_ic (sin^2 e_x - sin cos e_y) = K_ix e_x - sin(theta) K_ic eps, and e_0 = n_y (K_iy +
K_ic cos^2 theta) / ..., f_0 = -n_y K_ic sin cos / ... that the y axis acts on K_iy e_y + cos(theta)
K_ic eps: minus C_x on x, plus C_y on y (the same as adding the signed gains -sin, cos).

Besides the estimate eps the FMU gives eps_exact: eq. 1 on a line (exact: the signed distance to
the line through the commanded point) and eq. 2 on a circle (the distance to the circle of centre
(x0, y0) minus R); eq. 5 is its approximation for R >> |e|.

Discretisation: as PIDController, backward Euler (s -> (1 - z^-1)/h) for the three PIDs at the
sample time h (the shared pid_law module); see pid_controller.py for why.
"""
from __future__ import annotations

import math

from fmu_glue import SAMPLE_TIME, ServoSlave, State, Var, check_step, experiment
from pid_law import PIDLaw

LINE, CIRCLE = 0, 1  # path_type codes sent by ContourReference


def path_code(path_type):
    """The path code LINE or CIRCLE of a path_type value; anything else is refused."""
    if path_type in (LINE, CIRCLE):
        return int(path_type)
    raise ValueError(f"path_type = {path_type:g} is not a path code; allowed: "
                     f"{LINE} (line), {CIRCLE} (circle)")


def coupling_gains(path_type, theta, e_x, e_y, radius):
    """C_x, C_y (V/V) of eq. 8 (path_type LINE) or eq. 9 (CIRCLE); theta in rad, e and radius in mm."""
    if path_code(path_type) == LINE:
        return math.sin(theta), math.cos(theta)
    if not radius > 0:
        raise ValueError(f"R = {radius:g} mm on a circular path; allowed: (0, inf] mm")
    return math.sin(theta) - e_x / (2 * radius), math.cos(theta) + e_y / (2 * radius)


def linear_contour_error(e_x, e_y, theta):
    """Eq. 1: eps = -e_x sin(theta) + e_y cos(theta) (mm), positive right of the direction of travel."""
    return -e_x * math.sin(theta) + e_y * math.cos(theta)


def circular_contour_error(e_x, e_y, theta, radius):
    """Eq. 5: eps_c = -e_x (sin(theta) - e_x/2R) + e_y (cos(theta) + e_y/2R) (mm), for R >> |e|."""
    return -e_x * (math.sin(theta) - e_x / (2 * radius)) + e_y * (math.cos(theta) + e_y / (2 * radius))


def exact_circular_contour_error(x_p, y_p, x_0, y_0, radius):
    """Eq. 2: distance of the actual position from the centre minus R (mm), positive outside."""
    return math.hypot(x_p - x_0, y_p - y_0) - radius


class CrossCoupledLaw:
    """The controller of Fig. 3: axis PIDs ``px``, ``py`` and the cross-coupling PID ``pc``."""

    def __init__(self, px: PIDLaw, py: PIDLaw, pc: PIDLaw):
        self.px, self.py, self.pc = px, py, pc

    def outputs(self, e_x, e_y, c_x, c_y):
        """(u_x, u_y, eps) at sample k from the axis errors and coupling gains; no state change."""
        eps = -c_x * e_x + c_y * e_y
        u_c = self.pc.output(eps)
        return self.px.output(e_x) - c_x * u_c, self.py.output(e_y) + c_y * u_c, eps

    def advance(self, e_x, e_y, c_x, c_y):
        """Move from sample k to k+1."""
        self.px.advance(e_x)
        self.py.advance(e_y)
        self.pc.advance(-c_x * e_x + c_y * e_y)


_PATH = ("xc", "yc", "xp", "yp", "path_type", "theta", "R")


class CrossCoupledController(ServoSlave):
    description = ("Cross-coupled contour controller: axis PIDs (eq. 6), coupling PID (eq. 7) with "
                   "the gains of eq. 8 (line) or eq. 9 (circle), backward Euler (paper 002)")
    default_experiment = experiment(stop_time=0.1)
    variables = (
        Var("xc", "input", 1.0, "mm",
            "Commanded x position (start value 1 mm: alone, the FMU shows its step response)"),
        Var("yc", "input", 0.0, "mm", "Commanded y position"),
        Var("xp", "input", 0.0, "mm", "Actual x position"),
        Var("yp", "input", 0.0, "mm", "Actual y position"),
        Var("path_type", "input", 0.0, "1", "Path the command is on: 0 line (eq. 8), 1 circle (eq. 9)",
            0.0, 1.0),
        Var("theta", "input", math.pi / 4, "rad",
            "Angle between the X axis and the path (segment direction, or circle tangent)"),
        Var("R", "input", 50.0, "mm", "Radius of the circular path (used when path_type = 1)"),
        Var("xc0", "input", 0.0, "mm", "x of the circle centre (for eps_exact, path_type = 1)"),
        Var("yc0", "input", 50.0, "mm", "y of the circle centre (for eps_exact, path_type = 1)"),
        Var("ux", "output", 0.0, "V", "x axis command P_x(e_x) - C_x C_c(eps)", depends_on=_PATH),
        Var("uy", "output", 0.0, "V", "y axis command P_y(e_y) + C_y C_c(eps)", depends_on=_PATH),
        Var("eps", "output", 0.0, "mm", "Estimated contour error fed to C_c (eq. 1 or eq. 5)",
            depends_on=_PATH),
        Var("eps_exact", "output", 0.0, "mm", "Contour error by eq. 1 (line) or eq. 2 (circle)",
            depends_on=_PATH + ("xc0", "yc0")),
        Var("ex", "output", 0.0, "mm", "x tracking error xc - xp", depends_on=("xc", "xp")),
        Var("ey", "output", 0.0, "mm", "y tracking error yc - yp", depends_on=("yc", "yp")),
        Var("Kpx", "parameter", 135.43, "V/mm", "x axis proportional gain (Table 3, optimal)"),
        Var("Kix", "parameter", 0.09222, "V/(mm.s)", "x axis integral gain (Table 3, optimal)"),
        Var("Kdx", "parameter", 0.14559, "V.s/mm", "x axis derivative gain (Table 3, optimal)"),
        Var("tau_dx", "parameter", 0.01, "s", "x axis derivative filter time constant", 0.0),
        Var("Kpy", "parameter", 135.21, "V/mm", "y axis proportional gain (Table 3, optimal)"),
        Var("Kiy", "parameter", 0.32086, "V/(mm.s)", "y axis integral gain (Table 3, optimal)"),
        Var("Kdy", "parameter", 0.07940, "V.s/mm", "y axis derivative gain (Table 3, optimal)"),
        Var("tau_dy", "parameter", 0.01, "s", "y axis derivative filter time constant", 0.0),
        Var("Kpc", "parameter", 82.77675, "V/mm", "Cross-coupling proportional gain (Table 3, optimal)"),
        Var("Kic", "parameter", 0.00051, "V/(mm.s)", "Cross-coupling integral gain (Table 3, optimal)"),
        Var("Kdc", "parameter", 0.5106, "V.s/mm", "Cross-coupling derivative gain (Table 3, optimal)"),
        Var("tau_dc", "parameter", 0.01, "s", "Cross-coupling derivative filter time constant", 0.0),
        SAMPLE_TIME,
    )
    state = tuple(State(f"{axis}_law", 3, path=f"_law.p{axis}.state",
                        description=f"[I, D, e] of the {what} law's last sample")
                  for axis, what in (("x", "x axis"), ("y", "y axis"), ("c", "cross-coupling")))

    def prepare(self):
        h = self.sample_time
        self._law = CrossCoupledLaw(PIDLaw(self.Kpx, self.Kix, self.Kdx, self.tau_dx, h),
                                    PIDLaw(self.Kpy, self.Kiy, self.Kdy, self.tau_dy, h),
                                    PIDLaw(self.Kpc, self.Kic, self.Kdc, self.tau_dc, h))

    def _errors_and_gains(self):
        e_x, e_y = self.xc - self.xp, self.yc - self.yp
        return (e_x, e_y, *coupling_gains(self.path_type, self.theta, e_x, e_y, self.R))

    def _get_ux(self):
        return self._law.outputs(*self._errors_and_gains())[0]

    def _get_uy(self):
        return self._law.outputs(*self._errors_and_gains())[1]

    def _get_eps(self):
        e_x, e_y, _, _ = self._errors_and_gains()
        if path_code(self.path_type) == CIRCLE:
            return circular_contour_error(e_x, e_y, self.theta, self.R)
        return linear_contour_error(e_x, e_y, self.theta)

    # Every output is refused where the law is (the C twin computes its outputs together).
    def _get_eps_exact(self):
        self._errors_and_gains()
        if path_code(self.path_type) == CIRCLE:
            return exact_circular_contour_error(self.xp, self.yp, self.xc0, self.yc0, self.R)
        return linear_contour_error(self.xc - self.xp, self.yc - self.yp, self.theta)

    def _get_ex(self):
        return self._errors_and_gains()[0]

    def _get_ey(self):
        return self._errors_and_gains()[1]

    def step(self, current_time, step_size):
        check_step(step_size, self.sample_time)
        self._law.advance(*self._errors_and_gains())
