"""Numerical studies of the cross-bridge solvers: grid/step convergence and accuracy against the reference.

- `convergence_study`: one jump of a Huxley config at several bin widths dx and Heun steps dt
  (the 2019 paper's "the number of bins could not be reduced by more than a factor 5" question).
- `accuracy_study`: each fast CE solver against the converged reference solver on a set of
  patterns: height, take-off time, max and RMS |dF_SE|/Fmax per muscle.
Both return pandas DataFrames; `save_study` writes the table (parquet, atomically) and a figure.
"""
from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pandas as pd

from .config import MUSCLES, Config, load_config, with_overrides
from .errors import ConfigError
from .simulate import Simulator, ce_huxley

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
    fig.savefig(path, dpi=110)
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
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)


def save_study(table: pd.DataFrame, out_dir, name: str, plot) -> tuple[Path, Path]:
    """Write <out_dir>/<name>.parquet (atomically) and <name>.png."""
    from .io import write_parquet_atomic
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    table_path = write_parquet_atomic(out_dir / f"{name}.parquet", table)
    return table_path, plot(table, out_dir / f"{name}.png")


def load_solver_configs(paths) -> dict[str, Config]:
    """Configs by their CE model name."""
    configs = [load_config(p) for p in paths]
    return {c.model.muscle: c for c in configs}
