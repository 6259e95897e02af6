"""The papers' closed loops as native FMUs (fmus/native/<Loop>.fmu: models/closed_loop.c under
the package's FMI layer, built by fmi_export.native from the Python loop FMUs).

- Each validates (fmpy, the FMI 2.0 schema) and declares exactly the Python loop FMU's variables;
- at a 1 ms and a 10 ms communication step it equals our ordered master over the native single
  FMUs to 1e-12 (and the Python loop FMU's ordered master over the Python FMUs to the twins'
  rounding), and differs from the Jacobi master, so the comparison could fail;
- its state saves, restores and serialises to reproduce a run; a state whose sizes do not match
  is refused and leaves the components as they were; a step off the internal grid or too long is
  refused;
- slow group: the win64 binary under wine gives the linux64 outputs to 1e-12, and a C host's
  whole life cycle of each loop is clean under valgrind (fmpy's compile of each loop from its
  sources is tests/test_native_fmus.py's, with every native FMU).
"""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
import zipfile
from ctypes import byref
from pathlib import Path

import numpy as np
import pytest

import saved_state
from fmpy import extract, read_model_description, simulate_fmu
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE
from fmpy.logging import addLoggerProxy
from fmpy.validation import validate_fmu

from cosim.loop_fmus import LOOPS, with_fmu_dir
from cosim.master import simulate
from cosim.system import Component

sys.path.insert(0, str(Path(__file__).parent))
from fault_campaign import run_in_subprocess  # noqa: E402

TOLERANCE = 1e-12
#: the stretch of each loop compared with the master: long enough for a Jacobi loop to drift
STOP_S = {"RepetitiveLoop": 2.0, "ShapedPIDLoop": 2.0, "ContourLoop": 1.0}
BY_NAME = {loop.name: loop for loop in LOOPS}
C_HOST_SOURCE = Path(__file__).parent / "c_host" / "fmi2_host.c"
HEADERS = Path(sys.modules["fmpy"].__file__).parent / "c-code"


@pytest.fixture(scope="module")
def native_dir(fmu_dir):
    import build

    build.build_native_loops()
    return build.NATIVE_FMUS


@pytest.fixture(scope="module")
def master_runs(native_dir):
    """Our master over STOP_S of every loop on the native single FMUs, ordered and jacobi."""
    return {loop.name: {algorithm: simulate(with_fmu_dir(loop.system(), native_dir), STOP_S[loop.name],
                                            algorithm=algorithm)
                        for algorithm in ("ordered", "jacobi")} for loop in LOOPS}


def _interface(description):
    return [(v.name, v.valueReference, v.type, v.causality, v.variability, v.initial, v.start, v.min, v.max,
             v.unit, v.description) for v in description.modelVariables]


@pytest.mark.parametrize("name", BY_NAME)
def test_each_native_loop_fmu_is_valid_and_declares_the_python_loop_fmus_variables(fmu_dir, native_dir, name):
    import fmpy
    from lxml import etree

    native = native_dir / f"{name}.fmu"
    assert validate_fmu(str(native)) == []
    schema = etree.XMLSchema(etree.parse(str(Path(fmpy.__file__).parent / "schema" / "fmi2" /
                                             "fmi2ModelDescription.xsd")))
    with zipfile.ZipFile(native) as archive:
        assert schema.validate(etree.fromstring(archive.read("modelDescription.xml"))), schema.error_log
        names = archive.namelist()
    ours, python = read_model_description(str(native)), read_model_description(str(fmu_dir / f"{name}.fmu"))
    assert _interface(ours) == _interface(python)
    assert [(u.variable.name, [d.name for d in u.dependencies]) for u in ours.outputs] == \
        [(u.variable.name, [d.name for d in u.dependencies]) for u in python.outputs]
    assert ours.defaultExperiment.stopTime == python.defaultExperiment.stopTime
    assert ours.coSimulation.needsExecutionTool is False and ours.guid != python.guid
    assert ours.coSimulation.canGetAndSetFMUstate and ours.coSimulation.canSerializeFMUstate
    platforms = {"linux64": ".so", **({"win64": ".dll"} if shutil.which("x86_64-w64-mingw32-gcc") else {}),
                 **({"aarch64-linux": ".so"} if shutil.which("aarch64-linux-gnu-gcc") else {})}
    assert {n for n in names if n.startswith("binaries/")} == {f"binaries/{p}/{name}{s}" for p, s in platforms.items()}
    listed = ours.buildConfigurations[0].sourceFileSets[0].sourceFiles
    models = {Path(c.fmu).stem for c in BY_NAME[name].system().components.values()}
    assert set(listed) == {"fmi2_layer.c", "layer_core.c", "layer_services.c", "closed_loop.c", "native_math.c",
                           *(f"component_{m}.c" for m in models),
                           *(["pid_law.c"] if models & {"PIDController", "CrossCoupledController"} else [])}
    assert all(f"sources/{f}" in names for f in listed)
    assert not any(n.startswith("resources/") for n in names)


def test_the_native_loop_binaries_need_no_python(native_dir, tmp_path):
    for loop in LOOPS:
        binary = Path(extract(str(native_dir / f"{loop.name}.fmu"), str(tmp_path / loop.name))) / "binaries" / "linux64"
        needed = subprocess.run(["readelf", "-d", str(binary / f"{loop.name}.so")], capture_output=True, text=True,
                                check=True).stdout
        libraries = sorted(line.split("[")[1].rstrip("]") for line in needed.splitlines() if "(NEEDED)" in line)
        assert libraries == ["libc.so.6", "libm.so.6"], (loop.name, libraries)


@pytest.mark.parametrize("interval", [1e-3, 1e-2])
@pytest.mark.parametrize("name", BY_NAME)
def test_each_native_loop_fmu_equals_the_ordered_master(native_dir, master_runs, name, interval):
    loop = BY_NAME[name]
    result = simulate_fmu(str(native_dir / f"{name}.fmu"), stop_time=STOP_S[name], output_interval=interval)
    ordered, jacobi = master_runs[name]["ordered"], master_runs[name]["jacobi"]
    every = round(interval / 1e-3)
    np.testing.assert_allclose(result["time"], ordered.time[::every], rtol=0, atol=1e-12)
    for output in loop.outputs:
        np.testing.assert_allclose(result[output], ordered[loop.outputs[output]][::every], rtol=0,
                                   atol=TOLERANCE, err_msg=output)
    # and the ordered loop is not the Jacobi loop: the test could tell them apart
    assert max(float(np.max(np.abs(result[o] - jacobi[loop.outputs[o]][::every]))) for o in loop.outputs) > 1e-3


@pytest.mark.parametrize("name", BY_NAME)
def test_each_native_loop_fmu_equals_the_python_loop_fmu_to_the_twins_rounding(fmu_dir, native_dir, name):
    """The C twins and the Python models differ in the last bits (tests/test_native_fmus.py); in
    a closed loop that stays within 1e-12 of each signal's size."""
    runs = [simulate_fmu(str(folder / f"{name}.fmu"), stop_time=STOP_S[name], output_interval=1e-2)
            for folder in (fmu_dir, native_dir)]
    for output in BY_NAME[name].outputs:
        python, native = runs[0][output], runs[1][output]
        scale = max(1.0, float(np.max(np.abs(python))))
        assert float(np.max(np.abs(native - python))) <= TOLERANCE * scale, output


class _Logged:
    """An FMU2Slave of an unpacked FMU whose log messages are kept."""

    def __init__(self, unpacked: Path, name: str, initialise=None):
        self.messages: list[str] = []
        self.callbacks = fmi2CallbackFunctions()
        self.callbacks.logger = fmi2CallbackLoggerTYPE(
            lambda environment, instance, status, category, message: self.messages.append(message.decode()))
        addLoggerProxy(byref(self.callbacks))
        self.description = read_model_description(str(unpacked))
        self.fmu = FMU2Slave(guid=self.description.guid, unzipDirectory=str(unpacked), modelIdentifier=name,
                             instanceName="loop")
        self.outputs = [v.valueReference for v in self.description.modelVariables if v.causality == "output"]
        self.fmu.instantiate(callbacks=self.callbacks)
        self.fmu.setupExperiment(startTime=0.0)
        self.fmu.enterInitializationMode()
        if initialise is not None:
            initialise(self.fmu, {v.name: v.valueReference for v in self.description.modelVariables})
        self.fmu.exitInitializationMode()

    def run(self, k0: int, k1: int, h: float = 1e-2) -> np.ndarray:
        rows = []
        for k in range(k0, k1):
            self.fmu.doStep(k * h, h)
            rows.append(self.fmu.getReal(self.outputs))
        return np.array(rows)


@pytest.mark.parametrize("name", BY_NAME)
def test_a_restored_native_loop_state_reproduces_the_run(native_dir, tmp_path, name):
    loop = _Logged(Path(extract(str(native_dir / f"{name}.fmu"), str(tmp_path))), name)
    try:
        loop.run(0, 30)
        saved = loop.fmu.getFMUstate()
        serialised = loop.fmu.serializeFMUstate(saved)
        first = loop.run(30, 60)
        loop.fmu.setFMUstate(saved)
        np.testing.assert_array_equal(loop.run(30, 60), first)
        loop.fmu.setFMUstate(loop.fmu.deSerializeFMUstate(serialised))
        np.testing.assert_array_equal(loop.run(30, 60), first)
        assert np.max(np.abs(first[-1] - first[0])) > 0  # the run moved: a stale state would show
        loop.fmu.freeFMUstate(saved)
        loop.fmu.terminate()
    finally:
        loop.fmu.freeInstance()


def test_parameters_set_in_initialisation_mode_reach_the_components(native_dir, tmp_path):
    """Set after entering initialisation (the components exist already): the loop runs as the
    master over single FMUs given those parameters."""
    def initialise(fmu, vr):
        fmu.setReal([vr["plant.m1"], vr["ctrl.c2"]], [3.0, 800.0])
        fmu.setInteger([vr["ctrl.N"]], [500])
        fmu.setBoolean([vr["plant.limit_enabled"]], [True])

    loop = _Logged(Path(extract(str(native_dir / "RepetitiveLoop.fmu"), str(tmp_path))), "RepetitiveLoop",
                   initialise)
    try:
        rows = loop.run(0, 100)
    finally:
        loop.fmu.freeInstance()
    system = with_fmu_dir(BY_NAME["RepetitiveLoop"].system(), native_dir)
    changed = {"plant": {"m1": 3.0, "limit_enabled": True}, "ctrl": {"c2": 800.0, "N": 500}}
    for name, parameters in changed.items():
        system = system.replace(name, Component(system.components[name].fmu,
                                                {**system.components[name].parameters, **parameters}))
    master = simulate(system, 1.0)
    default = simulate(with_fmu_dir(BY_NAME["RepetitiveLoop"].system(), native_dir), 1.0)
    names = [v.name for v in loop.description.modelVariables if v.causality == "output"]
    for column, output in enumerate(names):
        source = BY_NAME["RepetitiveLoop"].outputs[output]
        np.testing.assert_allclose(rows[:, column], master[source][10::10], rtol=0, atol=TOLERANCE, err_msg=output)
    assert float(np.max(np.abs(rows[:, names.index("x1")] - default["plant.x1"][10::10]))) > 1e-3


def test_a_state_whose_sizes_do_not_match_is_refused_and_the_loop_is_left_as_it_was(native_dir, tmp_path):
    """The controller's payload one value short, its size field, the layer's header and checksum
    agreeing (a crafted state): the RepetitiveController refuses it and the loop is as it was."""
    loop = _Logged(Path(extract(str(native_dir / "RepetitiveLoop.fmu"), str(tmp_path))), "RepetitiveLoop")
    try:
        loop.run(0, 30)
        state = bytes(loop.fmu.serializeFMUstate(loop.fmu.getFMUstate()))
        loop.run(30, 40)
        before = bytes(loop.fmu.serializeFMUstate(loop.fmu.getFMUstate()))
        data = saved_state.payload(state)
        parameters = sum(v.causality == "parameter" for v in loop.description.modelVariables)
        reference = 16 + 8 * parameters  # after the loop's flags, start time and parameters
        reference_size = int.from_bytes(data[reference:reference + 8], "little")
        controller = reference + 8 + reference_size  # the controller's size field
        controller_size = int.from_bytes(data[controller:controller + 8], "little")
        end = controller + 8 + controller_size
        short = (data[:controller] + (controller_size - 8).to_bytes(8, "little") + data[controller + 8:end - 8]
                 + data[end:])
        with pytest.raises(FMICallException):
            loop.fmu.setFMUstate(loop.fmu.deSerializeFMUstate(saved_state.sealed(state, short)))
        assert any("RepetitiveController state: its" in m and "end before its last value" in m
                   for m in loop.messages), loop.messages
        assert any("component ctrl (RepetitiveController) refused its saved state" in m for m in loop.messages)
        after = bytes(loop.fmu.serializeFMUstate(loop.fmu.getFMUstate()))
        assert saved_state.payload(after) == saved_state.payload(before)
        del loop.messages[:]
        with pytest.raises(FMICallException):
            loop.fmu.setFMUstate(loop.fmu.deSerializeFMUstate(saved_state.sealed(state, data + b"\0" * 8)))
        assert any("RepetitiveLoop state: 8 bytes follow its last value" in m for m in loop.messages), loop.messages
    finally:
        loop.fmu.freeInstance()


#: steps a loop FMU refuses, with the message both closed_loop.py and closed_loop.c give
REFUSED_STEPS = [(1e9, "communicationStepSize = 1e+09 s is more than one step runs (100 s at most); step more often"),
                 (1.5e-3, "communicationStepSize = 0.0015 s is not a whole multiple of the loop's internal step "
                          "0.001 s"),
                 (4e-4, "communicationStepSize = 0.0004 s is not a whole multiple of the loop's internal step "
                        "0.001 s")]


@pytest.mark.parametrize("flavour", ["native", "python"])
def test_a_loop_fmu_refuses_a_step_it_cannot_take_with_the_python_loops_message(fmu_dir, native_dir, tmp_path,
                                                                                 flavour):
    fmu = str((native_dir if flavour == "native" else fmu_dir) / "RepetitiveLoop.fmu")
    calls = []
    for h, _ in REFUSED_STEPS:  # each on a fresh start: a refused step leaves the instance in error
        calls += [["reset"], ["setup", 0.0], ["enter"], ["exit"], ["step", 0.0, h, True]]
    results = run_in_subprocess({"fmu": fmu, "unpacked": str(extract(fmu, str(tmp_path))), "calls": calls})
    steps = [r for r in results if r["call"] == "step"]
    assert [r["status"] for r in steps] == [3] * len(REFUSED_STEPS)
    for (h, message), result in zip(REFUSED_STEPS, steps):
        assert any(message in m for m in result["messages"]), (h, result["messages"])


def test_a_link_that_carries_a_value_the_input_refuses_fails_the_step_as_the_python_loop_does(fmu_dir, native_dir,
                                                                                               tmp_path):
    """C1 = 1e9 V/m makes paper 000's loop blow up: u overflows to -inf, which the plant's input
    refuses, in the same doStep in both loop FMUs (the Python one's setter raises)."""
    failures = {}
    for flavour, folder in (("python", fmu_dir), ("native", native_dir)):
        fmu = str(folder / "RepetitiveLoop.fmu")
        unpacked = str(extract(fmu, str(tmp_path / flavour)))
        c1_b0 = next(v.valueReference for v in read_model_description(unpacked).modelVariables
                     if v.name == "ctrl.c1_b0")
        calls = [["setup", 0.0], ["set_real", [c1_b0], [1e9]], ["enter"], ["exit"], *[["step", 0.0, 1e-2, True]] * 30]
        results = run_in_subprocess({"fmu": fmu, "unpacked": unpacked, "calls": calls})
        failures[flavour] = next((i, r["messages"]) for i, r in enumerate(results) if r["status"])
    assert failures["native"][0] == failures["python"][0] > 4  # a step, not the set-up
    assert "plant.u = -inf (from ctrl.u) is not finite" in failures["native"][1]
    assert any("u = -inf is not finite" in m for m in failures["python"][1])


def test_a_native_loop_starting_later_steps_on_its_own_grid(native_dir, tmp_path):
    """Started at t0 = 0.25 s, the loop's internal times are t0 + n h, as the master's: its run is
    the master's run from 0.25 s."""
    loop = BY_NAME["ContourLoop"]
    result = simulate_fmu(str(native_dir / "ContourLoop.fmu"), start_time=0.25, stop_time=0.5, output_interval=1e-2)
    master = simulate(with_fmu_dir(loop.system(), native_dir), 0.5, start_time=0.25)
    for output, source in loop.outputs.items():
        np.testing.assert_allclose(result[output], master[source][::10], rtol=0, atol=TOLERANCE, err_msg=output)


def _host(compiler: str, output: Path) -> Path:
    subprocess.run([compiler, "-O1", "-Wall", "-Wextra", "-Werror", "-I", str(HEADERS), str(C_HOST_SOURCE), "-o",
                    str(output), *(["-ldl"] if output.suffix != ".exe" else [])], check=True)
    return output


def _host_run(host: Path, unpacked: Path, name: str, platform: str, steps: int = 100) -> np.ndarray:
    description = read_model_description(str(unpacked))
    outputs = [v.valueReference for v in description.modelVariables if v.causality == "output"]
    binary = unpacked / "binaries" / platform / f"{name}{'.dll' if platform == 'win64' else '.so'}"
    command = [str(host), str(binary), (unpacked / "resources").as_uri(), description.guid, "0.01", "-",
               ",".join(map(str, outputs))]
    done = subprocess.run(["wine", *command] if platform == "win64" else command, input="\n" * steps,
                          capture_output=True, text=True, timeout=300, env=dict(os.environ, WINEDEBUG="-all"))
    assert done.returncode == 0, (name, platform, done.stderr[-2000:])
    return np.array([[float(x) for x in line.split()] for line in done.stdout.splitlines()])


@pytest.mark.slow
@pytest.mark.parametrize("name", BY_NAME)
def test_the_win64_loop_binary_runs_under_wine_and_gives_the_linux64_outputs(native_dir, tmp_path, name):
    if not shutil.which("x86_64-w64-mingw32-gcc") or shutil.which("wine") is None:
        pytest.fail("the win64 test needs mingw-w64 and wine (apt-get install mingw-w64 wine): .ci/run installs them")
    unpacked = Path(extract(str(native_dir / f"{name}.fmu"), str(tmp_path / name)))
    linux = _host_run(_host(os.environ.get("CC", "gcc"), tmp_path / "fmi2_host"), unpacked, name, "linux64")
    windows = _host_run(_host("x86_64-w64-mingw32-gcc", tmp_path / "fmi2_host.exe"), unpacked, name, "win64")
    assert linux.shape == windows.shape and linux.shape[0] == 101
    assert np.max(np.abs(linux[-1, 1:] - linux[0, 1:])) > 0  # the loop moved
    scale = np.maximum(1.0, np.max(np.abs(linux), axis=0))
    assert np.all(np.abs(windows - linux) <= 1e-12 * scale), float(np.max(np.abs(windows - linux) / scale))


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("valgrind") is None, reason="valgrind not installed")
@pytest.mark.parametrize("name", BY_NAME)
def test_each_native_loop_runs_clean_under_valgrind(native_dir, tmp_path, name):
    """The C host through a whole life cycle of 50 steps of 10 ms: no invalid access, no leak."""
    unpacked = Path(extract(str(native_dir / f"{name}.fmu"), str(tmp_path / name)))
    description = read_model_description(str(unpacked))
    outputs = [v.valueReference for v in description.modelVariables if v.causality == "output"]
    host = _host(os.environ.get("CC", "gcc"), tmp_path / "fmi2_host")
    done = subprocess.run(["valgrind", "--error-exitcode=99", "--leak-check=full", "--errors-for-leak-kinds=all",
                           str(host), str(unpacked / "binaries" / "linux64" / f"{name}.so"),
                           (unpacked / "resources").as_uri(), description.guid, "0.01", "-",
                           ",".join(map(str, outputs))],
                          input="\n" * 50, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    assert len(done.stdout.splitlines()) == 51


@pytest.mark.parametrize("name", BY_NAME)
def test_mutated_and_truncated_saved_states_are_refused_or_loaded_never_a_crash(native_dir, tmp_path, name):
    """300 restores of the loop's serialised state with random bytes changed, some also cut short,
    in one host process: each is refused with a message (fmi2Error) or loads, and the process
    lives through all of them and steps on after the last good one."""
    fmu = str(native_dir / f"{name}.fmu")
    random = np.random.default_rng(12)
    calls = [["setup", 0.0], ["enter"], ["exit"], *[["step", 0.0, 1e-2, True]] * 20, ["save"]]
    for _ in range(300):
        mutations = [[int(p), int(b)] for p, b in zip(random.integers(0, 1 << 20, 3), random.integers(0, 256, 3))]
        calls.append(["serialize_restore", 0, mutations, int(random.integers(0, 1 << 20)) if random.random() < 0.2
                      else 0])
    calls += [["serialize_restore", 0, [], 0], ["step", 0.0, 1e-2, True]]
    results = run_in_subprocess({"fmu": fmu, "unpacked": str(extract(fmu, str(tmp_path))), "calls": calls},
                                timeout=120)
    restores = [r for r in results if r["call"] == "serialize_restore"]
    assert all(r["status"] == 0 or (r["status"] == 3 and r["messages"]) for r in restores)
    # both kinds happen: a changed sample of a delay line is a state too, a changed size is not
    assert 0 < sum(r["status"] == 3 for r in restores) < len(restores)
    assert [r["status"] for r in results[-2:]] == [0, 0]
