"""Hill CE force-velocity (docs/model.md §4) and force-length (docs/model.md §4), and activation (docs/model.md §5)."""
import math

import pytest

from jumpopt.model import activation as act
from jumpopt.model.hill import FL_PARABOLIC, FL_QUARTIC, FV_1993, FV_2019, force_length, hill_velocity

AREL, BREL, SLOPFAC, FASYMPT, SLOPLIN = 0.41, 5.2, 2.0, 1.5, 200.0


def v(fcerel, q, fl, lcerel, form):
    """Shorthand for hill_velocity with the muspar constants."""
    return hill_velocity(fcerel, q, fl, lcerel, AREL, BREL, SLOPFAC, FASYMPT, SLOPLIN, form)


@pytest.mark.parametrize("form", [FV_2019, FV_1993])
@pytest.mark.parametrize("q,fl,lcerel", [(1.0, 1.0, 1.0), (0.2, 0.7, 1.3), (0.05, 0.9, 0.8)])
def test_continuity_and_slope_ratio(form, q, fl, lcerel):
    """v = 0 at the isometric force; the eccentric slope dv/dF there is the concentric one / slopfac."""
    f_iso = q * fl
    h = 1e-7 * f_iso
    assert v(f_iso, q, fl, lcerel, form) == pytest.approx(0.0, abs=1e-12)
    conc = (v(f_iso, q, fl, lcerel, form) - v(f_iso - h, q, fl, lcerel, form)) / h
    ecc = (v(f_iso + h, q, fl, lcerel, form) - v(f_iso, q, fl, lcerel, form)) / h
    assert conc > 0 and ecc > 0
    assert conc / ecc == pytest.approx(SLOPFAC, rel=1e-5)


@pytest.mark.parametrize("q,fl", [(1.0, 1.0), (0.3, 0.5), (0.01, 0.95), (0.7, 1e-6)])
def test_vmax_2019_form(q, fl):
    """2019 form: v_max = brel/arel for every q and f_L (no length or active-state dependence)."""
    assert v(0.0, q, fl, 1.2, FV_2019) == pytest.approx(-BREL / AREL, rel=1e-12)


def test_vmax_1993_form():
    """1993 form: v_max scales with vfact = min(1, q/0.3) and, for lcerel <= 1, with f_L/arel."""
    assert v(0.0, 0.15, 0.8, 0.9, FV_1993) == pytest.approx(-0.5 * BREL * 0.8 / AREL, rel=1e-12)
    assert v(0.0, 1.0, 0.8, 1.1, FV_1993) == pytest.approx(-BREL / AREL, rel=1e-12)


@pytest.mark.parametrize("form", [FV_2019, FV_1993])
def test_eccentric_asymptote_and_linear_tail(form):
    """The hyperbola's asymptote is at fasympt times the isometric force; the tail is tangent at x*, slope sloplin."""
    q, fl, lcerel = 1.0, 1.0, 1.0
    p2 = -FASYMPT * fl
    p1 = -BREL * (fl + p2) ** 2 / (SLOPFAC * (fl + AREL * fl))
    xstar = -math.sqrt(-p1 / SLOPLIN) - p2
    assert 1.4 < xstar < FASYMPT
    p3 = -p1 / (fl + p2)
    for x in (1.2, 1.4, 0.999 * xstar):      # on the hyperbola with its pole at x = fasympt f_L
        assert (v(x, q, fl, lcerel, form) - p3) * (x - FASYMPT * fl) == pytest.approx(p1, rel=1e-9)
    h = 1e-7
    left = (v(xstar, q, fl, lcerel, form) - v(xstar - h, q, fl, lcerel, form)) / h
    right = (v(xstar + h, q, fl, lcerel, form) - v(xstar, q, fl, lcerel, form)) / h
    assert left == pytest.approx(SLOPLIN, rel=1e-4) and right == pytest.approx(SLOPLIN, rel=1e-9)
    assert v(xstar + 1e-12, q, fl, lcerel, form) == pytest.approx(v(xstar - 1e-12, q, fl, lcerel, form), abs=1e-8)


def test_2019_form_is_scale_invariant():
    """2019: vcerel depends on F/(q f_L Fmax) only, for forces below the linear tail."""
    for ftilde in (0.0, 0.3, 0.9, 1.2, 1.4):
        ref = v(ftilde, 1.0, 1.0, 1.0, FV_2019)
        assert v(ftilde * 0.2 * 0.6, 0.2, 0.6, 1.4, FV_2019) == pytest.approx(ref, rel=1e-12, abs=1e-12)


def test_concentric_hill_hyperbola():
    """Concentric 2019 branch is Hill (1938): (F + arel)(V + brel) = (1 + arel) brel, V = -v the shortening speed."""
    for ftilde in (0.0, 0.1, 0.5, 0.99):
        assert (ftilde + AREL) * (-v(ftilde, 1.0, 1.0, 1.0, FV_2019) + BREL) == pytest.approx((1 + AREL) * BREL)


def test_force_length_forms():
    """Quartic and parabolic f_L: 1 at optimum, zero width w away (floored), the quartic flatter."""
    w = 0.56
    assert force_length(1.0, w, FL_QUARTIC, 1e-6) == 1.0
    assert force_length(1.3, w, FL_QUARTIC, 1e-6) == pytest.approx(1 - (0.3 / w) ** 4)
    assert force_length(1.3, w, FL_PARABOLIC, 1e-5) == pytest.approx(1 - (0.3 / w) ** 2)
    assert force_length(1.0 + w, w, FL_QUARTIC, 1e-6) == 1e-6
    assert force_length(0.3, w, FL_PARABOLIC, 1e-5) == 1e-5


def test_lemaire_activation():
    """q(1) = 1, the steady-state inverse round-trips, tau_act when rising and tau_deact when falling."""
    k, n = 0.35, 2.0
    assert act.lemaire_q(1.0, k, n, 0.005) == pytest.approx(1.0)
    for q in (0.03, 0.25, 0.5, 0.9):
        assert act.lemaire_q(act.lemaire_gamma_from_q(q, k, n), k, n, 0.005) == pytest.approx(q, rel=1e-12)
    assert act.lemaire_dgamma(1.0, 0.2, 0.08, 0.1) == pytest.approx(0.8 / 0.08)
    assert act.lemaire_dgamma(0.0, 0.2, 0.08, 0.1) == pytest.approx(-0.2 / 0.1)
    assert act.lemaire_q(0.0, k, n, 0.005) == 0.005


def test_hatze_activation():
    """Hatze: rho at lcerel 1 is getal, the inverse round-trips, q(0) = q0."""
    rho = act.hatze_rho(1.0, 52700.0, 2.9, 1.0)
    assert rho == pytest.approx(52700.0)
    for q in (0.05, 0.4, 0.8):
        g = act.hatze_gamma_from_q(q, rho, 0.005, 3.0)
        assert act.hatze_q(g, rho, 0.005, 3.0) == pytest.approx(q, rel=1e-12)
    assert act.hatze_q(0.0, rho, 0.005, 3.0) == pytest.approx(0.005)
    assert act.stim_at(0.1, 0.1, 0.2) == 0.2 and act.stim_at(0.1 + 1e-15, 0.1, 0.2) == 1.0
