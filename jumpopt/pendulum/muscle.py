"""The pendulum's musculotendon units: tendon, pennation, force-length, passive (docs/model.md §15.4), and the two
CEs as per-muscle functions: Hill with the De Groote 2016 force-velocity (§15.5) and the biophysical DM muscle in
its whole-muscle form (§15.6).

Sources: De Groote, Kinney, Rao & Fregly (2016, Ann Biomed Eng 44:2922) for the active force-length (three
Gaussians), the passive curve and the inverse force-velocity; the ISB 2025 tutorial (Part 2) for the linear
tendon kT = 35 and the biophysical whole-muscle scaling; the cross-bridge pieces are those of
jumpopt.model.biophysical (docs/model.md §13). fse = tendon force / Fmax, lengths m, velocities m/s (> 0 lengthening).
Muscle row mp[m]: Fmax (N), lMo (m), lTs (m), alpha0 (rad), vmax (m/s).
"""
import math

from numba import njit

from ..model import (
    biophysical as B,
    numba_cache,  # noqa: F401  (before any cached @njit; docs/model.md §8)
)

MP_FMAX, MP_LMO, MP_LTS, MP_ALPHA0, MP_VMAX = range(5)
NMPAR = 5
KT = 35.0                        # linear tendon stiffness (Fmax per unit tendon strain)
KPE, E0 = 4.0, 0.6               # passive curve (De Groote 2016)
FL_B = ((0.81448348, 1.05503343, 0.16238457, 0.06330345),
        (0.43300498, 0.71677541, -0.02994712, 0.20035685),
        (0.1, 1.0, 0.5 * math.sqrt(0.5), 0.0))
FV_E = (-0.31832, -8.14916, -0.37412, 0.88564)   # De Groote 2016 force-velocity constants
SINH_CLIP = 50.0                 # clip of the sinh argument of the inverse force-velocity
# biophysical-dm whole-muscle states (per muscle): fse, Q0, Q2, Non, DRX
N_DM = 5


@njit(cache=True)
def force_length(lm):
    """Active force-length FL(l~M): sum of three Gaussians b1 exp(-(l - b2)^2 / (2 (b3 + b4 l)^2)) (§15.4)."""
    s = 0.0
    for b1, b2, b3, b4 in FL_B:
        z = (lm - b2) / (b3 + b4 * lm)
        s += b1 * math.exp(-0.5 * z * z)
    return s


@njit(cache=True)
def passive_force(lm):
    """F_pe(l~M) = (exp(kpe (l - 1)/e0) - exp(kpe (0.2 - 1)/e0)) / (exp(kpe) - 1), Fmax units (§15.4)."""
    return (math.exp(KPE * (lm - 1.0) / E0) - math.exp(KPE * (0.2 - 1.0) / E0)) / (math.exp(KPE) - 1.0)


@njit(cache=True)
def passive_stiffness(lm):
    """dF_pe/dl~M (Fmax per lMo)."""
    return KPE / (E0 * (math.exp(KPE) - 1.0)) * math.exp(KPE * (lm - 1.0) / E0)


@njit(cache=True)
def fibre_geometry(fse, lmt, lmo, lts, alpha0):
    """(l~M, cos alpha): linear tendon l~T = fse+/kT + 1, constant-thickness pennation (§15.4)."""
    lt = lts * (max(fse, 0.0) / KT + 1.0)
    w = lmt - lt
    h = lmo * math.sin(alpha0)
    lm = math.sqrt(h * h + w * w)
    return lm / lmo, w / lm


@njit(cache=True)
def ce_force(fse, lm, cos_a):
    """F_M = max(fse+/cos alpha - F_pe(l~M), 0): the CE force along the fibre (Fmax units)."""
    return max(max(fse, 0.0) / cos_a - passive_force(lm), 0.0)


@njit(cache=True)
def degroote_velocity(fv):
    """Inverse De Groote 2016 force-velocity: v~ = (sinh((F~v - e4)/e1) - e3)/e2, capped at 1 (vmax units)."""
    e1, e2, e3, e4 = FV_E
    arg = min(max((fv - e4) / e1, -SINH_CLIP), SINH_CLIP)
    return min((math.sinh(arg) - e3) / e2, 1.0)


@njit(cache=True)
def tendon_rate(vmt, vm, cos_a, lts):
    """dfse/dt = kT (v_MT - v_M / cos alpha) / lTs (1/s)."""
    return KT * (vmt - vm / cos_a) / lts


@njit(cache=True)
def isometric_fse(lmt, act, lmo, lts, alpha0):
    """fse of the static equilibrium at l_MT: fse/cos alpha = F_pe(l~M) + act FL(l~M) F~v(0), F~v(0) = e4 + e1 asinh(e3)
    (the Hill CE at rest; the hold's start, docs/model.md §15.8). Bisection on fse >= 0."""
    e1, _, e3, e4 = FV_E
    fv0 = e4 + e1 * math.asinh(e3)
    lo, hi = 0.0, 1.0
    for _ in range(60):
        lm, ca = fibre_geometry(hi, lmt, lmo, lts, alpha0)
        if hi / ca - passive_force(lm) - act * force_length(lm) * fv0 > 0.0:
            break
        lo, hi = hi, 2.0 * hi
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        lm, ca = fibre_geometry(mid, lmt, lmo, lts, alpha0)
        if mid / ca - passive_force(lm) - act * force_length(lm) * fv0 > 0.0:
            hi = mid
        else:
            lo = mid
        if hi - lo < 1e-15:
            break
    return 0.5 * (lo + hi)


@njit(cache=True)
def hill_rhs(y, i, lmt, vmt, act, mp, m, dy):
    """Hill CE of muscle m, state fse at y[i]: dfse/dt into dy[i]; returns fse (§15.5)."""
    fse = y[i]
    lmo = mp[m, MP_LMO]
    lm, ca = fibre_geometry(fse, lmt, lmo, mp[m, MP_LTS], mp[m, MP_ALPHA0])
    fm = ce_force(fse, lm, ca)
    vm = degroote_velocity(fm / (act * force_length(lm))) * mp[m, MP_VMAX]
    dy[i] = tendon_rate(vmt, vm, ca, mp[m, MP_LTS])
    return fse


@njit(cache=True)
def dm_rhs(y, i, lmt, vmt, act, mp, m, bp, ks, conserving, dy):
    """Biophysical DM CE of muscle m (whole muscle, crossbridge B.8), states y[i:i+5] = fse, Q0, Q2, Non, DRX;
    rates into dy; returns (fse, Q1) (§15.6). Q1 is algebraic: Q1 = F_M/Fscale - ps Q0."""
    fse, q0, q2, non, drx = y[i], y[i + 1], y[i + 2], y[i + 3], y[i + 4]
    lmo, lts = mp[m, MP_LMO], mp[m, MP_LTS]
    lm, ca = fibre_geometry(fse, lmt, lmo, lts, mp[m, MP_ALPHA0])
    fs, ps, g = bp[B.BP_FSCALE], bp[B.BP_PS], bp[B.BP_GAMMA]
    q1 = ce_force(fse, lm, ca) / fs - ps * q0
    ntot = B.n_total(act, force_length(lm))
    dq0, dq1i, dq2i = B.dm_rates(non, q0, q1, q2, drx, bp[B.BP_F], bp[B.BP_W], bp[B.BP_K11], bp[B.BP_K12],
                                 bp[B.BP_K21], bp[B.BP_K22])
    fxb = q1 + ps * q0
    kt = KT * (lmo / lts) / (fs * g)
    kp = passive_stiffness(lm) / (fs * g)
    ld = B.length_rate_pennated(vmt / lmo * g, dq1i + ps * dq0, q0, ks, kp, kt, ca)
    dy[i] = tendon_rate(vmt, ld / g * lmo, ca, lts)
    dy[i + 1] = dq0
    dy[i + 2] = dq2i + 2.0 * ld * q1
    dy[i + 3] = B.thin_rate(non, q0, ntot, 1.0, bp[B.BP_KON], bp[B.BP_KOFF], bp[B.BP_KCOOP])
    dy[i + 4] = B.thick_rate(drx, q0, dq0, fxb, ntot, bp[B.BP_J1], bp[B.BP_J2], bp[B.BP_JF], conserving)
    return fse, q1


@njit(cache=True)
def dm_q1(y, i, lmt, mp, m, bp):
    """The algebraic first moment Q1 = F_M/Fscale - ps Q0 of the DM muscle m with states at y[i] (§15.6)."""
    lm, ca = fibre_geometry(y[i], lmt, mp[m, MP_LMO], mp[m, MP_LTS], mp[m, MP_ALPHA0])
    return ce_force(y[i], lm, ca) / bp[B.BP_FSCALE] - bp[B.BP_PS] * y[i + 1]
