"""The fast Huxley-type CE kernel: a moving window of bins, exact exponential updates, algebraic lce.

Same model as `ce_huxley` (docs/model.md §11; Lemaire et al. 2016; van Soest et al. 2019), other
numerics (docs/model.md §11.2):
- bins at material coordinates xi_k = k dx that move with the filaments, x_k = xi_k + S(lce) with
  S = sf (lce - lce_init)/lce_opt (D.1); only a window of them is stored: bins enter with n = 0 and
  leave when outside the support of f and below `fast_drop` times the largest n, the dropped sum n
  and sum x n being kept (D.2); a window above its capacity stops with window_overflow;
- after each accepted step every bin is advanced exactly over the step by the two-point Magnus
  (Gauss-Legendre) exponential update along the straight path of the CE length (D.3):
      n(t1) = exp(-B) n(t0) + alpha phi(B),  phi(B) = (1 - e^-B)/B,
      B = h/2 (k_1 + k_2), alpha = h/2 (a_1 f_1 + a_2 f_2) + sqrt(3)/12 h^2 (k_1 a_2 f_2 - k_2 a_1 f_1),
  with k = f + g and a = q f_L at the two Gauss points; denormal-size n are flushed to 0;
- the CE length is not an ODE state: F_CE = k_f (M1 + S(lce) M0) is linear in lce for given moments
  M0 = sum n, M1 = sum xi n, so force balance F_SE(L_MTC - lce) = F_CE(lce) + F_PE(lce) is one
  monotone, piecewise quadratic scalar equation (A.7, D.4), solved in closed form (Newton with bisection
  safeguard where both springs are taut or the CE is force-free);
- coupling to the skeleton integrator: within a step the moments evolve linearly with their kinetic
  rates at the step start, dM_j/dt = a F_j - L_j (F_j = sum xi^j f, L_j = sum xi^j (f + g) n), a at
  the mid-point; the bins are then advanced exactly by `advance` with the end length predicted from
  that model and corrected `fast_corrector` times from the updated bins. The step is limited to
  `fast_max_step`. z holds the window and the moments at the step start, so a rejected adaptive step
  leaves it untouched.
Force-free rule (no bridges, both springs slack): the CE follows the MTC, keeping the SEE length.
"""
import math

import numpy as np
from numba import njit

from ..model import (
    activation as act,
    numba_cache,  # noqa: F401  (before any cached @njit; docs/model.md §8)
    params as P,
)
from ..model.hill import force_length
from ..model.huxley import HuxleyRates, n_iso_vec, rate_f, rate_g, rates_fused
from ..model.tendon import spring_force, spring_stiffness
from .body import compose_jump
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
    Y_GAMMA,
    Y_PHI,
    Y_WORK,
)
from .lce_balance import flush, solve_lce_closed
from .registry import CESetup

# cp: rates and numerics, then per muscle [k_f, iso, lce_init, lce_opt]
CP_F1, CP_G1, CP_G2, CP_G3, CP_EPS, CP_SF, CP_DX, CP_DROP, CP_NCORR, CP_WCAP, CP_TRAVEL = range(11)
CP_MUS, MB = 11, 4
M_KF, M_ISO, M_LCE_INIT, M_LCEOPT = range(MB)
# z: the step-start time, then per muscle a header and the window buffer
Z_T0 = 0
(H_KB, H_JA, H_JB, H_LCE, H_LSE, H_M0, H_M1, H_F0, H_F1, H_L0, H_L1, H_A, H_D, H_DETACH, H_DROP_N,
 H_DROP_XN, H_DROP_MAX, H_WMAX, H_AMAX) = range(19)
NH = 19
W_DETACH, W_BALANCE = W_EXTRA, W_EXTRA + 6
GAUSS = math.sqrt(3.0) / 6.0
MAGNUS = math.sqrt(3.0) / 12.0


@njit(cache=True)
def block(m, wcap):
    """Offset of muscle m's block in z."""
    return 1 + m * (NH + wcap)


@njit(cache=True, forceinline=True, **NO_REFCOUNT)
def ce_force_coefficients(kf, sf, lce_opt, lce_init, m0, m1):
    """F_CE = A + B lce for moments M0 = sum n, M1 = sum xi n: A = k_f (M1 - sf lce_init M0/lce_opt), B = k_f sf M0/lce_opt."""
    B = kf * sf * m0 / lce_opt
    return kf * m1 - B * lce_init, B


@njit(cache=True, forceinline=True, **NO_REFCOUNT)
def muscle_lcerel(m, y, z, mp, cp):
    """lcerel of muscle m (its CE length at the step start, in z)."""
    return z[block(m, int(cp[CP_WCAP])) + H_LCE] / mp[m, P.MP_LCEOPT]


@njit(cache=True, forceinline=True, **NO_REFCOUNT)
def muscle_rhs(m, t, y, z, lmtc, vmtc, q, mp, cp, ip, dy, w):
    """Muscle m within a step: moments linear from the step start, lce algebraic; CE work rate, w; returns F_SE (N)."""
    wcap = int(cp[CP_WCAP])
    sf = cp[CP_SF]
    dt0 = t - z[Z_T0]
    b = block(m, wcap)
    base = CP_MUS + MB * m
    kf, lce_init, lce_opt = cp[base + M_KF], cp[base + M_LCE_INIT], mp[m, P.MP_LCEOPT]
    lcerel = z[b + H_LCE] / lce_opt
    fl0 = force_length(lcerel, mp[m, P.MP_WIDTH], ip[P.IP_FL], mp[m, P.MP_FL_FLOOR])
    a_mid = 0.5 * (z[b + H_A] + q * fl0)
    dm0 = a_mid * z[b + H_F0] - z[b + H_L0]
    dm1 = a_mid * z[b + H_F1] - z[b + H_L1]
    m0 = z[b + H_M0] + dt0 * dm0
    m1 = z[b + H_M1] + dt0 * dm1
    A, B = ce_force_coefficients(kf, sf, lce_opt, lce_init, m0, m1)
    lse0, kse = mp[m, P.MP_LSE0], mp[m, P.MP_KSE]
    lpe0, kpe = mp[m, P.MP_LPE0], (mp[m, P.MP_KPE] if ip[P.IP_PEE] == 1 else 0.0)
    lce = solve_lce_closed(lmtc, A, B, lse0, kse, lpe0, kpe, z[b + H_LCE], z[b + H_LSE])
    fse = spring_force(lmtc - lce, lse0, kse)
    fpe = spring_force(lce, lpe0, kpe)
    fce = A + B * lce
    # instantaneous velocity from the time derivative of the force balance (A.6 with these moments)
    kse_l = spring_stiffness(lmtc - lce, lse0, kse)
    kpe_l = spring_stiffness(lce, lpe0, kpe)
    shift = sf * (lce - lce_init) / lce_opt
    den = kse_l + B + kpe_l
    lcedot = (kse_l * vmtc - kf * (dm1 + shift * dm0)) / den if den > 0.0 else vmtc
    dy[Y_WORK + m] = -fce * lcedot
    w[W_LCEREL + m] = lce / lce_opt
    w[W_VCEREL + m] = lcedot / lce_opt
    w[W_FSE + m] = fse
    w[W_FCE + m] = fce
    w[W_FPE + m] = fpe
    w[W_DETACH + m] = z[b + H_D] / cp[base + M_ISO]
    w[W_BALANCE + m] = fse - fce - fpe
    return fse


@njit(RHS_SIG, cache=True, **NO_REFCOUNT)
def rhs(t, y, z, stim, sp, mp, cp, ip, dy, w, ws):
    """The jump: skeleton and activation with the per-muscle CE functions (moments from the step start)."""
    compose_jump(muscle_lcerel, muscle_rhs, t, y, z, stim, sp, mp, cp, ip, dy, w, ws)


@njit(cache=True, **NO_REFCOUNT)
def support_indices(shift, dx, eps, kb):
    """Window positions j (k = kb + j) whose bins lie in the support [-eps, 1 + eps] of f at this shift."""
    return int(math.floor((-eps - shift) / dx)) - kb, int(math.ceil((1.0 + eps - shift) / dx)) - kb


@njit(cache=True, forceinline=True, **NO_REFCOUNT)
def magnus_update(n, xa, xb, aa, ab, hs, f1, g1, g2, g3, eps):
    """One bin over one sub-step: the two-point Magnus update with Gauss points at xa, xb (h), sources aa, ab (D.3)."""
    fa, ga = rates_fused(xa, f1, g1, g2, g3, eps)
    fb, gb = rates_fused(xb, f1, g1, g2, g3, eps)
    ka = fa + ga
    kb_ = fb + gb
    big = 0.5 * hs * (ka + kb_)
    if fa == 0.0 and fb == 0.0:                   # both Gauss points in a tail: alpha = 0, the same value exactly
        return flush(math.exp(-big) * n)
    alpha = 0.5 * hs * (aa * fa + ab * fb) + MAGNUS * hs * hs * (ka * ab * fb - kb_ * aa * fa)
    e = math.exp(-big)
    phi = (1.0 - e) / big if big > 1e-12 else 1.0 - 0.5 * big
    return flush(e * n + alpha * phi)


@njit(cache=True, **NO_REFCOUNT)
def tail_decay(x0, x1, h, g1, g2, g3, eps):
    """int g dt over a step on which the bin moves linearly from x0 to x1 (h) inside one quadratic tail (f = 0).

    Exact: the mean of u^2 along a straight path is (u0^2 + u0 u1 + u1^2)/3 (the sub-stepped two-point
    Gauss rule gives the same, it is exact for quadratics).
    """
    if x1 < -eps:
        u0, u1, gs = x0 + eps, x1 + eps, g2
    else:
        u0, u1, gs = x0 - 1.0 - eps, x1 - 1.0 - eps, g3
    return h * gs * (1.0 + (u0 * u0 + u0 * u1 + u1 * u1) / 3.0)


@njit(cache=True, **NO_REFCOUNT)
def tail_factors(k, step, dx, s0, ds, h, g1, g2, g3, eps):
    """exp(-E_k) for tail bin k (E = tail_decay), the ratio exp(E_k - E_(k+step)) and the ratio's own factor.

    E is quadratic in k: E_(k+1) - E_k = h g (dx (u0 + u1) + dx^2) with u0, u1 of bin k, second difference
    2 h g dx^2, so the next factors are products (step = -1 walks the left tail, +1 the right tail, both away
    from the support, where E grows and the factors fall).
    """
    x0 = k * dx + s0
    if x0 + max(ds, 0.0) < -eps:
        u0, gs = x0 + eps, g2
    else:
        u0, gs = x0 - 1.0 - eps, g3
    u1 = u0 + ds
    fac = math.exp(-tail_decay(x0, x0 + ds, h, g1, g2, g3, eps))
    c = h * gs * dx
    if step > 0:
        rat = math.exp(-c * (u0 + u1 + dx))
    else:
        rat = math.exp(c * (u0 + u1 - 3.0 * dx) + 2.0 * c * dx)
    return fac, rat, math.exp(-2.0 * c * dx)


@njit(cache=True, **NO_REFCOUNT)
def sweep(n_old, n_new, j0, j1, ja, jb, kb, dx, s0, s1, a0, a1, h, max_travel, f1, g1, g2, g3, eps):
    """Advance window bins j0..j1 (k = kb + j) over a step along x = xi + s, s0 -> s1, a0 -> a1; returns (M0, M1).

    Bins outside the occupied range ja..jb enter with n = 0 (they were never inside the support). The step
    is split into equal sub-steps so that no bin travels more than max_travel (h) in one (D.3). Two kinds of
    bins share work (same update, to rounding): a bin that stays on the plateau eps <= x <= 1 - eps of f
    (f = f1, g = g1) takes the composed affine map of the sub-steps, common to all of them; a bin that
    stays in one quadratic tail of g (f = 0) decays by exp(-int g dt) in closed form (tail_decay).
    """
    return sweep_at(n_old, n_new, 0, j0, j1, ja, jb, kb, dx, s0, s1, a0, a1, h, max_travel, f1, g1, g2, g3, eps)


@njit(cache=True, **NO_REFCOUNT)
def sweep_at(n_old, n_new, off, j0, j1, ja, jb, kb, dx, s0, s1, a0, a1, h, max_travel, f1, g1, g2, g3, eps):
    """`sweep` on the bins n[off + j] of the whole z vectors (no array views)."""
    n_sub = max(1, int(math.ceil(abs(s1 - s0) / max_travel)))
    hs = h / n_sub
    ds = s1 - s0
    smin, smax = min(s0, s1), max(s0, s1)
    # the plateau map n -> pe n + pc over the whole step; every sub-step on the plateau has the same B = hs (f1 + g1)
    ka = f1 + g1
    big = hs * ka
    e = math.exp(-big)
    phi = (1.0 - e) / big if big > 1e-12 else 1.0 - 0.5 * big
    plateau_ok = eps > 0.0 and f1 != 0.0              # where magnus_update's plateau rates are (f1, g1), f1 != 0
    pe, pc = 1.0, 0.0
    inv_sub = 1.0 / n_sub
    for i in range(n_sub):
        th1 = (i + 0.5 - GAUSS) * inv_sub
        th2 = (i + 0.5 + GAUSS) * inv_sub
        aa = a0 + th1 * (a1 - a0)
        ab = a0 + th2 * (a1 - a0)
        alpha = 0.5 * hs * f1 * (aa + ab) + MAGNUS * hs * hs * ka * f1 * (ab - aa)
        pe = e * pe
        pc = e * pc + alpha * phi
    # the tails: contiguous runs j0..jl (x < -eps all step) and jr..j1 (x > 1 + eps all step), decayed by a
    # recurrence on exp(-int g dt), which is quadratic in j (tail_factors)
    jl = min(j1, int(math.ceil((-eps - smax) / dx)) - kb - 1)
    while jl >= j0 and (kb + jl) * dx + smax >= -eps:
        jl -= 1
    jr = max(j0, int(math.floor((1.0 + eps - smin) / dx)) - kb + 1)
    while jr <= j1 and (kb + jr) * dx + smin <= 1.0 + eps:
        jr += 1
    jr = max(jr, jl + 1)
    m0 = 0.0
    m1 = 0.0
    if jl >= j0:
        fac, rat, q = tail_factors(kb + jl, np.int64(-1), dx, s0, ds, h, g1, g2, g3, eps)
        for j in range(jl, j0 - 1, -1):
            n = flush(n_old[off + j] * fac) if ja <= j <= jb else 0.0
            fac *= rat
            rat *= q
            n_new[off + j] = n
            m0 += n
            m1 += (kb + j) * dx * n
    if jr <= j1:
        fac, rat, q = tail_factors(kb + jr, np.int64(1), dx, s0, ds, h, g1, g2, g3, eps)
        for j in range(jr, j1 + 1):
            n = flush(n_old[off + j] * fac) if ja <= j <= jb else 0.0
            fac *= rat
            rat *= q
            n_new[off + j] = n
            m0 += n
            m1 += (kb + j) * dx * n
    for j in range(max(j0, jl + 1), min(j1, jr - 1) + 1):
        xi = (kb + j) * dx
        n = n_old[off + j] if ja <= j <= jb else 0.0
        xlo, xhi = xi + smin, xi + smax
        if eps > 0.0 and xlo >= eps and xhi <= 1.0 - eps:
            n = flush(pe * n + pc)
        else:
            for i in range(n_sub):
                th1 = (i + 0.5 - GAUSS) * inv_sub
                th2 = (i + 0.5 + GAUSS) * inv_sub
                xa, xb = xi + s0 + th1 * ds, xi + s0 + th2 * ds
                aa, ab = a0 + th1 * (a1 - a0), a0 + th2 * (a1 - a0)
                if plateau_ok and eps <= xa <= 1.0 - eps and eps <= xb <= 1.0 - eps:
                    # both Gauss points on the plateau: magnus_update with f = f1, g = g1, its exponential (the
                    # plateau map's e and phi: the same B) shared
                    alpha = 0.5 * hs * (aa * f1 + ab * f1) + MAGNUS * hs * hs * (ka * ab * f1 - ka * aa * f1)
                    n = flush(e * n + alpha * phi)
                else:
                    n = magnus_update(n, xa, xb, aa, ab, hs, f1, g1, g2, g3, eps)
        n_new[off + j] = n
        m0 += n
        m1 += xi * n
    return m0, m1


@njit(cache=True, **NO_REFCOUNT)
def end_sums(nv, off, j0, j1, kb, dx, s1, f1, g1, g2, g3, eps):
    """Sums over window bins j0..j1 (n = nv[off + j], x = k dx + s1): F_0,1 = sum xi^j f, L_0,1 = sum xi^j (f + g) n,
    sum g n, M_0,1 = sum xi^j n and max |n| (A.3 rates at the end positions).

    The bins are walked in order through the five pieces of the rates (left tail, blend, plateau, blend, right
    tail; the same comparisons as `rates_fused`), so only the blends evaluate a cosine and the tails and the plateau
    take their constant or quadratic rates without a branch per bin; equal to summing `rates_fused` to rounding.
    """
    sf0 = sf1 = sl0 = sl1 = sd = sm0 = sm1 = nmax = 0.0
    j = j0
    if eps <= 0.0:                                  # unsmoothed rates: no blends, every bin through rates_fused
        for j in range(j0, j1 + 1):
            xi = (kb + j) * dx
            n = nv[off + j]
            f, g = rates_fused(xi + s1, f1, g1, g2, g3, eps)
            sf0 += f
            sf1 += xi * f
            sl0 += (f + g) * n
            sl1 += xi * (f + g) * n
            sd += g * n
            sm0 += n
            sm1 += xi * n
            nmax = max(nmax, abs(n))
        return sf0, sf1, sl0, sl1, sd, sm0, sm1, nmax
    t0 = t1 = 0.0                                   # sum g n and sum xi g n over both tails (f = 0 there)
    while j <= j1:                                  # x < -eps: g = g2 (1 + (x + eps)^2)
        xi = (kb + j) * dx
        x = xi + s1
        if x >= -eps:
            break
        d = x + eps
        n = nv[off + j]
        gn = g2 * (1.0 + d * d) * n
        t0 += gn
        t1 += xi * gn
        sm0 += n
        sm1 += xi * n
        nmax = max(nmax, abs(n))
        j += 1
    pn = pxn = px = 0.0                             # the plateau eps <= x <= 1 - eps: sum n, sum xi n, sum xi
    cnt = 0
    while j <= j1:                                  # the two blends and the plateau
        xi = (kb + j) * dx
        x = xi + s1
        if x >= 1.0 + eps:
            break
        n = nv[off + j]
        if eps <= x <= 1.0 - eps:
            pn += n
            pxn += xi * n
            px += xi
            cnt += 1
        else:
            f, g = rates_fused(x, f1, g1, g2, g3, eps)
            sf0 += f
            sf1 += xi * f
            sl0 += (f + g) * n
            sl1 += xi * (f + g) * n
            sd += g * n
        sm0 += n
        sm1 += xi * n
        nmax = max(nmax, abs(n))
        j += 1
    while j <= j1:                                  # x >= 1 + eps: g = g3 (1 + (x - 1 - eps)^2)
        xi = (kb + j) * dx
        d = xi + s1 - 1.0 - eps
        n = nv[off + j]
        gn = g3 * (1.0 + d * d) * n
        t0 += gn
        t1 += xi * gn
        sm0 += n
        sm1 += xi * n
        nmax = max(nmax, abs(n))
        j += 1
    k = f1 + g1
    sf0 += cnt * f1
    sf1 += f1 * px
    sl0 += k * pn + t0
    sl1 += k * pxn + t1
    sd += g1 * pn + t0
    return sf0, sf1, sl0, sl1, sd, sm0, sm1, nmax


@njit(cache=True, **NO_REFCOUNT)
def muscle_advance(m, t0, t1, z, z_new, lmtc, q1, mp, cp, ip):
    """Muscle m over an accepted step to MTC length lmtc (m) with active state q1: exact bin update, lce, window."""
    f1, g1, g2, g3, eps, sf, dx = cp[CP_F1], cp[CP_G1], cp[CP_G2], cp[CP_G3], cp[CP_EPS], cp[CP_SF], cp[CP_DX]
    wcap = int(cp[CP_WCAP])
    h = t1 - t0
    b = block(m, wcap)
    base = CP_MUS + MB * m
    kf, lce_init, lce_opt = cp[base + M_KF], cp[base + M_LCE_INIT], mp[m, P.MP_LCEOPT]
    lse0, kse = mp[m, P.MP_LSE0], mp[m, P.MP_KSE]
    lpe0, kpe = mp[m, P.MP_LPE0], (mp[m, P.MP_KPE] if ip[P.IP_PEE] == 1 else 0.0)
    kb, ja, jb = int(z[b + H_KB]), int(z[b + H_JA]), int(z[b + H_JB])
    lce0, a0 = z[b + H_LCE], z[b + H_A]
    s0 = sf * (lce0 - lce_init) / lce_opt
    # predictor: the end length of the linear-moment model used by rhs
    fl0 = force_length(lce0 / lce_opt, mp[m, P.MP_WIDTH], ip[P.IP_FL], mp[m, P.MP_FL_FLOOR])
    a_mid = 0.5 * (a0 + q1 * fl0)
    A, B = ce_force_coefficients(kf, sf, lce_opt, lce_init, z[b + H_M0] + h * (a_mid * z[b + H_F0] - z[b + H_L0]),
                                 z[b + H_M1] + h * (a_mid * z[b + H_F1] - z[b + H_L1]))
    lce1 = solve_lce_closed(lmtc, A, B, lse0, kse, lpe0, kpe, lce0, z[b + H_LSE])
    j0 = j1 = np.int64(0)      # not the literal 0, which the first typing pass would compile end_sums for (§8.1)
    for it in range(1 + int(cp[CP_NCORR])):
        s1 = sf * (lce1 - lce_init) / lce_opt
        a1 = q1 * force_length(lce1 / lce_opt, mp[m, P.MP_WIDTH], ip[P.IP_FL], mp[m, P.MP_FL_FLOOR])
        lo0, hi0 = support_indices(s0, dx, eps, kb)
        lo1, hi1 = support_indices(s1, dx, eps, kb)
        j0, j1 = min(ja, lo0, lo1), max(jb, hi0, hi1)
        if j0 < 0 or j1 > wcap - 1:
            return ST_WINDOW_OVERFLOW
        m0, m1 = sweep_at(z, z_new, b + NH, j0, j1, ja, jb, kb, dx, s0, s1,
                       a0, a1, h, cp[CP_TRAVEL], f1, g1, g2, g3, eps)
        A, B = ce_force_coefficients(kf, sf, lce_opt, lce_init, m0, m1)
        lce1 = solve_lce_closed(lmtc, A, B, lse0, kse, lpe0, kpe, lce1, z[b + H_LSE])
    s1 = sf * (lce1 - lce_init) / lce_opt
    a1 = q1 * force_length(lce1 / lce_opt, mp[m, P.MP_WIDTH], ip[P.IP_FL], mp[m, P.MP_FL_FLOOR])
    # rates at the end positions: the kinetic rates of the moments for the next step, and detachment
    sf0, sf1, sl0, sl1, sd, sm0, sm1, nmax = end_sums(z_new, b + NH, j0, j1, kb, dx, s1, f1, g1, g2, g3, eps)
    m0_end = sm0
    # leaving bins: outside the support and negligible, from both ends of the window
    lo1, hi1 = support_indices(s1, dx, eps, kb)
    thr = cp[CP_DROP] * nmax
    drop_n, drop_xn, drop_max = z[b + H_DROP_N], z[b + H_DROP_XN], z[b + H_DROP_MAX]
    while j0 < lo1 and abs(z_new[b + NH + j0]) < thr:
        n = z_new[b + NH + j0]
        xi = (kb + j0) * dx
        drop_n += n
        drop_xn += (xi + s1) * n
        drop_max = max(drop_max, abs(n) / nmax if nmax > 0 else 0.0)
        sm0 -= n
        sm1 -= xi * n
        j0 += 1
    while j1 > hi1 and abs(z_new[b + NH + j1]) < thr:
        n = z_new[b + NH + j1]
        xi = (kb + j1) * dx
        drop_n += n
        drop_xn += (xi + s1) * n
        drop_max = max(drop_max, abs(n) / nmax if nmax > 0 else 0.0)
        sm0 -= n
        sm1 -= xi * n
        j1 -= 1
    width = j1 - j0 + 1
    margin = wcap // 8
    if width > wcap - 2 * margin:
        return ST_WINDOW_OVERFLOW
    if j0 < margin or j1 > wcap - 1 - margin:          # re-centre the window in its buffer
        start = (wcap - width) // 2
        shift_j = start - j0
        order = range(width) if shift_j < 0 else range(width - 1, -1, -1)   # overlapping move, in place
        for k in order:
            z_new[b + NH + start + k] = z_new[b + NH + j0 + k]
        kb -= shift_j
        j0 += shift_j
        j1 += shift_j
    lse1 = lmtc - lce1
    z_new[b + H_KB], z_new[b + H_JA], z_new[b + H_JB] = kb, j0, j1
    z_new[b + H_LCE], z_new[b + H_LSE] = lce1, lse1
    z_new[b + H_M0], z_new[b + H_M1] = sm0, sm1
    z_new[b + H_F0], z_new[b + H_F1], z_new[b + H_L0], z_new[b + H_L1] = sf0, sf1, sl0, sl1
    z_new[b + H_A] = a1
    z_new[b + H_D] = sd
    # detachment over the step from the bins' balance: int sum g n dt = -dM0 + int (a F0 - sum f n) dt (A.2), the
    # smooth attachment terms by the trapezoid rule (sum f n = L0 - D)
    gain = 0.5 * h * ((z[b + H_A] * z[b + H_F0] - (z[b + H_L0] - z[b + H_D])) + (a1 * sf0 - (sl0 - sd)))
    z_new[b + H_DETACH] = z[b + H_DETACH] + (z[b + H_M0] - m0_end + gain) / cp[base + M_ISO]
    z_new[b + H_DROP_N], z_new[b + H_DROP_XN], z_new[b + H_DROP_MAX] = drop_n, drop_xn, drop_max
    z_new[b + H_WMAX] = max(z[b + H_WMAX], width)
    z_new[b + H_AMAX] = max(z[b + H_AMAX], a1)
    return ST_OK


@njit(cache=True, forceinline=True, **NO_REFCOUNT)
def muscle_lmtc(y, mp, m):
    """MTC length of muscle m (m), docs/model.md §3: model.geometry.mtc_kinematics_into's sum, the same operations."""
    lmtc = 0.0
    for j in range(3):
        rel = y[Y_PHI + j + 1] - y[Y_PHI + j]
        a1, a2 = mp[m, P.MP_A1 + j], mp[m, P.MP_A2 + j]
        lmtc += mp[m, P.MP_A0 + j] + (a1 + a2 * rel) * rel
    return lmtc


@njit(cache=True, forceinline=True, **NO_REFCOUNT)
def muscle_q(y, lcerel, mp, ip, m):
    """Active state q of muscle m from gamma (body.active_state_into's formulas; Hatze needs lcerel), docs/model.md §5."""
    gamma = y[Y_GAMMA + m]
    if ip[P.IP_ACTIVATION] == P.ACT_LEMAIRE:
        return act.lemaire_q(gamma, mp[m, P.MP_ACT_K], mp[m, P.MP_ACT_N], mp[m, P.MP_QMIN])
    rho = act.hatze_rho(lcerel, mp[m, P.MP_GETAL], mp[m, P.MP_RLDAK], mp[m, P.MP_INTS])
    return act.hatze_q(gamma, rho, mp[m, P.MP_Q0_HATZE], mp[m, P.MP_EXPHAT])


@njit(ADVANCE_SIG, cache=True, **NO_REFCOUNT)
def advance(t0, y0, t1, y1, z, z_new, stim, sp, mp, cp, ip):
    """Exact update of every window bin over the accepted step, lce from force balance, window upkeep (no allocation)."""
    wcap = int(cp[CP_WCAP])
    z_new[Z_T0] = t1
    for m in range(NM):
        q1 = muscle_q(y1, z[block(m, wcap) + H_LCE] / mp[m, P.MP_LCEOPT], mp, ip, m)
        status = muscle_advance(m, t0, t1, z, z_new, muscle_lmtc(y1, mp, m), q1, mp, cp, ip)
        if status != ST_OK:
            return status
    return ST_OK


def setup(config, arrays, init):
    """Window around the isometric distribution n = q0 f_L f/(f+g) on the fast grid (A.8), moments and rates."""
    hc = config.huxley
    mp, ip = arrays.mp, arrays.ip
    rates = HuxleyRates(hc.f1, hc.g1, hc.g2, hc.g3, hc.eps, hc.sf)
    wcap = hc.fast_window
    cp = np.zeros(CP_MUS + MB * 6)
    cp[:CP_MUS] = (hc.f1, hc.g1, hc.g2, hc.g3, hc.eps, hc.sf, hc.fast_dx, hc.fast_drop, hc.fast_corrector, wcap,
                   hc.fast_max_travel)
    z = np.zeros(1 + 6 * (NH + wcap))
    dx = hc.fast_dx
    for m in range(6):
        k = np.arange(int(np.floor(-hc.eps / dx)) - 1, int(np.ceil((1 + hc.eps) / dx)) + 2)
        xi = k * dx
        niso = n_iso_vec(xi, rates)
        iso = float(np.sum(xi * niso))
        lce_opt = mp[m, P.MP_LCEOPT]
        lce0 = float(init.lcerel[m]) * lce_opt
        fl = force_length(float(init.lcerel[m]), mp[m, P.MP_WIDTH], ip[P.IP_FL], mp[m, P.MP_FL_FLOOR])
        a0 = float(init.q[m]) * fl
        n0 = a0 * niso
        base = CP_MUS + MB * m
        cp[base + M_KF], cp[base + M_ISO], cp[base + M_LCE_INIT], cp[base + M_LCEOPT] = (
            mp[m, P.MP_FMAX] / iso, iso, lce0, lce_opt)
        b = 1 + m * (NH + wcap)
        start = (wcap - k.size) // 2
        z[b + NH + start:b + NH + start + k.size] = n0
        f = np.array([rate_f(x, hc.f1, hc.eps) for x in xi])
        g = np.array([rate_g(x, hc.g1, hc.g2, hc.g3, hc.eps) for x in xi])
        lmtc0 = lce0 + (mp[m, P.MP_LSE0] + np.sqrt(max(init.fse[m], 0.0) / mp[m, P.MP_KSE]))
        header = {H_KB: k[0] - start, H_JA: start, H_JB: start + k.size - 1, H_LCE: lce0, H_LSE: lmtc0 - lce0,
                  H_M0: n0.sum(), H_M1: np.sum(xi * n0), H_F0: f.sum(), H_F1: np.sum(xi * f),
                  H_L0: np.sum((f + g) * n0), H_L1: np.sum(xi * (f + g) * n0), H_A: a0, H_D: np.sum(g * n0),
                  H_WMAX: k.size, H_AMAX: a0}
        for key, value in header.items():
            z[b + key] = value
    return CESetup(cp, np.zeros(0), z, extra_columns=(("detach", W_DETACH), ("balance", W_BALANCE)),
                   max_step=hc.fast_max_step)


def summarize(y, z, ce_setup):
    """detach_total per muscle, and the window bookkeeping (dropped sums, largest dropped n, widest window)."""
    wcap = int(ce_setup.cp[CP_WCAP])
    b = [1 + m * (NH + wcap) for m in range(6)]
    return {"detach_total": tuple(float(z[i + H_DETACH]) for i in b),
            "dropped_n": tuple(float(z[i + H_DROP_N]) for i in b),
            "dropped_max_rel": tuple(float(z[i + H_DROP_MAX]) for i in b),
            "window_max": tuple(int(z[i + H_WMAX]) for i in b),
            "a_max": tuple(float(z[i + H_AMAX]) for i in b)}
