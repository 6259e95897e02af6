"""The master: feedthrough ordering equals the discrete loop in numpy; wiring errors; cleanup."""
from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from cosim.master import SimulationError, simulate
from cosim.loops.two_mass_numpy import repetitive_loop
from cosim.system import Component, LinearTransformation, System, WiringError, evaluation_order


def rc_loop(fmu_dir, **controller):
    return System(
        components={"ref": Component(fmu_dir / "PeriodicReference.fmu"),
                    "ctrl": Component(fmu_dir / "RepetitiveController.fmu", controller),
                    "plant": Component(fmu_dir / "TwoMassPlant.fmu")},
        connections=[("ref.r", "ctrl.r"), ("plant.x1", "ctrl.y"), ("ctrl.u", "plant.u")])


def test_fmu_loop_equals_numpy_loop_over_ten_periods(fmu_dir):
    result = simulate(rc_loop(fmu_dir), stop_time=20.0)
    y, u = repetitive_loop(20000)
    assert np.max(np.abs(result["plant.x1"] - y)) < 1e-9
    assert np.max(np.abs(result["ctrl.u"] - u)) / np.max(np.abs(u)) < 1e-9


def test_feedthrough_order_reads_reference_and_plant_before_controller(fmu_dir):
    order = [str(p) for p in evaluation_order(rc_loop(fmu_dir))]
    assert order.index("ref.r") < order.index("ctrl.u")
    assert order.index("plant.x1") < order.index("ctrl.u")


def test_algebraic_loop_is_refused_with_its_variables(fmu_dir):
    two_controllers = System(
        components={"a": Component(fmu_dir / "RepetitiveController.fmu"),
                    "b": Component(fmu_dir / "RepetitiveController.fmu")},
        connections=[("a.u", "b.y"), ("b.u", "a.y")])
    with pytest.raises(WiringError, match=r"algebraic loop.*a\.u -> b\.y -> b\.u -> a\.y -> a\.u"):
        simulate(two_controllers, 1.0)


def test_connection_to_missing_variable_lists_the_variables(fmu_dir):
    system = rc_loop(fmu_dir)
    bad = System(system.components, [("ref.r", "ctrl.reference")])
    with pytest.raises(WiringError, match=r"ctrl has no variable 'reference'.*r, y, u, e"):
        simulate(bad, 1.0)


def test_output_to_output_connection_is_refused(fmu_dir):
    system = rc_loop(fmu_dir)
    with pytest.raises(WiringError, match="ctrl.u is a output, not an input|not an input"):
        simulate(System(system.components, [("ref.r", "ctrl.u")]), 1.0)


def test_unknown_parameter_names_the_allowed_ones(fmu_dir):
    with pytest.raises(WiringError, match=r"no parameter 'mass1'.*m1, m2"):
        simulate(System({"plant": Component(fmu_dir / "TwoMassPlant.fmu", {"mass1": 1.0})}, []), 0.01)


@pytest.mark.parametrize("name, value, expected", [
    ("m1", -1.0, r"m1 = -1 kg is out of range; allowed: \(0, inf\] kg"),
    ("m2", 0.0, r"m2 = 0 kg is out of range"),
    ("k2", -5.0, r"k2 = -5 N/m is out of range; allowed: \[0, inf\]"),
    ("M", float("nan"), r"M = nan is not finite"),
])
def test_bad_plant_parameter_names_the_component_variable_and_range(fmu_dir, name, value, expected):
    system = System({"plant": Component(fmu_dir / "TwoMassPlant.fmu", {name: value})}, [])
    with pytest.raises(SimulationError, match=r"plant: fmi2SetReal\(" + name + r" = .*" + expected):
        simulate(system, 0.01)


def test_period_below_one_sample_is_refused(fmu_dir):
    with pytest.raises(SimulationError, match=r"ctrl: fmi2SetInteger\(N = 0\).*N = 0 .*out of range"):
        simulate(rc_loop(fmu_dir, N=0), 0.01)


def test_non_finite_signal_is_refused_with_the_time(fmu_dir):
    # An absurd PD gain makes the loop diverge; the plant refuses the first non-finite input.
    with pytest.raises(SimulationError, match=r"fmi2SetReal\(.*\) returned (Error|Fatal) at t = .* s: .* is not finite"):
        simulate(rc_loop(fmu_dir, c1_b0=-1e300, c1_b1=0.0, repetitive=False), 5.0)


def test_swapping_the_controller_is_one_entry(fmu_dir):
    system = rc_loop(fmu_dir)
    lq = system.replace("ctrl", Component(fmu_dir / "LQController.fmu"), connections=[
        ("ref.r", "ctrl.r"), ("plant.x1", "ctrl.x1"), ("plant.v1", "ctrl.v1"),
        ("plant.x2", "ctrl.x2"), ("plant.v2", "ctrl.v2"), ("ctrl.u", "plant.u")])
    result = simulate(lq, 2.0)
    assert "ctrl.u" in result.names and np.all(np.isfinite(result["plant.x1"]))
    assert np.max(np.abs(result["plant.x1"])) > 0.1


@pytest.mark.parametrize("failure", ["fmu_error", "ctrl_c"])
def test_every_instance_is_terminated_and_freed_on_the_way_out(fmu_dir, monkeypatch, failure):
    import cosim.master as master

    closed = []
    original_close = master.Instance.close

    def recording_close(instance):
        had_component = instance.component is not None
        original_close(instance)
        closed.append((instance.name, had_component, instance.component))

    monkeypatch.setattr(master.Instance, "close", recording_close)
    if failure == "ctrl_c":
        def interrupted(*args, **kwargs):
            raise KeyboardInterrupt
        monkeypatch.setattr(master, "_run", interrupted)
        with pytest.raises(KeyboardInterrupt):
            simulate(rc_loop(fmu_dir), 1.0)
    else:
        with pytest.raises(SimulationError):
            simulate(rc_loop(fmu_dir, c1_b0=-1e300, c1_b1=0.0, repetitive=False), 5.0)
    assert sorted(name for name, _, _ in closed) == ["ctrl", "plant", "ref"]
    assert all(had and after is None for _, had, after in closed)


def reference_to_lq(fmu_dir, rate=1):
    return System(components={"ref": Component(fmu_dir / "PeriodicReference.fmu"),
                              "ctrl": Component(fmu_dir / "LQController.fmu", {"Nbar": 2.0}, rate=rate)},
                  connections=[("ref.r", "ctrl.r")])


def test_jacobi_delays_a_feedthrough_connection_by_one_step(fmu_dir):
    ordered = simulate(reference_to_lq(fmu_dir), 0.5)
    jacobi = simulate(reference_to_lq(fmu_dir), 0.5, algorithm="jacobi")
    np.testing.assert_allclose(ordered["ctrl.u"], 2.0 * ordered["ref.r"], atol=1e-15)
    np.testing.assert_allclose(jacobi["ctrl.u"][1:], 2.0 * jacobi["ref.r"][:-1], atol=1e-15)
    assert jacobi.timing["algorithm"] == "jacobi"


def test_jacobi_runs_what_the_ordered_master_refuses(fmu_dir):
    loop = System(components={"a": Component(fmu_dir / "RepetitiveController.fmu"),
                               "b": Component(fmu_dir / "RepetitiveController.fmu")},
                  connections=[("a.u", "b.y"), ("b.u", "a.y")])
    assert np.all(simulate(loop, 0.01, algorithm="jacobi")["a.u"] == 0.0)


def test_a_component_at_a_multiple_of_the_step_holds_its_output(fmu_dir):
    result = simulate(reference_to_lq(fmu_dir, rate=10), 0.1)
    u, r = result["ctrl.u"], result["ref.r"]
    sampled = np.repeat(2.0 * r[::10], 10)[: len(u)]
    np.testing.assert_allclose(u, sampled, atol=1e-15)


def test_record_a_subset_every_kth_point_and_stream_it_to_disk(fmu_dir, tmp_path):
    kept = simulate(rc_loop(fmu_dir), 1.0, record=["plant.x1"], output_interval=10)
    assert kept.names == ["plant.x1"] and len(kept.time) == 101 and kept.time[1] == pytest.approx(0.01)
    streamed = simulate(rc_loop(fmu_dir), 1.0, record=["plant.x1"], output_interval=10,
                        sink=tmp_path / "x1.csv")
    on_disk = np.genfromtxt(tmp_path / "x1.csv", delimiter=",", names=True)
    np.testing.assert_array_equal(on_disk["plantx1"], kept["plant.x1"])
    np.testing.assert_allclose(on_disk["time"], kept.time)
    with pytest.raises(KeyError, match="streamed"):
        streamed["plant.x1"]


def test_recording_an_unknown_output_lists_the_outputs(fmu_dir):
    with pytest.raises(WiringError, match=r"cannot record plant\.x3.*plant\.x1"):
        simulate(rc_loop(fmu_dir), 0.1, record=["plant.x3"])


def test_a_recorded_subset_reads_only_the_outputs_it_needs_and_equals_the_full_run(fmu_dir):
    import cosim.master as master

    full = simulate(rc_loop(fmu_dir), 1.0)
    subset = simulate(rc_loop(fmu_dir), 1.0, record=["plant.x2", "ctrl.u"])
    np.testing.assert_array_equal(subset["plant.x2"], full["plant.x2"])
    np.testing.assert_array_equal(subset["ctrl.u"], full["ctrl.u"])
    instances = {name: master.Instance(name, component.fmu)
                 for name, component in rc_loop(fmu_dir).components.items()}
    try:
        steps, read = master._plan(rc_loop(fmu_dir), instances, "ordered", ["plant.x2"])
    finally:
        for instance in instances.values():
            instance.close()
    assert sorted(read) == ["ctrl.u", "plant.x1", "plant.x2", "ref.r"]  # the connected ones and x2
    assert all(set(names) <= {"r", "x1", "x2", "u", "y"} for _, _, names, _ in steps)


def test_two_components_at_different_rates_are_each_sampled_on_their_own_grid(fmu_dir):
    system = reference_to_lq(fmu_dir, rate=4)
    system = System({"ref": Component(fmu_dir / "PeriodicReference.fmu", rate=3),
                     "ctrl": system.components["ctrl"]}, system.connections)
    result = simulate(system, 0.1)
    r_held = np.repeat(result["ref.r"][::3], 3)[:101]
    np.testing.assert_array_equal(result["ref.r"], r_held)
    expected_u = np.repeat(2.0 * r_held[::4], 4)[:101]  # ctrl samples the held r every 4th step
    np.testing.assert_allclose(result["ctrl.u"], expected_u, atol=1e-15)


def test_rates_without_a_small_common_multiple_are_refused(fmu_dir):
    system = System({"ref": Component(fmu_dir / "PeriodicReference.fmu", rate=997),
                     "ctrl": Component(fmu_dir / "LQController.fmu", rate=1009)}, [("ref.r", "ctrl.r")])
    with pytest.raises(WiringError, match=r"least common multiple is at most 10000"):
        simulate(system, 0.1)


# Bad arguments: refused before any FMU is instantiated, one line naming the argument and range


@pytest.mark.parametrize("step, arguments, message", [
    (3e-3, {"stop_time": 0.05}, r"stop_time = 0.05 s is not a whole number of steps of 0.003 s after "
                                r"start_time = 0.0 s; allowed: start_time \+ k \* step, nearest 0.048, 0.051 s"),
    (float("inf"), {"stop_time": 1.0}, r"step = inf: allowed: a finite number of seconds > 0"),
    (0.0, {"stop_time": 1.0}, r"step = 0.0 s: allowed: a finite number of seconds > 0"),
    (float("nan"), {"stop_time": 1.0}, r"step = nan: allowed"),
    (1e-3, {"stop_time": float("inf")}, r"stop_time = inf: allowed: a finite number of seconds > start_time"),
    (1e-3, {"stop_time": float("nan")}, r"stop_time = nan: allowed"),
    (1e-3, {"stop_time": "1"}, r"stop_time = '1': allowed"),
    (1e-3, {"stop_time": 1.0, "start_time": 2.0}, r"stop_time = 1.0 s must be greater than start_time = 2.0 s"),
    (1e-3, {"stop_time": 1e7}, r"is 1e\+10 steps of 0.001 s; allowed: at most 1000000000 steps"),
    (1e-3, {"stop_time": 1e5}, r"would keep .* values in memory; allowed: at most 100000000"),
    (1e-3, {"stop_time": 1.0, "output_interval": 0}, r"output_interval = 0: must be an integer >= 1"),
    (1e-3, {"stop_time": 1.0, "output_interval": True}, r"output_interval = True: must be an integer"),
    (1e-3, {"stop_time": 1.0, "output_interval": 2.5}, r"output_interval = 2.5: must be an integer"),
    (1e-3, {"stop_time": 1.0, "algorithm": "gauss"}, r"algorithm = 'gauss': must be one of ordered, jacobi"),
    (1e-3, {"stop_time": 1.0, "record": "plant.x1"}, r"record = 'plant.x1': must be a list"),
    (1e-3, {}, r"stop_time is not given and the system states none"),
])
def test_a_bad_argument_is_refused_before_any_work(fmu_dir, monkeypatch, step, arguments, message):
    import cosim.master as master

    def no_instances(*args, **kwargs):
        raise AssertionError("an FMU was instantiated for a run that should have been refused")

    monkeypatch.setattr(master, "Instance", no_instances)
    system = replace(rc_loop(fmu_dir), step=step)
    with pytest.raises(WiringError, match=message) as refused:
        simulate(system, **arguments)
    assert "\n" not in str(refused.value)


def test_a_stop_time_of_whole_steps_ends_exactly_there(fmu_dir):
    system = replace(rc_loop(fmu_dir), step=3e-3)
    ctrl = system.components["ctrl"]  # discretised at the step it is run at
    result = simulate(system.replace("ctrl", Component(ctrl.fmu, {**ctrl.parameters, "sample_time": 3e-3})), 0.051)
    assert len(result.time) == 18 and result.time[-1] == pytest.approx(0.051, abs=1e-15)


def test_the_systems_own_experiment_is_the_default(fmu_dir):
    result = simulate(replace(rc_loop(fmu_dir), start_time=0.5, stop_time=0.6))
    assert result.time[0] == 0.5 and len(result.time) == 101


def test_a_corrupt_fmu_file_is_named(fmu_dir, tmp_path):
    corrupt = tmp_path / "Broken.fmu"
    corrupt.write_bytes(b"PK\x03\x04 but no archive")
    system = rc_loop(fmu_dir).replace("ctrl", Component(corrupt))
    with pytest.raises(WiringError, match=rf"FMU file {re.escape(str(corrupt))} is not a ZIP archive"):
        simulate(system, 0.01)


def test_a_transformation_scales_what_the_connection_carries(fmu_dir):
    system = System({"ref": Component(fmu_dir / "PeriodicReference.fmu"),
                     "ctrl": Component(fmu_dir / "LQController.fmu", {"Nbar": 2.0})},
                    [("ref.r", "ctrl.r")], transformations={"ctrl.r": LinearTransformation(1000.0, -1.0)})
    result = simulate(system, 0.1)
    np.testing.assert_allclose(result["ctrl.u"], 2.0 * (1000.0 * result["ref.r"] - 1.0), rtol=1e-14)
    with pytest.raises(WiringError, match=r"transformation on 'ctrl.x1': no connection ends there"):
        simulate(replace(system, transformations={"ctrl.x1": LinearTransformation(2.0)}), 0.1)


SIGTERM_PROBE = """
import sys
from pathlib import Path
import cosim.master as master
from cosim.master import simulate
from cosim.system import Component, System

fmus = Path(sys.argv[1])
original_close = master.Instance.close
def close(instance):
    freed = instance.component is not None
    original_close(instance)
    print("freed", instance.name, freed, flush=True)
master.Instance.close = close
system = System({"ref": Component(fmus / "PeriodicReference.fmu"),
                 "ctrl": Component(fmus / "RepetitiveController.fmu"),
                 "plant": Component(fmus / "TwoMassPlant.fmu")},
                [("ref.r", "ctrl.r"), ("plant.x1", "ctrl.y"), ("ctrl.u", "plant.u")])
simulate(system, 0.001)
print("unpacked", master._EXTRACTED._root, flush=True)
simulate(system, 1e5, sink=Path(sys.argv[2]), record=["plant.x1"])
print("the run was not interrupted", flush=True)
"""


@pytest.mark.parametrize("flavour, stop_signal, returncode", [
    ("python", signal.SIGTERM, 143),
    # a native FMU runs no Python: the stepping loop itself looks for pending signals
    ("native", signal.SIGTERM, 143),
    ("native", signal.SIGINT, -signal.SIGINT),  # an uncaught KeyboardInterrupt, after the cleanup
])
def test_a_signal_frees_every_instance_and_removes_the_unpacked_fmus(fmu_dir, tmp_path, flavour, stop_signal,
                                                                     returncode):
    fmus = fmu_dir / "native" if flavour == "native" else fmu_dir
    probe = subprocess.Popen([sys.executable, "-c", SIGTERM_PROBE, str(fmus), str(tmp_path / "x1.csv")],
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        lines = [probe.stdout.readline() for _ in range(4)]  # three freed, then the folder
        unpacked = Path(lines[3].split(" ", 1)[1].strip())
        assert unpacked.is_dir()
        deadline = time.monotonic() + 30
        while not (tmp_path / "x1.csv").exists() and time.monotonic() < deadline:
            time.sleep(0.05)
        time.sleep(0.3)  # inside the stepping loop
        probe.send_signal(stop_signal)
        out, err = probe.communicate(timeout=30)
    finally:
        probe.kill()
    assert probe.returncode == returncode, err  # the signal's exit status, not a crash
    assert sorted(out.split("\n")[:3]) == ["freed ctrl True", "freed plant True", "freed ref True"]
    assert "the run was not interrupted" not in out
    assert not unpacked.exists()


def test_a_run_streamed_in_many_blocks_equals_the_run_kept_in_memory(fmu_dir, tmp_path):
    system = rc_loop(fmu_dir / "native")
    kept = simulate(system, 10.0)  # 10001 rows: three blocks of the stream, the last one partial
    simulate(system, 10.0, sink=tmp_path / "rows.csv")
    on_disk = np.loadtxt(tmp_path / "rows.csv", delimiter=",", skiprows=1)
    assert on_disk.shape == (10001, 1 + len(kept.names))
    np.testing.assert_array_equal(on_disk[:, 0], kept.time)
    np.testing.assert_array_equal(on_disk[:, 1:], kept.values)


def test_timing_counts_every_call_and_the_seconds_inside_them(fmu_dir):
    import cosim.master as master

    system, steps = rc_loop(fmu_dir), 200
    timed = simulate(system, steps * system.step, timing=True).timing
    instances = {name: master.Instance(name, component.fmu) for name, component in system.components.items()}
    try:
        plan, _ = master._plan(system, instances, "ordered", None)
    finally:
        for instance in instances.values():
            instance.close()
    # every transfer at each of the 201 points, every component's doStep after all but the last
    assert timed["fmu_calls"] == (steps + 1) * len(plan) + steps * len(system.components)
    assert set(timed["calls"]) == {f"{name}.{kind}" for name in system.components
                                   for kind in ("get", "set", "doStep")}
    assert all(seconds > 0 for key, seconds in timed["calls"].items() if not key.startswith("ref.set"))
    assert timed["calls"]["ref.set"] == 0.0  # the reference has no inputs
    assert sum(timed["calls"].values()) < timed["wall_s"]


def test_an_output_that_overflows_is_refused_naming_it_not_returned(fmu_dir, tmp_path):
    # 1e308 * r is finite; the controller's u = Nbar * r overflows to inf. The FMI layer of our FMUs
    # fails the step that made it so (the master's own check of recorded values stands for FMUs
    # without one)
    system = System({"ref": Component(fmu_dir / "PeriodicReference.fmu"),
                     "ctrl": Component(fmu_dir / "LQController.fmu", {"Nbar": 2.0})},
                    [("ref.r", "ctrl.r")], transformations={"ctrl.r": LinearTransformation(1e308)})
    first = simulate(system, 0.1)["ctrl.u"]  # r < 0.9 until then: u finite
    assert np.all(np.isfinite(first))
    with pytest.raises(SimulationError, match=r"ctrl: fmi2DoStep returned Error at t = 0.1\d* s: fmi2DoStep: "
                                              r"output u = inf at t = 0.1\d* is not finite"):
        simulate(system, 0.5)
    with pytest.raises(SimulationError, match=r"output u = inf at t = 0.1\d* is not finite"):
        simulate(system, 0.5, sink=tmp_path / "rows.csv")


ADDRESS_SANITIZER_PROBE = """
import importlib.util, sys, tempfile
from pathlib import Path
spec = importlib.util.spec_from_file_location("cosim._stepping", sys.argv[1])
stepping = importlib.util.module_from_spec(spec)
spec.loader.exec_module(stepping)
sys.modules["cosim._stepping"] = stepping  # the master imports this build, not the installed one
from cosim.master import simulate
from cosim.system import Component, LinearTransformation, System
for fmus in (Path(sys.argv[2]), Path(sys.argv[2]) / "native"):
    system = System({"ref": Component(fmus / "PeriodicReference.fmu", rate=3),
                     "ctrl": Component(fmus / "RepetitiveController.fmu"),
                     "plant": Component(fmus / "TwoMassPlant.fmu")},
                    [("ref.r", "ctrl.r"), ("plant.x1", "ctrl.y"), ("ctrl.u", "plant.u")],
                    transformations={"ctrl.r": LinearTransformation(1.0, 1e-3)})
    kept = simulate(system, 10.0)
    simulate(system, 10.0, sink=Path(tempfile.mkdtemp()) / "rows.csv", output_interval=3)
    timed = simulate(system, 10.0, timing=True, record=["plant.x1"], algorithm="jacobi")
    print(fmus.name, kept.values.shape, timed.timing["fmu_calls"], flush=True)
"""


@pytest.mark.slow
def test_the_stepping_loop_runs_clean_under_the_address_sanitizer(fmu_dir, tmp_path):
    # every path of the C loop: rates (phases), a transformation and a scattered set (gathered
    # sources), rows kept and streamed in blocks, timers, both algorithms, Python and native FMUs
    import sysconfig

    import cosim

    library = tmp_path / f"_stepping{sysconfig.get_config_var('EXT_SUFFIX')}"
    subprocess.run(["gcc", "-O1", "-g", "-fsanitize=address", "-fno-omit-frame-pointer", "-shared", "-fPIC",
                    "-I", sysconfig.get_paths()["include"], str(Path(cosim.__file__).parent / "_stepping.c"),
                    "-o", str(library)], check=True)
    runtime = subprocess.run(["gcc", "-print-file-name=libasan.so"], capture_output=True, text=True,
                             check=True).stdout.strip()
    done = subprocess.run([sys.executable, "-c", ADDRESS_SANITIZER_PROBE, str(library), str(fmu_dir)],
                          capture_output=True, text=True, timeout=600,
                          env={**os.environ, "LD_PRELOAD": runtime, "ASAN_OPTIONS": "detect_leaks=0:exitcode=99"})
    assert done.returncode == 0, done.stderr[-3000:]
    assert done.stdout.split("\n")[:2] == ["fmus (10001, 8) 66672", "native (10001, 8) 66672"], done.stdout
