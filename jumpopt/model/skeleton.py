"""Planar four-segment skeleton hinged at the toe: kinematics, COM, equations of motion.

Segments 1 feet (toe->ankle), 2 shanks, 3 thighs, 4 HAT; absolute angles phi_i from the right
horizontal, counter-clockwise positive; the toe is the origin in push-off (docs/model.md §2).
Sources: van Soest & Bobbert (1993) segment model; equations of motion as in Casius et al. (2004),
written in the reduced mass-matrix form of docs/model.md §2 (the Newton-Euler form of docs/model.md §2 is kept
as a test oracle). Lengths in m, masses in kg, inertias in kg m^2, angles in rad.
"""
import numpy as np
from numba import njit

from . import numba_cache  # noqa: F401  (before any cached @njit; docs/model.md §8)


@njit(cache=True)
def chain_coefficients(l, d):
    """a[i, k]: lever of segment k's angle on segment i's COM (l_k for k<i, d_i for k=i), docs/model.md §2."""
    a = np.zeros((4, 4))
    for i in range(4):
        for k in range(i):
            a[i, k] = l[k]
        a[i, i] = d[i]
    return a


@njit(cache=True)
def segment_com(phi, a):
    """Segment COM positions r_i (4x2, m) with the toe at the origin, docs/model.md §2."""
    r = np.zeros((4, 2))
    for i in range(4):
        for k in range(4):
            r[i, 0] += a[i, k] * np.cos(phi[k])
            r[i, 1] += a[i, k] * np.sin(phi[k])
    return r


@njit(cache=True)
def segment_com_velocity(phi, phid, a):
    """Segment COM velocities (4x2, m/s), docs/model.md §2."""
    v = np.zeros((4, 2))
    for i in range(4):
        for k in range(4):
            v[i, 0] -= a[i, k] * np.sin(phi[k]) * phid[k]
            v[i, 1] += a[i, k] * np.cos(phi[k]) * phid[k]
    return v


@njit(cache=True)
def joint_positions(phi, l):
    """Toe, ankle, knee, hip and head-end positions (5x2, m)."""
    p = np.zeros((5, 2))
    for k in range(4):
        p[k + 1, 0] = p[k, 0] + l[k] * np.cos(phi[k])
        p[k + 1, 1] = p[k, 1] + l[k] * np.sin(phi[k])
    return p


@njit(cache=True)
def inertia_coefficients(a, m):
    """K_jk = sum_i m_i a_ij a_ik (kg m^2) and G_k = sum_i m_i a_ik (kg m): the constant parts of docs/model.md §2."""
    K = np.zeros((4, 4))
    G = np.zeros(4)
    for i in range(4):
        for j in range(4):
            G[j] += m[i] * a[i, j]
            for k in range(4):
                K[j, k] += m[i] * a[i, j] * a[i, k]
    return K, G


@njit(cache=True)
def mass_matrix(c, s, K, inertia):
    """M_jk = K_jk cos(phi_j - phi_k) + I_j delta_jk (kg m^2); c, s = cos, sin of phi, docs/model.md §2."""
    mm = np.empty((4, 4))
    mass_matrix_into(c, s, K, inertia, mm)
    return mm


@njit(cache=True)
def mass_matrix_into(c, s, K, inertia, mm):
    """mass_matrix written into mm (4 x 4)."""
    for j in range(4):
        for k in range(4):
            mm[j, k] = K[j, k] * (c[j] * c[k] + s[j] * s[k])
        mm[j, j] += inertia[j]


@njit(cache=True)
def velocity_forces(c, s, phid, K):
    """c_j = sum_k K_jk sin(phi_k - phi_j) phid_k^2 (N m), docs/model.md §2."""
    out = np.empty(4)
    velocity_forces_into(c, s, phid, K, out)
    return out


@njit(cache=True)
def velocity_forces_into(c, s, phid, K, out):
    """velocity_forces written into out (4)."""
    for j in range(4):
        out[j] = 0.0
        for k in range(4):
            out[j] += K[j, k] * (s[k] * c[j] - c[k] * s[j]) * phid[k] ** 2


@njit(cache=True)
def segment_accelerations(c, s, phid, joint_moments, K, G, inertia, g):
    """phidd (rad/s^2) from M phidd = c + Q_g + Q_M, Q_g,j = -g cos(phi_j) G_j, Q_M,j = M_j - M_(j+1), docs/model.md §2.

    joint_moments = (M_1 heel contact, M_ankle, M_knee, M_hip) in N m.
    """
    work = np.empty(36)
    out = np.empty(4)
    segment_accelerations_into(c, s, phid, joint_moments, K, G, inertia, g, work, out)
    return out


@njit(cache=True)
def segment_accelerations_into(c, s, phid, joint_moments, K, G, inertia, g, work, out):
    """segment_accelerations written into out (4), with work (36 floats) as scratch (no allocation)."""
    b = work[0:4]
    mm = work[4:20].reshape((4, 4))
    lo = work[20:36].reshape((4, 4))
    velocity_forces_into(c, s, phid, K, b)
    for j in range(4):
        b[j] += -g * c[j] * G[j] + joint_moments[j] - (joint_moments[j + 1] if j < 3 else 0.0)
    mass_matrix_into(c, s, K, inertia, mm)
    solve_spd4_into(mm, b, lo, out)


@njit(cache=True)
def com_kinematics(c, s, phid, phidd, G, mtot):
    """Whole-body COM (x, y, vx, vy, ax, ay) in m, m/s, m/s^2 from the mass-weighted levers G, docs/model.md §2."""
    out = np.empty(6)
    com_kinematics_into(c, s, phid, phidd, G, mtot, out)
    return out


@njit(cache=True)
def com_kinematics_into(c, s, phid, phidd, G, mtot, out):
    """com_kinematics written into out (6)."""
    for i in range(6):
        out[i] = 0.0
    for k in range(4):
        out[0] += G[k] * c[k]
        out[1] += G[k] * s[k]
        out[2] -= G[k] * s[k] * phid[k]
        out[3] += G[k] * c[k] * phid[k]
        out[4] += G[k] * (-s[k] * phidd[k] - c[k] * phid[k] ** 2)
        out[5] += G[k] * (c[k] * phidd[k] - s[k] * phid[k] ** 2)
    for i in range(6):
        out[i] /= mtot


@njit(cache=True)
def com_state(phi, phid, a, m):
    """Whole-body COM position and velocity, (x, y, vx, vy) in m and m/s."""
    r = segment_com(phi, a)
    v = segment_com_velocity(phi, phid, a)
    mtot = m.sum()
    out = np.zeros(4)
    for i in range(4):
        out[0] += m[i] * r[i, 0]
        out[1] += m[i] * r[i, 1]
        out[2] += m[i] * v[i, 0]
        out[3] += m[i] * v[i, 1]
    return out / mtot


@njit(cache=True)
def heel_moment(phi1, phid1, heel_angle, stiffness, damping):
    """Heel-floor moment on the feet (N m): -k (phi1 - heel_angle) - c phid1 while phi1 > heel_angle; docs/model.md §2."""
    pen = phi1 - heel_angle
    if pen <= 0.0:
        return 0.0
    return -stiffness * pen - damping * phid1


def mechanical_energy(phi, phid, a, m, inertia, g, heel_angle=np.inf, heel_stiffness=0.0):
    """Kinetic + gravitational + heel-spring energy (J); numpy, for tests and diagnostics."""
    r = segment_com(phi, a)
    v = segment_com_velocity(phi, phid, a)
    kinetic = 0.5 * np.sum(m * (v[:, 0] ** 2 + v[:, 1] ** 2)) + 0.5 * np.sum(inertia * phid ** 2)
    potential = g * np.sum(m * r[:, 1])
    pen = max(phi[0] - heel_angle, 0.0)
    return kinetic + potential + 0.5 * heel_stiffness * pen ** 2


def newton_euler(phi, phid, joint_moments, l, d, m, inertia, g):
    """Explicit 12x12 Newton-Euler solve (docs/model.md §2): (phidd, F), F[i] the force on segment i at its distal joint.

    Unknowns F_1x, F_1y, ..., F_4x, F_4y, phidd_1..4; the toe is fixed. A test oracle, numpy.
    """
    a = chain_coefficients(np.asarray(l, float), np.asarray(d, float))
    p = np.asarray(l, float) - np.asarray(d, float)
    A = np.zeros((12, 12))
    b = np.zeros(12)
    mom = np.append(np.asarray(joint_moments, float), 0.0)
    for i in range(4):
        rx, ry = 3 * i, 3 * i + 1
        A[rx, 2 * i] += 1.0
        A[ry, 2 * i + 1] += 1.0
        if i < 3:
            A[rx, 2 * (i + 1)] -= 1.0
            A[ry, 2 * (i + 1) + 1] -= 1.0
        # m_i * acc_i = m_i sum_k a_ik (e_perp phidd_k - e phid_k^2)
        for k in range(4):
            c, s = np.cos(phi[k]), np.sin(phi[k])
            A[rx, 8 + k] -= m[i] * a[i, k] * (-s)
            A[ry, 8 + k] -= m[i] * a[i, k] * c
            b[rx] += m[i] * a[i, k] * (-c * phid[k] ** 2)
            b[ry] += m[i] * a[i, k] * (-s * phid[k] ** 2)
        b[ry] += m[i] * g
        # I_i phidd_i = d_i (sin F_ix - cos F_iy) + p_i (sin F_(i+1)x - cos F_(i+1)y) + M_i - M_(i+1)
        rm = 3 * i + 2
        si, ci = np.sin(phi[i]), np.cos(phi[i])
        A[rm, 8 + i] = inertia[i]
        A[rm, 2 * i] -= d[i] * si
        A[rm, 2 * i + 1] += d[i] * ci
        if i < 3:
            A[rm, 2 * (i + 1)] -= p[i] * si
            A[rm, 2 * (i + 1) + 1] += p[i] * ci
        b[rm] = mom[i] - mom[i + 1]
    sol = np.linalg.solve(A, b)
    return sol[8:], sol[:8].reshape(4, 2)


@njit(cache=True)
def solve_spd4(mm, b):
    """Solve the 4x4 symmetric positive definite system mm x = b by Cholesky (no LAPACK call)."""
    lo = np.zeros((4, 4))
    x = np.empty(4)
    solve_spd4_into(mm, b, lo, x)
    return x


@njit(cache=True)
def solve_spd4_into(mm, b, L, x):
    """solve_spd4 into x (4), with L (4 x 4) as scratch for the Cholesky factor."""
    for j in range(4):
        s = mm[j, j]
        for k in range(j):
            s -= L[j, k] * L[j, k]
        L[j, j] = np.sqrt(s)
        for i in range(j + 1, 4):
            s = mm[i, j]
            for k in range(j):
                s -= L[i, k] * L[j, k]
            L[i, j] = s / L[j, j]
    for i in range(4):
        s = b[i]
        for k in range(i):
            s -= L[i, k] * x[k]
        x[i] = s / L[i, i]
    for i in range(3, -1, -1):
        s = x[i]
        for k in range(i + 1, 4):
            s -= L[k, i] * x[k]
        x[i] = s / L[i, i]
