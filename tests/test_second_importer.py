"""A second FMI importer, not fmpy: libcosim, the Open Simulation Platform's co-simulation library
(PyPI ``libcosimpy``, its C library in the wheel), runs every FMU and the paper-000 loop.

libcosim runs in subprocesses (this file run as a script, one run each, writing an .npz): an FMU
error inside libcosim's thread pool ends in std::terminate, which would take the test session
with it, and one FMU's failure would hide the results of the others.

What libcosim's master does (its fixed_step_algorithm, measured here): initialization mode with
N rounds of "get every connected output, set every connected input" (N = number of FMUs), so the
start values are consistent; then at every step all FMUs step in parallel (a thread pool) and
only then are outputs read and passed on. A feedthrough output is therefore read after doStep
with the previous step's inputs: Jacobi, as our ``algorithm="jacobi"``. The two differ only at
the start (ours reads the outputs before any input is set), which the last tests pin down.
"""
from __future__ import annotations

import concurrent.futures
import math
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

FMUS = ["TwoMassPlant", "RepetitiveController", "LQController", "PeriodicReference", "ServoAxis",
        "PIDController", "CrossCoupledController", "ContourReference", "ShapedReference"]
H = 1e-3
STEPS = 300
INTEGER_PARAMETERS = {"RepetitiveController": {"N": 50}}  # so the delay line wraps within the run
LOOP_STOP_S = 2.0  # one period L of the reference
RUNS = [*FMUS, "loop"]  # one libcosim process each
TOLERANCE = 1e-12
PYSRC = Path(__file__).resolve().parents[1] / "pysrc"


def drive(description, t: float) -> tuple[list[int], list[float]]:
    """The input sequence: every Real input i at 0.01 sin(3 t + i), within its declared range."""
    refs, values = [], []
    inputs = [v for v in description.modelVariables if v.causality == "input" and v.type == "Real"]
    for i, variable in enumerate(inputs):
        low = -math.inf if variable.min is None else float(variable.min)
        high = math.inf if variable.max is None else float(variable.max)
        refs.append(variable.valueReference)
        values.append(min(max(0.01 * math.sin(3.0 * t + i), low), high))
    return refs, values


def outputs(description) -> list:
    return [v for v in description.modelVariables if v.causality == "output"]


# --- the libcosim side (run as a script) ---------------------------------------------------

def _libcosim_run(fmu_dir: Path, run: str, target: Path) -> None:
    """One run in libcosim, saved to target: an FMU of FMUS driven by ``drive`` and left alone,
    or (run ``loop``) the paper-000 rc loop."""
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimManipulator import CosimManipulator
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave

    from cosim.loop_fmus import with_fmu_dir
    from cosim.loops import two_mass_loop

    log_output_level(CosimLogLevel.WARNING)
    # libcosim's worker threads hand the interpreter lock to each other at every step; with the
    # default 5 ms switch interval the handovers wait: the rc loop ran 2.5 times slower
    sys.setswitchinterval(1e-4)
    step_ns = int(round(H * 1e9))

    def run_fmus(components: dict, connections, steps: int, record: dict, driven: dict | None = None):
        execution = CosimExecution.from_step_size(step_ns)
        index, refs = {}, {}
        for name, (fmu, integer_parameters) in components.items():
            index[name] = execution.add_local_slave(CosimLocalSlave(fmu_path=str(fmu), instance_name=name))
            description = read_model_description(str(fmu))
            refs[name] = {v.name: v.valueReference for v in description.modelVariables}
            for parameter, value in integer_parameters.items():
                assert execution.integer_initial_value(index[name], refs[name][parameter], value)
        for source, destination in connections:
            (sc, sv), (dc, dv) = source.split("."), destination.split(".")
            assert execution.connect_real_variables(index[sc], refs[sc][sv], index[dc], refs[dc][dv]) == 0
        observer = CosimObserver.create_last_value()
        execution.add_observer(observer)
        manipulator = CosimManipulator.create_override()
        execution.add_manipulator(manipulator)
        rows = []
        for k in range(steps):
            for name, description in (driven or {}).items():
                input_refs, values = drive(description, k * H)
                if input_refs:
                    assert manipulator.slave_real_values(index[name], input_refs, values)
            assert execution.step(1), f"libcosim step {k} failed"
            rows.append([value for name, variables in record.items() for value in
                         observer.last_real_values(index[name], [refs[name][v] for v in variables])])
        del execution  # free the FMU instances before the interpreter shuts down
        return np.array(rows)

    if run == "loop":
        system = with_fmu_dir(two_mass_loop("rc"), fmu_dir)
        results = {"loop": run_fmus({n: (c.fmu, {}) for n, c in system.components.items()},
                                    system.connections, int(round(LOOP_STOP_S / H)), {"plant": ["x1"]})}
    else:
        fmu = fmu_dir / f"{run}.fmu"
        description = read_model_description(str(fmu))
        record = {run: [v.name for v in outputs(description)]}
        components = {run: (fmu, INTEGER_PARAMETERS.get(run, {}))}
        results = {f"{run}.driven": run_fmus(components, [], STEPS, record, {run: description}),
                   f"{run}.alone": run_fmus(components, [], STEPS, record)}
    partial = target.with_suffix(".partial.npz")
    np.savez(partial, **results)
    partial.rename(target)


# --- the fmpy side ---------------------------------------------------------------------------

class LibcosimRuns:
    """libcosim's recorded outputs after each step (rows t_1 ... t_n) by run name, judged by
    the results and not by the exit status; a missing run fails with libcosim's messages."""

    def __init__(self, runs: dict[str, np.ndarray], failures: dict[str, str]):
        self.runs, self.failures = runs, failures

    def __getitem__(self, key: str) -> np.ndarray:
        if key not in self.runs:
            pytest.fail(f"libcosim did not finish the run {key!r}: {self.failures[key.split('.')[0]]}")
        return self.runs[key]


@pytest.fixture(scope="module")
def libcosim(fmu_dir, tmp_path_factory) -> LibcosimRuns:
    """Every run of RUNS in its own process, two at a time."""
    directory = tmp_path_factory.mktemp("libcosim")
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(PYSRC), os.environ.get("PYTHONPATH", "")]))

    def launch(run: str):
        target = directory / f"{run}.npz"
        done = subprocess.run([sys.executable, __file__, str(fmu_dir), run, str(target)], env=env,
                              capture_output=True, text=True, timeout=600)
        return run, target, done

    runs, failures = {}, {}
    with concurrent.futures.ThreadPoolExecutor(max_workers=2) as pool:
        for run, target, done in pool.map(launch, RUNS):
            if target.exists():
                with np.load(target) as saved:
                    runs.update(saved)
            else:
                failures[run] = f"exit status {done.returncode}\n{done.stderr[-3000:]}"
    return LibcosimRuns(runs, failures)


class Slave:
    """One FMU instance in fmpy, with Integer parameters set before initialisation."""

    def __init__(self, fmu: Path, name: str, integer_parameters: dict | None = None):
        self.description = read_model_description(str(fmu))
        self.refs = {v.name: v.valueReference for v in self.description.modelVariables}
        self.fmu = FMU2Slave(guid=self.description.guid,
                             modelIdentifier=self.description.coSimulation.modelIdentifier,
                             unzipDirectory=extract(str(fmu), tempfile.mkdtemp(prefix=f"{name}_")),
                             instanceName=name)
        self.fmu.instantiate()
        self.fmu.setupExperiment(startTime=0.0)
        for parameter, value in (integer_parameters or {}).items():
            self.fmu.setInteger([self.refs[parameter]], [value])

    def get(self, name: str) -> float:
        return self.fmu.getReal([self.refs[name]])[0]

    def set(self, name: str, value: float) -> None:
        self.fmu.setReal([self.refs[name]], [value])

    def close(self) -> None:
        self.fmu.terminate()
        self.fmu.freeInstance()


@pytest.mark.parametrize("name", FMUS)
def test_every_fmu_gives_fmpys_outputs_for_the_same_input_sequence(libcosim, fmu_dir, name):
    """fmpy makes the calls libcosim makes (set the inputs, doStep, read the outputs): the
    outputs after every step agree to 1e-12."""
    slave = Slave(fmu_dir / f"{name}.fmu", name, INTEGER_PARAMETERS.get(name))
    refs = [v.valueReference for v in outputs(slave.description)]
    rows = []
    try:
        slave.fmu.enterInitializationMode()
        slave.fmu.exitInitializationMode()
        for k in range(STEPS):
            input_refs, values = drive(slave.description, k * H)
            if input_refs:
                slave.fmu.setReal(input_refs, values)
            slave.fmu.doStep(k * H, H)
            rows.append(slave.fmu.getReal(refs))
    finally:
        slave.close()
    ours = np.array(rows)
    assert np.ptp(ours, axis=0).max() > 0, "the outputs must change, or the test shows nothing"
    np.testing.assert_allclose(libcosim[f"{name}.driven"], ours, rtol=0, atol=TOLERANCE)


@pytest.mark.parametrize("name", FMUS)
def test_every_fmu_left_alone_gives_our_masters_outputs(libcosim, fmu_dir, name):
    """With the inputs at their start values our master, alone with the FMU, records the same
    outputs at t_1 ... t_n (with constant inputs, reading after doStep reads the same values)."""
    from cosim.master import simulate
    from cosim.system import Component, System

    component = Component(fmu_dir / f"{name}.fmu", INTEGER_PARAMETERS.get(name, {}))
    result = simulate(System({"fmu": component}, []), stop_time=STEPS * H)
    description = read_model_description(str(fmu_dir / f"{name}.fmu"))
    ours = np.column_stack([result[f"fmu.{v.name}"][1:] for v in outputs(description)])
    np.testing.assert_allclose(libcosim[f"{name}.alone"], ours, rtol=0, atol=TOLERANCE)


def jacobi_loop(system, stop_time: float, consistent_start: bool) -> np.ndarray:
    """plant.x1 at t_1 ... t_n of a Jacobi loop written out in fmpy: every FMU steps, then every
    connected output is read and passed on. consistent_start: first pass the connections N
    times in initialization mode (N = number of FMUs), as libcosim does; else once, after it,
    reading the outputs before any input is set, as our ``algorithm="jacobi"`` does."""
    slaves = {}
    try:
        for name, component in system.components.items():
            slaves[name] = Slave(component.fmu, name)
        links = [(source.split("."), destination.split(".")) for source, destination in system.connections]

        def transfer():
            values = [slaves[sc].get(sv) for (sc, sv), _ in links]
            for (_, (dc, dv)), value in zip(links, values):
                slaves[dc].set(dv, value)

        for slave in slaves.values():
            slave.fmu.enterInitializationMode()
        for _ in range(len(slaves) if consistent_start else 0):
            transfer()
        for slave in slaves.values():
            slave.fmu.exitInitializationMode()
        transfer()
        x1 = []
        for k in range(int(round(stop_time / system.step))):
            for slave in slaves.values():
                slave.fmu.doStep(k * system.step, system.step)
            x1.append(slaves["plant"].get("x1"))
            transfer()
        return np.array(x1)
    finally:
        for slave in slaves.values():
            slave.close()


@pytest.fixture(scope="module")
def rc_runs(libcosim, fmu_dir):
    """x1 (m) at t_1 ... t_n of the rc loop: libcosim, our ordered and jacobi masters, and the
    written-out Jacobi loop with libcosim's start and with ours."""
    from cosim.loop_fmus import with_fmu_dir
    from cosim.loops import two_mass_loop
    from cosim.master import simulate

    system = with_fmu_dir(two_mass_loop("rc"), fmu_dir)
    return {"libcosim": libcosim["loop"][:, 0],
            "ordered": simulate(system, LOOP_STOP_S)["plant.x1"][1:],
            "jacobi": simulate(system, LOOP_STOP_S, algorithm="jacobi")["plant.x1"][1:],
            "jacobi_consistent_start": jacobi_loop(system, LOOP_STOP_S, consistent_start=True),
            "jacobi_plain_start": jacobi_loop(system, LOOP_STOP_S, consistent_start=False)}


def test_libcosims_master_is_jacobi_with_a_consistent_start(rc_runs):
    scale = max(1.0, float(np.max(np.abs(rc_runs["libcosim"]))))  # the loop grows: relative
    np.testing.assert_allclose(rc_runs["libcosim"], rc_runs["jacobi_consistent_start"],
                               rtol=0, atol=TOLERANCE * scale)
    np.testing.assert_allclose(rc_runs["jacobi"], rc_runs["jacobi_plain_start"], rtol=0,
                               atol=TOLERANCE * max(1.0, float(np.max(np.abs(rc_runs["jacobi"])))))
    # the consistent start: the first step applies u(0) = C1 e(0), as the ordered master does
    assert rc_runs["libcosim"][0] == pytest.approx(rc_runs["ordered"][0], abs=TOLERANCE)
    assert rc_runs["jacobi"][0] == 0.0


def test_the_one_step_delay_of_jacobi_destabilises_the_rc_loop(rc_runs):
    """Reported in the README: max |x1 difference| over one period (2 s) from the ordered loop.

    Jacobi reads the controller's u after its doStep from the previous inputs: with the new
    state (last error e_k) and the old input (e_k) that is (b0 + b1) e_k + w = 637.5 V/m e_k + w,
    not C1 e: the PD's derivative action is gone and the loop oscillates with growing amplitude.
    """
    ordered, libcosim, jacobi = rc_runs["ordered"], rc_runs["libcosim"], rc_runs["jacobi"]
    differences = {"libcosim - ordered": np.max(np.abs(libcosim - ordered)),
                   "jacobi - ordered": np.max(np.abs(jacobi - ordered)),
                   "libcosim - jacobi": np.max(np.abs(libcosim - jacobi))}
    print("max |x1 difference| over 2 s (m):",
          ", ".join(f"{key} {value:.4g}" for key, value in differences.items()),
          f"; max |x1|: ordered {np.max(np.abs(ordered)):.4g}, libcosim {np.max(np.abs(libcosim)):.4g}, "
          f"jacobi {np.max(np.abs(jacobi)):.4g}")
    last = slice(-200, None)  # the last 0.2 s
    assert np.max(np.abs(ordered)) < 1.6  # bounded by the reference's 1.51 m peak, plus 6 %
    assert np.max(np.abs(libcosim[last])) > 2 * np.max(np.abs(ordered))
    assert np.max(np.abs(jacobi[last])) > 2 * np.max(np.abs(ordered))
    assert differences["libcosim - jacobi"] > 0.1, "the start makes a difference in this loop"


if __name__ == "__main__":
    _libcosim_run(Path(sys.argv[1]), sys.argv[2], Path(sys.argv[3]))
