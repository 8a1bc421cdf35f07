"""Convergence of jumpopt's Heun integrator (both switch modes) to the independent SciPy reference.

Errors in take-off time and height against tests/reference_model.py (DOP853, rtol = atol = 1e-12) at
dt = 1e-4, 1e-5, 1e-6 s. Observed orders p = log10(e(h) / e(h/10)) are printed (pytest -s) and attached
with record_property. Asserted: monotone decrease; stage mode's take-off error is the h/2 switch delay
(first order, docs/model.md §8); breakpoint mode converges faster than first order (e(1e-6) < e(1e-5)/20).
A specific breakpoint order is not asserted: the non-smooth terms (SEE slack, PEE, heel, F-v branches)
lower it for some patterns (measured 1.4-2.6 on these patterns).
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from jumpopt.config import load_config, with_overrides

from conftest import PHI0_KEPT
from reference_model import cached_reference, jumpopt_run

PATTERNS = {
    "P1": (0.0556, 0.05, 0.0, 0.0285, 0.0, 0.0184),
    "P2": (0.0577, 0.0547, 0.0150, 0.0271, 0.0066, 0.0),
    "P3": (0.1577, 0.1547, 0.1150, 0.1271, 0.1066, 0.1),
    "P4": (0.12, 0.10, 0.02, 0.06, 0.0, 0.03),
    "P5": (0.15, 0.15, 0.0, 0.05, 0.0, 0.02),
}
DECADES = (1e-4, 1e-5, 1e-6)
FINE = (1e-4, 5e-5, 2e-5, 1e-5, 5e-6, 2e-6, 1e-6)     # every switch time (multiple of 1e-4) is on each grid


@pytest.fixture(scope="module")
def cfg():
    return with_overrides(load_config(Path(__file__).resolve().parents[1] / "configs/hill.toml"), PHI0_KEPT)  # phi0 kept


def errors(cfg, name, mode, dts):
    """|take-off time error| (s) and |height error| (m) of Heun in `mode` at each dt."""
    r = cached_reference(cfg, PATTERNS[name])
    assert r["status"] == "ok"
    et, eh = [], []
    for dt in dts:
        a = jumpopt_run(cfg, PATTERNS[name], {"integrator.method": "heun", "integrator.dt": dt,
                                              "integrator.switch_mode": mode})
        assert str(a.status) == "ok"
        et.append(abs(a.takeoff_time - r["takeoff_time"]))
        eh.append(abs(a.height - r["height"]))
    return np.array(et), np.array(eh)


def orders(e, dts):
    """Observed orders between consecutive step sizes."""
    dts = np.asarray(dts)
    return np.log(e[:-1] / e[1:]) / np.log(dts[:-1] / dts[1:])


def report(name, mode, dts, et, eh, record_property=None):
    pt, ph = orders(et, dts), orders(eh, dts)
    lines = [f"\n{name} heun-{mode}:"]
    lines.append("   dt     " + " ".join(f"{d:9.0e}" for d in dts))
    lines.append("   |dt_to|" + " ".join(f"{e:9.2e}" for e in et) + "   orders " + " ".join(f"{p:5.2f}" for p in pt))
    lines.append("   |dh|   " + " ".join(f"{e:9.2e}" for e in eh) + "   orders " + " ".join(f"{p:5.2f}" for p in ph))
    print("\n".join(lines))
    if record_property is not None:
        record_property(f"{name}_{mode}_takeoff_errors", [float(e) for e in et])
        record_property(f"{name}_{mode}_height_errors", [float(e) for e in eh])
        record_property(f"{name}_{mode}_takeoff_orders", [round(float(p), 3) for p in pt])
        record_property(f"{name}_{mode}_height_orders", [round(float(p), 3) for p in ph])


def check(mode, dts, et, eh):
    decade = [i for i, d in enumerate(dts) if any(math.isclose(d, x) for x in DECADES)]
    et_d, eh_d = et[decade], eh[decade]
    assert np.all(np.diff(et_d) < 0), f"take-off error not decreasing: {et_d}"
    assert np.all(np.diff(eh_d) < 0), f"height error not decreasing: {eh_d}"
    if mode == "stage":
        # every switch is smeared over one step -> delayed by h/2 -> take-off error ~ h/2 (first order)
        ratio = et_d / (np.array(DECADES) / 2)
        assert np.all((0.9 < ratio) & (ratio < 1.1)), f"stage take-off error / (h/2) = {ratio}"
    else:
        assert et_d[0] < 1e-6 and eh_d[0] < 1e-5                 # already small at 1e-4 (measured <= 1.2e-7 s, 3.1e-6 m)
        assert et_d[2] < et_d[1] / 20 and eh_d[2] < eh_d[1] / 20  # faster than first order


@pytest.mark.parametrize("mode", ["breakpoint", "stage"])
@pytest.mark.parametrize("name", ["P1", "P4"])
def test_heun_converges(cfg, name, mode, record_property):
    """P1 (smooth, PEE and heel idle) and P4 (heel spring and PEE engaged)."""
    et, eh = errors(cfg, name, mode, DECADES)
    report(name, mode, DECADES, et, eh, record_property)
    check(mode, DECADES, et, eh)


def test_breakpoint_beats_stage(cfg):
    """At the paper's h = 1e-5 the breakpoint mode removes the O(h) switch-timing error."""
    for name in ("P1", "P4"):
        et_b, _ = errors(cfg, name, "breakpoint", (1e-5,))
        et_s, _ = errors(cfg, name, "stage", (1e-5,))
        assert et_b[0] < et_s[0] / 100


@pytest.mark.slow
@pytest.mark.parametrize("mode", ["breakpoint", "stage"])
@pytest.mark.parametrize("name", list(PATTERNS))
def test_heun_converges_fine_grid(cfg, name, mode, record_property):
    """All five patterns over seven step sizes (orders printed; monotone asserted on the decades)."""
    et, eh = errors(cfg, name, mode, FINE)
    report(name, mode, FINE, et, eh, record_property)
    check(mode, FINE, et, eh)
