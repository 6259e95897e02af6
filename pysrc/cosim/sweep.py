"""Robustness sweeps: Monte Carlo or grid samples of a paper's plant uncertainty, each sample a
full FMU co-simulation and its metrics, run on dask.distributed and appended to a file as they end.

    plan = SweepPlan("rc", samples=200, seed=0)
    records = run_sweep(plan, Path("out/sweep_rc/samples.jsonl"))                 # local processes
    records = run_sweep(plan, Path("out/sweep_rc/samples.jsonl"), scheduler="tcp://host:8786")
    rows = write_sweep_report(Path("out/sweep_rc"), plan, records)

The uncertainty of each paper (``EXPERIMENTS``; every parameter uniform and independent):
    rc  (000)  m1, m2, k1, k2, k3 within +/- 20 % of Table 1
    pid (001)  the spring k within +/- 10 % of the benchmark's, the plant gain g_a within
               +/- 20 % (the delta of eq. 4; section 3.1 uses -20 %)
    ccc (002)  n and m of each axis within +/- 7 % of Table 2 (the Kharitonov box)
The controllers are the papers' nominal designs (000: Table 1's repetitive controller; 001: the
root-locus PID of the benchmark with the shaped input; 002: Table 3's optimal gains against the
uncoupled initial gains on the same axes); only the plant is perturbed.

Sample i's parameters depend on (seed, i) alone, so the same seed gives the same samples in any
order and on any cluster, and a larger ``samples`` extends a finished sweep. Grid sweeps take
``levels`` values per parameter, evenly over its range, all combinations.

The results file is JSON lines: a header ``{"sweep": plan.header()}``, then one record per
finished sample, written and flushed the moment it finishes::

    {"index": 7, "status": "ok" | "diverged" | "failed", "parameters": {"plant.m1": 2.61, ...},
     "metrics": {"rms_error.period10": 0.0104, ...}, "error": null | "why", "wall_s": 0.93}

Running the same plan on the same file again runs only the samples missing from it (a line cut
short by an interruption is dropped and its sample run again). The file is data from outside:
before anything runs, ``read_records`` checks every line (plain JSON, never pickled or
evaluated; the header of this plan; each record's fields, types, ranges and parameters) and
refuses the file naming the line and the field. A sample whose simulation raises
is ``failed`` with the exception's text; one whose signals leave the experiment's divergence
bound, or blow up until an FMU refuses an infinite input, is ``diverged``; either way the sweep
goes on. Two sweeps must not share one file at once.

Python FMUs hold the interpreter lock, so the local cluster is one single-threaded worker
process per core. An existing scheduler's workers need this package installed and the FMUs at
``cosim.loops.fmu_dir()`` on their machines (``$COSIM_FMU_DIR``, or the FMUs installed with the
package).
"""
from __future__ import annotations

import argparse
import dataclasses
import itertools
import json
import logging
import math
import os
import re
import sys
import time
from contextlib import contextmanager
from dataclasses import asdict, dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Callable, Iterator, Mapping

from .arguments import BadInput, integer_in, output_folder, refuse
from .report import Row, print_table, write_report

# numpy, the simulation modules, dask and matplotlib are imported inside the functions that use
# them: `cosim sweep` refuses a bad argument or results file before any of them is loaded.

RESULTS_FILE = "samples.jsonl"
HISTOGRAM_FILE = "histograms.png"
DEFAULT_SAMPLES = 100
#: a tracking error beyond 100 m (the references move by about 1 m, 000, and 10 m, 001) counts
#: as divergence; 002 uses the experiment's own bound (experiments.ccc.DIVERGENCE_MM)
DIVERGENCE_M = 100.0


class Diverged(RuntimeError):
    """A sample whose signals left the experiment's divergence bound (the message says where)."""


@dataclass(frozen=True)
class Parameter:
    """An uncertain parameter: its value lies in nominal (1 -/+ spread), in ``unit``."""

    name: str
    unit: str
    nominal: float
    spread: float


@dataclass(frozen=True)
class Claim:
    """A paper's claim as a bound on one metric: ``metric < threshold`` (below) or ``>``."""

    name: str
    metric: str
    threshold: float
    below: bool
    text: str

    def holds(self, values: Mapping[str, float]) -> bool:
        value = values[self.metric]
        return value < self.threshold if self.below else value > self.threshold


@dataclass(frozen=True)
class Experiment:
    """What a sweep of one paper perturbs, measures and judges.

    metrics: name -> (unit, description); worst: (metric, "max" or "min"), the direction in
    which a sample is worse; simulate: parameters by name -> metrics by name (raises Diverged).
    """

    name: str
    paper: str
    parameters: tuple[Parameter, ...]
    metrics: Mapping[str, tuple[str, str]]
    claims: tuple[Claim, ...]
    worst: tuple[str, str]
    simulate: Callable[[Mapping[str, float]], dict[str, float]]


def _bounded(time_s, signal, limit: float, what: str) -> None:
    """Raise Diverged if the array ``signal`` is not finite or leaves +/- limit anywhere."""
    import numpy as np

    outside = ~(np.abs(signal) <= limit)  # NaN counts as outside
    if outside.any():
        k = int(np.argmax(outside))
        raise Diverged(f"{what} = {signal[k]:.4g} at t = {time_s[k]:.4g} s, beyond +/- {limit:g}")


# --- paper 000: the repetitive controller -----------------------------------------------------

def _rc_metrics(values: Mapping[str, float]) -> dict[str, float]:
    from . import metrics as signal_metrics
    from .experiments import rc
    from .loops import two_mass_loop
    from .master import simulate

    plant = {name.removeprefix("plant."): value for name, value in values.items()}
    result = simulate(two_mass_loop("rc", plant=plant), stop_time=rc.PERIODS * rc.PERIOD_S)
    error = result["ref.r"] - result["plant.x1"]
    _bounded(result.time, error, DIVERGENCE_M, "tracking error r - x1 (m)")
    rms, peak = signal_metrics.per_period(error[:-1], rc.SAMPLES)
    last_period = result["plant.u_applied"][-1 - rc.SAMPLES:-1]
    return {"rms_error.period1": float(rms[0]), "rms_error.period2": float(rms[1]),
            "rms_error.period10": float(rms[-1]), "max_error.period10": float(peak[-1]),
            "peak_voltage.period10": signal_metrics.peak_abs(last_period)}


_TABLE1 = {"m1": ("kg", 2.5), "m2": ("kg", 2.3449), "k1": ("N/m", 196.0), "k2": ("N/m", 196.0),
           "k3": ("N/m", 784.0)}
#: the threshold of "precise tracking": 1.8 % of the reference's RMS (0.81 m); the nominal
#: Table 1 loop gives 10.6 mm in period 10
RC_THRESHOLD_M = 0.015

RC = Experiment(
    name="rc", paper="000",
    parameters=tuple(Parameter(f"plant.{name}", unit, nominal, 0.20)
                     for name, (unit, nominal) in _TABLE1.items()),
    metrics={"rms_error.period1": ("m", "RMS of r - x1 in period 1"),
             "rms_error.period2": ("m", "RMS of r - x1 in period 2"),
             "rms_error.period10": ("m", "RMS of r - x1 in period 10"),
             "max_error.period10": ("m", "max |r - x1| in period 10"),
             "peak_voltage.period10": ("V", "max |u| in period 10 (the paper ignores the driver's "
                                            "+/-5 V, so does the sweep)")},
    claims=(Claim("rms_error_period10_below_15mm", "rms_error.period10", RC_THRESHOLD_M, True,
                  "precise tracking (Figs. 4, 5): the RMS error in period 10 below 15 mm, 1.8 % "
                  "of the reference's RMS of 0.81 m"),),
    worst=("rms_error.period10", "max"),
    simulate=_rc_metrics)


# --- paper 001: the root-locus PID with the shaped input --------------------------------------

@lru_cache(maxsize=1)
def _pid_controller() -> tuple[dict[str, float], float]:
    """The benchmark design's PID gains and the shaped move's T_f (s): once per process."""
    from .design import pid
    from .loops.shaped_pid import move_time, pid_gains

    return pid_gains(pid.benchmark_design()), move_time({"shaped": True})


def _pid_metrics(values: Mapping[str, float]) -> dict[str, float]:
    from .design import pid
    from .experiments.pid import WINDOW_S, Move
    from .loops.shaped_pid import shaped_pid_loop
    from .master import on_grid, simulate

    gains, t_f = _pid_controller()
    plant = dataclasses.replace(pid.BENCHMARK, k=values["plant.k"], gain=values["plant.gain"])
    result = simulate(shaped_pid_loop(gains, plant), stop_time=on_grid(t_f + WINDOW_S))
    for mass in ("x1", "x2"):
        _bounded(result.time, result["ref.r"] - result[f"plant.{mass}"], DIVERGENCE_M,
                 f"r - {mass} (m)")
    move = Move(time=result.time, r=result["ref.r"], force=result["ref.F_ref"],
                velocity=result["ref.v_ref"], u=result["ctrl.u"], x1=result["plant.x1"],
                x2=result["plant.x2"], move_time=t_f)
    return {"residual_vibration_x1": move.residual(move.x1),
            "residual_vibration_x2": move.residual(move.x2),
            "undershoot_pct_x1": move.undershoot_pct(move.x1),
            "undershoot_pct_x2": move.undershoot_pct(move.x2),
            "tracking_error_max_x1": move.tracking_error(move.x1)}


PID = Experiment(
    name="pid", paper="001",
    parameters=(Parameter("plant.k", "N/m", 1.0, 0.10), Parameter("plant.gain", "", 1.0, 0.20)),
    metrics={"residual_vibration_x1": ("m", "peak-to-peak of x1 over [T_f, T_f + 20 s]"),
             "residual_vibration_x2": ("m", "peak-to-peak of x2 over [T_f, T_f + 20 s]"),
             "undershoot_pct_x1": ("%", "largest shortfall of x1 below x_f after the move"),
             "undershoot_pct_x2": ("%", "largest shortfall of x2 below x_f after the move"),
             "tracking_error_max_x1": ("m", "max |r - x1| during the move")},
    claims=(Claim("residual_vibration_x2_below_0p1pct", "residual_vibration_x2", 0.01, True,
                  "no residual vibration (Fig. 12): x2 peak-to-peak after the move below 10 mm, "
                  "0.1 % of the 10 m travel"),
            Claim("undershoot_x1_below_0p1pct", "undershoot_pct_x1", 0.1, True,
                  "undershoot of x1 below 0.1 % of travel (Fig. 12: about 0.1 %)")),
    worst=("residual_vibration_x2", "max"),
    simulate=_pid_metrics)


# --- paper 002: the cross-coupled controller --------------------------------------------------

def _ccc_metrics(values: Mapping[str, float]) -> dict[str, float]:
    import numpy as np

    from .design.ccc import GAIN_SETS
    from .experiments import ccc
    from .loops import fmu
    from .loops.contour import path_duration, radial_error
    from .master import on_grid, simulate
    from .system import Component

    axes = {axis: Component(fmu("ServoAxis"), {"n": values[f"{axis}.n"], "m": values[f"{axis}.m"]})
            for axis in ("x", "y")}
    peak_um = {}
    for label, gain_set in (("uncoupled", "uncoupled"), ("ccc", "paper_optimal")):
        system = ccc.loop(gain_set, GAIN_SETS[gain_set], "polygon")
        system = system.replace("x", axes["x"]).replace("y", axes["y"])
        result = simulate(system, stop_time=on_grid(path_duration("polygon")))
        after = result.time > ccc.CIRCLE_TRANSIENT_S
        error = radial_error(result)[after]
        _bounded(result.time[after], error, ccc.DIVERGENCE_MM,
                 f"the {label} loop's radial error (mm)")
        peak_um[label] = 1e3 * float(np.max(np.abs(error)))
    return {"circle_error.uncoupled": peak_um["uncoupled"], "circle_error.ccc": peak_um["ccc"],
            "circle_error.reduction": 100.0 * (1.0 - peak_um["ccc"] / peak_um["uncoupled"])}


_TABLE2 = {"x": {"n": 613.4, "m": 701.0}, "y": {"n": 488.3, "m": 534.5}}

CCC = Experiment(
    name="ccc", paper="002",
    parameters=tuple(Parameter(f"{axis}.{name}", "mm/(s2.V)" if name == "n" else "1/s", value, 0.07)
                     for axis, values in _TABLE2.items() for name, value in values.items()),
    metrics={"circle_error.uncoupled": ("um", "max |radial error|, 1024-gon R = 50 mm at 3 m/min, "
                                              "t > 0.1 s, uncoupled initial gains (Table 3)"),
             "circle_error.ccc": ("um", "the same with the CCC's optimal gains (Table 3)"),
             "circle_error.reduction": ("%", "100 (1 - ccc / uncoupled)")},
    claims=(Claim("ccc_below_uncoupled", "circle_error.reduction", 0.0, False,
                  "the CCC's circle error below the uncoupled loop's on the same axes "
                  "(Figs. 6, 7)"),),
    worst=("circle_error.reduction", "min"),
    simulate=_ccc_metrics)

EXPERIMENTS: dict[str, Experiment] = {e.name: e for e in (RC, PID, CCC)}


# --- sampling ---------------------------------------------------------------------------------

#: the most samples one sweep runs. A 1000-sample sweep takes 3 to 12 minutes on 2 workers, so
#: this is hours to days of work; a larger count was a typo that filled memory (issue 11). A
#: finished sweep grows by running it again with a larger count, up to this.
MAX_SAMPLES = 100_000
#: seeds are 64-bit unsigned integers (numpy's SeedSequence takes more, nobody needs them)
MAX_SEED = 2**64 - 1
#: the widest relative half-width of a parameter: +/- 1000 % of its nominal value
MAX_SPREAD = 10.0


def _is_integer(value) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _is_number(value) -> bool:
    """A finite int or float (JSON's true and false are not numbers)."""
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


@dataclass(frozen=True)
class SweepPlan:
    """Which samples a sweep runs.

    experiment: a key of EXPERIMENTS. samples: Monte Carlo sample count, or levels: grid
    values per parameter (>= 2, levels ** parameters samples); exactly one of the two, the
    sample count at most MAX_SAMPLES. seed: 0 ... MAX_SEED, Monte Carlo only. spread: relative
    half-widths in (0, MAX_SPREAD] replacing the paper's for the parameters named (e.g.
    ``{"plant.m1": 0.3}``).
    """

    experiment: str
    samples: int | None = None
    seed: int = 0
    levels: int | None = None
    spread: Mapping[str, float] = field(default_factory=dict)

    def __post_init__(self):
        if self.experiment not in EXPERIMENTS:
            raise ValueError(f"experiment {self.experiment!r} is not one of {sorted(EXPERIMENTS)}")
        if (self.samples is None) == (self.levels is None):
            raise ValueError("give exactly one of samples (Monte Carlo) and levels (grid)")
        if self.samples is not None and not (_is_integer(self.samples)
                                             and 1 <= self.samples <= MAX_SAMPLES):
            raise ValueError(f"samples = {self.samples!r}; allowed: an integer 1 ... {MAX_SAMPLES}")
        if self.levels is not None and not (_is_integer(self.levels) and self.levels >= 2):
            raise ValueError(f"levels = {self.levels!r}; allowed: an integer >= 2")
        if not (_is_integer(self.seed) and 0 <= self.seed <= MAX_SEED):
            raise ValueError(f"seed = {self.seed!r}; allowed: an integer 0 ... {MAX_SEED}")
        names = [p.name for p in EXPERIMENTS[self.experiment].parameters]
        for name, value in self.spread.items():
            if name not in names:
                raise ValueError(f"spread: {self.experiment} has no parameter {name!r}; "
                                 f"allowed: {', '.join(names)}")
            if not (_is_number(value) and 0 < value <= MAX_SPREAD):
                raise ValueError(f"spread of {name} = {value!r}; allowed: a number in "
                                 f"(0, {MAX_SPREAD:g}]")
        if self.count > MAX_SAMPLES:
            raise ValueError(f"a grid of {self.levels} levels over {len(names)} parameters is "
                             f"{self.count} samples; allowed: at most {MAX_SAMPLES} samples "
                             f"(levels <= {math.floor(MAX_SAMPLES ** (1 / len(names)) + 1e-9)})")

    @property
    def parameters(self) -> tuple[Parameter, ...]:
        """The experiment's uncertain parameters with this plan's spreads."""
        return tuple(dataclasses.replace(p, spread=float(self.spread.get(p.name, p.spread)))
                     for p in EXPERIMENTS[self.experiment].parameters)

    @property
    def count(self) -> int:
        return self.samples if self.levels is None else self.levels ** len(self.parameters)

    def values(self, index: int) -> dict[str, float]:
        """Sample ``index``'s parameter values by name (in the parameters' units)."""
        if not 0 <= index < self.count:
            raise ValueError(f"index = {index}; allowed: 0 ... {self.count - 1}")
        return self._values(index)

    def _values(self, index: int) -> dict[str, float]:
        """values(index) for any index >= 0: Monte Carlo samples beyond the count are those a
        larger sweep of the same seed runs (grid indices must be below the count)."""
        import numpy as np

        parameters = self.parameters
        if self.levels is None:
            offsets = np.random.default_rng([self.seed, index]).uniform(-1.0, 1.0, len(parameters))
        else:
            grid = np.linspace(-1.0, 1.0, self.levels)
            offsets = grid[list(np.unravel_index(index, (self.levels,) * len(parameters)))]
        return {p.name: float(p.nominal * (1.0 + p.spread * offset))
                for p, offset in zip(parameters, offsets)}

    def header(self) -> dict:
        """What identifies the sweep in its results file; the Monte Carlo count is left out, so
        that a larger count extends a sweep."""
        return {"experiment": self.experiment,
                "method": "monte_carlo" if self.levels is None else "grid",
                "seed": self.seed if self.levels is None else None, "levels": self.levels,
                "parameters": [asdict(p) for p in self.parameters]}

    def describe(self) -> str:
        ranges = ", ".join(f"{p.name} {p.nominal:g}{' ' + p.unit if p.unit else ''} "
                           f"+/- {100 * p.spread:g} %" for p in self.parameters)
        how = (f"Monte Carlo, {self.samples} samples, seed {self.seed}, uniform"
               if self.levels is None
               else f"grid of {self.levels} levels per parameter, {self.count} samples")
        return f"{how}; {ranges}"


# --- one sample -------------------------------------------------------------------------------

def _refused_non_finite(error: Exception) -> bool:
    """An FMU refused an infinite or NaN input during the run: the loop blew up before the end,
    so the master stopped before the divergence bound could be checked."""
    from .master import SimulationError

    return isinstance(error, SimulationError) and error.time > 0 and "is not finite" in str(error)


def run_sample(experiment: str, index: int, values: Mapping[str, float]) -> dict:
    """Co-simulate one sample and measure it; never raises for a failing or diverging sample.

    Returns the record written to the results file (see the module docstring).
    """
    started = time.perf_counter()
    record = {"index": index, "status": "ok", "parameters": dict(values), "metrics": {},
              "error": None}
    try:
        measured = {name: float(value)
                    for name, value in EXPERIMENTS[experiment].simulate(values).items()}
        infinite = [name for name, value in measured.items() if not math.isfinite(value)]
        if infinite:
            raise Diverged(f"metrics {', '.join(infinite)} are not finite")
        record["metrics"] = measured
    except Diverged as error:
        record.update(status="diverged", error=str(error))
    except Exception as error:  # noqa: BLE001  (any failure of one sample is that sample's result)
        record.update(status="diverged" if _refused_non_finite(error) else "failed",
                      error=f"{type(error).__name__}: {error}")
    record["wall_s"] = time.perf_counter() - started
    return record


# --- the results file -------------------------------------------------------------------------

STATUSES = ("ok", "diverged", "failed")
RECORD_FIELDS = ("index", "status", "parameters", "metrics", "error", "wall_s")
#: the longest line a results file may hold (a record is a few hundred bytes); reading stops
#: there, so a file of one endless line cannot fill the memory
MAX_LINE_BYTES = 65_536
#: how close a record's parameters must be to the plan's values for its index (relative): they
#: are the same floats written and read back; the tolerance leaves room for a numpy release
#: that changes a last bit of its random numbers
PARAMETER_RTOL = 1e-9


class SweepInputError(ValueError):
    """An input refused before the sweep starts: a results file that is not this sweep's (the
    message names the file, the line and the field), or a scheduler that does not answer."""


def _shown(value, limit: int = 60) -> str:
    text = repr(value)
    return text if len(text) <= limit else f"{text[:limit]}..."


def _strict_json(text: str):
    """json.loads, refusing what Python's json takes beyond JSON (NaN, Infinity), a key given
    twice in one object (the second would silently win) and nesting too deep to parse."""

    def no_constant(name: str):
        raise ValueError(f"{name} is not a JSON number")

    def unique_keys(pairs: list) -> dict:
        seen = set()
        for key, _ in pairs:
            if key in seen:
                raise ValueError(f"the key {_shown(key)} is given twice")
            seen.add(key)
        return dict(pairs)

    try:
        return json.loads(text, parse_constant=no_constant, object_pairs_hook=unique_keys)
    except RecursionError:
        raise ValueError("nested too deeply") from None


def _lines(path: Path) -> Iterator[tuple[int, bytes, bool]]:
    """(line number, the line without its newline, whether it ends with a newline)."""
    with path.open("rb") as handle:
        for number in itertools.count(1):
            raw = handle.readline(MAX_LINE_BYTES + 1)
            if not raw:
                return
            if len(raw) > MAX_LINE_BYTES:
                raise SweepInputError(f"{path}, line {number}: longer than {MAX_LINE_BYTES} "
                                      f"bytes; a record is a few hundred")
            yield number, raw.rstrip(b"\n"), raw.endswith(b"\n")


def _check_header(path: Path, value, plan: SweepPlan) -> None:
    if not (isinstance(value, dict) and set(value) == {"sweep"}):
        raise SweepInputError(f"{path}, line 1: not the header of a sweep results file "
                              f"(allowed: {{\"sweep\": {{...}}}} as written by cosim sweep)")
    if value["sweep"] != plan.header():
        raise SweepInputError(f"{path} holds another sweep ({_shown(value['sweep'], 200)}); use "
                              f"another output directory or delete the file to start this one "
                              f"({plan.header()})")


def check_record(value, plan: SweepPlan, where: str) -> dict:
    """``value`` if it is a record of ``plan`` (see the module docstring), else SweepInputError
    naming ``where`` (file and line) and the field: the fields, their types and ranges, and that
    the parameters are the plan's own for the record's index."""

    def refused(name: str, problem: str) -> SweepInputError:
        return SweepInputError(f"{where}, field {name}: {problem}")

    if not isinstance(value, dict):
        raise SweepInputError(f"{where}: a record is a JSON object, not {_shown(value)}")
    for name in RECORD_FIELDS:
        if name not in value:
            raise refused(name, f"missing; a record has the fields {', '.join(RECORD_FIELDS)}")
    for name in value:
        if name not in RECORD_FIELDS:
            raise refused(_shown(name), f"not a field of a record; allowed: {', '.join(RECORD_FIELDS)}")
    index_limit = MAX_SAMPLES if plan.levels is None else plan.count
    index = value["index"]
    if not (_is_integer(index) and 0 <= index < index_limit):
        raise refused("index", f"{_shown(index)}; allowed: an integer 0 ... {index_limit - 1}")
    status = value["status"]
    if not (isinstance(status, str) and status in STATUSES):
        raise refused("status", f"{_shown(status)}; allowed: one of {', '.join(STATUSES)}")

    expected = plan._values(index)
    parameters = value["parameters"]
    if not (isinstance(parameters, dict) and set(parameters) == set(expected)):
        raise refused("parameters", f"{_shown(parameters)}; allowed: an object of the numbers "
                                    f"{', '.join(expected)}")
    for name, number in parameters.items():
        if not (_is_number(number) and math.isclose(number, expected[name], rel_tol=PARAMETER_RTOL)):
            raise refused(f"parameters.{name}", f"{_shown(number)}; sample {index} of this sweep "
                                                f"has {expected[name]!r}")

    metrics = value["metrics"]
    names = EXPERIMENTS[plan.experiment].metrics
    if status == "ok":
        if not (isinstance(metrics, dict) and set(metrics) == set(names)):
            raise refused("metrics", f"{_shown(metrics)}; allowed: an object of the numbers "
                                     f"{', '.join(names)}")
        for name, number in metrics.items():
            if not _is_number(number):
                raise refused(f"metrics.{name}", f"{_shown(number)}; allowed: a finite number")
    elif metrics != {}:
        raise refused("metrics", f"{_shown(metrics)}; a {status} sample has none: allowed: {{}}")

    error = value["error"]
    if status == "ok" and error is not None:
        raise refused("error", f"{_shown(error)}; a finished sample has none: allowed: null")
    if status != "ok" and not (isinstance(error, str) and error.strip()):
        raise refused("error", f"{_shown(error)}; a {status} sample says why: allowed: a text")
    wall_s = value["wall_s"]
    if wall_s is not None and not (_is_number(wall_s) and wall_s >= 0):
        raise refused("wall_s", f"{_shown(wall_s)}; allowed: a number of seconds >= 0, or null")
    return value


def read_records(path: Path, plan: SweepPlan) -> dict[int, dict]:
    """The finished samples of ``plan`` in the results file, by index; an absent or empty file
    has none.

    The file is untrusted data: its first line must be this plan's header and every other line
    a record that passes ``check_record``, each index once; anything else raises
    SweepInputError naming the file, the line and the field. A last line without its newline
    that is not JSON is a write cut short by an interruption: it is skipped (run_sweep drops it
    and runs its sample again).
    """
    if not path.exists():
        return {}
    if not path.is_file():
        raise SweepInputError(f"{path} is not a file; allowed: a results file written by cosim sweep")
    records: dict[int, dict] = {}
    line_of: dict[int, int] = {}
    for number, raw, whole in _lines(path):
        try:
            value = _strict_json(raw.decode("utf-8"))
        except ValueError as error:  # UnicodeDecodeError is one
            if not whole:
                continue
            raise SweepInputError(f"{path}, line {number}: not a JSON record ({error})") from None
        if number == 1:
            _check_header(path, value, plan)
            continue
        record = check_record(value, plan, f"{path}, line {number}")
        index = record["index"]
        if index in line_of:
            raise SweepInputError(f"{path}, line {number}, field index: sample {index} is already "
                                  f"on line {line_of[index]}; each sample is recorded once")
        line_of[index] = number
        if index < plan.count:
            records[index] = record
    return records


def _repair(path: Path) -> None:
    """Drop a last line cut short by an interruption (keep it, adding its newline, if it is
    JSON). Reads only the file's tail: read_records has refused longer lines already."""
    size = path.stat().st_size
    with path.open("r+b") as handle:
        handle.seek(max(0, size - MAX_LINE_BYTES - 1))
        tail = handle.read()
        if not tail or tail.endswith(b"\n"):
            return
        last = tail[tail.rfind(b"\n") + 1:]
        try:
            _strict_json(last.decode("utf-8"))
        except ValueError:
            handle.truncate(size - len(last))
        else:
            handle.write(b"\n")


def _append(sink, record: dict) -> None:
    sink.write(json.dumps(record) + "\n")
    sink.flush()
    os.fsync(sink.fileno())


# --- the runner -------------------------------------------------------------------------------

#: how long to wait for an existing scheduler to answer (dask's own default is 30 s)
SCHEDULER_TIMEOUT_S = 5
_SCHEDULER_ADDRESS = re.compile(r"(?:(tcp|tls)://)?(\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9](?:[A-Za-z0-9.-]{0,251}"
                                r"[A-Za-z0-9])?):([0-9]{1,5})")


def default_workers() -> int:
    """One worker process per core this process may run on."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1


def scheduler_address(text: str) -> str:
    """The dask scheduler address ``text`` (``tcp://`` added when it has no protocol), or
    SweepInputError saying what an address looks like."""
    match = _SCHEDULER_ADDRESS.fullmatch(text)
    if match is None or not 1 <= int(match[3]) <= 65535:
        raise SweepInputError(f"--scheduler {_shown(text)} is not a dask scheduler address; "
                              f"allowed: [tcp:// or tls://]HOST:PORT with PORT 1 ... 65535")
    return text if match[1] else f"tcp://{text}"


@contextmanager
def _client(scheduler: str | None, workers: int | None) -> Iterator:
    from dask.distributed import Client, LocalCluster

    if scheduler is not None:
        if workers is not None:
            raise SweepInputError("workers sets the size of the local cluster; with a scheduler "
                                  "address the cluster's own workers run the sweep")
        address = scheduler_address(scheduler)
        try:
            client = Client(address, timeout=SCHEDULER_TIMEOUT_S)
        except Exception as error:  # noqa: BLE001
            # whatever fails while connecting means there is no usable scheduler there: nothing
            # (OSError after the timeout), or another service, whose reply dask can misread as a
            # frame length of exabytes (MemoryError)
            raise SweepInputError(f"no dask scheduler answers at {address} within "
                                  f"{SCHEDULER_TIMEOUT_S} s ({type(error).__name__}: "
                                  f"{_shown(str(error), 120)})") from None
        with client:
            yield client
        return
    if workers is not None and not (_is_integer(workers) and workers >= 1):
        raise SweepInputError(f"workers = {workers!r}; allowed: an integer >= 1")
    with LocalCluster(n_workers=workers or default_workers(), threads_per_worker=1,
                      processes=True, dashboard_address=":0",
                      silence_logs=logging.CRITICAL) as cluster, Client(cluster) as client:
        yield client


def _collected(future, index: int, values: Mapping[str, float]) -> dict:
    try:
        return future.result()
    except Exception as error:  # noqa: BLE001  (the worker process died running the sample)
        return {"index": index, "status": "failed", "parameters": dict(values), "metrics": {},
                "error": f"{type(error).__name__}: {error}", "wall_s": None}


def run_sweep(plan: SweepPlan, results: Path, scheduler: str | None = None,
              workers: int | None = None, progress: bool = True,
              on_record: Callable[[dict], None] | None = None) -> list[dict]:
    """Run the samples of ``plan`` missing from the results file; returns every record, by index.

    results: the JSON-lines file (created with its header if absent; an existing one is checked
    by read_records first). scheduler: a dask scheduler address, else a local cluster of
    ``workers`` single-threaded processes (default one per core); nothing is written until it
    answers. progress: show a progress bar on stderr. on_record: called with each record after
    it is written (an exception it raises, like Ctrl-C, stops the sweep; what was written stays).
    Only a few samples per worker are submitted at a time, so memory does not grow with the
    sample count.
    """
    from dask.distributed import as_completed
    from tqdm import tqdm

    records = read_records(results, plan)
    todo = [i for i in range(plan.count) if i not in records]
    if not todo:
        return [records[i] for i in range(plan.count)]
    with _client(scheduler, workers) as client:
        results.parent.mkdir(parents=True, exist_ok=True)
        if results.exists():
            _repair(results)
        if not results.exists() or results.stat().st_size == 0:
            results.write_text(json.dumps({"sweep": plan.header()}) + "\n")
        pending = iter(todo)
        futures = {}
        finished = as_completed()

        def submit_next() -> None:
            index = next(pending, None)
            if index is not None:
                future = client.submit(run_sample, plan.experiment, index, plan.values(index),
                                       pure=False)
                futures[future] = index
                finished.add(future)

        in_flight = max(8, 2 * sum(client.nthreads().values()))
        with results.open("a") as sink, \
                tqdm(total=plan.count, initial=plan.count - len(todo), unit="sample",
                     desc=f"sweep {plan.experiment}", disable=not progress) as bar:
            for _ in range(in_flight):
                submit_next()
            try:
                for future in finished:
                    index = futures.pop(future)
                    record = _collected(future, index, plan.values(index))
                    _append(sink, record)
                    records[index] = record
                    bar.update()
                    if on_record is not None:
                        on_record(record)
                    submit_next()
            finally:
                client.cancel(list(futures))
    return [records[i] for i in range(plan.count)]


# --- the report -------------------------------------------------------------------------------

def _statistics(values) -> dict[str, float]:
    """The distribution of an array of one metric, as the report lists it."""
    import numpy as np

    return {"mean": np.mean(values), "std": np.std(values), "min": np.min(values),
            "p05": np.percentile(values, 5), "median": np.median(values),
            "p95": np.percentile(values, 95), "max": np.max(values)}


def _parameters_text(plan: SweepPlan, values: Mapping[str, float]) -> str:
    return ", ".join(f"{p.name} = {values[p.name]:.5g}{' ' + p.unit if p.unit else ''} "
                     f"({100 * (values[p.name] / p.nominal - 1):+.1f} %)" for p in plan.parameters)


def claim_share(claim: Claim, records: list[dict]) -> tuple[int, int]:
    """(samples where the claim holds, samples judged): finished samples are judged by the
    claim, diverged ones count as not holding, failed ones are left out."""
    judged = [r for r in records if r["status"] in ("ok", "diverged")]
    holds = sum(1 for r in judged if r["status"] == "ok" and claim.holds(r["metrics"]))
    return holds, len(judged)


def summary_rows(plan: SweepPlan, records: list[dict]) -> list[Row]:
    """The sweep's report: counts, each metric's distribution, each claim's share, the worst."""
    experiment = EXPERIMENTS[plan.experiment]
    prefix = f"sweep.{experiment.name}"
    by_status = {s: [r for r in records if r["status"] == s] for s in ("ok", "diverged", "failed")}
    ok = by_status["ok"]

    def first(status: str) -> str:
        found = by_status[status]
        return f"first: sample {found[0]['index']}: {found[0]['error']}" if found else ""

    rows = [Row(f"{prefix}.samples", "", None, len(records), "", plan.describe()),
            Row(f"{prefix}.ok", "", None, len(ok), "", "finished, every metric measured"),
            Row(f"{prefix}.diverged", "", None, len(by_status["diverged"]), "", first("diverged")),
            Row(f"{prefix}.failed", "", None, len(by_status["failed"]), "",
                first("failed") or "a simulation that raises is recorded as failed")]
    for metric, (unit, text) in experiment.metrics.items():
        values = [r["metrics"][metric] for r in ok]
        if values:
            rows += [Row(f"{prefix}.{metric}.{name}", unit, None, float(statistic), "",
                         text if name == "mean" else "")
                     for name, statistic in _statistics(values).items()]
    for claim in experiment.claims:
        holds, judged = claim_share(claim, records)
        share = 100.0 * holds / judged if judged else "no sample judged"
        verdict = ("" if not judged else "holds in every sample" if holds == judged
                   else "holds in no sample" if holds == 0 else f"holds in {holds} of {judged}")
        rows.append(Row(f"{prefix}.claim.{claim.name}.share", "%", None, share, verdict,
                        f"{claim.text}; diverged samples count as not holding, failed ones are "
                        "left out"))
    metric, direction = experiment.worst
    if ok:
        pick = max if direction == "max" else min
        worst = pick(ok, key=lambda r: r["metrics"][metric])
        rows.append(Row(f"{prefix}.worst.{metric}", experiment.metrics[metric][0], None,
                        worst["metrics"][metric], f"sample {worst['index']}",
                        _parameters_text(plan, worst["parameters"])))
    if by_status["diverged"]:
        worst = by_status["diverged"][0]
        rows.append(Row(f"{prefix}.worst.diverged", "", None, "diverged",
                        f"sample {worst['index']}",
                        f"{_parameters_text(plan, worst['parameters'])}: {worst['error']}"))
    return rows


def histogram_figure(path: Path, plan: SweepPlan, records: list[dict]) -> None:
    """One histogram per metric over the finished samples, each claim's threshold dashed."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import MaxNLocator

    experiment = EXPERIMENTS[plan.experiment]
    ok = [r for r in records if r["status"] == "ok"]
    names = list(experiment.metrics)
    columns = min(3, len(names))
    rows = math.ceil(len(names) / columns)
    fig, axes = plt.subplots(rows, columns, figsize=(4.2 * columns, 3.2 * rows), squeeze=False)
    for axis, name in zip(axes.flat, names):
        values = [r["metrics"][name] for r in ok]
        axis.hist(values, bins=max(5, min(40, int(2 * math.sqrt(max(len(values), 1))))),
                  color="tab:blue", alpha=0.8)
        for claim in experiment.claims:
            if claim.metric == name:
                axis.axvline(claim.threshold, color="tab:red", ls="--", lw=1.2,
                             label=f"claim: {'<' if claim.below else '>'} {claim.threshold:g}")
                axis.legend(fontsize=8)
        axis.set_xlabel(f"{name} [{experiment.metrics[name][0]}]")
        axis.set_ylabel("samples")
        axis.yaxis.set_major_locator(MaxNLocator(integer=True))  # counts of samples are whole
        axis.xaxis.set_major_locator(MaxNLocator(nbins=5))  # long tick labels must not overlap
        axis.grid(True, alpha=0.3)
    for axis in list(axes.flat)[len(names):]:
        axis.set_visible(False)
    fig.suptitle(f"Sweep of paper {experiment.paper} ({experiment.name}): {len(ok)} finished of "
                 f"{len(records)} samples", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def write_sweep_report(out_dir: Path, plan: SweepPlan, records: list[dict]) -> list[Row]:
    """Write metrics.json, report.md and the histograms into out_dir; returns the rows."""
    rows = summary_rows(plan, records)
    out_dir.mkdir(parents=True, exist_ok=True)
    histogram_figure(out_dir / HISTOGRAM_FILE, plan, records)
    text = (f"Robustness sweep of paper {EXPERIMENTS[plan.experiment].paper}: "
            f"{plan.describe()}. Each sample is a full FMU co-simulation of the paper's nominal "
            f"controller on the perturbed plant; the records are in `{RESULTS_FILE}`.")
    write_report(out_dir, f"sweep_{plan.experiment}", rows, text, [HISTOGRAM_FILE])
    return rows


# --- the command line -------------------------------------------------------------------------

def add_sweep_command(subparsers) -> argparse.ArgumentParser:
    """Add ``cosim sweep`` to the subparsers of the cosim command."""
    parser = subparsers.add_parser(
        "sweep", help="Monte Carlo or grid sweep over a paper's plant uncertainty (dask)",
        description="Sweep a paper's plant uncertainty: each sample a full FMU co-simulation. "
                    "Samples are appended to OUT/samples.jsonl as they finish; the same command "
                    "again resumes an interrupted sweep.")
    parser.add_argument("experiment", choices=sorted(EXPERIMENTS),
                        help="rc (paper 000), pid (001) or ccc (002)")
    parser.add_argument("--samples", type=integer_in(1, MAX_SAMPLES),
                        help=f"Monte Carlo samples, 1 ... {MAX_SAMPLES} (default {DEFAULT_SAMPLES})")
    parser.add_argument("--grid", type=integer_in(2, MAX_SAMPLES), metavar="LEVELS",
                        help="a full grid of LEVELS values per parameter instead of Monte Carlo "
                             f"(at most {MAX_SAMPLES} samples in all)")
    parser.add_argument("--seed", type=integer_in(0, MAX_SEED), default=0,
                        help="Monte Carlo seed (default 0)")
    parser.add_argument("--scheduler", metavar="ADDRESS",
                        help="an existing dask scheduler, [tcp://]HOST:PORT (default: a local "
                             f"cluster); refused if it does not answer within {SCHEDULER_TIMEOUT_S} s")
    parser.add_argument("--workers", type=integer_in(1, default_workers()),
                        help="worker processes of the local cluster, at most one per core "
                             "(default: one per core)")
    parser.add_argument("--spread", action="append", default=[], metavar="NAME=FRACTION",
                        help="replace a parameter's relative half-width, e.g. plant.m1=0.3, "
                             f"FRACTION in (0, {MAX_SPREAD:g}]")
    parser.add_argument("--out", help="output folder (default out/sweep_<experiment>)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    return parser


def _spreads(items: list[str]) -> dict[str, float]:
    """--spread NAME=FRACTION items by name; SweepPlan checks the names and the ranges."""
    spreads = {}
    for item in items:
        name, equals, value = item.partition("=")
        if not (equals and name.strip() and value.strip()):
            raise BadInput(f"--spread {_shown(item)} is not NAME=FRACTION (e.g. plant.m1=0.3)")
        if name in spreads:
            raise BadInput(f"--spread {_shown(name)} is given twice")
        try:
            spreads[name] = float(value)
        except ValueError:
            raise BadInput(f"--spread {_shown(item)}: {_shown(value)} is not a number; allowed: "
                           f"a FRACTION in (0, {MAX_SPREAD:g}]") from None
    return spreads


def _checked_command(args: argparse.Namespace) -> tuple[SweepPlan, str | None, Path]:
    """The plan, scheduler address and results file of ``cosim sweep``, every input checked
    (BadInput or SweepInputError otherwise), in the order that makes no work or file first."""
    from .fmu_folder import missing_fmus_message

    if args.samples is not None and args.grid is not None:
        raise BadInput("give --samples (Monte Carlo) or --grid (grid), not both")
    if args.workers is not None and args.scheduler is not None:
        raise BadInput("--workers sets the size of the local cluster; with --scheduler the "
                       "cluster's own workers run the sweep")
    try:
        plan = SweepPlan(args.experiment, seed=args.seed, levels=args.grid,
                         samples=DEFAULT_SAMPLES if args.samples is None and args.grid is None
                         else args.samples, spread=_spreads(args.spread))
    except ValueError as error:
        raise BadInput(str(error)) from None
    address = scheduler_address(args.scheduler) if args.scheduler is not None else None
    missing = missing_fmus_message()
    if missing:
        raise BadInput(missing)
    out_dir = output_folder(args.out if args.out is not None else f"out/sweep_{plan.experiment}")
    results = out_dir / RESULTS_FILE
    read_records(results, plan)
    return plan, address, results


def run_sweep_command(args: argparse.Namespace) -> int:
    """Run ``cosim sweep`` from its parsed arguments; returns the exit status."""
    try:
        plan, address, results = _checked_command(args)
    except (BadInput, SweepInputError) as error:
        return refuse("cosim sweep", error)
    try:
        records = run_sweep(plan, results, scheduler=address, workers=args.workers,
                            progress=not args.no_progress)
    except SweepInputError as error:  # the scheduler did not answer; nothing was written
        return refuse("cosim sweep", error)
    except KeyboardInterrupt:
        print(f"cosim sweep: interrupted with {len(read_records(results, plan))} of {plan.count} "
              f"samples in {results}; the same command resumes", file=sys.stderr)
        return 130
    rows = write_sweep_report(results.parent, plan, records)
    print_table(f"sweep_{plan.experiment}", rows)
    print(f"report: {results.parent / 'report.md'}")
    return 0
