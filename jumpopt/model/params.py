"""Model parameters as typed arrays, built once from a config (no globals in kernels).

Three arrays travel into every kernel:
- `sp` (float64[NSP]): skeleton and global constants, indexed by the SP_* constants;
- `mp` (float64[6, NMP]): one row per muscle (sol gas vas rec glu ham), columns the MP_* constants;
- `ip` (int64[NIP]): model variant switches, indexed by the IP_* constants.
CE models add their own `cp` (float64) array. All values are SI (m, kg, s, N, rad).
"""
from __future__ import annotations

from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from . import hill
from .muscles import MUSCLES
from .parameter_sets import load_parameter_set
from .skeleton import chain_coefficients, inertia_coefficients
from .tendon import pee_coefficient, see_coefficient

if TYPE_CHECKING:
    from ..config import Config

# skeleton / global vector sp
SP_L, SP_D, SP_M, SP_I = 0, 4, 8, 12          # 4 values each: length, COM from distal, mass, inertia
SP_G = 16                                      # gravity (m/s^2)
SP_HEEL_ANGLE, SP_HEEL_K, SP_HEEL_C = 17, 18, 19
SP_K, SP_GK, SP_MTOT = 20, 36, 40               # derived: K_jk (16, row-major), G_k (4), total mass
NSP = 41

# muscle matrix mp columns
(MP_FMAX, MP_LCEOPT, MP_LSE0, MP_KSE, MP_LPE0, MP_KPE, MP_WIDTH, MP_AREL, MP_BREL, MP_SLOPFAC,
 MP_FASYMPT, MP_SLOPLIN, MP_FL_FLOOR, MP_TAU_ACT, MP_TAU_DEACT, MP_ACT_K, MP_ACT_N, MP_QMIN,
 MP_RM, MP_CA_MAX, MP_Q0_HATZE, MP_RLDAK, MP_INTS, MP_GETAL, MP_EXPHAT, MP_STIM0, MP_SWITCH) = range(27)
MP_A0, MP_A1, MP_A2 = 27, 30, 33               # MTC polynomial coefficients, 3 joints each
NMP = 36

# option switches ip
IP_ACTIVATION, IP_FL, IP_FV, IP_PEE, IP_HEEL, IP_MUSCLE_FORCES = range(6)
NIP = 6
ACT_LEMAIRE, ACT_HATZE = 0, 1

N_MUSCLES = len(MUSCLES)
JOINTS = ("ankle", "knee", "hip")


class ModelArrays(NamedTuple):
    """The typed arrays of one model: sp, mp, ip (see module docstring) and the standing COM height."""

    sp: np.ndarray
    mp: np.ndarray
    ip: np.ndarray
    standing_height: float     # m, COM height upright with the heel down (docs/model.md §9)
    squat_phi: np.ndarray      # rad, the parameter set's squat posture


def build_model_arrays(config: Config) -> ModelArrays:
    """Translate a config and its parameter set into the sp, mp, ip arrays."""
    ps = load_parameter_set(config)
    seg, mus, hz = ps["segments"], ps["muscles"], ps["hatze"]
    mc, ac = config.model, config.activation

    sp = np.zeros(NSP)
    sp[SP_L:SP_L + 4] = seg["length"]
    sp[SP_D:SP_D + 4] = seg["com_from_distal"] if mc.com_distance is None else mc.com_distance
    sp[SP_M:SP_M + 4] = seg["mass"]
    sp[SP_I:SP_I + 4] = seg["inertia"]
    sp[SP_G] = mc.gravity
    sp[SP_HEEL_ANGLE] = seg["heel_angle"]
    sp[SP_HEEL_K] = seg["heel_stiffness"] if mc.heel_stiffness is None else mc.heel_stiffness
    sp[SP_HEEL_C] = mc.heel_damping
    K, G = inertia_coefficients(chain_coefficients(sp[SP_L:SP_L + 4], sp[SP_D:SP_D + 4]), sp[SP_M:SP_M + 4])
    sp[SP_K:SP_K + 16] = K.ravel()
    sp[SP_GK:SP_GK + 4] = G
    sp[SP_MTOT] = sp[SP_M:SP_M + 4].sum()

    fl_form = hill.FL_QUARTIC if mc.force_length == "quartic" else hill.FL_PARABOLIC
    fl_floor = mc.fl_floor if mc.fl_floor is not None else (1e-6 if fl_form == hill.FL_QUARTIC else 1e-5)
    mp = np.zeros((N_MUSCLES, NMP))
    fmax = np.asarray(mus["fmax"], float)
    lce_opt = np.asarray(mus["lce_opt"], float)
    lse0 = np.asarray(mus["lse_slack"], float)
    width = float(mus["width"])
    mp[:, MP_FMAX] = fmax
    mp[:, MP_LCEOPT] = lce_opt
    mp[:, MP_LSE0] = lse0
    mp[:, MP_KSE] = see_coefficient(fmax, lse0, mus["see_strain_at_fmax"])
    mp[:, MP_LPE0] = mus["pee_slack_rel"] * lce_opt
    mp[:, MP_KPE] = pee_coefficient(fmax, lce_opt, width, mus["pee_slack_rel"], mus["pee_force_at_width"])
    mp[:, MP_WIDTH] = width
    for col, key in ((MP_AREL, "arel"), (MP_BREL, "brel"), (MP_SLOPFAC, "slopfac"),
                     (MP_FASYMPT, "fasympt"), (MP_SLOPLIN, "sloplin")):
        mp[:, col] = mus[key]
    mp[:, MP_FL_FLOOR] = fl_floor
    mp[:, MP_TAU_ACT] = ac.tau_act
    mp[:, MP_TAU_DEACT] = ac.tau_deact
    mp[:, MP_ACT_K] = ac.k
    mp[:, MP_ACT_N] = ac.n
    mp[:, MP_QMIN] = ac.q_min
    mp[:, MP_RM] = hz["rm"]
    mp[:, MP_CA_MAX] = hz["c"]
    mp[:, MP_Q0_HATZE] = hz["q0"]
    mp[:, MP_RLDAK] = hz["rldak"]
    mp[:, MP_INTS] = hz["ints"]
    mp[:, MP_GETAL] = hz["getal"] if ac.getal is None else ac.getal
    mp[:, MP_EXPHAT] = hz["exphat"] if ac.exphat is None else ac.exphat
    for j, joint in enumerate(JOINTS):
        mp[:, MP_A0 + j] = mus["mtc_a0"][joint]
        mp[:, MP_A1 + j] = mus["mtc_a1"][joint]
        mp[:, MP_A2 + j] = mus["mtc_a2"][joint]
    mp[:, MP_SWITCH] = config.stimulation.switch_times

    ip = np.zeros(NIP, dtype=np.int64)
    ip[IP_ACTIVATION] = ACT_LEMAIRE if mc.activation == "lemaire" else ACT_HATZE
    ip[IP_FL] = fl_form
    ip[IP_FV] = hill.FV_2019 if mc.force_velocity == "2019" else hill.FV_1993
    ip[IP_PEE] = int(mc.pee)
    ip[IP_HEEL] = int(mc.heel_contact)
    ip[IP_MUSCLE_FORCES] = int(mc.muscle_forces)

    return ModelArrays(sp, mp, ip, standing_com_height(sp), np.asarray(seg["squat_phi"], float))


def skeleton_arrays(sp):
    """(l, d, m, inertia, g) views of the skeleton vector."""
    return (sp[SP_L:SP_L + 4], sp[SP_D:SP_D + 4], sp[SP_M:SP_M + 4], sp[SP_I:SP_I + 4], sp[SP_G])


def standing_com_height(sp) -> float:
    """COM height upright with the heel down: phi_1 = heel angle, phi_2..4 = pi/2 (docs/model.md §9)."""
    from .skeleton import chain_coefficients, com_state
    l, d, m, _, _ = skeleton_arrays(sp)
    phi = np.array([sp[SP_HEEL_ANGLE], np.pi / 2, np.pi / 2, np.pi / 2])
    return float(com_state(phi, np.zeros(4), chain_coefficients(l, d), m)[1])
