"""The shipped start at rest (docs/model.md §7, §8): zero accelerations, no drift, and shift invariance."""
import json
import subprocess
import sys

import numpy as np
import pytest

from jumpopt.config import P1, load_config, with_overrides
from jumpopt.simulate import Simulator, layout as L
from jumpopt.simulate.body import N_WS

from conftest import CONFIGS

# the reference Huxley solver (Heun) on a 5x coarser grid and a 2x longer step (the coarsest stable one): the same
# code paths at ~1/10 of the cost
COARSE_REFERENCE = {"huxley.dx": 0.05, "integrator.dt": 2e-5}
STATIC = {"hill": {}, "huxley-fast": {}, "huxley-dm": {}, "huxley": COARSE_REFERENCE}


def shipped(name: str, **overrides):
    """The shipped config of that name, with the STATIC overrides and more."""
    return with_overrides(load_config(CONFIGS / f"{name}.toml"), {**STATIC[name], **overrides})


def start_rates(sim: Simulator):
    """dy/dt and the outputs w at t = 0 with the resting stimulation."""
    y = sim.y0.copy()
    dy, w, ws = np.zeros_like(y), np.zeros(L.NW), np.zeros(N_WS)
    sim.ce.rhs(0.0, y, sim.setup.z, sim.init.stim0.copy(), sim.arrays.sp, sim.mp, sim.setup.cp, sim.arrays.ip, dy, w, ws)
    return dy, w


@pytest.fixture(scope="module")
def sims():
    """One Simulator per shipped static config (built once)."""
    cache = {}

    def get(name, **overrides):
        key = (name, tuple(sorted(overrides.items())))
        if key not in cache:
            cache[key] = Simulator(shipped(name, **overrides))
        return cache[key]
    return get


@pytest.mark.parametrize("name", STATIC)
def test_shipped_start_is_at_rest(name, sims):
    """|phi''(0)| < 1e-9 rad/s^2, every CE and activation at rest, the COM over the toe."""
    sim = sims(name)
    assert sim.config.initial_state.com_over_toe
    dy, w = start_rates(sim)
    assert np.abs(L.Y.get(dy, "phid")).max() < 1e-9
    assert np.abs(L.Y.get(dy, "phi")).max() == 0.0
    assert np.abs(L.Y.get(dy, "gamma")).max() < 1e-9
    assert abs(L.W.get(w, "comx")) < 1e-12
    assert sim.init.phi[0] == pytest.approx(2.26695211705, abs=1e-10)     # phi_1 solved, phi_2..4 of segpar row 11
    np.testing.assert_array_equal(sim.init.phi[1:], sim.arrays.squat_phi[1:])


def test_phi0_kept_start_is_not_static(hill_config):
    """The named alternative com_over_toe = false keeps phi0 and is not at rest (docs/model.md §7: 4.44 rad/s^2)."""
    sim = Simulator(with_overrides(hill_config, {"initial_state.com_over_toe": False}))
    dy, _ = start_rates(sim)
    assert L.Y.get(dy, "phid", 0) == pytest.approx(4.44, abs=0.01)
    assert not sim.hold_rest


def test_explicit_start_is_never_held(wong_config):
    """The C-code baseline keeps its explicit start, integrated from t = 0."""
    assert not Simulator(wong_config).hold_rest


@pytest.mark.parametrize("name,hold", [("hill", True), ("hill", False), ("huxley-fast", True), ("huxley-fast", False),
                                       ("huxley-dm", True), ("huxley-dm", False), ("huxley", True)])
def test_angles_stay_at_phi0_until_the_switch(name, hold, sims):
    """Every switch at 0.2 s: the angles stay within 1e-9 rad of phi0 until 0.2 s (integrated too: hold_rest off)."""
    sim = sims(name, **{"integrator.hold_rest": hold, "integrator.record_dt": 0.005})
    res = sim.run([0.2] * 6)
    tr = res.trajectory
    before = tr[tr["t"] <= 0.2 + 1e-12]
    assert len(before) == 41 and before["t"].iloc[-1] == pytest.approx(0.2)
    dphi = np.abs(before[["phi1", "phi2", "phi3", "phi4"]].to_numpy() - sim.init.phi).max()
    assert dphi < 1e-9
    after = tr[tr["t"] > 0.25]
    assert np.abs(after["phi1"].to_numpy() - sim.init.phi[0]).max() > 1e-2     # and then it jumps


@pytest.mark.parametrize("name", STATIC)
def test_common_shift_of_switch_times_is_invisible(name, sims):
    """At P1, shifting all switch times by +0.05 s and +0.1 s (multiples of the Heun dt) changes the height < 1e-9 m."""
    sim = sims(name)
    base = sim.run(P1, record=False)
    assert base.height > 1.0 and str(base.status) in ("ok", "lcerel_out")
    for shift in (0.05, 0.1):
        res = sim.run(np.array(P1) + shift, record=False)
        assert abs(res.height - base.height) < 1e-9
        assert res.takeoff_time - shift == pytest.approx(base.takeoff_time, abs=1e-9)
        assert res.status == base.status


def test_relative_switch_times_in_the_json_summary():
    """`simulate --json` adds switch_times_from_first and switch_times_before_takeoff (per muscle, s)."""
    T = [0.1556, 0.15, 0.1, 0.1285, 0.1, 0.1184]
    p = subprocess.run([sys.executable, "-m", "jumpopt.cli", "simulate", str(CONFIGS / "hill.toml"), "--json",
                        "--switch-times", ",".join(map(str, T))], capture_output=True, text=True, check=True)
    d = json.loads(p.stdout)
    assert d["switch_times"] == T
    np.testing.assert_allclose(d["switch_times_from_first"], np.array(T) - 0.1, atol=1e-15)
    np.testing.assert_allclose(d["switch_times_before_takeoff"], d["takeoff_time"] - np.array(T), atol=1e-15)
    assert min(d["switch_times_from_first"]) == 0.0 and d["switch_times_before_takeoff"][2] > 0.2
