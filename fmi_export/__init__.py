"""servo-fmu's own FMI layer, and the build of its Python back end into pythonfmu FMUs (Linux x86-64).

The layer (``fmi2_layer.c`` and ``fmi3_layer.c``, the fronts of FMI 2.0 and 3.0, over the shared
``layer_core.c``; below them the interface ``fmu_layer.h``) implements every FMI function
once for both flavours of a model: the FMI state machine, the host's arguments checked against the
variable table of the modelDescription, finite outputs, and the saved-state format. Below it runs a
back end: ``python_model.c`` + ``bridge.py`` (the model in the host's Python interpreter) or a
model's native C twin.

pythonfmu 0.7.0's ``libpythonfmu-export.so`` writes into freed heap memory in the exit handlers of
every process that ran one of its FMUs, which aborts hosts at exit depending on the heap layout
(docs/pythonfmu-exit-defect.md). :func:`repair_fmu` replaces that library in a built FMU with the
layer over the Python back end, compiled with the system's C compiler for that FMU's variable
table, removes the binaries this package did not build and test (pythonfmu's stock win64 DLL),
and moves the FMU's Python modules into a package of their own (model identifier and content
hash), so that FMUs and builds never share code in one process.

The Python back end also checks, at fmi2Instantiate, that the host can run the model (the Python
version the FMU was built for, libpython in the process, the packages in :data:`HOST_PACKAGES`)
and refuses with one logged error and a NULL instance otherwise.
"""
from __future__ import annotations

import hashlib
import importlib.util
import os
import pathlib
import platform
import re
import shutil
import subprocess
import sys
import sysconfig
import tempfile
import xml.etree.ElementTree as ET
import zipfile

__all__ = ["HOST_PACKAGES", "compiled_library", "libpython_path", "repair_fmu", "variable_table_header"]

HOST_PACKAGES = ("numpy", "scipy")
"""Packages every servo-fmu model imports; a host's Python must provide them."""

_HERE = pathlib.Path(__file__).parent
LAYER_SOURCES = (_HERE / "fmi2_layer.c", _HERE / "layer_core.c", _HERE / "layer_core.h", _HERE / "layer_services.c",
                 _HERE / "fmu_layer.h")
_PYTHON_SOURCES = (_HERE / "python_model.c", _HERE / "bridge.py")
_PLATFORM = "linux64"


def fmi2_headers() -> pathlib.Path:
    """Folder with fmi2Functions.h: the FMI 2.0 headers fmpy ships."""
    spec = importlib.util.find_spec("fmpy")
    if spec is None or spec.origin is None:
        raise RuntimeError("fmi_export needs fmpy installed: it uses the FMI 2.0 C headers fmpy ships")
    folder = pathlib.Path(spec.origin).parent / "c-code"
    if not (folder / "fmi2Functions.h").is_file():
        raise RuntimeError(f"fmpy's FMI 2.0 headers are missing: no fmi2Functions.h in {folder}")
    return folder


def libpython_path() -> str:
    """The build interpreter's shared libpython: what a non-Python host must preload."""
    name = sysconfig.get_config_var("INSTSONAME") or sysconfig.get_config_var("LDLIBRARY") or ""
    return os.path.join(sysconfig.get_config_var("LIBDIR") or "", name)


def _c_string(text: str) -> str:
    """``text`` as the body of a C string literal (every byte escaped)."""
    return "".join(f"\\x{b:02x}" for b in text.encode("utf-8"))


def _compile_command(output: pathlib.Path, generated: pathlib.Path, python_version: str) -> list[str]:
    return [
        os.environ.get("CC", "gcc"), "-shared", "-fPIC", "-O2", "-std=gnu11", "-fvisibility=hidden",
        "-Wall", "-Wextra",
        f'-DFMI_EXPORT_PYTHON_VERSION="{python_version}"',
        f'-DFMI_EXPORT_REQUIRED_MODULES="{",".join(HOST_PACKAGES)}"',
        f'-DFMI_EXPORT_LIBPYTHON="{libpython_path()}"', "-DMODEL_NEEDS_RESOURCES=1",
        "-I", str(generated), "-I", str(_HERE), "-I", sysconfig.get_paths()["include"], "-I", str(fmi2_headers()),
        str(_HERE / "fmi2_layer.c"), str(_HERE / "layer_core.c"), str(_HERE / "layer_services.c"),
        str(_HERE / "python_model.c"), "-o", str(output),
        "-pthread", "-ldl", "-lm", "-Wl,--no-undefined",  # proves no Python function is linked directly
    ]


def compiled_library(build_dir: pathlib.Path, model_description: bytes, python_version: str | None = None) -> pathlib.Path:
    """The layer over the Python back end for one FMU, compiled into ``build_dir``, reused while
    its inputs are unchanged.

    ``model_description`` is the FMU's modelDescription.xml: its variable table and GUID are
    compiled in. ``python_version`` ("3.11") is the host Python the FMU demands at instantiation, by
    default the running interpreter's; the C-API types come from the running interpreter's headers
    either way, so another value only makes sense for testing the refusal. The cache key hashes the
    sources, the generated table, the compiler command and ``sys.version``. Raises RuntimeError with
    the compiler's output when compilation fails.
    """
    if not (sys.platform.startswith("linux") and platform.machine() == "x86_64"):
        raise RuntimeError(f"fmi_export builds FMU binaries for linux64 only, not {sys.platform} {platform.machine()}")
    build_dir = pathlib.Path(build_dir)
    build_dir.mkdir(parents=True, exist_ok=True)
    python_version = python_version or f"{sys.version_info.major}.{sys.version_info.minor}"
    if not re.fullmatch(r"[0-9]+\.[0-9]+", python_version):
        raise ValueError(f"python_version must be MAJOR.MINOR such as '3.11', got {python_version!r}")
    table = variable_table_header(model_description)
    probe = _compile_command(pathlib.Path("OUT"), pathlib.Path("GEN"), python_version)
    key = hashlib.sha256()
    for part in (*(path.read_bytes() for path in LAYER_SOURCES + _PYTHON_SOURCES), table.encode(),
                 "\0".join(probe).encode(), sys.version.encode()):
        key.update(part)
        key.update(b"\0")
    library = build_dir / f"fmi_export-{key.hexdigest()[:16]}.so"
    if library.is_file():
        return library
    with tempfile.TemporaryDirectory(dir=build_dir, prefix="fmi_export_build_") as work:
        work = pathlib.Path(work)
        bridge_text = (_HERE / "bridge.py").read_text(encoding="utf-8")
        (work / "bridge_source.h").write_text(
            f'static const char BRIDGE_SOURCE[] = "{_c_string(bridge_text)}";\n', encoding="ascii")
        (work / "model_info.h").write_text(table, encoding="utf-8")
        partial = work / library.name
        result = subprocess.run(_compile_command(partial, work, python_version), capture_output=True, text=True)
        if result.returncode != 0:
            raise RuntimeError(f"compiling the FMI layer over the Python back end failed:\n{result.stderr}")
        os.replace(partial, library)  # atomic: parallel builds never see half a library
    return library


def _model_identifier(fmu: zipfile.ZipFile, fmu_path: pathlib.Path) -> str:
    try:
        root = ET.fromstring(fmu.read("modelDescription.xml"))
    except KeyError:
        raise ValueError(f"fmu_path {fmu_path} has no modelDescription.xml: not an FMU") from None
    cosimulation = root.find("CoSimulation")
    if cosimulation is None or not cosimulation.get("modelIdentifier"):
        raise ValueError(f"fmu_path {fmu_path} is not a co-simulation FMU (no CoSimulation modelIdentifier)")
    return cosimulation.get("modelIdentifier")


def _namespaced(files: dict[str, bytes], module: str, identifier: str) -> tuple[dict[str, bytes], str]:
    """The FMU's Python files moved under resources/<package>/ and the dotted model module name.

    ``files`` maps the paths under resources/ to their contents. The package is named after the
    model identifier and the hash of every file, so two builds that differ never share a name.
    Absolute imports of the FMU's own top-level modules (and of the pythonfmu copy it carries)
    become relative ones.
    """
    digest = hashlib.sha256()
    for name in sorted(files):
        digest.update(name.encode() + b"\0" + files[name] + b"\0")
    package = f"servo_fmu_{re.sub(r'[^A-Za-z0-9_]', '_', identifier)}_{digest.hexdigest()[:12]}"
    local = {name[:-3] for name in files if "/" not in name and name.endswith(".py")}
    local |= {name.split("/")[0] for name in files if "/" in name}
    pattern = re.compile(rf"^(\s*)from ({'|'.join(map(re.escape, sorted(local)))})(\b[\w.]*) import", re.MULTILINE)
    bare = re.compile(rf"^(\s*)import ({'|'.join(map(re.escape, sorted(local)))})\s*$", re.MULTILINE)
    moved = {f"{package}/__init__.py": b""}
    for name, content in files.items():
        if name.endswith(".py") and "/" not in name:
            text = content.decode("utf-8")
            text = pattern.sub(lambda m: f"{m.group(1)}from .{m.group(2)}{m.group(3)} import", text)
            text = bare.sub(lambda m: f"{m.group(1)}from . import {m.group(2)}", text)
            content = text.encode("utf-8")
        moved[f"{package}/{name}"] = content
    return moved, f"{package}.{module}"


def repair_fmu(fmu_path: pathlib.Path, build_dir: pathlib.Path) -> None:
    """Make the pythonfmu FMU at ``fmu_path`` run on this package's FMI layer.

    The .fmu is rewritten in place: ``binaries/linux64/<modelIdentifier>.so`` becomes the library
    from :func:`compiled_library` (compiled into ``build_dir``), every other binary is dropped, and
    the Python files under resources/ move into the FMU's own package (see ``_namespaced``), named
    in ``resources/slavemodule.txt``. Raises ValueError when ``fmu_path`` is not a pythonfmu
    co-simulation FMU with a Linux binary, or was repaired already.
    """
    fmu_path = pathlib.Path(fmu_path)
    if not zipfile.is_zipfile(fmu_path):
        raise ValueError(f"fmu_path {fmu_path} is not an FMU (a zip archive)")
    with zipfile.ZipFile(fmu_path) as fmu:
        identifier = _model_identifier(fmu, fmu_path)
        binary = f"binaries/{_PLATFORM}/{identifier}.so"
        names = fmu.namelist()
        if binary not in names or "resources/slavemodule.txt" not in names:
            raise ValueError(
                f"fmu_path {fmu_path} is not a pythonfmu FMU: it needs {binary} and resources/slavemodule.txt")
        module = fmu.read("resources/slavemodule.txt").decode("utf-8").strip()
        if "." in module:
            raise ValueError(f"fmu_path {fmu_path} was repaired already (its model module is {module})")
        model_description = fmu.read("modelDescription.xml")
        resources = {name[len("resources/"):]: fmu.read(name) for name in names
                     if name.startswith("resources/") and not name.endswith("/")
                     and name != "resources/slavemodule.txt" and "__pycache__" not in name}
        kept = [info for info in fmu.infolist()
                if not info.filename.startswith(("binaries/", "resources/")) and not info.filename.endswith("/")]
        kept_data = {info.filename: fmu.read(info) for info in kept}
    library = compiled_library(build_dir, model_description)
    package_files, dotted = _namespaced(resources, module, identifier)
    with tempfile.NamedTemporaryFile(dir=fmu_path.parent, suffix=".fmu.tmp", delete=False) as out:
        replacement = pathlib.Path(out.name)
    try:
        with zipfile.ZipFile(replacement, "w", zipfile.ZIP_DEFLATED) as target:
            for info in kept:
                target.writestr(info, kept_data[info.filename])
            target.write(library, arcname=binary)
            target.writestr("resources/slavemodule.txt", dotted + "\n")
            for name, content in sorted(package_files.items()):
                target.writestr(f"resources/{name}", content)
        shutil.copymode(fmu_path, replacement)
        os.replace(replacement, fmu_path)
    finally:
        replacement.unlink(missing_ok=True)


_CAUSALITIES = {"parameter": "CAUSALITY_PARAMETER", "input": "CAUSALITY_INPUT", "output": "CAUSALITY_OUTPUT",
                "local": "CAUSALITY_LOCAL", "calculatedParameter": "CAUSALITY_CALCULATED_PARAMETER",
                "independent": "CAUSALITY_INDEPENDENT"}
_VARIABILITIES = {"constant": "VARIABILITY_CONSTANT", "fixed": "VARIABILITY_FIXED",
                  "tunable": "VARIABILITY_TUNABLE", "discrete": "VARIABILITY_DISCRETE",
                  "continuous": "VARIABILITY_CONTINUOUS"}
_TYPES = {"Real": "VAR_REAL", "Integer": "VAR_INTEGER", "Boolean": "VAR_BOOLEAN", "String": "VAR_STRING"}
ANNOTATION_TOOL = "servo-fmu"
"""Tool name of the ScalarVariable annotation that marks a bound exclusive (a mass must be > 0)."""


def _c_literal(text: str) -> str:
    """``text`` as a readable C string literal body: printable ASCII kept, the rest octal-escaped."""
    out = []
    for byte in text.encode("utf-8"):
        char = chr(byte)
        out.append("\\" + char if char in '"\\' else char if 32 <= byte < 127 else f"\\{byte:03o}")
    return "".join(out)


def _c_double(text: str | None) -> str:
    return "0.0" if text is None else repr(float(text))


def variable_initialiser(variable: ET.Element, name: str | None = None) -> str:
    """The C initialiser of fmu_layer.h's Variable for a ScalarVariable element (named ``name``
    when given, else by its own name)."""
    type_node = next(child for child in variable if child.tag in _TYPES)
    bounds = variable.find(f"Annotations/Tool[@name='{ANNOTATION_TOOL}']/Bounds")
    exclusive = {side: int(bounds is not None and bounds.get(f"exclusive{side}") == "true") for side in ("Min", "Max")}
    return (f'{{{variable.get("valueReference")}u, "{_c_literal(name or variable.get("name"))}", '
            f'{_TYPES[type_node.tag]}, {_CAUSALITIES[variable.get("causality", "local")]}, '
            f'{_VARIABILITIES[variable.get("variability", "continuous")]}, '
            f'{int(type_node.get("min") is not None)}, {exclusive["Min"]}, {_c_double(type_node.get("min"))}, '
            f'{int(type_node.get("max") is not None)}, {exclusive["Max"]}, {_c_double(type_node.get("max"))}, '
            f'"{_c_literal(type_node.get("unit", ""))}"}}')


def internal_state(model_description: bytes) -> list[dict]:
    """The model's declared internal state, from its modelDescription's servo-fmu annotation
    (fmu_glue.State): each a dict of name, size (None, a whole number or a parameter's name),
    index_of (None or a State's name)."""
    root = ET.fromstring(model_description)
    found = root.find(f"VendorAnnotations/Tool[@name='{ANNOTATION_TOOL}']/InternalState")
    items = []
    for item in [] if found is None else found:
        size = item.get("size")
        items.append({"name": item.get("name"), "index_of": item.get("indexOf"),
                      "size": None if size is None else int(size) if size.isdigit() else size})
    return items


_C_TYPES = {"Real": "double", "Integer": "int", "Boolean": "int"}


def _native_tables(root: ET.Element) -> list[str]:
    """The part of model_info.h only a native model's back end (table_model.c) reads: the structs
    its variables and internal state live in, and where each one lives."""
    description = ET.tostring(root)
    index = {v.get("name"): i for i, v in enumerate(root.find("ModelVariables"))}
    fields, slots = [], []
    for variable in root.find("ModelVariables"):
        type_node = next(child for child in variable if child.tag in _TYPES)
        name = variable.get("name")
        if variable.get("causality") == "independent":  # the layer's to answer
            slots.append(f"    {{0, 0.0}}, /* {name} */")
            continue
        if type_node.tag not in _C_TYPES or not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", name):
            raise ValueError(f"variable {name!r} ({type_node.tag}) has no place in a native model's ModelVariables")
        start = type_node.get("start")
        value = {"true": "1.0", "false": "0.0"}[start] if type_node.tag == "Boolean" else _c_double(start)
        fields.append(f"    {_C_TYPES[type_node.tag]} {name}; /* {variable.get('causality')}"
                      f"{', ' + type_node.get('unit') if type_node.get('unit') else ''} */")
        slots.append(f"    {{offsetof(ModelVariables, {name}), {value}}}, /* {name} */")
    state_fields, state_slots = [], []
    names = [item["name"] for item in internal_state(description)]
    for item in internal_state(description):
        name, size, index_of = item["name"], item["size"], item["index_of"]
        if index_of is not None:
            state_fields.append(f"    int {name}; /* an index into {index_of} */")
            state_slots.append(f'    {{"{name}", offsetof(ModelState, {name}), 1, {names.index(index_of)}, 1, -1}},')
        elif size is None:
            state_fields.append(f"    double {name};")
            state_slots.append(f'    {{"{name}", offsetof(ModelState, {name}), 0, -1, 1, -1}},')
        elif isinstance(size, int):
            state_fields.append(f"    double {name}[{size}];")
            state_slots.append(f'    {{"{name}", offsetof(ModelState, {name}), 0, -1, {size}, -1}},')
        else:
            state_fields.append(f"    double *{name}; /* {size} values, allocated by the layer */")
            state_slots.append(f'    {{"{name}", offsetof(ModelState, {name}), 0, -1, 0, {index[size]}}},')
    return [
        "/* Where the layer keeps the values of the variables, by name (a native model reads and writes them",
        " * here), and the internal state it saves and restores (the model's State declarations). */",
        "typedef struct {", *fields, "} ModelVariables;",
        "typedef struct {", *(state_fields or ["    char none; /* the model declares no internal state */"]),
        "} ModelState;",
        '#include "table_model.h"',
        "static const VariableSlot MODEL_SLOTS[] = {", *slots, "};",
        f"#define MODEL_N_STATE {len(state_slots)}",
        "static const StateSlot MODEL_STATE[] = {",
        *(state_slots or ['    {"", 0, 0, -1, 0, -1}, /* none: C has no empty arrays */']), "};",
    ]


def variable_table_header(model_description: bytes, native: bool = False) -> str:
    """model_info.h for fmu_layer.h: identifier, GUID and the variable table of a modelDescription.

    Bounds come from the type element's min/max; ``<Annotations><Tool name="servo-fmu"><Bounds
    exclusiveMin="true"/>`` makes one exclusive. The order of the table is the modelDescription's.
    ``native``: also the tables of a native model's back end (fmi_export/table_model.h), from its
    variables and the internal state the modelDescription declares.
    """
    root = ET.fromstring(model_description)
    cosimulation = root.find("CoSimulation")
    if cosimulation is None:
        raise ValueError("the modelDescription has no CoSimulation element")
    rows = [f"    {variable_initialiser(variable)}," for variable in root.find("ModelVariables")]
    identifier = cosimulation.get("modelIdentifier")
    return "\n".join([
        "/* Generated by fmi_export.variable_table_header from the modelDescription: do not edit. */",
        "#ifndef SERVO_MODEL_INFO_H",
        "#define SERVO_MODEL_INFO_H",
        "#include \"fmu_layer.h\"",
        f'#define MODEL_IDENTIFIER "{_c_literal(identifier)}"',
        f'#define MODEL_GUID "{_c_literal(root.get("guid"))}"',
        "static const Variable MODEL_VARIABLES[] = {", *rows, "};",
        "#define MODEL_N_VARIABLES (sizeof MODEL_VARIABLES / sizeof MODEL_VARIABLES[0])",
        *(_native_tables(root) if native else []),
        "#endif",
        "",
    ])
