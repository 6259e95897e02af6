"""Packaging steps pyproject.toml cannot express (the rest of the metadata is there).

- The wheel carries the FMUs that ``python build.py`` made (fmus/*.fmu) as the package data
  ``cosim/fmus/``, where ``cosim.fmu_folder`` finds them after ``pip install``, and the example
  input files the README's commands use (examples/) as ``cosim/examples/``. A wheel built
  without the FMUs would install a ``cosim`` that cannot run, so the build stops instead; so does
  an sdist, which would carry no FMUs and build no such wheel. An editable install
  (``pip install -e .``) copies nothing: it uses the source tree's fmus/ and examples/.
- The master's stepping loop is a C extension, ``cosim._stepping`` (pysrc/cosim/_stepping.c);
  with it and the FMUs' Linux x86-64 libraries built for this Python version, the wheel is
  tagged for this interpreter and platform (e.g. cp311-cp311-linux_x86_64).
"""
from __future__ import annotations

import importlib.util
import shutil
from pathlib import Path

from setuptools import Extension, setup
from setuptools.command.build_py import build_py
from setuptools.command.sdist import sdist

ROOT = Path(__file__).resolve().parent
FMUS = ROOT / "fmus"
EXAMPLES = ROOT / "examples"


def model_names() -> list[str]:
    """The FMUs build.py makes from models/ (read from the sources, nothing is imported)."""
    spec = importlib.util.spec_from_file_location("servo_fmu_build", ROOT / "build.py")
    build = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(build)
    return [build.model_class_name(script) for script in build.model_scripts()]


def require_fmus(what: str) -> None:
    """Stop the build of ``what`` (the wheel, the sdist) when build.py has not made the FMUs."""
    missing = [name for name in model_names() if not (FMUS / f"{name}.fmu").is_file()]
    if missing:
        raise SystemExit(f"setup.py: {len(missing)} FMUs missing in {FMUS} (first "
                         f"{missing[0]}.fmu): run `python build.py` before building the {what}")


class SdistWithFmus(sdist):
    def run(self):
        require_fmus("sdist")
        super().run()


class BuildPyWithFmus(build_py):
    def run(self):
        super().run()
        if getattr(self, "editable_mode", False):
            return
        require_fmus("wheel")
        examples = Path(self.build_lib) / "cosim" / "examples"
        shutil.rmtree(examples, ignore_errors=True)
        examples.mkdir(parents=True)
        for example in sorted(EXAMPLES.glob("*.csv")):
            shutil.copy2(example, examples / example.name)
        target = Path(self.build_lib) / "cosim" / "fmus"
        shutil.rmtree(target, ignore_errors=True)  # no FMU left over from an earlier build
        target.mkdir(parents=True)
        # the Python FMUs, their native twins (native/, for --flavour native) and the FMI 3.0
        # archives of those (native/fmi3/)
        for fmu in sorted(FMUS.rglob("*.fmu")):
            copy = target / fmu.relative_to(FMUS)
            copy.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(fmu, copy)


setup(cmdclass={"build_py": BuildPyWithFmus, "sdist": SdistWithFmus},
      ext_modules=[Extension("cosim._stepping", ["pysrc/cosim/_stepping.c"])])
