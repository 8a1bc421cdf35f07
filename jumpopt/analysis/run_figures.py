"""Figures of an optimisation run (matplotlib is imported inside the functions)."""
from __future__ import annotations

import numpy as np

from .._optional import require
from ..config import MUSCLES
from . import figures


def _axes(ax, figsize=(6, 4)):
    """ax, or a new figure's axes."""
    if ax is not None:
        return ax
    plt = require("matplotlib.pyplot", "run figures")
    return plt.subplots(figsize=figsize)[1]


def segment_lengths(config) -> np.ndarray:
    """Foot, shank, thigh and HAT lengths (m) of a Config's parameter set."""
    from ..model.params import SP_L, build_model_arrays
    return build_model_arrays(config).sp[SP_L:SP_L + 4].copy()


def plot_progress(generations, ax=None):
    """Best-so-far, generation-best and mean (± std) height per generation."""
    ax = _axes(ax)
    g = generations["generation"].to_numpy()
    mean, std = generations["mean"].to_numpy(), generations["std"].to_numpy()
    ax.fill_between(g, mean - std, mean + std, color="C0", alpha=0.2, lw=0)
    ax.plot(g, mean, "C0-", lw=1, label="population mean ± std")
    ax.plot(g, generations["generation_best"], "C1-", lw=0.8, label="generation best")
    ax.plot(g, generations["best"], "k-", lw=1.5, label="best so far")
    best = generations["best"].to_numpy()
    if best.size:
        lo = min(np.nanmin(mean), best[-1] - 0.1)
        ax.set_ylim(lo, best[-1] + 0.02 * (best[-1] - lo))
    ax.set_xlabel("generation")
    ax.set_ylabel("height (m)")
    ax.legend(loc="lower right")
    return ax


def plot_switch_times(best: dict, ax=None):
    """Stimulation onsets of the best individual relative to take-off (the 2019 paper's Fig. 2)."""
    ax = _axes(ax, (6, 3))
    t_off = best["takeoff_time"]
    rel = [best["switch_times"][m] - t_off for m in MUSCLES]
    y = np.arange(len(MUSCLES))[::-1]
    ax.barh(y, [-r for r in rel], left=rel, height=0.6, color="0.6")
    for yi, r in zip(y, rel):
        ax.text(r, yi, f"{1e3 * r:.0f} ms ", ha="right", va="center", fontsize=8)
    ax.axvline(0, color="k", lw=1)
    ax.set_yticks(y, MUSCLES)
    ax.set_xlabel("time relative to take-off (s)")
    ax.set_xlim(min(rel) * 1.25, 0.02)
    ax.set_title(f"stimulation onsets, take-off at {t_off:.3f} s")
    return ax


def plot_grf(traj, ax=None):
    """Vertical and horizontal ground reaction force (N) against time (s)."""
    ax = _axes(ax)
    ax.plot(traj["t"], traj["grf_y"], label="vertical")
    ax.plot(traj["t"], traj["grf_x"], label="horizontal")
    ax.axhline(0, color="k", lw=0.5)
    ax.set_xlabel("t (s)")
    ax.set_ylabel("ground reaction force (N)")
    ax.legend()
    return ax


def plot_sticks(traj, lengths, ax=None, n_sticks: int = 8):
    """Stick figures from the start to take-off, with the COM path."""
    return figures.plot_sticks(traj, lengths, _axes(ax, (4, 5)), n_sticks)
