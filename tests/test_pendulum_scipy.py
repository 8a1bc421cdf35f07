"""The pendulum release against an independent numpy/scipy statement (Radau, rtol 1e-8; docs/model.md §15.7).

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
    sol = R.release(y0, ce, pc.activation, T=T, params=params, rtol=1e-8, atol=1e-10)
    assert sol.status == 0
    _, rows, status, _ = integrate(cp, y0, T, (pc.activation, kernel.MODE_RELEASE, 0.0, 0.0), pc, pc.numerics.max_step)
    tr = trajectory_frame(rows)
    hs = CubicHermiteSpline(tr["t"].to_numpy(), tr["knee_angle"].to_numpy(), tr["knee_velocity"].to_numpy())
    tt = np.linspace(0.0, T, int(2000 * T) + 1)
    return float(np.max(np.abs(hs(tt) - sol.sol(tt)[0])) * 180.0 / math.pi)


def test_hill_first_swing_agrees_with_scipy():
    """Hill, TD: the first 0.25 s of the drop (across the med_gas path switch at -0.785 rad)."""
    assert deviation("configs/pendulum-td.toml", "hill", "regular", 0.25) < 0.05


@pytest.mark.slow
@pytest.mark.parametrize("ce,condition", [("hill", "regular"), ("biophysical-dm", "premovement")])
def test_whole_release_agrees_with_scipy(ce, condition):
    """The whole 5 s release, TD, for hill and biophysical-dm (after the pre-movement): within 0.05 deg."""
    assert deviation("configs/pendulum-td.toml", ce, condition, 5.0) < 0.05
