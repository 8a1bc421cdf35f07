"""The fibre task's per-muscle CE signature, and the biophysical-dm CE in it (docs/model.md §13.7).

One CE model = one function with the signature MUSCLE_RHS_SIG: MTC length `l` and velocity `v` (both in
L0 and L0/s from the reference length) and the drive (act, Ca) in; the fibre force (F0) out, the state
rates into dy and its diagnostics into `out` (the columns OUT_NAMES of its model). A task composes it with
an integrator into one compiled kernel (jumpopt.fibre.kernels). The jump CEs enter through jumpopt.fibre.jump_ce.
"""
from numba import njit, types

from ..model import (
    biophysical as B,
    numba_cache,  # noqa: F401  (before any cached @njit; docs/model.md §8)
)

f8 = types.float64
V = types.Array(f8, 1, "C")
# rhs(t, y, l, v, drive, cp, dy, out) -> force (F0)
MUSCLE_RHS_SIG = f8(f8, V, f8, f8, V, V, V, V)
MUSCLE_RHS_TYPE = types.FunctionType(MUSCLE_RHS_SIG)

# biophysical-dm: y = [Non, Q0, Q1, Q2, DRX, L (h)]; cp = bp (model.biophysical) + [conserving]
DM_NON, DM_Q0, DM_Q1, DM_Q2, DM_DRX, DM_L = range(6)
CP_CONSERVING = B.N_BP
DM_OUT = ("Non", "DRX", "Q0", "Q1", "Q2", "Ntot", "L", "fdot")


@njit(MUSCLE_RHS_SIG, cache=True)
def dm_rhs(t, y, l, v, drive, cp, dy, out):
    """biophysical-dm: Non, Q0..Q2, DRX, L rates under MTC length l (L0) and velocity v (L0/s); §13.5-13.6."""
    g = cp[B.BP_GAMMA]
    lmtc, vmtc = l * g, v * g
    non, q0, q1, q2, drx, L = y[0], y[1], y[2], y[3], y[4], y[5]
    act, ca = drive[0], drive[1]
    ntot = B.n_total(act, B.overlap(L, g))
    dq0, dq1i, dq2i = B.dm_rates(non, q0, q1, q2, drx, cp[B.BP_F], cp[B.BP_W], cp[B.BP_K11], cp[B.BP_K12],
                                 cp[B.BP_K21], cp[B.BP_K22])
    ps = cp[B.BP_PS]
    fxb = q1 + ps * q0
    fdot_iso = dq1i + ps * dq0
    ks = B.series_stiffness(fxb, cp[B.BP_KSE], cp[B.BP_KSE0])
    ld = B.length_rate(vmtc, fdot_iso, q0, ks, cp[B.BP_KPE], cp[B.BP_KT])
    dy[0] = B.thin_rate(non, q0, ntot, ca, cp[B.BP_KON], cp[B.BP_KOFF], cp[B.BP_KCOOP])
    dy[1] = dq0
    dy[2] = dq1i + ld * q0
    dy[3] = dq2i + 2.0 * ld * q1
    dy[4] = B.thick_rate(drx, q0, dq0, fxb, ntot, cp[B.BP_J1], cp[B.BP_J2], cp[B.BP_JF], cp[CP_CONSERVING] != 0.0)
    dy[5] = ld
    fs = cp[B.BP_FSCALE]
    out[0], out[1], out[2], out[3], out[4], out[5], out[6] = non, drx, q0, q1, q2, ntot, L
    out[7] = fs * (fdot_iso + q0 * ld) + (cp[B.BP_KPE] * vmtc if lmtc > 0.0 else 0.0)
    return fs * fxb + B.passive_force(lmtc, cp[B.BP_KPE], cp[B.BP_FPE0])
