"""Timing helpers shared by the benchmark scripts."""
from __future__ import annotations

import ctypes
import functools
import shutil
import subprocess
import tempfile
import time
from pathlib import Path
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


@functools.cache
def no_op() -> ctypes.CDLL:
    """A C function that does nothing and returns 0 (fmi2OK), to stand in for an FMU's
    fmi2GetReal, fmi2SetReal or fmi2DoStep (``no_op().servo_bench_no_op``; its arguments,
    passed as the FMI function's, are ignored). Compiled with the C compiler on the PATH."""
    folder = Path(tempfile.mkdtemp(prefix="bench_no_op_"))
    (folder / "no_op.c").write_text("int servo_bench_no_op(void) { return 0; }\n")
    compiler = shutil.which("cc") or shutil.which("gcc")
    if compiler is None:
        raise SystemExit("the benchmarks need a C compiler (cc or gcc) for their no-op FMU call")
    subprocess.run([compiler, "-O2", "-shared", "-fPIC", str(folder / "no_op.c"), "-o", str(folder / "no_op.so")],
                   check=True)
    return ctypes.CDLL(str(folder / "no_op.so"))


def master_share(run, repeat: int = 3) -> dict:
    """The master's own share of a run's stepping time, measured two ways.

    run(timing=False|True) -> Result: one simulation of the system.
    ``share``: the stepping time of the master with every fmi2GetReal, fmi2SetReal and fmi2DoStep
    replaced by a C no-op (the FMUs still instantiated and initialised as usual), over the
    stepping time of the real run; each the least of ``repeat`` runs. The no-op's own call is
    billed to the master, so this slightly overstates it.
    ``timed_share``: 1 - (seconds inside the FMU calls) / (wall time) of one run with per-call
    timers (two clock reads per call, in the stepping loop's C); their cost is billed to the
    master, so this overstates it more where the calls are short.
    ``calls``: the FMU calls the stepping loop made in one run.
    """
    real = min(run(timing=False).timing["wall_s"] for _ in range(repeat))
    address = ctypes.cast(no_op().servo_bench_no_op, ctypes.c_void_p).value
    with mock.patch.object(master.Instance, "address", lambda instance, name: address):
        alone = min(run(timing=False).timing["wall_s"] for _ in range(repeat))
    timed = run(timing=True).timing
    return {"share": alone / real, "real_s": real, "master_alone_s": alone, "calls": timed["fmu_calls"],
            "timed_share": 1.0 - sum(timed["calls"].values()) / timed["wall_s"], "timed": timed}


def fmpy_alone(unzipped: str, stop_time: float, step: float, repeat: int = 3) -> float:
    """Seconds of fmpy's ``simulate_fmu`` of the FMU unpacked in ``unzipped`` from 0 to
    ``stop_time`` at ``step`` (recording every output at every step) with its fmi2DoStep and
    fmi2GetReal replaced by a C no-op: fmpy's own cost of the run, which no FMU can go below.
    The instance is made and freed outside the timed call; least of ``repeat`` runs."""
    from fmpy import read_model_description, simulate_fmu
    from fmpy.fmi2 import FMU2Slave

    description = read_model_description(unzipped)
    times = []
    for _ in range(repeat):
        fmu = FMU2Slave(guid=description.guid, unzipDirectory=unzipped,
                        modelIdentifier=description.coSimulation.modelIdentifier)
        fmu.instantiate()
        for name in ("fmi2DoStep", "fmi2GetReal"):  # the same prototypes, the no-op's address
            prototype = ctypes.CFUNCTYPE(ctypes.c_int, *fmu._functions[name].argtypes)
            fmu._functions[name] = prototype(ctypes.cast(no_op().servo_bench_no_op, ctypes.c_void_p).value)
        started = time.perf_counter()
        simulate_fmu(unzipped, model_description=description, fmu_instance=fmu, stop_time=stop_time,
                     step_size=step, output_interval=step, fmi_type="CoSimulation", terminate=False)
        times.append(time.perf_counter() - started)
        fmu._functions["fmi2Terminate"](fmu.component)
        fmu.freeInstance()
        fmu.freeLibrary()
    return min(times)
