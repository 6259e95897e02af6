"""Paper 002 end to end: the co-simulated claims of `cosim run ccc`, from one experiment run."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from cosim.design import ccc as model
from cosim.design.ccc import GAIN_SETS, OVERSHOOT_ANGLE_Y_DEG, TUNING_ANGLE_DEG
from cosim.design.ccc_tuning import CONSTRAINT_TOLERANCE
from cosim.experiments import ccc
from cosim.report import write_report
from cosim.loops.contour import path_duration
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
    rows = {row["metric"]: row for row in data["rows"] + data["run"]["rows"]}
    return out, order, rows, figure_names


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
    for metric in ("ccc.sqp.objective", "ccc.sqp.evaluations", "run.ccc.sqp.wall_time",
                   *(f"ccc.sqp.constraint.g{i}" for i in range(1, 7))):
        assert metric in rows
    # machine timings are run information, not paper rows
    assert "run.ccc.sqp.wall_time" not in order and "ccc.sqp.wall_time" not in rows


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
        assert ours(rows, f"ccc.sqp.constraint.g{i}") <= CONSTRAINT_TOLERANCE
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


def test_verdicts_are_judged_on_the_continuous_model_not_on_the_1_ms_step(report, fmu_dir):
    _, _, rows, _ = report
    for name in ("uncoupled", "paper_optimal"):
        for key in ("settling_x", "settling_y"):
            model_row, cosim_row = rows[f"ccc.{key}.{name}.model"], rows[f"ccc.{key}.{name}.cosim"]
            assert cosim_row["status"] == "not_comparable"
            # 16-19 % from the printed 0.025 s (0.024 / 0.026): the continuous value differs
            assert model_row["status"] == "differs"
            assert abs(model_row["ours"] / model_row["paper"] - 1) > 0.1
    # independent of the report: the same FMUs at 0.1 ms approach the continuous value, not the
    # 1 ms one
    t, x = ccc.step_response("uncoupled", GAIN_SETS["uncoupled"], "x", TUNING_ANGLE_DEG, 1e-4)
    fine = model.settling_time(t, x)
    assert fine == pytest.approx(ours(rows, "ccc.settling_x.uncoupled.model"), rel=0.02)
    assert abs(fine - ours(rows, "ccc.settling_x.uncoupled.cosim")) > 0.002


def test_circle_reductions_say_what_they_compare(report):
    _, _, rows, _ = report
    assert rows["ccc.circle.reduction.trial"]["status"] == "not_comparable"
    assert "experiment" in rows["ccc.circle.reduction.trial"]["verdict"]
    # the paper's simulated reduction: 17 um -> below 1 um
    assert rows["ccc.circle.reduction.paper_optimal"]["paper"] == f"> {round(100 * 16 / 17, 1):g}"
    assert rows["ccc.circle.reduction.paper_optimal"]["status"] == "differs"


def test_corner_and_circle_on_the_continuous_model_beside_the_1_ms_loop(report):
    _, order, rows, _ = report
    for name in SETS:
        for metric in (f"ccc.circle.max_contour_error.{name}", f"ccc.corner.max_contour_error.{name}"):
            assert isinstance(ours(rows, metric + ".model"), float)
        # the 1 ms loop's corner error is 15-40 % below the continuous loop's
        cut = 1 - (ours(rows, f"ccc.corner.max_contour_error.{name}")
                   / ours(rows, f"ccc.corner.max_contour_error.{name}.model"))
        assert 0.15 < cut < 0.4, (name, cut)
        # eq. 9 runs too, on the true circle and on the 1024-gon; within 20 % of eq. 8's
        if name != "uncoupled":
            for where in ("circle", "polygon"):
                assert ours(rows, f"ccc.{where}_eq9.max_contour_error.{name}") == pytest.approx(
                    ours(rows, f"ccc.circle.max_contour_error.{name}"), rel=0.2)
    assert order.index("ccc.circle.max_contour_error.uncoupled") == \
        order.index("ccc.circle.max_contour_error.uncoupled.model") + 1


def test_continuous_corner_agrees_with_the_fmu_loop_at_a_tenth_of_the_step(report, fmu_dir):
    """Independent of contour_paths: the FMU loop at h = 0.1 ms (controllers sampled at 0.1 ms)."""
    _, _, rows, _ = report
    from cosim.master import simulate
    from cosim.system import System
    for name in ("uncoupled", "trial"):
        system = ccc.loop(name, GAIN_SETS[name], "corner")
        components = {key: c.with_parameters(sample_time=1e-4) if key.startswith("ctrl") else c
                      for key, c in system.components.items()}
        result = simulate(System(components, system.connections, 1e-4),
                          stop_time=path_duration("corner") + ccc.CORNER_SETTLE_S)
        distance = 1e3 * np.max(ccc.corner_distance(result["x.p"], result["y.p"]))
        assert distance == pytest.approx(ours(rows, f"ccc.corner.max_contour_error.{name}.model"), rel=0.05)
    # the trial set's 26 um overshoot at 1 ms is the sampling's: below 5 um at 0.1 ms
    assert 1e3 * (np.max(result["x.p"]) - 20.0) < 5.0 < ours(rows, "ccc.corner.overshoot.trial")


def test_case_b_as_printed_is_not_what_the_text_says(report):
    _, _, rows, _ = report
    row = rows["ccc.case_B.parameters"]
    assert row["status"] == "paper_inconsistent"
    # independent: printed case B against Table 2
    assert 570.5 / 613.4 - 1 == pytest.approx(-0.07, abs=5e-4)
    assert 454.1 / 488.3 - 1 == pytest.approx(-0.07, abs=5e-4)
    assert "n_x -7.0 %" in row["ours"] and "n_y -7.0 %" in row["ours"] and "m_y +0.0 %" in row["ours"]
    for name in ("paper_optimal", "ours"):
        assert isinstance(ours(rows, f"ccc.circle.max_contour_error.{name}.case_B_as_text"), float)


def test_cases_a_and_b_are_judged_on_the_continuous_loop(report):
    _, order, rows, _ = report
    for name in ("paper_optimal", "ours"):
        for case in ("case_A", "case_B", "case_B_as_text"):
            model_row = rows[f"ccc.circle.max_contour_error.{name}.{case}.model"]
            cosim_row = rows[f"ccc.circle.max_contour_error.{name}.{case}"]
            assert model_row["status"] in ("reproduced", "differs")
            assert cosim_row["status"] == "not_comparable"
            assert order.index(cosim_row["metric"]) == order.index(model_row["metric"]) + 1
        identified = ours(rows, f"ccc.circle.max_contour_error.{name}.model")
        case_a = ours(rows, f"ccc.circle.max_contour_error.{name}.case_A.model")
        # the verdict follows its stated rule: within 10 % is the same accuracy
        assert (rows[f"ccc.circle.max_contour_error.{name}.case_A.model"]["status"] == "reproduced") == (
            abs(case_a / identified - 1) <= ccc.SAME_ACCURACY)
        case_b = ours(rows, f"ccc.circle.max_contour_error.{name}.case_B.model")
        grows_and_below = (case_b > (1 + ccc.SAME_ACCURACY) * identified
                           and case_b < ours(rows, "ccc.circle.max_contour_error.uncoupled.model"))
        assert (rows[f"ccc.circle.max_contour_error.{name}.case_B.model"]["status"] == "reproduced") == \
            grows_and_below


def test_case_a_on_the_continuous_loop_independently():
    """The model circle of case A against an independent ODE integration of a quarter lap."""
    from scipy.integrate import solve_ivp

    from cosim.design import contour_paths
    from cosim.loops.contour import PLANT_CASES
    plant = ccc.xy_plant(PLANT_CASES["case_A"])
    assert (plant.m_x, plant.n_x, plant.m_y, plant.n_y) == (651.9, 570.5, 497.1, 454.1)
    gains = GAIN_SETS["paper_optimal"]
    segments = contour_paths.polygon_segments()[:64]
    run = contour_paths.run_path(gains, segments, plant)
    state, t0 = np.zeros(14), 0.0
    for index, segment in enumerate(segments):
        A = contour_paths.loop_matrix(gains, segment.theta, plant)
        state[10:12] = segment.start
        state[12:14] = segment.speed * np.cos(segment.theta), segment.speed * np.sin(segment.theta)
        # the last segment only to the run's last sample, which lies inside it
        end = run.time[-1] if index == len(segments) - 1 else t0 + segment.duration
        state = solve_ivp(lambda t, z: A @ z, (t0, end), state, method="Radau",
                          rtol=1e-10, atol=1e-13).y[:, -1]
        t0 = end
    assert run.xp[-1] == pytest.approx(state[0], abs=1e-8) and run.yp[-1] == pytest.approx(state[2], abs=1e-8)


def test_the_7kg_table_from_the_printed_axes(report):
    import control as ct
    _, _, rows, _ = report
    row = rows["ccc.mass_7kg.parameter_changes"]
    assert row["status"] == "reproduced"
    # independent: the printed numbers against Table 2
    for printed, identified in ((669.4, 701.0), (574.9, 613.4), (506.3, 534.5), (454.3, 488.3)):
        assert 4.5 <= round(100 * (1 - printed / identified), 1) <= 7.0
    plant = model.XYPlant(n_x=574.9, m_x=669.4, n_y=454.3, m_y=506.3)
    speed, theta = 50.0, np.radians(45.0)
    t = np.arange(0, 0.2 + 1e-12, 1e-4)
    for name in ("uncoupled", "trial", "paper_optimal"):
        # independent of the doubling in linear_contour_error: python-control's simulation of eq. 11
        system = model.eq11_system(GAIN_SETS[name], 45.0, plant)
        commands = np.vstack([speed * np.cos(theta) * t, speed * np.sin(theta) * t])
        response = ct.forced_response(system, T=t, U=commands)
        e_x, e_y = commands - np.asarray(response.outputs)
        eps = -e_x * np.sin(theta) + e_y * np.cos(theta)
        metric = f"ccc.mass_7kg.linear45.max_contour_error.{name}.model"
        assert ours(rows, metric) == pytest.approx(np.max(np.abs(eps)), rel=1e-6)
        for key in ("linear45", "circle"):
            value = ours(rows, f"ccc.mass_7kg.{key}.max_contour_error.{name}.model")
            base = ours(rows, f"ccc.{key}.max_contour_error.{name}.model")
            close = abs(value / base - 1) <= ccc.SAME_ACCURACY
            assert (rows[f"ccc.mass_7kg.{key}.max_contour_error.{name}.model"]["status"]
                    == "reproduced") == close


def test_eq14_as_printed_against_the_theorem(report):
    from cosim.design import kharitonov
    _, _, rows, _ = report
    # the theorem written out for a degree-10 polynomial, q_0 ... q_10 (Ackermann et al. ch. 4):
    # K1 -, -, +, +; K2 +, +, -, -; K3 +, -, -, +; K4 -, +, +, - repeating
    written = {"P--": "--++--++--+", "P++": "++--++--++-", "P-+": "+--++--++--", "P+-": "-++--++--++"}
    for name, signs in written.items():
        assert "".join("+" if b else "-" for b in kharitonov.theorem_bounds()[name]) == signs
    for name, printed in kharitonov.PRINTED_EQ14.items():
        differs = [power for power, bound in printed.items() if (written[name][power] == "+") != bound]
        assert kharitonov.printed_eq14_deviations()[name] == differs
        assert rows[f"ccc.kharitonov.eq14.{name}"]["status"] == "paper_inconsistent"
    assert kharitonov.printed_eq14_deviations() == {"P++": [0], "P--": [0], "P+-": [7], "P-+": [7]}
    assert rows["ccc.kharitonov.eq14.index_range"]["status"] == "paper_inconsistent"
    for name in SETS:
        assert rows[f"ccc.kharitonov.eq14_as_printed.{name}"]["ours"] in ("stable", "not stable")


def test_the_sqp_optimum_is_judged_as_a_whole(report):
    _, _, rows, _ = report
    names = ("Kpx", "Kdx", "Kix", "Kpy", "Kdy", "Kiy", "Kpc", "Kdc", "Kic")
    within = sum(abs(ours(rows, f"ccc.sqp.gain.{n}") / rows[f"ccc.sqp.gain.{n}"]["paper"] - 1) <= 0.1
                 for n in names)
    whole = rows["ccc.sqp.optimum.gains_within_10pct"]
    assert whole["ours"] == within and whole["paper"] == 9
    status = "reproduced" if within == 9 else "differs"
    assert whole["status"] == status
    # no single gain of another optimum reproduces Table 3
    assert all(rows[f"ccc.sqp.gain.{n}"]["status"] == status for n in names)
