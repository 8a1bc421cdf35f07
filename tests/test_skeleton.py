"""Skeleton: the 4x4 mass-matrix form against the 12x12 Newton-Euler oracle, and energy in a passive fall."""
import numpy as np
import pytest

from jumpopt.model import params as P
from jumpopt.model.skeleton import (
    chain_coefficients,
    com_kinematics,
    mechanical_energy,
    newton_euler,
    segment_accelerations,
)


def test_mass_matrix_form_matches_newton_euler(hill_config):
    """phidd and the toe reaction (docs/model.md §2) agree with the explicit 12x12 solve to 1e-9 on 100 random states."""
    arr = P.build_model_arrays(hill_config)
    l, d, m, inertia, g = P.skeleton_arrays(arr.sp)
    K = arr.sp[P.SP_K:P.SP_K + 16].reshape(4, 4)
    G = arr.sp[P.SP_GK:P.SP_GK + 4]
    rng = np.random.default_rng(0)
    worst_acc = worst_force = 0.0
    for _ in range(100):
        phi = rng.uniform(0, np.pi, 4)
        phid = rng.uniform(-10, 10, 4)
        mom = rng.uniform(-300, 300, 4)
        c, s = np.cos(phi), np.sin(phi)
        phidd = segment_accelerations(c, s, phid, mom, K, G, inertia, g)
        com = com_kinematics(c, s, phid, phidd, G, m.sum())
        grf = m.sum() * np.array([com[4], com[5] + g])
        phidd_ne, forces = newton_euler(phi, phid, mom, l, d, m, inertia, g)
        scale = max(1.0, np.abs(phidd_ne).max())
        worst_acc = max(worst_acc, np.abs(phidd - phidd_ne).max() / scale)
        worst_force = max(worst_force, np.abs(grf - forces[0]).max() / max(1.0, np.abs(forces[0]).max()))
    assert worst_acc < 1e-9
    assert worst_force < 1e-9


def passive_fall(make_sim, hill_config, **over):
    """A 0.3 s fall with the muscle moments removed, from a posture that drives the heel into the floor."""
    base = dict(model__muscle_forces=False, integrator__takeoff_detection=False, model__heel_damping=0.0,
                stimulation__switch_times=(0.0,) * 6, integrator__t_after_last_switch=0.3,
                integrator__lcerel_min=1e-6, integrator__lcerel_max=1e6, integrator__record_dt=1e-3,
                initial_state__mode="explicit",
                initial_state__phi=(2.6, 1.2, 2.2, 1.3), initial_state__phid=(3.0, 0.0, 0.0, 0.0),
                initial_state__lcerel=(1.0,) * 6, initial_state__gamma=(0.1,) * 6, initial_state__stim0=(0.1,) * 6)
    base.update(over)
    sim = make_sim(hill_config, **base)
    return sim, sim.run()


def energy_series(sim, traj):
    """Total mechanical energy (J) along a trajectory, heel spring included."""
    l, d, m, inertia, g = P.skeleton_arrays(sim.arrays.sp)
    a = chain_coefficients(l, d)
    phi = traj[[f"phi{k}" for k in range(1, 5)]].to_numpy()
    phid = traj[[f"phid{k}" for k in range(1, 5)]].to_numpy()
    return np.array([mechanical_energy(phi[i], phid[i], a, m, inertia, g, sim.arrays.sp[P.SP_HEEL_ANGLE],
                                       sim.arrays.sp[P.SP_HEEL_K]) for i in range(len(phi))])


def test_passive_fall_conserves_energy_adaptive(make_sim, hill_config):
    """Kinetic + potential + heel-spring energy is conserved to 1e-6 of the potential-energy drop over 0.3 s."""
    sim, res = passive_fall(make_sim, hill_config, integrator__rtol=1e-12, integrator__atol=1e-12)
    traj = res.trajectory
    assert res.t_stop == pytest.approx(0.3)
    assert traj["moment_heel"].min() < -10.0          # the heel spring really was compressed
    e = energy_series(sim, traj)
    pe_drop = 9.81 * sim.arrays.sp[P.SP_MTOT] * (traj["com_y"].iloc[0] - traj["com_y"].min())
    assert pe_drop > 50.0
    assert np.abs(e - e[0]).max() < 1e-6 * pe_drop


def test_passive_fall_heun_energy_error_falls_with_dt(make_sim, hill_config):
    """Heun's energy error over the fall shrinks as dt shrinks (about fourfold per halving at second order)."""
    errors = []
    for dt in (4e-4, 2e-4, 1e-4):
        sim, res = passive_fall(make_sim, hill_config, integrator__method="heun", integrator__dt=dt,
                                integrator__record_dt=4e-4)
        e = energy_series(sim, res.trajectory)
        errors.append(np.abs(e - e[0]).max())
    assert errors[0] > errors[1] > errors[2]
    assert errors[1] / errors[2] > 2.5


def test_heel_moment_sign(make_sim, hill_config):
    """The heel spring pushes phi_1 back below the heel angle: moment = -k (phi1 - heel angle)."""
    sim, res = passive_fall(make_sim, hill_config)
    t = res.trajectory
    pen = (t["phi1"] - sim.arrays.sp[P.SP_HEEL_ANGLE]).clip(lower=0)
    np.testing.assert_allclose(t["moment_heel"], -3000.0 * pen, atol=1e-9)
