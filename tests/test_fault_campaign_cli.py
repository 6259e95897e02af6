"""Fault campaign (issue 11): hypothesis draws bad command lines and bad sweep results files.

Each probe is a valid command with one fault put in, run as a fresh ``cosim`` process with a
timeout, so that a crash, a traceback or a hang fails the test. Every probe must be refused
before any work: exit status 2, exactly one line on stderr naming what is wrong, nothing on
stdout, nothing written (a results file stays byte for byte as it was).

The default run is a bounded, fixed set of 30 examples per test (about 10 s idle);
``FAULT_CAMPAIGN=full`` runs a long random campaign (400 per test, about 4 minutes).
"""
from __future__ import annotations

import json
import math
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from cosim import sweep
from cosim.cli import EXPERIMENTS, LOOPS, RC_CONTROLLERS
from cosim.run import EXPERIMENT_COMPONENTS
from cosim.fmu_folder import available_examples
from cosim.run_settings import SETTING_PATTERN
from cosim.sweep import MAX_SAMPLES, MAX_SEED, SweepPlan, default_workers

FULL = os.environ.get("FAULT_CAMPAIGN") == "full"
EXAMPLES = available_examples()
PROBE_TIMEOUT_S = 60  # a refusal takes a fraction of a second; more is a hang
CAMPAIGN = settings(max_examples=400 if FULL else 30, derandomize=not FULL, deadline=None,
                    database=None, suppress_health_check=[HealthCheck.function_scoped_fixture,
                                                          HealthCheck.too_slow])


def probe(args: list[str], cwd: Path, fmus: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "COSIM_FMU_DIR": str(fmus), "MPLBACKEND": "Agg"}
    return subprocess.run([sys.executable, "-m", "cosim.cli", *args], cwd=cwd, env=env,
                          capture_output=True, timeout=PROBE_TIMEOUT_S)


def assert_refused(run: subprocess.CompletedProcess, names: str) -> str:
    """The probe was refused in one line that contains ``names``; returns the line."""
    stderr = run.stderr.decode(errors="backslashreplace")
    assert b"Traceback" not in run.stderr, stderr
    assert run.returncode == 2, (run.returncode, stderr)
    assert stderr.endswith("\n") and stderr.count("\n") == 1, stderr
    assert run.stdout == b"", run.stdout
    assert names in stderr, (names, stderr)
    return stderr


# --- command lines ----------------------------------------------------------------------------

# any text an argv can carry (no NUL, no lone surrogate); a leading "-" would read as an option
words = st.text(st.characters(blacklist_categories=("Cs",), blacklist_characters="\x00"),
                max_size=30)
positional_words = words.filter(lambda text: not text.startswith("-"))


def not_an_integer_in(low: int, high: int):
    huge = st.integers().filter(lambda n: not low <= n <= high).map(str)
    return st.one_of(huge, words.filter(lambda text: not re.fullmatch(r"\s*[+-]?[0-9]+\s*", text)
                                        or not low <= int(text) <= high))


def bad_folders(tmp: Path):
    """Folder arguments that cannot be written into, by construction."""
    a_file = tmp / "a_file"
    return st.sampled_from(["", " ", "/dev/null", "/proc/x", "/proc/x/y", "/sys/x",
                            str(a_file), str(a_file / "below"), "x" * 300])


def not_an_address(text: str) -> bool:
    try:
        sweep.scheduler_address(text)
    except sweep.SweepInputError:
        return True
    return False


def sweep_faults(tmp: Path):
    """(argv, what the refusal must name) for ``cosim sweep`` with one fault."""
    out = str(tmp / "out")
    base = ["sweep", "rc", "--samples", "2", "--out", out, "--no-progress"]

    def option(name, values, names=None):
        return values.map(lambda value: ([*base, name, value], names or name))

    return st.one_of(
        option("--samples", not_an_integer_in(1, MAX_SAMPLES)),
        option("--seed", not_an_integer_in(0, MAX_SEED)),
        option("--workers", not_an_integer_in(1, default_workers())),
        st.integers(2, 12).map(lambda levels: (["sweep", "rc", "--grid", str(levels), "--samples", "2",
                                                "--out", out], "not both")),
        st.integers(11, 10**6).map(lambda levels: (["sweep", "rc", "--grid", str(levels), "--out", out],
                                                   "--grid" if levels > MAX_SAMPLES else "samples")),
        option("--spread", positional_words.filter(lambda text: "=" not in text), "NAME=FRACTION"),
        option("--spread", st.tuples(positional_words.filter(lambda n: n and "=" not in n and n.strip()
                                                  not in {p.name for p in sweep.RC.parameters}),
                                     st.floats(0.01, 1)).map(lambda nv: f"{nv[0]}={nv[1]}"), "spread"),
        option("--spread", st.one_of(st.floats().filter(lambda v: not 0 < v <= sweep.MAX_SPREAD),
                                     st.sampled_from(["nan", "inf", "-inf", "1e999", "0", "x"]))
               .map(lambda value: f"plant.m1={value}"), "spread"),
        option("--scheduler", words.filter(not_an_address), "--scheduler"),
        positional_words.filter(lambda name: name not in EXPERIMENTS)
        .map(lambda name: (["sweep", name, "--out", out], "experiment")),
        bad_folders(tmp).map(lambda folder: (["sweep", "rc", "--samples", "2", "--out", folder], "--out")),
        st.just(([*base, "--workers", "1", "--scheduler", "tcp://localhost:1"], "--workers")),
    )


def run_faults(tmp: Path):
    out = str(tmp / "out")

    def option(name, values, names):
        return values.map(lambda value: (["run", "rc", "--out", out, name, value], names))

    return st.one_of(
        positional_words.filter(lambda name: name not in (*EXPERIMENTS, "all"))
        .map(lambda name: (["run", name, "--out", out], "experiment")),
        positional_words.filter(lambda name: name not in RC_CONTROLLERS)
        .map(lambda name: (["run", "rc", "--controller", name, "--out", out], "controller")),
        st.sampled_from(["pid", "ccc", "all"])
        .map(lambda name: (["run", name, "--controller", "lq", "--out", out], "--controller")),
        bad_folders(tmp).map(lambda folder: (["run", "rc", "--out", folder], "--out")),
        st.sampled_from(["--bogus", "--out=", "-x"]).map(lambda flag: (["run", "rc", flag], "cosim")),
        option("--set", positional_words.filter(lambda text: not SETTING_PATTERN.fullmatch(text.strip())),
               "--set"),
        option("--set", positional_words.filter(lambda name: name.isascii() and name.isidentifier() and name not in
                                                 EXPERIMENT_COMPONENTS["rc"]).map(lambda name: f"{name}.m1=1"),
               "no component"),
        option("--set", st.one_of(st.floats(max_value=-1e-300), st.sampled_from(["nan", "inf", "-inf", "x", "",
                                                                                 "1e999", "0", "1 kg"]))
               .map(lambda value: f"plant.m1={value}"), "plant.m1"),
        option("--jobs", not_an_integer_in(1, 64), "--jobs"),
    )


def other_faults(tmp: Path, fmu_names: list[str]):
    out = tmp / "out"
    return st.one_of(
        positional_words.filter(lambda name: name not in LOOPS)
        .map(lambda name: (["export-ssp", name, str(out / "x.ssp")], "loop")),
        st.sampled_from(["", "x.zip", str(out), "/proc/x.ssp", "/dev/null", "/dev/null/x.ssp"])
        .map(lambda archive: (["export-ssp", "rc", archive], "archive")),
        positional_words.filter(lambda name: name not in fmu_names)
        .map(lambda name: (["fmu-path", name], "FMU")),
        st.sampled_from(["", "missing.csv", "/dev/null", str(tmp)])
        .map(lambda csv: (["plot", csv, str(out / "x.png")], "CSV")),
        st.sampled_from(["", " ", str(tmp), "/dev/null", "/proc", "x" * 300])
        .map(lambda tree: (["build", "--source", tree], "cosim build")),
        positional_words.filter(lambda name: name not in LOOPS).map(lambda name: (["show", name], "loop")),
        bad_folders(tmp).map(lambda folder: (["export-fmus", folder], "DIR")),
        positional_words.filter(lambda name: name not in EXAMPLES)
        .map(lambda name: (["example-path", name], "example")),
        positional_words.filter(lambda name: name not in ("run", "list", "show", "sweep", "export-ssp",
                                                          "export-fmus", "fmu-path", "example-path",
                                                          "plot", "build"))
        .map(lambda name: ([name], "cosim")),
    )


@pytest.fixture
def probe_folder(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("probe")


@CAMPAIGN
@given(data=st.data())
def test_a_bad_command_line_is_refused_in_one_line(fmu_dir, probe_folder, data):
    tmp = probe_folder / f"p{len(list(probe_folder.iterdir()))}"
    tmp.mkdir()
    (tmp / "a_file").write_text("not a folder")
    fmu_names = sorted(path.stem for path in fmu_dir.glob("*.fmu"))
    args, names = data.draw(st.one_of(sweep_faults(tmp), run_faults(tmp), other_faults(tmp, fmu_names)))
    assert_refused(probe(args, tmp, fmu_dir), names)
    assert not (tmp / "out").exists() or list((tmp / "out").iterdir()) == []
    assert sorted(path.name for path in tmp.iterdir()) in (["a_file"], ["a_file", "out"])


# --- sweep results files ----------------------------------------------------------------------

PLAN = SweepPlan("rc", samples=3, seed=0)
SWEEP = ["sweep", "rc", "--samples", "3", "--seed", "0", "--no-progress"]
json_values = st.recursive(st.none() | st.booleans() | st.integers() | st.floats(allow_nan=False)
                           | st.text(max_size=10),
                           lambda inner: st.lists(inner, max_size=3)
                           | st.dictionaries(st.text(max_size=5), inner, max_size=3), max_leaves=6)


def good_records() -> list[dict]:
    metrics = {name: 0.01 for name in sweep.RC.metrics}
    return [{"index": 0, "status": "ok", "parameters": PLAN.values(0), "metrics": metrics,
             "error": None, "wall_s": 1.0},
            {"index": 1, "status": "failed", "parameters": PLAN.values(1), "metrics": {},
             "error": "SimulationError: on purpose", "wall_s": None}]


def wrong_for(field: str, record: dict):
    """Values that make ``record[field]`` wrong whatever the record's status."""
    if field == "index":
        return st.one_of(st.integers(max_value=-1), st.integers(min_value=MAX_SAMPLES),
                         st.just(1 - record["index"]),  # the other record's index: a duplicate
                         json_values.filter(lambda v: not isinstance(v, int) or isinstance(v, bool)))
    if field == "status":
        return json_values.filter(lambda v: v not in sweep.STATUSES)
    if field == "parameters":
        name = st.sampled_from(sorted(record["parameters"]))
        changed = st.tuples(name, st.floats(allow_nan=False)).filter(
            lambda nv: not math.isclose(nv[1], record["parameters"][nv[0]], rel_tol=1e-6)) \
            .map(lambda nv: {**record["parameters"], nv[0]: nv[1]})
        return st.one_of(changed, name.map(lambda n: {k: v for k, v in record["parameters"].items() if k != n}),
                         json_values.filter(lambda v: not isinstance(v, dict)))
    if field == "metrics":
        if record["status"] != "ok":
            return json_values.filter(lambda v: v != {})
        name = st.sampled_from(sorted(record["metrics"]))
        return st.one_of(name.map(lambda n: {k: v for k, v in record["metrics"].items() if k != n}),
                         st.tuples(name, json_values.filter(lambda v: not isinstance(v, (int, float))
                                                           or isinstance(v, bool)))
                         .map(lambda nv: {**record["metrics"], nv[0]: nv[1]}))
    if field == "error":
        return (json_values.filter(lambda v: v is not None) if record["status"] == "ok"
                else json_values.filter(lambda v: not isinstance(v, str) or not v.strip()))
    return st.one_of(st.floats(max_value=-1e-9), st.text(max_size=5), st.booleans(),
                     st.lists(st.integers(), max_size=2))  # wall_s


@st.composite
def bad_results_files(draw) -> tuple[bytes, int]:
    """(the file's bytes, the number of the first bad line)."""
    records = good_records()
    lines = [json.dumps({"sweep": PLAN.header()}).encode(), *(json.dumps(r).encode() for r in records)]
    bad_line = draw(st.integers(1, len(lines)))  # 1-based; 1 is the header
    fault = draw(st.sampled_from(["field", "missing", "extra", "text", "bytes", "json", "deep",
                                  "long", "nan", "twice"] if bad_line > 1 else ["text", "json", "other sweep"]))
    if fault == "other sweep":
        header = {"sweep": {**PLAN.header(), "seed": draw(st.integers(1, MAX_SEED))}}
        lines[0] = json.dumps(header).encode()
    elif fault == "text":
        lines[bad_line - 1] = draw(st.text(max_size=40).filter(lambda t: "\n" not in t and not _is_json(t))).encode()
    elif fault == "bytes":
        lines[bad_line - 1] = draw(st.binary(min_size=1, max_size=40).filter(
            lambda b: b"\n" not in b and not _is_json_bytes(b)))
    elif fault == "json":
        lines[bad_line - 1] = json.dumps(draw(json_values.filter(lambda v: not isinstance(v, dict)))).encode()
    elif fault == "deep":
        lines[bad_line - 1] = b"[" * draw(st.integers(5_000, 60_000))
    elif fault == "long":
        lines[bad_line - 1] = b'{"error": "' + b"x" * 70_000 + b'"}'
    else:
        record = records[bad_line - 2]
        field = draw(st.sampled_from(sweep.RECORD_FIELDS))
        if fault == "field":
            record[field] = draw(wrong_for(field, record))
        elif fault == "missing":
            del record[field]
        elif fault == "extra":
            record[draw(st.text(max_size=8).filter(lambda k: k not in sweep.RECORD_FIELDS))] = draw(json_values)
        text = json.dumps(record)
        if fault == "nan":
            text = text.replace('"wall_s": ', '"wall_s": NaN, "was": ', 1)
        elif fault == "twice":
            text = text.replace('{"index": ', '{"index": 0, "index": ', 1)
        lines[bad_line - 1] = text.encode()
    return b"".join(line + b"\n" for line in lines), bad_line


def _is_json(text: str) -> bool:
    try:
        json.loads(text)
    except ValueError:
        return False
    return True


def _is_json_bytes(raw: bytes) -> bool:
    try:
        return _is_json(raw.decode("utf-8"))
    except UnicodeDecodeError:
        return False


@CAMPAIGN
@given(bad=bad_results_files())
def test_a_bad_results_file_is_refused_naming_the_file_and_line(fmu_dir, probe_folder, bad):
    content, bad_line = bad
    out = probe_folder / f"p{len(list(probe_folder.iterdir()))}"
    out.mkdir()
    results = out / sweep.RESULTS_FILE
    results.write_bytes(content)
    line = assert_refused(probe([*SWEEP, "--out", str(out)], out, fmu_dir), str(results))
    assert re.search(rf"line {bad_line}\b|holds another sweep", line), line
    assert results.read_bytes() == content and sorted(p.name for p in out.iterdir()) == [sweep.RESULTS_FILE]


def test_the_campaign_starts_from_a_good_file(tmp_path):
    # the generator's starting point is a valid file, so what gets refused is the one fault
    results = tmp_path / sweep.RESULTS_FILE
    records = good_records()
    results.write_text("".join(json.dumps(line) + "\n" for line in [{"sweep": PLAN.header()}, *records]))
    assert sorted(sweep.read_records(results, PLAN)) == [0, 1]
