"""The tutorial's conceptual one-muscle pendulum (kneeTest; docs/model.md §15.10), with the fibre task's biophysical-dm.

Dimensionless one-link pendulum (theta = pi/2 horizontal, 0 hanging): theta'' = -9.81 * 3.5 sin theta - 0.8 theta'
+ 150 F, F the Part-1 fibre force (F0) of jumpopt.fibre.ce.dm_rhs, MTU length lmtc = -40 - 10 (theta - pi/2) h
(an extensor lengthening as the leg drops). t in [0, 1] s before the release: hold at pi/2, or the pre-movement
theta = pi/2 + (pi/4)(cos 2 pi t - 1) (one drop and return); then the free swing. The muscle integrates throughout.
The tutorial runs the full distribution; this uses the DM closure (a choice, see §15.10).
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from ..fibre import kernels as K
from ..fibre.ce import DM_OUT, MUSCLE_RHS_SIG, dm_rhs
from ..model import (
    biophysical as B,
    numba_cache,  # noqa: F401  (before any cached @njit; docs/model.md §8)
)

GRAV, DAMP, GAIN, ARM, L_START = 9.81 * 3.5, 0.8, 150.0, 10.0, -40.0
SCALE = {"JF": 2.0, "k11": 0.15, "k12": 0.3, "k21": 0.22, "k22": 0.3}   # multipliers of the Part-1 set
NOUT = len(DM_OUT) + 2


@njit(MUSCLE_RHS_SIG, cache=True)
def rhs(t, y, l, v, drive, cp, dy, out):
    """theta, theta' and the fibre's DM states; drive = [act, Ca, mode] (0 free, 1 hold, 2 pre-movement)."""
    mode = int(drive[2])
    if mode == 0:
        th, om = y[0], y[1]
    elif mode == 1:
        th, om = 0.5 * math.pi, 0.0
    else:
        th = 0.5 * math.pi + 0.25 * math.pi * (math.cos(2.0 * math.pi * t) - 1.0)
        om = -0.5 * math.pi * math.pi * math.sin(2.0 * math.pi * t)
    g = cp[B.BP_GAMMA]
    lmtc = L_START - ARM * (th - 0.5 * math.pi)
    force = dm_rhs(t, y[2:], lmtc / g, -ARM * om / g, drive, cp, dy[2:], out[:len(DM_OUT)])
    if mode == 0:
        dy[0] = om
        dy[1] = -GRAV * math.sin(th) - DAMP * om + GAIN * force
    elif mode == 1:
        dy[0] = 0.0
        dy[1] = 0.0
    else:
        dy[0] = om
        dy[1] = -math.pi ** 3 * math.cos(2.0 * math.pi * t)
    out[len(DM_OUT)] = om
    out[len(DM_OUT) + 1] = force
    return th


def params() -> np.ndarray:
    """The Part-1 parameter set with kneeTest's multipliers, plus the non-conserving flag (fibre cp layout)."""
    bp = B.load_params()
    for name, factor in SCALE.items():
        bp[B.PARAM_NAMES.index(name)] *= factor
    return np.concatenate([bp, [0.0]])


def run(premovement: bool, pca: float = 6.8, free_time: float = 10.0, rtol=1e-8, atol=1e-10, max_step=0.01):
    """(t, plotted angle theta 180/pi - 90 in deg, force) of the free swing after the 1 s hold or pre-movement."""
    cp = params()
    y = np.zeros(8)
    y[0] = 0.5 * math.pi
    y[2 + 4] = 1.0 / 11.0                      # DRX
    y[2 + 5] = L_START                         # L = lmtc at the start
    drive = np.array([1.0, B.calcium(pca), 2.0 if premovement else 1.0])
    rows = []
    for phase, duration in ((drive[2], 1.0), (0.0, free_time)):
        drive[2] = phase
        rec = np.zeros((int(20 * duration / max_step) + 20000, K.RDIAG + NOUT))
        info = np.zeros(K.N_INFO)
        y = K.ros23(rhs, y, np.array([0.0, duration]), np.zeros(2), drive, cp, NOUT, rtol, atol, max_step,
                    10_000_000, rec, info)
        if phase != 0.0:
            y[0], y[1] = 0.5 * math.pi, 0.0
        rows.append(rec[:int(info[K.I_ROWS])])
    free = rows[1]
    return free[:, 0], free[:, 3] * 180.0 / math.pi - 90.0, free[:, K.RDIAG + NOUT - 1]
