"""Figures (matplotlib is imported only here, with the Agg backend)."""
from __future__ import annotations

import numpy as np

from .._optional import require
from ..config import MUSCLES
from ..io import write_figure_atomic


def _pyplot(what: str = "plotting"):
    """matplotlib.pyplot on the non-interactive Agg backend (a one-line error naming the extra if absent)."""
    matplotlib = require("matplotlib", what)
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def joint_path(traj, lengths):
    """Toe, ankle, knee, hip, head positions (rows x 5 x 2, m) from phi1..4 of a trajectory."""
    phi = traj[[f"phi{k}" for k in range(1, 5)]].to_numpy()
    pts = np.zeros((len(traj), 5, 2))
    for k in range(4):
        pts[:, k + 1, 0] = pts[:, k, 0] + lengths[k] * np.cos(phi[:, k])
        pts[:, k + 1, 1] = pts[:, k, 1] + lengths[k] * np.sin(phi[:, k])
    return pts


def plot_sticks(traj, lengths, ax, n_sticks: int = 8):
    """Stick figures from the start to take-off (darker later) with the COM path, on ax."""
    pts = joint_path(traj, lengths)
    idx = np.linspace(0, len(traj) - 1, n_sticks).round().astype(int)
    for j, i in enumerate(idx):
        shade = 0.2 + 0.7 * j / max(n_sticks - 1, 1)
        ax.plot(pts[i, :, 0], pts[i, :, 1], "-o", color=(0, 0, 0, shade), ms=2.5, lw=1.5)
    ax.plot(traj["com_x"], traj["com_y"], "r-", lw=1, label="COM")
    ax.axhline(0, color="k", lw=0.5)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.legend(loc="lower right")
    return ax


def plot_jump(traj, lengths, path, title: str = "", n_sticks: int = 8):
    """Stick-figure sequence, ground reaction force and SEE forces of one push-off, saved to path."""
    plt = _pyplot()
    fig, axes = plt.subplots(1, 3, figsize=(14, 4.5), gridspec_kw={"width_ratios": [1, 1.4, 1.4]})
    ax = plot_sticks(traj, lengths, axes[0], n_sticks)
    idx = np.linspace(0, len(traj) - 1, n_sticks).round().astype(int)
    ax.set_title("stick figure (every %.0f ms)" % (1e3 * (traj["t"].iloc[idx[1]] - traj["t"].iloc[0])))
    ax = axes[1]
    ax.plot(traj["t"], traj["grf_y"], label="vertical")
    ax.plot(traj["t"], traj["grf_x"], label="horizontal")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("ground reaction force (N)")
    ax.legend()
    ax = axes[2]
    for m in MUSCLES:
        ax.plot(traj["t"], traj[f"fse_{m}"], label=m)
    ax.set_xlabel("t (s)")
    ax.set_ylabel("SEE force (N, two legs)")
    ax.legend(ncol=2, fontsize=8)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    write_figure_atomic(path, fig, dpi=110)
    plt.close(fig)
    return path
