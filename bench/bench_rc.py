"""Benchmark: the 20 s repetitive-control run of paper 000, FMU co-simulation vs plain numpy.

    python bench/bench_rc.py [--repeat 3]

Prints, measured side by side in one run: wall time of the FMU co-simulation (best of N), of the
same loop in plain numpy, their ratio, and the master's own share of the co-simulation's time
(the master's stepping loop with every FMU call replaced by a no-op, against the real run: see
``measure.master_share``). Both loops return x1 and u. Targets: the 20 s run in under
1 s of wall time; the master's own share under 25 %.
"""
from __future__ import annotations

import argparse
import platform
import time

from cosim.loops import two_mass_loop
from cosim.master import simulate
from cosim.loops.two_mass_numpy import repetitive_loop
from measure import best_of_alternating, master_share

STOP_S = 20.0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    system, record = two_mass_loop("rc"), ["plant.x1", "ctrl.u"]
    cosim_s, result, numpy_s, _ = best_of_alternating(
        args.repeat, lambda: simulate(system, STOP_S, record=record),
        lambda: repetitive_loop(int(STOP_S * 1000)))
    measured = master_share(lambda timing: simulate(system, STOP_S, record=record, timing=timing),
                            args.repeat)
    share, timed = measured["share"], measured["timed"]
    print(f"machine: {platform.machine()} {platform.processor() or ''}, Python {platform.python_version()}, "
          f"{time.strftime('%Y-%m-%d')}")
    rows = [
        ("FMU co-simulation, 20 s at 1 ms (s)", f"{cosim_s:.3f}", "< 1 s", cosim_s < 1.0),
        ("same loop in plain numpy (s)", f"{numpy_s:.3f}", "", None),
        ("ratio co-simulation / numpy", f"{cosim_s / numpy_s:.2f}", "", None),
        ("master's own share of the time", f"{100 * share:.1f} %", "< 25 %", share < 0.25),
        ("  the same with per-call timers", f"{100 * measured['timed_share']:.1f} %", "", None),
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
