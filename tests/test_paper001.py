"""Paper 001 end to end: the experiment run once (co-simulated FMUs), its claims checked."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from cosim.design import pid
from cosim.experiments import pid as experiment
from cosim.report import write_report

CASES = ("nominal", "spring_0p9", "spring_1p1")


@pytest.fixture(scope="module")
def run(fmu_dir, tmp_path_factory):
    out_dir = tmp_path_factory.mktemp("pid")
    rows, text, figure_names = experiment.run(out_dir)
    return out_dir, {row.metric: row for row in rows}, rows, text, figure_names


def value(run, metric):
    return run[1][metric].ours


def test_every_row_is_a_finite_number_and_ids_are_unique(run):
    _, by_id, rows, _, _ = run
    assert len(by_id) == len(rows)
    bad = [r.metric for r in rows if not (isinstance(r.ours, (int, float)) and math.isfinite(r.ours))]
    assert bad == []
    assert all(r.metric.startswith("pid.") for r in rows)


def test_the_design_rows_are_all_there(run):
    design_ids = [row.metric for row in pid.design_rows()]
    assert set(design_ids) <= set(run[1])


def test_shaped_move_leaves_far_less_residual_vibration_than_bang_bang(run):
    for case in CASES:
        for mass in ("x1", "x2"):
            shaped = value(run, f"pid.cosim.residual_vibration_{mass}.{case}")
            rival = value(run, f"pid.cosim.bang_bang.residual_vibration_{mass}.{case}")
            assert shaped < 0.2 * rival
            assert value(run, f"pid.cosim.residual_ratio.shaped_vs_bang_bang.{mass}.{case}") == \
                pytest.approx(shaped / rival)
        # the end tool settles within 0.1 % of the travel (1 cm of 10 m), with the spring 10 % off too
        assert value(run, f"pid.cosim.residual_vibration_x2.{case}") < 1e-3 * experiment.TRAVEL_M


def test_undershoot_is_at_most_the_papers_order(run):
    for mass in ("x1", "x2"):
        row = run[1][f"pid.cosim.undershoot_pct.{mass}.nominal"]
        assert row.paper == 0.1
        assert 0.0 < row.ours < 0.1


def test_force_and_velocity_are_zero_at_the_ends_of_the_move_in_the_cosimulation(run):
    assert value(run, "pid.cosim.reference.force_at_ends") < 1e-7 * experiment.F_MAX_N
    assert value(run, "pid.cosim.reference.velocity_at_ends") < 1e-10
    out_dir = run[0]
    with open(out_dir / "shaped.nominal.csv") as handle:
        names = handle.readline().strip().split(",")
    data = np.loadtxt(out_dir / "shaped.nominal.csv", delimiter=",", skiprows=1)
    column = {name: data[:, i] for i, name in enumerate(names)}
    move_time = column["ref.move_time"][0]
    assert move_time == pytest.approx(value(run, "pid.shaped.move_time"))
    after = column["time"] >= move_time
    assert np.all(column["ref.F_ref"][after] == 0.0) and np.all(column["ref.v_ref"][after] == 0.0)
    assert np.all(column["ref.r"][after] == experiment.TRAVEL_M)
    assert column["ref.F_ref"][0] == 0.0 and column["ref.v_ref"][0] == 0.0
    # the loop brings both masses to x_f: the last recorded positions are within 1 mm
    assert abs(column["plant.x1"][-1] - experiment.TRAVEL_M) < 1e-3
    assert abs(column["plant.x2"][-1] - experiment.TRAVEL_M) < 1e-3


def test_shaped_move_is_slower_than_bang_bang_but_peaks_at_f_max(run):
    assert value(run, "pid.bang_bang.move_time") == pytest.approx(40.0)
    assert 40.0 < value(run, "pid.shaped.move_time") < 60.0
    assert value(run, "pid.shaped.peak_force") == pytest.approx(0.05, rel=1e-6)


def test_u_real_follows_u_target(run):
    # the PID adds at most a quarter of F_max to the feedforward; far less than with bang-bang
    assert value(run, "pid.cosim.u_real_minus_target.max") < 0.25 * experiment.F_MAX_N
    assert value(run, "pid.cosim.u_real.peak") < value(run, "pid.cosim.bang_bang.u_real.peak")


def test_band_is_emptied_of_energy(run):
    assert value(run, "pid.shaped.band_attenuation_db") < -40.0
    assert value(run, "pid.shaped.band_energy_ratio_db") < -40.0
    assert value(run, "pid.cosim.u_real.band_attenuation_db") < -20.0


def test_mode_excitation_predicts_the_residual_ratio(run):
    predicted = value(run, "pid.shaped.mode_excitation_ratio")
    measured = value(run, "pid.cosim.residual_ratio.shaped_vs_bang_bang.x2.nominal")
    assert 0.5 < measured / predicted < 2.0
    # the damped pole, not the notch on the imaginary axis, sets the residual
    assert value(run, "pid.shaped.mode_excitation_ratio.undamped") < 0.3 * predicted


def test_derivative_filter_lowers_damping_and_has_a_stability_limit(run):
    zetas = [value(run, f"pid.filter.{label}.zeta") for label in experiment.FILTER_TAUS]
    unfiltered = pid.benchmark_design().dominant.zeta
    assert unfiltered > zetas[0] > zetas[1] > zetas[2] > 0.0
    assert zetas[0] == pytest.approx(unfiltered, rel=0.05)
    limit = value(run, "pid.filter.tau_stability_limit")
    design = pid.benchmark_design()
    assert experiment.filtered_loop_pole(design, 0.99 * limit).real < 0.0
    assert experiment.filtered_loop_pole(design, 1.01 * limit).real > 0.0


def test_figures_csv_and_report_are_written(run):
    out_dir, _, rows, text, figure_names = run
    expected = {"fig5_shaped_spectrum.png", "fig6_root_locus.png", "fig7_root_locus_errors.png",
                "fig11_root_locus_benchmark.png", "fig12_position_response.png",
                "fig13_control_input.png", "fig14_control_spectrum.png"}
    assert expected <= set(figure_names)
    for name in figure_names:
        assert (out_dir / name).stat().st_size > 10_000
    for case in CASES:
        assert (out_dir / f"shaped.{case}.csv").exists() and (out_dir / f"bang_bang.{case}.csv").exists()
    write_report(out_dir, "pid", rows, text, figure_names)
    payload = json.loads((out_dir / "metrics.json").read_text())
    assert len(payload["rows"]) == len(rows)
    assert "T_f" in (out_dir / "report.md").read_text()


def test_the_papers_own_controller_is_cosimulated_beside_the_boundary_gain(run):
    out_dir = run[0]
    with open(out_dir / "shaped.nominal.paper_gain.csv") as handle:
        names = handle.readline().strip().split(",")
    data = np.loadtxt(out_dir / "shaped.nominal.paper_gain.csv", delimiter=",", skiprows=1)
    column = {name: data[:, i] for i, name in enumerate(names)}
    move_time = column["ref.move_time"][0]
    after = (column["time"] >= move_time) & (column["time"] <= move_time + experiment.WINDOW_S)
    for mass in ("x1", "x2"):
        # the CSV holds every 10th sample, so its window starts up to 10 ms after T_f, where the
        # masses still move at up to ~0.5 mm/s: 5 um of the ~1 mm peak-to-peak
        recorded = np.ptp(column[f"plant.{mass}"][after])
        assert value(run, f"pid.cosim.paper_gain.residual_vibration_{mass}") == pytest.approx(recorded, rel=1e-2)
    # the controller is eq. 22's: u - F_ref = 4.70 e' + 3.76 e + 1.504 int e; at the boundary gain it
    # differs, so the two runs are not the same
    assert value(run, "pid.cosim.paper_gain.residual_vibration_x2") != value(
        run, "pid.cosim.residual_vibration_x2.nominal")
    assert run[1]["pid.cosim.paper_gain.undershoot_pct.x2"].paper == 0.1


def test_undershoot_verdict_states_its_reading_of_about():
    assert experiment.undershoot_verdict(0.12).startswith("matches ('about 0.1 %' read as 0.05-0.2 %")
    assert experiment.undershoot_verdict(0.0042).startswith("differs (24x below")
    assert experiment.undershoot_verdict(0.5).startswith("differs (5.0x above")


def test_the_summary_counts_every_row_whose_verdict_finds_the_paper_inconsistent(run):
    _, _, rows, text, _ = run
    inconsistent = [r for r in rows if r.verdict.startswith("paper inconsistent")]
    assert all(r.status == "paper_inconsistent" for r in inconsistent)
    assert {r.metric for r in rows if r.status == "paper_inconsistent"} == {r.metric for r in inconsistent}
    # the five the notes establish: Fig. 7's zero, +/-30 % against 1.2 omega_n, 36.95 against the
    # paper's rule, the gain axis K_D, 4.70 past eq. 19's boundary
    for metric in ("pid.sec31.heavy_tool.zero_50.klmin", "pid.sec31.heavy_tool.freq_p30.klmin",
                   "pid.sec31.heavy_tool.gain_m20.klmin", "pid.sec31.light_tool.zero_50.kl_eq14",
                   "pid.benchmark.closeness_gain"):
        assert run[1][metric].status == "paper_inconsistent", metric
    assert f"({len(inconsistent)} rows `paper inconsistent`)" in text


def test_the_prose_undershoot_is_what_every_spring_case_gives(run):
    _, by_id, _, text, _ = run
    largest = max(by_id[f"pid.cosim.undershoot_pct.{m}.{c}"].ours for m in ("x1", "x2") for c in CASES)
    assert f"at most {largest:.2g} %" in text.replace("\n", " ")
