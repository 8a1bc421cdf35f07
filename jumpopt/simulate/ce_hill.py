"""The Hill-type CE (docs/model.md §4): per-muscle functions, and the jump kernel composed from them (docs/model.md §10).

CE state: lcerel per muscle. F_CE = max(F_SE - F_PE, 0) (SEE and CE in series, PEE parallel to the CE);
the F-v relation is inverted for vcerel (docs/model.md §4). No internal state between steps (z is empty).
Per-muscle seam (docs/model.md §10, §13.7): `muscle_lcerel` and `muscle_rhs` take muscle m's MTC length, velocity and
active state and return its SEE force; the jump's `rhs` and the fibre task compose them.
"""
import numpy as np
from numba import njit

from ..model import (
    numba_cache,  # noqa: F401  (before any cached @njit; docs/model.md §8)
    params as P,
)
from ..model.hill import force_length, hill_velocity
from ..model.tendon import spring_force
from .body import compose_jump
from .layout import ADVANCE_SIG, NO_REFCOUNT, RHS_SIG, W_FCE, W_FPE, W_FSE, W_LCEREL, W_VCEREL, Y_CE, Y_WORK

N_STATES = 6            # lcerel per muscle
N_Z = 0


@njit(cache=True, forceinline=True, **NO_REFCOUNT)
def muscle_lcerel(m, y, z, mp, cp):
    """lcerel of muscle m (its CE state)."""
    return y[Y_CE + m]


@njit(cache=True, forceinline=True, **NO_REFCOUNT)
def muscle_rhs(m, t, y, z, lmtc, vmtc, q, mp, cp, ip, dy, w):
    """Muscle m at MTC length lmtc (m) and active state q: dlcerel/dt and CE work rate into dy, w; returns F_SE (N)."""
    lce_opt = mp[m, P.MP_LCEOPT]
    lcerel = y[Y_CE + m]
    lce = lcerel * lce_opt
    fse = spring_force(lmtc - lce, mp[m, P.MP_LSE0], mp[m, P.MP_KSE])
    fpe = spring_force(lce, mp[m, P.MP_LPE0], mp[m, P.MP_KPE]) if ip[P.IP_PEE] == 1 else 0.0
    fce = max(fse - fpe, 0.0)
    fl = force_length(lcerel, mp[m, P.MP_WIDTH], ip[P.IP_FL], mp[m, P.MP_FL_FLOOR])
    vcerel = hill_velocity(fce / mp[m, P.MP_FMAX], q, fl, lcerel, mp[m, P.MP_AREL], mp[m, P.MP_BREL],
                           mp[m, P.MP_SLOPFAC], mp[m, P.MP_FASYMPT], mp[m, P.MP_SLOPLIN], ip[P.IP_FV])
    dy[Y_CE + m] = vcerel
    dy[Y_WORK + m] = -fce * vcerel * lce_opt
    w[W_LCEREL + m] = lcerel
    w[W_VCEREL + m] = vcerel
    w[W_FSE + m] = fse
    w[W_FCE + m] = fce
    w[W_FPE + m] = fpe
    return fse


@njit(RHS_SIG, cache=True, **NO_REFCOUNT)
def rhs(t, y, z, stim, sp, mp, cp, ip, dy, w, ws):
    """The jump: skeleton, gamma, CE work and lcerel, composed from the per-muscle functions."""
    compose_jump(muscle_lcerel, muscle_rhs, t, y, z, stim, sp, mp, cp, ip, dy, w, ws)


@njit(ADVANCE_SIG, cache=True)
def advance(t0, y0, t1, y1, z, z_new, stim, sp, mp, cp, ip):
    """No state between steps: nothing to advance."""
    return 0


def setup(config, arrays, init):
    """Hill CE: the state is lcerel, no parameters beyond mp, nothing between steps."""
    from .registry import CESetup
    return CESetup(np.zeros(0), np.asarray(init.lcerel, float).copy(), np.zeros(0))
