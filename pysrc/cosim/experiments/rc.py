"""Paper 000: repetitive control of the two-mass-spring plant, against LQ control.

What the paper did, in order: the plant of Table 1 at T = 1 ms; the repetitive controller of
Fig. 2 tracking the periodic reference of eq. 27 (Fig. 4); the same with masses and springs
20 % lower (Fig. 5); LQ control with Q = diag[2000, 0, 0, 10], R = 0.02 and a prefilter (Fig. 6).
We add what the paper leaves out: the plain PD loop (the repetitive path off), the motor
driver's +/-5 V limit, and the LQ design computed from Table 1 next to the printed gains.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .. import figures, metrics
from ..design import lq, paper000, table1_readings, two_mass
from ..loops import two_mass_loop
from ..run_settings import simulate  # cosim run's --set applied
from ..report import Row

PERIOD_S = 2.0          # L of eq. 27
STEP_S = 1e-3           # T
PERIODS = 10
SAMPLES = int(round(PERIOD_S / STEP_S))
DRIVER_LIMIT_V = 5.0    # the motor driver's input range, +/-5 V
# Parameter sets co-simulated: Table 1 as printed, and the reading of Table 1 that reproduces
# both the printed Phi_p and the printed K (table1_readings); the other readings get design rows.
SIMULATED_SETS = ("table1", "coupling_spring_784_m2_2p34")


#: legend of the per-period figure, for the Table 1 runs
SERIES_LABELS = {"rc": "repetitive control", "rc.robust": "repetitive, masses and springs -20 %",
                 "rc.pd_only": "C1 (PD) alone, no repetitive path",
                 "rc.limited": "repetitive, input clipped to +/-5 V",
                 "lq": "LQ, K from Table 1", "lq.printed_gains": "LQ, printed K and Nbar"}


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


def tracking_rows(prefix: str, run: Run, note: str = "") -> list[Row]:
    last = slice(len(run.time) - 1 - SAMPLES, len(run.time) - 1)
    peak_reference = metrics.peak_abs(run.reference[last])
    output_over = 100 * (metrics.peak_abs(run.output[last]) / peak_reference - 1)
    peak_voltage, peak_voltage_last = metrics.peak_abs(run.voltage), metrics.peak_abs(run.voltage[last])
    k_peak = int(np.argmax(np.abs(run.voltage)))

    def driver(value):
        return "exceeds the +/-5 V driver" if value > DRIVER_LIMIT_V else "within the +/-5 V driver"

    return [
        Row(f"{prefix}.rms_error.period1", "m", None, float(run.rms[0]), "", note),
        Row(f"{prefix}.rms_error.period2", "m", None, float(run.rms[1]),
            change_from_period1(run.rms[0], run.rms[1]), note),
        Row(f"{prefix}.rms_error.period10", "m", None, float(run.rms[-1]),
            change_from_period1(run.rms[0], run.rms[-1]), note),
        Row(f"{prefix}.max_error.period10", "m", None, float(run.max[-1]), "", note),
        Row(f"{prefix}.output_peak_over_reference", "%", None, output_over,
            "overshoots the reference" if output_over > 5 else "",
            f"{note}; max |x1| / max |r| - 1 in period 10 (reference peak {peak_reference:.3g} m)"),
        Row(f"{prefix}.peak_voltage", "V", None, peak_voltage, driver(peak_voltage),
            f"largest |u| of the run, at t = {run.time[k_peak]:.3g} s; the paper ignores the "
            "driver limit"),
        Row(f"{prefix}.peak_voltage.period10", "V", None, peak_voltage_last, driver(peak_voltage_last),
            "largest |u| in period 10, after learning"),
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
    for prefix, (gain, nbar) in gains.items():
        parameters = {"K1": gain[0], "K2": gain[1], "K3": gain[2], "K4": gain[3], "Nbar": nbar}
        runs[prefix] = track(prefix, "lq", out_dir, plant, {k: float(v) for k, v in parameters.items()})
        notes[prefix] = ("LQ designed from this plant (continuous lqr)" if prefix == lqp
                         else "LQ with the printed K and Nbar = 721.03")
    static_gain = float(np.real(sys.dcgain()))
    peak_reference = metrics.peak_abs(runs[rc].reference)
    rows: list[Row] = [Row(f"{rc}.reference.holding_voltage", "V", None, peak_reference / static_gain,
                           "beyond the +/-5 V driver" if peak_reference / static_gain > DRIVER_LIMIT_V
                           else "within the +/-5 V driver",
                           f"voltage that holds x1 at the reference's peak {peak_reference:.3g} m "
                           f"against the springs (static gain {1e3 * static_gain:.4g} mm/V)")]
    for prefix, run_ in runs.items():
        rows += tracking_rows(prefix, run_, notes[prefix])
    for prefix in gains:
        lag = lag_ms(runs[prefix])
        rows.append(Row(f"{prefix}.lag", "ms", "visible lag", lag,
                        "as paper (visible lag, Fig. 6)" if lag > 10 else "differs (no visible lag)",
                        "delay of x1 behind r in period 10 (circular cross-correlation); "
                        "'visible': more than 10 ms"))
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


def _swapped(out_dir: Path, controller: str) -> tuple[list[Row], str, list[str]]:
    plant = plant_parameters(two_mass.TABLE1)
    nominal = track(f"{controller}.nominal", controller, out_dir, plant)
    robust = track(f"{controller}.robust", controller, out_dir, plant_parameters(scaled(two_mass.TABLE1, 0.8)))
    figure = f"{controller}_tracking.png"
    figures.tracking_figure(out_dir / figure, nominal.time, nominal.reference, nominal.output,
                            f"Paper 000 loop with the {controller} controller")
    rows = tracking_rows(controller, nominal) + tracking_rows(f"{controller}.robust", robust)
    text = f"Paper 000's loop with the controller FMU swapped to `{controller}`, on Table 1."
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

    matching = "coupling_spring_784_m2_2p34"
    return f"""
Paper 000 (Shin, An, Byun): the repetitive controller of Fig. 2 on the two-mass-spring plant of
Table 1, co-simulated as FMUs at T = 1 ms for 10 periods of eq. 27 (L = 2 s), against LQ control.
The paper prints no error numbers for Figs. 4-6 (its `paper` column is empty there); it claims
precise tracking from the second period, robustness to -20 % masses and springs, and a visible
lag of the LQ loop. Printed design quantities (Phi_p, q's cutoff, K, prefilter) are compared
with what Table 1 gives.

Plant sets: `table1` (rows `rc.*`, `lq.*`) is Table 1 as printed. `coupling_spring_784_m2_2p34`
(the 784 N/m spring between the masses, m2 = 2.34 kg) is the one reading of Table 1 found that
reproduces both the printed Phi_p (eq. 22, to its 4 decimals) and the printed K (continuous LQR);
it is co-simulated too, its rows carry its name. `coupling_spring_784` reproduces Phi_p only
(design rows). The search and the readings tried are in `cosim/design/table1_readings.py`.

Read with the numbers: the paper ignores the driver's +/-5 V; its 1 m reference needs many times
that just to hold against the springs (`holding_voltage`), and after learning the loop still
asks for {v("rc.peak_voltage.period10", 2)} V (`peak_voltage.period10`; the {v("rc.peak_voltage")} V of `peak_voltage`
is C1's first sample, 75637.5 V/m times r(0) = 0.4 m), so with the limit on the loop cannot track at all
(`rc.limited.*`). Scaling masses and springs by 0.8 leaves A unchanged and raises only the input
gain M/m1 by 25 %, which is why the robust run differs little; its regeneration spectrum peaks
sharply at the C1 loop's resonance, so its maximum ({v("rc.robust.regeneration_spectrum.max", 6)}) is given on a stated grid and
again on a 10x finer one (`rc.robust.regeneration_spectrum.*`). The printed prefilter 721.03 is
our unit-DC-gain Nbar times M/m1; with our K it gives a DC gain of
{lq.PRINTED_NBAR / value["lq.nbar"]:.3g}, with the printed K on Table 1 of {v("lq.printed_design.dc_gain")}
(`lq.printed_design.dc_gain`: x1 overshoots the reference by
{v("lq.printed_gains.output_peak_over_reference", 2)} %).

The paper against itself (rows `rc.reference.*`, `rc.motor.*`, `rc.plant.frequency_sum`):
eq. 27 written, as printed, with the sample index k and w = 2 pi / L = pi is constant
(sin(pi k) = 0, cos(2 pi k) = 1): every experiment reads w k as w t, t = k T, the 2 s periodic
signal the figures show. Fig. 6's caption, "r(k) = sin(wk) + 0.4{{sin(2wk)}} + cos(2wk)", closes the
bracket early and is {v("rc.reference.fig6_caption")} m away from eq. 27; all runs use eq. 27. The motor paragraph says the
driver's +/-5 V gives at most 6.5 "Kg/cm" (kgf cm) of torque and that the voltage-to-torque
constant is 5.59; 6.5 kgf cm / 5 V is {v("rc.motor.torque_constant")} N m/V, and M = 5.59 N/V of
Table 1 fits that torque only through a pinion of {v("rc.motor.pinion_radius_for_M")} mm radius,
which the paper does not give. Eq. 21 prints B with five
rows, [0, M, M/m1, 0, 0]; eq. 17 with F = M v makes it [0, M/m1, 0, 0] (`rc.plant.eq21_B`). The
printed Phi_p implies w1^2 + w2^2 = {paper["rc.plant.frequency_sum"]:.4g} rad^2/s^2 (+/- 50 from its
rounding); Table 1 gives {v("rc.plant.frequency_sum")}, the matching reading
{v(f"rc.{matching}.plant.frequency_sum")}.
"""
