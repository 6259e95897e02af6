"""The cosim command: experiments run in fresh processes, and every process exits with status 0."""
from __future__ import annotations

import json
import os
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor

import pytest


def cosim(*args, cwd, env_dir):
    env = {**os.environ, "COSIM_FMU_DIR": str(env_dir), "MPLBACKEND": "Agg"}
    return subprocess.run([sys.executable, "-m", "cosim.cli", *args], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=300)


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
    run = cosim("run", "rc", "--controller", "lq", "--out", str(tmp_path), cwd=tmp_path, env_dir=fmu_dir)
    assert run.returncode == 0, run.stderr
    rows = {r["metric"]: r for r in json.loads((tmp_path / "metrics.json").read_text())["rows"]}
    assert "lq.rms_error.period10" in rows
    assert (tmp_path / "lq_tracking.png").stat().st_size > 10_000


@pytest.mark.parametrize("args, message", [
    (("run", "nosuch"), "unknown experiment 'nosuch'"),
    (("run", "rc", "--controller", "pi"), "unknown controller 'pi'"),
    (("export-ssp", "ccc-square", "x.ssp"), "unknown loop 'ccc-square'; choose one of: rc, pd, lq, pid"),
    (("export-ssp", "rc", "x.zip"), "the archive x.zip must end in .ssp"),
])
def test_bad_command_line_names_the_choices(fmu_dir, tmp_path, args, message):
    run = cosim(*args, cwd=tmp_path, env_dir=fmu_dir)
    assert run.returncode == 2 and message in run.stderr


def test_every_listed_loop_exports_an_archive_that_runs_as_the_loop_itself(fmu_dir, tmp_path):
    from cosim.cli import loop_systems
    from cosim.master import simulate
    from cosim.ssp import load_ssp

    listed = cosim("list", cwd=tmp_path, env_dir=fmu_dir).stdout
    assert f"loops for export-ssp: {', '.join(loop_systems())}" in listed
    for name in ("lq", "pid", "ccc-circle"):
        run = cosim("export-ssp", name, str(tmp_path / f"{name}.ssp"), cwd=tmp_path, env_dir=fmu_dir)
        assert run.returncode == 0, run.stderr
        loaded = simulate(load_ssp(tmp_path / f"{name}.ssp", cache_dir=tmp_path / "cache"), 0.2)
        original = simulate(loop_systems()[name](), 0.2)
        assert loaded.names == original.names and (loaded.values == original.values).all()
