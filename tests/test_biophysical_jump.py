"""The biophysical CE in the jump (docs/model.md §14): steady F-v, the rate fit, and the DM jump kernel at P1."""
import json
import math
import subprocess
import sys

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from jumpopt.biophysical_fit import Rates, fit_rates, steady_fv, unit_moments
from jumpopt.config import MUSCLES, load_config, with_overrides
from jumpopt.model import biophysical as B, params as P
from jumpopt.model.hill import force_length
from jumpopt.simulate import Simulator, ce_biophysical as CF, ce_biophysical_dm as CE, layout as L

from conftest import CONFIGS

BDM = CONFIGS / "biophysical-dm.toml"


@pytest.fixture(scope="module")
def bp():
    return B.load_params()


@pytest.fixture(scope="module")
def config():
    return load_config(BDM)


@pytest.fixture(scope="module")
def p1(config):
    cfg = with_overrides(config, {"biophysical.snapshot_every": 1})
    sim = Simulator(cfg)
    return sim, sim.run()


@pytest.mark.parametrize("u", [60.0, -250.0, 900.0])
def test_unit_moments_against_scipy(u):
    """The exact-exponential march gives the moments of u phi' = beta - g phi to 1e-6 (scipy Radau, rtol 1e-11)."""
    r = Rates(f=229.0, k11=134.0, k21=363.0, k22=0.628)
    def beta(x):
        return r.f / (math.sqrt(2 * math.pi) * r.w) * math.exp(-0.5 * (x / r.w) ** 2)
    def g(x):
        return r.k11 * math.exp(-r.k12 * x) + r.k21 * math.exp(r.k22 * x)
    d = 1.0 if u > 0 else -1.0
    # y = [phi, Phi0, Phi1] along s = d x from x = -d 1.5 h
    def rhs(s, y):
        return [d * (beta(d * s) - g(d * s) * y[0]) / u, y[0], d * s * y[0]]
    sol = solve_ivp(rhs, (-1.5, 40.0), [0.0, 0.0, 0.0], method="Radau", rtol=1e-11, atol=1e-14)
    p0, p1 = unit_moments(u, r.f, r.w, r.k11, r.k12, r.k21, r.k22, 0.001)
    assert p0 == pytest.approx(sol.y[1, -1], rel=1e-6)
    assert p1 == pytest.approx(sol.y[2, -1], rel=1e-6, abs=1e-9)


def test_isometric_steady_force_is_the_continuum_root(bp):
    """F(0) of the steady solver at the tutorial set reproduces the root-found isometric force 1.000425 F0 (§13.10)."""
    L_xb = -8.35426                                      # h, cross-bridge length of that steady state
    n_overlap = 1.0 - (L_xb / (0.5 * bp[B.BP_GAMMA])) ** 2
    f0 = steady_fv([0.0], Rates(), bp, normalise=False)[0] * n_overlap + bp[B.BP_FPE0]
    assert f0 == pytest.approx(1.000425, abs=2e-6)
    fv = steady_fv([-1.0, 0.0, 1e-7, 1.0], Rates(), bp)
    assert fv[1] == 1.0 and fv[0] < 1.0 < fv[3] and fv[2] == pytest.approx(1.0, abs=1e-6)


def test_rate_fit_reaches_the_goal(bp, config):
    """The four-rate fit to the Hill F-v on 41 velocities: RMS <= 0.03 F0, the config's rates (A.11)."""
    fit = fit_rates(bp, starts=((1000.0, 300.0, 300.0, 1.0),))
    assert fit.rms <= 0.03 and fit.rms > 0.02
    bc = config.biophysical
    for k in ("f", "k11", "k21", "k22"):
        assert getattr(fit.rates, k) == pytest.approx(getattr(bc, k), rel=1e-4)
    assert fit.v_max_abs == 0.5                          # largest misfit just past isometric, lengthening


def test_isometric_rhs_is_q_fl_fmax(config):
    """At the static start F_CE = q f_L Fmax (1e-12) and the filament states are stationary, for several q and lengths."""
    sim = Simulator(config)
    for q, lcerel in ((0.01, 0.8), (0.4, 1.0), (1.0, 1.2)):
        init = sim.init._replace(lcerel=np.full(6, lcerel), q=np.full(6, q))
        setup = CE.setup(config, sim.arrays, init)
        cp = setup.cp.copy()
        cp[CE.CP_BETA] = 0.0          # these lengths do not balance the springs: no drift correction
        y = np.concatenate([sim.y0[:L.N_SHARED], setup.y_ce])
        for m in range(6):
            off = L.N_SHARED + CE.NB * m
            mp, ip = sim.arrays.mp, sim.arrays.ip
            fl = force_length(lcerel, mp[m, P.MP_WIDTH], ip[P.IP_FL], mp[m, P.MP_FL_FLOOR])
            dy = np.zeros(y.size)
            w = np.zeros(L.NW)
            CE.muscle_rhs(m, 0.0, y, setup.z, 1.0, 0.0, q, sim.mp, cp, sim.arrays.ip, dy, w)
            assert L.W.get(w, "fce", m) == pytest.approx(q * fl * mp[m, P.MP_FMAX], rel=1e-10)
            rates = dy[off + CE.B_NON:off + CE.B_DRX + 1]
            assert np.abs(rates[:4]).max() < 1e-9 * q and abs(rates[4]) < 1e-9
            assert abs(dy[off + CE.B_LCE]) < 1e-12                  # m/s: no CE motion at rest


def test_p1_status_balance_and_invariants(p1):
    """P1: status ok, |F_SE - F_CE - F_PE| <= 1e-3 Fmax, 0 <= Q0 <= N_on and 0 <= DRX <= 1 at every step."""
    sim, res = p1
    assert str(res.status) == "ok"
    tr = res.trajectory
    fmax = sim.arrays.mp[:, P.MP_FMAX]
    bal = (tr[[f"fse_{m}" for m in MUSCLES]].to_numpy() - tr[[f"fce_{m}" for m in MUSCLES]].to_numpy()
           - tr[[f"fpe_{m}" for m in MUSCLES]].to_numpy()) / fmax
    assert np.abs(bal).max() <= 1e-3
    snap = res.snapshots
    assert len(snap) == res.n_steps + 1 or len(snap) >= res.n_steps
    for m in MUSCLES:
        non, q0, drx = snap[f"Non_{m}"].to_numpy(), snap[f"Q0_{m}"].to_numpy(), snap[f"DRX_{m}"].to_numpy()
        assert q0.min() >= 0.0 and np.all(q0 <= non)
        assert drx.min() >= 0.0 and drx.max() <= 1.0
    assert 1.40 < res.height < 1.60


def test_at_rest_for_half_a_second(config):
    """Switch times 0.5 s, static start: SEE forces, N_on and DRX change by < 1e-9 (relative) over 0.5 s."""
    cfg = with_overrides(config, {"stimulation.switch_times": [0.5] * 6, "integrator.t_after_last_switch": 1e-9,
                                  "integrator.takeoff_detection": False, "integrator.record_dt": 0.01,
                                  "integrator.max_steps": 200_000})
    sim = Simulator(cfg)
    res = sim.run()
    assert str(res.status) == "t_max" and res.t_stop == pytest.approx(0.5, abs=1e-6)
    fse = res.trajectory[[f"fse_{m}" for m in MUSCLES]].to_numpy()
    assert np.abs(fse / fse[0] - 1).max() < 1e-9
    for m in range(6):
        off = L.N_SHARED + CE.NB * m
        for b in (CE.B_NON, CE.B_DRX):
            assert res.state["y"][off + b] == pytest.approx(sim.y0[off + b], rel=1e-9)


def _random_patterns(n, seed=20261215):
    rng = np.random.default_rng(seed)
    return rng.uniform(0.0, 0.5, (n, 6))


def _check_patterns(config, vectors):
    sim = Simulator(config)
    counts = {}
    for T in vectors:
        r = sim.run(T, record=False)
        assert math.isfinite(r.height) and 0.0 < r.height < 3.0 and math.isfinite(r.takeoff_time)
        assert all(math.isfinite(v) for v in r.ce_work)
        counts[str(r.status)] = counts.get(str(r.status), 0) + 1
    return counts


def test_random_patterns_fast(config):
    """A few random switch-time vectors: no exception, no NaN, a status each."""
    counts = _check_patterns(config, _random_patterns(8))
    assert sum(counts.values()) == 8


@pytest.mark.slow
def test_random_patterns_1000(config):
    """10^3 random switch-time vectors over [0, 0.5] s: no exception, no NaN."""
    counts = _check_patterns(config, _random_patterns(1000))
    print("status counts:", counts)
    assert sum(counts.values()) == 1000


def test_cli_fit_fv_biophysical():
    """jumpopt fit-fv --ce biophysical --json: the fitted rates and the misfit; a bad --free is exit 2."""
    cmd = [sys.executable, "-m", "jumpopt.cli", "fit-fv", str(BDM), "--ce", "biophysical", "--json"]
    out = subprocess.run(cmd, capture_output=True, text=True, check=True)
    res = json.loads(out.stdout)
    assert res["rms"] <= 0.03 and res["free"] == ["f", "k11", "k21", "k22"]
    assert res["f"] == pytest.approx(229.128, rel=1e-4) and res["k12"] == 2.0
    bad = subprocess.run(cmd[:-1] + ["--free", "f,nope"], capture_output=True, text=True, check=False)
    assert bad.returncode == 2 and "--free" in bad.stderr and "Traceback" not in bad.stderr


# ---------------------------------------------------------------------------------------------------
# the full distribution in the jump (ce_biophysical)


BFULL = CONFIGS / "biophysical.toml"


@pytest.fixture(scope="module")
def full_config():
    return load_config(BFULL)


@pytest.fixture(scope="module")
def full_p1(full_config):
    sim = Simulator(full_config)
    return sim, sim.run()


def test_full_discrete_steady_state_is_a_fixed_point(full_config):
    """The bins' isometric state: thin and thick rates 0 and n = a beta/g, so F_XB = a (P1 + ps P0) at N_tot = 1."""
    cp = np.zeros(CF.CP_MUS)
    cp[:18] = CE.filament_cp(full_config.biophysical, CE.load_bp(full_config))
    _k, n, non, drx, fxb, a = CF.discrete_steady(cp, 0.02, 1.5)
    q0 = n.sum() * 0.02
    assert B.thin_rate(non, q0, 1.0, cp[CE.CP_CA], cp[CE.CP_KON], cp[CE.CP_KOFF], cp[CE.CP_KCOOP]) == pytest.approx(
        0.0, abs=1e-9)
    assert B.thick_rate(drx, q0, 0.0, fxb, 1.0, cp[CE.CP_J1], cp[CE.CP_J2], cp[CE.CP_JF], False) == pytest.approx(
        0.0, abs=1e-9)
    assert a == pytest.approx(drx * (non - q0), rel=1e-12)
    s_dm = CE.steady_state(cp)
    assert q0 == pytest.approx(s_dm[1], rel=2e-3) and non == pytest.approx(s_dm[0], rel=2e-3)


def test_full_p1_status_balance_and_invariants(full_p1, p1):
    """Full model at P1: ok, balance <= 1e-3 Fmax, 0 <= Q0 <= N_on (every step), DRX in [0, 1]; near the DM."""
    sim, res = full_p1
    assert str(res.status) == "ok"
    tr = res.trajectory
    fmax = sim.arrays.mp[:, P.MP_FMAX]
    bal = (tr[[f"fse_{m}" for m in MUSCLES]].to_numpy() - tr[[f"fce_{m}" for m in MUSCLES]].to_numpy()
           - tr[[f"fpe_{m}" for m in MUSCLES]].to_numpy()) / fmax
    assert np.abs(bal).max() <= 1e-3
    assert min(res.extras["free_min"]) >= 0.0                       # N_on - Q0 at every accepted step
    q0 = tr[[f"Q0_{m}" for m in MUSCLES]].to_numpy()
    drx = tr[[f"DRX_{m}" for m in MUSCLES]].to_numpy()
    assert q0.min() >= 0.0 and drx.min() >= 0.0 and drx.max() <= 1.0
    assert abs(res.height - p1[1].height) < 0.01                     # DM against full (measured 5.8 mm)


def test_full_at_rest_for_half_a_second(full_config):
    """Switch times 0.5 s, static start: SEE forces, N_on and DRX change by < 1e-9 (relative) over 0.5 s."""
    # 0.50005 s: not a multiple of jump_max_step, so the integrator does not end on a round-off-sized step
    cfg = with_overrides(full_config, {"stimulation.switch_times": [0.50005] * 6, "integrator.t_after_last_switch": 1e-9,
                                       "integrator.takeoff_detection": False, "integrator.record_dt": 0.01,
                                       "integrator.max_steps": 200_000})
    sim = Simulator(cfg)
    res = sim.run()
    assert str(res.status) == "t_max" and res.t_stop == pytest.approx(0.50005, abs=1e-6)
    fse = res.trajectory[[f"fse_{m}" for m in MUSCLES]].to_numpy()
    assert np.abs(fse / fse[0] - 1).max() < 1e-9
    wcap = full_config.biophysical.jump_window
    for m in range(6):
        b = CF.block(m, wcap)
        for h in (CF.H_NON, CF.H_DRX, CF.H_M0):
            assert res.state["z"][b + h] == pytest.approx(sim.setup.z[b + h], rel=1e-9)


def test_full_step_convergence(full_config):
    """P1 height converges as jump_max_step halves (differences shrink at least 2.5-fold per halving)."""
    h = [Simulator(with_overrides(full_config, {"biophysical.jump_max_step": dt})).run(record=False).height
         for dt in (2e-4, 1e-4, 5e-5)]
    d1, d2 = abs(h[1] - h[0]), abs(h[2] - h[1])
    assert d2 < d1 / 2.5 and d2 < 3e-4


def test_full_random_patterns_fast(full_config):
    """A few random switch-time vectors with the full model: no exception, no NaN."""
    counts = _check_patterns(full_config, _random_patterns(3, seed=7))
    assert sum(counts.values()) == 3


@pytest.mark.slow
def test_full_random_patterns_1000(full_config):
    """10^3 random switch-time vectors with the full model (slow: ~10 min)."""
    counts = _check_patterns(full_config, _random_patterns(1000))
    print("status counts:", counts)
    assert sum(counts.values()) == 1000


def test_quasi_steady_thin_filament(config, p1):
    """biophysical.thin = quasi-steady (DM): N_on stays on dN_on/dt = 0, P1 within 0.1 mm of the dynamic filament."""
    cfg = with_overrides(config, {"biophysical.thin": "quasi-steady", "biophysical.snapshot_every": 1})
    sim = Simulator(cfg)
    res = sim.run()
    assert str(res.status) == "ok" and abs(res.height - p1[1].height) < 1e-4
    assert sim.setup.max_step > 5 * p1[0].setup.max_step             # the stiff thin-filament mode is gone
    cp = sim.setup.cp
    y = res.state["y"]
    for m in range(6):
        off = L.N_SHARED + CE.NB * m
        non, q0 = y[off + CE.B_NON], y[off + CE.B_Q0]
        assert q0 <= non
    snap = res.snapshots
    for m in MUSCLES:
        assert np.all(snap[f"Q0_{m}"].to_numpy() <= snap[f"Non_{m}"].to_numpy())
    # the stored N_on is the root: the thin-filament rate vanishes there (at the start, N_tot = a0)
    off = L.N_SHARED
    a0 = sim.y0[off + CE.B_NON] / CE.steady_state(cp[:CE.CP_MUS])[0]
    assert B.thin_rate(sim.y0[off + CE.B_NON], sim.y0[off + CE.B_Q0], a0, cp[CE.CP_CA], cp[CE.CP_KON], cp[CE.CP_KOFF],
                       cp[CE.CP_KCOOP]) == pytest.approx(0.0, abs=1e-9)
    assert CE.thin_quasi_steady(sim.y0[off + CE.B_Q0], a0, cp) == pytest.approx(sim.y0[off + CE.B_NON], rel=1e-9)
