"""Fault campaign: every FMU of the package against a hostile host, each probe in a subprocess.

Hypothesis draws call sequences (any FMI call in any order, step sizes and communication points
that are NaN, infinite, negative, huge or off the FMU's time, value references that exist or not,
of the right type or not, values out of range or not finite, saved states restored, mutated,
truncated or made up). Each sequence runs in a fresh process (tests/fault_campaign.py), so a crash
or a hang of an FMU is a failing test, not a dead test session. For every call the test knows from
the FMI 2.0 state machine (section 4.2.4) whether the standard allows it in the state the FMU is
in, and asserts:

- a call the standard does not allow returns fmi2Error, with a message naming the function;
- every fmi2Error or worse comes with a logged message; after it only what the error state allows
  works;
- a successful get of Reals returns finite numbers only;
- the process neither dies nor hangs.

The default profile runs a bounded number of probes; FAULT_CAMPAIGN=full (or
``python tests/fault_campaign.py --full``, every campaign module) runs the long one.
"""
from __future__ import annotations

import base64
import math
import os
import pickle
import struct
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest
from fmpy import extract, read_model_description
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

sys.path.insert(0, str(Path(__file__).parent))
from fault_campaign import run_in_subprocess  # noqa: E402
import saved_state  # noqa: E402

FULL = os.environ.get("FAULT_CAMPAIGN") == "full"
FMUS = ["TwoMassPlant", "RepetitiveController", "LQController", "PeriodicReference", "ServoAxis",
        "PIDController", "CrossCoupledController", "ContourReference", "ShapedReference",
        "RepetitiveLoop", "ShapedPIDLoop", "ContourLoop"]
FMUS += [f"native/{name}" for name in FMUS[:9]]  # the C twins, on the same FMI layer

LIVE = {"instantiated", "initializationMode", "stepComplete", "stepFailed", "terminated", "error"}
GETTABLE = {"initializationMode", "stepComplete", "stepFailed", "terminated", "error"}
SETTABLE = {"instantiated", "initializationMode", "stepComplete"}
ALLOWED = {"setup": {"instantiated"}, "enter": {"instantiated"}, "exit": {"initializationMode"},
           "terminate": {"stepComplete", "stepFailed"}, "reset": LIVE, "step": {"stepComplete"},
           "save": LIVE, "restore": LIVE, "serialize_restore": LIVE, "deserialize": LIVE}
NEXT = {"enter": "initializationMode", "exit": "stepComplete", "terminate": "terminated",
        "reset": "instantiated"}


@pytest.fixture(scope="module")
def unpacked(fmu_dir, tmp_path_factory):
    root = tmp_path_factory.mktemp("campaign")
    unpacked = {}
    for name in FMUS:
        folder = str(extract(str(fmu_dir / f"{name}.fmu"), str(root / name.replace("/", "_"))))
        variables = [(v.name, v.valueReference, v.type) for v in read_model_description(folder).modelVariables]
        unpacked[name] = (str(fmu_dir / f"{name}.fmu"), folder, variables)
    return unpacked


NUMBERS = st.one_of(st.sampled_from([0.0, -0.0, 1e-3, -1e-3, 1.0, -1.0, 1e9, -1e9, 1e308, -1e308, 1e-308,
                                     math.inf, -math.inf, math.nan]),
                    st.floats(allow_nan=True, allow_infinity=True))


def calls_for(variables):
    by_type = {t: [vr for _, vr, kind in variables if kind == t] for t in ("Real", "Integer", "Boolean", "String")}
    any_reference = st.one_of(st.sampled_from([vr for _, vr, _ in variables]),
                              st.integers(0, 2**32 - 1))

    def references(kind):
        return st.lists(st.one_of(st.sampled_from(by_type[kind]) if by_type[kind] else any_reference,
                                  any_reference), min_size=1, max_size=4)

    def get(kind):
        return st.tuples(st.just(f"get_{kind.lower()}"), references(kind))

    def set_(kind, values):
        return references(kind).flatmap(lambda vrs: st.tuples(
            st.just(f"set_{kind.lower()}"), st.just(vrs), st.lists(values, min_size=len(vrs), max_size=len(vrs))))

    step = st.tuples(st.just("step"), st.one_of(st.just(0.0), NUMBERS),
                     st.one_of(st.sampled_from([1e-3, 1e-3, 1e-4, 0.0, -1e-3, 1e9, math.nan, math.inf]), NUMBERS),
                     st.booleans())  # True: the time is an offset from the FMU's time
    plain = st.sampled_from([("enter",), ("exit",), ("terminate",), ("reset",), ("save",)])
    return st.one_of(
        plain, plain, step, step, step,
        st.tuples(st.just("setup"), st.one_of(st.just(0.0), NUMBERS)),
        get("Real"), get("Integer"), get("Boolean"), get("String"),
        set_("Real", NUMBERS), set_("Integer", st.integers(-2**31, 2**31 - 1)), set_("Boolean", st.booleans()),
        st.tuples(st.just("restore"), st.integers(0, 5)),
        st.tuples(st.just("serialize_restore"), st.integers(0, 5),
                  st.lists(st.tuples(st.integers(0, 1 << 20), st.integers(0, 255)), max_size=3),
                  st.integers(0, 1 << 20)),
        st.tuples(st.just("deserialize"), st.binary(max_size=200).map(lambda b: base64.b64encode(b).decode())),
    )


@st.composite
def probes(draw):
    name = draw(st.sampled_from(FMUS))
    return name, draw(st.data())


def expected_state_after(state, call, status, saved_states):
    if status >= 4:
        return "fatal"
    if status == 3:
        return "error"
    name = call[0]
    if name in NEXT:
        return NEXT[name]
    if name == "restore" and saved_states:
        return saved_states[call[1] % len(saved_states)]
    return state


def allowed(state, name):
    if name.startswith("get_"):
        return state in GETTABLE
    if name.startswith("set_"):
        return state in SETTABLE
    return state in ALLOWED[name]


def check_probe(calls, results):
    state, saved_states = "instantiated", []
    for call, result in zip(calls, results):
        name, status = call[0], result["status"]
        where = f"{name}{tuple(call[1:])} in state {state}"
        if status >= 3:
            assert result["messages"], f"{where} returned {status} without a logged message"
        if state == "fatal" or not allowed(state, name):
            if name in ("restore", "serialize_restore") and status == 0:
                pass  # nothing saved yet: the driver made no call
            else:
                assert status == 3, f"{where} is not allowed by FMI 2.0 but returned {status}"
                if state != "fatal":
                    assert any("not allowed in state" in m for m in result["messages"]), result["messages"]
        else:
            assert status in (0, 3), f"{where} returned {status}"
        if result["finite"] is False:
            raise AssertionError(f"{where} returned fmi2OK with a value that is not finite")
        if name == "save" and status == 0:
            saved_states.append(state)
        if name in ("serialize_restore", "deserialize") and status == 0 and state in LIVE:
            state = "unknown"  # restored some saved state; the rest of the sequence is not judged
            break
        if state != "fatal" and (allowed(state, name) or status >= 3):
            state = expected_state_after(state, call, status, saved_states)


@pytest.mark.parametrize("seed_calls", [None])
@settings(max_examples=400 if FULL else 24, deadline=None, derandomize=not FULL,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture,
                                 HealthCheck.data_too_large])
@given(probe=probes())
def test_hostile_call_sequences_get_fmi2_error_never_a_crash(unpacked, seed_calls, probe):
    name, data = probe
    fmu, folder, variables = unpacked[name]
    start = [("setup", 0.0), ("enter",), ("exit",)]
    prefix = data.draw(st.sampled_from([[], start, start + [("step", 0.0, 1e-3, True)] * 3]))
    calls = [list(c) for c in prefix + data.draw(st.lists(calls_for(variables), min_size=1, max_size=12))]
    results = run_in_subprocess({"fmu": fmu, "unpacked": folder, "calls": calls})
    check_probe(calls, results)


# --- the cases of the issue, each pinned ------------------------------------------------------

def _run(unpacked, name, calls):
    fmu, folder, variables = unpacked[name]
    vr = {name: reference for name, reference, _ in variables}

    def named(a):  # variable names in the calls stand for their value references
        return [named(x) for x in a] if isinstance(a, list) else vr[a] if isinstance(a, str) and a in vr else a

    calls = [[c[0], *map(named, c[1:])] for c in calls]
    return run_in_subprocess({"fmu": fmu, "unpacked": folder, "calls": calls})


START = [["setup", 0.0], ["enter"], ["exit"]]


@pytest.mark.parametrize("flavour", ["", "native/"])
def test_a_crafted_pickle_as_saved_state_runs_no_code(unpacked, tmp_path, flavour):
    witness = tmp_path / "pwned"

    class Exploit:
        def __reduce__(self):
            return (os.system, (f"touch {witness}",))

    payload = base64.b64encode(pickle.dumps(Exploit())).decode()
    results = _run(unpacked, f"{flavour}TwoMassPlant", START + [["deserialize", payload]])
    assert results[-1]["status"] == 3
    assert "not a servo-fmu saved state" in results[-1]["messages"][0]
    assert not witness.exists()


def test_another_fmus_state_and_a_truncated_state_are_refused_naming_why(unpacked, fmu_dir, tmp_path):
    from fault_campaign import run_probe  # noqa: F401 (the driver's own format, read back below)

    other = _saved_bytes(unpacked, "PeriodicReference")
    results = _run(unpacked, "TwoMassPlant", START + [["deserialize", base64.b64encode(other).decode()]])
    assert results[-1]["status"] == 3
    assert "it is the state of model identifier 'PeriodicReference', not of model identifier 'TwoMassPlant'" \
        in results[-1]["messages"][0]
    own = _saved_bytes(unpacked, "TwoMassPlant")
    results = _run(unpacked, "TwoMassPlant", START + [["deserialize", base64.b64encode(own[:-7]).decode()]])
    assert results[-1]["status"] == 3 and "declares" in results[-1]["messages"][0]
    flipped = bytearray(own)
    flipped[-3] ^= 0x10  # one bit of the payload
    results = _run(unpacked, "TwoMassPlant", START + [["deserialize", base64.b64encode(bytes(flipped)).decode()]])
    assert results[-1]["status"] == 3
    assert "it was altered (its checksum does not match its bytes)" in results[-1]["messages"][0]
    payload = bytearray(saved_state.payload(own))
    payload[24:32] = struct.pack("<d", -1.0)  # m1, after the flags, the start time and u
    crafted = saved_state.sealed(own, bytes(payload))
    results = _run(unpacked, "TwoMassPlant", START + [["deserialize", base64.b64encode(crafted).decode()]])
    assert results[-1]["status"] == 3
    assert any("TwoMassPlant state: m1 = -1 kg is out of range; allowed: (0, inf] kg" in m
               for m in results[-1]["messages"]), results


def _saved_bytes(unpacked, name):
    script = ("import sys, json; sys.path.insert(0, sys.argv[1]); from fmpy import read_model_description;"
              "from fmpy.fmi2 import FMU2Slave; md = read_model_description(sys.argv[2]);"
              "f = FMU2Slave(guid=md.guid, unzipDirectory=sys.argv[3], modelIdentifier=md.coSimulation.modelIdentifier,"
              " instanceName='s'); f.instantiate(); f.setupExperiment(startTime=0.0); f.enterInitializationMode();"
              "f.exitInitializationMode(); f.doStep(0.0, 1e-3); s = f.getFMUstate();"
              "sys.stdout.buffer.write(bytes(f.serializeFMUstate(s))); f.freeFMUstate(s); f.terminate(); f.freeInstance()")
    fmu, folder, _ = unpacked[name]
    return subprocess.run([sys.executable, "-c", script, str(Path(__file__).parent), fmu, folder],
                          capture_output=True, check=True, timeout=60).stdout


@pytest.mark.parametrize("calls, message", [
    (START[:2] + [["step", 0.0, 1e-3, True]], "fmi2DoStep is not allowed in state initializationMode"),
    ([["step", 0.0, 1e-3, True]], "fmi2DoStep is not allowed in state instantiated"),
    (START + [["terminate"], ["step", 0.0, 1e-3, True]], "fmi2DoStep is not allowed in state terminated"),
    (START + [["step", 0.0, math.nan, True]], "communicationStepSize = nan"),
    (START + [["step", 0.0, 0.0, True]], "communicationStepSize = 0"),
    (START + [["step", 0.0, -1e-3, True]], "communicationStepSize = -0.001"),
    (START + [["step", math.nan, 1e-3, False]], "currentCommunicationPoint = nan"),
    (START + [["step", 0.0, 1e-3, True], ["step", 0.0, 1e-3, False]], "is not the FMU's time"),
    ([["setup", 0.0], ["enter"], ["enter"]], "fmi2EnterInitializationMode is not allowed in state initializationMode"),
    ([["setup", 0.0], ["exit"]], "fmi2ExitInitializationMode is not allowed in state instantiated"),
    ([["get_real", [1]]], "fmi2GetReal is not allowed in state instantiated"),
    (START + [["get_real", [99999]]], "no variable of TwoMassPlant has value reference 99999"),
    (START + [["get_integer", ["m1"]]], "is m1, a Real variable, not Integer"),
    (START + [["set_real", ["x1"], [1.0]]], "x1 is an output and cannot be set"),
    ([["setup", 0.0], ["set_real", ["m1"], [-1.0]]], "m1 = -1 kg is out of range; allowed: (0, inf] kg"),
    ([["setup", 0.0], ["set_real", ["u"], [math.nan]]], "u = nan is not finite"),
])
@pytest.mark.parametrize("flavour", ["", "native/"])
def test_each_misuse_of_the_issue_gets_fmi2_error_naming_it(unpacked, calls, message, flavour):
    results = _run(unpacked, f"{flavour}TwoMassPlant", calls)
    assert results[-1]["status"] == 3, results
    assert any(message in m for m in results[-1]["messages"]), results[-1]["messages"]


@pytest.mark.parametrize("name, parameter, value", [
    ("TwoMassPlant", "m1", 1e-308), ("TwoMassPlant", "k1", 1e308), ("ServoAxis", "m", 1e308),
    ("PIDController", "Kd", 1e308)])
@pytest.mark.parametrize("flavour", ["", "native/"])
def test_values_inside_the_ranges_that_blow_up_fail_the_step_naming_the_output(unpacked, name, parameter, value,
                                                                               flavour):
    inputs = {"PIDController": [["set_real", ["r"], [1.0]]], "TwoMassPlant": [["set_real", ["u"], [1.0]]],
              "ServoAxis": [["set_real", ["u"], [1.0]]]}[name]
    results = _run(unpacked, flavour + name, [["setup", 0.0], ["set_real", [parameter], [value]], ["enter"], ["exit"],
                                    *inputs, *[["step", 0.0, 1e-3, True]] * 3, ["get_real", [0]]])
    statuses = [r["status"] for r in results]
    assert 3 in statuses, results
    failure = results[statuses.index(3)]
    # refused as a value (a tightened range) or at the step that makes an output infinite
    assert any(("is out of range" in m and parameter in m) or ("is not finite; it came from the parameters" in m
                                                                and f"{parameter} = " in m)
               for m in failure["messages"]), failure["messages"]
    assert all(r["finite"] is not False for r in results)


@pytest.mark.parametrize("name", ["TwoMassPlant", "RepetitiveLoop", "native/TwoMassPlant"])
def test_a_wrong_guid_or_resource_location_gets_null_and_one_error(unpacked, tmp_path, name):
    script = """
import pathlib, sys, json
from ctypes import byref
from fmpy import read_model_description
from fmpy.fmi2 import FMU2Slave, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE
from fmpy.logging import addLoggerProxy
log = []
callbacks = fmi2CallbackFunctions()
callbacks.logger = fmi2CallbackLoggerTYPE(lambda e, n, s, c, m: log.append(m.decode()))
addLoggerProxy(byref(callbacks))
md = read_model_description(sys.argv[1])
out = []
for guid, location, kind in [("{wrong}", None, 1), (md.guid, "", 1), (md.guid, "relative/path", 1),
                             (md.guid, "http://example.org/r", 1), (md.guid, "file:///nonexistent/folder", 1),
                             (md.guid, None, 0)]:
    del log[:]
    fmu = FMU2Slave(guid=guid, unzipDirectory=sys.argv[2], modelIdentifier=md.coSimulation.modelIdentifier,
                    instanceName="x")
    resource = location if location is not None else (pathlib.Path(sys.argv[2]) / "resources").as_uri()
    fmu.component = fmu.fmi2Instantiate(b"x", kind, guid.encode(), resource.encode(), byref(callbacks), 0, 0)
    out.append([bool(fmu.component), list(log)])
    if fmu.component:
        fmu.freeInstance()
print(json.dumps(out))
"""
    fmu, folder, _ = unpacked[name]
    import json

    done = subprocess.run([sys.executable, "-c", script, fmu, folder], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    outcomes = json.loads(done.stdout)
    expected = ["GUID '{wrong}' is not this FMU's", "fmuResourceLocation is empty", "is not a file URI",
                "is not a file URI", "is not a readable folder", "is not fmi2CoSimulation"]
    if name.startswith("native/"):  # a native model loads no file: any resource location will do
        expected = [expected[0], None, None, None, None, expected[-1]]
    for (created, log), needle in zip(outcomes, expected):
        if needle is None:
            assert created and log == [], log
        else:
            assert not created and len(log) == 1 and needle in log[0], (needle, log)


def test_two_builds_of_one_model_that_differ_run_side_by_side_in_one_process(fmu_dir, tmp_path):
    """A user's modified TwoMassPlant next to ours: each runs its own code."""
    import build

    modified = tmp_path / "models"
    modified.mkdir()
    for path in (Path(build.MODELS)).glob("*.py"):
        (modified / path.name).write_text(path.read_text())
    plant = modified / "two_mass_plant.py"
    plant.write_text(plant.read_text().replace("B = np.array([0.0, M / m1, 0.0, 0.0])",
                                               "B = np.array([0.0, 2.0 * M / m1, 0.0, 0.0])"))
    from pythonfmu import FmuBuilder

    sys.path.insert(0, str(modified))
    try:
        built = FmuBuilder.build_FMU(plant, dest=tmp_path, project_files=[modified / "fmu_glue.py"],
                                     needsExecutionTool="true")
    finally:
        sys.path.remove(str(modified))
    import fmi_export

    fmi_export.repair_fmu(built, tmp_path / "build")
    script = """
import sys
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
x1 = []
for path in sys.argv[1:]:
    md = read_model_description(path)
    f = FMU2Slave(guid=md.guid, unzipDirectory=extract(path), modelIdentifier=md.coSimulation.modelIdentifier,
                  instanceName=path)
    f.instantiate(); f.setupExperiment(startTime=0.0); f.enterInitializationMode(); f.exitInitializationMode()
    f.setReal([0], [1.0])
    for k in range(100):
        f.doStep(k * 1e-3, 1e-3)
    x1.append(f.getReal([1])[0])
print(x1[1] / x1[0])
"""
    done = subprocess.run([sys.executable, "-c", script, str(fmu_dir / "TwoMassPlant.fmu"), str(built)],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert float(done.stdout) == pytest.approx(2.0, rel=1e-9)  # twice the force: twice the deflection
    with zipfile.ZipFile(built) as a, zipfile.ZipFile(fmu_dir / "TwoMassPlant.fmu") as b:
        assert a.read("resources/slavemodule.txt") != b.read("resources/slavemodule.txt")
