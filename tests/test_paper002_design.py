"""Paper 002 (cross-coupled contour control): linear model, metrics, Kharitonov and SQP tuning."""
import math
from dataclasses import replace

import numpy as np
import pytest
from scipy.linalg import expm, matrix_balance

from cosim.design import ccc
from cosim.design.ccc import (GAIN_SETS, PLANT, CCCGains, XYPlant, alpha_bounds,
                              characteristic_polynomial, closed_loop_blocks, eq11_coefficients,
                              eq11_system, kharitonov_analysis, linear_contour_error,
                              band_settling_time, max_real_part, model_metrics,
                              overshoot_pct, printed_alpha, settling_time, step_responses)
from cosim.design.ccc_tuning import DEFAULT_BOUNDS, design_rows, tune
from cosim.design.kharitonov import kharitonov_polynomials, kharitonov_test


def random_case(rng):
    """Random positive gains, distinct filter time constants, a plant within +/- 30 %, an angle."""
    gains = CCCGains(Kpx=rng.uniform(50, 300), Kix=rng.uniform(0, 2), Kdx=rng.uniform(0, 1),
                     Kpy=rng.uniform(50, 300), Kiy=rng.uniform(0, 2), Kdy=rng.uniform(0, 1),
                     Kpc=rng.uniform(0, 300), Kic=rng.uniform(0, 2), Kdc=rng.uniform(0, 1),
                     tau_dx=rng.uniform(0.002, 0.02), tau_dy=rng.uniform(0.002, 0.02),
                     tau_dc=rng.uniform(0.002, 0.02))
    scale = rng.uniform(0.7, 1.3, 4)
    plant = XYPlant(PLANT.n_x * scale[0], PLANT.m_x * scale[1], PLANT.n_y * scale[2],
                    PLANT.m_y * scale[3])
    return gains, plant, rng.uniform(0, 90)


def test_printed_alpha_is_the_characteristic_polynomial_of_the_block_diagram():
    # the blocks (one CCC, three integrators) differ from eq. 11 by a hidden mode at 0 instead
    # of eq. 11's hidden CCC filter mode: det(sI - A_blocks) (s + 1/tau_dc) = s P_eq12(s)
    rng = np.random.default_rng(2)
    for _ in range(10):
        gains, plant, theta = random_case(rng)
        A = closed_loop_blocks(gains, theta, plant).A
        assert A.shape == (10, 10)
        p12 = characteristic_polynomial(gains, theta, plant)
        for s in (37.0 + 210.0j, -150.0 + 40.0j, 900.0j, 3.0 + 0.5j):
            lhs = np.linalg.det(s * np.eye(10) - A) * (s + 1 / gains.tau_dc)
            rhs = s * np.polyval(p12, s)
            assert abs(lhs - rhs) <= 1e-9 * abs(rhs)
        assert abs(np.polyval(p12, -1 / gains.tau_dc)) <= 1e-9 * np.polyval(np.abs(p12),
                                                                          1 / gains.tau_dc)


def test_eq11_has_the_transfer_matrix_of_the_block_diagram():
    rng = np.random.default_rng(3)
    for _ in range(5):
        gains, plant, theta = random_case(rng)
        blocks = closed_loop_blocks(gains, theta, plant)
        model = eq11_system(gains, theta, plant)
        for w in (0.3, 10.0, 150.0, 2000.0):
            g_blocks, g_model = blocks(1j * w), model(1j * w)
            assert np.max(np.abs(g_blocks - g_model)) <= 1e-8 * np.max(np.abs(g_blocks))


def test_coefficients_match_the_printed_closed_forms():
    rng = np.random.default_rng(4)
    gains, plant, theta_deg = random_case(rng)
    k = eq11_coefficients(gains, theta_deg, plant)
    g = gains
    th = math.radians(theta_deg)
    s, c = math.sin(th), math.cos(th)
    tx, ty, tc = g.tau_dx, g.tau_dy, g.tau_dc
    printed = {
        ("a", 0): plant.n_x * (g.Kix + g.Kic * (1 - c ** 2)) / (tx * tc),
        ("a", 4): plant.m_x + (tx + tc) / (tx * tc),
        ("b", 0): -plant.n_x * g.Kic * s * c / (tx * tc),
        ("b", 3): -plant.n_x * (g.Kpc * tc + g.Kdc) * s * c / tc,
        ("c", 0): plant.n_x * (g.Kix + g.Kic * (1 - c ** 2)) / (tx * tc),
        ("c", 3): plant.n_x * (tc * (g.Kpx * tx + g.Kdx) + tx * (g.Kpc * tc + g.Kdc) * (1 - c ** 2))
        / (tx * tc),
        ("d", 0): -plant.n_x * g.Kic * s * c / (tx * tc),
        ("d", 3): -plant.n_x * (g.Kpc * tc + g.Kdc) * s * c / tc,
        ("e", 0): plant.n_y * (g.Kiy + g.Kic * c ** 2) / (ty * tc),
        ("e", 4): plant.m_y + (ty + tc) / (ty * tc),
        ("f", 0): -plant.n_y * g.Kic * s * c / (ty * tc),
        ("f", 3): -plant.n_y * (g.Kpc * tc + g.Kdc) * s * c / tc,
        ("g", 0): plant.n_y * (g.Kiy + g.Kic * c ** 2) / (ty * tc),
        ("g", 3): plant.n_y * (tc * (g.Kpy * ty + g.Kdy) + ty * (g.Kpc * tc + g.Kdc) * c ** 2)
        / (ty * tc),
        ("h", 0): -plant.n_y * g.Kic * s * c / (ty * tc),
        ("h", 3): -plant.n_y * (g.Kpc * tc + g.Kdc) * s * c / tc,
    }
    for (name, i), value in printed.items():
        assert getattr(k, name)[i] == pytest.approx(value, rel=1e-12), (name, i)


def test_equation_12_roots_agree_with_the_well_scaled_block_model():
    # the slow root near -Ki/Kp decides every stability verdict; check np.roots of the
    # degree-10 polynomial against the eigenvalues of the physically scaled block model
    for gains in GAIN_SETS.values():
        roots = np.sort_complex(np.roots(characteristic_polynomial(gains, 45.0)))
        eig = np.linalg.eigvals(closed_loop_blocks(gains, 45.0).A)
        eig = eig[np.abs(eig) > 1e-9]     # drop the hidden integrator mode
        assert np.max(roots.real) == pytest.approx(np.max(eig.real), rel=1e-6)


def test_expm_agrees_with_scipy():
    A, B, C = ccc.eq11_matrices(eq11_coefficients(GAIN_SETS["trial"], 30.0))
    balanced, _ = matrix_balance(A, permute=False, separate=True)
    for dt in (1e-4, 3e-3):
        assert np.allclose(ccc._expm(balanced * dt), expm(balanced * dt), rtol=1e-11,
                           atol=1e-13)


def test_a_stack_of_exponentials_is_each_matrix_exponentiated_alone():
    from cosim.design import contour_paths
    rng = np.random.default_rng(3)
    # norms from 1e-4 to 1e3: from no squaring to a dozen, in one stack
    stack = np.array([rng.normal(size=(14, 14)) * scale for scale in (1e-4, 0.3, 2.0, 70.0)]
                     + [contour_paths.loop_matrix(GAIN_SETS["trial"], 0.7) * 1e-4])
    together = ccc.expm_stack(stack)
    for matrix, result in zip(stack, together):
        assert np.array_equal(result, ccc._expm(matrix))
        assert np.allclose(result, expm(matrix), rtol=1e-10, atol=1e-12 * np.abs(result).max())


def test_settling_and_overshoot_definitions_on_known_responses():
    t = np.linspace(0, 0.2, 2001)
    tau = 0.01
    first_order = 1 - np.exp(-t / tau)
    assert settling_time(t, first_order) == pytest.approx(tau * math.log(50), rel=1e-4)
    assert overshoot_pct(first_order) < 0
    zeta, wn = 0.5, 300.0
    wd = wn * math.sqrt(1 - zeta ** 2)
    second_order = 1 - np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta / math.sqrt(1 - zeta ** 2)
                                                 * np.sin(wd * t))
    expected = 100 * math.exp(-math.pi * zeta / math.sqrt(1 - zeta ** 2))
    assert overshoot_pct(second_order) == pytest.approx(expected, rel=1e-3)
    assert settling_time(t, np.zeros_like(t)) == math.inf
    # monotone: eq. 15 and the 2 % band agree; 16 % overshoot or a later dip: the band is later
    assert band_settling_time(t, first_order) == pytest.approx(tau * math.log(50), rel=1e-4)
    peak_time = math.pi / wd
    assert settling_time(t, second_order) < peak_time < band_settling_time(t, second_order)
    dip = first_order - 0.05 * np.exp(-((t - 0.08) / 0.005) ** 2)
    assert settling_time(t, dip) == pytest.approx(tau * math.log(50), rel=1e-3)
    assert band_settling_time(t, dip) > 0.08


def test_contour_error_settles_at_the_quasi_steady_value():
    # before the slow integrators act, each axis obeys K_p e - C_x K_pc eps = m v / n:
    # eps_ss = cos(th) sin(th)-weighted mismatch of the two axes' velocity errors
    th = math.radians(45.0)
    v = 50.0
    for gains in GAIN_SETS.values():
        ax = PLANT.m_x * v * math.cos(th) / PLANT.n_x
        ay = PLANT.m_y * v * math.sin(th) / PLANT.n_y
        s, c = math.sin(th), math.cos(th)
        # solve K_px e_x - s K_pc eps = ax, K_py e_y + c K_pc eps = ay, eps = -s e_x + c e_y
        M = np.array([[gains.Kpx, 0, -s * gains.Kpc], [0, gains.Kpy, c * gains.Kpc],
                      [-s, c, -1.0]])
        eps_ss = np.linalg.solve(M, [ax, ay, 0.0])[2]
        _, eps = linear_contour_error(gains)
        assert eps[-1] == pytest.approx(eps_ss, rel=0.01)


def test_step_response_converges_to_one_and_coupling_grows_with_angle():
    t, x85, y85 = step_responses(GAIN_SETS["trial"], 85.0)
    _, x5, y5 = step_responses(GAIN_SETS["trial"], 5.0)
    assert abs(x85[-1] - 1) < 1e-3 and abs(y5[-1] - 1) < 1e-3
    # near 90 deg the CCC adds to the x loop, near 0 deg to the y loop (section 5.1)
    assert overshoot_pct(x85) > overshoot_pct(x5)
    assert overshoot_pct(y5) > overshoot_pct(y85)


def test_uncoupled_design_is_independent_of_the_angle():
    gains = GAIN_SETS["uncoupled"]
    a = characteristic_polynomial(gains, 0.0)
    for theta in (30.0, 90.0):
        assert np.allclose(characteristic_polynomial(gains, theta), a, rtol=1e-12)


def test_alpha_is_affine_in_sin2_theta_and_the_bounds_are_exact():
    gains = GAIN_SETS["trial"]
    u = np.array([0.1, 0.5, 0.8])
    alpha = printed_alpha(eq11_coefficients(gains, np.degrees(np.arcsin(np.sqrt(u)))))
    slope = (alpha[1] - alpha[0]) / (u[1] - u[0])
    assert np.allclose(alpha[2], alpha[0] + slope * (u[2] - u[0]), rtol=1e-10)

    lower, upper = alpha_bounds(gains)
    rng = np.random.default_rng(5)
    scale = 1 + 0.07 * rng.uniform(-1, 1, (4, 4000))
    sampled = printed_alpha(eq11_coefficients(
        gains, rng.uniform(0, 90, 4000), PLANT, n_x=PLANT.n_x * scale[0],
        m_x=PLANT.m_x * scale[1], n_y=PLANT.n_y * scale[2], m_y=PLANT.m_y * scale[3]))
    tol = 1e-12 * np.maximum(np.abs(lower), np.abs(upper))
    assert np.all(sampled >= lower - tol) and np.all(sampled <= upper + tol)
    # samples approach every bound: no bound is looser than the spread of the samples suggests
    spread = upper - lower
    assert np.all(sampled.max(axis=0) >= upper - 0.2 * spread)
    assert np.all(sampled.min(axis=0) <= lower + 0.2 * spread)


def test_kharitonov_polynomials_follow_the_period_four_pattern():
    lower = np.arange(6) * 10.0 + 1.0
    upper = lower + 0.5
    polys = kharitonov_polynomials(lower, upper)
    #               q0  q1  q2  q3  q4  q5
    expected = {"K1": "--++--", "K2": "++--++", "K3": "+--++-", "K4": "-++--+"}
    for name, signs in expected.items():
        want = [upper[i] if sign == "+" else lower[i] for i, sign in enumerate(signs)]
        assert np.array_equal(polys[name], want)


def test_kharitonov_on_textbook_intervals():
    # (s + 1)^3 = 1 + 3 s + 3 s^2 + s^3 is Hurwitz; a narrow box stays so, a wide one does not
    nominal = np.array([1.0, 3.0, 3.0, 1.0])
    assert kharitonov_test(nominal * 0.95, nominal * 1.05).robustly_stable
    # a0 up to 12 > a1 a2 = 9 breaks the third-order Hurwitz condition a1 a2 > a0 a3
    assert not kharitonov_test(nominal, np.array([12.0, 3.0, 3.0, 1.0])).robustly_stable
    with pytest.raises(ValueError, match="lower must be <= upper"):
        kharitonov_test(nominal * 1.1, nominal)


@pytest.mark.parametrize("name", sorted(GAIN_SETS))
def test_kharitonov_verdict_agrees_with_sampled_plants(name):
    gains = GAIN_SETS[name]
    result = kharitonov_analysis(gains)
    assert set(result.roots) == {"K1", "K2", "K3", "K4"}
    assert all(r.shape == (10,) for r in result.roots.values())
    rng = np.random.default_rng(6)
    worst = -math.inf
    for _ in range(60):
        scale = 1 + 0.07 * rng.uniform(-1, 1, 4)
        plant = XYPlant(PLANT.n_x * scale[0], PLANT.m_x * scale[1], PLANT.n_y * scale[2],
                        PLANT.m_y * scale[3])
        worst = max(worst, max_real_part(gains, rng.uniform(0, 90), plant))
    if result.robustly_stable:
        assert worst < 0
    assert result.robustly_stable   # the paper's three sets are robustly stable


def test_kharitonov_is_only_sufficient_and_unstable_gains_are_reported():
    # large axis derivative gains: every sampled plant is stable, the interval box is not
    conservative = replace(GAIN_SETS["trial"], Kdx=20.0, Kdy=20.0)
    assert max_real_part(conservative, 45.0) < 0
    assert not kharitonov_analysis(conservative).robustly_stable

    unstable = replace(GAIN_SETS["trial"], Kpc=-150.0)
    kh = kharitonov_analysis(unstable)
    assert not kh.robustly_stable and math.isfinite(kh.worst_real_part) and kh.worst_real_part > 0
    metrics = model_metrics(unstable)
    assert not metrics.stable and metrics.max_real_part > 0
    assert metrics.settling_x_s == math.inf and metrics.max_contour_error_mm == math.inf
    values = model_metrics(unstable, finite_horizon=True).as_dict()
    assert all(not (isinstance(v, float) and math.isnan(v)) for v in values.values())
    _, eps = linear_contour_error(unstable)
    assert np.all(np.isfinite(eps))


@pytest.mark.parametrize("make, match", [
    (lambda: XYPlant(n_x=0.0), r"n_x must be in \(0, inf\)"),
    (lambda: XYPlant(m_y=-3.0), r"m_y must be in \(0, inf\)"),
    (lambda: replace(GAIN_SETS["trial"], tau_dc=-0.01), r"tau_dc must be in \(0, inf\) s"),
    (lambda: replace(GAIN_SETS["trial"], Kpx=float("nan")), "Kpx must be a finite number"),
    (lambda: eq11_coefficients(GAIN_SETS["trial"], 91.0), r"theta_deg must be in \[0, 90\]"),
    (lambda: eq11_coefficients(GAIN_SETS["trial"], -1.0), r"theta_deg must be in \[0, 90\]"),
    (lambda: linear_contour_error(GAIN_SETS["trial"], 45.0, 0.0),
     r"feedrate_m_per_min must be in \(0, inf\) m/min"),
    (lambda: model_metrics(GAIN_SETS["trial"], feedrate_m_per_min=-3.0),
     r"feedrate_m_per_min must be in \(0, inf\)"),
    (lambda: alpha_bounds(GAIN_SETS["trial"], uncertainty=1.5), r"uncertainty must be in \[0, 1\)"),
    (lambda: tune(max_overshoot_pct=-1.0), r"max_overshoot_pct must be in \[0, inf\)"),
    (lambda: tune(free=("Kzz",)), "free must name gains"),
])
def test_bad_input_raises(make, match):
    with pytest.raises(ValueError, match=match):
        make()


@pytest.fixture(scope="module")
def tuning():
    return tune()


def test_sqp_result_satisfies_its_constraints_and_improves(tuning):
    assert tuning.success, tuning.message
    assert tuning.feasible, tuning.constraints
    # constraints re-checked independently of the optimiser's bookkeeping
    assert kharitonov_analysis(tuning.gains).robustly_stable
    m = tuning.metrics
    assert m.stable
    assert m.overshoot_x85_pct <= tuning.max_overshoot_pct + 1e-9
    assert m.overshoot_y5_pct <= tuning.max_overshoot_pct + 1e-9
    x = tuning.gains.design_vector()
    for value, name in zip(x, CCCGains.DESIGN_VARIABLES):
        low, high = DEFAULT_BOUNDS[name]
        assert low - 1e-9 <= value <= high + 1e-9, name
    assert tuning.objective < 0.9
    assert m.max_contour_error_mm < tuning.initial_metrics.max_contour_error_mm
    assert tuning.n_evaluations > 10 and tuning.wall_time_s < 30


def test_reduced_sqp_from_trial_gains_respects_overshoot():
    # the trial-and-error CCC overshoots at 85/5 deg; tuning only the CCC gains must fix that
    result = tune(initial=GAIN_SETS["trial"], free=("Kpc", "Kdc", "Kic"))
    assert result.feasible, result.constraints
    assert result.metrics.overshoot_y5_pct <= result.max_overshoot_pct + 1e-9
    assert result.gains.Kpx == GAIN_SETS["trial"].Kpx


def test_design_rows(tuning):
    rows = design_rows(tuning)
    names = {row.metric for row in rows}
    for gain_set in ("uncoupled", "trial", "paper_optimal", "ours"):
        for metric in ("linear45.max_contour_error", "settling_x", "settling_y",
                       "overshoot_x85", "overshoot_y5"):
            assert f"ccc.{metric}.{gain_set}.model" in names
        assert f"ccc.kharitonov.{gain_set}" in names
    for row in rows:
        assert not (isinstance(row.ours, float) and math.isnan(row.ours)), row.metric
    by_name = {row.metric: row for row in rows}
    assert by_name["ccc.linear45.max_contour_error.uncoupled.model"].paper == 0.0138
    assert by_name["ccc.kharitonov.ours"].ours == "stable"


def test_continuous_path_runs_are_eq11_on_a_line_and_an_ode_solver_on_the_polygon():
    from scipy.integrate import solve_ivp

    from cosim.design import contour_paths
    gains = GAIN_SETS["paper_optimal"]
    # a 45 deg line: the block realisation integrated exactly equals eq. 11's companion form
    line = contour_paths.run_path(gains, [contour_paths.Segment((0.0, 0.0), math.pi / 4, 0.2, 50.0)])
    eps = (-(line.xc - line.xp) + (line.yc - line.yp)) * math.sin(math.pi / 4)
    _, eps_eq11 = linear_contour_error(gains)
    assert np.max(np.abs(eps - eps_eq11)) < 1e-9
    # the first 40 chords of the 1024-gon: an adaptive ODE solver, segment by segment
    segments = contour_paths.polygon_segments()[:40]
    run = contour_paths.run_path(gains, segments)
    state, t0, ends = np.zeros(14), 0.0, []
    for segment in segments:
        A = contour_paths.loop_matrix(gains, segment.theta)
        state[10:12] = segment.start
        state[12:14] = segment.speed * math.cos(segment.theta), segment.speed * math.sin(segment.theta)
        solution = solve_ivp(lambda t, z: A @ z, (t0, t0 + segment.duration), state, method="Radau",
                             rtol=1e-10, atol=1e-13)
        state, t0 = solution.y[:, -1], t0 + segment.duration
        ends.append((t0, state[0], state[2]))
    for t_end, x_end, y_end in ends[::8]:
        k = int(np.argmin(np.abs(run.time - t_end)))
        if abs(run.time[k] - t_end) < 1e-9:
            assert run.xp[k] == pytest.approx(x_end, abs=1e-8)
            assert run.yp[k] == pytest.approx(y_end, abs=1e-8)
    # the run's samples are on the 0.1 ms grid and cover the path
    assert np.allclose(np.diff(run.time), contour_paths.SAMPLE_S)
    assert run.time[-1] <= t0 < run.time[-1] + contour_paths.SAMPLE_S


def test_the_overshoot_horizon_holds_the_peak(tuning):
    """Max over OVERSHOOT_HORIZON_S equals the max over 20 s, from python-control's simulation of
    the well-scaled block model (not the doubling of _sampled_outputs)."""
    import control as ct

    from cosim.design.ccc import OVERSHOOT_HORIZON_S
    for gains in (*GAIN_SETS.values(), tuning.gains):
        for angle, index in ((85.0, 0), (5.0, 1)):
            loop = closed_loop_blocks(gains, angle)
            long = np.arange(0.0, 20.0, 1e-3)
            response = ct.step_response(loop, T=long, input=index, output=index).outputs
            _, x, y = step_responses(gains, angle, horizon=OVERSHOOT_HORIZON_S)
            ours = (x if index == 0 else y).max()
            # nothing after the horizon rises above the peak inside it
            assert response[long > OVERSHOOT_HORIZON_S].max() <= ours + 1e-9
