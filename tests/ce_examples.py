"""Two CE models that exist only for the registry tests (each would be one module in jumpopt/simulate/).

- "rigid": a CE that never changes length (its state derivative is 0): F_CE = F_SE - F_PE.
- "hill-filtered": the Hill CE plus a between-step state z_m, a first-order filter of the MTC length
  (time constant TAU), advanced *exactly* after each accepted step assuming lmtc linear over the step,
  and a counter of advance calls in z[6]. The rhs reports z in w's CE-specific slots.
"""
import math

import numpy as np
from numba import njit

from jumpopt.model import params as P
from jumpopt.model.tendon import spring_force
from jumpopt.simulate import ce_hill
from jumpopt.simulate.body import compose_jump, muscle_geometry
from jumpopt.simulate.layout import ADVANCE_SIG, RHS_SIG, W_EXTRA, W_FCE, W_FPE, W_FSE, W_LCEREL, Y_CE, Y_WORK
from jumpopt.simulate.registry import CEModel, CESetup

TAU = 0.01   # s


@njit(cache=True)
def rigid_lcerel(m, y, z, mp, cp):
    """lcerel of muscle m (its CE state)."""
    return y[Y_CE + m]


@njit(cache=True)
def rigid_muscle(m, t, y, z, lmtc, vmtc, q, mp, cp, ip, dy, w):
    """Muscle m of fixed CE length: lcerel' = 0, F_CE = F_SE - F_PE; returns F_SE."""
    lcerel = y[Y_CE + m]
    lce = lcerel * mp[m, P.MP_LCEOPT]
    fse = spring_force(lmtc - lce, mp[m, P.MP_LSE0], mp[m, P.MP_KSE])
    fpe = spring_force(lce, mp[m, P.MP_LPE0], mp[m, P.MP_KPE])
    dy[Y_CE + m] = 0.0
    dy[Y_WORK + m] = 0.0           # no length change, no CE work
    w[W_LCEREL + m] = lcerel
    w[W_FSE + m] = fse
    w[W_FPE + m] = fpe
    w[W_FCE + m] = fse - fpe
    return fse


@njit(RHS_SIG, cache=True)
def rigid_rhs(t, y, z, stim, sp, mp, cp, ip, dy, w, ws):
    """A CE of fixed length, composed by the shared jump composition (docs/model.md §10)."""
    compose_jump(rigid_lcerel, rigid_muscle, t, y, z, stim, sp, mp, cp, ip, dy, w, ws)


@njit(ADVANCE_SIG, cache=True)
def no_advance(t0, y0, t1, y1, z, z_new, stim, sp, mp, cp, ip):
    """Nothing between steps."""
    return 0


def rigid_setup(config, arrays, init):
    """State: lcerel (constant)."""
    return CESetup(np.zeros(0), np.asarray(init.lcerel, float).copy(), np.zeros(0))


def rigid():
    """Registry factory of the rigid CE."""
    return CEModel("rigid", rigid_rhs, no_advance, rigid_setup)


@njit(RHS_SIG, cache=True)
def filtered_rhs(t, y, z, stim, sp, mp, cp, ip, dy, w, ws):
    """The Hill rhs; z (frozen over the step) is reported in w[W_EXTRA + m]."""
    ce_hill.rhs(t, y, z, stim, sp, mp, cp, ip, dy, w, ws)
    for m in range(6):
        w[W_EXTRA + m] = z[m]


@njit(ADVANCE_SIG, cache=True)
def filtered_advance(t0, y0, t1, y1, z, z_new, stim, sp, mp, cp, ip):
    """Exact update of z' = (lmtc - z)/TAU over [t0, t1] for lmtc linear in t; counts the calls in z[6]."""
    l0, _, _ = muscle_geometry(y0, mp)
    l1, _, _ = muscle_geometry(y1, mp)
    h = t1 - t0
    e = math.exp(-h / TAU)
    for m in range(6):
        slope = (l1[m] - l0[m]) / h if h > 0 else 0.0
        z_new[m] = l1[m] - TAU * slope + (z[m] - l0[m] + TAU * slope) * e
    z_new[6] = z[6] + 1.0
    return 0


def filtered_setup(config, arrays, init):
    """Hill states plus z = the MTC lengths at rest and a zero call counter."""
    from jumpopt.model.geometry import mtc_length
    lmtc = mtc_length(init.phi, arrays.mp)
    return CESetup(np.zeros(0), np.asarray(init.lcerel, float).copy(), np.append(lmtc, 0.0),
                   extra_columns=(("lmtc_filtered", W_EXTRA),))


def filtered():
    """Registry factory of the filtered Hill CE."""
    return CEModel("hill-filtered", filtered_rhs, filtered_advance, filtered_setup)
