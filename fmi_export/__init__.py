"""servo-fmu's own FMI 2.0 export layer for pythonfmu FMUs (Linux x86-64).

pythonfmu 0.7.0's ``libpythonfmu-export.so`` writes into freed heap memory
in the exit handlers of every process that ran one of its FMUs, which aborts
hosts at exit depending on the heap layout (docs/pythonfmu-exit-defect.md).
:func:`repair_fmu` replaces that library in a built FMU with
``fmi2_python.c`` + ``bridge.py`` from this package, compiled with the
system's C compiler. The FMU's Python side (resources, ``slavemodule.txt``,
the ``Fmi2Slave`` class) is left exactly as pythonfmu wrote it.

The replacement also checks, at fmi2Instantiate, that the host can run the
model (the Python version the FMU was built for, libpython in the process,
the packages in :data:`HOST_PACKAGES`) and refuses with one logged error and
a NULL instance otherwise.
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

__all__ = ["HOST_PACKAGES", "compiled_library", "libpython_path", "repair_fmu"]

HOST_PACKAGES = ("numpy", "scipy")
"""Packages every servo-fmu model imports; a host's Python must provide them."""

_HERE = pathlib.Path(__file__).parent
_C_SOURCE = _HERE / "fmi2_python.c"
_BRIDGE_SOURCE = _HERE / "bridge.py"
_PLATFORM = "linux64"


def _fmi2_headers() -> pathlib.Path:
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
        f'-DFMI_EXPORT_LIBPYTHON="{libpython_path()}"',
        "-I", str(generated), "-I", sysconfig.get_paths()["include"], "-I", str(_fmi2_headers()),
        str(_C_SOURCE), "-o", str(output),
        "-pthread", "-ldl", "-Wl,--no-undefined",  # proves no Python function is linked directly
    ]


def compiled_library(build_dir: pathlib.Path, python_version: str | None = None) -> pathlib.Path:
    """The export layer compiled into ``build_dir``, reused while its inputs are unchanged.

    ``python_version`` ("3.11") is the host Python the FMU demands at
    instantiation, by default the running interpreter's; the C-API types come
    from the running interpreter's headers either way, so another value only
    makes sense for testing the refusal. The cache key hashes the C source, the
    bridge, the compiler command and ``sys.version``, so a change to any of
    them compiles afresh. Raises RuntimeError with the compiler's output when
    compilation fails.
    """
    if not (sys.platform.startswith("linux") and platform.machine() == "x86_64"):
        raise RuntimeError(f"fmi_export builds FMU binaries for linux64 only, not {sys.platform} {platform.machine()}")
    build_dir = pathlib.Path(build_dir)
    build_dir.mkdir(parents=True, exist_ok=True)
    python_version = python_version or f"{sys.version_info.major}.{sys.version_info.minor}"
    if not re.fullmatch(r"[0-9]+\.[0-9]+", python_version):
        raise ValueError(f"python_version must be MAJOR.MINOR such as '3.11', got {python_version!r}")
    probe = _compile_command(pathlib.Path("OUT"), pathlib.Path("GEN"), python_version)
    key = hashlib.sha256()
    for part in (_C_SOURCE.read_bytes(), _BRIDGE_SOURCE.read_bytes(), "\0".join(probe).encode(), sys.version.encode()):
        key.update(part)
        key.update(b"\0")
    library = build_dir / f"fmi_export-{key.hexdigest()[:16]}.so"
    if library.is_file():
        return library
    with tempfile.TemporaryDirectory(dir=build_dir, prefix="fmi_export_build_") as work:
        work = pathlib.Path(work)
        bridge_text = _BRIDGE_SOURCE.read_text(encoding="utf-8")
        (work / "bridge_source.h").write_text(
            f'static const char BRIDGE_SOURCE[] = "{_c_string(bridge_text)}";\n', encoding="ascii")
        partial = work / library.name
        result = subprocess.run(_compile_command(partial, work, python_version), capture_output=True, text=True)
        if result.returncode != 0:
            raise RuntimeError(f"compiling {_C_SOURCE.name} failed:\n{result.stderr}")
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


def repair_fmu(fmu_path: pathlib.Path, build_dir: pathlib.Path) -> None:
    """Replace pythonfmu's Linux binary in the FMU at ``fmu_path`` with this export layer.

    The .fmu is rewritten in place: ``binaries/linux64/<modelIdentifier>.so``
    becomes the library from :func:`compiled_library` (compiled once into
    ``build_dir``); every other entry is copied unchanged. Calling it again on
    a repaired FMU is harmless. Raises ValueError when ``fmu_path`` is not a
    pythonfmu co-simulation FMU with a Linux binary.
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
    library = compiled_library(build_dir)
    with tempfile.NamedTemporaryFile(dir=fmu_path.parent, suffix=".fmu.tmp", delete=False) as out:
        replacement = pathlib.Path(out.name)
    try:
        with zipfile.ZipFile(fmu_path) as source, zipfile.ZipFile(replacement, "w") as target:
            for info in source.infolist():
                if info.filename == binary:
                    target.write(library, arcname=binary, compress_type=zipfile.ZIP_DEFLATED)
                else:
                    target.writestr(info, source.read(info))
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


def variable_table_header(model_description: bytes) -> str:
    """model_info.h for fmu_layer.h: identifier, GUID and the variable table of a modelDescription.

    Each variable also gets ``VR_<name>`` (its value reference) and, unless it is a String,
    ``START_<name>`` (its start value, where it has one) for a native model's code. Bounds
    come from the type element's min/max; ``<Annotations><Tool name="servo-fmu"><Bounds
    exclusiveMin="true"/>`` makes one exclusive. The order of the table is the modelDescription's.
    """
    root = ET.fromstring(model_description)
    cosimulation = root.find("CoSimulation")
    if cosimulation is None:
        raise ValueError("the modelDescription has no CoSimulation element")
    rows, names, starts = [], [], []
    for variable in root.find("ModelVariables"):
        type_node = next(child for child in variable if child.tag in _TYPES)
        bounds = variable.find(f"Annotations/Tool[@name='{ANNOTATION_TOOL}']/Bounds")
        exclusive = {side: int(bounds is not None and bounds.get(f"exclusive{side}") == "true")
                     for side in ("Min", "Max")}
        name = variable.get("name")
        causality = variable.get("causality", "local")
        variability = variable.get("variability", "continuous")
        rows.append(
            f'    {{{variable.get("valueReference")}u, "{_c_literal(name)}", {_TYPES[type_node.tag]}, '
            f'{_CAUSALITIES[causality]}, {_VARIABILITIES[variability]}, '
            f'{int(type_node.get("min") is not None)}, {exclusive["Min"]}, {_c_double(type_node.get("min"))}, '
            f'{int(type_node.get("max") is not None)}, {exclusive["Max"]}, {_c_double(type_node.get("max"))}, '
            f'"{_c_literal(type_node.get("unit", ""))}"}},')
        if re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", name):
            names.append(f"    VR_{name} = {variable.get('valueReference')}u,")
            start = type_node.get("start")
            if start is not None and type_node.tag != "String":
                value = {"true": "1", "false": "0"}.get(start, start) if type_node.tag == "Boolean" else start
                starts.append(f"#define START_{name} {_c_double(value) if type_node.tag == 'Real' else int(value)}")
    identifier = cosimulation.get("modelIdentifier")
    return "\n".join([
        "/* Generated by fmi_export.variable_table_header from the modelDescription: do not edit. */",
        "#include \"fmu_layer.h\"",
        f'#define MODEL_IDENTIFIER "{_c_literal(identifier)}"',
        f'#define MODEL_GUID "{_c_literal(root.get("guid"))}"',
        "enum {", *names, "};", *starts,
        "static const Variable MODEL_VARIABLES[] = {", *rows, "};",
        "#define MODEL_N_VARIABLES (sizeof MODEL_VARIABLES / sizeof MODEL_VARIABLES[0])",
        "",
    ])
