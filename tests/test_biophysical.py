"""The biophysical CE models at fibre level against an independent scipy statement (docs/model.md §13)."""
import biophysical_reference as R
import numpy as np
import pytest

from jumpopt.config import load_fibre_config
from jumpopt.errors import ConfigError
from jumpopt.fibre import run_path, run_protocol, stretch_path
from jumpopt.model import biophysical as B

FC = load_fibre_config()
BP = B.load_params()
CA45 = B.calcium(4.5)


@pytest.fixture(scope="module")
def stretch_runs():
    """The stretch protocol for both biophysical models (default settings)."""
    tb, lb, marks = stretch_path(FC.protocol)
    return {ce: run_path(ce, FC, BP, tb, lb) for ce in ("biophysical-dm", "biophysical")}, (tb, lb, marks)


def test_thin_step_is_the_backward_euler_root_in_bounds():
    """The quadratic BE update solves N1 = N0 + dt f(N1) and stays in [Q0, N_tot] where linearised BE fails."""
    p = R.params(BP)
    for non0, q0, dt in ((0.0, 0.0, 1e-3), (1e-4, 0.0, 1e-4), (0.5, 0.3, 1e-2), (0.97, 0.63, 5e-4)):
        n1 = B.thin_step(non0, q0, 0.976, CA45, p["kon"], p["koff"], p["kcoop"], dt)
        assert q0 <= n1 <= 0.976
        assert abs(n1 - non0 - dt * R.thin(p, n1, q0, 0.976, CA45)) < 1e-12
    # a linearised implicit step from 0 at dt = 1e-4 goes negative (crossbridge stiffness of B.4)
    f0 = R.thin(p, 0.0, 0.0, 0.976, CA45)
    jac = (R.thin(p, 1e-8, 0.0, 0.976, CA45) - f0) / 1e-8
    assert jac > 1e4 and dt * jac > 1


def test_isometric_steady_state_matches_independent_root_and_tutorial():
    """pCa 4.5: the kernels' 10 s holds equal the root-found steady states; both within 1e-3 of the tutorial's."""
    dm = R.dm_steady(BP, CA45)
    full = R.full_steady(BP, CA45)
    p = R.params(BP)
    f_dm = R.force(p, dm[2] + dm[1], 0.0)
    for ref, val in ((1.000, f_dm), (0.975, dm[0]), (0.635, dm[1]), (0.923, dm[4]),
                     (1.000, full["F"]), (0.975, full["Non"]), (0.635, full["Q0"]), (0.923, full["DRX"])):
        assert abs(val - ref) < 1e-3
    end = run_path("biophysical-dm", FC, BP, [0, 10], [0, 0]).trajectory.iloc[-1]
    assert abs(end.force - f_dm) < 1e-8
    for col, i in (("Non", 0), ("Q0", 1), ("Q1", 2), ("Q2", 3), ("DRX", 4)):
        assert abs(end[col] - dm[i]) < 1e-8
    endf = run_path("biophysical", FC, BP, [0, 4], [0, 0]).trajectory.iloc[-1]
    assert abs(endf.force - full["F"]) < 1e-6
    assert abs(endf.Q0 - full["Q0"]) < 1e-6 and abs(endf.Non - full["Non"]) < 1e-6


def test_dm_agrees_with_scipy_radau_over_stretch(stretch_runs):
    """DM kernel vs Radau (rtol 1e-10) over the whole stretch protocol: 1e-4 F0."""
    runs, (tb, lb, _) = stretch_runs
    tr = runs["biophysical-dm"].trajectory
    ts, fs, _ = R.run_dm(BP, tb, lb, CA45, t_eval=tr.t.to_numpy())
    err = np.abs(np.interp(tr.t.to_numpy(), ts, fs) - tr.force.to_numpy()).max()
    assert err < 1e-4


def test_dm_against_full_on_stretch(stretch_runs):
    """DM vs full over the stretch protocol: peak and end-of-ramp forces within 1.5 % of the peak force.

    Pointwise the closure is worse in the return (shortening) phase: up to 1.9 % of the peak, the Gaussian closure
    itself (test_dm_return_phase_error_is_the_gaussian_closure; docs/model.md §13.5).
    """
    runs, (tb, _, marks) = stretch_runs
    a, b = runs["biophysical-dm"].trajectory, runs["biophysical"].trajectory
    peak = b.force.max()
    assert 1.55 < peak < 1.7        # end-of-ramp force of the tutorial's protocol (~1.6 F0)
    assert abs(a.force.max() - peak) < 0.015 * peak
    t_end = tb[marks["srs1"] + 1]
    fa = np.interp(b.t.to_numpy(), a.t.to_numpy(), a.force.to_numpy())
    i = np.argmin(np.abs(b.t.to_numpy() - t_end))
    assert abs(fa[i] - b.force.to_numpy()[i]) < 0.015 * peak
    assert np.abs(fa - b.force.to_numpy()).max() < 0.02 * peak


def test_dm_return_phase_error_is_the_gaussian_closure(stretch_runs):
    """The DM's largest error (return phase) is the closure, not its implementation (docs/model.md §13.5).

    (1) The closed-form branch integrals equal quadrature on the Gaussian they assume; (2) the floors and the
    exponent clip never act after the first microseconds; (3) 0.04 s into the return the full model's n(x) is
    strongly skewed, and the Gaussian with its own Q0..Q2 misstates the detachment flux Phi1 by > 40 %.
    """
    runs, (tb, lb, _) = stretch_runs
    p = R.params(BP)
    k2s = ((p["k11"], p["k12"]), (p["k21"], -p["k22"]))
    xq = np.linspace(-8.0, 8.0, 160001)
    for q0, mu, var in ((0.63, 0.02, 0.026), (0.6, 0.75, 0.31), (0.62, -0.03, 0.07)):
        nq = q0 * np.exp(-0.5 * (xq - mu) ** 2 / var) / np.sqrt(2 * np.pi * var)
        for k1, k2 in k2s:
            quad = [np.trapezoid(xq ** j * k1 * np.exp(-k2 * xq) * nq, xq) for j in range(3)]
            assert np.allclose(B.branch_loss(q0, mu, var, k1, k2), quad, rtol=1e-9, atol=1e-12)
    dm = runs["biophysical-dm"].trajectory
    late = dm[dm.t > 1e-5]
    mu = late.Q1 / late.Q0
    var = late.Q2 / late.Q0 - mu ** 2
    assert late.Q0.min() > 1e-8 and var.min() > 1e-8
    assert max((0.5 * var * k2 * k2 - mu * k2).max() for _, k2 in k2s) < 0.02 * B.EXP_CLIP
    t_star = tb[3] + 0.04                   # 0.04 s into the return at -v
    k = np.searchsorted(tb, t_star)
    run = run_path("biophysical", FC, BP, np.append(tb[:k], t_star), np.append(lb[:k], np.interp(t_star, tb, lb)))
    n, dx = run.info["n_final"], run.info["dx"]
    x = run.info["x_lo"] + np.arange(n.size) * dx + (run.trajectory.L.iloc[-1] - lb[0] * p["gamma"])
    q = [np.sum(x ** j * n) * dx for j in range(3)]
    mu, var = q[1] / q[0], q[2] / q[0] - (q[1] / q[0]) ** 2
    skew = np.sum((x - mu) ** 3 * n) * dx / q[0] / var ** 1.5
    gx = p["k11"] * np.exp(-p["k12"] * x) + p["k21"] * np.exp(p["k22"] * x)
    phi1 = np.sum(x * gx * n) * dx
    phi1_gauss = sum(B.branch_loss(q[0], mu, var, k1, k2)[1] for k1, k2 in k2s)
    assert skew > 1.0
    assert abs(phi1_gauss - phi1) > 0.4 * abs(phi1)


@pytest.mark.parametrize("ce", ["biophysical-dm", "biophysical"])
@pytest.mark.parametrize("protocol", ["isometric", "fv", "fpca", "stretch"])
def test_invariants_in_every_protocol(ce, protocol):
    """0 <= Q0 <= N_on and 0 <= DRX <= 1 at every row, in each protocol (short holds)."""
    fc = load_fibre_config(overrides={"protocol.tiso": 0.5, "protocol.thold": 0.5,
                                      "protocol.lengths": [-0.3, 0.0, 0.3], "protocol.velocities": [-1.0, 1.0],
                                      "protocol.pcas": [4.5, 6.0, 9.0]})
    _, tr, status = run_protocol(protocol, ce, fc, BP)
    assert status == "ok"
    assert (tr.Q0 >= -1e-12).all() and (tr.Q0 <= tr.Non + 1e-9).all()
    assert (tr.DRX >= 0).all() and (tr.DRX <= 1).all()


def test_conserving_thick_filament_against_reference():
    """The myosin-conserving variant: kernel vs scipy over a 1 s hold and a stretch, 1e-4 F0; DRX + Q0 <= 1."""
    fc = load_fibre_config(overrides={"biophysical.thick": "conserving"})
    tb, lb = [0.0, 1.0, 1.05], [0.0, 0.0, 0.02]
    tr = run_path("biophysical-dm", fc, BP, tb, lb).trajectory
    p = R.params(BP)
    from scipy.integrate import solve_ivp
    y = np.array([0, 0, 0, 0, 1 / 11, 0.0])
    ref = []
    for a, b_, la, lz in zip(tb[:-1], tb[1:], lb[:-1], lb[1:]):
        v = (lz - la) / (b_ - a) * p["gamma"]
        sol = solve_ivp(lambda t, yy, v=v: R.dm_rhs(p, yy, v, CA45, conserving=True), (a, b_), y, method="Radau",
                        rtol=1e-10, atol=1e-12)
        y = sol.y[:, -1]
        ref.append(R.force(p, y[2] + y[1], lz * p["gamma"]))
    assert abs(ref[-1] - tr.force.iloc[-1]) < 1e-4
    assert (tr.DRX + tr.Q0 <= 1 + 1e-9).all()
    plain = run_path("biophysical-dm", FC, BP, tb, lb).trajectory
    assert abs(plain.force.iloc[-1] - tr.force.iloc[-1]) > 1e-3    # the variant changes the result


def test_params_file_errors(tmp_path):
    """Unknown names, non-numbers, missing names and malformed TOML give one-line errors naming them."""
    good = B.TUTORIAL.read_text()
    cases = {"unknown": good.replace("kcoop = 19.43", "kcoop = 19.43\nkoop = 1.0"),
             "number": good.replace("f = 88.91", 'f = "fast"'),
             "missing": good.replace("kon = 34.70", ""),
             "toml": good + "\n[[[", }
    for name, text in cases.items():
        path = tmp_path / f"{name}.toml"
        path.write_text(text)
        with pytest.raises(ConfigError) as exc:
            B.load_params(path)
        msg = str(exc.value)
        assert "\n" not in msg and str(path) in msg
        assert {"unknown": "koop", "number": "parameters.f", "missing": "kon", "toml": "TOML"}[name] in msg
    assert np.array_equal(B.load_params(B.TUTORIAL), BP)


@pytest.mark.slow
def test_full_agrees_with_radau_on_the_same_bins():
    """Full model vs Radau with the analytic Jacobian on the same bins (dx 0.04 h): the whole default stretch
    protocol (10 s holds), 1e-3 F0 (measured 1.2e-4, at the onset from rest; docs/model.md §13.10)."""
    fc = load_fibre_config(overrides={"biophysical.dx": 0.04, "biophysical.dt": 2e-5})
    tb, lb, _ = stretch_path(fc.protocol)
    assert tb[1] == 10.0 and abs(tb[-1] - tb[-2] - 10.0) < 1e-9   # the protocol, holds not shortened
    run = run_path("biophysical", fc, BP, tb, lb)
    tr = run.trajectory
    x0 = np.arange(-2.0, 14.0, 0.04)
    ts, fs, _ = R.run_full(BP, tb, lb, CA45, x0, t_eval=tr.t.to_numpy())
    err = np.abs(np.interp(tr.t.to_numpy(), ts, fs) - tr.force.to_numpy()).max()
    assert err < 1e-3


def test_full_model_converges_in_dt():
    """The split step converges toward its small-step limit (1.25e-5 s): the error falls as dt is refined.

    Not monotone between 2e-4 and 5e-5 s (the explosive thin-filament onset from rest; docs/model.md §13.10).
    """
    def force(dt):
        fc = load_fibre_config(overrides={"protocol.tiso": 0.3, "protocol.thold": 0.1, "biophysical.dx": 0.04,
                                          "biophysical.record_dt": dt})
        tb, lb, _ = stretch_path(fc.protocol)
        tq = np.linspace(0.0, tb[-1], 3001)
        tr = run_path("biophysical", fc, BP, tb, lb, dt=dt, dt_hold=dt).trajectory
        return np.interp(tq, tr.t.to_numpy(), tr.force.to_numpy())
    ref = force(1.25e-5)
    errs = [np.abs(force(dt) - ref).max() for dt in (8e-4, 4e-4, 2e-4, 2.5e-5)]
    assert errs[0] > errs[1] > errs[2] > errs[3] and errs[0] / errs[2] > 10
    assert errs[3] < 1e-4


def test_hold_step_changes_nothing_at_steady_state():
    """dt_hold (1e-3 s after 0.5 s of a hold) against dt throughout: srs and peak force agree to 1e-8."""
    fc = load_fibre_config(overrides={"protocol.tiso": 1.5, "protocol.thold": 1.0})
    a = run_protocol("stretch", "biophysical", fc, BP)[0]
    fine = load_fibre_config(overrides={"protocol.tiso": 1.5, "protocol.thold": 1.0, "biophysical.dt_hold": 1e-4})
    b = run_protocol("stretch", "biophysical", fine, BP)[0]
    for key in ("srs", "srs_repeat", "peak_force", "isometric_force"):
        assert abs(a[key] - b[key]) < 1e-8 * max(1.0, abs(b[key]))


def test_thin_step_rule_when_ntot_falls_below_q0():
    """N_tot < Q0 (overlap falling under bound sites): bound sites stay on, N_on = Q0 (docs/model.md §13.3)."""
    p = R.params(BP)
    for non0 in (0.5, 0.62, 0.7):
        assert B.thin_step(non0, 0.6, 0.4, CA45, p["kon"], p["koff"], p["kcoop"], 1e-3) == 0.6


def test_thick_step_is_exact_for_frozen_force():
    """The DRX update equals the ODE solution for constant F_XB, N_tot (both variants)."""
    from scipy.integrate import solve_ivp
    p = R.params(BP)
    for conserving, q0, dq0 in ((False, 0.0, 0.0), (True, 0.4, 2.0)):
        sol = solve_ivp(lambda t, d: [R.thick(p, d[0], 0.6, 0.97, q0, dq0, conserving)], (0, 0.01), [0.1],
                        rtol=1e-12, atol=1e-14)
        exact = B.thick_step(0.1, q0, dq0, 0.6, 0.97, p["J1"], p["J2"], p["JF"], conserving, 0.01)
        assert abs(exact - sol.y[0, -1]) < 1e-10
