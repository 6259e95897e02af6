"""Paper 001's closed loop (Fig. 2) as a System: shaped reference, PID with feedforward, two masses.

    ref (ShapedReference) --r------> ctrl (PIDController) --u--> plant (TwoMassPlant)
                          --F_ref--> ctrl.uff      ctrl.y <--x1-- plant

u = G_c(r - x1) + F_ref: the force profile is the feedforward (u_target of Fig. 13), r its double
integral over m1 + m2. The plant is the free two-mass system of eq. 1 (k1 = k3 = 0, the spring k
and damper b between the masses) with input gain M = 1, so u is the force in N.

Recorded names: ``ref.F_ref``, ``ref.r``, ``ref.v_ref``, ``ref.move_time``, ``ctrl.u`` (u_real),
``ctrl.e``, ``plant.x1``, ``plant.v1``, ``plant.x2``, ``plant.v2``, ``plant.u_applied``.
"""
from __future__ import annotations

from typing import Mapping

from ..design.pid import BENCHMARK, PidDesign, TwoMassDesignPlant, two_mass_plant_parameters
from .two_mass import fmu
from ..system import Component, System

#: ShapedReference parameters of the benchmark (section 4): omega_0 = 1, gamma = 10 %, n = 11,
#: x_f = 10 m, F_peak = F_max = 0.05 N, moving mass m1 + m2 = 2 kg
BENCHMARK_REFERENCE = {"omega_0": 1.0, "gamma": 10.0, "n": 11, "x_f": 10.0, "F_peak": 0.05,
                       "mass": BENCHMARK.m1 + BENCHMARK.m2}


def _reference(reference: Mapping[str, object] | None) -> Component:
    return Component(fmu("ShapedReference"), {**BENCHMARK_REFERENCE, **(reference or {})})


def move_time(reference: Mapping[str, object] | None = None, step: float = 1e-3) -> float:
    """T_f (s) of the ShapedReference with these parameters (over BENCHMARK_REFERENCE), read from
    the FMU after initialisation: the stop time a run needs is known before the run."""
    # imported here: the build imports this module (loop FMUs) in trees without the master's C
    # loop; through run_settings, so that a `cosim run --set ref.x_f=...` moves the stop time too
    from ..run_settings import simulate

    result = simulate(System({"ref": _reference(reference)}, [], step=step), stop_time=step)
    return float(result["ref.move_time"][0])


def pid_gains(design: PidDesign, tau: float = 0.0) -> dict[str, float]:
    """PIDController parameters of a root-locus design; tau (s): the derivative filter, 0 = eq. 7."""
    return {"Kp": design.kp, "Ki": design.ki, "Kd": design.kd, "tau": float(tau)}


def shaped_pid_loop(gains: Mapping[str, float], plant: TwoMassDesignPlant = BENCHMARK,
                    reference: Mapping[str, object] | None = None) -> System:
    """ShapedReference -> PIDController (y = x1, uff = F_ref) -> TwoMassPlant.

    gains: PIDController parameters (Kp N/m, Ki N/(m s), Kd N s/m, tau s), e.g. ``pid_gains``.
    plant: the two-mass plant simulated (the design's model, or one with model errors).
    reference: ShapedReference parameters over BENCHMARK_REFERENCE; ``{"shaped": False}``
        gives the bang-bang move of the same peak force and travel.
    """
    return System(
        components={"ref": _reference(reference),
                    "ctrl": Component(fmu("PIDController"), {k: float(v) for k, v in gains.items()}),
                    "plant": Component(fmu("TwoMassPlant"), two_mass_plant_parameters(plant))},
        connections=[("ref.r", "ctrl.r"), ("plant.x1", "ctrl.y"), ("ref.F_ref", "ctrl.uff"),
                     ("ctrl.u", "plant.u")])
