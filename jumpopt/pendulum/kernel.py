"""The pendulum kernel: one-DOF leg + five muscles composed from the per-muscle CE functions (docs/model.md §15.7).

`rhs` has the fibre task's per-muscle signature (jumpopt.fibre.ce.MUSCLE_RHS_SIG), so the same compiled
Rosenbrock driver (jumpopt.fibre.kernels.ros23, ode23s) integrates it; the prescribed length path of that driver
is unused (tb = [0, T], lb = [0, 0]). State y = [theta, theta', muscle blocks] (hill: fse; biophysical-dm: fse,
Q0, Q2, Non, DRX per muscle). drive = [a, mode, amplitude scale, frequency]: mode 0 releases the knee
(M theta'' + M'/2 theta'^2 = G + sum F_T r), mode 1 holds it at theta (all muscles isometric), mode 2 is the second
phase: the skeleton held, only muscles with a pre-movement amplitude integrated, each with
l_MT = l_MT0 (1 + s AMP (1 - cos 2 pi f t)). The scalar returned is theta; `out` = theta', fse x 5, l_MT x 5, (Q0, Q1, Q2) x 5.
"""
import math

from numba import njit

from ..fibre.ce import MUSCLE_RHS_SIG
from ..model import (
    biophysical as B,
    numba_cache,  # noqa: F401  (before any cached @njit; docs/model.md §8)
)
from . import geometry as G, muscle as U

CE_HILL, CE_DM = 0, 1
H_CE, H_KS, H_CONS, H_AMP = 0, 1, 2, 3        # H_AMP..H_AMP+4: pre-movement amplitudes
NH = H_AMP + G.NMP
C_GP = NH
C_MP = C_GP + G.N_GP
C_BP = C_MP + G.NMP * U.NMPAR
N_CP = C_BP + B.N_BP
MODE_RELEASE, MODE_HOLD, MODE_PREMOVE = 0, 1, 2
Y_MUS = 2
O_MOM = 1 + 2 * G.NMP          # out[O_MOM + 3 m ...]: Q0, Q1, Q2 of muscle m (biophysical-dm; 0 for hill)
NOUT = O_MOM + 3 * G.NMP


@njit(MUSCLE_RHS_SIG, cache=True)
def rhs(t, y, l, v, drive, cp, dy, out):
    """theta, theta' and the muscle states' rates of the pendulum (mode in drive[1]); returns theta."""
    gp = cp[C_GP:C_MP]
    mp = cp[C_MP:C_BP].reshape((G.NMP, U.NMPAR))
    bp = cp[C_BP:]
    act, mode = drive[0], int(drive[1])
    ce = int(cp[H_CE])
    nst = 1 if ce == CE_HILL else U.N_DM
    theta, omega = y[0], y[1]
    torque = 0.0
    kx, ky, k1x, k1y, _, _ = G.knee(gp, theta)
    for m in range(G.NMP):
        lmt, dl = G.muscle_path_at(gp, m, theta, kx, ky, k1x, k1y)
        i = Y_MUS + nst * m
        if mode == MODE_RELEASE:
            vmt = dl * omega
        elif mode == MODE_HOLD:
            vmt = 0.0
        else:
            amp = cp[H_AMP + m] * drive[2]
            if cp[H_AMP + m] == 0.0:
                for j in range(nst):
                    dy[i + j] = 0.0
                out[1 + m] = y[i]
                out[1 + G.NMP + m] = lmt
                if ce != CE_HILL:
                    out[O_MOM + 3 * m] = y[i + 1]
                    out[O_MOM + 3 * m + 1] = U.dm_q1(y, i, lmt, mp, m, bp)
                    out[O_MOM + 3 * m + 2] = y[i + 2]
                continue
            w = 2.0 * math.pi * drive[3]
            vmt = lmt * amp * w * math.sin(w * t)
            lmt = lmt * (1.0 + amp * (1.0 - math.cos(w * t)))
        if ce == CE_HILL:
            fse = U.hill_rhs(y, i, lmt, vmt, act, mp, m, dy)
            out[O_MOM + 3 * m] = out[O_MOM + 3 * m + 1] = out[O_MOM + 3 * m + 2] = 0.0
        else:
            fq = U.dm_rhs(y, i, lmt, vmt, act, mp, m, bp, cp[H_KS], cp[H_CONS] != 0.0, dy)
            fse = fq[0]
            out[O_MOM + 3 * m] = y[i + 1]
            out[O_MOM + 3 * m + 1] = fq[1]
            out[O_MOM + 3 * m + 2] = y[i + 2]
        torque -= max(fse, 0.0) * mp[m, U.MP_FMAX] * dl
        out[1 + m] = fse
        out[1 + G.NMP + m] = lmt
    if mode == MODE_RELEASE:
        M, M1, grav = G.mass_gravity(gp, theta)
        dy[0] = omega
        dy[1] = (grav + torque - 0.5 * M1 * omega * omega) / M
    else:
        dy[0] = 0.0
        dy[1] = 0.0
    out[0] = omega
    return theta
