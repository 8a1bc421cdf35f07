"""Static start (docs/model.md §7): the docs/model.md §7 numbers to their printed digits, and rest at t = 0."""
import numpy as np
import pytest

from jumpopt.config import with_overrides
from jumpopt.equilibrium import equilibrium_state, required_moments
from jumpopt.model import params as P
from jumpopt.model.geometry import mtc_length
from jumpopt.model.skeleton import chain_coefficients, com_state
from jumpopt.simulate import Simulator, layout as L
from jumpopt.simulate.body import N_WS

EXPLICIT_KEYS = ("phi", "phid", "lcerel", "gamma", "stim0")


def printed(actual, expected, decimals):
    """Agreement to the printed digits: within half a unit of the last printed decimal."""
    np.testing.assert_array_less(np.abs(np.asarray(actual) - np.asarray(expected)), 0.5 * 10.0 ** -decimals + 1e-12)


def set_b_equilibrium(wong_config):
    """configs/wong2016.toml turned into an equilibrium start at fi22 (phi0 kept: the §7.3 numbers are for it)."""
    over = {f"initial_state.{k}": None for k in EXPLICIT_KEYS}
    over["initial_state.mode"] = "equilibrium"
    over["model.com_distance"] = None      # set B's own d (d4 = 0.2922 m), as in the docs/model.md §7 tables
    over["initial_state.com_over_toe"] = False
    return with_overrides(wong_config, over)


def variant(cfg, **kv):
    """cfg with dotted overrides given as section__field."""
    return with_overrides(cfg, {k.replace("__", "."): v for k, v in kv.items()})


def test_set_a_numbers(hill_config):
    """Set A, row-11 posture, 100-N rule: F_SEE, SEE elongation, lcerel0, q0 and STIM0 (docs/model.md §7)."""
    arr = P.build_model_arrays(hill_config)
    st = equilibrium_state(hill_config, arr)
    printed(st.fse, [2059.013, 100, 3475.540, 100, 1849.922, 100], 3)
    lmtc = mtc_length(st.phi, arr.mp)
    printed(lmtc - st.lcerel * arr.mp[:, P.MP_LCEOPT] - arr.mp[:, P.MP_LSE0],
            [0.004781, 0.002379, 0.003977, 0.002483, 0.003650, 0.002340], 6)
    printed(st.lcerel, [1.144623, 1.121295, 1.319954, 1.038709, 1.084194, 1.297901], 6)
    printed(st.q, [0.258527, 0.025055, 0.432230, 0.033334, 0.370173, 0.027176], 6)
    printed(st.stim0, [0.191457, 0.052884, 0.276959, 0.061230, 0.245509, 0.055131], 6)
    np.testing.assert_array_equal(st.gamma, st.stim0)
    parabolic = variant(hill_config, model__force_length="parabolic")
    printed(equilibrium_state(parabolic, P.build_model_arrays(parabolic)).q,
            [0.275769, 0.026231, 0.573326, 0.033493, 0.378541, 0.034867], 6)
    hatze = variant(hill_config, model__force_length="parabolic", model__activation="hatze")
    printed(equilibrium_state(hatze, P.build_model_arrays(hatze)).stim0,
            [0.080361, 0.032234, 0.095802, 0.040265, 0.102810, 0.028189], 6)


def test_posture_numbers(hill_config, wong_config):
    """MTC lengths, required moments (docs/model.md §3 table), squat COM and standing heights (docs/model.md §9)."""
    arr = P.build_model_arrays(hill_config)
    lmtc = mtc_length(arr.squat_phi, arr.mp)
    printed(lmtc, [0.303332, 0.440133, 0.286733, 0.426618, 0.370488, 0.507322], 6)
    printed(required_moments(arr.squat_phi, arr.sp), [-1.691, 84.679, -146.231, 118.895], 3)
    l, d, m, _, _ = P.skeleton_arrays(arr.sp)
    com = com_state(arr.squat_phi, np.zeros(4), chain_coefficients(l, d), m)
    printed(com[:2], [-0.00210, 0.77509], 5)
    printed([arr.standing_height], [1.0808], 4)
    cfg_b = set_b_equilibrium(wong_config)
    arr_b = P.build_model_arrays(cfg_b)
    lmtc_b = mtc_length(arr_b.squat_phi, arr_b.mp)
    printed(lmtc_b, [0.312675, 0.450086, 0.284831, 0.427203, 0.366083, 0.503028], 6)
    printed(required_moments(arr_b.squat_phi, arr_b.sp), [-0.0078, 107.930, -118.177, 116.921], 3)
    printed([arr_b.standing_height], [1.0303], 4)


def test_set_b_numbers(wong_config):
    """Set B, fi22, 100-N rule (docs/model.md §7): F_SEE and lcerel0."""
    cfg = set_b_equilibrium(wong_config)
    st = equilibrium_state(cfg, P.build_model_arrays(cfg))
    printed(st.fse, [2971.421, 100, 2807.906, 100, 1818.075, 100], 3)
    printed(st.lcerel, [1.296999, 1.302268, 1.303831, 1.045930, 1.062327, 1.256619], 6)


def rates_at_start(config):
    """dy/dt and w at t = 0 from the simulator's own rhs."""
    sim = Simulator(config)
    dy = np.zeros_like(sim.y0)
    w = np.zeros(L.NW)
    sim.ce.rhs(0.0, sim.y0, sim.setup.z, sim.init.stim0.copy(), sim.arrays.sp, sim.mp, sim.setup.cp,
               sim.arrays.ip, dy, w, np.zeros(N_WS))
    return sim, dy, w


@pytest.mark.parametrize("fl,act", [("quartic", "lemaire"), ("parabolic", "hatze")])
def test_rest_at_start(hill_config, fl, act):
    """CE velocities and dgamma/dt vanish at t = 0; with phi0 kept, phidd are the toe residual's (docs/model.md §7)."""
    cfg = variant(hill_config, model__force_length=fl, model__activation=act)
    sim, dy, w = rates_at_start(cfg)
    assert np.abs(dy[L.Y_CE:L.Y_CE + 6]).max() < 1e-9
    assert np.abs(L.Y.get(dy, "gamma")).max() < 1e-9
    if (fl, act) == ("quartic", "lemaire"):
        # docs/model.md §7 quotes "about" these values: agreement to 0.01 rad/s^2
        np.testing.assert_allclose(L.Y.get(dy, "phid"), [4.44, -0.44, -1.58, -0.06], atol=0.01)
        printed([L.W.get(w, "fy")], [799.5], 1)


def test_com_over_toe_rests_completely(hill_config):
    """With the COM put over the toe, the segment accelerations vanish too; phi_1 as in docs/model.md §7."""
    cfg = variant(hill_config, initial_state__com_over_toe=True)
    sim, dy, w = rates_at_start(cfg)
    assert sim.init.phi[0] == pytest.approx(2.26695211705, abs=1e-10)
    assert np.abs(L.Y.get(dy, "phid")).max() < 1e-9
    assert np.abs(dy[L.Y_CE:L.Y_CE + 6]).max() < 1e-9
    assert L.W.get(w, "fy") == pytest.approx(9.81 * sim.arrays.sp[P.SP_MTOT], rel=1e-12)
    assert abs(L.W.get(w, "comx")) < 1e-12


def test_explicit_state_is_used_exactly(wong_config):
    """The explicit [initial_state] reaches the integrator unchanged (no re-equilibration)."""
    sim = Simulator(wong_config)
    ic = wong_config.initial_state
    np.testing.assert_array_equal(L.Y.get(sim.y0, "phi"), ic.phi)
    np.testing.assert_array_equal(L.Y.get(sim.y0, "gamma"), ic.gamma)
    np.testing.assert_array_equal(sim.y0[L.Y_CE:L.Y_CE + 6], ic.lcerel)
    np.testing.assert_array_equal(sim.init.stim0, ic.stim0)
    res = sim.run()
    assert res.trajectory["phi1"].iloc[0] == ic.phi[0]


def test_bisect_root_reaches_adjacent_doubles():
    """The static start's root finder: the cube root of 2 to one ulp, and a bracket without a sign change refused."""
    import math

    from jumpopt.equilibrium import bisect_root
    r = bisect_root(lambda x: x ** 3 - 2.0, 0.0, 2.0)
    assert abs(r - 2.0 ** (1.0 / 3.0)) <= math.ulp(r)
    with pytest.raises(ValueError, match="no sign change"):
        bisect_root(lambda x: x * x + 1.0, -1.0, 1.0)


def test_simulating_without_record_imports_no_pandas():
    """An optimiser's jump (record=False) loads neither pandas nor scipy.optimize: the warm start stays short."""
    import subprocess
    import sys
    code = ("import sys; from jumpopt.config import load_config; from jumpopt.simulate import Simulator; "
            "Simulator(load_config('configs/quick.toml')).run(record=False); "
            "print('pandas' in sys.modules, 'scipy.optimize' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split()
    assert out == ["False", "False"]
