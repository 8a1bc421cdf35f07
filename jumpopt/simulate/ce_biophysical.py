"""The biophysical CE in the jump, full distribution: a moving window of bins, exact updates, algebraic lce.

Same whole-muscle model as ce_biophysical_dm (docs/model.md §14: act = q, N_overlap = f_L(lcerel), constant
calcium, rigid myofilaments, F_CE = k_f (Q1 + ps Q0) with k_f = Fmax / F_XB,iso) with the distribution n(x) of the
ISB 2025 tutorial kept on bins (§13.2, §13.8), numerics as ce_huxley_fast:
- bins at material coordinates xi_k = k dx move with the filaments, x_k = xi_k + S(lce), S = gamma_L (lce -
  lce_init)/lce_opt; a window of them is stored: bins enter the support |x| <= biophysical.x_support with n = 0 and
  leave outside it below `drop` times the largest n; a window above its capacity stops with window_overflow;
- after each accepted step (the `advance`): N_on by the backward-Euler quadratic root (§13.3, with the N_tot < Q0
  rule), DRX exactly for frozen rates (§13.4), every bin exactly, n1 = n_inf + (n0 - n_inf) e^{-g h},
  n_inf = a_bar beta/g with the rates at the sub-step's mid position and a_bar the step mean of DRX (N_on - Q0);
  the end CE length from force balance; `jump_corrector` more passes with the updated end values; finally N_on and
  DRX once more with the end Q0, so that Q0 <= N_on holds exactly;
- within a step (the integrator's stages) the moments evolve linearly with their rates at the step start and lce is
  algebraic: F_CE = A + B lce is linear in lce for given moments, F_SE(L_MTC - lce) = F_CE + F_PE is one monotone
  scalar equation (lce_balance.solve_lce). The step is limited to `biophysical.jump_max_step`.
z holds, per muscle, a header (window, lce, material moments M0 = dx sum n, M1 = dx sum xi n, their rates, the
filament states N_on, DRX and the source factor) and the window buffer; a rejected step leaves it untouched.
"""
import math

import numpy as np
from numba import njit

from ..model import (
    biophysical as B,
    numba_cache,  # noqa: F401  (before any cached @njit; docs/model.md §8)
    params as P,
)
from ..model.hill import force_length
from ..model.tendon import spring_force, spring_stiffness
from .body import active_state, compose_jump, muscle_geometry
from .ce_biophysical_dm import (
    CP_CA,
    CP_CONS,
    CP_F,
    CP_GAMMA,
    CP_J1,
    CP_J2,
    CP_JF,
    CP_K11,
    CP_K12,
    CP_K21,
    CP_K22,
    CP_KCOOP,
    CP_KOFF,
    CP_KON,
    CP_PS,
    CP_W,
    filament_cp,
    load_bp,
)
from .layout import (
    ADVANCE_SIG,
    NM,
    NO_REFCOUNT,
    RHS_SIG,
    ST_OK,
    ST_WINDOW_OVERFLOW,
    W_EXTRA,
    W_FCE,
    W_FPE,
    W_FSE,
    W_LCEREL,
    W_VCEREL,
    Y_WORK,
)
from .lce_balance import flush, solve_lce
from .registry import CESetup

# cp: the filament part of ce_biophysical_dm (18 values), numerics, then per muscle [k_f, lce_init]
CP_DX, CP_DROP, CP_NCORR, CP_WCAP, CP_TRAVEL, CP_XSUP = range(18, 24)
CP_MUS, MB = 24, 2
M_KF, M_LCE_INIT = range(MB)
Z_T0 = 0
(H_KB, H_JA, H_JB, H_LCE, H_LSE, H_M0, H_M1, H_F0, H_F1, H_L0, H_L1, H_A, H_NON, H_DRX, H_WMAX,
 H_FREE_MIN) = range(16)
NH = 16
W_Q0, W_DRX = W_EXTRA, W_EXTRA + 6


@njit(cache=True)
def block(m, wcap):
    """Offset of muscle m's block in z."""
    return 1 + m * (NH + wcap)


@njit(cache=True)
def ce_force_coefficients(kf, gam, ps, lce_opt, lce_init, m0, m1):
    """F_CE = A + B lce = k_f (M1 + (S + ps) M0), S = gamma (lce - lce_init)/lce_opt: (A, B)."""
    Bc = kf * gam * m0 / lce_opt
    return kf * (m1 + ps * m0) - Bc * lce_init, Bc


@njit(cache=True)
def muscle_lcerel(m, y, z, mp, cp):
    """lcerel of muscle m (its CE length at the step start, in z)."""
    return z[block(m, int(cp[CP_WCAP])) + H_LCE] / mp[m, P.MP_LCEOPT]


@njit(cache=True)
def muscle_rhs(m, t, y, z, lmtc, vmtc, q, mp, cp, ip, dy, w):
    """Muscle m within a step: moments linear from the step start, lce algebraic; CE work rate, w; returns F_SE (N)."""
    wcap = int(cp[CP_WCAP])
    gam, ps = cp[CP_GAMMA], cp[CP_PS]
    dt0 = t - z[Z_T0]
    b = block(m, wcap)
    base = CP_MUS + MB * m
    kf, lce_init, lce_opt = cp[base + M_KF], cp[base + M_LCE_INIT], mp[m, P.MP_LCEOPT]
    a0 = z[b + H_A]
    dm0 = a0 * z[b + H_F0] - z[b + H_L0]
    dm1 = a0 * z[b + H_F1] - z[b + H_L1]
    m0 = z[b + H_M0] + dt0 * dm0
    m1 = z[b + H_M1] + dt0 * dm1
    A, Bc = ce_force_coefficients(kf, gam, ps, lce_opt, lce_init, m0, m1)
    lse0, kse = mp[m, P.MP_LSE0], mp[m, P.MP_KSE]
    lpe0, kpe = mp[m, P.MP_LPE0], (mp[m, P.MP_KPE] if ip[P.IP_PEE] == 1 else 0.0)
    lce = solve_lce(lmtc, A, Bc, lse0, kse, lpe0, kpe, z[b + H_LCE], z[b + H_LSE])
    fse = spring_force(lmtc - lce, lse0, kse)
    fpe = spring_force(lce, lpe0, kpe)
    fce = A + Bc * lce
    kse_l = spring_stiffness(lmtc - lce, lse0, kse)
    kpe_l = spring_stiffness(lce, lpe0, kpe)
    shift = gam * (lce - lce_init) / lce_opt
    den = kse_l + Bc + kpe_l
    lcedot = (kse_l * vmtc - kf * (dm1 + (shift + ps) * dm0)) / den if den > 0.0 else vmtc
    dy[Y_WORK + m] = -fce * lcedot
    w[W_LCEREL + m] = lce / lce_opt
    w[W_VCEREL + m] = lcedot / lce_opt
    w[W_FSE + m] = fse
    w[W_FCE + m] = fce
    w[W_FPE + m] = fpe
    w[W_Q0 + m] = m0
    w[W_DRX + m] = z[b + H_DRX]
    return fse


@njit(RHS_SIG, cache=True, **NO_REFCOUNT)
def rhs(t, y, z, stim, sp, mp, cp, ip, dy, w, ws):
    """The jump: skeleton and activation with the per-muscle CE functions (moments from the step start)."""
    compose_jump(muscle_lcerel, muscle_rhs, t, y, z, stim, sp, mp, cp, ip, dy, w, ws)


@njit(cache=True)
def support_indices(shift, dx, xs, kb):
    """Window positions j (k = kb + j) whose bins lie in the support [-xs, xs] of beta at this shift."""
    return math.floor((-xs - shift) / dx) - kb, math.ceil((xs - shift) / dx) - kb


@njit(cache=True)
def sweep(n_old, n_new, j0, j1, ja, jb, kb, dx, s0, s1, a_bar, h, max_travel, xs, cp):
    """Advance window bins j0..j1 over a step along x = xi + s, s0 -> s1, source a_bar beta; returns (M0, M1)."""
    f, wd, k11, k12, k21, k22 = cp[CP_F], cp[CP_W], cp[CP_K11], cp[CP_K12], cp[CP_K21], cp[CP_K22]
    n_sub = max(1, math.ceil(abs(s1 - s0) / max_travel))
    hs = h / n_sub
    m0 = 0.0
    m1 = 0.0
    for j in range(j0, j1 + 1):
        xi = (kb + j) * dx
        n = n_old[j] if ja <= j <= jb else 0.0
        for i in range(n_sub):
            x = xi + s0 + (i + 0.5) / n_sub * (s1 - s0)
            g = B.detachment(x, k11, k12, k21, k22)
            e = math.exp(-g * hs)
            if abs(x) <= xs:
                inf = a_bar * B.attachment(x, f, wd) / g
                n = flush(inf + (n - inf) * e)
            else:                        # beta is treated as 0 outside the support
                n = flush(n * e)
        n_new[j] = n
        m0 += n
        m1 += xi * n
    return m0 * dx, m1 * dx


@njit(cache=True)
def filaments(non0, drx0, q0e, dq0, fxb, ntot, h, cp):
    """N_on (backward-Euler root, N_tot < Q0 rule) and DRX (exact) at the step end for the end Q0 q0e."""
    non1 = B.thin_step(non0, q0e, ntot, cp[CP_CA], cp[CP_KON], cp[CP_KOFF], cp[CP_KCOOP], h)
    drx1 = B.thick_step(drx0, q0e, dq0, fxb, ntot, cp[CP_J1], cp[CP_J2], cp[CP_JF], cp[CP_CONS] > 0.5, h)
    return non1, drx1


@njit(cache=True)
def muscle_advance(m, t0, t1, z, z_new, lmtc, q1, mp, cp, ip):
    """Muscle m over an accepted step to MTC length lmtc (m), active state q1: filaments, bins, lce, window."""
    dx, gam, ps, xs = cp[CP_DX], cp[CP_GAMMA], cp[CP_PS], cp[CP_XSUP]
    wcap = int(cp[CP_WCAP])
    h = t1 - t0
    b = block(m, wcap)
    base = CP_MUS + MB * m
    kf, lce_init, lce_opt = cp[base + M_KF], cp[base + M_LCE_INIT], mp[m, P.MP_LCEOPT]
    lse0, kse = mp[m, P.MP_LSE0], mp[m, P.MP_KSE]
    lpe0, kpe = mp[m, P.MP_LPE0], (mp[m, P.MP_KPE] if ip[P.IP_PEE] == 1 else 0.0)
    kb, ja, jb = int(z[b + H_KB]), int(z[b + H_JA]), int(z[b + H_JB])
    lce0, a0, non0, drx0 = z[b + H_LCE], z[b + H_A], z[b + H_NON], z[b + H_DRX]
    q0_0 = z[b + H_M0]
    f0_xb = z[b + H_M1] + (gam * (lce0 - lce_init) / lce_opt + ps) * q0_0
    s0 = gam * (lce0 - lce_init) / lce_opt
    # predictor: the linear-moment model of rhs
    m0p = z[b + H_M0] + h * (a0 * z[b + H_F0] - z[b + H_L0])
    m1p = z[b + H_M1] + h * (a0 * z[b + H_F1] - z[b + H_L1])
    A, Bc = ce_force_coefficients(kf, gam, ps, lce_opt, lce_init, m0p, m1p)
    lce1 = solve_lce(lmtc, A, Bc, lse0, kse, lpe0, kpe, lce0, z[b + H_LSE])
    q0e = m0p
    fxb_e = A + Bc * lce1
    fxb_e /= kf
    j0 = j1 = 0
    non1 = non0
    drx1 = drx0
    for it in range(1 + int(cp[CP_NCORR])):
        s1 = gam * (lce1 - lce_init) / lce_opt
        ntot = B.n_total(q1, force_length(lce1 / lce_opt, mp[m, P.MP_WIDTH], ip[P.IP_FL], mp[m, P.MP_FL_FLOOR]))
        non1, drx1 = filaments(non0, drx0, q0e, (q0e - q0_0) / h, 0.5 * (f0_xb + fxb_e), ntot, h, cp)
        a_bar = 0.5 * (a0 + drx1 * max(non1 - q0e, 0.0))
        lo0, hi0 = support_indices(s0, dx, xs, kb)
        lo1, hi1 = support_indices(s1, dx, xs, kb)
        j0, j1 = min(ja, lo0, lo1), max(jb, hi0, hi1)
        if j0 < 0 or j1 > wcap - 1:
            return ST_WINDOW_OVERFLOW
        m0, m1 = sweep(z[b + NH:b + NH + wcap], z_new[b + NH:b + NH + wcap], j0, j1, ja, jb, kb, dx, s0, s1, a_bar,
                       h, cp[CP_TRAVEL], xs, cp)
        A, Bc = ce_force_coefficients(kf, gam, ps, lce_opt, lce_init, m0, m1)
        lce1 = solve_lce(lmtc, A, Bc, lse0, kse, lpe0, kpe, lce1, z[b + H_LSE])
        q0e = m0
        fxb_e = (A + Bc * lce1) / kf
    s1 = gam * (lce1 - lce_init) / lce_opt
    ntot = B.n_total(q1, force_length(lce1 / lce_opt, mp[m, P.MP_WIDTH], ip[P.IP_FL], mp[m, P.MP_FL_FLOOR]))
    non1, drx1 = filaments(non0, drx0, q0e, (q0e - q0_0) / h, 0.5 * (f0_xb + fxb_e), ntot, h, cp)
    a1 = drx1 * max(non1 - q0e, 0.0)
    # rates at the end position for the next step's linear model
    f, wd, k11, k12, k21, k22 = cp[CP_F], cp[CP_W], cp[CP_K11], cp[CP_K12], cp[CP_K21], cp[CP_K22]
    nmax = 0.0
    sums = np.zeros(6)           # F0, F1, L0, L1, M0, M1 (times dx at the end)
    for j in range(j0, j1 + 1):
        xi = (kb + j) * dx
        n = z_new[b + NH + j]
        beta = B.attachment(xi + s1, f, wd) if abs(xi + s1) <= xs else 0.0
        g = B.detachment(xi + s1, k11, k12, k21, k22)
        sums[0] += beta
        sums[1] += xi * beta
        sums[2] += g * n
        sums[3] += xi * g * n
        sums[4] += n
        sums[5] += xi * n
        nmax = max(nmax, abs(n))
    lo1, hi1 = support_indices(s1, dx, xs, kb)
    thr = cp[CP_DROP] * nmax
    while j0 < lo1 and abs(z_new[b + NH + j0]) < thr:
        sums[4] -= z_new[b + NH + j0]
        sums[5] -= (kb + j0) * dx * z_new[b + NH + j0]
        j0 += 1
    while j1 > hi1 and abs(z_new[b + NH + j1]) < thr:
        sums[4] -= z_new[b + NH + j1]
        sums[5] -= (kb + j1) * dx * z_new[b + NH + j1]
        j1 -= 1
    width = j1 - j0 + 1
    margin = wcap // 8
    if width > wcap - 2 * margin:
        return ST_WINDOW_OVERFLOW
    if j0 < margin or j1 > wcap - 1 - margin:          # re-centre the window in its buffer
        start = (wcap - width) // 2
        shift_j = start - j0
        tmp = z_new[b + NH + j0:b + NH + j1 + 1].copy()
        z_new[b + NH:b + NH + wcap] = 0.0
        for k in range(width):                          # a loop: a slice assignment costs ~5 s of cold compile
            z_new[b + NH + start + k] = tmp[k]
        kb -= shift_j
        j0 += shift_j
        j1 += shift_j
    z_new[b + H_KB], z_new[b + H_JA], z_new[b + H_JB] = kb, j0, j1
    z_new[b + H_LCE], z_new[b + H_LSE] = lce1, lmtc - lce1
    z_new[b + H_M0], z_new[b + H_M1] = sums[4] * dx, sums[5] * dx
    z_new[b + H_F0], z_new[b + H_F1] = sums[0] * dx, sums[1] * dx
    z_new[b + H_L0], z_new[b + H_L1] = sums[2] * dx, sums[3] * dx
    z_new[b + H_A], z_new[b + H_NON], z_new[b + H_DRX] = a1, non1, drx1
    z_new[b + H_WMAX] = max(z[b + H_WMAX], width)
    z_new[b + H_FREE_MIN] = min(z[b + H_FREE_MIN], non1 - sums[4] * dx)
    return ST_OK


@njit(ADVANCE_SIG, cache=True)
def advance(t0, y0, t1, y1, z, z_new, stim, sp, mp, cp, ip):
    """Filaments, exact update of every window bin over the accepted step, lce from force balance, window upkeep."""
    wcap = int(cp[CP_WCAP])
    lmtc, _, _ = muscle_geometry(y1, mp)
    lcerel1 = np.empty(NM)
    for m in range(NM):
        lcerel1[m] = z[block(m, wcap) + H_LCE] / mp[m, P.MP_LCEOPT]
    wq = np.zeros(80)
    q1 = active_state(y1, lcerel1, mp, ip, wq)
    z_new[Z_T0] = t1
    for m in range(NM):
        status = muscle_advance(m, t0, t1, z, z_new, lmtc[m], q1[m], mp, cp, ip)
        if status != ST_OK:
            return status
    return ST_OK


def discrete_steady(cp, dx, xs):
    """Isometric steady state at N_tot = 1 on the bins k dx in the support: (xi, n, N_on, DRX, F_XB)."""
    from ..biophysical_fit import steady_a
    k = np.arange(int(np.floor(-xs / dx)), int(np.ceil(xs / dx)) + 1)
    xi = k * dx
    beta = np.array([B.attachment(x, cp[CP_F], cp[CP_W]) if abs(x) <= xs else 0.0 for x in xi])
    g = np.array([B.detachment(x, cp[CP_K11], cp[CP_K12], cp[CP_K21], cp[CP_K22]) for x in xi])
    shape = beta / g
    p0, p1 = shape.sum() * dx, (xi * shape).sum() * dx
    if cp[CP_CONS] > 0.5:
        from ..errors import ConfigError
        raise ConfigError("biophysical.thick: the full model in the jump supports only 'non-conserving'")
    a = steady_a(p0, p1, cp[CP_PS], cp[CP_CA], cp[CP_KON], cp[CP_KOFF], cp[CP_KCOOP], cp[CP_J1], cp[CP_J2], cp[CP_JF])
    fxb = a * (p1 + cp[CP_PS] * p0)
    kp = B.recruitment(fxb, 1.0, cp[CP_J1], cp[CP_JF])
    drx = kp / (kp + cp[CP_J2])
    non = a / drx + a * p0
    return k, a * shape, non, drx, fxb, a


def setup(config, arrays, init):
    """Window around the isometric distribution at N_tot = a0 = q0 f_L(lcerel0) (a0 times the N_tot = 1 one)."""
    bc = config.biophysical
    mp, ip = arrays.mp, arrays.ip
    wcap = bc.jump_window
    cp = np.zeros(CP_MUS + MB * NM)
    cp[:18] = filament_cp(bc, load_bp(config))
    if bc.thin != "dynamic":
        from ..errors import ConfigError
        raise ConfigError("biophysical.thin: the full model in the jump supports only 'dynamic'")
    xs = max(bc.x_support, 9.0 * bc.w)
    cp[CP_DX], cp[CP_DROP], cp[CP_NCORR], cp[CP_WCAP], cp[CP_TRAVEL], cp[CP_XSUP] = (
        bc.jump_dx, bc.jump_drop, bc.jump_corrector, wcap, bc.jump_max_travel, xs)
    dx = bc.jump_dx
    k, n1, non1, drx1, fxb1, a_1 = discrete_steady(cp, dx, xs)
    xi = k * dx
    beta = np.array([B.attachment(x, cp[CP_F], cp[CP_W]) if abs(x) <= xs else 0.0 for x in xi])
    g = np.array([B.detachment(x, cp[CP_K11], cp[CP_K12], cp[CP_K21], cp[CP_K22]) for x in xi])
    z = np.zeros(1 + NM * (NH + wcap))
    if k.size > wcap // 2:
        from ..errors import ConfigError
        raise ConfigError(f"biophysical.jump_window: expected at least {2 * k.size} bins at this jump_dx")
    for m in range(NM):
        lce_opt = mp[m, P.MP_LCEOPT]
        lce0 = float(init.lcerel[m]) * lce_opt
        fl = force_length(float(init.lcerel[m]), mp[m, P.MP_WIDTH], ip[P.IP_FL], mp[m, P.MP_FL_FLOOR])
        a0 = max(float(init.q[m]) * fl, B.NTOT_MIN)
        n0 = a0 * n1
        base = CP_MUS + MB * m
        cp[base + M_KF], cp[base + M_LCE_INIT] = mp[m, P.MP_FMAX] / fxb1, lce0
        b = 1 + m * (NH + wcap)
        start = (wcap - k.size) // 2
        z[b + NH + start:b + NH + start + k.size] = n0
        lmtc0 = lce0 + (mp[m, P.MP_LSE0] + np.sqrt(max(init.fse[m], 0.0) / mp[m, P.MP_KSE]))
        header = {H_KB: k[0] - start, H_JA: start, H_JB: start + k.size - 1, H_LCE: lce0, H_LSE: lmtc0 - lce0,
                  H_M0: n0.sum() * dx, H_M1: np.sum(xi * n0) * dx, H_F0: beta.sum() * dx, H_F1: np.sum(xi * beta) * dx,
                  H_L0: np.sum(g * n0) * dx, H_L1: np.sum(xi * g * n0) * dx, H_A: a0 * a_1, H_NON: a0 * non1,
                  H_DRX: drx1, H_WMAX: k.size, H_FREE_MIN: a0 * non1 - n0.sum() * dx}
        for key, value in header.items():
            z[b + key] = value
    return CESetup(cp, np.zeros(0), z, extra_columns=(("Q0", W_Q0), ("DRX", W_DRX)), max_step=bc.jump_max_step)


def summarize(y, z, ce_setup):
    """Per muscle at the stop: Q0, N_on, DRX, the smallest N_on - Q0 over the run and the widest window (bins)."""
    wcap = int(ce_setup.cp[CP_WCAP])
    b = [1 + m * (NH + wcap) for m in range(NM)]
    return {"Q0_stop": tuple(float(z[i + H_M0]) for i in b), "Non_stop": tuple(float(z[i + H_NON]) for i in b),
            "DRX_stop": tuple(float(z[i + H_DRX]) for i in b),
            "free_min": tuple(float(z[i + H_FREE_MIN]) for i in b),
            "window_max": tuple(int(z[i + H_WMAX]) for i in b)}
