"""Which reading of Table 1 reproduces the printed Phi_p (eq. 22) and the printed LQ gain K?

With Table 1 as printed (k1 = k2 = 196, k3 = 784 N/m) neither follows: det(zI - Phi) has
a1 = -3.99943 (printed -3.9992) and the LQ gain is far from the printed one. ``search_readings``
scores a grid of named readings, each built from the printed numbers by one reinterpretation per
dimension:

- springs: as printed; the 784 N/m spring between the masses (k2 = 784, k1 = k3 = 196); the
  784 N/m spring at m1's wall (k1 = 784); 784 a misprint of 196 (all springs 196).
- masses: as printed; m2 = 2.34 (2.3449 cut to three digits); the masses swapped; the printed
  values taken as weights (kgf -> mass in kgf s^2/m, i.e. divided by g) or multiplied by g.
  m1 without the rack cannot be tried: the rack's mass is not given.
- force gain: B2 = M/m1 with M = 5.59 N/V (as printed); M not applied (1 N/V); M in kgf/V
  (times g); M in kgf cm/V turned into N m/V (times 0.0980665); the garbled eq. 21 read as
  B2 = M (M not divided by m1).
- sampling time of Phi_p and of a discrete design: 1 ms (as printed), 5 ms (the T at which q
  would have the stated 3.14 rad/s cutoff).
- LQ design: continuous ``control.lqr`` or discrete ``control.dlqr`` at that sampling time.
- state coordinates that Q and K refer to: [x1, v1, x2, v2] (eq. 20), [x1, x2, v1, v2],
  [x2, v2, x1, v1], or the companion coordinates of eq. 22 (reachable canonical form).

Scoring: the printed Phi_p is a companion form, so only its characteristic polynomial can be
compared; a reading reproduces it when every coefficient rounds to the printed 4 decimals. It
reproduces K when every gain is within 1e-5 relative of the printed one (the printed gains
carry 5-6 significant figures).

Result (``search_readings()[0]``): the reading "coupling spring 784 N/m, m2 = 2.34 kg, M = 5.59
N/V, continuous LQR in the eq. 20 states" reproduces both: charpoly [1, -3.99919, 5.99838,
-3.99919, 1] and K = [452.0231, 20.10756, -240.83934, 14.149038]: K1, K2 and K4 round to the
printed digits, K3 differs in its last printed digit (-240.8393 against -240.8398, 2e-6
relative); the largest relative deviation is K1's 6.8e-6. With m2 = 2.3449 the same spring
reading reproduces Phi_p but K only to 0.25 %. The printed Phi_p fixes only the sum of the
squared natural frequencies (the 4-decimal rounding hides their product), so it cannot tell
m2 = 2.34 from 2.3449; the printed K can. No reading reproduces the printed prefilter 721.03:
Table 1 and the matching reading share the plant's static gain and so (see ``lq``) the
prefilter, Nbar = 322.46 V/m, and 721.03 = 322.46 x M/m1.
"""
from __future__ import annotations

import functools
import itertools
from dataclasses import dataclass

import control as ct
import numpy as np

from .lq import PAPER_Q, PAPER_R, PRINTED_K, lq_gain, prefilter_gain
from .two_mass import PRINTED_CHARPOLY, TABLE1, characteristic_polynomial, continuous_plant

STANDARD_GRAVITY = 9.80665  # m/s^2
KGF_CM_TO_N_M = STANDARD_GRAVITY / 100.0

SPRING_READINGS = {
    "springs_as_printed": {"k1": 196.0, "k2": 196.0, "k3": 784.0},
    "coupling_spring_784": {"k1": 196.0, "k2": 784.0, "k3": 196.0},
    "m1_wall_spring_784": {"k1": 784.0, "k2": 196.0, "k3": 196.0},
    "all_springs_196": {"k1": 196.0, "k2": 196.0, "k3": 196.0},
}
MASS_READINGS = {
    "masses_as_printed": {"m1": 2.5, "m2": 2.3449},
    "m2_2p34": {"m1": 2.5, "m2": 2.34},
    "masses_swapped": {"m1": 2.3449, "m2": 2.5},
    "masses_kgf_over_g": {"m1": 2.5 / STANDARD_GRAVITY, "m2": 2.3449 / STANDARD_GRAVITY},
    "masses_times_g": {"m1": 2.5 * STANDARD_GRAVITY, "m2": 2.3449 * STANDARD_GRAVITY},
}
#: Each force reading gives M (N/V) as a function of m1, since B2 = M / m1.
FORCE_READINGS = {
    "force_M": lambda m1: 5.59,
    "force_M_not_applied": lambda m1: 1.0,
    "force_M_kgf_to_N": lambda m1: 5.59 * STANDARD_GRAVITY,
    "force_M_kgfcm_to_Nm": lambda m1: 5.59 * KGF_CM_TO_N_M,
    "force_B2_equals_M": lambda m1: 5.59 * m1,
}
SAMPLING_READINGS = {"T_1ms": 1e-3, "T_5ms": 5e-3}
DESIGN_READINGS = ("continuous_lqr", "discrete_dlqr")
#: State orders as index lists into [x1, v1, x2, v2]; "companion_eq22" is the reachable
#: canonical form (the coordinates of eq. 22).
COORDINATE_READINGS = {
    "states_x1_v1_x2_v2": [0, 1, 2, 3],
    "states_x1_x2_v1_v2": [0, 2, 1, 3],
    "states_x2_v2_x1_v1": [2, 3, 0, 1],
    "companion_eq22": None,
}
#: One unit of the last printed digit of each printed gain.
PRINTED_K_LAST_DIGIT = np.array([1e-2, 1e-4, 1e-4, 1e-3])
K_RELATIVE_TOLERANCE = 1e-5
CHARPOLY_LAST_DIGIT = 1e-4


@dataclass(frozen=True)
class ReadingScore:
    """How well one reading reproduces the printed numbers.

    name: "springs/masses/force/sampling/design/coordinates" (option names above).
    params: the plant parameter dict of the reading; dt: sampling time (s).
    charpoly: det(zI - Phi) at dt, leading 1; charpoly_digits: max deviation from the printed
    coefficients in units of their last printed digit (<= 0.5 means it rounds to the print).
    K: the LQ gain in the reading's coordinates; K_relative_error: max |K_i / K_printed_i - 1|;
    K_digits: max deviation in units of each printed gain's last digit.
    nbar: unit-DC-gain prefilter for u = Nbar r - K x; nbar_times_b2: Nbar times B2 = M / m1.
    """

    name: str
    params: dict
    dt: float
    design: str
    coordinates: str
    charpoly: tuple
    charpoly_digits: float
    K: tuple
    K_relative_error: float
    K_digits: float
    nbar: float
    nbar_times_b2: float

    @property
    def reproduces_phi(self) -> bool:
        return self.charpoly_digits <= 0.5 + 1e-9

    @property
    def reproduces_k(self) -> bool:
        return self.K_relative_error <= K_RELATIVE_TOLERANCE

    @property
    def reproduces_both(self) -> bool:
        return self.reproduces_phi and self.reproduces_k


def _in_coordinates(sys: ct.StateSpace, coordinates: str) -> ct.StateSpace:
    order = COORDINATE_READINGS[coordinates]
    if order is None:
        return ct.canonical_form(sys, "reachable")[0]
    P = np.eye(4)[order]
    return ct.ss(P @ sys.A @ P.T, P @ sys.B, sys.C @ P.T, sys.D, sys.dt)


@functools.lru_cache(maxsize=None)
def _sampled_charpoly(params_items: tuple, dt: float) -> tuple:
    return tuple(float(a) for a in characteristic_polynomial(
        ct.c2d(continuous_plant(dict(params_items)), dt, method="zoh")))


@functools.lru_cache(maxsize=None)
def _lq_design(params_items: tuple, dt: float | None, coordinates: str) -> tuple:
    """(K as a tuple, Nbar); dt None for the continuous design. Cached: the search repeats
    each continuous design for every sampling reading."""
    plant = continuous_plant(dict(params_items))
    if dt is not None:
        plant = ct.c2d(plant, dt, method="zoh")
    plant = _in_coordinates(plant, coordinates)
    K = lq_gain(plant, PAPER_Q, PAPER_R)[0]
    return tuple(float(g) for g in np.ravel(K)), prefilter_gain(plant, K)


def score_reading(name: str, params: dict, dt: float, design: str,
                  coordinates: str) -> ReadingScore:
    """Score one reading: its Phi_p characteristic polynomial and LQ gain against the print."""
    if design not in DESIGN_READINGS:
        raise ValueError(f"design={design!r}: must be one of {DESIGN_READINGS}")
    if coordinates not in COORDINATE_READINGS:
        raise ValueError(f"coordinates={coordinates!r}: must be one of {list(COORDINATE_READINGS)}")
    continuous_plant(params)  # validates before the cached calls
    key = tuple(sorted(params.items()))
    charpoly = _sampled_charpoly(key, dt)
    K, nbar = _lq_design(key, None if design == "continuous_lqr" else dt, coordinates)
    k = np.array(K)
    return ReadingScore(
        name=name, params=dict(params), dt=dt, design=design, coordinates=coordinates,
        charpoly=charpoly,
        charpoly_digits=float(np.max(np.abs(np.array(charpoly) - PRINTED_CHARPOLY))
                              / CHARPOLY_LAST_DIGIT),
        K=K, K_relative_error=float(np.max(np.abs(k / PRINTED_K - 1.0))),
        K_digits=float(np.max(np.abs(k - PRINTED_K) / PRINTED_K_LAST_DIGIT)),
        nbar=nbar, nbar_times_b2=nbar * params["M"] / params["m1"])


@functools.lru_cache(maxsize=1)
def search_readings() -> tuple[ReadingScore, ...]:
    """Score every combination of the readings above, best first.

    Order: readings reproducing both printed quantities first, then by K relative error,
    then by the Phi_p deviation. 4 x 5 x 5 x 2 x 2 x 4 = 1600 readings, about 1.5 s.
    """
    scores = []
    for (s_name, springs), (m_name, masses), (f_name, force), (t_name, dt), design, coords in \
            itertools.product(SPRING_READINGS.items(), MASS_READINGS.items(),
                              FORCE_READINGS.items(), SAMPLING_READINGS.items(),
                              DESIGN_READINGS, COORDINATE_READINGS):
        params = {**TABLE1, **springs, **masses, "M": force(masses["m1"])}
        name = "/".join([s_name, m_name, f_name, t_name, design, coords])
        scores.append(score_reading(name, params, dt, design, coords))
    return tuple(sorted(scores, key=lambda s: (not s.reproduces_both, s.K_relative_error,
                                               s.charpoly_digits)))


def reading_params(springs: str, masses: str, force: str) -> dict:
    """The plant parameter dict of one named spring, mass and force reading."""
    for value, options, label in ((springs, SPRING_READINGS, "springs"),
                                  (masses, MASS_READINGS, "masses"),
                                  (force, FORCE_READINGS, "force")):
        if value not in options:
            raise ValueError(f"{label}={value!r}: must be one of {list(options)}")
    mass = MASS_READINGS[masses]
    return {**TABLE1, **SPRING_READINGS[springs], **mass, "M": FORCE_READINGS[force](mass["m1"])}


#: Named plant parameter sets:
#: - "table1": Table 1 as printed (k1 = k2 = 196, k3 = 784 N/m, m2 = 2.3449 kg).
#: - "coupling_spring_784": the 784 N/m spring between the masses (k2 = 784, k1 = k3 = 196),
#:   masses as printed; reproduces the printed Phi_p (eq. 22) but K only to 0.25 %.
#: - "coupling_spring_784_m2_2p34": the same with m2 = 2.34 kg; with a continuous LQR this
#:   reproduces both the printed Phi_p and the printed K: the parameters the paper's numbers
#:   were most likely computed from.
READINGS = {
    "table1": dict(TABLE1),
    "coupling_spring_784": reading_params("coupling_spring_784", "masses_as_printed", "force_M"),
    "coupling_spring_784_m2_2p34": reading_params("coupling_spring_784", "m2_2p34", "force_M"),
}
