"""Where ``cosim`` finds the built FMUs, without importing anything heavy.

The folder, first match wins:

1. ``$COSIM_FMU_DIR``, when set (it must not be empty): your own build, anywhere;
2. the FMUs installed with the package (``cosim/fmus/`` inside the wheel), when it has any;
3. ``fmus/`` of the source tree the package runs from (``pip install -e .`` or
   ``PYTHONPATH=pysrc``), where ``python build.py`` and ``cosim build`` write.

The flavour, ``$COSIM_FLAVOUR`` (``cosim --flavour``): ``python`` (default), the FMUs that run
their models in Python, or ``native``, their C twins, in the ``native/`` folder beside them. The
native twins' FMI 3.0 archives (``native/fmi3/``) are for other tools: ``flavour_dir("fmi3")``
names them, ``cosim export-fmus`` and ``cosim fmu-path`` hand them out; the master runs FMI 2.0.

The example input files of the README (``voltage_step.csv``) are found the same way: installed
with the package (``cosim/examples/``), else ``examples/`` of the source tree.

When none holds an FMU, ``fmu_dir()`` still answers (3, or 2 outside a source tree) so that a
missing file can be named; ``missing_fmus_message()`` says what was looked at and what to do.
"""
from __future__ import annotations

import os
from pathlib import Path

ENVIRONMENT_VARIABLE = "COSIM_FMU_DIR"
FLAVOUR_VARIABLE = "COSIM_FLAVOUR"
FLAVOURS = ("python", "native")
#: the folders of FMUs a tool can be given, by flavour (beneath the FMU folder)
EXPORT_FLAVOURS = {"python": ".", "native": "native", "fmi3": "native/fmi3"}
PACKAGE_FMUS = Path(__file__).resolve().parent / "fmus"
PACKAGE_EXAMPLES = Path(__file__).resolve().parent / "examples"
_SOURCE_ROOT = Path(__file__).resolve().parents[2]


class FmuFolderError(ValueError):
    """$COSIM_FMU_DIR is set to something that cannot be a folder."""


def source_tree() -> Path | None:
    """The servo-fmu source tree this package runs from (the folder of build.py), or None for an
    installed package."""
    if (_SOURCE_ROOT / "build.py").is_file() and (_SOURCE_ROOT / "models").is_dir():
        return _SOURCE_ROOT
    return None


def _has_fmus(folder: Path) -> bool:
    try:
        return folder.is_dir() and any(folder.glob("*.fmu"))
    except OSError:  # a name too long, a folder that cannot be read: no FMUs to be had there
        return False


def flavour() -> str:
    """``python`` or ``native``, from $COSIM_FLAVOUR (default python)."""
    value = os.environ.get(FLAVOUR_VARIABLE, "python")
    if value not in FLAVOURS:
        raise FmuFolderError(f"{FLAVOUR_VARIABLE} = {value!r} is not a flavour; choose one of: {', '.join(FLAVOURS)}")
    return value


def set_flavour(name: str) -> None:
    """Run the FMUs of flavour ``name`` from now on (in this process and the ones it starts)."""
    if name not in FLAVOURS:
        raise FmuFolderError(f"flavour {name!r} is not one of: {', '.join(FLAVOURS)}")
    os.environ[FLAVOUR_VARIABLE] = name


def fmu_dir() -> Path:
    """The folder of the built FMUs of the flavour in use (see the module docstring)."""
    return flavour_dir(flavour())


def flavour_dir(name: str) -> Path:
    """The folder of the FMUs of flavour ``name``, one of EXPORT_FLAVOURS."""
    if name not in EXPORT_FLAVOURS:
        raise FmuFolderError(f"flavour {name!r} is not one of: {', '.join(EXPORT_FLAVOURS)}")
    return _base_dir() / EXPORT_FLAVOURS[name]


def _base_dir() -> Path:
    if ENVIRONMENT_VARIABLE in os.environ:
        value = os.environ[ENVIRONMENT_VARIABLE]
        if not value.strip():
            # an empty value would silently mean the current folder
            raise FmuFolderError(f"{ENVIRONMENT_VARIABLE} is set but empty; set it to the folder "
                                 f"of your FMUs or unset it")
        return Path(value).expanduser()
    if _has_fmus(PACKAGE_FMUS):
        return PACKAGE_FMUS
    tree = source_tree()
    return tree / "fmus" if tree is not None else PACKAGE_FMUS


def fmu(name: str) -> Path:
    """The path of the FMU ``name`` (a model identifier such as ``TwoMassPlant``)."""
    return fmu_dir() / f"{name}.fmu"


def available_fmus(folder: Path | None = None) -> list[str]:
    """The names of the FMUs in ``folder`` (default ``fmu_dir()``), sorted."""
    folder = fmu_dir() if folder is None else folder
    return sorted(path.stem for path in folder.glob("*.fmu")) if _has_fmus(folder) else []


def examples_dir() -> Path:
    """The folder of the example input files: the package's own, else the source tree's."""
    tree = source_tree()
    if not PACKAGE_EXAMPLES.is_dir() and tree is not None:
        return tree / "examples"
    return PACKAGE_EXAMPLES


def available_examples() -> list[str]:
    """The file names in ``examples_dir()``, sorted."""
    folder = examples_dir()
    return sorted(path.name for path in folder.iterdir() if path.is_file()) if folder.is_dir() else []


def missing_fmus_message() -> str | None:
    """None when ``fmu_dir()`` holds FMUs, else one line saying where cosim looked and what to do."""
    try:
        folder = fmu_dir()
    except FmuFolderError as error:
        return str(error)
    if _has_fmus(folder):
        return None
    if ENVIRONMENT_VARIABLE in os.environ:
        return (f"no FMUs in {folder} ({ENVIRONMENT_VARIABLE}); build them there or unset "
                f"{ENVIRONMENT_VARIABLE} to use the package's own")
    if source_tree() is not None:
        return f"no FMUs in {folder}; run `cosim build` (or `python build.py`) in {source_tree()}"
    return (f"this installation of cosim carries no FMUs ({PACKAGE_FMUS} is empty) and runs from "
            f"no source tree; reinstall from a wheel built after `python build.py`, or set "
            f"{ENVIRONMENT_VARIABLE} to a folder of built FMUs")
