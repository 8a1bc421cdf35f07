"""The `jumpopt` command line: parses arguments and calls the library, nothing else.

Every user error (a bad config, a missing file, a malformed option) is printed as one line on
stderr and exits with code 2, without a traceback; Ctrl-C exits with 130, and output into a closed
pipe (`| head`) ends quietly with 141.
"""
from __future__ import annotations

import argparse
import json
import re
import sys
from pathlib import Path

from ._optional import require
from .errors import JumpoptError


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors and exit code 2."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message}\n")


def _as_argument(check, *args):
    """check(*args), its JumpoptError raised as argparse's type error (one line naming the option, exit code 2)."""
    try:
        return check(*args)
    except JumpoptError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _out_file(text: str) -> Path:
    """argparse type of an output file (--out): a path that can be written, checked before any work."""
    from .io import check_writable
    return _as_argument(check_writable, text)


def _out_figure(text: str) -> Path:
    """argparse type of a figure (--plot): a writable path whose suffix names a figure format (none: PNG)."""
    from .io import figure_format
    path = _out_file(text)
    _as_argument(figure_format, path)
    return path


def _out_folder(text: str) -> str:
    """argparse type of an output folder (--runs-dir, a study's --out): one that exists or can be made (the text)."""
    from .io import check_writable
    _as_argument(check_writable, text, True)
    return text


def _floats(text: str, n: int, name: str) -> list[float]:
    """Parse a comma-separated list of n numbers."""
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        raise JumpoptError(f"{name}: expected {n} comma-separated numbers, got {text!r}") from None
    if len(values) != n:
        raise JumpoptError(f"{name}: expected {n} comma-separated numbers, got {len(values)}")
    return values


def _print_summary(result, config) -> None:
    """Human-readable summary of one simulation."""
    from .config import MUSCLES
    print(f"config        {config.name}  (muscle = {config.model.muscle}, integrator = {config.integrator.method})")
    print("switch times  " + "  ".join(f"{m} {t:.4f}" for m, t in zip(MUSCLES, result.switch_times)) + "  s")
    print(f"status        {result.status}")
    print(f"height        {result.height:.6f} m  ({result.height_above_standing:+.6f} m above upright standing)")
    print(f"take-off      {result.takeoff_time:.6f} s  (push-off {result.pushoff_from_switch:.4f} s from the first "
          f"switch, {result.pushoff_from_motion:.4f} s from motion onset)")
    print("CE work       " + "  ".join(f"{m} {w:.1f}" for m, w in zip(MUSCLES, result.ce_work)) + "  J")
    print(f"steps         {result.n_steps} accepted, {result.n_rejected} rejected, {result.n_rhs} rhs evaluations")


def _load(path, sets, extra: dict | None = None):
    """A config file with its --set overrides (then extra, e.g. from dedicated options) applied."""
    from .config import load_config, with_overrides
    config = load_config(path)
    overrides = dict(_overrides(sets), **(extra or {}))
    return with_overrides(config, overrides) if overrides else config


def cmd_simulate(args) -> int:
    """jumpopt simulate: one jump, a summary or JSON, optionally a trajectory and a figure."""
    from .simulate import Simulator
    overrides = {}
    if args.integrator:
        overrides["integrator.method"] = args.integrator
    if args.dt is not None:
        overrides["integrator.dt"] = args.dt
    if args.switch_mode:
        overrides["integrator.switch_mode"] = args.switch_mode
    config = _load(args.config, args.set, overrides)
    T = _floats(args.switch_times, 6, "--switch-times") if args.switch_times else None
    if args.plot:
        require("matplotlib", "--plot")   # before a possibly long simulation
    sim = Simulator(config)
    result = sim.run(T, record=bool(args.out or args.plot))
    if args.out:
        from .io import write_parquet_atomic
        write_parquet_atomic(args.out, result.trajectory)
    if args.plot:
        from .analysis.figures import plot_jump
        from .model.params import SP_L
        plot_jump(result.trajectory, sim.arrays.sp[SP_L:SP_L + 4], args.plot,
                  title=f"{config.name}: {result.height:.4f} m ({result.status})")
    if args.json:
        print(json.dumps(result.scalars()))
    else:
        _print_summary(result, config)
        if args.out:
            print(f"trajectory    {args.out}")
        if args.plot:
            print(f"figure        {args.plot}")
    return 0


def cmd_fit_fv(args) -> int:
    """jumpopt fit-fv: fit f1, g2, g3 of the Huxley CE to the Hill force-velocity curve."""
    import numpy as np

    from .crossbridge import fit_rates, plot_fv
    config = _load(args.config, args.set)  # validates the config; the Hill target uses its defaults (docs/model.md §11.4 (A.11))
    if args.plot:
        require("matplotlib", "--plot")
    if not 0.0 <= args.eps < 0.5:       # the range of [huxley] eps (0: the unsmoothed rates, docs/model.md §11.4)
        raise JumpoptError(f"--eps: expected a smoothing half-width in [0, 0.5) h, got {args.eps!r}")
    if not (args.v_min < args.v_max and args.n_points >= 2):
        raise JumpoptError(f"--v-min/--v-max/--n-points: expected v_min < v_max and at least 2 points, got "
                           f"{args.v_min!r}, {args.v_max!r}, {args.n_points!r}")
    grid = np.linspace(args.v_min, args.v_max, args.n_points)
    if args.ce == "biophysical":
        return _fit_fv_biophysical(args, config, grid)
    fit = fit_rates(v_grid=grid, eps=args.eps)
    out = {"f1": fit.f1, "g2": fit.g2, "g3": fit.g3, "rms": fit.rms, "eps": fit.eps}
    if args.plot:
        plot_fv(fit, args.plot)
        out["plot"] = str(args.plot)
    if args.json:
        print(json.dumps(out))
    else:
        print(f"f1 {fit.f1:.1f} 1/s   g2 {fit.g2:.1f} 1/s   g3 {fit.g3:.1f} 1/s   RMS misfit {fit.rms:.4f} F0")
    return 0


def _fit_fv_biophysical(args, config, grid) -> int:
    """jumpopt fit-fv --ce biophysical: fit the biophysical rates (f, k11, k21, k22 by default) to the Hill F-v."""
    import dataclasses

    from .biophysical_fit import Rates, fit_rates, plot_fit
    from .simulate.ce_biophysical_dm import load_bp
    free = tuple(k.strip() for k in args.free.split(",") if k.strip())
    allowed = ("f", "w", "k11", "k12", "k21", "k22")
    bad = [k for k in free if k not in allowed]
    if bad or not free:
        raise JumpoptError(f"--free: expected a comma-separated list of {', '.join(allowed)}, got {args.free!r}")
    bc = config.biophysical
    if bc.thick != "non-conserving":
        raise JumpoptError(f"biophysical.thick: the steady F-v fit supports only 'non-conserving', got {bc.thick!r}")
    base = Rates(**{k: getattr(bc, k) for k in allowed})
    bp = load_bp(config)
    fit = fit_rates(bp, v_grid=grid, ca=bc.ca, free=free, base=base)
    out = dict(dataclasses.asdict(fit.rates), rms=fit.rms, max_abs=fit.max_abs, v_max_abs=fit.v_max_abs,
               free=list(free))
    out = {k: float(v) if k != "free" else v for k, v in out.items()}
    if args.plot:
        plot_fit(fit, bp, args.plot, ca=bc.ca)
        out["plot"] = str(args.plot)
    if args.json:
        print(json.dumps(out))
    else:
        r = fit.rates
        print(f"f {r.f:.3f} 1/s   w {r.w:.4g} h   k11 {r.k11:.3f} 1/s   k12 {r.k12:.4g} 1/h   k21 {r.k21:.3f} 1/s   "
              f"k22 {r.k22:.5g} 1/h")
        print(f"RMS misfit {fit.rms:.4f} F0, largest {fit.max_abs:.4f} F0 at v = {fit.v_max_abs:g} lce_opt/s")
    return 0


def cmd_fit_hill(args) -> int:
    """jumpopt fit-hill: F-L, steady F-v and F-pCa of a biophysical parameter set, and Hill forms fitted to them."""
    from .biophysical_fit import curves_table, fit_hill, hill_curves, plot_curves
    from .io import write_text_atomic
    from .model.biophysical import load_params
    bp = load_params(args.params)
    curves = hill_curves(bp)
    status = curves.pop("status")
    hill = fit_hill(curves)
    if args.out:
        write_text_atomic(args.out, curves_table(curves).to_csv(index=False))
    if args.plot:
        plot_curves(curves, hill, args.plot)
    if args.json:
        out = dict(curves, hill=hill)
        if status != "ok":
            out["status"] = status
        print(json.dumps(out))
    else:
        h = hill
        print(f"F-L   parabola fmax {h['fl']['fmax']:.4f} F0, centre {h['fl']['x0']:+.4f} L0, half-width "
              f"{h['fl']['width']:.4f} L0 (largest residual {h['fl']['max_residual']:.4f} F0)")
        print(f"F-v   arel {h['fv']['arel']:.4f}, brel {h['fv']['brel']:.4f} L0/s, fasympt {h['fv']['fasympt']:.4f}, "
              f"slopfac {h['fv']['slopfac']:.4f} (largest residual {h['fv']['max_residual']:.4f})")
        print(f"F-pCa n {h['fpca']['n']:.3f}, pCa50 {h['fpca']['pca50']:.4f}, floor {h['fpca']['floor']:.4f} "
              f"(largest residual {h['fpca']['max_residual']:.4f})")
        if status != "ok":
            print(f"status {status}")
    return 0


def _overrides(pairs) -> dict:
    """Parse --set key=value items (values as TOML, bare words as strings)."""
    from .config import parse_value
    out = {}
    for item in pairs or ():
        key, sep, text = item.partition("=")
        if not sep or not key.strip():
            raise JumpoptError(f"--set: expected key=value, got {item!r}")
        out[key.strip()] = parse_value(text.strip())
    return out


def _resume_command(args) -> str:
    """The command line that resumes this optimisation."""
    import shlex
    argv = ["jumpopt", "optimize", str(args.config)]
    for item in args.set or ():
        argv += ["--set", item]
    for flag, value in (("--optimizer", args.optimizer), ("--seed", args.seed),
                        ("--max-evaluations", args.max_evaluations), ("--name", args.name),
                        ("--runs-dir", args.runs_dir), ("--executor", args.executor), ("--workers", args.workers),
                        ("--scheduler", args.scheduler)):
        if value is not None:
            argv += [flag, str(value)]
    if args.no_progress:
        argv.append("--no-progress")
    return shlex.join(argv + ["--resume"])


def _print_optimize_summary(summary: dict) -> None:
    """Human-readable summary of an optimisation."""
    from .config import MUSCLES
    best = summary["best"]
    print(f"run dir       {summary['run_dir']}  (config_hash {summary['config_hash']})")
    print(f"stopped       {summary['stop_reason']} after {summary['generations']} generations, "
          f"{summary['simulations']} simulations ({summary['cache_hits']} cache hits)")
    restarts = summary.get("restarts") or []
    print(f"optimizer     {summary.get('optimizer', 'ga')}" + (f"  ({len(restarts)} restart(s) from a new random mean)"
                                                              if restarts else ""))
    if best:
        print(f"best height   {best['height']:.6f} m  ({best['status']}, "
              f"found in generation {best['found_in_generation']})")
        print("switch times  " + "  ".join(f"{m} {best['switch_times'][m]:.4f}" for m in MUSCLES) + "  s")
        if "switch_times_before_takeoff" in best:
            print("before t-off  " + "  ".join(f"{m} {best['switch_times_before_takeoff'][m]:.4f}" for m in MUSCLES)
                  + "  s")
        print(f"take-off      {best['takeoff_time']:.6f} s  (push-off {best['pushoff_from_switch']:.4f} s from the "
              f"first switch, {best['pushoff_from_motion']:.4f} s from motion onset)")
    rate = summary["simulations_per_second"]
    print(f"wall time     {summary['wall_seconds']:.1f} s  ({summary['new_simulations']} new simulations, "
          f"{rate or 0:.0f}/s on {summary['workers']} {summary['executor']} worker(s))")


def cmd_optimize(args) -> int:
    """jumpopt optimize: run (or resume) the optimiser of a config in its run directory."""
    from .config import load_config, with_overrides
    from .runner import RunDir, RunInterrupted, optimize, run_path
    config = load_config(args.config)
    overrides = _overrides(args.set)
    for key, value in (("optimizer.method", args.optimizer), ("optimizer.seed", args.seed),
                       ("optimizer.max_evaluations", args.max_evaluations), ("run.name", args.name),
                       ("run.runs_dir", args.runs_dir), ("run.workers", args.workers), ("run.scheduler", args.scheduler)):
        if value is not None:
            overrides[key] = value
    if args.executor is not None:
        overrides["run.executor"] = args.executor
    elif args.scheduler:
        overrides["run.executor"] = "dask"
    if args.no_progress:
        overrides["run.progress"] = False
    if overrides:
        config = with_overrides(config, overrides)
    try:
        summary = optimize(config, resume=args.resume, allow_code_change=args.allow_code_change)
    except KeyboardInterrupt as exc:
        path = exc.run_dir if isinstance(exc, RunInterrupted) else run_path(config)
        if RunDir(path).stored_hash() is None:
            print("jumpopt: interrupted before the run started; nothing was written", file=sys.stderr)
        else:
            done = RunDir(path).committed_generations()
            print(f"jumpopt: interrupted; {path} holds {done} complete generation(s). Resume with:\n"
                  f"  {_resume_command(args)}", file=sys.stderr)
        return 130
    if args.json:
        print(json.dumps(summary))
    else:
        _print_optimize_summary(summary)
    return 0


def cmd_study(args) -> int:
    """jumpopt study convergence|accuracy|optimizers: the solver and optimiser studies (table + figure)."""
    import pandas as pd

    from . import studies
    require("matplotlib", f"study {args.study}")   # its figure; checked before the study runs
    out_dir = Path(args.out)
    if args.study == "optimizers":
        from .config import with_overrides
        if args.seeds < 1 or args.max_evaluations < 1:
            raise JumpoptError(f"--seeds and --max-evaluations: expected positive integers, got {args.seeds} and "
                               f"{args.max_evaluations}")
        config = _load(args.config, args.set)
        overrides = {k: v for k, v in (("run.executor", args.executor), ("run.workers", args.workers)) if v is not None}
        if overrides:
            config = with_overrides(config, overrides)
        def partial(runs):      # after every run: the per-seed table so far (an interrupted study keeps it)
            studies.save_table(runs, out_dir, "optimizers_runs")
        summary, runs = studies.optimizer_study(config, seeds=args.seeds, max_evaluations=args.max_evaluations,
                                                progress=not args.no_progress, on_run=partial)
        paths = studies.save_study(summary, out_dir, "optimizers", studies.plot_optimizers)
        runs_path = studies.save_table(runs, out_dir, "optimizers_runs")
        with pd.option_context("display.width", 200, "display.max_columns", 30, "display.precision", 6):
            print(summary.to_string(index=False))
        print(f"table         {paths[0]}\nper seed      {runs_path}\nfigure        {paths[1]}")
        return 0
    if args.study == "convergence":
        config = _load(args.config, args.set)
        table = studies.convergence_study(config, progress=not args.no_progress)
        paths = studies.save_study(table, out_dir, "convergence", studies.plot_convergence)
        cols = ["study", "dx", "dt", "bins_per_muscle", "height", "height_error", "takeoff_time", "takeoff_error",
                "balance_max", "status", "seconds"]
    else:
        unknown = [p for p in args.only or [] if p not in studies.PATTERNS]
        if unknown:     # checked here, not by argparse, so that parsing imports no study (it compiles kernels)
            raise JumpoptError(f"--only: unknown pattern {unknown[0]!r} (expected some of {', '.join(studies.PATTERNS)})")
        reference = _load(args.reference, args.set)
        solvers = {c.model.muscle: c for c in (_load(path, args.set) for path in args.solvers)}
        patterns = {k: v for k, v in studies.PATTERNS.items() if not args.only or k in args.only}
        for i, text in enumerate(args.pattern or []):
            patterns[f"X{i + 1}"] = tuple(_floats(text, 6, "--pattern"))
        table = studies.accuracy_study(reference, solvers, patterns, progress=not args.no_progress)
        paths = studies.save_study(table, out_dir, "accuracy", studies.plot_accuracy)
        cols = ["pattern", "solver", "status_ref", "status", "height_ref", "dheight", "dtakeoff", "max_dF", "seconds"]
    with pd.option_context("display.width", 200, "display.max_columns", 30):
        print(table[cols].to_string(index=False))
    print(f"table         {paths[0]}\nfigure        {paths[1]}")
    return 0


def cmd_reproduce(args) -> int:
    """jumpopt reproduce: the 2019 study (both models, reference solver, crossing over, gap rows, report)."""
    from .reproduce import StudySpec, StudyStopped, run_study
    require("matplotlib", "reproduce")   # the report's figures; checked before the study runs
    spec = {"name": args.name, "runs_dir": args.runs_dir, "seeds": args.seeds, "gap_evaluations": args.gap_evaluations,
            "progress": not args.no_progress}
    for model in ("hill", "huxley"):
        spec[f"{model}_optimizer"] = getattr(args, f"{model}_optimizer") or args.optimizer
        budget = getattr(args, f"{model}_max_evaluations") or args.max_evaluations
        if budget is not None:
            spec[f"{model}_max_evaluations"] = budget
        if getattr(args, f"{model}_config"):
            spec[f"{model}_config"] = str(Path(getattr(args, f"{model}_config")).resolve())
    for key in ("workers", "executor"):
        if getattr(args, key) is not None:
            spec[key] = getattr(args, key)
    spec = StudySpec(**spec)
    try:
        report = run_study(spec, resume=args.resume, allow_code_change=args.allow_code_change,
                           stop_after_runs=args.stop_after_runs)
    except (KeyboardInterrupt, StudyStopped) as exc:
        print(f"jumpopt: {'interrupted' if isinstance(exc, KeyboardInterrupt) else exc}; continue the study with "
              f"the same options and --resume", file=sys.stderr)
        return 130
    if args.json:
        print(json.dumps(report))
    else:
        with open(report["report"]) as fh:
            print(fh.read())
    return 0


def _plot_fibre(report: dict, traj, path) -> None:
    """Force against time (stretch) or the protocol's curve, with the length path; saved to path."""
    from .analysis.figures import _pyplot
    plt = _pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    if report["protocol"] == "stretch":
        t0 = traj["t"].to_numpy()
        axes[0].plot(t0, traj["force"])
        moving = t0[traj["velocity"].to_numpy() != 0.0]
        if moving.size:
            axes[0].set_xlim(moving[0] - 0.1, moving[-1] + 0.5)
        axes[0].set_xlabel("t (s)")
        axes[1].plot(traj["length"], traj["force"])
        axes[1].set_xlabel("length (L0)")
    else:
        axes[0].plot(report["x"], report["force"], "o-")
        axes[0].set_xlabel({"isometric": "length (L0)", "fv": "velocity (L0/s)"}.get(report["protocol"],
                           "pCa" if report["ce"].startswith("biophysical") else "activation"))
        for case, part in traj.groupby("case"):
            axes[1].plot(part["t"], part["force"], lw=0.8)
        axes[1].set_xlabel("t (s)")
    for ax in axes:
        ax.set_ylabel("force (F0)")
    fig.suptitle(f"{report['ce']}: {report['protocol']}")
    fig.tight_layout()
    from .io import write_figure_atomic
    write_figure_atomic(path, fig, dpi=120)
    plt.close(fig)


def cmd_fibre(args) -> int:
    """jumpopt fibre: one fibre protocol for one CE model (table, JSON, parquet trajectory, figure)."""
    from .config import load_fibre_config
    from .fibre import PROTOCOLS, check_ce, run_protocol
    from .model.biophysical import load_params
    if args.protocol not in PROTOCOLS:
        raise JumpoptError(f"protocol: unknown protocol {args.protocol!r} (expected one of {', '.join(PROTOCOLS)})")
    check_ce(args.ce)
    overrides = _overrides(args.set)
    if args.muscle:
        overrides["muscle"] = args.muscle
    if args.lengths:
        overrides["protocol.lengths"] = [float(v) for v in _floats(args.lengths, len(args.lengths.split(",")),
                                                                     "--lengths")]
    fc = load_fibre_config(args.config, overrides)
    bp = load_params(args.params) if args.ce.startswith("biophysical") else None
    full, traj, status = run_protocol(args.protocol, args.ce, fc, bp)
    keys = ("ce", "protocol", "isometric_force", "peak_force", "srs", "srs_repeat") if args.protocol == "stretch" \
        else ("ce", "protocol", "x", "force")
    report = dict(full) if args.details else {k: full[k] for k in keys}
    if status != "ok":
        report["status"] = status
    if args.out:
        from .io import write_parquet_atomic
        write_parquet_atomic(args.out, traj)
    if args.plot:
        _plot_fibre(full, traj, args.plot)
    if args.json:
        print(json.dumps(report))
    else:
        print(f"ce {args.ce}   protocol {args.protocol}   status {status}")
        if args.protocol == "stretch":
            for key, value in full.items():
                if isinstance(value, float):
                    print(f"{key:16s} {value:.6f}")
        else:
            for x, f in zip(report["x"], report["force"]):
                print(f"{x:10.4f}  {f:.6f}")
    return 0


def _add_set(parser, what: str = "the config") -> None:
    """The --set KEY=VALUE option shared by every subcommand that reads a config."""
    parser.add_argument("--set", action="append", metavar="KEY=VALUE",
                        help=f"override a field of {what}, e.g. integrator.dt=2e-5 (repeatable)")


def _plot_pendulum(report: dict, traj, path) -> None:
    """Shank angle against time for the conditions run (the tutorial's Fig 2.4); saved to path."""
    from .analysis.figures import _pyplot
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7, 4))
    for cond, part in traj.groupby("condition", sort=False):
        fse = report[cond]["fse_deg"] if cond in report else report["fse_deg"]
        ax.plot(part["t"], part["shank_angle"], lw=1.2, label=f"{cond} (FSE {fse:.1f} deg)")
    ax.set_xlim(0, float(traj["t"].max()))
    ax.set_ylim(-160, 0)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("shank angle (deg)")
    title = report["ce"] + (f": delta FSE {report['delta_fse_deg']:.2f} deg" if "delta_fse_deg" in report else "")
    ax.set_title(title)
    ax.legend(loc="lower right")
    fig.tight_layout()
    from .io import write_figure_atomic
    write_figure_atomic(path, fig, dpi=120)
    plt.close(fig)


def cmd_pendulum(args) -> int:
    """jumpopt pendulum: the pendulum test for one CE and one or both conditions (JSON, parquet, figure)."""
    from .pendulum import check_ce, check_condition, load_pendulum_config, run
    check_condition(args.condition)
    pc = load_pendulum_config(args.config, _overrides(args.set))
    ce = args.ce or pc.ce
    check_ce(ce)
    report, traj, status = run(pc, ce, args.condition)
    if status != "ok":
        report["status"] = status
    if args.out:
        from .io import write_parquet_atomic
        write_parquet_atomic(args.out, traj)
    if args.plot:
        _plot_pendulum(report, traj, args.plot)
    if args.json:
        print(json.dumps(report))
    else:
        print(f"ce {ce}   config {pc.name}   status {status}")
        rows = [(c, report[c]) for c in ("regular", "premovement") if c in report] or [(report["condition"], report)]
        for cond, r in rows:
            print(f"{cond:12s} FSE {r['fse_deg']:8.3f} deg   first minimum {r['first_min_deg']:8.3f} deg "
                  f"at {r['first_min_time']:.4f} s")
        if "delta_fse_deg" in report:
            print(f"delta FSE    {report['delta_fse_deg']:.3f} deg")
    return 0


def cmd_pendulum_fit(args) -> int:
    """jumpopt pendulum-fit: fit the biophysical-dm rates to the Hill F-v and the SRS ratio (scipy)."""
    from .pendulum import fit
    free = tuple(k.strip() for k in args.free.split(",") if k.strip())
    bad = [k for k in free if k not in fit.BOUNDS]
    if bad or not free:
        raise JumpoptError(f"--free: expected names from {', '.join(fit.BOUNDS)}, got {args.free!r}")
    result = fit.fit(free)
    if args.json:
        print(json.dumps(result))
    else:
        for key, value in result.items():
            print(f"{key:10s} {value}")
    return 0


def cmd_bench(args) -> int:
    """jumpopt bench: per-model speed on one jump, GA throughput and compile time (docs/model.md §8)."""
    from . import bench
    models = [m.strip() for m in args.models.split(",") if m.strip()] if args.models else None
    if args.repeats < 1:
        raise JumpoptError(f"--repeats: expected a positive integer, got {args.repeats}")
    report = bench.run_bench(models, args.repeats, ga=not args.no_ga, compile_time=not args.no_compile)
    print(json.dumps(report, indent=2) if args.json else bench.format_report(report))
    return 0


def cmd_compile(args) -> int:
    """jumpopt compile: fill the Numba cache with the configs' kernels (none given: every jump kernel), over processes."""
    import os

    from .simulate.precompile import all_jump_configs, precompile
    workers = args.workers if args.workers is not None else (os.cpu_count() or 1)
    if workers < 1:
        raise JumpoptError(f"--workers: expected a positive integer, got {workers}")
    configs = [_load(p, args.set) for p in args.configs] if args.configs else None
    if configs is None and args.set:
        from .config import with_overrides
        configs = [with_overrides(c, _overrides(args.set)) for c in all_jump_configs()]
    where = os.environ.get("NUMBA_CACHE_DIR") or "the package's __pycache__ folders"
    if not args.json:
        print(f"compiling on {workers} process(es) into {where}", file=sys.stderr, flush=True)
    def progress(label, seconds, done, total):
        if not args.json:
            print(f"[{done}/{total}] {label:26s} {seconds:6.1f} s", file=sys.stderr, flush=True)
    report = precompile(configs, workers, progress)
    print(json.dumps(report) if args.json else
          f"{len(report['units'])} compile units in {report['wall_s']:.1f} s on {report['workers']} process(es)")
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with all sub-commands."""
    parser = _Parser(prog="jumpopt", description="Squat-jump simulation and optimisation.")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    p = sub.add_parser("simulate", help="simulate one jump")
    p.add_argument("config", help="experiment config (TOML)")
    p.add_argument("--switch-times", metavar="T1,...,T6",
                   help="six switch times in s (sol gas vas rec glu ham), e.g. --switch-times -0.01,0.05,0,0.03,0,0.02")
    p.add_argument("--integrator", choices=("heun", "adaptive"))
    p.add_argument("--dt", type=float, help="Heun step (s)")
    p.add_argument("--switch-mode", choices=("stage", "breakpoint"))
    p.add_argument("--out", type=_out_file, help="write the trajectory as parquet")
    p.add_argument("--plot", type=_out_figure,
                   help="draw stick figures, GRF and muscle forces (PNG; a .pdf, .svg, ... suffix: that format)")
    p.add_argument("--json", action="store_true", help="print the result's scalar fields as one JSON object")
    _add_set(p)
    p.set_defaults(func=cmd_simulate)

    p = sub.add_parser("fit-fv", help="fit the Huxley rates f1, g2, g3 to the Hill F-v curve")
    p.add_argument("config")
    p.add_argument("--plot", type=_out_figure, help="draw Hill vs Huxley F-v (the 2019 paper's Fig. 1)")
    p.add_argument("--json", action="store_true")
    p.add_argument("--eps", type=float, default=0.05, help="smoothing half-width (h)")
    p.add_argument("--v-min", type=float, default=-12.0, help="lowest velocity (lce_opt/s)")
    p.add_argument("--v-max", type=float, default=8.0, help="highest velocity (lce_opt/s)")
    p.add_argument("--n-points", type=int, default=41, help="number of velocities")
    _add_set(p)
    p.add_argument("--ce", choices=("huxley", "biophysical"), default="huxley",
                   help="CE whose rates are fitted (biophysical: the [biophysical] section's set, steady full model)")
    p.add_argument("--free", default="f,k11,k21,k22", help="biophysical: the rates to fit (of f, w, k11, k12, k21, k22)")
    p.set_defaults(func=cmd_fit_fv)

    p = sub.add_parser("fit-hill", help="Hill curves (F-L, steady F-v, F-pCa) from a biophysical parameter set")
    p.add_argument("--params", default="tutorial", help="parameter set: tutorial or a TOML file")
    p.add_argument("--out", type=_out_file, help="write the curves as a CSV table (curve, x, force, force_norm)")
    p.add_argument("--plot", type=_out_figure,
                   help="draw the curves and the fitted Hill forms (PNG; a .pdf, .svg, ... suffix: that format)")
    p.add_argument("--json", action="store_true", help="print the curves and the fitted parameters as JSON")
    p.set_defaults(func=cmd_fit_hill)

    p = sub.add_parser("optimize", help="find the switch times of the highest jump (GA or CMA-ES); resumable")
    p.add_argument("config", help="experiment config (TOML) with [optimizer] and [ga] or [cma] sections")
    p.add_argument("--optimizer", choices=("ga", "cma"), help="the optimiser (optimizer.method)")
    p.add_argument("--seed", type=int, help="the run's seed (optimizer.seed)")
    p.add_argument("--max-evaluations", type=int, metavar="N", help="simulation budget (optimizer.max_evaluations)")
    p.add_argument("--workers", type=int, help="worker processes (run.workers; 0: all CPUs)")
    p.add_argument("--executor", help="serial, process or dask (run.executor)")
    p.add_argument("--scheduler", metavar="ADDRESS", help="Dask scheduler address (run.scheduler; implies dask)")
    p.add_argument("--resume", action="store_true", help="continue the run in the run directory")
    p.add_argument("--allow-code-change", action="store_true",
                   help="with --resume: continue a run made by other code (version, commit, dirty state); logged")
    p.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a config field, e.g. ga.population=50")
    p.add_argument("--name", help="run directory name (run.name; default: the config's name)")
    p.add_argument("--runs-dir", type=_out_folder, help="folder of run directories (run.runs_dir; default: runs)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    p.set_defaults(func=cmd_optimize)

    p = sub.add_parser("study", help="numerical studies of the cross-bridge solvers and of the optimisers")
    studies_sub = p.add_subparsers(dest="study", required=True, parser_class=_Parser)
    q = studies_sub.add_parser("convergence", help="reference Huxley solver: one jump against dx and dt")
    q.add_argument("config", help="a config with muscle = 'huxley' (e.g. configs/huxley.toml)")
    q.add_argument("--out", type=_out_folder, default="runs/studies", help="folder for convergence.parquet and .png")
    q.add_argument("--no-progress", action="store_true")
    _add_set(q)
    q.set_defaults(func=cmd_study)
    q = studies_sub.add_parser("optimizers", help="GA, CMA-ES and differential evolution at equal simulation budgets")
    q.add_argument("config", help="experiment config (TOML), e.g. configs/hill.toml")
    q.add_argument("--seeds", type=int, default=5, help="seeds per optimiser (0 .. N-1)")
    q.add_argument("--max-evaluations", type=int, default=20000, metavar="N", help="simulations per run")
    q.add_argument("--executor", help="serial, process or dask (run.executor)")
    q.add_argument("--workers", type=int, help="worker processes (run.workers; 0: all CPUs)")
    q.add_argument("--out", type=_out_folder, default="runs/studies",
                   help="folder for optimizers.parquet, optimizers_runs.parquet, .png")
    q.add_argument("--no-progress", action="store_true")
    _add_set(q)
    q.set_defaults(func=cmd_study)
    q = studies_sub.add_parser("accuracy", help="fast CE solvers against the reference on P1, P4, P7 (+ --pattern)")
    q.add_argument("--reference", default="configs/huxley.toml")
    q.add_argument("--solvers", nargs="+", default=["configs/huxley-fast.toml", "configs/huxley-dm.toml"])
    q.add_argument("--pattern", action="append", metavar="T1,...,T6", help="another switch-time pattern (s)")
    q.add_argument("--only", nargs="+", metavar="P", help="use only these built-in patterns (P1, P4, P7)")
    q.add_argument("--out", type=_out_folder, default="runs/studies", help="folder for accuracy.parquet and .png")
    q.add_argument("--no-progress", action="store_true")
    _add_set(q, "the reference and every solver config")
    q.set_defaults(func=cmd_study)

    p = sub.add_parser("reproduce", help="the 2019 study: both models optimised, reference solver, crossing over, "
                                         "report with the table and Figs 1-7; resumable")
    p.add_argument("--name", default="paper", help="study directory name under --runs-dir (default paper)")
    p.add_argument("--runs-dir", type=_out_folder, default="runs", help="folder of studies (default runs)")
    p.add_argument("--optimizer", choices=("ga", "cma"), default="ga", help="optimiser of both models (default ga)")
    p.add_argument("--hill-optimizer", choices=("ga", "cma"), help="optimiser of the Hill model (overrides --optimizer)")
    p.add_argument("--huxley-optimizer", choices=("ga", "cma"), help="optimiser of the Huxley model")
    p.add_argument("--seeds", type=int, default=5, help="seeds per model (1 .. N; default 5)")
    p.add_argument("--max-evaluations", type=int, metavar="N", help="simulations per seed, both models (default 1e5)")
    p.add_argument("--hill-max-evaluations", type=int, metavar="N", help="simulations per Hill seed")
    p.add_argument("--huxley-max-evaluations", type=int, metavar="N", help="simulations per Huxley seed")
    p.add_argument("--gap-evaluations", type=int, default=300, metavar="N",
                   help="simulations of each residual-gap row's local re-optimisation (0: fixed pattern only)")
    p.add_argument("--hill-config", help="Hill config (default configs/paper/hill.toml)")
    p.add_argument("--huxley-config", help="Huxley config (default configs/paper/huxley-fast.toml)")
    p.add_argument("--workers", type=int, help="worker processes (run.workers; 0: all CPUs)")
    p.add_argument("--executor", choices=("serial", "process", "dask"), help="run.executor (default process)")
    p.add_argument("--resume", action="store_true", help="continue the study in runs/NAME")
    p.add_argument("--allow-code-change", action="store_true",
                   help="with --resume: continue runs made by other code (logged in each run's provenance)")
    p.add_argument("--stop-after-runs", type=int, help=argparse.SUPPRESS)   # test hook: stop after N runs
    p.add_argument("--no-progress", action="store_true", help="no progress output on stderr")
    p.add_argument("--json", action="store_true", help="print the table, bands and paths as one JSON object")
    p.set_defaults(func=cmd_reproduce)

    p = sub.add_parser("fibre", help="fibre protocols (isometric, fv, fpca, stretch) for one CE model")
    p.add_argument("protocol", help="isometric, fv, fpca or stretch")
    p.add_argument("config", nargs="?", help="fibre config (TOML with [protocol], [biophysical]); default: defaults")
    p.add_argument("--ce", required=True, help="CE model: hill, huxley, huxley-fast, huxley-dm, biophysical, biophysical-dm")
    p.add_argument("--params", default="tutorial", help="biophysical parameters: 'tutorial' or a TOML file")
    p.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a field, e.g. protocol.isi=0.1")
    p.add_argument("--muscle", help="jump muscle of the hill/huxley fibre (default vas)")
    p.add_argument("--lengths", metavar="L1,L2,...", help="isometric lengths (L0 from the reference length)")
    p.add_argument("--out", type=_out_file, help="write the trajectory as parquet")
    p.add_argument("--plot", type=_out_figure, help="draw the force (PNG; a .pdf, .svg, ... suffix: that format)")
    p.add_argument("--json", action="store_true", help="print the result as one JSON object")
    p.add_argument("--details", action="store_true", help="JSON: add the stretch onsets (stiffness, force, Q0)")
    p.set_defaults(func=cmd_fibre)

    p = sub.add_parser("pendulum", help="the pendulum test (leg drop) with Hill or biophysical muscles")
    p.add_argument("config", help="pendulum config (e.g. configs/pendulum-td.toml)")
    p.add_argument("--ce", help="CE model: hill or biophysical-dm (default: the config's ce)")
    p.add_argument("--condition", default="both", help="regular, premovement or both (default both)")
    p.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a field, e.g. activation=0.06")
    p.add_argument("--out", type=_out_file, help="write the release trajectories as parquet")
    p.add_argument("--plot", type=_out_figure,
                   help="draw the shank angle against time (PNG; a .pdf, .svg, ... suffix: that format)")
    p.add_argument("--json", action="store_true", help="print the result as one JSON object")
    p.set_defaults(func=cmd_pendulum)

    p = sub.add_parser("pendulum-fit", help="fit the pendulum's biophysical rates (F-v and SRS targets; scipy)")
    p.add_argument("--free", default="f,k11,k21,k22", help="free parameters, from f,k11,k21,k22,JF")
    p.add_argument("--json", action="store_true", help="print the result as one JSON object")
    p.set_defaults(func=cmd_pendulum_fit)

    p = sub.add_parser("compile", help="compile (or load) the Numba kernels ahead of use, over processes")
    p.add_argument("configs", nargs="*", metavar="CONFIG", help="jump configs (default: every jump kernel)")
    p.add_argument("--workers", type=int, default=None, help="processes (default: the machine's cores)")
    _add_set(p, "every config")
    p.add_argument("--json", action="store_true", help="print the result as one JSON object")
    p.set_defaults(func=cmd_compile)

    p = sub.add_parser("bench", help="speed: ms per jump of every CE model, GA throughput, compile time")
    p.add_argument("--models", metavar="M1,M2", help="hill-adaptive,hill-heun,huxley,huxley-fast,huxley-dm (default all)")
    p.add_argument("--repeats", type=int, default=11, help="timed runs per model (median; the reference: one)")
    p.add_argument("--no-ga", action="store_true", help="leave out the GA throughput")
    p.add_argument("--no-compile", action="store_true", help="leave out the cold compile (a fresh process)")
    p.add_argument("--json", action="store_true", help="print the report as one JSON object")
    p.set_defaults(func=cmd_bench)
    return parser


# a negative number or list of numbers (-0.01, -1e-5, -0.01,0.05,...), which argparse would read as an option
_NEGATIVE_VALUE = re.compile(r"^-\.?\d[\d.eE+,-]*$")


def _negative_values(argv: list[str]) -> list[str]:
    """`--opt -0.01,...` as `--opt=-0.01,...`, so that a value starting with a minus sign reaches its option."""
    out: list[str] = []
    for token in argv:
        if out and out[-1].startswith("--") and "=" not in out[-1] and _NEGATIVE_VALUE.match(token):
            out[-1] = f"{out[-1]}={token}"
        else:
            out.append(token)
    return out


def main(argv=None) -> int:
    """Entry point of the console script."""
    args = build_parser().parse_args(_negative_values(sys.argv[1:] if argv is None else list(argv)))
    try:
        return args.func(args)
    except JumpoptError as exc:
        print(f"jumpopt: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("jumpopt: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        # the reader of the output left (`jumpopt simulate ... | head`): stop quietly, as a shell tool does, and keep
        # Python's exit-time flush of stdout from raising again
        import os
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 141                     # 128 + SIGPIPE


if __name__ == "__main__":
    sys.exit(main())
