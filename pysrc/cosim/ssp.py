"""Systems as SSP 1.0 archives: export a System with its FMUs, load one back into the master.

    export_ssp(two_mass_loop("rc"), "rc.ssp", stop_time=20.0)
    result = simulate(load_ssp("rc.ssp"))          # the archive's own experiment, 0 to 20 s

An .ssp is a ZIP holding ``SystemStructure.ssd`` and every FMU once under ``resources/``. What
another SSP tool needs to run the experiment the archive came from is in SSP 1.0's own elements:

- the DefaultExperiment's startTime and stopTime (the experiment's duration); the master's step
  is in an annotation of type ``MASTER_ANNOTATION`` (SSP 1.0 has no element for it), as is a
  component's rate where it is not 1;
- one ParameterSet for the whole archive, bound on the System, with hierarchical names
  (``ctrl.Kp``): SSP 1.0's naming for system-level bindings, which fmpy's SSP simulator uses
  too; typed as the FMU declares them, each Real in the shortest text that reads back as the
  same double, with its unit. The same set, under the same name, is bound again on each
  component it sets, with the FMU's own names: libcosim and Ecos apply only a component's sets
  (libcosim its first one by default, Ecos the one ``init(parameter_set=...)`` names);
- the step once more as the Open Simulation Platform's annotations (``OSP_ANNOTATION``) state
  it: the experiment's FixedStepAlgorithm baseStepSize (libcosim's master step) and each
  component's StepSizeHint (libcosim and Ecos step a component every ceil(hint / base step) of
  their base steps);
- connections between equal units plain, any other stated with ``suppressUnitConversion`` and
  a LinearTransformation, so that tools which convert no units (libcosim, Ecos) compute what
  unit-aware ones do: between different units of one dimension (m into mm) the conversion
  factor; where the master passes a value unchanged between units it cannot convert (a force in
  N into an input in V), factor 1; a ``System.transformations`` entry becomes that connection's
  LinearTransformation.

This master passes values unchanged. A component fed from an output in another unit of the
same dimension (paper 001's PID, declared in mm and V/mm, fed metres) computes, in the master,
in the unit it is fed: the export writes it in its declared units instead (``_used_units``):
its connections convert (m -> mm, factor 1000) and its Real parameters whose units contain the
substituted unit (the gains, V/m -> V/mm) are rescaled, so that in any tool the FMU computes the
same physical result in the units it declares.

``load_ssp`` reads an archive as a hostile file: only the ssd and the FMUs it references are
unpacked, into a folder private to the process, under ``cosim.system.ArchiveLimits``; a
component source must name a member inside the archive; every bad input (not an archive, an
invalid or oversized ssd, a missing or corrupt FMU, duplicate names, a bad step, time or
parameter, a unit that cannot be converted, an SSP feature this master does not run) is an
SSPError naming the archive and the member or element.
"""
from __future__ import annotations

import filecmp
import math
import numbers
import re
import zipfile
from pathlib import Path

from fmpy.ssp.ssd import validate_tree
from lxml import etree

from . import __version__
from .master import checked_times, private_folder
from .system import (Component, LinearTransformation, System, WiringError, check_sizes,
                     checked_archive, inside_archive, model_description, read_member,
                     resolved_connections, unpack)

NS = {"ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
      "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
      "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
      "master": "urn:servo-fmu:cosim:master",
      "osp": "http://opensimulationplatform.com/SSP/OSPAnnotations"}
#: the Annotation type of the master's settings: FixedStepMaster stepSize, Sampling rate
MASTER_ANNOTATION = "org.servo-fmu.cosim.master"
#: the Annotation type of the Open Simulation Platform's settings, which libcosim and Ecos read:
#: the experiment's FixedStepAlgorithm baseStepSize (libcosim), a component's StepSizeHint (both)
OSP_ANNOTATION = "com.opensimulationplatform"
FMU_TYPE = "application/x-fmu-sharedlibrary"
SSD = "SystemStructure.ssd"
#: an ssd (or ssv) larger than this is refused unread; ours are 5-20 kB
MAX_XML_BYTES = 16 * 2**20

#: unit symbol -> (factor to SI, SI base-unit exponents)
_SI_UNITS = {
    "1": (1.0, {}), "%": (0.01, {}),
    "m": (1.0, {"m": 1}), "mm": (1e-3, {"m": 1}), "s": (1.0, {"s": 1}), "min": (60.0, {"s": 1}),
    "kg": (1.0, {"kg": 1}), "A": (1.0, {"A": 1}), "rad": (1.0, {"rad": 1}),
    "deg": (math.pi / 180.0, {"rad": 1}),
    "N": (1.0, {"kg": 1, "m": 1, "s": -2}), "V": (1.0, {"kg": 1, "m": 2, "s": -3, "A": -1}),
}
_FACTOR = re.compile(r"([A-Za-z%]+|1)(-?\d+)?")
_SYMBOL = re.compile(r"[A-Za-z%]+")
#: no DTD, no entities, no network: an ssd is data
_XML_PARSER = etree.XMLParser(resolve_entities=False, no_network=True, load_dtd=False, huge_tree=False)


class SSPError(WiringError):
    """An .ssp archive this master cannot run: the message names the archive and what is wrong."""


def _q(prefix: str, tag: str) -> str:
    return f"{{{NS[prefix]}}}{tag}"


def _product(text: str) -> tuple[float, dict[str, int]]:
    factor, exponents = 1.0, {}
    for symbol_power in text.split("."):
        match = _FACTOR.fullmatch(symbol_power)
        symbol_factor, base = _SI_UNITS[match.group(1)]  # KeyError, or TypeError (no match): unknown
        power = int(match.group(2) or 1)
        factor *= symbol_factor**power
        for name, exponent in base.items():
            exponents[name] = exponents.get(name, 0) + power * exponent
    return factor, exponents


def si_base_unit(unit: str) -> tuple[float, dict[str, int]] | None:
    """The factor to SI and the SI base-unit exponents of a Modelica unit string such as
    ``"V.s/mm"`` or ``"mm/(s2.V)"``, or None where a symbol is not in ``_SI_UNITS``."""
    numerator, slash, denominator = unit.partition("/")
    try:
        factor, exponents = _product(numerator.strip("()"))
        if slash:
            below, below_exponents = _product(denominator.strip("()"))
            factor /= below
            for name, exponent in below_exponents.items():
                exponents[name] = exponents.get(name, 0) - exponent
    except (KeyError, TypeError):
        return None
    return factor, {name: exponent for name, exponent in exponents.items() if exponent}


def _xs_double(value: float) -> str:
    """repr: the shortest text that reads back as the same double; xs:double spells the specials."""
    return {"inf": "INF", "-inf": "-INF", "nan": "NaN"}.get(repr(value), repr(value))


def _typed_parameters(name: str, component: Component) -> list[tuple[str, object, object]]:
    """(parameter, its fmpy ModelVariable, the value as the variable's type) in the given order.

    Raises WiringError for a name that is no parameter or input of the FMU, or a value its type
    cannot hold exactly.
    """
    variables = {v.name: v for v in model_description(component.fmu).modelVariables}
    settable = [v for v in variables.values() if v.causality in ("parameter", "input")]
    typed = []
    for parameter, value in component.parameters.items():
        variable = variables.get(parameter)
        if variable not in settable:
            raise WiringError(f"{name}: no parameter {parameter!r}; parameters and inputs: "
                              f"{', '.join(v.name for v in settable)}")
        if not isinstance(value, numbers.Real):
            raise WiringError(f"{name}.{parameter} = {value!r}: allowed: a number "
                              f"(the FMU declares it {variable.type})")
        if variable.type == "Real":
            typed.append((parameter, variable, float(value)))
        elif variable.type == "Integer" and float(value).is_integer() and -2**31 <= value < 2**31:
            typed.append((parameter, variable, int(value)))
        elif variable.type == "Boolean" and value in (0, 1):
            typed.append((parameter, variable, bool(value)))
        else:
            raise WiringError(f"{name}.{parameter} = {value!r}: the FMU declares it {variable.type}, "
                              "which cannot hold this value")
    return typed


def _units_element(tag: str, units: set[str]):
    """A Units element defining every unit of ``units`` with a known SI base, or None."""
    known = {unit: si_base_unit(unit) for unit in sorted(units)}
    known = {unit: base for unit, base in known.items() if base is not None}
    if not known:
        return None
    element = etree.Element(tag)
    for unit, (factor, exponents) in known.items():
        definition = etree.SubElement(element, _q("ssc", "Unit"), name=unit)
        base = etree.SubElement(definition, _q("ssc", "BaseUnit"),
                                {name: str(exponent) for name, exponent in exponents.items()})
        if factor != 1.0:
            base.set("factor", _xs_double(factor))
    return element


def _resources(system: System) -> dict[str, str]:
    """Component name -> its FMU's path inside the archive; each distinct FMU file stored once."""
    stored: dict[str, Path] = {}   # archive path -> FMU file
    sources = {}
    for name, component in system.components.items():
        fmu = Path(component.fmu).resolve()
        stem, index = fmu.stem, 1
        while True:
            source = f"resources/{stem}.fmu" if index == 1 else f"resources/{stem}_{index}.fmu"
            if source not in stored or filecmp.cmp(stored[source], fmu, shallow=False):
                break
            index += 1
        stored[source] = fmu
        sources[name] = source
    return sources


def _substituted(unit: str | None, substitution: dict[str, str]) -> str | None:
    return None if unit is None else _SYMBOL.sub(lambda m: substitution.get(m.group(0), m.group(0)), unit)


def _symbol_substitution(used: str, declared: str) -> dict[str, str] | None:
    """declared symbol -> used symbol where ``used`` and ``declared`` are one unit written with
    other symbols of the same dimensions (``m/s`` for ``mm/s``: {mm: m}); None otherwise."""
    used_base, declared_base = si_base_unit(used), si_base_unit(declared)
    if used_base is None or declared_base is None or used_base[1] != declared_base[1]:
        return None
    if _SYMBOL.sub("#", used) != _SYMBOL.sub("#", declared):
        return None
    pairs = {(d, u) for d, u in zip(_SYMBOL.findall(declared), _SYMBOL.findall(used)) if d != u}
    substitution = dict(pairs)
    if len(substitution) != len(pairs) or any(
            si_base_unit(d)[1] != si_base_unit(u)[1] for d, u in substitution.items()):
        return None
    return substitution


def _declared_units(system: System) -> dict[str, str | None]:
    return {f"{name}.{v.name}": v.unit for name, component in system.components.items()
            for v in model_description(component.fmu).modelVariables if v.type == "Real"}


def _used_units(system: System) -> dict[str, dict[str, str]]:
    """Component -> {declared unit symbol: the symbol its values are in, in this system}, for the
    components fed (without a transformation) from an output in another unit of the same
    dimension; propagated along connections until nothing changes. Raises WiringError where a
    component would need two substitutions for one symbol."""
    declared = _declared_units(system)
    used: dict[str, dict[str, str]] = {name: {} for name in system.components}
    for _ in range(len(system.components) + 1):
        changed = False
        for start, end in system.connections:
            if end in system.transformations:
                continue
            start_unit = _substituted(declared[start], used[start.partition(".")[0]])
            component = end.partition(".")[0]
            end_unit = _substituted(declared[end], used[component])
            if start_unit is None or end_unit is None or start_unit == end_unit:
                continue
            substitution = _symbol_substitution(start_unit, declared[end])
            if substitution is None:
                continue  # a unit the tool cannot convert: written as passed unchanged
            for symbol, replacement in substitution.items():
                if used[component].setdefault(symbol, replacement) != replacement:
                    raise WiringError(f"{component}: its inputs are fed {symbol} as "
                                      f"{used[component][symbol]} and as {replacement}; one "
                                      "component can be exported in one unit per symbol only")
                changed = True
        if not changed:
            return used
    return used


def _system_parameters(system: System, used: dict[str, dict[str, str]]) -> list[tuple[str, object, object]]:
    """(hierarchical name, fmpy ModelVariable, value in the variable's declared unit) of every
    parameter the archive sets: the system's values, and for a component exported in other units
    (``_used_units``) also the start values of its Real parameters in a substituted unit (the
    start values of its inputs are overwritten by their connections)."""
    entries = []
    for name, component in system.components.items():
        typed = {parameter: (variable, value) for parameter, variable, value in _typed_parameters(name, component)}
        substitution = used[name]
        if substitution:
            for variable in model_description(component.fmu).modelVariables:
                if (variable.type == "Real" and variable.causality == "parameter"
                        and variable.name not in typed and variable.unit and variable.start is not None
                        and _substituted(variable.unit, substitution) != variable.unit):
                    typed[variable.name] = (variable, float(variable.start))
        for parameter, (variable, value) in typed.items():
            if variable.type == "Real" and substitution and variable.unit:
                in_use = _substituted(variable.unit, substitution)
                if in_use != variable.unit:
                    value = value * si_base_unit(in_use)[0] / si_base_unit(variable.unit)[0]
            entries.append((f"{name}.{parameter}", variable, value))
    return entries


def _parameter_set(name: str, entries):
    parameter_set = etree.Element(_q("ssv", "ParameterSet"), version="1.0", name=name,
                                  nsmap={"ssv": NS["ssv"], "ssc": NS["ssc"]})
    parameters = etree.SubElement(parameter_set, _q("ssv", "Parameters"))
    units = set()
    for parameter, variable, value in entries:
        entry = etree.SubElement(etree.SubElement(parameters, _q("ssv", "Parameter"), name=parameter),
                                 _q("ssv", variable.type))
        if variable.type == "Real":
            entry.set("value", _xs_double(value))
            if variable.unit and si_base_unit(variable.unit):
                entry.set("unit", variable.unit)
                units.add(variable.unit)
        else:
            entry.set("value", str(value).lower())
    units_element = _units_element(_q("ssv", "Units"), units)
    if units_element is not None:
        parameter_set.append(units_element)
    validate_tree(parameter_set, "SystemStructureParameterValues.xsd")
    return parameter_set


def _annotation(parent, kind: str, tag: str, **attributes):
    """Append an Annotation of type ``kind`` holding <tag attributes> (a qualified tag) to the
    Annotations of parent (made when it has none); return that element."""
    annotations = parent.find("ssd:Annotations", NS)
    if annotations is None:
        annotations = etree.SubElement(parent, _q("ssd", "Annotations"))
    annotation = etree.SubElement(annotations, _q("ssc", "Annotation"), type=kind)
    return etree.SubElement(annotation, tag, attributes)


def _linear_transformation(connection, factor: float, offset: float) -> None:
    connection.set("suppressUnitConversion", "true")
    transformation = etree.SubElement(connection, _q("ssc", "LinearTransformation"),
                                      factor=_xs_double(float(factor)))
    if offset:
        transformation.set("offset", _xs_double(float(offset)))


def system_structure(system: System, name: str, sources: dict[str, str], start_time: float,
                     stop_time: float):
    """The SystemStructure.ssd of ``system`` (an lxml element), FMUs at ``sources`` (see
    ``_resources``), DefaultExperiment start_time to stop_time; validated against the SSP 1.0
    schema."""
    resolved_connections(system)  # a system the master would refuse is not exported either
    used = _used_units(system)
    declared = _declared_units(system)
    # every prefix declared here: libcosim's and Ecos's readers match prefixed names, and take
    # a namespace declaration on an annotation's element for one more child
    root = etree.Element(_q("ssd", "SystemStructureDescription"), version="1.0", name=name,
                         generationTool=f"servo-fmu {__version__}", nsmap=NS)
    ssd_system = etree.SubElement(root, _q("ssd", "System"), name=name)
    entries = _system_parameters(system, used)
    per_component: dict[str, list] = {}
    for parameter, variable, value in entries:
        component_name, _, inner = parameter.partition(".")
        per_component.setdefault(component_name, []).append((inner, variable, value))
    if entries:
        binding = etree.SubElement(etree.SubElement(ssd_system, _q("ssd", "ParameterBindings")),
                                   _q("ssd", "ParameterBinding"))
        etree.SubElement(binding, _q("ssd", "ParameterValues")).append(_parameter_set(name, entries))
    elements = etree.SubElement(ssd_system, _q("ssd", "Elements"))
    units: set[str] = set()
    for component_name, component in system.components.items():
        element = etree.SubElement(elements, _q("ssd", "Component"), name=component_name,
                                   source=sources[component_name], implementation="CoSimulation")
        ports = [v for v in model_description(component.fmu).modelVariables
                 if v.causality in ("input", "output")]
        if ports:
            connectors = etree.SubElement(element, _q("ssd", "Connectors"))
            for variable in ports:
                connector = etree.SubElement(connectors, _q("ssd", "Connector"), name=variable.name,
                                             kind=variable.causality)
                if variable.type in ("Real", "Integer", "Boolean", "String"):
                    typed = etree.SubElement(connector, _q("ssc", variable.type))
                    if variable.type == "Real" and variable.unit and si_base_unit(variable.unit):
                        typed.set("unit", variable.unit)
                        units.add(variable.unit)
        if component_name in per_component:
            # the system's set again, on the component and under the FMU's own names: libcosim
            # and Ecos apply a component's sets only (libcosim its first by default, Ecos the set
            # init(parameter_set=name) names), and neither the system's
            binding = etree.SubElement(etree.SubElement(element, _q("ssd", "ParameterBindings")),
                                       _q("ssd", "ParameterBinding"))
            etree.SubElement(binding, _q("ssd", "ParameterValues")).append(
                _parameter_set(name, per_component[component_name]))
        if component.rate != 1:
            _annotation(element, MASTER_ANNOTATION, _q("master", "Sampling"), rate=str(int(component.rate)))
        # the component's step, for a tool whose base step is another (both step it every
        # ceil(hint / base step) base steps)
        _annotation(element, OSP_ANNOTATION, _q("osp", "StepSizeHint"),
                    value=_xs_double(float(system.step * component.rate)))
    if system.connections:
        connections = etree.SubElement(ssd_system, _q("ssd", "Connections"))
        for start, end in system.connections:
            start_element, _, start_connector = start.partition(".")
            end_element, _, end_connector = end.partition(".")
            connection = etree.SubElement(connections, _q("ssd", "Connection"),
                                          startElement=start_element, startConnector=start_connector,
                                          endElement=end_element, endConnector=end_connector)
            if end in system.transformations:
                if used[start_element] or used[end_element]:
                    raise WiringError(f"connection {start} -> {end}: a transformation on a "
                                      "component fed in other units than it declares cannot be "
                                      "exported; convert the component's parameters instead")
                transformation = system.transformations[end]
                _linear_transformation(connection, transformation.factor, transformation.offset)
                continue
            start_unit = _substituted(declared[start], used[start_element])
            end_unit = _substituted(declared[end], used[end_element])
            if start_unit is None or end_unit is None or declared[start] == declared[end]:
                continue
            if start_unit != end_unit:
                _linear_transformation(connection, 1.0, 0.0)  # what the master does: unchanged
            else:
                # between the declared units, the conversion spelt out: libcosim and Ecos apply a
                # LinearTransformation but convert no units
                _linear_transformation(connection, si_base_unit(declared[start])[0] / si_base_unit(declared[end])[0],
                                       0.0)
    units_element = _units_element(_q("ssd", "Units"), units)
    if units_element is not None:
        root.append(units_element)
    experiment = etree.SubElement(root, _q("ssd", "DefaultExperiment"),
                                  startTime=_xs_double(start_time), stopTime=_xs_double(stop_time))
    step = _xs_double(float(system.step))
    _annotation(experiment, MASTER_ANNOTATION, _q("master", "FixedStepMaster"), stepSize=step)
    algorithm = _annotation(experiment, OSP_ANNOTATION, _q("osp", "Algorithm"))  # libcosim's master step
    etree.SubElement(algorithm, _q("osp", "FixedStepAlgorithm"), baseStepSize=step)
    validate_tree(root, "SystemStructureDescription.xsd")
    return root


def export_ssp(system: System, path: str | Path, name: str | None = None, *,
               stop_time: float | None = None, start_time: float | None = None) -> Path:
    """Write ``system`` as an SSP archive at ``path``: SystemStructure.ssd and the FMUs.

    name: the ssd's and the system's name (default: the file name without ``.ssp``).
    stop_time, start_time: the experiment's duration (s) for the DefaultExperiment; default
        the system's own (``System.stop_time``, ``System.start_time``). A stop time is required:
        without one, other tools run a duration of their own choosing.
    Returns the path. Raises WiringError for a system the master would refuse (unknown
    component, variable or parameter, bad connection, bad or missing start or stop time).
    """
    path = Path(path)
    if stop_time is None and system.stop_time is None:
        raise WiringError("export_ssp needs the experiment's stop time for the archive's "
                          "DefaultExperiment: pass stop_time=... (s) or set System.stop_time")
    start_time, stop_time, _ = checked_times(system, stop_time, start_time)
    sources = _resources(system)
    root = system_structure(system, name or path.stem, sources, start_time, stop_time)
    members = {SSD: etree.tostring(root, xml_declaration=True, encoding="UTF-8", pretty_print=True),
               **{source: Path(system.components[component].fmu).read_bytes()
                  for component, source in sources.items()}}
    with zipfile.ZipFile(path, "w") as archive:
        for member, data in members.items():
            # a fixed time stamp: the same system gives the same bytes; an FMU is a ZIP already
            archive.writestr(zipfile.ZipInfo(member, date_time=(1980, 1, 1, 0, 0, 0)), data,
                             compress_type=zipfile.ZIP_STORED if member.endswith(".fmu")
                             else zipfile.ZIP_DEFLATED)
    return path


def _number(text: str | None, what: str, allowed: str, low: float | None = None,
            finite: bool = True) -> float:
    """``text`` as a float, or SSPError naming ``what`` and ``allowed``."""
    try:
        value = float(text)
    except (TypeError, ValueError):
        raise SSPError(f"{what} = {text!r}: allowed: {allowed}") from None
    if math.isnan(value) or (finite and math.isinf(value)) or (low is not None and not value > low):
        raise SSPError(f"{what} = {text!r}: allowed: {allowed}")
    return value


def _unit_table(element, units: str = "ssd:Units") -> dict[str, tuple[float, float, dict[str, int]]]:
    """Unit name -> (factor, offset, base-unit exponents) as the Units child ``units`` of
    ``element`` (an ssd or a ParameterSet) defines them."""
    table = {}
    for unit in element.iterfind(f"{units}/ssc:Unit", NS):
        base = unit.find("ssc:BaseUnit", NS)
        attributes = dict(base.attrib) if base is not None else {}
        factor = _number(attributes.pop("factor", "1"), f"unit {unit.get('name')!r}: factor",
                         "a finite number other than 0")
        offset = _number(attributes.pop("offset", "0"), f"unit {unit.get('name')!r}: offset",
                         "a finite number")
        if factor == 0:
            raise SSPError(f"unit {unit.get('name')!r}: factor = 0: allowed: a finite number other than 0")
        table[unit.get("name")] = (factor, offset, {k: int(v) for k, v in attributes.items() if int(v)})
    return table


def _conversion(source: str | None, target: str | None, units: dict, what: str) -> tuple[float, float]:
    """(factor, offset) that converts a value in ``source`` to ``target`` (SSP's unit conversion
    by the archive's Unit definitions, else ``_SI_UNITS``); (1, 0) where either has no unit."""
    if source is None or target is None or source == target:
        return 1.0, 0.0

    def definition(unit):
        if unit in units:
            return units[unit]
        base = si_base_unit(unit)
        return None if base is None else (base[0], 0.0, base[1])

    from_unit, to_unit = definition(source), definition(target)
    if from_unit is None or to_unit is None:
        unknown = source if from_unit is None else target
        raise SSPError(f"{what}: unit {unknown!r} is neither defined in the archive nor known; "
                       f"known: {', '.join(_SI_UNITS)}")
    if from_unit[2] != to_unit[2]:
        raise SSPError(f"{what}: {source} cannot be converted to {target} (other dimensions); "
                       "allowed: units of one dimension, or suppressUnitConversion='true' with a "
                       "LinearTransformation")
    # SI value = factor * value + offset, both ways
    return from_unit[0] / to_unit[0], (from_unit[1] - to_unit[1]) / to_unit[0]


_READ_VALUE = {"Real": float, "Integer": int, "Boolean": lambda text: {"true": True, "1": True,
                                                                          "false": False, "0": False}[text]}


def _parameter_values(parameter_set, prefix: str, units: dict, what: str) -> dict[str, tuple]:
    """Hierarchical name -> (type, value, unit, the unit definitions that apply) of a
    ParameterSet element."""
    _validated(parameter_set, "SystemStructureParameterValues.xsd", what)
    set_units = {**units, **_unit_table(parameter_set, "ssv:Units")}
    values = {}
    for parameter in parameter_set.iterfind("ssv:Parameters/ssv:Parameter", NS):
        name = prefix + parameter.get("name")
        (typed,) = list(parameter)[:1] or [None]
        kind = etree.QName(typed).localname if typed is not None else None
        if kind not in _READ_VALUE:
            raise SSPError(f"{what}: parameter {name!r} is a {kind} parameter; supported: "
                           f"{', '.join(_READ_VALUE)}")
        text = typed.get("value")
        if kind == "Real":
            value = _number(text, f"{what}: parameter {name}", "a number (INF allowed, not NaN)",
                            finite=False)
        else:
            try:
                value = _READ_VALUE[kind](text)
            except (KeyError, ValueError, TypeError):
                raise SSPError(f"{what}: parameter {name} = {text!r}: allowed: "
                               f"{'an integer' if kind == 'Integer' else 'true or false'}") from None
        if name in values:
            raise SSPError(f"{what}: parameter {name!r} is set twice in one parameter set")
        values[name] = (kind, value, typed.get("unit"), set_units)
    return values


def _bindings(archive, element, prefix: str, units: dict, what: str) -> dict:
    """The parameter values of an element's ParameterBindings (inline or a member of the
    archive), hierarchical names (``prefix`` + name)."""
    values = {}
    for binding in element.iterfind("ssd:ParameterBindings/ssd:ParameterBinding", NS):
        if binding.find("ssd:ParameterMapping", NS) is not None or binding.get("sourceBase") == "component":
            raise SSPError(f"{what}: a parameter binding with a ParameterMapping or "
                           "sourceBase='component' is not supported")
        kind = binding.get("type", "application/x-ssp-parameter-set")
        if kind != "application/x-ssp-parameter-set":
            raise SSPError(f"{what}: a parameter binding of type {kind!r}; supported: "
                           "application/x-ssp-parameter-set")
        inline = binding.find("ssd:ParameterValues/ssv:ParameterSet", NS)
        if inline is None:
            source = binding.get("source")
            member = inside_archive(source or "")
            if member is None or member not in archive.namelist():
                raise SSPError(f"{what}: parameter binding source {source!r} is not a member of the "
                               "archive; allowed: a path inside the archive, or inline ParameterValues")
            if archive.getinfo(member).file_size > MAX_XML_BYTES:
                raise SSPError(f"{what}: member {member!r} is larger than {MAX_XML_BYTES} bytes")
            inline = _parsed(read_member(archive, member, what), f"{what}: member {member!r}")
        # later bindings take priority over earlier ones (SSP 1.0)
        values.update(_parameter_values(inline, prefix + (binding.get("prefix") or ""), units, what))
    return values


def _parsed(data: bytes, what: str):
    try:
        root = etree.fromstring(data, _XML_PARSER)
    except etree.XMLSyntaxError as error:
        raise SSPError(f"{what} is not well-formed XML: {error}") from None
    if root.getroottree().docinfo.doctype:
        raise SSPError(f"{what} has a DOCTYPE (entity declarations); allowed: none, as SSP 1.0 uses none")
    return root


def _validated(root, schema: str, what: str) -> None:
    try:
        validate_tree(root, schema)
    except Exception as error:  # fmpy raises a bare Exception for a schema violation
        raise SSPError(f"{what}: {error}") from None


def _master_setting(element, tag: str):
    return element.find(f"ssd:Annotations/ssc:Annotation[@type='{MASTER_ANNOTATION}']/master:{tag}", NS)


def load_ssp(path: str | Path, step: float | None = None, cache_dir: str | Path | None = None) -> System:
    """The System of an SSP archive, ready for ``simulate`` (which then runs the archive's own
    DefaultExperiment unless given other times).

    step: the communication step (s); by default the one ``export_ssp`` wrote into the archive.
    cache_dir: where to make the private folder the FMUs are unpacked into (default: the
        temporary directory); a new folder for every call, never one found there.
    Component rates are read from their MASTER_ANNOTATION (1 where there is none); connections
    between units of one dimension are converted and LinearTransformations applied, both as
    ``System.transformations``.
    Raises SSPError (a WiringError, so a ValueError) naming the archive and the problem.
    """
    path = Path(path)
    if not path.is_file():
        raise SSPError(f"{path} does not exist or is not a file")
    try:
        with checked_archive(path, str(path)) as archive:
            return _load(path, archive, step, cache_dir)
    except WiringError as error:  # SSPError, ArchiveError: some name the archive already
        message = str(error)
        raise SSPError(message if message.startswith(str(path)) else f"{path}: {message}") from None


def _load(path: Path, archive: zipfile.ZipFile, step: float | None, cache_dir) -> System:
    names = set(archive.namelist())
    if SSD not in names:
        raise SSPError(f"{path} is not an SSP archive: it has no {SSD}; it holds: "
                       f"{', '.join(sorted(names)[:20]) or 'nothing'}")
    if archive.getinfo(SSD).file_size > MAX_XML_BYTES:
        raise SSPError(f"{path}: {SSD} is {archive.getinfo(SSD).file_size} bytes; allowed: at most "
                       f"{MAX_XML_BYTES}")
    root = _parsed(read_member(archive, SSD, str(path)), f"{path}: {SSD}")
    _validated(root, "SystemStructureDescription.xsd", f"{path}")
    units = _unit_table(root)
    ssd_system = root.find("ssd:System", NS)
    if ssd_system.find("ssd:Connectors", NS) is not None:
        raise SSPError(f"{path}: the system has connectors of its own; only a flat system of FMU "
                       "components is supported")
    parameters = _bindings(archive, ssd_system, "", units, f"{path}: system {ssd_system.get('name')!r}")

    elements, sources = {}, {}
    for element in ssd_system.iterfind("ssd:Elements/*", NS):
        kind, name = etree.QName(element).localname, element.get("name")
        if kind != "Component":
            raise SSPError(f"{path}: element {name!r} is a {kind}; only FMU components of one flat "
                           "system are supported")
        if name in elements:
            raise SSPError(f"{path}: two elements are named {name!r}; names must be unique")
        if "." in name:
            raise SSPError(f"{path}: component name {name!r} contains a dot; allowed: names without dots")
        if (element.get("type") or FMU_TYPE) != FMU_TYPE:
            raise SSPError(f"{path}: component {name!r} has type {element.get('type')!r}; "
                           f"supported: {FMU_TYPE}")
        if element.get("implementation", "CoSimulation") not in ("CoSimulation", "any"):
            raise SSPError(f"{path}: component {name!r} has implementation "
                           f"{element.get('implementation')!r}; supported: CoSimulation")
        member = inside_archive(element.get("source") or "")
        if member is None or member not in names:
            fmus = sorted(m for m in names if m.endswith(".fmu"))
            problem = ("points outside the archive" if member is None else "is not in the archive")
            raise SSPError(f"{path}: component {name!r} has source {element.get('source')!r}, which "
                           f"{problem}; its FMUs: {', '.join(fmus) or 'none'}")
        elements[name], sources[name] = element, member
        parameters.update(_bindings(archive, element, f"{name}.", units, f"{path}: component {name!r}"))

    # only the FMUs the ssd references are unpacked, each once, into a folder private to the process
    folder = private_folder("cosim_ssp_", None if cache_dir is None else Path(cache_dir))
    unpack(path, folder / "archive", str(path), sorted(set(sources.values())))
    fmus = {name: folder / "archive" / member for name, member in sources.items()}

    components = {}
    for name, element in elements.items():
        what = f"{path}: component {name!r} (member {sources[name]!r})"
        try:
            variables = {v.name: v for v in model_description(fmus[name]).modelVariables}
            with checked_archive(fmus[name], f"FMU {sources[name]!r}") as fmu:  # the master unpacks
                check_sizes(fmu, fmu.namelist(), f"FMU {sources[name]!r}")   # it all at run time
        except WiringError as error:
            raise SSPError(f"{what}: {error}") from None
        for connector in element.iterfind("ssd:Connectors/ssd:Connector", NS):
            variable = variables.get(connector.get("name"))
            if variable is None:
                raise SSPError(f"{what}: connector {connector.get('name')!r} is no variable of its "
                               f"FMU; its variables: {', '.join(variables)}")
            real = connector.find("ssc:Real", NS)
            if real is not None and real.get("unit") and real.get("unit") != variable.unit:
                raise SSPError(f"{what}: connector {connector.get('name')!r} declares unit "
                               f"{real.get('unit')!r} where its FMU declares {variable.unit!r}")
        own = {key.partition(".")[2]: value for key, value in parameters.items()
               if key.partition(".")[0] == name}
        values = {}
        for parameter, (kind, value, unit, set_units) in own.items():
            variable = variables.get(parameter)
            if variable is None or variable.causality not in ("parameter", "input"):
                settable = [v.name for v in variables.values() if v.causality in ("parameter", "input")]
                raise SSPError(f"{what}: no parameter {parameter!r}; parameters and inputs: "
                               f"{', '.join(settable)}")
            if kind == "Real" and unit:
                factor, offset = _conversion(unit, variable.unit, set_units, f"{what}: parameter {parameter}")
                value = factor * value + offset
            values[parameter] = value
        sampling = _master_setting(element, "Sampling")
        rate = 1
        if sampling is not None:
            text = sampling.get("rate")
            if not (text or "").isdigit() or int(text) < 1:
                raise SSPError(f"{path}: component {name!r}: Sampling rate = {text!r}; allowed: an "
                               "integer >= 1 (steps)")
            rate = int(text)
        components[name] = Component(fmus[name], values, rate)
    strangers = sorted(key for key in parameters if key.partition(".")[0] not in elements)
    if strangers:
        raise SSPError(f"{path}: parameters {', '.join(strangers)} name no component; components: "
                       f"{', '.join(elements)}")

    connections, transformations = [], {}
    declared = {f"{name}.{v.name}": v.unit for name in elements
                for v in model_description(fmus[name]).modelVariables}
    for connection in ssd_system.iterfind("ssd:Connections/ssd:Connection", NS):
        start = f"{connection.get('startElement')}.{connection.get('startConnector')}"
        end = f"{connection.get('endElement')}.{connection.get('endConnector')}"
        what = f"{path}: connection {start} -> {end}"
        if connection.get("startElement") is None or connection.get("endElement") is None:
            raise SSPError(f"{what} uses a connector of the system itself; only connections "
                           "between components are supported")
        choice = [child for child in connection if etree.QName(child).namespace == NS["ssc"]]
        if choice and etree.QName(choice[0]).localname != "LinearTransformation":
            raise SSPError(f"{what} has a {etree.QName(choice[0]).localname}; supported: "
                           "LinearTransformation")
        if start in declared and end in declared:
            factor, offset = (1.0, 0.0) if connection.get("suppressUnitConversion") in ("true", "1") else \
                _conversion(declared[start], declared[end], units, what)
        else:
            factor, offset = 1.0, 0.0  # resolved_connections names the unknown variable below
        if choice:
            linear = choice[0]
            scale = _number(linear.get("factor", "1"), f"{what}: LinearTransformation factor", "a finite number")
            shift = _number(linear.get("offset", "0"), f"{what}: LinearTransformation offset", "a finite number")
            factor, offset = scale * factor, scale * offset + shift
        connections.append((start, end))
        if (factor, offset) != (1.0, 0.0):
            transformations[end] = LinearTransformation(factor, offset)

    experiment = root.find("ssd:DefaultExperiment", NS)
    start_time, stop_time, stated_step = 0.0, None, None
    if experiment is not None:
        if experiment.get("startTime") is not None:
            start_time = _number(experiment.get("startTime"), f"{path}: DefaultExperiment startTime",
                                 "a finite number of seconds")
        if experiment.get("stopTime") is not None:
            stop_time = _number(experiment.get("stopTime"), f"{path}: DefaultExperiment stopTime",
                                f"a finite number of seconds > startTime = {start_time!r}", low=start_time)
        fixed_step = _master_setting(experiment, "FixedStepMaster")
        if fixed_step is not None:
            stated_step = _number(fixed_step.get("stepSize"), f"{path}: {MASTER_ANNOTATION} stepSize",
                                  "a finite number of seconds > 0", low=0.0)
    step = step if step is not None else stated_step
    if step is None:
        raise SSPError(f"{path} states no communication step (no {MASTER_ANNOTATION} annotation): "
                       "pass step=... in s")
    system = System(components, connections, step=step, transformations=transformations,
                    start_time=start_time, stop_time=stop_time)
    try:
        resolved_connections(system)
        for name, component in components.items():
            _typed_parameters(name, component)
        if stop_time is not None:
            checked_times(system)
    except WiringError as error:
        raise SSPError(f"{path}: {error}") from None
    return system
