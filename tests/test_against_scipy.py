"""jumpopt's integrators against an independent NumPy/SciPy implementation (tests/reference_model.py).

The reference integrates the docs/model.md equations with solve_ivp (DOP853, rtol = atol = 1e-12, split at the
switch times, terminal take-off and lcerel-guard events). Patterns (s, order sol gas vas rec glu ham):

- P1: the Hatze-variant Nelder-Mead optimum of docs/model.md §6 (the config default); PEE and heel idle.
- P2: a near-optimum of the 2019 Hill model (Nelder-Mead on jumpopt from P1: 1.5156 m); PEE and heel idle.
- P3: P2 delayed by about 0.1 s (the body drifts from the toe residual while waiting, docs/model.md §7).
- P4: a late plantar-flexor pattern: the feet rotate heel-down, the heel spring and the sol/gas PEE engage.
- P5: early vasti with late sol/gas (docs/model.md §2, §4 hint): heel spring ~600 N m, soleus PEE ~1.8 kN.
- G: the jumper_2017 "closely replicating van Soest 1993" onsets: the soleus CE shortens to the 0.3 guard
  before take-off (status lcerel_out at 0.29605 s).

Measured (this machine): adaptive at the default rtol = atol = 1e-8 within 9.3e-9 s / 2.1e-7 m (1e-9: 3.4e-9 s / 1.4e-8 m),
Heun breakpoint 1e-6 within 2e-11 s / 3.2e-10 m, stage-breakpoint take-off gap 0.990-1.001 x h/2.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from jumpopt.config import load_config, with_overrides

from conftest import PHI0_KEPT
from reference_model import (
    MUSCLES,
    build_model,
    cached_reference,
    evaluate,
    initial_state,
    jumpopt_run,
    reference_jump,
    trajectory,
)

CONFIG_PATH = "configs/hill.toml"

PATTERNS = {
    "P1": (0.0556, 0.05, 0.0, 0.0285, 0.0, 0.0184),
    "P2": (0.0577, 0.0547, 0.0150, 0.0271, 0.0066, 0.0),
    "P3": (0.1577, 0.1547, 0.1150, 0.1271, 0.1066, 0.1),
    "P4": (0.12, 0.10, 0.02, 0.06, 0.0, 0.03),
    "P5": (0.15, 0.15, 0.0, 0.05, 0.0, 0.02),
}
GUARD = (0.1109, 0.1082, 0.0980, 0.1008, 0.0953, 0.0879)
IDLE = ("P1", "P2", "P3")          # good jumps: PEE and heel contact idle
ENGAGED = ("P4", "P5")             # PEE and heel contact engaged

ADAPTIVE = {}                      # the config's default tolerances (rtol = atol = 1e-8)
HEUN_BP_1E6 = {"integrator.method": "heun", "integrator.dt": 1e-6, "integrator.switch_mode": "breakpoint"}

TOL_T_ADAPTIVE, TOL_H_ADAPTIVE = 2e-6, 1e-6
TOL_T_HEUN, TOL_H_HEUN = 5e-6, 1e-5


@pytest.fixture(scope="module")
def cfg():
    from pathlib import Path
    return with_overrides(load_config(Path(__file__).resolve().parents[1] / CONFIG_PATH), PHI0_KEPT)   # phi0-kept start (conftest)


def ref(cfg, name):
    return cached_reference(cfg, PATTERNS[name] if name in PATTERNS else GUARD)


# ------------------------------------------------------------------------------------------------
# the reference itself, against numbers of the spec (so a shared misreading would show up here)


def test_reference_initial_state_matches_spec(cfg):
    """docs/model.md §7: at t = 0 the CEs and gamma are at rest; the toe residual accelerates all
    four segments by about [4.44, -0.44, -1.58, -0.06] rad/s^2 and F_y = 799.5 N (< body weight 806.9 N)."""
    mdl = build_model(cfg)
    y0, stim0 = initial_state(cfg)
    e = evaluate(mdl, y0, stim0)
    np.testing.assert_allclose(e["phidd"], [4.44, -0.44, -1.58, -0.06], atol=0.006)
    assert abs(e["Fy"] - 799.5) < 0.05
    assert abs(mdl.M_total * mdl.g - 806.894) < 1e-3
    assert np.max(np.abs(e["vcerel"])) < 1e-10 and np.max(np.abs(e["ydot"][8:14])) < 1e-12
    np.testing.assert_allclose(e["fse"], [2059.013, 100, 3475.540, 100, 1849.922, 100], atol=5e-4)
    np.testing.assert_allclose(e["com"], [-0.00210, 0.77509], atol=5e-6)
    np.testing.assert_allclose(e["moments"][1:], [84.679, -146.231, 118.895], atol=0.05)


@pytest.mark.parametrize("fv", ["2019", "1993"])
def test_reference_force_velocity_properties(cfg, fv):
    """docs/model.md §4: v = 0 at x = f_L, eccentric slope = concentric slope / slopfac, tail tangent to the
    hyperbola at x* with slope vfact*sloplin; docs/model.md §4 (2019): v_max = brel/arel at every q and length."""
    mdl = build_model(with_overrides(cfg, {"model.force_velocity": fv}))
    from reference_model import force_length, fv_velocity
    for q, l in ((1.0, 1.0), (0.2, 0.8), (0.6, 1.25)):
        fl = force_length(mdl, np.array([l]))
        qa, la = np.array([q]), np.array([l])
        def v(x):
            return fv_velocity(mdl, np.array([x]) * q, qa, fl, la)[0]     # x = fcerel / q
        eps = 1e-7 * fl[0]
        assert abs(v(fl[0])) < 1e-12
        s_con = (v(fl[0]) - v(fl[0] - eps)) / eps
        s_ecc = (v(fl[0] + eps) - v(fl[0])) / eps
        assert s_con > 0 and abs(s_ecc / s_con - 1.0 / mdl.slopfac) < 1e-4
        vfact = 1.0 if fv == "2019" else min(1.0, q / 0.3)
        ap = mdl.arel * fl[0] if (fv == "2019" or l > 1) else mdl.arel
        p2 = -mdl.fasympt * fl[0]
        p1 = -vfact * mdl.brel * (fl[0] + p2) ** 2 / (mdl.slopfac * (fl[0] + ap))
        xs = -math.sqrt(-p1 / (vfact * mdl.sloplin)) - p2
        assert abs(v(xs + 1e-9) - v(xs - 1e-9)) < 1e-5                         # continuous at x*
        assert abs((v(xs + 2e-6) - v(xs + 1e-6)) / 1e-6 - vfact * mdl.sloplin) < 1e-3 * mdl.sloplin
        if fv == "2019":
            assert abs(v(0.0) + mdl.brel / mdl.arel) < 1e-12                    # v_max = brel/arel


def test_reference_dop853_vs_radau(cfg):
    """The reference is converged: DOP853 (1e-12) and Radau (1e-10) agree to ~1e-11 on P1."""
    a = ref(cfg, "P1")
    b = reference_jump(cfg, PATTERNS["P1"], method="Radau", rtol=1e-10, atol=1e-10)
    assert a["method"] == "DOP853" and a["status"] == b["status"] == "ok"
    assert abs(a["takeoff_time"] - b["takeoff_time"]) < 1e-9
    assert abs(a["height"] - b["height"]) < 1e-9


# ------------------------------------------------------------------------------------------------
# patterns: take-off, and which model terms they exercise


@pytest.mark.parametrize("name", list(PATTERNS))
def test_pattern_takes_off(cfg, name):
    r = ref(cfg, name)
    a = jumpopt_run(cfg, PATTERNS[name], ADAPTIVE)
    assert r["status"] == "ok" and str(a.status) == "ok"
    assert 0.25 < r["takeoff_time"] < 0.45 and 1.3 < r["height"] < 1.52


def _engagement(cfg, name):
    """Peak PEE force (N) and most negative heel moment (N m) over [0, take-off] in the reference
    (fine grid) and in jumpopt's recorded trajectory (adaptive, 1 ms)."""
    r = ref(cfg, name)
    t = np.linspace(0.0, r["t_stop"], 3001)
    R = trajectory(r, t)
    tj = jumpopt_run(cfg, PATTERNS[name], ADAPTIVE, record=True).trajectory
    fpe_jo = tj[[f"fpe_{m}" for m in MUSCLES]].to_numpy()
    return (R["fpe"].max(axis=0), R["moments"][:, 0].min(), fpe_jo.max(axis=0), tj["moment_heel"].min())


@pytest.mark.parametrize("name", ENGAGED)
def test_pee_and_heel_engaged(cfg, name):
    """P4/P5 rotate the feet heel-down: heel spring and sol/gas PEE both carry large loads, in both codes."""
    fpe_ref, heel_ref, fpe_jo, heel_jo = _engagement(cfg, name)
    print(f"\n{name}: peak F_PEE ref {np.round(fpe_ref, 1)} jumpopt {np.round(fpe_jo, 1)} N; "
          f"min heel moment ref {heel_ref:.1f} jumpopt {heel_jo:.1f} N m")
    assert fpe_ref[0] > 1000.0 and fpe_jo[0] > 1000.0          # soleus PEE, kN
    assert fpe_ref[1] > 200.0 and fpe_jo[1] > 200.0            # gastrocnemius PEE
    assert heel_ref < -400.0 and heel_jo < -400.0              # heel spring, hundreds of N m
    # the peaks agree (jumpopt samples at 1 ms, so its peaks are at most the reference's)
    assert np.all(fpe_jo <= fpe_ref + 0.1) and np.all(fpe_jo >= 0.9 * fpe_ref - 0.1)
    assert heel_ref - 0.1 <= heel_jo <= 0.9 * heel_ref


@pytest.mark.parametrize("name", IDLE)
def test_pee_and_heel_idle_in_good_jumps(cfg, name):
    """docs/model.md §4, §2: PEE and heel contact are inactive in good jumps."""
    fpe_ref, heel_ref, fpe_jo, heel_jo = _engagement(cfg, name)
    assert np.all(fpe_ref == 0.0) and np.all(fpe_jo == 0.0)
    assert heel_ref == 0.0 and heel_jo == 0.0


# ------------------------------------------------------------------------------------------------
# take-off time and height


@pytest.mark.parametrize("name", list(PATTERNS))
def test_adaptive_matches_reference(cfg, name):
    r = ref(cfg, name)
    a = jumpopt_run(cfg, PATTERNS[name], ADAPTIVE)
    dt, dh = a.takeoff_time - r["takeoff_time"], a.height - r["height"]
    print(f"\n{name} adaptive: t_ref = {r['takeoff_time']:.10f} h_ref = {r['height']:.10f}  "
          f"dt = {dt:.2e} s dh = {dh:.2e} m n_rhs = {a.n_rhs}")
    assert str(a.status) == r["status"] == "ok"
    assert abs(dt) < TOL_T_ADAPTIVE
    assert abs(dh) < TOL_H_ADAPTIVE


@pytest.mark.parametrize("name", list(PATTERNS))
def test_heun_breakpoint_matches_reference(cfg, name):
    r = ref(cfg, name)
    a = jumpopt_run(cfg, PATTERNS[name], HEUN_BP_1E6)
    dt, dh = a.takeoff_time - r["takeoff_time"], a.height - r["height"]
    print(f"\n{name} heun-breakpoint 1e-6: dt = {dt:.2e} s dh = {dh:.2e} m")
    assert str(a.status) == "ok"
    assert abs(dt) < TOL_T_HEUN
    assert abs(dh) < TOL_H_HEUN


@pytest.mark.parametrize("name", list(PATTERNS))
def test_ce_work_matches_reference(cfg, name):
    """CE work per muscle to take-off (docs/model.md §9), J: the reference's work states."""
    r = ref(cfg, name)
    a = jumpopt_run(cfg, PATTERNS[name], ADAPTIVE)
    w_ref = r["y"][20:26]
    print(f"\n{name} CE work ref {np.round(w_ref, 3)} J, max |dW| = {np.max(np.abs(np.array(a.ce_work) - w_ref)):.1e}")
    assert w_ref[2] > 100.0                       # the vasti do most of the work (J)
    np.testing.assert_allclose(a.ce_work, w_ref, rtol=1e-6, atol=1e-3)


def test_guard_pattern(cfg):
    """G ends on the lcerel guard (soleus at 0.3) in both codes, at the same time and COM height."""
    r = cached_reference(cfg, GUARD)
    assert r["status"] == "lcerel_out"
    lce = r["y"][14:20]
    assert np.argmin(lce) == 0 and abs(lce[0] - cfg.integrator.lcerel_min) < 1e-9
    for label, ov in (("adaptive", ADAPTIVE), ("heun-breakpoint 1e-6", HEUN_BP_1E6)):
        a = jumpopt_run(cfg, GUARD, ov, record=True)
        dt = a.t_stop - r["t_stop"]
        print(f"\nguard {label}: t_stop ref {r['t_stop']:.8f} dt = {dt:.2e} s, y_com dh = {a.height - r['height']:.2e} m")
        assert str(a.status) == "lcerel_out"
        assert abs(dt) < 1e-4
        assert abs(a.height - r["height"]) < 1e-4          # the stop fitness is y_com at the stop
        last = a.trajectory[[f"lcerel_{m}" for m in MUSCLES]].to_numpy()[-1]
        assert np.argmin(last) == 0 and last[0] <= cfg.integrator.lcerel_min + 1e-4


# ------------------------------------------------------------------------------------------------
# trajectories


@pytest.mark.parametrize("name", list(PATTERNS))
def test_adaptive_trajectory_matches_reference(cfg, name):
    """Recorded rows against the reference's dense solution at the same times: angles within 1e-6 rad;
    the force, moment and GRF columns within fractions of a newton (a dropped term would be ~kN)."""
    r = ref(cfg, name)
    tj = jumpopt_run(cfg, PATTERNS[name], ADAPTIVE, record=True).trajectory
    tj = tj[tj["t"] <= r["t_stop"]]
    assert len(tj) > 200
    R = trajectory(r, tj["t"].to_numpy())
    err = {
        "phi": np.abs(tj[[f"phi{k}" for k in range(1, 5)]].to_numpy() - R["y"][0:4].T).max(),
        "phid": np.abs(tj[[f"phid{k}" for k in range(1, 5)]].to_numpy() - R["y"][4:8].T).max(),
        "lcerel": np.abs(tj[[f"lcerel_{m}" for m in MUSCLES]].to_numpy() - R["y"][14:20].T).max(),
        "fse": np.abs(tj[[f"fse_{m}" for m in MUSCLES]].to_numpy() - R["fse"]).max(),
        "fpe": np.abs(tj[[f"fpe_{m}" for m in MUSCLES]].to_numpy() - R["fpe"]).max(),
        "moment_heel": np.abs(tj["moment_heel"].to_numpy() - R["moments"][:, 0]).max(),
        "moments": np.abs(tj[["moment_ank", "moment_kne", "moment_hip"]].to_numpy() - R["moments"][:, 1:]).max(),
        "grf_y": np.abs(tj["grf_y"].to_numpy() - R["Fy"]).max(),
        "com_y": np.abs(tj["com_y"].to_numpy() - R["com"][:, 1]).max(),
    }
    print(f"\n{name} trajectory max errors: " + ", ".join(f"{k} {v:.1e}" for k, v in err.items()))
    assert err["phi"] < 1e-6
    assert err["phid"] < 1e-4
    assert err["lcerel"] < 1e-6
    assert err["fse"] < 0.05 and err["fpe"] < 0.05
    assert err["moment_heel"] < 0.01 and err["moments"] < 0.01
    assert err["grf_y"] < 0.05 and err["com_y"] < 1e-7


# ------------------------------------------------------------------------------------------------
# switch modes of Heun: stage mode delays every switch by about h/2


@pytest.mark.parametrize("name", list(PATTERNS))
def test_stage_minus_breakpoint_is_half_a_step(cfg, name):
    """Switch times on the grid: stage mode sees STIM = stim0 at t = T and 1 at T + h, so each switch is
    smeared over one step, i.e. delayed by h/2; take-off is delayed by ~h/2 (measured 0.990-1.001 h/2),
    and the gap halves with h (measured ratio 0.4998-0.5001)."""
    T = PATTERNS[name]
    assert all(abs(t / 1e-5 - round(t / 1e-5)) < 1e-9 for t in T)       # on the 1e-5 (and 5e-6) grid
    gaps = {}
    for dt in (1e-5, 5e-6):
        s = jumpopt_run(cfg, T, {"integrator.method": "heun", "integrator.dt": dt, "integrator.switch_mode": "stage"})
        b = jumpopt_run(cfg, T, {"integrator.method": "heun", "integrator.dt": dt, "integrator.switch_mode": "breakpoint"})
        assert str(s.status) == str(b.status) == "ok"
        gaps[dt] = s.takeoff_time - b.takeoff_time
    ratio = gaps[5e-6] / gaps[1e-5]
    print(f"\n{name}: stage-breakpoint gap {gaps[1e-5]:.4e} s at 1e-5 ({gaps[1e-5] / 5e-6:.3f} h/2), "
          f"{gaps[5e-6]:.4e} s at 5e-6 ({gaps[5e-6] / 2.5e-6:.3f} h/2), ratio {ratio:.4f}")
    assert 0.9 < gaps[1e-5] / 5e-6 < 1.1
    assert 0.9 < gaps[5e-6] / 2.5e-6 < 1.1
    assert abs(ratio - 0.5) < 0.05


# ------------------------------------------------------------------------------------------------
# adaptive tolerance sweep (the loosest rtol = atol that keeps 1e-6 m / 2e-6 s on all five patterns)

SWEEP = (1e-6, 1e-7, 1e-8, 1e-9, 1e-10)


def test_adaptive_tolerance_sweep(cfg, record_property):
    rows, passing = [], []
    worst = {}
    for tol in SWEEP:
        ov = {"integrator.rtol": tol, "integrator.atol": tol}
        dts, dhs, nrhs = [], [], []
        for name, T in PATTERNS.items():
            r = ref(cfg, name)
            a = jumpopt_run(cfg, T, ov)
            assert str(a.status) == "ok"
            dts.append(abs(a.takeoff_time - r["takeoff_time"]))
            dhs.append(abs(a.height - r["height"]))
            nrhs.append(a.n_rhs)
        ok = max(dts) < TOL_T_ADAPTIVE and max(dhs) < TOL_H_ADAPTIVE
        worst[tol] = (max(dts), max(dhs))
        if ok:
            passing.append(tol)
        rows.append(f"  tol {tol:.0e}: max|dt| {max(dts):.1e} s max|dh| {max(dhs):.1e} m "
                    f"n_rhs {nrhs} {'pass' if ok else 'FAIL'}")
    loosest = max(passing) if passing else None
    print("\nadaptive tolerance sweep (P1..P5):\n" + "\n".join(rows) + f"\n  loosest passing: {loosest}")
    record_property("loosest_passing_adaptive_tol", loosest)
    assert 1e-9 in passing and 1e-10 in passing            # the default and tighter
    assert worst[1e-10][1] < worst[1e-6][1] / 100          # errors follow the tolerance
    assert worst[1e-10][0] < worst[1e-6][0] / 100


# ------------------------------------------------------------------------------------------------
# model variants behind the config flags (the reference follows the same flags)

VARIANTS = {
    "1993-lineage": ({"model.activation": "hatze", "model.force_length": "parabolic",
                      "model.force_velocity": "1993"}, ("P1", "P4")),
    "set-B-1993": ({"model.parameter_set": "B", "model.activation": "hatze", "model.force_length": "parabolic",
                    "model.force_velocity": "1993"}, ("P1",)),
    "no-PEE": ({"model.pee": False}, ("P4",)),
    "heel-damping": ({"model.heel_damping": 50.0}, ("P5",)),
    "com-over-toe": ({"initial_state.com_over_toe": True}, ("P2",)),
}
VARIANT_CASES = [(v, p) for v, (_, ps) in VARIANTS.items() for p in ps]
VARIANT_STATUS = {("no-PEE", "P4"): "lcerel_out"}   # without the PEE the soleus runs to the guard


@pytest.mark.parametrize("variant,name", VARIANT_CASES, ids=[f"{v}-{p}" for v, p in VARIANT_CASES])
def test_variant_matches_reference(cfg, variant, name):
    vcfg = with_overrides(cfg, VARIANTS[variant][0])
    r = cached_reference(vcfg, PATTERNS[name])
    a = jumpopt_run(vcfg, PATTERNS[name], ADAPTIVE)
    dt, dh = a.takeoff_time - r["takeoff_time"], a.height - r["height"]
    print(f"\n{variant} {name}: {r['status']} t {r['takeoff_time']:.6f} h {r['height']:.6f}; dt {dt:.1e} dh {dh:.1e}")
    assert r["status"] == str(a.status) == VARIANT_STATUS.get((variant, name), "ok")
    assert abs(dt) < TOL_T_ADAPTIVE and abs(dh) < TOL_H_ADAPTIVE
    base = ref(cfg, name)
    assert abs(r["height"] - base["height"]) > 1e-4        # the flag changes the jump (so it is exercised)


# ------------------------------------------------------------------------------------------------
# slow: the reference's own robustness


@pytest.mark.slow
@pytest.mark.parametrize("name", list(PATTERNS) + ["G"])
def test_reference_dop853_vs_radau_all(cfg, name):
    a = ref(cfg, name)
    b = reference_jump(cfg, PATTERNS.get(name, GUARD), method="Radau", rtol=1e-10, atol=1e-10)
    assert a["status"] == b["status"]
    assert abs(a["takeoff_time"] - b["takeoff_time"]) < 1e-9
    assert abs(a["height"] - b["height"]) < 1e-9


@pytest.mark.slow
def test_stiff_heel_off_case(cfg):
    """Without heel contact P4 turns the feet far through the floor into the f_L floor (stiff, docs/model.md §4):
    DOP853 stalls, the reference falls back to Radau; jumpopt's adaptive integrator must stop with a
    status (step_cap) rather than hang, and Heun must stay finite."""
    vcfg = with_overrides(cfg, {"model.heel_contact": False})
    r = reference_jump(vcfg, PATTERNS["P4"], max_nfev=200_000)
    print(f"\nheel off P4: reference {r['method']} {r['status']} t {r['t_stop']:.6f} h {r['height']:.6f}")
    assert r["method"] == "Radau"
    a = jumpopt_run(vcfg, PATTERNS["P4"], ADAPTIVE)
    assert str(a.status) in ("step_cap", r["status"]) and math.isfinite(a.height)
