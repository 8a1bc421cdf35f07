"""The distribution-moment Huxley CE (muscle = "huxley-dm"; docs/model.md §11.3, Zahalak 1981, docs/model.md §11)."""
import math

import numpy as np
import pytest
from scipy.integrate import quad, solve_ivp

from jumpopt.config import MUSCLES, with_overrides
from jumpopt.crossbridge import steady_fv
from jumpopt.errors import ConfigError
from jumpopt.model import moments as DM
from jumpopt.model.activation import lemaire_gamma_from_q
from jumpopt.model.hill import force_length
from jumpopt.model.huxley import n_iso, rate_f, rate_g
from jumpopt.simulate import Simulator, ce_huxley_dm, layout as L
from jumpopt.simulate.body import N_WS

from conftest import CONFIGS, load_phi0

FMAX = np.array([8000, 4000, 9000, 3000, 5000, 4000.0])
P1 = [0.0556, 0.05, 0.0, 0.0285, 0.0, 0.0184]
RATES = (943.0, 0.0, 3023.0, 1382.0, 0.05)
PIECES = [(-np.inf, -0.05), (-0.05, 0.05), (0.05, 0.95), (0.95, 1.05), (1.05, np.inf)]


@pytest.fixture(scope="module")
def dm_config():
    """configs/huxley-dm.toml."""
    return load_phi0(CONFIGS / "huxley-dm.toml")


@pytest.fixture(scope="module")
def dm_sim(dm_config):
    """A compiled huxley-dm simulator (P1)."""
    return Simulator(dm_config)


@pytest.fixture(scope="module")
def rates():
    """The 2019 rates with the default quadrature."""
    return DM.DMRates()


def _gauss_integral(func, p, var):
    """int func(x) N(x; p, var) dx by adaptive quadrature on the pieces of the A.3 rates."""
    s = math.sqrt(var)

    def integrand(x):
        return func(x) * math.exp(-0.5 * ((x - p) / s) ** 2) / (s * math.sqrt(2 * math.pi))
    return sum(quad(integrand, a, b, epsabs=0, epsrel=1e-13, limit=200)[0] for a, b in PIECES)


# ---------------------------------------------------------------------------- the closure and its quadrature


@pytest.mark.parametrize("p,var,rtol", [(0.5, 0.08, 1e-9), (0.52, 0.066, 1e-9), (-0.5, 0.3, 1e-9),
                                        (1.3, 0.2, 1e-9), (2.5, 2.0, 1e-9), (0.02, 0.01, 1e-7)])
def test_losses_match_adaptive_quadrature(rates, p, var, rtol):
    """Exact polynomial pieces + 6-node Gauss-Legendre blends = adaptive quadrature of x^l (f+g) N and g N.

    1e-9 for the widths of the jump (sigma >= 0.25 h); 1e-7 for a narrow Gaussian (sigma = 0.1 h) on a blend.
    """
    f1, g1, g2, g3, eps = RATES
    got = DM.loss_moments(1.0, p, var, f1, g1, g2, g3, eps, rates.tab, rates.nq)
    k = lambda x: rate_f(x, f1, eps) + rate_g(x, g1, g2, g3, eps)          # noqa: E731
    want = [_gauss_integral(lambda x, l=l: x ** l * k(x), p, var) for l in range(3)]
    want.append(_gauss_integral(lambda x: rate_g(x, g1, g2, g3, eps), p, var))
    np.testing.assert_allclose(got, want, rtol=rtol)


def test_source_and_true_isometric_moments():
    """S = int x^l f dx: f1, f1/2 (symmetric f) and the quadrature value; the true n_iso block moments (A.5)."""
    f1, g1, g2, g3, eps = RATES
    s = DM.source_moments(f1, eps)
    s2 = quad(lambda x: x * x * rate_f(x, f1, eps), -eps, 1 + eps, points=[eps, 1 - eps], epsrel=1e-13)[0]
    np.testing.assert_allclose(s, [f1, f1 / 2, s2], rtol=1e-13)
    iso = DM.true_iso_moments(f1, g1, g2, g3, eps)
    want = [quad(lambda x, l=l: x ** l * n_iso(x, f1, g1, g2, g3, eps), -eps, 1 + eps,
                 points=[eps, 1 - eps], epsrel=1e-13)[0] for l in range(3)]
    np.testing.assert_allclose(iso, want, rtol=1e-12)


def test_moment_equations_are_the_moments_of_the_pde(rates):
    """For a Gaussian n the closure is exact: dQ/dt = the moments of dn/dt = -u dn/dx + a f - (f+g) n (sign of u)."""
    f1, g1, g2, g3, eps = RATES
    x = np.linspace(-6.0, 7.0, 260001)
    dx = x[1] - x[0]
    f = np.array([rate_f(v, f1, eps) for v in x])
    g = np.array([rate_g(v, g1, g2, g3, eps) for v in x])
    q0, p, var, a, u = 0.7, 0.45, 0.09, 0.6, -400.0          # u < 0: shortening carries bridges to x < 0
    n = q0 * np.exp(-0.5 * (x - p) ** 2 / var) / math.sqrt(2 * math.pi * var)
    dndt = -u * np.gradient(n, dx) + a * f - (f + g) * n
    want = [np.trapezoid(x ** l * dndt, x) for l in range(3)]
    q = np.array([q0, q0 * p, q0 * (var + p * p)])
    out = np.empty(3)
    DM.full_rates(q, a, u, rates.s, f1, g1, g2, g3, eps, rates.tab, rates.nq, out)
    np.testing.assert_allclose(out, want, rtol=2e-6)


def test_shape_state_is_an_exact_change_of_variables(rates):
    """The kernel's (ln Q0, p, ln sigma^2) rates are the chain rule of the moment rates, and K1 = a S1 - Phi1."""
    for q, a, u in (((0.8, 0.4, 0.26), 0.7, -900.0), ((0.05, 0.01, 0.01), 0.02, 300.0), ((0.6, 0.6, 0.9), 1.0, 0.0)):
        q = np.array(q)
        dq = rates.rates(q, a, u)
        z = DM.shape_from_moments(q)
        p, var = z[1], math.exp(z[2])
        dz_want = [dq[0] / q[0], (dq[1] - p * dq[0]) / q[0],
                   ((dq[2] - (var + p * p) * dq[0]) / q[0] - 2 * p * (dq[1] - p * dq[0]) / q[0]) / var]
        np.testing.assert_allclose(rates.shape_rates(z, a, u), dz_want, rtol=1e-10, atol=1e-9)
        k1 = DM.shape_rates(*z, a, *rates.s, *RATES, rates.tab, rates.nq)[3]
        assert k1 == pytest.approx(dq[1] - u * q[0], rel=1e-12)


def test_rates_finite_and_restoring_for_any_state(rates):
    """Guards: Q0 <= 0, sigma^2 <= 0, huge p give finite rates that pull back (moment and shape forms)."""
    f1, g1, g2, g3, eps = RATES
    out = np.empty(3)
    states = [(0.0, 0.0, 0.0), (-1e-3, 2e-3, 1e-3), (1e-250, 1e-249, 1e-251), (1e-3, 5e-4, 0.0),
              (1.0, 0.5, 0.1), (1.0, -50.0, 10.0), (1.0, 80.0, 1e6), (-0.5, -3.0, -7.0), (1e-9, -1e-6, 1e-12)]
    for q in states:
        for u in (-5000.0, 0.0, 5000.0):
            d = DM.full_rates(np.array(q), 0.3, u, rates.s, f1, g1, g2, g3, eps, rates.tab, rates.nq, out)
            assert np.all(np.isfinite(out)) and math.isfinite(d)
            if q[0] <= 0.0:
                assert out[0] > 0.0
    p, var = DM.gaussian_shape(1.0, 80.0, 1.0, *rates.s)
    assert (p, var) == (DM.P_MAX, DM.S2_MIN)
    for z in [(-300.0, 0.5, -2.7), (40.0, 0.5, -2.7), (-5.0, 1e6, 50.0), (-5.0, -1e6, -800.0), (800.0, 3.0, 700.0)]:
        dz = rates.shape_rates(np.array(z), 0.3, 0.0)
        assert np.all(np.isfinite(dz))
    assert rates.shape_rates(np.array([-40.0, 0.5, -2.7]), 0.3, 0.0)[0] > 0     # few bridges: ln Q0 grows
    assert rates.shape_rates(np.array([-1.0, 9.0, -2.7]), 0.3, 0.0)[1] < 0       # far mean: pulled back


def test_fast_exp_and_upper_tail_match_libm():
    """fast_exp within 2 ulp of libm (0 below -708); Cody's tail mass from the breakpoint exp = erfc(t/sqrt 2)/2."""
    x = np.concatenate([np.linspace(-708.0, 300.0, 20001), [-0.5, 0.0, 1e-300, 0.3465, -0.3466]])
    got = np.array([DM.fast_exp(v) for v in x])
    np.testing.assert_allclose(got, np.exp(x), rtol=4.5e-16, atol=0)
    assert DM.fast_exp(-708.5) == 0.0 and DM.fast_exp(-1e6) == 0.0 and DM.fast_exp(0.0) == 1.0
    t = np.concatenate([np.linspace(-40.0, 40.0, 8001), [-0.7071, 0.7071, -5.6568, 5.6569, 0.0]])
    tail = np.array([DM._upper_tail(v, DM._gauss_exp(v)) for v in t])
    want = np.array([0.5 * math.erfc(v / math.sqrt(2.0)) for v in t])
    assert np.abs(tail - want).max() < 2.3e-16                          # absolute, on masses up to 1
    small = t < 8.0                                                     # relative (libm's erfc(t/sqrt 2): ~t^2 ulp)
    np.testing.assert_allclose(tail[small], want[small], rtol=3e-14, atol=0)
    assert DM._upper_tail(0.0, 1.0) == 0.5
    assert DM._upper_tail(1.0, DM._gauss_exp(1.0)) == pytest.approx(0.15865525393145707, rel=1e-15)
    assert DM._upper_tail(-2.0, DM._gauss_exp(-2.0)) == pytest.approx(0.9772498680518208, rel=1e-15)
    assert DM._upper_tail(7.0, DM._gauss_exp(7.0)) == pytest.approx(1.279812543885835e-12, rel=1e-14)
    t, phi, c = DM._end(1.05, 0.52, 1.0 / 0.2564)
    assert (t, phi, c) == pytest.approx(((1.05 - 0.52) / 0.2564, math.exp(-0.5 * t * t) / math.sqrt(2 * math.pi),
                                         0.5 * math.erfc(t / math.sqrt(2.0))), rel=1e-14)


@pytest.mark.filterwarnings("ignore::scipy.integrate.IntegrationWarning")   # near-zero odd moments: abs bound
def test_hermite_moments_match_adaptive_quadrature():
    """D_n[k] = E[k He_n(tau)] and D_n[g] (n = 0..5), the loss table's values and derivatives, = adaptive quadrature."""
    f1, g1, g2, g3, eps = RATES
    he = [lambda t: 1.0, lambda t: t, lambda t: t * t - 1, lambda t: t ** 3 - 3 * t, lambda t: t ** 4 - 6 * t * t + 3,
          lambda t: t ** 5 - 10 * t ** 3 + 15 * t]
    k = lambda x: rate_f(x, f1, eps) + rate_g(x, g1, g2, g3, eps)          # noqa: E731
    for p, s in ((0.52, 0.256), (0.02, 0.1), (1.4, 0.5)):
        dk, dg = DM.hermite_moments(np.array([p]), np.array([s]), *RATES)
        for n in range(6):
            wk = _gauss_integral(lambda x, n=n: k(x) * he[n]((x - p) / s), p, s * s)
            wg = _gauss_integral(lambda x, n=n: rate_g(x, g1, g2, g3, eps) * he[n]((x - p) / s), p, s * s)
            assert dk[n, 0] == pytest.approx(wk, rel=1e-9, abs=1e-9 * f1)
            assert dg[n, 0] == pytest.approx(wg, rel=1e-9, abs=1e-9 * f1)


def test_loss_table_matches_the_exact_losses():
    """table_losses = (E0, C1, D2, Eg) of loss_moments (16 nodes) within 1e-4 s^-1 in the table domain (measured 3.5e-5).

    E0 ~ 1e3 s^-1: 1e-7 relative, 1e5 x below the closure error; a wrong derivative column or row gives > 1e-2.
    """
    f1, g1, g2, g3, eps = RATES
    lt = DM.loss_table(*RATES)
    exact = DM.DMRates(nq=16)
    rng = np.random.default_rng(5)
    n = 400
    ps = np.r_[rng.uniform(DM.LT_P_LO, DM.LT_P_HI, n), DM.LT_P_LO, DM.LT_P_HI, 0.5198]
    ss = np.r_[np.exp(rng.uniform(math.log(DM.LT_S_LO), math.log(DM.LT_S_HI), n)), DM.LT_S_LO, DM.LT_S_HI * 0.9999,
               0.2564]
    err = np.zeros(4)
    for p, s in zip(ps, ss):
        var = s * s
        e0, e1, e2, eg = DM.loss_moments(1.0, p, var, *RATES, exact.tab, exact.nq)
        want = np.array([e0, e1 - p * e0, (e2 - 2 * p * e1 + (p * p - var) * e0) / var, eg])
        err = np.maximum(err, np.abs(np.array(DM.table_losses(lt, p, math.log(var))) - want))
    print("max |table - exact| (E0, C1, D2, Eg):", err)
    assert err.max() < 1e-4 and err.min() > 0.0


def test_shape_rates_table_is_shape_rates_to_the_table_error(rates):
    """The kernel's rates: shape_rates within the table error inside its domain, shape_rates itself outside."""
    lt = DM.loss_table(*RATES)
    args = (*rates.s, *RATES, rates.tab, rates.nq)
    for z, a, inside in (((-0.7, 0.52, 2 * math.log(0.256)), 0.8, True), ((-2.0, 1.3, 2 * math.log(0.15)), 0.1, True),
                         ((-1.0, 0.2, 2 * math.log(0.5)), 1.0, True), ((-1.0, 3.0, -2.7), 0.5, False),
                         ((-1.0, 0.5, 2 * math.log(0.05)), 0.5, False), ((-5.0, -1.5, 0.5), 0.02, False)):
        got = np.array(DM.shape_rates_table(*z, a, *args, lt))
        want = np.array(DM.shape_rates(*z, a, *args))
        if inside:
            np.testing.assert_allclose(got, want, rtol=0, atol=1e-4 * np.abs(want).max())
            assert np.any(got != want)
        else:
            np.testing.assert_array_equal(got, want)


def test_quadrature_does_not_dominate():
    """The steady DM F-v with 6 Gauss-Legendre nodes per blend equals 32 nodes within 1e-9 F0 (closure error ~1e-2)."""
    v = np.array([-8.0, -1.0, 2.0, 8.0])
    np.testing.assert_allclose(DM.dm_steady_fv(v, DM.DMRates(nq=6)), DM.dm_steady_fv(v, DM.DMRates(nq=32)),
                               rtol=0, atol=1e-9)


# ---------------------------------------------------------------------------- isometric state and steady F-v


def test_dm_isometric_state_is_not_the_true_block(rates):
    """The DM isometric state solves its own moment equations; it is narrower than the f/(f+g) block (docs)."""
    q = DM.isometric_moments(rates)
    assert np.abs(rates.rates(q, 1.0, 0.0) / rates.s).max() < 1e-12
    true = DM.true_iso_moments(*RATES)
    var = q[2] / q[0] - (q[1] / q[0]) ** 2
    var_true = true[2] / true[0] - (true[1] / true[0]) ** 2
    assert q[1] / true[1] == pytest.approx(0.9872, abs=2e-4)      # so k_f uses the DM's own Q1_iso
    assert var < 0.85 * var_true


def test_isometric_force_is_q_fl_fmax(dm_config, dm_sim):
    """At rest F_CE = q f_L Fmax (1e-13) and the moments and lce are stationary, for several q and lengths (A.5)."""
    sim = dm_sim
    for q, lcerel in ((0.05, 0.8), (0.4, 1.0), (1.0, 1.3), (0.7, 1.5)):
        init = sim.init._replace(lcerel=np.full(6, lcerel), q=np.full(6, q))
        setup = ce_huxley_dm.setup(dm_config, sim.arrays, init)
        setup.cp[ce_huxley_dm.CP_BETA] = 0.0      # these lengths do not balance the springs: no drift correction
        y = np.concatenate([sim.y0[:L.N_SHARED], setup.y_ce])
        L.Y.put(y, "gamma", lemaire_gamma_from_q(q, 0.35, 2.0))     # rhs recomputes q from gamma
        dy, w = np.zeros_like(y), np.zeros(L.NW)
        ce_huxley_dm.rhs(0.0, y, setup.z, sim.init.stim0.copy(), sim.arrays.sp, sim.mp, setup.cp, sim.arrays.ip,
                         dy, w, np.zeros(N_WS))
        fl = force_length(lcerel, 0.56, 0, 1e-6)
        np.testing.assert_allclose(L.W.get(w, "q"), q, rtol=1e-13)
        np.testing.assert_allclose(L.W.get(w, "fce"), q * fl * FMAX, rtol=1e-13)
        for m in range(6):
            off = L.N_SHARED + ce_huxley_dm.NB * m
            shape_rates = dy[off + ce_huxley_dm.B_LQ0:off + ce_huxley_dm.B_LVAR + 1]   # 1/s, h/s, 1/s
            assert np.abs(shape_rates).max() < 1e-11
            assert abs(dy[off + ce_huxley_dm.B_LCE]) < 1e-12                  # m/s: kinetics at rest, no CE motion
            np.testing.assert_allclose(math.exp(y[off + ce_huxley_dm.B_LQ0]), q * fl * 0.9404538, rtol=1e-6)


def test_isometric_fixed_point(dm_config):
    """From rest (COM over the toe, constant STIM) F_CE and the moments drift < 1e-10 relative over 1 s."""
    cfg = with_overrides(dm_config, {
        "initial_state.com_over_toe": True, "stimulation.switch_times": [1.0] * 6,
        "integrator.t_after_last_switch": 1e-9, "integrator.takeoff_detection": False,
        "integrator.record_dt": 0.01})
    sim = Simulator(cfg)
    res = sim.run()
    assert str(res.status) == "t_max" and res.t_stop == pytest.approx(1.0, abs=1e-6)
    fce = res.trajectory[[f"fce_{m}" for m in MUSCLES]].to_numpy()
    assert np.abs(fce / fce[0] - 1).max() < 1e-10
    for m in range(6):
        off = L.N_SHARED + ce_huxley_dm.NB * m
        q_end = DM.moments_from_shape(res.state["y"][off + 1:off + 4])
        np.testing.assert_allclose(q_end, DM.moments_from_shape(sim.y0[off + 1:off + 4]), rtol=1e-10)
        assert res.state["y"][off] == pytest.approx(sim.y0[off], rel=1e-10)


@pytest.fixture(scope="module")
def dm_fv(rates):
    """Steady DM force at the test velocities (lceopt/s) against steady_fv (A.10)."""
    v = np.array([-8.0, -4.0, -1.0, 2.0, 8.0])
    return v, DM.dm_steady_fv(v, rates), steady_fv(v)


def test_steady_fv_error(dm_fv):
    """Closure error of the steady DM F-v: below 0.04 F0 (measured 0.030 at +8) and not zero (table in docs).

    0.04 F0 catches a wrong convection sign (errors ~1 F0) and a dropped or halved 2 u Q1 term (0.2-0.3 F0 at +2).
    """
    v, f_dm, f_ref = dm_fv
    err = f_dm - f_ref
    print("v, F_dm, F_ref, err:", np.c_[v, f_dm, f_ref, err].round(4).tolist())
    assert np.abs(err).max() < 0.04
    assert np.abs(err).max() > 0.01 and np.abs(err).min() > 1e-4


def test_steady_state_is_the_limit_of_the_transient(rates):
    """Integrating the moment ODE at constant u from isometric rest settles on steady_moments (1e-9 relative)."""
    u = rates.sf * -4.0
    q_iso = DM.isometric_moments(rates)
    sol = solve_ivp(lambda t, q: rates.rates(q, 1.0, u), (0.0, 0.1), q_iso, method="Radau", rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(sol.y[:, -1], DM.steady_moments(u, rates), rtol=1e-9)


def test_force_velocity_sign(dm_fv):
    """Shortening lowers the DM force below isometric, lengthening raises it; monotone over -8..+2 lceopt/s."""
    v, f_dm, _ = dm_fv
    assert np.all(f_dm[v < 0] < 1.0) and np.all(f_dm[v > 0] > 1.0)
    assert np.all(np.diff(f_dm[:4]) > 0)


# ---------------------------------------------------------------------------- the jump


@pytest.fixture(scope="module")
def p1_pair(dm_sim):
    """P1 with huxley-dm and with the reference (configs/huxley.toml, ~10 s)."""
    ref = Simulator(load_phi0(CONFIGS / "huxley.toml")).run(P1)
    return dm_sim.run(P1), ref


def test_p1_against_the_reference(p1_pair):
    """P1 takes off; height within 5 mm (measured +1.5 mm), take-off within 6 ms (-3.0 ms), F_SE within 8 % Fmax.

    The steady closure error is up to 0.03 F0 at the velocities of the push-off, and the 3 ms earlier take-off
    adds up to ~0.03 Fmax where F_SE falls at the end; 8 % Fmax is the sum with margin.
    """
    dm, ref = p1_pair
    assert dm.ok and ref.ok
    a, b = dm.trajectory, ref.trajectory
    n = min(len(a), len(b)) - 1                             # common record times (the last row is the take-off)
    np.testing.assert_allclose(a["t"][:n], b["t"][:n], atol=1e-12)
    dfse = [np.abs(a[f"fse_{m}"][:n].to_numpy() - b[f"fse_{m}"][:n].to_numpy()).max() / fm
            for m, fm in zip(MUSCLES, FMAX)]
    print(f"P1 height dm {dm.height:.5f} ref {ref.height:.5f} m, take-off dm {dm.takeoff_time:.5f} "
          f"ref {ref.takeoff_time:.5f} s, max|dF_SE|/Fmax {np.round(dfse, 4).tolist()}")
    assert abs(dm.height - ref.height) < 5e-3
    assert abs(dm.takeoff_time - ref.takeoff_time) < 6e-3
    assert max(dfse) < 0.08
    assert abs(dm.height - ref.height) > 1e-5                # an approximation, not the reference


def test_outputs_p1(p1_pair):
    """|F_SE - F_CE - F_PE| < 1e-4 Fmax; detach_total = int detach_<m> dt; detachment close to the reference's."""
    dm, ref = p1_pair
    traj = dm.trajectory
    for m, fmax in zip(MUSCLES, FMAX):
        assert np.abs(traj[f"balance_{m}"]).max() < 1e-4 * fmax         # measured 1.5e-5 (soleus, at take-off)
        total = np.trapezoid(traj[f"detach_{m}"], traj["t"])
        assert dm.extras["detach_total"][MUSCLES.index(m)] == pytest.approx(total, rel=2e-3)
        assert traj[f"detach_{m}"].min() > 0
    got, want = np.array(dm.extras["detach_total"]), np.array(ref.extras["detach_total"])
    np.testing.assert_allclose(got, want, rtol=0.3)
    assert got.sum() == pytest.approx(want.sum(), rel=0.1)


def test_random_patterns_no_nan(dm_sim):
    """200 random switch-time vectors in [0, 0.5]^6: no exception, no NaN, no stalled integration."""
    T = np.random.default_rng(7).uniform(0.0, 0.5, (200, 6))
    statuses = set()
    for Ti in T:
        r = dm_sim.run(Ti, record=False)
        statuses.add(str(r.status))
        values = [r.height, r.takeoff_time, *r.ce_work, *r.extras["detach_total"], *r.state["y"]]
        assert all(math.isfinite(v) for v in values), Ti
        assert r.n_steps < 5000, (Ti, r.n_steps)
    assert statuses <= {"ok", "lcerel_out"} and "ok" in statuses


def test_balance_correction_unpins_a_slack_ce(dm_config):
    """Without the drift correction (rate 0) a slack CE sticks at the root of f_L and the run stalls (docs)."""
    T = [0.250679, 0.345388, 0.348657, 0.002856, 0.019533, 0.074519]
    with_fix = Simulator(dm_config).run(T, record=False)
    assert str(with_fix.status) == "lcerel_out" and with_fix.n_steps < 1000
    assert with_fix.t_stop == pytest.approx(0.3605, abs=2e-3)
    bare = Simulator(with_overrides(dm_config, {"huxley.dm_balance_rate": 0.0,
                                                "integrator.max_steps": 4000})).run(T, record=False)
    assert str(bare.status) == "step_cap"


def test_dm_quadrature_is_validated(dm_config):
    """huxley.dm_quadrature outside 2..64 is a config error naming the field."""
    with pytest.raises(ConfigError, match="huxley.dm_quadrature"):
        with_overrides(dm_config, {"huxley.dm_quadrature": 1})
