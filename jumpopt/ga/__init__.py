"""Genetic-algorithm core: bit-string encoding, operators, the ask/tell GA and its controller.

Knows nothing about muscles: it maximises any fitness of a vector of bounded reals on a grid.
"""

from .algorithm import Best, GeneticAlgorithm
from .controller import ControllerState, GenerationReport, RunResult, run
from .encoding import (
    CODINGS,
    decode,
    encode,
    gene_integers,
    genome_from_hex,
    genome_hex,
    genome_key,
    genome_keys,
    grid_step,
    integers_to_genomes,
    integers_to_values,
)
from .operators import (
    CROSSOVERS,
    breed,
    crossover,
    crossover_masks,
    elite_indices,
    elitism,
    mutate,
    tournament_select,
)

__all__ = [
    "Best", "GeneticAlgorithm",
    "ControllerState", "GenerationReport", "RunResult", "run",
    "CODINGS", "decode", "encode", "gene_integers", "genome_from_hex", "genome_hex",
    "genome_key", "genome_keys", "grid_step", "integers_to_genomes", "integers_to_values",
    "CROSSOVERS", "breed", "crossover", "crossover_masks", "elite_indices", "elitism", "mutate",
    "tournament_select",
]
