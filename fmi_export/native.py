"""Native FMUs: a model's C twin (models/<model>.c) on the package's FMI layer, no Python at run time.

A native FMU is made from the Python FMU of the same model: the same modelDescription (variable
names, value references, units, ranges, start values, output dependencies) with
``needsExecutionTool="false"``, a GUID of its own and its C sources listed, the sources under
``sources/`` (the layer, the model, the numerics it includes, the generated model_info.h and the
FMI 2.0 headers) so any tool can compile it for its own platform, and binaries for linux64 (the
system's gcc) and win64 (Debian's mingw-w64 cross compiler, where installed).
"""
from __future__ import annotations

import hashlib
import os
import re
import shutil
import subprocess
import tempfile
import uuid
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

from . import LAYER_SOURCES, fmi2_headers, variable_table_header

FMI2_HEADERS = ("fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h")
WINDOWS_COMPILER = "x86_64-w64-mingw32-gcc"
PLATFORMS = {"linux64": ".so", "win64": ".dll"}
_WARNINGS = ["-std=c99", "-Wall", "-Wextra", "-pedantic"]


def model_sources(model_c: Path) -> list[Path]:
    """The model's C file and the local headers and C files it includes, directly or not."""
    folder = model_c.parent
    found, pending = [], [model_c]
    while pending:
        path = pending.pop()
        if path in found:
            continue
        found.append(path)
        for name in re.findall(r'^\s*#\s*include\s+"([^"]+)"', path.read_text(), re.MULTILINE):
            header = folder / name
            if header.is_file():
                pending.append(header)
                if header.suffix == ".h" and header.with_suffix(".c").is_file():
                    pending.append(header.with_suffix(".c"))
    return sorted(found, key=lambda p: (p != model_c, p.name))


def native_model_description(python_description: bytes, sources: list[str]) -> bytes:
    """The Python FMU's modelDescription made the native one's: no execution tool, the sources
    listed, a GUID derived from the Python one and the sources (so a changed twin gets a new GUID)."""
    root = ET.fromstring(python_description)
    cosimulation = root.find("CoSimulation")
    cosimulation.set("needsExecutionTool", "false")
    for old in cosimulation.findall("SourceFiles"):
        cosimulation.remove(old)
    files = ET.SubElement(cosimulation, "SourceFiles")
    for name in sources:
        if name.endswith(".c"):
            ET.SubElement(files, "File", name=name)
    root.set("generationTool", "servo-fmu fmi_export (native C twin)")
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True)


def _guid(python_description: bytes, sources: dict[str, bytes]) -> str:
    digest = hashlib.sha256(python_description)
    for name in sorted(sources):
        digest.update(name.encode() + b"\0" + sources[name])
    return str(uuid.UUID(bytes=digest.digest()[:16], version=5))


def windows_compiler() -> str | None:
    """The mingw-w64 cross compiler, if installed."""
    return shutil.which(os.environ.get("CC_WIN64", WINDOWS_COMPILER))


def compile_binary(platform: str, sources_dir: Path, identifier: str, output_dir: Path) -> Path:
    """Compile the FMU's sources/ into binaries/<platform>/<identifier>.so or .dll."""
    c_files = sorted(str(p) for p in sources_dir.glob("*.c"))
    output = output_dir / f"{identifier}{PLATFORMS[platform]}"
    if platform == "linux64":
        command = [os.environ.get("CC", "gcc"), "-shared", "-fPIC", "-O2", "-fvisibility=hidden", *_WARNINGS,
                   "-Werror", "-I", str(sources_dir), *c_files, "-o", str(output), "-lm"]
    else:
        compiler = windows_compiler()
        if compiler is None:
            raise RuntimeError(f"no {WINDOWS_COMPILER} to build win64 binaries (apt-get install mingw-w64)")
        # __USE_MINGW_ANSI_STDIO: C99 printf formats (%zu) in the old msvcrt mingw links against
        command = [compiler, "-shared", "-O2", *_WARNINGS, "-Werror", "-D__USE_MINGW_ANSI_STDIO=1",
                   "-I", str(sources_dir), *c_files, "-o", str(output), "-static-libgcc", "-lm"]
    done = subprocess.run(command, capture_output=True, text=True)
    if done.returncode != 0:
        raise RuntimeError(f"compiling {identifier} for {platform} failed:\n{done.stderr}")
    return output


def build_native_fmu(python_fmu: Path, model_c: Path, output: Path, platforms: tuple[str, ...]) -> Path:
    """Write the native FMU of ``python_fmu``'s model (its C twin ``model_c``) to ``output``."""
    with zipfile.ZipFile(python_fmu) as archive:
        python_description = archive.read("modelDescription.xml")
    sources = {path.name: path.read_bytes() for path in model_sources(model_c)}
    for path in LAYER_SOURCES:
        sources[path.name] = path.read_bytes()
    for name in FMI2_HEADERS:
        sources[name] = (fmi2_headers() / name).read_bytes()
    description = native_model_description(python_description, sorted(sources))
    root = ET.fromstring(description)
    root.set("guid", _guid(python_description, sources))
    description = ET.tostring(root, encoding="UTF-8", xml_declaration=True)
    sources["model_info.h"] = variable_table_header(description).encode()
    identifier = root.find("CoSimulation").get("modelIdentifier")
    with tempfile.TemporaryDirectory(prefix="native_fmu_") as work:
        sources_dir = Path(work) / "sources"
        sources_dir.mkdir()
        for name, content in sources.items():
            (sources_dir / name).write_bytes(content)
        binaries = {platform: compile_binary(platform, sources_dir, identifier, Path(work)) for platform in platforms}
        partial = output.with_suffix(".fmu.partial")
        with zipfile.ZipFile(partial, "w", zipfile.ZIP_DEFLATED) as target:
            target.writestr("modelDescription.xml", description)
            for platform, binary in binaries.items():
                target.write(binary, f"binaries/{platform}/{binary.name}")
            for name in sorted(sources):
                target.writestr(f"sources/{name}", sources[name])
        os.replace(partial, output)
    return output
