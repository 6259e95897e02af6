"""What one ``cosim run`` applies to every co-simulation of its experiments.

``cosim run rc --set plant.m1=3`` fixes the parameter ``m1`` of the component ``plant`` in every
co-simulation the experiment runs, its perturbed cases included (a value the experiment gives
that parameter itself is replaced), wherever that component's FMU has the parameter. Rows an
experiment computes from the paper's parameters without co-simulating (designs, spectra, the
continuous model) do not change; the report's run section records each setting and how many
co-simulations it reached.

The experiments call ``simulate`` from here: the master's ``simulate`` with the settings applied,
each co-simulation counted and timed (``tally``, what ``cosim run --timing`` reports).

A value is checked before any work, against what the FMU declares (the parameter exists, its
type, its min and max) and then by the FMU itself (``probe``), which also knows open bounds such
as a mass that must be > 0.
"""
from __future__ import annotations

import dataclasses
import math
import re
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable, Mapping

from .system import Component, System, model_description

#: COMPONENT.PARAMETER=VALUE, as --set takes it
SETTING_PATTERN = re.compile(r"([A-Za-z_][A-Za-z0-9_]*)\.([A-Za-z_][A-Za-z0-9_.]*)=(.*)")
_BOOLEANS = {"true": True, "1": True, "false": False, "0": False}


class SettingError(ValueError):
    """A ``--set`` that cannot apply; the message names it and what is allowed."""


@dataclass(frozen=True)
class Setting:
    """One ``--set COMPONENT.PARAMETER=VALUE``, its value typed as the FMU declares it."""

    component: str
    parameter: str
    value: float | int | bool
    unit: str = ""
    start: str = ""  # the FMU's start value, as declared

    @property
    def name(self) -> str:
        return f"{self.component}.{self.parameter}"

    def text(self) -> str:
        value = str(self.value).lower() if isinstance(self.value, bool) else f"{self.value:g}"
        return f"{self.name} = {value}{' ' + self.unit if self.unit else ''}"


@dataclass
class Tally:
    """The co-simulations of this process since ``reset``: how many, their time, and how many
    each setting reached."""

    count: int = 0
    seconds: float = 0.0
    reached: dict[str, int] = field(default_factory=dict)


_settings: tuple[Setting, ...] = ()
_tally = Tally()


def _typed(text: str, variable, option: str):
    """The value ``text`` as the FMU variable's type, inside its declared range."""
    unit = f" {variable.unit}" if getattr(variable, "unit", None) else ""
    if variable.type == "Boolean":
        if text.strip().lower() not in _BOOLEANS:
            raise SettingError(f"{option}: {text!r} is not a Boolean; allowed: true or false")
        return _BOOLEANS[text.strip().lower()]
    if variable.type == "Integer":
        if not re.fullmatch(r"[+-]?[0-9]+", text.strip()):
            raise SettingError(f"{option}: {text!r} is not an integer; allowed: an integer"
                               f"{_range_text(variable, unit)}")
        value = int(text)
    elif variable.type == "Real":
        try:
            value = float(text)
        except ValueError:
            raise SettingError(f"{option}: {text!r} is not a number; allowed: a number"
                               f"{_range_text(variable, unit)}") from None
        if not math.isfinite(value):
            raise SettingError(f"{option}: {text!r}; allowed: a finite number{_range_text(variable, unit)}")
    else:
        raise SettingError(f"{option}: the parameter is of type {variable.type}; --set takes Real, "
                           f"Integer and Boolean parameters")
    low, high = _bound(variable.min), _bound(variable.max)
    if (low is not None and value < low) or (high is not None and value > high):
        raise SettingError(f"{option}: {value:g}{unit} is out of the declared range; allowed: "
                           f"{_range_text(variable, unit).strip()}")
    return value


def _bound(value) -> float | None:
    return None if value is None else float(value)


def _range_text(variable, unit: str) -> str:
    low, high = _bound(variable.min), _bound(variable.max)
    if low is None and high is None:
        return ""
    as_text = (lambda x: f"{int(x)}") if variable.type == "Integer" else (lambda x: f"{x:g}")
    return (f" in [{'-inf' if low is None else as_text(low)}, "
            f"{'inf' if high is None else as_text(high)}]{unit}")


def checked(texts: Iterable[str], fmus: Mapping[str, Iterable[Path]]) -> tuple[Setting, ...]:
    """The settings ``texts`` (``COMPONENT.PARAMETER=VALUE`` each), checked against the FMUs
    ``fmus`` (component name -> the FMU files that component has in the experiment's loops):
    the component exists, one of its FMUs has the parameter, the value fits the declared type
    and range of every one that has it. Raises SettingError naming what is wrong."""
    settings: dict[str, Setting] = {}
    for text in texts:
        match = SETTING_PATTERN.fullmatch(text.strip())
        if not match:
            raise SettingError(f"--set {text!r} is not COMPONENT.PARAMETER=VALUE (for example "
                               f"plant.m1=3)")
        component, parameter, raw = match.groups()
        option = f"--set {component}.{parameter}"
        if component not in fmus:
            raise SettingError(f"{option}: no component {component!r} in this run's loops; "
                               f"components: {', '.join(fmus)}")
        found = []
        for path in fmus[component]:
            variables = {v.name: v for v in model_description(path).modelVariables}
            variable = variables.get(parameter)
            if variable is not None and variable.causality == "parameter":
                found.append((Path(path), variable))
        if not found:
            names = sorted({v.name for path in fmus[component] for v in model_description(path).modelVariables
                            if v.causality == "parameter"})
            raise SettingError(f"{option}: {component} ({', '.join(Path(p).stem for p in fmus[component])}) "
                               f"has no parameter {parameter!r}; its parameters: {', '.join(names)}")
        if f"{component}.{parameter}" in settings:
            raise SettingError(f"{option} is given twice")
        # typed and range-checked against every FMU of the component that has the parameter
        value = [_typed(raw, variable, option) for _, variable in found][0]
        variable = found[0][1]
        settings[f"{component}.{parameter}"] = Setting(component, parameter, value, variable.unit or "",
                                                       str(variable.start))
    return tuple(settings.values())


def probe_systems(settings: Iterable[Setting], fmus: Mapping[str, Iterable[Path]]) -> list[System]:
    """One-component Systems, each an FMU of the run with its settings, for the FMU's own check of
    the values (initialisation refuses what the model refuses, naming the variable and range)."""
    by_component: dict[str, dict] = {}
    for setting in settings:
        by_component.setdefault(setting.component, {})[setting.parameter] = setting.value
    systems = []
    for component, values in by_component.items():
        for path in fmus[component]:
            declared = {v.name for v in model_description(path).modelVariables if v.causality == "parameter"}
            mine = {name: value for name, value in values.items() if name in declared}
            if mine:
                systems.append(System({component: Component(Path(path), mine)}, []))
    return systems


def use(settings: Iterable[Setting]) -> None:
    """Apply ``settings`` to every co-simulation of this process from now on, and reset the tally."""
    global _settings, _tally
    _settings = tuple(settings)
    _tally = Tally(reached={setting.name: 0 for setting in _settings})


def settings() -> tuple[Setting, ...]:
    return _settings


def tally() -> Tally:
    return _tally


def _has_parameter(component: Component, parameter: str) -> bool:
    return any(v.name == parameter and v.causality == "parameter"
               for v in model_description(component.fmu).modelVariables)


def applied(system: System, count: bool = False) -> System:
    """``system`` with the settings applied to its components (count: tally each one reached)."""
    components = dict(system.components)
    for setting in _settings:
        component = components.get(setting.component)
        if component is not None and _has_parameter(component, setting.parameter):
            components[setting.component] = component.with_parameters(**{setting.parameter: setting.value})
            if count:
                _tally.reached[setting.name] += 1
    return dataclasses.replace(system, components=components) if _settings else system


def parameters_of(component: str, fmu: Path, parameters: Mapping[str, object]) -> dict:
    """``parameters`` of the component ``component`` (FMU ``fmu``) with the settings over them: for
    what a loop computes from its parameters before it runs (a path's duration)."""
    result = dict(parameters)
    for setting in _settings:
        if setting.component == component and _has_parameter(Component(Path(fmu)), setting.parameter):
            result[setting.parameter] = setting.value
    return result


def simulate(system: System, *args, **kwargs):
    """``cosim.master.simulate`` of ``system`` with the settings applied, counted and timed."""
    from . import master

    system = applied(system, count=True)
    started = time.perf_counter()
    try:
        return master.simulate(system, *args, **kwargs)
    finally:
        _tally.count += 1
        _tally.seconds += time.perf_counter() - started
