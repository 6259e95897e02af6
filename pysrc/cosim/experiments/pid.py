"""Paper 001: intelligent PID by root locus, shaped input and feedforward, on the benchmark.

What the paper did, in order: the root-locus designs of section 3.1 (Figs. 6, 7) and of the
benchmark (Wie & Bernstein: m1 = m2 = 1, k = 1, b = 0; Fig. 11, eq. 22); the shaped force profile
for omega_0 = 1, gamma = 10 %, n = 11, x_f = 10, F_peak = F_max = 0.05 (Figs. 5, 13, 14); the closed
loop of Fig. 2, the profile's double integral over m1 + m2 as the reference r and the profile as the
feedforward (Fig. 12: no residual vibration of x1 or x2, undershoot about 0.1 % of travel; Fig. 13:
u_real follows u_target). We add: the spring at 0.9 and 1.1 of nominal, the bang-bang move of the
same peak force and travel as the unshaped rival, and the effect of a derivative filter.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

import control
import matplotlib
import numpy as np

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402  (the backend must be chosen first)

from ..design import pid
from ..loops.shaped_pid import BENCHMARK_REFERENCE, move_time, pid_gains, shaped_pid_loop
from ..master import Result, on_grid
from ..run_settings import simulate  # cosim run's --set applied
from ..report import Row, verdict

TRAVEL_M = BENCHMARK_REFERENCE["x_f"]
F_MAX_N = BENCHMARK_REFERENCE["F_peak"]
BAND = (0.9, 1.1)               # rad/s: omega_0 (1 -/+ gamma/100)
WINDOW_S = 20.0                 # residual vibration over [T_f, T_f + WINDOW_S]: 3 periods at 0.9 rad/s
CSV_EVERY = 10                  # CSV trajectories and plotted time series every 10 samples (10 ms)
SPRINGS = {"nominal": 1.0, "spring_0p9": 0.9, "spring_1p1": 1.1}
FILTER_TAUS = {"tau_0p01": 0.01, "tau_0p1": 0.1, "tau_1": 1.0}
COSIMULATED_FILTER = "tau_1"
SPECTRUM_RESOLUTION = 0.002     # rad/s
PAPER_UNDERSHOOT_PCT = 0.1
#: the text's "about 0.1 % of travel", read as within a factor of 2 of it
ABOUT_FACTOR = 2.0
#: titles of the spring cases in figures
SPRING_TITLES = {"nominal": "nominal spring, k = 1 (the design's)",
                 "spring_0p9": "spring 10 % soft, k = 0.9 (the design's: 1)",
                 "spring_1p1": "spring 10 % stiff, k = 1.1 (the design's: 1)"}


@dataclass
class Move:
    """One co-simulated move: the recorded signals (arrays of shape (n,)) and its move time T_f (s)."""

    time: np.ndarray
    r: np.ndarray
    force: np.ndarray       # F_ref = u_target, N
    velocity: np.ndarray    # v_ref, m/s
    u: np.ndarray           # u_real, N
    x1: np.ndarray
    x2: np.ndarray
    move_time: float

    def after(self) -> np.ndarray:
        """Mask of the residual-vibration window [T_f, T_f + WINDOW_S]."""
        return (self.time >= self.move_time) & (self.time <= self.move_time + WINDOW_S)

    def residual(self, position: np.ndarray) -> float:
        """Peak-to-peak (m) of a position over the window after the move."""
        return float(np.ptp(position[self.after()]))

    def undershoot_pct(self, position: np.ndarray) -> float:
        """Largest shortfall below x_f after the move, % of travel (0 if it never falls short)."""
        return 100.0 * max(TRAVEL_M - float(np.min(position[self.after()])), 0.0) / TRAVEL_M

    def tracking_error(self, position: np.ndarray) -> float:
        """max |r - x| (m) during the move."""
        return float(np.max(np.abs((self.r - position)[self.time <= self.move_time])))


def run_move(label: str, gains: dict, out_dir: Path, plant: pid.TwoMassDesignPlant, shaped: bool,
             t_f: float) -> Move:
    """Co-simulate one move (shaped or bang-bang, move time t_f in s) and the window after it;
    save the trajectories (every 10 ms) as CSV."""
    result = simulate(shaped_pid_loop(gains, plant, {"shaped": shaped}), stop_time=on_grid(t_f + WINDOW_S))
    Result(result.time[::CSV_EVERY], result.names, result.values[::CSV_EVERY]).to_csv(
        out_dir / f"{label}.csv")
    return Move(result.time, result["ref.r"], result["ref.F_ref"], result["ref.v_ref"],
                result["ctrl.u"], result["plant.x1"], result["plant.x2"],
                float(result["ref.move_time"][0]))


def mode_excitation(move: Move, pole: complex) -> float:
    """|int_0^T_f F_ref(t) exp(pole (T_f - t)) dt| (N s): how much the force drives a closed-loop
    mode with this pole (rad/s) by the end of the move.

    r is the force's double integral, so the loop's whole input is linear in F_ref and the
    amplitude the mode keeps after the move is this number times a factor of the loop alone. For
    an undamped pole it is |F(j w)|; for a damped one it weights the end of the move.
    """
    during = move.time <= move.move_time
    step = float(move.time[1] - move.time[0])
    decay = np.exp(pole * (move.move_time - move.time[during]))
    return float(abs(step * np.sum(move.force[during] * decay)))


def fourier_magnitude(signal: np.ndarray, step: float) -> tuple[np.ndarray, np.ndarray]:
    """|F(j w)| (signal unit x s) of a signal held over each step, on w = 0 ... 3 rad/s.

    The transform of the piecewise-constant signal is step sum_k f_k exp(-j w t_k) times
    sinc(w step / 2), which is 1 to 1e-7 here; zero padding gives SPECTRUM_RESOLUTION rad/s.
    """
    padded = int(np.ceil(2.0 * np.pi / (SPECTRUM_RESOLUTION * step)))
    omega = 2.0 * np.pi * np.fft.rfftfreq(padded, d=step)
    keep = omega <= 3.0
    return omega[keep], step * np.abs(np.fft.rfft(signal, n=padded))[keep]


def band_ratio_db(omega: np.ndarray, shaped: np.ndarray, unshaped: np.ndarray) -> tuple[float, float]:
    """(largest magnitude in BAND, band energy) of shaped relative to unshaped, in dB."""
    band = (omega >= BAND[0]) & (omega <= BAND[1])
    peak = 20.0 * np.log10(np.max(shaped[band]) / np.max(unshaped[band]))
    energy = 10.0 * np.log10(np.sum(shaped[band] ** 2) / np.sum(unshaped[band] ** 2))
    return float(peak), float(energy)


def filtered_loop_poles(design: pid.PidDesign, tau: float) -> np.ndarray:
    """Poles (rad/s) of the continuous loop with Kp + Ki/s + Kd s/(tau s + 1) on the design's G_p1."""
    controller = control.tf([design.kp * tau + design.kd, design.kp + design.ki * tau, design.ki],
                            [tau, 1.0, 0.0])
    plant, _ = pid.plant_transfer_functions(design.plant)
    return control.feedback(controller * plant).poles()


def filtered_loop_pole(design: pid.PidDesign, tau: float) -> complex:
    """The least-damped pole of ``filtered_loop_poles``."""
    return pid.least_damped_pole(filtered_loop_poles(design, tau))


def filter_stability_limit(design: pid.PidDesign) -> float:
    """The filter time constant (s) from which the continuous loop is unstable, by bisection.

    Above it the loop stays unstable (checked up to 1000 s for the benchmark).
    """
    def unstable(tau):
        return np.max(filtered_loop_poles(design, tau).real) >= 0.0

    low, high = 0.0, 1.0
    while not unstable(high):
        low, high = high, 2.0 * high
    for _ in range(50):
        middle = 0.5 * (low + high)
        low, high = (low, middle) if unstable(middle) else (middle, high)
    return 0.5 * (low + high)


def run(out_dir: Path) -> tuple[list[Row], str, list[str]]:
    """The whole experiment: design rows, co-simulated moves, spectra, filter effect, figures."""
    out_dir.mkdir(parents=True, exist_ok=True)
    design = pid.benchmark_design()
    gains = pid_gains(design)
    move_times = {True: move_time({"shaped": True}), False: move_time({"shaped": False})}
    shaped_moves, bang_bang_moves = {}, {}
    for case, factor in SPRINGS.items():
        plant = dataclasses.replace(pid.BENCHMARK, k=factor * pid.BENCHMARK.k)
        shaped_moves[case] = run_move(f"shaped.{case}", gains, out_dir, plant, True, move_times[True])
        bang_bang_moves[case] = run_move(f"bang_bang.{case}", gains, out_dir, plant, False,
                                         move_times[False])
    filtered = run_move(f"shaped.nominal.{COSIMULATED_FILTER}",
                        pid_gains(design, FILTER_TAUS[COSIMULATED_FILTER]), out_dir, pid.BENCHMARK,
                        True, move_times[True])
    # the paper's own controller, eq. 22 (K_L = 4.70), beside the eq. 19 boundary gain we run
    paper_kp, paper_ki, paper_kd = pid.pid_gains(
        pid.BENCHMARK.m1 * pid.BENCHMARK_PAPER_KL / pid.BENCHMARK.gain, pid.BENCHMARK_ZERO)
    paper_gain = run_move("shaped.nominal.paper_gain",
                          {"Kp": paper_kp, "Ki": paper_ki, "Kd": paper_kd, "tau": 0.0}, out_dir,
                          pid.BENCHMARK, True, move_times[True])

    rows = pid.design_rows()
    rows += _move_rows(shaped_moves, bang_bang_moves)
    spectra = _spectra(shaped_moves["nominal"], bang_bang_moves["nominal"])
    rows += _spectrum_rows(spectra)
    rows += _mode_rows(design, shaped_moves["nominal"], bang_bang_moves["nominal"])
    rows += _filter_rows(design, shaped_moves["nominal"], filtered)
    rows += _paper_gain_rows(design, shaped_moves["nominal"], paper_gain)
    written = _figures(out_dir, shaped_moves, bang_bang_moves, spectra)
    return rows, _text(design, shaped_moves["nominal"], rows), written


def _move_rows(shaped: dict[str, Move], bang_bang: dict[str, Move]) -> list[Row]:
    nominal, rival = shaped["nominal"], bang_bang["nominal"]
    window = f"peak-to-peak over [T_f, T_f + {WINDOW_S:g} s]"
    peak_force = float(np.max(np.abs(nominal.force)))
    ends = [0, int(np.flatnonzero(nominal.time <= nominal.move_time)[-1])]
    rows = [
        Row("pid.shaped.move_time", "s", None, nominal.move_time,
            f"{nominal.move_time / rival.move_time:.3f} x bang-bang",
            "T_f at which the peak-scaled shaped force travels x_f = 10 m (10 terms, rho = 100)"),
        Row("pid.bang_bang.move_time", "s", None, rival.move_time, "",
            "2 sqrt(x_f (m1 + m2) / F_peak), the time-optimal move of the same peak force"),
        Row("pid.shaped.peak_force", "N", F_MAX_N, peak_force, verdict(F_MAX_N, peak_force, 1e-3),
            "largest recorded |F_ref|: the profile is scaled to F_peak = F_max"),
        Row("pid.cosim.reference.force_at_ends", "N", None, float(np.max(np.abs(nominal.force[ends]))),
            "", "largest |F_ref| at t = 0 and at the last sample of the move (t <= T_f)"),
        Row("pid.cosim.reference.velocity_at_ends", "m/s", None,
            float(np.max(np.abs(nominal.velocity[ends]))), "",
            "largest |v_ref| at t = 0 and at the last sample of the move (t <= T_f)"),
    ]
    for case, factor in SPRINGS.items():
        spring = "nominal spring" if case == "nominal" else f"spring k = {factor:g} (model: k = 1)"
        ours_move, rival_move = shaped[case], bang_bang[case]
        for mass in ("x1", "x2"):
            ours = ours_move.residual(getattr(ours_move, mass))
            theirs = rival_move.residual(getattr(rival_move, mass))
            rows += [
                Row(f"pid.cosim.residual_vibration_{mass}.{case}", "m", None, ours,
                    f"{100 * ours / TRAVEL_M:.3g} % of travel",
                    f"shaped move, {spring}; {window}; the paper: no residual vibration"),
                Row(f"pid.cosim.bang_bang.residual_vibration_{mass}.{case}", "m", None, theirs,
                    f"{100 * theirs / TRAVEL_M:.3g} % of travel", f"bang-bang move, {spring}; {window}"),
                Row(f"pid.cosim.residual_ratio.shaped_vs_bang_bang.{mass}.{case}", "", None, ours / theirs,
                    "shaped << bang-bang" if ours < 0.2 * theirs else "not << bang-bang",
                    f"residual vibration of {mass}, shaped / bang-bang, {spring}"),
            ]
        for mass in ("x1", "x2"):
            undershoot = ours_move.undershoot_pct(getattr(ours_move, mass))
            paper = PAPER_UNDERSHOOT_PCT if case == "nominal" else None
            rows.append(Row(f"pid.cosim.undershoot_pct.{mass}.{case}", "%", paper, undershoot,
                            undershoot_verdict(undershoot) if paper else "",
                            f"(x_f - min {mass}) / x_f after the move, shaped, {spring}"))
    for mass in ("x1", "x2"):
        for label, move_ in (("shaped", nominal), ("bang_bang", rival)):
            rows.append(Row(f"pid.cosim.{label}.tracking_error_max.{mass}", "m", None,
                            move_.tracking_error(getattr(move_, mass)), "",
                            f"max |r - {mass}| during the move, nominal spring"))
    gap = float(np.max(np.abs(nominal.u - nominal.force)))
    peaks = {label: float(np.max(np.abs(move_.u))) for label, move_ in (("shaped", nominal), ("bb", rival))}
    rows += [
        Row("pid.cosim.u_real_minus_target.max", "N", None, gap, f"{100 * gap / F_MAX_N:.3g} % of F_max",
            "max |u_real - u_target| (Fig. 13): the PID's share of the control, shaped, nominal"),
        Row("pid.cosim.u_real.peak", "N", None, peaks["shaped"], _limit_verdict(peaks["shaped"]),
            "max |u_real|, shaped, nominal; F_max = 0.05 N bounds only the profile (F_peak = F_max)"),
        Row("pid.cosim.bang_bang.u_real.peak", "N", None, peaks["bb"], _limit_verdict(peaks["bb"]),
            "max |u_real|, bang-bang, nominal"),
    ]
    return rows


def undershoot_verdict(undershoot_pct: float) -> str:
    """The text's "about 0.1 % of travel" read as within a factor ABOUT_FACTOR of 0.1 %."""
    low, high = PAPER_UNDERSHOOT_PCT / ABOUT_FACTOR, PAPER_UNDERSHOOT_PCT * ABOUT_FACTOR
    rule = f"'about {PAPER_UNDERSHOOT_PCT:g} %' read as {low:g}-{high:g} %"
    if low <= undershoot_pct <= high:
        return f"matches ({rule})"
    if undershoot_pct < low:
        how = f"{PAPER_UNDERSHOOT_PCT / undershoot_pct:.0f}x below" if undershoot_pct > 0 else "none"
    else:
        how = f"{undershoot_pct / PAPER_UNDERSHOOT_PCT:.1f}x above"
    return f"differs ({how}; {rule})"


def _paper_gain_rows(design: pid.PidDesign, boundary: Move, paper: Move) -> list[Row]:
    """The shaped move with the paper's G_c of eq. 22 beside the same move at our boundary gain."""
    controller = (f"the paper's G_c = ({pid.BENCHMARK_PAPER_KL:.2f} s^2 + "
                  f"{0.8 * pid.BENCHMARK_PAPER_KL:.2f} s + {0.32 * pid.BENCHMARK_PAPER_KL:.3f})/s "
                  "(eq. 22, K_L = 4.70), shaped move, nominal spring")
    ours = f"at our boundary gain K_D = {design.kd:.4g}"
    rows = []
    for mass in ("x1", "x2"):
        value, at_boundary = (move.residual(getattr(move, mass)) for move in (paper, boundary))
        rows.append(Row(f"pid.cosim.paper_gain.residual_vibration_{mass}", "m", None, value,
                        f"{value / at_boundary:.3g} x the boundary gain's",
                        f"{controller}; peak-to-peak over [T_f, T_f + {WINDOW_S:g} s]; {ours}: "
                        f"{at_boundary:.4g} m; the paper: no residual vibration"))
    for mass in ("x1", "x2"):
        value = paper.undershoot_pct(getattr(paper, mass))
        at_boundary = boundary.undershoot_pct(getattr(boundary, mass))
        rows.append(Row(f"pid.cosim.paper_gain.undershoot_pct.{mass}", "%", PAPER_UNDERSHOOT_PCT,
                        value, undershoot_verdict(value),
                        f"(x_f - min {mass}) / x_f after the move; {controller}; {ours}: "
                        f"{at_boundary:.3g} %"))
    peak, peak_boundary = (float(np.max(np.abs(move.u))) for move in (paper, boundary))
    gap, gap_boundary = (float(np.max(np.abs(move.u - move.force))) for move in (paper, boundary))
    rows += [
        Row("pid.cosim.paper_gain.u_real.peak", "N", None, peak, _limit_verdict(peak),
            f"max |u_real|; {controller}; {ours}: {peak_boundary:.4g} N"),
        Row("pid.cosim.paper_gain.u_real_minus_target.max", "N", None, gap,
            f"{100 * gap / F_MAX_N:.3g} % of F_max",
            f"max |u_real - u_target|, the PID's share; {controller}; {ours}: {gap_boundary:.4g} N"),
    ]
    return rows


def _limit_verdict(peak: float) -> str:
    excess = 100.0 * (peak / F_MAX_N - 1.0)
    return f"exceeds F_max by {excess:.2g} %" if excess > 0 else "within F_max"


@dataclass
class Spectra:
    """|F(j w)| (N s) on omega (rad/s) of the recorded forces of the nominal shaped and bang-bang moves."""

    omega: np.ndarray
    shaped_target: np.ndarray
    shaped_real: np.ndarray
    bang_bang_target: np.ndarray
    bang_bang_real: np.ndarray


def _spectra(shaped: Move, rival: Move) -> Spectra:
    step = float(shaped.time[1] - shaped.time[0])
    omega, shaped_target = fourier_magnitude(shaped.force, step)
    return Spectra(omega, shaped_target, fourier_magnitude(shaped.u, step)[1],
                   fourier_magnitude(rival.force, step)[1], fourier_magnitude(rival.u, step)[1])


def _spectrum_rows(spectra: Spectra) -> list[Row]:
    target = band_ratio_db(spectra.omega, spectra.shaped_target, spectra.bang_bang_target)
    real = band_ratio_db(spectra.omega, spectra.shaped_real, spectra.bang_bang_real)
    band = f"{BAND[0]:g}-{BAND[1]:g} rad/s"
    return [
        Row("pid.shaped.band_attenuation_db", "dB", None, target[0], "",
            f"largest |F_ref(jw)| in {band}, shaped / bang-bang (Figs. 5, 14: the band emptied)"),
        Row("pid.shaped.band_energy_ratio_db", "dB", None, target[1], "",
            f"energy of F_ref in {band}, shaped / bang-bang"),
        Row("pid.cosim.u_real.band_attenuation_db", "dB", None, real[0], "",
            f"largest |u_real(jw)| in {band}, shaped loop / bang-bang loop (Fig. 14)"),
        Row("pid.cosim.u_real.band_energy_ratio_db", "dB", None, real[1], "",
            f"energy of u_real in {band}, shaped loop / bang-bang loop"),
    ]


def _mode_rows(design: pid.PidDesign, shaped: Move, rival: Move) -> list[Row]:
    pole = design.dominant.pole
    ratio = mode_excitation(shaped, pole) / mode_excitation(rival, pole)
    on_axis = mode_excitation(shaped, 1j * abs(pole)) / mode_excitation(rival, 1j * abs(pole))
    return [
        Row("pid.shaped.mode_excitation_ratio", "", None, ratio, "",
            f"drive of the least-damped closed-loop mode P_CL = {pole.real:.4f}{pole.imag:+.4f}i, "
            "shaped / bang-bang: predicts the residual ratio of that mode"),
        Row("pid.shaped.mode_excitation_ratio.undamped", "", None, on_axis, "",
            "the same at j|P_CL| (no damping): what the band notch of eq. 11 alone would give"),
    ]


def _filter_rows(design: pid.PidDesign, unfiltered: Move, filtered: Move) -> list[Row]:
    base = design.dominant
    rows = []
    for label, tau in FILTER_TAUS.items():
        pole = filtered_loop_pole(design, tau)
        zeta = -pole.real / abs(pole)
        rows += [
            Row(f"pid.filter.{label}.zeta", "", None, zeta,
                f"{100 * (zeta / base.zeta - 1):+.2g} % vs unfiltered",
                f"damping ratio of the least-damped closed-loop pole with Kd s/(tau s + 1), "
                f"tau = {tau:g} s (unfiltered: {base.zeta:.4f})"),
            Row(f"pid.filter.{label}.omega_c", "rad/s", None, abs(pole), "",
                f"|P_CL| with tau = {tau:g} s (unfiltered: {base.omega_c:.4f})"),
        ]
    rows.append(Row("pid.filter.tau_stability_limit", "s", None, filter_stability_limit(design), "",
                    "the continuous loop is unstable with a derivative filter slower than this"))
    label = COSIMULATED_FILTER
    tau = FILTER_TAUS[label]
    drive = (mode_excitation(unfiltered, filtered_loop_pole(design, tau))
             / mode_excitation(unfiltered, base.pole))
    rows.append(Row(f"pid.filter.{label}.mode_excitation_vs_unfiltered", "", None, drive, "",
                    f"drive of the least-damped mode by the shaped force, tau = {tau:g} s / unfiltered: "
                    "the filter moves the pole towards the axis, into the notch"))
    for mass in ("x1", "x2"):
        ours = filtered.residual(getattr(filtered, mass))
        plain = unfiltered.residual(getattr(unfiltered, mass))
        rows.append(Row(f"pid.filter.{label}.residual_vibration_{mass}", "m", None, ours,
                        f"{ours / plain:.3g} x unfiltered",
                        f"co-simulated shaped move with tau = {tau:g} s, nominal spring"))
    rows.append(Row(f"pid.filter.{label}.undershoot_pct.x2", "%", None, filtered.undershoot_pct(filtered.x2),
                    "", f"co-simulated shaped move with tau = {tau:g} s, nominal spring"))
    return rows


def _figures(out_dir: Path, shaped: dict[str, Move], bang_bang: dict[str, Move],
             spectra: Spectra) -> list[str]:
    written = []
    for name, draw in (("fig6_root_locus.png", pid.figure_6),
                       ("fig7_root_locus_errors.png", pid.figure_7),
                       ("fig11_root_locus_benchmark.png", pid.figure_11)):
        draw(out_dir / name)
        written.append(name)
    nominal = shaped["nominal"]
    thin = slice(None, None, CSV_EVERY)
    time = nominal.time[thin]

    omega_0 = BENCHMARK_REFERENCE["omega_0"]
    fig, axis = plt.subplots(figsize=(7, 4.6))
    _shade_band(axis, omega_0, f"band {BAND[0] / omega_0:g}-{BAND[1] / omega_0:g} (w / w_0)")
    reference = np.max(spectra.bang_bang_target)
    for magnitude, label, style in ((spectra.shaped_target, "shaped", "b"),
                                    (spectra.bang_bang_target, "bang-bang", "k:")):
        decibels = 20 * np.log10(np.maximum(magnitude / reference, 1e-8))
        axis.plot(spectra.omega / omega_0, decibels, style, label=label)
    axis.set(xlabel="dimensionless frequency w / w_0", ylabel="|F(jw)| / max |F_bang-bang(jw)| [dB]",
             title="Fig. 5: spectrum of the shaped force profile", ylim=(-100, 5))
    # below the axes: inside, every corner of this plot holds a lobe of one of the curves
    _legend_below(axis, 3)
    _save(fig, out_dir, "fig5_shaped_spectrum.png", written)

    fig, (top, bottom) = plt.subplots(2, 1, figsize=(8, 6.5))
    top.plot(time, nominal.r[thin], "k--", lw=1.0, label="reference r")
    top.plot(time, nominal.x1[thin], "b", lw=1.0, label="x1")
    top.plot(time, nominal.x2[thin], "r", lw=1.0, label="x2")
    top.axvline(nominal.move_time, color="k", lw=0.6, ls=":",
                label=f"end of the move, T_f = {nominal.move_time:.2f} s")
    top.set(xlabel="time [s]", ylabel="position [m]",
            title="Fig. 12: closed loop, shaped input with feedforward")
    top.legend(loc="upper left", fontsize=8)
    after = time >= nominal.move_time
    for position, label, style in ((nominal.x1, "x1 - x_f", "b"), (nominal.x2, "x2 - x_f", "r")):
        bottom.plot(time[after] - nominal.move_time, 1e3 * (position[thin][after] - TRAVEL_M),
                    style, lw=1.0, label=label)
    bottom.axhline(0.0, color="k", lw=0.5)
    bottom.set(xlabel="time after the move, t - T_f [s]", ylabel="x - x_f [mm]",
               title=f"after the move: residual vibration over {WINDOW_S:g} s", xlim=(0, WINDOW_S))
    bottom.legend(loc="upper right", fontsize=8)
    for axis in (top, bottom):
        axis.grid(True, alpha=0.3)
    _save(fig, out_dir, "fig12_position_response.png", written)

    fig, axis = plt.subplots(figsize=(8, 4))
    axis.plot(time, nominal.force[thin], "k--", lw=1.0, label="u_target = F_ref")
    axis.plot(time, nominal.u[thin], "b", lw=1.0, label="u_real")
    for sign in (1, -1):
        axis.axhline(sign * F_MAX_N, color="r", lw=0.6, ls=":")
    axis.set(xlabel="time [s]", ylabel="force [N]",
             title="Fig. 13: shaped force input and control input (dotted: F_max)")
    axis.grid(True, alpha=0.3)
    axis.legend()
    _save(fig, out_dir, "fig13_control_input.png", written)

    fig, axis = plt.subplots(figsize=(7, 4.6))
    _shade_band(axis, 1.0, f"band {BAND[0]:g}-{BAND[1]:g} rad/s")
    for magnitude, label, style in ((spectra.shaped_target, "u_target (shaped)", "k--"),
                                    (spectra.shaped_real, "u_real (shaped)", "b"),
                                    (spectra.bang_bang_real, "u_real (bang-bang)", "r:")):
        axis.semilogy(spectra.omega, np.maximum(magnitude, 1e-9), style, label=label)
    axis.set(xlabel="frequency [rad/s]", ylabel="|U(jw)| [N s]", ylim=(1e-6, None),
             title="Fig. 14: spectra of the control inputs")
    _legend_below(axis, 2)
    _save(fig, out_dir, "fig14_control_spectrum.png", written)

    fig, axes = plt.subplots(len(SPRINGS), 1, figsize=(8, 7), sharex=True)
    for axis, case in zip(axes, SPRINGS):
        for moves, label, style in ((shaped, "shaped", "b"), (bang_bang, "bang-bang", "r:")):
            move_ = moves[case]
            window = move_.after()
            axis.plot(move_.time[window][thin] - move_.move_time,
                      1e3 * (move_.x2[window][thin] - TRAVEL_M), style, label=label)
        axis.set(ylabel="x2 - x_f [mm]", title=SPRING_TITLES[case])
        axis.grid(True, alpha=0.3)
        axis.legend(loc="upper right")
    axes[-1].set_xlabel("time after the move [s]")
    fig.suptitle("Residual vibration of the end tool x2: shaped against bang-bang")
    _save(fig, out_dir, "residual_vibration_x2.png", written)
    return written


def _shade_band(axis, scale: float, label: str) -> None:
    """The band of eq. 11's notch, 0.9-1.1 rad/s, on an axis whose frequency is divided by scale."""
    axis.axvspan(BAND[0] / scale, BAND[1] / scale, color="0.85", label=label)
    axis.grid(True, alpha=0.3)


def _legend_below(axis, columns: int) -> None:
    axis.legend(loc="upper center", bbox_to_anchor=(0.5, -0.16), ncol=columns, fontsize=8,
                frameon=False)


def _save(fig, out_dir: Path, name: str, written: list[str]) -> None:
    fig.tight_layout()
    fig.savefig(out_dir / name, dpi=110)
    plt.close(fig)
    written.append(name)


def _text(design: pid.PidDesign, nominal: Move, rows: list[Row]) -> str:
    value = {row.metric: row.ours for row in rows}
    zeta = {label: value[f"pid.filter.{label}.zeta"] for label in FILTER_TAUS}
    residual = value["pid.cosim.residual_vibration_x2.nominal"]
    ratios = [value[f"pid.cosim.residual_ratio.shaped_vs_bang_bang.x2.{case}"] for case in SPRINGS]
    undershoot = max(value[f"pid.cosim.undershoot_pct.{mass}.nominal"] for mass in ("x1", "x2"))
    undershoot_off = max(value[f"pid.cosim.undershoot_pct.{mass}.{case}"]
                         for mass in ("x1", "x2") for case in SPRINGS if case != "nominal")
    relation = "below" if max(undershoot, undershoot_off) < PAPER_UNDERSHOOT_PCT else "not all below"
    inconsistent = sum(row.status == "paper_inconsistent" for row in rows)
    paper_gain = {mass: value[f"pid.cosim.paper_gain.residual_vibration_{mass}"] for mass in ("x1", "x2")}
    boundary = {mass: value[f"pid.cosim.residual_vibration_{mass}.nominal"] for mass in ("x1", "x2")}
    filtered = value[f"pid.filter.{COSIMULATED_FILTER}.residual_vibration_x2"] / residual
    return f"""
Paper 001 (Y. J. Shin): PID designed by root locus, a shaped force profile as reference and
feedforward, on the benchmark two-mass plant (m1 = m2 = 1, k = 1, b = 0), co-simulated as FMUs
(ShapedReference -> PIDController -> TwoMassPlant, k1 = k3 = 0, M = 1) at a 1 ms step:
u = G_c(r - x1) + F_ref, r the force integrated twice over m1 + m2.

Design: rows `pid.sec31.*` and `pid.benchmark.*` (section 3.1 and Fig. 11). The loops run with our
design, K_D = {design.kd:.4f} N s/m (Kp = {design.kp:.4f}, Ki = {design.ki:.4f}), the exact gain at which
|P_CL| reaches 0.9 |Z_P|; the printed 4.70 lies past that boundary (`pid.benchmark.closeness_gain`).
At the paper's gain the same zero gives its printed G_c = (4.70 s^2 + 3.76 s + 1.50)/s
(`pid.benchmark.at_paper_gain.kd`, `.kp`, `.ki`: {value["pid.benchmark.at_paper_gain.kd"]:.4g},
{value["pid.benchmark.at_paper_gain.kp"]:.4g}, {value["pid.benchmark.at_paper_gain.ki"]:.4g}) and its
pole numbers, omega gap {value["pid.benchmark.at_paper_gain.omega_gap"]:.3g} % included; at ours the
gap is {value["pid.benchmark.omega_gap"]:.3g} %, which rounds to
{round(value["pid.benchmark.omega_gap"], 1):g}, where the paper prints 0.7. Eq. 19 read other ways
does not give 4.70 either: the band on omega_r (= 0.9) is met from K_L =
{value["pid.benchmark.closeness_gain.omega_r_0p9"]:.4g}, the fraction of |P_CL| in place of |Z_P|
(|P_CL| = 1/1.1) from {value["pid.benchmark.closeness_gain.relative_to_pcl"]:.4g}; only the printed
omega_c = 0.9048 leads back to {value["pid.benchmark.closeness_gain.printed_omega_c"]:.4g}
(`pid.benchmark.closeness_gain.*`). The paper's own controller, eq. 22, is co-simulated too
(`pid.cosim.paper_gain.*`): the shaped move then leaves x1 / x2
{1e3 * paper_gain["x1"]:.3g} / {1e3 * paper_gain["x2"]:.3g} mm peak-to-peak, against
{1e3 * boundary["x1"]:.3g} / {1e3 * boundary["x2"]:.3g} mm at the boundary gain.

The paper against itself ({inconsistent} rows `paper inconsistent`): its section 3.1 gains are
K_D = m1 K_L, not eq. 14's K_L (`pid.sec31.light_tool.zero_50.kl_eq14`); the text and Fig. 7 give
the zero -20+50i, but its gains follow from -20+120i (`pid.sec31.heavy_tool.zero_50.*`); the text
says +/-30 % and omega_a = 1.2 / 0.8 omega_n in one sentence, and only 20 % gives its gains
(`freq_p30`, `freq_m30`); its 36.95 is 1.2 K_Lmin, not its own rule K_Lmin / g_a
(`gain_m20.klmin`); Fig. 7's caption puts the poles at K_L = 5.834, a gain of none of the loci
and one at which every reading of the loop is unstable (`pid.sec31.fig7_caption.*`); the
benchmark's 4.70 lies past the boundary of its own eq. 19, and every benchmark number printed
after it is that of 4.70, not of the boundary (`pid.benchmark.*` at our gain; they match at 4.70,
`pid.benchmark.at_paper_gain.*`). Fig. 7 here is drawn as we read it, with z = -20+120i.

Shaped input: eq. 10 with alpha_i = 2 x_i (tan x_i = x_i), which makes the force and the velocity
exactly zero at both ends of the move for any coefficients; 10 terms and rho = 100, neither given
by the paper. With them T_f = {nominal.move_time:.2f} s against 40 s for bang-bang
(`pid.shaped.move_time`); a larger rho deepens the notch and lengthens the move (rho = 1: 48.3 s,
rho = 1e4: 55.6 s, as measured for `shaped_input`), more terms shorten it at the price of ripple.
The band is read as omega_0 (1 -/+ gamma/100).

Metrics: residual vibration is the peak-to-peak of x1 or x2 over [T_f, T_f + {WINDOW_S:g} s], each
move over its own T_f; undershoot is (x_f - min x) / x_f over the same window. Spectra are the
Fourier transforms of the recorded forces (held over each step; u_real over the whole record, to
T_f + {WINDOW_S:g} s), 0-3 rad/s at {SPECTRUM_RESOLUTION} rad/s; band attenuation is the largest
magnitude in 0.9-1.1 rad/s relative to the bang-bang one. The spring cases change k in the plant
only (the design and the profile keep k = 1). The unshaped rival is the bang-bang force of the same
peak force and travel, with its own double integral as r and itself as the feedforward.

Read with the numbers: the paper's "no residual vibration" holds in the sense that x2 keeps
{ratios[0]:.3g} of the bang-bang residual ({1e3 * residual:.2g} mm peak-to-peak,
{100 * residual / TRAVEL_M:.2g} % of travel; at most {max(ratios):.3g} with the spring 10 % off); the
undershoot, {undershoot:.2g} % of travel at the nominal spring and at most {undershoot_off:.2g} % with
the spring 10 % off, is {relation} the printed "about 0.1 %" (read as 0.05-0.2 %):
{PAPER_UNDERSHOOT_PCT / undershoot:.0f}x and {PAPER_UNDERSHOOT_PCT / undershoot_off:.0f}x below it.
The residual is not
zero because the least-damped closed-loop pole is damped (zeta = {design.dominant.zeta:.3f}): what a
mode keeps after the move is the force's Laplace transform at the pole, which weights the end of the
move, not its spectrum on the imaginary axis where eq. 11 puts the notch
(`pid.shaped.mode_excitation_ratio` against `.undamped`). u_real exceeds F_max slightly, since
F_max bounds only the profile (`pid.cosim.u_real.peak`).

Derivative filter: the loops run with tau = 0, the paper's unfiltered Kp + Kd s + Ki/s of eq. 7
(backward Euler keeps it well defined at 1 ms). A filter Kd s / (tau s + 1) lowers the damping of
the least-damped pole (`pid.filter.*`): zeta {design.dominant.zeta:.4f} unfiltered,
{zeta["tau_0p01"]:.4f} at tau = 0.01 s (paper 002's value), {zeta["tau_0p1"]:.4f} at 0.1 s,
{zeta["tau_1"]:.4f} at 1 s; the loop is unstable beyond
tau = {value["pid.filter.tau_stability_limit"]:.3g} s. With tau = 1 s the shaped move leaves less
residual vibration ({filtered:.2g} x), since the pole moves towards the axis, into the notch, but
any disturbance then rings almost undamped.

CSV trajectories are written every {CSV_EVERY} samples ({CSV_EVERY} ms).
"""
