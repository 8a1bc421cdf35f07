"""`jumpopt reproduce`: the 2019 study (van Soest, Casius & Lemaire 2019) as one resumable study (docs/model.md §16).

A study lives in ``<runs_dir>/<name>/``::

    study.json                  the study's settings (checked on --resume) and the code that started it
    hill-s1/ ... huxley-s1/     one ordinary run directory per model and seed (`jumpopt.runner.optimize`)
    stages/optima.json          the best seed of each model re-simulated (CE work, heights above standing)
    stages/reference.json       the Huxley optimum re-simulated by the reference solver (+ trajectory, n(x, t))
    stages/crossover.json       each optimum's switch times simulated on the other model
    stages/gap-control.json     the gap rows' control: the local re-optimisation with nothing changed
    stages/gap-<detail>.json    the residual-gap rows: one paper-unspecified detail changed (fixed pattern and
                                a short local CMA-ES re-optimisation)
    report.md, table.json, fig1_fv.png ... fig7_nx.png

Every stage writes its file atomically when it is complete; `--resume` skips what is complete, resumes the run
that was cut short and starts what is missing, so a study stopped anywhere ends as one run straight through.
"""
from __future__ import annotations

import dataclasses
import json
import math
import os
import platform
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from .config import MUSCLES, Config, load_config, with_overrides
from .errors import JumpoptError, RunDirError
from .io import check_writable, read_parquet, write_json_atomic, write_parquet_atomic, write_text_atomic

CONFIG_DIR = Path(__file__).resolve().parents[1] / "configs" / "paper"
MODELS = ("hill", "huxley")
OPTIMIZERS = ("ga", "cma")

# The 2019 paper's numbers (van Soest, Casius & Lemaire 2019, §3; docs/model.md §16).
PAPER = {"height": {"hill": 1.516, "huxley": 1.508}, "above_standing": {"hill": 0.435, "huxley": 0.427},
         "pushoff": {"hill": 0.294, "huxley": 0.295}, "spread": 0.001, "crossover_loss": 0.005,
         "difference": -0.008}

# The issue's acceptance bands (m, s), checked in the report.
BANDS = (("Hill optimum within 2.5 mm of 1.516 m", "hill_height", 1.516 - 0.0025, 1.516 + 0.0025),
         ("five Hill seeds within 1 mm", "hill_spread", 0.0, 0.001),
         ("Hill push-off from the first switch within 10 ms of 0.294 s", "hill_pushoff", 0.284, 0.304),
         ("Huxley push-off from the first switch within 10 ms of 0.295 s", "huxley_pushoff", 0.285, 0.305),
         ("Hill optimum on Huxley: loss between 2 and 10 mm", "loss_hill_on_huxley", 0.002, 0.010),
         ("Huxley optimum on Hill: loss between 2 and 10 mm", "loss_huxley_on_hill", 0.002, 0.010),
         ("Huxley - Hill between -13 and -3 mm", "difference", -0.013, -0.003))


@dataclass(frozen=True)
class GapDetail:
    """One detail the 2019 paper leaves open: the config overrides of its alternative and why that value."""

    key: str
    detail: str
    default: str
    overrides: dict
    models: tuple
    why: str


# The residual-gap rows (docs/model.md §16.1): each alternative has a source; no default is changed.
GAP_DETAILS = (
    GapDetail("eps", "rate smoothing half-width eps", "0.05 h", {"huxley.eps": 0.1}, ("huxley",),
              "0.1 h: Lemaire's rateFunc_v2 smoothing (0.05 h is rateFunc_v5)"),
    GapDetail("g1", "detachment rate g1 on [0, 1] h", "0 1/s", {"huxley.g1": 200.0}, ("huxley",),
              "200 1/s: Lemaire's tutorial rates (f1 800, g1 200, g2 3000, g3 1400)"),
    GapDetail("sf", "scale factor sf = s/(2h)", "130 h/lce_opt", {"huxley.sf": 108.33}, ("huxley",),
              "108.33: h = 12 nm (the 2025 tutorial's gamma_L) instead of 10 nm"),
    GapDetail("coupling", "attachment factor a = q f_L", "a = q f_L (attachment only)", {}, ("huxley",),
              "no alternative in the kernels: the Huxley CE has one coupling (docs/model.md §11)"),
    GapDetail("pee", "parallel elastic element", "on", {"model.pee": False}, ("hill", "huxley"),
              "off: the paper does not say whether the PEE was in its velocity constraint"),
    GapDetail("grid", "bin-grid and lcerel bounds", "lcerel in (0.3, 1.8)",
              {"integrator.lcerel_min": 0.4, "integrator.lcerel_max": 1.6}, ("hill", "huxley"),
              "(0.4, 1.6): Lemaire's grid range (the reference solver's bins cover it)"),
    GapDetail("activation", "activation time constants tau_act, tau_deact", "0.080 s, 0.100 s",
              {"activation.tau_act": 0.079, "activation.tau_deact": 0.105}, ("hill", "huxley"),
              "0.079 s, 0.105 s: the fork of Lemaire's code (tau_deact acts only when STIM drops: never here)"),
)


@dataclass(frozen=True)
class StudySpec:
    """What a study runs (its science: compared on --resume); workers/executor/progress may change between calls."""

    name: str = "paper"
    runs_dir: str = "runs"
    seeds: int = 5
    hill_optimizer: str = "ga"
    huxley_optimizer: str = "ga"
    hill_max_evaluations: int = 100000
    huxley_max_evaluations: int = 100000
    hill_config: str = str(CONFIG_DIR / "hill.toml")
    huxley_config: str = str(CONFIG_DIR / "huxley-fast.toml")
    reference_dt: float = 1e-5           # s, Heun step of the reference solver (configs/huxley.toml)
    snapshot_every: int = 500            # reference solver steps between vasti n(x) snapshots (5 ms)
    gap_evaluations: int = 300           # simulations of each gap row's local re-optimisation (0: fixed pattern only)
    gap_box: float = 0.01                # s, half-width of the local re-optimisation's box around the optimum
    workers: int = field(default=0, compare=False)
    executor: str = field(default="process", compare=False)
    progress: bool = field(default=True, compare=False)

    def validate(self) -> None:
        """One-line errors naming the option."""
        if not self.name or "/" in self.name or self.name in (".", ".."):
            raise JumpoptError(f"--name: expected a directory name, got {self.name!r}")
        for opt, value in (("--seeds", self.seeds), ("--max-evaluations (hill)", self.hill_max_evaluations),
                           ("--max-evaluations (huxley)", self.huxley_max_evaluations)):
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise JumpoptError(f"{opt}: expected a positive integer, got {value!r}")
        if isinstance(self.gap_evaluations, bool) or not isinstance(self.gap_evaluations, int) or self.gap_evaluations < 0:
            raise JumpoptError(f"--gap-evaluations: expected a non-negative integer, got {self.gap_evaluations!r}")
        for opt, value in (("--hill-optimizer", self.hill_optimizer), ("--huxley-optimizer", self.huxley_optimizer)):
            if value not in OPTIMIZERS:
                raise JumpoptError(f"{opt}: expected one of {', '.join(OPTIMIZERS)}, got {value!r}")
        if self.workers < 0:
            raise JumpoptError(f"--workers: expected a non-negative integer, got {self.workers!r}")
        if self.executor not in ("serial", "process", "dask"):
            raise JumpoptError(f"--executor: expected one of serial, process, dask, got {self.executor!r}")

    def science(self) -> dict:
        """The fields compared on --resume."""
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self) if f.compare}

    def optimizer(self, model: str) -> str:
        return getattr(self, f"{model}_optimizer")

    def budget(self, model: str) -> int:
        return getattr(self, f"{model}_max_evaluations")

    @property
    def path(self) -> Path:
        return Path(self.runs_dir) / self.name


class StudyStopped(Exception):
    """Raised by `run_study` after ``stop_after_runs`` runs (a test hook: a study cut short between runs)."""


def _log(spec: StudySpec, text: str) -> None:
    """One progress line on stderr."""
    if spec.progress:
        print(f"[reproduce {time.strftime('%H:%M:%S')}] {text}", file=sys.stderr, flush=True)


# ---------------------------------------------------------------------------------------------
# configs

def base_config(spec: StudySpec, model: str) -> Config:
    """The paper config of a model (configs/paper/hill.toml or huxley-fast.toml)."""
    return load_config(spec.hill_config if model == "hill" else spec.huxley_config)


def run_config(spec: StudySpec, model: str, seed: int) -> Config:
    """The config of one optimisation: the paper config with the study's optimiser, seed, budget and run dir."""
    return with_overrides(base_config(spec, model), {
        "optimizer.method": spec.optimizer(model), "optimizer.seed": seed,
        "optimizer.max_evaluations": spec.budget(model), "run.runs_dir": str(spec.path),
        "run.name": f"{model}-s{seed}", "run.workers": spec.workers, "run.executor": spec.executor,
        "run.progress": spec.progress})


def reference_config(spec: StudySpec) -> Config:
    """The Huxley config solved by the reference scheme (configs/huxley.toml: moving bins, Heun), with n(x) snapshots."""
    return with_overrides(base_config(spec, "huxley"), {
        "model.muscle": "huxley", "integrator.method": "heun", "integrator.dt": spec.reference_dt,
        "integrator.switch_mode": "breakpoint", "huxley.snapshot_muscle": "vas",
        "huxley.snapshot_every": spec.snapshot_every})


def seeds(spec: StudySpec) -> list[int]:
    """The seeds of each model: 1 .. N."""
    return list(range(1, spec.seeds + 1))


# ---------------------------------------------------------------------------------------------
# the study

def _config_hashes(spec: StudySpec) -> dict:
    """The config hash of each model's paper config (what --resume compares, not the file's path)."""
    from .config import config_hash
    return {f"{m}_config_hash": config_hash(base_config(spec, m)) for m in MODELS}


def _open_study(spec: StudySpec, resume: bool) -> None:
    """Create the study directory, or check it against spec when resuming (never silently overwritten).

    On resume every setting must match study.json except the config paths, whose configs are compared by their
    hash (a checkout elsewhere resumes the study); each run directory checks its own config hash as well.
    """
    p, f = spec.path, spec.path / "study.json"
    if not resume:
        if p.exists():
            raise RunDirError(f"{p}: a study exists; add --resume to continue it, or choose another --name")
        try:
            check_writable(p, folder=True)
        except JumpoptError as exc:
            raise RunDirError(f"--runs-dir / --name: {exc}") from None
        p.mkdir(parents=True)
        from .runner import provenance
        write_json_atomic(f, {"spec": spec.science(), "configs": _config_hashes(spec),
                              "provenance": provenance.current(), "started": time.strftime("%Y-%m-%d %H:%M:%S")})
        return
    if not f.is_file():
        raise RunDirError(f"{p}: no study to resume (no study.json)")
    meta = json.loads(f.read_text())
    paths = {f"{m}_config" for m in MODELS}
    stored = {k: v for k, v in meta["spec"].items() if k not in paths}
    now = {k: v for k, v in json.loads(json.dumps(spec.science())).items() if k not in paths}
    if "configs" in meta:
        stored.update(meta["configs"])
        now.update(_config_hashes(spec))
    diff = [k for k in sorted(set(stored) | set(now)) if stored.get(k) != now.get(k)]
    if diff:
        k = diff[0]
        raise RunDirError(f"{p}: the study was started with {k} = {stored.get(k)!r}, not {now.get(k)!r}; "
                          f"resume it with the same options, or choose another --name")


def _run_finished(path: Path) -> bool:
    """True when the run directory holds a run that stopped by one of its rules."""
    from .runner import RunDir
    rd = RunDir(path)
    if rd.stored_hash() is None:
        return False
    ck = rd.read_checkpoint()
    return bool(ck and ck.get("stop_reason")) and rd.trajectory_file.is_file()


def _optimise(spec: StudySpec, allow_code_change: bool, stop_after_runs: int | None) -> None:
    """Every model and seed: start, resume or skip its run directory."""
    from .config import config_hash
    from .runner import RunDir, optimize
    done = 0
    for model in MODELS:
        for seed in seeds(spec):
            cfg = run_config(spec, model, seed)
            path = spec.path / cfg.run.name
            stored = RunDir(path).stored_hash()
            if stored is not None and stored != config_hash(cfg):
                raise RunDirError(f"{path}: holds a run of another config (config_hash {stored}, this study's "
                                  f"{config_hash(cfg)}); resume with the options and configs the study started with")
            if _run_finished(path):
                continue
            resume = RunDir(path).stored_hash() is not None
            _log(spec, f"{'resuming' if resume else 'starting'} {model} seed {seed} ({spec.optimizer(model)}, "
                       f"{spec.budget(model)} simulations) in {path}")
            s = optimize(cfg, resume=resume, allow_code_change=allow_code_change)
            _log(spec, f"{model} seed {seed}: {s['best']['height']:.6f} m after {s['simulations']} simulations, "
                       f"{s['wall_seconds']:.0f} s")
            done += 1
            if stop_after_runs is not None and done >= stop_after_runs:
                raise StudyStopped(f"stopped after {done} run(s)")


def _stage(spec: StudySpec, name: str, make) -> dict:
    """The stage's JSON: read when complete, else made by make() and written atomically."""
    path = spec.path / "stages" / f"{name}.json"
    if path.is_file():
        return json.loads(path.read_text())
    _log(spec, f"stage {name}")
    data = make()
    write_json_atomic(path, data)
    return data


def load_runs(spec_or_path) -> pd.DataFrame:
    """One row per optimisation run of a study: model, seed, height, push-off, simulations, wall time, switch times."""
    from .analysis.runs import load_run
    path = spec_or_path.path if isinstance(spec_or_path, StudySpec) else Path(spec_or_path)
    rows = []
    for model in MODELS:
        for d in sorted(path.glob(f"{model}-s*"), key=lambda p: int(p.name.rsplit("s", 1)[1])):
            run = load_run(d)
            b = run.best
            rows.append({"model": model, "seed": int(d.name.rsplit("s", 1)[1]), "run_dir": str(d),
                         "optimizer": b.get("optimizer", "ga"), "height": b["height"], "status": b["status"],
                         "takeoff_time": b["takeoff_time"], "pushoff_from_switch": b["pushoff_from_switch"],
                         "pushoff_from_motion": b["pushoff_from_motion"], "simulations": b["simulations"],
                         "generations": b["generations"], "finished": run.finished,
                         "wall_seconds": float(run.generations["wall_seconds"].sum()),
                         **{f"t_{m}": b["switch_times"][m] for m in MUSCLES}})
    return pd.DataFrame(rows)


def best_switch_times(runs: pd.DataFrame, model: str) -> tuple:
    """The switch times of the model's best seed (the first of equal heights)."""
    part = runs[runs["model"] == model]
    row = part.loc[part["height"].idxmax()]
    return tuple(float(row[f"t_{m}"]) for m in MUSCLES)


def _scalars(result) -> dict:
    """A SimResult's scalars, JSON-ready (non-finite floats as None)."""
    out = result.scalars()
    return {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in out.items()}


def _optima_stage(spec: StudySpec, runs: pd.DataFrame) -> dict:
    """The best seed of each model re-simulated: the full result (CE work, height above standing)."""
    from .simulate import Simulator
    out = {}
    for model in MODELS:
        T = best_switch_times(runs, model)
        out[model] = _scalars(Simulator(base_config(spec, model)).run(T, record=False))
    return out


def _reference_stage(spec: StudySpec, runs: pd.DataFrame) -> dict:
    """The Huxley optimum re-simulated by the reference solver; trajectory and vasti n(x, t) beside it."""
    from .simulate import Simulator
    T = best_switch_times(runs, "huxley")
    t0 = time.perf_counter()
    res = Simulator(reference_config(spec)).run(T, record=True)
    seconds = time.perf_counter() - t0
    stages = spec.path / "stages"
    write_parquet_atomic(stages / "reference_trajectory.parquet", res.trajectory)
    if res.snapshots is not None:
        write_parquet_atomic(stages / "reference_nx.parquet", res.snapshots)
    return dict(_scalars(res), seconds=seconds, solver="huxley (reference: moving bins, Heun dt "
                f"{spec.reference_dt:g} s)")


def _crossover_stage(spec: StudySpec, runs: pd.DataFrame) -> dict:
    """Each model's optimum simulated on the other model: heights and losses against the other's own optimum."""
    from .simulate import Simulator
    out = {}
    for own, other in (("hill", "huxley"), ("huxley", "hill")):
        res = Simulator(base_config(spec, other)).run(best_switch_times(runs, own), record=False)
        best_other = float(runs[runs["model"] == other]["height"].max())
        out[f"{own}_on_{other}"] = {"height": res.height, "status": str(res.status), "own_optimum": best_other,
                                    "loss": best_other - res.height}
    return out


def _local_optimum(spec: StudySpec, config: Config, T: tuple, seed: int = 1) -> tuple[float, tuple, int]:
    """CMA-ES in a box of +-gap_box around T, moved so its first switch sits gap_box above the lower bound (a common
    shift is invisible at a start at rest, docs/model.md §8): (best height, its switch times, simulations)."""
    from .ga import run as run_controller
    from .ga.cmaes import CMAES
    from .runner.evaluator import Evaluator
    from .runner.executors import pool_from_config
    lo0, hi0 = config.optimizer.bounds()
    d = spec.gap_box
    shift = max(lo0) + d - min(T)               # the pattern moved so that its first switch is at max(t_lo) + box
    centre = np.asarray(T) + shift
    lo, hi = centre - d, centre + d
    if np.any(lo < np.asarray(lo0)) or np.any(hi > np.asarray(hi0)):
        raise JumpoptError(f"gap stage: the box +-{d} s around the optimum does not fit in the switch-time bounds")
    run_cfg = with_overrides(config, {"run.workers": spec.workers, "run.executor": spec.executor})
    pool = pool_from_config(Evaluator(run_cfg), run_cfg.run)
    best = {"h": -math.inf, "x": tuple(T), "n": 0}

    def evaluate(x):
        rows = [tuple(float(t) for t in row) for row in np.asarray(x, float)]
        h = [r["fitness"] for r in pool.map(rows)]
        best["n"] += len(rows)
        for row, v in zip(rows, h):
            if v > best["h"]:
                best["h"], best["x"] = v, row
        return h

    try:
        opt = CMAES(lo, hi, seed=seed, sigma0=d / 3, tolfun=1e-7, tolx=1e-8, mean_range=1.0)
        run_controller(opt, evaluate, max_evaluations=spec.gap_evaluations)
    finally:
        pool.close()
    return best["h"], tuple(float(t - shift) for t in best["x"]), best["n"]


def _control_stage(spec: StudySpec, runs: pd.DataFrame) -> dict:
    """The gap rows' control: the same local re-optimisation of each model with nothing changed."""
    out = {}
    for model in MODELS:
        base = float(runs[runs["model"] == model]["height"].max())
        h, x, n = (_local_optimum(spec, base_config(spec, model), best_switch_times(runs, model))
                   if spec.gap_evaluations > 0 else (base, best_switch_times(runs, model), 0))
        out[model] = {"optimum": base, "reoptimised": max(h, base), "simulations": n, "switch_times": list(x)}
    return out


def _gap_stage(spec: StudySpec, runs: pd.DataFrame, detail: GapDetail, control: dict) -> dict:
    """One residual-gap row: each affected model's optimum with the detail changed, fixed and re-optimised.

    fixed_change: the height change with the optimum's switch times kept; reoptimised_change: the locally
    re-optimised height with the detail changed minus the same re-optimisation without the change (the control).
    """
    from .simulate import Simulator
    row = {"key": detail.key, "detail": detail.detail, "default": detail.default, "why": detail.why,
           "overrides": detail.overrides, "models": {}}
    if not detail.overrides:
        return row
    for model in detail.models:
        T = best_switch_times(runs, model)
        base = float(runs[runs["model"] == model]["height"].max())
        cfg = with_overrides(base_config(spec, model), detail.overrides)
        res = Simulator(cfg).run(T, record=False)
        m = {"optimum": base, "fixed": res.height, "fixed_status": str(res.status), "fixed_change": res.height - base}
        if spec.gap_evaluations > 0:
            h, x, n = _local_optimum(spec, cfg, T)
            h = max(h, res.height)
            m.update(reoptimised=h, reoptimised_change=h - control[model]["reoptimised"], simulations=n,
                     switch_times=list(x))
        row["models"][model] = m
    return row


def run_study(spec: StudySpec, resume: bool = False, allow_code_change: bool = False,
              stop_after_runs: int | None = None) -> dict:
    """Run (or continue) the study: optimisations, optima, reference solver, crossing over, gap rows, report."""
    spec.validate()
    for model in MODELS:
        base_config(spec, model)                 # a bad config fails before anything is written
    _open_study(spec, resume)
    t0 = time.perf_counter()
    _optimise(spec, allow_code_change, stop_after_runs)
    runs = load_runs(spec)
    _stage(spec, "optima", lambda: _optima_stage(spec, runs))
    _stage(spec, "reference", lambda: _reference_stage(spec, runs))
    _stage(spec, "crossover", lambda: _crossover_stage(spec, runs))
    control = _stage(spec, "gap-control", lambda: _control_stage(spec, runs))
    for detail in GAP_DETAILS:
        _stage(spec, f"gap-{detail.key}", lambda d=detail: _gap_stage(spec, runs, d, control))
    _log(spec, "report")
    report = write_report(spec.path)
    report["seconds"] = time.perf_counter() - t0
    return report


# ---------------------------------------------------------------------------------------------
# the study read back, the table, the report

@dataclass
class Study:
    """A study directory read back: spec, per-run table, stage results, the best trajectories."""

    path: Path
    spec: dict
    provenance: dict
    runs: pd.DataFrame
    optima: dict
    reference: dict
    crossover: dict
    gap: list
    control: dict
    trajectories: dict
    reference_trajectory: pd.DataFrame | None
    reference_nx: pd.DataFrame | None

    def best_run(self, model: str) -> pd.Series:
        part = self.runs[self.runs["model"] == model]
        return part.loc[part["height"].idxmax()]


def load_study(path) -> Study:
    """Read a finished study directory (every stage present)."""
    p = Path(path)
    f = p / "study.json"
    if not f.is_file():
        raise RunDirError(f"{p}: not a jumpopt study (no study.json)")
    meta = json.loads(f.read_text())
    stages = p / "stages"

    def stage(name):
        g = stages / f"{name}.json"
        if not g.is_file():
            raise RunDirError(f"{g}: missing (the study is not complete; continue it with --resume)")
        return json.loads(g.read_text())

    runs = load_runs(p)
    trajectories = {}
    for model in MODELS:
        part = runs[runs["model"] == model]
        trajectories[model] = read_parquet(Path(part.loc[part["height"].idxmax(), "run_dir"]) / "best_trajectory.parquet")
    nx = stages / "reference_nx.parquet"
    return Study(path=p, spec=meta["spec"], provenance=meta.get("provenance") or {}, runs=runs, optima=stage("optima"),
                 reference=stage("reference"), crossover=stage("crossover"),
                 gap=[stage(f"gap-{d.key}") for d in GAP_DETAILS], control=stage("gap-control"), trajectories=trajectories,
                 reference_trajectory=read_parquet(stages / "reference_trajectory.parquet"),
                 reference_nx=read_parquet(nx) if nx.is_file() else None)


def figures_of(study: Study) -> dict:
    """The measured quantities the bands check (m, s)."""
    hill = study.runs[study.runs["model"] == "hill"]
    hux = study.runs[study.runs["model"] == "huxley"]
    return {"hill_height": float(hill["height"].max()), "huxley_height": float(hux["height"].max()),
            "hill_spread": float(hill["height"].max() - hill["height"].min()),
            "huxley_spread": float(hux["height"].max() - hux["height"].min()),
            "hill_pushoff": study.optima["hill"]["pushoff_from_switch"],
            "huxley_pushoff": study.optima["huxley"]["pushoff_from_switch"],
            "loss_hill_on_huxley": study.crossover["hill_on_huxley"]["loss"],
            "loss_huxley_on_hill": study.crossover["huxley_on_hill"]["loss"],
            "difference": float(hux["height"].max() - hill["height"].max()),
            "difference_reference": study.reference["height"] - float(hill["height"].max())}


def bands(study: Study) -> list[dict]:
    """Each acceptance band: its value and whether it holds."""
    f = figures_of(study)
    return [{"band": text, "value": f[key], "lo": lo, "hi": hi, "holds": bool(lo <= f[key] <= hi)}
            for text, key, lo, hi in BANDS]


def _m(v, digits: int = 4) -> str:
    return "—" if v is None else f"{v:.{digits}f}"


def _mm(v) -> str:
    return "—" if v is None else f"{1e3 * v:+.2f} mm"


def results_table(study: Study) -> pd.DataFrame:
    """The paper's table, ours beside the paper's: quantity, Hill, Huxley, paper Hill, paper Huxley (strings)."""
    f = figures_of(study)
    o, ref, c = study.optima, study.reference, study.crossover
    ns = {m: int((study.runs["model"] == m).sum()) for m in MODELS}
    rows = [
        ("optimal height (m)", _m(f["hill_height"], 6), _m(f["huxley_height"], 6), "1.516", "1.508"),
        ("Huxley optimum, reference solver (m)", "", _m(ref["height"], 6), "", "1.508"),
        ("height above upright standing (m)", _m(o["hill"]["height_above_standing"], 6),
         _m(o["huxley"]["height_above_standing"], 6), "0.435", "0.427"),
        ("push-off from the first switch (s)", _m(o["hill"]["pushoff_from_switch"]),
         _m(o["huxley"]["pushoff_from_switch"]), "0.294", "0.295"),
        ("push-off from the start of motion (s)", _m(o["hill"]["pushoff_from_motion"]),
         _m(o["huxley"]["pushoff_from_motion"]), "0.294", "0.295"),
        (f"spread over seeds (max − min; {ns['hill']} / {ns['huxley']} seeds)", f"{1e3 * f['hill_spread']:.2f} mm",
         f"{1e3 * f['huxley_spread']:.2f} mm", "< 1 mm", "< 1 mm"),
        ("loss when the other model's optimum is used", _mm(c["huxley_on_hill"]["loss"]),
         _mm(c["hill_on_huxley"]["loss"]), "≈ 5 mm", "≈ 5 mm"),
        ("Huxley − Hill (optimisation model / reference solver)", "",
         f"{_mm(f['difference'])} / {_mm(f['difference_reference'])}", "", "−8 mm"),
    ]
    for k, m in enumerate(MUSCLES):
        rows.append((f"CE work {m} (J)", _m(o["hill"]["ce_work"][k], 1), _m(o["huxley"]["ce_work"][k], 1),
                     "Fig. 6", "Fig. 6"))
    sims = {m: int(study.runs.loc[study.runs["model"] == m, "simulations"].sum()) for m in MODELS}
    rows.append(("simulations (all seeds)", str(sims["hill"]), str(sims["huxley"]), "≈ 5 × 1e5", "≈ 5 × 1e5"))
    return pd.DataFrame(rows, columns=["quantity", "Hill", "Huxley", "paper Hill", "paper Huxley"])


def cost_table(study: Study) -> pd.DataFrame:
    """Wall time and simulations per model (not deterministic: kept out of the results table)."""
    rows = []
    for m in MODELS:
        part = study.runs[study.runs["model"] == m]
        wall = float(part["wall_seconds"].sum())
        sims = int(part["simulations"].sum())
        rows.append((m, part["optimizer"].iloc[0], len(part), int(study.spec[f"{m}_max_evaluations"]), sims,
                     f"{wall:.0f}", f"{1e3 * wall / max(sims, 1):.2f}"))
    rows.append(("huxley (reference solver, 1 simulation)", "—", 1, 1, 1, f"{study.reference['seconds']:.1f}",
                 f"{1e3 * study.reference['seconds']:.0f}"))
    return pd.DataFrame(rows, columns=["model", "optimizer", "seeds", "budget per seed", "simulations",
                                       "wall time (s)", "ms per simulation"])


def gap_table(study: Study) -> pd.DataFrame:
    """One row per paper-unspecified detail: the change of each affected optimum (fixed pattern / re-optimised)."""
    rows = []
    for g in study.gap:
        cells = {}
        for m in MODELS:
            r = g["models"].get(m)
            if r is None:
                cells[m] = "—"
                continue
            cells[m] = _mm(r["fixed_change"]) + (f" / {_mm(r['reoptimised_change'])}" if "reoptimised_change" in r
                                                 else "")
        alt = ", ".join(f"{k} = {v}" for k, v in g["overrides"].items()) or "not varied"
        rows.append((g["detail"], g["default"], alt, cells["hill"], cells["huxley"], g["why"]))
    return pd.DataFrame(rows, columns=["detail", "ours", "alternative", "Δ Hill optimum", "Δ Huxley optimum",
                                       "why this alternative"])


def _markdown(frame: pd.DataFrame) -> str:
    """A DataFrame of strings as a markdown table."""
    head = "| " + " | ".join(frame.columns) + " |"
    sep = "|" + "|".join("---" for _ in frame.columns) + "|"
    body = ["| " + " | ".join(str(v) for v in row) + " |" for row in frame.itertuples(index=False)]
    return "\n".join([head, sep, *body])


def _machine() -> str:
    """CPU model and count of this machine."""
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return f"{cpu}, {os.cpu_count()} CPUs, Python {platform.python_version()}"


FIGURES = ("fig1_fv.png", "fig2_switch_times.png", "fig3_grf.png", "fig4_phase.png", "fig5_vas_fv.png",
           "fig6_work.png", "fig7_nx.png")


def write_report(path) -> dict:
    """Write report.md, table.json and the seven figures of a complete study directory; return the table data."""
    from .analysis import paper_figures
    study = load_study(path)
    p = study.path
    paths = paper_figures.save_all(study, p)
    table, cost, gap, checks = results_table(study), cost_table(study), gap_table(study), bands(study)
    s = study.spec
    ran = "\n".join(f"- {m}: `{Path(s[f'{m}_config']).name}`, {s[f'{m}_optimizer'].upper()}, seeds 1–{s['seeds']}, "
                    f"{s[f'{m}_max_evaluations']} simulations per seed" for m in MODELS)
    prov = study.provenance
    code = f"jumpopt {prov.get('jumpopt_version', '?')}" + (f", commit {prov['git_commit'][:10]}" if prov.get(
        "git_commit") else "") + (" (uncommitted changes)" if prov.get("git_dirty") else "")
    missed = [b for b in checks if not b["holds"]]
    band_lines = "\n".join(f"- {'holds' if b['holds'] else '**MISSED**'}: {b['band']} (ours {b['value']:+.4f}; band "
                           f"[{b['lo']:.4f}, {b['hi']:.4f}])" for b in checks)
    figs = "\n".join(f"![{Path(q).stem}]({Path(q).name})" for q in paths)
    text = f"""# Reproducing van Soest, Casius & Lemaire (2019): study `{p.name}`

What was run ({code}; {_machine()}):

{ran}
- Huxley optimum re-simulated with the reference solver: {study.reference['solver']}
- residual-gap rows: {s['gap_evaluations']} simulations of local CMA-ES per row and model (box ±{1e3 * s['gap_box']:.0f} ms)

## Table (ours beside the paper's)

{_markdown(table)}

## Acceptance bands

{band_lines}

{"Missed: " + "; ".join(b["band"] for b in missed) + "." if missed else "Every band holds."}

## Cost

{_markdown(cost)}

## Residual gap: the details the paper leaves open

Change of the optimum when one detail is changed: with the optimum's switch times kept (fixed) / after a local
re-optimisation (CMA-ES in a ±{1e3 * s['gap_box']:.0f} ms box around the optimum, {s['gap_evaluations']} simulations), minus
the same re-optimisation without the change (control: Hill {_m(study.control['hill']['reoptimised'], 6)} m,
Huxley {_m(study.control['huxley']['reoptimised'], 6)} m).

{_markdown(gap)}

## Figures (the paper's Figs 1–7, Hill against Huxley)

{figs}
"""
    write_text_atomic(p / "report.md", text)
    data = {"table": table.to_dict("records"), "cost": cost.to_dict("records"), "gap": gap.to_dict("records"),
            "bands": checks, "figures": [str(q) for q in paths], "report": str(p / "report.md")}
    write_json_atomic(p / "table.json", data)
    return data
