"""Systems as SSP 1.0 archives: export a System with its FMUs, load one back into the master.

    export_ssp(two_mass_loop("rc"), "rc.ssp")
    result = simulate(load_ssp("rc.ssp"), stop_time=20.0)     # the same numbers, bit for bit

An .ssp is a ZIP holding ``SystemStructure.ssd`` and every FMU once under ``resources/``. The ssd
lists each instance as a Component (source ``resources/<FMU>.fmu``) with its inputs and outputs
as connectors, its parameter values as an inline ParameterSet (typed as the FMU declares them,
each Real in the shortest text that reads back as the same double), the connections, the
units of connectors and parameters (SI base units, where the unit string is made of the
symbols in ``_SI_UNITS``), and in annotations of type
``MASTER_ANNOTATION`` what SSP 1.0 has no element for: the communication step (on the
DefaultExperiment) and a component's rate where it is not 1 (on the Component; a tool that
ignores the annotation steps that component at every communication point). Connections
between differently named units carry ``suppressUnitConversion="true"``: this master passes
values through unchanged, and the file says so.

Both directions validate the ssd (and each ParameterSet) against the SSP 1.0 schemas shipped with
fmpy; ``load_ssp`` reads the archive with ``fmpy.ssp.ssd.read_ssd``. What the master cannot run
(nested systems, connections to system connectors, transformations, parameter mappings) is
refused with an SSPError, as are a missing FMU and a connection to an unknown component.
"""
from __future__ import annotations

import filecmp
import hashlib
import math
import os
import re
import shutil
import tempfile
import zipfile
from pathlib import Path

from fmpy.ssp.ssd import Component as SSDComponent, read_ssd, validate_tree
from lxml import etree

from . import __version__
from .system import Component, System, WiringError, model_description, resolved_connections

NS = {"ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
      "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
      "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
      "master": "urn:servo-fmu:cosim:master"}
#: the Annotation type of the master's settings: FixedStepMaster stepSize, Sampling rate
MASTER_ANNOTATION = "org.servo-fmu.cosim.master"
FMU_TYPE = "application/x-fmu-sharedlibrary"

#: unit symbol -> (factor to SI, SI base-unit exponents)
_SI_UNITS = {
    "1": (1.0, {}), "%": (0.01, {}),
    "m": (1.0, {"m": 1}), "mm": (1e-3, {"m": 1}), "s": (1.0, {"s": 1}), "min": (60.0, {"s": 1}),
    "kg": (1.0, {"kg": 1}), "A": (1.0, {"A": 1}), "rad": (1.0, {"rad": 1}),
    "deg": (math.pi / 180.0, {"rad": 1}),
    "N": (1.0, {"kg": 1, "m": 1, "s": -2}), "V": (1.0, {"kg": 1, "m": 2, "s": -3, "A": -1}),
}
_FACTOR = re.compile(r"([A-Za-z%]+|1)(-?\d+)?")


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
        if variable.type == "Real":
            typed.append((parameter, variable, float(value)))
        elif variable.type == "Integer" and float(value).is_integer():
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


def _parameter_set(name: str, component: Component):
    parameter_set = etree.Element(_q("ssv", "ParameterSet"), version="1.0", name=name,
                                  nsmap={"ssv": NS["ssv"], "ssc": NS["ssc"]})
    parameters = etree.SubElement(parameter_set, _q("ssv", "Parameters"))
    units = set()
    for parameter, variable, value in _typed_parameters(name, component):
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


def _annotation(parent, tag: str, **attributes) -> None:
    """Append Annotations / Annotation (MASTER_ANNOTATION) / master:<tag attributes> to parent."""
    annotation = etree.SubElement(etree.SubElement(parent, _q("ssd", "Annotations")),
                                  _q("ssc", "Annotation"), type=MASTER_ANNOTATION)
    etree.SubElement(annotation, _q("master", tag), attributes, nsmap={"master": NS["master"]})


def system_structure(system: System, name: str, sources: dict[str, str]):
    """The SystemStructure.ssd of ``system`` (an lxml element), FMUs at ``sources`` (see
    ``_resources``); validated against the SSP 1.0 schema."""
    resolved_connections(system)  # a system the master would refuse is not exported either
    root = etree.Element(_q("ssd", "SystemStructureDescription"), version="1.0", name=name,
                         generationTool=f"servo-fmu {__version__}",
                         nsmap={p: NS[p] for p in ("ssd", "ssc", "ssv")})
    ssd_system = etree.SubElement(root, _q("ssd", "System"), name=name)
    elements = etree.SubElement(ssd_system, _q("ssd", "Elements"))
    units: set[str] = set()
    unit_of: dict[str, str | None] = {}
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
                unit_of[f"{component_name}.{variable.name}"] = variable.unit
        if component.parameters:
            binding = etree.SubElement(etree.SubElement(element, _q("ssd", "ParameterBindings")),
                                       _q("ssd", "ParameterBinding"))
            etree.SubElement(binding, _q("ssd", "ParameterValues")).append(
                _parameter_set(component_name, component))
        if component.rate != 1:
            _annotation(element, "Sampling", rate=str(int(component.rate)))
    if system.connections:
        connections = etree.SubElement(ssd_system, _q("ssd", "Connections"))
        for start, end in system.connections:
            start_element, _, start_connector = start.partition(".")
            end_element, _, end_connector = end.partition(".")
            connection = etree.SubElement(connections, _q("ssd", "Connection"),
                                          startElement=start_element, startConnector=start_connector,
                                          endElement=end_element, endConnector=end_connector)
            if unit_of[start] != unit_of[end]:
                connection.set("suppressUnitConversion", "true")
    units_element = _units_element(_q("ssd", "Units"), units)
    if units_element is not None:
        root.append(units_element)
    _annotation(etree.SubElement(root, _q("ssd", "DefaultExperiment")), "FixedStepMaster",
                stepSize=_xs_double(float(system.step)))
    validate_tree(root, "SystemStructureDescription.xsd")
    return root


def export_ssp(system: System, path: str | Path, name: str | None = None) -> Path:
    """Write ``system`` as an SSP archive at ``path``: SystemStructure.ssd and the FMUs.

    name: the ssd's and the system's name (default: the file name without ``.ssp``).
    Returns the path. Raises WiringError for a system the master would refuse (unknown
    component, variable or parameter, bad connection).
    """
    path = Path(path)
    sources = _resources(system)
    root = system_structure(system, name or path.stem, sources)
    members = {"SystemStructure.ssd": etree.tostring(root, xml_declaration=True, encoding="UTF-8",
                                                     pretty_print=True),
               **{source: Path(system.components[component].fmu).read_bytes()
                  for component, source in sources.items()}}
    with zipfile.ZipFile(path, "w") as archive:
        for member, data in members.items():
            # a fixed time stamp: the same system gives the same bytes (and load_ssp's cache entry)
            archive.writestr(zipfile.ZipInfo(member, date_time=(1980, 1, 1, 0, 0, 0)), data,
                             compress_type=zipfile.ZIP_DEFLATED)
    return path


def _extracted(path: Path, cache_dir: Path) -> Path:
    """The archive unpacked under cache_dir, keyed by its content: unpacked once, then reused."""
    digest = hashlib.sha256(path.read_bytes()).hexdigest()[:16]
    target = cache_dir / f"{path.stem}-{digest}"
    if not target.is_dir():
        cache_dir.mkdir(parents=True, exist_ok=True)
        partial = Path(tempfile.mkdtemp(prefix=".partial-", dir=cache_dir))
        with zipfile.ZipFile(path) as archive:
            archive.extractall(partial)
        try:
            os.rename(partial, target)
        except OSError:  # another process unpacked the same archive first
            shutil.rmtree(partial, ignore_errors=True)
    return target


def _master_settings(path: Path) -> tuple[float | None, dict[str, int]]:
    """The step (None if not stated) and the component rates of the MASTER_ANNOTATIONs
    (fmpy's reader skips annotations)."""
    with zipfile.ZipFile(path) as archive:
        root = etree.fromstring(archive.read("SystemStructure.ssd"))
    setting = f"ssd:Annotations/ssc:Annotation[@type='{MASTER_ANNOTATION}']/master:"
    step = root.find(f"ssd:DefaultExperiment/{setting}FixedStepMaster", NS)
    rates = {component.get("name"): int(sampling.get("rate"))
             for component in root.iterfind("ssd:System/ssd:Elements/ssd:Component", NS)
             for sampling in component.iterfind(f"{setting}Sampling", NS)}
    return (None if step is None else float(step.get("stepSize"))), rates


_READ_VALUE = {"Real": float, "Integer": int, "Boolean": lambda text: text in ("true", "1")}


def _parameters(path: Path, element) -> dict:
    values = {}
    for binding in element.parameterBindings:
        if binding.prefix or binding.parameterMapping or binding.sourceBase == "component":
            raise SSPError(f"{path}: component {element.name!r}: parameter bindings with a prefix, a "
                           "parameter mapping or sourceBase='component' are not supported")
        for parameter_set in binding.parameterValues:
            for parameter in parameter_set.parameters:
                if parameter.type not in _READ_VALUE:
                    raise SSPError(f"{path}: {element.name}.{parameter.name} is a {parameter.type} "
                                   f"parameter; supported: {', '.join(_READ_VALUE)}")
                values[parameter.name] = _READ_VALUE[parameter.type](parameter.value)
    return values


def load_ssp(path: str | Path, step: float | None = None, cache_dir: str | Path | None = None) -> System:
    """The System of an SSP archive, its FMUs unpacked under ``cache_dir`` (default: a
    ``cosim_ssp`` folder in the temporary directory), ready for ``simulate``.

    step: the communication step (s); by default the one ``export_ssp`` wrote into the archive.
    Component rates are read from their MASTER_ANNOTATION (1 where there is none).
    Raises SSPError (a WiringError, so a ValueError) naming the archive and the problem: not an
    archive, an invalid ssd, a missing FMU, a connection to an unknown component or variable,
    an unknown parameter, or a feature this master does not run.
    """
    path = Path(path)
    if not zipfile.is_zipfile(path):
        raise SSPError(f"{path} is not an SSP archive (a ZIP file with SystemStructure.ssd)")
    with zipfile.ZipFile(path) as archive:
        members = set(archive.namelist())
    if "SystemStructure.ssd" not in members:
        raise SSPError(f"{path} has no SystemStructure.ssd; it holds: {', '.join(sorted(members))}")
    try:
        ssd = read_ssd(str(path))
    except Exception as error:  # fmpy raises a bare Exception for a schema violation
        raise SSPError(f"{path}: {error}") from error
    stated_step, rates = _master_settings(path)
    directory = _extracted(path, Path(cache_dir) if cache_dir else Path(tempfile.gettempdir()) / "cosim_ssp")
    components = {}
    for element in ssd.system.elements:
        if not isinstance(element, SSDComponent):
            raise SSPError(f"{path}: element {element.name!r} is a {type(element).__name__}; only "
                           "FMU components of one flat system are supported")
        if (element.type or FMU_TYPE) != FMU_TYPE:
            raise SSPError(f"{path}: component {element.name!r} has type {element.type!r}; "
                           f"supported: {FMU_TYPE}")
        if element.source not in members:
            fmus = sorted(m for m in members if m.endswith(".fmu"))
            raise SSPError(f"{path}: component {element.name!r} has source {element.source!r}, which "
                           f"is not in the archive; its FMUs: {', '.join(fmus) or 'none'}")
        components[element.name] = Component(directory / element.source, _parameters(path, element),
                                             rates.get(element.name, 1))
    connections = []
    for connection in ssd.system.connections:
        text = (f"{connection.startElement}.{connection.startConnector} -> "
                f"{connection.endElement}.{connection.endConnector}")
        if connection.startElement is None or connection.endElement is None:
            raise SSPError(f"{path}: connection {text} uses a connector of the system itself; only "
                           "connections between components are supported")
        if hasattr(connection, "linearTransformation"):
            raise SSPError(f"{path}: connection {text} has a linear transformation, which this "
                           "master does not apply")
        connections.append((f"{connection.startElement}.{connection.startConnector}",
                            f"{connection.endElement}.{connection.endConnector}"))
    step = step if step is not None else stated_step
    if step is None:
        raise SSPError(f"{path} states no communication step (no {MASTER_ANNOTATION} annotation): "
                       "pass step=... in s")
    system = System(components, connections, step=step)
    try:
        resolved_connections(system)
        for name, component in components.items():
            _typed_parameters(name, component)
    except WiringError as error:
        raise SSPError(f"{path}: {error}") from error
    return system
