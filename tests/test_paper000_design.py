"""Control analysis of paper 000: plant, repetitive controller, LQ design, Table 1 readings."""
import math

import control as ct
import numpy as np
import pytest
from scipy.linalg import expm, solve_continuous_are, solve_discrete_are

from cosim.design import lq, repetitive
from cosim.design import paper000
from cosim.design.paper000 import design_rows, lowpass_rows
from cosim.design.table1_readings import READINGS, score_reading, search_readings
from cosim.design.two_mass import (PRINTED_CHARPOLY, TABLE1, characteristic_polynomial,
                                   continuous_plant, discrete_plant)

DAMPED = {**TABLE1, "c1": 3.0, "c2": 1.5, "c3": 0.7}
MATCHING = READINGS["coupling_spring_784_m2_2p34"]


@pytest.mark.parametrize("params", [TABLE1, DAMPED])
def test_zoh_plant_equals_expm_of_augmented_matrix(params):
    plant = continuous_plant(params)
    dt = 1e-3
    augmented = np.zeros((5, 5))
    augmented[:4, :4], augmented[:4, 4:] = plant.A, plant.B
    exact = expm(augmented * dt)
    sampled = discrete_plant(params, dt)
    assert sampled.dt == dt
    np.testing.assert_allclose(sampled.A, exact[:4, :4], rtol=0, atol=1e-13)
    np.testing.assert_allclose(sampled.B, exact[:4, 4:], rtol=1e-10, atol=1e-16)


def test_continuous_plant_is_newton_with_dampers():
    p = DAMPED
    x1, v1, x2, v2, u = 0.01, -0.2, -0.03, 0.4, 1.7
    a1 = (-p["k1"] * x1 - p["k2"] * (x1 - x2) - p["c1"] * v1 - p["c2"] * (v1 - v2)
          + p["M"] * u) / p["m1"]
    a2 = (-p["k3"] * x2 - p["k2"] * (x2 - x1) - p["c3"] * v2 - p["c2"] * (v2 - v1)) / p["m2"]
    plant = continuous_plant(p)
    xdot = plant.A @ [x1, v1, x2, v2] + plant.B[:, 0] * u
    np.testing.assert_allclose(xdot, [v1, a1, v2, a2], rtol=1e-12)
    assert plant.output_labels == ["x1"] and plant.state_labels == ["x1", "v1", "x2", "v2"]


def test_printed_phi_is_companion_form_and_table1_does_not_give_it():
    np.testing.assert_allclose(PRINTED_CHARPOLY, [1, -3.9992, 5.9984, -3.9992, 1], atol=1e-12)
    ours = characteristic_polynomial(discrete_plant(TABLE1))
    # undamped: the discrete poles are on the unit circle, the polynomial is palindromic
    np.testing.assert_allclose(ours, ours[::-1], atol=1e-12)
    assert round(ours[1], 4) == -3.9994 and round(ours[2], 4) == 5.9989


@pytest.mark.parametrize("bad, word", [({"m1": -1.0}, "m1"), ({"k3": float("nan")}, "k3"),
                                       ({"M": 0.0}, "M"), ({"mass": 1.0}, "unknown")])
def test_bad_parameters_raise(bad, word):
    with pytest.raises(ValueError, match=word):
        continuous_plant({**TABLE1, **bad})


def test_bad_sampling_time_and_frequency_raise():
    with pytest.raises(ValueError, match="dt"):
        discrete_plant(TABLE1, 0.0)
    G = discrete_plant(TABLE1)
    with pytest.raises(ValueError, match="omegas"):
        repetitive.regeneration_spectrum(G, repetitive.C1, repetitive.Q_FILTER, 0.0, [4000.0])
    with pytest.raises(ValueError, match="C1"):
        repetitive.c1_loop_poles(G, ct.tf([1.0], [1.0], 2e-3))


@pytest.mark.parametrize("N", [1, 7])
def test_eq4_equals_block_diagram(N):
    G = discrete_plant(TABLE1)
    loop = repetitive.repetitive_loop(G, repetitive.C1, repetitive.Q_FILTER, repetitive.C2, N)
    omegas = np.array([0.3, 3.0, 20.4, 150.0, 2000.0])
    z = np.exp(1j * omegas * repetitive.DT)
    response = loop(z, squeeze=False)
    e_over_r = repetitive.error_response(G, repetitive.C1, repetitive.Q_FILTER, repetitive.C2,
                                         N, omegas)
    np.testing.assert_allclose(response[0, 0], e_over_r, rtol=1e-7)
    np.testing.assert_allclose(response[2, 0], 1 - e_over_r, rtol=1e-7, atol=1e-9)


def test_regeneration_spectrum_is_gain_around_the_delay():
    # the Fig. 2 loop opened at the delay output w, with r = 0: v / w
    G = discrete_plant(TABLE1)
    dt = repetitive.DT
    blocks = [ct.ss(G, inputs="u", outputs="y"),
              ct.ss(repetitive.C1, inputs="e", outputs="uc"),
              ct.ss(repetitive.Q_FILTER, inputs="f", outputs="qf"),
              ct.ss(repetitive.C2, inputs="e", outputs="c2e"),
              ct.summing_junction(["-y"], "e", dt=dt),
              ct.summing_junction(["e", "w"], "f", dt=dt),
              ct.summing_junction(["qf", "c2e"], "v", dt=dt),
              ct.summing_junction(["uc", "w"], "u", dt=dt)]
    opened = ct.interconnect(blocks, inplist=["w"], outlist=["v"])
    omegas = np.array([0.0, 1.0, 20.0, 20.43, 300.0, 3000.0])
    direct = np.abs(opened(np.exp(1j * omegas * dt), squeeze=False)[0, 0])
    spectrum = repetitive.regeneration_spectrum(G, repetitive.C1, repetitive.Q_FILTER,
                                                repetitive.C2, omegas)
    np.testing.assert_allclose(spectrum, direct, rtol=1e-7)


def test_regeneration_maximum_is_not_missed():
    G = discrete_plant(TABLE1)
    args = (G, repetitive.C1, repetitive.Q_FILTER, repetitive.C2)
    peak, omega = repetitive.regeneration_spectrum_max(*args)
    fine = np.concatenate([np.linspace(0, math.pi / repetitive.DT, 20001),
                           np.linspace(19.0, 22.0, 30001)])
    assert repetitive.regeneration_spectrum(*args, fine).max() <= peak + 1e-9
    assert repetitive.regeneration_spectrum(*args, [omega])[0] == pytest.approx(peak, rel=1e-12)
    assert 0.7 < peak < 0.75 and 20.0 < omega < 21.0


def test_c1_loop_poles_solve_the_characteristic_equation():
    G = discrete_plant(TABLE1)
    poles = repetitive.c1_loop_poles(G, repetitive.C1)
    assert len(poles) == 5  # 4 plant states + 1 of C1
    residual = 1 + repetitive.C1(poles) * G(poles)
    assert np.max(np.abs(residual)) < 1e-6


def test_theorem_verdict_can_fail():
    G = discrete_plant(TABLE1)
    nominal = repetitive.stability_theorem(G, repetitive.C1, repetitive.Q_FILTER, repetitive.C2)
    assert nominal.holds and nominal.max_pole_magnitude < 1
    too_strong = repetitive.stability_theorem(G, repetitive.C1, repetitive.Q_FILTER, 1e5)
    assert too_strong.regeneration_max > 1 and not too_strong.holds


def test_lowpass_cutoff_is_not_the_stated_one():
    q = repetitive.Q_FILTER
    cutoff = repetitive.lowpass_cutoff(q)
    dc = abs(q(1.0))
    assert abs(q(np.exp(1j * cutoff * repetitive.DT))) == pytest.approx(dc / math.sqrt(2), rel=1e-9)
    assert repetitive.lowpass_pole_frequency(q) == pytest.approx(-math.log(0.9844) / 1e-3)
    assert 15.5 < cutoff < 16.0  # not 3.14 rad/s


def test_the_pole_a_stated_cutoff_needs():
    # independent of the closed form: |q| at the cutoff is 1/sqrt(2) of q(1) on the unit circle
    for cutoff in (3.14, 15.0, 2500.0):
        p = repetitive.lowpass_pole_for_cutoff(cutoff, 1e-3)
        z = np.exp(1j * cutoff * 1e-3)
        assert abs((1 - p) / (z - p)) == pytest.approx(1 / math.sqrt(2), rel=1e-12)
    # eq. 25's own pole belongs to its 15.7 rad/s cutoff, the stated 3.14 needs another
    q_cutoff = repetitive.lowpass_cutoff(repetitive.Q_FILTER)
    assert repetitive.lowpass_pole_for_cutoff(q_cutoff, 1e-3) == pytest.approx(0.9844, abs=1e-6)
    rows = {r.metric: r for r in lowpass_rows()}
    assert rows["rc.q.pole_for_printed_cutoff"].paper == 0.9844
    assert rows["rc.q.pole_for_printed_cutoff"].ours == pytest.approx(0.99686, abs=1e-5)
    assert rows["rc.q.pole_for_printed_cutoff"].status == "paper_inconsistent"
    assert rows["rc.q.dc_gain"].ours == pytest.approx(0.01559 / (1 - 0.9844))
    with pytest.raises(ValueError, match="cutoff"):
        repetitive.lowpass_pole_for_cutoff(math.pi / 1e-3, 1e-3)


@pytest.mark.parametrize("params", [TABLE1, MATCHING])
def test_continuous_lq_gain_solves_the_riccati_equation(params):
    plant = continuous_plant(params)
    K, S, E = lq.lq_gain(plant)
    A, B, Q, R = plant.A, plant.B, lq.PAPER_Q, lq.PAPER_R
    np.testing.assert_allclose(S, solve_continuous_are(A, B, Q, R), rtol=1e-8)
    np.testing.assert_allclose(K, B.T @ S / R, rtol=1e-9)
    assert np.all(np.linalg.eigvals(A - B @ K).real < 0)


@pytest.mark.parametrize("params", [TABLE1, MATCHING])
def test_discrete_lq_gain_solves_the_riccati_equation(params):
    plant = discrete_plant(params)
    K, S, E = lq.lq_gain(plant)
    A, B, Q, R = plant.A, plant.B, lq.PAPER_Q, lq.PAPER_R
    np.testing.assert_allclose(S, solve_discrete_are(A, B, Q, R), rtol=1e-6)
    np.testing.assert_allclose(K, np.linalg.solve(R + B.T @ S @ B, B.T @ S @ A), rtol=1e-6)
    assert np.all(np.abs(np.linalg.eigvals(A - B @ K)) < 1)


@pytest.mark.parametrize("make", [continuous_plant, discrete_plant])
def test_prefilter_gives_unit_dc_gain(make):
    plant = make(TABLE1)
    K = lq.lq_gain(plant)[0]
    nbar = lq.prefilter_gain(plant, K)
    closed = lq.closed_loop(plant, K) * nbar
    final = ct.step_response(closed, T=np.arange(0, 8.0, 1e-3) if plant.isdtime() else 8.0)
    assert final.outputs[-1] == pytest.approx(1.0, abs=1e-6)


def test_continuous_prefilter_identity_and_printed_value():
    # return-difference identity at s = 0: Nbar = sqrt(1 / G0^2 + Q11 / R)
    for params in (TABLE1, MATCHING):
        plant = continuous_plant(params)
        nbar = lq.prefilter_gain(plant, lq.lq_gain(plant)[0])
        g0 = ct.dcgain(plant)
        assert nbar == pytest.approx(math.sqrt(1 / g0**2 + lq.PAPER_Q[0, 0] / lq.PAPER_R), rel=1e-9)
        assert round(nbar * params["M"] / params["m1"], 2) == lq.PRINTED_NBAR


def test_search_finds_the_one_reading_that_reproduces_both():
    scores = search_readings()
    assert len(scores) == 1600
    best = scores[0]
    assert best.reproduces_both and sum(s.reproduces_both for s in scores) == 1
    assert best.params == MATCHING
    assert best.design == "continuous_lqr" and best.coordinates == "states_x1_v1_x2_v2"
    # independent of the search: a plain control.lqr on the reading's plant
    K = ct.lqr(continuous_plant(MATCHING), lq.PAPER_Q, lq.PAPER_R)[0].ravel()
    assert np.max(np.abs(K / lq.PRINTED_K - 1)) < 1e-5
    as_printed = [s for s in scores if s.params == READINGS["table1"]]
    assert as_printed and not any(s.reproduces_phi or s.reproduces_k for s in as_printed)
    phi_only = score_reading("x", READINGS["coupling_spring_784"], 1e-3, "continuous_lqr",
                             "states_x1_v1_x2_v2")
    assert phi_only.reproduces_phi and 1e-3 < phi_only.K_relative_error < 1e-2


def test_design_rows_ids_and_verdicts():
    rows = {r.metric: r for r in design_rows(TABLE1)}
    expected = ["rc.regeneration_spectrum.max", "rc.regeneration_spectrum.max_c2_0",
                "rc.closed_loop.max_pole_magnitude", "rc.stability_theorem",
                "lq.nbar", "rc.plant.frequency_sum"] + [f"rc.plant.charpoly.a{i}" for i in range(1, 4)] \
        + [f"lq.K{i}" for i in range(1, 5)]
    assert set(expected) <= set(rows)
    assert rows["rc.stability_theorem"].ours == "stable"
    assert rows["rc.plant.charpoly.a1"].verdict.startswith("paper inconsistent")
    assert rows["lq.K1"].verdict.startswith("paper inconsistent")
    named = {r.metric: r for r in design_rows(MATCHING, "coupling")}
    assert all(m.startswith(("rc.coupling.", "lq.coupling.")) for m in named)
    assert named["rc.coupling.plant.charpoly.a1"].status == "reproduced"
    assert all(named[f"lq.coupling.K{i}"].status == "reproduced" for i in range(1, 5))
    assert "rc.plant.charpoly.a4" not in rows
    with pytest.raises(ValueError, match="set_name"):
        design_rows(TABLE1, "bad name")


def test_prefilter_note_and_printed_design_dc_gain_on_table1():
    rows = {r.metric: r for r in design_rows(TABLE1)}
    # independent: DC gain of u = Nbar r - K x on the plant, -C (A - B K)^-1 B Nbar
    plant = continuous_plant(TABLE1)
    def dc(K, nbar):
        closed = plant.A - plant.B @ np.atleast_2d(K)
        return float(-(plant.C @ np.linalg.solve(closed, plant.B))[0, 0] * nbar)
    K_ours = ct.lqr(plant, lq.PAPER_Q, lq.PAPER_R)[0]
    assert rows["lq.printed_design.dc_gain"].ours == pytest.approx(dc(lq.PRINTED_K, 721.03), rel=1e-9)
    assert dc(lq.PRINTED_K, 721.03) == pytest.approx(1.544, abs=1e-3)
    # the 2.236 of the Nbar note is the printed Nbar with OUR K, and the note says so
    with_our_k = dc(K_ours, 721.03)
    assert f"with this row's K it gives DC gain {with_our_k:.4g}" in rows["lq.nbar"].note


def test_eqs_3_and_4_as_filters_are_the_block_diagram_of_fig_2():
    """Independent of the polynomial algebra: Fig. 2 wired block by block by python-control,
    with a short period (N = 25) so that the delay's states stay few."""
    from scipy.signal import lfilter
    G = discrete_plant(TABLE1)
    N = 25
    filters = repetitive.loop_filters(G, repetitive.C1, repetitive.Q_FILTER, repetitive.C2, N)
    loop = repetitive.repetitive_loop(G, repetitive.C1, repetitive.Q_FILTER, repetitive.C2, N)
    r = np.random.default_rng(0).normal(size=400)
    simulated = ct.forced_response(loop, U=r)
    e, y = np.asarray(simulated.outputs[0]), np.asarray(simulated.outputs[2])
    # the polynomial form keeps about 9 digits of G: its numerator coefficients (1e-6) are
    # differences of coefficients of order 1, and the loop's light damping amplifies the rest
    assert lfilter(*filters["E/R"], r) == pytest.approx(e, abs=1e-7 * float(np.max(np.abs(e))))
    assert lfilter(*filters["Y/R"], r) == pytest.approx(y, abs=1e-7 * float(np.max(np.abs(y))))
    # a wrong sign of C2 in the loop would not pass
    wrong = repetitive.repetitive_loop(G, repetitive.C1, repetitive.Q_FILTER, -repetitive.C2, N)
    assert np.max(np.abs(ct.forced_response(wrong, U=r).outputs[0] - e)) > 1e-3 * np.max(np.abs(e))


def test_the_printed_phi_p_bounds_the_frequency_sum_to_25():
    # independent: the exact coefficients of an undamped two-mode plant at the bounds' ends
    T = 1e-3
    for S in paper000.PRINTED_FREQUENCY_SUM_BOUNDS:
        for split in (0.2, 0.5):     # how S divides between the two squared frequencies
            w1, w2 = np.sqrt(split * S), np.sqrt((1 - split) * S)
            a1 = -2 * (np.cos(w1 * T) + np.cos(w2 * T))
            a2 = 2 + 4 * np.cos(w1 * T) * np.cos(w2 * T)
            # at an end, one of the printed coefficients is half a unit of its 4th decimal off
            off = max(abs(a1 - PRINTED_CHARPOLY[1]) / 1e-4, abs(a2 - PRINTED_CHARPOLY[2]) / 1e-4)
            assert off == pytest.approx(0.5, abs=0.01)
    assert paper000.PRINTED_FREQUENCY_SUM_HALF_WIDTH == pytest.approx(25.0, rel=1e-9)
    assert paper000.PRINTED_FREQUENCY_SUM == pytest.approx(800.0, rel=1e-9)
