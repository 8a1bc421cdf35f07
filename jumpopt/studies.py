"""Numerical studies: the cross-bridge solvers (grid/step convergence, accuracy) and the optimisers (equal budgets).

- `convergence_study`: one jump of a Huxley config at several bin widths dx and Heun steps dt
  (the 2019 paper's "the number of bins could not be reduced by more than a factor 5" question).
- `accuracy_study`: each fast CE solver against the converged reference solver on a set of
  patterns: height, take-off time, max and RMS |dF_SE|/Fmax per muscle.
- `optimizer_study`: the best height against the number of simulations for the GA (paper settings),
  CMA-ES and scipy's differential_evolution at equal budgets, median and range over seeds.
All return pandas DataFrames; `save_study` writes the table (parquet, atomically) and a figure.
"""
from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pandas as pd

from .config import MUSCLES, Config, load_config, with_overrides
from .errors import ConfigError
from .io import write_figure_atomic
from .simulate import Simulator

PATTERNS = {
    "P1": (0.0556, 0.05, 0.0, 0.0285, 0.0, 0.0184),   # the Hill config's default pattern
    "P4": (0.12, 0.10, 0.02, 0.06, 0.0, 0.03),        # late plantar flexors: PEE and heel engaged
    "P7": (0.0, 0.0, 0.0, 0.0, 0.0, 0.0),             # everything on at once
}


def _progress(items, enabled: bool, desc: str):
    """tqdm over items when enabled (on stderr)."""
    if not enabled:
        return items
    from tqdm import tqdm
    return tqdm(items, desc=desc, leave=False)


def _balance(traj, fmax) -> float:
    """max over muscles of |F_SE - F_CE - F_PE| / Fmax along a trajectory."""
    return float(max(np.abs(traj[f"fse_{m}"] - traj[f"fce_{m}"] - traj[f"fpe_{m}"]).max() / f
                     for m, f in zip(MUSCLES, fmax)))


def convergence_study(config: Config, switch_times=None, dxs=(0.005, 0.01, 0.02, 0.05, 0.1),
                      dts=(2e-6, 5e-6, 1e-5, 2e-5), progress: bool = True) -> pd.DataFrame:
    """Height, take-off time and force-balance residual of one jump against dx (at dt = config's) and dt (at dx)."""
    if config.model.muscle != "huxley":
        raise ConfigError(f"model.muscle: the convergence study needs 'huxley', got {config.model.muscle!r}")
    T = config.stimulation.switch_times if switch_times is None else tuple(switch_times)
    # imported here: importing it compiles (or loads) the reference CE's kernels
    from .simulate import ce_huxley

    base = with_overrides(config, {"integrator.method": "heun"})
    runs = [("dx", dx, base.integrator.dt) for dx in dxs] + [("dt", base.huxley.dx, dt) for dt in dts]
    rows = []
    for kind, dx, dt in _progress(runs, progress, "convergence"):
        sim = Simulator(with_overrides(base, {"huxley.dx": dx, "integrator.dt": dt}))
        t0 = time.perf_counter()
        res = sim.run(T)
        rows.append({"study": kind, "dx": dx, "dt": dt, "height": res.height, "takeoff_time": res.takeoff_time,
                     "status": str(res.status), "balance_max": _balance(res.trajectory, sim.arrays.mp[:, 0]),
                     "bins_per_muscle": int(sim.setup.cp[ce_huxley.CP_MUS + ce_huxley.M_NBINS]),
                     "seconds": time.perf_counter() - t0})
    table = pd.DataFrame(rows)
    for kind, col in (("dx", "dx"), ("dt", "dt")):
        part = table["study"] == kind
        finest = table[part].sort_values(col).iloc[0]
        table.loc[part, "height_error"] = (table.loc[part, "height"] - finest["height"]).abs()
        table.loc[part, "takeoff_error"] = (table.loc[part, "takeoff_time"] - finest["takeoff_time"]).abs()
    return table


def accuracy_study(reference: Config, solvers: dict[str, Config], patterns=None,
                   progress: bool = True) -> pd.DataFrame:
    """Each solver config against the reference config on each pattern: heights, take-off, force errors."""
    patterns = PATTERNS if patterns is None else patterns
    ref_sim = Simulator(reference)
    fmax = ref_sim.arrays.mp[:, 0]
    sims = {name: Simulator(cfg) for name, cfg in solvers.items()}
    rows = []
    for pname, T in _progress(list(patterns.items()), progress, "accuracy"):
        ref = ref_sim.run(T)
        rt = ref.trajectory
        for name, sim in sims.items():
            sim.run(T, record=False)
            t0 = time.perf_counter()
            res = sim.run(T, record=False)
            seconds = time.perf_counter() - t0
            res = sim.run(T)
            tr = res.trajectory
            n = min(len(tr), len(rt)) - 1
            row = {"pattern": pname, "solver": name, "status_ref": str(ref.status), "status": str(res.status),
                   "height_ref": ref.height, "height": res.height, "dheight": res.height - ref.height,
                   "takeoff_ref": ref.takeoff_time, "takeoff": res.takeoff_time,
                   "dtakeoff": res.takeoff_time - ref.takeoff_time, "seconds": seconds}
            for m, f in zip(MUSCLES, fmax):
                d = (tr[f"fse_{m}"].to_numpy()[:n] - rt[f"fse_{m}"].to_numpy()[:n]) / f
                row[f"max_dF_{m}"] = float(np.abs(d).max())
                row[f"rms_dF_{m}"] = float(np.sqrt(np.mean(d ** 2)))
            row["max_dF"] = max(row[f"max_dF_{m}"] for m in MUSCLES)
            rows.append(row)
    return pd.DataFrame(rows)


def plot_convergence(table: pd.DataFrame, path) -> Path:
    """Height and take-off errors against dx and dt (log-log)."""
    from .analysis.figures import _pyplot
    plt = _pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    for ax, kind in zip(axes, ("dx", "dt")):
        part = table[table["study"] == kind].sort_values(kind).iloc[1:]
        ax.loglog(part[kind], part["height_error"], "o-", label="|height - finest| (m)")
        ax.loglog(part[kind], part["takeoff_error"], "s-", label="|take-off - finest| (s)")
        ax.loglog(part[kind], part["balance_max"], "^-", label="max |F_SE - F_CE - F_PE| / Fmax")
        ax.set_xlabel("dx (h)" if kind == "dx" else "dt (s)")
        ax.legend(fontsize=8)
    fig.tight_layout()
    write_figure_atomic(path, fig, dpi=110)
    plt.close(fig)
    return Path(path)


def plot_accuracy(table: pd.DataFrame, path) -> Path:
    """Max |dF_SE|/Fmax per muscle for each solver and pattern."""
    from .analysis.figures import _pyplot
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(9, 4))
    labels = [f"{r.solver}\n{r.pattern}" for r in table.itertuples()]
    x = np.arange(len(table))
    for k, m in enumerate(MUSCLES):
        ax.bar(x + (k - 2.5) * 0.13, 100 * table[f"max_dF_{m}"], width=0.13, label=m)
    ax.set_xticks(x, labels, fontsize=8)
    ax.set_ylabel("max |F_SE - F_SE,ref| (% Fmax)")
    ax.set_yscale("log")
    ax.legend(ncol=6, fontsize=8)
    fig.tight_layout()
    write_figure_atomic(path, fig, dpi=110)
    plt.close(fig)
    return Path(path)


def save_study(table: pd.DataFrame, out_dir, name: str, plot) -> tuple[Path, Path]:
    """Write <out_dir>/<name>.parquet (atomically) and <name>.png."""
    from .io import write_parquet_atomic
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    table_path = write_parquet_atomic(out_dir / f"{name}.parquet", table)
    return table_path, plot(table, out_dir / f"{name}.png")


def save_table(table: pd.DataFrame, out_dir, name: str) -> Path:
    """Write <out_dir>/<name>.parquet (atomically)."""
    from .io import write_parquet_atomic
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    return write_parquet_atomic(out_dir / f"{name}.parquet", table)


def load_solver_configs(paths) -> dict[str, Config]:
    """Configs by their CE model name."""
    configs = [load_config(p) for p in paths]
    return {c.model.muscle: c for c in configs}


# ---------------------------------------------------------------------------------------------
# optimisers at equal budgets

OPTIMIZER_CHECKPOINTS = (1000, 2000, 5000, 10000, 20000)   # simulations at which the best is reported
STUDIED_OPTIMIZERS = ("ga", "cma", "de")


class _BudgetSpent(Exception):
    """Raised inside differential_evolution's objective once the budget is spent."""


class _Trace:
    """An optimiser's evaluate: switch times (n, 6) -> heights through the pool, every height kept in order."""

    def __init__(self, pool, budget: int):
        self.pool, self.budget, self.heights = pool, budget, []

    def __call__(self, x) -> list[float]:
        rows = [tuple(float(t) for t in row) for row in np.asarray(x, float)]
        heights = [r["fitness"] for r in self.pool.map(rows)]
        self.heights.extend(heights)
        return heights

    def best_at(self, counts) -> list[float]:
        """Best height after at most each count of simulations (a generation that does not fit is not run)."""
        best = np.maximum.accumulate(np.asarray(self.heights, float)) if self.heights else np.array([])
        return [float(best[min(n, best.size) - 1]) if best.size and n > 0 else float("nan") for n in counts]


def _run_de(config: Config, seed: int, trace: _Trace) -> None:
    """scipy's differential_evolution (popsize 15, no polish, deferred updating), stopped at the budget."""
    from scipy.optimize import differential_evolution
    lo, hi = config.optimizer.bounds()

    def objective(X):                                        # vectorized: X is (6, S)
        left = trace.budget - len(trace.heights)
        if left <= 0:
            raise _BudgetSpent
        X = np.asarray(X, float).T
        heights = trace(X[:left])
        if len(heights) < len(X):
            raise _BudgetSpent
        return -np.asarray(heights)

    try:
        differential_evolution(objective, list(zip(lo, hi)), popsize=15, tol=0.0, maxiter=10**9, polish=False,
                               rng=np.random.default_rng(seed), vectorized=True, updating="deferred")
    except _BudgetSpent:
        pass


def _run_optimizer(method: str, config: Config, seed: int, trace: _Trace) -> None:
    """One run of the GA at the paper's settings ([ga] defaults), CMA-ES ([cma]) or DE, until the budget."""
    from .ga import GeneticAlgorithm, run as run_controller
    from .ga.cmaes import CMAES
    lo, hi = config.optimizer.bounds()
    if method == "de":
        _run_de(config, seed, trace)
        return
    if method == "ga":
        from .config import GAConfig
        g = GAConfig()                     # the paper's settings: population 100, 16 bits (docs/model.md §12.1)
        opt = GeneticAlgorithm(lo, hi, seed=seed, bits=g.bits, population_size=g.population, coding=g.coding,
                               n_elite=g.n_elite, tournament_size=g.tournament_size, crossover=g.crossover,
                               crossover_rate=g.crossover_rate, mutation_rate=g.mutation_rate)
    else:
        c = config.cma
        opt = CMAES(lo, hi, seed=seed, sigma0=c.sigma0, popsize=c.popsize, tolfun=c.tolfun, tolx=c.tolx,
                    incpopsize=c.incpopsize)
    run_controller(opt, trace, max_evaluations=trace.budget)


def summarize_optimizer_runs(runs: pd.DataFrame) -> pd.DataFrame:
    """Median, min and max over seeds of the best height per method and simulation count."""
    return (runs.groupby(["method", "simulations"], sort=False)["best"]
            .agg(median="median", min="min", max="max", seeds="count").reset_index())


def optimizer_study(config: Config, seeds=5, max_evaluations: int = 20000, methods=STUDIED_OPTIMIZERS,
                    checkpoints=None, executor=None, progress: bool = True,
                    on_run=None) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Best height against simulations for the GA, CMA-ES and DE at equal budgets: (summary, per-seed runs).

    Seed-major order (every method of seed 0, then of seed 1, ...); on_run(runs so far) after each run.
    """
    from .runner.evaluator import Evaluator
    from .runner.executors import pool_from_config
    counts = sorted({n for n in (checkpoints or OPTIMIZER_CHECKPOINTS) if n <= max_evaluations} | {max_evaluations})
    seed_list = list(range(seeds)) if isinstance(seeds, int) else list(seeds)
    pool = pool_from_config(Evaluator(config), config.run, executor)
    rows = []
    try:
        for seed, method in _progress([(s, m) for s in seed_list for m in methods], progress, "optimizers"):
            trace = _Trace(pool, max_evaluations)
            t0 = time.perf_counter()
            _run_optimizer(method, config, seed, trace)
            seconds = time.perf_counter() - t0
            for n, best in zip(counts, trace.best_at(counts)):
                rows.append({"method": method, "seed": seed, "simulations": n, "best": best,
                             "simulations_run": len(trace.heights), "seconds": seconds})
            if on_run is not None:
                on_run(pd.DataFrame(rows))
    finally:
        pool.close()
    runs = pd.DataFrame(rows)
    return summarize_optimizer_runs(runs), runs


def plot_optimizers(summary: pd.DataFrame, path) -> Path:
    """Median best height (line) and range over seeds (band) against simulations, one colour per method."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    names = {"ga": "GA (paper settings)", "cma": "CMA-ES", "de": "differential evolution"}
    for method, t in summary.groupby("method", sort=False):
        line, = ax.plot(t["simulations"], t["median"], "o-", label=names.get(method, method))
        ax.fill_between(t["simulations"], t["min"], t["max"], color=line.get_color(), alpha=0.2)
    ax.set_xscale("log")
    ax.set_xlabel("simulations")
    ax.set_ylabel("best jump height (m)")
    ax.legend()
    ax.grid(True, alpha=0.3)
    fig.tight_layout()
    write_figure_atomic(path, fig, dpi=120)
    plt.close(fig)
    return Path(path)
