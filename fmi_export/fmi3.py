"""FMI 3.0 Co-Simulation archives of the native FMUs, made from their FMI 2.0 archives.

The FMI 3.0 archive of a native FMU carries the same model: its modelDescription is the FMI 2.0 one
in FMI 3.0 form (the same names, value references, units, ranges, start values, causalities,
variabilities, descriptions and dependencies, plus the independent variable ``time`` FMI 3.0
requires), under an instantiation token of its own; its sources are the FMI 2.0 archive's with the
FMI 3.0 front (fmi3_layer.c and the FMI 3.0 headers) in place of the FMI 2.0 one, listed in
``sources/buildDescription.xml``; its binaries are x86_64-linux and, where their cross compilers
are installed, x86_64-windows (mingw-w64) and aarch64-linux (gcc-aarch64-linux-gnu). The variable
table model_info.h is generated from the FMI 2.0 description
(:func:`fmi_export.variable_table_header`) with the token as its GUID and ``time`` added.
"""
from __future__ import annotations

import hashlib
import uuid
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

from . import fmi2_headers, native, variable_table_header

FMI3_HEADERS = ("fmi3Functions.h", "fmi3FunctionTypes.h", "fmi3PlatformTypes.h")
FMI3_FRONT = Path(__file__).parent / "fmi3_layer.c"
#: what of an FMI 2.0 native archive's sources/ belongs to its FMI 2.0 front (the rest is the model
#: and the shared layer)
FMI2_FRONT = ("fmi2_layer.c", "model_info.h", *native.FMI2_HEADERS)
#: FMI 3.0 platform tuples and the platforms of native.compile_binary
PLATFORMS = {"x86_64-linux": "linux64", "x86_64-windows": "win64", "aarch64-linux": "aarch64-linux"}
_TYPES = {"Real": "Float64", "Integer": "Int32", "Boolean": "Boolean", "String": "String"}
_TYPE_ATTRIBUTES = ("declaredType", "quantity", "unit", "displayUnit", "relativeQuantity", "min", "max", "nominal",
                    "unbounded", "start", "reinit")
TIME = "time"


def fmi3_headers() -> Path:
    """Folder with fmi3Functions.h: the FMI 3.0 headers fmpy ships beside the FMI 2.0 ones."""
    folder = fmi2_headers()
    if not (folder / "fmi3Functions.h").is_file():
        raise RuntimeError(f"fmpy's FMI 3.0 headers are missing: no fmi3Functions.h in {folder}")
    return folder


def instantiation_token(fmi2_guid: str, sources: dict[str, bytes]) -> str:
    """A token derived from the FMI 2.0 GUID (itself from the model's sources) and the FMI 3.0
    sources, so that a changed front or model gets a new token."""
    digest = hashlib.sha256(b"FMI 3.0\0" + fmi2_guid.encode())
    for name in sorted(sources):
        digest.update(name.encode() + b"\0" + sources[name])
    return str(uuid.UUID(bytes=digest.digest()[:16], version=5))


def _time_reference(fmi2_root: ET.Element) -> int:
    return max(int(v.get("valueReference")) for v in fmi2_root.find("ModelVariables")) + 1


def table_description(fmi2_description: bytes, token: str) -> bytes:
    """The FMI 2.0 description the variable table of the FMI 3.0 build is generated from: the token
    as its GUID, and the independent variable the FMI 3.0 description declares."""
    root = ET.fromstring(fmi2_description)
    root.set("guid", token)
    time = ET.SubElement(root.find("ModelVariables"), "ScalarVariable", name=TIME,
                         valueReference=str(_time_reference(root)), causality="independent", variability="continuous")
    ET.SubElement(time, "Real", unit="s")
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True)


def _variable(scalar: ET.Element, vr_of_index: dict[int, str]) -> ET.Element:
    type_node = next(child for child in scalar if child.tag in _TYPES)
    attributes = {key: scalar.get(key) for key in ("name", "valueReference", "description", "causality",
                                                   "variability", "initial") if scalar.get(key) is not None}
    attributes.update({key: type_node.get(key) for key in _TYPE_ATTRIBUTES
                       if type_node.get(key) is not None and not (type_node.tag == "String" and key == "start")})
    if type_node.get("derivative") is not None:  # an index in FMI 2.0, a value reference in FMI 3.0
        attributes["derivative"] = vr_of_index[int(type_node.get("derivative"))]
    variable = ET.Element(_TYPES[type_node.tag], attributes)
    tools = scalar.findall("Annotations/Tool")
    if tools:
        annotations = ET.SubElement(variable, "Annotations")
        for tool in tools:  # FMI 2.0's <Tool name> is FMI 3.0's <Annotation type>
            annotation = ET.SubElement(annotations, "Annotation", type=tool.get("name"))
            annotation.extend(list(tool))
    if type_node.tag == "String" and type_node.get("start") is not None:
        ET.SubElement(variable, "Start", value=type_node.get("start"))
    return variable


def fmi3_model_description(fmi2_description: bytes, token: str) -> bytes:
    """The FMI 3.0 Co-Simulation modelDescription of a native FMU from its FMI 2.0 one."""
    old = ET.fromstring(fmi2_description)
    root = ET.Element("fmiModelDescription", {"fmiVersion": "3.0", "modelName": old.get("modelName"),
                                              "instantiationToken": token})
    for key in ("description", "author", "version", "copyright", "license", "generationDateAndTime",
                "variableNamingConvention"):
        if old.get(key) is not None:
            root.set(key, old.get(key))
    root.set("generationTool", "servo-fmu fmi_export (native C twin, FMI 3.0)")
    cosimulation = old.find("CoSimulation")
    ET.SubElement(root, "CoSimulation", {
        "modelIdentifier": cosimulation.get("modelIdentifier"),
        "needsExecutionTool": "false",
        "canBeInstantiatedOnlyOncePerProcess": "false",
        "canGetAndSetFMUState": cosimulation.get("canGetAndSetFMUstate", "false"),
        "canSerializeFMUState": cosimulation.get("canSerializeFMUstate", "false"),
        "providesDirectionalDerivatives": "false",
        "canHandleVariableCommunicationStepSize": cosimulation.get("canHandleVariableCommunicationStepSize", "false"),
        "maxOutputDerivativeOrder": "0",
        "providesIntermediateUpdate": "false",
        "mightReturnEarlyFromDoStep": "false",
        "hasEventMode": "false",
    })
    units = ET.SubElement(root, "UnitDefinitions")
    names = set()
    for unit in old.findall("UnitDefinitions/Unit"):
        units.append(unit)
        names.add(unit.get("name"))
    if "s" not in names:  # the unit of time
        ET.SubElement(units, "Unit", name="s").append(ET.Element("BaseUnit", s="1"))
    categories = old.find("LogCategories")
    if categories is not None:
        target = ET.SubElement(root, "LogCategories")
        for category in categories:
            target.append(ET.Element("Category", name=category.get("name"),
                                     description=category.get("description", "").replace("fmi2", "fmi3")))
    experiment = old.find("DefaultExperiment")
    if experiment is not None:
        ET.SubElement(root, "DefaultExperiment", dict(experiment.attrib))
    scalars = list(old.find("ModelVariables"))
    vr_of_index = {i: scalar.get("valueReference") for i, scalar in enumerate(scalars, start=1)}
    variables = ET.SubElement(root, "ModelVariables")
    variables.append(ET.Element("Float64", name=TIME, valueReference=str(_time_reference(old)),
                                causality="independent", variability="continuous", unit="s",
                                description="Simulation time"))
    for scalar in scalars:
        variables.append(_variable(scalar, vr_of_index))
    structure = ET.SubElement(root, "ModelStructure")
    for group, tag in (("Outputs", "Output"), ("Derivatives", "ContinuousStateDerivative"),
                       ("InitialUnknowns", "InitialUnknown")):
        for unknown in old.findall(f"ModelStructure/{group}/Unknown"):
            attributes = {"valueReference": vr_of_index[int(unknown.get("index"))]}
            if unknown.get("dependencies") is not None:
                attributes["dependencies"] = " ".join(vr_of_index[int(i)] for i in unknown.get("dependencies").split())
            if unknown.get("dependenciesKind") is not None:
                attributes["dependenciesKind"] = unknown.get("dependenciesKind")
            ET.SubElement(structure, tag, attributes)
    ET.indent(root, "  ")
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True)


def build_description(identifier: str, sources: list[str]) -> bytes:
    """sources/buildDescription.xml: the C files of the FMU, compiled together as C99."""
    root = ET.Element("fmiBuildDescription", fmiVersion="3.0")
    configuration = ET.SubElement(root, "BuildConfiguration", modelIdentifier=identifier)
    files = ET.SubElement(configuration, "SourceFileSet", language="C99")
    for name in sources:
        if name.endswith(".c"):
            ET.SubElement(files, "SourceFile", name=name)
    ET.indent(root, "  ")
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True)


def build_fmi3_fmu(fmi2_fmu: Path, output: Path, platforms: tuple[str, ...]) -> Path:
    """Write the FMI 3.0 archive of the native FMI 2.0 FMU ``fmi2_fmu`` to ``output``, with binaries
    for ``platforms`` (FMI 3.0 names, keys of :data:`PLATFORMS`)."""
    with zipfile.ZipFile(fmi2_fmu) as archive:
        fmi2_description = archive.read("modelDescription.xml")
        sources = {name[len("sources/"):]: archive.read(name) for name in archive.namelist()
                   if name.startswith("sources/") and not name.endswith("/")}
    for name in FMI2_FRONT:
        sources.pop(name, None)
    sources[FMI3_FRONT.name] = FMI3_FRONT.read_bytes()
    for name in FMI3_HEADERS:
        sources[name] = (fmi3_headers() / name).read_bytes()
    fmi2_root = ET.fromstring(fmi2_description)
    token = instantiation_token(fmi2_root.get("guid"), sources)
    identifier = fmi2_root.find("CoSimulation").get("modelIdentifier")
    # a single model runs on table_model.c, which reads the tables of its variables and state too
    sources["model_info.h"] = variable_table_header(table_description(fmi2_description, token),
                                                    native=native.TABLE_MODEL[0].name in sources).encode()
    # the top-level C files only, as the FMI 2.0 archive lists them: a loop's component twins in
    # their folders are included by its component_<Model>.c units
    sources["buildDescription.xml"] = build_description(identifier, sorted(name for name in sources if "/" not in name))
    return native.write_archive(output, fmi3_model_description(fmi2_description, token), sources, identifier,
                                {platform: PLATFORMS[platform] for platform in platforms})

