"""Thin glue shared by every FMU of the package (packed, identical, into each FMU).

A model declares its interface as a tuple of ``Var``, its internal state as a tuple of ``State``,
and implements its physics or control law in plain functions of its own module. ``ServoSlave``
registers the variables with pythonfmu, checks every value that is set against its declared
range, re-derives the model when a parameter changes during initialisation, saves and restores
the declared variables and internal state, and writes a standard-complete modelDescription: units,
min/max, output dependencies, InitialUnknowns (which pythonfmu's stock XML lacks) and the internal
state, from which the build generates the native twin's tables.

What a model writes, here and in its C twin: ``prepare`` (derive from the parameters: matrices,
delay lines, the internal state at its start), ``step`` (advance the internal state over one
communication step), ``publish`` (the outputs at a time, from the inputs, the state and what
prepare derived; outputs read through a ``_get_<name>`` method are computed when read instead).
"""
from __future__ import annotations

import functools
import math
import struct
from dataclasses import dataclass
from typing import Optional, Tuple, Union
from xml.etree.ElementTree import Element, SubElement

import numpy as np
from pythonfmu import Fmi2Slave
from pythonfmu.default_experiment import DefaultExperiment
from pythonfmu.enums import Fmi2Causality, Fmi2Variability
from pythonfmu.variables import Boolean, Integer, Real

COMMUNICATION_STEP = 1e-3  # s, the package's default fixed step
TOOL = "servo-fmu"  # the modelDescription's annotations of this package

_CAUSALITY = {
    "parameter": (Fmi2Causality.parameter, Fmi2Variability.fixed),
    "tunable": (Fmi2Causality.parameter, Fmi2Variability.tunable),
    "input": (Fmi2Causality.input, Fmi2Variability.continuous),
    "output": (Fmi2Causality.output, Fmi2Variability.continuous),
    "discrete_output": (Fmi2Causality.output, Fmi2Variability.discrete),
}
_TYPES = {float: Real, int: Integer, bool: Boolean}


def experiment(stop_time: float) -> DefaultExperiment:
    """A DefaultExperiment from 0 to stop_time (s) at the package's 1 ms step."""
    return DefaultExperiment(start_time=0.0, stop_time=stop_time, step_size=COMMUNICATION_STEP)


@dataclass(frozen=True)
class Var:
    """One FMU variable.

    kind: ``parameter`` (fixed after initialisation), ``tunable``, ``input``, ``output`` or
        ``discrete_output``.
    start: start value; its Python type (float, int, bool) is the FMI type.
    depends_on: for outputs, the inputs this output depends on at the same instant
        (direct feedthrough); empty for outputs computed from the state alone.
    minimum, maximum: the allowed closed range; ``exclusive_minimum`` and ``exclusive_maximum``
        open a bound (a mass must be > 0). Values outside, and non-finite values, are refused.
    """

    name: str
    kind: str
    start: object
    unit: str = ""
    description: str = ""
    minimum: Optional[float] = None
    maximum: Optional[float] = None
    exclusive_minimum: bool = False
    exclusive_maximum: bool = False
    depends_on: Tuple[str, ...] = ()

    @property
    def is_output(self) -> bool:
        return self.kind.endswith("output")

    def check(self, value) -> None:
        """Raise ValueError naming this variable and its allowed range if value is not allowed."""
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            return
        if not math.isfinite(value):
            raise ValueError(f"{self.name} = {value} is not finite; allowed: {self.range_text()}")
        too_low = self.minimum is not None and (
            value <= self.minimum if self.exclusive_minimum else value < self.minimum)
        too_high = self.maximum is not None and (
            value >= self.maximum if self.exclusive_maximum else value > self.maximum)
        if too_low or too_high:
            raise ValueError(f"{self.name} = {value:g} {self.unit} is out of range; "
                             f"allowed: {self.range_text()}".replace("  ", " "))

    def range_text(self) -> str:
        if self.minimum is None and self.maximum is None:
            return f"any finite number ({self.unit})" if self.unit else "any finite number"
        low = "(" if self.exclusive_minimum else "["
        lo = "-inf" if self.minimum is None else f"{self.minimum:g}"
        hi = "inf" if self.maximum is None else f"{self.maximum:g}"
        high = ")" if self.exclusive_maximum else "]"
        return f"{low}{lo}, {hi}{high} {self.unit}".strip()


SAMPLE_TIME = Var("sample_time", "parameter", COMMUNICATION_STEP, "s",
                  "Step the law is discretised at; must equal the communication step",
                  0.0, exclusive_minimum=True)
"""The sample time every discrete controller declares (its laws hold for no other step)."""


def check_step(step_size: float, sample_time: float) -> None:
    """Refuse a communication step other than the sample time a law is discretised at."""
    if abs(step_size - sample_time) > 1e-9 * sample_time:
        raise ValueError(f"communication step {step_size:g} s differs from sample_time = "
                         f"{sample_time:g} s, the step the controller is discretised at; "
                         "set sample_time to the communication step")


@dataclass(frozen=True)
class State:
    """A part of a model's internal state: what a step advances and a restore must bring back.

    name: its name in saved states and in the C twin's ModelState (a C identifier).
    size: None for one number; a whole number for an array of that length; the name of an
        Integer parameter for an array of its value's length (a delay line of N samples).
    path: where the Python model keeps it, an attribute path ("_law.delay_line"); "_" + name
        by default.
    index_of: makes it an index (a whole number) into the array State of that name: a saved
        value must lie in [0, its length).
    """

    name: str
    size: Union[None, int, str] = None
    path: Optional[str] = None
    index_of: Optional[str] = None
    description: str = ""

    @property
    def attribute_path(self) -> str:
        return self.path or f"_{self.name}"


class StateError(ValueError):
    """A saved state this model does not take; the message says why."""


# A saved state's payload, for both flavours (the native one is fmi_export/table_model.c), after
# the layer's header (fmi_export/layer_core.c: format mark, model, GUID, machine state, time, checksum):
#   u64 flags (bit 0: the model was derived and its internal state follows; bit 1: in
#   initialisation; bit 2: initialised), f64 start time,
#   each input and parameter in the variable table's order (Real f64, Integer and Boolean i64),
#   then, when derived, each State in its declared order: u64 count, count values (f64; an index
#   i64). Little-endian whatever the platform.
_DERIVED, _INITIALISING, _INITIALISED = 1, 2, 4


class _Reader:
    def __init__(self, data: bytes, model: str):
        self._data, self._at, self._model = data, 0, model

    def take(self, code: str, what: str):
        size = struct.calcsize(code)
        if len(self._data) - self._at < size:
            raise StateError(f"{self._model} state: {len(self._data)} bytes end inside {what}")
        value = struct.unpack_from(code, self._data, self._at)
        self._at += size
        return value if len(value) > 1 else value[0]

    def take_bytes(self, count: int, what: str) -> bytes:
        if len(self._data) - self._at < count:
            raise StateError(f"{self._model} state: {len(self._data)} bytes end inside {what}")
        self._at += count
        return self._data[self._at - count:self._at]

    def done(self) -> None:
        if self._at != len(self._data):
            raise StateError(f"{self._model} state: {len(self._data) - self._at} bytes follow its last value")


class ServoSlave(Fmi2Slave):
    """Base of every FMU of the package: declared variables and state, range checks, complete XML.

    Subclasses set ``variables``, ``state`` and ``description`` and implement ``step``; they may
    override ``prepare`` (called on entering and leaving initialisation and when a parameter is
    set during it: build matrices, allocate delay lines, set the state to its start) and
    ``publish``.
    """

    variables: Tuple[Var, ...] = ()
    state: Tuple[State, ...] = ()
    default_experiment = experiment(1.0)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._declared = {v.name: v for v in self.variables}
        self._initialised = False
        self._initialising = False
        self._derived = False
        self._start_time = 0.0
        self._time = 0.0
        for var in self.variables:
            setattr(self, var.name, var.start)
            causality, variability = _CAUSALITY[var.kind]
            if var.kind == "parameter" and isinstance(var.start, bool):
                variability = Fmi2Variability.fixed
            fmi_type = _TYPES[type(var.start)]
            getter = getattr(self, f"_get_{var.name}", None) if var.is_output else None
            # a C-level getter: pythonfmu's default is a Python lambda called on every read
            getter = getter or functools.partial(getattr, self, var.name)
            self.register_variable(fmi_type(var.name, causality=causality, variability=variability,
                                            description=var.description, getter=getter,
                                            setter=self._setter(var)))

    def _setter(self, var: Var):
        if var.is_output:
            def refuse(value):
                raise ValueError(f"{var.name} is an output and cannot be set")
            return refuse
        # decided once here, not on each of the thousands of sets per simulated second
        fixed, rederives = var.kind == "parameter", var.kind in ("parameter", "tunable")
        check, name = var.check, var.name
        low = -math.inf if var.minimum is None else var.minimum
        high = math.inf if var.maximum is None else var.maximum

        def set_value(value):
            if fixed and self._initialised:
                raise ValueError(f"{name} is a fixed parameter and cannot change after "
                                 "initialisation; set it before exitInitializationMode")
            if not (type(value) is float and low < value < high):  # strictly inside: allowed
                check(value)
            setattr(self, name, value)
            if rederives and self._initialising:
                self._derive()
        return set_value

    # --- the FMI calls ---------------------------------------------------------------------------
    def setup_experiment(self, start_time, stop_time, tolerance):
        self._start_time = self._time = start_time

    def enter_initialization_mode(self):
        # Importers may read outputs in initialisation mode: give them values derived from the
        # parameters as they stand, re-derived whenever one is set until initialisation ends.
        self._initialising = True
        self._derive()

    def exit_initialization_mode(self):
        for var in self.variables:
            var.check(getattr(self, var.name))
        self._derive()
        self._initialising = False
        self._initialised = True

    def do_step(self, current_time, step_size):
        self.step(current_time, step_size)
        self._time = current_time + step_size
        self.publish(self._time)
        return True

    def _derive(self):
        self._derived = False
        self.prepare()
        self._derived = True
        self.publish(self._time)

    # --- what a model writes -----------------------------------------------------------------------
    def prepare(self) -> None:
        """Derive internal data from the parameters and put the internal state at its start."""

    def step(self, current_time: float, step_size: float) -> None:
        """Advance the internal state from current_time over step_size (s); raise to refuse."""
        raise NotImplementedError

    def publish(self, time: float) -> None:
        """Set the outputs kept as attributes for the time (s) from the state."""

    # --- saved state -------------------------------------------------------------------------------
    def _saved_variables(self):
        return [v for v in self.variables if not v.is_output]

    def _state_value(self, item: State):
        obj = self
        for part in item.attribute_path.split("."):
            obj = getattr(obj, part)
        return obj

    def _set_state_value(self, item: State, value) -> None:
        *parents, last = item.attribute_path.split(".")
        obj = self
        for part in parents:
            obj = getattr(obj, part)
        if item.size is not None:  # an array stays the kind of array prepare() made it
            current = getattr(obj, last)
            value = np.array(value, dtype=current.dtype) if isinstance(current, np.ndarray) else list(value)
        setattr(obj, last, value)

    def state_payload(self) -> bytes:
        """The saved state's payload: see the format above."""
        flags = ((_DERIVED if self._derived else 0) | (_INITIALISING if self._initialising else 0)
                 | (_INITIALISED if self._initialised else 0))
        parts = [struct.pack("<Qd", flags, self._start_time)]
        for var in self._saved_variables():
            value = getattr(self, var.name)
            parts.append(struct.pack("<d", value) if isinstance(var.start, float) else struct.pack("<q", int(value)))
        if self._derived:
            for item in self.state:
                values = np.atleast_1d(np.asarray(self._state_value(item), dtype="<i8" if item.index_of else "<f8"))
                parts += [struct.pack("<Q", values.size), values.tobytes()]
            parts.append(self._extra_payload())
        return b"".join(parts)

    def _extra_payload(self) -> bytes:
        """What a composite model (a loop) saves after its own state."""
        return b""

    def restore_payload(self, data: bytes, time: float) -> None:
        """Restore a payload of ``state_payload`` at the time (s) the layer saved it: every value
        checked, the model re-derived from the saved parameters, its state written back and the
        outputs published, or StateError (the model as it was)."""
        saved = self._read_payload(bytes(data))
        backup = self._read_payload(self.state_payload()), self._time
        try:
            self._apply(*saved, time)
        except BaseException:
            self._apply(*backup[0], backup[1])
            raise

    def _read_payload(self, data: bytes):
        """(values, state, extra, flags, start time) of a payload, every value checked."""
        model = type(self).__name__
        reader = _Reader(data, model)
        flags, start_time = reader.take("<Qd", "the flags and the start time")
        if flags & ~(_DERIVED | _INITIALISING | _INITIALISED) or (flags & _INITIALISING and flags & _INITIALISED):
            raise StateError(f"{model} state: flags {flags:#x} are not a saved state's")
        if not math.isfinite(start_time):
            raise StateError(f"{model} state: start time {start_time} is not finite")
        values = {}
        for var in self._saved_variables():
            if isinstance(var.start, float):
                value = reader.take("<d", var.name)
            else:
                value = reader.take("<q", var.name)
                if isinstance(var.start, bool):
                    if value not in (0, 1):
                        raise StateError(f"{model} state: {var.name} = {value} is not a Boolean (0 or 1)")
                    value = bool(value)
            try:
                var.check(value)
            except ValueError as error:
                raise StateError(f"{model} state: {error}") from None
            values[var.name] = value
        saved_state, extra = {}, None
        if flags & _DERIVED:
            for item in self.state:
                count = reader.take("<Q", f"the length of {item.name}")
                expected = self._length(item, values)
                if count != expected:
                    raise StateError(f"{model} state: {item.name} has {count} values; the saved parameters "
                                     f"make it {expected}")
                numbers = np.frombuffer(reader.take_bytes(8 * count, item.name),
                                        dtype="<i8" if item.index_of else "<f8")
                if item.index_of:
                    bound = self._length(next(s for s in self.state if s.name == item.index_of), values)
                    if not np.all((numbers >= 0) & (numbers < bound)):
                        raise StateError(f"{model} state: {item.name} = {int(numbers[0])} is outside [0, {bound}), "
                                         f"the indices of {item.index_of}")
                elif not np.all(np.isfinite(numbers)):
                    raise StateError(f"{model} state: {item.name} holds a value that is not finite")
                saved_state[item.name] = numbers.tolist()[0] if item.size is None else numbers.tolist()
            extra = self._read_extra(reader)
        reader.done()
        return values, saved_state, extra, flags, start_time

    def _read_extra(self, reader: "_Reader"):
        """What _extra_payload wrote, checked as far as it can be before the model is derived."""
        return None

    def _restore_extra(self, extra, time: float) -> None:
        """Bring back what _read_extra read, after the model's own state is restored."""

    @staticmethod
    def _length(item: State, values: dict) -> int:
        if item.size is None:
            return 1
        return item.size if isinstance(item.size, int) else int(values[item.size])

    def _apply(self, values, saved_state, extra, flags, start_time, time) -> None:
        for name, value in values.items():
            setattr(self, name, value)
        self._start_time, self._time = start_time, time
        self._initialising, self._initialised = bool(flags & _INITIALISING), bool(flags & _INITIALISED)
        self._derived = False
        if not flags & _DERIVED:
            for var in self.variables:
                if var.is_output:
                    setattr(self, var.name, var.start)
            return
        self.prepare()
        for item in self.state:
            self._set_state_value(item, saved_state[item.name])
        self._restore_extra(extra, time)
        self._derived = True
        self.publish(time)
        for var in self.variables:
            if var.is_output and isinstance(var.start, float):
                value = self.vars[self._vr[var.name]].getter()
                if not math.isfinite(value):
                    raise StateError(f"{type(self).__name__} state: it gives the output {var.name} = {value}")

    @functools.cached_property
    def _vr(self):
        return {var.name: vr for vr, var in self.vars.items()}

    # --- modelDescription -------------------------------------------------------------------
    def to_xml(self, model_options=dict()) -> Element:
        root = super().to_xml(model_options)
        index = {v.name: i + 1 for i, v in enumerate(self.vars.values())}
        self._add_units(root)
        self._add_state(root)
        for element in root.find("ModelVariables"):
            var = self._declared.get(element.get("name"))
            if var is not None:
                self._annotate(element, var)
        root.remove(root.find("ModelStructure"))
        structure = SubElement(root, "ModelStructure")
        outputs = [v for v in self.variables if v.is_output]
        if outputs:
            out_node = SubElement(structure, "Outputs")
            init_node = SubElement(structure, "InitialUnknowns")
            for var in outputs:
                deps = " ".join(str(index[name]) for name in var.depends_on)
                SubElement(out_node, "Unknown", index=str(index[var.name]), dependencies=deps)
                SubElement(init_node, "Unknown", index=str(index[var.name]))
        return root

    def _add_units(self, root: Element) -> None:
        units = sorted({v.unit for v in self.variables if v.unit and isinstance(v.start, float)})
        if not units:
            return
        definitions = Element("UnitDefinitions")
        for unit in units:
            SubElement(definitions, "Unit", name=unit)
        position = list(root).index(root.find("CoSimulation")) + 1
        root.insert(position, definitions)

    def _add_state(self, root: Element) -> None:
        """The internal state as a VendorAnnotation (before ModelVariables, as the schema orders it)."""
        annotations = Element("VendorAnnotations")
        internal = SubElement(SubElement(annotations, "Tool", name=TOOL), "InternalState")
        for item in self.state:
            attributes = {"name": item.name, "description": item.description}
            if item.size is not None:
                attributes["size"] = str(item.size)
            if item.index_of:
                attributes["indexOf"] = item.index_of
            SubElement(internal, "State", **attributes)
        root.insert(list(root).index(root.find("ModelVariables")), annotations)

    @staticmethod
    def _annotate(element: Element, var: Var) -> None:
        type_node = element[0]
        if isinstance(var.start, float) and type_node.get("start") is not None:
            type_node.set("start", repr(var.start))
        if var.unit and isinstance(var.start, float):
            type_node.set("unit", var.unit)
        if var.minimum is not None and not isinstance(var.start, bool):
            type_node.set("min", repr(type(var.start)(var.minimum)))
        if var.maximum is not None and not isinstance(var.start, bool):
            type_node.set("max", repr(type(var.start)(var.maximum)))
        if var.exclusive_minimum or var.exclusive_maximum:
            # FMI's min and max are inclusive; the FMU's C layer reads the exclusive ones here
            tool = SubElement(SubElement(element, "Annotations"), "Tool", name=TOOL)
            SubElement(tool, "Bounds", **{f"exclusive{side}": "true" for side, on in
                                          (("Min", var.exclusive_minimum), ("Max", var.exclusive_maximum)) if on})
