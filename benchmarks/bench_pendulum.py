"""Benchmark the pendulum task: the 5 s release (TD config, regular condition) per CE, medians after a warm-up.

    python benchmarks/bench_pendulum.py [--repeats N] [--config configs/pendulum-td.toml] [--json]

Goals (issue 13): <= 0.2 s with Hill muscles and <= 2 s with biophysical-dm, on one core.
"""
from __future__ import annotations

import argparse
import json
import time

import numpy as np

from jumpopt.pendulum import integrate, kernel, load_pendulum_config, release_state


def main() -> None:
    """Time the release per CE model and print a table (or JSON)."""
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--config", default="configs/pendulum-td.toml")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    pc = load_pendulum_config(args.config)
    out = {}
    for ce in ("hill", "biophysical-dm"):
        cp, y0, _ = release_state(pc, ce, "regular")
        drive = (pc.activation, kernel.MODE_RELEASE, 0.0, 0.0)
        integrate(cp, y0, pc.protocol.release, drive, pc, pc.numerics.max_step)
        times = []
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            _, _, status, info = integrate(cp, y0, pc.protocol.release, drive, pc, pc.numerics.max_step)
            times.append(time.perf_counter() - t0)
        out[ce] = {"seconds": float(np.median(times)), "min_seconds": float(np.min(times)), "steps": info["steps"],
                   "rhs_calls": info["rhs"], "status": status}
    if args.json:
        print(json.dumps(out))
    else:
        for ce, r in out.items():
            print(f"{ce:16s} {r['seconds']:.3f} s (min {r['min_seconds']:.3f})  {r['steps']} steps  "
                  f"{r['rhs_calls']} rhs calls  {r['status']}")


if __name__ == "__main__":
    main()
