"""Optimal tuning of the cross-coupled controller (paper 002, eq. 18, Tables 1-4) and its rows.

minimise   F = w1 eps / eps0 + w2 (t_sx + t_sy) / (t_sx0 + t_sy0),  w1 = w2 = 0.5
subject to g1..g4: every root of the four Kharitonov polynomials in the open left half plane
           g5: M_x(85 deg) <= M_max,  g6: M_y(5 deg) <= M_max
           bounds on the nine gains of eq. 18

with eps the max linear contour error of a 45 deg move at 3 m/min, t_s the 98 % times of eq. 15
for unit steps at 45 deg, and the 0 subscripts the initial (uncoupled) design. SQP is scipy's
SLSQP with finite-difference gradients, over the gains scaled to [0, 1] by their bounds.

Eq. 15 is taken literally (the first time at 98 %). It is a settling time only for responses
that do not dip below 98 % again, and nothing in Table 1 forbids a dip: the optimum found here
sits where an early hump of the y response just reaches 98 %, so its eq. 15 time is about half
its 2 % settling time (``ModelMetrics.band_settling_*``). Optimising the 2 % time instead makes
the objective jump whenever a dip crosses the band edge, and SLSQP then stalls at iteration
limits or incompatible linearised constraints.

Why M_max is not 0: with integral action every loop here is type 2 (plant integrator times PID
integrator), and a type-2 unity-feedback loop has integral of e(t) dt = 1/K_v = 0 for a step, so
the error must change sign: every stable design with K_i > 0 overshoots, if only by the slow
pole-zero pair near -K_i/K_p (about 6e-4 % for the initial design the paper lists with 0 %,
peaking near 0.26 s: g5, g6 are measured over ``OVERSHOOT_HORIZON_S`` = 0.5 s, which holds that
peak). The printed "0 %" is therefore read as "below the printed precision": M_max = 0.01 %.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Optional

import numpy as np
from scipy.optimize import minimize

from cosim.design.ccc import (FEEDRATE_M_PER_MIN, GAIN_SETS, HORIZON_S, PLANT,
                              PLANT_UNCERTAINTY, CCCGains, ModelMetrics, XYPlant,
                              kharitonov_analysis, linear_contour_error, model_metrics)
from cosim.design.ccc import alpha_bounds
from cosim.design.kharitonov import (EQ12_DEGREE, PAPER_NAMES, PRINTED_BOUND_INDICES,
                                     PRINTED_EQ14, printed_eq14_deviations,
                                     printed_eq14_polynomials, theorem_bounds)
from cosim.report import Row, number_or_diverges, verdict

#: x^L, x^U of eq. 18 (the paper states none): every gain set of the paper lies inside
DEFAULT_BOUNDS: dict[str, tuple[float, float]] = {
    "Kpx": (50.0, 300.0), "Kdx": (0.0, 1.0), "Kix": (0.0, 1.0),
    "Kpy": (50.0, 300.0), "Kdy": (0.0, 1.0), "Kiy": (0.0, 1.0),
    "Kpc": (0.0, 300.0), "Kdc": (0.0, 1.0), "Kic": (0.0, 1.0),
}
WEIGHTS = (0.5, 0.5)
MAX_OVERSHOOT_PCT = 0.01
#: g1..g4 ask every root strictly left of the axis by this much (1/s): "<= 0" alone lets SLSQP
#: settle on a root at exactly 0 (e.g. K_ix = 0 makes alpha_0 vanish at theta = 0 deg). 1e-5 1/s
#: is under 5 % of the slowest root of every printed design (-3e-4 1/s and faster).
STABILITY_MARGIN = 1e-5
#: an active constraint counts as met up to this (in its unit, 1/s or %): SLSQP's own accuracy,
#: four orders below STABILITY_MARGIN
CONSTRAINT_TOLERANCE = 1e-9
#: SLSQP weighs constraint violations in their own units: bring g1..g4 (1/s; the slow integral
#: poles sit near -1e-3 1/s) and g5, g6 (%) to order one
CONSTRAINT_SCALE = np.array([1e3, 1e3, 1e3, 1e3, 1e2, 1e2])
#: our optimum reproduces Table 3's when every one of its nine gains is within this fraction
#: of the printed one: an optimum is a point, judged as a whole, not gain by gain
OPTIMUM_GAIN_AGREEMENT = 0.1

#: Table 4 of the paper (initial = uncoupled, optimal = its SQP result)
PAPER_TABLE4 = {
    "uncoupled": {"max_contour_error": 0.0138, "settling_x": 0.025, "settling_y": 0.025,
                  "overshoot_x85": 0.0, "overshoot_y5": 0.0, "kharitonov": "stable"},
    "paper_optimal": {"max_contour_error": 0.0008, "settling_x": 0.026, "settling_y": 0.024,
                      "overshoot_x85": 0.0, "overshoot_y5": 0.0, "kharitonov": "stable"},
}


@dataclass(frozen=True)
class TuningResult:
    """Outcome of ``tune``.

    gains: the SQP optimum; objective: F at the optimum (F = 1 at the initial design);
    constraints: g1..g6 at the optimum in the paper's form g <= 0 (g1..g4: largest root real
    part of P++, P--, P+-, P-+ plus STABILITY_MARGIN in 1/s; g5, g6: overshoot minus M_max in
    %); metrics,
    initial_metrics: Table 4 performance; n_evaluations: distinct model evaluations (objective
    and constraints share one); n_iterations: SQP iterations; wall_time_s: wall-clock time.
    """

    gains: CCCGains
    initial: CCCGains
    objective: float
    constraints: dict[str, float]
    metrics: ModelMetrics
    initial_metrics: ModelMetrics
    bounds: dict[str, tuple[float, float]]
    max_overshoot_pct: float
    n_evaluations: int
    n_iterations: int
    wall_time_s: float
    success: bool
    message: str

    @property
    def feasible(self) -> bool:
        """Every g <= CONSTRAINT_TOLERANCE (SLSQP meets active constraints to ~1e-13)."""
        return all(value <= CONSTRAINT_TOLERANCE for value in self.constraints.values())


class _Problem:
    """Objective and constraints of eq. 18 over scaled gains z in [0, 1]^9, one model evaluation
    per distinct z (SLSQP asks for the objective and the constraints at the same points)."""

    def __init__(self, initial: CCCGains, plant: XYPlant, bounds, free: tuple[str, ...],
                 max_overshoot_pct: float, feedrate_m_per_min: float, uncertainty: float):
        self.initial = initial
        self.plant = plant
        self.free = np.array([name in free for name in CCCGains.DESIGN_VARIABLES])
        self.lower = np.array([bounds[name][0] for name in CCCGains.DESIGN_VARIABLES])
        self.upper = np.array([bounds[name][1] for name in CCCGains.DESIGN_VARIABLES])
        self.max_overshoot_pct = max_overshoot_pct
        self.feedrate = feedrate_m_per_min
        self.uncertainty = uncertainty
        self.cache: dict[bytes, tuple[float, np.ndarray]] = {}
        reference = model_metrics(initial, plant, feedrate_m_per_min)
        if not reference.stable:
            raise ValueError("initial gains must give a stable loop (they normalise F)")
        self.eps0 = reference.max_contour_error_mm
        self.ts0 = reference.settling_x_s + reference.settling_y_s

    def z0(self) -> np.ndarray:
        x0 = self.initial.design_vector()[self.free]
        low, high = self.lower[self.free], self.upper[self.free]
        return np.clip((x0 - low) / (high - low), 0.0, 1.0)

    def gains(self, z) -> CCCGains:
        x = self.initial.design_vector()
        low, high = self.lower[self.free], self.upper[self.free]
        x[self.free] = low + np.asarray(z) * (high - low)
        return self.initial.with_design_vector(x)

    def evaluate(self, z) -> tuple[float, np.ndarray]:
        """(F, g) with g = [g1..g6], each satisfied when <= 0."""
        key = np.asarray(z, dtype=float).tobytes()
        if key not in self.cache:
            gains = self.gains(z)
            metrics = model_metrics(gains, self.plant, self.feedrate, finite_horizon=True)
            kh = kharitonov_analysis(gains, self.plant, self.uncertainty)
            # a loop too slow to reach 98 % within the grid counts as settling at its end
            ts = min(metrics.settling_x_s, HORIZON_S) + min(metrics.settling_y_s, HORIZON_S)
            objective = (WEIGHTS[0] * metrics.max_contour_error_mm / self.eps0
                         + WEIGHTS[1] * ts / self.ts0)
            g = np.array([kh.max_real_part[name] + STABILITY_MARGIN
                          for name in ("K2", "K1", "K4", "K3")]
                         + [metrics.overshoot_x85_pct - self.max_overshoot_pct,
                            metrics.overshoot_y5_pct - self.max_overshoot_pct])
            self.cache[key] = (float(objective), g)
        return self.cache[key]


def tune(initial: Optional[CCCGains] = None, plant: XYPlant = PLANT,
         bounds: Optional[dict[str, tuple[float, float]]] = None,
         max_overshoot_pct: float = MAX_OVERSHOOT_PCT,
         feedrate_m_per_min: float = FEEDRATE_M_PER_MIN,
         uncertainty: float = PLANT_UNCERTAINTY, maxiter: int = 100,
         ftol: float = 1e-6, free: Optional[tuple[str, ...]] = None) -> TuningResult:
    """Solve eq. 18 with SLSQP from ``initial`` (default: Table 3 initial design).

    bounds: name -> (low, high) for the nine gains (default ``DEFAULT_BOUNDS``);
    max_overshoot_pct: M_max of g5, g6 in %; free: optional subset of the nine gains to tune
    (the others stay at ``initial``; for reduced problems in tests).
    """
    initial = GAIN_SETS["uncoupled"] if initial is None else initial
    bounds = dict(DEFAULT_BOUNDS if bounds is None else bounds)
    for name in CCCGains.DESIGN_VARIABLES:
        if name not in bounds:
            raise ValueError(f"bounds must give (low, high) for {name}")
        low, high = bounds[name]
        if not (math.isfinite(low) and math.isfinite(high) and low < high):
            raise ValueError(f"bounds[{name!r}] must be finite with low < high, got "
                             f"{bounds[name]!r}")
    if not (math.isfinite(max_overshoot_pct) and max_overshoot_pct >= 0):
        raise ValueError(f"max_overshoot_pct must be in [0, inf) %, got {max_overshoot_pct!r}")
    free = CCCGains.DESIGN_VARIABLES if free is None else tuple(free)
    unknown = set(free) - set(CCCGains.DESIGN_VARIABLES)
    if unknown or not free:
        raise ValueError(f"free must name gains among {CCCGains.DESIGN_VARIABLES}, got {free!r}")

    start = time.perf_counter()
    problem = _Problem(initial, plant, bounds, free, max_overshoot_pct, feedrate_m_per_min,
                       uncertainty)
    z0 = problem.z0()
    result = minimize(lambda z: problem.evaluate(z)[0], z0, method="SLSQP",
                      bounds=[(0.0, 1.0)] * z0.size,
                      constraints=[{"type": "ineq",
                                    "fun": lambda z: -CONSTRAINT_SCALE * problem.evaluate(z)[1]}],
                      options={"maxiter": maxiter, "ftol": ftol})
    wall = time.perf_counter() - start

    gains = problem.gains(result.x)
    objective, g = problem.evaluate(result.x)
    names = [f"g{i}" for i in range(1, 7)]
    return TuningResult(
        gains=gains, initial=initial, objective=objective,
        constraints={name: float(v) for name, v in zip(names, g)},
        metrics=model_metrics(gains, plant, feedrate_m_per_min),
        initial_metrics=model_metrics(initial, plant, feedrate_m_per_min),
        bounds={name: bounds[name] for name in CCCGains.DESIGN_VARIABLES},
        max_overshoot_pct=max_overshoot_pct, n_evaluations=len(problem.cache),
        n_iterations=int(result.nit), wall_time_s=wall, success=bool(result.success),
        message=str(result.message))


def objective_value(gains: CCCGains, initial: Optional[CCCGains] = None,
                    plant: XYPlant = PLANT) -> float:
    """F of eq. 16 for ``gains`` normalised by ``initial`` (default: Table 3 initial design)."""
    initial = GAIN_SETS["uncoupled"] if initial is None else initial
    m, m0 = model_metrics(gains, plant), model_metrics(initial, plant)
    return (WEIGHTS[0] * m.max_contour_error_mm / m0.max_contour_error_mm
            + WEIGHTS[1] * (m.settling_x_s + m.settling_y_s) / (m0.settling_x_s + m0.settling_y_s))


# --- report rows --------------------------------------------------------------------------

def optimum_rows(gains: CCCGains) -> list[Row]:
    """Our SQP optimum against Table 3's, judged as a whole (one row), then gain by gain as
    parts of that judgement."""
    ours, paper = gains.design_vector(), GAIN_SETS["paper_optimal"].design_vector()
    ratios = ours / paper
    close = np.abs(ratios - 1.0) <= OPTIMUM_GAIN_AGREEMENT
    rule = f"all 9 gains within {100 * OPTIMUM_GAIN_AGREEMENT:g} % of Table 3"
    whole = (f"matches ({rule})" if close.all() else
             f"differs (rule: {rule}; {int(close.sum())} {'is' if close.sum() == 1 else 'are'}, the others "
             f"{np.min(ratios[~close]):.2g}x to {np.max(ratios[~close]):.3g}x)")
    rows = [Row(metric="ccc.sqp.optimum.gains_within_10pct", unit="", paper=len(paper),
                ours=int(close.sum()), verdict=whole,
                note="how many of our SQP optimum's nine gains lie within 10 % of Table 3's "
                     "optimal tuning; a different optimum that shares a gain by chance does not "
                     "reproduce it")]
    part = "matches as part of the optimum" if close.all() else "differs as part of the optimum"
    for name, value, printed, ratio in zip(CCCGains.DESIGN_VARIABLES, ours, paper, ratios):
        unit = {"p": "V/mm", "i": "V/(mm s)", "d": "V s/mm"}[name[1]]
        rows.append(Row(metric=f"ccc.sqp.gain.{name}", unit=unit, paper=float(printed),
                        ours=float(value),
                        verdict=f"{part} (row ccc.sqp.optimum.gains_within_10pct); alone "
                                f"{ratio:.3g} x Table 3",
                        note="Table 3 optimal tuning (paper unit: V/V)"))
    return rows


def _bounds_text(bounds, powers=(9, 8, 7, 0)) -> str:
    """Bounds at the powers eq. 14 shows, as it writes them: alpha_9+, alpha_8+, ..., alpha_0-."""
    signs = [f"alpha_{power}{'+' if bounds[power] else '-'}" for power in powers]
    return ", ".join(signs[:-1]) + ", ..., " + signs[-1]


def eq14_rows(sets: dict[str, CCCGains], plant: XYPlant = PLANT) -> list[Row]:
    """Eq. 14's four polynomials as printed against the theorem's, its footnote's index range,
    and whether the printed polynomials would change the verdict of any gain set."""
    theorem = theorem_bounds()
    deviations = printed_eq14_deviations()
    rows = []
    for name, printed in PRINTED_EQ14.items():
        off = deviations[name]
        rows.append(Row(
            metric=f"ccc.kharitonov.eq14.{name}", unit="", paper=_bounds_text(printed),
            ours=_bounds_text(theorem[name]),
            verdict=("paper inconsistent: " + ", ".join(f"alpha_{k}" for k in off)
                     + " takes the other bound than Kharitonov's polynomial") if off
            else "matches (the same bounds)",
            note="bounds at the powers eq. 14 shows (+ the coefficient's maximum over the box, "
                 "- its minimum); ours: the theorem's polynomial of the same name, whose bounds "
                 "repeat with period 4 in the power (Ackermann et al. ch. 4), so alpha_0 always "
                 "shares alpha_8's bound and alpha_7 alpha_3's; the analysis here uses the "
                 "theorem's",
            status="paper_inconsistent" if off else ""))
    gains = sets["paper_optimal"]
    lower, upper = alpha_bounds(gains, plant)
    used = sorted({power for printed in PRINTED_EQ14.values() for power in printed
                   if power < EQ12_DEGREE})
    missing = [power for power in used if power not in PRINTED_BOUND_INDICES]
    rows.append(Row(
        metric="ccc.kharitonov.eq14.index_range", unit="",
        paper=f"alpha_i^+, alpha_i^- for i = {PRINTED_BOUND_INDICES[0]} ~ {PRINTED_BOUND_INDICES[-1]}",
        ours=f"i = 0 ~ 9 used; alpha_0 in [{lower[0]:.4g}, {upper[0]:.4g}] (paper optimum)",
        verdict=("paper inconsistent: the polynomials use " + ", ".join(f"alpha_{k}" for k in missing)
                 + "^+/- the footnote does not define") if missing else "matches (the same range)",
        note="eq. 14's footnote defines the bounds for i = 1 ~ 9, but every polynomial ends in "
             "alpha_0^+ or alpha_0^-, and alpha_0 = a_0 e_0 - f_0 b_0 varies over the box of "
             "eq. 13 as much as any coefficient",
        status="paper_inconsistent" if missing else ""))
    for name, gain_set in sets.items():
        lower, upper = alpha_bounds(gain_set, plant)
        lower, upper = np.append(lower, 1.0), np.append(upper, 1.0)
        largest = {poly: float(np.max(np.roots(coefficients[::-1]).real))
                   for poly, coefficients in printed_eq14_polynomials(lower, upper).items()}
        word = "stable" if all(value < 0 for value in largest.values()) else "not stable"
        theorem_word = "stable" if kharitonov_analysis(gain_set, plant).robustly_stable else "not stable"
        rows.append(Row(
            metric=f"ccc.kharitonov.eq14_as_printed.{name}", unit="", paper=None, ours=word,
            verdict=("the same verdict as the theorem's polynomials" if word == theorem_word
                     else f"another verdict than the theorem's ({theorem_word})"),
            note="the four polynomials with eq. 14's printed bounds at alpha_9, alpha_8, alpha_7 "
                 "and alpha_0 (the powers '...' hides as the theorem has them); largest real "
                 "parts 1/s: " + ", ".join(f"{poly} {value:.3g}" for poly, value in largest.items())))
    return rows


def design_rows(tuning: Optional[TuningResult] = None, plant: XYPlant = PLANT) -> list[Row]:
    """Rows of Tables 3-4 on the linear model for ``uncoupled``, ``trial``, ``paper_optimal``
    and ``ours`` (``tuning.gains``; ``tune()`` is run when ``tuning`` is None)."""
    tuning = tune(plant=plant) if tuning is None else tuning
    sets = dict(GAIN_SETS, ours=tuning.gains)
    rows: list[Row] = []
    for name, gains in sets.items():
        m = model_metrics(gains, plant)
        # ours is compared with the paper's own SQP optimum
        printed = PAPER_TABLE4.get("paper_optimal" if name == "ours" else name, {})
        for key, table_key, unit, value, tol in (
                ("linear45.max_contour_error", "max_contour_error", "mm",
                 m.max_contour_error_mm, 0.0),
                ("settling_x", "settling_x", "s", m.settling_x_s, 0.0),
                ("settling_y", "settling_y", "s", m.settling_y_s, 0.0),
                ("overshoot_x85", "overshoot_x85", "%", m.overshoot_x85_pct, 0.05),
                ("overshoot_y5", "overshoot_y5", "%", m.overshoot_y5_pct, 0.05)):
            paper = printed.get(table_key)
            ours = number_or_diverges(value)
            note = ("paper value is its own SQP optimum" if name == "ours" and paper is not None
                    else "")
            band = {"settling_x": m.band_settling_x_s, "settling_y": m.band_settling_y_s}.get(key)
            if band is not None and math.isfinite(band) and band > value + 1e-6:
                note = (note + "; " if note else "") + (
                    f"dips below 98 % again: 2 % settling time {band:.4g} s")
            if key.startswith("linear45") and m.stable:
                t, eps = linear_contour_error(gains, plant=plant)
                k = int(np.argmax(np.abs(eps)))
                note = (note + "; " if note else "") + (
                    f"|eps| peaks at t = {t[k]:.4f} s (eps = {eps[k]:.3g} mm); "
                    f"{eps[-1]:.3g} mm at {t[-1]:.1f} s, the quasi-steady value set by the "
                    "axes' K_p / (m/n) mismatch (the integrators act over ~1000 s)")
            if key.startswith("overshoot") and paper is not None:
                note = (note + "; " if note else "") + "paper prints 0 (rounded); 0.05 % tolerance"
            rows.append(Row(metric=f"ccc.{key}.{name}.model", unit=unit, paper=paper, ours=ours,
                            verdict=verdict(paper, ours, abs_tol=tol), note=note))
        kh = kharitonov_analysis(gains, plant)
        word = "stable" if kh.robustly_stable else "not stable"
        paper = printed.get("kharitonov")
        parts = ", ".join(f"{PAPER_NAMES[k]} {v:.3g}" for k, v in kh.max_real_part.items())
        rows.append(Row(metric=f"ccc.kharitonov.{name}", unit="", paper=paper, ours=word,
                        verdict="no paper value" if paper is None else
                        ("matches (the same word)" if paper == word else "differs"),
                        note=f"largest real part 1/s: {parts}; nominal loop {m.max_real_part:.3g}"))
    rows += eq14_rows(sets, plant)
    rows += optimum_rows(tuning.gains)
    initial, optimal = PAPER_TABLE4["uncoupled"], PAPER_TABLE4["paper_optimal"]
    paper_f = (WEIGHTS[0] * optimal["max_contour_error"] / initial["max_contour_error"]
               + WEIGHTS[1] * (optimal["settling_x"] + optimal["settling_y"])
               / (initial["settling_x"] + initial["settling_y"]))
    paper_gains_f = objective_value(GAIN_SETS["paper_optimal"], plant=plant)
    rows += [
        Row(metric="ccc.sqp.objective", unit="", paper=round(paper_f, 4), ours=tuning.objective,
            verdict=verdict(paper_f, tuning.objective),
            note="paper value from its printed Table 4; F = 1 at the initial design"),
        Row(metric="ccc.sqp.objective.paper_optimal.model", unit="", paper=round(paper_f, 4),
            ours=paper_gains_f, verdict=verdict(paper_f, paper_gains_f),
            note="F of the paper's optimal gains on our model"),
    ]
    rows += [Row(metric=f"ccc.sqp.constraint.{name}", unit="1/s" if i < 4 else "%", paper=None,
                 ours=value, verdict="satisfied" if value <= CONSTRAINT_TOLERANCE else "violated",
                 note=("largest real part of " + PAPER_NAMES[("K2", "K1", "K4", "K3")[i]]
                       + f" plus the margin {STABILITY_MARGIN:g} 1/s") if i < 4
                 else f"overshoot minus M_max = {tuning.max_overshoot_pct} %")
             for i, (name, value) in enumerate(tuning.constraints.items())]
    rows += [
        Row(metric="ccc.sqp.evaluations", unit="", paper=None, ours=tuning.n_evaluations,
            verdict="", note=f"{tuning.n_iterations} SLSQP iterations; {tuning.message}"),
        Row(metric="run.ccc.sqp.wall_time", unit="s", paper=None, ours=tuning.wall_time_s,
            note="wall-clock time of our SQP on this machine (benchmark target: under 10 s)"),
    ]
    return rows
