"""The Hill-type CE kernel: one rhs for the whole jump (docs/model.md §4).

CE state: lcerel per muscle. F_CE = max(F_SE - F_PE, 0) (SEE and CE in series, PEE parallel to the CE);
the F-v relation is inverted for vcerel (docs/model.md §4). No internal state between steps (z is empty).
"""
import numpy as np
from numba import njit

from ..model import params as P
from ..model.hill import force_length, hill_velocity
from ..model.tendon import spring_force
from .body import activation_rates, active_state, muscle_geometry, skeleton_rates
from .layout import (ADVANCE_SIG, RHS_SIG, W_FCE, W_FPE, W_FSE, W_LCEREL, W_VCEREL, Y_CE, Y_WORK)

N_STATES = 6            # lcerel per muscle
N_Z = 0


@njit(RHS_SIG, cache=True)
def rhs(t, y, z, stim, sp, mp, cp, ip, dy, w):
    """Derivative of the Hill-model state: skeleton, gamma, CE work, lcerel."""
    lmtc, vmtc, r = muscle_geometry(y, mp)
    lcerel = y[Y_CE:Y_CE + 6]
    q = active_state(y, lcerel, mp, ip, w)
    fse = np.empty(6)
    for m in range(6):
        lce_opt = mp[m, P.MP_LCEOPT]
        lce = lcerel[m] * lce_opt
        fse[m] = spring_force(lmtc[m] - lce, mp[m, P.MP_LSE0], mp[m, P.MP_KSE])
        fpe = spring_force(lce, mp[m, P.MP_LPE0], mp[m, P.MP_KPE]) if ip[P.IP_PEE] == 1 else 0.0
        fce = max(fse[m] - fpe, 0.0)
        fl = force_length(lcerel[m], mp[m, P.MP_WIDTH], ip[P.IP_FL], mp[m, P.MP_FL_FLOOR])
        vcerel = hill_velocity(fce / mp[m, P.MP_FMAX], q[m], fl, lcerel[m], mp[m, P.MP_AREL], mp[m, P.MP_BREL],
                               mp[m, P.MP_SLOPFAC], mp[m, P.MP_FASYMPT], mp[m, P.MP_SLOPLIN], ip[P.IP_FV])
        dy[Y_CE + m] = vcerel
        dy[Y_WORK + m] = -fce * vcerel * lce_opt
        w[W_LCEREL + m] = lcerel[m]
        w[W_VCEREL + m] = vcerel
        w[W_FSE + m] = fse[m]
        w[W_FCE + m] = fce
        w[W_FPE + m] = fpe
    activation_rates(y, stim, mp, ip, dy, w)
    skeleton_rates(y, fse, r, lmtc, sp, ip, dy, w)


@njit(ADVANCE_SIG, cache=True)
def advance(t0, y0, t1, y1, z, z_new, stim, sp, mp, cp, ip):
    """No state between steps: nothing to advance."""
    return 0
