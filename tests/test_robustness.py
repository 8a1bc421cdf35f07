"""Any switch-time vector gives a result: no exception, no NaN, a status for every failure (docs/model.md §9)."""
import itertools
import math
import os
from concurrent.futures import ProcessPoolExecutor

import numpy as np
import pytest

from conftest import CONFIGS

_SIM = None


def _init(overrides):
    """Worker: build the simulator once."""
    global _SIM
    from jumpopt.config import load_config, with_overrides
    from jumpopt.simulate import Simulator
    _SIM = Simulator(with_overrides(load_config(CONFIGS / "hill.toml"), overrides))


def _run(chunk):
    """Worker: simulate a chunk of switch-time vectors; (height, status, takeoff, pushoffs) per vector."""
    out = []
    for T in chunk:
        r = _SIM.run(T, record=False)
        out.append((r.height, int(r.status), r.takeoff_time, r.pushoff_from_switch, r.pushoff_from_motion,
                    sum(r.ce_work)))
    return out


def sweep(vectors, overrides):
    """Simulate many vectors on two processes."""
    chunks = np.array_split(np.asarray(vectors), 16)
    with ProcessPoolExecutor(max_workers=min(2, os.cpu_count() or 1), initializer=_init,
                             initargs=(overrides,)) as pool:
        return [row for part in pool.map(_run, chunks) for row in part]


def check(rows):
    """Every value finite; failures carry a non-ok status and a plausible height."""
    from jumpopt.simulate import Status
    for height, status, *rest in rows:
        assert all(math.isfinite(v) for v in (height, *rest))
        assert 0.0 < height < 3.0
    return {str(Status(s)): sum(1 for r in rows if r[1] == s) for s in {r[1] for r in rows}}


def test_random_and_corner_patterns_adaptive():
    """10^4 random vectors over [0, 0.5] s and the 64 corners, adaptive integrator."""
    rng = np.random.default_rng(20261212)
    vectors = np.vstack([rng.uniform(0.0, 0.5, (10_000, 6)),
                         np.array(list(itertools.product((0.0, 0.5), repeat=6)))])
    counts = check(sweep(vectors, {}))
    print("status counts:", counts)
    # measured: ok 2092, lcerel_out 7922, step_cap 50 of 10,064; a simulator that takes off too rarely or
    # too often (a sign, a unit, a dropped force term) leaves the band, other statuses may be added
    assert 0.19 < counts.get("ok", 0) / len(vectors) < 0.23
    assert 0.74 < counts.get("lcerel_out", 0) / len(vectors) < 0.82     # the guard ends most random patterns
    assert counts.get("step_cap", 0) / len(vectors) < 0.02


@pytest.mark.slow
def test_random_and_corner_patterns_heun():
    """The same with Heun at dt = 1e-5 (slow: ~0.1 s per jump)."""
    rng = np.random.default_rng(20261212)
    vectors = np.vstack([rng.uniform(0.0, 0.5, (10_000, 6)),
                         np.array(list(itertools.product((0.0, 0.5), repeat=6)))])
    counts = check(sweep(vectors, {"integrator.method": "heun"}))
    print("status counts:", counts)
    assert 0.19 < counts.get("ok", 0) / len(vectors) < 0.23      # the adaptive band: the same model
