"""huxley-fast (docs/model.md §11.2) against the reference Huxley solver, and its own invariants."""
import math
import os
from concurrent.futures import ProcessPoolExecutor

import numpy as np
import pytest

from jumpopt.config import MUSCLES, with_overrides
from jumpopt.crossbridge import constant_velocity_force_fast, steady_fv
from jumpopt.simulate import Simulator, ce_huxley_fast as F

from conftest import CONFIGS, load_phi0

FMAX = np.array([8000, 4000, 9000, 3000, 5000, 4000.0])
P1 = (0.0556, 0.05, 0.0, 0.0285, 0.0, 0.0184)


@pytest.fixture(scope="module")
def fast_config():
    """configs/huxley-fast.toml."""
    return load_phi0(CONFIGS / "huxley-fast.toml")


def max_force_error(a, b):
    """max over muscles and common record times of |F_SE,a - F_SE,b| / Fmax."""
    n = min(len(a), len(b)) - 1                     # the last rows are the (different) stop times
    return max(np.abs(a[f"fse_{m}"].to_numpy()[:n] - b[f"fse_{m}"].to_numpy()[:n]).max() / f
               for m, f in zip(MUSCLES, FMAX))


def test_against_reference_p1(fast_config, huxley_reference):
    """P1: height within 1 mm, take-off within 1e-4 s, max |dF_SE| <= 0.5 % Fmax of the reference."""
    ref = huxley_reference(P1)
    fast = Simulator(fast_config).run(P1)
    assert ref.ok and fast.ok
    assert abs(fast.height - ref.height) < 1e-3
    assert abs(fast.takeoff_time - ref.takeoff_time) < 1e-4
    assert max_force_error(fast.trajectory, ref.trajectory) <= 5e-3
    np.testing.assert_allclose(fast.extras["detach_total"], ref.extras["detach_total"], rtol=2e-2)
    print(f"P1 fast - reference: {1e3 * (fast.height - ref.height):+.3f} mm, "
          f"{1e3 * (fast.takeoff_time - ref.takeoff_time):+.4f} ms, "
          f"{100 * max_force_error(fast.trajectory, ref.trajectory):.3f} % Fmax")


def test_invariants_p1(fast_config):
    """Force balance to round-off, 0 <= n <= max a, no bin above the drop threshold ever dropped."""
    res = Simulator(fast_config).run(P1)
    for m, f in zip(MUSCLES, FMAX):
        assert np.abs(res.trajectory[f"balance_{m}"]).max() < 1e-9 * f
    ex = res.extras
    assert max(ex["dropped_max_rel"]) <= fast_config.huxley.fast_drop
    assert max(ex["window_max"]) < fast_config.huxley.fast_window * 3 // 4
    z = res.state["z"]
    wcap = fast_config.huxley.fast_window
    for m in range(6):
        b = 1 + m * (F.NH + wcap)
        ja, jb = int(z[b + F.H_JA]), int(z[b + F.H_JB])
        n = z[b + F.NH + ja:b + F.NH + jb + 1]
        assert n.min() >= 0.0 and n.max() <= ex["a_max"][m] * (1 + 1e-12)


def test_isometric_fixed_point(fast_config):
    """From rest with the COM over the toe and constant STIM, F_CE drifts < 1e-12 relative over 1 s."""
    cfg = with_overrides(fast_config, {"initial_state.com_over_toe": True, "stimulation.switch_times": [1.0] * 6,
                                       "integrator.t_after_last_switch": 1e-9,
                                       "integrator.takeoff_detection": False, "integrator.record_dt": 0.01})
    res = Simulator(cfg).run()
    assert str(res.status) == "t_max"
    fce = res.trajectory[[f"fce_{m}" for m in MUSCLES]].to_numpy()
    assert np.abs(fce / fce[0] - 1).max() < 1e-12


@pytest.mark.parametrize("v", [-8.0, -4.0, -1.0, 2.0, 8.0])
def test_constant_velocity_steady_state(v):
    """The huxley-fast bin update at its default dx and step settles on steady_fv within 2e-3 F0 (A.10)."""
    t, force = constant_velocity_force_fast(v, duration=0.06)
    assert abs(force[-1] - steady_fv(v)) < 2e-3


def test_self_convergence(fast_config):
    """Heun-coupled huxley-fast: height errors against the finest run fall monotonically in dt and in dx."""
    def height(dt, dx):
        cfg = with_overrides(fast_config, {"integrator.method": "heun", "integrator.dt": dt, "huxley.fast_dx": dx,
                                           "huxley.fast_max_step": 1.0})
        return Simulator(cfg).run(P1, record=False).height
    dts = (8e-4, 4e-4, 2e-4)
    fine = height(2.5e-5, 0.025)
    e_dt = [abs(height(dt, 0.025) - fine) for dt in dts]
    dxs = (0.1, 0.05, 0.025)
    fine_dx = height(5e-5, 0.00625)
    e_dx = [abs(height(5e-5, dx) - fine_dx) for dx in dxs]
    print("dt errors (m):", e_dt, "observed orders:", [round(math.log2(e_dt[i] / e_dt[i + 1]), 2) for i in range(2)])
    print("dx errors (m):", e_dx, "observed orders:", [round(math.log2(e_dx[i] / e_dx[i + 1]), 2) for i in range(2)])
    assert e_dt[0] > e_dt[1] > e_dt[2]
    assert e_dx[0] > e_dx[1] > e_dx[2]


def _random(chunk):
    """Worker: simulate a chunk of random patterns with huxley-fast."""
    sim = Simulator(load_phi0(CONFIGS / "huxley-fast.toml"))
    out = []
    for T in chunk:
        r = sim.run(T, record=False)
        out.append((r.height, r.takeoff_time, int(r.status), max(r.extras["window_max"]), sum(r.ce_work)))
    return out


def test_random_patterns():
    """10^3 random switch-time vectors: no exception, no NaN, the window never above its maximum."""
    T = np.random.default_rng(5).uniform(0.0, 0.5, (1000, 6))
    with ProcessPoolExecutor(max_workers=min(2, os.cpu_count() or 1)) as pool:
        rows = [r for part in pool.map(_random, np.array_split(T, 8)) for r in part]
    assert len(rows) == 1000
    for height, takeoff, status, window, work in rows:
        assert all(math.isfinite(v) for v in (height, takeoff, work))
        assert window <= 4000
    assert sum(1 for r in rows if r[2] == 0) > 50


def test_sweep_blend_bins_equal_magnus_updates():
    """Bins whose path touches a blend take magnus_update per sub-step, bit for bit, also the sub-steps whose
    two Gauss points lie on the plateau (which share the plateau's exponential, docs/model.md §11.2)."""
    f1, g1, g2, g3, eps, dx = 943.0, 0.0, 3023.0, 1382.0, 0.05, 0.025
    kb, nb = -40, 160                                   # xi = -1 ... 2.975 h
    h, s0, s1, a0, a1, travel = 8e-4, 0.0, -0.5, 0.3, 0.6, 0.3   # shortening by 0.5 h: two sub-steps
    n_old = np.random.default_rng(1).uniform(0.0, 1.0, nb)
    n_new = np.zeros(nb)
    F.sweep(n_old, n_new, 0, nb - 1, 0, nb - 1, kb, dx, s0, s1, a0, a1, h, travel, f1, g1, g2, g3, eps)
    n_sub, g = 2, math.sqrt(3.0) / 6.0
    checked = shared = 0
    for j in range(nb):
        xi = (kb + j) * dx
        lo, hi = xi + min(s0, s1), xi + max(s0, s1)
        if hi < -eps or lo > 1.0 + eps or (lo >= eps and hi <= 1.0 - eps):
            continue                                    # tail runs and whole-step plateau bins: other updates
        n = n_old[j]
        for i in range(n_sub):
            th1, th2 = (i + 0.5 - g) / n_sub, (i + 0.5 + g) / n_sub
            xa, xb = xi + s0 + th1 * (s1 - s0), xi + s0 + th2 * (s1 - s0)
            shared += eps <= min(xa, xb) and max(xa, xb) <= 1.0 - eps
            n = F.magnus_update(n, xa, xb, a0 + th1 * (a1 - a0), a0 + th2 * (a1 - a0), h / n_sub,
                                f1, g1, g2, g3, eps)
        assert n_new[j] == n, j
        checked += 1
    assert checked > 30 and shared >= 10
