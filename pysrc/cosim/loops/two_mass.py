"""The papers' closed loops as Systems: which FMUs, which parameters, which connections.

Swapping a controller is choosing another entry of ``TWO_MASS_CONTROLLERS``; the plant and the
reference stay as they are.
"""
from __future__ import annotations

from pathlib import Path

from .. import fmu_folder
from ..system import Component, System


def fmu_dir() -> Path:
    """Where the built FMUs are: $COSIM_FMU_DIR, else the package's own FMUs, else fmus/ of the
    source tree (``cosim.fmu_folder`` says why in that order)."""
    return fmu_folder.fmu_dir()


def fmu(name: str) -> Path:
    """The path of the FMU ``name`` (``TwoMassPlant``) in ``fmu_dir()``."""
    return fmu_folder.fmu(name)


_STATE = ("x1", "v1", "x2", "v2")

# controller name -> (FMU, parameters, connections from plant and reference to the controller)
TWO_MASS_CONTROLLERS = {
    "rc": ("RepetitiveController", {}, [("ref.r", "ctrl.r"), ("plant.x1", "ctrl.y")]),
    "pd": ("RepetitiveController", {"repetitive": False},
           [("ref.r", "ctrl.r"), ("plant.x1", "ctrl.y")]),
    "lq": ("LQController", {},
           [("ref.r", "ctrl.r"), *((f"plant.{s}", f"ctrl.{s}") for s in _STATE)]),
}


def two_mass_loop(controller: str = "rc", plant: dict | None = None,
                  controller_parameters: dict | None = None, reference: dict | None = None) -> System:
    """Paper 000's loop: PeriodicReference -> controller -> TwoMassPlant, x1 (or x) fed back.

    controller: a key of TWO_MASS_CONTROLLERS (``rc``, ``pd``, ``lq``).
    plant, controller_parameters, reference: parameter values overriding the FMUs' start values.
    """
    if controller not in TWO_MASS_CONTROLLERS:
        raise ValueError(f"controller {controller!r} is not one of {sorted(TWO_MASS_CONTROLLERS)}")
    name, defaults, feedback = TWO_MASS_CONTROLLERS[controller]
    return System(
        components={"ref": Component(fmu("PeriodicReference"), dict(reference or {})),
                    "ctrl": Component(fmu(name), {**defaults, **(controller_parameters or {})}),
                    "plant": Component(fmu("TwoMassPlant"), dict(plant or {}))},
        connections=[*feedback, ("ctrl.u", "plant.u")])
