"""The papers' main loops as single container FMUs (cosim.loop_fmus) for the fmpy command line.

Each loop FMU validates, runs in fmpy, and equals our ordered master sample for sample: the
container passes its connections in the listed order after stepping every component, and they
are listed in our evaluation order. Listed the other way round, the plants follow our Jacobi
master instead: the one-step delay, measured below.

The loop FMUs are built into a copy of the FMU folder, so fmus/ is left to build.py. They run
in subprocesses (this file run as a script, writing an .npz): a container whose component fails
in initialization mode can crash the process on the next instantiation.
"""
from __future__ import annotations

import concurrent.futures
import math
import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_csv, read_model_description, simulate_fmu
from fmpy.validation import validate_fmu

from cosim.loop_fmus import LOOP_FMU_FILES, LOOPS, build_loop_fmu, build_loop_fmus, with_fmu_dir
from cosim.master import simulate

TOLERANCE = 1e-12
#: the stretch of each loop compared with the master: long enough for the Jacobi loop to drift
STOP_S = {"RepetitiveLoop": 2.0, "ShapedPIDLoop": 2.0, "ContourLoop": 1.0}
BY_NAME = {loop.name: loop for loop in LOOPS}
PYSRC = Path(__file__).resolve().parents[1] / "pysrc"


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


@pytest.fixture(scope="module")
def container_runs(loop_dir, tmp_path_factory):
    """fmpy's results (1 ms output) over STOP_S, by (loop name, "forward" or "backward"): each
    loop FMU as built and with its connections listed backwards, each run in its own process,
    two at a time; a run that did not finish is its failure message instead."""
    directory = tmp_path_factory.mktemp("containers")
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(PYSRC), os.environ.get("PYTHONPATH", "")]))
    fmus = {}
    for loop in LOOPS:
        fmus[loop.name, "forward"] = loop_dir / f"{loop.name}.fmu"
        fmus[loop.name, "backward"] = build_loop_fmu(loop, loop_dir, directory / f"{loop.name}.backward.fmu",
                                                     feedthrough_first=False)

    def launch(key):
        target = directory / f"{key[0]}.{key[1]}.npy"
        done = subprocess.run([sys.executable, __file__, str(target), repr(STOP_S[key[0]]), str(fmus[key])],
                              env=env, capture_output=True, text=True, timeout=600)
        if not target.exists():  # judged by the results, not by the exit status
            return key, f"exit status {done.returncode}\n{done.stderr[-3000:]}"
        return key, np.load(target)

    with concurrent.futures.ThreadPoolExecutor(max_workers=2) as pool:
        return dict(pool.map(launch, fmus))


def _container_run(container_runs, name: str, which: str) -> np.ndarray:
    result = container_runs[name, which]
    if isinstance(result, str):
        pytest.fail(f"fmpy did not finish the {which} run of {name}: {result}")
    return result


def _state_outputs(loop, fmu_dir) -> list[str]:
    """The loop outputs that come from no feedthrough: plant states and references."""
    system = with_fmu_dir(loop.system(), fmu_dir)
    state = []
    for output, source in loop.outputs.items():
        component, _, variable = source.partition(".")
        description = read_model_description(str(system.components[component].fmu))
        unknown = next(u for u in description.outputs if u.variable.name == variable)
        if unknown.dependencies == []:
            state.append(output)
    return state


def _difference(result, master, loop, outputs=None) -> dict[str, float]:
    return {output: float(np.max(np.abs(result[output] - master[loop.outputs[output]])))
            for output in (outputs or loop.outputs)}


@pytest.mark.parametrize("name", BY_NAME)
def test_each_loop_fmu_is_valid(loop_dir, name):
    assert validate_fmu(str(loop_dir / f"{name}.fmu")) == []
    description = read_model_description(str(loop_dir / f"{name}.fmu"))
    assert [v.name for v in description.modelVariables if v.causality == "output"] == \
        list(BY_NAME[name].outputs)
    assert float(description.defaultExperiment.stepSize) == 1e-3


@pytest.mark.parametrize("name", BY_NAME)
def test_each_loop_fmu_equals_the_ordered_master(container_runs, master_runs, name):
    loop = BY_NAME[name]
    result = _container_run(container_runs, name, "forward")
    ordered, jacobi = master_runs[name]["ordered"], master_runs[name]["jacobi"]
    np.testing.assert_array_equal(result["time"], ordered.time)
    for output in loop.outputs:
        np.testing.assert_allclose(result[output], ordered[loop.outputs[output]], rtol=0, atol=TOLERANCE,
                                   err_msg=output)
    # and the ordered loop is not the Jacobi loop: the test could tell them apart
    assert max(_difference(result, jacobi, loop).values()) > 1e-3


@pytest.mark.parametrize("name", BY_NAME)
def test_connections_listed_backwards_delay_every_feedthrough_as_jacobi(loop_dir, container_runs,
                                                                        master_runs, name):
    """The container with its connections in reverse order: the plant states and references
    equal our Jacobi master's; the recorded controller outputs do not, because fmpy reads them
    after the container has set the new inputs, where our master recorded them before."""
    loop = BY_NAME[name]
    result = _container_run(container_runs, name, "backward")
    state = _state_outputs(loop, loop_dir)
    assert any(loop.outputs[o].startswith(("plant.", "x.", "y.")) for o in state)
    ordered, jacobi = master_runs[name]["ordered"], master_runs[name]["jacobi"]
    for output in state:
        np.testing.assert_allclose(result[output], jacobi[loop.outputs[output]], rtol=0, atol=TOLERANCE,
                                   err_msg=output)
    delay = _difference(result, ordered, loop, state)
    print(f"{name}: max |state difference| over {STOP_S[name]:g} s, Jacobi container vs ordered: "
          + ", ".join(f"{output} {value:.4g}" for output, value in delay.items()))
    assert max(delay.values()) > 1e-3


def test_fmpy_command_line_runs_the_repetitive_loop(loop_dir, tmp_path):
    """`python -m fmpy simulate fmus/RepetitiveLoop.fmu` over its DefaultExperiment (6 s, fmpy
    records every 8 ms) exits 0 and gives the ordered master's r, x1 and e."""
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
    from cosim.loops_contour import path_duration
    from cosim.loops_pid import move_time

    covers = {"RepetitiveLoop": 3 * 2.0,  # three periods L: the first, and tracking from the second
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


def _simulate(target: Path, stop_time: float, fmu: str) -> None:
    """fmpy's result of the FMU over stop_time at a 1 ms output, saved to target (.npy)."""
    partial = target.with_suffix(".partial.npy")
    np.save(partial, simulate_fmu(fmu, stop_time=stop_time, output_interval=1e-3))
    partial.rename(target)


if __name__ == "__main__":
    _simulate(Path(sys.argv[1]), float(sys.argv[2]), sys.argv[3])
