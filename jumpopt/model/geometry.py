"""Muscle-skeleton interaction: MTC length polynomials, moment arms, joint moments (docs/model.md §3).

Source: van Soest & Bobbert (1993) polynomials, coefficients from muspar.dat rows 20-31 (columns
MP_A0, MP_A1, MP_A2 of the muscle matrix mp, one per joint ankle, knee, hip; no muscle crosses the
toe). Relative joint angles phi_rel_j = phi_(j+1) - phi_j in rad; lengths in m.
"""
import numpy as np
from numba import njit

from . import numba_cache  # noqa: F401  (before any cached @njit; docs/model.md §8)
from .jit import NO_REFCOUNT
from .params import MP_A0, MP_A1, MP_A2


@njit(cache=True)
def relative_angles(phi):
    """(ankle, knee, hip) relative joint angles phi_(j+1) - phi_j (rad), docs/model.md §2."""
    rel = np.empty(3)
    for j in range(3):
        rel[j] = phi[j + 1] - phi[j]
    return rel


@njit(cache=True)
def mtc_kinematics(phi, phid, mp):
    """MTC lengths L_m (m), velocities dL_m/dt (m/s) and moment arms r_jm (3x6, m/rad), docs/model.md §3.

    L_m = sum_j a0_jm + a1_jm phi_rel_j + a2_jm phi_rel_j^2;  r_jm = dL_m/dphi_rel_j = a1_jm + 2 a2_jm phi_rel_j;
    dL_m/dt = sum_j r_jm dphi_rel_j/dt.
    """
    n = mp.shape[0]
    lmtc = np.empty(n)
    vmtc = np.empty(n)
    r = np.empty((3, n))
    mtc_kinematics_into(phi, phid, mp, lmtc, vmtc, r)
    return lmtc, vmtc, r


@njit(cache=True, forceinline=True, **NO_REFCOUNT)
def mtc_kinematics_into(phi, phid, mp, lmtc, vmtc, r):
    """mtc_kinematics written into lmtc, vmtc (n) and r (3 x n) (no allocation)."""
    n = mp.shape[0]
    for m in range(n):
        lmtc[m] = 0.0
        vmtc[m] = 0.0
    for j in range(3):
        rel = phi[j + 1] - phi[j]
        rel_d = phid[j + 1] - phid[j]
        for m in range(n):
            a1, a2 = mp[m, MP_A1 + j], mp[m, MP_A2 + j]
            r[j, m] = a1 + 2.0 * a2 * rel
            lmtc[m] += mp[m, MP_A0 + j] + (a1 + a2 * rel) * rel
            vmtc[m] += r[j, m] * rel_d


def mtc_length(phi, mp):
    """MTC lengths (m) at segment angles phi (rad)."""
    return mtc_kinematics(np.asarray(phi, float), np.zeros(4), mp)[0]


def moment_arms(phi, mp):
    """Moment arms r_jm (3x6, m/rad) at segment angles phi (rad)."""
    return mtc_kinematics(np.asarray(phi, float), np.zeros(4), mp)[2]


@njit(cache=True)
def joint_moments(r, fse):
    """M_j = -sum_m r_jm F_SE,m (N m) at ankle, knee, hip (virtual work), docs/model.md §3."""
    out = np.zeros(3)
    for j in range(3):
        for m in range(r.shape[1]):
            out[j] -= r[j, m] * fse[m]
    return out
