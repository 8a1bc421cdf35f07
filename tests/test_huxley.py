"""The reference Huxley CE in the jump (docs/model.md §11): rest, steady state, balance, stability."""
import math
import os
from concurrent.futures import ProcessPoolExecutor

import numpy as np
import pytest
from numba import njit

from jumpopt.config import MUSCLES, with_overrides
from jumpopt.crossbridge import constant_velocity_force, steady_fv
from jumpopt.model.hill import force_length
from jumpopt.simulate import Simulator, ce_huxley, integrators as I, layout as L
from jumpopt.simulate.body import N_WS, WS_DY, WS_N_DY

from conftest import CONFIGS, load_phi0

FMAX = np.array([8000, 4000, 9000, 3000, 5000, 4000.0])


@pytest.fixture(scope="module")
def huxley_config():
    """configs/huxley.toml."""
    return load_phi0(CONFIGS / "huxley.toml")


@pytest.fixture(scope="module")
def p1_run(huxley_config):
    """The reference Huxley jump of P1 with n(x) snapshots of the vasti every 2 ms."""
    return Simulator(with_overrides(huxley_config, {"huxley.snapshot_every": 200})).run()


def test_isometric_force_is_q_fl_fmax(huxley_config):
    """F_CE of the A.8 distribution is q f_L(lcerel) Fmax exactly, for several q and lengths (A.5)."""
    sim = Simulator(huxley_config)
    for q, lcerel in ((0.05, 0.8), (0.4, 1.0), (1.0, 1.3), (0.7, 1.5)):
        init = sim.init._replace(lcerel=np.full(6, lcerel), q=np.full(6, q))
        setup = ce_huxley.setup(huxley_config, sim.arrays, init)
        y = np.concatenate([sim.y0[:L.N_SHARED], setup.y_ce])
        dy, w = np.zeros_like(y), np.zeros(L.NW)
        ce_huxley.rhs(0.0, y, setup.z, sim.init.stim0.copy(), sim.arrays.sp, sim.mp, setup.cp, sim.arrays.ip, dy, w, np.zeros(N_WS))
        fl = force_length(lcerel, 0.56, 0, 1e-6)
        np.testing.assert_allclose(L.W.get(w, "fce"), q * fl * FMAX, rtol=1e-13)


def test_isometric_fixed_point(huxley_config):
    """From the A.8 state at rest (COM over the toe, constant STIM), n and F_CE drift < 1e-12 relative over 1 s."""
    cfg = with_overrides(huxley_config, {
        "initial_state.com_over_toe": True, "stimulation.switch_times": [1.0] * 6,
        "integrator.t_after_last_switch": 1e-9, "integrator.takeoff_detection": False,
        "integrator.dt": 1e-4, "huxley.dx": 0.05, "integrator.record_dt": 0.01})
    sim = Simulator(cfg)
    res = sim.run()
    assert str(res.status) == "t_max" and res.t_stop == pytest.approx(1.0, abs=1e-6)
    fce = res.trajectory[[f"fce_{m}" for m in MUSCLES]].to_numpy()
    assert np.abs(fce / fce[0] - 1).max() < 1e-12
    for m in range(6):
        base = ce_huxley.CP_MUS + ce_huxley.MB * m
        off, nb = int(sim.setup.cp[base + ce_huxley.M_YOFF]), int(sim.setup.cp[base + ce_huxley.M_NBINS])
        bins = slice(off + ce_huxley.B_BINS, off + ce_huxley.B_BINS + nb)
        n_end, n_start = res.state["y"][bins], sim.y0[bins]
        assert np.abs(n_end - n_start).max() < 1e-12 * n_start.max()
        assert res.state["y"][off + ce_huxley.B_LCE] == pytest.approx(sim.y0[off + ce_huxley.B_LCE], rel=1e-12)


@pytest.mark.parametrize("v", [-8.0, -4.0, -1.0, 2.0, 8.0])
def test_constant_velocity_settles_on_steady_fv(v):
    """One CE at constant velocity (f_L = 1, a = 1), bins + Heun + pruning, settles on steady_fv within 2e-3 F0."""
    t, force = constant_velocity_force(v, duration=0.05)
    assert abs(force[-1] - steady_fv(v)) < 2e-3
    assert abs(force[-1] - force[-501]) < 1e-5          # settled: the last 5 ms are flat


def test_force_balance_and_outputs_p1(p1_run, hill_config):
    """Over the P1 jump |F_SE - F_CE - F_PE| < 1e-3 Fmax; detach_total is the integral of detach_<m>."""
    res = p1_run
    assert res.ok
    traj = res.trajectory
    for m, fmax in zip(MUSCLES, FMAX):
        assert np.abs(traj[f"balance_{m}"]).max() < 1e-3 * fmax
        total = np.trapezoid(traj[f"detach_{m}"], traj["t"])
        assert res.extras["detach_total"][MUSCLES.index(m)] == pytest.approx(total, rel=2e-3)
        assert traj[f"detach_{m}"].min() > 0
    hill = Simulator(hill_config).run(record=False)
    print(f"P1 heights: huxley {res.height:.6f} m, hill {hill.height:.6f} m")
    assert abs(res.height - hill.height) < 0.05          # same jump, another CE: within 5 cm


def test_no_bin_grows_outside_the_support(p1_run, huxley_config):
    """Fast shortening (vasti near take-off): 0 <= n <= 1 everywhere; without pruning the far bins explode (A.9)."""
    snaps = p1_run.snapshots
    assert snaps.attrs["muscle"] == "vas" and snaps["t"].nunique() > 100
    assert snaps["x"].min() >= -2.0 and snaps["x"].max() <= 3.0
    assert snaps["n"].min() >= -1e-15 and snaps["n"].max() <= 1.0
    y = p1_run.state["y"]
    assert y[L.N_SHARED:].min() > -1e-12
    unpruned = Simulator(with_overrides(huxley_config, {"huxley.prune": 0.0})).run(record=False)
    assert str(unpruned.status) == "diverged" and unpruned.t_stop < 0.1   # lost force balance, caught


def test_detachment_normalisation_is_dx_independent(p1_run, huxley_config):
    """detach_total with dx = 0.02 h matches dx = 0.01 h within 1 % (the normalisation removes dx)."""
    coarse = Simulator(with_overrides(huxley_config, {"huxley.dx": 0.02})).run(record=False)
    np.testing.assert_allclose(coarse.extras["detach_total"], p1_run.extras["detach_total"], rtol=1e-2)
    assert coarse.height == pytest.approx(p1_run.height, abs=2e-3)


def _run_random(T):
    """Worker: one reference Huxley jump."""
    r = Simulator(load_phi0(CONFIGS / "huxley.toml")).run(T, record=False)
    return r.height, int(r.status), r.takeoff_time, sum(r.extras["detach_total"])


def _sweep(n):
    """n random switch-time vectors over [0, 0.5] s on two processes."""
    T = np.random.default_rng(4).uniform(0.0, 0.5, (n, 6))
    with ProcessPoolExecutor(max_workers=min(2, os.cpu_count() or 1)) as pool:
        return list(pool.map(_run_random, T))


def test_random_patterns_no_nan():
    """20 random patterns: no exception, every number finite."""
    rows = _sweep(20)
    assert all(all(math.isfinite(v) for v in row) for row in rows)


@pytest.mark.slow
def test_random_patterns_no_nan_200():
    """The same over 200 patterns (slow)."""
    rows = _sweep(200)
    assert all(all(math.isfinite(v) for v in row) for row in rows)


def _full_range_rhs(sim, y, z, stim):
    """The rhs with every bin evaluated (z = the whole grid) into a zeroed buffer: the full sweep."""
    cp = sim.setup.cp
    z_full = z.copy()
    for m in range(6):
        z_full[2 * m], z_full[2 * m + 1] = 0, int(cp[ce_huxley.CP_MUS + ce_huxley.MB * m + ce_huxley.M_NBINS]) - 1
    dy, w = np.zeros_like(y), np.zeros(L.NW)
    ce_huxley.rhs(0.0, y, z_full, stim, sim.arrays.sp, sim.mp, cp, sim.arrays.ip, dy, w, np.zeros(N_WS))
    return dy, w


def _heun_walk(y, z, sp, mp, cp, ip, after_rhs, after_advance, steps=300, h=1e-5):
    """Heun steps of the reference CE at full stimulation with the integrator's two reused derivative buffers:
    after_rhs(y1, z, dy, w, ws) after each rhs call, after_advance(y1 before, y1 after, z, z_new, ws) after each advance."""
    stim = np.ones(6)
    k1, k2, z_new = np.zeros_like(y), np.zeros_like(y), z.copy()
    w, ws = np.zeros(L.NW), np.zeros(N_WS)
    ce_huxley.rhs(0.0, y, z, stim, sp, mp, cp, ip, k1, w, ws)
    for _ in range(steps):
        y1 = y + h * k1
        ce_huxley.rhs(0.0, y1, z, stim, sp, mp, cp, ip, k2, w, ws)
        after_rhs(y1, z, k2, w, ws)
        y1 = y + 0.5 * h * (k1 + k2)
        ce_huxley.rhs(0.0, y1, z, stim, sp, mp, cp, ip, k2, w, ws)
        after_rhs(y1, z, k2, w, ws)
        before = y1.copy()
        assert ce_huxley.advance(0.0, y, h, y1, z, z_new, stim, sp, mp, cp, ip) == L.ST_OK
        after_advance(before, y1, z, z_new, ws)
        z, z_new = z_new, z
        y, k1, k2 = y1, k2, k1


def test_occupied_range_equals_full_sweep(p1_run, huxley_config):
    """From take-off (vasti shortening fast: bridges dragged far below x = 0) 300 Heun steps touching only the
    occupied bins, with the integrator's two reused derivative buffers, give every derivative entry and F_CE of a
    full sweep over all bins (docs/model.md §11.1): a too-narrow range or a stale, unzeroed bin would differ. The
    sweep also sees the ~1e-21 remainders that pruned bins get from the step's old derivative (as before this
    change), far below the 1e-12 Fmax tolerance."""
    sim = Simulator(huxley_config)
    cp, sp, mp, ip = sim.setup.cp, sim.arrays.sp, sim.mp.copy(), sim.arrays.ip
    y, z = p1_run.state["y"].copy(), p1_run.state["z"].copy()
    vas = MUSCLES.index("vas")
    base = ce_huxley.CP_MUS + ce_huxley.MB * vas
    off, x0s, dx = int(cp[base + ce_huxley.M_YOFF]) + ce_huxley.B_BINS, cp[base + ce_huxley.M_X0], cp[ce_huxley.CP_DX]
    shift = cp[ce_huxley.CP_SF] * (y[off - ce_huxley.B_BINS] / cp[base + ce_huxley.M_LCEOPT] - cp[base + ce_huxley.M_LCEREL0])
    x = x0s + dx * np.arange(int(cp[base + ce_huxley.M_NBINS])) + shift
    n = y[off:off + x.size]
    assert x[n > 1e-12 * n.max()].min() < -0.5          # the test state has bridges far below the support

    def after_rhs(y1, z, k2, w, ws):
        ref, w_ref = _full_range_rhs(sim, y1, z, np.ones(6))
        np.testing.assert_allclose(k2, ref, rtol=1e-12, atol=1e-12 * np.abs(ref).max())
        np.testing.assert_allclose(L.W.get(w, "fce"), L.W.get(w_ref, "fce"), rtol=0, atol=1e-12 * FMAX.min())

    shrunk = 0

    def after_advance(before, y1, z_old, z_new, ws):
        nonlocal shrunk
        shrunk += int(z_new[2 * vas] > z_old[2 * vas] or z_new[2 * vas + 1] < z_old[2 * vas + 1])

    _heun_walk(y, z, sp, mp, cp, ip, after_rhs, after_advance)
    assert shrunk > 0                                   # the range moved: stale bins had to be zeroed


def test_bin_kinetics_is_bin_rate_bit_for_bit():
    """The inlined kinetics of the reference rhs equal model.huxley.bin_rate bit for bit, at the blend edges too (A.3)."""
    from jumpopt.model.huxley import bin_rate
    rng = np.random.default_rng(1)
    for eps in (0.05, 0.0, 0.3):
        edges = np.array([-eps, eps, 1.0 - eps, 1.0 + eps, 0.0, 1.0])
        x = np.concatenate([np.linspace(-0.7, 1.7, 4001), edges, np.nextafter(edges, 9.0), np.nextafter(edges, -9.0)])
        for xi in x:
            n, a = rng.uniform(0.0, 1.0), rng.uniform(0.0, 1.0)
            got = ce_huxley.bin_kinetics(n, xi, a, 943.0, 10.0, 3023.0, 1382.0, eps)
            want = bin_rate(n, xi, a, 943.0, 10.0, 3023.0, 1382.0, eps)
            assert np.array_equal(np.array(got).view(np.int64), np.array(want).view(np.int64)), (eps, xi)


def _reported_mask(ws, ny):
    """The states inside the ranges an rhs call reported (body.WS_N_DY), and whether the ranges are disjoint."""
    mask = np.zeros(ny, dtype=int)
    for j in range(int(ws[WS_N_DY])):
        mask[int(ws[WS_DY + 2 * j]):int(ws[WS_DY + 2 * j + 1])] += 1
    return mask > 0, mask.max() <= 1


def test_derivative_is_zero_outside_the_reported_ranges(p1_run, huxley_config):
    """From take-off (bins far below the support), 300 Heun steps with the integrator's two reused derivative buffers:
    after every rhs call each derivative entry outside the ranges it reported is exactly 0, the ranges are disjoint and
    a small part of y, and advance (pruning) changes the state only inside the last call's ranges (docs/model.md §8)."""
    sim = Simulator(huxley_config)
    cp, sp, mp, ip = sim.setup.cp, sim.arrays.sp, sim.mp.copy(), sim.arrays.ip
    y, z = p1_run.state["y"].copy(), p1_run.state["z"].copy()
    def after_rhs(y1, z, k2, w, ws):
        inside, disjoint = _reported_mask(ws, y.size)
        assert disjoint and inside.sum() < 0.1 * y.size and inside[:L.N_SHARED].all()
        assert not k2[~inside].any()

    pruned = 0

    def after_advance(before, y1, z_old, z_new, ws):
        nonlocal pruned
        changed = before != y1
        assert not changed[~_reported_mask(ws, y.size)[0]].any()
        pruned += int(changed.sum())

    _heun_walk(y, z, sp, mp, cp, ip, after_rhs, after_advance)
    assert pruned > 0                                   # pruning happened, inside the ranges


@njit(L.RHS_SIG, cache=True)
def _rhs_reporting_no_ranges(t, y, z, stim, sp, mp, cp, ip, dy, w, ws):
    """The reference rhs without its range report: Heun then updates and checks every state, as before."""
    ce_huxley.rhs(t, y, z, stim, sp, mp, cp, ip, dy, w, ws)
    ws[WS_N_DY] = 0.0


def test_ranged_heun_steps_equal_full_steps(huxley_config):
    """Heun over the reported ranges only gives every entry of the state, the trajectory and the n(x) snapshots of Heun
    over all states bit for bit (P1 to take-off, and a pattern that runs out of grid; dx = 0.05 h, dt = 2e-5 s)."""
    cfg = with_overrides(huxley_config, {"huxley.dx": 0.05, "integrator.dt": 2e-5, "huxley.snapshot_every": 50})
    ranged, full, plain = Simulator(cfg), Simulator(cfg), Simulator(cfg)
    assert ranged.kernel is I.heun_ranged
    full.rhs = I.first_class(_rhs_reporting_no_ranges, L.RHS_SIG)   # the ranged kernel, nothing reported
    plain.kernel = I.METHODS["heun"].kernel_for()                    # the kernel that ignores the reports
    statuses = []
    for T in (None, (0.21, 0.03, 0.11, 0.4, 0.07, 0.33)):
        a, b, c = ranged.run(T), full.run(T), plain.run(T)
        statuses.append(str(a.status))
        _assert_same_run(a, c)
        _assert_same_run(a, b)
    assert statuses == ["ok", "grid_exhausted"]


def _assert_same_run(a, b):
    """Two runs with the same status, counts, height, take-off, final state, trajectory and snapshots, bit for bit."""
    assert a.status == b.status and a.n_steps == b.n_steps > 5000 and a.n_rhs == b.n_rhs
    assert a.height == b.height and a.takeoff_time == b.takeoff_time
    for key in ("y", "z"):
        assert np.array_equal(a.state[key].view(np.int64), b.state[key].view(np.int64))
    assert np.array_equal(a.trajectory.to_numpy().view(np.int64), b.trajectory.to_numpy().view(np.int64))
    assert a.snapshots.equals(b.snapshots) and a.snapshots["t"].nunique() > 50
