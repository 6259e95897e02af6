"""Robustness sweeps (cosim.sweep): seeded samples, resume after an interruption, failing samples,
the report's share of the claim, the command; on real dask worker processes running the FMUs."""
from __future__ import annotations

import argparse
import itertools
import json
import math
import socket

import numpy as np
import pytest
from dask.distributed import Client, LocalCluster

from cosim import sweep
from cosim.sweep import (EXPERIMENTS, MAX_SAMPLES, SweepInputError, SweepPlan, claim_share,
                         read_records, run_sweep, summary_rows)


@pytest.fixture(scope="module")
def scheduler(fmu_dir):
    """An existing two-process cluster: the ``--scheduler ADDRESS`` path of the sweeps."""
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                      dashboard_address=":0") as cluster:
        yield cluster.scheduler_address


def test_same_seed_gives_the_same_samples():
    plan = SweepPlan("rc", samples=6, seed=3)
    samples = [plan.values(i) for i in range(6)]
    assert samples == [SweepPlan("rc", samples=6, seed=3).values(i) for i in range(6)]
    assert samples != [SweepPlan("rc", samples=6, seed=4).values(i) for i in range(6)]
    # sample i depends on (seed, i) alone: a larger sweep starts with the same samples
    assert [SweepPlan("rc", samples=10, seed=3).values(i) for i in range(6)] == samples
    for parameter in plan.parameters:
        factors = np.array([s[parameter.name] for s in samples]) / parameter.nominal
        assert np.all(np.abs(factors - 1.0) <= 0.20) and np.ptp(factors) > 0.05


def test_contour_axes_are_perturbed_independently():
    plan = SweepPlan("ccc", samples=50, seed=0)
    factors = np.array([[plan.values(i)[p.name] / p.nominal for p in plan.parameters]
                        for i in range(50)])
    assert np.all(np.abs(factors - 1.0) <= 0.07)
    assert np.max(np.abs(np.corrcoef(factors.T) - np.eye(4))) < 0.5


def test_grid_takes_every_combination_of_the_levels():
    plan = SweepPlan("pid", levels=3)
    assert plan.count == 9
    points = {tuple(round(v, 12) for v in plan.values(i).values()) for i in range(plan.count)}
    assert points == set(itertools.product((0.9, 1.0, 1.1), (0.8, 1.0, 1.2)))


@pytest.mark.parametrize("arguments, word", [
    ({"experiment": "nope", "samples": 3}, "experiment"),
    ({"experiment": "rc"}, "exactly one"),
    ({"experiment": "rc", "samples": 3, "levels": 2}, "exactly one"),
    ({"experiment": "rc", "samples": 0}, "samples = 0; allowed: an integer 1 ... 100000"),
    ({"experiment": "rc", "samples": MAX_SAMPLES + 1}, "samples = 100001; allowed"),
    ({"experiment": "rc", "samples": True}, "samples = True"),
    ({"experiment": "rc", "levels": 1}, "levels"),
    ({"experiment": "rc", "levels": 11}, "a grid of 11 levels over 5 parameters is 161051 samples"),
    ({"experiment": "rc", "samples": 3, "seed": -1}, "seed"),
    ({"experiment": "rc", "samples": 3, "seed": 2**64}, "seed = 18446744073709551616; allowed"),
    ({"experiment": "rc", "samples": 3, "spread": {"x.n": 0.1}}, "plant.m1"),
    ({"experiment": "rc", "samples": 3, "spread": {"plant.m1": 0.0}}, "(0, 10]"),
    ({"experiment": "rc", "samples": 3, "spread": {"plant.m1": float("inf")}}, "(0, 10]"),
])
def test_bad_plans_are_refused(arguments, word):
    with pytest.raises(ValueError, match=word.replace("(", r"\(").replace(")", r"\)")):
        SweepPlan(**arguments)


def test_an_interrupted_sweep_resumes_losing_and_repeating_nothing(tmp_path, scheduler):
    plan = SweepPlan("rc", samples=6, seed=1)
    path = tmp_path / "samples.jsonl"
    first = []

    def interrupt_after_two(record):
        first.append(record["index"])
        if len(first) == 2:
            raise KeyboardInterrupt  # what Ctrl-C does while the sweep waits

    with pytest.raises(KeyboardInterrupt):  # on its own local cluster: the default path
        run_sweep(plan, path, workers=2, progress=False, on_record=interrupt_after_two)
    written = path.read_text().splitlines()
    assert len(written) == 3 and sorted(read_records(path, plan)) == sorted(first)
    with path.open("a") as handle:  # a kill in the middle of a write leaves half a line
        handle.write('{"index": 5, "status": "ok", "parameters": {"plant.m1"')

    second = []
    records = run_sweep(plan, path, scheduler=scheduler, progress=False,
                        on_record=lambda record: second.append(record["index"]))
    assert sorted(second) == sorted(set(range(6)) - set(first))
    lines = path.read_text().splitlines()
    assert lines[:3] == written and len(lines) == 7
    assert sorted(json.loads(line)["index"] for line in lines[1:]) == list(range(6))
    assert [r["index"] for r in records] == list(range(6))
    assert all(r["status"] == "ok" and r["parameters"] == plan.values(r["index"]) for r in records)

    third = []
    run_sweep(plan, path, scheduler=scheduler, progress=False, on_record=third.append)
    assert third == []
    with pytest.raises(ValueError, match="another sweep"):
        read_records(path, SweepPlan("rc", samples=6, seed=2))


def test_a_failing_sample_is_recorded_with_its_error_and_the_sweep_goes_on(tmp_path, scheduler):
    # m1 within +/- 150 %: the samples with m1 <= 0 kg are refused by the plant FMU
    plan = SweepPlan("rc", samples=6, seed=1, spread={"plant.m1": 1.5})
    refused = {i for i in range(6) if plan.values(i)["plant.m1"] <= 0}
    assert refused == {3}
    records = run_sweep(plan, tmp_path / "samples.jsonl", scheduler=scheduler, progress=False)
    assert {r["index"] for r in records if r["status"] == "failed"} == refused
    failed = records[3]
    assert "SimulationError" in failed["error"] and "m1" in failed["error"]
    assert not failed["metrics"]
    finished = [r for r in records if r["index"] not in refused]
    assert all(r["status"] == "ok" for r in finished)
    assert all(math.isfinite(v) for r in finished for v in r["metrics"].values())
    rows = {row.metric: row for row in summary_rows(plan, records)}
    assert rows["sweep.rc.failed"].ours == 1 and "sample 3" in rows["sweep.rc.failed"].note
    assert rows["sweep.rc.ok"].ours == 5


def test_a_diverging_sample_is_recorded_as_diverged(scheduler):
    nominal = {p.name: p.nominal for p in EXPERIMENTS["rc"].parameters}
    with Client(scheduler) as client:  # m1 far below Table 1: the C1 loop is unstable
        futures = [client.submit(sweep.run_sample, "rc", i, {**nominal, "plant.m1": m1}, pure=False)
                   for i, m1 in enumerate((0.2, 0.05))]
        records = client.gather(futures)
    assert [r["status"] for r in records] == ["diverged", "diverged"]
    assert "beyond +/- 100" in records[0]["error"]  # caught by the bound after the run
    assert "not finite" in records[1]["error"]  # inf before the end: the FMU refused it


def test_every_paper_has_a_sample(tmp_path, scheduler):
    values = {}
    for name in ("ccc", "pid"):
        plan = SweepPlan(name, samples=1, seed=0)
        [record] = run_sweep(plan, tmp_path / f"{name}.jsonl", scheduler=scheduler, progress=False)
        assert record["status"] == "ok", record["error"]
        assert set(record["metrics"]) == set(EXPERIMENTS[name].metrics)
        values.update(record["metrics"])
    assert all(math.isfinite(v) and v >= 0
               for k, v in values.items() if k != "circle_error.reduction")
    assert values["circle_error.reduction"] == pytest.approx(
        100 * (1 - values["circle_error.ccc"] / values["circle_error.uncoupled"]))
    assert values["circle_error.uncoupled"] > 1.0  # um: an error that is measured, not noise
    assert values["residual_vibration_x2"] < 0.01  # m, of a 10 m move


def _record(index, status, **values):
    metrics = {name: 0.0 for name in EXPERIMENTS["rc"].metrics}
    metrics.update(values)
    return {"index": index, "status": status,
            "parameters": SweepPlan("rc", samples=9).values(index),
            "metrics": metrics if status == "ok" else {},
            "error": None if status == "ok" else f"{status} on purpose", "wall_s": 1.0}


def test_the_report_counts_the_claim_over_finished_and_diverged_samples():
    threshold = sweep.RC_THRESHOLD_M
    records = [_record(0, "ok", **{"rms_error.period10": 0.5 * threshold}),
               _record(1, "ok", **{"rms_error.period10": 2.0 * threshold}),
               _record(2, "failed"),
               _record(3, "ok", **{"rms_error.period10": 0.99 * threshold}),
               _record(4, "diverged"),
               _record(5, "ok", **{"rms_error.period10": 1.5 * threshold})]
    [claim] = EXPERIMENTS["rc"].claims
    assert claim_share(claim, records) == (2, 5)
    rows = {row.metric: row for row in summary_rows(SweepPlan("rc", samples=6), records)}
    share = rows["sweep.rc.claim.rms_error_period10_below_15mm.share"]
    assert share.ours == pytest.approx(40.0) and share.verdict == "holds in 2 of 5"
    assert rows["sweep.rc.worst.rms_error.period10"].verdict == "sample 1"
    assert rows["sweep.rc.rms_error.period10.mean"].ours == pytest.approx(4.99 * threshold / 4)
    assert rows["sweep.rc.diverged"].ours == 1 and rows["sweep.rc.failed"].ours == 1
    assert "sample 4" in rows["sweep.rc.worst.diverged"].verdict


def test_the_command_writes_the_report(tmp_path, scheduler):
    parser = argparse.ArgumentParser(prog="cosim")
    sweep.add_sweep_command(parser.add_subparsers(dest="command"))
    out = tmp_path / "out"
    arguments = ["sweep", "rc", "--samples", "2", "--scheduler", scheduler, "--out", str(out),
                 "--no-progress"]
    assert sweep.run_sweep_command(parser.parse_args(arguments)) == 0
    report = json.loads((out / "metrics.json").read_text())
    rows = {row["metric"]: row for row in report["rows"]}
    assert rows["sweep.rc.samples"]["ours"] == 2 and rows["sweep.rc.ok"]["ours"] == 2
    assert (out / sweep.HISTOGRAM_FILE).stat().st_size > 10_000
    assert sweep.run_sweep_command(parser.parse_args(arguments[:4] + ["--grid", "2"])) == 2


# --- the results file is untrusted data -------------------------------------------------------

def _results_file(path, plan, records):
    path.write_text("".join(json.dumps(line) + "\n" for line in [{"sweep": plan.header()}, *records]))
    return path


@pytest.mark.parametrize("change, message", [
    (lambda r: r.pop("index"), "line 3, field index: missing; a record has the fields index, status"),
    (lambda r: r.update(index="1"), "line 3, field index: '1'; allowed: an integer 0 ... 99999"),
    (lambda r: r.update(index=-1), "line 3, field index: -1; allowed"),
    (lambda r: r.update(index=0, parameters=SweepPlan("rc", samples=3).values(0)),
     "line 3, field index: sample 0 is already on line 2"),
    (lambda r: r.update(status="done"), "line 3, field status: 'done'; allowed: one of ok, diverged, failed"),
    (lambda r: r.update(extra=1), "line 3, field 'extra': not a field of a record"),
    (lambda r: r["parameters"].update({"plant.m1": 2.0}), "line 3, field parameters.plant.m1: 2.0; sample 1 of this sweep has"),
    (lambda r: r["metrics"].update({"rms_error.period10": "small"}), "line 3, field metrics.rms_error.period10: 'small'; allowed: a finite number"),
    (lambda r: r["metrics"].pop("rms_error.period10"), "line 3, field metrics: "),
    (lambda r: r.update(status="failed"), "line 3, field metrics: "),
    (lambda r: r.update(wall_s=-1.0), "line 3, field wall_s: -1.0; allowed: a number of seconds >= 0, or null"),
    (lambda r: r.update(error="why"), "line 3, field error: 'why'; a finished sample has none"),
])
def test_a_bad_record_is_refused_naming_the_file_line_and_field(tmp_path, change, message):
    plan = SweepPlan("rc", samples=3)
    records = [_record(0, "ok"), _record(1, "ok")]
    change(records[1])
    path = _results_file(tmp_path / "samples.jsonl", plan, records)
    with pytest.raises(SweepInputError) as refused:
        read_records(path, plan)
    assert str(refused.value).startswith(f"{path}, line 3")
    assert message in str(refused.value)


@pytest.mark.parametrize("line, message", [
    (b'{"index": NaN}', "line 2: not a JSON record (NaN is not a JSON number)"),
    (b'{"index": 0, "index": 1}', "line 2: not a JSON record (the key 'index' is given twice)"),
    (b"[" * 100_000, "line 2: longer than 65536 bytes"),
    (b"[" * 50_000, "line 2: not a JSON record (nested too deeply)"),
    (b'"\xff\xfe"', "line 2: not a JSON record ("),
    (b"\xff\xfe", "line 2: not a JSON record ('utf-8' codec can't decode"),
    (b"[1, 2]", "line 2: a record is a JSON object, not [1, 2]"),
    (b"", "line 2: not a JSON record (Expecting value"),
])
def test_a_line_that_is_not_a_record_is_refused(tmp_path, line, message):
    plan = SweepPlan("rc", samples=3)
    path = tmp_path / "samples.jsonl"
    path.write_bytes(json.dumps({"sweep": plan.header()}).encode() + b"\n" + line + b"\n")
    with pytest.raises(SweepInputError, match="^" + str(path).replace(".", r"\.")) as refused:
        read_records(path, plan)
    assert message in str(refused.value)


def test_a_header_that_is_not_a_sweep_header_is_refused(tmp_path):
    path = tmp_path / "samples.jsonl"
    path.write_text('["sweep"]\n')
    with pytest.raises(SweepInputError, match="line 1: not the header of a sweep results file"):
        read_records(path, SweepPlan("rc", samples=3))


def test_a_bad_results_file_stops_the_command_before_any_work(fmu_dir, tmp_path, capsys):
    from cosim.cli import main

    plan = SweepPlan("rc", samples=3)
    record = _record(0, "ok")
    record.pop("index")  # issue 11: a record without index was a KeyError traceback
    path = _results_file(tmp_path / "samples.jsonl", plan, [record])
    before = path.read_bytes()
    status = main(["sweep", "rc", "--samples", "3", "--out", str(tmp_path), "--no-progress"])
    assert status == 2
    assert capsys.readouterr().err == (f"cosim sweep: {path}, line 2, field index: missing; a record "
                                       f"has the fields index, status, parameters, metrics, error, "
                                       f"wall_s\n")
    assert path.read_bytes() == before


def test_an_unreachable_scheduler_is_refused_before_anything_is_written(fmu_dir, tmp_path, monkeypatch,
                                                                        capsys):
    from cosim.cli import main

    with socket.socket() as probe:  # a port nobody listens on
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    monkeypatch.setattr(sweep, "SCHEDULER_TIMEOUT_S", 0.5)  # dask's own default is 30 s
    status = main(["sweep", "rc", "--samples", "2", "--scheduler", f"127.0.0.1:{port}",
                   "--out", str(tmp_path / "out"), "--no-progress"])
    error = capsys.readouterr().err
    assert status == 2 and error.count("\n") == 1, error
    assert error.startswith(f"cosim sweep: no dask scheduler answers at tcp://127.0.0.1:{port} ")
    assert list((tmp_path / "out").iterdir()) == []
