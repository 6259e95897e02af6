"""Native FMUs: a model's C twin (models/<model>.c) on the package's FMI layer, no Python at run time.

A native FMU is made from the Python FMU of the same model: the same modelDescription (variable
names, value references, units, ranges, start values, output dependencies) with
``needsExecutionTool="false"``, a GUID of its own and its C sources listed, the sources under
``sources/`` (the layer, the model, the numerics it includes, the generated model_info.h and the
FMI 2.0 headers) so any tool can compile it for its own platform, and binaries for linux64 (the
system's gcc), win64 (Debian's mingw-w64 cross compiler) and aarch64-linux (Debian's
gcc-aarch64-linux-gnu), each cross compiler where installed.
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

from . import LAYER_SOURCES, fmi2_headers, variable_initialiser, variable_table_header

#: the layer's back end of every native model, over the tables generated into its model_info.h
TABLE_MODEL = (Path(__file__).parent / "table_model.c", Path(__file__).parent / "table_model.h")

FMI2_HEADERS = ("fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h")
#: binaries/ folder of an FMI 2.0 archive -> the library's extension. FMI 2.0.4 (section 2.3)
#: standardises linux64 and win64 for x86-64 only and names every other platform by its FMI 3.0
#: platform tuple: a Linux aarch64 binary goes to binaries/aarch64-linux/.
PLATFORMS = {"linux64": ".so", "win64": ".dll", "aarch64-linux": ".so"}
#: the platforms a cross compiler builds: (its command, the environment variable naming another
#: one, the Debian package that installs it)
CROSS_COMPILERS = {"win64": ("x86_64-w64-mingw32-gcc", "CC_WIN64", "mingw-w64"),
                   "aarch64-linux": ("aarch64-linux-gnu-gcc", "CC_AARCH64", "gcc-aarch64-linux-gnu")}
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


def cross_compiler(platform: str) -> str | None:
    """The cross compiler of ``platform`` (a key of CROSS_COMPILERS), if installed."""
    command, variable, _ = CROSS_COMPILERS[platform]
    return shutil.which(os.environ.get(variable, command))


def compile_binary(platform: str, sources_dir: Path, identifier: str, output_dir: Path) -> Path:
    """Compile the FMU's sources/ into <identifier>.so or .dll for ``platform`` (a key of PLATFORMS)."""
    c_files = sorted(str(p) for p in sources_dir.glob("*.c"))
    output = output_dir / f"{identifier}{PLATFORMS[platform]}"
    if platform == "linux64":
        compiler = os.environ.get("CC", "gcc")
    else:
        compiler = cross_compiler(platform)
        if compiler is None:
            command, _, package = CROSS_COMPILERS[platform]
            raise RuntimeError(f"no {command} to build {platform} binaries (apt-get install {package})")
    if platform == "win64":
        # __USE_MINGW_ANSI_STDIO: C99 printf formats (%zu) in the old msvcrt mingw links against
        command = [compiler, "-shared", "-O2", *_WARNINGS, "-Werror", "-D__USE_MINGW_ANSI_STDIO=1",
                   "-I", str(sources_dir), *c_files, "-o", str(output), "-static-libgcc", "-lm"]
    else:
        command = [compiler, "-shared", "-fPIC", "-O2", "-fvisibility=hidden", *_WARNINGS,
                   "-Werror", "-I", str(sources_dir), *c_files, "-o", str(output), "-lm"]
    done = subprocess.run(command, capture_output=True, text=True)
    if done.returncode != 0:
        raise RuntimeError(f"compiling {identifier} for {platform} failed:\n{done.stderr}")
    return output


def build_native_fmu(python_fmu: Path, model_c: Path, output: Path, platforms: tuple[str, ...]) -> Path:
    """Write the native FMU of ``python_fmu``'s model (its C twin ``model_c``) to ``output``."""
    with zipfile.ZipFile(python_fmu) as archive:
        python_description = archive.read("modelDescription.xml")
    sources = {path.name: path.read_bytes() for path in (*model_sources(model_c), *TABLE_MODEL)}
    for path in LAYER_SOURCES:
        sources[path.name] = path.read_bytes()
    for name in FMI2_HEADERS:
        sources[name] = (fmi2_headers() / name).read_bytes()
    return _write_native_fmu(python_description, sources, sorted(sources), output, platforms, table_model=True)


def _write_native_fmu(python_description: bytes, sources: dict[str, bytes], listed: list[str], output: Path,
                      platforms: tuple[str, ...], table_model: bool) -> Path:
    """The native FMU of ``sources`` (path under sources/ -> content; ``listed``: the files the
    modelDescription names, of which it keeps the C ones) at ``output``: the modelDescription
    made native with a GUID of its own, the generated model_info.h (with the tables of
    table_model.c for a single model), a binary per platform."""
    description = native_model_description(python_description, listed)
    root = ET.fromstring(description)
    root.set("guid", _guid(python_description, sources))
    description = ET.tostring(root, encoding="UTF-8", xml_declaration=True)
    sources = {**sources, "model_info.h": variable_table_header(description, native=table_model).encode()}
    identifier = root.find("CoSimulation").get("modelIdentifier")
    return write_archive(output, description, sources, identifier, {platform: platform for platform in platforms})


def write_archive(output: Path, description: bytes, sources: dict[str, bytes], identifier: str,
                  platforms: dict[str, str]) -> Path:
    """Compile ``sources`` (path under sources/ -> content) into a binary per platform (its folder
    under binaries/ -> the platform compile_binary builds for) and write the FMU to ``output``."""
    with tempfile.TemporaryDirectory(prefix="native_fmu_") as work:
        sources_dir = Path(work) / "sources"
        for name, content in sources.items():
            (sources_dir / name).parent.mkdir(parents=True, exist_ok=True)  # a loop's components have folders
            (sources_dir / name).write_bytes(content)
        binaries = {}
        for folder, platform in platforms.items():  # a folder each: linux64 and aarch64-linux share a name
            (Path(work) / "binaries" / folder).mkdir(parents=True)
            binaries[folder] = compile_binary(platform, sources_dir, identifier, Path(work) / "binaries" / folder)
        output.parent.mkdir(parents=True, exist_ok=True)
        partial = output.with_suffix(".fmu.partial")
        with zipfile.ZipFile(partial, "w", zipfile.ZIP_DEFLATED) as target:
            target.writestr("modelDescription.xml", description)
            for folder, binary in binaries.items():
                target.write(binary, f"binaries/{folder}/{binary.name}")
            for name in sorted(sources):
                target.writestr(f"sources/{name}", sources[name])
        os.replace(partial, output)
    return output


# --- loop FMUs -------------------------------------------------------------------------------
# A paper's closed loop (cosim.loop_fmus) as one native FMU, made from its Python loop FMU: the
# same modelDescription, and the components, links, outputs and internal step of the ClosedLoop
# subclass that FMU carries, compiled into loop_info.h for the generic loop back end
# models/closed_loop.c. Each component model's C twin is its own translation unit,
# component_<Model>.c, which renames its model_* functions <Model>_model_* and includes the twin
# from sources/<Model>/ beside that model's own model_info.h (a quoted include looks in the
# including file's folder first): a plain compile of the listed sources builds the loop, with no
# per-file flags a tool would have to know.

LOOP_BACK_END = Path(__file__).resolve().parents[1] / "models" / "closed_loop.c"
BACK_END_FUNCTIONS = ("model_instantiate", "model_free", "model_setup_experiment", "model_enter_initialization",
                      "model_exit_initialization", "model_get", "model_set", "model_do_step", "model_save_state",
                      "model_load_state",
                      # a twin's physics and what the layer lends it (table_model.h)
                      "model_derive", "model_step", "model_outputs", "model_memory")
_LOOP_TYPES = {"Real": "VAR_REAL", "Integer": "VAR_INTEGER", "Boolean": "VAR_BOOLEAN"}


class LoopLayout:
    """What a Python loop FMU's ClosedLoop subclass compiles in: ``components`` (name -> model
    class name, in the loop's order), ``connections`` (("component.output", "component.input"), in
    evaluation order), ``outputs`` (loop output -> "component.output"), ``internal_step`` (s) and
    ``max_internal_steps`` (closed_loop.py's MAX_INTERNAL_STEPS)."""

    def __init__(self, python_loop_fmu: Path):
        import ast

        with zipfile.ZipFile(python_loop_fmu) as archive:
            self.description = archive.read("modelDescription.xml")
            package, _, module = archive.read("resources/slavemodule.txt").decode().strip().rpartition(".")
            loop_source = archive.read(f"resources/{package}/{module}.py").decode()
            base_source = archive.read(f"resources/{package}/closed_loop.py").decode()
        body = next(node for node in ast.parse(loop_source).body if isinstance(node, ast.ClassDef)).body
        values = {target.id: node.value for node in body if isinstance(node, ast.Assign)
                  for target in node.targets if isinstance(target, ast.Name)}
        self.components = {ast.literal_eval(key): value.id
                           for key, value in zip(values["components"].keys, values["components"].values)}
        self.connections = ast.literal_eval(values["connections"])
        self.outputs = ast.literal_eval(values["outputs"])
        self.internal_step = float(ast.literal_eval(values["internal_step"]))
        constants = {target.id: node.value for node in ast.parse(base_source).body if isinstance(node, ast.Assign)
                     for target in node.targets if isinstance(target, ast.Name)}
        self.max_internal_steps = int(ast.literal_eval(constants["MAX_INTERNAL_STEPS"]))

    def models(self) -> list[str]:
        """The model classes of the components, each once, in the order they first appear."""
        return list(dict.fromkeys(self.components.values()))


def _variables(description: bytes) -> dict[str, ET.Element]:
    return {v.get("name"): v for v in ET.fromstring(description).find("ModelVariables")}


def _type_of(variable: ET.Element) -> ET.Element:
    return next(child for child in variable if child.tag in ("Real", "Integer", "Boolean", "String"))


def loop_info_header(layout: LoopLayout, component_descriptions: dict[str, bytes]) -> str:
    """loop_info.h for models/closed_loop.c: the loop's components with their models' function
    tables, the links in evaluation order, the exposed outputs and the parameters (loop value
    reference -> component value reference), from the loop's layout and the modelDescription of
    each component model (model class name -> its Python FMU's)."""
    loop_variables = _variables(layout.description)
    declared = {name: _variables(component_descriptions[cls]) for name, cls in layout.components.items()}
    index = {name: i for i, name in enumerate(layout.components)}

    def port(text: str, causality: str) -> tuple[str, ET.Element]:
        component, _, name = text.partition(".")
        variable = declared[component].get(name)
        if variable is None or variable.get("causality") != causality or _type_of(variable).tag != "Real":
            raise ValueError(f"{text} is not a Real {causality} of {layout.components[component]}")
        return component, variable

    links = []
    for source, target in layout.connections:
        source_component, source_variable = port(source, "output")
        target_component, target_variable = port(target, "input")
        links.append(f'    {{{index[source_component]}, {source_variable.get("valueReference")}u, "{source}", '
                     f'{index[target_component]}, {variable_initialiser(target_variable, target)}}},')
    outputs = []
    for output, source in layout.outputs.items():
        component, variable = port(source, "output")
        outputs.append(f'    {{{loop_variables[output].get("valueReference")}u, {index[component]}, '
                       f'{variable.get("valueReference")}u}}, /* {output} = {source} */')
    parameters = []
    for name, variable in loop_variables.items():
        if variable.get("causality") != "parameter":
            continue
        component, _, inner = name.partition(".")
        kind = _type_of(variable)
        if kind.tag not in _LOOP_TYPES:
            raise ValueError(f"loop parameter {name} is a {kind.tag}; loops carry Real, Integer and Boolean ones")
        if _type_of(declared[component][inner]).tag != kind.tag:  # the loop calls the setter of its type
            raise ValueError(f"loop parameter {name} is a {kind.tag}, {layout.components[component]}.{inner} is not")
        text = kind.get("start")
        start = {"true": "1.0", "false": "0.0"}[text] if kind.tag == "Boolean" else repr(float(text))
        parameters.append(f'    {{{variable.get("valueReference")}u, {_LOOP_TYPES[kind.tag]}, {index[component]}, '
                          f'{declared[component][inner].get("valueReference")}u, {start}}}, /* {name} */')
    if not (links and outputs and parameters):
        raise ValueError("a loop needs links, outputs and parameters (C has no empty arrays)")
    return "\n".join([
        "/* Generated by fmi_export.native.loop_info_header from the Python loop FMU: do not edit. */",
        '#include "closed_loop.h"',
        *(f"LOOP_DECLARE_COMPONENT_MODEL({model})" for model in layout.models()),
        *(f"static const ComponentModel MODEL_{model} = LOOP_COMPONENT_MODEL({model});" for model in layout.models()),
        "static const LoopComponent LOOP_COMPONENTS[] = {",
        *(f'    {{"{name}", &MODEL_{cls}}},' for name, cls in layout.components.items()),
        "};",
        "/* in the ordered master's evaluation order */",
        "static const LoopLink LOOP_LINKS[] = {", *links, "};",
        "static const LoopOutput LOOP_OUTPUTS[] = {", *outputs, "};",
        "static const LoopParameter LOOP_PARAMETERS[] = {", *parameters, "};",
        f"#define LOOP_INTERNAL_STEP {layout.internal_step!r}",
        f"#define LOOP_MAX_INTERNAL_STEPS {layout.max_internal_steps}",
        "",
    ])


def component_unit(model: str, model_c: Path) -> str:
    """component_<model>.c: the model's twin and its back end (a copy of table_model.c beside the
    twin, so that both include the model's own model_info.h) as a translation unit of its own in a
    loop FMU, every function of the interface renamed {model}_model_*."""
    return "\n".join([
        f"/* Generated by fmi_export.native: {model} in a loop FMU, its back end renamed {model}_model_*. */",
        *(f"#define {function} {model}_{function}" for function in BACK_END_FUNCTIONS),
        f'#include "{model}/{model_c.name}"',
        f'#include "{model}/{TABLE_MODEL[0].name}"',
        "",
    ])


def loop_inputs(python_loop_fmu: Path, fmu_dir: Path, twins: dict[str, Path]) -> list[Path]:
    """Every file the native loop FMU of ``python_loop_fmu`` is made of (for a build's hash)."""
    models = LoopLayout(python_loop_fmu).models()
    files = {python_loop_fmu, *model_sources(LOOP_BACK_END), *LAYER_SOURCES, *TABLE_MODEL}
    for model in models:
        files |= {fmu_dir / f"{model}.fmu", *model_sources(twins[model])}
    return sorted(files)


def build_native_loop_fmu(python_loop_fmu: Path, fmu_dir: Path, twins: dict[str, Path], output: Path,
                          platforms: tuple[str, ...]) -> Path:
    """Write the native FMU of the loop ``python_loop_fmu`` to ``output``: its components' C twins
    (``twins``: model class name -> models/<model>.c) and their Python FMUs' variable tables (in
    ``fmu_dir``) under models/closed_loop.c."""
    layout = LoopLayout(python_loop_fmu)
    descriptions = {}
    for model in layout.models():
        with zipfile.ZipFile(fmu_dir / f"{model}.fmu") as archive:
            descriptions[model] = archive.read("modelDescription.xml")
    sources = {path.name: path.read_bytes() for path in model_sources(LOOP_BACK_END)}
    for path in LAYER_SOURCES:
        sources[path.name] = path.read_bytes()
    for name in FMI2_HEADERS:
        sources[name] = (fmi2_headers() / name).read_bytes()
    for model in layout.models():
        twin, *shared = model_sources(twins[model])
        sources.update({path.name: path.read_bytes() for path in shared})
        sources[f"{model}/{twin.name}"] = twin.read_bytes()
        sources[f"{model}/{TABLE_MODEL[0].name}"] = TABLE_MODEL[0].read_bytes()
        sources[TABLE_MODEL[1].name] = TABLE_MODEL[1].read_bytes()
        sources[f"{model}/model_info.h"] = variable_table_header(descriptions[model], native=True).encode()
        sources[f"component_{model}.c"] = component_unit(model, twin).encode()
    sources["loop_info.h"] = loop_info_header(layout, descriptions).encode()
    # only the top-level C files are compiled; the twins are included by their component units
    return _write_native_fmu(layout.description, sources, sorted(name for name in sources if "/" not in name),
                             output, platforms, table_model=False)
