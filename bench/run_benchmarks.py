"""The benchmark suite (issue 7): one table of ratios, each measured in this run on this machine.

    python bench/run_benchmarks.py [--repeat 3] [--sweep-samples 200] [--memory-steps 1000000]

Rows, each against its target:
  1. our master vs fmpy's own simulate_fmu, TwoMassPlant alone, 20 s at 1 ms (ours not slower)
  2. each paper's FMU loop vs the same loop in plain numpy (within 5x), both returning the same
     signals (the FMU loop records those; its time recording every output is in the note); the
     largest difference between the two is printed
  3. the master's own time (outside the FMUs' get/set/doStep calls) as a share of each loop's
     stepping time (under 25 %): the master run with every FMU call replaced by a C no-op, over
     the real run (``measure.master_share``; per-call timers, also printed, overstate it)
  4. a sweep of paper 000 (``cosim.sweep``) on 1 vs 2 local worker processes (1.8x on 2 cores)
  5. paper 002's SQP tuning (``ccc_tuning.tune``): wall time (under 10 s) and evaluations
  6. peak RSS of a long run of paper 000's loop vs a 100x shorter one, each in a fresh process
     (flat: at most 1.1x, when a fixed subset is recorded to disk)
  7. the native flavour (``cosim.fmu_folder.set_flavour("native")``, fmus/native/): each paper's
     loop of native single FMUs through our master vs the numpy loop (not slower), and the
     paper's native loop FMU at a 10 ms communication step, driven by our master (a System of
     that one FMU) and by fmpy's simulate_fmu, vs the numpy loop over the same steps (10x faster);
     with fmpy's own cost of the run (every doStep and getReal a C no-op), the best any FMU
     could reach through it
  8. what a master's FMU call costs: the ctypes floor (an fmi2GetReal of no values from Python,
     the layer's state check only: what a master stepping in Python pays at the least) and our
     master's stepping time per fmi2 call over paper 000's loop of native FMUs (its stepping
     loop is C, ``cosim._stepping``), with its own share
  9. the main job, ``cosim run all`` (fresh processes, one after the other): in parallel
     processes (its default) over the sum of its co-simulations' time, against the same ratio of
     the experiments run one after the other in one process (``--jobs 1``, what ``cosim run all``
     did before): at most 3/8 of it; with the bound the machine's cores allow (the longest
     experiment, or all of them spread over the cores, whichever is longer)
  10. ShapedReference's initialisation (its design of eq. 11) at the ends of its parameter ranges,
     native and Python: the work is bounded by the ranges (under 100 ms native, 1 s Python)
Times are the best of ``--repeat`` runs (the FMU and numpy loops run in turn, so both see the same
load; 3x as many for the short runs of rows 7 and 8), except the sweeps and the tuning (one run
each).
"""
from __future__ import annotations

import argparse
import ctypes
import math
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

from measure import best_of, best_of_alternating, fmpy_alone, master_share

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "models"))  # the shaped input's design, packed into ShapedReference

from shaped_input import shaped_input  # noqa: E402

from cosim import fmu_folder, master, sweep  # noqa: E402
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
from cosim.loop_fmus import LOOPS  # noqa: E402
from cosim.system import Component, System  # noqa: E402

STEP_S = 1e-3
LOOP_STEP_S = 1e-2  # the loop FMUs' communication step: ten internal steps per call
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


def _paper_runs(whole_loop_steps: int = 1) -> tuple:
    """Paper 001's PID gains and shaped profile, and the steps of each paper's run (001, 002, 000),
    each rounded down to a multiple of ``whole_loop_steps``."""
    gains = pid_gains(pid.benchmark_design())
    reference = BENCHMARK_REFERENCE
    profile = shaped_input(reference["omega_0"], reference["gamma"], reference["n"],
                           reference["x_f"], reference["F_peak"], reference["mass"])
    steps = [int(round(duration / STEP_S)) // whole_loop_steps * whole_loop_steps
             for duration in (profile.move_time + WINDOW_S, path_duration("polygon"), RC_STOP_S)]
    return gains, profile, *steps


def _paper_loop_runs(gains: dict, profile, pid_steps: int, ccc_steps: int, rc_steps: int) -> dict:
    """label -> (System in the flavour in use, steps, numpy run of n steps, recorded names, loop FMU)."""
    return {
        "000 repetitive": (two_mass_loop("rc"), rc_steps, lambda n: repetitive_loop(n)[:1], ["plant.x1"],
                           "RepetitiveLoop"),
        "001 shaped PID": (shaped_pid_loop(gains, pid.BENCHMARK), pid_steps,
                           lambda n: shaped_pid_numpy(n, profile, gains, pid.BENCHMARK),
                           ["plant.x1", "plant.x2"], "ShapedPIDLoop"),
        "002 CCC circle": (ccc_loop(asdict(GAIN_SETS["paper_optimal"]), path="polygon"), ccc_steps,
                           ccc_polygon_loop, ["x.p", "y.p"], "ContourLoop"),
    }


def paper_loops(repeat: int) -> list[tuple]:
    loops = _paper_loop_runs(*_paper_runs())
    rows = []
    for label, (system, steps, numpy_run, names, _) in loops.items():
        label = f"{label}, {steps * STEP_S:g} s"
        # the FMU loop records what the numpy loop returns; every output costs a read per step
        cosim_s, result, numpy_s, signals = best_of_alternating(
            repeat, lambda: simulate(system, steps * STEP_S, record=names), lambda: numpy_run(steps))
        every_s, _ = best_of(repeat, lambda: simulate(system, steps * STEP_S))
        difference = _largest_difference(result, names, signals)
        rows.append((f"FMU loop / numpy loop, {label}", cosim_s / numpy_s, "<= 5",
                     cosim_s / numpy_s <= 5.0,
                     f"FMU {cosim_s:.3f} s, numpy {numpy_s:.3f} s, both returning {', '.join(names)}; "
                     f"largest difference {difference:.2g}; FMU loop recording every output "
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


def _largest_difference(result, names, signals, every: int = 1) -> float:
    """The largest |recorded - numpy| over the names, the numpy signals taken every ``every``-th."""
    return max(float(np.max(np.abs(result[name] - signal[::every])))
               for name, signal in zip(names, signals, strict=True))


def _ctypes_floor(calls: int = 200_000) -> float:
    """Seconds per fmi2GetReal of no values on a native FMU called from Python through ctypes
    (``ctypes.PyDLL``, arguments made once): what a master whose stepping loop is Python pays
    per FMU call at the least."""
    instance = master.Instance("floor", fmu("TwoMassPlant"))
    try:
        instance.instantiate()
        instance.initialize(0.0, 1.0)
        function = ctypes.PyDLL(instance._fmu.dll._name, handle=instance._fmu.dll._handle).fmi2GetReal
        function.restype = ctypes.c_int
        arguments = (ctypes.c_void_p(instance.component), (ctypes.c_uint * 1)(0), ctypes.c_size_t(0),
                     (ctypes.c_double * 1)())
        best = math.inf
        for _ in range(3):
            started = time.perf_counter()
            for _ in range(calls):
                function(*arguments)
            best = min(best, (time.perf_counter() - started) / calls)
        return best
    finally:
        instance.close()


def native_flavour(repeat: int) -> list[tuple]:
    from fmpy import extract, simulate_fmu

    # runs of milliseconds, which other jobs on the machine disturb most: more of them to pick from
    repeat *= 3

    flavour = fmu_folder.flavour()
    fmu_folder.set_flavour("native")
    try:
        # every run a whole number of the loop FMUs' 10 ms steps
        loops = _paper_loop_runs(*_paper_runs(round(LOOP_STEP_S / STEP_S)))
        floor = _ctypes_floor()
        loop_fmus = {label: fmu(entry[4]) for label, entry in loops.items()}
    finally:
        fmu_folder.set_flavour(flavour)
    rows = []
    for paper, (system, steps, numpy_run, names, loop_name) in loops.items():
        label = f"{paper}, {steps * STEP_S:g} s"
        singles_s, result, numpy_s, signals = best_of_alternating(
            repeat, lambda: simulate(system, steps * STEP_S, record=names), lambda: numpy_run(steps))
        rows.append((f"native single FMUs through our master / numpy loop, {label}", singles_s / numpy_s, "<= 1",
                     singles_s <= numpy_s,
                     f"master {singles_s:.3f} s, numpy {numpy_s:.3f} s; largest difference "
                     f"{_largest_difference(result, names, signals):.2g}"))
        exposed = {source: output for output, source in
                   next(loop for loop in LOOPS if loop.name == loop_name).outputs.items()}
        loop_system = System({"loop": Component(loop_fmus[paper], {})}, [], step=LOOP_STEP_S)
        # the process's first run of this FMU also loads its library (once per process)
        first_s, _ = best_of(1, lambda: simulate(loop_system, steps * STEP_S))
        by_master_s, by_master, numpy_s, signals = best_of_alternating(
            repeat, lambda: simulate(loop_system, steps * STEP_S, record=[f"loop.{exposed[n]}" for n in names]),
            lambda: numpy_run(steps))
        recorded = [f"loop.{exposed[name]}" for name in names]
        difference = _largest_difference(by_master, recorded, signals, every=round(LOOP_STEP_S / STEP_S))
        # a run of one step: what the run costs before and around its stepping
        start_up_s, _ = best_of(repeat, lambda: simulate(loop_system, LOOP_STEP_S, record=recorded))
        rows.append((f"numpy loop / native loop FMU at 10 ms through our master, {label}", numpy_s / by_master_s,
                     ">= 10", numpy_s >= 10 * by_master_s,
                     f"loop FMU {by_master_s * 1e3:.1f} ms, of which a run of one step (instantiating, "
                     f"initialising) {start_up_s * 1e3:.1f} ms; the process's first run, which also loads the "
                     f"library, {first_s * 1e3:.1f} ms; numpy {numpy_s:.3f} s; largest difference every 10 ms "
                     f"{difference:.2g}"))
        unzipped = extract(str(loop_fmus[paper]), tempfile.mkdtemp(prefix="bench_loop_"))

        def by_fmpy(stop: float):
            return simulate_fmu(unzipped, stop_time=stop, step_size=LOOP_STEP_S, output_interval=LOOP_STEP_S,
                                fmi_type="CoSimulation")
        by_fmpy_s, _, numpy_s, _ = best_of_alternating(repeat, lambda: by_fmpy(steps * STEP_S),
                                                       lambda: numpy_run(steps))
        start_up_s, _ = best_of(repeat, lambda: by_fmpy(LOOP_STEP_S))
        fmpy_alone_s = fmpy_alone(unzipped, steps * STEP_S, LOOP_STEP_S, repeat)
        rows.append((f"numpy loop / native loop FMU at 10 ms through fmpy simulate_fmu, {label}",
                     numpy_s / by_fmpy_s, ">= 10", numpy_s >= 10 * by_fmpy_s,
                     f"fmpy {by_fmpy_s * 1e3:.1f} ms, of which a run of one step {start_up_s * 1e3:.1f} ms "
                     f"(recording every output, FMU extracted beforehand); numpy {numpy_s:.3f} s; fmpy's "
                     f"own stepping alone (every doStep and getReal a C no-op) {fmpy_alone_s * 1e3:.1f} ms, "
                     f"so no FMU could do better than {numpy_s / fmpy_alone_s:.1f}x through fmpy"))
    system, steps, _, names, _ = loops["000 repetitive"]
    measured = master_share(lambda timing: simulate(system, steps * STEP_S, record=names, timing=timing), repeat)
    calls = measured["calls"]
    rows.append(("ctypes floor: fmi2GetReal of no values on a native FMU, from Python through ctypes (us)",
                 floor * 1e6, "-", None, "ctypes.PyDLL, arguments made once; the FMU does only its state check: "
                                         "what a master stepping in Python pays per call at the least"))
    rows.append(("our master, stepping time per fmi2 call, 000 repetitive on native single FMUs (us)",
                 measured["real_s"] / calls * 1e6, "-", None,
                 f"{calls} calls in {measured['real_s']:.3f} s; the master alone (every FMU call a C no-op) "
                 f"{measured['master_alone_s'] / calls * 1e6:.3f} us per call (its loop is C: cosim._stepping), "
                 f"the rest the FMUs' own work"))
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


#: ShapedReference parameters at the ends of their declared ranges (the costliest designs)
SHAPED_LIMITS = ({"n": 100, "n_terms": 20, "rho": 1e6}, {"n": 100, "n_terms": 20, "omega_0": 1e4},
                 {"n": 100, "n_terms": 20, "rho": 0.0, "gamma": 99.0})


def _shaped_initialisation_s(path: Path, parameters: dict) -> float:
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    description = read_model_description(str(path))
    variables = {v.name: v for v in description.modelVariables}
    slave = FMU2Slave(guid=description.guid, unzipDirectory=extract(str(path)),
                      modelIdentifier=description.coSimulation.modelIdentifier, instanceName="limits")
    slave.instantiate()
    for name, value in parameters.items():
        setter = slave.setInteger if variables[name].type == "Integer" else slave.setReal
        setter([variables[name].valueReference], [value])
    slave.setupExperiment(startTime=0.0)
    started = time.perf_counter()
    slave.enterInitializationMode()
    slave.exitInitializationMode()
    elapsed = time.perf_counter() - started
    slave.freeInstance()
    return elapsed


def shaped_design_limits(repeat: int) -> list[tuple]:
    rows = []
    for flavour, folder, limit in (("native", ROOT / "fmus" / "native", 0.1), ("Python", ROOT / "fmus", 1.0)):
        # each repeat a rho of its own: the Python flavour keeps the designs of a process cached
        worst = max(min(_shaped_initialisation_s(folder / "ShapedReference.fmu",
                                                 {**limits, "rho": limits.get("rho", 100.0) * (1 - 1e-6 * k)})
                        for k in range(repeat)) for limits in SHAPED_LIMITS)
        rows.append((f"ShapedReference initialisation at its ranges' ends, {flavour} (s)", worst, f"< {limit:g} s",
                     worst < limit, f"the slowest of {len(SHAPED_LIMITS)} corners (n = 100, n_terms = 20; rho, "
                                    "omega_0, gamma at their ends), best of the repeats"))
    return rows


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


def _main_job(folder: Path, *options: str) -> dict:
    """One ``cosim run all --timing`` in a fresh process: its wall time, its co-simulations'
    summed time and each experiment's time, as it prints them."""
    started = time.perf_counter()
    done = subprocess.run([sys.executable, "-m", "cosim.cli", "run", "all", "--out", str(folder), "--timing",
                           *options], capture_output=True, text=True, env={**os.environ, "MPLBACKEND": "Agg"})
    wall = time.perf_counter() - started
    if done.returncode != 0:
        raise RuntimeError(f"cosim run all {' '.join(options)} failed: {done.stderr[-2000:]}")
    lines = done.stdout.splitlines()
    [experiments] = [line for line in lines if line.startswith("experiments: ")]
    [summed] = [line for line in lines if " co-simulations took " in line]
    seconds = {name: float(value) for name, value, _ in
               (part.split() for part in experiments[len("experiments: "):].split(" (")[0].split(", "))}
    return {"wall": wall, "simulations": float(summed.split(" co-simulations took ")[1].split()[0]),
            "experiments": seconds}


def main_job() -> list[tuple]:
    cores = len(os.sched_getaffinity(0))
    with tempfile.TemporaryDirectory(prefix="bench_run_all_") as directory:
        alone = _main_job(Path(directory) / "one", "--jobs", "1")
        parallel = _main_job(Path(directory) / "parallel")
    base = alone["wall"] / alone["simulations"]
    ratio = parallel["wall"] / alone["simulations"]
    each = alone["experiments"]
    bound = max(max(each.values()), sum(each.values()) / cores)
    return [("`cosim run all` / the sum of its co-simulations' time", ratio,
             f"<= 3/8 of one process's {base:.2f}", ratio <= 0.375 * base,
             f"{parallel['wall']:.1f} s in parallel processes (default), {alone['wall']:.1f} s in one "
             f"(--jobs 1); its {alone['simulations']:.1f} s of co-simulations measured in that one"),
            ("`cosim run all`, parallel / one process", parallel["wall"] / alone["wall"], "<= 0.375",
             parallel["wall"] <= 0.375 * alone["wall"],
             f"on {cores} cores at best {bound / alone['wall']:.2f}: the experiments alone took "
             + ", ".join(f"{name} {seconds:.1f} s" for name, seconds in each.items())
             + f"; the longest, or their sum over {cores} cores, is {bound:.1f} s")]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3, help="best of N for the timed runs")
    parser.add_argument("--sweep-samples", type=int, default=200)
    parser.add_argument("--memory-steps", type=int, default=1_000_000)
    parser.add_argument("--only", choices=("main-job",), help="run only these rows")
    args = parser.parse_args()
    load_before = os.getloadavg()
    if args.only == "main-job":
        rows = main_job()
    else:
        rows = single_fmu(args.repeat) + paper_loops(args.repeat) + sweeps(args.sweep_samples)
        rows += tuning() + memory(args.memory_steps) + native_flavour(args.repeat) + main_job()
        rows += shaped_design_limits(args.repeat)
    load_after = os.getloadavg()
    print(f"servo-fmu benchmarks, {time.strftime('%Y-%m-%d %H:%M')}, {machine()}")
    print(f"load average (1, 5, 15 min) before: {', '.join(f'{x:.2f}' for x in load_before)}; "
          f"after: {', '.join(f'{x:.2f}' for x in load_after)} (other jobs on the machine slow "
          "the parallel rows most)")
    print()
    print("| benchmark | measured | target | verdict | how |")
    print("|---|---|---|---|---|")
    for name, value, target, met, note in rows:
        verdict = "-" if met is None else "met" if met else "NOT met"
        print(f"| {name} | {value:.3g} | {target} | {verdict} | {note} |")


if __name__ == "__main__":
    main()
