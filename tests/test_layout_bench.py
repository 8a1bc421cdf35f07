"""Kernel layouts generated from field lists (parameterised by the number of muscles), the method registry,
and `jumpopt bench` (its JSON shape; speed itself is measured, never asserted)."""
import json

import numpy as np
import pytest

from jumpopt import bench
from jumpopt.cli import main
from jumpopt.config import IntegratorConfig, load_config, with_overrides
from jumpopt.errors import ConfigError
from jumpopt.simulate import Simulator, integrators as I, layout as L


def test_jump_layout_offsets_and_sizes():
    """The six-muscle layout is the documented one (docs/model.md §10); five muscles shrink every block."""
    y6, w6 = L.jump_layouts(6)
    assert (y6["phi"], y6["phid"], y6["gamma"], y6["work"], y6.size) == (0, 4, 8, 14, 20)
    assert [w6[f] for f in ("fy", "comy", "mom", "lcerel", "fce", "stim", "extra0")] == [1, 3, 6, 10, 34, 52, 58]
    assert w6.size == L.NW == 70 and L.N_SHARED == 20
    y5, w5 = L.jump_layouts(5)
    assert y5.size == 8 + 2 * 5 and w5.size == 10 + (8 + L.N_EXTRA) * 5
    assert w5["fse"] == 10 + 3 * 5


def test_layout_accessors():
    """get/put by name, per-muscle entries, and a one-line error outside a block."""
    w = np.arange(L.NW, dtype=float)
    assert L.W.get(w, "fy") == L.W_FY
    np.testing.assert_array_equal(L.W.get(w, "fce"), np.arange(L.W_FCE, L.W_FCE + 6))
    assert L.W.get(w, "fce", 2) == L.W_FCE + 2
    rows = np.tile(w, (3, 1))
    np.testing.assert_array_equal(L.W.get(rows, "comy"), [L.W_COMY] * 3)
    y = np.zeros(L.N_SHARED)
    L.Y.put(y, "gamma", 0.5)
    assert y[L.Y_GAMMA:L.Y_GAMMA + 6].tolist() == [0.5] * 6 and y.sum() == 3.0
    with pytest.raises(IndexError, match="fce\\[6\\]"):
        L.W.get(w, "fce", 6)
    with pytest.raises(ValueError, match="twice"):
        L.Layout("x", [("a", 1), ("a", 2)])


def test_integrator_vectors_have_no_unused_fields():
    """Every option/info field has a distinct slot; the method registry matches the config's choices."""
    assert len(set(I.OPTS.offset.values())) == I.N_OPTS == len(I.OPTS.fields)
    assert I.INFO.size == 11 and I.IOPTS.size == 7
    assert set(I.METHODS) == {"adaptive", "heun"}
    assert I.METHODS["heun"].fixed_step and not I.METHODS["adaptive"].fixed_step


def test_pi_beta_validated_and_changes_the_steps(hill_config):
    """pi_beta outside [0, 0.1] is refused; PI control (0.04) takes other steps than the default I control."""
    with pytest.raises(ConfigError, match="pi_beta"):
        IntegratorConfig(pi_beta=0.5).validate("integrator")
    a = Simulator(hill_config).run(record=False)
    b = Simulator(with_overrides(hill_config, {"integrator.pi_beta": 0.04})).run(record=False)
    assert a.ok and b.ok and a.n_rhs != b.n_rhs
    assert abs(a.height - b.height) < 1e-6                 # both within the scipy gate of tests/test_against_scipy.py


def test_ga_mix_is_fixed():
    """200 near-optimal + 200 random patterns on [0, 0.5] s, the same every time."""
    mix = bench.ga_mix(200)
    assert len(mix) == 400 and mix == bench.ga_mix(200)
    arr = np.array(mix)
    assert arr.min() >= 0.0 and arr.max() <= 0.5


def test_bench_json_shape(capsys):
    """`jumpopt bench --json` prints the documented object; models left out are absent."""
    assert main(["bench", "--models", "hill-adaptive", "--repeats", "1", "--no-ga", "--no-compile", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out) == {"machine", "models"}
    m = out["models"]["hill-adaptive"]
    assert set(m) >= {"ms_per_jump", "rhs", "steps", "us_per_rhs", "x_real_time", "x_hill_adaptive"}
    assert m["status"] == "ok" and m["x_hill_adaptive"] == 1.0
    ref = Simulator(load_config(bench.configs_dir() / "hill.toml")).run(bench.P1, record=False)
    assert (m["rhs"], m["steps"]) == (ref.n_rhs, ref.n_steps)


def test_bench_bad_model(capsys):
    """An unknown model name: one line naming --models, exit 2."""
    assert main(["bench", "--models", "hill-rk4", "--no-ga", "--no-compile"]) == 2
    err = capsys.readouterr().err
    assert "--models" in err and "hill-rk4" in err and len(err.strip().splitlines()) == 1


def test_bench_ratio_compares_runs_of_the_same_round(monkeypatch):
    """The machine slows 3x halfway through: the ratio to Hill stays the true 2.0 (a ratio of medians over
    models timed one after another would read 6.0), and every model is timed `repeats` times, interleaved."""
    import importlib
    import types

    clock = {"t": 0.0, "calls": 0}
    cost = {"hill-adaptive": 1.0, "huxley-dm": 2.0}

    class FakeSimulator:
        def __init__(self, name):
            self.name = name

        def run(self, pattern, record=False):
            clock["calls"] += 1
            clock["t"] += cost[self.name] * (3.0 if clock["calls"] > 8 else 1.0)   # calls 1..2 warm up
            return types.SimpleNamespace(n_steps=10, n_rhs=60, pushoff_from_switch=0.3, status="ok", height=1.5,
                                         takeoff_time=0.35)

    monkeypatch.setattr(importlib.import_module("jumpopt.simulate"), "Simulator", FakeSimulator)
    monkeypatch.setattr(bench, "_config", lambda name: name)
    monkeypatch.setattr(bench, "time", types.SimpleNamespace(perf_counter=lambda: clock["t"], process_time=lambda: 0.0))
    out = bench.time_models(["hill-adaptive", "huxley-dm"], 7)
    assert out["huxley-dm"]["x_hill_adaptive"] == 2.0 and out["hill-adaptive"]["x_hill_adaptive"] == 1.0
    assert out["huxley-dm"]["repeats"] == out["hill-adaptive"]["repeats"] == 7
    assert out["hill-adaptive"]["ms_per_jump"] == 3000.0 and out["huxley-dm"]["ms_per_jump"] == 6000.0


def test_bench_pool_passes_are_abba_and_busy_is_the_pools_own(monkeypatch):
    """The machine slows 3x after the 8th pool pass: the 2-worker speed-up stays the true 1.8 (each pass is compared
    with the other pool's pass beside it), worker_busy reads each pool's own efficiency (1.0 and 0.9), the machine
    baseline reads the fake machine's own 2-process speed-up (1.6) and the pool's share of it (1.8 / 1.6), and the mix
    cost ratio is the in-process 2.0 of a mix simulation over the good jump."""
    import importlib
    import types

    clock = {"t": 0.0, "passes": 0}
    efficiency = {1: 1.0, 2: 0.9}
    per_item = 1e-3

    class FakePool:
        def __init__(self, evaluator, workers):
            self.workers = workers

        def __enter__(self):
            return self

        def __exit__(self, *exc):
            return False

        def map(self, items):
            clock["passes"] += 1
            slow = 3.0 if clock["passes"] > 8 else 1.0
            seconds = [per_item * slow] * len(items)
            clock["t"] += sum(seconds) / (self.workers * efficiency[self.workers])
            return [{"seconds": s} for s in seconds]

    class FakeSpinPool(FakePool):
        def __init__(self, workers):
            self.workers = workers

        def map(self, fn, items):
            assert fn is bench.spin
            slow = 3.0 if clock["passes"] > 8 else 1.0
            clock["t"] += 0.01 * slow * len(items) / (self.workers * machine[self.workers])
            return iter([0.0] * len(items))

    machine = {1: 1.0, 2: 0.8}

    class FakeSimulator:
        def __init__(self, config):
            pass

        def run(self, pattern, record=False):
            clock["t"] += 1.0 if tuple(pattern) == bench.P2 else 2.0
            return types.SimpleNamespace(status="ok")

    runner = importlib.import_module("jumpopt.runner")
    monkeypatch.setattr(runner, "ProcessPool", FakePool)
    monkeypatch.setattr(runner, "Evaluator", lambda config: None)
    monkeypatch.setattr(bench, "_spin_pool", FakeSpinPool)
    monkeypatch.setattr(importlib.import_module("jumpopt.simulate"), "Simulator", FakeSimulator)
    monkeypatch.setattr(importlib.import_module("jumpopt.config"), "load_config", lambda path: None)
    monkeypatch.setattr(bench, "time", types.SimpleNamespace(perf_counter=lambda: clock["t"]))
    out = bench.ga_throughput(5, 3)
    assert clock["passes"] == 2 + 2 * 12                       # a warm-up per pool, then 12 ABBA rounds of both
    assert out["speedup_2_over_1"] == pytest.approx(1.8, rel=1e-12)
    assert out["worker_busy"]["1"] == pytest.approx(1.0, rel=1e-12)
    assert out["worker_busy"]["2"] == pytest.approx(0.9, rel=1e-12)
    assert out["machine_speedup_2_over_1"] == pytest.approx(1.6, rel=1e-12)
    assert out["speedup_over_machine"] == pytest.approx(1.8 / 1.6, rel=1e-12)
    assert out["mix_cost_ratio"] == 2.0 and out["mix_statuses"] == {"ok": 10}
