"""The pendulum's rate fit (docs/model.md §15.10): biophysical-dm rates fitted to a Hill F-v and a short-range
stiffness ratio, with scipy (single shooting + least squares) instead of the tutorial's collocation.

Fibre without tendon (crossbridge B.7 no-tendon limit, L' = (k_S v - F'_iso)/(k_S + Q0)), act = 1, N_overlap = 1,
Ca = 1, a prescribed velocity schedule (21 segments, L0/s). Targets: the De Groote 2016 F-v with vmax = 5 L0/s at
the end of each of the first 16 segments (the first isometric end counted twice), model force Fscale (Q0 + Q1);
and the ratio of the force rates at the onsets of the last and of the first +2.5 L0/s stretch, 0.63935 (Horslen
data at a 0.1 s recovery time). Cost 10 sum (F - F_t)^2 + 100 (ratio_t - ratio)^2.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from ..fibre import kernels as K
from ..fibre.ce import MUSCLE_RHS_SIG
from ..model import (
    biophysical as B,
    numba_cache,  # noqa: F401  (before any cached @njit; docs/model.md §8)
)

START = {"f": 586.7, "k11": 16.93, "k12": 2.0, "k21": 291.9, "k22": 0.1357, "JF": 70.81, "Fscale": 2.0}
FREE_DEFAULT = ("f", "k11", "k21", "k22")
BOUNDS = {"f": (1.0, 2000.0), "k11": (1.0, 2000.0), "k21": (1.0, 2000.0), "k22": (0.0, 5.0), "JF": (1.0, 2000.0)}
FV_D = (-0.3183, -8.1492, -0.3741, 0.8856)
FV_VMAX = 5.0
SRS_TARGET = 0.63935
VELOCITIES = (0, -1, 0, 1, 0, -2, 0, 2, 0, -3, 0, 3, 0, -4, 0, 4, 0, 2.5, -2.5, 0, 2.5)
KS = 100.0
NOUT = 2


@njit(MUSCLE_RHS_SIG, cache=True)
def rhs(t, y, l, v, drive, cp, dy, out):
    """No-tendon DM fibre: y = [Non, Q0, Q1, Q2, DRX] under velocity v (L0/s); returns Fscale (Q0 + Q1); out = F'."""
    g = cp[B.BP_GAMMA]
    non, q0, q1, q2, drx = y[0], y[1], y[2], y[3], y[4]
    dq0, dq1i, dq2i = B.dm_rates(non, q0, q1, q2, drx, cp[B.BP_F], cp[B.BP_W], cp[B.BP_K11], cp[B.BP_K12],
                                 cp[B.BP_K21], cp[B.BP_K22])
    ps = cp[B.BP_PS]
    fxb = q1 + ps * q0
    fdot_iso = dq1i + ps * dq0
    ld = (drive[2] * v * g - fdot_iso) / (drive[2] + q0)
    dy[0] = B.thin_rate(non, q0, 1.0, drive[1], cp[B.BP_KON], cp[B.BP_KOFF], cp[B.BP_KCOOP])
    dy[1] = dq0
    dy[2] = dq1i + ld * q0
    dy[3] = dq2i + 2.0 * ld * q1
    dy[4] = B.thick_rate(drx, q0, dq0, fxb, 1.0, cp[B.BP_J1], cp[B.BP_J2], cp[B.BP_JF], False)
    out[0] = dy[1] + dy[2]
    out[1] = fxb
    return cp[B.BP_FSCALE] * fxb


def schedule():
    """Breakpoints tb (s) and lengths lb (L0) of the velocity schedule, and the segment velocities."""
    v = np.array(VELOCITIES, float)
    dur = [0.12 / max(abs(x), 0.6) for x in v[:16]] + [0.3, 0.1, 0.1, 0.1, 0.1]
    tb = np.concatenate([[0.0], np.cumsum(dur)])
    lb = np.concatenate([[0.0], np.cumsum(v * np.array(dur))])
    return tb, lb, v


def target_force(v):
    """De Groote 2016 F-v (vmax 5 L0/s): d1 asinh(d2 v/5 + d3) + d4, v > 0 lengthening."""
    d1, d2, d3, d4 = FV_D
    return d1 * np.arcsinh(d2 * np.asarray(v) / FV_VMAX + d3) + d4


def simulate(bp: np.ndarray, ks: float = KS, rtol=1e-8, atol=1e-10):
    """Rows (t, l, v, force, F', F_XB) along the schedule from all-zero moments, DRX = 1/11 (after a 1 s hold)."""
    tb, lb, _ = schedule()
    tb = np.concatenate([[0.0], tb + 1.0])
    lb = np.concatenate([[0.0], lb])
    y0 = np.array([0.0, 0.0, 0.0, 0.0, 1.0 / 11.0])
    rec = np.zeros((400_000, K.RDIAG + NOUT))
    info = np.zeros(K.N_INFO)
    K.ros23(rhs, y0, tb, lb, np.array([1.0, 1.0, ks]), bp, NOUT, rtol, atol, 0.01, 20_000_000, rec, info)
    return rec[:int(info[K.I_ROWS])], tb, int(info[K.I_STATUS])


def residuals_of(bp: np.ndarray, ks: float = KS):
    """(FV residuals at the 17 sample points, SRS ratio): the fit's measures of a parameter vector."""
    rows, tb, status = simulate(bp, ks)
    t = rows[:, 0]
    _, _, v = schedule()
    ends = tb[2:18]
    f_end = np.array([rows[np.flatnonzero(np.abs(t - te) <= 1e-12)[0], 3] for te in ends])
    fv = np.concatenate([[f_end[0]], f_end]) - target_force(np.concatenate([[0.0], v[:16]]))

    def onset_rate(te):
        """F' at the first row of the segment starting at te (the later row at a breakpoint)."""
        return rows[np.flatnonzero(np.abs(t - te) <= 1e-12)[-1], K.RDIAG]
    ratio = onset_rate(tb[21]) / onset_rate(tb[18])
    return fv, ratio, status


def fit(free=FREE_DEFAULT, start=None, ks: float = KS):
    """Least-squares fit of the free parameters (log-scaled where bounded away from 0): dict of results."""
    from scipy.optimize import least_squares
    bp = B.load_params()
    for k, val in {**START, **(start or {})}.items():
        bp[B.PARAM_NAMES.index(k)] = val
    idx = [B.PARAM_NAMES.index(k) for k in free]
    x0 = np.array([bp[i] for i in idx])
    lo = np.array([BOUNDS[k][0] for k in free])
    hi = np.array([BOUNDS[k][1] for k in free])
    x0 = np.clip(x0, lo + 1e-9 * (hi - lo), hi - 1e-9 * (hi - lo))

    def res(x):
        p = bp.copy()
        p[idx] = x
        fv, ratio, _ = residuals_of(p, ks)
        return np.concatenate([math.sqrt(10.0) * fv, [10.0 * (SRS_TARGET - ratio)]])
    sol = least_squares(res, x0, bounds=(lo, hi), x_scale=np.maximum(np.abs(x0), 1e-2), xtol=1e-10, ftol=1e-12,
                        gtol=1e-10, max_nfev=400)
    p = bp.copy()
    p[idx] = sol.x
    fv, ratio, _ = residuals_of(p, ks)
    return {"free": list(free), **{k: float(p[B.PARAM_NAMES.index(k)]) for k in ("f", "k11", "k21", "k22", "JF")},
            "srs_ratio": float(ratio), "fv_sse": float(np.sum(fv ** 2)), "cost": float(2 * sol.cost),
            "nfev": int(sol.nfev), "status": int(sol.status)}
