"""The stiff-phase W step of the adaptive integrator (docs/model.md §8): the step on a stiff linear ODE, accuracy on a pattern."""
import math

import numpy as np
import pytest
from numba import njit

from jumpopt.config import IntegratorConfig, load_config, with_overrides
from jumpopt.errors import ConfigError
from jumpopt.simulate import Simulator, integrators as I
from jumpopt.simulate.layout import NM, NW, RHS_SIG, Y_CE, Y_PHI, Y_WORK

from conftest import CONFIGS

# a random pattern of the 2,000 checked (seed 2024) whose take-off follows a stiff phase: DOPRI5 alone is 1.84e-5 m
# off the tight reference (DOPRI5 at rtol = atol = 1e-11: 1.0900250708 m), with the W step 6.8e-8 m (4,425 rhs; before
# its error test was filtered and left the CE work out, §8: 2.2e-8 m, 7,080 rhs)
T_STIFF = (0.06197051068732223, 0.2791195579847205, 0.0036305294011276246, 0.44626946225054487, 0.30292327454752205,
           0.1485022873336771)


def test_stiff_phase_is_validated():
    """A non-boolean stiff_phase is a one-line ConfigError."""
    with pytest.raises(ConfigError, match="stiff_phase"):
        IntegratorConfig(stiff_phase="yes").validate("integrator")


def test_w_step_at_least_as_accurate():
    """On a pattern with a stiff phase before take-off, the W step is within 1e-7 m of the tight reference (DOPRI5 alone is not)."""
    hill_config = load_config(CONFIGS / "hill.toml")          # the start at rest of the GA runs
    ref = Simulator(with_overrides(hill_config, {"integrator.stiff_phase": False, "integrator.rtol": 1e-11,
                                                 "integrator.atol": 1e-11, "integrator.max_steps": 2_000_000}))
    r_ref = ref.run(T_STIFF, record=False)
    new = Simulator(with_overrides(hill_config, {"integrator.stiff_phase": True})).run(T_STIFF, record=False)
    old = Simulator(with_overrides(hill_config, {"integrator.stiff_phase": False})).run(T_STIFF, record=False)
    assert r_ref.ok and new.ok and old.ok
    assert abs(new.height - r_ref.height) < 1e-7
    assert abs(new.height - r_ref.height) <= abs(old.height - r_ref.height)
    assert abs(old.height - r_ref.height) > 1e-5         # the explicit error the W step removes (1.84e-5 m)


# the W step itself (integrators.rosw_step) on the Prothero-Robinson equation y' = -lambda (y - cos t), its one state
# in the first CE slot (the W matrix's CE block), the others constant
@njit(RHS_SIG, cache=True)
def _prothero_robinson(t, y, z, stim, sp, mp, cp, ip, dy, w, ws):
    """dy/dt = -lambda (y - cos t) in the first CE slot, lambda = cp[0]; every other state constant."""
    for i in range(dy.size):
        dy[i] = 0.0
    dy[Y_CE] = -cp[0] * (y[Y_CE] - math.cos(t))


def _exact(lam, y0, t):
    """The exact solution from y(0) = y0: the particular solution plus the decaying transient."""
    def particular(s):
        return lam * (lam * math.cos(s) + math.sin(s)) / (lam * lam + 1.0)
    return particular(t) + (y0 - particular(0.0)) * math.exp(-lam * t)


def _w_steps(lam, h, n, a_scale=1.0, y0=2.0):
    """n W steps of length h from y(0) = y0 with W = I - h gamma A, A = a_scale * (-lambda); returns y(n h)."""
    rhs = I.first_class(_prothero_robinson, RHS_SIG)
    ny = Y_CE + 1
    model = (np.zeros(1), np.zeros((1, 1)), np.array([lam]), np.zeros(1, dtype=np.int64), np.zeros(1))
    y, y1, ys = np.zeros(ny), np.zeros(ny), np.zeros(ny)
    y[Y_CE] = y0
    k, jd, jc, wt = np.zeros((7, ny)), np.zeros(ny), np.zeros((NM, 5)), np.zeros(NW)
    jd[Y_CE] = -a_scale * lam
    for i in range(n):
        I.rosw_trial(rhs, model, i * h, h, y, np.zeros(0), np.zeros(NM), k, jd, jc, 1, ys, y1, wt, 1e-8, 1e-8)
        y[:] = y1
    return y[Y_CE]


@pytest.mark.parametrize("a_scale", [1.0, 0.0, 3.0])
def test_w_step_order_three(a_scale):
    """Non-stiff limit (h lambda <= 0.02): the global error falls as h^3 with the exact, a zero and a wrong W."""
    lam, t_end = 1e4, 1e-4
    errs = [abs(_w_steps(lam, t_end / n, n, a_scale) - _exact(lam, 2.0, t_end)) for n in (50, 100, 200)]
    orders = [math.log2(errs[0] / errs[1]), math.log2(errs[1] / errs[2])]
    assert all(2.8 < p < 3.3 for p in orders), (errs, orders)


@pytest.mark.parametrize("lam", [1e4, 1e5, 1e6])
def test_w_step_stable_when_stiff(lam):
    """h lambda = 10 ... 1000: the transient (1.0) is damped (L-stable) and the state follows cos t to 1e-12 after 20 steps."""
    h, n = 1e-3, 20
    y = _w_steps(lam, h, n)
    assert abs(y - _exact(lam, 2.0, n * h)) < 1e-12        # measured 8e-14 (lambda = 1e4) ... 1e-15 (1e6)


# the W step's error test (integrators.rosw_error, docs/model.md §8): the estimate filtered by W^-1, the CE work out
@njit(RHS_SIG, cache=True)
def _coupled(t, y, z, stim, sp, mp, cp, ip, dy, w, ws):
    """phi_0' = sin 50t (non-stiff), CE' = -lambda (CE - cos t) + mu phi_0, work_0' = cp[2] cos 1e3 t; lambda, mu = cp[0], cp[1]."""
    for i in range(dy.size):
        dy[i] = 0.0
    dy[Y_PHI] = math.sin(50.0 * t)
    dy[Y_CE] = -cp[0] * (y[Y_CE] - math.cos(t)) + cp[1] * y[Y_PHI]
    dy[Y_WORK] = cp[2] * math.cos(1e3 * t)


def _coupled_trial(lam, mu, work, h):
    """One W step of _coupled from t = 0.1 with the exact CE row in W: (error norm, k, y0, y1)."""
    rhs = I.first_class(_coupled, RHS_SIG)
    ny = Y_CE + 1
    model = (np.zeros(1), np.zeros((1, 1)), np.array([lam, mu, work]), np.zeros(1, dtype=np.int64), np.zeros(1))
    y, y1, ys = np.zeros(ny), np.zeros(ny), np.zeros(ny)
    y[Y_PHI], y[Y_CE] = 0.3, 2.0                              # a transient of ~1 on the CE state
    k, jd, jc, wt = np.zeros((7, ny)), np.zeros(ny), np.zeros((NM, 5)), np.zeros(NW)
    jd[Y_CE], jc[0, 0] = -lam, mu
    err = I.rosw_trial(rhs, model, 0.1, h, y, np.zeros(0), np.zeros(NM), k, jd, jc, 1, ys, y1, wt, 1e-8, 1e-8)
    return err, k, y, y1


def test_w_error_is_filtered_by_w():
    """The error norm is that of (I - h gamma A)^-1 e, e = sum (b - b_hat) K, the CE row including its phi coupling."""
    lam, mu, h = 1e6, 2e5, 1e-3                               # h lambda = 1000
    err, k, y, y1 = _coupled_trial(lam, mu, 0.0, h)
    e = I.RE1 * k[1] + I.RE2 * k[2] + I.RE3 * k[3] + I.RE4 * k[4]
    hg = h * I.RG
    e_f = e.copy()
    e_f[Y_CE] = (e[Y_CE] + hg * mu * e[Y_PHI]) / (1.0 + hg * lam)
    sc = 1e-8 + 1e-8 * np.maximum(np.abs(y), np.abs(y1))
    tested = np.r_[0:Y_WORK, Y_WORK + NM:y.size]
    assert err == pytest.approx(math.sqrt(np.sum((e_f[tested] / sc[tested]) ** 2) / (y.size - NM)), rel=1e-12)
    # the filter removes what the raw estimate keeps of the stiff transient: raw / filtered = 1 + h gamma lambda ~ 437
    raw_ce, filt_ce = abs(e[Y_CE] / sc[Y_CE]), abs(e_f[Y_CE] / sc[Y_CE])
    assert raw_ce > 100.0 * filt_ce and abs(e[Y_PHI]) > 0.0


def test_w_error_leaves_out_the_ce_work():
    """A CE work state that varies fast is integrated but does not enter the error norm (a quadrature, §8)."""
    err0, _, _, y1_0 = _coupled_trial(1e4, 0.0, 0.0, 1e-4)
    err1, _, _, y1_1 = _coupled_trial(1e4, 0.0, 1e4, 1e-4)
    assert y1_0[Y_WORK] == 0.0 and abs(y1_1[Y_WORK] - 10.0 * (math.sin(100.1) - math.sin(100.0))) < 1e-3
    assert err1 == err0
