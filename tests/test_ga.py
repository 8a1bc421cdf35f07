"""Tests of the GA core: encoding, operators, ask/tell state, controller, and the acceptance test."""

import json
import pickle

import numpy as np
import pytest

from jumpopt.ga import (
    ControllerState,
    GeneticAlgorithm,
    crossover,
    crossover_masks,
    decode,
    elitism,
    encode,
    gene_integers,
    genome_from_hex,
    genome_hex,
    genome_key,
    grid_step,
    integers_to_genomes,
    integers_to_values,
    mutate,
    run,
    tournament_select,
)

LO, HI = np.zeros(6), np.full(6, 0.5)
T_STAR = np.array([0.0312, 0.25001, 0.4321, 0.1, 0.37, 0.0047])
BUDGET = 50_000
SEEDS = range(10)


# -- test objectives (vectorised over the population, separable so the grid optimum is exact) --

def quadratic(x):
    """-sum (T - T*)^2."""
    return -np.sum((x - T_STAR) ** 2, axis=-1)


RIPPLE_A, RIPPLE_L = 0.01, 0.1


def rastrigin_like(x):
    """-sum [u^2 + A (1 - cos(2 pi u / L))] / (1 + 2 pi^2 A / L^2), u = T - T*.

    Normalised to curvature 2 at T* (as the quadratic), so the same 1e-9 tolerance asks for the
    same grid precision. With A = 0.01, L = 0.1 each gene has 4-5 local maxima on [0, 0.5]
    (10^4 local maxima in all), the global one at T*.
    """
    u = x - T_STAR
    c = 1.0 / (1.0 + 2.0 * np.pi**2 * RIPPLE_A / RIPPLE_L**2)
    return -c * np.sum(u**2 + RIPPLE_A * (1.0 - np.cos(2.0 * np.pi * u / RIPPLE_L)), axis=-1)


def grid_optimum(f, bits=16):
    """Return (f at the best grid point, its gene integers) of a separable f, by enumeration."""
    values = integers_to_values(np.arange(2**bits)[:, None], LO[:1], HI[:1], bits)[:, 0]
    best_k = []
    for i in range(LO.size):
        x = np.tile(T_STAR, (values.size, 1))
        x[:, i] = values
        best_k.append(int(np.argmax(f(x))))
    k = np.array(best_k)
    return float(f(integers_to_values(k, LO, HI, bits)[None])[0]), k


def local_maxima_per_gene(f, bits=16):
    """Return the number of local maxima of f along each gene (others at T*), on the grid."""
    values = integers_to_values(np.arange(2**bits)[:, None], LO[:1], HI[:1], bits)[:, 0]
    counts = []
    for i in range(LO.size):
        x = np.tile(T_STAR, (values.size, 1))
        x[:, i] = values
        fi = f(x)
        interior = (fi[1:-1] > fi[:-2]) & (fi[1:-1] > fi[2:])
        counts.append(int(interior.sum() + (fi[0] > fi[1]) + (fi[-1] > fi[-2])))
    return counts


def ga_gaps(f, seeds=SEEDS, **options):
    """Return per seed (grid-optimum gap, simulations) of a default GA run with the budget."""
    f_opt, _ = grid_optimum(f)
    out = []
    for seed in seeds:
        ga = GeneticAlgorithm(LO, HI, seed=seed, **options)
        result = run(ga, f, max_evaluations=BUDGET, max_generations=5000)
        out.append((f_opt - result.best.fitness, result.evaluations))
    return np.array(out)


# -- encoding ---------------------------------------------------------------------------------

@pytest.mark.parametrize("bad", [0, 33, -1, 1.5, True, "16"])
def test_bits_validation(bad):
    with pytest.raises(ValueError, match="bits must be an integer in 1..32"):
        decode(np.zeros(16, np.uint8), 0.0, 1.0, bad, "binary")


def test_coding_validation():
    with pytest.raises(ValueError, match="coding must be one of"):
        decode(np.zeros(16, np.uint8), 0.0, 1.0, 16, "grey")


@pytest.mark.parametrize("coding", ["binary", "gray"])
@pytest.mark.parametrize("bits", [1, 3, 16, 32])
def test_integer_round_trip(coding, bits):
    rng = np.random.default_rng(1)
    k = rng.integers(0, 2**bits, size=(50, 4), dtype=np.int64)
    k[0] = [0, 2**bits - 1, 0, 2**bits - 1]
    genomes = integers_to_genomes(k, bits, coding)
    assert genomes.shape == (50, 4 * bits) and genomes.dtype == np.uint8
    np.testing.assert_array_equal(gene_integers(genomes, bits, coding), k)
    lo, hi = np.array([0.0, -1.0, 2.0, 0.0]), np.array([0.5, 1.0, 3.0, 1e-3])
    x = decode(genomes, lo, hi, bits, coding)
    np.testing.assert_array_equal(encode(x, lo, hi, bits, coding), genomes)
    np.testing.assert_array_equal(x[0], [lo[0], hi[1], lo[2], hi[3]])


@pytest.mark.parametrize("coding", ["binary", "gray"])
def test_encode_is_nearest_grid_point(coding):
    v = np.array([0.0312, 0.25001, 0.4321, 0.1, 0.37, 0.0047])
    x = decode(encode(v, LO, HI, 16, coding), LO, HI, 16, coding)
    step = 0.5 / 65535
    assert np.all(np.abs(x - v) <= step / 2 + 1e-15)
    np.testing.assert_array_equal(gene_integers(encode(v, LO, HI, 16, coding), 16, coding),
                                  [0x0FF9, 0x8001, 0xDD3B, 0x3333, 0xBD70, 0x0268])
    np.testing.assert_array_equal(decode(encode([-1.0, 9.0], 0.0, 0.5, 16, coding), 0.0, 0.5, 16, coding),
                                  [0.0, 0.5])


def test_grid_spacing():
    for bits in (1, 4, 16):
        k = np.arange(2**bits)[:, None]
        x = integers_to_values(k, [0.0], [0.5], bits)[:, 0]
        step = 0.5 / (2**bits - 1)
        assert grid_step(0.0, 0.5, bits) == step
        np.testing.assert_allclose(np.diff(x), step, rtol=0, atol=1e-15)
        assert x[0] == 0.0 and x[-1] == 0.5
    assert grid_step(0.0, 0.5, 16) == pytest.approx(7.62951094834821e-06, rel=1e-14)


def test_gray_neighbours_differ_in_one_bit():
    k = np.arange(2**16 - 1)[:, None]
    for coding, expected_max in (("gray", 1), ("binary", 16)):
        a = integers_to_genomes(k, 16, coding)
        b = integers_to_genomes(k + 1, 16, coding)
        distance = (a != b).sum(axis=1)
        assert distance.min() == 1 and distance.max() == expected_max
    cliff = integers_to_genomes(np.array([[0x7FFF], [0x8000]]), 16, "binary")
    assert (cliff[0] != cliff[1]).sum() == 16


def test_hex_layout():
    k = np.array([0x8001, 0x0000, 0xFFFF, 0x1234, 0xABCD, 0x0F0F])
    g = integers_to_genomes(k, 16, "binary")
    assert genome_hex(g, 16, 6) == "8001" "0000" "ffff" "1234" "abcd" "0f0f"
    assert len(genome_hex(g, 16, 6)) == 24
    gray = integers_to_genomes(k, 16, "gray")  # stored bits: k ^ (k >> 1)
    assert genome_hex(gray, 16, 6) == "c001" "0000" "8000" "1b2e" "fe2b" "0888"
    np.testing.assert_array_equal(genome_from_hex("c00100008000" "1b2efe2b0888", 16, 6), gray)
    # 3 genes x 3 bits = 9 bits 101 011 111 -> 1010 1111 1(000) -> "af8", padded at the end
    nine = np.array([1, 0, 1, 0, 1, 1, 1, 1, 1], np.uint8)
    assert genome_hex(nine, 3, 3) == "af8"
    assert genome_key(nine) == "af8"
    np.testing.assert_array_equal(genome_from_hex("af8", 3, 3), nine)
    with pytest.raises(ValueError, match="non-zero padding"):
        genome_from_hex("af9", 3, 3)
    with pytest.raises(ValueError, match="shape"):
        genome_hex(nine, 3, 4)


# -- operators --------------------------------------------------------------------------------

def test_elitism_and_tournament():
    rng = np.random.default_rng(0)
    pop = rng.integers(0, 2, size=(8, 10), dtype=np.uint8)
    fit = np.array([3.0, 9.0, 1.0, 9.0, -np.inf, 5.0, 0.0, 2.0])
    elite = elitism(pop, fit, 3)
    np.testing.assert_array_equal(elite, pop[[1, 3, 5]])
    winners = tournament_select(fit, 4000, 2, np.random.default_rng(5))
    # binary tournament with replacement: P(win) = ((r + 1)^2 - r^2) / n^2 for rank r from the bottom
    freq = np.bincount(winners, minlength=8) / 4000
    assert abs(freq[4] - 1 / 64) < 0.01  # the worst wins only when drawn twice
    assert abs(freq[1] + freq[3] - (64 - 36) / 64) < 0.03
    assert np.all(tournament_select(fit, 100, 1, np.random.default_rng(1)) < 8)
    assert set(tournament_select(fit, 50, 200, np.random.default_rng(2)).tolist()) <= {1, 3}


@pytest.mark.parametrize("kind", ["uniform", "one_point", "two_point"])
def test_crossover(kind):
    rng = np.random.default_rng(3)
    a = rng.integers(0, 2, size=(500, 40), dtype=np.uint8)
    b = rng.integers(0, 2, size=(500, 40), dtype=np.uint8)
    ca, cb = crossover(a, b, kind, 0.8, np.random.default_rng(4))
    np.testing.assert_array_equal(ca ^ cb, a ^ b)  # each bit position is swapped or kept
    np.testing.assert_array_equal(np.where(ca == a, b, a), cb)
    masks = crossover_masks(2000, 40, kind, np.random.default_rng(6))
    if kind == "uniform":
        assert abs(masks.mean() - 0.5) < 0.01
    else:
        edges = np.abs(np.diff(masks.astype(int), axis=1)).sum(axis=1)
        assert np.all(edges == (1 if kind == "one_point" else 2))
        assert not masks[:, 0].any()
    clone_a, clone_b = crossover(a, b, kind, 0.0, np.random.default_rng(4))
    np.testing.assert_array_equal(clone_a, a)
    np.testing.assert_array_equal(clone_b, b)
    zeros, ones = np.zeros((2000, 40), np.uint8), np.ones((2000, 40), np.uint8)
    crossed = (crossover(zeros, ones, kind, 0.8, np.random.default_rng(8))[0] != 0).any(axis=1)
    assert abs(crossed.mean() - 0.8) < 0.03


def test_mutation_rate():
    pop = np.zeros((1000, 96), np.uint8)
    np.testing.assert_array_equal(mutate(pop, 0.0, np.random.default_rng(0)), pop)
    np.testing.assert_array_equal(mutate(pop, 1.0, np.random.default_rng(0)), 1 - pop)
    flipped = mutate(pop, 1 / 96, np.random.default_rng(0))
    assert abs(flipped.sum() / 1000 - 1.0) < 0.1  # about one flip per genome


# -- ask / tell -------------------------------------------------------------------------------

def test_ask_tell_basics():
    ga = GeneticAlgorithm(LO, HI, seed=7)
    assert (ga.population_size, ga.n_genes, ga.n_bits, ga.coding, ga.generation) == (100, 6, 96, "gray", 0)
    assert ga.mutation_rate == 1 / 96 and ga.best is None
    g, x = ga.ask()
    g2, x2 = ga.ask()
    np.testing.assert_array_equal(g, g2)  # ask has no side effects
    assert g.shape == (100, 96) and g.dtype == np.uint8 and x.shape == (100, 6)
    assert abs(g.mean() - 0.5) < 0.02
    np.testing.assert_array_equal(x, decode(g, LO, HI, 16, "gray"))
    f = quadratic(x)
    ga.tell(f)
    assert ga.generation == 1
    assert ga.best.fitness == f.max()
    np.testing.assert_array_equal(ga.best.genome, g[np.argmax(f)])
    elites = np.argsort(-f, kind="stable")[:5]
    np.testing.assert_array_equal(ga.ask()[0][:5], g[elites])
    with pytest.raises(ValueError, match="NaN"):
        ga.tell(np.full(100, np.nan))
    with pytest.raises(ValueError, match="shape"):
        ga.tell(np.zeros(99))
    assert ga.generation == 1


def test_option_validation():
    with pytest.raises(ValueError, match="n_elite"):
        GeneticAlgorithm(LO, HI, seed=0, n_elite=100)
    with pytest.raises(ValueError, match="crossover must be one of"):
        GeneticAlgorithm(LO, HI, seed=0, crossover="blend")
    with pytest.raises(ValueError, match="mutation_rate"):
        GeneticAlgorithm(LO, HI, seed=0, mutation_rate=1.5)
    with pytest.raises(ValueError, match="lower < upper"):
        GeneticAlgorithm(HI, LO, seed=0)
    with pytest.raises(ValueError, match="bits must be an integer in 1..32"):
        GeneticAlgorithm(LO, HI, seed=0, bits=40)


def _sequence(ga, n):
    """Return the asked genomes of n generations under the quadratic."""
    out = []
    for _ in range(n):
        g, x = ga.ask()
        out.append(g)
        ga.tell(quadratic(x))
    return np.array(out)


def test_same_seed_same_populations():
    a = _sequence(GeneticAlgorithm(LO, HI, seed=11), 20)
    b = _sequence(GeneticAlgorithm(LO, HI, seed=11), 20)
    c = _sequence(GeneticAlgorithm(LO, HI, seed=12), 20)
    np.testing.assert_array_equal(a, b)
    assert (a[0] != c[0]).mean() > 0.4
    # pins the stream: the first bits of seed 11
    assert genome_key(a[0][0]) == genome_key(GeneticAlgorithm(LO, HI, seed=11).ask()[0][0])


@pytest.mark.parametrize("options", [{}, {"coding": "binary", "crossover": "two_point", "n_elite": 0,
                                          "tournament_size": 3, "mutation_rate": 0.02}])
def test_state_dict_round_trip(options):
    ga = GeneticAlgorithm(LO, HI, seed=3, **options)
    _sequence(ga, 9)
    state = ga.state_dict()
    via_json = GeneticAlgorithm.from_state(json.loads(json.dumps(state)))
    via_pickle = GeneticAlgorithm.from_state(pickle.loads(pickle.dumps(state)))
    assert via_json.state_dict() == state
    rest = _sequence(ga, 15)
    np.testing.assert_array_equal(_sequence(via_json, 15), rest)
    np.testing.assert_array_equal(_sequence(via_pickle, 15), rest)
    assert via_json.best.fitness == ga.best.fitness and via_json.generation == ga.generation == 24


# -- controller -------------------------------------------------------------------------------

class Counting:
    """An evaluate that counts calls and rows."""

    def __init__(self, f):
        self.f, self.calls, self.rows = f, 0, 0

    def __call__(self, x):
        self.calls += 1
        self.rows += len(x)
        return self.f(x)


def test_memo_hits_are_free():
    ga = GeneticAlgorithm(LO, HI, seed=5)
    genomes, x = ga.ask()
    memo = {genome_key(g): float(v) for g, v in zip(genomes, quadratic(x))}
    initial = dict(memo)
    ev = Counting(quadratic)
    reports = []
    result = run(ga, ev, max_generations=1, memo=memo, callback=reports.append)
    assert ev.calls == 0 and ev.rows == 0
    assert result.evaluations == 0 and result.state.cache_hits == 100
    assert reports[0].cache_hit.all() and reports[0].new_evaluations == 0
    # next generation: the 5 elites (and any clones) are hits; only distinct misses are evaluated
    result = run(ga, ev, max_generations=2, state=result.state)
    rep = []
    ga2 = GeneticAlgorithm(LO, HI, seed=5)
    run(ga2, quadratic, max_generations=2, callback=rep.append)
    keys = [genome_key(g) for g in rep[1].genomes]
    n_new = len(set(keys) - set(initial))
    assert ev.calls == 1 and ev.rows == n_new == result.evaluations
    assert n_new <= 95 and rep[1].cache_hit[:5].all()
    assert rep[1].cache_hit.sum() == 100 - n_new
    assert rep[0].evaluations == len(set(genome_key(g) for g in rep[0].genomes))


def test_duplicates_within_a_generation_evaluated_once():
    ga = GeneticAlgorithm(LO, HI, seed=0, population_size=4, n_elite=1)
    ga._population[:] = ga._population[0]  # four copies of one genome
    ev = Counting(quadratic)
    reports = []
    run(ga, ev, max_generations=1, callback=reports.append)
    assert ev.rows == 1
    np.testing.assert_array_equal(reports[0].cache_hit, [False, True, True, True])


def test_nan_from_evaluate_raises():
    ga = GeneticAlgorithm(LO, HI, seed=0)
    with pytest.raises(ValueError, match="NaN"):
        run(ga, lambda x: np.full(len(x), np.nan), max_generations=1)


def test_evaluation_budget_is_never_exceeded():
    ga = GeneticAlgorithm(LO, HI, seed=2)
    reports = []
    result = run(ga, quadratic, max_evaluations=1000, callback=reports.append)
    assert result.stop_reason == "max_evaluations"
    assert result.evaluations <= 1000 and result.evaluations == reports[-1].evaluations
    genomes, _ = ga.ask()  # the generation that did not fit
    misses = len(set(genome_key(g) for g in genomes) - set(result.state.memo))
    assert result.evaluations + misses > 1000
    assert result.generations == ga.generation == len(reports) == 11


def test_stall_stop():
    ga = GeneticAlgorithm(LO, HI, seed=0)
    result = run(ga, lambda x: np.zeros(len(x)), stall_generations=7, stall_tol=1e-5)
    assert result.stop_reason == "stall" and result.generations == 8
    ga = GeneticAlgorithm(LO, HI, seed=0)
    result = run(ga, quadratic, max_generations=30, stall_generations=10, stall_tol=1e-5)
    assert result.stop_reason == "max_generations" and result.generations == 30
    with pytest.raises(ValueError, match="at least one"):
        run(GeneticAlgorithm(LO, HI, seed=0), quadratic)


def _record(reports):
    """Return the comparable content of a list of reports."""
    return [(r.generation, genome_key(r.genomes.ravel()), r.fitness.tolist(), r.cache_hit.tolist(),
             r.evaluations, r.best.fitness) for r in reports]


@pytest.mark.parametrize("stop, reason, n_generations", [
    ({"max_generations": 40}, "max_generations", 40),
    ({"max_evaluations": 2500}, "max_evaluations", 28),
    ({"stall_generations": 10, "stall_tol": 1e-5, "max_generations": 200}, "stall", 43),
])
def test_resume_from_callback_checkpoint_is_exact(stop, reason, n_generations):
    full = []
    ref = run(GeneticAlgorithm(LO, HI, seed=9), rastrigin_like, callback=full.append, **stop)
    assert (ref.stop_reason, ref.generations) == (reason, n_generations)
    snapshots = {}

    def checkpoint(report):
        snapshots[report.generation] = json.dumps({"ga": report.ga.state_dict(),
                                                   "controller": report.state.to_dict()})
        return report.generation == 12  # interrupt after generation 12

    first = []
    part = run(GeneticAlgorithm(LO, HI, seed=9), rastrigin_like,
               callback=lambda r: first.append(r) or checkpoint(r), **stop)
    assert part.stop_reason == "callback" and part.generations == 13
    saved = json.loads(snapshots[12])
    ga = GeneticAlgorithm.from_state(saved["ga"])
    state = ControllerState.from_dict(saved["controller"])
    second = []
    resumed = run(ga, rastrigin_like, callback=second.append, state=state, **stop)
    assert _record(first + second) == _record(full)
    assert (resumed.stop_reason, resumed.generations, resumed.evaluations) == \
           (ref.stop_reason, ref.generations, ref.evaluations)
    np.testing.assert_array_equal(resumed.best.genome, ref.best.genome)
    assert resumed.state.memo == ref.state.memo
    assert resumed.state.best_history == ref.state.best_history


def test_resume_with_rebuilt_memo_and_mismatch_check():
    snaps = {}
    ref = run(GeneticAlgorithm(LO, HI, seed=4), quadratic, max_generations=20,
              callback=lambda r: snaps.setdefault(r.generation, (r.ga.state_dict(), r.state.to_dict(include_memo=False),
                                                                 dict(r.state.memo))))
    ga_d, ctl_d, memo = snaps[6]
    assert ctl_d["memo"] is None
    with pytest.raises(ValueError, match="no memo"):
        ControllerState.from_dict(ctl_d)
    resumed = run(GeneticAlgorithm.from_state(ga_d), quadratic, max_generations=20,
                  state=ControllerState.from_dict(ctl_d, memo=memo))
    assert resumed.evaluations == ref.evaluations and resumed.best.fitness == ref.best.fitness
    with pytest.raises(ValueError, match="same checkpoint"):
        run(GeneticAlgorithm.from_state(ga_d), quadratic, max_generations=20,
            state=ControllerState.from_dict(snaps[5][1], memo=memo))


# -- acceptance -------------------------------------------------------------------------------

def test_grid_optimum_and_test_functions():
    f_opt, k = grid_optimum(quadratic)
    np.testing.assert_array_equal(k, [0x0FF9, 0x8001, 0xDD3B, 0x3333, 0xBD70, 0x0268])
    assert -2e-11 < f_opt < 0
    r_opt, rk = grid_optimum(rastrigin_like)
    np.testing.assert_array_equal(rk, k)
    assert local_maxima_per_gene(rastrigin_like) == [4, 5, 5, 5, 5, 4]
    assert local_maxima_per_gene(quadratic) == [1] * 6


@pytest.mark.parametrize("f", [quadratic, rastrigin_like], ids=["quadratic", "rastrigin_like"])
def test_acceptance_default_ga_reaches_grid_optimum(f):
    out = ga_gaps(f)
    gaps, sims = out[:, 0], out[:, 1]
    assert np.all(sims <= BUDGET) and np.all(sims > 0.99 * BUDGET)
    assert np.all(gaps >= 0)
    assert (gaps < 1e-9).sum() >= 9, gaps


def test_acceptance_plain_binary_fails_on_the_cliff():
    gaps = ga_gaps(quadratic, coding="binary")[:, 0]
    assert (gaps < 1e-9).sum() < 9, gaps
    assert np.median(gaps) > 1e-6  # stalls some 2.5e-5 short, e.g. gene 2 at 0x7FFF or 0x8000


@pytest.mark.parametrize("f", [quadratic, rastrigin_like], ids=["quadratic", "rastrigin_like"])
def test_random_search_with_the_same_budget_does_not_get_there(f):
    f_opt, _ = grid_optimum(f)
    gaps = []
    for seed in SEEDS:
        rng = np.random.Generator(np.random.PCG64(np.random.SeedSequence(seed)))
        genomes = rng.integers(0, 2, size=(BUDGET, 96), dtype=np.uint8)
        gaps.append(f_opt - f(decode(genomes, LO, HI, 16, "gray")).max())
    assert min(gaps) > 1e-5, gaps
