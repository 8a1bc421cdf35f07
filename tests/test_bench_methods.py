"""The pairs that benchmarks/bench_methods.py weighs (docs/model.md §8.1) are the methods they are named for:
consistent tableaus, order 5 with an embedded order 4 (Butcher's order conditions), and a driver that reaches a
known solution within its tolerance."""
import importlib.util

import numpy as np
import pytest

from conftest import CONFIGS

spec = importlib.util.spec_from_file_location("bench_methods", CONFIGS.parent / "benchmarks" / "bench_methods.py")
bm = importlib.util.module_from_spec(spec)
spec.loader.exec_module(bm)

PAIRS = {"dopri5": bm.dopri5, "tsit5": bm.tsit5}


def trees(order):
    """The rooted trees with `order` nodes, each a sorted tuple of its children's subtrees (Butcher)."""
    if order == 1:
        return [()]
    out = set()

    def forests(n, smallest):
        """Multisets of trees with n nodes in all, as sorted tuples, children no smaller than `smallest`."""
        if n == 0:
            yield ()
            return
        for size in range(1, n + 1):
            for t in trees(size):
                if (size, t) >= smallest:
                    for rest in forests(n - size, (size, t)):
                        yield ((size, t),) + rest

    for f in forests(order - 1, (0, ())):
        out.add(tuple(sorted(t for _, t in f)))
    return sorted(out)


def condition(A, w, tree):
    """w . Phi(t) - 1/gamma(t): the order condition of `tree` for weights w (zero when the pair meets it)."""
    def phi(t):
        v = np.ones(len(w))
        for child in t:
            v = v * (A @ phi(child))
        return v

    def size(t):
        return 1 + sum(size(c) for c in t)

    def gamma(t):
        return size(t) * np.prod([gamma(c) for c in t])

    return w @ phi(tree) - 1.0 / gamma(tree)


def test_trees_are_butchers():
    """1, 1, 2, 4, 9 rooted trees of orders 1-5 (17 conditions up to order 5)."""
    assert [len(trees(n)) for n in range(1, 6)] == [1, 1, 2, 4, 9]


@pytest.mark.parametrize("name", list(PAIRS))
def test_tableau_is_consistent(name):
    """c is A's row sums, the main weights sum to 1 and the error weights to 0, and the pair is FSAL."""
    c, A, b, e = PAIRS[name]()
    assert np.allclose(A.sum(axis=1), c, atol=1e-14)
    assert b.sum() == pytest.approx(1.0, abs=1e-14) and e.sum() == pytest.approx(0.0, abs=1e-14)
    assert np.array_equal(A[6], b) and c[6] == 1.0


@pytest.mark.parametrize("name", list(PAIRS))
def test_orders_five_and_four(name):
    """The main weights meet all 17 order conditions up to order 5, the embedded ones the 8 up to order 4 and not
    all of order 5 (else the error estimate would vanish)."""
    c, A, b, e = PAIRS[name]()
    for order in range(1, 6):
        for t in trees(order):
            assert abs(condition(A, b, t)) < 1e-12, (order, t)
            if order <= 4:
                assert abs(condition(A, b - e, t)) < 1e-12, (order, t)
    assert max(abs(condition(A, b - e, t)) for t in trees(5)) > 1e-4


def test_driver_steps_to_a_known_solution(monkeypatch):
    """The driver with the kernel's step control reaches exp(-t) at t = 2 within its tolerance, every rhs counted."""
    calls = []

    def evaluate(mdl, y, stim):
        calls.append(1)
        return {"ydot": -y}

    monkeypatch.setattr(bm, "evaluate", evaluate)
    monkeypatch.setattr(bm, "N_STATE", 1)
    y, n_rhs = bm.integrate(bm.dopri5(), None, np.array([1.0]), np.zeros(1), np.array([1.0]), 2.0, 1e-8)
    assert y[0] == pytest.approx(np.exp(-2.0), rel=1e-7)
    assert n_rhs == len(calls) and (n_rhs - 2) % 6 == 0      # a first rhs per piece (2 pieces), then 6 per trial step
