"""The `jumpopt` command line: parses arguments and calls the library, nothing else.

Every user error (a bad config, a missing file, a malformed option) is printed as one line on
stderr and exits with code 2, without a traceback.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from .errors import JumpoptError


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors and exit code 2."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message}\n")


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
    print(f"switch times  " + "  ".join(f"{m} {t:.4f}" for m, t in zip(MUSCLES, result.switch_times)) + "  s")
    print(f"status        {result.status}")
    print(f"height        {result.height:.6f} m  ({result.height_above_standing:+.6f} m above upright standing)")
    print(f"take-off      {result.takeoff_time:.6f} s  (push-off {result.pushoff_from_switch:.4f} s from the first "
          f"switch, {result.pushoff_from_motion:.4f} s from motion onset)")
    print(f"CE work       " + "  ".join(f"{m} {w:.1f}" for m, w in zip(MUSCLES, result.ce_work)) + "  J")
    print(f"steps         {result.n_steps} accepted, {result.n_rejected} rejected, {result.n_rhs} rhs evaluations")


def cmd_simulate(args) -> int:
    """jumpopt simulate: one jump, a summary or JSON, optionally a trajectory and a figure."""
    from .config import load_config, with_overrides
    from .simulate import Simulator
    config = load_config(args.config)
    overrides = {}
    if args.integrator:
        overrides["integrator.method"] = args.integrator
    if args.dt is not None:
        overrides["integrator.dt"] = args.dt
    if args.switch_mode:
        overrides["integrator.switch_mode"] = args.switch_mode
    if overrides:
        config = with_overrides(config, overrides)
    T = _floats(args.switch_times, 6, "--switch-times") if args.switch_times else None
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
    from .config import load_config
    from .crossbridge import fit_rates, plot_fv
    load_config(args.config)  # validates the config; the Hill target uses its defaults (crossbridge.md A.11)
    grid = np.linspace(args.v_min, args.v_max, args.n_points)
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


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with all sub-commands."""
    parser = _Parser(prog="jumpopt", description="Squat-jump simulation and optimisation.")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    p = sub.add_parser("simulate", help="simulate one jump")
    p.add_argument("config", help="experiment config (TOML)")
    p.add_argument("--switch-times", metavar="T1,...,T6", help="six switch times in s (sol gas vas rec glu ham)")
    p.add_argument("--integrator", choices=("heun", "adaptive"))
    p.add_argument("--dt", type=float, help="Heun step (s)")
    p.add_argument("--switch-mode", choices=("stage", "breakpoint"))
    p.add_argument("--out", type=Path, help="write the trajectory as parquet")
    p.add_argument("--plot", type=Path, help="draw stick figures, GRF and muscle forces (PNG)")
    p.add_argument("--json", action="store_true", help="print the result's scalar fields as one JSON object")
    p.set_defaults(func=cmd_simulate)

    p = sub.add_parser("fit-fv", help="fit the Huxley rates f1, g2, g3 to the Hill F-v curve")
    p.add_argument("config")
    p.add_argument("--plot", type=Path, help="draw Hill vs Huxley F-v (the 2019 paper's Fig. 1)")
    p.add_argument("--json", action="store_true")
    p.add_argument("--eps", type=float, default=0.05, help="smoothing half-width (h)")
    p.add_argument("--v-min", type=float, default=-12.0, help="lowest velocity (lce_opt/s)")
    p.add_argument("--v-max", type=float, default=8.0, help="highest velocity (lce_opt/s)")
    p.add_argument("--n-points", type=int, default=41, help="number of velocities")
    p.set_defaults(func=cmd_fit_fv)
    return parser


def main(argv=None) -> int:
    """Entry point of the console script."""
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except JumpoptError as exc:
        print(f"jumpopt: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("jumpopt: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
