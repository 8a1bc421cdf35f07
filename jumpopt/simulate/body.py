"""The parts of every CE kernel's rhs that do not depend on the CE model.

Muscle geometry from the skeleton state, activation, and the skeleton's response to the SEE forces
(joint moments, heel contact, segment accelerations, COM and toe reaction); docs/model.md §2-§6.
"""
import numpy as np
from numba import njit

from ..model import activation as act, params as P
from ..model.geometry import joint_moments, mtc_kinematics
from ..model.skeleton import com_kinematics, heel_moment, segment_accelerations
from ..model.tendon import spring_force, spring_stiffness
from .layout import NM, W_COMVX, W_COMVY, W_COMX, W_COMY, W_FX, W_FY, W_LMTC, W_MOM, W_Q, W_STIM, Y_GAMMA, Y_PHI, Y_PHID


@njit(cache=True)
def muscle_geometry(y, mp):
    """MTC lengths (m), MTC velocities (m/s) and moment arms (3x6, m/rad) from the skeleton state."""
    return mtc_kinematics(y[Y_PHI:Y_PHI + 4], y[Y_PHID:Y_PHID + 4], mp)


@njit(cache=True)
def mtc_springs(lmtc, lce, mp, ip, m):
    """(F_SE, k_SE, F_PE, k_PE) of muscle m at CE length lce (N, N/m); PEE terms 0 when it is off; docs/model.md §4."""
    lse = lmtc - lce
    fse = spring_force(lse, mp[m, P.MP_LSE0], mp[m, P.MP_KSE])
    kse = spring_stiffness(lse, mp[m, P.MP_LSE0], mp[m, P.MP_KSE])
    if ip[P.IP_PEE] != 1:
        return fse, kse, 0.0, 0.0
    return fse, kse, spring_force(lce, mp[m, P.MP_LPE0], mp[m, P.MP_KPE]), spring_stiffness(lce, mp[m, P.MP_LPE0],
                                                                                            mp[m, P.MP_KPE])


@njit(cache=True)
def active_state(y, lcerel, mp, ip, w):
    """q per muscle from gamma (Lemaire or Hatze, docs/model.md §5; Hatze needs lcerel); stored in w."""
    q = np.empty(NM)
    for m in range(NM):
        gamma = y[Y_GAMMA + m]
        if ip[P.IP_ACTIVATION] == P.ACT_LEMAIRE:
            q[m] = act.lemaire_q(gamma, mp[m, P.MP_ACT_K], mp[m, P.MP_ACT_N], mp[m, P.MP_QMIN])
        else:
            rho = act.hatze_rho(lcerel[m], mp[m, P.MP_GETAL], mp[m, P.MP_RLDAK], mp[m, P.MP_INTS])
            q[m] = act.hatze_q(gamma, rho, mp[m, P.MP_Q0_HATZE], mp[m, P.MP_EXPHAT])
        w[W_Q + m] = q[m]
    return q


@njit(cache=True)
def activation_rates(y, stim, mp, ip, dy, w):
    """dgamma/dt per muscle into dy (Lemaire or Hatze form); STIM stored in w."""
    for m in range(NM):
        gamma = y[Y_GAMMA + m]
        if ip[P.IP_ACTIVATION] == P.ACT_LEMAIRE:
            dy[Y_GAMMA + m] = act.lemaire_dgamma(stim[m], gamma, mp[m, P.MP_TAU_ACT], mp[m, P.MP_TAU_DEACT])
        else:
            dy[Y_GAMMA + m] = act.hatze_dgamma(stim[m], gamma, mp[m, P.MP_RM], mp[m, P.MP_CA_MAX])
        w[W_STIM + m] = stim[m]


@njit(cache=True)
def skeleton_rates(y, fse, r, lmtc, sp, ip, dy, w):
    """dphi/dt, dphid/dt into dy from the SEE forces; moments, COM and toe reaction into w (docs/model.md §2, §3)."""
    phi = y[Y_PHI:Y_PHI + 4]
    phid = y[Y_PHID:Y_PHID + 4]
    c = np.cos(phi)
    s = np.sin(phi)
    K = sp[P.SP_K:P.SP_K + 16].reshape((4, 4))
    G = sp[P.SP_GK:P.SP_GK + 4]
    g, mtot = sp[P.SP_G], sp[P.SP_MTOT]
    mom = np.zeros(4)
    if ip[P.IP_HEEL] == 1:
        mom[0] = heel_moment(phi[0], phid[0], sp[P.SP_HEEL_ANGLE], sp[P.SP_HEEL_K], sp[P.SP_HEEL_C])
    if ip[P.IP_MUSCLE_FORCES] == 1:
        mom[1:] = joint_moments(r, fse)
    phidd = segment_accelerations(c, s, phid, mom, K, G, sp[P.SP_I:P.SP_I + 4], g)
    com = com_kinematics(c, s, phid, phidd, G, mtot)
    for k in range(4):
        dy[Y_PHI + k] = phid[k]
        dy[Y_PHID + k] = phidd[k]
        w[W_MOM + k] = mom[k]
    w[W_FX] = mtot * com[4]
    w[W_FY] = mtot * (com[5] + g)
    w[W_COMX], w[W_COMY], w[W_COMVX], w[W_COMVY] = com[0], com[1], com[2], com[3]
    for mu in range(NM):
        w[W_LMTC + mu] = lmtc[mu]
