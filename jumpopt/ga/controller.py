"""The controller that runs an ask/tell GA: memo, budgets, stall stop, per-generation callback.

One generation of ``run``:

1. check the stopping rules on the state so far (generation budget, stall) -> stop;
2. ``ga.ask()``; look every genome up in the memo (key: ``genome_key``, the hex of its bits);
3. if the distinct genomes not in the memo would take the simulation count past
   ``max_evaluations`` -> stop (so the count never exceeds the budget; nothing is evaluated and
   the GA is unchanged, since ``ask`` has no side effects);
4. ``evaluate(x)`` once on the distinct misses (skipped when there are none), store them in
   the memo;
5. ``ga.tell(fitness)``; update the controller state (counters, best history);
6. ``callback(report)``; the GA and the controller state are then both *after* this
   generation, so a checkpoint of ``report.ga.state_dict()`` and ``report.state.to_dict()``
   taken in the callback resumes exactly: restore both and call ``run`` again with the same
   arguments, and every later generation, report and stop is the same as without the break.
   A callback returning True stops the run (reason "callback").

A genome is a cache hit when its fitness came from the memo or from an earlier copy in the
same generation; hits cost no simulation and do not count toward ``max_evaluations``.
Stopping rules are evaluated only from the state, never from wall time, so they resume exactly.
"""

from dataclasses import dataclass, field

import numpy as np

from .algorithm import Best
from .encoding import genome_keys

STATE_VERSION = 1


@dataclass
class ControllerState:
    """Counters, memo and best history of a run; ``to_dict``/``from_dict`` give plain data."""

    generations: int = 0
    evaluations: int = 0
    cache_hits: int = 0
    best_history: list = field(default_factory=list)
    memo: dict = field(default_factory=dict)
    stop_reason: str | None = None

    def to_dict(self, include_memo=True):
        """Return the state as plain data; without the memo if include_memo is False."""
        return {
            "version": STATE_VERSION,
            "generations": self.generations,
            "evaluations": self.evaluations,
            "cache_hits": self.cache_hits,
            "best_history": [float(v) for v in self.best_history],
            "memo": dict(self.memo) if include_memo else None,
            "stop_reason": self.stop_reason,
        }

    @classmethod
    def from_dict(cls, d, memo=None):
        """Return the state from ``to_dict`` output; ``memo`` replaces the stored one if given."""
        if d.get("version") != STATE_VERSION:
            raise ValueError(f"unsupported controller state version {d.get('version')!r}")
        if memo is None:
            memo = d.get("memo")
            if memo is None:
                raise ValueError("controller state has no memo; pass memo= (e.g. rebuilt from the run records)")
        return cls(generations=int(d["generations"]), evaluations=int(d["evaluations"]),
                   cache_hits=int(d["cache_hits"]),
                   best_history=[float(v) for v in d["best_history"]],
                   memo={str(k): float(v) for k, v in memo.items()},
                   stop_reason=d.get("stop_reason"))


@dataclass(frozen=True)
class GenerationReport:
    """What the callback gets after each generation (the GA and state are already updated).

    generation : index of the evaluated population (0 = the initial one); ga.generation is
        generation + 1 at callback time.
    genomes, x, fitness, cache_hit : per individual, in population order.
    evaluations : simulations so far (this run and all earlier ones of the same state).
    new_evaluations : simulations in this generation.
    best : the best so far (``Best``).
    ga, state : the live GA and ControllerState, to snapshot for a checkpoint.
    """

    generation: int
    genomes: np.ndarray
    x: np.ndarray
    fitness: np.ndarray
    cache_hit: np.ndarray
    evaluations: int
    new_evaluations: int
    best: Best
    ga: object
    state: ControllerState


@dataclass(frozen=True)
class RunResult:
    """What ``run`` returns: the best (None if no generation ran), counters, stop reason, state."""

    best: Best
    generations: int
    evaluations: int
    stop_reason: str
    state: ControllerState


def _stalled(history, stall_generations, stall_tol):
    """True if the best improved by less than stall_tol over the last stall_generations."""
    if stall_generations is None or len(history) <= stall_generations:
        return False
    return not (history[-1] - history[-1 - stall_generations] >= stall_tol)


def run(ga, evaluate, max_generations=None, max_evaluations=None, stall_generations=None,
        stall_tol=1e-5, memo=None, callback=None, state=None):
    """Run ``ga`` until a stopping rule holds; return a ``RunResult`` (see the module docstring).

    evaluate : callable, x float[n, n_genes] -> fitness[n] (NaN raises), for the memo misses.
    max_generations : stop once this many generations are complete (counted in ``state``).
    max_evaluations : never exceed this many simulations; stop before a generation that would.
    stall_generations, stall_tol : stop when the best improved by < stall_tol over that many
        generations.
    memo : dict genome-key -> fitness to use (and fill); default the state's memo.
    callback : called with a ``GenerationReport`` after each generation; True stops the run.
    state : a ``ControllerState`` to continue (e.g. from a checkpoint); default a fresh one.
    """
    if max_generations is None and max_evaluations is None and stall_generations is None:
        raise ValueError("give at least one of max_generations, max_evaluations, stall_generations")
    for name, v, minimum in (("max_generations", max_generations, 0),
                             ("max_evaluations", max_evaluations, 0),
                             ("stall_generations", stall_generations, 1)):
        if v is not None and (isinstance(v, bool) or not float(v).is_integer() or v < minimum):
            raise ValueError(f"{name} must be an integer >= {minimum}, got {v!r}")
    if state is None:
        state = ControllerState(generations=ga.generation)
    elif state.generations != ga.generation:
        raise ValueError(f"controller state is at generation {state.generations} but the GA at "
                         f"{ga.generation}; restore both from the same checkpoint")
    if memo is not None:
        state.memo = memo
    memo = state.memo
    state.stop_reason = None

    while True:
        if max_generations is not None and state.generations >= max_generations:
            state.stop_reason = "max_generations"
            break
        if _stalled(state.best_history, stall_generations, stall_tol):
            state.stop_reason = "stall"
            break
        genomes, x = ga.ask()
        keys = genome_keys(genomes)
        cache_hit = np.ones(len(keys), dtype=bool)
        miss_index = {}  # key -> first row, for the distinct genomes not in the memo
        for i, k in enumerate(keys):
            if k not in memo and k not in miss_index:
                miss_index[k] = i
                cache_hit[i] = False
        rows = np.fromiter(miss_index.values(), dtype=np.intp, count=len(miss_index))
        if max_evaluations is not None and state.evaluations + rows.size > max_evaluations:
            state.stop_reason = "max_evaluations"
            break
        if rows.size:
            values = np.asarray(evaluate(x[rows]), dtype=np.float64).reshape(-1)
            if values.shape != (rows.size,):
                raise ValueError(f"evaluate returned {values.size} values for {rows.size} genomes")
            if np.isnan(values).any():
                bad = [keys[r] for r in rows[np.isnan(values)]]
                raise ValueError(f"evaluate returned NaN for genome(s) {bad}")
            for r, v in zip(rows.tolist(), values.tolist()):
                memo[keys[r]] = v
        fitness = np.array([memo[k] for k in keys], dtype=np.float64)
        ga.tell(fitness)
        state.generations += 1
        state.evaluations += int(rows.size)
        state.cache_hits += int(cache_hit.sum())
        best = ga.best
        state.best_history.append(best.fitness)
        if callback is not None:
            report = GenerationReport(state.generations - 1, genomes, x, fitness, cache_hit,
                                      state.evaluations, int(rows.size), best, ga, state)
            if callback(report) is True:
                state.stop_reason = "callback"
                break

    return RunResult(ga.best, state.generations, state.evaluations, state.stop_reason, state)
