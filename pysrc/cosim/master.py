"""The master algorithm: a fixed-step, feedthrough-ordered co-simulation of a System on fmpy.

At every communication point t_k = t0 + k h the master reads the outputs in ``evaluation_order``,
setting just before each read the inputs that output depends on at the same instant; then it sets
the remaining inputs and steps every component from t_k to t_k + h. A loop of zero-order-hold
plants and discrete controllers therefore equals, sample for sample, the same discrete loop
written directly in numpy.

The plan (which call at which point, from which slots) is made here in Python; the stepping loop
that carries it out is C (``cosim._stepping``, pysrc/cosim/_stepping.c): it calls each FMU's
fmi2GetReal, fmi2SetReal and fmi2DoStep directly, a few nanoseconds per call where a loop in
Python pays a quarter of a microsecond for ctypes alone.

Every instance is terminated and freed on every way out of ``simulate``: normal return, an FMU
error, a Python exception, Ctrl-C, SIGTERM. The FMUs are unpacked into a folder private to the
process (``tempfile.mkdtemp``), removed at exit, SIGTERM included; each FMU's library is loaded
once per process and stays loaded.
"""
from __future__ import annotations

import atexit
import ctypes
import itertools
import math
import numbers
import shutil
import signal
import tempfile
import threading
import time as clock
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from fmpy.fmi1 import printLogMessage
from fmpy.fmi2 import FMU2Slave, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE
from fmpy.logging import addLoggerProxy

from . import _stepping
from .system import (Port, System, WiringError, evaluation_order, model_description,
                     resolved_connections, unpack)

_STATUS = {0: "OK", 1: "Warning", 2: "Discard", 3: "Error", 4: "Fatal", 5: "Pending"}


class SimulationError(RuntimeError):
    """An FMU refused a call; the message names the component, the call, the time and the reason."""

    def __init__(self, component: str, call: str, time: float, status: int, messages: list[str]):
        self.component, self.call, self.time, self.status = component, call, time, status
        reason = "; ".join(m.replace("\n", " ") for m in messages) if messages else "no message logged"
        super().__init__(f"{component}: {call} returned {_STATUS.get(status, status)} at "
                         f"t = {time:.6g} s: {reason}")


@dataclass
class Result:
    """Recorded outputs: ``time`` (n,) in s and ``values`` (n, m), column ``i`` is ``names[i]``."""

    time: np.ndarray
    names: list[str]
    values: np.ndarray
    timing: dict = field(default_factory=dict)
    path: Path | None = None  # the CSV file the rows were streamed to, if any

    def __getitem__(self, name: str) -> np.ndarray:
        if self.path is not None:
            raise KeyError(f"the results were streamed to {self.path}; read them from there")
        try:
            return self.values[:, self.names.index(name)]
        except ValueError:
            raise KeyError(f"{name!r} was not recorded; recorded: {', '.join(self.names)}") from None

    def to_csv(self, path: Path) -> None:
        header = ",".join(["time", *self.names])
        np.savetxt(path, np.column_stack([self.time, self.values]), delimiter=",",
                   header=header, comments="", fmt="%.17g")


class _Termination:
    """SIGTERM handled as Ctrl-C is: the process unwinds (every ``finally`` runs, so every
    instance is terminated and freed), then exits with status 143 running its atexit hooks (so
    the unpacked FMUs are removed). Installed by ``private_folder`` when SIGTERM still has its
    default action and this is the main thread; a host's own handler is left alone.

    The handler raises SystemExit; when it fires inside a Python FMU's code, the FMU turns the
    exception into fmi2Error, so ``simulate`` also re-raises SystemExit for a failure that
    follows a SIGTERM (``requested``)."""

    def __init__(self):
        self.requested = False
        self.installed = False

    def install(self) -> None:
        if self.installed or threading.current_thread() is not threading.main_thread():
            return
        if signal.getsignal(signal.SIGTERM) is signal.SIG_DFL:
            signal.signal(signal.SIGTERM, self._handle)
        self.installed = True

    def _handle(self, signum, frame):
        self.requested = True
        raise SystemExit(128 + signum)


_TERMINATION = _Termination()


def private_folder(prefix: str, parent: Path | None = None) -> Path:
    """A new folder only this user can enter (mode 0700) in ``parent`` (default: the temporary
    directory), removed at exit and on SIGTERM."""
    _TERMINATION.install()
    if parent is not None:
        parent.mkdir(parents=True, exist_ok=True)
    folder = Path(tempfile.mkdtemp(prefix=prefix, dir=parent))
    atexit.register(shutil.rmtree, folder, ignore_errors=True)
    return folder


class _Extracted:
    """FMU archives unpacked once per process into a private folder, reused by every instance
    and run; unpacked under the limits of ``cosim.system.ArchiveLimits``."""

    def __init__(self):
        self._root: Path | None = None
        self._dirs: dict[tuple[Path, float], Path] = {}

    def directory(self, fmu: Path) -> Path:
        key = (fmu.resolve(), fmu.stat().st_mtime)
        if key not in self._dirs:
            if self._root is None:
                self._root = private_folder("cosim_fmus_")
            target = self._root / f"{len(self._dirs)}_{fmu.stem}"
            self._dirs[key] = unpack(fmu, target, f"FMU file {fmu}")
        return self._dirs[key]


_EXTRACTED = _Extracted()


class _Libraries:
    """FMU binaries loaded once per process and kept loaded, as FMI tools keep them: every
    instance of an FMU, in every run, is made from the one library (fmpy's ``FMU2Slave``: the
    library and its table of FMI functions). Loading costs about a millisecond, mostly fmpy
    building that table, which is more than a whole run of a loop FMU; the instances, not the
    library, carry a run's state, and each is freed at the end of its run."""

    def __init__(self):
        self._loaded: dict[tuple[Path, str], FMU2Slave] = {}

    def library(self, unzipped: Path, description) -> FMU2Slave:
        key = (unzipped, description.guid)
        if key not in self._loaded:
            self._loaded[key] = FMU2Slave(guid=description.guid, unzipDirectory=str(unzipped),
                                          modelIdentifier=description.coSimulation.modelIdentifier)
        return self._loaded[key]


_LIBRARIES = _Libraries()

# fmpy's logger proxy (which formats the variadic message) forwards to ONE Python logger, the
# last one registered, for every FMU of the process. So one dispatcher lives as long as the
# process and hands each message to the instance it belongs to (by componentEnvironment);
# messages of FMUs run by other code are printed as fmpy's own logger prints them.
_LOGGING_INSTANCES: dict[int, "Instance"] = {}


def _dispatch_log(environment, instance_name, status, category, message):
    instance = _LOGGING_INSTANCES.get(environment or 0)
    if instance is None:
        printLogMessage(environment, instance_name, status, category, message)
    else:
        instance.messages.append(message.decode("utf-8", "replace") if message else "")


_DISPATCH_LOG = fmi2CallbackLoggerTYPE(_dispatch_log)
_environments = itertools.count(1)


class Instance:
    """One FMU instance with a logger that keeps its messages, and raw, status-checked FMI calls."""

    def __init__(self, name: str, fmu: Path):
        self.name = name
        self.description = model_description(fmu)
        self.variables = {v.name: v for v in self.description.modelVariables}
        self.messages: list[str] = []
        self.time = 0.0
        if self.description.coSimulation is None:
            raise WiringError(f"{name}: FMU file {fmu} is not a Co-Simulation FMU")
        unzipped = _EXTRACTED.directory(fmu)
        self._environment = next(_environments)
        _LOGGING_INSTANCES[self._environment] = self
        self._callbacks = fmi2CallbackFunctions()
        self._callbacks.logger = _DISPATCH_LOG
        self._callbacks.componentEnvironment = self._environment
        addLoggerProxy(ctypes.byref(self._callbacks))
        try:
            self._fmu = _LIBRARIES.library(unzipped, self.description)
        except Exception as error:  # fmpy: a bare Exception for a missing binary, OSError from dlopen
            _LOGGING_INSTANCES.pop(self._environment, None)
            raise WiringError(f"{name}: FMU file {fmu}: its binary cannot be loaded ({error})") from None
        self._raw = self._fmu._functions  # the C functions, without fmpy's per-call checks
        self.component = None
        self.initialized = False

    def address(self, name: str) -> int:
        """The address of the C function ``name`` (fmi2GetReal, fmi2SetReal or fmi2DoStep), which
        the stepping loop (``cosim._stepping``) calls directly."""
        return ctypes.cast(getattr(self._fmu.dll, name), ctypes.c_void_p).value

    def check(self, call: str, status: int) -> None:
        if status > 1:
            raise SimulationError(self.name, call, self.time, status, self.messages[-3:])

    def instantiate(self) -> None:
        self.component = self._raw["fmi2Instantiate"](
            self.name.encode(), 1, self.description.guid.encode(),
            (Path(self._fmu.unzipDirectory) / "resources").as_uri().encode(),
            ctypes.byref(self._callbacks), 0, 1)
        if not self.component:
            raise SimulationError(self.name, "fmi2Instantiate", self.time, 3, self.messages[-3:])

    def set_parameters(self, values: dict) -> None:
        setters = {"Real": ("fmi2SetReal", ctypes.c_double), "Integer": ("fmi2SetInteger", ctypes.c_int),
                   "Boolean": ("fmi2SetBoolean", ctypes.c_int)}
        for name, value in values.items():
            variable = self.variables.get(name)
            if variable is None or variable.causality not in ("parameter", "input"):
                allowed = [v.name for v in self.variables.values() if v.causality in ("parameter", "input")]
                raise WiringError(f"{self.name}: no parameter {name!r}; parameters and inputs: "
                                  f"{', '.join(allowed)}")
            function, ctype = setters[variable.type]
            vr = (ctypes.c_uint * 1)(variable.valueReference)
            self.check(f"{function}({name} = {value!r})",
                       self._raw[function](self.component, vr, 1, (ctype * 1)(ctype(value))))

    def initialize(self, start: float, stop: float) -> None:
        self.time = start
        self.check("fmi2SetupExperiment", self._raw["fmi2SetupExperiment"](self.component, 0, 0.0, start, 1, stop))
        self.check("fmi2EnterInitializationMode", self._raw["fmi2EnterInitializationMode"](self.component))
        self.check("fmi2ExitInitializationMode", self._raw["fmi2ExitInitializationMode"](self.component))
        self.initialized = True

    def close(self) -> None:
        """Terminate (if initialised) and free; never raises, so every instance gets freed."""
        if self.component:
            if self.initialized:
                self._raw["fmi2Terminate"](self.component)
            self._raw["fmi2FreeInstance"](self.component)
            self.component = None
        _LOGGING_INSTANCES.pop(self._environment, None)


class _Call(ctypes.Structure):
    """One FMU call of the stepping loop; mirrors ``Call`` in _stepping.c."""

    _fields_ = [("kind", ctypes.c_int), ("count", ctypes.c_int), ("function", ctypes.c_void_p),
                ("component", ctypes.c_void_p), ("vrs", ctypes.c_void_p), ("buffer", ctypes.c_void_p),
                ("sources", ctypes.c_void_p), ("factors", ctypes.c_void_p), ("offsets", ctypes.c_void_p),
                ("step", ctypes.c_double), ("seconds", ctypes.c_double)]


class _Plan(ctypes.Structure):
    """The run handed to ``_stepping.run``; mirrors ``Plan`` in _stepping.c."""

    _fields_ = [("calls", ctypes.c_void_p), ("schedule", ctypes.c_void_p), ("phase_start", ctypes.c_void_p),
                ("period", ctypes.c_longlong), ("start_time", ctypes.c_double), ("step", ctypes.c_double),
                ("last", ctypes.c_longlong), ("values", ctypes.c_void_p), ("columns", ctypes.c_void_p),
                ("column_count", ctypes.c_longlong), ("interval", ctypes.c_longlong), ("rows", ctypes.c_void_p),
                ("row_capacity", ctypes.c_longlong), ("recorded", ctypes.c_longlong), ("with_time", ctypes.c_int),
                ("timing", ctypes.c_int), ("calls_made", ctypes.c_longlong), ("status", ctypes.c_int),
                ("failed_point", ctypes.c_longlong), ("failed_call", ctypes.c_int)]


_GET, _SET, _DO_STEP, _RECORD = 0, 1, 2, -1
if _stepping.layout() != (ctypes.sizeof(_Call), ctypes.sizeof(_Plan)):
    raise ImportError(f"cosim._stepping was built for other structures {_stepping.layout()} than "
                      "cosim.master's; rebuild it: pip install -e .")


class _Calls:
    """The FMU calls of a run as C structures, and every array they point to (kept alive here).

    ``values`` is the master's buffer of every read output (by slot). A get writes straight into
    its slots, which the plan makes consecutive; a set sends straight from them when its
    sources' slots are consecutive and untransformed, and otherwise from its own buffer, which
    the loop fills first (factor * slot + offset for a ``System.transformations`` entry).
    """

    def __init__(self, values: ctypes.Array):
        self.values = values
        self.structures: list[_Call] = []
        self.labels: list[tuple[Instance, str, str]] = []  # who, get/set/doStep, the call named in an error
        self._alive: list = []

    def _array(self, ctype, items) -> int:
        array = (ctype * max(len(items), 1))(*items)
        self._alive.append(array)
        return ctypes.addressof(array)

    def transfer(self, instance: Instance, call: str, names: list[str], slots: list[int],
                 transformations: dict) -> int:
        n = len(names)
        consecutive = slots == list(range(slots[0], slots[0] + n))
        if call == "get" and not consecutive:
            raise AssertionError(f"the plan read {names} of {instance.name} into scattered slots")
        transformed = [transformations.get(f"{instance.name}.{name}") for name in names]
        structure = _Call(kind=_GET if call == "get" else _SET, count=n,
                          function=instance.address("fmi2GetReal" if call == "get" else "fmi2SetReal"),
                          component=instance.component,
                          vrs=self._array(ctypes.c_uint, [instance.variables[name].valueReference
                                                          for name in names]))
        if consecutive and not any(transformed):
            structure.buffer = ctypes.addressof(self.values) + slots[0] * ctypes.sizeof(ctypes.c_double)
        else:
            structure.buffer = self._array(ctypes.c_double, [0.0] * n)
            structure.sources = self._array(ctypes.c_longlong, slots)
            if any(transformed):
                structure.factors = self._array(ctypes.c_double, [t.factor if t else 1.0 for t in transformed])
                structure.offsets = self._array(ctypes.c_double, [t.offset if t else 0.0 for t in transformed])
        return self._add(structure, instance, call, f"fmi2{call.capitalize()}Real({', '.join(names)})")

    def do_step(self, instance: Instance, step: float) -> int:
        return self._add(_Call(kind=_DO_STEP, function=instance.address("fmi2DoStep"),
                               component=instance.component, step=step), instance, "doStep", "fmi2DoStep")

    def _add(self, structure: _Call, instance: Instance, kind: str, call_name: str) -> int:
        self.structures.append(structure)
        self.labels.append((instance, kind, call_name))
        return len(self.structures) - 1

    def array(self) -> ctypes.Array:
        """The calls, in one C array (the loop's copy: read each call's seconds from there)."""
        array = (_Call * len(self.structures))(*self.structures)
        self._alive.append(array)
        return array


def _plan(system: System, instances: dict[str, Instance], algorithm: str, record: list[str] | None):
    """The per-instant sequence of get/set transfers, and the outputs read (by slot).

    ``ordered``: outputs in evaluation order, each preceded by the inputs it depends on now.
    ``jacobi``: every output read first, then every input set: a feedthrough path then sees the
    values of the previous communication point (a one-step delay), and loops are allowed.
    Only outputs that feed an input or are recorded are read (every output when ``record`` is
    None): reading an output has no effect on an FMU, and each read costs a call.
    Returns (transfers as (call, component, names, slots), output names by slot).
    """
    sources = resolved_connections(system)
    if algorithm == "ordered":
        order = evaluation_order(system)
    else:
        order = [Port(c, u.variable.name) for c, inst in instances.items() for u in inst.description.outputs]
    names = [str(output) for output in order]
    if record is not None:
        unknown = [name for name in record if name not in names]
        if unknown:
            raise WiringError(f"cannot record {', '.join(unknown)}: not an output; outputs: {', '.join(names)}")
        wanted = set(sources.values()) | {output for output in order if str(output) in record}
        order = [output for output in order if output in wanted]
    slot = {output: i for i, output in enumerate(order)}
    dependencies = {Port(c, u.variable.name): u.dependencies for c, inst in instances.items()
                    for u in inst.description.outputs}
    steps: list[tuple[str, str, list[str], list[int]]] = []
    already_set: set[Port] = set()

    def add(call: str, port: Port) -> None:
        index = slot[port] if call == "get" else slot[sources[port]]
        if steps and steps[-1][0] == call and steps[-1][1] == port.component:
            steps[-1][2].append(port.variable)
            steps[-1][3].append(index)
        else:
            steps.append((call, port.component, [port.variable], [index]))

    for output in order:
        if algorithm == "ordered":
            declared = dependencies[output]
            inputs = ([Port(output.component, v.name) for v in declared] if declared is not None
                      else [p for p in sources if p.component == output.component])
            for port in inputs:
                if port in sources and port not in already_set:
                    add("set", port)
                    already_set.add(port)
        add("get", output)
    for port in sources:
        if port not in already_set:
            add("set", port)
    return steps, [str(output) for output in order]


ALGORITHMS = ("ordered", "jacobi")
MAX_RATE_PERIOD = 10_000  # steps; the master keeps one list of calls per phase of the rates' period

_timing_log: list[dict] | None = None  # when a list, every simulate() is timed and logged here


def log_timing() -> list[dict]:
    """From now on time every simulate() of this process; returns the list the timings go to."""
    global _timing_log
    _timing_log = []
    return _timing_log


def timing_table(log: list[dict]) -> list[str]:
    """Lines of a per-instance table: seconds in get, set and doStep summed over the log."""
    totals: dict[str, dict[str, float]] = {}
    for entry in log:
        for key, seconds in entry["calls"].items():
            instance, kind = key.rsplit(".", 1)
            totals.setdefault(instance, {"get": 0.0, "set": 0.0, "doStep": 0.0})[kind] += seconds
    wall = sum(entry["wall_s"] for entry in log)
    lines = [f"{'instance':<12}{'get [s]':>10}{'set [s]':>10}{'doStep [s]':>12}",
             *(f"{name:<12}{t['get']:>10.3f}{t['set']:>10.3f}{t['doStep']:>12.3f}"
               for name, t in totals.items())]
    inside = sum(sum(t.values()) for t in totals.values())
    lines.append(f"{len(log)} runs, {wall:.3f} s stepping, {100 * (1 - inside / wall) if wall else 0:.1f} % "
                 "of it in the master outside FMU calls")
    return lines


MAX_STEPS = 10**9  # communication points of one run: 11.6 days simulated at 1 ms
MAX_KEPT_VALUES = 10**8  # recorded numbers held in memory (800 MB); beyond, stream with sink=
#: how far (stop - start) / step may be from a whole number of steps, relative to that number
WHOLE_STEPS_TOLERANCE = 1e-9


def on_grid(time: float, step: float = 1e-3, start_time: float = 0.0) -> float:
    """The communication point nearest to ``time`` (s): a stop time ``simulate`` accepts, for a
    duration computed from the model (a path's length over its feedrate) that falls between two
    points. ``simulate(system, on_grid(path_duration("circle")))`` ends at 6.283 s."""
    return start_time + round((time - start_time) / step) * step


def _real(name: str, value, allowed: str) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not math.isfinite(value):
        raise WiringError(f"{name} = {value!r}: allowed: {allowed}")
    return float(value)


def _integer(name: str, value) -> int:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < 1:
        raise WiringError(f"{name} = {value!r}: must be an integer >= 1 (steps)")
    return int(value)


def checked_times(system: System, stop_time=None, start_time=None) -> tuple[float, float, int]:
    """(start, stop, number of steps) of a run of ``system`` (times default to the system's
    own), checked: each error names the argument and what it may be."""
    step = _real("step", system.step, "a finite number of seconds > 0")
    if not step > 0:
        raise WiringError(f"step = {step!r} s: allowed: a finite number of seconds > 0")
    start = _real("start_time", system.start_time if start_time is None else start_time,
                  "a finite number of seconds")
    if stop_time is None and system.stop_time is None:
        raise WiringError("stop_time is not given and the system states none: pass stop_time=... (s)")
    stop = _real("stop_time", system.stop_time if stop_time is None else stop_time,
                 f"a finite number of seconds > start_time = {start!r} s")
    if not stop > start:
        raise WiringError(f"stop_time = {stop!r} s must be greater than start_time = {start!r} s")
    steps = (stop - start) / step
    if not steps <= MAX_STEPS:
        raise WiringError(f"stop_time - start_time = {stop - start!r} s is {steps:.3g} steps of "
                          f"{step!r} s; allowed: at most {MAX_STEPS} steps per run")
    n_steps = round(steps)
    # Refused rather than ending on a shorter last step: the controller FMUs are discrete at
    # the communication step and refuse any other step size (sample_time), so a short last
    # step would fail in them, or change the discretisation of those that accept it.
    if n_steps < 1 or abs(steps - n_steps) > WHOLE_STEPS_TOLERANCE * max(n_steps, 1):
        below, above = start + math.floor(steps) * step, start + math.ceil(steps) * step
        nearest = ", ".join(f"{t:.12g}" for t in (below, above) if t > start)
        raise WiringError(f"stop_time = {stop!r} s is not a whole number of steps of {step!r} s "
                          f"after start_time = {start!r} s; allowed: start_time + k * step, "
                          f"nearest {nearest} s")
    for name, component in system.components.items():
        _integer(f"{name}: rate", component.rate)
    return start, stop, n_steps


def _checked_run(system: System, stop_time, start_time, output_interval, algorithm, record,
                 sink) -> tuple[float, float, int]:
    """``checked_times`` and every other argument of ``simulate``, before any work."""
    start, stop, n_steps = checked_times(system, stop_time, start_time)
    if algorithm not in ALGORITHMS:
        raise WiringError(f"algorithm = {algorithm!r}: must be one of {', '.join(ALGORITHMS)}")
    interval = _integer("output_interval", output_interval)
    if record is not None and (isinstance(record, str) or not all(isinstance(name, str) for name in record)):
        raise WiringError(f"record = {record!r}: must be a list of 'component.variable' names")
    if sink is None:
        columns = sum(len(model_description(c.fmu).outputs) for c in system.components.values())
        kept = (n_steps // interval + 1) * (columns if record is None else len(record))
        if kept > MAX_KEPT_VALUES:
            raise WiringError(f"the run would keep {kept} values in memory; allowed: at most "
                              f"{MAX_KEPT_VALUES}: record fewer outputs, raise output_interval "
                              "or stream the rows to a file with sink=")
    return start, stop, n_steps


def simulate(system: System, stop_time: float | None = None, start_time: float | None = None, *,
             timing: bool = False, record: list[str] | None = None, output_interval: int = 1,
             sink: Path | None = None, algorithm: str = "ordered") -> Result:
    """Run the system from start_time to stop_time (s) at its fixed step.

    stop_time, start_time: default the system's own (``System.stop_time``, ``start_time``; an
        SSP archive's DefaultExperiment). stop_time - start_time must be a whole number of steps,
        at most MAX_STEPS.
    record: the outputs to record, as ``"component.variable"`` (default: every output).
    output_interval: record every k-th communication point (k >= 1); t_0 is always recorded.
    sink: stream the recorded rows to this CSV file instead of keeping them in memory (the
        Result then holds no values, only ``path``), so memory stays flat on long runs.
    algorithm: ``ordered`` (default: feedthrough-ordered, equals the discrete loop sample for
        sample) or ``jacobi`` (all outputs read, then all inputs set: a one-step delay on
        feedthrough connections).
    timing: also measure the seconds spent inside each instance's get, set and doStep calls
        (``result.timing["calls"]``); the timer's own cost then counts as the master's.
    A component whose ``rate`` is r > 1 is sampled every r-th point: its inputs set, its
    outputs read and its doStep taken (over r steps) only then; its outputs hold in between.
    An input with a ``System.transformations`` entry receives factor * source + offset.

    Returns a Result; raises WiringError for a bad system or argument (before any FMU is
    instantiated) and SimulationError when an FMU refuses a call.
    """
    start_time, stop_time, n_steps = _checked_run(system, stop_time, start_time, output_interval,
                                                  algorithm, record, sink)
    rates = {name: component.rate for name, component in system.components.items()}
    period = math.lcm(*rates.values())
    if period > MAX_RATE_PERIOD:
        raise WiringError(f"rates {rates} repeat only every {period} steps; choose "
                          f"rates whose least common multiple is at most {MAX_RATE_PERIOD} steps")
    instances: dict[str, Instance] = {}
    try:
        for name, component in system.components.items():
            instances[name] = Instance(name, Path(component.fmu))
            instances[name].instantiate()
            instances[name].set_parameters(dict(component.parameters))
        steps, names = _plan(system, instances, algorithm, record)
        columns = np.arange(len(names)) if record is None else np.array([names.index(n) for n in record], dtype=int)
        for instance in instances.values():
            instance.initialize(start_time, stop_time)
        result = _run(system, instances, steps, names, columns, n_steps, start_time,
                      timing or _timing_log is not None, output_interval, sink, rates, algorithm)
        if _timing_log is not None:
            _timing_log.append(result.timing)
        return result
    except Exception as error:
        if _TERMINATION.requested:  # a SIGTERM the FMU turned into fmi2Error
            raise SystemExit(128 + signal.SIGTERM) from error
        raise
    finally:
        for instance in reversed(list(instances.values())):
            instance.close()


class _Recorder:
    """Rows kept in memory, or streamed to a CSV file in blocks; refused if not finite.

    The stepping loop writes the rows into ``rows`` (every row kept in memory, or one block of
    a streamed run, each row then starting with its time). An output read as inf or NaN (an
    FMU whose output overflowed without failing its call) is a SimulationError naming the
    output and the time, never part of a result: streamed blocks are checked before they are
    written, the rows kept in memory when the run ends (``finish``).
    """

    BLOCK = 4096

    def __init__(self, names: list[str], rows: int, sink: Path | None, time_of):
        self.names, self.sink, self.time_of = names, sink, time_of
        self.written = 0  # rows already in the file
        if sink is None:
            self.rows = np.empty((rows, len(names)))
        else:
            self.rows = np.empty((self.BLOCK, len(names)))
            self.file = open(sink, "w")
            self.file.write(",".join(names) + "\n")

    def filled(self, count: int) -> int:
        """After the loop has filled ``count`` rows: how many rows the block now holds (a full
        streamed block is written out and emptied)."""
        if self.sink is None or count < self.BLOCK:
            return count
        self._write(self.rows)
        return 0

    def _write(self, rows: np.ndarray) -> None:
        self._check(rows, self.written)
        np.savetxt(self.file, rows, delimiter=",", fmt="%.17g")
        self.written += len(rows)

    def _check(self, rows: np.ndarray, first: int) -> None:
        bad = np.argwhere(~np.isfinite(rows))
        if bad.size:
            row, column = bad[0]
            name = self.names[column]
            component, _, variable = name.partition(".")
            raise SimulationError(component, f"fmi2GetReal({variable})", self.time_of(first + row), 3,
                                  [f"{name} = {rows[row, column]} is not finite"])

    def finish(self, count: int) -> np.ndarray:
        """Check the ``count`` rows not yet checked and return those kept in memory."""
        if self.sink is None:
            self._check(self.rows[:count], 0)
            return self.rows[:count]
        self._write(self.rows[:count])
        return np.empty((0, len(self.names) - 1))

    def close(self) -> None:
        if self.sink is not None:
            self.file.close()


def _run(system, instances, steps, names, columns, n_steps, start_time, timing,
         output_interval, sink, rates, algorithm) -> Result:
    h = system.step
    buffer = (ctypes.c_double * max(len(names), 1))()
    recorded_names = [names[i] for i in columns]
    rows = n_steps // output_interval + 1
    recorder = _Recorder(recorded_names if sink is None else ["time", *recorded_names],
                         rows, None if sink is None else Path(sink),
                         lambda row: start_time + row * output_interval * h)
    calls = _Calls(buffer)
    transformations = dict(system.transformations)
    transfers = [calls.transfer(instances[component], call, variables, slots,
                                transformations if call == "set" else {})
                 for call, component, variables, slots in steps]
    advances = {name: calls.do_step(instance, rates[name] * h) for name, instance in instances.items()}
    # what runs at step k depends on k only through k mod the rates' least common multiple:
    # one schedule per phase (its exchanges, the recording, its advances), so the loop asks no
    # component whether it is due
    period = math.lcm(*rates.values())
    schedule, phase_start = [], [0]
    for phase in range(period):
        schedule += [index for index, (_, component, _, _) in zip(transfers, steps)
                     if phase % rates[component] == 0]
        schedule.append(_RECORD)
        schedule += [index for name, index in advances.items() if phase % rates[name] == 0]
        phase_start.append(len(schedule))
    call_array = calls.array()
    column_slots = (ctypes.c_longlong * max(len(columns), 1))(*columns)
    schedule_array = (ctypes.c_int * len(schedule))(*schedule)
    phase_array = (ctypes.c_longlong * len(phase_start))(*phase_start)
    plan = _Plan(calls=ctypes.addressof(call_array), schedule=ctypes.addressof(schedule_array),
                 phase_start=ctypes.addressof(phase_array), period=period, start_time=start_time, step=h,
                 last=n_steps, values=ctypes.addressof(buffer), columns=ctypes.addressof(column_slots),
                 column_count=len(columns), interval=output_interval,
                 rows=recorder.rows.ctypes.data, row_capacity=len(recorder.rows),
                 with_time=sink is not None, timing=bool(timing))
    started = clock.perf_counter()
    try:
        k = 0
        while k <= n_steps:
            k = _stepping.run(ctypes.addressof(plan), k, n_steps + 1)
            if plan.status:
                instance, _, call_name = calls.labels[plan.failed_call]
                instance.time = start_time + plan.failed_point * h
                instance.check(call_name, plan.status)
            plan.recorded = recorder.filled(plan.recorded)
        table = recorder.finish(plan.recorded)
    finally:
        recorder.close()
    wall = clock.perf_counter() - started
    # streamed rows carry their own time column; keeping a time array would grow with the run
    time = start_time + h * np.arange(0, n_steps + 1, output_interval) if sink is None else np.empty(0)
    info = {"wall_s": wall, "steps": n_steps, "algorithm": algorithm, "fmu_calls": plan.calls_made}
    if timing:
        seconds = {f"{name}.{kind}": 0.0 for name in instances for kind in ("get", "set", "doStep")}
        for (instance, kind, _), structure in zip(calls.labels, call_array):
            seconds[f"{instance.name}.{kind}"] += structure.seconds
        info["calls"] = seconds
    return Result(time, recorded_names, table, timing=info, path=None if sink is None else Path(sink))
