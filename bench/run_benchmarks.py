"""The benchmark suite (issue 7): one table of ratios, each measured in this run on this machine.

    python bench/run_benchmarks.py [--repeat 3] [--sweep-samples 200] [--memory-steps 1000000]

Rows, each against its target:
  1. our master vs fmpy's own simulate_fmu, TwoMassPlant alone, 20 s at 1 ms (ours not slower)
  2. each paper's FMU loop vs the same loop in plain numpy (within 5x), both returning the same
     signals (the FMU loop records those; its time recording every output is in the note); the
     largest difference between the two is printed
  3. the master's own time (outside the FMUs' get/set/doStep calls) as a share of each loop's
     stepping time (under 25 %): the master run with every FMU call replaced by a no-op, over
     the real run (``measure.master_share``; per-call timers, also printed, overstate it)
  4. a sweep of paper 000 (``cosim.sweep``) on 1 vs 2 local worker processes (1.8x on 2 cores)
  5. paper 002's SQP tuning (``ccc_tuning.tune``): wall time (under 10 s) and evaluations
  6. peak RSS of a long run of paper 000's loop vs a 100x shorter one, each in a fresh process
     (flat: at most 1.1x, when a fixed subset is recorded to disk)
Times are the best of ``--repeat`` runs (the FMU and numpy loops run in turn, so both see the same
load), except the sweeps and the tuning (one run each).
"""
from __future__ import annotations

import argparse
import os
import platform
import subprocess
import sys
import tempfile
import time
from dataclasses import asdict
from pathlib import Path

import numpy as np
from scipy.linalg import expm

from measure import best_of, best_of_alternating, master_share

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "models"))  # the shaped input's design, packed into ShapedReference

from shaped_input import shaped_input  # noqa: E402

from cosim import sweep  # noqa: E402
from cosim.design import pid  # noqa: E402
from cosim.design.ccc import GAIN_SETS  # noqa: E402
from cosim.design.ccc_tuning import tune  # noqa: E402
from cosim.experiments.pid import WINDOW_S  # noqa: E402
from cosim.loops import fmu, two_mass_loop  # noqa: E402
from cosim.loops.contour import ccc_loop, path_duration  # noqa: E402
from cosim.loops.shaped_pid import BENCHMARK_REFERENCE, pid_gains, shaped_pid_loop  # noqa: E402
from cosim.master import simulate  # noqa: E402
from cosim.loops.two_mass_numpy import repetitive_loop  # noqa: E402
from cosim.loops.contour_numpy import ccc_polygon_loop  # noqa: E402
from cosim.system import Component, System  # noqa: E402

STEP_S = 1e-3
SINGLE_FMU_STOP_S = 20.0
RC_STOP_S = 20.0
MEMORY_CODE = """
import os, re, sys, tempfile
from cosim.loops import two_mass_loop
from cosim.master import simulate
system = two_mass_loop("rc")
steps = int(sys.argv[1])
sink = os.path.join(tempfile.mkdtemp(), "x1.csv")
result = simulate(system, stop_time=steps * system.step, record=["ref.r", "plant.x1"], sink=sink)
peak_kb = re.search(r"VmHWM:\\s+(\\d+) kB", open("/proc/self/status").read()).group(1)
print(int(peak_kb) * 1024, os.path.getsize(sink), flush=True)
"""

def shaped_pid_numpy(steps: int, profile, gains: dict, plant: pid.TwoMassDesignPlant,
                     h: float = STEP_S) -> tuple[np.ndarray, np.ndarray]:
    """Paper 001's loop of ``loops.shaped_pid.shaped_pid_loop`` in plain numpy: x1, x2 (m) at t_0 ...
    t_steps. u = PID(r - x1) + F_ref with the PIDController's backward Euler law; the free
    two-mass plant (k1 = k3 = 0, spring k and damper b between the masses, input gain g_a) by
    exact zero-order hold; F_ref and r from the shaped profile."""
    m1, m2, k, b = plant.m1, plant.m2, plant.k, plant.b
    augmented = np.zeros((5, 5))
    augmented[:4, :4] = [[0, 1, 0, 0], [-k / m1, -b / m1, k / m1, b / m1],
                         [0, 0, 0, 1], [k / m2, b / m2, -k / m2, -b / m2]]
    augmented[1, 4] = plant.gain / m1
    exponential = expm(augmented * h)
    Ad, Bd = exponential[:4, :4], exponential[:4, 4]
    t = h * np.arange(steps + 1)
    force, r = profile.force(t), profile.position(t)
    kp, ki, kd, tau = gains["Kp"], gains["Ki"], gains["Kd"], gains["tau"]
    x = np.zeros(4)
    integral = derivative = last = 0.0
    x1, x2 = np.zeros(steps + 1), np.zeros(steps + 1)
    for n in range(steps + 1):
        x1[n], x2[n] = x[0], x[2]
        e = r[n] - x[0]
        derivative = (tau * derivative + kd * (e - last)) / (tau + h)
        integral += h * e
        last = e
        x = Ad @ x + Bd * (kp * e + ki * integral + derivative + force[n])
    return x1, x2


def machine() -> str:
    lines = Path("/proc/cpuinfo").read_text().splitlines()
    model = next((line.split(":", 1)[1].strip() for line in lines if line.startswith("model name")),
                 platform.processor() or platform.machine())
    return (f"{model}, {sweep.default_workers()} cores available, {platform.system()} "
            f"{platform.release()}, Python {platform.python_version()}")


def single_fmu(repeat: int) -> list[tuple]:
    from fmpy import extract, simulate_fmu

    path = fmu("TwoMassPlant")
    system = System({"plant": Component(path, {"u": 0.5})}, [])
    unzipped = extract(str(path), tempfile.mkdtemp(prefix="bench_fmpy_"))
    ours, _ = best_of(repeat, lambda: simulate(system, SINGLE_FMU_STOP_S))
    theirs, _ = best_of(repeat, lambda: simulate_fmu(
        unzipped, stop_time=SINGLE_FMU_STOP_S, step_size=STEP_S, output_interval=STEP_S,
        fmi_type="CoSimulation", start_values={"u": 0.5}))
    return [("master / fmpy simulate_fmu, TwoMassPlant alone, 20 s at 1 ms", ours / theirs,
             "<= 1", ours <= theirs, f"ours {ours:.3f} s, fmpy {theirs:.3f} s; both record "
                                     "every output at every step, FMU extracted beforehand")]


def paper_loops(repeat: int) -> list[tuple]:
    design = pid.benchmark_design()
    gains = pid_gains(design)
    reference = BENCHMARK_REFERENCE
    profile = shaped_input(reference["omega_0"], reference["gamma"], reference["n"],
                           reference["x_f"], reference["F_peak"], reference["mass"])
    pid_steps = int(round((profile.move_time + WINDOW_S) / STEP_S))
    ccc_steps = int(round(path_duration("polygon") / STEP_S))
    rc_steps = int(round(RC_STOP_S / STEP_S))
    loops = {
        "000 repetitive, 20 s": (two_mass_loop("rc"), rc_steps,
                                 lambda: repetitive_loop(rc_steps)[:1], ["plant.x1"]),
        f"001 shaped PID, {pid_steps * STEP_S:.1f} s": (
            shaped_pid_loop(gains, pid.BENCHMARK), pid_steps,
            lambda: shaped_pid_numpy(pid_steps, profile, gains, pid.BENCHMARK),
            ["plant.x1", "plant.x2"]),
        f"002 CCC circle, {ccc_steps * STEP_S:.2f} s": (
            ccc_loop(asdict(GAIN_SETS["paper_optimal"]), path="polygon"), ccc_steps,
            lambda: ccc_polygon_loop(ccc_steps), ["x.p", "y.p"]),
    }
    rows = []
    for label, (system, steps, numpy_run, names) in loops.items():
        # the FMU loop records what the numpy loop returns; every output costs a read per step
        cosim_s, result, numpy_s, signals = best_of_alternating(
            repeat, lambda: simulate(system, steps * STEP_S, record=names), numpy_run)
        every_s, _ = best_of(repeat, lambda: simulate(system, steps * STEP_S))
        difference = max(float(np.max(np.abs(result[name] - signal)))
                         for name, signal in zip(names, signals, strict=True))
        rows.append((f"FMU loop / numpy loop, {label}", cosim_s / numpy_s, "<= 5",
                     cosim_s / numpy_s <= 5.0,
                     f"FMU {cosim_s:.3f} s, numpy {numpy_s:.3f} s, both returning {', '.join(names)}; "
                     f"max |difference| {difference:.2g}; FMU loop recording every output "
                     f"{every_s:.3f} s ({every_s / numpy_s:.2f}x)"))
        measured = master_share(lambda timing: simulate(system, steps * STEP_S, record=names,
                                                        timing=timing), repeat)
        share = measured["share"]
        rows.append((f"master's own share of the time, {label}", 100 * share, "< 25 %",
                     share < 0.25,
                     f"stepping {measured['real_s']:.3f} s; the master alone, every FMU call a "
                     f"no-op, {measured['master_alone_s']:.3f} s; with per-call timers instead "
                     f"(their own cost billed to the master) {100 * measured['timed_share']:.0f} %"))
    return rows


def sweeps(samples: int) -> list[tuple]:
    plan = sweep.SweepPlan("rc", samples=samples, seed=0)
    seconds = {}
    with tempfile.TemporaryDirectory(prefix="bench_sweep_") as directory:
        for workers in (1, 2):
            started = time.perf_counter()
            records = sweep.run_sweep(plan, Path(directory) / f"w{workers}.jsonl", workers=workers,
                                      progress=False)
            seconds[workers] = time.perf_counter() - started
            finished = sum(r["status"] == "ok" for r in records)
    speedup = seconds[1] / seconds[2]
    return [(f"sweep of {samples} paper-000 samples, 1 / 2 local workers", speedup, ">= 1.8",
             speedup >= 1.8, f"1 worker {seconds[1]:.1f} s, 2 workers {seconds[2]:.1f} s "
                             f"(cluster start included); {finished} of {samples} samples ok")]


def tuning() -> list[tuple]:
    started = time.perf_counter()
    result = tune()
    wall = time.perf_counter() - started
    return [("SQP tuning of paper 002 (s)", wall, "< 10 s", wall < 10.0,
             f"{result.n_evaluations} model evaluations, {result.n_iterations} iterations, "
             f"objective {result.objective:.4g}: {result.message}")]


def memory(long_steps: int) -> list[tuple]:
    environment = {**os.environ, "PYTHONPATH": os.pathsep.join(
        [str(ROOT / "pysrc"), *filter(None, [os.environ.get("PYTHONPATH")])])}
    peaks, recorded = {}, {}
    for steps in (long_steps // 100, long_steps):
        # a fresh process each, its own high-water mark VmHWM (ru_maxrss would carry the forking
        # parent's peak over exec); one that ran FMUs may abort at exit (the pythonfmu defect),
        # so the numbers printed before are what counts
        done = subprocess.run([sys.executable, "-c", MEMORY_CODE, str(steps)], env=environment,
                              capture_output=True, text=True)
        words = done.stdout.split()
        if len(words) != 2:
            raise RuntimeError(f"memory run of {steps} steps printed {done.stdout!r}; "
                               f"stderr: {done.stderr[-2000:]}")
        peaks[steps], recorded[steps] = (int(word) for word in words)
    short, long = long_steps // 100, long_steps
    ratio = peaks[long] / peaks[short]
    mb = {steps: value / 2**20 for steps, value in peaks.items()}
    return [(f"peak RSS, {long:,} / {short:,} steps of paper 000's loop", ratio, "<= 1.1 (flat)",
             ratio <= 1.1,
             f"{mb[short]:.0f} MB vs {mb[long]:.0f} MB, recording r and x1 of every step to a CSV "
             f"file ({recorded[long] / 2**20:.0f} MB on disk)")]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3, help="best of N for the timed runs")
    parser.add_argument("--sweep-samples", type=int, default=200)
    parser.add_argument("--memory-steps", type=int, default=1_000_000)
    args = parser.parse_args()
    load_before = os.getloadavg()
    rows = single_fmu(args.repeat) + paper_loops(args.repeat) + sweeps(args.sweep_samples)
    rows += tuning() + memory(args.memory_steps)
    load_after = os.getloadavg()
    print(f"servo-fmu benchmarks, {time.strftime('%Y-%m-%d %H:%M')}, {machine()}")
    print(f"load average (1, 5, 15 min) before: {', '.join(f'{x:.2f}' for x in load_before)}; "
          f"after: {', '.join(f'{x:.2f}' for x in load_after)} (other jobs on the machine slow "
          "the parallel rows most)")
    print()
    print("| benchmark | measured | target | verdict | how |")
    print("|---|---|---|---|---|")
    for name, value, target, met, note in rows:
        print(f"| {name} | {value:.3g} | {target} | {'met' if met else 'NOT met'} | {note} |")


if __name__ == "__main__":
    main()
