"""Paper 000 end to end: the experiment's co-simulated claims, from one run of `cosim run rc`."""
from __future__ import annotations

import json
import math

import pytest

from cosim.experiments import rc
from cosim.report import write_report
from cosim.testing import assert_below


@pytest.fixture(scope="module")
def report(fmu_dir, tmp_path_factory):
    out = tmp_path_factory.mktemp("rc")
    rows, text, figure_names = rc.run(out)
    write_report(out, "rc", rows, text, figure_names)
    data = json.loads((out / "metrics.json").read_text())
    return out, {row["metric"]: row for row in data["rows"]}, figure_names


def ours(rows, metric):
    return rows[metric]["ours"]


def test_every_row_is_a_finite_number_or_a_word(report):
    _, rows, _ = report
    for row in rows.values():
        assert isinstance(row["ours"], str) or math.isfinite(row["ours"]), row


def test_repetitive_control_learns_the_periodic_reference(report):
    _, rows, _ = report
    assert_below(ours(rows, "rc.rms_error.period10"), ours(rows, "rc.rms_error.period1") / 5,
                 "RMS error in period 10 (limit: period 1 / 5)", "m")
    assert_below(ours(rows, "rc.rms_error.period2"), ours(rows, "rc.rms_error.period1"),
                 "RMS error in period 2 (limit: period 1)", "m")
    # the repetitive path is what learns: C1 alone does not improve from period to period
    assert_below(ours(rows, "rc.rms_error.period10"), ours(rows, "rc.pd_only.rms_error.period10") / 3,
                 "RMS error in period 10 (limit: PD alone / 3)", "m")


def test_repetitive_control_is_robust_to_lighter_masses_and_softer_springs(report):
    _, rows, _ = report
    assert_below(ours(rows, "rc.robust.rms_error.period10"), ours(rows, "rc.robust.rms_error.period1") / 5,
                 "RMS error in period 10 with -20 % masses and springs (limit: period 1 / 5)", "m")


def test_lq_lags_the_reference_and_the_repetitive_loop_does_not(report):
    _, rows, _ = report
    assert ours(rows, "lq.lag") > 10.0
    assert ours(rows, "rc.lag") < ours(rows, "lq.lag") / 5
    assert ours(rows, "lq.rms_error.period10") > ours(rows, "rc.rms_error.period10")


def test_the_driver_limit_is_respected_when_enabled_and_exceeded_when_not(report):
    _, rows, _ = report
    assert ours(rows, "rc.limited.peak_voltage") <= 5.0 + 1e-12
    assert ours(rows, "rc.peak_voltage") > 5.0


def test_the_reading_that_reproduces_phi_p_and_k_is_run_as_its_own_set(report):
    _, rows, _ = report
    name = "coupling_spring_784_m2_2p34"
    for i in range(1, 5):
        assert rows[f"lq.{name}.K{i}"]["verdict"] == "matches"
        assert rows[f"rc.{name}.plant.charpoly.a{i}"]["verdict"].startswith("matches")
        assert rows[f"lq.K{i}"]["verdict"].startswith("paper inconsistent")
    assert f"rc.{name}.rms_error.period10" in rows


def test_figures_like_the_papers_are_written(report):
    out, _, figure_names = report
    for name in ("fig4_rc_tracking.png", "fig5_rc_robust.png", "fig6_lq.png", "error_per_period.png"):
        assert name in figure_names and (out / name).stat().st_size > 10_000
    assert "| rc.rms_error.period10 |" in (out / "report.md").read_text()
