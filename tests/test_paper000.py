"""Paper 000 end to end: the experiment's co-simulated claims, from one run of `cosim run rc`."""
from __future__ import annotations

import csv
import json
import math

import numpy as np
import pytest
from scipy.linalg import expm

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
        assert rows[f"lq.{name}.K{i}"]["status"] == "reproduced"
        assert rows[f"lq.K{i}"]["status"] == "paper_inconsistent"
    for i in range(1, 4):
        assert rows[f"rc.{name}.plant.charpoly.a{i}"]["status"] == "reproduced"
    # a4 = det(Phi_p) is 1 for any undamped plant: no row pretends to compare it
    assert not any(metric.endswith("charpoly.a4") for metric in rows)
    assert f"rc.{name}.rms_error.period10" in rows


def test_figures_like_the_papers_are_written(report):
    out, _, figure_names = report
    for name in ("fig4_rc_tracking.png", "fig5_rc_robust.png", "fig6_lq.png", "error_per_period.png"):
        assert name in figure_names and (out / name).stat().st_size > 10_000
    assert "| rc.rms_error.period10 |" in (out / "report.md").read_text()


def _column(path, name):
    with open(path, newline="") as handle:
        return np.array([float(row[name]) for row in csv.DictReader(handle)])


def test_summary_and_statuses(report):
    out, rows, _ = report
    data = json.loads((out / "metrics.json").read_text())
    counts = {status: sum(r["status"] == status for r in data["rows"]) for status in
              ("reproduced", "differs", "paper_inconsistent", "new", "not_comparable")}
    assert {k: data["summary"][k] for k in counts} == counts
    assert counts["paper_inconsistent"] > 0 and counts["reproduced"] > 0
    assert "**Summary:**" in (out / "report.md").read_text().split("|")[0]


def test_error_growth_is_not_worded_as_a_reduction(report):
    _, rows, _ = report
    for metric, row in rows.items():
        if metric.endswith(("rms_error.period2", "rms_error.period10")):
            first = rows[metric.rsplit(".", 1)[0] + ".period1"]["ours"]
            if row["ours"] > 1.05 * first:
                assert row["verdict"].startswith("grew"), row
            if "below period 1" in row["verdict"]:
                assert row["ours"] < 0.95 * first, row


def test_peak_voltage_after_learning_from_the_recorded_run(report):
    out, rows, _ = report
    u = _column(out / "rc.nominal.csv", "plant.u_applied")
    last_period = u[-1 - 2000:-1]
    assert ours(rows, "rc.peak_voltage.period10") == pytest.approx(np.max(np.abs(last_period)))
    # learning does not bring it within the driver's range
    assert 5.0 < ours(rows, "rc.peak_voltage.period10") < ours(rows, "rc.peak_voltage") / 100


def test_printed_lq_gains_overshoot_the_reference(report):
    out, rows, _ = report
    r = _column(out / "lq.printed_gains.csv", "ref.r")[-1 - 2000:-1]
    x1 = _column(out / "lq.printed_gains.csv", "plant.x1")[-1 - 2000:-1]
    expected = 100 * (np.max(np.abs(x1)) / np.max(np.abs(r)) - 1)
    assert ours(rows, "lq.printed_gains.output_peak_over_reference") == pytest.approx(expected)
    assert 40 < expected < 70


def test_frequency_sum_against_the_printed_phi(report):
    _, rows, _ = report
    # independent: the squared natural frequencies are the eigenvalues of M^-1 K
    m1, m2, k1, k2, k3 = 2.5, 2.3449, 196.0, 196.0, 784.0
    stiffness = np.array([[(k1 + k2) / m1, -k2 / m1], [-k2 / m2, (k2 + k3) / m2]])
    assert ours(rows, "rc.plant.frequency_sum") == pytest.approx(np.sum(np.linalg.eigvals(stiffness)))
    assert rows["rc.plant.frequency_sum"]["paper"] == pytest.approx((4 - 3.9992) / 1e-6)
    assert rows["rc.plant.frequency_sum"]["status"] == "paper_inconsistent"
    assert rows["rc.coupling_spring_784_m2_2p34.plant.frequency_sum"]["status"] == "reproduced"


def test_regeneration_maximum_of_the_lighter_plant_has_converged(report):
    _, rows, _ = report
    # independent: ZOH by expm of the augmented matrix, G(z) by a linear solve, a 1e-6 rad/s
    # grid across the resonance; C1, q, C2 as printed
    m1, m2, k, k3, M = 0.8 * 2.5, 0.8 * 2.3449, 0.8 * 196.0, 0.8 * 784.0, 5.59
    A = np.array([[0, 1, 0, 0], [-2 * k / m1, 0, k / m1, 0], [0, 0, 0, 1], [k / m2, 0, -(k + k3) / m2, 0]])
    augmented = np.zeros((5, 5))
    augmented[:4, :4], augmented[1, 4] = A, M / m1
    step = expm(augmented * 1e-3)
    Phi, Gamma = step[:4, :4], step[:4, 4]
    omega = np.arange(20.3, 20.55, 1e-6)
    z = np.exp(1j * omega * 1e-3)
    G = np.linalg.solve(z[:, None, None] * np.eye(4) - Phi, np.broadcast_to(Gamma, (z.size, 4))[..., None])[:, 0, 0]
    c1, q = 75637.5 - 75000 / z, 0.01559 / (z - 0.9844)
    spectrum = np.abs(q - (1000 + q) * G / (1 + c1 * G))
    for metric in ("rc.robust.regeneration_spectrum.max", "rc.robust.regeneration_spectrum.max_refined_grid"):
        assert ours(rows, metric) == pytest.approx(spectrum.max(), abs=2e-6)
    assert ours(rows, "rc.robust.regeneration_spectrum.max") < 1


def test_the_paper_against_itself(report):
    _, rows, _ = report
    w, t = math.pi, np.arange(2000) * 1e-3
    eq27 = np.sin(w * t) + 0.4 * (np.sin(2 * w * t) + np.cos(2 * w * t))
    caption = np.sin(w * t) + 0.4 * np.sin(2 * w * t) + np.cos(2 * w * t)
    assert ours(rows, "rc.reference.fig6_caption") == pytest.approx(np.max(np.abs(caption - eq27)))
    k = np.arange(2000)  # eq. 27 with the sample index: constant
    assert np.ptp(np.sin(w * k) + 0.4 * (np.sin(2 * w * k) + np.cos(2 * w * k))) < 1e-9
    assert ours(rows, "rc.reference.eq27_as_printed").startswith("constant 0.4")
    torque = 6.5 * 9.80665 / 100  # kgf cm -> N m
    assert ours(rows, "rc.motor.torque_constant") == pytest.approx(torque / 5)
    assert ours(rows, "rc.motor.pinion_radius_for_M") == pytest.approx(1e3 * torque / (5.59 * 5))
    for metric in ("rc.reference.fig6_caption", "rc.reference.eq27_as_printed", "rc.motor.torque_constant",
                   "rc.plant.eq21_B"):
        assert rows[metric]["status"] == "paper_inconsistent"


def _last_period(out, run, name):
    return _column(out / f"{run}.csv", name)[-1 - 2000:-1]


def test_every_period_has_its_rms_and_largest_error_from_the_recorded_run(report):
    out, rows, _ = report
    for run, prefix in (("rc.nominal", "rc"), ("lq", "lq"), ("rc.pd_only", "rc.pd_only")):
        error = _column(out / f"{run}.csv", "ref.r") - _column(out / f"{run}.csv", "plant.x1")
        periods = error[:-1].reshape(10, 2000)
        for k in range(10):
            assert ours(rows, f"{prefix}.rms_error.period{k + 1}") == pytest.approx(
                np.sqrt(np.mean(periods[k] ** 2)), rel=1e-12)
            assert ours(rows, f"{prefix}.max_error.period{k + 1}") == pytest.approx(
                np.max(np.abs(periods[k])), rel=1e-12)


def test_eqs_3_and_4_reproduce_the_loop_and_predict_its_steady_state(report):
    out, rows, _ = report
    for metric in ("rc.eq4.error_vs_loop", "rc.eq3.output_vs_loop",
                   "rc.coupling_spring_784_m2_2p34.eq4.error_vs_loop"):
        assert rows[metric]["status"] == "reproduced" and ours(rows, metric) <= rc.EQ4_TOLERANCE_M
    # independent of eq. 4: the Fourier coefficients of the recorded error in period 10
    error = _last_period(out, "rc.nominal", "ref.r") - _last_period(out, "rc.nominal", "plant.x1")
    spectrum = np.abs(np.fft.rfft(error)) / 1000
    # the loop has not quite settled: the C1 loop's start-up ring (damping 0.04 1/s) is left
    assert spectrum[1] / 1.0 == pytest.approx(ours(rows, "rc.eq4.error_gain.w0"), rel=0.025)
    assert spectrum[2] / (0.4 * math.sqrt(2)) == pytest.approx(ours(rows, "rc.eq4.error_gain.2w0"), rel=0.025)
    assert ours(rows, "rc.eq4.steady_state_rms_error") == pytest.approx(
        ours(rows, "rc.rms_error.period10"), rel=0.025)


def test_the_lq_lag_from_the_frequency_response_is_the_recorded_phase(report):
    out, rows, _ = report
    for run in ("lq", "lq.printed_gains", "lq.printed_nbar"):
        r, x1 = _last_period(out, run, "ref.r"), _last_period(out, run, "plant.x1")
        ratio = np.fft.rfft(x1) / np.fft.rfft(r)
        for k, name in ((1, "w0"), (2, "2w0")):
            lag = -np.angle(ratio[k]) / (k * math.pi) * 1e3
            assert ours(rows, f"{run}.lag.frequency_response.{name}") == pytest.approx(lag, abs=1e-6)
        # the cross-correlation lag, quantised to the 1 ms step, lies between the two harmonics'
        lags = [ours(rows, f"{run}.lag.frequency_response.{n}") for n in ("w0", "2w0")]
        assert min(lags) - 1.0 <= ours(rows, f"{run}.lag") <= max(lags) + 1.0


def test_table1_k_with_the_printed_prefilter_overshoots_by_its_dc_gain(report):
    out, rows, _ = report
    r, x1 = _last_period(out, "lq.printed_nbar", "ref.r"), _last_period(out, "lq.printed_nbar", "plant.x1")
    assert ours(rows, "lq.printed_nbar.output_peak_over_reference") == pytest.approx(
        100 * (np.max(np.abs(x1)) / np.max(np.abs(r)) - 1))
    # the same K as lq, with 721.03 in place of the unit-DC-gain prefilter: x1 scales by their ratio
    scale = 721.03 / ours(rows, "lq.nbar")
    x1_unit = _last_period(out, "lq", "plant.x1")
    assert x1 == pytest.approx(scale * x1_unit, abs=1e-9)


def test_c1_direct_term_is_the_first_sample(report):
    _, rows, _ = report
    assert rows["rc.controller.c1_direct_term"]["status"] == "paper_inconsistent"
    assert ours(rows, "rc.controller.c1_direct_term") == 75637.5
    assert ours(rows, "rc.peak_voltage") == pytest.approx(75637.5 * 0.4)


def test_the_swapped_controller_report_says_what_ran(fmu_dir, tmp_path):
    rows, text, figure_names = rc.run(tmp_path, controller="lq")
    write_report(tmp_path, "rc", rows, text, figure_names)
    report_text = (tmp_path / "report.md").read_text()
    assert report_text.splitlines()[0].startswith("# rc --controller lq")
    assert "\n# rc\n" not in report_text
    for row in rows:
        assert not row.note.startswith(";"), row
        assert "after learning" not in row.note, row
    assert rows[0].metric == "lq.rms_error.period1"
