"""The LQ state-feedback comparison design of paper 000 (section 4, Fig. 6).

Control law u = Nbar r - K x on the two-mass plant (x = [x1, v1, x2, v2], u in V), with
Q = diag[2000, 0, 0, 10] and R = 0.02. The paper prints K and Nbar but not whether the design
was continuous or discrete; ``lq_gain`` does either, from the system's time base.

For the continuous design the return-difference identity of LQR at s = 0 gives the prefilter in
closed form, Nbar = sqrt(1 / G0^2 + Q11 / R) with G0 the static gain x1/u of the plant (m/V),
because Q weights only x1 among the states that are non-zero at rest. Nbar therefore depends on
the plant only through G0 = M (k2 + k3) / (k1 k2 + k1 k3 + k2 k3): it is the same (322.46 V/m)
for Table 1 and for every reading that only moves the 784 N/m spring or changes m2.
"""
from __future__ import annotations

import control as ct
import numpy as np

#: State weight of the text (on x1 and v2).
PAPER_Q = np.diag([2000.0, 0.0, 0.0, 10.0])
#: Input weight of the text.
PAPER_R = 0.02
#: The printed gain, for states [x1, v1, x2, v2] (V/m, V s/m, V/m, V s/m).
PRINTED_K = np.array([452.02, 20.1076, -240.8398, 14.149])
#: The printed prefilter gain (V/m).
PRINTED_NBAR = 721.03


def lq_gain(sys: ct.StateSpace, Q=PAPER_Q, R=PAPER_R):
    """Optimal state feedback u = -K x for the plant ``sys``.

    Continuous sys: ``control.lqr`` (cost integral of x'Qx + u'Ru); discrete sys:
    ``control.dlqr`` (cost sum over samples). Returns (K of shape (1, n), Riccati solution S
    of shape (n, n), closed-loop eigenvalues E).
    """
    if not isinstance(sys, ct.StateSpace):
        raise ValueError("sys: must be a StateSpace plant (the LQ gain needs its states)")
    Q = np.atleast_2d(np.asarray(Q, dtype=float))
    if Q.shape != (sys.nstates, sys.nstates):
        raise ValueError(f"Q: must be {sys.nstates}x{sys.nstates}, got {Q.shape}")
    if np.ndim(R) == 0 and not float(R) > 0:
        raise ValueError(f"R={R!r}: the input weight must be > 0")
    if ct.isdtime(sys, strict=True):
        return ct.dlqr(sys, Q, R)
    return ct.lqr(sys, Q, R)


def closed_loop(sys: ct.StateSpace, K) -> ct.StateSpace:
    """The plant under u = v - K x, from the new input v to the plant's outputs."""
    K = np.atleast_2d(np.asarray(K, dtype=float))
    if K.shape != (sys.ninputs, sys.nstates):
        raise ValueError(f"K: must have shape {(sys.ninputs, sys.nstates)}, got {K.shape}")
    return ct.ss(sys.A - sys.B @ K, sys.B, sys.C - sys.D @ K, sys.D, sys.dt)


def prefilter_gain(sys: ct.StateSpace, K) -> float:
    """Nbar making the DC gain from r to the output (x1) exactly 1 under u = Nbar r - K x.

    Works for continuous and discrete sys (DC at s = 0 or z = 1). Units: V per m of reference.
    """
    dc = float(np.real(ct.dcgain(closed_loop(sys, K))))
    if not np.isfinite(dc) or dc == 0.0:
        raise ValueError(f"K: the closed loop has DC gain {dc}, no prefilter can make it 1")
    return 1.0 / dc
