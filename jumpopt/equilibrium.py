"""The initial state: static equilibrium in the squat (docs/model.md §7) or an explicit state.

2019 rule (van Soest, Casius & Lemaire 2019, §2.5; docs/model.md §7): the bi-articular SEE forces are
fixed (100 N), the mono-articular ones follow from the static moment balance at the posture, each
CE is isometric at rest (F_SE = q f_L Fmax + F_PE), and the activation is inverted at steady state,
so CE velocities and dgamma/dt are exactly zero at t = 0. The posture is kept exactly by default
(a -1.69 N m toe residual remains for set A, docs/model.md §7); the option com_over_toe solves phi_1 so that
the whole-body COM is above the toe.
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .config import Config
from .errors import ConfigError
from .model import activation as act, params as P
from .model.geometry import mtc_kinematics, mtc_length
from .model.hill import force_length
from .model.skeleton import chain_coefficients, com_state, segment_com
from .model.tendon import spring_force


class InitialState(NamedTuple):
    """The start of a simulation (SI units; gamma in the activation form's own unit)."""

    phi: np.ndarray        # rad (4)
    phid: np.ndarray       # rad/s (4)
    lcerel: np.ndarray     # (6)
    gamma: np.ndarray      # (6)
    stim0: np.ndarray      # (6)
    q: np.ndarray          # (6) active state at t = 0
    fse: np.ndarray        # N (6) SEE forces at t = 0


def required_moments(phi, sp) -> np.ndarray:
    """Static moments (toe, ankle, knee, hip) the muscles supply: g sum_{i>=j} m_i (x_i - x_j); docs/model.md §3."""
    l, d, m, _, g = P.skeleton_arrays(sp)
    r = segment_com(np.asarray(phi, float), chain_coefficients(l, d))
    joint_x = np.concatenate([[0.0], np.cumsum(l[:3] * np.cos(phi[:3]))])
    return np.array([g * np.sum(m[j:] * (r[j:, 0] - joint_x[j])) for j in range(4)])


def com_over_toe_phi1(phi, sp) -> float:
    """phi_1 (rad) that puts the whole-body COM exactly above the toe, other angles fixed (docs/model.md §7 option)."""
    l, d, m, _, _ = P.skeleton_arrays(sp)
    a = chain_coefficients(l, d)

    def com_x(phi1):
        trial = np.array([phi1, *phi[1:]])
        return com_state(trial, np.zeros(4), a, m)[0]

    return bisect_root(com_x, phi[0] - 0.5, phi[0] + 0.5)


def bisect_root(f, a: float, b: float) -> float:
    """The root of f in [a, b] by bisection to the last bit (f(a), f(b) of opposite sign; no scipy import on this path)."""
    fa, fb = f(a), f(b)
    if fa == 0.0 or fb == 0.0:
        return a if fa == 0.0 else b
    if (fa > 0.0) == (fb > 0.0):
        raise ValueError(f"no sign change of the root function on [{a}, {b}]")
    while True:
        mid = 0.5 * (a + b)
        if not a < mid < b:                     # the bracket is two adjacent doubles
            return a if abs(fa) <= abs(fb) else b
        fm = f(mid)
        if fm == 0.0:
            return mid
        if (fm > 0.0) == (fa > 0.0):
            a, fa = mid, fm
        else:
            b, fb = mid, fm


def equilibrium_state(config: Config, arrays: P.ModelArrays) -> InitialState:
    """Static equilibrium by the 2019 rule (docs/model.md §7) at the configured or the parameter set's squat posture."""
    sp, mp, ip = arrays.sp, arrays.mp, arrays.ip
    ic = config.initial_state
    phi = np.array(ic.phi if ic.phi is not None else arrays.squat_phi, float)
    if ic.com_over_toe:
        phi[0] = com_over_toe_phi1(phi, sp)
    lmtc, _, r = mtc_kinematics(phi, np.zeros(4), mp)
    m_req = required_moments(phi, sp)
    fb = ic.biarticular_force
    f = np.zeros(6)
    f[[1, 3, 5]] = fb
    # M_j = -sum_m r_jm F_m must equal the required moment at ankle (0), knee (1), hip (2)
    f[0] = (m_req[1] + r[0, 1] * f[1]) / (-r[0, 0])
    f[2] = -(m_req[2] + r[1, 1] * f[1] + r[1, 3] * f[3] + r[1, 5] * f[5]) / r[1, 2]
    f[4] = -(m_req[3] + r[2, 3] * f[3] + r[2, 5] * f[5]) / r[2, 4]
    if np.any(f <= 0):
        raise ConfigError(f"initial_state: the posture needs a non-positive mono-articular force {f.round(1).tolist()} N")
    lse = mp[:, P.MP_LSE0] + np.sqrt(f / mp[:, P.MP_KSE])
    lce = lmtc - lse
    lcerel = lce / mp[:, P.MP_LCEOPT]
    fpe = np.array([spring_force(lce[m], mp[m, P.MP_LPE0], mp[m, P.MP_KPE]) if ip[P.IP_PEE] else 0.0
                    for m in range(6)])
    fl = np.array([force_length(lcerel[m], mp[m, P.MP_WIDTH], ip[P.IP_FL], mp[m, P.MP_FL_FLOOR]) for m in range(6)])
    q = (f - fpe) / (fl * mp[:, P.MP_FMAX])
    gamma, stim0 = invert_activation(q, lcerel, mp, ip)
    return InitialState(phi, np.zeros(4), lcerel, gamma, stim0, q, f)


def invert_activation(q, lcerel, mp, ip):
    """Steady-state gamma and STIM0 for active states q (Lemaire: STIM0 = gamma; Hatze: STIM0 = gamma/c)."""
    gamma = np.empty(6)
    stim0 = np.empty(6)
    for m in range(6):
        if ip[P.IP_ACTIVATION] == P.ACT_LEMAIRE:
            if not mp[m, P.MP_QMIN] <= q[m] < 1.0:
                raise ConfigError(f"initial_state: muscle {m} needs q = {q[m]:.4g}, outside [q_min, 1)")
            gamma[m] = act.lemaire_gamma_from_q(q[m], mp[m, P.MP_ACT_K], mp[m, P.MP_ACT_N])
            stim0[m] = gamma[m]
        else:
            rho = act.hatze_rho(lcerel[m], mp[m, P.MP_GETAL], mp[m, P.MP_RLDAK], mp[m, P.MP_INTS])
            if not mp[m, P.MP_Q0_HATZE] < q[m] < 1.0:
                raise ConfigError(f"initial_state: muscle {m} needs q = {q[m]:.4g}, outside (q0, 1)")
            gamma[m] = act.hatze_gamma_from_q(q[m], rho, mp[m, P.MP_Q0_HATZE], mp[m, P.MP_EXPHAT])
            stim0[m] = gamma[m] / mp[m, P.MP_CA_MAX]
    if np.any(stim0 > 1.0):
        raise ConfigError(f"initial_state: equilibrium needs STIM0 > 1 ({stim0.round(4).tolist()})")
    return gamma, stim0


def explicit_state(config: Config, arrays: P.ModelArrays) -> InitialState:
    """The [initial_state] vectors used exactly as given (never re-equilibrated)."""
    ic = config.initial_state
    mp, ip = arrays.mp, arrays.ip
    phi = np.array(ic.phi, float)
    lcerel = np.array(ic.lcerel, float)
    gamma = np.array(ic.gamma, float)
    lmtc = mtc_length(phi, mp)
    fse = np.array([spring_force(lmtc[m] - lcerel[m] * mp[m, P.MP_LCEOPT], mp[m, P.MP_LSE0], mp[m, P.MP_KSE])
                    for m in range(6)])
    if ip[P.IP_ACTIVATION] == P.ACT_LEMAIRE:
        q = np.array([act.lemaire_q(gamma[m], mp[m, P.MP_ACT_K], mp[m, P.MP_ACT_N], mp[m, P.MP_QMIN]) for m in range(6)])
    else:
        q = np.array([act.hatze_q(gamma[m], act.hatze_rho(lcerel[m], mp[m, P.MP_GETAL], mp[m, P.MP_RLDAK],
                                                          mp[m, P.MP_INTS]), mp[m, P.MP_Q0_HATZE], mp[m, P.MP_EXPHAT])
                      for m in range(6)])
    phid = np.array(ic.phid if ic.phid is not None else np.zeros(4), float)
    return InitialState(phi, phid, lcerel, gamma, np.array(ic.stim0, float), q, fse)


def is_static(config: Config) -> bool:
    """True for the start at rest (equilibrium with the COM over the toe, §7); False for phi0 kept or explicit."""
    ic = config.initial_state
    return ic.mode == "equilibrium" and ic.com_over_toe


def initial_state(config: Config, arrays: P.ModelArrays) -> InitialState:
    """The configured start: equilibrium or explicit."""
    if config.initial_state.mode == "explicit":
        return explicit_state(config, arrays)
    return equilibrium_state(config, arrays)
