"""Muscle-skeleton interaction: MTC length polynomials, moment arms, joint moments (model.md §3).

Source: van Soest & Bobbert (1993) polynomials, coefficients from muspar.dat rows 20-31.
Joints j = ankle, knee, hip (no muscle crosses the toe); relative angles phi_rel in rad; lengths in m.
"""
import numpy as np
from numba import njit


@njit(cache=True)
def relative_angles(phi):
    """(ankle, knee, hip) relative joint angles phi_(j+1) - phi_j (rad), model.md §1."""
    rel = np.empty(3)
    for j in range(3):
        rel[j] = phi[j + 1] - phi[j]
    return rel


@njit(cache=True)
def relative_velocities(phid):
    """(ankle, knee, hip) relative joint angular velocities (rad/s)."""
    return relative_angles(phid)


@njit(cache=True)
def mtc_length(rel, a0, a1, a2):
    """L_m = sum_j a0_jm + a1_jm phi_rel_j + a2_jm phi_rel_j^2 (m); a* are (3 joints, 6 muscles), §3.1."""
    n = a0.shape[1]
    out = np.zeros(n)
    for j in range(3):
        for m in range(n):
            out[m] += a0[j, m] + a1[j, m] * rel[j] + a2[j, m] * rel[j] ** 2
    return out


@njit(cache=True)
def moment_arms(rel, a1, a2):
    """r_jm = dL_m/dphi_rel_j = a1_jm + 2 a2_jm phi_rel_j (m/rad), §3.2."""
    r = np.empty(a1.shape)
    for j in range(3):
        for m in range(a1.shape[1]):
            r[j, m] = a1[j, m] + 2.0 * a2[j, m] * rel[j]
    return r


@njit(cache=True)
def mtc_velocity(r, rel_d):
    """dL_m/dt = sum_j r_jm dphi_rel_j/dt (m/s), §3.2."""
    out = np.zeros(r.shape[1])
    for j in range(3):
        for m in range(r.shape[1]):
            out[m] += r[j, m] * rel_d[j]
    return out


@njit(cache=True)
def joint_moments(r, fse):
    """M_j = -sum_m r_jm F_SE,m (N m) at ankle, knee, hip (virtual work), §3.2."""
    out = np.zeros(3)
    for j in range(3):
        for m in range(r.shape[1]):
            out[j] -= r[j, m] * fse[m]
    return out
