"""Paper 002's contouring loops as Systems, and the contour errors of their results.

    ref (ContourReference) -> controller -> x, y (ServoAxis), positions fed back

The controller is either two PIDController instances (``uncoupled_loop``: the paper's initial,
uncoupled design) or one CrossCoupledController (``ccc_loop``). Both take the gains by the names
of ``cosim.design.ccc.CCCGains`` (``dataclasses.asdict`` of a gain set works) and the path by name,
so the same call with another gain set or path is one changed argument:

    simulate(ccc_loop(asdict(GAIN_SETS["paper_optimal"]), path="polygon"), stop_time=6.5)

Recorded names: ``ref.xc``, ``ref.yc``, ``ref.theta``, ``ref.path_type``, ``ref.R``, ``ref.xc0``,
``ref.yc0``, ``x.p``, ``x.v``, ``y.p``, ``y.v`` and the controller's outputs (``ctrl_x.u``,
``ctrl_y.u`` or ``ctrl.ux``, ``ctrl.uy``, ``ctrl.eps``, ...).
"""
from __future__ import annotations

import math
from typing import TYPE_CHECKING, Mapping

import numpy as np

from .two_mass import fmu
from .. import run_settings
from ..system import Component, System, model_description

if TYPE_CHECKING:  # the build imports this module (loop FMUs) in trees without the master's C loop
    from ..master import Result

#: ContourReference path codes
PATHS = {"line": 0, "polygon": 1, "circle": 2, "corner": 3}

#: the identified axes (Table 2) and the robustness cases of section 6.2 (printed values;
#: case B prints m_x = 701.1 where the identified value is 701)
PLANT_CASES: dict[str, tuple[dict, dict]] = {
    "identified": ({"m": 701.0, "n": 613.4}, {"m": 534.5, "n": 488.3}),
    "case_A": ({"m": 651.9, "n": 570.5}, {"m": 497.1, "n": 454.1}),
    "case_B": ({"m": 701.1, "n": 570.5}, {"m": 534.5, "n": 454.1}),
}

_AXIS_GAINS = ("Kpx", "Kix", "Kdx", "tau_dx", "Kpy", "Kiy", "Kdy", "tau_dy")
#: axis gain name -> PIDController parameter, per axis
_PID_PARAMETERS = {axis: {f"Kp{axis}": "Kp", f"Ki{axis}": "Ki", f"Kd{axis}": "Kd", f"tau_d{axis}": "tau"}
                   for axis in ("x", "y")}
_COUPLING_GAINS = ("Kpc", "Kic", "Kdc", "tau_dc")
_REFERENCE = ("feedrate", "angle", "length", "radius", "sides")


def _checked_gains(gains: Mapping[str, float]) -> dict:
    unknown = sorted(set(gains) - set(_AXIS_GAINS) - set(_COUPLING_GAINS))
    if unknown:
        raise ValueError(f"unknown gain names {unknown}; allowed: {', '.join(_AXIS_GAINS + _COUPLING_GAINS)}")
    return {name: float(value) for name, value in gains.items()}


def _reference(path: str, reference: Mapping[str, float] | None) -> Component:
    if path not in PATHS:
        raise ValueError(f"path {path!r} is not one of {sorted(PATHS)}")
    extra = dict(reference or {})
    unknown = sorted(set(extra) - set(_REFERENCE))
    if unknown:
        raise ValueError(f"unknown reference parameters {unknown}; allowed: {', '.join(_REFERENCE)}")
    return Component(fmu("ContourReference"), {"path": PATHS[path], **extra})


def _axes(plant: str) -> dict[str, Component]:
    if plant not in PLANT_CASES:
        raise ValueError(f"plant {plant!r} is not one of {sorted(PLANT_CASES)}")
    x_axis, y_axis = PLANT_CASES[plant]
    return {"x": Component(fmu("ServoAxis"), dict(x_axis)),
            "y": Component(fmu("ServoAxis"), dict(y_axis))}


def uncoupled_loop(gains: Mapping[str, float], path: str = "line",
                   reference: Mapping[str, float] | None = None,
                   plant: str = "identified") -> System:
    """Two independent axis PIDs (eq. 6), no cross-coupling: the paper's initial design.

    gains: Kpx, Kix, Kdx, tau_dx, Kpy, ... (V/mm, V/(mm s), V s/mm, s); absent ones keep the
        FMU's start values. Cross-coupling gains may be given only as 0 (there is no C_c here).
    path: a key of PATHS; reference: ContourReference parameters (feedrate m/min, angle deg,
        length mm, radius mm, sides); plant: a key of PLANT_CASES.
    """
    gains = _checked_gains(gains)
    coupled = [name for name in ("Kpc", "Kic", "Kdc") if gains.get(name, 0.0) != 0.0]
    if coupled:
        raise ValueError(f"{', '.join(coupled)} must be 0 in the uncoupled loop (it has no "
                         "cross-coupling controller); use ccc_loop")
    per_axis = {axis: {pid_name: gains[name] for name, pid_name in names.items() if name in gains}
                for axis, names in _PID_PARAMETERS.items()}
    return System(
        components={"ref": _reference(path, reference),
                    "ctrl_x": Component(fmu("PIDController"), per_axis["x"]),
                    "ctrl_y": Component(fmu("PIDController"), per_axis["y"]),
                    **_axes(plant)},
        connections=[("ref.xc", "ctrl_x.r"), ("x.p", "ctrl_x.y"), ("ctrl_x.u", "x.u"),
                     ("ref.yc", "ctrl_y.r"), ("y.p", "ctrl_y.y"), ("ctrl_y.u", "y.u")])


def ccc_loop(gains: Mapping[str, float], path: str = "line",
             reference: Mapping[str, float] | None = None, plant: str = "identified") -> System:
    """The cross-coupled controller of Fig. 3 (eqs. 6-9) on the two axes.

    Arguments as ``uncoupled_loop``; all twelve gains may be given (absent ones keep the FMU's
    start values, the paper's optimal tuning).
    """
    return System(
        components={"ref": _reference(path, reference),
                    "ctrl": Component(fmu("CrossCoupledController"), _checked_gains(gains)),
                    **_axes(plant)},
        connections=[("ref.xc", "ctrl.xc"), ("ref.yc", "ctrl.yc"),
                     ("x.p", "ctrl.xp"), ("y.p", "ctrl.yp"),
                     *((f"ref.{name}", f"ctrl.{name}")
                       for name in ("path_type", "theta", "R", "xc0", "yc0")),
                     ("ctrl.ux", "x.u"), ("ctrl.uy", "y.u")])


CONTOUR_LOOPS = {"uncoupled": uncoupled_loop, "ccc": ccc_loop}


def contour_error(result: Result) -> np.ndarray:
    """The contour error (mm) of a recorded contour loop, sample by sample, shape (n,).

    On straight segments eq. 1 (the signed distance of the table from the commanded segment's
    line); on the true circle eq. 2 (distance from the centre minus R). Positive: the table is
    right of the direction of travel (outside a counter-clockwise circle).
    """
    e_x = result["ref.xc"] - result["x.p"]
    e_y = result["ref.yc"] - result["y.p"]
    theta = result["ref.theta"]
    linear = -e_x * np.sin(theta) + e_y * np.cos(theta)
    radial = _distance_from_centre(result) - result["ref.R"]
    return np.where(result["ref.path_type"] == 1.0, radial, linear)


def _distance_from_centre(result: Result) -> np.ndarray:
    return np.hypot(result["x.p"] - result["ref.xc0"], result["y.p"] - result["ref.yc0"])


def radial_error(result: Result) -> np.ndarray:
    """Distance of the table from the circle's centre minus R (eq. 2, mm), shape (n,): the
    contour error of a circle however it is commanded (polygon or true circle)."""
    if not np.all(result["ref.R"] > 0):
        raise ValueError("radial_error needs a circular path (ref.R > 0): path 'polygon' or 'circle'")
    return _distance_from_centre(result) - result["ref.R"]


def path_duration(path: str, reference: Mapping[str, float] | None = None) -> float:
    """Time (s) the commanded point takes along ``path``, with the ContourReference start values
    overridden by ``reference`` (and by a ``cosim run --set ref.NAME=...``): the stop time at
    which a run has covered the whole path."""
    if path not in PATHS:
        raise ValueError(f"path {path!r} is not one of {sorted(PATHS)}")
    starts = {v.name: float(v.start) for v in model_description(fmu("ContourReference")).modelVariables
              if v.name in _REFERENCE}
    values = run_settings.parameters_of("ref", fmu("ContourReference"), {**starts, **(reference or {})})
    speed = values["feedrate"] * 1000.0 / 60.0
    length = {"line": values["length"], "corner": 2 * values["length"],
              "circle": 2 * math.pi * values["radius"],
              "polygon": 2 * values["sides"] * values["radius"] * math.sin(math.pi / values["sides"])}
    return length[path] / speed
