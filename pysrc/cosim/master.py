"""The master algorithm: a fixed-step, feedthrough-ordered co-simulation of a System on fmpy.

At every communication point t_k = t0 + k h the master reads the outputs in ``evaluation_order``,
setting just before each read the inputs that output depends on at the same instant; then it sets
the remaining inputs and steps every component from t_k to t_k + h. A loop of zero-order-hold
plants and discrete controllers therefore equals, sample for sample, the same discrete loop
written directly in numpy.

Every instance is terminated and freed on every way out of ``simulate``: normal return, an FMU
error, a Python exception, Ctrl-C.
"""
from __future__ import annotations

import ctypes
import shutil
import tempfile
import time as clock
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from fmpy import extract
from fmpy.fmi2 import FMU2Slave, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE, fmi2True
from fmpy.logging import addLoggerProxy

from .system import Port, System, WiringError, evaluation_order, model_description, resolved_connections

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

    def __getitem__(self, name: str) -> np.ndarray:
        try:
            return self.values[:, self.names.index(name)]
        except ValueError:
            raise KeyError(f"{name!r} was not recorded; recorded: {', '.join(self.names)}") from None

    def to_csv(self, path: Path) -> None:
        header = ",".join(["time", *self.names])
        np.savetxt(path, np.column_stack([self.time, self.values]), delimiter=",",
                   header=header, comments="", fmt="%.17g")


class _Extracted:
    """FMU archives unpacked once per process, reused by every instance and run."""

    def __init__(self):
        self._root = Path(tempfile.mkdtemp(prefix="cosim_fmus_"))
        self._dirs: dict[tuple[Path, float], Path] = {}

    def directory(self, fmu: Path) -> Path:
        key = (fmu.resolve(), fmu.stat().st_mtime)
        if key not in self._dirs:
            self._dirs[key] = Path(extract(str(fmu), str(self._root / f"{len(self._dirs)}_{fmu.stem}")))
        return self._dirs[key]

    def cleanup(self) -> None:
        shutil.rmtree(self._root, ignore_errors=True)


_EXTRACTED = _Extracted()


class Instance:
    """One FMU instance with a logger that keeps its messages, and raw, status-checked FMI calls."""

    def __init__(self, name: str, fmu: Path):
        self.name = name
        self.description = model_description(fmu)
        self.variables = {v.name: v for v in self.description.modelVariables}
        self.messages: list[str] = []
        self.time = 0.0
        self._callbacks = fmi2CallbackFunctions()
        self._callbacks.logger = fmi2CallbackLoggerTYPE(self._log)
        addLoggerProxy(ctypes.byref(self._callbacks))
        self._fmu = FMU2Slave(guid=self.description.guid, unzipDirectory=str(_EXTRACTED.directory(fmu)),
                              modelIdentifier=self.description.coSimulation.modelIdentifier,
                              instanceName=name)
        self._raw = self._fmu._functions  # the C functions, without fmpy's per-call checks
        self.component = None
        self.initialized = False

    def _log(self, env, instance_name, status, category, message):
        self.messages.append(message.decode("utf-8", "replace") if message else "")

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


class _Transfer:
    """One fmi2GetReal or fmi2SetReal call on a block of variables, with preallocated buffers."""

    def __init__(self, instance: Instance, call: str, names: list[str]):
        self.instance, self.call, self.names = instance, call, names
        self.vrs = (ctypes.c_uint * len(names))(*(instance.variables[n].valueReference for n in names))
        self.buffer = (ctypes.c_double * len(names))()
        self.array = np.frombuffer(self.buffer)
        self.function = instance._raw["fmi2GetReal" if call == "get" else "fmi2SetReal"]
        self.slots = np.zeros(len(names), dtype=int)


def _plan(system: System, instances: dict[str, Instance]):
    """The per-instant sequence of get/set transfers, and the recorded output names."""
    sources = resolved_connections(system)
    order = evaluation_order(system)
    slot = {output: i for i, output in enumerate(order)}
    dependencies = {Port(c, u.variable.name): u.dependencies for c, inst in instances.items()
                    for u in inst.description.outputs}
    steps: list[tuple[str, str, list[str]]] = []
    already_set: set[Port] = set()

    def add(call: str, component: str, name: str) -> None:
        if steps and steps[-1][0] == call and steps[-1][1] == component:
            steps[-1][2].append(name)
        else:
            steps.append((call, component, [name]))

    for output in order:
        declared = dependencies[output]
        inputs = ([Port(output.component, v.name) for v in declared] if declared is not None
                  else [p for p in sources if p.component == output.component])
        for port in inputs:
            if port in sources and port not in already_set:
                add("set", port.component, port.variable)
                already_set.add(port)
        add("get", output.component, output.variable)
    for port in sources:
        if port not in already_set:
            add("set", port.component, port.variable)

    transfers = []
    for call, component, names in steps:
        transfer = _Transfer(instances[component], call, names)
        ports = [Port(component, n) for n in names]
        transfer.slots[:] = [slot[p] if call == "get" else slot[sources[p]] for p in ports]
        transfers.append(transfer)
    return transfers, [str(output) for output in order]


def simulate(system: System, stop_time: float, start_time: float = 0.0, timing: bool = False) -> Result:
    """Run the system from start_time to stop_time (s) at its fixed step; record every output.

    Returns a Result with the outputs at t_0 ... t_n (n = round((stop - start) / step)).
    timing: also measure the seconds spent inside each instance's get, set and doStep calls
    (``result.timing["calls"]``); the timer's own cost then counts as the master's.
    Raises WiringError for a bad system and SimulationError when an FMU refuses a call.
    """
    if not system.step > 0:
        raise WiringError(f"step = {system.step} s: the communication step must be > 0")
    if not stop_time > start_time:
        raise WiringError(f"stop_time = {stop_time} s must be greater than start_time = {start_time} s")
    n_steps = int(round((stop_time - start_time) / system.step))
    instances: dict[str, Instance] = {}
    try:
        for name, component in system.components.items():
            instances[name] = Instance(name, Path(component.fmu))
            instances[name].instantiate()
            instances[name].set_parameters(dict(component.parameters))
        transfers, names = _plan(system, instances)
        for instance in instances.values():
            instance.initialize(start_time, stop_time)
        return _run(system, instances, transfers, names, n_steps, start_time, timing)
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


def _run(system, instances, transfers, names, n_steps, start_time, timing) -> Result:
    h = system.step
    values = np.zeros(len(names))
    record = np.empty((n_steps + 1, len(names)))
    seconds = {f"{name}.{kind}": 0.0 for name in instances for kind in ("get", "set", "doStep")}

    def wrap(function, instance, kind):
        return _timed(function, seconds, f"{instance.name}.{kind}") if timing else function

    stepping = [(inst, wrap(inst._raw["fmi2DoStep"], inst, "doStep"), inst.component)
                for inst in instances.values()]
    calls = [(t, wrap(t.function, t.instance, t.call), t.instance.component, t.vrs, len(t.names),
              t.buffer, t.array, t.slots, t.call == "get") for t in transfers]
    started = clock.perf_counter()
    for k in range(n_steps + 1):
        t = start_time + k * h
        for transfer, function, component, vrs, n, buffer, array, slots, is_get in calls:
            if is_get:
                status = function(component, vrs, n, buffer)
                values[slots] = array
            else:
                array[:] = values[slots]
                status = function(component, vrs, n, buffer)
            if status:
                transfer.instance.time = t
                transfer.instance.check(f"fmi2{transfer.call.capitalize()}Real({', '.join(transfer.names)})",
                                        status)
        record[k] = values
        if k == n_steps:
            break
        for instance, do_step, component in stepping:
            status = do_step(component, t, h, fmi2True)
            if status:
                instance.time = t
                instance.check("fmi2DoStep", status)
    wall = clock.perf_counter() - started
    time = start_time + h * np.arange(n_steps + 1)
    return Result(time, names, record, timing={"wall_s": wall, "steps": n_steps,
                                               **({"calls": seconds} if timing else {})})
