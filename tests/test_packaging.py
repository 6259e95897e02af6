"""The installable package (issue 13): a wheel that carries the FMUs, so that ``pip install`` of
it gives a working ``cosim`` outside the source tree; an sdist that carries the source tree.

Fresh virtual environments get the wheel or sdist itself and, instead of downloading every
dependency again, this environment's packages on their path (a .pth line: that adds the folder,
not its own .pth files, so this environment's editable servo-fmu stays out).
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
import sysconfig
import tarfile
import zipfile
from pathlib import Path

import pytest

from cosim import __version__

ROOT = Path(__file__).resolve().parents[1]


def _run(*command, cwd: Path, timeout: float = 600, **environment) -> subprocess.CompletedProcess:
    # outside the tree: no PYTHONPATH to the tree's pysrc, no COSIM_FMU_DIR
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "COSIM_FMU_DIR")}
    return subprocess.run([str(part) for part in command], cwd=cwd, capture_output=True, text=True,
                          timeout=timeout, env={**env, "MPLBACKEND": "Agg", **environment})


def fresh_venv(where: Path, *distribution) -> Path:
    """A new virtual environment at ``where`` with ``distribution`` (a wheel, an sdist, or
    ``-e`` and a source tree) installed; returns its bin folder."""
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(where)], check=True, timeout=120)
    [site] = (where / "lib").glob("python3.*/site-packages")
    (site / "servo_fmu_test_dependencies.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    install = _run(sys.executable, "-m", "pip", "--python", where / "bin" / "python", "install",
                   "--no-deps", "--quiet", *distribution, cwd=where)
    assert install.returncode == 0, install.stderr
    return where / "bin"


@pytest.fixture(scope="session")
def wheel(fmu_dir, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("dist")
    built = _run(sys.executable, "-m", "pip", "wheel", ROOT, "--no-deps", "--quiet", "-w", out, cwd=out)
    assert built.returncode == 0, built.stderr
    [wheel] = out.glob("servo_fmu-*.whl")
    return wheel


@pytest.fixture(scope="session")
def wheel_venv(wheel, tmp_path_factory) -> Path:
    return fresh_venv(tmp_path_factory.mktemp("wheel-venv") / "venv", wheel)


def test_the_wheel_carries_every_fmu_and_cosim_finds_them_anywhere(fmu_dir, wheel, wheel_venv, tmp_path):
    with zipfile.ZipFile(wheel) as archive:
        packed = {name[len("cosim/fmus/"):] for name in archive.namelist()
                  if name.startswith("cosim/fmus/") and name.endswith(".fmu")}
    # the Python FMUs, the native twins and their FMI 3.0 archives, each in its folder
    assert packed == {fmu.relative_to(fmu_dir).as_posix() for fmu in fmu_dir.rglob("*.fmu")}
    assert {"TwoMassPlant.fmu", "native/TwoMassPlant.fmu", "native/fmi3/TwoMassPlant.fmu"} <= packed
    assert wheel.name == f"servo_fmu-{__version__}-cp{sys.version_info.major}{sys.version_info.minor}-" \
                         f"cp{sys.version_info.major}{sys.version_info.minor}-{wheel.name.split('-')[-1]}"
    assert not wheel.name.endswith("-none-any.whl")  # the FMUs hold a compiled library

    path = _run(wheel_venv / "cosim", "fmu-path", "TwoMassPlant", cwd=tmp_path)  # an empty folder
    assert path.returncode == 0, path.stderr
    fmu = Path(path.stdout.strip())
    assert fmu.is_file() and fmu.parent == next(wheel_venv.parent.glob("lib/python3.*/site-packages")) / "cosim" / "fmus"
    version = _run(wheel_venv / "cosim", "--version", cwd=tmp_path)
    assert version.stdout == f"cosim (servo-fmu) {__version__}\n"
    build = _run(wheel_venv / "cosim", "build", cwd=tmp_path)  # no source tree here
    assert build.returncode == 2 and "is not a servo-fmu source tree" in build.stderr
    example = _run(wheel_venv / "cosim", "example-path", "voltage_step.csv", cwd=tmp_path)
    assert Path(example.stdout.strip()).read_text() == (ROOT / "examples" / "voltage_step.csv").read_text()


def test_export_fmus_from_the_wheel_gives_native_fmus_that_fmpy_info_lists_the_platforms_of(
        fmu_dir, wheel_venv, tmp_path):
    run = _run(wheel_venv / "cosim", "export-fmus", "out", "--flavour", "native", cwd=tmp_path)  # an empty folder
    assert run.returncode == 0, run.stderr
    copied = sorted((tmp_path / "out").glob("*.fmu"))
    assert [fmu.name for fmu in copied] == sorted(fmu.name for fmu in (fmu_dir / "native").glob("*.fmu"))
    lines = run.stdout.splitlines()
    for fmu in copied:
        info = _run(wheel_venv / "python", "-m", "fmpy", "info", fmu, cwd=tmp_path)
        [platforms] = [line.split(None, 1)[1] for line in info.stdout.splitlines() if line.strip().startswith("Platforms")]
        assert "linux64" in platforms and "c-code" in platforms
        said = [line for line in lines if line.startswith(f"out/{fmu.name}")]
        assert said and said[0].endswith(f"FMI 2.0, platforms: {platforms.replace('c-code', 'C sources')}")
    assert lines[len(copied)] == f"{len(copied)} native FMUs (FMI 2.0 co-simulation) in out"
    fmi3 = _run(wheel_venv / "cosim", "--flavour", "fmi3", "export-fmus", "out3", cwd=tmp_path)
    assert fmi3.returncode == 0 and "FMI 3.0, platforms:" in fmi3.stdout


def test_the_readme_fmu_alone_lines_work_from_the_wheel(wheel_venv, tmp_path):
    # as written, in an empty folder, with the wheel's cosim and fmpy on the PATH
    section = (ROOT / "README.md").read_text().split("### An FMU alone, from the command line", 1)[1]
    commands = [line.strip().split("   #")[0] for line in section.split("\n#", 1)[0].splitlines()
                if line.startswith("    fmpy ")]
    assert len(commands) == 2
    for command in commands:
        run = _run("bash", "-e", "-c", command, cwd=tmp_path,
                   PATH=f"{wheel_venv}{os.pathsep}{os.environ['PATH']}", DISPLAY="")
        assert run.returncode == 0, run.stderr
    assert (tmp_path / "ref.png").is_file() and (tmp_path / "step.csv").is_file()


@pytest.mark.slow
def test_cosim_run_and_fmpy_simulate_work_from_the_installed_wheel(wheel_venv, tmp_path):
    run = _run(wheel_venv / "cosim", "run", "rc", "--out", "X", cwd=tmp_path)
    assert run.returncode == 0, run.stderr
    assert json.loads((tmp_path / "X" / "metrics.json").read_text())["experiment"] == "rc"
    fmu = _run(wheel_venv / "cosim", "fmu-path", "TwoMassPlant", cwd=tmp_path).stdout.strip()
    simulated = _run(wheel_venv / "python", "-m", "fmpy", "simulate", fmu, "--output-file", "plant.csv",
                     cwd=tmp_path)
    assert simulated.returncode == 0, simulated.stderr
    assert (tmp_path / "plant.csv").read_text().startswith('"time","x1","v1","x2","v2","u_applied"\n')


@pytest.mark.slow
def test_the_sdist_carries_the_source_tree_and_installs_with_its_fmus(fmu_dir, tmp_path):
    out = tmp_path / "dist"
    # run from outside the tree: there, `python -m build` would be the project's build.py
    built = _run(sys.executable, "-m", "build", "--sdist", "--outdir", out, ROOT, cwd=tmp_path)
    assert built.returncode == 0, built.stderr
    [sdist] = out.glob("servo_fmu-*.tar.gz")
    with tarfile.open(sdist) as archive:
        names = {name.split("/", 1)[1] for name in archive.getnames() if "/" in name}
    assert {"build.py", "LICENSE", "CHANGELOG.md", "models/two_mass_plant.py", "fmi_export/__init__.py",
            "examples/voltage_step.csv", "fmus/TwoMassPlant.fmu", "setup.py"} <= names
    venv = fresh_venv(tmp_path / "venv", sdist)  # pip builds the wheel from the sdist
    path = _run(venv / "cosim", "fmu-path", "TwoMassPlant", cwd=tmp_path)
    assert path.returncode == 0 and "site-packages/cosim/fmus/TwoMassPlant.fmu" in path.stdout


@pytest.mark.slow
def test_an_editable_install_uses_the_source_tree_fmus(fmu_dir, tmp_path):
    # what the README's set-up does: setup.py copies no FMU, cosim finds the tree's fmus/
    venv = fresh_venv(tmp_path / "venv", "-e", ROOT)
    path = _run(venv / "cosim", "fmu-path", "TwoMassPlant", cwd=tmp_path)
    assert path.returncode == 0 and Path(path.stdout.strip()) == fmu_dir / "TwoMassPlant.fmu"


@pytest.mark.slow
def test_an_sdist_of_a_tree_without_the_fmus_is_not_built(tmp_path):
    # it would carry no FMUs, and no wheel could be built from it
    tree = tmp_path / "tree"
    for name in ("setup.py", "pyproject.toml", "README.md", "LICENSE", "build.py", "MANIFEST.in",
                 "models/two_mass_plant.py", "pysrc/cosim/__init__.py"):
        (tree / name).parent.mkdir(parents=True, exist_ok=True)
        (tree / name).write_bytes((ROOT / name).read_bytes())
    built = _run(sys.executable, "-m", "build", "--sdist", "--outdir", tmp_path / "dist", tree, cwd=tmp_path)
    assert built.returncode != 0 and not list((tmp_path / "dist").glob("*.tar.gz"))
    assert "run `python build.py` before building the sdist" in built.stdout + built.stderr


@pytest.mark.slow
def test_a_wheel_without_the_fmus_is_not_built(tmp_path):
    # setup.py stops the build instead of making a wheel whose cosim cannot run
    tree = tmp_path / "tree"
    for name in ("setup.py", "pyproject.toml", "README.md", "LICENSE", "build.py"):
        (tree / name).parent.mkdir(parents=True, exist_ok=True)
        (tree / name).write_bytes((ROOT / name).read_bytes())
    (tree / "models").mkdir()
    (tree / "models" / "two_mass_plant.py").write_bytes((ROOT / "models" / "two_mass_plant.py").read_bytes())
    (tree / "pysrc" / "cosim").mkdir(parents=True)
    (tree / "pysrc" / "cosim" / "__init__.py").write_bytes((ROOT / "pysrc" / "cosim" / "__init__.py").read_bytes())
    built = _run(sys.executable, "-m", "pip", "wheel", tree, "--no-deps", "--quiet", "-w", tmp_path / "dist",
                 cwd=tmp_path)
    assert built.returncode != 0 and not list((tmp_path / "dist").glob("*.whl"))
    assert "FMUs missing in" in built.stderr and "run `python build.py` before building the wheel" in built.stderr


def test_the_build_of_a_tree_never_installed_imports_no_compiled_part_of_it(fmu_dir, tmp_path):
    # `cosim build --source DIR` from a wheel runs DIR/build.py, which takes the loop FMUs'
    # Systems from DIR/pysrc/cosim: a tree never installed has no compiled cosim._stepping
    probe = ("import sys\n"
             "sys.modules['cosim._stepping'] = None  # importing it now raises ImportError\n"
             "import build\n"
             "loop_fmus = build._package()\n"
             "scripts = {build.model_class_name(s): s for s in build.model_scripts()}\n"
             "with build._package_fmus(build.FMUS):\n"
             "    sources = [loop_fmus.loop_module(loop, scripts, build.FMUS) for loop in loop_fmus.LOOPS]\n"
             "print(len(sources), all('class ' + loop.name in text for loop, text in zip(loop_fmus.LOOPS, sources)))\n")
    run = _run(sys.executable, "-c", probe, cwd=ROOT)
    assert run.returncode == 0, run.stderr
    assert run.stdout == "3 True\n"


@pytest.mark.slow
def test_cosim_build_source_from_the_installed_wheel_builds_a_fresh_tree(wheel_venv, tmp_path):
    # the README's route: a clone (here the tracked files, no FMUs, nothing installed from it)
    # built by the wheel's cosim, whose FMUs are then used through COSIM_FMU_DIR
    tree = tmp_path / "clone"
    files = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True, check=True)
    for name in files.stdout.splitlines():
        if (ROOT / name).is_file():
            (tree / name).parent.mkdir(parents=True, exist_ok=True)
            (tree / name).write_bytes((ROOT / name).read_bytes())
    built = _run(wheel_venv / "cosim", "build", "--source", tree, cwd=tmp_path, timeout=1800)
    assert built.returncode == 0, built.stderr[-3000:]
    assert f"set COSIM_FMU_DIR={tree / 'fmus'}" in built.stdout
    path = _run(wheel_venv / "cosim", "fmu-path", "ShapedPIDLoop", cwd=tmp_path, COSIM_FMU_DIR=str(tree / "fmus"))
    assert path.returncode == 0 and Path(path.stdout.strip()) == tree / "fmus" / "ShapedPIDLoop.fmu"


def test_the_documents_name_files_that_exist(fmu_dir):
    # a renamed source file leaves its old name in the prose (issue 20: fmi2_python.c, a test
    # file); patterns such as models/<model>.c or tests/test_fault_campaign_*.py are not names
    import re

    path = re.compile(r"(?<![\w/.])((?:fmi_export|tests|tools|models|bench|examples|docs|pysrc|fmus)/[\w./-]*\w)(?![<*{\w])")
    documents = [ROOT / "README.md", ROOT / "pyproject.toml", ROOT / "MANIFEST.in", *sorted((ROOT / "docs").glob("*.md"))]
    missing = [(document.name, match.group(1)) for document in documents
               for match in path.finditer(document.read_text()) if not (ROOT / match.group(1)).exists()]
    assert missing == []
