"""Every built FMU runs and exits cleanly in hosts other than our master.

pythonfmu 0.7.0's own binary corrupts the heap in every process's exit
handlers (docs/pythonfmu-exit-defect.md); build.py replaces it with
``fmi_export``. These tests hold the FMUs to what an FMU user expects:
fresh fmpy processes exit 0, a plain C host gets fmpy's numbers and exits 0,
valgrind finds no invalid access, and a host that cannot run the model gets
one clear error instead of a crash.

They use the session fixture ``fmu_dir`` (tests/conftest.py): the folder of
every built ``*.fmu``. Each host runs in a subprocess so that an abort is
seen as an exit status, not as a dead test session.
"""
from __future__ import annotations

import concurrent.futures
import json
import os
import pathlib
import re
import shutil
import subprocess
import sys
import textwrap
import zipfile

import numpy as np
import pytest
from fmpy import extract, read_model_description

import fmi_export
from cosim.loop_fmus import LOOP_FMU_FILES
from cosim.master import simulate
from cosim.system import Component, System

C_HOST_SOURCE = pathlib.Path(__file__).parent / "c_host" / "fmi2_host.c"
VALGRIND_SUPPRESSIONS = pathlib.Path(__file__).parent / "c_host" / "valgrind.supp"
SIMULATE_RUNS = 20
C_HOST_RUNS = 10
C_HOST_STEPS = 200
WORKERS = 2


def _fmus(fmu_dir: pathlib.Path) -> list[pathlib.Path]:
    fmus = sorted(path for path in pathlib.Path(fmu_dir).glob("*.fmu")
                  if path.name not in LOOP_FMU_FILES)
    assert fmus, f"no FMU in {fmu_dir}"
    return fmus


def _parallel(function, items):
    with concurrent.futures.ThreadPoolExecutor(max_workers=WORKERS) as pool:
        return list(pool.map(function, items))


def _c_host_env(**extra: str) -> dict[str, str]:
    """What the README asks of a non-Python host: libpython preloaded and, when the
    packages live in a virtual environment, that environment active (VIRTUAL_ENV)."""
    env = dict(os.environ, LD_PRELOAD=fmi_export.libpython_path(), **extra)
    if sys.prefix != sys.base_prefix:
        env.setdefault("VIRTUAL_ENV", sys.prefix)
    return env


class Case:
    """One FMU unpacked for a host: its Real inputs and outputs and an input sequence.

    It is unpacked C_HOST_RUNS times, into folders whose paths differ in
    length: pythonfmu's exit-time damage aborts a process or not depending on
    the heap layout, which those paths change, so each run samples another.
    """

    def __init__(self, fmu: pathlib.Path, root: pathlib.Path):
        md = read_model_description(str(fmu))
        self.fmu = fmu
        self.name = md.coSimulation.modelIdentifier
        self.guid = md.guid
        self.unpacked_copies = [pathlib.Path(extract(str(fmu), unzipdir=str(root / ("u" * (k + 1)) / self.name)))
                                for k in range(C_HOST_RUNS)]
        self.unpacked = self.unpacked_copies[0]
        real = [v for v in md.modelVariables if v.type == "Real"]
        inputs = [v for v in real if v.causality == "input"]
        self.in_vrs = [v.valueReference for v in inputs]
        self.out_vrs = [v.valueReference for v in real if v.causality == "output"]
        step = md.defaultExperiment.stepSize if md.defaultExperiment else None
        self.step_size = float(step) if step else 1e-3
        t = np.arange(C_HOST_STEPS) * self.step_size
        self.inputs = np.column_stack([self._input_signal(v, i, t) for i, v in enumerate(inputs)]
                                      ).tolist() if inputs else [[] for _ in t]
        self.kind = "reference" if not self.in_vrs else ("controller" if "Controller" in self.name else "plant")

    @staticmethod
    def _input_signal(variable, index: int, t: np.ndarray) -> np.ndarray:
        """Its start value, plus a sine and a step unless the input declares a range.

        A bounded input may be a mode or a code (a path type), so it keeps its
        start value; the others move by at most 9 % of max(|start|, 1), so an
        input that starts at 1 or more in size (a radius) keeps its sign."""
        start = float(variable.start) if variable.start is not None else 0.0
        if variable.min is not None and variable.max is not None:
            return np.full_like(t, start)
        size = 0.1 * max(abs(start), 1.0)
        return start + size * (0.5 * np.sin(2 * np.pi * (index + 1) * 3.0 * t) + 0.4 * (t > 0.05))

    def c_host_command(self, host: pathlib.Path, copy: int = 0) -> list[str]:
        unpacked = self.unpacked_copies[copy]
        return [str(host), str(unpacked / "binaries" / "linux64" / f"{self.name}.so"),
                (unpacked / "resources").as_uri(), self.guid, repr(self.step_size),
                ",".join(map(str, self.in_vrs)) or "-", ",".join(map(str, self.out_vrs)) or "-"]

    def c_host_input(self) -> str:
        return "".join(" ".join(repr(float(u)) for u in row) + "\n" for row in self.inputs)

    def spec(self) -> dict:
        return dict(name=self.name, guid=self.guid, unpacked=str(self.unpacked), step_size=self.step_size,
                    in_vrs=self.in_vrs, out_vrs=self.out_vrs, inputs=self.inputs)


@pytest.fixture(scope="module")
def cases(fmu_dir, tmp_path_factory) -> list[Case]:
    root = tmp_path_factory.mktemp("unpacked")
    return [Case(fmu, root) for fmu in _fmus(fmu_dir)]


@pytest.fixture(scope="module")
def c_host(tmp_path_factory) -> pathlib.Path:
    """tests/c_host/fmi2_host.c compiled against fmpy's FMI 2.0 headers."""
    compiler = os.environ.get("CC", "gcc")
    if shutil.which(compiler) is None:
        pytest.fail(f"the C host needs a C compiler ({compiler}) on PATH")
    headers = pathlib.Path(sys.modules["fmpy"].__file__).parent / "c-code"
    host = tmp_path_factory.mktemp("c_host") / "fmi2_host"
    subprocess.run([compiler, "-O1", "-Wall", "-Wextra", "-Werror", "-I", str(headers), str(C_HOST_SOURCE),
                    "-o", str(host), "-ldl"], check=True)
    return host


# --------------------------------------------------------------------------
# fmpy: fresh processes, simulate_fmu, more work, exit 0
# --------------------------------------------------------------------------

SIMULATE_THEN_WORK = textwrap.dedent("""
    import gc, json, sys
    import fmpy
    import numpy as np
    result = fmpy.simulate_fmu(sys.argv[1], stop_time=0.1)
    print(result)
    # More work after the simulation, as a user's script does: pythonfmu's
    # heap damage surfaced in such later allocations and at exit.
    churn = [bytearray(n) for n in range(1, 8192, 13)] + [np.ones(n) for n in range(1, 2000, 7)]
    text = json.dumps({str(i): list(range(i % 50)) for i in range(2000)})
    del churn
    gc.collect()
    print("done", len(result), len(text))
""")


@pytest.mark.slow
def test_simulate_fmu_then_more_work_exits_0_in_fresh_processes(fmu_dir, tmp_path):
    # Each run sees the FMU at a path of another length, from another working
    # directory, unpacked by fmpy under another TMPDIR: the heap layout, and so
    # whether damage aborts the process, changes with each of them.
    runs = []
    for k in range(SIMULATE_RUNS):
        folder = tmp_path / ("p" * (k + 1))
        (folder / "tmp").mkdir(parents=True)
        for fmu in _fmus(fmu_dir):
            shutil.copy(fmu, folder / fmu.name)
            runs.append((fmu.stem, folder / fmu.name))

    def run(item):
        name, path = item
        p = subprocess.run([sys.executable, "-c", SIMULATE_THEN_WORK, str(path)], cwd=path.parent,
                           capture_output=True, text=True, timeout=120,
                           env=dict(os.environ, TMPDIR=str(path.parent / "tmp")))
        return name, p.returncode, p.stdout, p.stderr

    results = _parallel(run, runs)
    failures = [f"{name}: exit {code}: {err.strip()[-300:]}" for name, code, out, err in results
                if code != 0 or "done" not in out]
    assert not failures, f"{len(failures)} of {len(results)} runs failed:\n" + "\n".join(failures[:10])


# --------------------------------------------------------------------------
# A non-Python host against the FMI 2.0 C headers
# --------------------------------------------------------------------------

FMPY_REFERENCE = textwrap.dedent("""
    import json, sys
    from fmpy.fmi2 import FMU2Slave
    results = {}
    for case in json.load(sys.stdin):
        fmu = FMU2Slave(guid=case["guid"], unzipDirectory=case["unpacked"],
                        modelIdentifier=case["name"], instanceName="host")
        fmu.instantiate()
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        h = case["step_size"]
        rows = [[0.0] + list(fmu.getReal(case["out_vrs"]))]
        for k, u in enumerate(case["inputs"]):
            if case["in_vrs"]:
                fmu.setReal(case["in_vrs"], u)
            fmu.doStep(currentCommunicationPoint=k * h, communicationStepSize=h)
            rows.append([(k + 1) * h] + list(fmu.getReal(case["out_vrs"])))
        fmu.terminate()
        fmu.freeInstance()
        results[case["name"]] = rows
    with open(sys.argv[1], "w") as f:  # stdout carries fmpy's log lines
        json.dump(results, f)
""")


@pytest.mark.slow
def test_c_host_matches_fmpy_and_exits_0(cases, c_host, tmp_path):
    outputs = tmp_path / "fmpy.json"
    reference = subprocess.run([sys.executable, "-c", FMPY_REFERENCE, str(outputs)],
                               input=json.dumps([c.spec() for c in cases]), capture_output=True, text=True,
                               timeout=300)
    assert reference.returncode == 0, reference.stdout[-2000:] + reference.stderr
    expected = {name: np.array(rows) for name, rows in json.loads(outputs.read_text()).items()}
    env = _c_host_env()

    def run(item):
        case, copy = item
        p = subprocess.run(case.c_host_command(c_host, copy), input=case.c_host_input(), capture_output=True,
                           text=True, timeout=120, env=env)
        return case, p

    failures = []
    for case, p in _parallel(run, [(c, k) for c in cases for k in range(C_HOST_RUNS)]):
        if p.returncode != 0:
            failures.append(f"{case.name}: exit {p.returncode}: {p.stderr.strip()[-300:]}")
            continue
        got = np.array([[float(x) for x in line.split()] for line in p.stdout.splitlines()])
        want = expected[case.name]
        if got.shape != want.shape or not np.allclose(got, want, rtol=1e-12, atol=1e-12):
            worst = np.max(np.abs(got - want)) if got.shape == want.shape else f"shape {got.shape} != {want.shape}"
            failures.append(f"{case.name}: outputs differ from fmpy's (max |diff| {worst})")
    assert not failures, f"{len(failures)} of {len(cases) * C_HOST_RUNS} runs failed:\n" + "\n".join(failures[:10])


def test_c_host_without_libpython_gets_one_clear_error(cases, c_host):
    case = cases[0]
    env = {k: v for k, v in os.environ.items() if k != "LD_PRELOAD"}
    p = subprocess.run(case.c_host_command(c_host), input=case.c_host_input(), capture_output=True, text=True,
                       timeout=60, env=env)
    assert p.returncode == 3, p.stderr  # the host's "fmi2Instantiate returned NULL", not a crash
    errors = [line for line in p.stderr.splitlines() if line.startswith("[host|3|")]
    assert len(errors) == 1, p.stderr
    assert f"LD_PRELOAD={fmi_export.libpython_path()}" in errors[0]
    assert "What a host needs" in errors[0]


def test_c_host_gets_the_packages_of_the_active_virtual_environment(cases, c_host, tmp_path):
    bare = tmp_path / "bare-venv"  # a virtual environment without numpy or scipy
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(bare)], check=True)
    case = cases[0]
    p = subprocess.run(case.c_host_command(c_host), input=case.c_host_input(), capture_output=True, text=True,
                       timeout=60, env=_c_host_env(VIRTUAL_ENV=str(bare)))
    assert p.returncode == 3, p.stderr
    errors = [line for line in p.stderr.splitlines() if line.startswith("[host|3|")]
    assert len(errors) == 1, p.stderr
    assert f"({bare}/bin/python3) cannot import numpy" in errors[0]


# --------------------------------------------------------------------------
# The export layer's contract, on a probe FMU built here
# --------------------------------------------------------------------------

PROBE_MODEL = textwrap.dedent('''
    import sys

    from pythonfmu import Boolean, Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real, String
    from pythonfmu.enums import Fmi2Status


    class LifecycleProbe(Fmi2Slave):
        """Every variable type, a log message, state hooks and a failure on demand."""

        def __init__(self, **kwargs):
            super().__init__(**kwargs)
            self.gain = 2.0
            self.fail_step = -1
            self.enabled = True
            self.label = "probe"
            self.x = 1.0  # 0 makes the output inverse fail
            self.steps = 0
            tunable = dict(causality=Fmi2Causality.parameter, variability=Fmi2Variability.tunable)
            self.register_variable(Real("gain", **tunable))
            self.register_variable(Integer("fail_step", **tunable))
            self.register_variable(Boolean("enabled", **tunable))
            self.register_variable(String("label", **tunable))
            self.register_variable(Real("x", causality=Fmi2Causality.input))
            self.register_variable(Real("y", causality=Fmi2Causality.output,
                                        getter=lambda: self.gain * self.x if self.enabled else 0.0))
            self.register_variable(Integer("steps", causality=Fmi2Causality.output,
                                           variability=Fmi2Variability.discrete))
            self.register_variable(Real("inverse", causality=Fmi2Causality.output,
                                        getter=lambda: 1.0 / self.x))
            self.register_variable(Real("checked", causality=Fmi2Causality.input,
                                        getter=lambda: 0.0, setter=self._set_checked))

        def _set_checked(self, value):
            if value < 0:
                raise ValueError(f"checked = {value} must be >= 0")

        def exit_initialization_mode(self):
            self.log(f"python {sys.version.split()[0]} prefix {sys.prefix}", Fmi2Status.warning)

        def do_step(self, current_time, step_size):
            if self.steps == self.fail_step:
                raise RuntimeError(f"probe failure requested at step {self.steps}")
            self.steps += 1
            return True
''')

PROBE_HOST = textwrap.dedent("""
    import json, sys
    from fmpy import extract, read_model_description
    from fmpy import calloc, free
    from fmpy.fmi2 import (FMU2Slave, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                           fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)
    from fmpy.logging import addLoggerProxy
    from ctypes import byref

    mode, fmu_path = sys.argv[1], sys.argv[2]
    if mode == "no-scipy":
        sys.modules["scipy"] = None  # the host's Python "lacks" scipy
    log = []
    def logger(env, name, status, category, message):
        log.append([status, category.decode(), message.decode()])
    callbacks = fmi2CallbackFunctions()
    callbacks.logger = fmi2CallbackLoggerTYPE(logger)
    callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    addLoggerProxy(byref(callbacks))  # formats the message as fmpy's own callbacks do
    md = read_model_description(fmu_path)
    unpacked = sys.argv[3] if len(sys.argv) > 3 else extract(fmu_path)
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=unpacked, modelIdentifier=md.coSimulation.modelIdentifier,
                    instanceName="probe")
    vr = {v.name: v.valueReference for v in md.modelVariables}
    out = {"log": log}
    def status_of(call, *args):
        try:
            call(*args)
            return 0
        except Exception as exc:
            return getattr(exc, "status", repr(exc))
    try:
        fmu.instantiate(callbacks=callbacks)
    except Exception:
        out["instantiated"] = False
        print(json.dumps(out))
        sys.exit(0)
    out["instantiated"] = True
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    fmu.setString([vr["label"]], ["h\\u00e9llo"])
    fmu.setInteger([vr["fail_step"]], [3])
    fmu.setBoolean([vr["enabled"]], [True])
    fmu.setReal([vr["x"], vr["gain"]], [1.5, 4.0])
    out["values"] = [fmu.getString([vr["label"]])[0].decode(), fmu.getInteger([vr["fail_step"]])[0],
                     fmu.getBoolean([vr["enabled"]])[0], fmu.getReal([vr["y"]])[0]]
    def fresh():  # each failure leaves the instance in the error state, where only reset helps
        fmu.reset()
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
    del log[:]
    out["state"] = [status_of(fmu.getFMUstate), [m for s, c, m in log if s >= 3]]
    fresh()
    fmu.setInteger([vr["fail_step"]], [3])
    for k in range(3):
        fmu.doStep(k * 1e-3, 1e-3)
    out["failing_step"] = status_of(fmu.doStep, 3e-3, 1e-3)
    out["after_error"] = status_of(fmu.doStep, 3e-3, 1e-3)
    fresh()
    out["bad_reference"] = status_of(fmu.getReal, [999])
    fresh()
    out["refused_set"] = status_of(fmu.setReal, [vr["checked"]], [-1.0])
    fresh()
    fmu.setReal([vr["x"]], [0.0])
    out["failing_get"] = status_of(fmu.getReal, [vr["inverse"]])
    out["reset"] = status_of(fmu.reset)
    fmu.enterInitializationMode()
    out["after_reset"] = [fmu.getInteger([vr["steps"]])[0], fmu.getString([vr["label"]])[0].decode()]
    fmu.exitInitializationMode()
    fmu.setReal([vr["x"]], [1.0])
    out["after_reset_y"] = fmu.getReal([vr["y"]])[0]
    fmu.terminate()
    fmu.freeInstance()  # fmpy unloads the library here
    again = FMU2Slave(guid=md.guid, unzipDirectory=unpacked, modelIdentifier=md.coSimulation.modelIdentifier,
                      instanceName="again")
    again.instantiate(callbacks=callbacks)
    again.setupExperiment(startTime=0.0)
    again.enterInitializationMode()
    again.exitInitializationMode()
    again.setReal([vr["x"]], [0.25])
    again.doStep(0.0, 1e-3)
    out["reloaded"] = [again.getReal([vr["y"]])[0], again.getInteger([vr["steps"]])[0]]
    again.terminate()
    again.freeInstance()
    print(json.dumps(out))
""")


@pytest.fixture(scope="module")
def probe_fmu(tmp_path_factory) -> pathlib.Path:
    """LifecycleProbe.fmu built by pythonfmu and repaired by fmi_export, as build.py does."""
    folder = tmp_path_factory.mktemp("probe")
    (folder / "LifecycleProbe.py").write_text(PROBE_MODEL)
    subprocess.run([sys.executable, "-m", "pythonfmu", "build", "-f", "LifecycleProbe.py", "-d", ".",
                    "--handle-state", "--serialize-state"], cwd=folder, check=True, capture_output=True)
    fmu = folder / "LifecycleProbe.fmu"
    fmi_export.repair_fmu(fmu, folder / "build")
    return fmu


def _run_probe(*args: str) -> dict:
    p = subprocess.run([sys.executable, "-c", PROBE_HOST, *args], capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    return json.loads(p.stdout)


@pytest.fixture(scope="module")
def probe_run(probe_fmu) -> dict:
    return _run_probe("normal", str(probe_fmu))


def test_probe_values_of_every_type_round_trip(probe_run):
    assert probe_run["values"] == ["h\u00e9llo", 3, 1, 6.0]  # y = gain * x is computed when read


def test_probe_log_messages_reach_the_fmi_logger(probe_run):
    warnings = [m for s, c, m in probe_run["log"] if s == 1 and c == "logStatusWarning"]
    # one per fmi2ExitInitializationMode: the first, three after resets, one after the last reset, one reloaded
    assert warnings == [f"python {sys.version.split()[0]} prefix {sys.prefix}"] * 6


def test_probe_without_declared_state_refuses_to_save_one(probe_run):
    """A pythonfmu model that is no ServoSlave declares no internal state: the layer cannot save
    what a restore would need, and says so instead of saving a part of it."""
    status, errors = probe_run["state"]
    assert status == 3
    assert any("model LifecycleProbe declares no saved state (it is not a servo-fmu ServoSlave)" in m
               for m in errors), errors


def test_probe_python_exceptions_become_fmi2_error_with_the_traceback(probe_run):
    assert probe_run["failing_step"] == 3
    assert probe_run["bad_reference"] == 3
    errors = [m for s, c, m in probe_run["log"] if s == 3]
    assert any("RuntimeError: probe failure requested at step 3" in m and m.startswith("do_step:") for m in errors)
    assert any("fmi2GetReal: no variable of LifecycleProbe has value reference 999" in m for m in errors)
    assert probe_run["after_error"] == 3
    assert any("fmi2DoStep is not allowed in state error" in m for m in errors)


def test_probe_getter_and_setter_exceptions_become_fmi2_error_with_the_message(probe_run):
    # fmi2GetReal and fmi2SetReal call the variables' getters and setters directly
    assert probe_run["refused_set"] == 3
    assert probe_run["failing_get"] == 3
    errors = [m for s, c, m in probe_run["log"] if s == 3]
    assert any(m.startswith("set_real:") and "ValueError: checked = -1.0 must be >= 0" in m for m in errors)
    assert any(m.startswith("get_real:") and "ZeroDivisionError" in m for m in errors)


def test_probe_reset_makes_a_fresh_model(probe_run):
    assert probe_run["reset"] == 0
    assert probe_run["after_reset"] == [0, "probe"]
    assert probe_run["after_reset_y"] == 2.0  # the new model's gain 2, not the old one's 4


OVERRIDING_MODEL = textwrap.dedent('''
    from pythonfmu import Fmi2Causality, Fmi2Slave, Real


    class OverridingProbe(Fmi2Slave):
        """A model with get_real and set_real of its own: the export layer must call them."""

        def __init__(self, **kwargs):
            super().__init__(**kwargs)
            self.x = 0.0
            self.register_variable(Real("x", causality=Fmi2Causality.input))
            self.register_variable(Real("y", causality=Fmi2Causality.output, getter=lambda: self.x))

        def get_real(self, vrs):
            return [10.0 * value for value in super().get_real(vrs)]

        def set_real(self, vrs, values):
            super().set_real(vrs, [value + 1.0 for value in values])

        def do_step(self, current_time, step_size):
            return True
''')


def test_a_model_overriding_get_real_and_set_real_is_called_through_them(tmp_path):
    (tmp_path / "OverridingProbe.py").write_text(OVERRIDING_MODEL)
    subprocess.run([sys.executable, "-m", "pythonfmu", "build", "-f", "OverridingProbe.py", "-d", "."],
                   cwd=tmp_path, check=True, capture_output=True)
    fmu = tmp_path / "OverridingProbe.fmu"
    fmi_export.repair_fmu(fmu, tmp_path / "build")
    system = System({"probe": Component(fmu, {"x": 2.0})}, [], step=1e-3)
    assert simulate(system, 2e-3, record=["probe.y"])["probe.y"].tolist() == [30.0] * 3  # 10 (2 + 1)


def test_probe_runs_again_after_its_library_was_unloaded(probe_run):
    assert probe_run["reloaded"] == [0.5, 1]


def test_host_without_a_required_package_gets_one_clear_error(probe_fmu):
    out = _run_probe("no-scipy", str(probe_fmu))
    assert out["instantiated"] is False
    errors = [m for s, c, m in out["log"] if s >= 3]
    assert len(errors) == 1, out["log"]
    assert "cannot import scipy" in errors[0] and "What a host needs" in errors[0]


def test_fmu_built_for_another_python_gets_one_clear_error(probe_fmu, tmp_path):
    unpacked = tmp_path / "unpacked"
    with zipfile.ZipFile(probe_fmu) as z:
        z.extractall(unpacked)
    with zipfile.ZipFile(probe_fmu) as z:
        model_description = z.read("modelDescription.xml")
    shutil.copy(fmi_export.compiled_library(tmp_path / "build", model_description, python_version="3.99"),
                unpacked / "binaries" / "linux64" / "LifecycleProbe.so")
    out = _run_probe("normal", str(probe_fmu), str(unpacked))
    assert out["instantiated"] is False
    errors = [m for s, c, m in out["log"] if s >= 3]
    assert len(errors) == 1, out["log"]
    assert f"built for Python 3.99 but the host process runs Python {sys.version.split()[0]}" in errors[0]


def test_repair_fmu_refuses_what_is_not_a_pythonfmu_fmu(tmp_path):
    not_zip = tmp_path / "plain.fmu"
    not_zip.write_text("not a zip")
    with pytest.raises(ValueError, match="fmu_path"):
        fmi_export.repair_fmu(not_zip, tmp_path / "build")
    no_binary = tmp_path / "empty.fmu"
    with zipfile.ZipFile(no_binary, "w") as z:
        z.writestr("modelDescription.xml", '<fmiModelDescription><CoSimulation modelIdentifier="M"/>'
                                           '</fmiModelDescription>')
    with pytest.raises(ValueError, match="binaries/linux64/M.so"):
        fmi_export.repair_fmu(no_binary, tmp_path / "build")


# --------------------------------------------------------------------------
# valgrind
# --------------------------------------------------------------------------

def _invalid_accesses(valgrind_log: str) -> list[str]:
    """valgrind's reports of invalid reads, writes and frees, each as one text block."""
    lines = [re.sub(r"^==\d+== ?", "", line) for line in valgrind_log.splitlines() if re.match(r"^==\d+==", line)]
    records = "\n".join(lines).split("\n\n")
    kinds = ("Invalid read", "Invalid write", "Invalid free", "Mismatched free")
    return [r.strip()[:1500] for r in records if r.strip().startswith(kinds)]


@pytest.mark.slow
def test_valgrind_finds_no_invalid_access_in_one_fmu_per_kind(cases, c_host, tmp_path):
    if shutil.which("valgrind") is None:
        pytest.skip("valgrind is not installed")
    by_kind = {}
    for case in cases:
        by_kind.setdefault(case.kind, case)
    assert set(by_kind) == {"plant", "controller", "reference"}, f"kinds found: {sorted(by_kind)}"
    valgrind = ["valgrind", "--undef-value-errors=no", f"--suppressions={VALGRIND_SUPPRESSIONS}"]
    runs = [(f"C host, {case.name}", valgrind + case.c_host_command(c_host), case.c_host_input(),
             _c_host_env(PYTHONMALLOC="malloc"))  # Python's own allocator hides blocks from valgrind
            for case in by_kind.values()]
    plant = by_kind["plant"]
    runs.append((f"fmpy.simulate_fmu, {plant.name}",
                 valgrind + [sys.executable, "-c", SIMULATE_THEN_WORK, str(plant.fmu)], None,
                 dict(os.environ, PYTHONMALLOC="malloc")))

    def run(item):
        label, command, stdin, env = item
        p = subprocess.run(command, input=stdin, capture_output=True, text=True, timeout=300, env=env)
        return label, p

    problems = []
    for label, p in _parallel(run, runs):
        if p.returncode != 0:
            problems.append(f"{label}: exit {p.returncode}: {p.stderr.strip()[-500:]}")
        problems += [f"{label}: {block}" for block in _invalid_accesses(p.stderr)]
    assert not problems, "\n\n".join(problems)
