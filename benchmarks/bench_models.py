"""Benchmark one squat jump (pattern P1) for every fast CE model in one run: ms per jump and the ratio to Hill.

Each shipped config as it is (configs/hill.toml, huxley-fast, huxley-dm, biophysical-dm, the same with
biophysical.thin = "quasi-steady", biophysical), the same start for all (`--set`-style overrides with --static:
initial_state.com_over_toe = true); medians over
repeated simulations without trajectory recording after a warm-up (compile time apart).

    python benchmarks/bench_models.py [--repeats N] [--json] [--static]
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
MODELS = ("hill", "huxley-fast", "huxley-dm", "biophysical-dm", "biophysical-dm:quasi-steady", "biophysical")


def median_seconds(sim, repeats: int):
    """Median wall time of sim.run(record=False) after a warm-up, and the last result."""
    res = sim.run(record=False)
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        res = sim.run(record=False)
        times.append(time.perf_counter() - t0)
    return float(np.median(times)), res


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=9)
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--static", action="store_true", help="initial_state.com_over_toe = true for every model")
    args = ap.parse_args()
    from jumpopt.config import load_config, with_overrides
    from jumpopt.simulate import Simulator
    rows = []
    for name in MODELS:
        cfg = load_config(ROOT / "configs" / f"{name.split(':')[0]}.toml")
        if name.endswith(":quasi-steady"):
            cfg = with_overrides(cfg, {"biophysical.thin": "quasi-steady"})
        if args.static:
            cfg = with_overrides(cfg, {"initial_state.com_over_toe": True})
        sim = Simulator(cfg)
        reps = args.repeats if name != "biophysical" else max(3, args.repeats // 3)
        t, res = median_seconds(sim, reps)
        rows.append({"model": name, "ms": 1e3 * t, "steps": res.n_steps, "height": res.height,
                     "status": str(res.status)})
    t_hill = rows[0]["ms"]
    for r in rows:
        r["x_hill"] = r["ms"] / t_hill
    report = {"machine": f"{platform.machine()} {os.cpu_count()} cores, Python {platform.python_version()}",
              "models": rows}
    if args.json:
        print(json.dumps(report, indent=2))
    else:
        print(report["machine"])
        for r in rows:
            print(f"{r['model']:28s} {r['ms']:9.2f} ms  {r['x_hill']:8.1f} x Hill  {r['steps']:6d} steps  "
                  f"{r['height']:.6f} m ({r['status']})")


if __name__ == "__main__":
    main()
