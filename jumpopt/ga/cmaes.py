"""CMA-ES with restarts behind the GA's ask/tell interface (Hansen & Ostermeier 2001; the `cma` package).

Knows nothing about muscles: it maximises any fitness of a vector of bounded reals. The search itself
is `cma.CMAEvolutionStrategy` through its ask/tell interface, with the package's own boundary handling
(`BoundTransform`: candidates are mapped smoothly into [lower, upper], and the strategy is told the
mapped points). This class adds what the controller (`jumpopt.ga.controller.run`) expects of an
optimiser: ``ask`` without side effects, ``tell`` of fitness (maximised), ``best``, ``generation``,
``config`` and a state that restores exactly.

Genomes. A candidate's genome is the 64 bits of each coordinate's IEEE-754 double, big-endian
(`float_genomes`), so its memo key (`genome_keys`, 16 hex digits per coordinate) is the exact x and
`x_from_key` reads it back.

Restarts. When the strategy stops by one of the package's own criteria (tolfun, tolx, tolstagnation,
tolflatfitness, maxiter, ...) before the controller's budget is spent, a new strategy starts from a
new random mean (uniform in the bounds, from the run's own Generator) with the initial step size;
every restart is recorded as {generation, reason, evaluations}. The budget (`max_evaluations`) is
the controller's: the strategy never stops for it.

Determinism. Each strategy samples from its own RandomState (the package's 'randn' option, seeded from
the run's Generator) and is pickled with it; every call into the package also runs with numpy's global
RandomState swapped for this optimiser's own one, so a run is a pure function of its seed whatever else
uses numpy meanwhile. The state (`state_bytes`) is a pickle of
the strategy, both random states, the best and the restart log; it is meant only for the run's own
checkpoint, which the run layer checks against the config hash before it unpickles anything.
"""
from __future__ import annotations

import contextlib
import math
import pickle

import numpy as np

from .algorithm import Best

STATE_VERSION = 1
# stop reasons of the package that are budgets of ours, never a restart
IGNORED_STOPS = ("maxfevals", "timeout", "ftarget")


def float_genomes(x) -> np.ndarray:
    """The genomes of candidates x (n, d): uint8 bits of each double, big-endian (n, 64 d)."""
    x = np.ascontiguousarray(np.asarray(x, dtype=">f8"))
    return np.unpackbits(x.view(np.uint8).reshape(x.shape[0], -1), axis=1)


def x_from_key(key: str) -> np.ndarray:
    """The exact candidate of a memo key of `float_genomes` (16 hex digits per coordinate)."""
    return np.frombuffer(bytes.fromhex(key), dtype=">f8").astype(np.float64)


class _Randn:
    """The strategy's normal sampler: an own RandomState, pickled with the strategy (the package's 'randn')."""

    def __init__(self, seed: int):
        self.rs = np.random.RandomState(seed)

    def __call__(self, *shape):
        return self.rs.standard_normal(shape)


@contextlib.contextmanager
def _random_state(owner):
    """numpy's global RandomState set to owner._np_state meanwhile (and the advanced state kept)."""
    saved = np.random.get_state()
    np.random.set_state(owner._np_state)
    try:
        yield
    finally:
        owner._np_state = np.random.get_state()
        np.random.set_state(saved)


class CMAES:
    """CMA-ES with restarts from random means, bounded, maximising; the GA's ask/tell interface.

    Parameters
    ----------
    lower, upper : 1-D sequences of the bounds; their length is the dimension.
    seed : int >= 0; the run's Generator is ``Generator(PCG64(SeedSequence(seed)))``.
    sigma0 : initial step size of every (re)start, in the units of x.
    popsize : candidates per generation; 0: the package default 4 + floor(3 ln d).
    tolfun, tolx : the package's tolfun and tolx (restart criteria).
    incpopsize : popsize factor at each restart (2: IPOP-CMA-ES, Auger & Hansen 2005; 1: unchanged).
    mean_range : (re)start means are drawn uniformly in lower + [0, mean_range] (upper - lower).
    """

    def __init__(self, lower, upper, *, seed, sigma0=0.1, popsize=0, tolfun=1e-6, tolx=1e-7, incpopsize=1.0,
                 mean_range=1.0):
        lo = np.asarray(lower, dtype=np.float64)
        hi = np.asarray(upper, dtype=np.float64)
        if lo.ndim != 1 or lo.shape != hi.shape or lo.size < 2 or not np.all(lo < hi):
            raise ValueError(f"bounds must be 1-D of equal length >= 2 with lower < upper, got {lo} and {hi}")
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise ValueError(f"seed must be an integer >= 0, got {seed!r}")
        if not (math.isfinite(sigma0) and sigma0 > 0):
            raise ValueError(f"sigma0 must be positive, got {sigma0!r}")
        self._lower, self._upper, self._seed = lo, hi, int(seed)
        self._sigma0, self._popsize, self._tolfun, self._tolx = float(sigma0), int(popsize), float(tolfun), float(tolx)
        if not (math.isfinite(incpopsize) and incpopsize >= 1):
            raise ValueError(f"incpopsize must be >= 1, got {incpopsize!r}")
        self._incpopsize = float(incpopsize)
        if not (math.isfinite(mean_range) and 0 < mean_range <= 1):
            raise ValueError(f"mean_range must be in (0, 1], got {mean_range!r}")
        self._mean_range = float(mean_range)
        self._lambda = self._popsize or 4 + int(3 * math.log(lo.size))   # of the current (re)start
        self._rng = np.random.Generator(np.random.PCG64(np.random.SeedSequence(self._seed)))
        self._np_state = np.random.RandomState(self._rng.integers(2**32)).get_state()
        self._generation = 0
        self._evaluations = 0
        self._best = None
        self.restarts: list[dict] = []
        self._es = self._new_strategy()
        self._pending = None
        self._snapshot = self._dump()

    # -- the package ---------------------------------------------------------------------------

    def _new_strategy(self):
        """A fresh cma.CMAEvolutionStrategy from a random mean in the bounds."""
        import cma
        x0 = self._rng.uniform(self._lower, self._lower + self._mean_range * (self._upper - self._lower))
        opts = {"bounds": [self._lower.tolist(), self._upper.tolist()], "BoundaryHandler": "BoundTransform",
                "seed": np.nan, "randn": _Randn(int(self._rng.integers(2**32))), "verbose": -9, "verb_log": 0,
                "verb_disp": 0, "verb_filenameprefix": "",
                "tolfun": self._tolfun, "tolx": self._tolx}
        opts["popsize"] = self._lambda
        with _random_state(self):
            return cma.CMAEvolutionStrategy(x0.tolist(), self._sigma0, opts)

    # -- ask / tell ----------------------------------------------------------------------------

    def ask(self):
        """Return (genomes uint8[n, 64 d], x float64[n, d]) of the current generation (no side effects)."""
        if self._pending is None:
            with _random_state(self):
                self._pending = np.array(self._es.ask(), dtype=np.float64)
        return float_genomes(self._pending), self._pending.copy()

    def tell(self, fitness):
        """Record the fitness of the asked candidates (maximised; NaN raises); restart when converged."""
        if self._pending is None:
            raise RuntimeError("tell() before ask()")
        f = np.asarray(fitness, dtype=np.float64)
        if f.shape != (len(self._pending),):
            raise ValueError(f"fitness must have shape ({len(self._pending)},), got {f.shape}")
        if np.isnan(f).any():
            raise ValueError("fitness contains NaN")
        X = self._pending
        with _random_state(self):
            self._es.tell(list(X), (-f).tolist())
        i = int(np.argmax(f))
        if self._best is None or f[i] > self._best.fitness:
            self._best = Best(float_genomes(X[i:i + 1])[0], X[i].copy(), float(f[i]))
        self._pending = None
        self._generation += 1
        self._evaluations += len(f)
        stop = {k: v for k, v in self._es.stop().items() if k not in IGNORED_STOPS}
        if stop:
            self.restarts.append({"generation": self._generation - 1, "reason": ",".join(sorted(stop)),
                                  "evaluations": self._evaluations})
            self._lambda = int(round(self._lambda * self._incpopsize))      # IPOP when incpopsize > 1
            self._es = self._new_strategy()
        self._snapshot = self._dump()

    # -- properties ----------------------------------------------------------------------------

    @property
    def best(self):
        """The best candidate so far (``Best``), or None before the first tell."""
        return self._best

    @property
    def generation(self):
        """Generations told so far (over all restarts)."""
        return self._generation

    @property
    def popsize(self):
        """Candidates per generation."""
        return int(self._es.popsize)

    def config(self):
        """Return the constructor arguments as plain data."""
        return {"method": "cma", "lower": self._lower.tolist(), "upper": self._upper.tolist(), "seed": self._seed,
                "sigma0": self._sigma0, "popsize": self._popsize, "tolfun": self._tolfun, "tolx": self._tolx,
                "incpopsize": self._incpopsize, "mean_range": self._mean_range}

    # -- state ---------------------------------------------------------------------------------

    def _dump(self) -> bytes:
        """Pickle of everything after the last tell (the pending ask is not part of the state)."""
        return pickle.dumps({"version": STATE_VERSION, "config": self.config(), "es": self._es,
                             "rng": self._rng.bit_generator.state, "np_state": self._np_state, "lambda": self._lambda,
                             "generation": self._generation, "evaluations": self._evaluations,
                             "best": None if self._best is None else (self._best.x.tolist(), self._best.fitness),
                             "restarts": list(self.restarts)}, protocol=4)

    def state_bytes(self) -> bytes:
        """The state after the last tell, as bytes (a pickle: only for the run's own checkpoint)."""
        return self._snapshot

    @classmethod
    def from_state_bytes(cls, data: bytes):
        """Return the optimiser restored from `state_bytes` (trusted data only); it continues exactly."""
        state = pickle.loads(data)
        if state.get("version") != STATE_VERSION:
            raise ValueError(f"unsupported CMA-ES state version {state.get('version')!r}")
        c = state["config"]
        opt = cls.__new__(cls)
        opt._lower, opt._upper = np.array(c["lower"]), np.array(c["upper"])
        opt._seed, opt._sigma0, opt._popsize = c["seed"], c["sigma0"], c["popsize"]
        opt._tolfun, opt._tolx, opt._incpopsize, opt._lambda = c["tolfun"], c["tolx"], c["incpopsize"], state["lambda"]
        opt._mean_range = float(c.get("mean_range", 1.0))
        bitgen = np.random.PCG64()
        bitgen.state = state["rng"]
        opt._rng = np.random.Generator(bitgen)
        opt._np_state = state["np_state"]
        opt._es = state["es"]
        opt._generation, opt._evaluations = int(state["generation"]), int(state["evaluations"])
        b = state["best"]
        opt._best = None if b is None else Best(float_genomes(np.array([b[0]]))[0], np.array(b[0]), float(b[1]))
        opt.restarts = list(state["restarts"])
        opt._pending = None
        opt._snapshot = data
        return opt
