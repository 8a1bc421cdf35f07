"""The 2019 paper's Figs 1–7, Hill against Huxley, from a `jumpopt reproduce` study (docs/model.md §16).

Each ``fig*`` function draws on the axes it is given (or a new figure) from a `jumpopt.reproduce.Study`;
`save_all` writes the seven PNGs into the study directory (atomically).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..config import MUSCLES
from .figures import _pyplot

COLOURS = {"hill": "C0", "huxley": "C3"}
LABELS = {"hill": "Hill", "huxley": "Huxley"}
STYLES = {"hill": "-", "huxley": "--"}          # the paper's: Hill blue solid, Huxley red dashed
SEGMENTS = ("foot", "shank", "thigh", "HAT")


def _axes(ax, figsize=(6, 4)):
    """ax, or a new figure's axes."""
    if ax is not None:
        return ax
    return _pyplot("paper figures").subplots(figsize=figsize)[1]


def _relative(study, model: str, traj=None):
    """(trajectory, t - take-off) of the model's best jump."""
    traj = study.trajectories[model] if traj is None else traj
    return traj, traj["t"].to_numpy() - float(study.best_run(model)["takeoff_time"])


def fig1_fv(study, ax=None):
    """Fig. 1: steady F-v of the Hill CE (the fit target) and of the Huxley CE at the study's rates (q = f_L = 1)."""
    from ..crossbridge import hill_fv_target, steady_fv
    from ..model.huxley import HuxleyRates
    from .runs import load_run
    ax = _axes(ax)
    h = load_run(study.best_run("huxley")["run_dir"]).load_config().huxley     # the rates the study ran with
    v = np.linspace(-12.0, 8.0, 201)
    ax.plot(v, hill_fv_target(v), color=COLOURS["hill"], label="Hill")
    ax.plot(v, steady_fv(v, HuxleyRates(h.f1, h.g1, h.g2, h.g3, h.eps, h.sf)), STYLES["huxley"], color=COLOURS["huxley"],
            label="Huxley (steady state)")
    ax.axhline(0, color="0.7", lw=0.6)
    ax.axvline(0, color="0.7", lw=0.6)
    ax.set_xlabel("CE velocity (lce_opt/s, < 0 shortening)")
    ax.set_ylabel("F / F0")
    ax.legend()
    return ax


def fig2_switch_times(study, ax=None):
    """Fig. 2: stimulation onsets relative to take-off (bars from onset to take-off), Hill and Huxley."""
    ax = _axes(ax, (6, 3.6))
    y = np.arange(len(MUSCLES))[::-1]
    for k, model in enumerate(("hill", "huxley")):
        b = study.best_run(model)
        rel = np.array([b[f"t_{m}"] for m in MUSCLES]) - float(b["takeoff_time"])
        ax.barh(y + (0.2 if k == 0 else -0.2), -rel, left=rel, height=0.36, color=COLOURS[model],
                label=LABELS[model])
    ax.axvline(0, color="k", lw=1)
    ax.set_yticks(y, MUSCLES)
    ax.set_xlabel("stimulation onset relative to take-off (s)")
    ax.legend(loc="lower left", bbox_to_anchor=(0.0, 1.0), ncol=2, frameon=False)
    return ax


def fig3_grf(study, ax=None):
    """Fig. 3: horizontal and vertical ground reaction force against time relative to take-off."""
    ax = _axes(ax)
    for model in ("hill", "huxley"):
        traj, t = _relative(study, model)
        ax.plot(t, traj["grf_y"], STYLES[model], color=COLOURS[model], label=f"{LABELS[model]} vertical")
        ax.plot(t, traj["grf_x"], STYLES[model], color=COLOURS[model], lw=0.8, label=f"{LABELS[model]} horizontal")
    start = max(study.optima[m]["pushoff_from_switch"] for m in ("hill", "huxley"))
    ax.set_xlim(-start - 0.02, 0.005)              # the push-off (before the first switch the body is at rest)
    ax.axhline(0, color="k", lw=0.5)
    ax.set_xlabel("time relative to take-off (s)")
    ax.set_ylabel("ground reaction force (N)")
    ax.legend(fontsize=8)
    return ax


def fig4_phase(study, axes=None):
    """Fig. 4: phase portraits (angular velocity against angle) of the four segments."""
    if axes is None:
        axes = _pyplot("paper figures").subplots(1, 4, figsize=(14, 3.6))[1]
    for k, ax in enumerate(axes):
        for model in ("hill", "huxley"):
            traj = study.trajectories[model]
            ax.plot(np.degrees(traj[f"phi{k + 1}"]), np.degrees(traj[f"phid{k + 1}"]), STYLES[model],
                    color=COLOURS[model], label=LABELS[model])
        ax.set_title(SEGMENTS[k])
        ax.set_xlabel("angle (deg)")
    axes[0].set_ylabel("angular velocity (deg/s)")
    axes[0].legend(fontsize=8)
    return axes


def fig5_vas_fv(study, ax=None):
    """Fig. 5: vasti CE force against CE velocity during the push-off."""
    ax = _axes(ax)
    for model in ("hill", "huxley"):
        traj = study.trajectories[model]
        ax.plot(traj["vcerel_vas"], traj["fce_vas"], STYLES[model], color=COLOURS[model], label=LABELS[model])
    if study.reference_trajectory is not None:
        traj = study.reference_trajectory
        ax.plot(traj["vcerel_vas"], traj["fce_vas"], ":", color="k", lw=1, label="Huxley, reference solver")
    ax.axvline(0, color="0.7", lw=0.6)
    ax.set_xlabel("vasti CE velocity (lce_opt/s, < 0 shortening)")
    ax.set_ylabel("vasti CE force (N, two legs)")
    ax.legend(fontsize=8)
    return ax


def fig6_work(study, ax=None):
    """Fig. 6: CE work per muscle from the start to take-off."""
    ax = _axes(ax, (6, 3.6))
    x = np.arange(len(MUSCLES))
    for k, model in enumerate(("hill", "huxley")):
        ax.bar(x + (k - 0.5) * 0.38, study.optima[model]["ce_work"], width=0.38, color=COLOURS[model],
               label=LABELS[model])
    ax.set_xticks(x, MUSCLES)
    ax.set_ylabel("CE work to take-off (J, two legs)")
    ax.legend()
    return ax


def fig7_nx(study, ax=None, n_curves: int = 12):
    """Fig. 7: the vasti distribution n(x) at times through the push-off, Huxley optimum, reference solver."""
    ax = _axes(ax)
    nx = study.reference_nx
    if nx is None or nx.empty:
        ax.text(0.5, 0.5, "no n(x) snapshots", ha="center", transform=ax.transAxes)
        return ax
    times = np.unique(nx["t"].to_numpy())
    pick = times[np.linspace(0, len(times) - 1, min(n_curves, len(times))).round().astype(int)]
    import matplotlib
    cmap = matplotlib.colormaps["viridis"]      # not pyplot: the caller's backend (e.g. a notebook's) is kept
    t_off = study.reference["takeoff_time"]
    for j, t in enumerate(pick):
        part = nx[nx["t"] == t].sort_values("x")
        ax.plot(part["x"], part["n"], color=cmap(j / max(len(pick) - 1, 1)), lw=1,
                label=f"{1e3 * (t - t_off):+.0f} ms" if j in (0, len(pick) - 1) or j == len(pick) // 2 else None)
    ax.axvspan(0, 1, color="0.9", zorder=0)
    ax.set_xlabel("bond length x (h)")
    ax.set_ylabel("n(x) (fraction attached)")
    ax.set_title("vasti, Huxley optimum (reference solver); time rel. to take-off", fontsize=9)
    ax.legend(fontsize=8)
    return ax


def _save(fig, path) -> Path:
    from ..io import write_figure_atomic
    fig.tight_layout()
    write_figure_atomic(path, fig, dpi=110)
    _pyplot().close(fig)
    return Path(path)


def save_all(study, out_dir) -> list[Path]:
    """The seven figures as PNGs in out_dir (names in `jumpopt.reproduce.FIGURES`)."""
    from ..reproduce import FIGURES
    plt = _pyplot("paper figures")
    out = Path(out_dir)
    paths = []
    for name, draw in zip(FIGURES, (fig1_fv, fig2_switch_times, fig3_grf, None, fig5_vas_fv, fig6_work, fig7_nx)):
        if draw is None:
            fig, axes = plt.subplots(1, 4, figsize=(14, 3.6))
            fig4_phase(study, axes)
        else:
            fig, ax = plt.subplots(figsize=(6.4, 4.2))
            draw(study, ax)
        paths.append(_save(fig, out / name))
    return paths
