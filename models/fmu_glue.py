"""Thin glue shared by every FMU of the package (packed, identical, into each FMU).

A model declares its interface as a tuple of ``Var`` and implements its physics or control law in
plain functions of its own module. ``ServoSlave`` registers the variables with pythonfmu, checks
every value that is set against its declared range, and writes a standard-complete
modelDescription: units, min/max, output dependencies and InitialUnknowns, which pythonfmu's
stock XML lacks.
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Optional, Tuple
from xml.etree.ElementTree import Element, SubElement

from pythonfmu import Fmi2Slave
from pythonfmu.default_experiment import DefaultExperiment
from pythonfmu.enums import Fmi2Causality, Fmi2Variability
from pythonfmu.variables import Boolean, Integer, Real

COMMUNICATION_STEP = 1e-3  # s, the package's default fixed step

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


class ServoSlave(Fmi2Slave):
    """Base of every FMU of the package: declared variables, range checks, complete XML.

    Subclasses set ``variables`` and ``description`` and implement ``do_step``; they may override
    ``prepare`` (called when initialisation ends: build matrices, allocate delay lines).
    """

    variables: Tuple[Var, ...] = ()
    default_experiment = experiment(1.0)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._declared = {v.name: v for v in self.variables}
        self._initialised = False
        self._initialising = False
        for var in self.variables:
            setattr(self, var.name, var.start)
            causality, variability = _CAUSALITY[var.kind]
            if var.kind == "parameter" and isinstance(var.start, bool):
                variability = Fmi2Variability.fixed
            fmi_type = _TYPES[type(var.start)]
            is_output = var.kind.endswith("output")
            getter = getattr(self, f"_get_{var.name}", None) if is_output else None
            # a C-level getter: pythonfmu's default is a Python lambda called on every read
            getter = getter or functools.partial(getattr, self, var.name)
            self.register_variable(fmi_type(var.name, causality=causality, variability=variability,
                                            description=var.description, getter=getter,
                                            setter=self._setter(var)))

    def _setter(self, var: Var):
        if var.kind.endswith("output"):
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
                self.prepare()
        return set_value

    def enter_initialization_mode(self):
        # Importers may read outputs in initialisation mode: give them values derived from the
        # parameters as they stand, re-derived whenever one is set until initialisation ends.
        self._initialising = True
        self.prepare()

    def exit_initialization_mode(self):
        for var in self.variables:
            var.check(getattr(self, var.name))
        self.prepare()
        self._initialising = False
        self._initialised = True

    def prepare(self) -> None:
        """Derive internal data from the parameters once initialisation ends."""

    # --- FMU state -----------------------------------------------------------------------------
    # The FMI layer saves every attribute but these (fmi_export/bridge.py: save_state, load_state):
    # delay lines, integrators, filter states and solved coefficients live in other attributes.
    _NOT_STATE = frozenset({"vars", "_declared", "log_queue"})

    # --- modelDescription -------------------------------------------------------------------
    def to_xml(self, model_options=dict()) -> Element:
        root = super().to_xml(model_options)
        index = {v.name: i + 1 for i, v in enumerate(self.vars.values())}
        self._add_units(root)
        for element in root.find("ModelVariables"):
            var = self._declared.get(element.get("name"))
            if var is not None:
                self._annotate(element, var)
        root.remove(root.find("ModelStructure"))
        structure = SubElement(root, "ModelStructure")
        outputs = [v for v in self.variables if v.kind.endswith("output")]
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
            tool = SubElement(SubElement(element, "Annotations"), "Tool", name="servo-fmu")
            SubElement(tool, "Bounds", **{f"exclusive{side}": "true" for side, on in
                                          (("Min", var.exclusive_minimum), ("Max", var.exclusive_maximum)) if on})
