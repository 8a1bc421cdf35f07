"""The CE seam: a new CE is one module, one registry line and its options entry; between-step states survive
rejected steps."""
import numpy as np
import pytest

from jumpopt.config import with_overrides
from jumpopt.model import ce_options
from jumpopt.simulate import Simulator, registry

import ce_examples


@pytest.fixture
def registered(monkeypatch):
    """Register the two example CE models (a registry line and an options entry each), undone after the test."""
    for name, factory in (("rigid", ce_examples.rigid), ("hill-filtered", ce_examples.filtered)):
        monkeypatch.setitem(registry.CE_MODELS, name, factory)
        monkeypatch.setitem(ce_options.CE_OPTIONS, name, None)     # no options section


def test_rigid_ce_through_the_seam(registered, hill_config):
    """muscle = "rigid" runs its own kernel: lcerel never moves, F_CE = F_SE - F_PE, no CE work; unlike Hill."""
    cfg = with_overrides(hill_config, {"model.muscle": "rigid", "integrator.t_after_last_switch": 0.2})
    res = Simulator(cfg).run()
    traj = res.trajectory
    lc = traj[[c for c in traj if c.startswith("lcerel_")]].to_numpy()
    np.testing.assert_array_equal(lc, np.broadcast_to(lc[0], lc.shape))
    np.testing.assert_allclose(traj["fce_vas"], traj["fse_vas"] - traj["fpe_vas"], rtol=0, atol=1e-9)
    assert res.ce_work == (0.0,) * 6
    hill = Simulator(with_overrides(hill_config, {"integrator.t_after_last_switch": 0.2})).run()
    assert abs(hill.height - res.height) > 1e-3


def filter_offline(t, lmtc, tau):
    """The same filter integrated independently on a fine piecewise-linear lmtc (exact per segment)."""
    z = lmtc[0]
    for i in range(1, len(t)):
        h = t[i] - t[i - 1]
        s = (lmtc[i] - lmtc[i - 1]) / h
        z = lmtc[i] - tau * s + (z - lmtc[i - 1] + tau * s) * np.exp(-h / tau)
    return z


def test_between_step_state_ignores_rejected_steps(registered, hill_config):
    """advance runs once per accepted step (never for a rejected one) and z matches an offline filter."""
    cfg = with_overrides(hill_config, {"model.muscle": "hill-filtered", "integrator.record_dt": 1e-4,
                                       "integrator.rtol": 1e-9, "integrator.atol": 1e-9})
    res = Simulator(cfg).run()
    assert res.ok and res.n_rejected > 10                      # the integrator did reject steps
    z = res.state["z"]
    assert z[6] == res.n_steps                                 # one exact update per accepted step
    traj = res.trajectory
    res2 = Simulator(with_overrides(cfg, {"integrator.rtol": 1e-12, "integrator.atol": 1e-12})).run()
    assert res2.n_steps > 2 * res.n_steps and res2.state["z"][6] == res2.n_steps
    t = traj["t"].to_numpy()
    for i, m in enumerate(["sol", "gas", "vas", "rec", "glu", "ham"]):
        ref = filter_offline(t, traj[f"lmtc_{m}"].to_numpy(), ce_examples.TAU)
        err, err_fine = abs(z[i] - ref), abs(res2.state["z"][i] - ref)
        # in-kernel z assumes lmtc linear over each step: an O(h^2) error that shrinks with the step;
        # applying an update twice (or for a rejected step) would be off by ~ h/TAU * |lmtc - z| ~ 1e-3 m
        assert err < 1e-5
        assert err_fine < max(0.5 * err, 2e-7)
    # the filtered value seen by rhs lags the MTC length (a real state, not a copy)
    assert abs(traj["lmtc_filtered_vas"].iloc[-2] - traj["lmtc_vas"].iloc[-2]) > 1e-3


def test_registry_rejects_unknown_muscle(hill_config):
    """An unregistered CE name is a config error naming the field."""
    from jumpopt.errors import ConfigError
    with pytest.raises(ConfigError, match="model.muscle"):
        with_overrides(hill_config, {"model.muscle": "nope"})
