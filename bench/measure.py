"""Timing helpers shared by the benchmark scripts."""
from __future__ import annotations

import time
from unittest import mock

from cosim import master


def best_of(repeat: int, function):
    """(least wall time in s of ``repeat`` calls, the last call's value)."""
    times = []
    for _ in range(repeat):
        started = time.perf_counter()
        value = function()
        times.append(time.perf_counter() - started)
    return min(times), value


def best_of_alternating(repeat: int, first, second):
    """(best time of first, its value, best time of second, its value), the two called in turn.

    Alternating puts both under the same drift of the machine (other jobs, clock boost), which
    a ratio of two separately timed series would not be.
    """
    times, values = ([], []), [None, None]
    for _ in range(repeat):
        for i, function in enumerate((first, second)):
            started = time.perf_counter()
            values[i] = function()
            times[i].append(time.perf_counter() - started)
    return min(times[0]), values[0], min(times[1]), values[1]


def _no_op(*arguments) -> int:
    return 0  # fmi2OK


def master_share(run, repeat: int = 3) -> dict:
    """The master's own share of a run's stepping time, measured two ways.

    run(timing=False|True) -> Result: one simulation of the system.
    ``share``: the stepping time of the master with every fmi2GetReal, fmi2SetReal and fmi2DoStep
    replaced by a Python no-op (the FMUs still instantiated and initialised as usual), over the
    stepping time of the real run; each the least of ``repeat`` runs. The no-op's own call is
    billed to the master, so this slightly overstates it.
    ``timed_share``: 1 - (seconds inside the FMU calls) / (wall time) of one run with per-call
    timers; the timers' own cost (two clock reads, a Python call and two dict updates per FMU
    call) is billed to the master, so this overstates it more.
    """
    real = min(run(timing=False).timing["wall_s"] for _ in range(repeat))
    with mock.patch.object(master.Instance, "hot_call", lambda instance, name: _no_op):
        alone = min(run(timing=False).timing["wall_s"] for _ in range(repeat))
    timed = run(timing=True).timing
    return {"share": alone / real, "real_s": real, "master_alone_s": alone,
            "timed_share": 1.0 - sum(timed["calls"].values()) / timed["wall_s"], "timed": timed}
