"""Benchmark the CE models side by side on one jump (pattern P1): time per jump and ratios.

Hill (adaptive and Heun 1e-5), huxley (reference: bins on the full grid, Heun 1e-5), huxley-fast and
huxley-dm, each built once and timed over repeated runs after a warm-up (medians); ratios to Hill
adaptive and to the reference. Compile time (fresh process, empty Numba cache) is reported separately.

    python benchmarks/bench_crossbridge.py [--repeats N] [--skip-reference] [--json]
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
P1 = [0.0556, 0.05, 0.0, 0.0285, 0.0, 0.0184]
MODELS = [("hill adaptive", "hill.toml", {}), ("hill heun 1e-5", "hill.toml", {"integrator.method": "heun"}),
          ("huxley (reference)", "huxley.toml", {}), ("huxley-fast", "huxley-fast.toml", {}),
          ("huxley-dm", "huxley-dm.toml", {})]
COMPILE = """
import time; t0 = time.perf_counter()
from jumpopt.config import load_config, with_overrides
from jumpopt.simulate import Simulator
c = load_config(r"{cfg}")
Simulator(with_overrides(c, {{"integrator.t_after_last_switch": 0.02}})).run(record=False)
print(time.perf_counter() - t0)
"""


def compile_seconds(cfg: Path, cache: str) -> float:
    """Import + compile + one short run in a fresh process with an empty Numba cache."""
    env = dict(os.environ, NUMBA_CACHE_DIR=cache)
    out = subprocess.run([sys.executable, "-c", COMPILE.format(cfg=cfg)], env=env, capture_output=True, text=True,
                         check=True)
    return float(out.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=11)
    ap.add_argument("--skip-reference", action="store_true", help="leave out the ~10 s reference solver")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    from jumpopt.config import load_config, with_overrides
    from jumpopt.simulate import Simulator
    from jumpopt.simulate.registry import CE_MODELS
    rows = []
    for label, cfg_name, over in MODELS:
        path = ROOT / "configs" / cfg_name
        if not path.exists() or (args.skip_reference and "reference" in label):
            continue
        cfg = load_config(path)
        if cfg.model.muscle not in CE_MODELS:
            continue
        with tempfile.TemporaryDirectory() as cache:
            cold = compile_seconds(path, cache)
        sim = Simulator(with_overrides(cfg, over) if over else cfg)
        sim.run(P1, record=False)
        reps = 1 if "reference" in label else (max(3, args.repeats // 3) if "heun" in label else args.repeats)
        times = []
        for _ in range(reps):
            t0 = time.perf_counter()
            res = sim.run(P1, record=False)
            times.append(time.perf_counter() - t0)
        rows.append({"model": label, "ms_per_jump": 1e3 * float(np.median(times)), "compile_s": cold,
                     "height": res.height, "takeoff_time": res.takeoff_time, "steps": res.n_steps})
    base = next(r["ms_per_jump"] for r in rows if r["model"] == "hill adaptive")
    ref = next((r["ms_per_jump"] for r in rows if "reference" in r["model"]), None)
    for r in rows:
        r["x_hill_adaptive"] = r["ms_per_jump"] / base
        r["x_reference"] = r["ms_per_jump"] / ref if ref else None
    machine = f"{platform.machine()} {os.cpu_count()} cores, Python {platform.python_version()}"
    if args.json:
        print(json.dumps({"machine": machine, "rows": rows}, indent=2))
        return
    print(f"machine: {machine}; pattern P1; medians over repeated runs (the reference: one run)")
    print(f"{'model':22s} {'ms/jump':>10s} {'x Hill adapt.':>14s} {'x reference':>12s} {'compile s':>10s} {'height m':>10s}")
    for r in rows:
        xr = f"{r['x_reference']:.2e}" if r["x_reference"] else "-"
        print(f"{r['model']:22s} {r['ms_per_jump']:10.2f} {r['x_hill_adaptive']:14.1f} {xr:>12s} "
              f"{r['compile_s']:10.1f} {r['height']:10.6f}")


if __name__ == "__main__":
    main()
