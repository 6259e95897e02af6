"""Paper 001: root-locus PID design (pysrc/cosim/design/pid.py) and the shaped input (models/shaped_input.py)."""
import dataclasses
import importlib.util
import sys
from pathlib import Path

import control
import numpy as np
import pytest
from scipy import integrate

from cosim.design import pid

_MODELS = Path(__file__).resolve().parents[1] / "models"
_spec = importlib.util.spec_from_file_location("shaped_input", _MODELS / "shaped_input.py")
shaped = importlib.util.module_from_spec(_spec)
sys.modules.setdefault("shaped_input", shaped)
_spec.loader.exec_module(shaped)

BENCH = pid.BENCHMARK
ZERO = pid.BENCHMARK_ZERO


# ---- plant -------------------------------------------------------------------------------

def test_benchmark_transfer_functions_are_eq_21():
    gp1, gp2 = pid.plant_transfer_functions(BENCH)
    num, den = gp1.num[0][0], gp1.den[0][0]
    np.testing.assert_allclose(num / den[0], [1.0, 0.0, 1.0])
    np.testing.assert_allclose(den / den[0], [1.0, 0.0, 2.0, 0.0, 0.0])
    np.testing.assert_allclose(gp2.num[0][0] / gp2.den[0][0][0], [1.0])
    np.testing.assert_allclose(gp2.den[0][0] / gp2.den[0][0][0], [1.0, 0.0, 1.0])


def _state_space_from_parameters(p):
    """The TwoMassPlant equations written out independently: walls k1/c1 and k3/c3, coupling k2/c2."""
    m = np.diag([p["m1"], p["m2"]])
    k = np.array([[p["k1"] + p["k2"], -p["k2"]], [-p["k2"], p["k2"] + p["k3"]]])
    c = np.array([[p["c1"] + p["c2"], -p["c2"]], [-p["c2"], p["c2"] + p["c3"]]])
    minv = np.linalg.inv(m)
    a = np.block([[np.zeros((2, 2)), np.eye(2)], [-minv @ k, -minv @ c]])
    b = np.concatenate([np.zeros(2), minv @ np.array([p["M"], 0.0])])[:, None]
    return a, b


@pytest.mark.parametrize("frequency_error, gain_error", [(0.0, 0.0), (20.0, 0.0), (-20.0, -20.0)])
def test_parameter_set_reproduces_eq_5(frequency_error, gain_error):
    plant = pid.actual_plant(pid.HEAVY_TOOL, frequency_error, gain_error)
    a, b = _state_space_from_parameters(pid.two_mass_plant_parameters(plant))
    gp1, gp2 = pid.plant_transfer_functions(plant)
    for w in [3.0, 37.0, 80.0, 250.0]:
        x = np.linalg.solve(1j * w * np.eye(4) - a, b)[:, 0]
        assert x[0] == pytest.approx(complex(gp1(1j * w)), rel=1e-9)
        assert x[1] / x[0] == pytest.approx(complex(gp2(1j * w)), rel=1e-9)
    # eq. 4: the natural frequency scales, the damping ratio and the mass ratio stay.
    assert plant.omega_n == pytest.approx(pid.HEAVY_TOOL.omega_n * (1 + frequency_error / 100))
    assert plant.zeta == pytest.approx(pid.HEAVY_TOOL.zeta)
    assert plant.gain == pytest.approx(1 + gain_error / 100)


def test_plant_zero_is_omega_12():
    assert abs(BENCH.zero) == pytest.approx(1.0)
    assert abs(pid.HEAVY_TOOL.zero) == pytest.approx(pid.HEAVY_TOOL.omega_n / np.sqrt(1 + 4.0))


# ---- stability crossings -------------------------------------------------------------------

@pytest.mark.parametrize("plant, zero", [(pid.LIGHT_TOOL, -20 + 50j), (pid.LIGHT_TOOL, -20 + 120j),
                                         (pid.HEAVY_TOOL, -20 + 120j), (BENCH, ZERO),
                                         (pid.actual_plant(pid.HEAVY_TOOL, -20.0), -20 + 120j),
                                         (dataclasses.replace(BENCH, k=0.9), ZERO)])
def test_stability_crossing_puts_a_pole_on_the_imaginary_axis(plant, zero):
    crossings = pid.stability_crossings(plant, zero)
    assert crossings
    for c in crossings:
        poles = pid.closed_loop_poles(plant, zero, c.gain)
        assert np.min(np.abs(poles - 1j * c.omega)) < 1e-7 * c.omega
    k_min = pid.min_stable_gain(plant, zero)
    assert max(pid.closed_loop_poles(plant, zero, k_min * (1 + 1e-6)).real) < 0
    assert max(pid.closed_loop_poles(plant, zero, k_min * (1 - 1e-6)).real) > 0
    # No stability change was missed: the spectral abscissa keeps its sign above k_min.
    for k in np.geomspace(k_min * 1.001, k_min * 1e3, 300):
        assert max(pid.closed_loop_poles(plant, zero, k).real) < 0


def test_section_31_numbers_three_crossings():
    gains = sorted(pid.LIGHT_TOOL.m1 * c.gain for c in pid.stability_crossings(pid.LIGHT_TOOL, -20 + 120j))
    np.testing.assert_allclose(gains, [15.6, 49.1, 57.4], rtol=2e-3)
    assert pid.LIGHT_TOOL.m1 * pid.min_stable_gain(pid.LIGHT_TOOL, -20 + 50j) == pytest.approx(20.0, rel=2e-3)


def test_section_31_heavy_tool_frequency_and_gain_errors():
    zero = -20 + 120j
    kd = lambda plant: pid.robust_min_stable_kd([plant], zero)
    assert kd(pid.HEAVY_TOOL) == pytest.approx(30.8, rel=1e-3)
    assert kd(pid.actual_plant(pid.HEAVY_TOOL, 20.0)) == pytest.approx(56.44, rel=1e-3)
    assert kd(pid.actual_plant(pid.HEAVY_TOOL, -20.0)) == pytest.approx(15.04, rel=1e-3)
    # A gain error does not move the locus: the K_D needed is exactly K_Dmin / g_a.
    assert kd(pid.actual_plant(pid.HEAVY_TOOL, 0.0, -20.0)) == pytest.approx(kd(pid.HEAVY_TOOL) / 0.8)


def test_benchmark_stability_gains():
    assert pid.min_stable_gain(BENCH, ZERO) == pytest.approx(0.988, abs=5e-4)
    assert pid.min_stable_gain(dataclasses.replace(BENCH, k=0.9), ZERO) == pytest.approx(1.021, abs=5e-4)


# ---- closeness (eqs. 19-20) -------------------------------------------------------------------

def test_closeness_gain_meets_magnitude_and_angle_conditions():
    result = pid.min_closeness_gain(BENCH, ZERO, 10.0)
    pole = pid.least_damped_pole(pid.closed_loop_poles(BENCH, ZERO, result.gain))
    assert abs(pole) == pytest.approx(0.9 * abs(BENCH.zero), rel=1e-9)
    loop = pid.loop_transfer_function(BENCH, ZERO)
    assert np.degrees(np.angle(complex(loop(pole)))) == pytest.approx(180.0, abs=1e-6) or \
        np.degrees(np.angle(complex(loop(pole)))) == pytest.approx(-180.0, abs=1e-6)
    assert abs(complex(loop(pole))) * result.gain == pytest.approx(1.0, rel=1e-9)
    # Just below, the least-damped pole is still outside the band: this is the smallest gain.
    below = pid.least_damped_pole(pid.closed_loop_poles(BENCH, ZERO, result.gain * (1 - 1e-5)))
    assert abs(below) < 0.9
    assert all(abs(pid.least_damped_pole(pid.closed_loop_poles(BENCH, ZERO, k))) < 0.9
               for k in np.linspace(1.03, result.gain * 0.999, 200))


def test_circle_points_lie_on_the_locus_and_circles():
    crossings = pid.closeness_crossings(BENCH, ZERO, 10.0)
    assert len(crossings) == 3  # P_C1, P_C2, P_C3 of Fig. 11
    assert crossings[0].least_damped and not any(c.least_damped for c in crossings[1:])
    for c in crossings:
        assert abs(c.pole) == pytest.approx(c.radius, rel=1e-12)
        poles = pid.closed_loop_poles(BENCH, ZERO, c.gain)
        assert np.min(np.abs(poles - c.pole)) < 1e-7


def test_benchmark_design_and_paper_gain():
    design = pid.benchmark_design()
    assert design.kl_stability == pytest.approx(1.0207, abs=1e-4)
    assert design.kl == pytest.approx(design.kl_closeness.gain)
    assert design.kd == pytest.approx(design.kl * BENCH.m1)
    gc = pid.controller_transfer_function(design.kd, ZERO)
    np.testing.assert_allclose(gc.num[0][0], design.kd * np.array([1.0, 0.8, 0.32]))
    np.testing.assert_allclose(gc.den[0][0], [1.0, 0.0])
    # The paper's numbers are those of its K_L = 4.70.
    at_paper = pid.dominant_pole(BENCH, ZERO, 4.70)
    assert at_paper.pole == pytest.approx(complex(-0.0756, 0.9016), abs=1e-4)
    assert at_paper.theta_deg == pytest.approx(85.2, abs=0.05)
    assert at_paper.omega_c == pytest.approx(0.9048, abs=1e-4)
    assert at_paper.omega_r == pytest.approx(0.8984, abs=1e-4)
    closed = control.feedback(gc * pid.plant_transfer_functions(BENCH)[0], 1)
    assert np.max(np.real(closed.poles())) < 0


def test_design_rows_cover_the_printed_numbers():
    rows = {r.metric: r for r in pid.design_rows()}
    for metric in ["klmin_stability", "klmin_spring_error", "closeness_gain", "kd", "pc1_real",
                   "pc1_imag", "theta_c", "omega_c", "omega_r"]:
        assert f"pid.benchmark.{metric}" in rows
    for metric in ["light_tool.zero_50.klmin", "light_tool.zero_120.k1", "light_tool.zero_120.k2",
                   "light_tool.zero_120.k3", "heavy_tool.zero_120.klmin", "heavy_tool.freq_p20.klmin",
                   "heavy_tool.freq_m20.klmin", "heavy_tool.gain_m20.paper_rule",
                   "benchmark.klmin_stability", "benchmark.klmin_spring_error"]:
        key = f"pid.sec31.{metric}" if not metric.startswith("benchmark") else f"pid.{metric}"
        assert rows[key].status == "reproduced", key
    # where a reading the paper states misses its own number, the paper contradicts itself
    for metric in ["heavy_tool.gain_m20.klmin", "heavy_tool.zero_50.klmin", "heavy_tool.freq_p30.klmin",
                   "heavy_tool.freq_m30.klmin", "heavy_tool.zero_50.freq_p20.klmin",
                   "light_tool.zero_50.kl_eq14", "fig7_caption.kl"]:
        assert rows[f"pid.sec31.{metric}"].status == "paper_inconsistent", metric
    for metric in ["closeness_gain", "kd", "kp", "ki", "pc1_real", "omega_c", "omega_gap"]:
        assert rows[f"pid.benchmark.{metric}"].status == "paper_inconsistent", metric


def test_controller_at_the_paper_gain_and_the_omega_gap_to_its_printed_digit():
    rows = {r.metric: r for r in pid.design_rows()}
    # independent: K_D (s - z)(s - conj z) expanded, z = -0.4 + 0.4i, K_D = m1 K_L = 4.70
    kd, kp, ki = 4.70 * np.real(np.poly([-0.4 + 0.4j, -0.4 - 0.4j]))
    for name, value in (("kd", kd), ("kp", kp), ("ki", ki)):
        assert rows[f"pid.benchmark.at_paper_gain.{name}"].ours == pytest.approx(value, rel=1e-12)
        assert rows[f"pid.benchmark.at_paper_gain.{name}"].status == "reproduced"
    assert rows["pid.benchmark.kd"].ours < 4.6
    # the gap at our gain rounds to 0.8 (printed 0.7); at the paper's gain to 0.7
    assert round(rows["pid.benchmark.omega_gap"].ours, 1) == 0.8
    assert rows["pid.benchmark.omega_gap"].status == "paper_inconsistent"
    assert rows["pid.benchmark.at_paper_gain.omega_gap"].status == "reproduced"


def test_the_other_readings_of_eq_19_and_their_gains():
    rows = {r.metric: r for r in pid.design_rows()}
    # independent of the brentq: closed-loop poles of D + K N at each row's gain
    numerator = np.polymul([1.0, 0.8, 0.32], [1.0, 0.0, 1.0])
    denominator = np.polymul([1.0, 0.0, 0.0, 0.0], [1.0, 0.0, 2.0])
    for name, quantity, target in (("omega_r_0p9", "omega_r", 0.9),
                                   ("relative_to_pcl", "omega_c", 1 / 1.1),
                                   ("printed_omega_c", "omega_c", 0.9048)):
        gain = rows[f"pid.benchmark.closeness_gain.{name}"].ours
        poles = np.roots(np.polyadd(denominator, gain * numerator))
        upper = poles[poles.imag > 1e-9]
        pole = upper[np.argmin(-upper.real / np.abs(upper))]
        zeta = -pole.real / abs(pole)
        value = abs(pole) * (np.sqrt(1 - 2 * zeta**2) if quantity == "omega_r" else 1.0)
        assert value == pytest.approx(target, rel=1e-9), name
    # only the printed omega_c leads back to 4.70; omega_r = 0.9 and |P| = 1/1.1 do not
    assert rows["pid.benchmark.closeness_gain.printed_omega_c"].status == "reproduced"
    for name in ("omega_r_0p9", "relative_to_pcl"):
        assert rows[f"pid.benchmark.closeness_gain.{name}"].status == "differs"
        assert rows[f"pid.benchmark.closeness_gain.{name}"].ours > 4.70


def test_fig7_caption_gain_is_none_of_the_loci_gains_and_unstable():
    rows = {r.metric: r for r in pid.design_rows()}
    assert rows["pid.sec31.fig7_caption.mass_ratio"].status == "reproduced"
    for zero in (complex(-20, 50), complex(-20, 120)):
        for crossing in pid.stability_crossings(pid.HEAVY_TOOL, zero):
            assert abs(pid.HEAVY_TOOL.m1 * crossing.gain - 5.834) > 0.5
            assert abs(crossing.gain - 5.834) > 0.5
    # independent: the caption's K_L with the caption's zero, as a python-control feedback loop
    loop = control.tf(*pid._loop_polynomials(pid.HEAVY_TOOL, complex(-20, 50)))
    closed = control.feedback(5.834 * loop, 1)
    assert np.max(closed.poles().real) == pytest.approx(rows["pid.sec31.fig7_caption.largest_real_part"].ours,
                                                        rel=1e-6)
    assert rows["pid.sec31.fig7_caption.largest_real_part"].ours > 0


def test_gain_for_pole_frequency_refuses_a_target_it_does_not_cross():
    with pytest.raises(ValueError, match="does not cross"):
        pid.gain_for_pole_frequency(BENCH, ZERO, 2.0, (1.1, 18.8))


# ---- bad input -------------------------------------------------------------------------------

@pytest.mark.parametrize("gamma", [0.0, 100.0, -5.0, 150.0, float("nan")])
def test_gamma_outside_range(gamma):
    with pytest.raises(ValueError, match=r"gamma_pct must lie in \(0, 100\)"):
        pid.min_closeness_gain(BENCH, ZERO, gamma)


@pytest.mark.parametrize("zero", [0.4 + 0.4j, 0.0 + 1.0j])
def test_zero_in_right_half_plane(zero):
    with pytest.raises(ValueError, match="zero must lie in the open left half plane"):
        pid.design_pid(BENCH, zero, 10.0)


@pytest.mark.parametrize("field, value", [("m1", 0.0), ("m2", -1.0), ("k", 0.0), ("b", -0.1),
                                          ("gain", 0.0)])
def test_bad_plant(field, value):
    with pytest.raises(ValueError, match=rf"{field} must lie in"):
        dataclasses.replace(BENCH, **{field: value})


def test_frequency_error_range():
    with pytest.raises(ValueError, match=r"frequency_error_pct must lie in \(-100, inf\)"):
        pid.actual_plant(BENCH, -100.0)


def test_infeasible_design_says_how_close_it_got():
    # Zero nearer the axis than Z_P: the least-damped pole ends at the zero, |z| = 50 far from 89.4.
    with pytest.raises(pid.NoFeasibleGainError, match="closest stable one") as info:
        pid.min_closeness_gain(pid.LIGHT_TOOL, -1 + 50j, 10.0)
    assert 0.5 < info.value.closest_value < 0.9
    # Zero in region II of an undamped plant: the branch into +/-j stays right of the axis.
    with pytest.raises(pid.NoFeasibleGainError, match="makes the loop stable"):
        pid.min_stable_gain(BENCH, -0.4 + 3j)


def test_figure_11_is_written(tmp_path):
    path = tmp_path / "fig11.png"
    pid.figure_11(path)
    assert path.stat().st_size > 10_000


# ---- shaped input ----------------------------------------------------------------------------

@pytest.fixture(scope="module")
def benchmark_profiles():
    profile = shaped.shaped_input(omega_0=1.0, gamma_pct=10.0, n_frequencies=11, travel=10.0,
                                  peak_force=0.05, mass=2.0)
    rival = shaped.bang_bang_input(travel=10.0, peak_force=0.05, mass=2.0)
    return profile, rival


def test_alphas_solve_tan_half_alpha():
    alphas = shaped.ramp_sine_alphas(12)
    np.testing.assert_allclose(np.tan(alphas / 2), alphas / 2, rtol=1e-9)
    assert np.all(np.diff(alphas) > np.pi)


def test_shaped_force_and_velocity_vanish_at_both_ends(benchmark_profiles):
    profile, _ = benchmark_profiles
    end = profile.move_time
    for t in [0.0, end]:
        assert abs(profile.force(t)) < 1e-12 * profile.peak_force
        assert abs(profile.velocity(t)) < 1e-12
    assert profile.position(end) == pytest.approx(10.0, rel=1e-10)
    assert profile.position(end + 30.0) == pytest.approx(10.0, rel=1e-10)
    assert profile.velocity(end + 30.0) == 0.0 and profile.force(end + 1.0) == 0.0
    assert profile.position(-1.0) == 0.0


def test_shaped_peak_and_move_time(benchmark_profiles):
    profile, rival = benchmark_profiles
    t = np.linspace(0.0, profile.move_time, 20001)
    assert np.max(np.abs(profile.force(t))) == pytest.approx(0.05, rel=1e-6)
    assert rival.move_time == pytest.approx(40.0)
    assert rival.move_time < profile.move_time < 1.5 * rival.move_time


def test_velocity_and_position_are_the_integrals_of_the_force(benchmark_profiles):
    profile, _ = benchmark_profiles
    t = np.linspace(0.0, profile.move_time, 40001)
    velocity = integrate.cumulative_trapezoid(profile.force(t), t, initial=0.0) / profile.mass
    np.testing.assert_allclose(profile.velocity(t), velocity, atol=1e-8)
    position = integrate.cumulative_trapezoid(velocity, t, initial=0.0)
    np.testing.assert_allclose(profile.position(t), position, atol=1e-6)
    assert profile.velocity(3.3) == pytest.approx(profile.velocity(np.array([3.3]))[0])


def test_spectrum_helper_matches_a_numeric_transform(benchmark_profiles):
    profile, rival = benchmark_profiles
    for p in benchmark_profiles:
        t = np.linspace(0.0, p.move_time, 200001)
        for w in [0.3, 1.0, 2.7]:
            numeric = abs(integrate.trapezoid(p.force(t) * np.exp(-1j * w * t), t))
            assert p.force_spectrum(w) == pytest.approx(numeric, rel=1e-3, abs=1e-6)


def test_spectrum_emptied_in_the_band(benchmark_profiles):
    profile, rival = benchmark_profiles
    band = np.linspace(0.9, 1.1, 401)
    assert np.max(profile.force_spectrum(band)) < 0.01 * np.max(rival.force_spectrum(band))
    # Outside the band the shaped force is not empty (the notch is where it was asked for).
    assert profile.force_spectrum(0.5) > 0.1 * rival.force_spectrum(0.5)


def _residual_after_move(profile, design, k, horizon=40.0):
    """Closed loop of Fig. 2: u = PID(r - x1) + F_ref, r the profile's position; max |x2 - x_f| after the move."""
    def rates(t, x):
        x1, x2, v1, v2, integral = x
        error = profile.position(t) - x1
        u = (design.kp * error + design.ki * integral + design.kd * (profile.velocity(t) - v1)
             + profile.force(t))
        return [v1, v2, (u - k * (x1 - x2)) / BENCH.m1, k * (x1 - x2) / BENCH.m2, error]

    end = profile.move_time
    after = np.linspace(end, end + horizon, 801)
    solution = integrate.solve_ivp(rates, (0.0, end + horizon), np.zeros(5), t_eval=after,
                                   rtol=1e-9, atol=1e-11, max_step=0.1)
    return np.max(np.abs(solution.y[1] - profile.travel))


@pytest.mark.parametrize("k", [1.0, 0.9])
def test_shaped_input_leaves_less_residual_vibration_in_the_loop(benchmark_profiles, k):
    """With the designed PID and the force as feedforward, x2 settles far closer to x_f after the
    shaped move than after the bang-bang one, also with the spring 10 % low."""
    design = pid.benchmark_design()
    profile, rival = benchmark_profiles
    shaped_residual = _residual_after_move(profile, design, k)
    assert shaped_residual < 0.2 * _residual_after_move(rival, design, k)
    assert shaped_residual < 1e-3 * profile.travel


def test_rho_trades_move_time_against_band_energy():
    kwargs = dict(omega_0=1.0, gamma_pct=10.0, n_frequencies=11, travel=10.0, peak_force=0.05, mass=2.0)
    mild, strong = shaped.shaped_input(rho=1.0, **kwargs), shaped.shaped_input(rho=1e4, **kwargs)
    band = np.linspace(0.9, 1.1, 201)
    assert strong.move_time > mild.move_time
    assert np.max(strong.force_spectrum(band)) < 0.1 * np.max(mild.force_spectrum(band))


def test_bang_bang_reaches_travel(benchmark_profiles):
    _, rival = benchmark_profiles
    assert rival.position(rival.move_time) == pytest.approx(10.0)
    assert rival.velocity(rival.move_time) == pytest.approx(0.0)
    assert rival.force_spectrum(0.0) == 0.0


@pytest.mark.parametrize("name, kwargs, message", [
    ("gamma", dict(gamma_pct=0.0), r"gamma_pct must lie in \(0, 100\)"),
    ("gamma", dict(gamma_pct=100.0), r"gamma_pct must lie in \(0, 100\)"),
    ("omega", dict(omega_0=-1.0), "omega_0 must be a finite number > 0"),
    ("n", dict(n_frequencies=0), r"n_frequencies must be an integer in \[1, 100\]"),
    ("terms", dict(n_terms=2.5), r"n_terms must be an integer in \[1, 20\]"),
    ("rho", dict(rho=-1.0), r"rho must be a finite number in \[0, 1e\+06\]"),
    ("travel", dict(travel=0.0), "travel must be a finite number > 0"),
    ("force", dict(peak_force=-0.05), "peak_force must be a finite number > 0"),
    ("mass", dict(mass=0.0), "mass must be a finite number > 0"),
])
def test_shaped_input_bad_input(name, kwargs, message):
    arguments = dict(omega_0=1.0, gamma_pct=10.0, n_frequencies=11, travel=10.0, peak_force=0.05,
                     mass=2.0)
    arguments.update(kwargs)
    with pytest.raises(ValueError, match=message):
        shaped.shaped_input(**arguments)


def test_time_must_be_finite(benchmark_profiles):
    with pytest.raises(ValueError, match="t must be finite"):
        benchmark_profiles[0].force(float("nan"))
