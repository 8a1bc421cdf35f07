"""The distribution-moment (DM) Huxley CE kernel: three moments per muscle, Gaussian closure (docs/model.md §11.3).

Model: the two-state Huxley CE of docs/model.md §11 (the same rates, a = q f_L, springs and outputs as
ce_huxley) reduced to the moments Q_l = int x^l n dx (l = 0, 1, 2; x in h) with the Gaussian closure of
Zahalak (1981, Math Biosci 55:89); physics in jumpopt.model.moments. With u = sf lce'/lce_opt (h/s, u > 0
lengthening) the moment equations are

    dQ0/dt = a S0 - Phi0,   dQ1/dt = u Q0 + a S1 - Phi1,   dQ2/dt = 2 u Q1 + a S2 - Phi2,

integrated in the scale-free shape variables z = (ln Q0, p = Q1/Q0, ln sigma^2), an exact change of variables
(moments.shape_rates) that keeps Q0 > 0 and sigma^2 > 0 and lets the error control see the shape of a small
population. The losses come from the tabulated closure inside its domain (moments.shape_rates_table, the table
appended to cp; docs/model.md §11.3 (8)), exact outside.
Per muscle the y block is [lce (m), ln Q0, p (h), ln sigma^2, integral of the detachment rate].

F_CE = k_f Q1 with k_f = Fmax / Q1_iso, Q1_iso the DM's own isometric steady state at a = 1 (not the true
f/(f+g) block), so F_CE = q f_L Fmax exactly at rest. The CE velocity follows from the A.6 constraint with
Q0 as the stiffness and a drift correction of rate beta = huxley.dm_balance_rate,

    lce' = (k_SE L_MTC' - k_f (a S1 - Phi1) + beta (F_SE - F_CE - F_PE)) / (k_f (sf/lce_opt) Q0 + k_SE + k_PE),

so that d/dt (F_SE - F_CE - F_PE) = -beta (F_SE - F_CE - F_PE) (Baumgarte; beta = 0 is the bare A.6 form).
Without it the drift force of a CE whose springs are both slack pins the CE at the root of f_L (a sliding
mode the explicit integrator cannot pass; docs/model.md §11.3). Force-free rule of ce_huxley: denominator 0
gives lce' = L_MTC'. Outputs as ce_huxley: detach_<m> =
int g n dx / int x n_iso dx with the true isometric moment as the normaliser (the continuum limit of
ce_huxley's sum g n / sum x0 n_iso), balance_<m> = F_SE - F_CE - F_PE, and detach_total in summarize.
No state between steps (advance is a no-op).
"""
import math

import numpy as np
from numba import njit

from ..model import (
    numba_cache,  # noqa: F401  (before any cached @njit; docs/model.md §8)
    params as P,
)
from ..model.hill import force_length
from ..model.moments import DMRates, moments_from_shape, shape_rates_table, steady_shape, true_iso_moments
from .body import compose_jump, mtc_springs
from .layout import ADVANCE_SIG, N_SHARED, NO_REFCOUNT, RHS_SIG, W_EXTRA, W_FCE, W_FPE, W_FSE, W_LCEREL, W_VCEREL, Y_WORK
from .registry import CESetup

# cp layout: rates, source moments, quadrature size, per-muscle blocks, the blend table (6 nq values), then the
# loss table (moments.loss_table)
CP_F1, CP_G1, CP_G2, CP_G3, CP_EPS, CP_SF, CP_S0, CP_S1, CP_S2, CP_NQ, CP_BETA = range(11)
CP_MUS, MB = 11, 7
# per muscle: y offset, k_f, true Q1_iso, and the reciprocals the rhs multiplies by (1/lce_opt, sf/lce_opt,
# k_f sf/lce_opt, 1/Q1_iso: no division per call)
M_YOFF, M_KF, M_ISO, M_ILO, M_SFL, M_KFS, M_IISO = range(MB)
CP_TAB = CP_MUS + MB * 6
# per-muscle y block: lce (m), ln Q0, p (h), ln sigma^2 (sigma in h), integral of the detachment rate
B_LCE, B_LQ0, B_P, B_LVAR, B_DETACH = range(5)
NB = 5
W_DETACH, W_BALANCE = W_EXTRA, W_EXTRA + 6


@njit(cache=True, inline="always")
def muscle_lcerel(m, y, z, mp, cp):
    """lcerel of muscle m (from its lce state)."""
    base = CP_MUS + MB * m
    return y[int(cp[base + M_YOFF]) + B_LCE] * cp[base + M_ILO]


@njit(cache=True, inline="always")
def muscle_rhs(m, t, y, z, lmtc, vmtc, q, mp, cp, ip, dy, w):
    """Muscle m at MTC length lmtc (m), velocity vmtc (m/s), active state q: its DM rates into dy; returns F_SE (N)."""
    f1, g1, g2, g3, eps = cp[CP_F1], cp[CP_G1], cp[CP_G2], cp[CP_G3], cp[CP_EPS]
    s0, s1, s2 = cp[CP_S0], cp[CP_S1], cp[CP_S2]
    nq = int(cp[CP_NQ])
    tab = cp[CP_TAB:CP_TAB + 6 * nq]
    lt = cp[CP_TAB + 6 * nq:]
    base = CP_MUS + MB * m
    off, kf = int(cp[base + M_YOFF]), cp[base + M_KF]
    lce = y[off + B_LCE]
    lcerel = lce * cp[base + M_ILO]
    lq0, p, lvar = y[off + B_LQ0], y[off + B_P], y[off + B_LVAR]
    a = q * force_length(lcerel, mp[m, P.MP_WIDTH], ip[P.IP_FL], mp[m, P.MP_FL_FLOOR])
    dlq0, dp, dlvar, k1, detach, q0 = shape_rates_table(lq0, p, lvar, a, s0, s1, s2, f1, g1, g2, g3, eps, tab, nq, lt)
    fce = kf * q0 * p
    fse, kse, fpe, kpe = mtc_springs(lmtc, lce, mp, ip, m)
    den = cp[base + M_KFS] * q0 + kse + kpe
    balance = fse - fce - fpe
    lcedot = (kse * vmtc - kf * k1 + cp[CP_BETA] * balance) / den if den > 0.0 else vmtc
    u = cp[base + M_SFL] * lcedot
    detach = detach * cp[base + M_IISO]
    dy[off + B_LCE] = lcedot
    dy[off + B_LQ0] = dlq0
    dy[off + B_P] = dp + u
    dy[off + B_LVAR] = dlvar
    dy[off + B_DETACH] = detach
    dy[Y_WORK + m] = -fce * lcedot
    w[W_LCEREL + m] = lcerel
    w[W_VCEREL + m] = lcedot * cp[base + M_ILO]
    w[W_FSE + m] = fse
    w[W_FCE + m] = fce
    w[W_FPE + m] = fpe
    w[W_DETACH + m] = detach
    w[W_BALANCE + m] = balance
    return fse


@njit(RHS_SIG, cache=True, **NO_REFCOUNT)
def rhs(t, y, z, stim, sp, mp, cp, ip, dy, w, ws):
    """The jump: skeleton, gamma, CE work and the DM blocks, composed from the per-muscle functions."""
    compose_jump(muscle_lcerel, muscle_rhs, t, y, z, stim, sp, mp, cp, ip, dy, w, ws)


@njit(ADVANCE_SIG, cache=True)
def advance(t0, y0, t1, y1, z, z_new, stim, sp, mp, cp, ip):
    """No state between steps: nothing to advance."""
    return 0


def setup(config, arrays, init):
    """Rates, source moments, k_f from the DM isometric state Q_iso (a = 1), initial Q = q0 f_L(lcerel0) Q_iso.

    In shape variables the initial state is (ln a0 + ln Q0_iso, p_iso, ln sigma_iso^2), a0 = q0 f_L(lcerel0): the
    moment equations at u = 0 are homogeneous of degree 1 in (a, Q), so only ln Q0 depends on a0.
    """
    hc = config.huxley
    mp, ip = arrays.mp, arrays.ip
    dm = DMRates.from_config(hc, table=True)            # the kernel's tabulated losses (docs/model.md §11.3 (8))
    z_iso = steady_shape(0.0, dm)                       # the DM isometric state at a = 1, of those losses
    q_iso = moments_from_shape(z_iso)
    iso_true = true_iso_moments(dm.f1, dm.g1, dm.g2, dm.g3, dm.eps)[1]
    cp = np.zeros(CP_TAB + dm.tab.size + dm.lt.size)
    cp[[CP_F1, CP_G1, CP_G2, CP_G3, CP_EPS, CP_SF]] = dm.f1, dm.g1, dm.g2, dm.g3, dm.eps, dm.sf
    cp[[CP_S0, CP_S1, CP_S2]] = dm.s
    cp[CP_NQ] = dm.nq
    cp[CP_BETA] = hc.dm_balance_rate
    cp[CP_TAB:CP_TAB + dm.tab.size] = dm.tab
    cp[CP_TAB + dm.tab.size:] = dm.lt
    blocks = []
    for m in range(6):
        lcerel0 = float(init.lcerel[m])
        a0 = float(init.q[m]) * force_length(lcerel0, mp[m, P.MP_WIDTH], ip[P.IP_FL], mp[m, P.MP_FL_FLOOR])
        base = CP_MUS + MB * m
        cp[base + M_YOFF] = N_SHARED + NB * m
        cp[base + M_KF] = mp[m, P.MP_FMAX] / q_iso[1]
        cp[base + M_ISO] = iso_true
        lce_opt = mp[m, P.MP_LCEOPT]
        cp[base + M_ILO] = 1.0 / lce_opt
        cp[base + M_SFL] = dm.sf / lce_opt
        cp[base + M_KFS] = cp[base + M_KF] * dm.sf / lce_opt
        cp[base + M_IISO] = 1.0 / iso_true
        blocks.append([lcerel0 * mp[m, P.MP_LCEOPT], math.log(a0) + z_iso[0], z_iso[1], z_iso[2], 0.0])
    return CESetup(cp, np.array(blocks, float).ravel(), np.zeros(0),
                   extra_columns=(("detach", W_DETACH), ("balance", W_BALANCE)), max_step=stable_step(dm, q_iso))


def stable_step(dm, q_iso, margin=2.8):
    """Largest adaptive step [s]: margin / |lambda_max| of the isometric moment Jacobian (DOPRI5 boundary ~3.3).

    Without the cap the controller grows h at rest until round-off in the fast shape modes (|lambda| ~ 1e3 s^-1)
    is amplified, a cycle of rejections that moves the isometric state by ~2e-8 per second (docs/model.md §11.3).
    """
    jac = np.empty((3, 3))
    for j in range(3):
        e = np.zeros(3)
        e[j] = 1e-7 * abs(q_iso[j])
        jac[:, j] = (dm.rates(q_iso + e, 1.0, 0.0) - dm.rates(q_iso - e, 1.0, 0.0)) / (2.0 * e[j])
    return float(margin / np.abs(np.linalg.eigvals(jac)).max())


def summarize(y, z, ce_setup):
    """detach_total: the integral of the normalised detachment rate per muscle from t = 0 to the stop."""
    cp = ce_setup.cp
    return {"detach_total": tuple(float(y[int(cp[CP_MUS + MB * m + M_YOFF]) + B_DETACH]) for m in range(6))}
