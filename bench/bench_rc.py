"""Benchmark: the 20 s repetitive-control run of paper 000, FMU co-simulation vs plain numpy.

    python bench/bench_rc.py [--repeat 3]

Prints, measured side by side in one run: wall time of the FMU co-simulation (best of N), of the
same loop in plain numpy, their ratio, and the master's own share of the co-simulation's time
(everything outside the FMUs' get/set/doStep calls, timed per call). Targets: the 20 s run in
under 1 s of wall time; the master's own share under 25 %.
"""
from __future__ import annotations

import argparse
import platform
import time

from cosim.loops import two_mass_loop
from cosim.master import simulate
from cosim.numpy_loops import repetitive_loop

STOP_S = 20.0


def best_of(repeat, function):
    times = []
    for _ in range(repeat):
        started = time.perf_counter()
        value = function()
        times.append(time.perf_counter() - started)
    return min(times), value


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    system = two_mass_loop("rc")
    cosim_s, _ = best_of(args.repeat, lambda: simulate(system, STOP_S))
    numpy_s, _ = best_of(args.repeat, lambda: repetitive_loop(int(STOP_S * 1000)))
    timed = simulate(system, STOP_S, timing=True).timing
    in_fmus = sum(timed["calls"].values())
    share = 1.0 - in_fmus / timed["wall_s"]
    print(f"machine: {platform.machine()} {platform.processor() or ''}, Python {platform.python_version()}, "
          f"{time.strftime('%Y-%m-%d')}")
    rows = [
        ("FMU co-simulation, 20 s at 1 ms (s)", f"{cosim_s:.3f}", "< 1 s", cosim_s < 1.0),
        ("same loop in plain numpy (s)", f"{numpy_s:.3f}", "", None),
        ("ratio co-simulation / numpy", f"{cosim_s / numpy_s:.2f}", "", None),
        ("master's own share of the time", f"{100 * share:.1f} %", "< 25 %", share < 0.25),
    ]
    for kind in ("get", "set", "doStep"):
        seconds = sum(v for k, v in timed["calls"].items() if k.endswith(kind))
        rows.append((f"  inside FMU {kind} calls (s, timed run)", f"{seconds:.3f}", "", None))
    width = max(len(r[0]) for r in rows)
    for name, value, target, met in rows:
        verdict = "" if met is None else ("met" if met else "NOT met")
        print(f"{name.ljust(width)}  {value:>10}  {target:>8}  {verdict}")


if __name__ == "__main__":
    main()
