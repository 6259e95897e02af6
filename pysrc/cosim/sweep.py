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
short by an interruption is dropped and its sample run again). A sample whose simulation raises
is ``failed`` with the exception's text; one whose signals leave the experiment's divergence
bound, or blow up until an FMU refuses an infinite input, is ``diverged``; either way the sweep
goes on. Two sweeps must not share one file at once.

Python FMUs hold the interpreter lock, so the local cluster is one single-threaded worker
process per core. An existing scheduler's workers need this package installed and the FMUs at
``cosim.loops.fmu_dir()`` (``$COSIM_FMU_DIR``) on their machines.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import logging
import math
import os
import sys
import time
from contextlib import contextmanager
from dataclasses import asdict, dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Callable, Iterator, Mapping

import numpy as np

from . import metrics as signal_metrics
from .report import Row, print_table, write_report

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


def _bounded(time_s: np.ndarray, signal: np.ndarray, limit: float, what: str) -> None:
    """Raise Diverged if ``signal`` is not finite or leaves +/- limit anywhere."""
    outside = ~(np.abs(signal) <= limit)  # NaN counts as outside
    if outside.any():
        k = int(np.argmax(outside))
        raise Diverged(f"{what} = {signal[k]:.4g} at t = {time_s[k]:.4g} s, beyond +/- {limit:g}")


# --- paper 000: the repetitive controller -----------------------------------------------------
# The experiments' modules (python-control, matplotlib) are imported inside the sample functions:
# the workers need them, the `cosim` command that only parses its arguments does not.

def _rc_metrics(values: Mapping[str, float]) -> dict[str, float]:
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
    from .loops_pid import move_time, pid_gains

    return pid_gains(pid.benchmark_design()), move_time({"shaped": True})


def _pid_metrics(values: Mapping[str, float]) -> dict[str, float]:
    from .design import pid
    from .experiments.pid import WINDOW_S, Move
    from .loops_pid import shaped_pid_loop
    from .master import simulate

    gains, t_f = _pid_controller()
    plant = dataclasses.replace(pid.BENCHMARK, k=values["plant.k"], gain=values["plant.gain"])
    result = simulate(shaped_pid_loop(gains, plant), stop_time=t_f + WINDOW_S)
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
    from .design.ccc import GAIN_SETS
    from .experiments import ccc
    from .loops import fmu
    from .loops_contour import path_duration, radial_error
    from .master import simulate
    from .system import Component

    axes = {axis: Component(fmu("ServoAxis"), {"n": values[f"{axis}.n"], "m": values[f"{axis}.m"]})
            for axis in ("x", "y")}
    peak_um = {}
    for label, gain_set in (("uncoupled", "uncoupled"), ("ccc", "paper_optimal")):
        system = ccc.loop(gain_set, GAIN_SETS[gain_set], "polygon")
        system = system.replace("x", axes["x"]).replace("y", axes["y"])
        result = simulate(system, stop_time=path_duration("polygon"))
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

@dataclass(frozen=True)
class SweepPlan:
    """Which samples a sweep runs.

    experiment: a key of EXPERIMENTS. samples: Monte Carlo sample count (>= 1), or levels: grid
    values per parameter (>= 2, levels ** parameters samples); exactly one of the two.
    seed: >= 0, Monte Carlo only. spread: relative half-widths (> 0) replacing the paper's for
    the parameters named (e.g. ``{"plant.m1": 0.3}``).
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
        if self.samples is not None and not (isinstance(self.samples, int) and self.samples >= 1):
            raise ValueError(f"samples = {self.samples!r}; allowed: an integer >= 1")
        if self.levels is not None and not (isinstance(self.levels, int) and self.levels >= 2):
            raise ValueError(f"levels = {self.levels!r}; allowed: an integer >= 2")
        if not (isinstance(self.seed, int) and self.seed >= 0):
            raise ValueError(f"seed = {self.seed!r}; allowed: an integer >= 0")
        names = [p.name for p in EXPERIMENTS[self.experiment].parameters]
        for name, value in self.spread.items():
            if name not in names:
                raise ValueError(f"spread: {self.experiment} has no parameter {name!r}; "
                                 f"allowed: {', '.join(names)}")
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"spread of {name} = {value!r}; allowed: a number in (0, inf)")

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

def _repair(path: Path) -> None:
    """Drop a last line cut short by an interruption (keep it if it is a whole record)."""
    raw = path.read_bytes()
    end = raw.rfind(b"\n") + 1
    if end == len(raw):
        return
    try:
        json.loads(raw[end:])
    except ValueError:
        with path.open("r+b") as handle:
            handle.truncate(end)
    else:
        with path.open("ab") as handle:
            handle.write(b"\n")


def read_records(path: Path, plan: SweepPlan) -> dict[int, dict]:
    """The finished samples of ``plan`` in the results file, by index (the first record of an
    index wins); an absent file has none. Raises ValueError for a file of another sweep."""
    if not path.exists():
        return {}
    lines = path.read_text().splitlines()
    if not lines:
        return {}
    header = json.loads(lines[0]).get("sweep")
    if header != plan.header():
        raise ValueError(f"{path} holds another sweep ({header}); use another output directory "
                         f"or delete the file to start this one ({plan.header()})")
    records: dict[int, dict] = {}
    for number, line in enumerate(lines[1:], start=2):
        try:
            record = json.loads(line)
        except ValueError as error:
            raise ValueError(f"{path}, line {number}: not a JSON record ({error})") from None
        if record["index"] < plan.count:
            records.setdefault(record["index"], record)
    return records


def _append(sink, record: dict) -> None:
    sink.write(json.dumps(record) + "\n")
    sink.flush()
    os.fsync(sink.fileno())


# --- the runner -------------------------------------------------------------------------------

def default_workers() -> int:
    """One worker process per core this process may run on."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1


@contextmanager
def _client(scheduler: str | None, workers: int | None) -> Iterator:
    from dask.distributed import Client, LocalCluster

    if scheduler is not None:
        if workers is not None:
            raise ValueError("workers sets the size of the local cluster; with a scheduler "
                             "address the cluster's own workers run the sweep")
        with Client(scheduler) as client:
            yield client
        return
    if workers is not None and not (isinstance(workers, int) and workers >= 1):
        raise ValueError(f"workers = {workers!r}; allowed: an integer >= 1")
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

    results: the JSON-lines file (created with its header if absent). scheduler: a dask
    scheduler address, else a local cluster of ``workers`` single-threaded processes (default
    one per core). progress: show a progress bar on stderr. on_record: called with each record
    after it is written (an exception it raises, like Ctrl-C, stops the sweep; what was written
    stays).
    """
    from dask.distributed import as_completed
    from tqdm import tqdm

    results.parent.mkdir(parents=True, exist_ok=True)
    if results.exists():
        _repair(results)
    records = read_records(results, plan)
    if not results.exists() or results.stat().st_size == 0:
        results.write_text(json.dumps({"sweep": plan.header()}) + "\n")
    todo = [i for i in range(plan.count) if i not in records]
    if not todo:
        return [records[i] for i in range(plan.count)]
    with _client(scheduler, workers) as client, results.open("a") as sink, \
            tqdm(total=plan.count, initial=plan.count - len(todo), unit="sample",
                 desc=f"sweep {plan.experiment}", disable=not progress) as bar:
        futures = {client.submit(run_sample, plan.experiment, i, plan.values(i), pure=False): i
                   for i in todo}
        try:
            for future in as_completed(futures):
                index = futures[future]
                record = _collected(future, index, plan.values(index))
                _append(sink, record)
                records[index] = record
                bar.update()
                if on_record is not None:
                    on_record(record)
        finally:
            client.cancel(list(futures))
    return [records[i] for i in range(plan.count)]


# --- the report -------------------------------------------------------------------------------

_STATISTICS = {"mean": np.mean, "std": np.std, "min": np.min,
               "p05": lambda v: np.percentile(v, 5), "median": np.median,
               "p95": lambda v: np.percentile(v, 95), "max": np.max}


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
        values = np.array([r["metrics"][metric] for r in ok], dtype=float)
        if values.size:
            rows += [Row(f"{prefix}.{metric}.{name}", unit, None, float(statistic(values)), "",
                         text if name == "mean" else "")
                     for name, statistic in _STATISTICS.items()]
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
    parser.add_argument("--samples", type=int,
                        help=f"Monte Carlo samples (default {DEFAULT_SAMPLES})")
    parser.add_argument("--grid", type=int, metavar="LEVELS",
                        help="a full grid of LEVELS values per parameter instead of Monte Carlo")
    parser.add_argument("--seed", type=int, default=0, help="Monte Carlo seed (default 0)")
    parser.add_argument("--scheduler", metavar="ADDRESS",
                        help="an existing dask scheduler (default: a local cluster)")
    parser.add_argument("--workers", type=int,
                        help="worker processes of the local cluster (default: one per core)")
    parser.add_argument("--spread", action="append", default=[], metavar="NAME=FRACTION",
                        help="replace a parameter's relative half-width, e.g. plant.m1=0.3")
    parser.add_argument("--out", type=Path,
                        help="output directory (default out/sweep_<experiment>)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    return parser


def _spreads(items: list[str]) -> dict[str, float]:
    spreads = {}
    for item in items:
        name, _, value = item.partition("=")
        try:
            spreads[name] = float(value)
        except ValueError:
            raise ValueError(f"--spread {item!r} is not NAME=FRACTION (e.g. plant.m1=0.3)") \
                from None
    return spreads


def run_sweep_command(args: argparse.Namespace) -> int:
    """Run ``cosim sweep`` from its parsed arguments; returns the exit status."""
    from .loops import fmu_dir

    if args.samples is not None and args.grid is not None:
        print("cosim sweep: give --samples (Monte Carlo) or --grid (grid), not both",
              file=sys.stderr)
        return 2
    try:
        plan = SweepPlan(args.experiment, seed=args.seed, levels=args.grid,
                         samples=DEFAULT_SAMPLES if args.samples is None and args.grid is None
                         else args.samples, spread=_spreads(args.spread))
    except ValueError as error:
        print(f"cosim sweep: {error}", file=sys.stderr)
        return 2
    if not any(fmu_dir().glob("*.fmu")):
        print(f"cosim sweep: no FMUs in {fmu_dir()}; run `python build.py` first", file=sys.stderr)
        return 2
    out_dir = args.out or Path("out") / f"sweep_{plan.experiment}"
    results = out_dir / RESULTS_FILE
    try:
        records = run_sweep(plan, results, scheduler=args.scheduler, workers=args.workers,
                            progress=not args.no_progress)
    except KeyboardInterrupt:
        print(f"cosim sweep: interrupted with {len(read_records(results, plan))} of {plan.count} "
              f"samples in {results}; the same command resumes", file=sys.stderr)
        return 130
    except ValueError as error:
        print(f"cosim sweep: {error}", file=sys.stderr)
        return 2
    rows = write_sweep_report(out_dir, plan, records)
    print_table(f"sweep_{plan.experiment}", rows)
    print(f"report: {out_dir / 'report.md'}")
    return 0
