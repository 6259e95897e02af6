"""ContourReference: the commanded contours of paper 002 (Bae, Chung) at a constant feedrate.

path (an Integer parameter):
    0  line     from the origin at ``angle`` (deg, [0, 90]) for ``length`` mm (the tuning move, 45 deg)
    1  polygon  the circle of radius ``radius`` as a regular polygon of ``sides`` sides (1024: the
                paper's assumption 1, which lets the CCC use the line gains of eq. 8)
    2  circle   the true circle (the CCC uses the variable gains of eq. 9)
    3  corner   ``length`` mm along +X, then ``length`` mm along +Y: a 90 deg corner (Fig. 9)

Circles run counter-clockwise from the origin around the centre (0, R), one lap: eq. 3 with
theta = 0 at the start, so the commanded point is (x0 + R sin(theta), y0 - R cos(theta)) with
theta the tangent angle. The polygon's vertices lie on that circle at theta_i = 2 pi i / N.

The commanded point moves along the path at the feedrate F (m/min; F * 1000/60 mm/s) from t = 0
(a velocity step: the paper states no acceleration profile) and stops at the end of the path.

Outputs: xc, yc (mm); path_type: 0 on straight segments (line, polygon sides, corner legs),
1 on the true circle; theta: the direction of the current segment or the circle's tangent at the
commanded point (rad, [0, 2 pi)); R, xc0, yc0: radius and centre of the circle on paths 1 and 2,
0 on the line and the corner.
"""
from __future__ import annotations

import bisect
import math

import numpy as np

from fmu_glue import ServoSlave, Var, experiment

LINE_PATH, POLYGON_PATH, CIRCLE_PATH, CORNER_PATH = 0, 1, 2, 3
LINE, CIRCLE = 0.0, 1.0  # path_type codes, as the CrossCoupledController reads them


def feed_speed(feedrate):
    """Path speed in mm/s of a feedrate in m/min."""
    return feedrate * 1000.0 / 60.0


def polygon_vertices(radius, sides, centre):
    """The sides + 1 vertices (mm, shape (sides + 1, 2)) of the regular polygon inscribed in the
    circle of eq. 3, counter-clockwise from (x0, y0 - R); the last vertex repeats the first."""
    angles = 2.0 * np.pi * np.arange(sides) / sides
    vertices = np.column_stack([centre[0] + radius * np.sin(angles),
                                centre[1] - radius * np.cos(angles)])
    return np.vstack([vertices, vertices[:1]])


class Polyline:
    """Straight segments through ``vertices`` (mm, shape (K + 1, 2)), by arc length."""

    path_type = LINE

    def __init__(self, vertices):
        vertices = np.asarray(vertices, dtype=float)
        steps = np.diff(vertices, axis=0)
        lengths = np.hypot(steps[:, 0], steps[:, 1])
        starts = np.concatenate([[0.0], np.cumsum(lengths)])
        self.length = float(starts[-1])
        # plain lists: ``at`` runs once per step, where numpy's per-call overhead would dominate
        self._vertices = vertices[:-1].tolist()
        self._directions = (steps / lengths[:, None]).tolist()
        self._angles = np.mod(np.arctan2(steps[:, 1], steps[:, 0]), 2.0 * np.pi).tolist()
        self._starts = starts[:-1].tolist()

    def at(self, s):
        """(x, y, theta) at arc length s (mm), clamped to the path; theta in rad."""
        s = min(max(s, 0.0), self.length)
        i = bisect.bisect_right(self._starts, s) - 1  # the segment s lies on; the last one at the end
        (x, y), (dx, dy), along = self._vertices[i], self._directions[i], s - self._starts[i]
        return x + along * dx, y + along * dy, self._angles[i]


class Circle:
    """One counter-clockwise lap of the circle of eq. 3 around ``centre`` (mm), by arc length."""

    path_type = CIRCLE

    def __init__(self, radius, centre):
        self.radius, self.centre = radius, centre
        self.length = 2.0 * math.pi * radius

    def at(self, s):
        """(x, y, theta) at arc length s (mm), clamped to one lap; theta, the tangent, in rad."""
        theta = min(max(s, 0.0), self.length) / self.radius
        return (self.centre[0] + self.radius * math.sin(theta),
                self.centre[1] - self.radius * math.cos(theta), math.fmod(theta, 2.0 * math.pi))


def contour_path(path, angle, length, radius, sides):
    """The path of code ``path`` (see the module docstring); angle in deg, lengths in mm."""
    centre = (0.0, radius)
    if path == LINE_PATH:
        direction = math.radians(angle)
        return Polyline([[0.0, 0.0], [length * math.cos(direction), length * math.sin(direction)]])
    if path == POLYGON_PATH:
        return Polyline(polygon_vertices(radius, sides, centre))
    if path == CIRCLE_PATH:
        return Circle(radius, centre)
    if path == CORNER_PATH:
        return Polyline([[0.0, 0.0], [length, 0.0], [length, length]])
    raise ValueError(f"path = {path} is not a path code; allowed: {LINE_PATH} (line), "
                     f"{POLYGON_PATH} (polygon), {CIRCLE_PATH} (circle), {CORNER_PATH} (corner)")


class ContourReference(ServoSlave):
    description = ("Contour commands of paper 002: line at an angle, circle as N-gon or true "
                   "circle, 90 deg corner, at a feedrate in m/min")
    default_experiment = experiment(stop_time=0.5)
    variables = (
        Var("xc", "output", 0.0, "mm", "Commanded x position"),
        Var("yc", "output", 0.0, "mm", "Commanded y position"),
        Var("path_type", "discrete_output", LINE, "1",
            "Path the command is on: 0 straight segment (eq. 8), 1 circle (eq. 9)"),
        Var("theta", "output", 0.0, "rad",
            "Angle between the X axis and the path: segment direction or circle tangent"),
        Var("R", "discrete_output", 0.0, "mm", "Radius of the circle (paths 1, 2; else 0)"),
        Var("xc0", "discrete_output", 0.0, "mm", "x of the circle centre (paths 1, 2; else 0)"),
        Var("yc0", "discrete_output", 0.0, "mm", "y of the circle centre (paths 1, 2; else 0)"),
        Var("path", "parameter", LINE_PATH, "",
            "Path: 0 line, 1 circle as polygon, 2 true circle, 3 90 deg corner", 0, 3),
        Var("feedrate", "parameter", 3.0, "m/min", "Speed along the path",
            0.0, exclusive_minimum=True),
        Var("angle", "parameter", 45.0, "deg", "Direction of the line (path 0)", 0.0, 90.0),
        Var("length", "parameter", 20.0, "mm", "Length of the line, and of each corner leg",
            0.0, exclusive_minimum=True),
        Var("radius", "parameter", 50.0, "mm", "Radius of the circle (paths 1, 2)",
            0.0, exclusive_minimum=True),
        Var("sides", "parameter", 1024, "", "Sides of the polygon (path 1); its vertices are kept in memory",
            3, 1_000_000),
    )

    def prepare(self):
        self._path = contour_path(self.path, self.angle, self.length, self.radius, self.sides)
        self._speed = feed_speed(self.feedrate)
        on_circle = self.path in (POLYGON_PATH, CIRCLE_PATH)
        self.path_type = self._path.path_type
        self.R, self.xc0, self.yc0 = (self.radius, 0.0, self.radius) if on_circle else (0.0, 0.0, 0.0)

    def publish(self, time):
        self.xc, self.yc, self.theta = self._path.at(self._speed * (time - self._start_time))

    def step(self, current_time, step_size):
        """A function of time: nothing to advance."""
