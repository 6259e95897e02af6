"""Paper 002 end to end: the co-simulated claims of `cosim run ccc`, from one experiment run."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from cosim.design import ccc as model
from cosim.design.ccc import GAIN_SETS, OVERSHOOT_ANGLE_Y_DEG, TUNING_ANGLE_DEG
from cosim.experiments import ccc
from cosim.report import write_report
from cosim.testing import assert_below

SETS = ("uncoupled", "trial", "paper_optimal", "ours")
#: the 1 ms FMU loop and the continuous model give the 45 deg contour error within this fraction
LINE_AGREEMENT = 0.3


@pytest.fixture(scope="module")
def report(fmu_dir, tmp_path_factory):
    out = tmp_path_factory.mktemp("ccc")
    rows, text, figure_names = ccc.run(out)
    write_report(out, "ccc", rows, text, figure_names)
    data = json.loads((out / "metrics.json").read_text())
    order = [row["metric"] for row in data["rows"]]
    return out, order, {row["metric"]: row for row in data["rows"]}, figure_names


def ours(rows, metric):
    return rows[metric]["ours"]


def test_every_row_is_a_finite_number_or_a_word_and_ids_are_unique(report):
    _, order, rows, _ = report
    assert len(order) == len(set(order))
    for row in rows.values():
        value = row["ours"]
        # metrics.json writes a non-finite float as a string: words must be real words
        assert (isinstance(value, str) and value.lower() not in ("nan", "inf", "-inf")
                or math.isfinite(value)), row


def test_the_issue_rows_exist_for_every_gain_set(report):
    _, order, rows, _ = report
    for name in SETS:
        for key in ("linear45.max_contour_error", "settling_x", "settling_y", "overshoot_x85",
                    "overshoot_y5"):
            model_id, cosim_id = f"ccc.{key}.{name}.model", f"ccc.{key}.{name}.cosim"
            # side by side: the co-simulated row right after the model's
            assert order.index(cosim_id) == order.index(model_id) + 1
            assert isinstance(ours(rows, cosim_id), float)
        for metric in (f"ccc.kharitonov.{name}", f"ccc.circle.max_contour_error.{name}",
                       f"ccc.corner.max_contour_error.{name}", f"ccc.corner.overshoot.{name}"):
            assert metric in rows
    for metric in ("ccc.sqp.objective", "ccc.sqp.evaluations", "ccc.sqp.wall_time",
                   *(f"ccc.sqp.constraint.g{i}" for i in range(1, 7))):
        assert metric in rows


def test_the_uncoupled_set_runs_on_two_pid_fmus_and_the_others_on_the_ccc_fmu():
    fmus = {name: sorted(c.fmu.stem for c in ccc.loop(name, gains, "line").components.values())
            for name, gains in GAIN_SETS.items()}
    assert fmus["uncoupled"] == ["ContourReference", "PIDController", "PIDController",
                                 "ServoAxis", "ServoAxis"]
    assert fmus["trial"] == fmus["paper_optimal"] == ["ContourReference", "CrossCoupledController",
                                                      "ServoAxis", "ServoAxis"]


def test_cosimulated_and_model_contour_errors_agree_within_the_stated_fraction(report):
    _, _, rows, _ = report
    for name in SETS:
        cosim = ours(rows, f"ccc.linear45.max_contour_error.{name}.cosim")
        linear = ours(rows, f"ccc.linear45.max_contour_error.{name}.model")
        assert abs(cosim / linear - 1) <= LINE_AGREEMENT, name


def test_the_step_response_difference_is_the_sampling(fmu_dir):
    # 1 ms: the coupled loop overshoots visibly; 0.1 ms: the FMUs meet the continuous model
    gains = GAIN_SETS["paper_optimal"]
    _, _, y5 = model.step_responses(gains, OVERSHOOT_ANGLE_Y_DEG)
    coarse = ccc.step_response("paper_optimal", gains, "y", OVERSHOOT_ANGLE_Y_DEG)[1]
    fine = ccc.step_response("paper_optimal", gains, "y", OVERSHOOT_ANGLE_Y_DEG,
                             step=ccc.FINE_STEP_S)[1]
    assert model.overshoot_pct(coarse) > 0.5
    assert abs(model.overshoot_pct(fine) - model.overshoot_pct(y5)) < 1e-3
    t, x45, _ = model.step_responses(gains, TUNING_ANGLE_DEG)
    t_fine, x_fine = ccc.step_response("paper_optimal", gains, "x", TUNING_ANGLE_DEG,
                                       step=ccc.FINE_STEP_S)
    assert model.settling_time(t_fine, x_fine) == pytest.approx(model.settling_time(t, x45),
                                                                rel=0.02)


def test_the_sqp_optimum_beats_the_initial_design(report):
    _, _, rows, _ = report
    assert ours(rows, "ccc.sqp.objective") < 1.0  # F = 1 at the initial design
    for i in range(1, 7):
        assert ours(rows, f"ccc.sqp.constraint.g{i}") <= 0
    assert ours(rows, "ccc.kharitonov.ours") == "stable"
    assert (ours(rows, "ccc.linear45.max_contour_error.ours.cosim")
            < ours(rows, "ccc.linear45.max_contour_error.uncoupled.cosim"))


def test_cross_coupling_reduces_the_circle_error(report):
    _, _, rows, _ = report
    uncoupled = ours(rows, "ccc.circle.max_contour_error.uncoupled")
    for name in ("trial", "paper_optimal", "ours"):
        assert_below(ours(rows, f"ccc.circle.max_contour_error.{name}"), uncoupled,
                     f"circle contour error of {name} (limit: uncoupled)", "um")
    # the polygon's sag (0.24 um) is far below every loop's error: the measure is the loop's
    assert min(ours(rows, f"ccc.circle.max_contour_error.{n}") for n in SETS) > 1.0


def test_the_optimal_gains_stay_stable_and_below_the_uncoupled_loop_in_cases_a_and_b(report):
    _, _, rows, _ = report
    uncoupled = ours(rows, "ccc.circle.max_contour_error.uncoupled")
    for name in ("paper_optimal", "ours"):
        identified = ours(rows, f"ccc.circle.max_contour_error.{name}")
        for case in ("case_A", "case_B"):
            value = ours(rows, f"ccc.circle.max_contour_error.{name}.{case}")
            assert isinstance(value, float) and value < uncoupled
        assert ours(rows, f"ccc.circle.max_contour_error.{name}.case_A") == pytest.approx(
            identified, rel=0.1)


def test_the_corner_as_fig9_describes_it(report):
    _, _, rows, _ = report
    distance = {n: ours(rows, f"ccc.corner.max_contour_error.{n}") for n in SETS}
    overshoot = {n: ours(rows, f"ccc.corner.overshoot.{n}") for n in SETS}
    assert max(distance, key=distance.get) == "uncoupled"    # rounds the corner
    assert max(overshoot, key=overshoot.get) == "trial"      # overshoots it
    assert overshoot["paper_optimal"] < 1.0 < overshoot["trial"]
    # contour error bounds overshoot: passing the corner is a distance from the second leg
    for name in SETS:
        assert distance[name] >= overshoot[name] - 1e-9


def test_unstable_gains_are_reported_in_words(report):
    _, _, rows, _ = report
    assert ours(rows, "ccc.kharitonov.negative_kpc") == "not stable"
    assert ours(rows, "ccc.linear45.max_contour_error.negative_kpc.model") == "diverges"
    assert ours(rows, "ccc.linear45.max_contour_error.negative_kpc.cosim") == "diverges"
    # stable as a continuous loop, diverging when sampled at 1 ms
    assert ours(rows, "ccc.kharitonov.huge_kdc") == "stable"
    assert isinstance(ours(rows, "ccc.linear45.max_contour_error.huge_kdc.model"), float)
    assert ours(rows, "ccc.linear45.max_contour_error.huge_kdc.cosim") == "diverges"


def test_corner_distance_is_the_distance_to_the_two_legs():
    x = [10.0, 20.0, 20.5, 19.9, 20.0, -1.0]
    y = [0.3, 10.0, 5.0, 0.05, 21.0, 0.0]
    expected = [0.3, 0.0, 0.5, 0.05, 1.0, 1.0]
    assert ccc.corner_distance(np.array(x), np.array(y), leg=20.0) == pytest.approx(expected)


def test_figures_and_report_are_written(report):
    out, _, _, figure_names = report
    assert {"fig6_circle_contour_error.png", "fig7_circle_robustness.png", "fig9_corner.png",
            "step_responses.png"} <= set(figure_names)
    text = (out / "report.md").read_text()
    for name in figure_names:
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert f"]({name})" in text
