"""The papers' closed loops as Systems: which FMUs, which parameters, which connections.

Swapping a controller is choosing another entry of ``TWO_MASS_CONTROLLERS``, or any controller
FMU in ``System.replace``; the plant and the reference stay as they are.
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


#: what paper 000's loop offers its controller, by input name: the reference and every plant
#: output, x1 also as the measured output y (see ``System.replace``)
CONTROLLER_SIGNALS = {"r": "ref.r", "y": "plant.x1", "x1": "plant.x1", "v1": "plant.v1",
                      "x2": "plant.x2", "v2": "plant.v2"}

#: controller name -> (FMU, parameters over its start values); each is wired by its inputs'
#: names from CONTROLLER_SIGNALS, and drives plant.u with its output u
TWO_MASS_CONTROLLERS = {
    "rc": ("RepetitiveController", {}),
    "pd": ("RepetitiveController", {"repetitive": False}),
    "lq": ("LQController", {}),
}


def two_mass_loop(controller: str = "rc", plant: dict | None = None,
                  controller_parameters: dict | None = None, reference: dict | None = None) -> System:
    """Paper 000's loop: PeriodicReference -> controller -> TwoMassPlant, x1 (or x) fed back.

    controller: a key of TWO_MASS_CONTROLLERS (``rc``, ``pd``, ``lq``).
    plant, controller_parameters, reference: parameter values overriding the FMUs' start values.
    Another controller FMU drops in with ``system.replace("ctrl", Component(path))``: its inputs
    are wired from CONTROLLER_SIGNALS by name.
    """
    if controller not in TWO_MASS_CONTROLLERS:
        raise ValueError(f"controller {controller!r} is not one of {sorted(TWO_MASS_CONTROLLERS)}")
    name, defaults = TWO_MASS_CONTROLLERS[controller]
    repetitive = System(
        components={"ref": Component(fmu("PeriodicReference"), dict(reference or {})),
                    "ctrl": Component(fmu("RepetitiveController")),
                    "plant": Component(fmu("TwoMassPlant"), dict(plant or {}))},
        connections=[("ref.r", "ctrl.r"), ("plant.x1", "ctrl.y"), ("ctrl.u", "plant.u")],
        interfaces={"ctrl": CONTROLLER_SIGNALS})
    return repetitive.replace("ctrl", Component(fmu(name), {**defaults, **(controller_parameters or {})}))
