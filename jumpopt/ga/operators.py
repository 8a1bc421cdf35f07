"""Genetic operators on bit-string populations (uint8 0/1 arrays), each with an explicit Generator.

All operators work on whole populations with numpy (no Python loop over bits or individuals)
and draw their random numbers in a fixed, documented order, so a seeded Generator gives the same
result on any machine. Fitness is maximised throughout.
"""

import numpy as np

CROSSOVERS = ("uniform", "one_point", "two_point")


def check_crossover(kind, n_bits):
    """Return ``kind``, or raise ValueError if it is unknown or needs more bits than ``n_bits``."""
    if kind not in CROSSOVERS:
        raise ValueError(f"crossover must be one of {CROSSOVERS}, got {kind!r}")
    need = {"uniform": 1, "one_point": 2, "two_point": 3}[kind]
    if n_bits < need:
        raise ValueError(f"{kind} crossover needs genomes of at least {need} bits, got {n_bits}")
    return kind


def elite_indices(fitness, n_elite):
    """Return the indices of the n_elite fittest individuals, best first (ties: lower index first)."""
    order = np.argsort(-np.asarray(fitness, dtype=np.float64), kind="stable")
    return order[:n_elite]


def elitism(population, fitness, n_elite):
    """Return copies of the n_elite fittest genomes, best first."""
    return population[elite_indices(fitness, n_elite)].copy()


def tournament_select(fitness, n_select, tournament_size, rng):
    """Return n_select parent indices, each the fittest of tournament_size drawn with replacement."""
    fitness = np.asarray(fitness, dtype=np.float64)
    entrants = rng.integers(0, fitness.size, size=(n_select, tournament_size))
    winner = np.argmax(fitness[entrants], axis=1)  # first entrant wins a tie
    return entrants[np.arange(n_select), winner]


def crossover_masks(n_pairs, n_bits, kind, rng):
    """Return a bool (n_pairs, n_bits) mask of the bits the two children take from the other parent."""
    check_crossover(kind, n_bits)
    if kind == "uniform":
        return rng.random((n_pairs, n_bits)) < 0.5
    pos = np.arange(n_bits)
    if kind == "one_point":
        cut = rng.integers(1, n_bits, size=n_pairs)  # swap the tail pos >= cut, cut in 1..n_bits-1
        return pos[None, :] >= cut[:, None]
    a = rng.integers(1, n_bits, size=n_pairs)  # two distinct cuts in 1..n_bits-1, uniform pair
    b = rng.integers(1, n_bits - 1, size=n_pairs)
    b = b + (b >= a)
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    return (pos[None, :] >= lo[:, None]) & (pos[None, :] < hi[:, None])


def crossover(parents_a, parents_b, kind, crossover_rate, rng):
    """Return two child arrays; each pair crosses with probability crossover_rate, else is cloned.

    Draw order: one uniform per pair (cross or clone), then the masks for every pair.
    """
    n_pairs, n_bits = parents_a.shape
    do = rng.random(n_pairs) < crossover_rate
    swap = crossover_masks(n_pairs, n_bits, kind, rng) & do[:, None]
    child_a = np.where(swap, parents_b, parents_a)
    child_b = np.where(swap, parents_a, parents_b)
    return child_a, child_b


def mutate(population, mutation_rate, rng):
    """Return a copy of the population with each bit flipped independently with mutation_rate."""
    flips = rng.random(population.shape) < mutation_rate
    return population ^ flips.astype(np.uint8)


def breed(population, fitness, rng, *, n_elite, tournament_size, crossover_kind, crossover_rate,
          mutation_rate):
    """Return the next population: elites unchanged, then mutated children of tournament winners.

    Draw order per generation: tournament entrants (2 * n_pairs rows), crossover flags, crossover
    masks, mutation uniforms (one per child bit). Parents are paired as (0, 1), (2, 3), ... of
    the selected list; children fill the slots after the elites in pair order, the second child
    of the last pair dropped when the number of children is odd.
    """
    pop, n_bits = population.shape
    n_children = pop - n_elite
    elites = elitism(population, fitness, n_elite)
    if n_children <= 0:
        return elites[:pop]
    n_pairs = -(-n_children // 2)
    parents = tournament_select(fitness, 2 * n_pairs, tournament_size, rng)
    child_a, child_b = crossover(population[parents[0::2]], population[parents[1::2]],
                                 crossover_kind, crossover_rate, rng)
    children = np.empty((2 * n_pairs, n_bits), dtype=np.uint8)
    children[0::2] = child_a
    children[1::2] = child_b
    children = mutate(children[:n_children], mutation_rate, rng)
    return np.concatenate([elites, children], axis=0)
