"""Benchmark one squat jump (configs/hill.toml, pattern P1): compile time, then run time per integrator.

Compile time is measured in a fresh subprocess with an empty Numba cache (NUMBA_CACHE_DIR), and the
load time of a warm cache in another fresh subprocess; run times are medians over repeated
simulations in this process after a warm-up. Reports the ratio Heun-1e-5 / adaptive.

    python benchmarks/bench_simulate.py [--repeats N] [--json]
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
FIRST_CALL = """
import time; t0 = time.perf_counter()
import jumpopt
from jumpopt.simulate import Simulator
from jumpopt.config import load_config, with_overrides
c = load_config(r"{cfg}")
for m in ("adaptive", "heun"):
    Simulator(with_overrides(c, {{"integrator.method": m, "integrator.t_after_last_switch": 0.05}})).run(record=True)
print(time.perf_counter() - t0)
"""


def first_call_seconds(cache_dir: str) -> float:
    """Seconds to import and run both integrators once in a fresh process using cache_dir."""
    env = dict(os.environ, NUMBA_CACHE_DIR=cache_dir)
    out = subprocess.run([sys.executable, "-c", FIRST_CALL.format(cfg=ROOT / "configs" / "hill.toml")],
                         env=env, capture_output=True, text=True, check=True)
    return float(out.stdout.strip().splitlines()[-1])


def median_seconds(sim, repeats: int) -> tuple[float, object]:
    """Median wall time of sim.run() without trajectory recording, and the last result."""
    sim.run(record=False)
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        res = sim.run(record=False)
        times.append(time.perf_counter() - t0)
    return float(np.median(times)), res


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=21)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as cache:
        cold = first_call_seconds(cache)
        warm = first_call_seconds(cache)
    from jumpopt.config import load_config, with_overrides
    from jumpopt.simulate import Simulator
    cfg = load_config(ROOT / "configs" / "hill.toml")
    adaptive = Simulator(cfg)
    heun = Simulator(with_overrides(cfg, {"integrator.method": "heun", "integrator.dt": 1e-5}))
    t_ad, r_ad = median_seconds(adaptive, args.repeats)
    t_he, r_he = median_seconds(heun, max(3, args.repeats // 4))
    report = {
        "machine": f"{platform.machine()} {platform.processor() or ''} {os.cpu_count()} cores, Python {platform.python_version()}",
        "compile_cold_s": cold, "import_warm_cache_s": warm,
        "adaptive_ms": 1e3 * t_ad, "adaptive_rtol": cfg.integrator.rtol, "adaptive_n_rhs": r_ad.n_rhs,
        "adaptive_steps": r_ad.n_steps, "heun_1e-5_ms": 1e3 * t_he, "heun_n_rhs": r_he.n_rhs,
        "ratio_heun_over_adaptive": t_he / t_ad,
        "us_per_rhs_adaptive": 1e6 * t_ad / r_ad.n_rhs, "us_per_rhs_heun": 1e6 * t_he / r_he.n_rhs,
        "height_adaptive": r_ad.height, "height_heun": r_he.height,
    }
    if args.json:
        print(json.dumps(report, indent=2))
        return
    print(f"machine: {report['machine']}")
    print(f"compile (cold cache, fresh process, both integrators): {cold:.1f} s;  warm-cache import+first run: {warm:.2f} s")
    print(f"adaptive DP5(4), rtol = atol = {cfg.integrator.rtol:g}: {report['adaptive_ms']:.3f} ms per jump "
          f"({r_ad.n_steps} steps, {r_ad.n_rhs} rhs, {report['us_per_rhs_adaptive']:.2f} us/rhs)")
    print(f"Heun dt = 1e-5 s: {report['heun_1e-5_ms']:.1f} ms per jump ({r_he.n_rhs} rhs, {report['us_per_rhs_heun']:.2f} us/rhs)")
    print(f"ratio Heun-1e-5 / adaptive: {report['ratio_heun_over_adaptive']:.1f}x;  "
          f"heights {r_ad.height:.7f} / {r_he.height:.7f} m")


if __name__ == "__main__":
    main()
