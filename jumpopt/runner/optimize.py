"""`optimize`: the optimiser of a config (GA or CMA-ES), evaluated on an executor, logged to its run directory,
resumable.

Glue only: the optimisers (`jumpopt.ga`, `jumpopt.ga.cmaes`) know nothing of muscles, the evaluator nothing of bits, the
executor nothing of either; this module connects them and hands every write to `RunDir`.

Resume: the checkpoint restores the GA (population, best, bit-generator state) or the CMA-ES (a pickle of the
strategy and its random states, loaded only after the checkpoint's config hash matched the run's and the
pickle's recorded sha256 matched) and the controller
state (counters, best history); the memo and the per-genome diagnostics are rebuilt from the
committed evaluation files. `jumpopt.ga.run` is then called with the same arguments, so every later
generation, log row and stop is the same as in an uninterrupted run.
"""
from __future__ import annotations

import base64
import hashlib
import math
import sys
import time
from pathlib import Path

import numpy as np

from .. import memory
from ..config import MUSCLES, Config, config_hash, load_config
from ..errors import RunDirError
from ..ga import ControllerState, GeneticAlgorithm, genome_keys, run as run_ga
from ..ga.cmaes import CMAES
from ..simulate.result import relative_switch_times
from . import provenance
from .evaluator import RESULT_FIELDS, Evaluator
from .executors import Pool, cpu_count, pool_from_config
from .rundir import (
    CHECKPOINT_VERSION,
    SWITCH_COLUMNS,
    BackgroundWriter,
    RunDir,
)

DIAGNOSTICS = tuple(f for f in RESULT_FIELDS if f != "fitness")


class RunInterrupted(KeyboardInterrupt):
    """Ctrl-C during `optimize`: the run directory holds a resumable run at `generations`."""

    def __init__(self, run_dir: Path, generations: int):
        super().__init__(f"{run_dir}: interrupted after {generations} generations")
        self.run_dir = Path(run_dir)
        self.generations = generations


def make_ga(config: Config) -> GeneticAlgorithm:
    """A fresh GA of the config's [ga] section over the [optimizer] seed and switch-time bounds."""
    g, o = config.ga, config.optimizer
    lo, hi = o.bounds()
    return GeneticAlgorithm(lo, hi, seed=o.seed, bits=g.bits, population_size=g.population, coding=g.coding,
                            n_elite=g.n_elite, tournament_size=g.tournament_size, crossover=g.crossover,
                            crossover_rate=g.crossover_rate, mutation_rate=g.mutation_rate)


def make_optimizer(config: Config):
    """A fresh optimiser of the config's [optimizer] method: the GA ([ga]) or CMA-ES ([cma])."""
    if config.optimizer.method == "cma":
        c, o = config.cma, config.optimizer
        lo, hi = o.bounds()
        return CMAES(lo, hi, seed=o.seed, sigma0=c.sigma0, popsize=c.popsize, tolfun=c.tolfun, tolx=c.tolx,
                     incpopsize=c.incpopsize, mean_range=c.mean_range)
    return make_ga(config)


def _budgets(config: Config) -> dict:
    """The controller's stopping arguments (0 in the config = no limit)."""
    g, o = config.ga, config.optimizer
    if o.method == "cma":
        return {"max_generations": config.cma.max_generations or None, "max_evaluations": o.max_evaluations or None}
    return {"max_generations": g.max_generations or None, "max_evaluations": o.max_evaluations or None,
            "stall_generations": g.stall_generations or None, "stall_tol": g.stall_tol}


def _optimizer_from_checkpoint(rd: RunDir, ck: dict, config: Config, fresh):
    """The optimiser of a checkpoint whose config hash was checked (the CMA-ES pickle is verified, then loaded)."""
    if config.optimizer.method != "cma":
        if "ga" not in ck:
            raise RunDirError(f"{rd.checkpoint_file}: holds no GA state")
        return GeneticAlgorithm.from_state(ck["ga"])
    if "cma" not in ck:
        raise RunDirError(f"{rd.checkpoint_file}: holds no CMA-ES state")
    data = base64.b64decode(ck["cma"])
    if hashlib.sha256(data).hexdigest() != ck.get("cma_sha256"):
        raise RunDirError(f"{rd.checkpoint_file}: its CMA-ES state does not match its recorded sha256")
    return CMAES.from_state_bytes(data)


def _restore(rd: RunDir, config: Config, ga_fresh):
    """Optimiser, controller state, diagnostics memo and summary rows from the run directory's checkpoint."""
    ck = rd.read_checkpoint()
    if ck is None:
        return ga_fresh, None, {}, []
    # the hash is checked before anything is unpickled: a checkpoint of another run is refused here
    if ck["config_hash"] != config_hash(config) or rd.stored_hash() != config_hash(config):
        raise RunDirError(f"{rd.checkpoint_file}: belongs to config {ck['config_hash']}, not {config_hash(config)}")
    ga = _optimizer_from_checkpoint(rd, ck, config, ga_fresh)
    if ga.config() != ga_fresh.config():
        raise RunDirError(f"{rd.checkpoint_file}: its optimiser settings differ from the config's")
    n = int(ck["generations"])
    ev = rd.read_evaluations(n)
    first = ev[~ev["cache_hit"].astype(bool)]
    memo = dict(zip(first["genome"], first["fitness"].astype(float)))
    if len(memo) != ck["memo_size"] or len(first) != len(memo):
        raise RunDirError(f"{rd.evaluations_dir}: holds {len(first)} simulations of {len(memo)} genomes, "
                          f"the checkpoint counts {ck['memo_size']}")
    diag = {k: dict(zip(DIAGNOSTICS, row)) for k, *row in
            zip(first["genome"], *(first[c].tolist() for c in DIAGNOSTICS))}
    state = ControllerState.from_dict(ck["controller"], memo=memo)
    gens = rd.read_generations(n).to_dict("records")
    return ga, state, diag, gens


def _float(v) -> float | None:
    """JSON-safe float (None for non-finite)."""
    v = float(v)
    return v if math.isfinite(v) else None


class _Logger:
    """The per-generation callback: log rows, summary, checkpoint, best, progress bar."""

    def __init__(self, rd: RunDir, config: Config, diag: dict, gens: list, progress, writer: BackgroundWriter):
        self.rd, self.config, self.diag, self.gens, self.bar, self.writer = rd, config, diag, gens, progress, writer
        self.hash = config_hash(config)
        self.last_records: list = []
        self.t_last = time.perf_counter()
        self.t0 = self.t_last
        self.new_simulations = 0
        self.commit_seconds = config.run.checkpoint_seconds
        self.t_commit = -math.inf         # when the last commit was queued (perf_counter s)
        self.pending = None               # the last generation's commit, when not queued yet

    def evaluate(self, pool: Pool):
        """The controller's evaluate: switch times (n, 6) -> fitness (n,), keeping the records."""
        def evaluate(x):
            self.last_records = pool.map([tuple(row) for row in np.asarray(x, dtype=np.float64).tolist()])
            return [r["fitness"] for r in self.last_records]
        return evaluate

    def __call__(self, report) -> None:
        g = report.generation
        keys = genome_keys(report.genomes)
        misses = np.flatnonzero(~report.cache_hit)
        records = self.last_records if misses.size else []
        if len(records) != misses.size:
            raise RuntimeError(f"generation {g}: {misses.size} simulations but {len(records)} records")
        seconds = np.full(len(keys), np.nan)
        worker = [""] * len(keys)
        for row, rec in zip(misses.tolist(), records):
            self.diag[keys[row]] = {k: rec[k] for k in DIAGNOSTICS}
            seconds[row] = rec["seconds"]
            worker[row] = rec["worker"]
        self.last_records = []
        cols = {"generation": np.full(len(keys), g, dtype=np.int64), "index": np.arange(len(keys), dtype=np.int64),
                "genome": keys}
        for j, c in enumerate(SWITCH_COLUMNS):
            cols[c] = report.x[:, j].copy()
        cols["fitness"] = np.array(report.fitness, dtype=np.float64)
        for c in DIAGNOSTICS:
            cols[c] = [self.diag[k][c] for k in keys]
        cols["cache_hit"] = report.cache_hit.astype(bool)
        cols["seconds"] = seconds
        cols["worker"] = worker
        # the frames are built in the writer thread, beside the next generation's simulations (the columns are
        # copies: nothing the optimiser does later changes them)
        self.writer.submit(self._write_generation, g, cols)

        now = time.perf_counter()
        f = report.fitness
        self.gens.append({
            "generation": g, "best": report.best.fitness, "best_genome": genome_keys(report.best.genome[None])[0],
            "generation_best": float(f.max()), "mean": float(f.mean()), "std": float(f.std()),
            "simulations": report.new_evaluations, "simulations_total": report.evaluations,
            "cache_hits": int(report.cache_hit.sum()), "failures": int(sum(s != "ok" for s in cols["status"])),
            "wall_seconds": now - self.t_last})
        self.t_last = now
        self.new_simulations += report.new_evaluations
        # the commit (summary, checkpoint, best.json) of this generation: snapshot now (the optimiser moves on),
        # queue it when run.checkpoint_seconds have passed since the last one; `commit_pending` queues the rest
        self.pending = (list(self.gens), self.checkpoint(report.ga, report.state), self.best(report.ga, report.state))
        if now - self.t_commit >= self.commit_seconds:
            self.commit_pending()
        if self.bar is not None:
            self.bar.set_postfix_str(f"gen {g}  best {report.best.fitness:.5f} m  "
                                     f"{self.new_simulations / max(now - self.t0, 1e-9):.0f} sim/s", refresh=False)
            self.bar.update(report.new_evaluations if self.bar.unit == "sim" else 1)

    def _write_generation(self, g: int, cols: dict) -> None:
        """evaluations/gen_g.parquet from its columns (in the writer thread)."""
        self.rd.write_generation(g, cols)

    def commit_pending(self) -> None:
        """Queue the last generation's commit, if not queued yet: summary, checkpoint (the commit point), best."""
        if self.pending is None:
            return
        rows, checkpoint, best = self.pending
        self.pending = None
        self.writer.submit(self.rd.write_generations, rows)
        self.writer.submit(self.rd.write_checkpoint, checkpoint)
        self.writer.submit(self.rd.write_best, best)
        self.t_commit = time.perf_counter()

    def checkpoint(self, ga, state) -> dict:
        """The checkpoint data: GA state, controller state (memo in the logs) and the memo size."""
        if isinstance(ga, CMAES):
            data = ga.state_bytes()
            opt = {"cma": base64.b64encode(data).decode("ascii"), "cma_sha256": hashlib.sha256(data).hexdigest(),
                   "restarts": list(ga.restarts)}
        else:
            opt = {"ga": ga.state_dict()}
        return {"version": CHECKPOINT_VERSION, "config_hash": self.hash, "generations": state.generations,
                "optimizer": self.config.optimizer.method, **opt, "controller": state.to_dict(include_memo=False),
                "memo": "evaluations/*.parquet rows with cache_hit false", "memo_size": len(state.memo),
                "stop_reason": state.stop_reason}

    def best(self, ga, state) -> dict:
        """best.json: the best genome, its switch times and diagnostics, and where the run stands."""
        b = ga.best
        if b is None:
            return {}
        key = genome_keys(b.genome[None])[0]
        found = next((r["generation"] for r in self.gens if r["best_genome"] == key), None)
        d = self.diag[key]
        rel = relative_switch_times(b.x, d["takeoff_time"])
        return {"config_hash": self.hash, "genome": key,
                "switch_times": dict(zip(MUSCLES, (float(t) for t in b.x))),
                **{k: dict(zip(MUSCLES, v)) for k, v in rel.items()}, "fitness": _float(b.fitness),
                **{k: (d[k] if k == "status" else _float(d[k])) for k in DIAGNOSTICS},
                "found_in_generation": found, "generations": state.generations, "simulations": state.evaluations,
                "cache_hits": state.cache_hits, "stop_reason": state.stop_reason,
                "optimizer": self.config.optimizer.method, "restarts": list(getattr(ga, "restarts", []))}


def _progress_bar(config: Config, state: ControllerState | None, enabled: bool):
    """A tqdm bar on stderr over simulations (with a simulation budget) or generations."""
    if not enabled:
        return None
    from tqdm.auto import tqdm
    budget = config.optimizer.max_evaluations
    max_gen = config.cma.max_generations if config.optimizer.method == "cma" else config.ga.max_generations
    if budget:
        total, unit, initial = budget, "sim", (state.evaluations if state else 0)
    else:
        total, unit, initial = (max_gen or None), "gen", (state.generations if state else 0)
    return tqdm(total=total, initial=initial, unit=unit, file=sys.stderr, dynamic_ncols=True,
                desc=config.run.name or config.name, mininterval=0.5)


def _open_pool(executor, evaluator, config: Config) -> tuple[Pool, bool]:
    """(pool, owned): from a Pool, a concurrent.futures.Executor, a kind name, or the config's [run]."""
    import concurrent.futures as cf
    if isinstance(executor, Pool):
        return executor, False
    if isinstance(executor, cf.Executor):
        workers = getattr(executor, "_max_workers", 1) or 1
        return Pool(evaluator, executor, workers, config.run.chunksize, 0), False
    return pool_from_config(evaluator, config.run, executor), True


def optimize(config, *, executor=None, resume: bool = False, evaluator=None, progress: bool | None = None,
             run_dir=None, allow_code_change: bool = False) -> dict:
    """Run (or, with resume, continue) the optimiser (GA or CMA-ES) of config in its run directory; return the summary.

    config : a Config or a TOML path. executor : None (the config's run.executor), "serial",
    "process", "dask", a `Pool`, or any concurrent.futures.Executor (the last two are not closed).
    evaluator : picklable callable switch times -> dict (default `Evaluator(config)`).
    progress : tqdm bar on stderr (default run.progress). run_dir : overrides run.runs_dir/run.name.
    Ctrl-C raises `RunInterrupted` (a KeyboardInterrupt) with the run left resumable.
    A resume of a run made by other code (`provenance`) raises `RunDirError` unless allow_code_change.
    """
    if not isinstance(config, Config):
        config = load_config(config)
    t_start = time.perf_counter()
    rd = RunDir.open(config, resume=resume, path=run_dir)      # checks only; nothing written yet
    fresh = make_optimizer(config)
    ga, state, diag, gens = _restore(rd, config, fresh) if resume else (fresh, None, {}, [])
    code_now = provenance.current()
    if resume:
        provenance.check_resume(rd.path, state.generations if state is not None else 0, allow_code_change, code_now)
    resumed_from = state.generations if state is not None else (0 if resume else None)
    evaluator = evaluator if evaluator is not None else Evaluator(config)
    if executor is None or isinstance(executor, str):   # the pool this call starts: one simulator per worker
        kind = executor or config.run.executor
        memory.check(config, 1 if kind == "serial" else (config.run.workers or cpu_count()) + 1)
    pool, owned = _open_pool(executor, evaluator, config)     # may fail: then nothing was written
    writer = None
    try:
        if rd.stored_hash() is None:
            rd.create(config, code_now)
        else:
            rd.remove_temporary()   # litter of writes cut short by a kill (never a committed file)
        writer = BackgroundWriter()
        bar = _progress_bar(config, state, config.run.progress if progress is None else progress)
        logger = _Logger(rd, config, diag, gens, bar, writer)
        try:
            result = run_ga(ga, logger.evaluate(pool), callback=logger, state=state, **_budgets(config))
        finally:
            if bar is not None:
                bar.close()
            logger.commit_pending()   # the last finished generation is committed, also after Ctrl-C
            writer.close()   # every queued write lands (or its error is raised) before we go on
    except KeyboardInterrupt:
        raise RunInterrupted(rd.path, rd.committed_generations()) from None
    finally:
        if owned:
            pool.close()

    # the end: final checkpoint (with the stop reason), best.json, the best jump's trajectory
    rd.write_checkpoint(logger.checkpoint(ga, result.state))
    best = logger.best(ga, result.state)
    rd.write_best(best)
    if result.best is not None:
        traj = Evaluator(config).simulator().run(result.best.x, record=True).trajectory
        if traj is not None:
            rd.write_trajectory(traj)
    wall = time.perf_counter() - t_start
    return {"run_dir": str(rd.path), "config_hash": config_hash(config), "optimizer": config.optimizer.method,
            "restarts": best.get("restarts", []) if best else [], "resumed_from": resumed_from,
            "generations": result.generations, "simulations": result.evaluations,
            "cache_hits": result.state.cache_hits, "stop_reason": result.stop_reason,
            "executor": pool.kind, "workers": pool.workers, "worker_restarts": pool.restarts,
            "wall_seconds": wall, "new_simulations": logger.new_simulations,
            "simulations_per_second": logger.new_simulations / wall if wall > 0 else None,
            "best": best}
