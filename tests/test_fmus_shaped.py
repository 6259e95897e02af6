"""The ShapedReference FMU of paper 001: its lookahead without FMI, then the FMU alone through fmpy."""
from __future__ import annotations

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu
from fmpy.validation import validate_fmu

from shaped_input import bang_bang_input, shaped_input
from shaped_reference import ProfileLookahead

from cosim.master import SimulationError, simulate
from cosim.system import Component, System

BENCHMARK = dict(omega_0=1.0, gamma_pct=10.0, n_frequencies=11, travel=10.0, peak_force=0.05, mass=2.0)


@pytest.fixture(scope="module")
def profile():
    return shaped_input(**BENCHMARK)


def test_lookahead_gives_the_profile_for_any_sequence_of_steps(profile):
    lookahead = ProfileLookahead(profile, 0.0, 1e-3)
    # a long run of 1 ms steps crossing block boundaries, a step-size change, a jump back in time
    times = np.concatenate([1e-3 * np.arange(2500), 2.5 + 0.01 * np.arange(300), [1.2345, 60.0]])
    steps = np.concatenate([np.full(2500, 1e-3), np.full(300, 0.01), [1e-3, 1e-3]])
    values = []
    for t, h in zip(times, steps):
        lookahead.follow(t, h)
        values.append(lookahead.at(t))
    expected = np.column_stack([profile.force(times), profile.velocity(times), profile.position(times)])
    np.testing.assert_allclose(values, expected, rtol=0, atol=1e-12)


@pytest.fixture(scope="module")
def fmu(fmu_dir):
    return fmu_dir / "ShapedReference.fmu"


def test_fmpy_validate_finds_no_problem(fmu):
    assert validate_fmu(str(fmu)) == []


def test_model_description_declares_units_ranges_and_a_stop_time_covering_the_move(fmu, profile):
    description = read_model_description(str(fmu))
    variables = {v.name: v for v in description.modelVariables}
    assert {"F_ref", "r", "v_ref", "move_time"} <= {v.variable.name for v in description.outputs}
    assert all(not output.dependencies for output in description.outputs)  # no inputs at all
    assert (variables["F_ref"].unit, variables["r"].unit, variables["move_time"].unit) == ("N", "m", "s")
    assert (variables["gamma"].min, variables["gamma"].max) == ("0.0", "100.0")
    assert variables["n"].min == "1" and variables["shaped"].type == "Boolean"
    assert description.defaultExperiment.stopTime is not None
    assert float(description.defaultExperiment.stopTime) > profile.move_time + 5.0


def test_fmu_alone_shows_the_shaped_profile(fmu, profile):
    # 10 ms steps: not the 1 ms the FMU is built for, so its lookahead must follow the caller's grid
    result = simulate_fmu(str(fmu), output_interval=0.01)
    time = result["time"]
    assert time[-1] > profile.move_time
    np.testing.assert_allclose(result["F_ref"], profile.force(time), rtol=0, atol=1e-12)
    np.testing.assert_allclose(result["v_ref"], profile.velocity(time), rtol=0, atol=1e-12)
    np.testing.assert_allclose(result["r"], profile.position(time), rtol=0, atol=1e-10)
    assert result["move_time"][0] == pytest.approx(profile.move_time, rel=1e-12)
    assert np.max(np.abs(result["F_ref"])) == pytest.approx(0.05, rel=1e-3)
    after = time >= profile.move_time
    assert np.all(result["F_ref"][after] == 0.0) and np.all(result["v_ref"][after] == 0.0)
    assert np.all(result["r"][after] == 10.0)
    assert result["F_ref"][0] == 0.0 and result["v_ref"][0] == 0.0 and result["r"][0] == 0.0


def test_fmu_alone_gives_the_bang_bang_rival(fmu):
    result = simulate_fmu(str(fmu), output_interval=0.01, stop_time=45.0,
                          start_values={"shaped": False, "F_peak": 0.1, "x_f": 5.0})
    rival = bang_bang_input(travel=5.0, peak_force=0.1, mass=2.0)
    assert result["move_time"][0] == pytest.approx(rival.move_time) == pytest.approx(20.0)
    assert set(np.round(result["F_ref"][result["time"] < 19.9], 12)) == {0.1, -0.1}
    np.testing.assert_allclose(result["r"], rival.position(result["time"]), rtol=0, atol=1e-12)
    assert result["r"][-1] == 5.0


def test_parameters_change_the_design(fmu):
    wide = simulate_fmu(str(fmu), output_interval=0.1, stop_time=1.0,
                        start_values={"gamma": 30.0, "n": 21, "rho": 1e3})
    expected = shaped_input(**{**BENCHMARK, "gamma_pct": 30.0, "n_frequencies": 21}, rho=1e3)
    assert wide["move_time"][0] == pytest.approx(expected.move_time, rel=1e-12)
    assert expected.move_time > shaped_input(**BENCHMARK).move_time


@pytest.mark.parametrize("parameter, value, message", [
    ("gamma", 0.0, r"gamma = 0 % is out of range; allowed: \(0, 100\) %"),
    ("gamma", 100.0, r"gamma = 100 % is out of range; allowed: \(0, 100\) %"),
    ("gamma", 150.0, r"gamma = 150 % is out of range; allowed: \(0, 100\) %"),
    ("n", 0, r"n = 0 is out of range; allowed: \[1, 100\]"),
    ("n_terms", 21, r"n_terms = 21 is out of range; allowed: \[1, 20\]"),
    ("F_peak", 0.0, r"F_peak = 0 N is out of range; allowed: \(0, inf\] N"),
    ("F_peak", -0.05, r"F_peak = -0.05 N is out of range"),
    ("x_f", 0.0, r"x_f = 0 m is out of range; allowed: \(0, inf\] m"),
    ("mass", -1.0, r"mass = -1 kg is out of range; allowed: \(0, inf\] kg"),
    ("omega_0", 0.0, r"omega_0 = 0 rad/s is out of range; allowed: \(0, 10000\] rad/s"),
    ("omega_0", 2e4, r"omega_0 = 20000 rad/s is out of range; allowed: \(0, 10000\] rad/s"),
    ("rho", -1.0, r"rho = -1 1 is out of range; allowed: \[0, 1e\+06\] 1"),
])
def test_bad_parameters_are_refused_naming_the_range(fmu, parameter, value, message):
    system = System({"ref": Component(fmu, {parameter: value})}, [])
    with pytest.raises(SimulationError, match=message):
        simulate(system, 0.01)
