"""Benchmark the fibre task: one default `stretch` protocol (20.25 s simulated) per CE model, medians after a warm-up.

    python benchmarks/bench_fibre.py [--repeats N] [--models biophysical-dm biophysical ...] [--json]

Goals (issue 11): <= 50 ms for biophysical-dm and <= 1 s for biophysical. The huxley reference (Heun 1e-5 s on
~20,000 bins) is left out by default: it takes minutes on this protocol.
"""
from __future__ import annotations

import argparse
import json
import time

import numpy as np

from jumpopt.config import load_fibre_config
from jumpopt.fibre import run_path, stretch_path
from jumpopt.model.biophysical import load_params


def main() -> None:
    """Time the stretch protocol per model and print a table (or JSON)."""
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--models", nargs="+", default=["biophysical-dm", "biophysical", "hill", "huxley-dm",
                                                   "huxley-fast"])
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    fc = load_fibre_config()
    bp = load_params()
    tb, lb, _ = stretch_path(fc.protocol)
    out = {}
    for ce in args.models:
        run_path(ce, fc, bp, tb, lb)                     # warm-up (compile or load the cache)
        times = []
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            run = run_path(ce, fc, bp, tb, lb)
            times.append(time.perf_counter() - t0)
        out[ce] = {"seconds": float(np.median(times)), "status": run.status, "rows": len(run.trajectory),
                   **{k: v for k, v in run.info.items() if isinstance(v, (int, float))}}
    if args.json:
        print(json.dumps(out))
    else:
        for ce, r in out.items():
            print(f"{ce:16s} {1e3 * r['seconds']:10.1f} ms   {r['status']}   steps {r.get('steps')}")


if __name__ == "__main__":
    main()
