"""The parts of every CE kernel's rhs that do not depend on the CE model, and the one composition of the jump.

Muscle geometry from the skeleton state, activation, and the skeleton's response to the SEE forces
(joint moments, heel contact, segment accelerations, COM and toe reaction); docs/model.md §2-§6.
`compose_jump` is the jump's rhs built from a CE model's per-muscle functions (docs/model.md §10): every
ce_*.py kernel is that one call, inlined at Numba-IR level (so the CE's functions are direct calls and the
kernel stays cacheable). The rhs allocates nothing: it works in the caller's flat scratch vector ws (no views), and
the helpers are forceinline=True (LLVM alwaysinline, typed once), so a kernel's rhs is one function (docs/model.md §8).
"""
import math

import numpy as np
from numba import njit

from ..model import (
    activation as act,
    numba_cache,  # noqa: F401  (before any cached @njit; docs/model.md §8)
    params as P,
)
from ..model.geometry import mtc_kinematics
from ..model.skeleton import heel_moment
from ..model.tendon import spring_force, spring_stiffness
from ..model.trig import sincos
from .layout import (
    NM,
    NO_REFCOUNT,
    W_COMVX,
    W_COMVY,
    W_COMX,
    W_COMY,
    W_FX,
    W_FY,
    W_LMTC,
    W_MOM,
    W_Q,
    W_STIM,
    Y_GAMMA,
    Y_PHI,
    Y_PHID,
)


@njit(cache=True)
def muscle_geometry(y, mp):
    """MTC lengths (m), MTC velocities (m/s) and moment arms (3x6, m/rad) from the skeleton state."""
    return mtc_kinematics(y[Y_PHI:Y_PHI + 4], y[Y_PHID:Y_PHID + 4], mp)


@njit(cache=True, **NO_REFCOUNT)
def mtc_springs(lmtc, lce, mp, ip, m):
    """(F_SE, k_SE, F_PE, k_PE) of muscle m at CE length lce (N, N/m); PEE terms 0 when it is off; docs/model.md §4."""
    lse = lmtc - lce
    fse = spring_force(lse, mp[m, P.MP_LSE0], mp[m, P.MP_KSE])
    kse = spring_stiffness(lse, mp[m, P.MP_LSE0], mp[m, P.MP_KSE])
    if ip[P.IP_PEE] != 1:
        return fse, kse, 0.0, 0.0
    return fse, kse, spring_force(lce, mp[m, P.MP_LPE0], mp[m, P.MP_KPE]), spring_stiffness(lce, mp[m, P.MP_LPE0],
                                                                                            mp[m, P.MP_KPE])


@njit(cache=True)
def active_state(y, lcerel, mp, ip, w):
    """q per muscle from gamma (Lemaire or Hatze, docs/model.md §5; Hatze needs lcerel); stored in w."""
    active_state_into(y, lcerel, mp, ip, w, np.int64(0))   # the type compose_jump passes: one compile
    return w[W_Q:W_Q + NM].copy()


@njit(cache=True, forceinline=True, **NO_REFCOUNT)
def active_state_into(y, lcerel, mp, ip, w, k0=0):
    """q per muscle from gamma into w (no allocation); lcerel of muscle m at lcerel[k0 + m]."""
    for m in range(NM):
        gamma = y[Y_GAMMA + m]
        if ip[P.IP_ACTIVATION] == P.ACT_LEMAIRE:
            w[W_Q + m] = act.lemaire_q(gamma, mp[m, P.MP_ACT_K], mp[m, P.MP_ACT_N], mp[m, P.MP_QMIN])
        else:
            rho = act.hatze_rho(lcerel[k0 + m], mp[m, P.MP_GETAL], mp[m, P.MP_RLDAK], mp[m, P.MP_INTS])
            w[W_Q + m] = act.hatze_q(gamma, rho, mp[m, P.MP_Q0_HATZE], mp[m, P.MP_EXPHAT])


@njit(cache=True, forceinline=True, **NO_REFCOUNT)
def activation_rates(y, stim, mp, ip, dy, w):
    """dgamma/dt per muscle into dy (Lemaire or Hatze form); STIM stored in w."""
    for m in range(NM):
        gamma = y[Y_GAMMA + m]
        if ip[P.IP_ACTIVATION] == P.ACT_LEMAIRE:
            dy[Y_GAMMA + m] = act.lemaire_dgamma(stim[m], gamma, mp[m, P.MP_TAU_ACT], mp[m, P.MP_TAU_DEACT])
        else:
            dy[Y_GAMMA + m] = act.hatze_dgamma(stim[m], gamma, mp[m, P.MP_RM], mp[m, P.MP_CA_MAX])
        w[W_STIM + m] = stim[m]


# scratch of one rhs call: lmtc, vmtc, r (3 x NM), fse, lcerel, then the skeleton's (cos, sin, moments, the
# generalised forces, the mass matrix, its Cholesky factor, phidd), then the derivative's support a CE may report
# (a count and up to MAX_DY_RANGES [start, stop) pairs of y indices; count 0: anywhere; docs/model.md §8)
WS_LMTC, WS_VMTC, WS_R, WS_FSE, WS_LCEREL, WS_SKEL = 0, NM, 2 * NM, 5 * NM, 6 * NM, 7 * NM
SK_C, SK_S, SK_MOM, SK_B, SK_MM, SK_L, SK_ACC = (WS_SKEL + k for k in (0, 4, 8, 12, 16, 32, 48))
MAX_DY_RANGES = 2 * NM + 1
WS_N_DY = WS_SKEL + 52
WS_DY = WS_N_DY + 1
N_WS = WS_DY + 2 * MAX_DY_RANGES


@njit(cache=True, forceinline=True, **NO_REFCOUNT)
def skeleton_rates(y, sp, ip, dy, w, ws):
    """dphi/dt, dphid/dt into dy from the SEE forces; moments, COM and toe reaction into w (docs/model.md §2, §3).

    F_SE, moment arms and lmtc are read from the flat scratch ws (WS_FSE, WS_R, WS_LMTC), and the skeleton's own
    52 floats follow at WS_SKEL (no views, no allocation). One fused pass of the equations of
    model.skeleton.segment_accelerations and com_kinematics (the same operations in the same order):
    M phidd = c + Q_g + Q_M with M_jk = K_jk cos(phi_j - phi_k) + I_j delta_jk, solved by Cholesky.
    """
    g, mtot = sp[P.SP_G], sp[P.SP_MTOT]
    for k in range(4):
        ws[SK_S + k], ws[SK_C + k] = sincos(y[Y_PHI + k])      # within 1 ulp of libm's, ~half the cost (§2)
        ws[SK_MOM + k] = 0.0
    if ip[P.IP_HEEL] == 1:
        ws[SK_MOM] = heel_moment(y[Y_PHI], y[Y_PHID], sp[P.SP_HEEL_ANGLE], sp[P.SP_HEEL_K], sp[P.SP_HEEL_C])
    if ip[P.IP_MUSCLE_FORCES] == 1:
        for j in range(3):       # M_j = -sum_m r_jm F_SE,m (docs/model.md §3)
            acc = 0.0
            for m in range(NM):
                acc -= ws[WS_R + NM * j + m] * ws[WS_FSE + m]
            ws[SK_MOM + 1 + j] = acc
    for j in range(4):
        cj, sj = ws[SK_C + j], ws[SK_S + j]
        vf = 0.0                 # velocity forces sum_k K_jk sin(phi_k - phi_j) phid_k^2
        for k in range(4):
            kjk = sp[P.SP_K + 4 * j + k]
            ck, sk = ws[SK_C + k], ws[SK_S + k]
            vf += kjk * (sk * cj - ck * sj) * y[Y_PHID + k] ** 2
            ws[SK_MM + 4 * j + k] = kjk * (cj * ck + sj * sk)
        ws[SK_MM + 5 * j] += sp[P.SP_I + j]
        ws[SK_B + j] = vf + (-g * cj * sp[P.SP_GK + j] + ws[SK_MOM + j] - (ws[SK_MOM + j + 1] if j < 3 else 0.0))
    cholesky_solve4(ws, SK_MM, SK_L, SK_B, SK_ACC)
    comx = comy = comvx = comvy = comax = comay = 0.0
    for k in range(4):
        G, ck, sk, pd, pdd = sp[P.SP_GK + k], ws[SK_C + k], ws[SK_S + k], y[Y_PHID + k], ws[SK_ACC + k]
        comx += G * ck
        comy += G * sk
        comvx -= G * sk * pd
        comvy += G * ck * pd
        comax += G * (-sk * pdd - ck * pd ** 2)
        comay += G * (ck * pdd - sk * pd ** 2)
        dy[Y_PHI + k] = pd
        dy[Y_PHID + k] = pdd
        w[W_MOM + k] = ws[SK_MOM + k]
    w[W_FX] = mtot * (comax / mtot)
    w[W_FY] = mtot * (comay / mtot + g)
    w[W_COMX], w[W_COMY], w[W_COMVX], w[W_COMVY] = comx / mtot, comy / mtot, comvx / mtot, comvy / mtot
    for mu in range(NM):
        w[W_LMTC + mu] = ws[WS_LMTC + mu]


@njit(cache=True, forceinline=True, **NO_REFCOUNT)
def cholesky_solve4(ws, mm, lo, b, x):
    """Solve the 4x4 SPD system ws[mm] x = ws[b] into ws[x] (row-major blocks of flat ws; model.skeleton.solve_spd4)."""
    for j in range(4):
        s = ws[mm + 5 * j]
        for k in range(j):
            s -= ws[lo + 4 * j + k] * ws[lo + 4 * j + k]
        ws[lo + 5 * j] = math.sqrt(s)
        for i in range(j + 1, 4):
            s = ws[mm + 4 * i + j]
            for k in range(j):
                s -= ws[lo + 4 * i + k] * ws[lo + 4 * j + k]
            ws[lo + 4 * i + j] = s / ws[lo + 5 * j]
    for i in range(4):
        s = ws[b + i]
        for k in range(i):
            s -= ws[lo + 4 * i + k] * ws[x + k]
        ws[x + i] = s / ws[lo + 5 * i]
    for i in range(3, -1, -1):
        s = ws[x + i]
        for k in range(i + 1, 4):
            s -= ws[lo + 4 * k + i] * ws[x + k]
        ws[x + i] = s / ws[lo + 5 * i]


@njit(cache=True, forceinline=True, **NO_REFCOUNT)
def mtc_kinematics_ws(y, mp, ws):
    """model.geometry.mtc_kinematics_into on the skeleton state y, into ws[WS_LMTC], ws[WS_VMTC], ws[WS_R] (same operations)."""
    for m in range(NM):
        ws[WS_LMTC + m] = 0.0
        ws[WS_VMTC + m] = 0.0
    for j in range(3):
        rel = y[Y_PHI + j + 1] - y[Y_PHI + j]
        rel_d = y[Y_PHID + j + 1] - y[Y_PHID + j]
        for m in range(NM):
            a1, a2 = mp[m, P.MP_A1 + j], mp[m, P.MP_A2 + j]
            r = a1 + 2.0 * a2 * rel
            ws[WS_R + NM * j + m] = r
            ws[WS_LMTC + m] += mp[m, P.MP_A0 + j] + (a1 + a2 * rel) * rel
            ws[WS_VMTC + m] += r * rel_d


@njit(inline="always")
def compose_jump(muscle_lcerel, muscle_rhs, t, y, z, stim, sp, mp, cp, ip, dy, w, ws):
    """The jump's rhs from a CE's per-muscle functions: geometry, lcerel, q, each muscle, activation, skeleton.

    Everything goes through one flat scratch vector indexed by offsets (no array views: each view would cost a
    reference count pair per call).
    """
    mtc_kinematics_ws(y, mp, ws)
    for m in range(NM):
        ws[WS_LCEREL + m] = muscle_lcerel(m, y, z, mp, cp)
    active_state_into(y, ws, mp, ip, w, np.int64(WS_LCEREL))   # np.int64: one compile, not one per literal
    for m in range(NM):
        ws[WS_FSE + m] = muscle_rhs(m, t, y, z, ws[WS_LMTC + m], ws[WS_VMTC + m], w[W_Q + m], mp, cp, ip, dy, w)
    activation_rates(y, stim, mp, ip, dy, w)
    skeleton_rates(y, sp, ip, dy, w, ws)
