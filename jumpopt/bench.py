"""`jumpopt bench`: the speed of every CE model on one jump, the GA throughput, and the compile time.

Only the public API is used (Simulator, SimResult.n_steps / n_rhs, the runner's Evaluator and pools), so the
same module times any version of jumpopt. Per model: pattern P1 (docs/model.md §9), the median over --repeats
runs after a warm-up (the reference solver: one run). GA throughput: configs/hill.toml (a start at rest), a fixed
mix of 200 near-optimal patterns (P2 with 5 ms Gaussian jitter) and 200 random ones on [0, 0.5]^6 (seed 0),
simulations per second through the process pool on 1 and 2 workers, and beside each pass the same number of plain
processes running a fixed loop (the machine's own 2-process speed-up, the baseline of the pool's); mix_cost_ratio =
mean in-process time of a simulation of the mix (best of the passes) / time of the good jump P2 (median, timed after
every 10th item).
Compile time: a fresh process with an empty Numba cache, the timed models' kernels and, when every model is timed,
the other jump kernels (COMPILE_ONLY: the biophysical CE, full and moment form), each listed with its seconds.
"""
from __future__ import annotations

import contextlib
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from numba import njit

ROOT = Path(__file__).resolve().parents[1]
P1 = (0.0556, 0.05, 0.0, 0.0285, 0.0, 0.0184)
P2 = (0.0577, 0.0547, 0.0150, 0.0271, 0.0066, 0.0)
# name -> (config, overrides)
MODELS = {
    "hill-adaptive": ("hill.toml", {}),
    "hill-heun": ("hill.toml", {"integrator.method": "heun"}),
    "huxley": ("huxley.toml", {}),
    "huxley-fast": ("huxley-fast.toml", {}),
    "huxley-dm": ("huxley-dm.toml", {}),
}
# jump kernels that are compiled (and listed) by the cold-compile measurement but not timed per jump
COMPILE_ONLY = {
    "biophysical": ("biophysical.toml", {}),
    "biophysical-dm": ("biophysical-dm.toml", {}),
}
COMPILE = """
import json, sys, time
t0 = time.perf_counter()
from jumpopt.config import load_config, with_overrides
from jumpopt.simulate import Simulator
out = {{"import_s": time.perf_counter() - t0}}
for name, (cfg, over) in json.loads(sys.argv[1]).items():
    t1 = time.perf_counter()
    c = with_overrides(load_config(r"{root}/configs/" + cfg), dict(over, **{{"integrator.t_after_last_switch": 0.01}}))
    Simulator(c).run(record=False)
    out[name] = time.perf_counter() - t1
out["total_s"] = time.perf_counter() - t0
print(json.dumps(out))
"""
# the same kernels compiled by `jumpopt compile` on two processes (simulate.precompile), into a fresh cache
PARALLEL = """
import json, sys, time
t0 = time.perf_counter()
from jumpopt.config import load_config, with_overrides
from jumpopt.simulate.precompile import precompile
if __name__ == "__main__":
    configs = [with_overrides(load_config(r"{root}/configs/" + cfg), over) for cfg, over in json.loads(sys.argv[1]).values()]
    r = precompile(configs, workers=2)
    r["total_s"] = time.perf_counter() - t0
    print(json.dumps(r))
"""


def configs_dir() -> Path:
    """The configs/ directory of the checkout that holds this module."""
    return ROOT / "configs"


def _config(name: str):
    """The config of a benchmark model (with its overrides)."""
    from .config import load_config, with_overrides
    cfg_name, over = MODELS[name]
    cfg = load_config(configs_dir() / cfg_name)
    return with_overrides(cfg, over) if over else cfg


def _reps(name: str, repeats: int) -> int:
    """Timed runs of a model: one for the reference solver, a third for Heun, else `repeats`."""
    return 1 if name == "huxley" else (max(3, repeats // 3) if name == "hill-heun" else repeats)


def time_models(names, repeats: int) -> dict:
    """Per model: ms per jump (median, best), steps, rhs calls, us per rhs, x real time, and x Hill adaptive.

    The models' runs are interleaved, one run of each per round, and a model's ratio to Hill adaptive is the median
    of its rounds' ratios to the Hill run beside it: this VM's speed changes by 1.6x within seconds (§8.1), and
    adjacent runs see the same phase.
    """
    from .simulate import Simulator
    sims = {name: Simulator(_config(name)) for name in names}
    results = {name: sim.run(P1, record=False) for name, sim in sims.items()}      # compiles or loads, then warm
    pacer = "hill-adaptive" if "hill-adaptive" in sims else None
    times = {name: [] for name in names}
    cpu = {name: [] for name in names}
    ratios = {name: [] for name in names}
    for r in range(max(_reps(n, repeats) for n in names)):
        this = {}
        for name, sim in sims.items():
            if r >= _reps(name, repeats):
                continue
            t0, c0 = time.perf_counter(), time.process_time()
            results[name] = sim.run(P1, record=False)
            this[name] = time.perf_counter() - t0
            times[name].append(this[name])
            cpu[name].append(time.process_time() - c0)
        for name, sec in this.items():
            if pacer in this:
                ratios[name].append(sec / this[pacer])
    out = {}
    for name in names:
        res, sec = results[name], float(np.median(times[name]))
        out[name] = {"ms_per_jump": 1e3 * sec, "ms_per_jump_best": 1e3 * min(times[name]),
                     "cpu_ms_per_jump": 1e3 * float(np.median(cpu[name])),
                     "steps": int(res.n_steps), "rhs": int(res.n_rhs),
                     "us_per_rhs": 1e6 * sec / max(int(res.n_rhs), 1),
                     "x_real_time": float(res.pushoff_from_switch) / sec,
                     "x_hill_adaptive": float(np.median(ratios[name])) if ratios[name] else None,
                     "status": str(res.status), "height": float(res.height), "takeoff_time": float(res.takeoff_time),
                     "repeats": len(times[name])}
    return out


def ga_mix(n: int = 200, seed: int = 0) -> list[tuple]:
    """n near-optimal and n random switch-time patterns (s), shuffled (as in a GA generation)."""
    rng = np.random.default_rng(seed)
    near = np.clip(np.asarray(P2) + rng.normal(0, 0.005, (n, 6)), 0.0, 0.5)
    rand = rng.uniform(0.0, 0.5, (n, 6))
    both = np.concatenate([near, rand])
    return [tuple(map(float, row)) for row in both[rng.permutation(len(both))]]


SPIN_TASKS, SPIN_N = 4, 20_000_000    # the machine baseline: 4 tasks of a fixed loop (~70 ms each on the 2-core VM)


@njit(cache=True)               # calls nothing: Numba's own per-file cache check is exact for it (§8)
def _spin_loop(n):
    """A fixed compiled floating-point loop of n iterations that stays in registers (no memory traffic)."""
    s = 0.0
    for i in range(n):
        s += (i % 7) * 0.5 - s * 1e-9
    return s


def spin(n: int) -> float:
    """The machine's own work, no jumpopt code: the compiled loop, like a simulation CPU-bound and cache-resident.

    Compiled, not a Python loop: the interpreter's loop measured 1.835 against 1.947 for this one (medians of 16
    alternating rounds of 1 and 2 processes, 2-core VM), i.e. it scales worse than compiled work does.
    """
    return _spin_loop(n)


def _spin_pool(workers: int):
    """A plain process pool of `workers` spawned processes (as the runner's) for the machine baseline."""
    import concurrent.futures
    import multiprocessing
    return concurrent.futures.ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn"))


def ga_throughput(n: int, repeats: int, workers=(1, 2)) -> dict:
    """Simulations per second of the mix on 1 and 2 pool workers, and the mix's mean cost over a good jump."""
    from .config import load_config
    from .runner import Evaluator, ProcessPool
    from .simulate import Simulator
    config = load_config(configs_dir() / "hill.toml")
    items = ga_mix(n)
    sim = Simulator(config)
    sim.run(P2, record=False)
    # the good jump is timed between the mix's items, so a change of the machine's speed during the passes cancels
    costs, goods = [], []
    for _ in range(max(1, repeats // 3)):
        row = []
        for i, T in enumerate(items):
            row.append(_timed(sim, T))
            if i % 10 == 0:
                goods.append(_timed(sim, P2))
        costs.append(row)
    costs = np.array(costs).min(axis=0)
    good = float(np.median(goods))
    statuses: dict = {}
    for T in items:
        s = str(sim.run(T, record=False).status)
        statuses[s] = statuses.get(s, 0) + 1
    out = {"simulations_per_second": {}, "mix_cost_ratio": float(costs.mean() / good),
           "good_jump_ms": 1e3 * good, "mix_mean_ms": 1e3 * float(costs.mean()), "mix_statuses": statuses,
           "mix_ms_by_status": _by_status(sim, items, costs)}
    # every pool is open at once and their passes alternate (ABBA), so a change of the machine's speed hits them
    # alike; the speed-up is the median of the adjacent passes' ratios
    evaluator = Evaluator(config)
    with contextlib.ExitStack() as stack:
        pools = {w: stack.enter_context(ProcessPool(evaluator, workers=w)) for w in workers}
        # the machine baseline: the same number of plain processes running a fixed loop, each pass beside a pool's
        # pass, so that its ratio says what two processes get from this machine at that moment (§8.1)
        spins = {w: stack.enter_context(_spin_pool(w)) for w in workers}
        for w, pool in pools.items():
            pool.map(items[: 4 * w])
            list(spins[w].map(spin, [SPIN_N] * w))
        walls: dict = {w: [] for w in workers}
        busy: dict = {w: [] for w in workers}
        spin_walls: dict = {w: [] for w in workers}
        order = list(pools)
        for k in range(2 * max(6, repeats)):      # ABBA: each pass beside one of every other pool, 12 rounds at least
            for w in (order if k % 2 == 0 else order[::-1]):
                t0 = time.perf_counter()
                records = pools[w].map(items)
                walls[w].append(time.perf_counter() - t0)
                busy[w].append(sum(r["seconds"] for r in records) / (w * walls[w][-1]))
                t0 = time.perf_counter()
                list(spins[w].map(spin, [SPIN_N] * SPIN_TASKS))
                spin_walls[w].append(time.perf_counter() - t0)
    for w in workers:
        out["simulations_per_second"][str(w)] = len(items) / float(np.median(walls[w]))
    # the share of the pass's worker time spent inside simulations: the executor's efficiency, which the machine's
    # speed changes do not move
    out["worker_busy"] = {str(w): float(np.median(busy[w])) for w in workers}
    if 1 in walls and 2 in walls:
        out["speedup_2_over_1"] = float(np.median(np.array(walls[1]) / np.array(walls[2])))
        # what the machine gave two processes of plain work beside the same passes, and the pool's share of it
        out["machine_speedup_2_over_1"] = float(np.median(np.array(spin_walls[1]) / np.array(spin_walls[2])))
        out["speedup_over_machine"] = out["speedup_2_over_1"] / out["machine_speedup_2_over_1"]
    return out


def _timed(sim, T) -> float:
    """Wall seconds of one run without recording."""
    t0 = time.perf_counter()
    sim.run(T, record=False)
    return time.perf_counter() - t0


def _by_status(sim, items, costs) -> dict:
    """Mean ms per simulation of the mix, by status."""
    groups: dict = {}
    for T, c in zip(items, costs):
        groups.setdefault(str(sim.run(T, record=False).status), []).append(c)
    return {k: 1e3 * float(np.mean(v)) for k, v in groups.items()}


def compile_seconds(models) -> dict:
    """Cold compile (fresh process, empty Numba cache) of the models' kernels, the same on two processes
    (`jumpopt compile`, another fresh cache, then the first jumps there), and warm import + first jump."""
    spec = json.dumps({m: {**MODELS, **COMPILE_ONLY}[m] for m in models})
    code = COMPILE.format(root=ROOT)
    def run(env, spec, code=code) -> dict:
        p = subprocess.run([sys.executable, "-c", code, spec], env=env, capture_output=True, text=True, check=True)
        return json.loads(p.stdout.strip().splitlines()[-1])

    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=os.path.join(cache, "numba"))
        cold = run(env, spec)
        # the same kernels over two processes into another fresh cache, then the first jumps there (loads only)
        env2 = dict(os.environ, NUMBA_CACHE_DIR=os.path.join(cache, "numba2"))
        parallel = run(env2, spec, PARALLEL.format(root=ROOT))
        parallel["then_first_jumps_s"] = run(env2, spec)["total_s"]
        # warm: both caches a normal install has, Numba's and Python's bytecode (in a temporary folder, and written
        # even where PYTHONDONTWRITEBYTECODE is set, as here, which recompiles every module of jumpopt per process);
        # one untimed run fills the bytecode cache, the median of three is reported
        env = {k: v for k, v in env.items() if k != "PYTHONDONTWRITEBYTECODE"}
        env["PYTHONPYCACHEPREFIX"] = os.path.join(cache, "pyc")
        hill = json.dumps({"hill-adaptive": MODELS["hill-adaptive"]})
        run(env, hill)
        warm = [run(env, hill)["total_s"] for _ in range(3)]
    return {"cold_s": cold, "parallel_2_processes": parallel, "warm_import_and_first_jump_s": float(np.median(warm)),
            "warm_best_s": float(min(warm))}


def machine() -> dict:
    """The machine the figures come from (the load average says how shared it was)."""
    return {"platform": platform.platform(), "machine": platform.machine(), "cores": os.cpu_count(),
            "python": platform.python_version(), "load_average_1min": os.getloadavg()[0]}


def run_bench(models=None, repeats: int = 11, ga: bool = True, compile_time: bool = True, ga_n: int = 200) -> dict:
    """The whole benchmark as the documented JSON-ready dict (docs/model.md §8)."""
    models = list(MODELS) if not models else list(models)
    unknown = [m for m in models if m not in MODELS]
    if unknown:
        from .errors import ConfigError
        raise ConfigError(f"--models: unknown model {unknown[0]!r} (expected some of {', '.join(MODELS)})")
    report = {"machine": machine(), "models": {}}
    report["models"] = time_models(models, repeats)
    if ga:
        report["ga"] = ga_throughput(ga_n, repeats)
    if compile_time:
        # the models' kernels, then the other jump kernels (the biophysical CE), each listed with its seconds
        report["compile"] = compile_seconds(models + [m for m in COMPILE_ONLY if len(models) == len(MODELS)])
    report["machine"]["load_average_1min_after"] = os.getloadavg()[0]
    return report


def format_report(r: dict) -> str:
    """The report as a text table."""
    m = r["machine"]
    lines = [f"machine: {m['machine']} {m['cores']} cores, Python {m['python']}, load average {m['load_average_1min']:.2f} "
             f"before / {m['load_average_1min_after']:.2f} after; pattern P1, medians",
             f"{'model':14s} {'ms/jump':>10s} {'best':>9s} {'steps':>8s} {'rhs':>8s} {'us/rhs':>9s} {'x real time':>12s} "
             f"{'x Hill ad.':>10s}"]
    for name, x in r["models"].items():
        xh = f"{x['x_hill_adaptive']:.2f}" if x["x_hill_adaptive"] else "-"
        best = f"{x['ms_per_jump_best']:9.3f}" if "ms_per_jump_best" in x else f"{'-':>9s}"
        lines.append(f"{name:14s} {x['ms_per_jump']:10.3f} {best} {x['steps']:8d} {x['rhs']:8d} {x['us_per_rhs']:9.3f} "
                     f"{x['x_real_time']:12.3f} {xh:>10s}")
    if "ga" in r:
        g = r["ga"]
        sps = ", ".join(f"{k} worker(s) {v:.0f}/s" for k, v in g["simulations_per_second"].items())
        lines.append(f"GA mix (200 near-optimal + 200 random, configs/hill.toml): {sps}; mean cost / good jump "
                     f"{g['mix_cost_ratio']:.2f} ({g['mix_mean_ms']:.3f} ms / {g['good_jump_ms']:.3f} ms); statuses "
                     f"{g['mix_statuses']}")
        if "speedup_2_over_1" in g:
            busy = ", ".join(f"{k} worker(s) {100 * v:.1f} %" for k, v in g["worker_busy"].items())
            lines.append(f"2-worker speed-up {g['speedup_2_over_1']:.2f} (median of adjacent passes; the machine's own "
                         f"2-process speed-up beside them {g['machine_speedup_2_over_1']:.2f}, so "
                         f"{g['speedup_over_machine']:.2f} of it); workers busy {busy}")
    if "compile" in r:
        c = r["compile"]
        per = ", ".join(f"{k} {v:.1f} s" for k, v in c["cold_s"].items() if k not in ("import_s", "total_s"))
        lines.append(f"cold compile {c['cold_s']['total_s']:.1f} s ({per}); warm import + first jump "
                     f"{c['warm_import_and_first_jump_s']:.2f} s")
        if "parallel_2_processes" in c:
            q = c["parallel_2_processes"]
            lines.append(f"cold compile on 2 processes (jumpopt compile) {q['total_s']:.1f} s ({q['wall_s']:.1f} s of "
                         f"compile units), then the first jumps {q['then_first_jumps_s']:.2f} s (cache loads only)")
    return "\n".join(lines)
