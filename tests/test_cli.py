"""The cosim command: experiments in fresh processes exit 0; bad input is refused in one line
before any work; the quick commands import nothing numerical; where the FMUs are found; plots
without a display; cosim build outside a source tree."""
from __future__ import annotations

import json
import os
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]


def cosim(*args, cwd, env_dir, **environment):
    env = {**os.environ, "COSIM_FMU_DIR": str(env_dir), "MPLBACKEND": "Agg", **environment}
    return subprocess.run([sys.executable, "-m", "cosim.cli", *args], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=300)


@pytest.mark.slow
def test_cosim_run_rc_exits_zero_in_ten_fresh_processes(fmu_dir, tmp_path):
    def one(i):
        return cosim("run", "rc", "--out", str(tmp_path / f"run{i}"), cwd=tmp_path, env_dir=fmu_dir)

    with ThreadPoolExecutor(max_workers=2) as pool:
        runs = list(pool.map(one, range(10)))
    statuses = [run.returncode for run in runs]
    assert statuses == [0] * 10, [run.stderr[-2000:] for run in runs if run.returncode]
    first = json.loads((tmp_path / "run0" / "metrics.json").read_text())
    assert first["experiment"] == "rc"
    assert {"metric", "unit", "paper", "ours", "verdict", "note"} <= set(first["rows"][0])


def test_swapping_the_controller_from_the_command_line(fmu_dir, tmp_path):
    # the default run's one fresh `cosim run` process (the ten above are in the slow group)
    run = cosim("run", "rc", "--controller", "lq", "--out", str(tmp_path), cwd=tmp_path, env_dir=fmu_dir)
    assert run.returncode == 0, run.stderr
    rows = {r["metric"]: r for r in json.loads((tmp_path / "metrics.json").read_text())["rows"]}
    assert "lq.rms_error.period10" in rows
    assert (tmp_path / "lq_tracking.png").stat().st_size > 10_000


@pytest.mark.parametrize("args, message", [
    (("run", "nosuch"), "cosim run: unknown experiment 'nosuch'; choose one of: rc, pid, ccc, all"),
    (("run", "rc", "--controller", "pi"), "unknown controller 'pi'; choose one of: rc, pd, lq"),
    (("run", "pid", "--controller", "lq"), "--controller swaps the controller of the rc loop"),
    (("run", "rc", "--out", ""), "cosim run: --out '' is empty; allowed: the path of a folder"),
    (("run", "rc", "--out", "/proc/x"), "cosim run: --out /proc/x: cannot write there"),
    (("run", "rc", "--out", "/dev/null"), "cosim run: --out /dev/null: exists and is not a folder"),
    (("sweep", "rc", "--samples", "99999999999999999999"),
     "argument --samples: 99999999999999999999 is out of range; allowed: an integer 1 ... 100000"),
    (("sweep", "rc", "--samples", "3", "--grid", "2"), "give --samples (Monte Carlo) or --grid"),
    (("sweep", "rc", "--grid", "11"), "allowed: at most 100000 samples (levels <= 10)"),
    (("sweep", "rc", "--seed", "x"), "argument --seed: 'x' is not an integer"),
    (("sweep", "rc", "--spread", "plant.m1=nan"), "spread of plant.m1 = nan; allowed: a number in (0, 10]"),
    (("sweep", "rc", "--spread", "plant.m1=0.1", "--spread", "plant.m1=0.2"), "plant.m1' is given twice"),
    (("sweep", "rc", "--scheduler", "host-without-port"), "is not a dask scheduler address"),
    (("sweep", "rc", "--scheduler", "tcp://h:1", "--workers", "1"), "--workers sets the size"),
    (("sweep", "rc", "--out", "/dev/null"), "cosim sweep: --out /dev/null: exists and is not a folder"),
    (("sweep", "nope"), "argument experiment: invalid choice: 'nope'"),
    (("export-ssp", "ccc-square", "x.ssp"), "unknown loop 'ccc-square'; choose one of: rc, pd, lq, pid"),
    (("export-ssp", "rc", "x.zip"), "the archive x.zip must end in .ssp"),
    (("export-ssp", "rc", "/proc/x.ssp"), "the folder of the archive /proc: cannot write there"),
    (("fmu-path", "Nope"), "cosim fmu-path: unknown FMU 'Nope'; choose one of: ContourLoop"),
    (("plot", "missing.csv", "x.png"), "cosim plot: the CSV file 'missing.csv' is not a file"),
    (("run", "rc", "--out", "x" * 300), "cosim run: --out xxx"),  # a name too long to stat
    (("sweep", "rc", "--out", "x" * 300), "cannot write there (File name too long)"),
    (("export-ssp", "rc", "x" * 300 + ".ssp"), "cosim export-ssp: the archive xxx"),
    (("plot", "x" * 300 + ".csv", "x.png"), "cosim plot: the CSV file xxx"),
    (("build", "--source", ""), "cosim build: --source '' is empty"),
    (("run",), "the following arguments are required: experiment"),
    (("run", "rc", "--bogus"), "unrecognized arguments: --bogus"),
])
def test_bad_input_is_refused_in_one_line_before_any_work(fmu_dir, tmp_path, args, message):
    run = cosim(*args, cwd=tmp_path, env_dir=fmu_dir)
    assert run.returncode == 2, run.stderr
    assert message in run.stderr
    assert run.stderr.count("\n") == 1 and "Traceback" not in run.stderr, run.stderr
    assert run.stdout == "" and list(tmp_path.iterdir()) == []  # nothing was written


HEAVY_MODULES = ("numpy", "scipy", "control", "matplotlib", "fmpy", "dask", "distributed", "lxml", "tqdm")


def test_quick_commands_import_nothing_numerical(tmp_path):
    # what makes them fast (bench/bench_startup.py measures the times): python-control,
    # scipy.signal and matplotlib took 15 to 38 s to import on a loaded machine
    probe = (f"import contextlib, io, json, sys\n"
             f"from cosim.cli import main\n"
             f"loaded = {{}}\n"
             f"for args in {[['--help'], ['--version'], ['list'], ['run', 'nosuch'], ['sweep', 'rc', '--samples', '0'], ['export-ssp', 'nope', 'x.ssp'], ['sweep', '--help']]!r}:\n"
             f"    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):\n"
             f"        try:\n"
             f"            main(args)\n"
             f"        except SystemExit:\n"
             f"            pass\n"
             f"    loaded[' '.join(args)] = sorted({{m.split('.')[0] for m in sys.modules}} & set({HEAVY_MODULES!r}))\n"
             f"print(json.dumps(loaded))\n")
    run = subprocess.run([sys.executable, "-c", probe], cwd=tmp_path, capture_output=True, text=True,
                         timeout=60)
    assert run.returncode == 0, run.stderr
    assert json.loads(run.stdout) == {command: [] for command in json.loads(run.stdout)}
    assert len(json.loads(run.stdout)) == 7


def test_version_is_the_package_version(tmp_path, fmu_dir):
    from cosim import __version__

    run = cosim("--version", cwd=tmp_path, env_dir=fmu_dir)
    assert run.returncode == 0 and run.stdout == f"cosim (servo-fmu) {__version__}\n"


def test_the_listed_names_are_the_ones_that_run():
    import importlib

    from cosim.cli import EXPERIMENTS, LOOPS, RC_CONTROLLERS, loop_systems
    from cosim.loops import TWO_MASS_CONTROLLERS

    assert tuple(loop_systems()) == LOOPS
    assert tuple(TWO_MASS_CONTROLLERS) == RC_CONTROLLERS
    assert all(callable(importlib.import_module(f"cosim.experiments.{name}").run) for name in EXPERIMENTS)


def test_every_listed_loop_exports_an_archive_that_runs_as_the_loop_itself(fmu_dir, tmp_path):
    from cosim.cli import loop_stop_time, loop_systems
    from cosim.master import simulate
    from cosim.ssp import load_ssp

    listed = cosim("list", cwd=tmp_path, env_dir=fmu_dir).stdout
    assert f"loops for export-ssp: {', '.join(loop_systems())}" in listed
    for name in ("lq", "pid", "ccc-circle"):
        run = cosim("export-ssp", name, str(tmp_path / f"{name}.ssp"), cwd=tmp_path, env_dir=fmu_dir)
        assert run.returncode == 0, run.stderr
        archived = load_ssp(tmp_path / f"{name}.ssp", cache_dir=tmp_path / "cache")
        assert archived.stop_time == loop_stop_time(name)
        loaded = simulate(archived, 0.2)
        original = simulate(loop_systems()[name](), 0.2)
        assert loaded.names == original.names
        if name == "pid":  # exported in the PID's declared units: e in mm, the rest to rounding
            scale = np.array([1000.0 if n == "ctrl.e" else 1.0 for n in original.names])
            np.testing.assert_allclose(loaded.values, original.values * scale, rtol=1e-12, atol=1e-18)
        else:
            assert (loaded.values == original.values).all()


# --- where the FMUs are -----------------------------------------------------------------------

def test_the_fmu_folder_is_the_variable_then_the_package_then_the_source_tree(tmp_path, monkeypatch):
    from cosim import fmu_folder

    package = tmp_path / "site-packages" / "cosim" / "fmus"
    package.mkdir(parents=True)
    monkeypatch.setattr(fmu_folder, "PACKAGE_FMUS", package)
    monkeypatch.delenv("COSIM_FMU_DIR", raising=False)
    assert fmu_folder.source_tree() == ROOT
    assert fmu_folder.fmu_dir() == ROOT / "fmus"  # the package carries none: the source tree's
    (package / "TwoMassPlant.fmu").write_bytes(b"")
    assert fmu_folder.fmu_dir() == package and fmu_folder.available_fmus() == ["TwoMassPlant"]
    mine = tmp_path / "mine"
    monkeypatch.setenv("COSIM_FMU_DIR", str(mine))
    assert fmu_folder.fmu("TwoMassPlant") == mine / "TwoMassPlant.fmu"
    assert fmu_folder.missing_fmus_message() == (
        f"no FMUs in {mine} (COSIM_FMU_DIR); build them there or unset COSIM_FMU_DIR to use the "
        f"package's own")
    monkeypatch.setenv("COSIM_FMU_DIR", " ")
    with pytest.raises(fmu_folder.FmuFolderError, match="COSIM_FMU_DIR is set but empty"):
        fmu_folder.fmu_dir()


def test_an_installation_without_fmus_says_so(tmp_path, monkeypatch):
    from cosim import fmu_folder

    monkeypatch.setattr(fmu_folder, "PACKAGE_FMUS", tmp_path / "cosim" / "fmus")
    monkeypatch.setattr(fmu_folder, "_SOURCE_ROOT", tmp_path)  # a site-packages, not a tree
    monkeypatch.delenv("COSIM_FMU_DIR", raising=False)
    assert fmu_folder.source_tree() is None
    assert fmu_folder.missing_fmus_message().startswith(
        f"this installation of cosim carries no FMUs ({tmp_path / 'cosim' / 'fmus'} is empty)")


def test_fmu_path_gives_a_file_fmpy_simulates(fmu_dir, tmp_path):
    run = cosim("fmu-path", "TwoMassPlant", cwd=tmp_path, env_dir=fmu_dir)
    assert run.returncode == 0 and Path(run.stdout.strip()) == fmu_dir / "TwoMassPlant.fmu"
    folder = cosim("fmu-path", cwd=tmp_path, env_dir=fmu_dir)
    assert Path(folder.stdout.strip()) == fmu_dir


# --- the README's command lines, without a display --------------------------------------------

def test_the_readme_fmu_alone_lines_write_a_csv_and_a_png(fmu_dir, tmp_path):
    # README, "An FMU alone": fmpy simulate ... --output-file, then cosim plot
    csv, png = tmp_path / "step.csv", tmp_path / "step.png"
    fmpy = subprocess.run([sys.executable, "-m", "fmpy", "simulate", str(fmu_dir / "TwoMassPlant.fmu"),
                           "--input-file", str(ROOT / "examples" / "voltage_step.csv"),
                           "--output-interval", "0.1", "--output-file", str(csv)],
                          capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert fmpy.returncode == 0, fmpy.stderr
    lines = csv.read_text().splitlines()
    assert lines[0] == '"time","x1","v1","x2","v2","u_applied"'
    # the rows the README quotes, to 1e-12: the last digits follow the CPU's BLAS kernels (scipy's
    # expm), and an AMD EPYC prints v1 = 0.085301532883069 where the README shows ...06902
    quoted = [[0.0] * 6, [0.1] + [0.0] * 5,
              [0.2, 0.0049056212662632395, 0.08530153288306902, 0.0003207605618513043, 0.011572052015314221, 0.5]]
    rows = [[float(x) for x in line.split(",")] for line in lines[1:4]]
    np.testing.assert_allclose(rows, quoted, rtol=1e-12, atol=0)
    plot = cosim("plot", str(csv), str(png), "--variables", "x1", "x2", cwd=tmp_path, env_dir=fmu_dir,
                 DISPLAY="")
    assert plot.returncode == 0, plot.stderr
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10_000


def test_plot_refuses_a_csv_it_cannot_plot(fmu_dir, tmp_path):
    bad = tmp_path / "bad.csv"
    bad.write_text('"time","x1"\n0.0,0.0\n0.1,oops\n')
    run = cosim("plot", str(bad), str(tmp_path / "bad.png"), cwd=tmp_path, env_dir=fmu_dir)
    assert run.returncode == 2 and run.stderr == f"cosim plot: {bad}, line 3, column x1: 'oops' is not a number\n"
    assert not (tmp_path / "bad.png").exists()


# --- cosim build ------------------------------------------------------------------------------

def test_build_outside_a_source_tree_says_what_it_needs(fmu_dir, tmp_path):
    run = cosim("build", "--source", str(tmp_path), cwd=tmp_path, env_dir=fmu_dir)
    assert run.returncode == 2 and run.stderr.count("\n") == 1
    assert f"cosim build: {tmp_path} is not a servo-fmu source tree (no build.py and models/)" in run.stderr
    assert "pythonfmu and a C compiler" in run.stderr


def test_build_in_the_source_tree_runs_its_build_py(fmu_dir, tmp_path):
    # the fixture built the single FMUs; the tree's build.py (which also makes the loop FMUs)
    # runs in a fresh process and reports the folder
    run = cosim("build", cwd=tmp_path, env_dir=fmu_dir)
    assert run.returncode == 0, run.stderr
    assert run.stdout.splitlines()[-1].endswith("FMUs up to date in fmus/")
