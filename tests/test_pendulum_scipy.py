"""The pendulum release against an independent numpy/scipy statement (rtol 1e-8; docs/model.md §15.7, §15.11).

Radau for hill, BDF for biophysical-dm (Radau's stage iterates overflow the closure there; §15.11).

Both start from jumpopt's state at the release (hold and second phase); the shank angle must agree to 0.05 deg.
The kernel's rows are interpolated with cubic Hermite polynomials in (knee_angle, knee_velocity).
"""
import math
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest
from scipy.interpolate import CubicHermiteSpline

from jumpopt.pendulum import PARAM_SETS, integrate, kernel, load_pendulum_config, release_state, trajectory_frame

sys.path.insert(0, str(Path(__file__).parent))
import pendulum_reference as R


def deviation(config, ce, condition, T):
    """Largest |shank angle (jumpopt) - shank angle (scipy)| over [0, T] (deg)."""
    pc = load_pendulum_config(config)
    cp, y0, status = release_state(pc, ce, condition)
    assert status == "ok"
    params = None if ce == "hill" else tomllib.loads(PARAM_SETS["jf"].read_text())["parameters"]
    method = "Radau" if ce == "hill" else "BDF"
    sol = R.release(y0, ce, pc.activation, T=T, params=params, rtol=1e-8, atol=1e-10, method=method)
    assert sol.status == 0
    _, rows, status, _ = integrate(cp, y0, T, (pc.activation, kernel.MODE_RELEASE, 0.0, 0.0), pc, pc.numerics.max_step)
    tr = trajectory_frame(rows)
    hs = CubicHermiteSpline(tr["t"].to_numpy(), tr["knee_angle"].to_numpy(), tr["knee_velocity"].to_numpy())
    tt = np.linspace(0.0, T, int(2000 * T) + 1)
    return float(np.max(np.abs(hs(tt) - sol.sol(tt)[0])) * 180.0 / math.pi)


def test_hill_first_swing_agrees_with_scipy():
    """Hill, TD: the first 0.25 s of the drop (across the med_gas path switch at -0.785 rad)."""
    assert deviation("configs/pendulum-td.toml", "hill", "regular", 0.25) < 0.05


def test_biophysical_first_swing_agrees_with_scipy():
    """biophysical-dm, TD, after the pre-movement: the first 0.3 s (past the point where Radau stalled)."""
    assert deviation("configs/pendulum-td.toml", "biophysical-dm", "premovement", 0.3) < 0.05


def test_biophysical_cp_regular_first_swing_agrees_with_scipy():
    """biophysical-dm, CP (a = 0.06, theta0 = -0.3), regular: the first 0.3 s (through the first minimum)."""
    assert deviation("configs/pendulum-cp.toml", "biophysical-dm", "regular", 0.3) < 0.05


@pytest.mark.slow
@pytest.mark.parametrize("config,ce,condition", [
    ("configs/pendulum-td.toml", "hill", "regular"),
    ("configs/pendulum-cp.toml", "hill", "regular"),
    ("configs/pendulum-td.toml", "biophysical-dm", "premovement"),
    ("configs/pendulum-td.toml", "biophysical-dm", "regular"),
    ("configs/pendulum-cp.toml", "biophysical-dm", "premovement"),
    ("configs/pendulum-cp.toml", "biophysical-dm", "regular"),
])
def test_whole_release_agrees_with_scipy(config, ce, condition):
    """The whole 5 s release for hill (TD, CP) and biophysical-dm (TD and CP, both conditions): within 0.05 deg."""
    assert deviation(config, ce, condition, 5.0) < 0.05
