"""Paper 002's FMUs: ServoAxis, PIDController, CrossCoupledController, ContourReference.

First the models' plain functions without FMI, then each FMU alone through fmpy, then the
closed contouring loops through the master.
"""
from __future__ import annotations

import math
import xml.etree.ElementTree as ET
import zipfile

import control as ct
import numpy as np
import pytest
from fmpy import simulate_fmu
from fmpy.validation import validate_fmu
from scipy.signal import lfilter

import cross_coupled_controller as ccc
import fmu_glue
import pid_law
from contour_reference import (CIRCLE, CIRCLE_PATH, CORNER_PATH, LINE, LINE_PATH, POLYGON_PATH,
                               contour_path, feed_speed, polygon_vertices)
from servo_axis import axis_matrices, axis_step_matrices

from cosim.loops.contour import (CONTOUR_LOOPS, ccc_loop, contour_error, path_duration,
                                 radial_error, uncoupled_loop)
from cosim.master import SimulationError, on_grid, simulate
from cosim.system import Component, System

FMUS = ["ServoAxis", "PIDController", "CrossCoupledController", "ContourReference"]
H = 1e-3
AXIS_X = dict(n=613.4, m=701.0)
AXIS_Y = dict(n=488.3, m=534.5)
# Table 3 of the paper
UNCOUPLED = dict(Kpx=140.0, Kix=0.1, Kdx=0.1, Kpy=130.0, Kiy=0.1, Kdy=0.1)
TRIAL = dict(UNCOUPLED, Kpc=200.0, Kic=0.5, Kdc=0.5)
OPTIMAL = dict(Kpx=135.43, Kix=0.09222, Kdx=0.14559, Kpy=135.21, Kiy=0.32086, Kdy=0.07940,
               Kpc=82.77675, Kic=0.00051, Kdc=0.5106)
PID_LAWS = [pid_law.PIDLaw]  # the one law both controller FMUs pack


def pid_tf(kp, ki, kd, tau):
    """Eq. 6 as a transfer function: Kp + Ki/s + Kd s/(tau s + 1)."""
    return ct.tf([kp * tau + kd, kp + ki * tau, ki], [tau, 1.0, 0.0])


def run_law(law, errors):
    out = []
    for e in errors:
        out.append(law.output(e))
        law.advance(e)
    return np.array(out)


def discrete_response(system, signal):
    num, den = (np.ravel(a) for a in ct.tfdata(system))
    return lfilter(num, den, signal)


# --- ServoAxis -----------------------------------------------------------------------------

@pytest.mark.parametrize("axis", [AXIS_X, AXIS_Y])
@pytest.mark.parametrize("h", [1e-3, 2.5e-3])
def test_axis_zoh_step_equals_python_control_c2d(axis, h):
    A, B = axis_matrices(**axis)
    Ad, Bd = axis_step_matrices(axis["n"], axis["m"], h)
    reference = ct.c2d(ct.ss(A, B.reshape(2, 1), np.eye(2), 0), h, method="zoh")
    np.testing.assert_allclose(Ad, reference.A, rtol=0, atol=1e-13)
    np.testing.assert_allclose(Bd, reference.B[:, 0], rtol=1e-12)


def test_axis_step_is_exact_for_a_held_voltage():
    n, m, u = 613.4, 701.0, 2.0
    Ad, Bd = axis_step_matrices(n, m, H)
    x = np.zeros(2)
    for k in range(1, 51):
        x = Ad @ x + Bd * u
        t = k * H
        assert x[1] == pytest.approx(n / m * u * (1 - math.exp(-m * t)), rel=1e-12)
        assert x[0] == pytest.approx(n / m * u * (t - (1 - math.exp(-m * t)) / m), rel=1e-11)


# --- the PID law of PIDController and CrossCoupledController ---------------------------------

@pytest.mark.parametrize("law_class", PID_LAWS)
@pytest.mark.parametrize("gains", [(140.0, 0.1, 0.1, 0.01), (82.8, 0.5, 0.51, 0.0005),
                                   (4.70, 1.50, 3.76, 0.01)])
def test_pid_law_is_backward_euler_of_eq_6(law_class, gains):
    errors = np.random.default_rng(2).normal(size=400)
    expected = discrete_response(ct.c2d(pid_tf(*gains), H, method="backward_diff"), errors)
    np.testing.assert_allclose(run_law(law_class(*gains, H), errors), expected,
                               rtol=1e-9, atol=1e-9 * np.max(np.abs(expected)))


@pytest.mark.parametrize("law_class", PID_LAWS)
def test_pid_law_is_not_tustin(law_class):
    # The discretisation is a choice the test can tell apart: Tustin differs by far more than
    # rounding on the same input.
    gains = (140.0, 50.0, 0.1, 0.01)
    errors = np.random.default_rng(3).normal(size=200)
    tustin = discrete_response(ct.c2d(pid_tf(*gains), H, method="tustin"), errors)
    assert np.max(np.abs(run_law(law_class(*gains, H), errors) - tustin)) > 0.1


@pytest.mark.parametrize("law_class", PID_LAWS)
def test_pid_law_with_unfiltered_derivative_is_a_backward_difference(law_class):
    # tau = 0 (paper 001's Kp + Kd s + Ki/s): the improper PID has no c2d, but backward Euler of
    # each term is u_k = Kp e_k + Ki h sum(e_0..e_k) + Kd (e_k - e_(k-1)) / h.
    kp, ki, kd = 4.70, 1.50, 3.76
    errors = np.random.default_rng(4).normal(size=100)
    expected = (kp * errors + ki * H * np.cumsum(errors)
                + kd * np.diff(errors, prepend=0.0) / H)
    np.testing.assert_allclose(run_law(law_class(kp, ki, kd, 0.0, H), errors), expected, rtol=1e-12)


@pytest.mark.parametrize("law_class", PID_LAWS)
def test_pid_output_leaves_the_state_alone(law_class):
    law = law_class(140.0, 0.1, 0.1, 0.01, H)
    law.advance(0.3)
    first = law.output(0.7)
    assert law.output(0.7) == first
    assert law.output(-0.2) != first


def test_step_size_other_than_the_sample_time_is_refused():
    fmu_glue.check_step(1e-3, 1e-3)
    with pytest.raises(ValueError, match=r"communication step 0.002 s differs from sample_time = 0.001 s"):
        fmu_glue.check_step(2e-3, 1e-3)


# --- contour error and the cross-coupled law -------------------------------------------------

@pytest.mark.parametrize("theta_deg", [0.0, 30.0, 45.0, 90.0, 200.0])
def test_linear_contour_error_is_the_signed_distance_to_the_line(theta_deg):
    # Table displaced by d to the left of the direction of travel and s along it.
    theta = math.radians(theta_deg)
    tangent = np.array([math.cos(theta), math.sin(theta)])
    left = np.array([-math.sin(theta), math.cos(theta)])
    for d, s in [(0.01, 0.3), (-0.02, -0.1), (0.0, 1.0)]:
        e_x, e_y = -(d * left + s * tangent)  # e = commanded - actual
        assert ccc.linear_contour_error(e_x, e_y, theta) == pytest.approx(-d, abs=1e-15)


def test_circular_contour_errors_on_known_geometry():
    # Counter-clockwise circle of eq. 3; table a mm outside the circle's commanded point, b mm
    # behind it along the tangent: exact (eq. 2) = sqrt((R + a)^2 + b^2) - R.
    R, centre = 50.0, (3.0, -4.0)
    for theta_deg in (0.0, 37.0, 135.0, 300.0):
        theta = math.radians(theta_deg)
        outward = np.array([math.sin(theta), -math.cos(theta)])
        tangent = np.array([math.cos(theta), math.sin(theta)])
        command = np.array(centre) + R * outward
        for a, b in [(0.01, 0.3), (-0.005, 0.29), (0.02, 0.0)]:
            actual = command + a * outward - b * tangent
            e_x, e_y = command - actual
            exact = ccc.exact_circular_contour_error(*actual, *centre, R)
            assert exact == pytest.approx(math.hypot(R + a, b) - R, abs=1e-12)
            # eq. 5 keeps the lag term b^2 / 2R (up to 9e-4 mm here) that eq. 1 misses; it adds
            # a^2 / 2R and drops terms of order |e|^3 / R^2
            estimate = ccc.circular_contour_error(e_x, e_y, theta, R)
            assert estimate - a * a / (2 * R) == pytest.approx(exact, abs=2.5e-7)
            assert ccc.linear_contour_error(e_x, e_y, theta) == pytest.approx(a, abs=1e-12)


def test_coupling_gains_of_eqs_8_and_9_give_eqs_1_and_5():
    theta, e_x, e_y, R = 0.7, 0.21, -0.13, 50.0
    for path_type, contour in [(ccc.LINE, ccc.linear_contour_error(e_x, e_y, theta)),
                               (ccc.CIRCLE, ccc.circular_contour_error(e_x, e_y, theta, R))]:
        c_x, c_y = ccc.coupling_gains(path_type, theta, e_x, e_y, R)
        law = ccc.CrossCoupledLaw(*(ccc.PIDLaw(1.0, 0.0, 0.0, 0.01, H) for _ in range(3)))
        assert law.outputs(e_x, e_y, c_x, c_y)[2] == pytest.approx(contour, abs=1e-15)
    assert ccc.coupling_gains(ccc.LINE, theta, e_x, e_y, 0.0) == (math.sin(theta), math.cos(theta))


@pytest.mark.parametrize("path_type, radius, message", [
    (0.5, 50.0, r"path_type = 0.5 is not a path code; allowed: 0 \(line\), 1 \(circle\)"),
    (ccc.CIRCLE, 0.0, r"R = 0 mm on a circular path; allowed: \(0, inf\] mm"),
])
def test_bad_path_data_is_refused(path_type, radius, message):
    with pytest.raises(ValueError, match=message):
        ccc.coupling_gains(path_type, 0.3, 0.1, 0.1, radius)


@pytest.mark.parametrize("theta_deg", [5.0, 45.0, 85.0])
def test_cross_coupled_law_is_eq_11s_reading(theta_deg):
    # Eq. 11 (a_0, b_0, e_0, f_0): u_x = (P_x + sin^2 C_c) e_x - sin cos C_c e_y and
    # u_y = -sin cos C_c e_x + (P_y + cos^2 C_c) e_y, here each term by backward Euler.
    theta = math.radians(theta_deg)
    s, c = math.sin(theta), math.cos(theta)
    g = dict(OPTIMAL, Kic=3.0)  # an integral gain that shows up within 300 samples
    px = pid_tf(g["Kpx"], g["Kix"], g["Kdx"], 0.01)
    py = pid_tf(g["Kpy"], g["Kiy"], g["Kdy"], 0.01)
    cc = pid_tf(g["Kpc"], g["Kic"], g["Kdc"], 0.01)
    rng = np.random.default_rng(5)
    e_x, e_y = rng.normal(size=(2, 300))
    law = ccc.CrossCoupledLaw(ccc.PIDLaw(g["Kpx"], g["Kix"], g["Kdx"], 0.01, H),
                              ccc.PIDLaw(g["Kpy"], g["Kiy"], g["Kdy"], 0.01, H),
                              ccc.PIDLaw(g["Kpc"], g["Kic"], g["Kdc"], 0.01, H))
    u = []
    for ex, ey in zip(e_x, e_y):
        u.append(law.outputs(ex, ey, s, c)[:2])
        law.advance(ex, ey, s, c)
    u = np.array(u)

    def bd(system, signal):
        return discrete_response(ct.c2d(system, H, method="backward_diff"), signal)

    expected_x = bd(px, e_x) + s * s * bd(cc, e_x) - s * c * bd(cc, e_y)
    expected_y = -s * c * bd(cc, e_x) + bd(py, e_y) + c * c * bd(cc, e_y)
    scale = np.max(np.abs(u))
    np.testing.assert_allclose(u[:, 0], expected_x, atol=1e-9 * scale)
    np.testing.assert_allclose(u[:, 1], expected_y, atol=1e-9 * scale)


def test_cross_coupled_law_without_coupling_gains_is_two_pids():
    law = ccc.CrossCoupledLaw(ccc.PIDLaw(140.0, 0.1, 0.1, 0.01, H),
                              ccc.PIDLaw(130.0, 0.1, 0.1, 0.01, H),
                              ccc.PIDLaw(0.0, 0.0, 0.0, 0.01, H))
    px, py = (pid_law.PIDLaw(kp, 0.1, 0.1, 0.01, H) for kp in (140.0, 130.0))
    for e_x, e_y in np.random.default_rng(6).normal(size=(50, 2)):
        assert law.outputs(e_x, e_y, 0.6, 0.8)[:2] == (px.output(e_x), py.output(e_y))
        law.advance(e_x, e_y, 0.6, 0.8)
        px.advance(e_x)
        py.advance(e_y)


# --- reference paths -------------------------------------------------------------------------

PATH_CASES = [(LINE_PATH, 20.0), (POLYGON_PATH, 2 * 1024 * 50.0 * math.sin(math.pi / 1024)),
              (CIRCLE_PATH, 2 * math.pi * 50.0), (CORNER_PATH, 40.0)]


@pytest.mark.parametrize("path, length", PATH_CASES)
def test_path_is_travelled_at_the_feedrate(path, length):
    shape = contour_path(path, angle=30.0, length=20.0, radius=50.0, sides=1024)
    assert shape.length == pytest.approx(length, rel=1e-12)
    speed = feed_speed(3.0)
    assert speed == pytest.approx(50.0)
    t = np.arange(0.0, shape.length / speed, H)
    points = np.array([shape.at(speed * time)[:2] for time in t])
    step_lengths = np.hypot(*np.diff(points, axis=0).T)
    # A chord is shorter than its arc: by (speed h / R)^2 / 24 = 4e-8 relative on the circle,
    # by a little where a sample straddles a polygon vertex, by 29 % across the corner.
    tolerance = {LINE_PATH: 1e-12, POLYGON_PATH: 1e-5, CIRCLE_PATH: 1e-7, CORNER_PATH: 0.3}[path]
    np.testing.assert_allclose(step_lengths / H, speed, rtol=tolerance)
    assert np.median(step_lengths / H) == pytest.approx(speed, rel=1e-7)
    # theta is the direction of travel (on the circle the chord turns by half a sample's angle)
    directions = np.arctan2(*np.diff(points, axis=0).T[::-1])
    thetas = np.array([shape.at(speed * time)[2] for time in t[:-1]])
    wrapped = np.abs(np.angle(np.exp(1j * (directions - thetas))))
    turn = speed * H / 50.0 if path == CIRCLE_PATH else 0.0
    assert np.median(wrapped) == pytest.approx(turn / 2, abs=1e-9)


def test_path_stops_at_its_end():
    shape = contour_path(CORNER_PATH, 45.0, 20.0, 50.0, 1024)
    assert shape.at(1e6) == (20.0, 20.0, math.pi / 2)
    line = contour_path(LINE_PATH, 45.0, 20.0, 50.0, 1024)
    assert line.at(1e6)[:2] == pytest.approx((20 / math.sqrt(2), 20 / math.sqrt(2)), abs=1e-12)


@pytest.mark.parametrize("sides", [3, 4, 1024])
def test_polygon_vertices_lie_on_the_circle(sides):
    centre = (0.0, 50.0)
    vertices = polygon_vertices(50.0, sides, centre)
    assert vertices.shape == (sides + 1, 2)
    np.testing.assert_allclose(np.hypot(vertices[:, 0] - centre[0], vertices[:, 1] - centre[1]),
                               50.0, rtol=1e-14)
    np.testing.assert_array_equal(vertices[0], [0.0, 0.0])
    np.testing.assert_array_equal(vertices[-1], vertices[0])
    # a regular polygon: every side has the chord length 2 R sin(pi / N)
    np.testing.assert_allclose(np.hypot(*np.diff(vertices, axis=0).T),
                               2 * 50.0 * math.sin(math.pi / sides), rtol=1e-12)


def test_circle_is_eq_3_and_starts_at_the_origin():
    circle = contour_path(CIRCLE_PATH, 45.0, 20.0, 50.0, 1024)
    assert circle.path_type == CIRCLE
    for s in (0.0, 10.0, 100.0, 300.0):
        x, y, theta = circle.at(s)
        assert (x, y) == pytest.approx((50.0 * math.sin(theta), 50.0 - 50.0 * math.cos(theta)), abs=1e-12)
    assert circle.at(0.0) == (0.0, 0.0, 0.0)
    assert contour_path(POLYGON_PATH, 45.0, 20.0, 50.0, 1024).path_type == LINE


# --- each FMU alone --------------------------------------------------------------------------

@pytest.mark.parametrize("name", FMUS)
def test_fmpy_validate_finds_no_problem(fmu_dir, name):
    assert validate_fmu(str(fmu_dir / f"{name}.fmu")) == []


def model_structure(fmu_dir, name):
    with zipfile.ZipFile(fmu_dir / f"{name}.fmu") as archive:
        return ET.fromstring(archive.read("modelDescription.xml"))


@pytest.mark.parametrize("name", FMUS)
def test_model_description_is_complete(fmu_dir, name):
    root = model_structure(fmu_dir, name)
    assert root.find("DefaultExperiment").get("stepSize") == "0.001"
    declared_units = {u.get("name") for u in root.iter("Unit")}
    for variable in root.find("ModelVariables"):
        assert variable.get("description"), variable.get("name")
        real = variable.find("Real")
        if real is not None:
            assert real.get("unit") in declared_units, variable.get("name")
    assert len(root.find("ModelStructure/Outputs")) == len(root.find("ModelStructure/InitialUnknowns"))


def dependencies(fmu_dir, name):
    root = model_structure(fmu_dir, name)
    names = [v.get("name") for v in root.find("ModelVariables")]
    return {names[int(u.get("index")) - 1]: [names[int(i) - 1] for i in u.get("dependencies").split()]
            for u in root.find("ModelStructure/Outputs")}


def test_declared_output_dependencies(fmu_dir):
    assert dependencies(fmu_dir, "ServoAxis") == {"p": [], "v": []}
    assert dependencies(fmu_dir, "PIDController") == {"u": ["r", "y", "uff"], "e": ["r", "y"]}
    controller = dependencies(fmu_dir, "CrossCoupledController")
    assert controller["ux"] == controller["uy"] == ["xc", "yc", "xp", "yp", "path_type", "theta", "R"]
    assert controller["ex"] == ["xc", "xp"]
    assert all(deps == [] for deps in dependencies(fmu_dir, "ContourReference").values())


def test_servo_axis_fmu_alone_runs_up_to_n_over_m(fmu_dir):
    result = simulate_fmu(str(fmu_dir / "ServoAxis.fmu"), output_interval=H,
                          start_values={"n": 488.3, "m": 534.5})
    t = result["time"]
    np.testing.assert_allclose(result["v"], 488.3 / 534.5 * (1 - np.exp(-534.5 * t)), atol=1e-12)
    assert result["v"][-1] == pytest.approx(488.3 / 534.5, rel=1e-9)


def test_pid_fmu_alone_shows_the_backward_euler_step_response(fmu_dir):
    result = simulate_fmu(str(fmu_dir / "PIDController.fmu"), output_interval=H,
                          start_values={"uff": 0.5})
    k = np.arange(len(result["time"]))
    kp, ki, kd, tau = 140.0, 0.1, 0.1, 0.01
    expected = kp + ki * H * (k + 1) + kd / (tau + H) * (tau / (tau + H)) ** k + 0.5
    np.testing.assert_allclose(result["u"], expected, rtol=1e-12)
    assert np.all(result["e"] == 1.0)


def test_cross_coupled_fmu_alone_equals_its_law(fmu_dir):
    result = simulate_fmu(str(fmu_dir / "CrossCoupledController.fmu"), output_interval=H)
    g = OPTIMAL
    law = ccc.CrossCoupledLaw(ccc.PIDLaw(g["Kpx"], g["Kix"], g["Kdx"], 0.01, H),
                              ccc.PIDLaw(g["Kpy"], g["Kiy"], g["Kdy"], 0.01, H),
                              ccc.PIDLaw(g["Kpc"], g["Kic"], g["Kdc"], 0.01, H))
    gains = ccc.coupling_gains(ccc.LINE, math.pi / 4, 1.0, 0.0, 50.0)
    expected = []
    for _ in result["time"]:  # the start values: x_c = 1 mm, everything else 0, theta = 45 deg
        expected.append(law.outputs(1.0, 0.0, *gains))
        law.advance(1.0, 0.0, *gains)
    expected = np.array(expected)
    np.testing.assert_allclose(result["ux"], expected[:, 0], rtol=1e-12)
    np.testing.assert_allclose(result["uy"], expected[:, 1], rtol=1e-12)
    assert result["eps"][0] == pytest.approx(-math.sqrt(0.5))
    # the coupling turns an x error into a y command of the opposite sign (eq. 11's b_0, f_0)
    assert np.all(result["uy"] < 0)


def test_reference_fmu_alone_draws_the_circle(fmu_dir):
    result = simulate_fmu(str(fmu_dir / "ContourReference.fmu"), output_interval=H, stop_time=0.7,
                          start_values={"path": CIRCLE_PATH, "radius": 5.0})
    radius = np.hypot(result["xc"] - result["xc0"], result["yc"] - result["yc0"])
    np.testing.assert_allclose(radius, 5.0, rtol=1e-12)
    np.testing.assert_allclose(result["theta"][:600], 50.0 * result["time"][:600] / 5.0, rtol=1e-12)
    assert np.all(result["path_type"] == CIRCLE)
    assert (result["xc"][-1], result["yc"][-1]) == pytest.approx((0.0, 0.0), abs=1e-12)


@pytest.mark.parametrize("parameter, value, message", [
    ("feedrate", 0.0, r"feedrate = 0 m/min is out of range; allowed: \(0, inf\] m/min"),
    ("feedrate", -3.0, r"feedrate = -3 m/min is out of range"),
    ("radius", -50.0, r"radius = -50 mm is out of range; allowed: \(0, inf\] mm"),
    ("sides", 2, r"sides = 2 is out of range; allowed: \[3, 1e\+06\]"),
    ("angle", 95.0, r"angle = 95 deg is out of range; allowed: \[0, 90\] deg"),
    ("angle", -1.0, r"angle = -1 deg is out of range"),
    ("path", 4, r"path = 4 is out of range; allowed: \[0, 3\]"),
])
def test_bad_reference_parameters_are_refused_naming_the_range(fmu_dir, parameter, value, message):
    system = System({"ref": Component(fmu_dir / "ContourReference.fmu", {parameter: value})}, [])
    with pytest.raises(SimulationError, match=message):
        simulate(system, 0.01)


def test_controller_refuses_a_step_it_is_not_discretised_at(fmu_dir):
    system = System({"ctrl": Component(fmu_dir / "PIDController.fmu")}, [], step=2e-3)
    with pytest.raises(SimulationError, match=r"ctrl: fmi2DoStep .*differs from sample_time = 0.001 s"):
        simulate(system, 0.01)


# --- closed loops ----------------------------------------------------------------------------

def python_ccc_loop(gains, path, steps, angle=45.0):
    """The CCC loop written directly with the models' plain functions: (ux, xp, yp, eps) per sample."""
    shape = contour_path(path, angle, 20.0, 50.0, 1024)
    speed = feed_speed(3.0)
    axes = [axis_step_matrices(a["n"], a["m"], H) for a in (AXIS_X, AXIS_Y)]
    law = ccc.CrossCoupledLaw(*(ccc.PIDLaw(gains[f"Kp{a}"], gains[f"Ki{a}"], gains[f"Kd{a}"], 0.01, H)
                                for a in ("x", "y", "c")))
    states = [np.zeros(2), np.zeros(2)]
    record = []
    for k in range(steps + 1):
        xc, yc, theta = shape.at(speed * k * H)
        e_x, e_y = xc - states[0][0], yc - states[1][0]
        c_x, c_y = ccc.coupling_gains(shape.path_type, theta, e_x, e_y, 50.0)
        u_x, u_y, eps = law.outputs(e_x, e_y, c_x, c_y)
        record.append((u_x, states[0][0], states[1][0], eps))
        law.advance(e_x, e_y, c_x, c_y)
        for state, (Ad, Bd), u in zip(states, axes, (u_x, u_y)):
            state[:] = Ad @ state + Bd * u
    return np.array(record)


@pytest.mark.parametrize("path", ["line", "circle"])
def test_fmu_ccc_loop_equals_the_loop_in_python(fmu_dir, path):
    result = simulate(ccc_loop(TRIAL, path=path), stop_time=0.3)
    expected = python_ccc_loop(TRIAL, {"line": LINE_PATH, "circle": CIRCLE_PATH}[path], 300)
    for column, name in enumerate(("ctrl.ux", "x.p", "y.p")):
        scale = np.max(np.abs(expected[:, column]))
        np.testing.assert_allclose(result[name], expected[:, column], rtol=0, atol=1e-12 * scale)
    # eps is a difference of terms of about 0.3 mm: rounding is relative to those
    np.testing.assert_allclose(result["ctrl.eps"], expected[:, 3], rtol=0, atol=1e-13)


def test_ccc_loop_tracks_a_45_degree_line_with_a_small_contour_error(fmu_dir):
    result = simulate(ccc_loop(OPTIMAL, path="line"), stop_time=0.6)
    eps = contour_error(result)
    np.testing.assert_allclose(eps, result["ctrl.eps"], rtol=0, atol=1e-15)
    # each axis lags about v/K_v = 0.29 mm behind, but the lags nearly cancel normal to the path
    moving = result.time <= path_duration("line")
    assert np.max(np.abs(result["ctrl.ex"])) > 0.28
    assert np.max(np.abs(eps[moving])) < 0.006
    assert (result["x.p"][-1], result["y.p"][-1]) == pytest.approx((20 / math.sqrt(2),) * 2, abs=1e-3)


def test_uncoupled_loop_equals_ccc_without_coupling_gains(fmu_dir):
    uncoupled = simulate(uncoupled_loop(UNCOUPLED, path="corner"), stop_time=0.9)
    coupled = simulate(ccc_loop(dict(UNCOUPLED, Kpc=0.0, Kic=0.0, Kdc=0.0), path="corner"), stop_time=0.9)
    np.testing.assert_array_equal(uncoupled["x.p"], coupled["x.p"])
    np.testing.assert_array_equal(uncoupled["ctrl_y.u"], coupled["ctrl.uy"])


def test_cross_coupling_shrinks_the_circle_error(fmu_dir):
    stop = on_grid(path_duration("circle"))
    errors = {}
    for name, gains in (("uncoupled", UNCOUPLED), ("ccc", TRIAL)):
        result = simulate(CONTOUR_LOOPS[name](gains, path="circle"), stop_time=stop)
        errors[name] = np.max(np.abs(radial_error(result)))
        np.testing.assert_array_equal(contour_error(result), radial_error(result))
    # Uncoupled, the axes lag by v_axis / K_v with unequal K_v = Kp n / m (122.5 and 118.8 1/s):
    # the table draws an ellipse of half-difference R w (1/K_vy - 1/K_vx) / 2 = 6.4 um about the
    # circle (w = v / R), shrunk by about 1 um by the closed loops' attenuation. The paper: 17 um.
    k_vx, k_vy = 140.0 * 613.4 / 701.0, 130.0 * 488.3 / 534.5
    radius, speed = 50.0, feed_speed(3.0)
    ellipse = radius * (speed / radius) * (1 / k_vy - 1 / k_vx) / 2
    assert ellipse < errors["uncoupled"] < ellipse + 0.0015
    assert errors["ccc"] < 0.6 * errors["uncoupled"]


def test_loop_builders_refuse_bad_arguments():
    with pytest.raises(ValueError, match="Kpc, Kic, Kdc must be 0 in the uncoupled loop"):
        uncoupled_loop(TRIAL)
    with pytest.raises(ValueError, match=r"unknown gain names \['Kp'\]"):
        ccc_loop({"Kp": 1.0})
    with pytest.raises(ValueError, match="path 'square' is not one of"):
        ccc_loop(OPTIMAL, path="square")
    with pytest.raises(ValueError, match=r"plant 'case_C' is not one of"):
        ccc_loop(OPTIMAL, plant="case_C")
