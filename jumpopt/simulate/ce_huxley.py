"""The reference Huxley-type CE kernel: bins moving with the filaments, everything integrated together.

Model: the two-state Huxley CE of Lemaire et al. (2016) as used by van Soest, Casius & Lemaire
(2019), docs/model.md §11. Each muscle carries the quasi-state lce (m), the integral of the
detachment flux, and n_i for bins at fixed offsets x0_i (units of h) that move with the filaments:
x_i = x0_i + sf (lcerel - lcerel0) (A.2, Lagrangian form), so dn_i/dt = a f(x_i) - (f + g) n_i with
a = q f_L(lcerel) (A.4). F_CE = k_f sum x_i n_i with k_f = Fmax / sum x0_i n_iso(x0_i) (A.5). The
CE velocity follows from dF_SE/dt = dF_CE/dt + dF_PE/dt (A.6):

    lce' = (k_SE L_MTC' - k_f sum x_i n_i') / (k_f (sf/lce_opt) sum n_i + k_SE + k_PE)

with n_i' the kinetics at the current x_i. Force-free rule (no attached bridges, both springs
slack, the denominator 0): the CE follows the MTC (lce' = L_MTC'), keeping the slack SEE length.

Only the occupied range is touched (A.9, docs/model.md §11.1): z holds per muscle an index range that
contains every bin with n != 0 and the support of f at the last accepted state (widened by SUPPORT_PAD
bins); rhs evaluates the union of that range and the current support and zeroes only a band of
ZERO_BAND bins on each side (the bins earlier calls may have written), never the whole derivative.
After each accepted step `advance` sets n = 0 for bins outside the support below `prune` times the
muscle's largest n (the stability trap of A.9: far bins with tiny n would grow under Heun) and stores
the new range; it shrinks by at most SHRINK bins per end and step, so every bin written by a call of
the last two steps lies within ZERO_BAND of the next call's range (the integrators write each
derivative buffer at least once every two accepted steps). Each rhs call reports where its derivative can be
non-zero (the shared states, lce and detachment, the evaluated bins; body.WS_N_DY), so that Heun updates only those
states (docs/model.md §8); pruning changes only bins of the last call's range.
A run whose attachment region reaches the end of its grid stops with grid_exhausted; one whose force
balance is off by more than 5 % Fmax (an unstable step: dt too large for the explicit scheme) stops
with diverged instead of producing a false take-off from an exploded state.
The grid covers every bond length the attachment region can reach for lcerel within the guards.
"""
import math

import numpy as np
import pandas as pd
from numba import njit

from ..config import MUSCLES
from ..model import (
    numba_cache,  # noqa: F401  (before any cached @njit; docs/model.md §8)
    params as P,
)
from ..model.hill import force_length
from ..model.huxley import HuxleyRates, bin_grid, bin_rate, force_normaliser, n_iso_vec
from .body import WS_DY, WS_N_DY, compose_jump, mtc_springs, muscle_geometry
from .layout import (
    ADVANCE_SIG,
    N_SHARED,
    NM,
    NO_REFCOUNT,
    RHS_SIG,
    ST_DIVERGED,
    ST_GRID_EXHAUSTED,
    ST_OK,
    W_EXTRA,
    W_FCE,
    W_FPE,
    W_FSE,
    W_LCEREL,
    W_VCEREL,
    Y_WORK,
)
from .registry import CESetup

# cp layout: rates and grid, then one block per muscle
CP_F1, CP_G1, CP_G2, CP_G3, CP_EPS, CP_SF, CP_DX, CP_PRUNE = range(8)
CP_MUS, MB = 8, 7
M_YOFF, M_NBINS, M_X0, M_KF, M_ISO, M_LCEREL0, M_LCEOPT = range(MB)
# per-muscle y block: [lce (m), integral of the detachment rate, n_0 .. n_(N-1)]
B_LCE, B_DETACH, B_BINS = 0, 1, 2
W_DETACH, W_BALANCE = W_EXTRA, W_EXTRA + 6
MAX_IMBALANCE = 0.05     # |F_SE - F_CE - F_PE| / Fmax above this: the explicit scheme diverged (status diverged)
SUPPORT_PAD = 16         # bins: the stored range covers the support of f at the accepted state +- this
SHRINK = 16              # bins: the stored range shrinks by at most this per end and accepted step
ZERO_BAND = 4 * SHRINK   # bins: rhs zeroes this many bins beyond each end of its range (>= 2 SHRINK, see docstring)


@njit(cache=True)
def support_range(shift, x0_start, dx, eps, nbins):
    """Index range (lo, hi) of the bins whose current x = x0 + shift lies in the support [-eps, 1 + eps] of f."""
    lo = int(math.floor((-eps - shift - x0_start) / dx))
    hi = int(math.ceil((1.0 + eps - shift - x0_start) / dx))
    return lo, hi


@njit(cache=True, forceinline=True, **NO_REFCOUNT)
def bin_kinetics(n, x, a, f1, g1, g2, g3, eps):
    """model.huxley.bin_rate (dn/dt, g) in one chain of branches, inlined: the same operations bit for bit (A.2, A.3).

    rate_f and rate_g each test x against the blend edges; here one chain picks the region, and on
    [1 - eps, 1 + eps] the two blends share their cosine (the same expression of x in both).
    """
    if eps <= 0.0:
        return bin_rate(n, x, a, f1, g1, g2, g3, eps)
    if x < -eps:
        f = 0.0
        d = x + eps
        g = g2 * (1.0 + d * d)
    elif x < eps:
        f = 0.0 if x <= -eps else 0.5 * f1 * (1.0 + math.cos(math.pi * (x - eps) / (2.0 * eps)))
        g = 0.5 * ((g2 + g1) + (g2 - g1) * math.cos(math.pi * (x + eps) / (2.0 * eps)))
    elif x <= 1.0 - eps:
        f = f1
        g = g1
    elif x <= 1.0 + eps:
        c = math.cos(math.pi * (x - 1.0 + eps) / (2.0 * eps))
        f = 0.5 * f1 * (1.0 + c) if x < 1.0 + eps else 0.0
        g = 0.5 * ((g3 + g1) - (g3 - g1) * c)
    else:
        f = 0.0
        d = x - 1.0 - eps
        g = g3 * (1.0 + d * d)
    return a * f - (f + g) * n, g


@njit(cache=True, forceinline=True, **NO_REFCOUNT)
def evaluated_range(shift, x0s, dx, eps, nb, z_lo, z_hi):
    """Bins [lo, hi] an rhs call evaluates: the stored range (z_lo, z_hi) and the support at this shift, in the grid."""
    s_lo, s_hi = support_range(shift, x0s, dx, eps, nb)
    return max(0, min(s_lo, int(z_lo))), min(nb - 1, max(s_hi, int(z_hi)))


@njit(cache=True)
def muscle_lcerel(m, y, z, mp, cp):
    """lcerel of muscle m (from its lce state)."""
    return y[int(cp[CP_MUS + MB * m + M_YOFF]) + B_LCE] / mp[m, P.MP_LCEOPT]


@njit(cache=True)
def muscle_rhs(m, t, y, z, lmtc, vmtc, q, mp, cp, ip, dy, w):
    """Muscle m at MTC length lmtc (m), velocity vmtc (m/s), active state q: lce, detachment, bin rates; F_SE (N)."""
    f1, g1, g2, g3, eps, sf, dx = cp[CP_F1], cp[CP_G1], cp[CP_G2], cp[CP_G3], cp[CP_EPS], cp[CP_SF], cp[CP_DX]
    base = CP_MUS + MB * m
    off, nb = int(cp[base + M_YOFF]), int(cp[base + M_NBINS])
    x0s, kf = cp[base + M_X0], cp[base + M_KF]
    lce_opt = mp[m, P.MP_LCEOPT]
    lce = y[off + B_LCE]
    lcerel = lce / lce_opt
    shift = sf * (lcerel - cp[base + M_LCEREL0])
    a = q * force_length(lcerel, mp[m, P.MP_WIDTH], ip[P.IP_FL], mp[m, P.MP_FL_FLOOR])
    nb0 = off + B_BINS
    lo, hi = evaluated_range(shift, x0s, dx, eps, nb, z[2 * m], z[2 * m + 1])
    # bins outside [lo, hi] that an earlier call may have written: only a band next to the range (module docstring)
    for i in range(nb0 + max(0, lo - ZERO_BAND), nb0 + lo):
        dy[i] = 0.0
    for i in range(nb0 + hi + 1, nb0 + min(nb, hi + 1 + ZERO_BAND)):
        dy[i] = 0.0
    sum_n = 0.0
    sum_xn = 0.0
    sum_xdn = 0.0
    sum_gn = 0.0
    for i in range(lo, hi + 1):
        x = x0s + i * dx + shift
        ni = y[nb0 + i]
        rate, g = bin_kinetics(ni, x, a, f1, g1, g2, g3, eps)
        dy[nb0 + i] = rate
        sum_n += ni
        sum_xn += x * ni
        sum_xdn += x * rate
        sum_gn += g * ni
    fce = kf * sum_xn
    fse, kse, fpe, kpe = mtc_springs(lmtc, lce, mp, ip, m)
    den = kf * (sf / lce_opt) * sum_n + kse + kpe
    lcedot = (kse * vmtc - kf * sum_xdn) / den if den > 0.0 else vmtc
    dy[off + B_LCE] = lcedot
    dy[off + B_DETACH] = sum_gn / cp[base + M_ISO]
    dy[Y_WORK + m] = -fce * lcedot
    w[W_LCEREL + m] = lcerel
    w[W_VCEREL + m] = lcedot / lce_opt
    w[W_FSE + m] = fse
    w[W_FCE + m] = fce
    w[W_FPE + m] = fpe
    w[W_DETACH + m] = sum_gn / cp[base + M_ISO]
    w[W_BALANCE + m] = fse - fce - fpe
    return fse


@njit(cache=True, forceinline=True, **NO_REFCOUNT)
def report_ranges(y, z, mp, cp, ws):
    """Where this call's derivative can be non-zero, for the integrator (body.WS_N_DY, docs/model.md §8, §11.1).

    Range 0 holds the shared states; muscle m has range 1 + 2m (lce, detachment) and 2 + 2m (the bins [lo, hi]
    muscle_rhs evaluated; the band it zeroes and every other bin have derivative 0). Each range stays in its own
    block of y, so the integrator's hulls of them never overlap.
    """
    sf, dx, eps = cp[CP_SF], cp[CP_DX], cp[CP_EPS]
    ws[WS_N_DY] = 1 + 2 * NM
    ws[WS_DY] = 0.0
    ws[WS_DY + 1] = N_SHARED
    for m in range(NM):
        base = CP_MUS + MB * m
        off, nb = int(cp[base + M_YOFF]), int(cp[base + M_NBINS])
        lcerel = y[off + B_LCE] / mp[m, P.MP_LCEOPT]
        shift = sf * (lcerel - cp[base + M_LCEREL0])
        lo, hi = evaluated_range(shift, cp[base + M_X0], dx, eps, nb, z[2 * m], z[2 * m + 1])
        r = WS_DY + 2 + 4 * m
        ws[r], ws[r + 1] = off, off + B_BINS
        ws[r + 2], ws[r + 3] = off + B_BINS + lo, off + B_BINS + hi + 1


@njit(RHS_SIG, cache=True, **NO_REFCOUNT)
def rhs(t, y, z, stim, sp, mp, cp, ip, dy, w, ws):
    """The jump: skeleton, gamma, CE work and per muscle lce, detachment, bins; and where dy can be non-zero."""
    compose_jump(muscle_lcerel, muscle_rhs, t, y, z, stim, sp, mp, cp, ip, dy, w, ws)
    report_ranges(y, z, mp, cp, ws)


@njit(cache=True)
def muscle_advance(m, y1, z_new, lmtc, mp, cp, ip):
    """Muscle m after an accepted step (MTC length lmtc, m): prune bins in y1, store the occupied range in z_new."""
    sf, dx, eps, prune = cp[CP_SF], cp[CP_DX], cp[CP_EPS], cp[CP_PRUNE]
    base = CP_MUS + MB * m
    off, nb = int(cp[base + M_YOFF]), int(cp[base + M_NBINS])
    x0s = cp[base + M_X0]
    lcerel = y1[off + B_LCE] / mp[m, P.MP_LCEOPT]
    shift = sf * (lcerel - cp[base + M_LCEREL0])
    s_lo, s_hi = support_range(shift, x0s, dx, eps, nb)
    if s_lo < 0 or s_hi > nb - 1:
        return ST_GRID_EXHAUSTED
    n = y1[off + B_BINS:off + B_BINS + nb]
    # the bins the rhs call at y1 evaluated (and reported): pruning changes y1 only there (docs/model.md §8)
    lo, hi = evaluated_range(shift, x0s, dx, eps, nb, z_new[2 * m], z_new[2 * m + 1])
    nmax = 0.0
    sum_xn = 0.0
    for i in range(lo, hi + 1):
        nmax = max(nmax, abs(n[i]))
        sum_xn += (x0s + i * dx + shift) * n[i]
    # an unstable explicit step shows as lost force balance long before it overflows (A.9)
    lce = y1[off + B_LCE]
    fse, _, fpe, _ = mtc_springs(lmtc, lce, mp, ip, m)
    imbalance = fse - cp[base + M_KF] * sum_xn - fpe
    if not abs(imbalance) <= MAX_IMBALANCE * mp[m, P.MP_FMAX]:
        return ST_DIVERGED
    threshold = prune * nmax
    # prune below and above the support; only the lowest surviving bin below it and the highest above it can
    # widen the stored range (every bin of the support lies inside the support +- SUPPORT_PAD anyway)
    first = nb
    for i in range(lo, s_lo):
        if abs(n[i]) < threshold:
            n[i] = 0.0
        elif n[i] != 0.0 and first == nb:
            first = i
    last = -1
    for i in range(s_hi + 1, hi + 1):
        if abs(n[i]) < threshold:
            n[i] = 0.0
        elif n[i] != 0.0:
            last = i
    # the stored range: non-zero bins, the support +- SUPPORT_PAD, and the old range shrunk by at most SHRINK
    first = min(first, s_lo - SUPPORT_PAD)
    last = max(last, s_hi + SUPPORT_PAD)
    z_lo, z_hi = int(z_new[2 * m]), int(z_new[2 * m + 1])
    if z_lo + SHRINK <= z_hi - SHRINK:
        first = min(first, z_lo + SHRINK)
        last = max(last, z_hi - SHRINK)
    z_new[2 * m] = max(0, first)
    z_new[2 * m + 1] = min(nb - 1, last)
    return ST_OK


@njit(ADVANCE_SIG, cache=True)
def advance(t0, y0, t1, y1, z, z_new, stim, sp, mp, cp, ip):
    """After an accepted step: prune negligible bins outside the support (in y1) and store the occupied ranges in z."""
    lmtc, _, _ = muscle_geometry(y1, mp)
    for m in range(NM):
        z_new[2 * m] = z[2 * m]
        z_new[2 * m + 1] = z[2 * m + 1]
        status = muscle_advance(m, y1, z_new, lmtc[m], mp, cp, ip)
        if status != ST_OK:
            return status
    return ST_OK


def setup(config, arrays, init):
    """Grid, normalisation and the isometric initial distribution n = q0 f_L(lcerel0) f/(f+g) (A.8, A.9)."""
    hc, ic = config.huxley, config.integrator
    mp, ip = arrays.mp, arrays.ip
    rates = HuxleyRates(hc.f1, hc.g1, hc.g2, hc.g3, hc.eps, hc.sf)
    cp = np.zeros(CP_MUS + MB * 6)
    cp[[CP_F1, CP_G1, CP_G2, CP_G3, CP_EPS, CP_SF, CP_DX, CP_PRUNE]] = (
        hc.f1, hc.g1, hc.g2, hc.g3, hc.eps, hc.sf, hc.dx, hc.prune)
    blocks, z = [], np.zeros(12)
    off = N_SHARED
    for m in range(6):
        lcerel0 = float(init.lcerel[m])
        x0 = bin_grid(lcerel0, ic.lcerel_min, ic.lcerel_max, hc.sf, hc.dx, hc.eps)
        iso = force_normaliser(x0, hc.f1, hc.g1, hc.g2, hc.g3, hc.eps)
        fl = force_length(lcerel0, mp[m, P.MP_WIDTH], ip[P.IP_FL], mp[m, P.MP_FL_FLOOR])
        n0 = init.q[m] * fl * n_iso_vec(x0, rates)
        base = CP_MUS + MB * m
        cp[base + M_YOFF], cp[base + M_NBINS], cp[base + M_X0] = off, x0.size, x0[0]
        cp[base + M_KF], cp[base + M_ISO], cp[base + M_LCEREL0] = mp[m, P.MP_FMAX] / iso, iso, lcerel0
        cp[base + M_LCEOPT] = mp[m, P.MP_LCEOPT]
        nz = np.flatnonzero(n0)
        z[2 * m], z[2 * m + 1] = nz[0], nz[-1]
        blocks.append(np.concatenate([[lcerel0 * mp[m, P.MP_LCEOPT], 0.0], n0]))
        off += 2 + x0.size
    snap_m = MUSCLES.index(hc.snapshot_muscle)
    snap_off = int(cp[CP_MUS + MB * snap_m + M_YOFF])
    snap_idx = np.concatenate([[snap_off + B_LCE], snap_off + B_BINS + np.arange(int(cp[CP_MUS + MB * snap_m + M_NBINS]))])
    return CESetup(cp, np.concatenate(blocks), z, extra_columns=(("detach", W_DETACH), ("balance", W_BALANCE)),
                   snap_idx=snap_idx.astype(np.int64), snap_every=hc.snapshot_every, dy_ranges=True)


def summarize(y, z, ce_setup):
    """detach_total: the integral of the normalised detachment rate per muscle from t = 0 to the stop."""
    cp = ce_setup.cp
    return {"detach_total": tuple(float(y[int(cp[CP_MUS + MB * m + M_YOFF]) + B_DETACH]) for m in range(6))}


def snapshots(raw, ce_setup, x_range=(-2.0, 3.0)):
    """n(x) snapshots of the chosen muscle as a long DataFrame (t in s, x in h, n) over x in [-2, 3] h."""
    cp, idx = ce_setup.cp, ce_setup.snap_idx
    m = next(k for k in range(6) if int(cp[CP_MUS + MB * k + M_YOFF]) + B_LCE == idx[0])
    base = CP_MUS + MB * m
    x0 = cp[base + M_X0] + cp[CP_DX] * np.arange(int(cp[base + M_NBINS]))
    parts = []
    for row in raw:
        shift = cp[CP_SF] * (row[1] / cp[base + M_LCEOPT] - cp[base + M_LCEREL0])
        x = x0 + shift
        keep = (x >= x_range[0]) & (x <= x_range[1])
        parts.append(pd.DataFrame({"t": row[0], "x": x[keep], "n": row[2:][keep]}))
    frame = pd.concat(parts, ignore_index=True) if parts else pd.DataFrame(columns=["t", "x", "n"])
    frame.attrs["muscle"] = MUSCLES[m]
    return frame
