"""Our SSP archives as two other SSP tools apply them: Ecos (PyPI ``ecospy``) and libcosim
(``libcosimpy``), each reading the archive itself, with its parameter set applied.

What each applies, read from their sources (Ecos-platform/ecos src/ecos/ssp, libcosim
src/cosim/ssp): parameter sets bound on a component, with the FMU's own names (Ecos the set
``init(parameter_set=name)`` names, libcosim the first of each component by default), never the
system's; LinearTransformations of connections, no unit conversion; the step of the Open
Simulation Platform's annotations (libcosim the experiment's FixedStepAlgorithm baseStepSize;
both a component's StepSizeHint, stepping it every ceil(hint / base step) base steps); neither
reads the DefaultExperiment's stop time (the caller steps to it), and Ecos takes its base step
from the caller. Both masters step every FMU and pass the outputs on afterwards (Jacobi; Ecos
then sets the passed inputs and reads every output once more, so its feedthrough outputs see
them): for a loop of separate FMUs with direct feedthrough they compute other runs than our
ordered master (tests/test_second_importer.py) and than each other. "The same run" in all three
is therefore an archive of a loop FMU; for the loops of ``cosim list``, what each tool applies is
checked.

- every loop of ``cosim list``, exported: in Ecos (``init(parameter_set=<archive name>)``) and in
  libcosim (``from_ssp_file``, its step from the archive) every parameter of the archive holds
  its archive value after initialisation; Ecos's run with the set differs from its run without
  it (before this export they were bit-identical) wherever the set acts within the 0.3 s run;
  paper 001's PID, declared in mm and fed metres, gets them times 1000 in both tools (the
  archive's LinearTransformations), e = 1000 (r - x1) to 2.2e-19 mm (of 1.1e-3 mm);
- the loop FMUs of the three papers, each as an archive with parameters of every type changed
  (paper 000's plant 20 % lighter and softer, paper 001's bang-bang move, paper 002's true
  circle): Ecos, libcosim and our master give the same outputs over the archive's whole
  experiment (20 s, 80 s, 6.4 s), and Ecos at half the step (its base step 0.5 ms) still steps
  the FMU at the 1 ms of its StepSizeHint. Measured: equal to the last bit (difference 0), so
  the tolerance is 0.

Each tool runs in a subprocess (this file run as a script, one run each, writing an .npz): an
FMU error inside a tool's thread pool ends in std::terminate, which would take the test session
with it. Ecos's library needs tbb's (PyPI ``tbb``) on LD_LIBRARY_PATH, set for that process.
"""
from __future__ import annotations

import concurrent.futures
import json
import os
import subprocess
import sys
from importlib import metadata
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description

from cosim.cli import loop_systems
from cosim.master import simulate
from cosim.ssp import export_ssp, load_ssp
from cosim.system import Component, System

PYSRC = Path(__file__).resolve().parents[1] / "pysrc"
H = 1e-3
LOOP_STEPS = 300  # 0.3 s of each loop of cosim list
TOLERANCE = 0.0  # measured: see above

pytestmark = pytest.mark.slow  # about 36 processes of the tools, Python FMUs in most


# --- the tools' side (run as a script) ---------------------------------------------------------

def _ecos_run(archive: str, spec: dict) -> dict[str, np.ndarray]:
    from ecospy import EcosSimulation

    read = {"Real": "get_real", "Integer": "get_integer", "Boolean": "get_bool"}
    substeps = int(round(spec["step"] / spec["base_step"]))
    with EcosSimulation(ssp_path=archive, step_size=spec["base_step"]) as sim:
        sim.init(parameter_set=spec["parameter_set"])
        parameters = [float(getattr(sim, read[kind])(f"{component}::{name}"))
                      for component, name, _, kind in spec["parameters"]]
        rows = []
        for _ in range(spec["steps"]):
            sim.step(substeps)
            rows.append([sim.get_real(f"{component}::{name}") for component, name, _, _ in spec["record"]])
        sim.terminate()
    return {"parameters": np.array(parameters), "outputs": np.array(rows)}


def _libcosim_run(archive: str, spec: dict) -> dict[str, np.ndarray]:
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    log_output_level(CosimLogLevel.WARNING)
    sys.setswitchinterval(1e-4)  # its worker threads hand the interpreter lock on at every step
    execution = CosimExecution.from_ssp_file(archive)  # the step: the archive's FixedStepAlgorithm
    observer = CosimObserver.create_last_value()
    execution.add_observer(observer)
    index = {}

    def values(entries):
        out = []
        for component, _, reference, kind in entries:
            slave = index.setdefault(component, execution.slave_index_from_instance_name(component))
            read = {"Real": observer.last_real_values, "Integer": observer.last_integer_values,
                    "Boolean": observer.last_boolean_values}[kind]
            out.append(float(read(slave, [reference])[0]))
        return out

    rows = []
    for k in range(spec["steps"]):
        assert execution.step(1), f"libcosim step {k} failed"
        if k == 0:  # libcosim initialises in its first step
            parameters = values(spec["parameters"])
        rows.append(values(spec["record"]))
    del execution  # free the FMU instances before the interpreter shuts down
    return {"parameters": np.array(parameters), "outputs": np.array(rows)}


# --- the test side -----------------------------------------------------------------------------

def tool_environment() -> dict[str, str]:
    """This process's environment, with the package importable and tbb's libraries (which Ecos's
    library links against) on LD_LIBRARY_PATH."""
    libtbb = next(f for f in metadata.files("tbb") if f.name.startswith("libtbb.so"))
    tbb = str(Path(libtbb.locate()).resolve().parent)
    return dict(os.environ, PYTHONPATH=os.pathsep.join(filter(None, [str(PYSRC), os.environ.get("PYTHONPATH")])),
                LD_LIBRARY_PATH=os.pathsep.join(filter(None, [tbb, os.environ.get("LD_LIBRARY_PATH")])))


def spec_of(system: System, steps: int, parameter_set: str | None, base_step: float = H) -> dict:
    """What a tool run records: every Real output of every component after each of ``steps``
    steps, and every parameter the system sets (component, name, value reference, type)."""
    record, parameters = [], []
    for name, component in system.components.items():
        variables = {v.name: v for v in read_model_description(str(component.fmu)).modelVariables}
        record += [(name, v.name, v.valueReference, v.type) for v in variables.values()
                   if v.causality == "output" and v.type == "Real"]
        parameters += [(name, p, variables[p].valueReference, variables[p].type) for p in component.parameters]
    return {"steps": steps, "step": H, "base_step": base_step, "parameter_set": parameter_set, "record": record,
            "parameters": parameters}


def run_tools(runs: dict[str, tuple[str, Path, dict]], folder: Path) -> dict[str, dict[str, np.ndarray]]:
    """Run name -> (tool, archive, spec): each in its own process, two at a time; run name -> its
    recorded parameters and outputs. A run that did not finish fails the test with its messages."""
    environment = tool_environment()

    def launch(item):
        run, (tool, archive, spec) = item
        target = folder / f"{run}.npz"
        spec_file = folder / f"{run}.json"
        spec_file.write_text(json.dumps(spec))
        done = subprocess.run([sys.executable, __file__, tool, str(archive), str(spec_file), str(target)],
                              env=environment, capture_output=True, text=True, timeout=1200)
        return run, target, done

    results = {}
    with concurrent.futures.ThreadPoolExecutor(max_workers=2) as pool:
        for run, target, done in pool.map(launch, runs.items()):
            if not target.exists():
                pytest.fail(f"{run}: exit status {done.returncode}\n{done.stderr[-3000:]}")
            with np.load(target) as saved:
                results[run] = dict(saved)
    return results


def archive_values(system: System, spec: dict) -> list[float]:
    """The parameter values the archive holds, as the tools read them back (in the FMU's units:
    paper 001's PID gains per mm, as load_ssp reads them)."""
    return [float(system.components[component].parameters[name]) for component, name, _, _ in spec["parameters"]]


@pytest.fixture(scope="module")
def loop_archives(fmu_dir, tmp_path_factory):
    """Loop of cosim list -> (its archive as loaded back, the archive, the runs' spec)."""
    folder = tmp_path_factory.mktemp("loops")
    made = {}
    for name, build in loop_systems().items():
        archive = export_ssp(build(), folder / f"{name}.ssp", stop_time=LOOP_STEPS * H)
        loaded = load_ssp(archive, cache_dir=folder / "cache")
        made[name] = (loaded, archive, spec_of(loaded, LOOP_STEPS, name))
    return made


@pytest.fixture(scope="module")
def loop_runs(loop_archives, tmp_path_factory):
    runs = {}
    for name, (_, archive, spec) in loop_archives.items():
        runs[f"{name}.ecos"] = ("ecos", archive, spec)
        runs[f"{name}.libcosim"] = ("libcosim", archive, spec)
        if spec["parameters"]:
            runs[f"{name}.ecos_without_set"] = ("ecos", archive, {**spec, "parameter_set": None})
    return run_tools(runs, tmp_path_factory.mktemp("loop_runs"))


def test_ecos_and_libcosim_apply_every_loops_parameter_set(loop_archives, loop_runs):
    for name, (loaded, _, spec) in loop_archives.items():
        expected = archive_values(loaded, spec)
        for tool in ("ecos", "libcosim"):
            assert loop_runs[f"{name}.{tool}"]["parameters"].tolist() == expected, (name, tool)


def test_the_parameter_set_changes_every_loop_in_ecos(loop_archives, loop_runs):
    """init(parameter_set=<archive name>) against plain init(): before this export the two were
    bit-identical (Ecos read no set of ours)."""
    for name, (_, _, spec) in loop_archives.items():
        ecos = loop_runs[f"{name}.ecos"]["outputs"]
        assert ecos.shape == (LOOP_STEPS, len(spec["record"])) and np.ptp(ecos, axis=0).max() > 0, name
        if not spec["parameters"] or name == "pd":
            # rc and lq run on the FMUs' start values; pd's one parameter (repetitive off) acts
            # from the delay line's first wrap, N = 2000 samples, past this run
            continue
        assert not np.array_equal(loop_runs[f"{name}.ecos_without_set"]["outputs"], ecos), name


def test_both_tools_convert_paper_001s_metres_into_the_pids_millimetres(loop_archives, loop_runs):
    """The pid loop feeds the PID (declared in mm) metres: the archive's LinearTransformations of
    factor 1000 do it in tools that convert no units. Ecos reads the PID's error after passing the
    step's outputs on, libcosim before (its Jacobi step): e = 1000 (r - x1) of the same step in
    Ecos, of the step before in libcosim. Measured to 2.2e-19 mm in both (e reaches 1.1e-3 mm;
    without the factor it would be 1000 times smaller)."""
    names = [f"{component}.{variable}" for component, variable, _, _ in loop_archives["pid"][2]["record"]]
    for tool, lag in (("ecos", 0), ("libcosim", 1)):
        recorded = dict(zip(names, loop_runs[f"pid.{tool}"]["outputs"].T))
        fed = 1000.0 * (recorded["ref.r"] - recorded["plant.x1"])
        e = recorded["ctrl.e"]
        assert np.max(np.abs(e)) > 1e-4, "the error must grow past rounding, or the test shows nothing"
        np.testing.assert_allclose(e[lag:], fed[:len(fed) - lag], rtol=0, atol=1e-14, err_msg=tool)


#: a paper's loop FMU with parameters of each type off their start values
LOOP_FMU_CASES = {
    "RepetitiveLoop": {"plant.m1": 0.8 * 2.5, "plant.m2": 0.8 * 2.3449, "plant.k1": 0.8 * 196.0,
                       "plant.k2": 0.8 * 196.0, "plant.k3": 0.8 * 784.0},   # Fig. 5: -20 %
    "ShapedPIDLoop": {"ref.shaped": False},                                  # the bang-bang move
    "ContourLoop": {"ref.path": 2},                                          # the true circle
}


@pytest.fixture(scope="module")
def loop_fmu_cases(fmu_dir, tmp_path_factory):
    """Loop FMU -> (its archive as loaded back, the archive, the spec, our master's run of the
    archive, our master's run of the loop FMU with its start values)."""
    folder = tmp_path_factory.mktemp("loop_fmus")
    made = {}
    for name, parameters in LOOP_FMU_CASES.items():
        fmu = fmu_dir / "native" / f"{name}.fmu"
        stop = float(read_model_description(str(fmu)).defaultExperiment.stopTime)
        archive = export_ssp(System({"loop": Component(fmu, parameters)}, []), folder / f"{name}.ssp",
                             stop_time=stop)
        loaded = load_ssp(archive, cache_dir=folder / "cache")
        spec = spec_of(loaded, int(round(stop / H)), name)
        ours = simulate(loaded)
        start_values = simulate(System({"loop": Component(fmu)}, []), stop)
        made[name] = (loaded, archive, spec, ours, start_values)
    return made


@pytest.fixture(scope="module")
def loop_fmu_runs(loop_fmu_cases, tmp_path_factory):
    runs = {}
    for name, (_, archive, spec, _, _) in loop_fmu_cases.items():
        runs[f"{name}.ecos"] = ("ecos", archive, spec)
        runs[f"{name}.ecos_half_step"] = ("ecos", archive, {**spec, "base_step": H / 2})
        runs[f"{name}.libcosim"] = ("libcosim", archive, spec)
    return run_tools(runs, tmp_path_factory.mktemp("loop_fmu_runs"))


@pytest.mark.parametrize("name", LOOP_FMU_CASES)
def test_a_loop_fmus_archive_runs_alike_in_ecos_libcosim_and_our_master(loop_fmu_cases, loop_fmu_runs, name):
    loaded, _, spec, ours, start_values = loop_fmu_cases[name]
    expected = np.column_stack([ours[f"{component}.{variable}"][1:] for component, variable, _, _ in spec["record"]])
    unchanged = np.column_stack([start_values[f"{component}.{variable}"][1:]
                                 for component, variable, _, _ in spec["record"]])
    assert not np.allclose(expected, unchanged, rtol=1e-6, atol=1e-9), "the parameter set must change the run"
    for run in ("ecos", "ecos_half_step", "libcosim"):
        recorded = loop_fmu_runs[f"{name}.{run}"]
        assert recorded["parameters"].tolist() == archive_values(loaded, spec), run
        np.testing.assert_allclose(recorded["outputs"], expected, rtol=0, atol=TOLERANCE, err_msg=run)


if __name__ == "__main__":
    tool, archive_path, spec_path, target_path = sys.argv[1:]
    result = {"ecos": _ecos_run, "libcosim": _libcosim_run}[tool](archive_path, json.loads(Path(spec_path).read_text()))
    partial = Path(target_path).with_suffix(".partial.npz")
    np.savez(partial, **result)
    partial.rename(target_path)
