"""The papers' main loops as single FMUs (cosim.loop_fmus, built by build.py; models/closed_loop.py).

Each loop FMU validates, runs in fmpy and equals our ordered master over the separate FMUs, sample
for sample, at the 1 ms step and at a 10 ms communication step (ten internal steps per call); it
saves and restores its whole state, and refuses what the FMI layer refuses of any FMU.

The loop FMUs are built into a copy of the FMU folder, so fmus/ is left to build.py.
"""
from __future__ import annotations

import math
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import extract, read_csv, read_model_description, simulate_fmu
from fmpy.fmi2 import FMU2Slave
from fmpy.validation import validate_fmu

from build import build_loop_fmus
from cosim.loop_fmus import LOOP_FMU_FILES, LOOPS, with_fmu_dir
from cosim.master import simulate

sys.path.insert(0, str(Path(__file__).parent))
from fault_campaign import run_in_subprocess  # noqa: E402

TOLERANCE = 1e-12
#: the stretch of each loop compared with the master: long enough for a Jacobi loop to drift
STOP_S = {"RepetitiveLoop": 2.0, "ShapedPIDLoop": 2.0, "ContourLoop": 1.0}
BY_NAME = {loop.name: loop for loop in LOOPS}


def _copy_single_fmus(fmu_dir, target):
    target.mkdir()
    for fmu in fmu_dir.glob("*.fmu"):
        if fmu.name not in LOOP_FMU_FILES:
            shutil.copy2(fmu, target / fmu.name)
    return target


@pytest.fixture(scope="module")
def loop_dir(fmu_dir, tmp_path_factory):
    """A copy of the single FMUs with the loop FMUs built next to them."""
    directory = _copy_single_fmus(fmu_dir, tmp_path_factory.mktemp("loops") / "fmus")
    build_loop_fmus(directory)
    return directory


@pytest.fixture(scope="module")
def master_runs(loop_dir):
    """Our master over STOP_S of every loop, ordered and jacobi, on the same FMUs."""
    return {loop.name: {algorithm: simulate(with_fmu_dir(loop.system(), loop_dir), STOP_S[loop.name],
                                            algorithm=algorithm)
                        for algorithm in ("ordered", "jacobi")} for loop in LOOPS}


def _difference(result, master, loop) -> dict[str, float]:
    return {output: float(np.max(np.abs(result[output] - master[loop.outputs[output]])))
            for output in loop.outputs}


@pytest.mark.parametrize("name", BY_NAME)
def test_each_loop_fmu_is_valid_and_carries_only_what_it_needs(loop_dir, name):
    import fmpy
    from lxml import etree

    fmu = loop_dir / f"{name}.fmu"
    assert validate_fmu(str(fmu)) == []
    schema = etree.XMLSchema(etree.parse(str(Path(fmpy.__file__).parent / "schema" / "fmi2" /
                                             "fmi2ModelDescription.xsd")))
    with zipfile.ZipFile(fmu) as archive:
        document = etree.fromstring(archive.read("modelDescription.xml"))
    assert schema.validate(document), schema.error_log
    description = read_model_description(str(fmu))
    assert [v.name for v in description.modelVariables if v.causality == "output"] == list(BY_NAME[name].outputs)
    assert float(description.defaultExperiment.stepSize) == 1e-3
    assert description.coSimulation.canGetAndSetFMUstate and description.coSimulation.canSerializeFMUstate
    assert description.modelExchange is None
    with zipfile.ZipFile(fmu) as archive:
        names = archive.namelist()
    assert [n for n in names if n.startswith("binaries/")] == [f"binaries/linux64/{name}.so"]
    assert all(n == "modelDescription.xml" or n.startswith(("binaries/", "resources/")) for n in names), names
    # every parameter of every component, under its component's name
    system = BY_NAME[name].system()
    parameters = {v.name for v in description.modelVariables if v.causality == "parameter"}
    for component, c in system.components.items():
        component_md = read_model_description(str(loop_dir / Path(c.fmu).name))
        for v in component_md.modelVariables:
            if v.causality == "parameter":
                assert f"{component}.{v.name}" in parameters


@pytest.mark.parametrize("interval", [1e-3, 1e-2])
@pytest.mark.parametrize("name", BY_NAME)
def test_each_loop_fmu_equals_the_ordered_master(loop_dir, master_runs, name, interval):
    loop = BY_NAME[name]
    result = simulate_fmu(str(loop_dir / f"{name}.fmu"), stop_time=STOP_S[name], output_interval=interval)
    ordered, jacobi = master_runs[name]["ordered"], master_runs[name]["jacobi"]
    every = round(interval / 1e-3)
    np.testing.assert_allclose(result["time"], ordered.time[::every], rtol=0, atol=1e-12)
    for output in loop.outputs:
        np.testing.assert_allclose(result[output], ordered[loop.outputs[output]][::every], rtol=0,
                                   atol=TOLERANCE, err_msg=output)
    # and the ordered loop is not the Jacobi loop: the test could tell them apart
    sampled = {output: result[output] for output in loop.outputs}
    assert max(float(np.max(np.abs(sampled[o] - jacobi[loop.outputs[o]][::every]))) for o in loop.outputs) > 1e-3


@pytest.mark.parametrize("name", ["RepetitiveLoop", "ContourLoop"])
def test_a_restored_loop_state_reproduces_the_run(loop_dir, tmp_path, name):
    description = read_model_description(str(loop_dir / f"{name}.fmu"))
    fmu = FMU2Slave(guid=description.guid, unzipDirectory=extract(str(loop_dir / f"{name}.fmu"), str(tmp_path)),
                    modelIdentifier=name, instanceName="loop")
    outputs = [v.valueReference for v in description.modelVariables if v.causality == "output"]
    fmu.instantiate()
    try:
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()

        def run(k0, k1):
            rows = []
            for k in range(k0, k1):
                fmu.doStep(k * 1e-2, 1e-2)
                rows.append(fmu.getReal(outputs))
            return np.array(rows)

        run(0, 30)
        saved = fmu.getFMUstate()
        serialised = fmu.serializeFMUstate(saved)
        first = run(30, 60)
        fmu.setFMUstate(saved)
        np.testing.assert_array_equal(run(30, 60), first)
        fmu.setFMUstate(fmu.deSerializeFMUstate(serialised))
        np.testing.assert_array_equal(run(30, 60), first)
        fmu.freeFMUstate(saved)
        fmu.terminate()
    finally:
        fmu.freeInstance()


@pytest.mark.parametrize("h, message", [(1e9, "is more than one step runs"), (1.5e-3, "not a whole multiple"),
                                        (math.nan, "communicationStepSize = nan")])
def test_a_loop_fmu_refuses_a_step_it_cannot_take_instead_of_hanging(loop_dir, tmp_path, h, message):
    fmu = str(loop_dir / "RepetitiveLoop.fmu")
    results = run_in_subprocess({"fmu": fmu, "unpacked": str(extract(fmu, str(tmp_path))),
                                 "calls": [["setup", 0.0], ["enter"], ["exit"], ["step", 0.0, h, True]]})
    assert results[-1]["status"] == 3
    assert any(message in m for m in results[-1]["messages"]), results[-1]["messages"]


def test_fmpy_command_line_runs_the_repetitive_loop(loop_dir, tmp_path):
    """`python -m fmpy simulate fmus/RepetitiveLoop.fmu` over its DefaultExperiment (20 s, fmpy
    records every 32 ms) exits 0 and gives the ordered master's outputs."""
    loop = BY_NAME["RepetitiveLoop"]
    csv = tmp_path / "result.csv"
    done = subprocess.run([sys.executable, "-m", "fmpy", "simulate", str(loop_dir / "RepetitiveLoop.fmu"),
                           "--output-file", str(csv)], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-3000:]
    result = read_csv(str(csv))
    master = simulate(with_fmu_dir(loop.system(), loop_dir), loop.stop_time)
    assert result["time"][-1] == loop.stop_time
    every = int(round((result["time"][1] - result["time"][0]) / 1e-3))
    for output, source in loop.outputs.items():
        np.testing.assert_allclose(result[output], master[source][::every], rtol=0, atol=TOLERANCE,
                                   err_msg=output)


def test_each_default_experiment_covers_the_papers_figure(loop_dir):
    from cosim.experiments.pid import WINDOW_S
    from cosim.loops.contour import path_duration
    from cosim.loops.shaped_pid import move_time

    covers = {"RepetitiveLoop": 10 * 2.0,  # the ten periods L of Fig. 4
              "ShapedPIDLoop": move_time() + WINDOW_S,  # the move and the residual-vibration window
              "ContourLoop": path_duration("polygon")}  # one revolution of the 1024-gon
    for loop in LOOPS:
        assert loop.stop_time >= covers[loop.name], loop.name
        # fmpy's CLI doubles the 1 ms step until <= 1000 samples and stops at the last whole one
        interval = 1e-3 * 2 ** math.ceil(math.log2(loop.stop_time / 1e-3 / 1000))
        assert loop.stop_time / interval == pytest.approx(round(loop.stop_time / interval), abs=1e-9)


def test_building_again_is_skipped_until_an_input_changes(fmu_dir, tmp_path):
    directory = _copy_single_fmus(fmu_dir, tmp_path / "fmus")
    first = build_loop_fmus(directory)
    built = {path: path.stat().st_mtime_ns for path in first}
    assert build_loop_fmus(directory) == first
    assert {path: path.stat().st_mtime_ns for path in first} == built
    with zipfile.ZipFile(directory / "PIDController.fmu", "a") as archive:
        archive.comment = b"changed"
    build_loop_fmus(directory)
    assert all(path.stat().st_mtime_ns != built[path] for path in first)


def test_a_system_with_transformations_is_not_packed_into_a_loop_fmu(fmu_dir):
    from dataclasses import replace

    from cosim.loop_fmus import LoopFMU, loop_module
    from cosim.system import LinearTransformation

    loop = LOOPS[0]
    transformed = replace(loop.system(), transformations={"ctrl.r": LinearTransformation(1000.0)})
    with pytest.raises(ValueError, match=r"loop RepetitiveLoop: its system transforms ctrl\.r"):
        loop_module(LoopFMU(loop.name, loop.description, lambda: transformed, loop.outputs, loop.stop_time), {})
    # the master's copy of a system over other FMU files keeps its transformations
    assert with_fmu_dir(transformed, fmu_dir).transformations == transformed.transformations
