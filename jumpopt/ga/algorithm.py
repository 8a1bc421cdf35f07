"""The genetic algorithm as an ask/tell state machine (maximisation), in the style of pints.

``ask()`` returns the current population and changes nothing, so it may be called any number
of times; ``tell(fitness)`` records the fitness of that population, updates the best, and breeds
the next population with the seeded Generator. All random numbers are drawn in ``__init__``
(initial population: i.i.d. fair bits) and in ``tell`` (see ``operators.breed`` for the order),
never by the evaluator, so results do not depend on how evaluation is parallelised.

``state_dict()`` is plain JSON/pickle data (ints, floats, strings, lists, dicts) holding the
configuration, the generation counter, the current population (hex strings), the best so far
and the bit-generator state; ``GeneticAlgorithm.from_state(d)`` continues exactly the same
sequence as an uninterrupted instance.

Defaults and the evidence behind them
-------------------------------------
docs/model.md §12 (the 2019 study) proposes plain binary coding, n_elite = 1, binary tournament, uniform crossover
(p = 0.5 per bit) with rate 0.8 and per-bit mutation 1/n_bits. The defaults keep all of that
except ``coding="gray"`` and ``n_elite=5``, chosen by the acceptance test in ``tests/test_ga.py``:
maximise f(T) = -sum((T_i - T*_i)^2) on [0, 0.5]^6, 16 bits, population 100, at most 5e4
simulations, T* = (0.0312, 0.25001, 0.4321, 0.1, 0.37, 0.0047); grid optimum genes
(0x0ff9, 0x8001, 0xdd3b, 0x3333, 0xbd70, 0x0268), gene 2 one step above the binary Hamming
cliff 0x7fff/0x8000. Gap to the grid optimum, seeds 0..9 (pass: < 1e-9)::

    binary, n_elite=1 (§12) 2.5e-05 7.8e-10 6.8e-07 3.5e-10 5.6e-05 5.4e-05 3.9e-05 2.9e-05 2.5e-05 5.4e-05   2/10
    binary, n_elite=5       1.8e-08 1.5e-09 6.5e-04 3.9e-09 2.4e-06 6.4e-07 2.5e-05 2.5e-05 6.5e-04 6.4e-05   0/10
    gray,   n_elite=1       1.2e-10 4.3e-10 6.4e-11 3.7e-10 6.2e-11 8.8e-11 2.2e-10 4.0e-10 4.7e-11 1.4e-11  10/10
    gray,   n_elite=5       0 (the grid optimum itself) for every seed                                       10/10

Binary runs stall on cliffs, e.g. seed 0 ends at genes (0x0ff9, 0x7fff, 0xdd3b, 0x32ff, 0xc000,
0x0268). The multimodal test (a normalised Rastrigin-like ripple, A = 0.01, L = 0.1, 4-5 local
maxima per gene) gives binary 1/10 and 0/10, gray n_elite=1 9/10 (one seed in a side basin,
4.6e-4) and gray n_elite=5 10/10, all at gap 0. Over seeds 0..39, gray n_elite=5 reached the
exact grid optimum in 40/40 on both functions, while gray n_elite=1 had a worst quadratic gap of
9.3e-10, just inside the tolerance; so 5 elites is the default. Other variants tried (40 seeds,
one elite): per-bit rate 2/96 fails everywhere (0/40, gaps about 1e-7, too disruptive for the
last bits); rate 0.5/96, tournament 3, one- or two-point crossover pass the quadratic 40/40. On a
harder ripple (A = 0.005, L = 0.05) every variant tried, 5 elites included, got 24-35/40.
"""

from dataclasses import dataclass

import numpy as np

from .encoding import check_bits, check_coding, decode, genome_from_hex, genome_key, genome_keys
from .operators import breed, check_crossover

STATE_VERSION = 1


@dataclass(frozen=True)
class Best:
    """The best individual so far: genome (uint8 bits), decoded x, fitness."""

    genome: np.ndarray
    x: np.ndarray
    fitness: float


class GeneticAlgorithm:
    """Bit-string GA with elitism, tournament selection, crossover and per-bit mutation (maximises).

    Parameters
    ----------
    lower, upper : 1-D sequences of the gene bounds; their length is the number of genes.
    seed : int >= 0; the Generator is ``Generator(PCG64(SeedSequence(seed)))``.
    bits : bits per gene, 1..32.
    population_size : individuals per generation (>= 2).
    coding : "gray" (default; docs/model.md §12 says binary) or "binary" (see ``encoding``).
    n_elite : best genomes copied unchanged into the next generation (0 <= n_elite < population);
        default 5 (docs/model.md §12 says 1; see the module docstring).
    tournament_size : entrants per tournament, drawn with replacement (>= 1).
    crossover : "uniform" (per-bit swap, p = 0.5), "one_point" or "two_point".
    crossover_rate : probability that a pair of parents is crossed (else cloned), in [0, 1].
    mutation_rate : per-bit flip probability in [0, 1]; None means 1 / (n_genes * bits).
    """

    def __init__(self, lower, upper, *, seed, bits=16, population_size=100, coding="gray",
                 n_elite=5, tournament_size=2, crossover="uniform", crossover_rate=0.8,
                 mutation_rate=None):
        self._configure(lower, upper, seed, bits, population_size, coding, n_elite,
                        tournament_size, crossover, crossover_rate, mutation_rate)
        self._rng = np.random.Generator(np.random.PCG64(np.random.SeedSequence(self._seed)))
        self._population = self._rng.integers(0, 2, size=(self._pop, self.n_bits), dtype=np.uint8)
        self._generation = 0
        self._best_genome = None
        self._best_fitness = None

    def _configure(self, lower, upper, seed, bits, population_size, coding, n_elite,
                   tournament_size, crossover, crossover_rate, mutation_rate):
        """Validate and store the configuration."""
        lo = np.asarray(lower, dtype=np.float64)
        hi = np.asarray(upper, dtype=np.float64)
        if lo.ndim != 1 or lo.shape != hi.shape or lo.size == 0:
            raise ValueError(f"lower and upper must be 1-D of equal length >= 1, got {lo.shape} and {hi.shape}")
        if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi)) and np.all(lo < hi)):
            raise ValueError(f"bounds must be finite with lower < upper, got lower={lo}, upper={hi}")
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise ValueError(f"seed must be an integer >= 0, got {seed!r}")
        self._bits = check_bits(bits)
        self._coding = check_coding(coding)
        pop = _int(population_size, "population_size", 2)
        self._n_elite = _int(n_elite, "n_elite", 0)
        if self._n_elite >= pop:
            raise ValueError(f"n_elite must be < population_size={pop}, got {self._n_elite}")
        self._tournament_size = _int(tournament_size, "tournament_size", 1)
        self._crossover = check_crossover(crossover, lo.size * self._bits)
        self._crossover_rate = _rate(crossover_rate, "crossover_rate")
        self._mutation_rate = None if mutation_rate is None else _rate(mutation_rate, "mutation_rate")
        self._lower, self._upper, self._seed, self._pop = lo, hi, int(seed), pop

    # -- ask / tell ---------------------------------------------------------------------------

    def ask(self):
        """Return (genomes uint8[pop, n_bits], x float64[pop, n_genes]) of the current generation."""
        return self._population.copy(), self.decode(self._population)

    def tell(self, fitness):
        """Record the fitness of the asked population (maximised; NaN raises) and breed the next."""
        f = np.asarray(fitness, dtype=np.float64)
        if f.shape != (self._pop,):
            raise ValueError(f"fitness must have shape ({self._pop},), got {f.shape}")
        if np.isnan(f).any():
            raise ValueError(f"fitness has NaN at indices {np.flatnonzero(np.isnan(f)).tolist()}")
        i = int(np.argmax(f))
        if self._best_fitness is None or f[i] > self._best_fitness:
            self._best_genome = self._population[i].copy()
            self._best_fitness = float(f[i])
        self._population = breed(self._population, f, self._rng, n_elite=self._n_elite,
                                 tournament_size=self._tournament_size,
                                 crossover_kind=self._crossover,
                                 crossover_rate=self._crossover_rate,
                                 mutation_rate=self.mutation_rate)
        self._generation += 1

    # -- properties ---------------------------------------------------------------------------

    def decode(self, genomes):
        """Return the gene values of genomes under this GA's bounds, bits and coding."""
        return decode(genomes, self._lower, self._upper, self._bits, self._coding)

    @property
    def best(self):
        """The best individual told so far (a ``Best``), or None before the first tell."""
        if self._best_genome is None:
            return None
        return Best(self._best_genome.copy(), self.decode(self._best_genome), self._best_fitness)

    @property
    def generation(self):
        """Number of completed tells; also the index of the population ``ask`` returns."""
        return self._generation

    @property
    def population_size(self):
        """Individuals per generation."""
        return self._pop

    @property
    def n_genes(self):
        """Number of genes."""
        return self._lower.size

    @property
    def bits(self):
        """Bits per gene."""
        return self._bits

    @property
    def n_bits(self):
        """Bits per genome (n_genes * bits)."""
        return self._lower.size * self._bits

    @property
    def coding(self):
        """The gene coding, "binary" or "gray"."""
        return self._coding

    @property
    def lower(self):
        """Lower gene bounds (a copy)."""
        return self._lower.copy()

    @property
    def upper(self):
        """Upper gene bounds (a copy)."""
        return self._upper.copy()

    @property
    def mutation_rate(self):
        """Per-bit mutation probability in effect."""
        return 1.0 / self.n_bits if self._mutation_rate is None else self._mutation_rate

    def config(self):
        """Return the constructor arguments as plain data."""
        return {
            "lower": self._lower.tolist(), "upper": self._upper.tolist(), "seed": self._seed,
            "bits": self._bits, "population_size": self._pop, "coding": self._coding,
            "n_elite": self._n_elite, "tournament_size": self._tournament_size,
            "crossover": self._crossover, "crossover_rate": self._crossover_rate,
            "mutation_rate": self._mutation_rate,
        }

    # -- state --------------------------------------------------------------------------------

    def state_dict(self):
        """Return the full state as plain JSON/pickle-friendly data."""
        best = None
        if self._best_genome is not None:
            best = {"genome": genome_key(self._best_genome), "fitness": self._best_fitness}
        return {
            "version": STATE_VERSION,
            "config": self.config(),
            "generation": self._generation,
            "population": genome_keys(self._population),
            "best": best,
            "rng": _plain(self._rng.bit_generator.state),
        }

    @classmethod
    def from_state(cls, state):
        """Return a GA restored from ``state_dict()`` output; it continues the same sequence exactly."""
        if state.get("version") != STATE_VERSION:
            raise ValueError(f"unsupported GA state version {state.get('version')!r}")
        c = state["config"]
        ga = cls.__new__(cls)
        ga._configure(c["lower"], c["upper"], c["seed"], c["bits"], c["population_size"],
                      c["coding"], c["n_elite"], c["tournament_size"], c["crossover"],
                      c["crossover_rate"], c["mutation_rate"])
        if state["rng"].get("bit_generator") != "PCG64":
            raise ValueError(f"GA state rng must be PCG64, got {state['rng'].get('bit_generator')!r}")
        bitgen = np.random.PCG64()
        bitgen.state = state["rng"]
        ga._rng = np.random.Generator(bitgen)
        pop = [genome_from_hex(h, ga._bits, ga.n_genes) for h in state["population"]]
        if len(pop) != ga._pop:
            raise ValueError(f"GA state has {len(pop)} genomes, expected {ga._pop}")
        ga._population = np.array(pop, dtype=np.uint8)
        ga._generation = _int(state["generation"], "generation", 0)
        best = state["best"]
        ga._best_genome = None if best is None else genome_from_hex(best["genome"], ga._bits, ga.n_genes)
        ga._best_fitness = None if best is None else float(best["fitness"])
        return ga


def _int(value, name, minimum):
    """Return value as int, or raise ValueError unless it is an integer >= minimum."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise ValueError(f"{name} must be an integer >= {minimum}, got {value!r}")
    return int(value)


def _rate(value, name):
    """Return value as float, or raise ValueError unless it is a probability in [0, 1]."""
    v = float(value)
    if not 0.0 <= v <= 1.0:
        raise ValueError(f"{name} must be in [0, 1], got {value!r}")
    return v


def _plain(obj):
    """Return obj with numpy scalars turned into Python ones (dicts and lists recursed)."""
    if isinstance(obj, dict):
        return {str(k): _plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_plain(v) for v in obj]
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, np.floating):
        return float(obj)
    return obj
