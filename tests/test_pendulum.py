"""The pendulum task: hold steady state, history dependence (Hill none, biophysical-dm JF), CLI (docs/model.md §15)."""
import json
import math

import numpy as np
import pandas as pd
import pytest
from scipy.optimize import brentq

from jumpopt.cli import main
from jumpopt.pendulum import geometry as G, load_pendulum_config, moments, muscle as U, release_state, run, simulate

TD = "configs/pendulum-td.toml"
CP = "configs/pendulum-cp.toml"


def call(capsys, *argv):
    """Run the CLI in-process: (exit code, stdout, stderr)."""
    try:
        code = main(list(argv))
    except SystemExit as exc:
        code = exc.code
    out = capsys.readouterr()
    return code, out.out, out.err


def hill_isometric_fse(lmt, a, row):
    """fse of the Hill muscle at rest: F_M = a FL(l~M) F~v(0), F~v(0) = e4 + e1 asinh(e3) (root in fse)."""
    _, lmo, lts, a0 = row
    e1, _, e3, e4 = U.FV_E
    fv0 = e4 + e1 * math.asinh(e3)

    def resid(fse):
        w = lmt - lts * (1 + fse / 35.0)
        lm = math.hypot(lmo * math.sin(a0), w)
        fpe = (math.exp(4 * (lm / lmo - 1) / 0.6) - math.exp(4 * (0.2 - 1) / 0.6)) / (math.exp(4.0) - 1)
        return fse * lm / w - fpe - a * U.force_length(lm / lmo) * fv0
    return brentq(resid, 0.0, 2.0, xtol=1e-14)


@pytest.mark.parametrize("ce", ["hill", "biophysical-dm"])
def test_hold_reaches_the_isometric_steady_state(ce):
    """After the 5 s hold at theta0 = 0, a = 0.02: fse = 0.4015, 0.0304, 0.0012, 0.0190, 0.0347 (both CEs); Hill
    to 1e-6 of the analytic rest state (F~v = 1.0021)."""
    pc = load_pendulum_config(TD)
    _, y, status = release_state(pc, ce, "regular")
    assert status == "ok"
    nst = 1 if ce == "hill" else 5
    fse = y[2::nst][:5]
    assert fse == pytest.approx([0.4015, 0.0304, 0.0012, 0.0190, 0.0347], abs=1.5e-4)
    if ce == "hill":
        leg = G.load_leg()
        gp, table = G.pack_geometry(leg), G.muscle_table(leg)
        for m in range(5):
            ref = hill_isometric_fse(G.muscle_path(gp, m, 0.0)[0], 0.02, table[m])
            assert fse[m] == pytest.approx(ref, abs=1e-6)


@pytest.mark.parametrize("config", [TD, CP])
def test_hill_has_no_history_dependence(config):
    """Hill: |delta FSE| < 0.1 deg for TD and CP (the pre-movement leaves no memory at release)."""
    report, _, status = run(load_pendulum_config(config), "hill", "both")
    assert status == "ok"
    assert abs(report["delta_fse_deg"]) < 0.1
    assert report["regular"]["fse_deg"] == pytest.approx(124.15 if config == TD else 67.37, abs=0.05)


def variance(rows):
    """(Q0, variance Q2/Q0 - (Q1/Q0)^2) per row and muscle of the DM kernel's rows."""
    Q = moments(rows)
    q0 = Q[..., 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        return q0, Q[..., 2] / q0 - (Q[..., 1] / q0) ** 2


@pytest.mark.parametrize("config,bound", [(TD, 1.5), (CP, 5.0)])
def test_biophysical_dm_pre_movement_increases_fse(config, bound):
    """biophysical-dm, JF set: delta FSE > 1.5 deg (TD) and > 5 deg (CP); the pre-movement lowers the first minimum.
    Over the whole protocol (hold, second phase, release; every accepted step) each muscle keeps a consistent moment
    state: Q0 > 0 and the closure's variance far above its 1e-8 floor (it starts at w^2 = 0.0278 h^2)."""
    pc = load_pendulum_config(config)
    fse = {}
    for condition in ("regular", "premovement"):
        phases = []
        r = simulate(pc, "biophysical-dm", condition, phases=phases)
        assert r.status == "ok"
        fse[condition] = r.report
        for rows in phases:
            q0, var = variance(rows)
            assert q0.min() > 0.0
            assert var.min() > 0.01, (condition, var.min(axis=0))
    assert fse["premovement"]["fse_deg"] - fse["regular"]["fse_deg"] > bound
    assert fse["premovement"]["first_min_deg"] < fse["regular"]["first_min_deg"] - 0.5 * bound


def test_dm_hold_from_zero_tendon_force_loses_the_variance():
    """The cause of the old defect (docs/model.md §15.8): a hold started at fse = 0 (`protocol.start = "fse0"`)
    puts bifemlh, whose passive force (0.50 Fmax at l~M 1.49) exceeds its tendon force, into F_M = max(fse/cos a -
    F_pe, 0) = 0, so the algebraic Q1 = -ps Q0 (mean strain -1 h) while new bridges attach at x = 0: Q2 < Q1^2/Q0
    and the variance sits on its floor; the equilibrium start keeps it at the isometric 0.0276."""
    over = {"protocol.second": 0.0}
    out = {}
    for start in ("fse0", "equilibrium"):
        pc = load_pendulum_config(TD, {**over, "protocol.start": start})
        phases = []
        release_state(pc, "biophysical-dm", "regular", phases=phases)
        q0, var = variance(phases[0])
        out[start] = var[-1]
    assert out["fse0"][0] < 0.0 and out["equilibrium"][0] == pytest.approx(0.0276, abs=2e-4)
    assert out["fse0"][1:] == pytest.approx(out["equilibrium"][1:], abs=1e-3)


def test_cli_json_keys_trajectory_and_plot(capsys, tmp_path):
    """--json keys for one and both conditions; --out columns; --plot writes a PNG."""
    out, png = tmp_path / "p.parquet", tmp_path / "p.png"
    code, stdout, err = call(capsys, "pendulum", TD, "--condition", "regular", "--json", "--out", str(out),
                             "--set", "protocol.hold=1", "--set", "protocol.second=0.5", "--set", "protocol.release=1")
    assert code == 0, err
    data = json.loads(stdout)
    assert set(data) == {"ce", "condition", "fse_deg", "first_min_deg", "first_min_time"}
    assert data["ce"] == "hill" and data["condition"] == "regular"
    traj = pd.read_parquet(out)
    names = [f"{p}_{m}" for p in ("fse", "lmt") for m in G.MUSCLES]
    assert list(traj.columns) == ["t", "knee_angle", "knee_velocity", "shank_angle"] + names + ["condition"]
    assert traj["t"].iloc[-1] == pytest.approx(1.0)
    assert np.allclose(traj["shank_angle"], (traj["knee_angle"] - 0.25) * 180 / np.pi)
    code, stdout, err = call(capsys, "pendulum", TD, "--json", "--plot", str(png), "--set", "protocol.hold=1",
                             "--set", "protocol.second=0.5", "--set", "protocol.release=1")
    assert code == 0, err
    data = json.loads(stdout)
    assert set(data) == {"ce", "regular", "premovement", "delta_fse_deg"}
    assert set(data["regular"]) == set(data["premovement"]) == {"fse_deg", "first_min_deg", "first_min_time"}
    assert data["delta_fse_deg"] == pytest.approx(data["premovement"]["fse_deg"] - data["regular"]["fse_deg"])
    assert png.read_bytes()[:4] == b"\x89PNG"


@pytest.mark.parametrize("argv,text", [
    (("--condition", "sideways"), "--condition: unknown condition 'sideways'"),
    (("--ce", "huxley"), "--ce: unknown CE model 'huxley'"),
    (("--set", "speed=3"), "speed: unknown key"),
    (("--set", "activation=2"), "activation: expected a number in (0, 1]"),
    (("--set", "protocol.amplitudes=[0.1]"), "protocol.amplitudes: expected 5 non-negative numbers"),
    (("--set", "protocol.start=zero"), "protocol.start"),
])
def test_bad_input_is_one_line_exit_2(capsys, argv, text):
    """An unknown condition, CE or config field: one line on stderr, exit code 2."""
    code, _, err = call(capsys, "pendulum", TD, *argv)
    assert code == 2
    assert text in err and len(err.strip().splitlines()) == 1


def test_missing_config_is_one_line_exit_2(capsys, tmp_path):
    """A missing config file names the file."""
    code, _, err = call(capsys, "pendulum", str(tmp_path / "none.toml"))
    assert code == 2 and "config file not found" in err


def test_conceptual_pendulum_pre_movement_lowers_the_first_minimum():
    """One-muscle conceptual pendulum (Part-1 fibre, pCa 6.8): the pre-movement lowers the first minimum by > 15 deg;
    hold -83.7, pre-movement -112.9 deg (the tutorial's images: about -83 and -113, read +-5); both settle near -63
    deg with F about 0.1 F0."""
    from jumpopt.pendulum import conceptual, first_minimum
    t0, a0, f0 = conceptual.run(False)
    t1, a1, f1 = conceptual.run(True)
    m0, m1 = first_minimum(t0, a0)[0], first_minimum(t1, a1)[0]
    assert m1 < m0 - 15.0
    assert m0 == pytest.approx(-83.0, abs=5.0) and m1 == pytest.approx(-113.0, abs=5.0)
    for a, f in ((a0, f0), (a1, f1)):
        assert a[-1] == pytest.approx(-63.0, abs=2.0) and f[-1] == pytest.approx(0.1, abs=0.01)
