"""The FMI 3.0 archives of the native FMUs (fmus/native/fmi3/): the same models on the FMI 3.0 front
of the package's one FMI layer.

- Each validates (fmpy, the FMI 3.0 schemas of the modelDescription and the buildDescription) and
  declares exactly its FMI 2.0 twin's variables, plus the independent variable time;
- fmpy simulates each over its default experiment (at most 2 s) exactly as the FMI 2.0 archive,
  on the same inputs;
- a saved, serialised and restored state reproduces a run, in the same and in a fresh instance;
- misuse returns fmi3Error with the layer's messages, and leaves the instance where the standard
  says (Terminated after an error);
- a C host with no Python runs them;
- slow group: every x86_64-windows binary under wine, in a C host built with mingw-w64, gives the
  x86_64-linux outputs to 1e-12; valgrind finds no invalid access and no leak in a run; fmpy compiles every FMU from its sources/buildDescription.xml and
  the result simulates as the shipped binary.
"""
from __future__ import annotations

import ctypes
import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import extract, read_model_description, simulate_fmu
from fmpy.fmi1 import FMICallException
from fmpy.fmi3 import FMU3Slave, fmi3LogMessageCallback
from fmpy.validation import validate_fmu

MODELS = ["TwoMassPlant", "RepetitiveController", "LQController", "PeriodicReference", "ServoAxis",
          "PIDController", "CrossCoupledController", "ContourReference", "ShapedReference"]
FMPY = Path(sys.modules["fmpy"].__file__).parent
C_HOST_SOURCE = Path(__file__).parent / "c_host" / "fmi3_host.c"
TYPES = {"Real": "Float64", "Integer": "Int32", "Boolean": "Boolean", "String": "String"}


@pytest.fixture(scope="module")
def fmi3_dir(fmu_dir):
    import build

    build.build_fmi3(build.build_native())
    return build.FMI3_FMUS


def _interface(description, types=None):
    return [(v.name, v.valueReference, (types or {}).get(v.type, v.type), v.causality, v.variability, v.initial,
             v.start, v.min, v.max, v.unit, v.description)
            for v in description.modelVariables if v.causality != "independent"]


def _schema(name):
    from lxml import etree

    return etree.XMLSchema(etree.parse(str(FMPY / "schema" / "fmi3" / name)))


@pytest.mark.parametrize("name", MODELS)
def test_each_fmi3_fmu_is_valid_and_declares_its_fmi2_twins_variables(fmu_dir, fmi3_dir, name):
    from lxml import etree

    fmu = fmi3_dir / f"{name}.fmu"
    assert validate_fmu(str(fmu)) == []
    with zipfile.ZipFile(fmu) as archive:
        description = etree.fromstring(archive.read("modelDescription.xml"))
        build_description = etree.fromstring(archive.read("sources/buildDescription.xml"))
        names = archive.namelist()
    for schema, document in ((_schema("fmi3ModelDescription.xsd"), description),
                             (_schema("fmi3BuildDescription.xsd"), build_description)):
        assert schema.validate(document), schema.error_log
    ours, twin = read_model_description(str(fmu)), read_model_description(str(fmu_dir / "native" / f"{name}.fmu"))
    assert ours.fmiVersion == "3.0" and ours.instantiationToken != twin.guid
    assert _interface(ours) == _interface(twin, TYPES)
    assert [(v.name, v.unit) for v in ours.modelVariables if v.causality == "independent"] == [("time", "s")]
    assert [(u.variable.name, [d.name for d in u.dependencies]) for u in ours.outputs] == \
        [(u.variable.name, [d.name for d in u.dependencies]) for u in twin.outputs]
    assert [u.variable.name for u in ours.initialUnknowns] == [u.variable.name for u in twin.initialUnknowns]
    assert ours.defaultExperiment.stepSize == twin.defaultExperiment.stepSize == "0.001"
    flags = dict(description.find("CoSimulation").attrib)
    assert flags == {"modelIdentifier": name, "needsExecutionTool": "false",
                     "canBeInstantiatedOnlyOncePerProcess": "false", "canGetAndSetFMUState": "true",
                     "canSerializeFMUState": "true", "providesDirectionalDerivatives": "false",
                     "canHandleVariableCommunicationStepSize": "true", "maxOutputDerivativeOrder": "0",
                     "providesIntermediateUpdate": "false", "mightReturnEarlyFromDoStep": "false",
                     "hasEventMode": "false"}
    # x86_64-windows and aarch64-linux wherever their cross compilers are installed (CI installs
    # them; the slow group runs each under wine and qemu-aarch64)
    windows = {f"binaries/x86_64-windows/{name}.dll"} if shutil.which("x86_64-w64-mingw32-gcc") else set()
    arm = {f"binaries/aarch64-linux/{name}.so"} if shutil.which("aarch64-linux-gnu-gcc") else set()
    assert {n for n in names if n.startswith("binaries/")} == {f"binaries/x86_64-linux/{name}.so", *windows, *arm}
    listed = [f.get("name") for f in build_description.iter("SourceFile")]
    assert "fmi3_layer.c" in listed and "layer_core.c" in listed and "fmi2_layer.c" not in listed
    assert all(f"sources/{f}" in names for f in listed) and "sources/fmi2Functions.h" not in names


def _inputs(description, stop):
    """Inputs that move: a sine and a step on each free input, its start value on a bounded one
    (the contour controller's path_type is a code)."""
    inputs = [v for v in description.modelVariables if v.causality == "input"]
    if not inputs:
        return None
    t = np.arange(0.0, stop + 5e-4, 1e-3)
    signals = np.zeros(len(t), dtype=[("time", float)] + [(v.name, float) for v in inputs])
    signals["time"] = t
    for i, v in enumerate(inputs):
        free = v.min is None and v.max is None
        signals[v.name] = 0.1 * np.sin(7.0 * (i + 1) * t) + 0.05 * (t > 0.1) if free else float(v.start)
    return signals


@pytest.mark.parametrize("name", MODELS)
def test_fmpy_simulates_each_fmi3_fmu_as_its_fmi2_archive(fmu_dir, fmi3_dir, name):
    fmi2 = fmu_dir / "native" / f"{name}.fmu"
    description = read_model_description(str(fmi2))
    stop = min(float(description.defaultExperiment.stopTime), 2.0)
    inputs = _inputs(description, stop)
    runs = [simulate_fmu(str(fmu), stop_time=stop, output_interval=1e-3, input=inputs)
            for fmu in (fmi2, fmi3_dir / f"{name}.fmu")]
    assert runs[0].dtype.names == runs[1].dtype.names and len(runs[0]) == round(stop / 1e-3) + 1
    for column in runs[0].dtype.names:
        scale = max(1.0, float(np.max(np.abs(runs[0][column]))))
        assert np.max(np.abs(runs[1][column] - runs[0][column])) <= 1e-12 * scale, column


class Host:
    """One FMI 3.0 instance through fmpy's FMU3Slave, its log messages collected."""

    def __init__(self, fmi3_dir, tmp_path, name="TwoMassPlant", logging_on=True, **instantiate):
        fmu = fmi3_dir / f"{name}.fmu"
        self.description = read_model_description(str(fmu))
        self.vr = {v.name: v.valueReference for v in self.description.modelVariables}
        self.messages = []
        self.slave = FMU3Slave(guid=self.description.instantiationToken, unzipDirectory=extract(str(fmu), str(tmp_path)),
                               modelIdentifier=name, instanceName=name)
        self.slave.instantiate(loggingOn=logging_on, logMessage=self._log, **instantiate)

    def _log(self, environment, status, category, message):
        self.messages.append((status, message.decode()))

    def start(self, stop_time=None):
        self.slave.enterInitializationMode(startTime=0.0, stopTime=stop_time)
        self.slave.exitInitializationMode()
        self.time = 0.0

    def run(self, inputs, output="x1"):
        values = []
        for u in inputs:
            self.slave.setFloat64([self.vr["u"]], [u])
            self.slave.doStep(self.time, 1e-3)
            self.time += 1e-3
            values.append(self.slave.getFloat64([self.vr[output]])[0])
        return values

    def refused(self, call, *arguments):
        """The call raises fmi3Error; returns the last message logged."""
        with pytest.raises(FMICallException) as raised:
            call(*arguments)
        assert raised.value.status == 3
        return self.messages[-1][1]

    def close(self):
        self.slave.freeInstance()


def test_a_saved_and_serialised_state_reproduces_a_run(fmi3_dir, tmp_path):
    inputs = np.sin(np.arange(300) * 0.02)
    host = Host(fmi3_dir, tmp_path / "a")
    host.start()
    host.run(inputs[:100])
    state = host.slave.getFMUState()
    serialised = host.slave.serializeFMUState(state)
    first = host.run(inputs[100:])
    host.slave.setFMUState(state)
    host.time = 0.1
    assert host.slave.getFloat64([host.vr["time"]]) == [pytest.approx(0.1, abs=1e-15)]
    assert host.run(inputs[100:]) == first
    host.slave.freeFMUState(state)
    host.close()
    fresh = Host(fmi3_dir, tmp_path / "b")
    fresh.start()
    restored = fresh.slave.deserializeFMUState(serialised)
    fresh.slave.setFMUState(restored)
    fresh.time = 0.1
    assert fresh.run(inputs[100:]) == first and first[-1] != 0.0
    fresh.slave.freeFMUState(restored)
    fresh.close()


def test_misuse_returns_fmi3_error_with_the_layers_messages(fmu_dir, fmi3_dir, tmp_path):
    host = Host(fmi3_dir, tmp_path / "plant")
    slave, vr = host.slave, host.vr
    # Instantiated: start values can be read (the standard's table of that state), nothing else
    assert slave.getFloat64([vr["m1"], vr["u"]]) == [2.5, 0.0]
    assert host.refused(slave.getFloat64, [vr["x1"]]) == (
        "fmi3GetFloat64: x1 has no start value to read in state Instantiated; it is calculated from initialisation "
        "on (inputs and parameters can be read before)")
    slave.reset()
    assert host.refused(slave.doStep, 0.0, 1e-3) == \
        "fmi3DoStep is not allowed in state Instantiated (allowed in: Step Mode)"
    # an error leaves the instance Terminated (FMI 3.0, "Super State: FMU State Settable"): values readable, no step
    assert slave.getFloat64([vr["x1"]]) == [0.0]
    assert host.refused(slave.doStep, 0.0, 1e-3) == "fmi3DoStep is not allowed in state Terminated (allowed in: Step Mode)"
    slave.reset()
    assert host.refused(slave.setFloat64, [vr["m1"]], [-1.0]) == \
        "fmi3SetFloat64: m1 = -1 kg is out of range; allowed: (0, inf] kg"
    slave.reset()
    host.start(stop_time=0.002)
    assert host.refused(slave.doStep, 0.0, float("nan")) == \
        "fmi3DoStep: communicationStepSize = nan; allowed: (0, inf) s, finite"
    slave.reset()
    host.start(stop_time=0.002)
    assert host.refused(slave.getFloat64, [999]) == "fmi3GetFloat64: no variable of TwoMassPlant has value reference 999"
    slave.reset()
    host.start(stop_time=0.002)
    assert host.refused(slave.getInt32, [vr["x1"]]) == \
        f"fmi3GetInt32: value reference {vr['x1']} is x1, a Float64 variable, not Int32"
    slave.reset()
    host.start(stop_time=0.002)
    host.run([0.0, 0.0])
    assert host.refused(slave.doStep, 0.002, 1e-3).startswith(
        "fmi3DoStep: the step would end at 0.0030000000000000001 s, past the stopTime 0.002 s")
    slave.reset()
    assert host.refused(slave.enterEventMode) == \
        "fmi3EnterEventMode is not supported: this FMU has no Event Mode (hasEventMode is false)"
    slave.reset()
    from fmpy.fmi2 import FMU2Slave

    fmi2 = fmu_dir / "native" / "TwoMassPlant.fmu"
    twin = FMU2Slave(guid=read_model_description(str(fmi2)).guid, unzipDirectory=extract(str(fmi2), str(tmp_path / "2")),
                     modelIdentifier="TwoMassPlant", instanceName="twin")
    twin.instantiate()
    foreign = twin.serializeFMUstate(twin.getFMUstate())
    twin.freeInstance()
    assert host.refused(slave.deserializeFMUState, foreign) == (
        "fmi3DeserializeFMUState: the buffer is refused: it is the state of GUID "
        f"'{read_model_description(str(fmi2)).guid}', not of GUID '{host.description.instantiationToken}'")
    host.close()


def test_what_the_fmu_cannot_honour_is_refused_at_instantiation(fmi3_dir, tmp_path):
    with pytest.raises(Exception, match="Failed to instantiate"):
        Host(fmi3_dir, tmp_path / "a", eventModeUsed=True)
    messages = []
    callback = fmi3LogMessageCallback(lambda environment, status, category, message: messages.append(message.decode()))
    unpacked = Path(extract(str(fmi3_dir / "ServoAxis.fmu"), str(tmp_path / "b")))
    library = ctypes.CDLL(str(unpacked / "binaries" / "x86_64-linux" / "ServoAxis.so"))
    library.fmi3InstantiateModelExchange.restype = ctypes.c_void_p
    token = read_model_description(str(unpacked)).instantiationToken.encode()
    assert library.fmi3InstantiateModelExchange(b"me", token, None, False, True, None, callback) is None
    assert messages == ["fmi3InstantiateModelExchange: ServoAxis is a Co-Simulation FMU only; use "
                        "fmi3InstantiateCoSimulation"]


def test_with_logging_off_not_even_an_error_reaches_the_host(fmi3_dir, tmp_path):
    """FMI 3.0, fmi3InstantiateXXX: loggingOn = fmi3False means the log callback is never called."""
    quiet = Host(fmi3_dir, tmp_path / "a", logging_on=False)
    with pytest.raises(FMICallException):
        quiet.slave.doStep(0.0, 1e-3)
    assert quiet.messages == []
    quiet.close()
    # the standard's example: every category off, then one on
    selective = Host(fmi3_dir, tmp_path / "b")
    selective.slave.setDebugLogging(False, [])
    selective.slave.setDebugLogging(True, ["logStatusWarning"])
    with pytest.raises(FMICallException):
        selective.slave.doStep(0.0, 1e-3)
    assert selective.messages == []
    selective.slave.setDebugLogging(True, ["logStatusError"])
    with pytest.raises(FMICallException):
        selective.slave.doStep(0.0, 1e-3)
    assert selective.messages == [(3, "fmi3DoStep is not allowed in state Terminated (allowed in: Step Mode)")]
    assert selective.refused(selective.slave.setDebugLogging, True, ["logEvents"]) == \
        "fmi3SetDebugLogging: 'logEvents' is not a log category of TwoMassPlant (logStatusWarning, " \
        "logStatusDiscard, logStatusError, logStatusFatal, logAll)"
    selective.close()


@pytest.fixture(scope="module")
def c_hosts(tmp_path_factory):
    """tests/c_host/fmi3_host.c for x86_64-linux, and for x86_64-windows where mingw-w64 is installed."""
    folder = tmp_path_factory.mktemp("hosts")
    hosts = {"x86_64-linux": folder / "fmi3_host"}
    headers = str(FMPY / "c-code")
    subprocess.run([os.environ.get("CC", "gcc"), "-O1", "-Wall", "-Wextra", "-Werror", "-I", headers,
                    str(C_HOST_SOURCE), "-o", str(hosts["x86_64-linux"]), "-ldl"], check=True)
    if shutil.which("x86_64-w64-mingw32-gcc"):
        hosts["x86_64-windows"] = folder / "fmi3_host.exe"
        subprocess.run(["x86_64-w64-mingw32-gcc", "-O1", "-Wall", "-Wextra", "-Werror", "-I", headers,
                        str(C_HOST_SOURCE), "-o", str(hosts["x86_64-windows"])], check=True)
    return hosts


def _host_run(host, unpacked, name, platform, steps=300, wrapper=()):
    description = read_model_description(str(unpacked))
    real = [v for v in description.modelVariables if v.type == "Float64"]
    inputs = [v.valueReference for v in real if v.causality == "input" and v.min is None]
    outputs = [v.valueReference for v in real if v.causality == "output"]
    t = np.arange(steps) * 1e-3
    rows = np.column_stack([0.1 * np.sin(7.0 * (i + 1) * t) + 0.05 * (t > 0.1) for i in range(len(inputs))]) \
        if inputs else np.zeros((steps, 0))
    binary = unpacked / "binaries" / platform / f"{name}{'.dll' if platform == 'x86_64-windows' else '.so'}"
    command = [str(host), str(binary), str(unpacked / "resources") + os.sep, description.instantiationToken, "0.001",
               ",".join(map(str, inputs)) or "-", ",".join(map(str, outputs)) or "-"]
    if platform == "x86_64-windows":
        command = ["wine", *command]
    done = subprocess.run([*wrapper, *command], input="".join(" ".join(repr(float(u)) for u in row) + "\n" for row in rows),
                          capture_output=True, text=True, timeout=300, env=dict(os.environ, WINEDEBUG="-all"))
    assert done.returncode == 0, (name, platform, done.stderr[-2000:])
    return np.array([[float(x) for x in line.split()] for line in done.stdout.splitlines()])


def test_a_c_host_without_python_runs_an_fmi3_fmu(fmu_dir, fmi3_dir, c_hosts, tmp_path):
    unpacked = Path(extract(str(fmi3_dir / "TwoMassPlant.fmu"), str(tmp_path / "plant")))
    outputs = _host_run(c_hosts["x86_64-linux"], unpacked, "TwoMassPlant", "x86_64-linux")
    fmi2 = simulate_fmu(str(fmu_dir / "native" / "TwoMassPlant.fmu"), stop_time=0.3, output_interval=1e-3,
                        input=_inputs(read_model_description(str(unpacked)), 0.3))
    assert outputs.shape == (301, 6) and np.max(np.abs(outputs[:, 1])) > 0
    assert np.max(np.abs(outputs[:, 1] - fmi2["x1"])) <= 1e-12 * max(1.0, np.max(np.abs(fmi2["x1"])))


@pytest.mark.slow
@pytest.mark.parametrize("name", MODELS)
def test_every_x86_64_windows_binary_runs_under_wine_and_gives_the_linux_outputs(fmi3_dir, c_hosts, tmp_path, name):
    if "x86_64-windows" not in c_hosts or shutil.which("wine") is None:
        pytest.fail("the x86_64-windows test needs mingw-w64 and wine (apt-get install mingw-w64 wine)")
    unpacked = Path(extract(str(fmi3_dir / f"{name}.fmu"), str(tmp_path / name)))
    linux = _host_run(c_hosts["x86_64-linux"], unpacked, name, "x86_64-linux")
    windows = _host_run(c_hosts["x86_64-windows"], unpacked, name, "x86_64-windows")
    assert linux.shape == windows.shape and linux.shape[0] == 301
    scale = np.maximum(1.0, np.max(np.abs(linux), axis=0))
    assert np.all(np.abs(windows - linux) <= 1e-12 * scale), float(np.max(np.abs(windows - linux) / scale))


@pytest.mark.slow
@pytest.mark.parametrize("name", MODELS)
def test_valgrind_finds_no_invalid_access_and_no_leak_in_a_run_of_each_fmi3_fmu(fmi3_dir, c_hosts, tmp_path, name):
    if shutil.which("valgrind") is None:
        pytest.fail("the valgrind test needs valgrind (apt-get install valgrind)")
    unpacked = Path(extract(str(fmi3_dir / f"{name}.fmu"), str(tmp_path / name)))
    outputs = _host_run(c_hosts["x86_64-linux"], unpacked, name, "x86_64-linux",
                        wrapper=("valgrind", "-q", "--leak-check=full", "--errors-for-leak-kinds=definite,indirect",
                                 "--error-exitcode=9"))
    assert outputs.shape[0] == 301


@pytest.mark.slow
@pytest.mark.parametrize("name", MODELS)
def test_every_fmi3_fmu_compiles_from_its_build_description_with_fmpy_and_simulates_as_shipped(fmi3_dir, tmp_path,
                                                                                               name):
    from fmpy.build import build_platform_binary

    unpacked = Path(extract(str(fmi3_dir / f"{name}.fmu"), str(tmp_path / "unpacked")))
    shipped = simulate_fmu(str(unpacked), stop_time=0.3, output_interval=1e-3)
    (unpacked / "binaries" / "x86_64-linux" / f"{name}.so").unlink()
    build_dir = tmp_path / "build"
    build_dir.mkdir()
    build_platform_binary(unpacked, build_dir)
    assert (unpacked / "binaries" / "x86_64-linux" / f"{name}.so").is_file()
    compiled = simulate_fmu(str(unpacked), stop_time=0.3, output_interval=1e-3)
    for column in shipped.dtype.names:
        np.testing.assert_allclose(compiled[column], shipped[column], rtol=1e-12, atol=1e-15, err_msg=column)
