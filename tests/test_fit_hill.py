"""jumpopt fit-hill (docs/model.md §14.5): the tutorial set's F-L, steady F-v and F-pCa against independent scipy."""
import json
import math
import subprocess
import sys

import numpy as np
import pytest
from biophysical_reference import full_steady, params, run_dm, run_full, thin
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from jumpopt.biophysical_fit import fit_hill, hill_curves
from jumpopt.model import biophysical as B

CA = 10 ** 1.5


@pytest.fixture(scope="module")
def bp():
    return B.load_params()


@pytest.fixture(scope="module")
def curves(bp):
    return hill_curves(bp, lengths=(-0.3, 0.1, 0.4), velocities=(-1.0, -0.2, 0.5, 1.5), pcas=(4.5, 6.0, 6.1, 7.0))


def steady_reference(p, v):
    """Steady F_XB at N_tot = 1 and velocity v (L0/s): scipy Radau for the unit distribution, brentq for a."""
    u = v * 0.5 * p["s"] / p["h"]
    def beta(x):
        return p["f"] / (math.sqrt(2 * math.pi) * p["w"]) * math.exp(-0.5 * (x / p["w"]) ** 2)
    def g(x):
        return p["k11"] * math.exp(-p["k12"] * x) + p["k21"] * math.exp(p["k22"] * x)
    d = 1.0 if u > 0 else -1.0
    sol = solve_ivp(lambda s, y: [d * (beta(d * s) - g(d * s) * y[0]) / u, y[0], d * s * y[0]], (-1.5, 60.0),
                    [0.0, 0.0, 0.0], method="Radau", rtol=1e-11, atol=1e-14)
    m0, m1 = sol.y[1, -1], sol.y[2, -1]

    def parts(a):
        fxb = a * (m1 + p["ps"] * m0)
        k1 = p["J1"] * (1 + p["JF"] * max(fxb, 0.0))
        drx = k1 / (k1 + p["J2"])
        return fxb, a * m0, a / drx + a * m0
    a_max = brentq(lambda a: parts(a)[2] - 1.0, 1e-12, 10.0, xtol=1e-15)
    a = brentq(lambda a: thin(p, parts(a)[2], parts(a)[1], 1.0, CA), 1e-12, a_max, xtol=1e-15)
    return parts(a)[0]


def test_fl_and_fpca_against_the_root_found_steady_state(bp, curves):
    """F-L at pCa 4.5 and F-pCa at the reference length (3 s holds, full model) within 1e-3 F0 of the roots."""
    p = params(bp)
    gam = 0.5 * p["s"] / p["h"]
    for x, F in zip(curves["fl"]["x"], curves["fl"]["force"]):
        assert F == pytest.approx(full_steady(bp, CA, x * gam)["F"], abs=1e-3)
    for pca, F in zip(curves["fpca"]["x"], curves["fpca"]["force"]):
        if pca > 6.0:
            # pCa 6.1 is not steady after 3 s (the root is 0.1446; 0.1445 after 10 s), and the reference root finder
            # does not converge at low calcium: against a 3 s scipy run of the DM, which the full model matches to
            # ~1e-4 F0 in isometric holds (the full-model scipy run is the slow test below)
            _t, f, _ = run_dm(bp, np.array([0.0, 3.0]), np.array([0.0, 0.0]), 10 ** (6 - pca))
            assert F == pytest.approx(f[-1], abs=1e-3)
        else:
            assert F == pytest.approx(full_steady(bp, 10 ** (6 - pca))["F"], abs=1e-3)
    fp = curves["fpca"]["force_norm"]
    assert fp[0] == 1.0 and 0.8 < fp[1] and fp[2] < 0.2        # the steep fall between pCa 6.0 and 6.1


def test_steady_fv_against_scipy(bp, curves):
    """Steady F-v (F0 = Fscale F_XB at N_tot = 1) within 1e-3 F0 of the scipy reference."""
    p = params(bp)
    for v, F in zip(curves["fv"]["x"], curves["fv"]["force"]):
        assert F == pytest.approx(p["Fscale"] * steady_reference(p, v), abs=1e-3)


def test_fit_hill_forms(curves):
    """The fitted forms: F-v concentric curvature arel < 1, the F-pCa Hill coefficient far above B.9's 3.99."""
    h = fit_hill(dict(curves, fv={"x": [-2.0, -1.0, -0.5, -0.2, 0.0, 0.2, 0.5, 1.0, 2.0],
                                  "force_norm": list(np.asarray([0.1089, 0.2459, 0.4107, 0.6283, 1.0, 1.4218, 1.5434,
                                                                 1.5261, 1.3919]))}))
    assert h["fpca"]["n"] > 8.0 and 6.0 < h["fpca"]["pca50"] < 6.1
    assert 0.0 < h["fv"]["arel"] < 1.0


@pytest.mark.slow
def test_fpca_61_against_scipy_full(bp, curves):
    """pCa 6.1 after 3 s: the full model against scipy Radau on its bins (analytic Jacobian), 1e-3 F0 (~1 min)."""
    _t, f, _ = run_full(bp, np.array([0.0, 3.0]), np.array([0.0, 0.0]), 10 ** (6 - 6.1), np.arange(-2.0, 11.5, 0.04))
    assert curves["fpca"]["force"][2] == pytest.approx(f[-1], abs=1e-3)


@pytest.mark.slow
def test_cli_fit_hill_json(tmp_path):
    """jumpopt fit-hill --json --out: the issue's keys and the table."""
    out = subprocess.run([sys.executable, "-m", "jumpopt.cli", "fit-hill", "--json", "--out", str(tmp_path / "c.csv")],
                         capture_output=True, text=True, check=True)
    res = json.loads(out.stdout)
    assert set(res) == {"fl", "fv", "fpca", "hill"}
    assert len(res["fpca"]["x"]) == 18 and len(res["fl"]["x"]) == 11 and "force_norm" in res["fv"]
    assert (tmp_path / "c.csv").read_text().startswith("curve,x,force,force_norm")
