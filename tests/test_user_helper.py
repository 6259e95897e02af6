"""Tests written the way a user writes them, with cosim.testing: one system, one run, one check."""
from __future__ import annotations

import re
from dataclasses import asdict
from pathlib import Path

import pytest

from cosim.design.ccc import GAIN_SETS
from cosim.loops import fmu, two_mass_loop
from cosim.loops.contour import ccc_loop, contour_error, path_duration, uncoupled_loop
from cosim.ssp import export_ssp
from cosim.master import on_grid
from cosim.testing import assert_below, max_contour_error, peak, replace_fmu, rms, run

TRANSIENT_S = 0.1  # s: the start from rest, as the paper-002 experiment skips it
README = Path(__file__).resolve().parents[1] / "README.md"


@pytest.fixture
def circle_s(fmu_dir):
    """One lap of the paper's circle, a 1024-gon, R = 50 mm at 3 m/min (s); read from the FMU,
    so after the build."""
    return on_grid(path_duration("polygon"))


def test_the_ccc_fmu_keeps_the_circle_contour_error_under_10_um(circle_s):
    result = run(ccc_loop({}, path="polygon"), stop_time=circle_s)
    assert_below(max_contour_error(result, after=TRANSIENT_S), 0.010, "circle contour error", "mm")


def test_the_ccc_fmu_beats_two_independent_pids_on_the_circle(circle_s):
    ccc = run(ccc_loop({}, path="polygon"), stop_time=circle_s)
    pids = run(uncoupled_loop(asdict(GAIN_SETS["uncoupled"]), path="polygon"), stop_time=circle_s)
    assert_below(max_contour_error(ccc, after=TRANSIENT_S),
                 max_contour_error(pids, after=TRANSIENT_S), "CCC circle error (limit: the PIDs')", "mm")


def test_the_repetitive_controller_learns_what_the_pd_controller_cannot(fmu_dir):
    # the same loop with the controller FMU swapped: repetition switched off gives the PD
    rc = two_mass_loop("rc")
    pd = replace_fmu(rc, "ctrl", fmu("RepetitiveController"), repetitive=False)
    fourth_period = 6.0                                    # s; the reference repeats every 2 s
    rc_error = rms(run(rc, stop_time=8.0), "ctrl.e", after=fourth_period)
    pd_error = rms(run(pd, stop_time=8.0), "ctrl.e", after=fourth_period)
    assert_below(rc_error, 0.5 * pd_error, "RC rms error in the 4th period (limit: half the PD's)", "m")


def test_a_system_received_as_an_ssp_archive_is_tested_the_same_way(fmu_dir, tmp_path):
    archive = export_ssp(ccc_loop({}, path="line"), tmp_path / "line45.ssp", stop_time=path_duration("line"))
    result = run(archive, stop_time=path_duration("line"))
    assert_below(max_contour_error(result, after=TRANSIENT_S), 0.010, "45 deg line contour error", "mm")
    # the controller's own contour error estimate (eps) is eq. 1 on a straight line
    assert_below(peak(result, result["ctrl.eps"] - contour_error(result)), 1e-4,
                 "CCC estimate minus the contour error", "mm")


def test_a_failed_check_says_what_by_how_much_against_which_limit():
    with pytest.raises(AssertionError, match=r"^circle contour error = 0.0123 mm, not below the limit "
                                             r"0.01 mm \(23 % over\)$"):
        assert_below(0.0123, 0.010, "circle contour error", "mm")
    with pytest.raises(AssertionError, match="settling time = nan s, not below the limit 0.5 s$"):
        assert_below(float("nan"), 0.5, "settling time", "s")


def test_the_readme_example_runs_as_a_script_on_a_users_fmu(fmu_dir, tmp_path, monkeypatch, capsys):
    # README, "Co-simulation tests for your FMUs", with the CCC FMU as "MyController.fmu"
    section = README.read_text().split("## Co-simulation tests for your FMUs", 1)[1]
    code = re.search(r"```python\n(.*?)```", section, re.S).group(1)
    (tmp_path / "MyController.fmu").write_bytes((fmu_dir / "CrossCoupledController.fmu").read_bytes())
    monkeypatch.chdir(tmp_path)
    exec(compile(code, "test_my_controller.py", "exec"), {"__name__": "__main__"})
    assert capsys.readouterr().out == "passed\n"


def test_a_missing_fmu_of_your_own_is_named_as_yours(fmu_dir, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(FileNotFoundError, match=r"^replace_fmu: the FMU file MyController.fmu does not "
                                                r"exist \(looked at .*/MyController.fmu\)$"):
        replace_fmu(ccc_loop({}, path="circle"), "ctrl", "MyController.fmu")


# --- swapping a component: the loop's interface -------------------------------------------------

def test_a_controller_of_the_same_loop_drops_in_without_connections(fmu_dir):
    from cosim.master import simulate
    from cosim.system import Component, System

    swapped = two_mass_loop("rc").replace("ctrl", Component(fmu("LQController")))
    by_hand = System(swapped.components, [("ref.r", "ctrl.r"), ("plant.x1", "ctrl.x1"), ("plant.v1", "ctrl.v1"),
                                          ("plant.x2", "ctrl.x2"), ("plant.v2", "ctrl.v2"), ("ctrl.u", "plant.u")])
    assert sorted(swapped.connections) == sorted(by_hand.connections)
    ours, theirs = simulate(swapped, 0.5), simulate(by_hand, 0.5)
    assert ours.names == theirs.names and (ours.values == theirs.values).all()
    # and back: the repetitive controller's y is fed from x1 again
    back = swapped.replace("ctrl", Component(fmu("RepetitiveController")))
    assert sorted(back.connections) == sorted(two_mass_loop("rc").connections)


def test_a_controller_with_other_inputs_is_told_what_it_lacks(fmu_dir):
    from cosim.system import Component, WiringError

    with pytest.raises(WiringError) as refused:
        two_mass_loop("rc").replace("ctrl", Component(fmu("CrossCoupledController")))
    message = str(refused.value)
    assert message.startswith("CrossCoupledController.fmu cannot replace ctrl (RepetitiveController.fmu): "
                              "its inputs xc, yc, xp, yp, path_type, theta, R, xc0, yc0 have no source "
                              "in this loop (it offers ctrl: r <- ref.r, y <- plant.x1, x1 <- plant.x1")
    assert "the loop reads ctrl.u (into plant.u), which it does not output (its outputs: e" in message
    assert message.endswith("pass connections=[...] to wire it yourself")


def test_an_input_the_replaced_fmu_left_unconnected_may_stay_so(fmu_dir):
    # the uncoupled contour loop feeds no feedforward into its axis PIDs
    from cosim.system import Component

    loop = uncoupled_loop(asdict(GAIN_SETS["uncoupled"]), path="line")
    assert loop.replace("ctrl_x", Component(fmu("PIDController"), {"Kp": 1.0})).connections == loop.connections


def test_a_missing_fmu_of_your_own_in_a_component_is_named_without_a_build_hint(fmu_dir, tmp_path):
    from cosim.master import simulate
    from cosim.system import Component, System, WiringError

    mine = tmp_path / "Mine.fmu"
    with pytest.raises(WiringError, match=rf"^FMU file {mine} does not exist \(looked at {mine}\)$"):
        simulate(System({"mine": Component(mine)}, []), 0.01)
    with pytest.raises(WiringError, match=r"does not exist; the FMUs in .*: ContourLoop, ContourReference"):
        simulate(System({"ref": Component(fmu("NoSuchReference"))}, []), 0.01)


def test_the_readme_failure_message_is_what_the_example_gives_at_its_limit(fmu_dir, tmp_path, monkeypatch):
    # README: "A failing check reads: ..." -- the example of that section, with the limit it quotes
    section = README.read_text().split("## Co-simulation tests for your FMUs", 1)[1]
    quoted = re.search(r"`AssertionError: (circle contour error = ([0-9.]+) mm, not below the limit "
                       r"([0-9.]+) mm \(([0-9]+) % over\))`", section)
    code = re.search(r"```python\n(.*?)```", section, re.S).group(1).replace("0.010,", f"{quoted.group(3)},")
    (tmp_path / "MyController.fmu").write_bytes((fmu_dir / "CrossCoupledController.fmu").read_bytes())
    monkeypatch.chdir(tmp_path)
    with pytest.raises(AssertionError) as failed:
        exec(compile(code, "test_my_controller.py", "exec"), {"__name__": "__main__"})
    ours = re.fullmatch(r"circle contour error = ([0-9.]+) mm, not below the limit ([0-9.]+) mm \(([0-9]+) % over\)",
                        str(failed.value))
    assert ours, str(failed.value)
    # its four printed digits, to a stated tolerance: the last may differ on another machine
    assert float(ours.group(1)) == pytest.approx(float(quoted.group(2)), rel=2e-4)
    assert ours.group(2) == quoted.group(3) and abs(int(ours.group(3)) - int(quoted.group(4))) <= 1


def test_the_readme_co_simulation_in_python_runs_as_written(fmu_dir, tmp_path, monkeypatch):
    section = README.read_text().split("## Co-simulation in Python", 1)[1].split("\n## ", 1)[0]
    code = re.search(r"```python\n(.*?)```", section, re.S).group(1)
    monkeypatch.chdir(tmp_path)
    names = {}
    exec(compile(code, "README", "exec"), names)
    assert names["result"].time[-1] == pytest.approx(20.0) and (tmp_path / "rc.csv").is_file()
    # the swap it shows, as one expression, and the refusal it quotes
    words = " ".join(section.split())
    swap = re.search(r"\*\*Swapping the controller\*\* is one entry: `(system\.replace\(.*?\))`, or", words).group(1)
    swapped = eval(swap, {**names, "fmu": fmu})
    assert Path(swapped.components["ctrl"].fmu).stem == "LQController"
    assert ("plant.v2", "ctrl.v2") in swapped.connections
    quoted = re.search(r"`WiringError: (CrossCoupledController\.fmu cannot replace ctrl .*?) \.\.\.", words).group(1)
    from cosim.system import Component, WiringError

    with pytest.raises(WiringError) as refused:
        names["system"].replace("ctrl", Component(fmu("CrossCoupledController")))
    assert str(refused.value).startswith(quoted)
