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
from .two_mass import PRINTED_CHARPOLY, characteristic_polynomial, continuous_plant, discrete_plant

DT = repetitive.DT
K_MATCH_TOLERANCE = 1e-5  # relative; the printed gains carry 5-6 significant figures


def _below_one(value: float) -> str:
    return "holds (< 1)" if value < 1.0 else "fails (>= 1)"


def _gain_verdict(paper: float, ours: float) -> str:
    relative = abs(ours / paper - 1.0)
    if relative <= K_MATCH_TOLERANCE:
        return "matches"
    return f"paper inconsistent with these parameters ({100 * relative:.3g} % off)"


def _nbar_note(nbar: float, input_gain: float) -> str:
    scaled = nbar * input_gain
    if round(scaled, 2) == lq.PRINTED_NBAR:
        return (f"printed value = ours x M/m1 = {scaled:.2f}: a unit-DC-gain prefilter "
                f"computed for B2 = 1 instead of M/m1; on this plant it gives DC gain "
                f"{input_gain:.4g}")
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
            "inside unit circle" if with_c2.max_pole_magnitude < 1 else "outside unit circle",
            f"roots of 1 + C1 G = 0; largest at angle {abs(np.angle(slowest)) / DT:.4g} rad/s, "
            f"damping {-math.log(abs(slowest)) / DT:.3g} 1/s"),
        Row(f"{rc}stability_theorem", "", "stable",
            "stable" if with_c2.holds else "not proven",
            "matches" if with_c2.holds else "theorem inconclusive",
            "sufficient condition: roots of 1 + C1 G inside and regeneration spectrum < 1"),
    ]
    charpoly = characteristic_polynomial(G)
    for i in range(1, 5):
        ours, paper = float(charpoly[i]), float(PRINTED_CHARPOLY[i])
        rows.append(Row(f"{rc}plant.charpoly.a{i}", "", paper, ours,
                        "matches (4 decimals)" if abs(ours - paper) <= 0.5e-4 + 1e-12
                        else "paper inconsistent with these parameters",
                        f"coefficient of z^{4 - i} in det(zI - Phi_p), ZOH at T = 1 ms "
                        "(eq. 22 is a companion form)"))
    cutoff = repetitive.lowpass_cutoff(q)
    pole_frequency = repetitive.lowpass_pole_frequency(q)
    dt_for_printed = pole_frequency * DT / repetitive.PRINTED_Q_CUTOFF
    rows += [
        Row(f"{rc}q.cutoff", "rad/s", repetitive.PRINTED_Q_CUTOFF, cutoff,
            "paper inconsistent with its q",
            f"-3 dB frequency of eq. 25 at T = 1 ms; 3.14 rad/s needs "
            f"T = {1e3 * dt_for_printed:.3g} ms"),
        Row(f"{rc}q.pole_frequency", "rad/s", repetitive.PRINTED_Q_CUTOFF, pole_frequency,
            "paper inconsistent with its q", "-ln(0.9844) / T at T = 1 ms"),
    ]

    input_gain = params["M"] / params["m1"]
    rows += _lq_rows(lqp, "continuous lqr", continuous_plant(params), input_gain)
    rows += _lq_rows(f"{lqp}dlqr.", "discrete dlqr at T = 1 ms", G, input_gain)
    printed_dc = lq.PRINTED_NBAR * float(np.real(
        ct.dcgain(lq.closed_loop(continuous_plant(params), lq.PRINTED_K))))
    rows.append(Row(f"{lqp}printed_design.dc_gain", "", None, printed_dc,
                    "unit DC gain" if abs(printed_dc - 1) < 1e-3 else "not unit DC gain",
                    "DC gain r -> x1 of the printed K and Nbar on this plant"))
    return rows

