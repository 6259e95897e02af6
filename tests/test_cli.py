"""The cosim command: experiments in fresh processes exit 0; bad input is refused in one line
before any work; the quick commands import nothing numerical; where the FMUs are found; plots
without a display; cosim build outside a source tree."""
from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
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
    (("run", "rc", "--set", "plant.m1=-1"),
     "cosim run: --set plant.m1: -1 kg is out of the declared range; allowed: in [0, inf] kg"),
    (("run", "rc", "--set", "plant.m1=0"),  # the FMU's own check: a mass must be > 0
     "TwoMassPlant.fmu refuses it: plant: fmi2SetReal(m1 = 0.0) returned Error"),
    (("run", "rc", "--set", "plant.m1=x"), "--set plant.m1: 'x' is not a number; allowed: a number in [0, inf] kg"),
    (("run", "rc", "--set", "ctrl.N=2.5"), "'2.5' is not an integer; allowed: an integer in [1, 10000000]"),
    (("run", "rc", "--set", "plant.mass=1"), "plant (TwoMassPlant) has no parameter 'mass'; its parameters: M, c1"),
    (("run", "ccc", "--set", "plant.m1=1"), "no component 'plant' in this run's loops; components: ref, ctrl, ctrl_x"),
    (("run", "rc", "--controller", "lq", "--set", "ctrl.c2=1"), "ctrl (LQController) has no parameter 'c2'"),
    (("run", "rc", "--set", "m1=3"), "--set 'm1=3' is not COMPONENT.PARAMETER=VALUE"),
    (("run", "rc", "--set", "plant.m1=3", "--set", "plant.m1=4"), "--set plant.m1 is given twice"),
    (("run", "all", "--jobs", "0"), "argument --jobs: 0 is out of range; allowed: an integer 1 ... 64"),
    (("run", "rc", "--flavour", "fmi3"), "cosim run: --flavour fmi3: the FMI 3.0 FMUs are for other tools"),
    (("show", "ccc-square"), "cosim show: unknown loop 'ccc-square'; choose one of: rc, pd, lq, pid"),
    (("export-fmus", "/dev/null"), "cosim export-fmus: DIR /dev/null: exists and is not a folder"),
    (("example-path", "nope.csv"), "unknown example 'nope.csv'; choose one of: voltage_step.csv"),
    (("plot", "x.csv", "x.png", "--fmu", "missing.fmu"), "cosim plot: the CSV file 'x.csv' is not a file"),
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
    assert f"cosim export-ssp NAME FILE): {', '.join(loop_systems())}\n" in listed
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

README = ROOT / "README.md"


def _readme_section(title: str) -> str:
    text = README.read_text()
    return text.split(title, 1)[1].split("\n#", 1)[0]


def _readme_commands(section: str) -> list[str]:
    """The command lines of a README section: its indented lines that call fmpy or cosim,
    without their trailing comments."""
    return [line.strip().split("   #")[0].strip() for line in section.splitlines()
            if line.startswith("    ") and line.split()[0] in ("fmpy", "cosim")]


def _bash(command: str, cwd: Path, fmu_dir: Path) -> subprocess.CompletedProcess:
    # as a user types it: fmpy and cosim from this environment's bin folder, no display
    env = {**os.environ, "COSIM_FMU_DIR": str(fmu_dir), "MPLBACKEND": "Agg", "DISPLAY": "",
           "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}"}
    return subprocess.run(["bash", "-e", "-c", command], cwd=cwd, env=env, capture_output=True, text=True,
                          timeout=300)


#: how far the README's sample output may be from a run: it shows 6 significant digits, and
#: fmpy's last digits depend on the machine's CPU and linear algebra
README_SAMPLE_RTOL = 1e-5


def test_the_readme_fmu_alone_lines_print_what_it_shows(fmu_dir, tmp_path):
    # README, "An FMU alone": the two command lines as written, then the sample they print
    section = _readme_section("### An FMU alone, from the command line")
    commands = _readme_commands(section)
    assert len(commands) == 2 and all("cosim fmu-path" in c for c in commands)
    plotted = _bash(commands[0], tmp_path, fmu_dir)
    assert plotted.returncode == 0, plotted.stderr
    assert (tmp_path / "ref.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    stepped = _bash(commands[1], tmp_path, fmu_dir)
    assert stepped.returncode == 0, stepped.stderr
    printed = stepped.stdout.splitlines()
    sample = [line.strip() for line in section.splitlines() if line.startswith('    "time"') or
              (line.startswith("    0.") and "," in line)]
    assert len(sample) == 4 and printed[0] == sample[0]  # the header, exactly
    ours = np.array([[float(x) for x in line.split(",")] for line in printed[1:]])
    shown = np.array([[float(x) for x in line.split(",")] for line in sample[1:]])
    np.testing.assert_allclose(ours, shown, rtol=README_SAMPLE_RTOL, atol=0)
    words = " ".join(section.split())
    assert "rounded here to 6" in words and "depend on the machine" in words


def test_cosim_plot_titles_with_the_model_and_labels_units(fmu_dir, tmp_path):
    from cosim.csvplot import csv_figure

    run = subprocess.run([sys.executable, "-m", "fmpy", "simulate", str(fmu_dir / "TwoMassPlant.fmu"),
                          "--output-file", str(tmp_path / "plant.csv")], capture_output=True, text=True,
                         timeout=120, cwd=tmp_path)
    assert run.returncode == 0, run.stderr
    found, note = csv_figure(tmp_path / "plant.csv")  # the package's FMU whose outputs these are
    assert note == "units from TwoMassPlant.fmu, whose outputs these are"
    assert [axis.get_ylabel() for axis in found.axes] == ["x1 [m]", "v1 [m/s]", "x2 [m]", "v2 [m/s]",
                                                         "u_applied [V]"]
    assert found._suptitle.get_text().startswith("TwoMassPlant: Two-mass-spring plant")
    given, note = csv_figure(tmp_path / "plant.csv", ["x1"], fmu_dir / "TwoMassPlant.fmu")
    assert note == "" and [axis.get_ylabel() for axis in given.axes] == ["x1 [m]"]
    unknown = tmp_path / "mine.csv"
    unknown.write_text('"time","a"\n0,1\n1,2\n')
    mine, note = csv_figure(unknown)
    assert note.startswith("no units: the columns are not the outputs") and mine.axes[0].get_ylabel() == "a"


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


# --- options, show, --set ---------------------------------------------------------------------

def test_global_options_work_before_or_after_the_command(fmu_dir, tmp_path):
    before = cosim("--flavour", "native", "fmu-path", "TwoMassPlant", cwd=tmp_path, env_dir=fmu_dir)
    after = cosim("fmu-path", "--flavour", "native", "TwoMassPlant", cwd=tmp_path, env_dir=fmu_dir)
    assert before.returncode == after.returncode == 0, after.stderr
    assert Path(before.stdout.strip()) == Path(after.stdout.strip()) == fmu_dir / "native" / "TwoMassPlant.fmu"
    fmi3 = cosim("fmu-path", "TwoMassPlant", "--flavour", "fmi3", cwd=tmp_path, env_dir=fmu_dir)
    assert Path(fmi3.stdout.strip()) == fmu_dir / "native" / "fmi3" / "TwoMassPlant.fmu"
    shown = cosim("show", "lq", "--flavour", "native", cwd=tmp_path, env_dir=fmu_dir)
    assert f"FMUs: native flavour, in {fmu_dir / 'native'}" in shown.stdout


def test_show_prints_the_wiring_a_tool_needs(fmu_dir, tmp_path):
    from cosim.cli import loop_systems

    rc = cosim("show", "rc", cwd=tmp_path, env_dir=fmu_dir)
    assert rc.returncode == 0, rc.stderr
    lines = rc.stdout.splitlines()
    assert "  plant.x1 -> ctrl.y  m" in lines and "  ctrl.u -> plant.u   V" in lines
    assert "  plant  TwoMassPlant.fmu  (all parameters at their start values)" in lines
    for name in ("lq", "pid", "ccc-circle", "uncoupled-corner"):
        shown = cosim("show", name, cwd=tmp_path, env_dir=fmu_dir)
        assert shown.returncode == 0, shown.stderr
        connections = [line.split()[:3] for line in shown.stdout.split("connections", 1)[1].splitlines()[1:]]
        assert sorted((src, dst) for src, _, dst in connections) == sorted(loop_systems()[name]().connections)
    pid = cosim("show", "pid", cwd=tmp_path, env_dir=fmu_dir).stdout
    # every digit of a designed gain, its unit and start value; what the master passes unconverted
    assert f"    Kd = {loop_systems()['pid']().components['ctrl'].parameters['Kd']!r} V.s/mm (start value 0.1)" in pid
    assert "  plant.x1 -> ctrl.y     m -> mm, passed unchanged (no unit conversion)" in pid
    listed = cosim("list", cwd=tmp_path, env_dir=fmu_dir).stdout
    assert "cosim show NAME" in listed


def test_set_changes_the_co_simulations_and_the_report_records_it(fmu_dir, tmp_path):
    from cosim import metrics
    from cosim.experiments import rc
    from cosim.loops import two_mass_loop
    from cosim.master import simulate

    run = cosim("run", "rc", "--controller", "lq", "--set", "plant.m1=3", "--out", str(tmp_path / "o"),
                cwd=tmp_path, env_dir=fmu_dir)
    assert run.returncode == 0, run.stderr
    report = json.loads((tmp_path / "o" / "metrics.json").read_text())
    rows = {row["metric"]: row for row in report["rows"]}

    def period10_rms(m1):  # the same loop, run here, with plant.m1 = m1
        result = simulate(two_mass_loop("lq", plant={"m1": m1}), rc.PERIODS * rc.PERIOD_S)
        return metrics.per_period((result["ref.r"] - result["plant.x1"])[:-1], rc.SAMPLES)[0][-1]

    assert rows["lq.rms_error.period10"]["ours"] == pytest.approx(period10_rms(3.0), rel=1e-12)
    assert abs(period10_rms(3.0) - period10_rms(2.5)) > 1e-3 * period10_rms(2.5)  # the change shows
    [recorded] = report["run"]["rows"]
    assert (recorded["metric"], recorded["unit"], recorded["ours"]) == ("run.set.plant.m1", "kg", 3.0)
    assert recorded["note"].startswith("--set: in 2 of this run's 2 co-simulations, in place of the start value 2.5")
    assert "`run.set.plant.m1`: 3 kg (--set: in 2 of" in (tmp_path / "o" / "report.md").read_text()


def test_the_components_set_checks_are_the_ones_the_experiments_simulate(fmu_dir):
    from cosim.cli import loop_systems
    from cosim.run import EXPERIMENT_COMPONENTS

    seen: dict[str, dict[str, set]] = {}
    for name, build in loop_systems().items():
        experiment = "rc" if name in ("rc", "pd", "lq") else "pid" if name == "pid" else "ccc"
        for component, spec in build().components.items():
            seen.setdefault(experiment, {}).setdefault(component, set()).add(Path(spec.fmu).stem)
    assert {e: {c: set(f) for c, f in components.items()} for e, components in EXPERIMENT_COMPONENTS.items()} == seen


# --- output folders ---------------------------------------------------------------------------

def test_a_folder_another_run_holds_is_refused_in_one_line(fmu_dir, tmp_path):
    from cosim.arguments import claim_folder

    held = claim_folder(tmp_path)  # as a cosim run writing there holds it
    try:
        run = cosim("run", "rc", "--controller", "lq", "--out", str(tmp_path), cwd=tmp_path, env_dir=fmu_dir)
    finally:
        held.close()
    assert run.returncode == 2 and run.stderr == (
        f"cosim run: --out {tmp_path} is in use by another cosim run (process {os.getpid()}); wait for it "
        f"to finish or choose another folder\n")
    assert not (tmp_path / "metrics.json").exists()


def test_an_output_that_cannot_be_written_is_refused_before_the_work(fmu_dir, tmp_path):
    (tmp_path / "o" / "metrics.json").mkdir(parents=True)
    run = cosim("run", "rc", "--out", str(tmp_path / "o"), cwd=tmp_path, env_dir=fmu_dir)
    assert run.returncode == 2 and run.stderr == (
        f"cosim run: --out {tmp_path / 'o'}: metrics.json is a folder where the run writes a file of that "
        f"name; remove it or choose another folder\n")
    assert [p.name for p in (tmp_path / "o").iterdir()] == ["metrics.json"]


def test_a_write_that_fails_during_the_run_is_one_line_naming_the_file(fmu_dir, tmp_path):
    import resource

    def small_files():  # a file size limit: the first trajectory CSV (about 3 MB) cannot be written
        resource.setrlimit(resource.RLIMIT_FSIZE, (2**20, 2**20))

    run = subprocess.run([sys.executable, "-m", "cosim.cli", "run", "rc", "--controller", "lq", "--out", "o"],
                         cwd=tmp_path, env={**os.environ, "COSIM_FMU_DIR": str(fmu_dir), "MPLBACKEND": "Agg"},
                         capture_output=True, text=True, timeout=300, preexec_fn=small_files)
    assert run.returncode == 1 and run.stderr == "cosim run: cannot write o/lq.nominal.csv: File too large\n"


# --- Ctrl-C and SIGTERM -----------------------------------------------------------------------

@pytest.mark.parametrize("flavour, experiment, how", [
    ("python", "rc", "ctrl-c"), ("native", "rc", "ctrl-c"), ("python", "all", "ctrl-c"),
    ("native", "all", "sigint"), ("python", "all", "sigterm")])
def test_stopping_cosim_run_is_one_line_and_the_shell_status(fmu_dir, tmp_path, flavour, experiment, how):
    # Ctrl-C reaches the whole process group (here its own session), a SIGINT or SIGTERM from
    # kill only cosim itself; every way, the run unwinds, frees its FMUs and says so in one line
    temporary = tmp_path / "tmp"
    temporary.mkdir()
    process = subprocess.Popen([sys.executable, "-m", "cosim.cli", "--flavour", flavour, "run", experiment,
                                "--out", str(tmp_path / "o")], cwd=tmp_path, start_new_session=True,
                               env={**os.environ, "COSIM_FMU_DIR": str(fmu_dir), "MPLBACKEND": "Agg",
                                    "TMPDIR": str(temporary)},
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    # its first trajectory is written: well inside the run, with seconds of work ahead
    while not list((tmp_path / "o").glob("**/*.csv")) and process.poll() is None:
        time.sleep(0.05)
    assert process.poll() is None, process.communicate()
    {"ctrl-c": lambda: os.killpg(process.pid, signal.SIGINT), "sigint": lambda: process.send_signal(signal.SIGINT),
     "sigterm": process.terminate}[how]()
    out, err = process.communicate(timeout=300)
    assert process.returncode == (143 if how == "sigterm" else 130), err
    word = "terminated" if how == "sigterm" else "interrupted"
    assert err.count("\n") == 1 and err.startswith(f"cosim run: {word}; finished: none; not finished: "), err
    assert list(temporary.iterdir()) == []  # every unpacked FMU removed


@pytest.mark.slow
def test_run_all_in_parallel_processes_gives_the_reports_of_one_process(fmu_dir, tmp_path):
    # the parallel run also checks a --set of a start value no experiment changes (x1_start = 0),
    # so its probe of the FMU runs before the experiments' processes start, and nothing of the
    # paper's may change
    runs = {jobs: cosim("--flavour", "native", "run", "all", "--jobs", jobs, "--timing", "--out", str(tmp_path / jobs),
                        *extra, cwd=tmp_path, env_dir=fmu_dir)
            for jobs, extra in (("1", ()), ("2", ("--set", "plant.x1_start=0")))}
    for jobs, run in runs.items():
        assert run.returncode == 0, run.stderr
        headings = [line for line in run.stdout.splitlines() if line.startswith("== ")]
        assert headings == ["== rc ==", "== pid ==", "== ccc =="]
        assert re.search(r"^experiments: rc [0-9.]+ s, pid [0-9.]+ s, ccc [0-9.]+ s ", run.stdout, re.M)
        assert re.search(rf"^[0-9]+ co-simulations took [0-9.]+ s .* in {jobs} process", run.stdout, re.M)
    for name in ("rc", "pid", "ccc"):
        one, parallel = (json.loads((tmp_path / jobs / name / "metrics.json").read_text()) for jobs in ("1", "2"))
        assert one["rows"] == parallel["rows"] and one["summary"] == parallel["summary"]
        added = ["run.set.plant.x1_start"] if name in ("rc", "pid") else []
        assert [r["metric"] for r in one["run"]["rows"]] + added == [r["metric"] for r in parallel["run"]["rows"]]
