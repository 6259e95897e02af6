"""Build every model in models/ into an FMI 2.0 Co-Simulation FMU in fmus/ with pythonfmu, on the
package's own FMI layer (fmi_export/), and its native twins.

    python build.py            build what changed
    python build.py --force    rebuild everything

It also builds the papers' main loops as loop FMUs (fmus/RepetitiveLoop.fmu, ShapedPIDLoop.fmu,
ContourLoop.fmu), so `fmpy simulate` runs a whole closed loop; the native FMU of every model with
a C twin (models/<model>.c) and of every loop in fmus/native/, and their FMI 3.0 archives in
fmus/native/fmi3/.

A model is a file in models/ that defines a subclass of ``ServoSlave``. Each FMU packs its model
module, the shared glue and the local modules the model imports. An FMU is rebuilt only when
the hash of everything that goes into it changes (recorded in fmus/.build-hashes.json). Every
FMU is validated with fmpy after it is built; a problem stops the build.
"""
from __future__ import annotations

import argparse
import ast
import contextlib
import hashlib
import json
import os
import shutil
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent
MODELS = ROOT / "models"
FMUS = ROOT / "fmus"
NATIVE_BUILD = ROOT / "build" / "native"
HASHES = FMUS / ".build-hashes.json"
NATIVE_FMUS = FMUS / "native"
NATIVE_HASHES = NATIVE_FMUS / ".build-hashes.json"
FMI3_FMUS = NATIVE_FMUS / "fmi3"
FMI3_HASHES = FMI3_FMUS / ".build-hashes.json"
TWIN_RUN_S = 2.5  # s each native FMU runs beside its Python FMU at every build (past paper 000's 2 s period)
LOOP_HASHES_FILE = ".loop-hashes.json"


def _model_class(tree: ast.Module) -> str | None:
    """The model class of a module: a ServoSlave subclass that declares its ``variables`` (a
    base such as ClosedLoop declares none)."""
    for node in tree.body:
        if (isinstance(node, ast.ClassDef)
                and any(getattr(base, "id", None) == "ServoSlave" for base in node.bases)
                and any(isinstance(item, ast.Assign) and any(getattr(t, "id", None) == "variables"
                                                             for t in item.targets) for item in node.body)):
            return node.name
    return None


def model_scripts() -> list[Path]:
    """The model files: those defining a model class (see _model_class)."""
    return [path for path in sorted(MODELS.glob("*.py"))
            if _model_class(ast.parse(path.read_text(), filename=str(path)))]


def model_class_name(script: Path) -> str:
    return _model_class(ast.parse(script.read_text()))


def local_imports(script: Path) -> list[Path]:
    """Modules of models/ that the script imports, directly or through each other."""
    found: list[Path] = []
    pending = [script]
    while pending:
        tree = ast.parse(pending.pop().read_text())
        for node in ast.walk(tree):
            names = ([alias.name for alias in node.names] if isinstance(node, ast.Import)
                     else [node.module] if isinstance(node, ast.ImportFrom) and node.module
                     else [])
            for name in names:
                candidate = MODELS / f"{name}.py"
                if candidate.exists() and candidate not in found and candidate != script:
                    found.append(candidate)
                    pending.append(candidate)
    return sorted(found)


def _export_layer():
    """The package's own FMI layer (fmi_export/), which every FMU runs on."""
    sys.path.insert(0, str(ROOT))
    try:
        import fmi_export
    finally:
        sys.path.remove(str(ROOT))
    return fmi_export


def content_hash(script: Path, extra: list[Path]) -> str:
    import pythonfmu

    digest = hashlib.sha256(pythonfmu.__version__.encode())
    layer_sources = sorted((ROOT / "fmi_export").rglob("*"))
    for path in [Path(__file__), script, *extra, *layer_sources]:
        if path.is_file() and "__pycache__" not in path.parts:
            digest.update(path.name.encode())
            digest.update(path.read_bytes())
    return digest.hexdigest()


def build_one(script: Path, layer) -> Path:
    from fmpy.validation import validate_fmu
    from pythonfmu import FmuBuilder

    sys.path.insert(0, str(MODELS))
    try:
        fmu = FmuBuilder.build_FMU(script, dest=FMUS, project_files=local_imports(script),
                                   needsExecutionTool="true", canGetAndSetFMUstate="true",
                                   canSerializeFMUstate="true")
    finally:
        sys.path.remove(str(MODELS))
    layer.repair_fmu(fmu, NATIVE_BUILD)
    problems = validate_fmu(str(fmu))
    if problems:
        fmu.unlink()
        raise SystemExit(f"build.py: {fmu.name} is not valid:\n  " + "\n  ".join(problems))
    return fmu


def build(force: bool = False) -> list[Path]:
    """Build the FMUs whose inputs changed; returns the paths of all FMUs."""
    FMUS.mkdir(exist_ok=True)
    hashes = json.loads(HASHES.read_text()) if HASHES.exists() else {}
    layer = _export_layer()
    fmus = []
    for script in model_scripts():
        name = model_class_name(script)
        target = FMUS / f"{name}.fmu"
        digest = content_hash(script, local_imports(script))
        if force or not target.exists() or hashes.get(name) != digest:
            print(f"building {target.relative_to(ROOT)}")
            build_one(script, layer)
            hashes[name] = digest
            HASHES.write_text(json.dumps(hashes, indent=2, sort_keys=True) + "\n")
        fmus.append(target)
    return fmus


def _rebuilt(record: Path, key: str, target: Path, inputs: list[Path], platforms: tuple[str, ...], make,
             force: bool, twin: tuple[Path, float] | None = None) -> Path:
    """target, made again by ``make()`` and validated with fmpy when the hash of build.py, the
    platforms and ``inputs`` differs from the one ``record`` holds for ``key``; with ``twin`` (its
    Python FMU and a duration in s), also run against that FMU on the same inputs. A target that
    fails is removed, so the next build makes it again."""
    hashes = json.loads(record.read_text()) if record.exists() else {}
    digest = hashlib.sha256(" ".join(platforms).encode())
    for path in [Path(__file__), *inputs]:
        if path.is_file():
            digest.update(path.name.encode() + path.read_bytes())
    if force or not target.exists() or hashes.get(key) != digest.hexdigest():
        print(f"building {target.relative_to(ROOT)}")
        target.parent.mkdir(parents=True, exist_ok=True)
        make()
        problems = _validate(target)
        if problems:
            target.unlink()
            raise SystemExit(f"build.py: {target} is not valid:\n  " + "\n  ".join(problems))
        if twin is not None:
            from fmi_export import twins

            problem = twins.compare(key, twin[0], target, twin[1])
            if problem:
                target.unlink()
                raise SystemExit(f"build.py: {problem}")
        hashes[key] = digest.hexdigest()
        record.write_text(json.dumps(hashes, indent=2, sort_keys=True) + "\n")
    return target


def _native_platforms(fmi3: bool = False) -> tuple[str, ...]:
    """linux64, and each platform whose cross compiler is installed (win64: Debian's mingw-w64,
    aarch64-linux: gcc-aarch64-linux-gnu); with fmi3, their FMI 3.0 platform tuples."""
    from fmi_export import fmi3 as fmi3_archives, native

    platforms = ("linux64", *(platform for platform in native.CROSS_COMPILERS if native.cross_compiler(platform)))
    if not fmi3:
        return platforms
    return tuple(next(t for t, p in fmi3_archives.PLATFORMS.items() if p == platform) for platform in platforms)


def build_native(force: bool = False) -> list[Path]:
    """The native FMU of every model with a C twin beside it (models/<model>.c), in fmus/native/."""
    from fmi_export import native

    platforms = _native_platforms()
    for platform, (compiler, _, package) in native.CROSS_COMPILERS.items():
        if platform not in platforms:
            print(f"build.py: no {compiler}: the native FMUs get no {platform} binaries (apt-get install {package})")
    layer = sorted((ROOT / "fmi_export").glob("*"))
    fmus = []
    for script in model_scripts():
        twin = script.with_suffix(".c")
        if twin.exists():
            name = model_class_name(script)
            python_fmu, target = FMUS / f"{name}.fmu", NATIVE_FMUS / f"{name}.fmu"
            fmus.append(_rebuilt(NATIVE_HASHES, name, target, [python_fmu, *native.model_sources(twin), *layer],
                                 platforms, lambda: native.build_native_fmu(python_fmu, twin, target, platforms),
                                 force, twin=(python_fmu, TWIN_RUN_S)))
    return fmus


def build_native_loops(force: bool = False) -> list[Path]:
    """The papers' closed loops as native FMUs (fmus/native/<Loop>.fmu), each from its Python loop
    FMU and its components' C twins."""
    from fmi_export import native

    loop_fmu_files = _package().LOOP_FMU_FILES
    platforms = _native_platforms()
    twins = {model_class_name(s): s.with_suffix(".c") for s in model_scripts() if s.with_suffix(".c").exists()}
    return [_rebuilt(NATIVE_HASHES, loop.stem, NATIVE_FMUS / loop.name, native.loop_inputs(loop, FMUS, twins),
                     platforms, lambda: native.build_native_loop_fmu(loop, FMUS, twins, NATIVE_FMUS / loop.name,
                                                                     platforms), force, twin=(loop, TWIN_RUN_S))
            for loop in (FMUS / name for name in loop_fmu_files)]


def build_fmi3(native_fmus: list[Path], force: bool = False) -> list[Path]:
    """The FMI 3.0 archive of every native FMI 2.0 FMU, in fmus/native/fmi3/."""
    from fmi_export import fmi3

    platforms = _native_platforms(fmi3=True)
    layer = sorted((ROOT / "fmi_export").glob("*"))
    return [_rebuilt(FMI3_HASHES, source.stem, FMI3_FMUS / source.name, [source, *layer], platforms,
                     lambda: fmi3.build_fmi3_fmu(source, FMI3_FMUS / source.name, platforms), force)
            for source in native_fmus]


def _validate(fmu: Path) -> list[str]:
    from fmpy.validation import validate_fmu

    return validate_fmu(str(fmu))


def _package():
    """The source tree's own package (pysrc/cosim): what the loop FMUs pack (their Systems) is
    defined there. Only its pure-Python modules are imported, so a tree that was never installed
    (no compiled cosim._stepping) builds too."""
    sys.path.insert(0, str(ROOT / "pysrc"))
    try:
        import cosim.loop_fmus
    finally:
        sys.path.remove(str(ROOT / "pysrc"))
    return cosim.loop_fmus


@contextlib.contextmanager
def _package_fmus(fmu_dir: Path):
    """The package's loops take their FMUs from fmu_dir, Python flavour, while the loop FMUs are
    built (not from a $COSIM_FMU_DIR or $COSIM_FLAVOUR of the caller's)."""
    saved = {name: os.environ.get(name) for name in ("COSIM_FMU_DIR", "COSIM_FLAVOUR")}
    os.environ.update(COSIM_FMU_DIR=str(fmu_dir), COSIM_FLAVOUR="python")
    try:
        yield
    finally:
        for name, value in saved.items():
            if value is None:
                os.environ.pop(name, None)
            else:
                os.environ[name] = value


def build_loop_fmu(loop, source: str, output: Path, build_dir: Path) -> Path:
    """Write the loop FMU ``loop`` (a ``cosim.loop_fmus.LoopFMU``) to output: its model's source
    (``loop_module``) built with pythonfmu on the package's FMI layer."""
    from fmpy.validation import validate_fmu
    from pythonfmu import FmuBuilder

    with tempfile.TemporaryDirectory(prefix="loop_fmu_") as work:
        script = Path(work) / f"{loop.name}.py"
        script.write_text(source)
        sys.path.insert(0, str(MODELS))
        try:
            fmu = FmuBuilder.build_FMU(script, dest=work, project_files=sorted(set(local_imports(script))),
                                       needsExecutionTool="true", canGetAndSetFMUstate="true",
                                       canSerializeFMUstate="true")
        finally:
            sys.path.remove(str(MODELS))
        _export_layer().repair_fmu(fmu, build_dir)
        problems = validate_fmu(str(fmu))
        if problems:
            raise SystemExit(f"build.py: {loop.name}.fmu is not valid:\n  " + "\n  ".join(problems))
        shutil.move(str(fmu), str(output))
    return output


def _loop_input_hash(source: str, fmu_dir: Path, loop_fmu_files) -> str:
    """Everything a loop FMU is made of: its model's source (the System compiled in), the models'
    sources (closed_loop.py among them) and the single FMUs (their models and the FMI layer)."""
    digest = hashlib.sha256(source.encode())
    for script in sorted(MODELS.glob("*.py")):
        digest.update(script.name.encode())
        digest.update(script.read_bytes())
    for fmu in sorted(Path(fmu_dir).glob("*.fmu")):
        if fmu.name not in loop_fmu_files:
            digest.update(fmu.name.encode())
            digest.update(fmu.read_bytes())
    return digest.hexdigest()


def build_loop_fmus(fmu_dir: Path = FMUS, build_dir: Path = NATIVE_BUILD) -> list[Path]:
    """Build fmu_dir/<Loop>.fmu for every loop of ``cosim.loop_fmus.LOOPS``, over the single FMUs
    in fmu_dir.

    A loop FMU is rebuilt only when the hash of its inputs (recorded in fmu_dir/.loop-hashes.json)
    changed, so calling this again after ``build()`` is cheap. Returns the loop FMU paths.
    """
    fmu_dir = Path(fmu_dir)
    loop_fmus = _package()
    scripts = {model_class_name(script): script for script in model_scripts()}
    record = fmu_dir / LOOP_HASHES_FILE
    hashes = json.loads(record.read_text()) if record.exists() else {}
    built = []
    with _package_fmus(fmu_dir):
        for loop in loop_fmus.LOOPS:
            target = fmu_dir / f"{loop.name}.fmu"
            source = loop_fmus.loop_module(loop, scripts, fmu_dir)
            digest = _loop_input_hash(source, fmu_dir, loop_fmus.LOOP_FMU_FILES)
            if not target.exists() or hashes.get(loop.name) != digest:
                print(f"building {target}")
                build_loop_fmu(loop, source, target, build_dir)
                hashes[loop.name] = digest
                record.write_text(json.dumps(hashes, indent=2, sort_keys=True) + "\n")
            built.append(target)
    return built


def build_loops() -> list[Path]:
    """The papers' closed loops as loop FMUs (fmus/<Loop>.fmu) on the models of the single FMUs."""
    return build_loop_fmus(FMUS)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--force", action="store_true", help="rebuild every FMU")
    args = parser.parse_args()
    fmus = build(force=args.force) + build_loops()
    native = build_native(force=args.force)  # from the Python FMUs' modelDescriptions
    native += build_native_loops(force=args.force)  # from the Python loop FMUs
    print(f"{len(native)} native FMUs up to date in {NATIVE_FMUS.relative_to(ROOT)}/")
    fmi3 = build_fmi3(native, force=args.force)
    print(f"{len(fmi3)} FMI 3.0 native FMUs up to date in {FMI3_FMUS.relative_to(ROOT)}/")
    print(f"{len(fmus)} FMUs up to date in {FMUS.relative_to(ROOT)}/")


if __name__ == "__main__":
    main()
