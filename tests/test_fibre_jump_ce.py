"""The jump's CE models at fibre level, through their per-muscle functions (docs/model.md §10, §13.7)."""
import numpy as np
import pytest

from jumpopt.config import load_fibre_config
from jumpopt.fibre import run_protocol

SHORT = {"protocol.tiso": 0.3, "protocol.thold": 0.3}


@pytest.mark.parametrize("ce", ["hill", "huxley-dm", "huxley-fast"])
def test_isometric_force_is_q_fl_fmax(ce):
    """At the reference length F = q Fmax for every active state (f_L = 1; the CEs' isometric steady state)."""
    fc = load_fibre_config(overrides={"protocol.tiso": 0.3, "protocol.acts": [0.25, 0.5, 1.0]})
    rep, _, status = run_protocol("fpca", ce, fc)
    assert status == "ok"
    assert rep["force"] == pytest.approx([0.25, 0.5, 1.0], abs=1e-6)


def test_huxley_fast_agrees_with_the_reference_on_stretch():
    """huxley-fast vs the Heun 1e-5 reference on the stretch protocol (short holds): 2e-3 F0 (docs/model.md §11.2)."""
    fc = load_fibre_config(overrides=SHORT)
    runs = {}
    for ce in ("huxley", "huxley-fast"):
        rep, tr, status = run_protocol("stretch", ce, fc)
        assert status == "ok"
        runs[ce] = (rep, tr)
    a, b = runs["huxley"][1], runs["huxley-fast"][1]
    fb = np.interp(a.t.to_numpy(), b.t.to_numpy(), b.force.to_numpy())
    assert np.abs(fb - a.force.to_numpy()).max() < 2e-3
    assert runs["huxley-fast"][0]["srs"] == pytest.approx(runs["huxley"][0]["srs"], rel=2e-3)
    assert runs["huxley"][0]["peak_force"] > 1.05


def test_hill_has_no_history():
    """Hill: srs_repeat within 1 % of srs once the return has settled (isi 0.01, 0.1, 1 s)."""
    for isi in (0.01, 0.1, 1.0):
        fc = load_fibre_config(overrides={**SHORT, "protocol.isi": isi})
        rep, _, status = run_protocol("stretch", "hill", fc)
        assert status == "ok"
        assert abs(rep["srs_repeat"] / rep["srs"] - 1) < 0.01


def test_huxley_dm_follows_the_lengthening_force_velocity_branch():
    """huxley-dm in fv: force rises with lengthening and falls with shortening, 1 at v = 0."""
    fc = load_fibre_config(overrides={"protocol.tiso": 0.2, "protocol.velocities": [-1.0, 0.0, 1.0]})
    rep, _, status = run_protocol("fv", "huxley-dm", fc)
    assert status == "ok"
    f = rep["force"]
    assert f[0] < 0.9 and abs(f[1] - 1.0) < 1e-3 and f[2] > 1.1
