"""Report rows for the control analysis of paper 000: repetitive controller and LQ comparison.

``design_rows(params)`` computes from a plant parameter dict what the paper states about its
design (stability theorem, Phi_p, low-pass cutoff, LQ gain and prefilter) and sets it next to the
printed numbers. All at the paper's T = 1 ms.
"""
from __future__ import annotations

import math

import control as ct
import numpy as np

from cosim.report import Row

from . import lq, repetitive
from .two_mass import (PRINTED_CHARPOLY, TABLE1, characteristic_polynomial, continuous_plant,
                       discrete_plant)

TABLE1_M = TABLE1["M"]  # N/V

DT = repetitive.DT
K_MATCH_TOLERANCE = 1e-5  # relative; the printed gains carry 5-6 significant figures


def _below_one(value: float) -> str:
    return "holds (< 1)" if value < 1.0 else "differs (>= 1: the condition fails)"


def _gain_verdict(paper: float, ours: float) -> str:
    relative = abs(ours / paper - 1.0)
    if relative <= K_MATCH_TOLERANCE:
        return f"matches (within {K_MATCH_TOLERANCE:g} relative, the printed gains' digits)"
    return (f"paper inconsistent with these parameters ({100 * relative:.3g} % off, beyond "
            f"{K_MATCH_TOLERANCE:g} relative)")


def _nbar_note(nbar: float, input_gain: float) -> str:
    scaled = nbar * input_gain
    if round(scaled, 2) == lq.PRINTED_NBAR:
        # ours gives DC gain 1, so the printed Nbar with OUR K gives Nbar_printed / Nbar_ours;
        # the printed K with the printed Nbar is another loop (row printed_design.dc_gain)
        return (f"printed value = ours x M/m1 = {scaled:.2f}: a unit-DC-gain prefilter "
                f"computed for B2 = 1 instead of M/m1; with this row's K it gives DC gain "
                f"{lq.PRINTED_NBAR / nbar:.4g} (with the printed K: row printed_design.dc_gain)")
    return f"ours x M/m1 = {scaled:.2f}"


def _lq_rows(prefix: str, label: str, sys, input_gain: float) -> list[Row]:
    K = np.ravel(lq.lq_gain(sys)[0])
    nbar = lq.prefilter_gain(sys, K)
    design = f"{label}, Q = diag[2000, 0, 0, 10], R = 0.02"
    units = ["V/m", "V s/m", "V/m", "V s/m"]
    rows = [Row(f"{prefix}K{i + 1}", units[i], float(lq.PRINTED_K[i]), float(K[i]),
                _gain_verdict(lq.PRINTED_K[i], K[i]), design) for i in range(4)]
    rows.append(Row(f"{prefix}nbar", "V/m", lq.PRINTED_NBAR, nbar,
                    _gain_verdict(lq.PRINTED_NBAR, nbar),
                    f"unit DC gain r -> x1 for u = Nbar r - K x ({label}); "
                    + _nbar_note(nbar, input_gain)))
    return rows


#: What the printed Phi_p says about w1^2 + w2^2 = S. For an undamped two-mode plant
#: det(zI - Phi_p) = z^4 + a1 z^3 + a2 z^2 + a1 z + 1 with a1 = -2 (cos w1T + cos w2T) and
#: a2 = 2 + 4 cos w1T cos w2T, so to second order in T:  S = (4 + a1) / T^2  and
#: S = (6 - a2) / (2 T^2) (the terms left out are below 0.1 rad^2/s^2 here). Each printed
#: coefficient is rounded to 4 decimals, +/- 0.5e-4: a1 bounds S to +/- 0.5e-4 / T^2 = 50,
#: a2 to +/- 0.5e-4 / (2 T^2) = 25. Both hold, so S lies where the two intervals meet.
PRINTED_FREQUENCY_SUM_FROM_A1 = (4.0 + float(PRINTED_CHARPOLY[1])) / DT**2
PRINTED_FREQUENCY_SUM_FROM_A2 = (6.0 - float(PRINTED_CHARPOLY[2])) / (2 * DT**2)
PRINTED_COEFFICIENT_ROUNDING = 0.5e-4
PRINTED_FREQUENCY_SUM_BOUNDS = (
    max(PRINTED_FREQUENCY_SUM_FROM_A1 - PRINTED_COEFFICIENT_ROUNDING / DT**2,
        PRINTED_FREQUENCY_SUM_FROM_A2 - PRINTED_COEFFICIENT_ROUNDING / (2 * DT**2)),
    min(PRINTED_FREQUENCY_SUM_FROM_A1 + PRINTED_COEFFICIENT_ROUNDING / DT**2,
        PRINTED_FREQUENCY_SUM_FROM_A2 + PRINTED_COEFFICIENT_ROUNDING / (2 * DT**2)))
PRINTED_FREQUENCY_SUM = 0.5 * sum(PRINTED_FREQUENCY_SUM_BOUNDS)
PRINTED_FREQUENCY_SUM_HALF_WIDTH = 0.5 * (PRINTED_FREQUENCY_SUM_BOUNDS[1]
                                          - PRINTED_FREQUENCY_SUM_BOUNDS[0])


def frequency_sum(params: dict) -> float:
    """w1^2 + w2^2 (rad^2/s^2) of the undamped plant: the s^2 coefficient of det(sI - A),
    (k1 + k2)/m1 + (k2 + k3)/m2."""
    return float(characteristic_polynomial(continuous_plant(params))[2])


def _frequency_sum_row(prefix: str, params: dict) -> Row:
    ours = frequency_sum(params)
    low, high = PRINTED_FREQUENCY_SUM_BOUNDS
    inside = low <= ours <= high
    return Row(f"{prefix}plant.frequency_sum", "rad^2/s^2", round(PRINTED_FREQUENCY_SUM, 6), ours,
               f"matches (within {PRINTED_FREQUENCY_SUM_HALF_WIDTH:g}, the printed rounding)"
               if inside else f"paper inconsistent with these parameters (beyond "
                              f"{PRINTED_FREQUENCY_SUM_HALF_WIDTH:g}, the printed rounding)",
               f"w1^2 + w2^2 = (k1 + k2)/m1 + (k2 + k3)/m2; the printed Phi_p gives "
               f"(4 + a1)/T^2 = {PRINTED_FREQUENCY_SUM_FROM_A1:g} +/- 50 and (6 - a2)/(2 T^2) = "
               f"{PRINTED_FREQUENCY_SUM_FROM_A2:g} +/- 25 from the 4-decimal rounding of a1 and "
               f"a2: together [{low:g}, {high:g}]")


def regeneration_grid_rows(prefix: str, G) -> list[Row]:
    """The regeneration spectrum's maximum on the stated grid of
    ``repetitive.regeneration_spectrum_on_grid`` at 1e-4 rad/s, and again at 1e-5 rad/s."""
    args = (G, repetitive.C1, repetitive.Q_FILTER, repetitive.C2)
    coarse, omega = repetitive.regeneration_spectrum_on_grid(*args, 1e-4)
    fine, omega_fine = repetitive.regeneration_spectrum_on_grid(*args, 1e-5)
    grid = (f"grid: [0, pi/T] every {repetitive.COARSE_SPACING:g} rad/s plus "
            f"+/-{repetitive.RESONANCE_HALF_WIDTH:g} rad/s about the C1 loop's least-damped pole "
            "angle every")
    return [
        Row(f"{prefix}regeneration_spectrum.max", "", "< 1", coarse, _below_one(coarse),
            f"max of |q - (C2 + q) G / (1 + C1 G)|, C2 = 1000, at {omega:.5g} rad/s; {grid} "
            "1e-4 rad/s"),
        Row(f"{prefix}regeneration_spectrum.max_refined_grid", "", "< 1", fine, _below_one(fine),
            f"the same on the grid refined to 1e-5 rad/s near the peak: at {omega_fine:.5g} "
            f"rad/s, {fine - coarse:+.2g} from the 1e-4 rad/s grid"),
    ]


def design_rows(params: dict, set_name: str | None = None) -> list[Row]:
    """Rows rc.* and lq.* (or rc.<set>.* and lq.<set>.*) for one plant parameter set.

    params: plant parameter dict (see ``two_mass``); set_name: short id of the set (no spaces
    or dots), None for the nominal set.
    """
    if set_name is not None and (not isinstance(set_name, str) or not set_name
                                 or any(c in set_name for c in " .\t\n")):
        raise ValueError(f"set_name={set_name!r}: must be None or a non-empty id without "
                         "spaces or dots")
    rc = "rc." if set_name is None else f"rc.{set_name}."
    lqp = "lq." if set_name is None else f"lq.{set_name}."
    G = discrete_plant(params, DT)
    c1, q, c2 = repetitive.C1, repetitive.Q_FILTER, repetitive.C2
    with_c2 = repetitive.stability_theorem(G, c1, q, c2)
    peak_c2_0, omega_c2_0 = repetitive.regeneration_spectrum_max(G, c1, q, 0.0)
    poles = repetitive.c1_loop_poles(G, c1)
    slowest = poles[np.argmax(np.abs(poles))]

    rows = [
        Row(f"{rc}regeneration_spectrum.max", "", "< 1", with_c2.regeneration_max,
            _below_one(with_c2.regeneration_max),
            f"max over [0, pi/T] of |q - (C2 + q) G / (1 + C1 G)|, C2 = 1000, "
            f"at {with_c2.omega_at_max:.4g} rad/s"),
        Row(f"{rc}regeneration_spectrum.max_c2_0", "", "< 1", peak_c2_0, _below_one(peak_c2_0),
            f"design step 2 of the paper (C2 = 0), at {omega_c2_0:.4g} rad/s"),
        Row(f"{rc}closed_loop.max_pole_magnitude", "", "< 1", with_c2.max_pole_magnitude,
            "holds: inside the unit circle" if with_c2.max_pole_magnitude < 1
            else "differs: outside the unit circle",
            f"roots of 1 + C1 G = 0; largest at angle {abs(np.angle(slowest)) / DT:.4g} rad/s, "
            f"damping {-math.log(abs(slowest)) / DT:.3g} 1/s"),
        Row(f"{rc}stability_theorem", "", "stable",
            "stable" if with_c2.holds else "not proven",
            "as paper (the sufficient condition holds)" if with_c2.holds
            else "differs (theorem inconclusive)",
            "sufficient condition: roots of 1 + C1 G inside and regeneration spectrum < 1"),
    ]
    charpoly = characteristic_polynomial(G)
    # a4 = det(Phi_p) = exp(trace(A) T) is 1 for every undamped plant: not compared
    for i in range(1, 4):
        # the printed matrix holds 4 decimals: its coefficients carry no more
        ours, paper = float(charpoly[i]), round(float(PRINTED_CHARPOLY[i]), 4)
        rows.append(Row(f"{rc}plant.charpoly.a{i}", "", paper, ours,
                        "matches (to the printed digits)" if abs(ours - paper) <= 0.5e-4 + 1e-12
                        else "paper inconsistent with these parameters (beyond the printed "
                             "digits, +/- 0.5e-4)",
                        f"coefficient of z^{4 - i} in det(zI - Phi_p), ZOH at T = 1 ms "
                        "(eq. 22 is a companion form; a4 = det Phi_p = exp(trace(A) T) = 1 for "
                        "any undamped plant, so it is not compared)"))
    rows.append(_frequency_sum_row(rc, params))

    input_gain = params["M"] / params["m1"]
    rows += _lq_rows(lqp, "continuous lqr", continuous_plant(params), input_gain)
    rows += _lq_rows(f"{lqp}dlqr.", "discrete dlqr at T = 1 ms", G, input_gain)
    printed_dc = lq.PRINTED_NBAR * float(np.real(
        ct.dcgain(lq.closed_loop(continuous_plant(params), lq.PRINTED_K))))
    rows.append(Row(f"{lqp}printed_design.dc_gain", "", None, printed_dc,
                    "unit DC gain" if abs(printed_dc - 1) < 1e-3 else "not unit DC gain",
                    "DC gain r -> x1 of the printed K and Nbar on this plant"))
    return rows



def lowpass_rows() -> list[Row]:
    """Eq. 25's low-pass against the cutoff the text states for it (it does not depend on the
    plant: one set of rows)."""
    q = repetitive.Q_FILTER
    cutoff = repetitive.lowpass_cutoff(q)
    pole_frequency = repetitive.lowpass_pole_frequency(q)
    dt_for_printed = pole_frequency * DT / repetitive.PRINTED_Q_CUTOFF
    printed_pole = -float(np.real(q.den[0][0][1]))
    needed_pole = repetitive.lowpass_pole_for_cutoff(repetitive.PRINTED_Q_CUTOFF, DT)
    dc_gain = float(np.real(ct.dcgain(q)))
    return [
        Row("rc.q.cutoff", "rad/s", repetitive.PRINTED_Q_CUTOFF, cutoff,
            f"paper inconsistent with its q ({cutoff / repetitive.PRINTED_Q_CUTOFF:.3g}x the "
            "stated cutoff)",
            f"-3 dB frequency of eq. 25 at T = 1 ms; 3.14 rad/s needs "
            f"T = {1e3 * dt_for_printed:.3g} ms"),
        Row("rc.q.pole_frequency", "rad/s", repetitive.PRINTED_Q_CUTOFF, pole_frequency,
            f"paper inconsistent with its q ({pole_frequency / repetitive.PRINTED_Q_CUTOFF:.3g}x "
            "the stated cutoff)", "-ln(0.9844) / T at T = 1 ms"),
        Row("rc.q.pole_for_printed_cutoff", "", printed_pole, needed_pole,
            "paper inconsistent: the stated 3.14 rad/s cutoff needs another pole",
            f"the pole p of (1 - p) z^-1 / (1 - p z^-1) with its -3 dB point at 3.14 rad/s and "
            f"T = 1 ms (numerator {1 - needed_pole:.4g}); eq. 25 prints the pole "
            f"{printed_pole:g}, whose cutoff is {cutoff:.4g} rad/s (row rc.q.cutoff)"),
        Row("rc.q.dc_gain", "", None, dc_gain, f"{100 * (dc_gain - 1):+.2g} % from 1",
            "q(z = 1) = 0.01559 / (1 - 0.9844): section 3 asks q close to 1 at low frequency "
            "(ideally 1); 1 - 0.9844 = 0.0156 would give exactly 1"),
    ]


# --- what the text says against itself ------------------------------------------------------

#: Section 4: "200 W motor, torque-controlled driver; input +/-5 V, maximum torque 6.5 [Kg/cm];
#: the proportional constant between driver voltage and output torque is 5.59" (the unit
#: "Kg/cm" read as kgf cm, a torque).
MOTOR_MAX_TORQUE_KGF_CM = 6.5
DRIVER_RANGE_V = 5.0
KGF_CM_IN_N_M = 9.80665e-2
PERIOD_S = 2.0  # L of eq. 27


def eq27(t, period: float = PERIOD_S):
    """Eq. 27 read with t = k T in seconds, w = 2 pi / L: the signal every experiment uses (m)."""
    w = 2 * math.pi / period
    return np.sin(w * t) + 0.4 * (np.sin(2 * w * t) + np.cos(2 * w * t))


def fig6_caption_reference(t, period: float = PERIOD_S):
    """The reference as Fig. 6's caption prints it, sin(wk) + 0.4{sin(2wk)} + cos(2wk) (m)."""
    w = 2 * math.pi / period
    return np.sin(w * t) + 0.4 * np.sin(2 * w * t) + np.cos(2 * w * t)


def paper_text_rows() -> list[Row]:
    """Rows where the paper's captions, equations and hardware paragraph disagree."""
    t = np.arange(int(round(PERIOD_S / DT))) * DT
    caption_gap = float(np.max(np.abs(fig6_caption_reference(t) - eq27(t))))
    # eq. 27 as printed: k the sample index, w = 2 pi / L with L = 2: w k = pi k
    k = np.arange(int(round(PERIOD_S / DT)))
    as_printed = eq27(k)
    torque_n_m = MOTOR_MAX_TORQUE_KGF_CM * KGF_CM_IN_N_M
    torque_constant = torque_n_m / DRIVER_RANGE_V
    force_at_limit = TABLE1_M * DRIVER_RANGE_V
    radius_mm = 1e3 * torque_n_m / force_at_limit
    c1_direct = float(ct.ss(repetitive.C1).D[0, 0])
    return [
        Row("rc.reference.fig6_caption", "m", "sin wk + 0.4{sin 2wk} + cos 2wk", caption_gap,
            "paper inconsistent: Fig. 6's caption is not eq. 27",
            "largest |caption - eq. 27| over a period: the caption closes the 0.4{...} bracket "
            "before cos 2wk, so its cos term has weight 1, not 0.4; Figs. 4, 5 and the text "
            "use eq. 27, and so do all our runs (LQ included)", status="paper_inconsistent"),
        Row("rc.reference.eq27_as_printed", "m", "r(k) = sin wk + 0.4{sin 2wk + cos 2wk}, "
            "w = 2 pi/L, L = 2", f"constant {float(np.mean(as_printed)):.3g} "
            f"(spread {float(np.ptp(as_printed)):.1g})",
            "paper inconsistent: as printed the reference is constant",
            "with k the sample index, w k = pi k, so sin terms vanish and cos 2wk = 1 at every "
            "sample; the figures show a 2 s periodic signal, so every experiment reads w k as "
            "w t with t = k T (w = pi rad/s)", status="paper_inconsistent"),
        Row("rc.plant.eq21_B", "", "[0, M, M/m1, 0, 0]", "[0, M/m1, 0, 0]",
            "paper inconsistent: eq. 21's B has five rows for four states",
            "eq. 17 (m1 x1'' = ... + F) with F = M v fixes B = [0, M/m1, 0, 0]^T for the states "
            "of eq. 20; every model here uses that", status="paper_inconsistent"),
        Row("rc.controller.c1_direct_term", "V/m", "0 (eq. 12: T(k) = C_1 x_1(k))",
            c1_direct, "paper inconsistent: eq. 24's C1 has a direct term, eq. 12's has none",
            f"the direct feedthrough D of eq. 24, C1 = 75637.5 - 75000 z^-1, as a state-space "
            f"system; eq. 12 writes C1 strictly proper (its output T(k) is its state alone). "
            f"The loop runs eq. 24, so its first sample is u(0) = {c1_direct:g} V/m x r(0) = "
            f"{c1_direct * float(eq27(0.0)):.5g} V (row rc.peak_voltage); a strictly proper C1 "
            "would answer e(0) one sample later", status="paper_inconsistent"),
        Row("rc.motor.torque_constant", "N m/V", 5.59, torque_constant,
            "paper inconsistent: 5.59 is not the torque per volt",
            f"the text calls 5.59 the constant between driver voltage and torque, whose maximum "
            f"is 6.5 'Kg/cm' (kgf cm, {torque_n_m:.4g} N m) at 5 V: {torque_constant:.4g} N m/V "
            f"(1.3 kgf cm/V); Table 1 uses 5.59 as a force per volt, M in F = M v",
            status="paper_inconsistent"),
        Row("rc.motor.pinion_radius_for_M", "mm", None, radius_mm, "no paper value",
            f"the pinion radius that makes both true: 6.5 kgf cm / (M x 5 V = {force_at_limit:.4g}"
            " N); the paper gives no pinion radius"),
    ]
