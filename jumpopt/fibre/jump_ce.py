"""The jump's CE models (hill, huxley, huxley-fast, huxley-dm) in the fibre task, through their per-muscle functions.

Each jump CE module provides `muscle_lcerel`, `muscle_rhs` (and `muscle_advance` for an exact between-step
update); the jump kernel composes them for six muscles with the skeleton, and this module composes them for one
muscle under a prescribed MTC length (docs/model.md §10, §13.7). The muscle keeps its jump parameters (docs/model.md
§4) with its SEE stiffness times `stiff_tendon`; the drive is its active state q. Packed parameter vector `fcp`:
a header, the 6-row muscle matrix mp, the variant switches ip, then the CE's own cp.
"""
from __future__ import annotations

import math
from pathlib import Path
from types import SimpleNamespace

import numpy as np
from numba import njit

from .. import memory
from ..model import (
    numba_cache,  # noqa: F401  (before any cached @njit; docs/model.md §8)
    params as P,
)
from ..model.hill import force_length
from ..model.tendon import spring_force
from ..simulate import ce_hill, ce_huxley, ce_huxley_dm, ce_huxley_fast
from ..simulate.layout import N_SHARED, NM, NW, W_FCE, W_LCEREL, W_VCEREL, Y_CE
from . import kernels as K
from .ce import MUSCLE_RHS_SIG

FH_M, FH_LREF, FH_LOPT, FH_FMAX = range(4)
FH = 4
OUT = ("lcerel", "vcerel", "fce")


@njit(cache=True)
def unpack(fcp):
    """(m, mp, ip, cp) from the packed fibre parameter vector."""
    a = FH
    b = a + NM * P.NMP
    mp = fcp[a:b].copy().reshape((NM, P.NMP))
    ip = np.empty(P.NIP, dtype=np.int64)
    for i in range(P.NIP):
        ip[i] = int(fcp[b + i])
    return int(fcp[FH_M]), mp, ip, fcp[b + P.NIP:]          # a view: the rhs only reads cp (huxley-dm: 6.9 MB)


@njit(cache=True)
def _out(w, m, fmax, out):
    """lcerel, vcerel, F_CE/Fmax of muscle m from w."""
    out[0] = w[W_LCEREL + m]
    out[1] = w[W_VCEREL + m]
    out[2] = w[W_FCE + m] / fmax


@njit(MUSCLE_RHS_SIG, cache=True)
def hill_rhs(t, y, l, v, drive, fcp, dy, out):
    """Hill: one muscle (state lcerel) under MTC length l (L0), velocity v (L0/s), active state drive[0]."""
    m, mp, ip, cp = unpack(fcp)
    lopt = fcp[FH_LOPT]
    yb = np.zeros(N_SHARED + NM)
    yb[Y_CE + m] = y[0]
    db = np.zeros(N_SHARED + NM)
    w = np.zeros(NW)
    fse = ce_hill.muscle_rhs(m, t, yb, np.zeros(0), fcp[FH_LREF] + l * lopt, v * lopt, drive[0], mp, cp, ip, db, w)
    dy[0] = db[Y_CE + m]
    _out(w, m, fcp[FH_FMAX], out)
    return fse / fcp[FH_FMAX]


@njit(MUSCLE_RHS_SIG, cache=True)
def dm_rhs(t, y, l, v, drive, fcp, dy, out):
    """huxley-dm: one muscle (its 5-state block at offset N_SHARED) under the prescribed MTC length."""
    m, mp, ip, cp = unpack(fcp)
    lopt = fcp[FH_LOPT]
    yb = np.zeros(N_SHARED + y.size)
    yb[N_SHARED:] = y
    db = np.zeros(N_SHARED + y.size)
    w = np.zeros(NW)
    fse = ce_huxley_dm.muscle_rhs(m, t, yb, np.zeros(0), fcp[FH_LREF] + l * lopt, v * lopt, drive[0], mp, cp, ip,
                                  db, w)
    dy[:] = db[N_SHARED:]
    _out(w, m, fcp[FH_FMAX], out)
    return fse / fcp[FH_FMAX]


@njit(cache=True)
def fast_run(tb, lb, q, fcp, z0, h_max, rec, info):
    """huxley-fast: exact between-step updates (muscle_advance) at steps <= h_max along the path; rows every step."""
    m, mp, ip, cp = unpack(fcp)
    lopt, lref, fmax = fcp[FH_LOPT], fcp[FH_LREF], fcp[FH_FMAX]
    z = z0.copy()
    zn = z0.copy()
    dummy = np.zeros(N_SHARED)
    w = np.zeros(NW)
    out = np.zeros(3)
    row = 0
    steps = 0
    status = 0
    for seg in range(tb.size - 1):
        ta, tz = tb[seg], tb[seg + 1]
        v = (lb[seg + 1] - lb[seg]) / (tz - ta) if tz > ta else 0.0
        n = max(1, int(math.ceil((tz - ta) / h_max - 1e-9)))
        h = (tz - ta) / n
        for i in range(n + 1):
            t = ta + i * h
            lm = lref + (lb[seg] + v * (t - ta)) * lopt
            z[0] = t
            fse = ce_huxley_fast.muscle_rhs(m, t, dummy, z, lm, v * lopt, q, mp, cp, ip, dummy, w)
            if row >= rec.shape[0]:
                status = K.ST_REC_FULL
                break
            _out(w, m, fmax, out)
            K.put_row(rec, row, t, (lm - lref) / lopt, v, fse / fmax, out)
            row += 1
            if i == n:
                break
            zn[0] = t + h
            st = ce_huxley_fast.muscle_advance(m, t, t + h, z, zn, lm + h * v * lopt, q, mp, cp, ip)
            if st != 0:
                status = K.ST_GRID_EXHAUSTED
                break
            z, zn = zn, z
            steps += 1
        if status != 0:
            break
    info[K.I_STATUS], info[K.I_STEPS], info[K.I_ROWS] = status, steps, row


@njit(cache=True)
def huxley_run(tb, lb, q, fcp, y0, z0, dt, rec_every, rec, info):
    """huxley (reference): Heun on its bins and lce with the pruning update after each step (docs/model.md §11.1)."""
    m, mp, ip, cp = unpack(fcp)
    lopt, lref, fmax = fcp[FH_LOPT], fcp[FH_LREF], fcp[FH_FMAX]
    y = y0.copy()
    z = z0.copy()
    zn = z0.copy()
    k1 = np.zeros(y.size)
    k2 = np.zeros(y.size)
    yp = np.zeros(y.size)
    w = np.zeros(NW)
    out = np.zeros(3)
    row = 0
    steps = 0
    status = 0
    for seg in range(tb.size - 1):
        ta, tz = tb[seg], tb[seg + 1]
        v = (lb[seg + 1] - lb[seg]) / (tz - ta) if tz > ta else 0.0
        vm = v * lopt
        n = max(1, int(math.ceil((tz - ta) / dt - 1e-9)))
        h = (tz - ta) / n
        for i in range(n + 1):
            t = ta + i * h
            lm = lref + (lb[seg] + v * (t - ta)) * lopt
            fse = ce_huxley.muscle_rhs(m, t, y, z, lm, vm, q, mp, cp, ip, k1, w)
            if i == 0 or i == n or i % rec_every == 0:
                if row >= rec.shape[0]:
                    status = K.ST_REC_FULL
                    break
                _out(w, m, fmax, out)
                K.put_row(rec, row, t, (lm - lref) / lopt, v, fse / fmax, out)
                row += 1
            if i == n:
                break
            for j in range(y.size):
                yp[j] = y[j] + h * k1[j]
            ce_huxley.muscle_rhs(m, t + h, yp, z, lm + h * vm, vm, q, mp, cp, ip, k2, w)
            for j in range(y.size):
                y[j] += 0.5 * h * (k1[j] + k2[j])
            zn[2 * m] = z[2 * m]
            zn[2 * m + 1] = z[2 * m + 1]
            st = ce_huxley.muscle_advance(m, y, zn, lm + h * vm, mp, cp, ip)
            if st != 0:
                status = K.ST_GRID_EXHAUSTED
                break
            z, zn = zn, z
            steps += 1
        if status != 0:
            break
    info[K.I_STATUS], info[K.I_STEPS], info[K.I_ROWS] = status, steps, row


def setup(ce: str, fc, l0: float, q: float):
    """(jump config, fcp, initial y block, z, lcerel0) of the fibre muscle of CE `ce` at length l0 and active state q."""
    from ..config import MUSCLES, Config, load_config, with_overrides
    from ..model.params import build_model_arrays
    jump = load_config(Path(fc.base_dir) / fc.jump_config) if fc.jump_config else Config()
    jump = with_overrides(jump, {"model.muscle": ce})
    arrays = build_model_arrays(jump)
    m = MUSCLES.index(fc.muscle)
    mp = arrays.mp.copy()
    mp[m, P.MP_KSE] *= fc.stiff_tendon
    ip = arrays.ip
    lopt, fmax = mp[m, P.MP_LCEOPT], mp[m, P.MP_FMAX]
    pee = ip[P.IP_PEE] == 1

    def fpe(lce):
        return spring_force(lce, mp[m, P.MP_LPE0], mp[m, P.MP_KPE]) if pee else 0.0
    lref = lopt + mp[m, P.MP_LSE0] + math.sqrt((fmax + fpe(lopt)) / mp[m, P.MP_KSE])
    lmtc0 = lref + l0 * lopt
    from scipy.optimize import brentq

    def resid(lr):
        fl = force_length(lr, mp[m, P.MP_WIDTH], ip[P.IP_FL], mp[m, P.MP_FL_FLOOR])
        return spring_force(lmtc0 - lr * lopt, mp[m, P.MP_LSE0], mp[m, P.MP_KSE]) - q * fl * fmax - fpe(lr * lopt)
    lcerel0 = brentq(resid, 1e-3, (lmtc0 - mp[m, P.MP_LSE0]) / lopt, xtol=1e-14)
    fse0 = spring_force(lmtc0 - lcerel0 * lopt, mp[m, P.MP_LSE0], mp[m, P.MP_KSE])
    arrays = arrays._replace(mp=mp) if hasattr(arrays, "_replace") else SimpleNamespace(**{**vars(arrays), "mp": mp})
    init = SimpleNamespace(lcerel=np.full(NM, lcerel0), q=np.full(NM, q), fse=np.full(NM, fse0))
    if ce == "hill":
        cp, yb, z = np.zeros(0), np.array([lcerel0]), np.zeros(0)
    else:
        from ..simulate.registry import get_ce_model
        cs = get_ce_model(ce).setup(jump, arrays, init)
        cp, z = cs.cp.copy(), cs.z.copy()
        yb = np.zeros(0)
        if ce in ("huxley", "huxley-dm"):
            mod = ce_huxley if ce == "huxley" else ce_huxley_dm
            off = int(cp[mod.CP_MUS + mod.MB * m + mod.M_YOFF]) - N_SHARED
            size = (2 + int(cp[mod.CP_MUS + mod.MB * m + mod.M_NBINS])) if ce == "huxley" else mod.NB
            yb = cs.y_ce[off:off + size].copy()
            cp[mod.CP_MUS + mod.MB * m + mod.M_YOFF] = N_SHARED
    header = np.array([m, lref, lopt, fmax], float)
    fcp = np.concatenate([header, mp.ravel(), ip.astype(float), cp])
    return jump, fcp, yb, z, lcerel0


def run(ce: str, fc, tb, lb, q: float):
    """Run jump CE `ce` as one fibre along the path: (rows, status code, info dict)."""
    jump, fcp, yb, z, _ = setup(ce, fc, float(lb[0]), q)
    bc = fc.biophysical
    info = np.zeros(K.N_INFO)
    drive = np.array([q, 0.0])
    if ce in ("hill", "huxley-dm"):
        rhs = hill_rhs if ce == "hill" else dm_rhs
        rec = np.zeros((200_000, K.RDIAG + len(OUT)))
        K.ros23(rhs, yb, tb, lb, drive, fcp, len(OUT), bc.rtol, bc.atol, bc.max_step, 10_000_000, rec, info)
        return rec[:int(info[K.I_ROWS])], int(info[K.I_STATUS]), {"steps": int(info[K.I_STEPS]),
                                                                 "rejected": int(info[K.I_REJECTED])}
    if ce == "huxley-fast":
        h = jump.huxley.fast_max_step
        n = int(sum(math.ceil((b - a) / h) + 2 for a, b in zip(tb[:-1], tb[1:]))) + 4
        rec = np.zeros((n, K.RDIAG + len(OUT)))
        fast_run(np.asarray(tb, float), np.asarray(lb, float), q, fcp, z, h, rec, info)
    else:
        dt = jump.integrator.dt
        every = max(1, int(round(bc.record_dt / dt)))
        n = int(sum(math.ceil((b - a) / dt) / every + 3 for a, b in zip(tb[:-1], tb[1:]))) + 4
        memory.require(memory.fibre_parts(None, ("biophysical.record_dt", n), K.RDIAG + len(OUT)), fc.memory_limit_gb)
        rec = np.zeros((n, K.RDIAG + len(OUT)))
        y0 = np.concatenate([np.zeros(N_SHARED), yb])
        huxley_run(np.asarray(tb, float), np.asarray(lb, float), q, fcp, y0, z, dt, every, rec, info)
    return rec[:int(info[K.I_ROWS])], int(info[K.I_STATUS]), {"steps": int(info[K.I_STEPS])}
