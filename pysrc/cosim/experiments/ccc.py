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
from matplotlib.ticker import MaxNLocator  # noqa: E402
import numpy as np  # noqa: E402

from ..design import ccc as model  # noqa: E402
from ..design import contour_paths  # noqa: E402
from ..design.ccc import (GAIN_SETS, HORIZON_S, OVERSHOOT_ANGLE_X_DEG,  # noqa: E402
                          OVERSHOOT_ANGLE_Y_DEG, OVERSHOOT_HORIZON_S, PLANT, TUNING_ANGLE_DEG,
                          CCCGains, XYPlant)
from ..design.ccc_tuning import (CONSTRAINT_TOLERANCE, DEFAULT_BOUNDS,  # noqa: E402
                                 MAX_OVERSHOOT_PCT, PAPER_TABLE4, STABILITY_MARGIN, WEIGHTS,
                                 TuningResult, design_rows, tune)
from ..design.kharitonov import PAPER_NAMES  # noqa: E402
from ..loops.contour import (PLANT_CASES, ccc_loop, contour_error, path_duration,  # noqa: E402
                             radial_error, uncoupled_loop)
from ..master import Result, on_grid  # noqa: E402
from ..run_settings import simulate  # noqa: E402  (cosim run's --set applied)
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
#: case B as the text describes it ("the X and Y parameters changed in different directions"),
#: which its printed numbers are not: x +7 %, y -7 %
CASE_B_AS_TEXT = ({"m": 701.0 * 1.07, "n": 613.4 * 1.07}, {"m": 534.5 * 0.93, "n": 488.3 * 0.93})
#: section 7.2: the axes identified again with 7 kg added to the table, x then y
MASS_7KG_AXES = ({"m": 669.4, "n": 574.9}, {"m": 506.3, "n": 454.3})
#: the range of parameter changes the text gives for the 7 kg table (%)
MASS_7KG_PRINTED_CHANGE_PCT = (4.5, 7.0)
#: "the same accuracy" (case A) and "almost the same" (the 7 kg table) read as within 10 %
SAME_ACCURACY = 0.1
#: the centre of the 1024-gon (mm): ContourReference's path 1 starts at (0, 0) around (0, R)
CIRCLE_CENTRE_MM = (0.0, 50.0)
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


def loop(name: str, gains: CCCGains, path: str, plant: str | tuple[dict, dict] = "identified") -> System:
    """The contour loop of gain set ``name``: two PIDController FMUs for ``uncoupled``, the
    CrossCoupledController FMU for every other set; ServoAxis x and y; ContourReference.
    plant: a key of PLANT_CASES, or the x and y axes' ServoAxis parameters ({"m", "n"} each)."""
    build = uncoupled_loop if name == "uncoupled" else ccc_loop
    if isinstance(plant, str):
        return build(asdict(gains), path=path, plant=plant)
    system = build(asdict(gains), path=path)
    components = dict(system.components)
    for axis, parameters in zip(("x", "y"), plant):
        components[axis] = components[axis].with_parameters(**parameters)
    return System(components, system.connections, system.step)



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
    """Co-simulated unit step over the model's overshoot horizon (which holds the settling
    horizon): (t in s, position of ``axis`` in mm)."""
    result = simulate(step_system(name, gains, axis, theta_deg, step), stop_time=OVERSHOOT_HORIZON_S)
    return result.time, result[f"{axis}.p"]


def sampled_verdict(paper, ours, abs_tol: float = 0.0) -> tuple[str, str]:
    """(verdict, status) of a co-simulated row beside a continuous-model row: the paper's
    numbers are properties of its continuous model, so the 1 ms loop's number is shown, not
    judged; the verdict says what it would be."""
    if paper is None:
        return "no paper value", "new"
    would = paper_verdict(paper, ours, abs_tol=abs_tol)
    return (f"not comparable: the 1 ms sampled loop (the paper's model is continuous, row "
            f".model judges); alone it would read '{would}'", "not_comparable")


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
    result = simulate(loop(name, gains, "line"), stop_time=on_grid(path_duration("line")))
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
    judged, status = sampled_verdict(paper, ours)
    return {f"ccc.linear45.max_contour_error.{name}.model": [Row(
        f"ccc.linear45.max_contour_error.{name}.cosim", "mm", paper, ours, judged, note, status)]}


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
            note = (f"1 ms FMU loop, eq. 17 over {OVERSHOOT_HORIZON_S:g} s"
                    + ("; paper prints 0 (rounded); 0.05 % tolerance" if paper is not None else ""))
        fine_values[name, key] = fine
        note += f"; the same FMUs at h = {1e3 * FINE_STEP_S:g} ms: {fine:.4g} {unit}"
        ours = "diverges" if diverged(p - 1.0) else number_or_diverges(value)
        judged, status = sampled_verdict(paper, ours, tol)
        after[f"ccc.{key}.{name}.model"] = [Row(f"ccc.{key}.{name}.cosim", unit, paper, ours,
                                                judged, note, status)]
    return after


def _circle(name, gains, plant, out_dir=None, path="polygon") -> tuple[Result, float]:
    """One lap of the 1024-gon (or the true circle, ``path="circle"``); returns the run and the
    max |radial error| (um) after the start transient."""
    result = simulate(loop(name, gains, path, plant), stop_time=on_grid(path_duration(path)))
    if out_dir is not None:
        result.to_csv(out_dir / f"{'circle' if path == 'polygon' else path}_{name}.csv")
    error = radial_error(result)
    return result, 1e3 * peak(error[result.time > CIRCLE_TRANSIENT_S])


def _polygon_with_eq9(name: str, gains: CCCGains) -> Result:
    """The 1024-gon with the CCC's path type held at 1 (circle), so it runs eq. 9 on the chords."""
    system = loop(name, gains, "polygon")
    connections = [c for c in system.connections if c != ("ref.path_type", "ctrl.path_type")]
    components = {**system.components,
                  "ctrl": system.components["ctrl"].with_parameters(path_type=1.0)}
    return simulate(System(components, connections, system.step), stop_time=on_grid(path_duration("polygon")))


def model_circle(gains: CCCGains, plant: XYPlant = PLANT) -> tuple[contour_paths.PathRun, float]:
    """The continuous loop on the 1024-gon (eq. 8 on each chord): the run and the max |radial
    error| (um) after the start transient."""
    run_ = contour_paths.run_path(gains, contour_paths.polygon_segments(), plant)
    return run_, 1e3 * peak(model_radial_error(run_)[run_.time > CIRCLE_TRANSIENT_S])


def model_radial_error(run_: contour_paths.PathRun) -> np.ndarray:
    """Distance of the table from the circle's centre minus R (mm), eq. 2, of a continuous run."""
    x0, y0 = CIRCLE_CENTRE_MM
    return np.hypot(run_.xp - x0, run_.yp - y0) - CIRCLE_CENTRE_MM[1]


def xy_plant(axes: tuple[dict, dict]) -> XYPlant:
    """The continuous model's plant of ServoAxis parameters ({"m", "n"} for x, then y)."""
    x_axis, y_axis = axes
    return XYPlant(n_x=x_axis["n"], m_x=x_axis["m"], n_y=y_axis["n"], m_y=y_axis["m"])


def _circle_claim(name: str, value: float) -> tuple[object, str]:
    """The paper's simulated circle error of a set (Fig. 6) and our verdict on ``value``."""
    if name in ("paper_optimal", "ours"):
        return PAPER_CIRCLE_UM["paper_optimal"], ("matches (below 1 um)" if value < 1.0
                                                  else "differs (paper: below 1 um)")
    paper = PAPER_CIRCLE_UM.get(name)
    return paper, paper_verdict(paper, value)


def _circle_rows(sets, out_dir, model_circles) -> list[Row]:
    """The 1024-gon on the identified axes, continuous (judged) and 1 ms, eq. 9 beside eq. 8,
    the reductions, cases A and B and the 7 kg table. Fills ``model_circles`` with the
    continuous runs, by (gain set, axes)."""
    rows = []
    peaks, model_peaks, times = {}, {}, {}
    for name, gains in sets.items():
        result, peaks[name] = _circle(name, gains, "identified", out_dir)
        times[name] = result.time
        model_circles[name, "identified"], model_peaks[name] = model_circle(gains)
        paper, model_verdict = _circle_claim(name, model_peaks[name])
        experiment = PAPER_CIRCLE_EXPERIMENT_UM.get(name)
        source = ("paper value: simulation, below 1 um (Fig. 6)" if name in ("paper_optimal", "ours")
                  else "paper value: simulation (Fig. 6)" if paper is not None else "")
        if experiment is not None:
            source += ("; " if source else "") + f"the experiment (Fig. 8) gave {experiment:g} um"
        where = f"1024-gon, R = 50 mm, 3 m/min, eq. 8 on each chord, t > {CIRCLE_TRANSIENT_S:g} s"
        judged, status = sampled_verdict(paper, number_or_diverges(peaks[name]))
        rows += [
            Row(f"ccc.circle.max_contour_error.{name}.model", "um", paper,
                number_or_diverges(model_peaks[name]), model_verdict,
                f"continuous loop (the paper's model), {where}; {source}".rstrip("; ")),
            Row(f"ccc.circle.max_contour_error.{name}", "um", paper, number_or_diverges(peaks[name]),
                judged, f"1 ms FMU loop, {where}; the polygon's own sag is 0.24 um; "
                f"continuous: {model_peaks[name]:.3g} um", status),
        ]
    # eq. 9, the law the text gives for circular motion (nonlinear in e): on the true circle,
    # and on the 1024-gon in place of eq. 8 (the CCC told the path is a circle)
    for name, gains in sets.items():
        if name == "uncoupled":
            continue  # no CCC: the law does not matter
        _, value = _circle(name, gains, "identified", out_dir, path="circle")
        on_polygon = 1e3 * peak(radial_error(_polygon_with_eq9(name, gains))[
            times[name] > CIRCLE_TRANSIENT_S])
        law = "eq. 9's gains C_x = sin - e_x/2R, C_y = cos + e_y/2R and eps of eq. 5"
        rows += [
            Row(f"ccc.circle_eq9.max_contour_error.{name}", "um", None, number_or_diverges(value),
                "no paper value", f"1 ms FMU loop on the true circle with {law}; the 1024-gon "
                f"with eq. 8: {peaks[name]:.3g} um"),
            Row(f"ccc.polygon_eq9.max_contour_error.{name}", "um", None,
                number_or_diverges(on_polygon), "no paper value",
                f"1 ms FMU loop on the 1024-gon with {law} (theta of each chord); with eq. 8: "
                f"{peaks[name]:.3g} um"),
        ]
    # what the paper reports as reductions is experimental (Fig. 8); its simulation (Fig. 6)
    # gives 17 -> below 1 um for the optimum and nothing for the trial set
    for name in ("trial", "paper_optimal", "ours"):
        reduction = 100 * (1 - peaks[name] / peaks["uncoupled"])
        model_reduction = 100 * (1 - model_peaks[name] / model_peaks["uncoupled"])
        if name == "trial":
            rows.append(Row(
                "ccc.circle.reduction.trial", "%", round(100 * (1 - 8 / 17), 1),
                number_or_diverges(model_reduction),
                "not comparable: our simulation against the paper's experiment",
                f"continuous loop (1 ms FMU loop: {reduction:.3g} %); the paper's number is its "
                "experiment (Fig. 8: 17 -> 8 um); its simulation has no trial set",
                "not_comparable"))
        elif name == "paper_optimal":
            simulated = round(100 * (1 - 1 / 17), 1)
            rows.append(Row(
                "ccc.circle.reduction.paper_optimal", "%", f"> {simulated:g}",
                number_or_diverges(model_reduction),
                "matches (above it)" if model_reduction > simulated else
                f"differs (paper: above {simulated:g} %)",
                f"continuous loop (1 ms FMU loop: {reduction:.3g} %) against the paper's "
                f"simulation (Fig. 6: 17 -> below 1 um); its experiment gave 88 % (17 -> 2 um)"))
        else:
            rows.append(Row("ccc.circle.reduction.ours", "%", None,
                            number_or_diverges(model_reduction), "no paper value",
                            f"continuous loop (1 ms FMU loop: {reduction:.3g} %)"))
    rows += _robustness_rows(sets, peaks, model_peaks, model_circles)
    rows += _mass_7kg_rows(sets, model_peaks)
    return rows


def _robustness_rows(sets, peaks, model_peaks, model_circles) -> list[Row]:
    """Cases A and B of section 6.2, and case B as the text describes it: judged on the
    continuous loop (the paper's Fig. 7 is its model's), the 1 ms FMU loop beside."""
    printed = ", ".join(
        f"{name}_{axis} {100 * (case[name] / identified[name] - 1):+.1f} %"
        for axis, identified, case in zip("xy", PLANT_CASES["identified"], PLANT_CASES["case_B"])
        for name in ("m", "n"))
    rows = [Row("ccc.case_B.parameters", "", "X and Y changed in different directions (+/-7 %)",
                printed, "paper inconsistent: case B lowers both n by 7 % and keeps both m",
                "case B as printed (m_x 701.1, n_x 570.5, m_y 534.5, n_y 454.1) against the "
                "identified axes; case A lowers all four by 7 %; the runs labelled case_B use the "
                "printed numbers, case_B_as_text x +7 % and y -7 %", "paper_inconsistent")]
    cases = {"case_A": "case_A", "case_B": "case_B", "case_B_as_text": CASE_B_AS_TEXT}
    same = f"{100 * SAME_ACCURACY:g} %"
    for case, plant in cases.items():
        axes = PLANT_CASES[plant] if isinstance(plant, str) else plant
        x_axis, y_axis = axes
        where = (f"x: m {x_axis['m']:.4g}, n {x_axis['n']:.4g}; y: m {y_axis['m']:.4g}, "
                 f"n {y_axis['n']:.4g}")
        for name in ("uncoupled", "paper_optimal", "ours"):
            model_circles[name, case], model_um = model_circle(sets[name], xy_plant(axes))
            _, cosim_um = _circle(name, sets[name], plant)
            views = {"model": model_um, "cosim": cosim_um}
            identified = {"model": model_peaks, "cosim": peaks}
            judged = {}
            for view, value in views.items():
                base, uncoupled = identified[view][name], identified[view]["uncoupled"]
                if name == "uncoupled":
                    judged[view] = ""
                elif case == "case_A":
                    judged[view] = (f"as paper (within {same} of the identified axes' {base:.3g} um)"
                                    if abs(value - base) <= SAME_ACCURACY * base else
                                    f"differs (beyond {same} of the identified axes' {base:.3g} um)")
                else:
                    grows = value > (1 + SAME_ACCURACY) * base
                    below = value < uncoupled
                    parts = (f"{'grows' if grows else 'does not grow'} beyond {same} over the "
                             f"identified axes' {base:.3g} um, {'stays' if below else 'is not'} "
                             f"below the uncoupled loop's {uncoupled:.3g} um")
                    judged[view] = f"{'as paper' if grows and below else 'differs'} ({parts})"
            claim = None if name == "uncoupled" else (
                "same accuracy as with the identified axes" if case == "case_A" else
                "an error appears, still below the uncoupled identified loop")
            rows += [
                Row(f"ccc.circle.max_contour_error.{name}.{case}.model", "um", claim,
                    number_or_diverges(model_um), judged["model"],
                    f"continuous loop (the paper's model, judged); {where}; 1 ms FMU loop: "
                    f"{cosim_um:.3g} um", "new" if claim is None else ""),
                Row(f"ccc.circle.max_contour_error.{name}.{case}", "um", claim,
                    number_or_diverges(cosim_um),
                    "" if claim is None else
                    "not comparable: the 1 ms sampled loop (the paper's model is continuous, row "
                    f".model judges); alone it would read '{judged['cosim']}'",
                    f"1 ms FMU loop; {where}; continuous: {model_um:.3g} um",
                    "new" if claim is None else "not_comparable"),
            ]
    return rows


def _mass_7kg_rows(sets, model_peaks) -> list[Row]:
    """Section 7.2: the table with 7 kg added (axes identified again), on the continuous loop:
    the 45 deg line and the circle against the identified axes', and the printed changes."""
    changes = {f"{name}_{axis}": 100 * (loaded[name] / identified[name] - 1)
               for axis, identified, loaded in zip("xy", PLANT_CASES["identified"], MASS_7KG_AXES)
               for name in ("m", "n")}
    low, high = MASS_7KG_PRINTED_CHANGE_PCT
    inside = all(low <= abs(round(change, 1)) <= high for change in changes.values())
    falling = all(change < 0 for change in changes.values())
    rows = [Row("ccc.mass_7kg.parameter_changes", "%", f"{low:g} % ~ {high:g} %, x and y alike",
                ", ".join(f"{key} {value:+.1f} %" for key, value in changes.items()),
                "holds (every change within the printed range, all four lower)" if inside and falling
                else "differs (a change outside the printed range or of another sign)",
                "m_x 669.4, n_x 574.9, m_y 506.3, n_y 454.3 (section 7.2) against Table 2")]
    plant = xy_plant(MASS_7KG_AXES)
    same = f"{100 * SAME_ACCURACY:g} %"
    claim = "almost the same as without the added mass"
    source = ("the paper's claim is of its experiment (Figs. 11, 12), this the continuous "
              "model's prediction of it")
    for name in ("uncoupled", "trial", "paper_optimal"):
        gains = sets[name]
        line = model.model_metrics(gains, plant).max_contour_error_mm
        line_base = model.model_metrics(gains).max_contour_error_mm
        _, circle = model_circle(gains, plant)
        for key, unit, value, base in (("linear45", "mm", line, line_base),
                                       ("circle", "um", circle, model_peaks[name])):
            close = abs(value - base) <= SAME_ACCURACY * base
            rows.append(Row(
                f"ccc.mass_7kg.{key}.max_contour_error.{name}.model", unit, claim,
                number_or_diverges(value),
                f"{'as paper' if close else 'differs'} ({100 * (value / base - 1):+.1f} % from "
                f"the identified axes' {base:.3g} {unit}; rule: within {same})",
                f"continuous loop with the 7 kg axes; "
                + ("45 deg line at 3 m/min (eq. 1)" if key == "linear45"
                   else "1024-gon, R = 50 mm, 3 m/min, eq. 8 on each chord")
                + f"; {source}"))
    return rows


def _corner_rows(sets, out_dir, corners) -> list[Row]:
    distance, overshoot = {}, {}
    for name, gains in sets.items():
        result = simulate(loop(name, gains, "corner"),
                          stop_time=on_grid(path_duration("corner") + CORNER_SETTLE_S))
        result.to_csv(out_dir / f"corner_{name}.csv")
        corners[name, "cosim"] = result
        x, y = result["x.p"], result["y.p"]
        distance[name, "cosim"] = 1e3 * peak(corner_distance(x, y))
        overshoot[name, "cosim"] = (math.inf if diverged(x - CORNER_LEG_MM)
                                    else 1e3 * float(np.max(x) - CORNER_LEG_MM))
        continuous = contour_paths.run_path(gains, contour_paths.corner_segments(
            CORNER_LEG_MM, settle_s=CORNER_SETTLE_S))
        corners[name, "model"] = continuous
        distance[name, "model"] = 1e3 * peak(corner_distance(continuous.xp, continuous.yp))
        overshoot[name, "model"] = (math.inf if diverged(continuous.xp - CORNER_LEG_MM)
                                    else 1e3 * float(np.max(continuous.xp) - CORNER_LEG_MM))
    rows = []
    notes = {"max_contour_error": "largest distance of the table from the commanded corner path "
                                  "(20 mm legs, 3 m/min)",
             "overshoot": "how far x passes the corner, max x_p - 20 mm"}
    # Fig. 9 (the paper's experiment) in words: the uncoupled loop rounds the corner with the
    # largest contour error, the trial CCC overshoots excessively, the optimum neither
    for view, label in (("model", "continuous loop"), ("cosim", "1 ms FMU loop")):
        def of(values):
            return {name: values[name, view] for name in sets}
        d, o = of(distance), of(overshoot)
        claims = {
            ("max_contour_error", "uncoupled"): ("the largest of the sets", d["uncoupled"] == max(d.values())),
            ("max_contour_error", "paper_optimal"): ("below uncoupled", d["paper_optimal"] < d["uncoupled"]),
            ("overshoot", "trial"): ("the largest of the sets", o["trial"] == max(o.values())),
            ("overshoot", "paper_optimal"): ("below trial", o["paper_optimal"] < o["trial"]),
        }
        suffix = ".model" if view == "model" else ""
        for name in sets:
            for key, values in (("max_contour_error", d), ("overshoot", o)):
                claim = claims.get((key, name))
                other = (distance if key == "max_contour_error" else overshoot)[
                    name, "cosim" if view == "model" else "model"]
                if claim is None:
                    verdict, paper = "no paper value", None
                else:
                    paper = claim[0]
                    verdict = f"as paper ({paper})" if claim[1] else f"differs (not {paper})"
                rows.append(Row(
                    f"ccc.corner.{key}.{name}{suffix}", "um", paper, number_or_diverges(values[name]),
                    verdict, f"{label}; {notes[key]}; Fig. 9 is the paper's experiment and prints "
                    f"no numbers, its ranking is compared; "
                    f"{'1 ms FMU loop' if view == 'model' else 'continuous'}: {other:.3g} um"))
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

#: under every circle figure: what the small sawtooth is
_SIDES, _RADIUS_MM, _SPEED_MM_S = 1024, 50.0, 50.0  # the ContourReference's polygon at 3 m/min
_CHORD_MM = 2 * _RADIUS_MM * math.sin(math.pi / _SIDES)
POLYGON_CAPTION = (
    f"The small sawtooth is the {_SIDES}-gon: every {1e3 * _CHORD_MM / _SPEED_MM_S:.1f} ms (one "
    f"{_CHORD_MM:.2f} mm chord) the command turns by {360 / _SIDES:.2f} deg, eq. 8's gains and the "
    "contour error switch to the new chord and the CCC's derivative kicks; between vertices the "
    f"command itself lies up to {1e3 * _RADIUS_MM * (1 - math.cos(math.pi / _SIDES)):.2f} "
    "\u00b5m inside the circle.")


def _circle_figure(path: Path, circles: dict, keys: list[tuple[str, str]], title: str) -> None:
    """Radial error (um) of continuous runs around the circle on polar axes, zero on the dashed
    ring. circles: (gain set, axes) -> PathRun."""
    fig = plt.figure(figsize=(7, 7.6))
    axis = fig.add_axes([0.1, 0.2, 0.8, 0.65], projection="polar")
    limit = 0.0
    styles = {"identified": "-", "case_A": "--", "case_B": ":"}
    for name, plant in keys:
        run_ = circles[name, plant]
        keep = run_.time > CIRCLE_TRANSIENT_S
        angle = np.arctan2(run_.yp - CIRCLE_CENTRE_MM[1], run_.xp - CIRCLE_CENTRE_MM[0])
        error = 1e3 * model_radial_error(run_)[keep]
        limit = max(limit, float(np.max(np.abs(error))))
        label = name if plant == "identified" else f"{name}, {plant}"
        axis.plot(angle[keep], error, styles[plant], color=SET_COLOURS[name], lw=1.0, label=label)
    ring_step = float(MaxNLocator(4).tick_values(0.0, limit)[1])
    limit = ring_step * math.ceil(1.1 * limit / ring_step)
    axis.set_rlim(-limit, limit)
    axis.set_rticks(np.arange(-limit + ring_step, limit, ring_step))
    # the scale is stated in the title instead of tick labels, which would sit on the curves
    axis.set_yticklabels([])
    ring = np.linspace(0, 2 * np.pi, 361)
    axis.plot(ring, np.zeros_like(ring), "k--", lw=0.8)
    axis.set_thetagrids(range(0, 360, 45), [f"{a}\u00b0" for a in range(0, 360, 45)])
    fig.suptitle(f"{title}\nradial error at the table's angle about the centre, in \u00b5m:\n"
                 f"centre {-limit:g}, dashed ring 0 (beyond it: outside the circle), "
                 f"outer ring +{limit:g}, rings every {ring_step:g}",
                 fontsize=9.5)
    axis.legend(loc="upper left", bbox_to_anchor=(-0.12, -0.06), fontsize=8, ncol=3)
    fig.text(0.05, 0.02, POLYGON_CAPTION, fontsize=7.5, wrap=True, va="bottom")
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _corner_figure(path: Path, corners: dict, sets: dict) -> None:
    """The table's path near the corner (Fig. 9) in mm: 1 ms FMU loops solid, continuous dashed."""
    fig, axis = plt.subplots(figsize=(6.5, 6.5))
    leg = CORNER_LEG_MM
    axis.plot([leg - 1.0, leg, leg], [0.0, 0.0, 1.0], "k:", lw=1.2, label="command")
    for name in sets:
        result, continuous = corners[name, "cosim"], corners[name, "model"]
        axis.plot(result["x.p"], result["y.p"], color=SET_COLOURS[name], lw=1.0,
                  label=f"{name}, 1 ms FMU loop")
        axis.plot(continuous.xp, continuous.yp, "--", color=SET_COLOURS[name], lw=1.0,
                  label=f"{name}, continuous")
    axis.set_xlim(leg - 0.6, leg + 0.1)
    axis.set_ylim(-0.1, 0.6)
    axis.set_aspect("equal")
    axis.set_xlabel("x [mm]")
    axis.set_ylabel("y [mm]")
    axis.set_title("Corner motion at 3 m/min (Fig. 9)")
    axis.grid(True, alpha=0.3)
    axis.legend(fontsize=7, loc="upper left")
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
        axis.axhline(1.0, color="k", lw=0.5, label="final value 1 mm")
        axis.axhline(0.98, color="k", lw=0.5, ls=":", label="98 % (eq. 15) and 102 %")
        axis.axhline(1.02, color="k", lw=0.5, ls=":")
        axis.set_xlim(0, 80)
        axis.set_xlabel("t [ms]")
        axis.set_title(title, fontsize=10)
        axis.grid(True, alpha=0.3)
    axes[0].set_ylabel("position [mm]")
    axes[1].legend(fontsize=7, ncol=2)
    fig.suptitle("Unit steps: lines the continuous model (eq. 11), dots the 1 ms FMU loop",
                 fontsize=10)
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
    model_circles: dict = {}
    corners: dict = {}
    rows += _circle_rows(sets, out_dir, model_circles)
    rows += _corner_rows(sets, out_dir, corners)
    rows += _demo_rows(out_dir)

    figures = {
        "fig6_circle_contour_error.png": lambda p: _circle_figure(
            p, model_circles, [(name, "identified") for name in sets],
            "Circle R = 50 mm as a 1024-gon (Fig. 6), identified axes, continuous loop"),
        "fig7_circle_robustness.png": lambda p: _circle_figure(
            p, model_circles, [(name, plant) for name in ("paper_optimal", "ours")
                               for plant in ("identified", "case_A", "case_B")],
            "Robustness cases A and B (Fig. 7), continuous loop"),
        "fig9_corner.png": lambda p: _corner_figure(p, corners, sets),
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
    settling_gaps = [100 * (value[f"ccc.{key}.uncoupled.model"] / 0.025 - 1)
                     for key in ("settling_x", "settling_y")]
    gap_low, gap_high = min(settling_gaps), max(settling_gaps)
    coupled = [n for n in sets if n != "uncoupled"]
    eq9_changes = [100 * (value[f"ccc.{where}_eq9.max_contour_error.{n}"] / value[f"{circle}.{n}"] - 1)
                   for n in coupled for where in ("circle", "polygon")]
    eq9_low, eq9_high = min(eq9_changes), max(eq9_changes)
    corner_cuts = [100 * (1 - value[f"ccc.corner.max_contour_error.{n}"]
                          / value[f"ccc.corner.max_contour_error.{n}.model"]) for n in sets]
    corner_low, corner_high = min(corner_cuts), max(corner_cuts)
    case_b_growth = {n: 100 * (value[f"{circle}.{n}.case_B.model"] / value[f"{circle}.{n}.model"] - 1)
                     for n in ("paper_optimal", "ours")}
    shown = [growth > 100 * SAME_ACCURACY for growth in case_b_growth.values()]
    case_b_words = ("so the model shows the error the paper reports" if all(shown) else
                    "so the model does not show the error the paper reports" if not any(shown)
                    else "so the model shows it for one set only")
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
the initial design; the paper's Table 4 gives 0.529), {constraints} (each g <= 0 met to within
{CONSTRAINT_TOLERANCE:g}, SLSQP's accuracy on active constraints), {tuning.n_evaluations} model
evaluations in {tuning.n_iterations} iterations ({tuning.message}; its wall time is under Run
information). Choices the paper does not state: bounds x^L, x^U = {bounds}; weights
w = {WEIGHTS}; g5, g6 as overshoot <= {MAX_OVERSHOOT_PCT} % rather than the printed "< 0 %",
because every stable design with integral action overshoots (type 2 loop), if only by ~1e-3 %;
g1-g4 the largest real parts of the four Kharitonov polynomials over +/- 7 % and theta in
[0, 90] deg plus a margin of {STABILITY_MARGIN:g} 1/s (a root exactly at 0 is not Hurwitz; without
the margin SLSQP stops on one, with K_ix = 0). Rows `ccc.sqp.*` are this table.

Which number is judged: the paper's analysis and its simulations (eq. 11, Table 4, Fig. 6) are of
the continuous loop, so its numbers are judged on our continuous model (rows ending `.model`,
and the circle and corner rows ending `.model`: the loop of Fig. 3 integrated exactly between
the vertices of the path). The 1 ms FMU loop is another system (sampled controllers, held axis
inputs); its rows stand beside the model's with status `not_comparable` and say what their
verdict would be. This matters for the settling times: at 1 ms they are
{v("ccc.settling_x.uncoupled.cosim")} / {v("ccc.settling_y.uncoupled.cosim")} s (uncoupled), close
to the printed 0.025, but at h = 0.1 ms ({fine["uncoupled", "settling_x"]:.3g} /
{fine["uncoupled", "settling_y"]:.3g} s) and on the continuous model
({v("ccc.settling_x.uncoupled.model")} / {v("ccc.settling_y.uncoupled.model")} s) they are
{gap_low:.0f}-{gap_high:.0f} % away: the agreement at 1 ms is the sampling's.

How the numbers are read: the 45 deg line's contour error (eq. 1) over the model's
{HORIZON_S:g} s window (inside the 20 mm move); step responses of 1 mm on one command with the
reference FMU removed, settling by eq. 15 over {HORIZON_S:g} s and overshoot by eq. 17 over
{OVERSHOOT_HORIZON_S:g} s, each also at h = {1e3 * FINE_STEP_S:g} ms (in the notes). The overshoot
horizon holds the slow peak of the integral action: it comes at 0.26-0.33 s for the paper's
sets and ours, after a 0.2 s horizon; 0.5 s is 1.5 times the latest, and the maximum over 0.5 s
equals the maximum over 20 s for every set (a test checks it). The SQP's g5, g6 use the same
0.5 s. The circle is the paper's 1024-gon (vertices on the circle, so the command itself lies up
to 0.24 um inside it); on it the CCC runs eq. 8 with each chord's direction (assumption 1 of
section 3.2), in the FMU loop and in the model alike; eq. 9 (C_x = sin theta - e_x/2R, C_y =
cos theta + e_y/2R) runs on the true circle and, in place of eq. 8, on the 1024-gon,
co-simulated (rows `ccc.circle_eq9.*`, `ccc.polygon_eq9.*`: between {eq9_low:+.0f} % and
{eq9_high:+.0f} % of the 1024-gon's errors with eq. 8). The error is the distance from the centre minus R
(eq. 2, not eq. 1, which jumps at the vertices), one lap, after t = {CIRCLE_TRANSIENT_S:g} s; the
corner is the largest distance from the commanded path and the overshoot max x_p - 20 mm. The
command is a velocity step at t = 0 (the paper gives no acceleration profile).

Case B: the text says the X and Y parameters were changed "in different directions", but the
printed case B (m_x 701.1, n_x 570.5, m_y 534.5, n_y 454.1) lowers both n by 7 % and keeps both m
(`ccc.case_B.parameters`). Rows `case_B` run the printed numbers; rows `case_B_as_text` run x +7 %
and y -7 %, what the sentence describes.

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
  continuous model the SQP sees, not for the 1 ms loop.
- Circle (paper: 17 um uncoupled, below 1 um optimal, simulated), continuous model / 1 ms loop:
  uncoupled {v(circle + ".uncoupled.model")} / {v(circle + ".uncoupled")} um, trial
  {v(circle + ".trial.model")} / {v(circle + ".trial")} um, paper optimum
  {v(circle + ".paper_optimal.model")} / {v(circle + ".paper_optimal")} um, ours
  {v(circle + ".ours.model")} / {v(circle + ".ours")} um. The paper's reductions (88 %, 75 %) are
  its experiment (Fig. 8); its simulation gives above 94 % for the optimum, ours
  {v("ccc.circle.reduction.paper_optimal")} %.
- The continuous model ranks the trial gains above the paper's optimum, on the circle
  ({v(circle + ".trial.model")} against {v(circle + ".paper_optimal.model")} um) and at the corner
  ({v("ccc.corner.max_contour_error.trial.model")} against
  {v("ccc.corner.max_contour_error.paper_optimal.model")} um): the reverse of the paper's
  experimental ranking (circle: trial 8 um, optimum 2 um, Fig. 8; corner: the trial set overshoots
  excessively, the optimum neither overshoots nor errs much, Fig. 9). Only the trial set's larger
  overshoot past the corner is as the paper says.
- Cases A and B (section 6.2, judged on the continuous loop like Fig. 7, which is the paper's
  simulation), continuous / 1 ms: paper optimum {v(circle + ".paper_optimal.case_A.model")} /
  {v(circle + ".paper_optimal.case_A")} um with case A, {v(circle + ".paper_optimal.case_B.model")} /
  {v(circle + ".paper_optimal.case_B")} um with case B (identified axes
  {v(circle + ".paper_optimal.model")} um); ours {v(circle + ".ours.case_A.model")} and
  {v(circle + ".ours.case_B.model")} um (identified {v(circle + ".ours.model")}); uncoupled
  {v(circle + ".uncoupled.case_A.model")} and {v(circle + ".uncoupled.case_B.model")} um. Case A
  keeps the accuracy, as the paper says. The paper's "an error appears" with case B is read as
  more than the {100 * SAME_ACCURACY:g} % within which case A counts as the same: case B raises
  the error by {case_b_growth["paper_optimal"]:.1f} % (paper optimum) and
  {case_b_growth["ours"]:.1f} % (ours), {case_b_words}; both stay below the uncoupled loop's
  {v(circle + ".uncoupled.model")} um on the identified axes, as the paper says.
- The table with 7 kg added (section 7.2, an experiment; the continuous model's prediction,
  rows `ccc.mass_7kg.*`): the printed axes change by
  {value["ccc.mass_7kg.parameter_changes"]}. The circle's error becomes
  {v("ccc.mass_7kg.circle.max_contour_error.uncoupled.model")} um uncoupled,
  {v("ccc.mass_7kg.circle.max_contour_error.trial.model")} um with the trial gains and
  {v("ccc.mass_7kg.circle.max_contour_error.paper_optimal.model")} um at the paper's optimum
  (identified axes {v(circle + ".uncoupled.model")}, {v(circle + ".trial.model")} and
  {v(circle + ".paper_optimal.model")} um); "almost the same" is read as within
  {100 * SAME_ACCURACY:g} %.
- Our SQP optimum is another point than Table 3's: {value["ccc.sqp.optimum.gains_within_10pct"]} of
  its nine gains lies within 10 % of the printed one (`ccc.sqp.optimum.gains_within_10pct`), so
  it is judged as a whole and every `ccc.sqp.gain.*` row differs as part of it.
- Eq. 14 as printed is not Kharitonov's four polynomials: in P++ and P-- alpha_0 takes the other
  bound than alpha_8 (powers 8 and 0 are congruent mod 4 and always share it), in P+- and P-+
  alpha_7 the other bound than the theorem's, and its footnote defines the bounds for i = 1 ~ 9
  only, while every polynomial ends in alpha_0 (`ccc.kharitonov.eq14.*`). The analysis uses the
  theorem's polynomials; the printed ones happen to give the same verdict for every gain set
  here (`ccc.kharitonov.eq14_as_printed.*`).
- Corner (Fig. 9 is an experiment and prints no numbers; the verdicts test its ranking), largest
  distance from the path, continuous / 1 ms: uncoupled
  {v("ccc.corner.max_contour_error.uncoupled.model")} / {v("ccc.corner.max_contour_error.uncoupled")} um,
  trial {v("ccc.corner.max_contour_error.trial.model")} / {v("ccc.corner.max_contour_error.trial")} um,
  paper optimum {v("ccc.corner.max_contour_error.paper_optimal.model")} /
  {v("ccc.corner.max_contour_error.paper_optimal")} um, ours
  {v("ccc.corner.max_contour_error.ours.model")} / {v("ccc.corner.max_contour_error.ours")} um: the
  1 ms loop's corner error is {corner_low:.0f}-{corner_high:.0f} % below the continuous loop's. x passes the corner by
  {v("ccc.corner.overshoot.uncoupled.model", 2)}, {v("ccc.corner.overshoot.trial.model", 2)},
  {v("ccc.corner.overshoot.paper_optimal.model", 2)} and {v("ccc.corner.overshoot.ours.model", 2)} um
  on the model; at 1 ms the trial set's {v("ccc.corner.overshoot.trial", 3)} um and ours'
  {v("ccc.corner.overshoot.ours", 2)} um are the sampling's.

Unstable gains are a result, not an error: `huge_kdc` (Kdc = {huge.Kdc:g}) is stable as a
continuous loop and for Kharitonov, but its sampled loop diverges (the derivative's feedthrough
Kdc/(tau_dc + h) is {feedthrough:.0f} V/mm at 1 ms); `negative_kpc` (Kpc =
{DEMO_SETS["negative_kpc"].Kpc:g}) is unstable in every view. A diverging run is reported as
"diverges" (|eps| beyond {DIVERGENCE_MM:g} mm), never as a number.
"""
