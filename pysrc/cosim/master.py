"""The master algorithm: a fixed-step, feedthrough-ordered co-simulation of a System on fmpy.

At every communication point t_k = t0 + k h the master reads the outputs in ``evaluation_order``,
setting just before each read the inputs that output depends on at the same instant; then it sets
the remaining inputs and steps every component from t_k to t_k + h. A loop of zero-order-hold
plants and discrete controllers therefore equals, sample for sample, the same discrete loop
written directly in numpy.

Every instance is terminated and freed on every way out of ``simulate``: normal return, an FMU
error, a Python exception, Ctrl-C, SIGTERM. The FMUs are unpacked into a folder private to the
process (``tempfile.mkdtemp``), removed at exit, SIGTERM included.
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
from fmpy.fmi2 import FMU2Slave, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE, fmi2True
from fmpy.logging import addLoggerProxy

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
            self._fmu = FMU2Slave(guid=self.description.guid, unzipDirectory=str(unzipped),
                                  modelIdentifier=self.description.coSimulation.modelIdentifier,
                                  instanceName=name)
        except Exception as error:  # fmpy: a bare Exception for a missing binary, OSError from dlopen
            _LOGGING_INSTANCES.pop(self._environment, None)
            raise WiringError(f"{name}: FMU file {fmu}: its binary cannot be loaded ({error})") from None
        self._raw = self._fmu._functions  # the C functions, without fmpy's per-call checks
        self.component = None
        self.initialized = False

    def hot_call(self, name: str):
        """The C function ``name`` (fmi2GetReal, fmi2SetReal or fmi2DoStep) for the stepping loop.

        Called through ``ctypes.PyDLL`` on the library fmpy loaded: a ``CDLL`` call releases the
        GIL and every Python FMU takes it straight back, a cost paid thousands of times per
        simulated second for nothing in a master that runs in one thread. The get and set calls
        take ctypes objects made once (no per-call argument conversion).
        """
        function = getattr(ctypes.PyDLL(self._fmu.dll._name, handle=self._fmu.dll._handle), name)
        function.restype = ctypes.c_int
        if name == "fmi2DoStep":
            function.argtypes = [ctypes.c_void_p, ctypes.c_double, ctypes.c_double, ctypes.c_int]
        return function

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
        self._fmu.freeLibrary()
        _LOGGING_INSTANCES.pop(self._environment, None)


class _Transfer:
    """One fmi2GetReal or fmi2SetReal call on a block of variables, its arguments made once.

    ``values`` is the master's buffer of every read output (by slot). A get writes straight into
    its slots, which the plan makes consecutive; a set reads straight from them when its
    sources' slots are consecutive, and otherwise from its own buffer, gathered before the call.
    """

    def __init__(self, instance: Instance, call: str, names: list[str], slots: list[int],
                 values: ctypes.Array, transformations: dict | None = None):
        self.instance, self.call, self.names = instance, call, names
        n = len(names)
        vrs = (ctypes.c_uint * n)(*(instance.variables[name].valueReference for name in names))
        consecutive = slots == list(range(slots[0], slots[0] + n))
        if call == "get" and not consecutive:
            raise AssertionError(f"the plan read {names} of {instance.name} into scattered slots")
        transformed = [(transformations or {}).get(f"{instance.name}.{name}") for name in names]
        if consecutive and not any(transformed):
            buffer = (ctypes.c_double * n).from_buffer(values, slots[0] * ctypes.sizeof(ctypes.c_double))
            self.gather = None
        else:
            buffer = (ctypes.c_double * n)()
            gathered, sources, everything = np.frombuffer(buffer), np.array(slots), np.frombuffer(values)
            if any(transformed):
                factors = np.array([t.factor if t else 1.0 for t in transformed])
                offsets = np.array([t.offset if t else 0.0 for t in transformed])

                def gather():
                    np.multiply(everything[sources], factors, out=gathered)
                    np.add(gathered, offsets, out=gathered)
            else:
                def gather():
                    gathered[:] = everything[sources]
            self.gather = gather
        self.function = instance.hot_call("fmi2GetReal" if call == "get" else "fmi2SetReal")
        self.arguments = (ctypes.c_void_p(instance.component), vrs, ctypes.c_size_t(n), buffer)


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


def _timed(function, seconds: dict, key: str):
    def call(*args):
        started = clock.perf_counter()
        status = function(*args)
        seconds[key] += clock.perf_counter() - started
        return status
    return call


class _Recorder:
    """Rows kept in memory, or streamed to a CSV file in blocks; refused if not finite.

    An output read as inf or NaN (an FMU whose output overflowed without failing its call) is a
    SimulationError naming the output and the time, never part of a result: streamed blocks are
    checked before they are written, the rows kept in memory when the run ends (``finish``).
    """

    BLOCK = 4096

    def __init__(self, names: list[str], rows: int, sink: Path | None, time_of):
        self.names, self.sink, self.time_of = names, sink, time_of
        self.count = 0
        if sink is None:
            self.rows = np.empty((rows, len(names)))
        else:
            self.rows = np.empty((self.BLOCK, len(names)))
            self.file = open(sink, "w")
            self.file.write(",".join(names) + "\n")

    def add(self, t: float, row: np.ndarray) -> None:
        if self.sink is None:
            self.rows[self.count] = row
        else:
            self.rows[self.count % self.BLOCK, 0] = t
            self.rows[self.count % self.BLOCK, 1:] = row
            if self.count % self.BLOCK == self.BLOCK - 1:
                self._check(self.rows, self.count - self.BLOCK + 1)
                np.savetxt(self.file, self.rows, delimiter=",", fmt="%.17g")
        self.count += 1

    def _check(self, rows: np.ndarray, first: int) -> None:
        bad = np.argwhere(~np.isfinite(rows))
        if bad.size:
            row, column = bad[0]
            name = self.names[column]
            component, _, variable = name.partition(".")
            raise SimulationError(component, f"fmi2GetReal({variable})", self.time_of(first + row), 3,
                                  [f"{name} = {rows[row, column]} is not finite"])

    def finish(self) -> np.ndarray:
        """Check the rows not yet checked and return those kept in memory."""
        if self.sink is None:
            self._check(self.rows[: self.count], 0)
            return self.rows[: self.count]
        remainder = self.rows[: self.count % self.BLOCK]
        self._check(remainder, self.count - len(remainder))
        np.savetxt(self.file, remainder, delimiter=",", fmt="%.17g")
        return np.empty((0, len(self.names) - 1))

    def close(self) -> None:
        if self.sink is not None:
            self.file.close()


def _run(system, instances, steps, names, columns, n_steps, start_time, timing,
         output_interval, sink, rates, algorithm) -> Result:
    h = system.step
    buffer = (ctypes.c_double * max(len(names), 1))()
    values = np.frombuffer(buffer)[: len(names)]
    transfers = [_Transfer(instances[component], call, variables, slots, buffer,
                           dict(system.transformations) if call == "set" else None)
                 for call, component, variables, slots in steps]
    recorded_names = [names[i] for i in columns]
    every_output = np.array_equal(columns, np.arange(len(names)))
    recorder = _Recorder(recorded_names if sink is None else ["time", *recorded_names],
                         n_steps // output_interval + 1, None if sink is None else Path(sink),
                         lambda row: start_time + row * output_interval * h)
    seconds = {f"{name}.{kind}": 0.0 for name in instances for kind in ("get", "set", "doStep")}

    def wrap(function, instance, kind):
        return _timed(function, seconds, f"{instance.name}.{kind}") if timing else function

    do_steps = {name: wrap(inst.hot_call("fmi2DoStep"), inst, "doStep") for name, inst in instances.items()}
    calls = [wrap(t.function, t.instance, t.call) for t in transfers]
    # what runs at step k depends on k only through k mod the rates' least common multiple:
    # one list per phase, so the loop asks no component whether it is due
    period = math.lcm(*rates.values())
    exchanges = [[(call, t.arguments, t.gather, t) for call, t in zip(calls, transfers)
                  if phase % rates[t.instance.name] == 0] for phase in range(period)]
    advances = [[(do_steps[name], ctypes.c_void_p(inst.component), rates[name] * h, inst)
                 for name, inst in instances.items() if phase % rates[name] == 0]
                for phase in range(period)]
    started = clock.perf_counter()
    try:
        for k in range(n_steps + 1):
            t = start_time + k * h
            phase = k % period
            for function, arguments, gather, transfer in exchanges[phase]:
                if gather is not None:
                    gather()
                status = function(*arguments)
                if status:
                    transfer.instance.time = t
                    transfer.instance.check(
                        f"fmi2{transfer.call.capitalize()}Real({', '.join(transfer.names)})", status)
            if k % output_interval == 0:
                recorder.add(t, values if every_output else values[columns])
            if k == n_steps:
                break
            for do_step, component, step, instance in advances[phase]:
                status = do_step(component, t, step, fmi2True)
                if status:
                    instance.time = t
                    instance.check("fmi2DoStep", status)
        rows = recorder.finish()
    finally:
        recorder.close()
    wall = clock.perf_counter() - started
    # streamed rows carry their own time column; keeping a time array would grow with the run
    time = start_time + h * np.arange(0, n_steps + 1, output_interval) if sink is None else np.empty(0)
    info = {"wall_s": wall, "steps": n_steps, "algorithm": algorithm, **({"calls": seconds} if timing else {})}
    return Result(time, recorded_names, rows, timing=info, path=None if sink is None else Path(sink))
