"""Paper 000: repetitive control of the two-mass-spring plant, against LQ control.

What the paper did, in order: the plant of Table 1 at T = 1 ms; the repetitive controller of
Fig. 2 tracking the periodic reference of eq. 27 (Fig. 4); the same with masses and springs
20 % lower (Fig. 5); LQ control with Q = diag[2000, 0, 0, 10], R = 0.02 and a prefilter (Fig. 6).
We add what the paper leaves out: the plain PD loop (the repetitive path off), the motor
driver's +/-5 V limit, and the LQ design computed from Table 1 next to the printed gains.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import control as ct
import numpy as np
from scipy.signal import lfilter

from .. import figures, metrics
from ..design import lq, paper000, repetitive, table1_readings, two_mass
from ..loops import two_mass_loop
from ..run_settings import simulate  # cosim run's --set applied
from ..report import Row

PERIOD_S = 2.0          # L of eq. 27
STEP_S = 1e-3           # T
PERIODS = 10
SAMPLES = int(round(PERIOD_S / STEP_S))
DRIVER_LIMIT_V = 5.0    # the motor driver's input range, +/-5 V
W0 = 2 * math.pi / PERIOD_S  # eq. 27's fundamental (rad/s); its only other harmonic is 2 w0
#: amplitudes of eq. 27 at w0 and 2 w0 (m): sin w0 t, and 0.4 (sin 2w0 t + cos 2w0 t)
HARMONIC_AMPLITUDES = (1.0, 0.4 * math.sqrt(2.0))
#: eqs. 3 and 4 reproduce the co-simulated loop when their filtered r is within this of the
#: loop's e and x1 (m): 1e-4 of the ~10 mm steady error, and ten times what the polynomial form
#: of G keeps (about 9 digits of the 0.4 m error)
EQ4_TOLERANCE_M = 1e-6
# Parameter sets co-simulated: Table 1 as printed, and the reading of Table 1 that reproduces
# both the printed Phi_p and the printed K (table1_readings); the other readings get design rows.
SIMULATED_SETS = ("table1", "coupling_spring_784_m2_2p34")


#: legend of the per-period figure, for the Table 1 runs
SERIES_LABELS = {"rc": "repetitive control", "rc.robust": "repetitive, masses and springs -20 %",
                 "rc.pd_only": "C1 (PD) alone, no repetitive path",
                 "rc.limited": "repetitive, input clipped to +/-5 V",
                 "lq": "LQ, K from Table 1", "lq.printed_gains": "LQ, printed K and Nbar",
                 "lq.printed_nbar": "LQ, K from Table 1, printed Nbar"}


@dataclass
class Run:
    """One co-simulated tracking run and its per-period metrics."""

    label: str
    time: np.ndarray
    reference: np.ndarray
    output: np.ndarray
    voltage: np.ndarray
    rms: np.ndarray
    max: np.ndarray


def track(label: str, controller: str, out_dir: Path, plant: dict | None = None,
          controller_parameters: dict | None = None) -> Run:
    """Co-simulate 10 periods of eq. 27 with one controller; save the trajectories as CSV."""
    system = two_mass_loop(controller, plant=plant, controller_parameters=controller_parameters)
    result = simulate(system, stop_time=PERIODS * PERIOD_S)
    result.to_csv(out_dir / f"{label}.csv")
    error = result["ref.r"] - result["plant.x1"]
    rms, peak = metrics.per_period(error[:-1], SAMPLES)
    return Run(label, result.time, result["ref.r"], result["plant.x1"], result["plant.u_applied"],
               rms, peak)


def plant_parameters(params: dict) -> dict:
    """TwoMassPlant FMU parameters from a design parameter dict."""
    return {name: float(params[name]) for name in two_mass.PARAMETER_NAMES}


def scaled(params: dict, factor: float) -> dict:
    """Masses and springs times factor (the robustness case of Fig. 5 is 0.8)."""
    return {**params, **{n: params[n] * factor for n in ("m1", "m2", "k1", "k2", "k3")}}


def change_from_period1(first: float, later: float) -> str:
    """Words for how an error changed from period 1: "6.0x below period 1", "grew 1.1x from
    period 1", or "unchanged from period 1" within +/-5 %."""
    ratio = later / first
    if ratio < 0.95:
        return f"{1 / ratio:.1f}x below period 1"
    if ratio > 1.05:
        return f"grew {ratio:.2f}x from period 1"
    return f"unchanged from period 1 ({ratio:.2f}x)"


def tracking_rows(prefix: str, run: Run, note: str = "", learning: bool = False) -> list[Row]:
    """RMS and largest |e| of every period, the output's peak against the reference's and the
    voltages; ``learning``: the run's controller learns from period to period (repetitive)."""
    last = slice(len(run.time) - 1 - SAMPLES, len(run.time) - 1)
    peak_reference = metrics.peak_abs(run.reference[last])
    output_over = 100 * (metrics.peak_abs(run.output[last]) / peak_reference - 1)
    peak_voltage, peak_voltage_last = metrics.peak_abs(run.voltage), metrics.peak_abs(run.voltage[last])
    k_peak = int(np.argmax(np.abs(run.voltage)))

    def driver(value):
        return "exceeds the +/-5 V driver" if value > DRIVER_LIMIT_V else "within the +/-5 V driver"

    def with_note(text: str) -> str:
        return "; ".join(part for part in (note, text) if part)

    rows = []
    for period, (rms, largest) in enumerate(zip(run.rms, run.max), start=1):
        where = f"period {period} ({PERIOD_S * (period - 1):g}-{PERIOD_S * period:g} s)"
        rows += [Row(f"{prefix}.rms_error.period{period}", "m", None, float(rms),
                     "" if period == 1 else change_from_period1(run.rms[0], rms),
                     with_note(f"RMS of r - x1 in {where}")),
                 Row(f"{prefix}.max_error.period{period}", "m", None, float(largest), "",
                     with_note(f"largest |r - x1| in {where}"))]
    return rows + [
        Row(f"{prefix}.output_peak_over_reference", "%", None, output_over,
            "overshoots the reference" if output_over > 5 else "",
            with_note(f"max |x1| / max |r| - 1 in period 10 (reference peak {peak_reference:.3g} m)")),
        Row(f"{prefix}.peak_voltage", "V", None, peak_voltage, driver(peak_voltage),
            f"largest |u| of the run, at t = {run.time[k_peak]:.3g} s; the paper ignores the "
            "driver limit"),
        Row(f"{prefix}.peak_voltage.period10", "V", None, peak_voltage_last, driver(peak_voltage_last),
            "largest |u| in period 10" + (", after learning" if learning else "")),
    ]


def lag_ms(run: Run) -> float:
    last = slice(len(run.time) - 1 - SAMPLES, len(run.time) - 1)
    return 1e3 * metrics.periodic_lag(run.reference[last], run.output[last], STEP_S)


def run(out_dir: Path, controller: str | None = None) -> tuple[list[Row], str, list[str]]:
    """The whole experiment, or, with ``controller``, only its tracking runs with that controller."""
    out_dir.mkdir(parents=True, exist_ok=True)
    if controller is not None:
        return _swapped(out_dir, controller)
    rows: list[Row] = []
    series: dict[str, np.ndarray] = {}
    written: list[str] = []
    rows += paper000.paper_text_rows()
    rows += paper000.lowpass_rows()
    for set_name, params in table1_readings.READINGS.items():
        name = None if set_name == "table1" else set_name
        rows += paper000.design_rows(params, name)
        if set_name in SIMULATED_SETS:
            robust = "rc.robust." if name is None else f"rc.{name}.robust."
            rows += paper000.regeneration_grid_rows(
                robust, two_mass.discrete_plant(scaled(params, 0.8), STEP_S))
            rows += _tracking(out_dir, name, params, series, written)
    figures.per_period_figure(out_dir / "error_per_period.png", series,
                              "RMS tracking error per period, Table 1 plant")
    written.append("error_per_period.png")
    return rows, _text(rows), written


def _tracking(out_dir, set_name, params, series, written) -> list[Row]:
    """Co-simulated rows of one plant set: RC nominal and -20 %, PD alone, limited, LQ twice."""
    rc = "rc" if set_name is None else f"rc.{set_name}"
    lqp = "lq" if set_name is None else f"lq.{set_name}"
    label = "Table 1" if set_name is None else set_name
    plant = plant_parameters(params)
    runs = {
        rc: track(f"{rc}.nominal", "rc", out_dir, plant),
        f"{rc}.robust": track(f"{rc}.robust", "rc", out_dir, plant_parameters(scaled(params, 0.8))),
        f"{rc}.pd_only": track(f"{rc}.pd_only", "pd", out_dir, plant),
        f"{rc}.limited": track(f"{rc}.limited", "rc", out_dir,
                               {**plant, "limit_enabled": True, "u_max": DRIVER_LIMIT_V}),
    }
    notes = {rc: f"plant set {label}", f"{rc}.robust": "masses and springs -20 %",
             f"{rc}.pd_only": "repetitive path off: C1 feedback alone",
             f"{rc}.limited": "plant input clipped to +/-5 V"}
    sys = two_mass.continuous_plant(params)
    K = np.ravel(lq.lq_gain(sys)[0])
    gains = {lqp: (K, lq.prefilter_gain(sys, K)),
             f"{lqp}.printed_gains": (lq.PRINTED_K, lq.PRINTED_NBAR)}
    notes.update({lqp: "LQ designed from this plant (continuous lqr)",
                  f"{lqp}.printed_gains": "LQ with the printed K and Nbar = 721.03"})
    if set_name is None:
        # on Table 1 the printed K is another loop's: the printed Nbar with Table 1's own K
        gains[f"{lqp}.printed_nbar"] = (K, lq.PRINTED_NBAR)
        notes[f"{lqp}.printed_nbar"] = "LQ with K designed from this plant and the printed Nbar = 721.03"
    for prefix, (gain, nbar) in gains.items():
        parameters = {"K1": gain[0], "K2": gain[1], "K3": gain[2], "K4": gain[3], "Nbar": nbar}
        runs[prefix] = track(prefix, "lq", out_dir, plant, {k: float(v) for k, v in parameters.items()})
    static_gain = float(np.real(sys.dcgain()))
    peak_reference = metrics.peak_abs(runs[rc].reference)
    rows: list[Row] = [Row(f"{rc}.reference.holding_voltage", "V", None, peak_reference / static_gain,
                           "beyond the +/-5 V driver" if peak_reference / static_gain > DRIVER_LIMIT_V
                           else "within the +/-5 V driver",
                           f"voltage that holds x1 at the reference's peak {peak_reference:.3g} m "
                           f"against the springs (static gain {1e3 * static_gain:.4g} mm/V)")]
    learning = {rc, f"{rc}.robust", f"{rc}.limited"}
    for prefix, run_ in runs.items():
        rows += tracking_rows(prefix, run_, notes[prefix], learning=prefix in learning)
    rows += eq4_rows(rc, two_mass.discrete_plant(params, STEP_S), runs[rc])
    for prefix, (gain, nbar) in gains.items():
        lag = lag_ms(runs[prefix])
        rows.append(Row(f"{prefix}.lag", "ms", "visible lag", lag,
                        "as paper (visible lag, Fig. 6)" if lag > 10 else "differs (no visible lag)",
                        "delay of x1 behind r in period 10 (circular cross-correlation); "
                        "'visible': more than 10 ms"))
        rows += lq_frequency_lag_rows(prefix, two_mass.discrete_plant(params, STEP_S), gain, nbar, lag)
    rows.append(Row(f"{rc}.lag", "ms", None, lag_ms(runs[rc]), "", "the repetitive loop, for comparison"))
    suffix = "" if set_name is None else f"_{set_name}"
    pictures = {f"fig4_rc_tracking{suffix}.png": (rc, f"Fig. 4: repetitive control, {label}"),
                f"fig5_rc_robust{suffix}.png": (f"{rc}.robust", f"Fig. 5: repetitive control, {label}, "
                                                "masses and springs -20 %"),
                f"fig6_lq{suffix}.png": (lqp, f"Fig. 6: LQ control (our K), {label}"),
                f"fig6_lq_printed_gains{suffix}.png": (f"{lqp}.printed_gains",
                                                       f"Fig. 6: LQ control (printed K, Nbar), {label}"),
                f"rc_limited{suffix}.png": (f"{rc}.limited", f"Repetitive control, {label}, +/-5 V limit")}
    for file_name, (key, title) in pictures.items():
        r = runs[key]
        figures.tracking_figure(out_dir / file_name, r.time, r.reference, r.output, title)
        written.append(file_name)
    if set_name is None:
        series.update({SERIES_LABELS[prefix]: run_.rms for prefix, run_ in runs.items()})
    return rows


def eq4_rows(prefix: str, G, run: Run) -> list[Row]:
    """Eqs. 3 and 4 against the co-simulated repetitive loop, and the steady state eq. 4
    predicts for eq. 27 beside the simulated last period. G: the discrete plant of the run."""
    args = (G, repetitive.C1, repetitive.Q_FILTER, repetitive.C2, repetitive.PERIOD_SAMPLES)
    filters = repetitive.loop_filters(*args)
    error, output = run.reference - run.output, run.output
    gaps = {"E/R": float(np.max(np.abs(lfilter(*filters["E/R"], run.reference) - error))),
            "Y/R": float(np.max(np.abs(lfilter(*filters["Y/R"], run.reference) - output)))}
    omegas = np.array([W0, 2 * W0])
    gains = np.abs(repetitive.error_response(*args, omegas))
    regeneration = repetitive.regeneration_spectrum(*args[:4], omegas)
    steady_rms = math.sqrt(0.5 * float(np.sum((gains * np.array(HARMONIC_AMPLITUDES)) ** 2)))
    simulated = float(run.rms[-1])

    def holds(gap: float) -> str:
        return (f"holds (within {EQ4_TOLERANCE_M:g} m)" if gap <= EQ4_TOLERANCE_M
                else f"differs (beyond {EQ4_TOLERANCE_M:g} m)")

    how = ("as printed (D1, N1 included) turned into a difference equation on the recorded r "
           "(scipy lfilter), from rest, over the 10 periods")
    rows = [Row(f"{prefix}.eq4.error_vs_loop", "m", "E/R of eq. 4", gaps["E/R"], holds(gaps["E/R"]),
                f"largest difference of eq. 4 applied to r from the FMU loop's e = r - x1; eq. 4 "
                f"{how}; largest |e| {metrics.peak_abs(error):.3g} m"),
            Row(f"{prefix}.eq3.output_vs_loop", "m", "Y/R of eq. 3", gaps["Y/R"], holds(gaps["Y/R"]),
                f"largest difference of eq. 3 applied to r from the FMU loop's x1; eq. 3 {how}")]
    for name, omega, gain, spectrum in zip(("w0", "2w0"), omegas, gains, regeneration):
        rows.append(Row(f"{prefix}.eq4.error_gain.{name}", "", None, float(gain), "",
                        f"|E/R| of eq. 4 at {omega:.4g} rad/s, a harmonic of the period (z^-N = 1 "
                        f"there); the regeneration spectrum there, the factor by which the error "
                        f"at this frequency shrinks each period, is {spectrum:.3g}"))
    rows.append(Row(f"{prefix}.eq4.steady_state_rms_error", "m", None, steady_rms,
                    f"simulated period 10: {simulated:.4g} m ({100 * (simulated / steady_rms - 1):+.2g} %)",
                    "RMS of the periodic steady state eq. 4 gives for eq. 27: sqrt((|E/R(w0)| 1 m)^2 "
                    "+ (|E/R(2 w0)| 0.4 sqrt 2 m)^2) / sqrt 2, beside the co-simulated period 10 "
                    f"(row {prefix}.rms_error.period10)"))
    return rows


def lq_frequency_lag_rows(prefix: str, G, gain, nbar: float, correlation_lag_ms: float) -> list[Row]:
    """The LQ loop's delay of x1 behind r at w0 and 2 w0, from the phase of its frequency
    response (the sampled loop the FMUs run: u = Nbar r - K x held over each step on G)."""
    K = np.atleast_2d(np.asarray(gain, dtype=float))
    loop = ct.ss(G.A - G.B @ K, G.B * nbar, G.C, 0.0, G.dt)
    omegas = np.array([W0, 2 * W0])
    response = np.ravel(ct.frequency_response(loop, omegas).complex)
    lags = -np.angle(response) / omegas
    return [Row(f"{prefix}.lag.frequency_response.{name}", "ms", None, 1e3 * float(lag), "",
                f"-phase / w of the sampled loop r -> x1 at {omega:.4g} rad/s (python-control), "
                f"gain {abs(value):.4g}; the cross-correlation of period 10 (row {prefix}.lag), "
                f"which mixes both harmonics, gives {correlation_lag_ms:g} ms")
            for name, omega, lag, value in zip(("w0", "2w0"), omegas, lags, response)]


def _swapped(out_dir: Path, controller: str) -> tuple[list[Row], str, list[str]]:
    plant = plant_parameters(two_mass.TABLE1)
    nominal = track(f"{controller}.nominal", controller, out_dir, plant)
    robust = track(f"{controller}.robust", controller, out_dir, plant_parameters(scaled(two_mass.TABLE1, 0.8)))
    figure = f"{controller}_tracking.png"
    figures.tracking_figure(out_dir / figure, nominal.time, nominal.reference, nominal.output,
                            f"Paper 000 loop with the {controller} controller")
    learning = controller == "rc"
    rows = (tracking_rows(controller, nominal, learning=learning)
            + tracking_rows(f"{controller}.robust", robust, "masses and springs -20 %", learning))
    text = (f"# rc --controller {controller}: paper 000's loop with the {controller} controller\n\n"
            f"Paper 000's loop with the controller FMU swapped to `{controller}`, on Table 1 (rows "
            f"`{controller}.*`) and with masses and springs 20 % lower (`{controller}.robust.*`).")
    if controller == "lq":
        # the LQController FMU's start values are the paper's printed K and Nbar
        sys = two_mass.continuous_plant(two_mass.TABLE1)
        dc = lq.PRINTED_NBAR * float(np.real(lq.closed_loop(sys, lq.PRINTED_K).dcgain()))
        over = next(r.ours for r in rows if r.metric == "lq.output_peak_over_reference")
        rows.append(Row("lq.printed_design.dc_gain", "", None, dc, "not unit DC gain",
                        "DC gain r -> x1 of the printed K and Nbar = 721.03 on Table 1"))
        text += (f" The FMU runs its start values, the paper's printed K and Nbar = 721.03."
                 f" On Table 1 they give a DC gain r -> x1 of {dc:.3g}, not 1, so x1 overshoots "
                 f"the reference: its peak is {over:.0f} % above the reference's "
                 "(`lq.output_peak_over_reference`). The printed K belongs to another reading of "
                 "Table 1 (see `cosim run rc`).")
    return rows, text, [figure]


def _text(rows: list[Row]) -> str:
    """The report's prose, its numbers read from the rows."""
    value = {row.metric: row.ours for row in rows}
    paper = {row.metric: row.paper for row in rows}

    def v(metric: str, digits: int = 3) -> str:
        return f"{value[metric]:.{digits}g}"

    def mm(metric: str) -> str:
        return f"{1e3 * value[metric]:.3g}"

    matching = "coupling_spring_784_m2_2p34"
    low, high = paper000.PRINTED_FREQUENCY_SUM_BOUNDS
    return f"""
Paper 000 (Shin, An, Byun): the repetitive controller of Fig. 2 on the two-mass-spring plant of
Table 1, co-simulated as FMUs at T = 1 ms for 10 periods of eq. 27 (L = 2 s), against LQ control.
The paper prints no error numbers for Figs. 4-6 (its `paper` column is empty there); it claims
precise tracking from the second period, robustness to -20 % masses and springs, and a visible
lag of the LQ loop. Printed design quantities (Phi_p, q's cutoff, K, prefilter) are compared
with what Table 1 gives. Every run has its RMS and largest error in each of the 10 periods
(`rms_error.period1` ... `period10`, `max_error.*`), the numbers of `error_per_period.png`.

Plant sets: `table1` (rows `rc.*`, `lq.*`) is Table 1 as printed. `coupling_spring_784_m2_2p34`
(the 784 N/m spring between the masses, m2 = 2.34 kg) is the one reading of Table 1 found that
reproduces both the printed Phi_p (eq. 22, to its 4 decimals) and the printed K (continuous LQR);
it is co-simulated too, its rows carry its name. `coupling_spring_784` reproduces Phi_p only
(design rows). The search and the readings tried are in `cosim/design/table1_readings.py`.

Eqs. 3 and 4 as printed are the co-simulated loop: applied to the recorded r as difference
equations they give the FMU loop's x1 and e to {value["rc.eq3.output_vs_loop"]:.2g} and
{value["rc.eq4.error_vs_loop"]:.2g} m over 10 periods (`rc.eq3.output_vs_loop`,
`rc.eq4.error_vs_loop`). At the period's harmonics w0 = pi and 2 w0 = 2 pi rad/s, |E/R| is
{v("rc.eq4.error_gain.w0")} and {v("rc.eq4.error_gain.2w0")}: the loop does not track eq. 27
exactly even when it has learned, because q is not 1 there. The periodic steady state those
gains predict has an RMS error of {mm("rc.eq4.steady_state_rms_error")} mm; the co-simulated
period 10 has {mm("rc.rms_error.period10")} mm, so by period 10 the loop has learned what it can.

Read with the numbers: the paper ignores the driver's +/-5 V; its 1 m reference needs many times
that just to hold against the springs (`holding_voltage`), and after learning the loop still
asks for {v("rc.peak_voltage.period10", 2)} V (`peak_voltage.period10`), so with the limit on the
loop cannot track at all (`rc.limited.*`). Scaling masses and springs by 0.8 leaves A unchanged
and raises only the input gain M/m1 by 25 %, which is why the robust run differs little; its
regeneration spectrum peaks sharply at the C1 loop's resonance, so its maximum
({v("rc.robust.regeneration_spectrum.max", 6)}) is given on a stated grid and again on a 10x
finer one (`rc.robust.regeneration_spectrum.*`).

LQ: the loop lags by {v("lq.lag", 2)} ms (cross-correlation of period 10); its frequency response
gives {v("lq.lag.frequency_response.w0")} ms at w0 and {v("lq.lag.frequency_response.2w0")} ms at
2 w0 (`lq.lag.frequency_response.*`). The printed prefilter 721.03 is our unit-DC-gain Nbar times
M/m1; with Table 1's own K it gives a DC gain of {lq.PRINTED_NBAR / value["lq.nbar"]:.3g}, and
co-simulated (`lq.printed_nbar.*`) x1 overshoots the reference by
{v("lq.printed_nbar.output_peak_over_reference", 3)} %; with the printed K on Table 1 the DC gain is
{v("lq.printed_design.dc_gain")} (`lq.printed_design.dc_gain`) and x1 overshoots by
{v("lq.printed_gains.output_peak_over_reference", 2)} %.

The paper against itself (rows `rc.reference.*`, `rc.controller.*`, `rc.motor.*`, `rc.q.*`,
`rc.plant.frequency_sum`): eq. 27 written, as printed, with the sample index k and
w = 2 pi / L = pi is constant (sin(pi k) = 0, cos(2 pi k) = 1): every experiment reads w k as
w t, t = k T, the 2 s periodic signal the figures show. Fig. 6's caption,
"r(k) = sin(wk) + 0.4{{sin(2wk)}} + cos(2wk)", closes the bracket early and is
{v("rc.reference.fig6_caption")} m away from eq. 27; all runs use eq. 27. Eq. 12 writes C1
strictly proper (T(k) = C_1 x_1(k)), but eq. 24's C1 = 75637.5 - 75000 z^-1 has the direct term
75637.5 V/m, which the loop runs: its first sample is 75637.5 V/m times r(0) = 0.4 m =
{v("rc.peak_voltage", 5)} V (`rc.peak_voltage`). The stated cutoff 3.14 rad/s is
{v("rc.q.cutoff")} rad/s for eq. 25's q at T = 1 ms; 3.14 rad/s would need the pole
{v("rc.q.pole_for_printed_cutoff", 5)} in place of 0.9844. The motor paragraph says the driver's
+/-5 V gives at most 6.5 "Kg/cm" (kgf cm) of torque and that the voltage-to-torque constant is
5.59; 6.5 kgf cm / 5 V is {v("rc.motor.torque_constant")} N m/V, and M = 5.59 N/V of Table 1 fits
that torque only through a pinion of {v("rc.motor.pinion_radius_for_M")} mm radius, which the
paper does not give. Eq. 21 prints B with five rows, [0, M, M/m1, 0, 0]; eq. 17 with F = M v
makes it [0, M/m1, 0, 0] (`rc.plant.eq21_B`). The printed Phi_p implies
w1^2 + w2^2 = {paper["rc.plant.frequency_sum"]:.4g} +/- {paper000.PRINTED_FREQUENCY_SUM_HALF_WIDTH:g}
rad^2/s^2: its a1 = -3.9992 gives (4 + a1)/T^2 = 800 +/- 50 and its a2 = 5.9984 gives
(6 - a2)/(2 T^2) = 800 +/- 25 from their 4-decimal rounding, together [{low:g}, {high:g}].
Table 1 gives {v("rc.plant.frequency_sum")}, the matching reading
{v(f"rc.{matching}.plant.frequency_sum")}.
"""
