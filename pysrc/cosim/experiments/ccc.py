"""Paper 002: cross-coupled contour control of an x-y table, tuned by SQP (Bae, Chung).

What the paper did, in order: the linear model of eq. 11 from the identified axes (Table 2);
Kharitonov robust stability over +/- 7 % plant uncertainty and theta in [0, 90] deg; SQP tuning
of the nine gains (eq. 18, Tables 3-4) on a 45 deg line at 3 m/min; simulations of a R = 50 mm
circle as a 1024-gon with the identified axes (Fig. 6) and cases A and B (Fig. 7); experiments on
the circle and a 90 deg corner with the uncoupled, trial-and-error and optimal gains (Figs. 8-9).

Here every gain set is co-simulated as FMUs at h = 1 ms: the uncoupled set with two
PIDController FMUs, the coupled sets with one CrossCoupledController (a swap of controller FMUs,
same axes and reference). Where the linear model also gives the number, rows ending in ``.model``
(continuous eq. 11) and ``.cosim`` (the sampled FMU loop) stand side by side.
"""
from __future__ import annotations

import math
from dataclasses import asdict, replace
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402  (the backend must be chosen first)
import numpy as np  # noqa: E402

from ..design import ccc as model  # noqa: E402
from ..design.ccc import (GAIN_SETS, HORIZON_S, OVERSHOOT_ANGLE_X_DEG,  # noqa: E402
                          OVERSHOOT_ANGLE_Y_DEG, TUNING_ANGLE_DEG, CCCGains)
from ..design.ccc_tuning import (DEFAULT_BOUNDS, MAX_OVERSHOOT_PCT, PAPER_TABLE4,  # noqa: E402
                                 WEIGHTS, TuningResult, design_rows, tune)
from ..design.kharitonov import PAPER_NAMES  # noqa: E402
from ..loops_contour import (PLANT_CASES, ccc_loop, contour_error, path_duration,  # noqa: E402
                             radial_error, uncoupled_loop)
from ..master import Result, on_grid, simulate  # noqa: E402
from ..report import Row, number_or_diverges, verdict as paper_verdict  # noqa: E402
from ..system import System  # noqa: E402

STEP_S = 1e-3  # the communication step of every run
#: a finer step for the step responses only: the sampled loop must approach the continuous model
FINE_STEP_S = 1e-4
#: the circle error is read after the start transient (the command jumps to 50 mm/s at t = 0):
#: four times the printed 0.025 s settling time
CIRCLE_TRANSIENT_S = 0.1
#: the corner run continues this long after the command stops, to see the table settle
CORNER_SETTLE_S = 0.2
CORNER_LEG_MM = 20.0  # the ContourReference default: 20 mm along +X, then 20 mm along +Y
#: a co-simulated contour error beyond 1 m (larger than the table) counts as divergence
DIVERGENCE_MM = 1000.0
#: the paper's simulated circle errors (Fig. 6, um); "below 1 um" is entered as 1
PAPER_CIRCLE_UM = {"uncoupled": 17.0, "paper_optimal": 1.0}
#: the paper's experimental circle errors (Fig. 8, um)
PAPER_CIRCLE_EXPERIMENT_UM = {"uncoupled": 17.0, "trial": 8.0, "paper_optimal": 2.0}
#: sets that demonstrate instability (cheap: a short line run each): a huge coupling
#: derivative gain, stable as a continuous loop but not sampled at 1 ms, and a negative
#: coupling gain, unstable either way
DEMO_SETS = {"huge_kdc": replace(GAIN_SETS["paper_optimal"], Kdc=50.0),
             "negative_kpc": replace(GAIN_SETS["paper_optimal"], Kpc=-500.0)}
#: the step-response metrics: (axis stepped, path angle in deg)
STEP_METRICS = {"settling_x": ("x", TUNING_ANGLE_DEG), "settling_y": ("y", TUNING_ANGLE_DEG),
                "overshoot_x85": ("x", OVERSHOOT_ANGLE_X_DEG),
                "overshoot_y5": ("y", OVERSHOOT_ANGLE_Y_DEG)}
SET_COLOURS = {"uncoupled": "k", "trial": "tab:orange", "paper_optimal": "tab:blue",
               "ours": "tab:green"}


def loop(name: str, gains: CCCGains, path: str, plant: str = "identified") -> System:
    """The contour loop of gain set ``name``: two PIDController FMUs for ``uncoupled``, the
    CrossCoupledController FMU for every other set; ServoAxis x and y; ContourReference."""
    build = uncoupled_loop if name == "uncoupled" else ccc_loop
    return build(asdict(gains), path=path, plant=plant)


def step_system(name: str, gains: CCCGains, axis: str, theta_deg: float,
                step: float = STEP_S) -> System:
    """The loop of ``name`` without its reference: a 1 mm step on the ``axis`` command from t = 0
    (the other command 0) at path angle ``theta_deg`` (deg), like ``model.step_responses``;
    ``step``: the communication step and the controllers' sample time (s)."""
    system = loop(name, gains, "line")
    components = {key: c for key, c in system.components.items() if key != "ref"}
    commands = {"x": 1.0 if axis == "x" else 0.0, "y": 1.0 if axis == "y" else 0.0}
    if name == "uncoupled":
        for a in ("x", "y"):
            components[f"ctrl_{a}"] = components[f"ctrl_{a}"].with_parameters(
                r=commands[a], sample_time=step)
    else:
        components["ctrl"] = components["ctrl"].with_parameters(
            xc=commands["x"], yc=commands["y"], theta=math.radians(theta_deg), path_type=0.0,
            sample_time=step)
    connections = [c for c in system.connections if not c[0].startswith("ref.")]
    return System(components, connections, step)


def step_response(name: str, gains: CCCGains, axis: str, theta_deg: float,
                  step: float = STEP_S):
    """Co-simulated unit step over the model's horizon: (t in s, position of ``axis`` in mm)."""
    result = simulate(step_system(name, gains, axis, theta_deg, step), stop_time=HORIZON_S)
    return result.time, result[f"{axis}.p"]


def diverged(error_mm: np.ndarray) -> bool:
    """A run whose error is not finite or exceeds DIVERGENCE_MM."""
    return not (np.all(np.isfinite(error_mm)) and np.max(np.abs(error_mm)) <= DIVERGENCE_MM)


def peak(error_mm: np.ndarray) -> float:
    """Largest |error| (mm), inf for a diverged run (reported as "diverges")."""
    return math.inf if diverged(error_mm) else float(np.max(np.abs(error_mm)))


def corner_distance(x: np.ndarray, y: np.ndarray, leg: float = CORNER_LEG_MM) -> np.ndarray:
    """Distance (mm) of each point from the corner path (0, 0) -> (leg, 0) -> (leg, leg): the
    contour error of the corner. Eq. 1 against the current segment is not used here: when the
    command turns the corner it measures the lagging table against the new leg's line."""
    on_first = np.hypot(x - np.clip(x, 0.0, leg), y)
    on_second = np.hypot(x - leg, y - np.clip(y, 0.0, leg))
    return np.minimum(on_first, on_second)


def _printed(name: str) -> dict:
    """Table 4 values a set is compared with: ours with the paper's own optimum."""
    return PAPER_TABLE4.get("paper_optimal" if name == "ours" else name, {})


# --- the co-simulated runs ----------------------------------------------------------------

def _line_rows(name, gains, out_dir, curves) -> dict[str, list[Row]]:
    """The 45 deg line: the .cosim contour error next to the model's."""
    result = simulate(loop(name, gains, "line"), stop_time=path_duration("line"))
    result.to_csv(out_dir / f"line45_{name}.csv")
    eps = contour_error(result)
    window = result.time <= HORIZON_S + 1e-9
    t_model, eps_model = model.linear_contour_error(gains)
    curves[name] = (result.time[window], eps[window], t_model, eps_model)
    cosim, whole, linear = peak(eps[window]), peak(eps), peak(eps_model)
    paper = _printed(name).get("max_contour_error")
    note = (f"1 ms FMU loop, max abs(eps) over t <= {HORIZON_S:g} s (the model's window); "
            f"{whole:.4g} mm over the whole 20 mm move; cosim / model - 1 = "
            f"{100 * (cosim / linear - 1):+.1f} % (the sampling)")
    ours = number_or_diverges(cosim)
    return {f"ccc.linear45.max_contour_error.{name}.model": [Row(
        f"ccc.linear45.max_contour_error.{name}.cosim", "mm", paper, ours,
        paper_verdict(paper, ours), note)]}


def _step_rows(name, gains, responses, fine_values) -> dict[str, list[Row]]:
    """Settling times at 45 deg and overshoots at 85 / 5 deg of the co-simulated unit steps;
    fills ``responses[name][metric]`` with the 1 ms runs and ``fine_values[name, metric]`` with
    the metric at FINE_STEP_S."""
    runs = {}
    for key, (axis, theta) in STEP_METRICS.items():
        # the uncoupled axes do not see the angle: one run per axis
        angle = None if name == "uncoupled" else theta
        if (axis, angle) not in runs:
            runs[axis, angle] = tuple(step_response(name, gains, axis, theta, step)
                                      for step in (STEP_S, FINE_STEP_S))
    pairs = {key: runs[axis, None if name == "uncoupled" else theta]
             for key, (axis, theta) in STEP_METRICS.items()}
    responses[name] = {key: coarse for key, (coarse, _) in pairs.items()}
    after = {}
    for key, ((t, p), (t_fine, p_fine)) in pairs.items():
        paper = _printed(name).get(key)
        if key.startswith("settling"):
            value, unit, tol = model.settling_time(t, p), "s", 0.0
            fine = model.settling_time(t_fine, p_fine)
            band = model.band_settling_time(t, p)
            note = ("1 ms FMU loop, eq. 15 on the sampled response"
                    + (f"; dips below 98 % again: 2 % settling time {band:.4g} s"
                       if math.isfinite(band) and band > value + 1e-6 else ""))
        else:
            value, unit, tol = model.overshoot_pct(p), "%", 0.05
            fine = model.overshoot_pct(p_fine)
            note = (f"1 ms FMU loop, eq. 17 over {HORIZON_S:g} s"
                    + ("; paper prints 0 (rounded); 0.05 % tolerance" if paper is not None else ""))
        fine_values[name, key] = fine
        note += f"; the same FMUs at h = {1e3 * FINE_STEP_S:g} ms: {fine:.4g} {unit}"
        ours = "diverges" if diverged(p - 1.0) else number_or_diverges(value)
        after[f"ccc.{key}.{name}.model"] = [Row(f"ccc.{key}.{name}.cosim", unit, paper, ours,
                                                paper_verdict(paper, ours, abs_tol=tol), note)]
    return after


def _circle(name, gains, plant, out_dir=None) -> tuple[Result, float]:
    """One lap of the 1024-gon; returns the run and the max |radial error| (um) after the
    start transient."""
    result = simulate(loop(name, gains, "polygon", plant), stop_time=on_grid(path_duration("polygon")))
    if out_dir is not None:
        result.to_csv(out_dir / f"circle_{name}.csv")
    error = radial_error(result)
    return result, 1e3 * peak(error[result.time > CIRCLE_TRANSIENT_S])


def _circle_rows(sets, out_dir, circles) -> list[Row]:
    rows = []
    peaks = {}
    for name, gains in sets.items():
        circles[name, "identified"], peaks[name] = _circle(name, gains, "identified", out_dir)
        paper = PAPER_CIRCLE_UM.get("paper_optimal" if name == "ours" else name)
        experiment = PAPER_CIRCLE_EXPERIMENT_UM.get(name)
        note = (f"1024-gon, R = 50 mm, 3 m/min, t > {CIRCLE_TRANSIENT_S:g} s; the polygon's own "
                "sag is 0.24 um")
        if name in ("paper_optimal", "ours"):
            verdict = "matches (below 1 um)" if peaks[name] < 1.0 else "differs (paper: below 1 um)"
            note += "; paper value: simulation, below 1 um (Fig. 6)"
        else:
            verdict = paper_verdict(paper, peaks[name])
            if paper is not None:
                note += "; paper value: simulation (Fig. 6)"
        if experiment is not None:
            note += f"; the experiment (Fig. 8) gave {experiment:g} um"
        rows.append(Row(f"ccc.circle.max_contour_error.{name}", "um", paper,
                        number_or_diverges(peaks[name]), verdict, note))
    for name in ("trial", "paper_optimal", "ours"):
        reduction = 100 * (1 - peaks[name] / peaks["uncoupled"])
        printed = {"trial": 100 * (1 - 8 / 17), "paper_optimal": 88.0}.get(name)
        rows.append(Row(f"ccc.circle.reduction.{name}", "%",
                        None if printed is None else round(printed, 1), number_or_diverges(reduction),
                        "no paper value" if printed is None else
                        ("matches" if abs(reduction - printed) <= 10 else "differs"),
                        "circle error below the uncoupled set's; paper value from the "
                        "experiment (Fig. 8: 17 -> 8 and 17 -> 2 um)" if printed is not None
                        else "circle error below the uncoupled set's"))
    for case in ("case_A", "case_B"):
        x_axis, y_axis = PLANT_CASES[case]
        for name in ("uncoupled", "paper_optimal", "ours"):
            circles[name, case], peak_um = _circle(name, sets[name], case)
            if name == "uncoupled":
                verdict, claim = "", "for comparison"
            elif case == "case_A":
                same = abs(peak_um - peaks[name]) <= 0.1 * peaks[name]
                verdict = "as paper" if same else "differs"
                claim = "paper: same accuracy as with the identified axes (within 10 %)"
            else:
                verdict = "as paper" if peak_um < peaks["uncoupled"] else "differs"
                claim = "paper: an error appears, still below the uncoupled identified loop"
            rows.append(Row(
                f"ccc.circle.max_contour_error.{name}.{case}", "um", None, number_or_diverges(peak_um),
                verdict,
                f"{claim}; x: m {x_axis['m']:g}, n {x_axis['n']:g}; y: m {y_axis['m']:g}, "
                f"n {y_axis['n']:g}; identified {peaks[name]:.3g} um"))
    return rows


def _corner_rows(sets, out_dir, corners) -> list[Row]:
    distance, overshoot = {}, {}
    for name, gains in sets.items():
        result = simulate(loop(name, gains, "corner"),
                          stop_time=on_grid(path_duration("corner") + CORNER_SETTLE_S))
        result.to_csv(out_dir / f"corner_{name}.csv")
        corners[name] = result
        x, y = result["x.p"], result["y.p"]
        distance[name] = 1e3 * peak(corner_distance(x, y))
        overshoot[name] = (math.inf if diverged(x - CORNER_LEG_MM)
                           else 1e3 * float(np.max(x) - CORNER_LEG_MM))
    # Fig. 9 in words: the uncoupled loop rounds the corner with the largest contour error, the
    # trial CCC overshoots excessively, the optimum neither
    claims = {
        ("max_contour_error", "uncoupled"): ("the largest of the sets",
                                             distance["uncoupled"] == max(distance.values())),
        ("max_contour_error", "paper_optimal"): ("below uncoupled",
                                                 distance["paper_optimal"] < distance["uncoupled"]),
        ("overshoot", "trial"): ("the largest of the sets",
                                 overshoot["trial"] == max(overshoot.values())),
        ("overshoot", "paper_optimal"): ("below trial",
                                         overshoot["paper_optimal"] < overshoot["trial"]),
    }
    notes = {"max_contour_error": "largest distance of the table from the commanded corner path "
                                  "(20 mm legs, 3 m/min)",
             "overshoot": "how far x passes the corner, max x_p - 20 mm"}
    rows = []
    for name in sets:
        for key, values in (("max_contour_error", distance), ("overshoot", overshoot)):
            claim = claims.get((key, name))
            if claim is None:
                verdict = "no paper value"
            else:
                verdict = f"as paper ({claim[0]})" if claim[1] else f"differs (paper: {claim[0]})"
            rows.append(Row(f"ccc.corner.{key}.{name}", "um", None, number_or_diverges(values[name]), verdict,
                            notes[key] + "; Fig. 9 shows it without numbers"))
    return rows


def _demo_rows(out_dir) -> list[Row]:
    """Unstable gain sets: the model, Kharitonov and the co-simulation each say so in words."""
    rows = []
    for name, gains in DEMO_SETS.items():
        metrics = model.model_metrics(gains)
        kh = model.kharitonov_analysis(gains)
        result = simulate(loop(name, gains, "line"), stop_time=HORIZON_S)
        result.to_csv(out_dir / f"line45_{name}.csv")
        eps = contour_error(result)
        changed = {k: v for k, v in asdict(gains).items()
                   if v != getattr(GAIN_SETS["paper_optimal"], k)}
        what = ", ".join(f"{k} = {v:g}" for k, v in changed.items())
        if diverged(eps):
            beyond = np.nonzero(~np.isfinite(eps) | (np.abs(eps) > DIVERGENCE_MM))[0][0]
            cosim, cosim_note = "diverges", (f"abs(eps) passes {DIVERGENCE_MM:g} mm at "
                                             f"t = {result.time[beyond]:.3f} s")
        else:
            cosim, cosim_note = peak(eps), "bounded over the run"
        parts = ", ".join(f"{PAPER_NAMES[k]} {v:.3g}" for k, v in kh.max_real_part.items())
        rows += [
            Row(f"ccc.kharitonov.{name}", "", None,
                "stable" if kh.robustly_stable else "not stable", "",
                f"paper optimum with {what}; largest real part 1/s: {parts}"),
            Row(f"ccc.linear45.max_contour_error.{name}.model", "mm", None,
                number_or_diverges(metrics.max_contour_error_mm), "",
                f"continuous eq. 11; nominal largest real part {metrics.max_real_part:.3g} 1/s"),
            Row(f"ccc.linear45.max_contour_error.{name}.cosim", "mm", None, cosim, "",
                f"1 ms FMU loop; {cosim_note}"),
        ]
    return rows


# --- figures ------------------------------------------------------------------------------

def _circle_figure(path: Path, circles: dict, keys: list[tuple[str, str]], title: str) -> None:
    """Radial error (um) around the circle on polar axes, zero on the dashed ring."""
    fig = plt.figure(figsize=(6.5, 6.5))
    axis = fig.add_subplot(projection="polar")
    limit = 0.0
    styles = {"identified": "-", "case_A": "--", "case_B": ":"}
    for name, plant in keys:
        result = circles[name, plant]
        keep = result.time > CIRCLE_TRANSIENT_S
        angle = np.arctan2(result["y.p"] - result["ref.yc0"], result["x.p"] - result["ref.xc0"])
        error = 1e3 * radial_error(result)[keep]
        limit = max(limit, float(np.max(np.abs(error))))
        label = name if plant == "identified" else f"{name}, {plant}"
        axis.plot(angle[keep], error, styles[plant], color=SET_COLOURS[name], lw=1.0, label=label)
    limit = 1.15 * limit
    axis.set_rlim(-limit, limit)
    ring = np.linspace(0, 2 * np.pi, 361)
    axis.plot(ring, np.zeros_like(ring), "k--", lw=0.6)
    axis.set_title(f"{title}\ncontour error in um (0 on the dashed ring; outside > 0)", fontsize=10)
    axis.legend(loc="lower left", bbox_to_anchor=(-0.1, -0.12), fontsize=8, ncol=2)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _corner_figure(path: Path, corners: dict) -> None:
    """The table's path near the corner (Fig. 9) in mm."""
    fig, axis = plt.subplots(figsize=(6, 6))
    leg = CORNER_LEG_MM
    axis.plot([leg - 1.0, leg, leg], [0.0, 0.0, 1.0], "k--", lw=1.0, label="command")
    for name, result in corners.items():
        axis.plot(result["x.p"], result["y.p"], color=SET_COLOURS[name], lw=1.0, label=name)
    axis.set_xlim(leg - 0.6, leg + 0.1)
    axis.set_ylim(-0.1, 0.6)
    axis.set_aspect("equal")
    axis.set_xlabel("x [mm]")
    axis.set_ylabel("y [mm]")
    axis.set_title("Corner motion at 3 m/min (Fig. 9), 1 ms FMU loops")
    axis.grid(True, alpha=0.3)
    axis.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _step_figure(path: Path, sets: dict, responses: dict) -> None:
    """Unit steps at 85 deg (x) and 5 deg (y): continuous model lines, FMU samples as dots."""
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2), sharey=True)
    for name, gains in sets.items():
        t, x85, _ = model.step_responses(gains, OVERSHOOT_ANGLE_X_DEG)
        _, _, y5 = model.step_responses(gains, OVERSHOOT_ANGLE_Y_DEG)
        colour = SET_COLOURS[name]
        for axis, key, curve in ((axes[0], "overshoot_x85", x85), (axes[1], "overshoot_y5", y5)):
            axis.plot(1e3 * t, curve, color=colour, lw=1.0, label=f"{name} model")
            ts, ps = responses[name][key]
            axis.plot(1e3 * ts, ps, ".", color=colour, ms=3, label=f"{name} FMU, 1 ms")
    for axis, title in zip(axes, ("x_p, unit step on x_c, theta = 85 deg",
                                  "y_p, unit step on y_c, theta = 5 deg")):
        axis.axhline(1.0, color="k", lw=0.5)
        axis.axhline(0.98, color="k", lw=0.5, ls=":")
        axis.set_xlim(0, 80)
        axis.set_xlabel("t [ms]")
        axis.set_title(title, fontsize=10)
        axis.grid(True, alpha=0.3)
    axes[0].set_ylabel("position [mm]")
    axes[1].legend(fontsize=7, ncol=2)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _line_figure(path: Path, curves: dict) -> None:
    """Contour error of the 45 deg move: model line, FMU samples as dots."""
    fig, axis = plt.subplots(figsize=(10, 4.5))
    for name, (t, eps, t_model, eps_model) in curves.items():
        colour = SET_COLOURS[name]
        axis.plot(1e3 * t_model, 1e3 * eps_model, color=colour, lw=1.0, label=f"{name} model")
        axis.plot(1e3 * t, 1e3 * eps, ".", color=colour, ms=3, label=f"{name} FMU, 1 ms")
    axis.set_xlabel("t [ms]")
    axis.set_ylabel("contour error eq. 1 [um]")
    axis.set_title("45 deg line at 3 m/min from rest")
    axis.grid(True, alpha=0.3)
    axis.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


# --- the experiment -----------------------------------------------------------------------

def run(out_dir: Path, *, tuning: TuningResult | None = None) -> tuple[list[Row], str, list[str]]:
    """The whole experiment; ``tuning``: a finished ``tune()`` to reuse (else it is run)."""
    out_dir.mkdir(parents=True, exist_ok=True)
    tuning = tune() if tuning is None else tuning
    sets = {**GAIN_SETS, "ours": tuning.gains}
    after: dict[str, list[Row]] = {}
    curves: dict = {}
    responses: dict = {}
    fine: dict = {}
    for name, gains in sets.items():
        after.update(_line_rows(name, gains, out_dir, curves))
        after.update(_step_rows(name, gains, responses, fine))
    rows: list[Row] = []
    for row in design_rows(tuning):
        rows += [row, *after.get(row.metric, [])]
    circles: dict = {}
    corners: dict = {}
    rows += _circle_rows(sets, out_dir, circles)
    rows += _corner_rows(sets, out_dir, corners)
    rows += _demo_rows(out_dir)

    figures = {
        "fig6_circle_contour_error.png": lambda p: _circle_figure(
            p, circles, [(name, "identified") for name in sets],
            "Circle R = 50 mm as a 1024-gon (Fig. 6), identified axes"),
        "fig7_circle_robustness.png": lambda p: _circle_figure(
            p, circles, [(name, plant) for name in ("paper_optimal", "ours")
                         for plant in ("identified", "case_A", "case_B")],
            "Robustness cases A and B (Fig. 7)"),
        "fig9_corner.png": lambda p: _corner_figure(p, corners),
        "step_responses.png": lambda p: _step_figure(p, sets, responses),
        "linear45_contour_error.png": lambda p: _line_figure(p, curves),
    }
    for file_name, draw in figures.items():
        draw(out_dir / file_name)
    return rows, _text(sets, tuning, rows, fine), list(figures)


def _text(sets: dict, tuning: TuningResult, rows: list[Row], fine: dict) -> str:
    value = {row.metric: row.ours for row in rows}

    def v(metric: str, digits: int = 3) -> str:
        x = value[metric]
        return f"{x:.{digits}g}" if isinstance(x, (int, float)) else str(x)

    gain_table = ["| gain | unit | " + " | ".join(sets) + " |",
                  "|---|---|" + "---|" * len(sets)]
    for name in CCCGains.DESIGN_VARIABLES:
        unit = {"p": "V/mm", "i": "V/(mm s)", "d": "V s/mm"}[name[1]]
        gain_table.append(f"| {name} | {unit} | "
                          + " | ".join(f"{getattr(g, name):.5g}" for g in sets.values()) + " |")
    bounds = ", ".join(f"{k} [{low:g}, {high:g}]" for k, (low, high) in DEFAULT_BOUNDS.items())
    constraints = ", ".join(f"{k} = {x:.3g}" for k, x in tuning.constraints.items())
    huge = DEMO_SETS["huge_kdc"]
    feedthrough = huge.Kdc / (huge.tau_dc + STEP_S)
    line = "ccc.linear45.max_contour_error"
    circle = "ccc.circle.max_contour_error"
    return f"""
Paper 002 (Bae, Chung): cross-coupled contour control (CCC) of an x-y table whose axes are
G_m(s) = n/(s + m) (Table 2), tuned by SQP (eq. 18). Gain sets: `uncoupled` (Table 3 initial),
`trial` (initial + Kpc 200, Kdc 0.5, Kic 0.5, section 7.1), `paper_optimal` (Table 3) and `ours`
(our SLSQP solution of eq. 18). `uncoupled` is co-simulated with two PIDController FMUs, the
others with the CrossCoupledController FMU; the ServoAxis and ContourReference FMUs are the same
in every run, at a {1e3 * STEP_S:g} ms communication step.

Gains (Table 3, and ours):

{chr(10).join(gain_table)}

Our SQP (scipy SLSQP from the uncoupled design): objective F = {tuning.objective:.4g} (F = 1 at
the initial design; the paper's Table 4 gives 0.529), {constraints}, {tuning.n_evaluations} model
evaluations in {tuning.n_iterations} iterations, {tuning.wall_time_s:.2g} s wall time
({tuning.message}). Choices the paper does not state: bounds x^L, x^U = {bounds}; weights
w = {WEIGHTS}; g5, g6 as overshoot <= {MAX_OVERSHOOT_PCT} % rather than the printed "< 0 %",
because every stable design with integral action overshoots (type 2 loop), if only by ~1e-3 %;
g1-g4 the largest real parts of the four Kharitonov polynomials over +/- 7 % and theta in
[0, 90] deg. Rows `ccc.sqp.*` are this table.

How the co-simulated numbers are read: the 45 deg line's contour error (eq. 1) over the model's
{HORIZON_S:g} s window (inside the 20 mm move); step responses of 1 mm on one command with the
reference FMU removed, over {HORIZON_S:g} s, settling by eq. 15 and overshoot by eq. 17, each
also at h = {1e3 * FINE_STEP_S:g} ms (in the notes); the circle as the paper's 1024-gon (vertices
on the circle, so the command itself lies up to 0.24 um inside it), error as the distance from
the centre minus R (eq. 2, not eq. 1, which jumps at the vertices), one lap, after
t = {CIRCLE_TRANSIENT_S:g} s; the corner as the largest distance from the commanded path and the
overshoot max x_p - 20 mm. The command is a velocity step at t = 0 (the paper gives no
acceleration profile). Case B is entered as printed (m_x 701.1, n_x 570.5, m_y 534.5,
n_y 454.1): both n lowered by 7 %, not the two axes in opposite directions as the text says.

What the numbers say:
- Table 4 is not reproduced from the printed gains and plant: the 45 deg contour error is
  {v(line + ".uncoupled.model")} mm (uncoupled) and {v(line + ".paper_optimal.model")} mm (paper
  optimum) on the continuous model, {v(line + ".uncoupled.cosim")} and
  {v(line + ".paper_optimal.cosim")} mm in the 1 ms FMU loop, against the printed 0.0138 and
  0.0008. Nothing is tuned to meet the printed values.
- The FMU loop and the continuous model differ by the sampling (ZOH axes, backward-Euler
  PIDs), which shows most in the coupled loops' overshoot: `paper_optimal` y at 5 deg
  {v("ccc.overshoot_y5.paper_optimal.cosim")} % at 1 ms,
  {fine["paper_optimal", "overshoot_y5"]:.3g} % at {1e3 * FINE_STEP_S:g} ms,
  {v("ccc.overshoot_y5.paper_optimal.model")} % on the model; `ours`
  {v("ccc.overshoot_y5.ours.cosim")} %, {fine["ours", "overshoot_y5"]:.3g} % and
  {v("ccc.overshoot_y5.ours.model")} %. The overshoot constraints g5, g6 of eq. 18 hold for the
  continuous model the SQP sees, not necessarily for the 1 ms loop.
- Circle (paper: 17 um uncoupled, below 1 um optimal, simulated): {v(circle + ".uncoupled")} um
  uncoupled, {v(circle + ".trial")} um trial, {v(circle + ".paper_optimal")} um paper optimum,
  {v(circle + ".ours")} um ours; with the axes of case A / case B: paper optimum
  {v(circle + ".paper_optimal.case_A")} / {v(circle + ".paper_optimal.case_B")} um, ours
  {v(circle + ".ours.case_A")} / {v(circle + ".ours.case_B")} um, uncoupled
  {v(circle + ".uncoupled.case_A")} / {v(circle + ".uncoupled.case_B")} um.
- Corner (Fig. 9 prints no numbers; the verdicts test its description): largest distance from
  the path {v("ccc.corner.max_contour_error.uncoupled")} um uncoupled,
  {v("ccc.corner.max_contour_error.trial")} um trial,
  {v("ccc.corner.max_contour_error.paper_optimal")} um paper optimum,
  {v("ccc.corner.max_contour_error.ours")} um ours; x passes the corner by
  {v("ccc.corner.overshoot.uncoupled", 2)}, {v("ccc.corner.overshoot.trial", 2)},
  {v("ccc.corner.overshoot.paper_optimal", 2)} and {v("ccc.corner.overshoot.ours", 2)} um.

Unstable gains are a result, not an error: `huge_kdc` (Kdc = {huge.Kdc:g}) is stable as a
continuous loop and for Kharitonov, but its sampled loop diverges (the derivative's feedthrough
Kdc/(tau_dc + h) is {feedthrough:.0f} V/mm at 1 ms); `negative_kpc` (Kpc =
{DEMO_SETS["negative_kpc"].Kpc:g}) is unstable in every view. A diverging run is reported as
"diverges" (|eps| beyond {DIVERGENCE_MM:g} mm), never as a number.
"""
