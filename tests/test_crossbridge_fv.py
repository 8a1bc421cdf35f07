"""Huxley rate functions, steady force-velocity and rate fitting (docs/model.md §11.4 (A.3, A.10, A.11))."""

import math

import numpy as np
import pytest
from scipy.integrate import quad

from jumpopt.crossbridge import (
    fit_rates,
    hill_fv_target,
    iso_moment,
    plot_fv,
    steady_distribution,
    steady_fv,
)
from jumpopt.model.huxley import HuxleyRates, n_iso, rate_f, rate_g, rates, rates_vec

P19 = (943.0, 3023.0, 1382.0)

# docs/model.md §11.4 (A.10) reference table: v, unsmoothed, eps = 0.05, eps = 0.1, Hill
A10 = np.array([
    [-12, 0.038, 0.033, 0.027, 0.016],
    [-8, 0.147, 0.145, 0.143, 0.146],
    [-4, 0.364, 0.366, 0.369, 0.387],
    [-2, 0.583, 0.588, 0.593, 0.608],
    [-1, 0.759, 0.765, 0.771, 0.773],
    [1, 1.164, 1.174, 1.181, 1.260],
    [2, 1.273, 1.290, 1.303, 1.342],
    [4, 1.380, 1.408, 1.434, 1.406],
    [8, 1.418, 1.459, 1.499, 1.448],
])


# ---------------------------------------------------------------------------- rate functions


def test_default_rates_are_the_2019_set():
    p = HuxleyRates()
    assert (p.f1, p.g1, p.g2, p.g3, p.eps, p.sf) == (943.0, 0.0, 3023.0, 1382.0, 0.05, 130.0)


def test_unsmoothed_rates_match_paper_equations():
    f1, g1, g2, g3 = 943.0, 0.0, 3023.0, 1382.0
    for x in (-2.0, -0.5, -1e-12):
        assert rate_f(x, f1, 0.0) == 0.0
        assert rate_g(x, g1, g2, g3, 0.0) == pytest.approx(g2 * (1 + x * x), rel=1e-15)
    for x in (0.0, 0.3, 1.0):
        assert rate_f(x, f1, 0.0) == f1
        assert rate_g(x, g1, g2, g3, 0.0) == g1
    for x in (1.0 + 1e-12, 1.5, 3.0):
        assert rate_f(x, f1, 0.0) == 0.0
        assert rate_g(x, g1, g2, g3, 0.0) == pytest.approx(g3 * (1 + (x - 1) ** 2), rel=1e-15)
    assert n_iso(0.5, f1, g1, g2, g3, 0.0) == 1.0
    assert n_iso(-0.5, f1, g1, g2, g3, 0.0) == 0.0


@pytest.mark.parametrize("eps", [0.05, 0.1])
def test_smoothed_rates_values(eps):
    f1, g1, g2, g3 = 943.0, 200.0, 3023.0, 1382.0
    # plateau, blend midpoints, blend ends, shifted quadratic tails
    assert rate_f(0.5, f1, eps) == f1 and rate_g(0.5, g1, g2, g3, eps) == g1
    assert rate_f(0.0, f1, eps) == pytest.approx(f1 / 2, rel=1e-14)
    assert rate_f(1.0, f1, eps) == pytest.approx(f1 / 2, rel=1e-14)
    assert rate_g(0.0, g1, g2, g3, eps) == pytest.approx((g1 + g2) / 2, rel=1e-14)
    assert rate_g(1.0, g1, g2, g3, eps) == pytest.approx((g1 + g3) / 2, rel=1e-14)
    assert rate_f(-eps, f1, eps) == 0.0 and rate_f(1 + eps, f1, eps) == 0.0
    assert rate_g(-eps - 0.7, g1, g2, g3, eps) == pytest.approx(g2 * (1 + 0.49), rel=1e-14)
    assert rate_g(1 + eps + 0.7, g1, g2, g3, eps) == pytest.approx(g3 * (1 + 0.49), rel=1e-14)
    f, g = rates(0.02, f1, g1, g2, g3, eps)
    assert (f, g) == (rate_f(0.02, f1, eps), rate_g(0.02, g1, g2, g3, eps))
    fv, gv = rates_vec(np.array([[0.02, 1.0]]), HuxleyRates(f1, g1, g2, g3, eps))
    assert fv.shape == (1, 2) and fv[0, 0] == f and gv[0, 0] == g


@pytest.mark.parametrize("eps", [0.05, 0.1])
def test_smoothed_rates_are_C1(eps):
    """Value and one-sided numerical derivatives agree at every blend end (+-eps, 1 +- eps)."""
    f1, g1, g2, g3 = 943.0, 200.0, 3023.0, 1382.0  # g1 != 0 so every g blend is non-trivial
    funcs = [lambda x: rate_f(x, f1, eps), lambda x: rate_g(x, g1, g2, g3, eps)]
    h = 1e-7
    curv = max(f1, g2, g3) * (math.pi / (2 * eps)) ** 2  # bound on |second derivative|
    for fn in funcs:
        for t in (-eps, eps, 1 - eps, 1 + eps):
            assert abs(fn(t - 1e-12) - fn(t + 1e-12)) < 1e-6
            dl = (fn(t) - fn(t - h)) / h
            dr = (fn(t + h) - fn(t)) / h
            # one-sided differences err by <= curv*h/2 (~0.15 here); a slope jump such as the
            # unshifted tail's 2*g2*eps ~ 300 s^-1/h would fail this by three orders of magnitude
            assert abs(dl - dr) <= curv * h + 1e-4, (t, dl, dr)
            assert abs(dl) <= curv * h and abs(dr) <= curv * h  # zero slope at blend ends
    # contrast: the unsmoothed form is discontinuous at the same points
    assert abs(rate_g(-1e-12, g1, g2, g3, 0.0) - rate_g(1e-12, g1, g2, g3, 0.0)) > 1000


# ---------------------------------------------------------------------------- steady F-v


@pytest.mark.parametrize("col,eps", [(1, 0.0), (2, 0.05), (3, 0.1)])
def test_a10_table(col, eps):
    F = steady_fv(A10[:, 0], HuxleyRates(eps=eps))
    np.testing.assert_allclose(F, A10[:, col], atol=2e-3, rtol=0)
    # the table is printed to 3 decimals; we actually agree to rounding precision
    assert np.max(np.abs(F - A10[:, col])) < 6e-4


def _closed_form(v, f1=943.0, g2=3023.0, g3=1382.0, sf=130.0):
    """A.10 closed form, unsmoothed rates, g1 = 0, a = 1; tails by quad. F/F0 with F0 <-> 1/2."""
    U = abs(sf * v)
    n_edge = 1.0 - math.exp(-f1 / U)
    kw = dict(epsabs=1e-14, epsrel=1e-12)
    if v < 0:
        core = quad(lambda x: x * (1.0 - math.exp(-f1 * (1.0 - x) / U)), 0.0, 1.0, **kw)[0]
        tail = quad(lambda x: x * n_edge * math.exp((g2 / U) * (x + x**3 / 3.0)),
                    -np.inf, 0.0, **kw)[0]
    else:
        core = quad(lambda x: x * (1.0 - math.exp(-f1 * x / U)), 0.0, 1.0, **kw)[0]
        tail = quad(lambda x: x * n_edge * math.exp(-(g3 / U) * ((x - 1) + (x - 1) ** 3 / 3.0)),
                    1.0, np.inf, **kw)[0]
    return (core + tail) / 0.5


def test_unsmoothed_matches_closed_form():
    vs = np.array([-30, -12, -8, -4, -2, -1, -0.1, 0.1, 1, 2, 4, 8, 20.0])
    cf = np.array([_closed_form(v) for v in vs])
    F = steady_fv(vs, HuxleyRates(eps=0.0))
    np.testing.assert_allclose(F, cf, atol=1e-3, rtol=0)
    assert np.max(np.abs(F - cf)) < 1e-6  # measured 2.3e-7 at dx = 0.002
    assert iso_moment(HuxleyRates(eps=0.0)) == pytest.approx(0.5, abs=1e-14)


@pytest.mark.parametrize("eps", [0.0, 0.05])
def test_dx_convergence(eps):
    vs = np.array([-12, -4, -1, 1, 4, 8.0])
    p = HuxleyRates(eps=eps)
    ref = steady_fv(vs, p, dx=0.00025)
    errs = [np.max(np.abs(steady_fv(vs, p, dx=dx) - ref)) for dx in (0.008, 0.004, 0.002)]
    assert errs[2] < 1e-5  # default dx is converged far below the 2e-3 table tolerance
    # second order: halving dx cuts the error by ~4
    assert 3.0 < errs[0] / errs[1] < 5.0 and 3.0 < errs[1] / errs[2] < 5.0


def test_isometric_exact_and_linear_in_a():
    for eps in (0.0, 0.05, 0.1):
        p = HuxleyRates(eps=eps)
        assert steady_fv(0.0, p) == 1.0
        for a in (0.3, 1.0, 0.01):
            assert steady_fv(0.0, p, a=a) == a
            assert steady_fv(-3.0, p, a=a) == pytest.approx(a * steady_fv(-3.0, p), rel=1e-14)
        # same quadrature convention for force and normaliser: continuous at v = 0
        F = steady_fv(np.array([-1e-4, 1e-4, -1e-6, 1e-6]), p)
        assert np.max(np.abs(F - 1.0)) < 5e-5
    assert steady_fv(np.array([0.0, 0.0]))[0] == 1.0


def test_sf_invariance():
    """A.1: scaling all rates and sf by c leaves the steady F-v unchanged."""
    vs = np.array([-10, -3, 2, 6.0])
    c = 1.7
    p = HuxleyRates()
    q = HuxleyRates(p.f1 * c, p.g1 * c, p.g2 * c, p.g3 * c, p.eps, p.sf * c)
    np.testing.assert_allclose(steady_fv(vs, q), steady_fv(vs, p), rtol=1e-12, atol=0)


@pytest.mark.parametrize("v", [-12.0, -4.0, -0.5, 0.5, 4.0, 8.0])
def test_steady_distribution(v):
    p = HuxleyRates()
    x, n = steady_distribution(v, p)
    assert np.all(np.diff(x) > 0)
    assert np.all(n >= 0) and n.max() <= 1.0 + 1e-12  # n <= max n_iso = 1 (g1 = 0)
    # upstream edge n = 0, downstream n negligible
    up, down = (-1, 0) if v < 0 else (0, -1)
    assert n[up] == 0.0 and n[down] < 1e-14
    assert (x[up] >= 1.05 - 1e-9) if v < 0 else (x[up] <= -0.05 + 1e-9)
    # trapezoid on the nodes agrees with the cell-exact moment to O(dx^2)
    F_trap = np.trapezoid(x * n, x) / iso_moment(p)
    assert F_trap == pytest.approx(steady_fv(v, p), abs=2e-5)
    x0, n0 = steady_distribution(0.0, p, a=0.5)
    assert n0.max() == 0.5 and np.sum(x0 * n0 * 0.002) == pytest.approx(0.5 * iso_moment(p))


# ---------------------------------------------------------------------------- Hill target


def test_hill_target():
    arel, brel, fasympt, slopfac = 0.41, 5.2, 1.5, 2.0
    assert hill_fv_target(0.0) == 1.0
    assert hill_fv_target(-brel / arel) == pytest.approx(0.0, abs=1e-14)
    assert hill_fv_target(1e9) == pytest.approx(fasympt, abs=1e-8)
    h = 1e-7
    dFdv_conc = (1.0 - hill_fv_target(-h)) / h
    dFdv_ecc = (hill_fv_target(h) - 1.0) / h
    assert dFdv_conc == pytest.approx((1 + arel) / brel, rel=1e-5)
    # eccentric dv/dF = concentric dv/dF / slopfac  <=>  dF/dv is slopfac times steeper
    assert (1 / dFdv_ecc) == pytest.approx((1 / dFdv_conc) / slopfac, rel=1e-5)
    # A.10 Hill column
    np.testing.assert_allclose(hill_fv_target(A10[:, 0]), A10[:, 4], atol=6e-4)
    # the concentric branch inverts v = brel (F - 1)/(F + arel)
    v = np.linspace(-12, -0.1, 7)
    F = hill_fv_target(v)
    np.testing.assert_allclose(brel * (F - 1) / (F + arel), v, rtol=1e-12)
    # other parameters pass through
    assert hill_fv_target(1e9, fasympt=1.8) == pytest.approx(1.8, abs=1e-8)


# ---------------------------------------------------------------------------- fitting


def test_fit_recovers_2019_rates(tmp_path):
    fit = fit_rates()
    for got, want in zip((fit.f1, fit.g2, fit.g3), P19):
        assert abs(got / want - 1) < 0.01, (got, want)
    assert 0.024 < fit.rms < 0.030  # reference: ~0.027 F0 for slopfac 2; measured 0.02687
    assert fit.v.shape == fit.F_huxley.shape == fit.F_target.shape == (41,)
    # every deterministic start reaches the same minimum
    for _, p, rms in fit.starts:
        assert rms == pytest.approx(fit.rms, rel=1e-6)
        np.testing.assert_allclose(p, (fit.f1, fit.g2, fit.g3), rtol=1e-4)
    assert fit.rates == HuxleyRates(fit.f1, 0.0, fit.g2, fit.g3, 0.05, 130.0)
    out = plot_fv(fit, tmp_path / "fig1.png")
    assert (tmp_path / "fig1.png").stat().st_size > 5000 and out == tmp_path / "fig1.png"


def test_fit_with_wrong_smoothing_is_off():
    fit = fit_rates(eps=0.1)
    off = [abs(got / want - 1) for got, want in zip((fit.f1, fit.g2, fit.g3), P19)]
    assert max(off) > 0.01, off
    # reference: ~922 / 3106 / 1412
    np.testing.assert_allclose((fit.f1, fit.g2, fit.g3), (922, 3106, 1412), rtol=0.005)
