"""Benchmark parallel evaluation: simulations per second with 1 and 2 worker processes, the speed-up,
and the per-task overhead against the bare simulation time.

A fixed batch (configs/hill.toml, adaptive integrator): N near-optimal patterns (P2 of
tests/test_against_scipy.py with 5 ms Gaussian jitter) and N random patterns on [0, 0.5]^6, shuffled,
seed 0.
The bare time is the sum of the in-worker simulation times (`seconds` of each record, the same run);
cpu ms/sim is the worker's CPU time per simulation: bare / cpu above 1 means other processes took
the cores (the machine was shared), which also lowers the speed-up;
overhead = (wall x workers - bare) / simulations, i.e. everything a worker spends outside the
simulation (pickling, queues, chunk waits at the end of the batch), as a ratio to the bare time.
Each figure is the median of --repeats maps of the whole batch after a warm-up map.

    python benchmarks/bench_optimize.py [--n 200] [--repeats 3] [--chunksize 0] [--json]
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
from jumpopt.config import load_config  # noqa: E402
from jumpopt.runner import Evaluator, ProcessPool, SerialPool  # noqa: E402

P2 = (0.0577, 0.0547, 0.0150, 0.0271, 0.0066, 0.0)


class CpuTimed(Evaluator):
    """The project's Evaluator, also recording the worker's CPU seconds of each simulation."""

    def __call__(self, switch_times):
        c0 = time.process_time()
        rec = super().__call__(switch_times)
        rec["cpu_seconds"] = time.process_time() - c0
        return rec


def batch(n: int, seed: int = 0) -> list[tuple]:
    """n near-optimal and n random switch-time patterns (s)."""
    rng = np.random.default_rng(seed)
    near = np.clip(np.asarray(P2) + rng.normal(0, 0.005, (n, 6)), 0.0, 0.5)
    rand = rng.uniform(0.0, 0.5, (n, 6))
    both = np.concatenate([near, rand])
    return [tuple(map(float, row)) for row in both[rng.permutation(len(both))]]   # mixed, as in a generation


def measure(pool, items, repeats: int) -> dict:
    """Median wall time of pool.map(items) and the bare simulation seconds of that same map."""
    pool.map(items[: 4 * pool.workers])  # start and warm the workers
    runs = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        recs = pool.map(items)
        wall = time.perf_counter() - t0
        runs.append((wall, sum(r["seconds"] for r in recs), sum(r["cpu_seconds"] for r in recs),
                     len({r["worker"] for r in recs})))
    wall, bare, cpu, used = sorted(runs)[len(runs) // 2]
    n = len(items)
    n_tasks = len(pool.chunk_sizes(n))
    overhead = (wall * pool.workers - bare) / n
    return {"workers": pool.workers, "workers_used": used, "chunksize": max(pool.chunk_sizes(n)), "tasks": n_tasks,
            "wall_s": wall, "simulations_per_s": n / wall, "bare_ms_per_sim": 1e3 * bare / n,
            "cpu_ms_per_sim": 1e3 * cpu / n, "contention": bare / cpu,
            "overhead_ms_per_sim": 1e3 * overhead, "overhead_ms_per_task": 1e3 * overhead * n / n_tasks,
            "overhead_ratio": overhead / (bare / n)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=200, help="near-optimal and random patterns each")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--chunksize", type=int, default=0, help="simulations per task (0: about 4 tasks per worker)")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    config = load_config(ROOT / "configs" / "hill.toml")
    items = batch(args.n)
    evaluator = CpuTimed(config)
    report = {"machine": f"{platform.machine()} {os.cpu_count()} cores, Python {platform.python_version()}",
              "load_average_1min_before": os.getloadavg()[0], "batch": f"{args.n} near-optimal + {args.n} random"}
    with SerialPool(evaluator) as serial:
        s = measure(serial, items, args.repeats)
    report["in_process"] = s
    for w in (1, 2):
        with ProcessPool(evaluator, workers=w, chunksize=args.chunksize) as pool:
            report[f"process_{w}"] = measure(pool, items, args.repeats)
    for w in (1, 2):
        with ProcessPool(evaluator, workers=w, chunksize=1) as pool:
            report[f"process_{w}_chunksize_1"] = measure(pool, items, args.repeats)
    report["speedup_2_over_1"] = report["process_2"]["simulations_per_s"] / report["process_1"]["simulations_per_s"]
    report["speedup_2_over_in_process"] = report["process_2"]["simulations_per_s"] / s["simulations_per_s"]
    report["load_average_1min_after"] = os.getloadavg()[0]
    if args.json:
        print(json.dumps(report, indent=2))
        return
    print(f"{report['machine']}; batch {report['batch']}; load average {report['load_average_1min_before']:.2f} "
          f"before, {report['load_average_1min_after']:.2f} after")
    print(f"{'':24s} {'sim/s':>8s} {'bare ms/sim':>12s} {'cpu ms/sim':>11s} {'overhead ms/sim':>16s} {'ms/task':>8s} "
          f"{'ratio':>7s}  tasks")
    for key in ("in_process", "process_1", "process_2", "process_1_chunksize_1", "process_2_chunksize_1"):
        r = report[key]
        print(f"{key:24s} {r['simulations_per_s']:8.1f} {r['bare_ms_per_sim']:12.3f} {r['cpu_ms_per_sim']:11.3f} "
              f"{r['overhead_ms_per_sim']:16.3f} "
              f"{r['overhead_ms_per_task']:8.3f} {r['overhead_ratio']:7.3f}  {r['tasks']} x {r['chunksize']}")
    print(f"speed-up 2 workers / 1 worker: {report['speedup_2_over_1']:.2f}x  "
          f"(2 workers / in-process: {report['speedup_2_over_in_process']:.2f}x)")


if __name__ == "__main__":
    main()
