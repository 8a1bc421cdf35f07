"""The biophysical CE in the jump, distribution-moment (DM) form: whole-muscle scaling of the ISB 2025 tutorial model.

Model (docs/model.md §14; Ting et al. ISB 2025 tutorial Part 2 whole-muscle scaling, Zahalak 1981 closure): per
muscle the thin filament N_on, the three moments Q0, Q1, Q2 and the thick filament DRX of §13.3-§13.5, driven by
act = q (the jump's active state) at constant calcium `biophysical.ca`, with N_overlap = the Hill f_L(lcerel), so
N_tot = max(q f_L, 1e-6). The myofilament series element is taken rigid (the jump's SEE is the compliance), so
the cross-bridge strain rate is u = gamma_L lce'/lce_opt (h/s, > 0 lengthening). Force F_CE = k_f (Q1 + ps Q0),
k_f = Fmax / F_XB,iso with F_XB,iso the isometric steady state at N_tot = 1: the isometric force at q = 1, f_L = 1
is Fmax, and since the isometric equations are homogeneous of degree 1 in (N_tot, N_on, Q) it is q f_L Fmax at
every q (the Hill CE's). The CE velocity follows from the rate-form constraint with a drift correction
(as ce_huxley_dm):

    lce' = (k_SE L_MTC' - k_f (dQ1/dt + ps dQ0/dt)_iso + beta (F_SE - F_CE - F_PE)) / (k_SE + k_PE + k_f gamma_L Q0 / lce_opt).

Per muscle the y block is [lce (m), N_on, Q0, Q1 (h), Q2 (h^2), DRX]. No state between steps. Trajectory columns
Q0_<m>, DRX_<m>; with biophysical.snapshot_every > 0 the snapshots hold N_on, Q0, DRX at every that many steps.
"""
import numpy as np
from numba import njit

from ..model import (
    biophysical as B,
    numba_cache,  # noqa: F401  (before any cached @njit; docs/model.md §8)
    params as P,
)
from ..model.hill import force_length
from .body import (
    active_state,
    compose_jump,
    mtc_springs,
)
from .layout import (
    ADVANCE_SIG,
    N_SHARED,
    NM,
    NO_REFCOUNT,
    RHS_SIG,
    W_EXTRA,
    W_FCE,
    W_FPE,
    W_FSE,
    W_LCEREL,
    W_VCEREL,
    Y_WORK,
)
from .registry import CESetup

# cp layout: rates and filament parameters, then per-muscle blocks
(CP_F, CP_W, CP_K11, CP_K12, CP_K21, CP_K22, CP_J1, CP_J2, CP_JF, CP_KON, CP_KOFF, CP_KCOOP, CP_PS, CP_CA,
 CP_GAMMA, CP_BETA, CP_CONS, CP_QS) = range(18)
CP_MUS, MB = 18, 2
M_YOFF, M_KF = range(MB)
# per-muscle y block
B_LCE, B_NON, B_Q0, B_Q1, B_Q2, B_DRX = range(6)
NB = 6
W_Q0, W_DRX = W_EXTRA, W_EXTRA + 6


@njit(cache=True)
def muscle_lcerel(m, y, z, mp, cp):
    """lcerel of muscle m (from its lce state)."""
    return y[int(cp[CP_MUS + MB * m + M_YOFF]) + B_LCE] / mp[m, P.MP_LCEOPT]


@njit(cache=True)
def filament_rates(non, q0, q1, q2, drx, ntot, cp):
    """Isometric rates (dN_on, dQ0, dQ1, dQ2, dDRX)/dt of the tutorial's DM model at N_tot (docs/model.md §13.3-13.5, §14)."""
    dq0, dq1, dq2 = B.dm_rates(non, q0, q1, q2, drx, cp[CP_F], cp[CP_W], cp[CP_K11], cp[CP_K12], cp[CP_K21],
                               cp[CP_K22])
    # rule of docs/model.md §13.3: N_tot below Q0 (overlap falling under bound sites) acts as N_tot,eff = max(N_tot, Q0)
    dnon = B.thin_rate(non, q0, max(ntot, q0), cp[CP_CA], cp[CP_KON], cp[CP_KOFF], cp[CP_KCOOP])
    fxb = q1 + cp[CP_PS] * q0
    ddrx = B.thick_rate(drx, q0, dq0, fxb, ntot, cp[CP_J1], cp[CP_J2], cp[CP_JF], cp[CP_CONS] > 0.5)
    return dnon, dq0, dq1, dq2, ddrx


@njit(cache=True)
def thin_quasi_steady(q0, ntot, cp):
    """N_on with dN_on/dt = 0 for given Q0 and N_tot (the root in [Q0, N_tot,eff] of the quadratic of §13.3)."""
    return B.thin_step(q0, q0, max(ntot, q0), cp[CP_CA], cp[CP_KON], cp[CP_KOFF], cp[CP_KCOOP], 1e12)


@njit(cache=True)
def muscle_rhs(m, t, y, z, lmtc, vmtc, q, mp, cp, ip, dy, w):
    """Muscle m at MTC length lmtc (m), velocity vmtc (m/s), active state q: its DM rates into dy; returns F_SE (N)."""
    base = CP_MUS + MB * m
    off, kf = int(cp[base + M_YOFF]), cp[base + M_KF]
    lce_opt = mp[m, P.MP_LCEOPT]
    lce = y[off + B_LCE]
    lcerel = lce / lce_opt
    non, q0, q1, q2, drx = y[off + B_NON], y[off + B_Q0], y[off + B_Q1], y[off + B_Q2], y[off + B_DRX]
    ntot = B.n_total(q, force_length(lcerel, mp[m, P.MP_WIDTH], ip[P.IP_FL], mp[m, P.MP_FL_FLOOR]))
    if cp[CP_QS] > 0.5:                 # quasi-steady thin filament: N_on algebraic (kept in y by advance)
        non = thin_quasi_steady(q0, ntot, cp)
    dnon, dq0, dq1, dq2, ddrx = filament_rates(non, q0, q1, q2, drx, ntot, cp)
    if cp[CP_QS] > 0.5:
        dnon = 0.0
    gam = cp[CP_GAMMA]
    fce = kf * (q1 + cp[CP_PS] * q0)
    fse, kse, fpe, kpe = mtc_springs(lmtc, lce, mp, ip, m)
    den = kse + kpe + kf * gam * max(q0, 0.0) / lce_opt
    balance = fse - fce - fpe
    fdot_iso = kf * (dq1 + cp[CP_PS] * dq0)
    lcedot = (kse * vmtc - fdot_iso + cp[CP_BETA] * balance) / den if den > 0.0 else vmtc
    u = gam * lcedot / lce_opt
    dy[off + B_LCE] = lcedot
    dy[off + B_NON] = dnon
    dy[off + B_Q0] = dq0
    dy[off + B_Q1] = dq1 + u * q0
    dy[off + B_Q2] = dq2 + 2.0 * u * q1
    dy[off + B_DRX] = ddrx
    dy[Y_WORK + m] = -fce * lcedot
    w[W_LCEREL + m] = lcerel
    w[W_VCEREL + m] = lcedot / lce_opt
    w[W_FSE + m] = fse
    w[W_FCE + m] = fce
    w[W_FPE + m] = fpe
    w[W_Q0 + m] = q0
    w[W_DRX + m] = drx
    return fse


@njit(RHS_SIG, cache=True, **NO_REFCOUNT)
def rhs(t, y, z, stim, sp, mp, cp, ip, dy, w, ws):
    """The jump: skeleton, gamma, CE work and the biophysical DM blocks, composed from the per-muscle functions."""
    compose_jump(muscle_lcerel, muscle_rhs, t, y, z, stim, sp, mp, cp, ip, dy, w, ws)


@njit(ADVANCE_SIG, cache=True)
def advance(t0, y0, t1, y1, z, z_new, stim, sp, mp, cp, ip):
    """Dynamic thin filament: nothing to do; quasi-steady: store the algebraic N_on of the accepted state in y1."""
    if cp[CP_QS] > 0.5:
        lcerel = np.empty(NM)
        for m in range(NM):
            lcerel[m] = muscle_lcerel(m, y1, z, mp, cp)
        wq = np.zeros(80)
        q = active_state(y1, lcerel, mp, ip, wq)
        for m in range(NM):
            off = int(cp[CP_MUS + MB * m + M_YOFF])
            ntot = B.n_total(q[m], force_length(lcerel[m], mp[m, P.MP_WIDTH], ip[P.IP_FL], mp[m, P.MP_FL_FLOOR]))
            y1[off + B_NON] = thin_quasi_steady(y1[off + B_Q0], ntot, cp)
    return 0


def filament_cp(bc, bp) -> np.ndarray:
    """The rate and filament part of cp from the jump's [biophysical] section and the parameter vector bp."""
    cp = np.zeros(CP_MUS)
    cp[[CP_F, CP_W, CP_K11, CP_K12, CP_K21, CP_K22]] = bc.f, bc.w, bc.k11, bc.k12, bc.k21, bc.k22
    cp[[CP_J1, CP_J2, CP_JF, CP_KON, CP_KOFF, CP_KCOOP, CP_PS]] = (bp[B.BP_J1], bp[B.BP_J2], bp[B.BP_JF],
                                                                   bp[B.BP_KON], bp[B.BP_KOFF], bp[B.BP_KCOOP],
                                                                   bp[B.BP_PS])
    cp[CP_CA] = bc.ca
    cp[CP_GAMMA] = bp[B.BP_GAMMA]
    cp[CP_BETA] = bc.balance_rate
    cp[CP_CONS] = 1.0 if bc.thick == "conserving" else 0.0
    cp[CP_QS] = 1.0 if bc.thin == "quasi-steady" else 0.0
    return cp


def _iso_rates(s, cp):
    """Isometric filament rates at N_tot = 1 as an array (for the steady-state solve)."""
    return np.array(filament_rates(s[0], s[1], s[2], s[3], s[4], 1.0, cp))


def steady_state(cp) -> np.ndarray:
    """[N_on, Q0, Q1, Q2, DRX], the isometric steady state at N_tot = 1 (5 s of Radau, then Newton to 1e-14)."""
    from scipy.integrate import solve_ivp
    from scipy.optimize import fsolve
    sol = solve_ivp(lambda t, s: _iso_rates(s, cp), (0.0, 5.0), [0.0, 0.0, 0.0, 0.0, 1.0 / 11.0], method="Radau",
                    rtol=1e-10, atol=1e-13)
    s = sol.y[:, -1]
    for _ in range(3):
        s = fsolve(lambda v: _iso_rates(v, cp), s, xtol=1e-15)
    return s


def _reduced_rates(s4, cp):
    """Isometric rates of (Q0, Q1, Q2, DRX) at N_tot = 1 with N_on quasi-steady."""
    non = thin_quasi_steady(s4[0], 1.0, cp)
    return np.array(filament_rates(non, s4[0], s4[1], s4[2], s4[3], 1.0, cp)[1:])


def stable_step(cp, s_iso, margin=2.8):
    """Largest adaptive step [s]: margin / |lambda_max| of the isometric filament Jacobian (DOPRI5 boundary ~3.3)."""
    quasi = cp[CP_QS] > 0.5
    s = s_iso[1:] if quasi else s_iso
    f = (lambda v: _reduced_rates(v, cp)) if quasi else (lambda v: _iso_rates(v, cp))
    n = s.size
    jac = np.empty((n, n))
    for j in range(n):
        e = np.zeros(n)
        e[j] = 1e-7 * max(abs(s[j]), 1e-3)
        jac[:, j] = (f(s + e) - f(s - e)) / (2.0 * e[j])
    return float(margin / np.abs(np.linalg.eigvals(jac)).max())


def load_bp(config):
    """The biophysical parameter vector named by config.biophysical.params (relative to the config's folder)."""
    from pathlib import Path
    src = config.biophysical.params
    if src != "tutorial":
        path = Path(src)
        src = path if path.is_absolute() else Path(config.base_dir) / path
    return B.load_params(src)


def setup(config, arrays, init):
    """Rates, k_f = Fmax / F_XB,iso, and the static start: the isometric steady state scaled by a0 = q0 f_L(lcerel0).

    The isometric equations are homogeneous of degree 1 in (N_tot, N_on, Q0, Q1, Q2) with DRX invariant, so the
    steady state at N_tot = a0 is a0 times the one at N_tot = 1 (DRX unchanged) and F_CE = a0 Fmax there.
    """
    mp, ip = arrays.mp, arrays.ip
    cp_f = filament_cp(config.biophysical, load_bp(config))
    s_iso = steady_state(cp_f)
    fxb_iso = s_iso[2] + cp_f[CP_PS] * s_iso[1]
    cp = np.concatenate([cp_f, np.zeros(MB * NM)])
    blocks = []
    for m in range(NM):
        lcerel0 = float(init.lcerel[m])
        a0 = float(init.q[m]) * force_length(lcerel0, mp[m, P.MP_WIDTH], ip[P.IP_FL], mp[m, P.MP_FL_FLOOR])
        a0 = max(a0, B.NTOT_MIN)
        base = CP_MUS + MB * m
        cp[base + M_YOFF] = N_SHARED + NB * m
        cp[base + M_KF] = mp[m, P.MP_FMAX] / fxb_iso
        blocks.append([lcerel0 * mp[m, P.MP_LCEOPT], a0 * s_iso[0], a0 * s_iso[1], a0 * s_iso[2], a0 * s_iso[3],
                       s_iso[4]])
    offs = N_SHARED + NB * np.arange(NM)
    snap_idx = np.concatenate([offs + B_NON, offs + B_Q0, offs + B_DRX]).astype(np.int64)
    return CESetup(cp, np.array(blocks, float).ravel(), np.zeros(0), extra_columns=(("Q0", W_Q0), ("DRX", W_DRX)),
                   snap_idx=snap_idx, snap_every=config.biophysical.snapshot_every, max_step=stable_step(cp_f, s_iso))


def summarize(y, z, ce_setup):
    """Q0 and DRX per muscle at the stop."""
    cp = ce_setup.cp
    offs = [int(cp[CP_MUS + MB * m + M_YOFF]) for m in range(NM)]
    return {"Q0_stop": tuple(float(y[o + B_Q0]) for o in offs), "DRX_stop": tuple(float(y[o + B_DRX]) for o in offs)}


def snapshots(raw, ce_setup):
    """N_on, Q0 and DRX of every muscle at every snapshot step: a DataFrame with t and <state>_<muscle> columns."""
    import pandas as pd

    from ..config import MUSCLES
    cols = {"t": raw[:, 0]}
    for k, name in enumerate(("Non", "Q0", "DRX")):
        for m in range(NM):
            cols[f"{name}_{MUSCLES[m]}"] = raw[:, 1 + NM * k + m]
    return pd.DataFrame(cols)
