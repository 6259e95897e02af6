"""Saved FMU state captures everything: delay lines, integrators, filters, solved coefficients.

For every FMU: run to t1, save the state (and its serialised bytes), run on to t2, restore, rerun
to t2: the trajectories after t1 are identical. Also: a fixed parameter cannot change after
initialisation, and all the package's FMUs run in one process at once.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

FMUS = ["TwoMassPlant", "RepetitiveController", "LQController", "PeriodicReference", "ServoAxis",
        "PIDController", "CrossCoupledController", "ContourReference", "ShapedReference"]
H = 1e-3
SMALL_PERIOD = {"RepetitiveController": {"N": 50}}  # so the delay line wraps before t1


def open_fmu(path, tmp_path, name="instance"):
    description = read_model_description(str(path))
    fmu = FMU2Slave(guid=description.guid, unzipDirectory=extract(str(path), str(tmp_path / name)),
                    modelIdentifier=description.coSimulation.modelIdentifier, instanceName=name)
    fmu.instantiate()
    return fmu, description


def start(fmu, description, parameters):
    fmu.setupExperiment(startTime=0.0)
    variables = {v.name: v for v in description.modelVariables}
    for name, value in parameters.items():
        fmu.setInteger([variables[name].valueReference], [value])
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()


def run(fmu, description, steps_from, steps_to):
    inputs = [v for v in description.modelVariables if v.causality == "input" and v.type == "Real"]
    outputs = [v.valueReference for v in description.modelVariables if v.causality == "output"]
    trajectory = []
    for k in range(steps_from, steps_to):
        t = k * H
        for i, variable in enumerate(inputs):
            value = 0.01 * math.sin(3.0 * t + i)
            low = -math.inf if variable.min is None else float(variable.min)
            high = math.inf if variable.max is None else float(variable.max)
            fmu.setReal([variable.valueReference], [min(max(value, low), high)])
        trajectory.append(fmu.getReal(outputs))
        fmu.doStep(t, H)
    return np.array(trajectory)


@pytest.mark.parametrize("name", FMUS)
def test_restored_state_reproduces_the_trajectory(fmu_dir, tmp_path, name):
    fmu, description = open_fmu(fmu_dir / f"{name}.fmu", tmp_path)
    assert description.coSimulation.canGetAndSetFMUstate
    try:
        start(fmu, description, SMALL_PERIOD.get(name, {}))
        run(fmu, description, 0, 120)
        saved = fmu.getFMUstate()
        serialised = fmu.serializeFMUstate(saved)
        first = run(fmu, description, 120, 300)
        fmu.setFMUstate(saved)
        again = run(fmu, description, 120, 300)
        fmu.setFMUstate(fmu.deSerializeFMUstate(serialised))
        from_bytes = run(fmu, description, 120, 300)
        fmu.freeFMUstate(saved)
    finally:
        fmu.terminate()
        fmu.freeInstance()
    assert np.any(first != first[0]), "the outputs must change, or the test shows nothing"
    np.testing.assert_array_equal(again, first)
    np.testing.assert_array_equal(from_bytes, first)


def test_a_fixed_parameter_cannot_change_after_initialisation(fmu_dir, tmp_path):
    fmu, description = open_fmu(fmu_dir / "TwoMassPlant.fmu", tmp_path)
    try:
        start(fmu, description, {})
        m1 = next(v for v in description.modelVariables if v.name == "m1")
        with pytest.raises(Exception, match="fmi2SetReal failed"):
            fmu.setReal([m1.valueReference], [3.0])
        with pytest.raises(Exception, match="fmi2Terminate failed"):  # the refusal put it in the error state
            fmu.terminate()
    finally:
        fmu.freeInstance()


def test_every_fmu_of_the_package_runs_in_one_process_at_once(fmu_dir, tmp_path):
    opened = []
    try:
        for copy in range(2):
            for name in FMUS:
                fmu, description = open_fmu(fmu_dir / f"{name}.fmu", tmp_path, f"{name}_{copy}")
                opened.append((fmu, description))
                start(fmu, description, {})
        for fmu, description in opened:
            assert np.all(np.isfinite(run(fmu, description, 0, 20)))
    finally:
        for fmu, _ in opened:
            fmu.terminate()
            fmu.freeInstance()
