"""The run layer: evaluator, run-directory layout and logs, refusals, and the hash without [run]."""
import json
import pickle

import numpy as np
import pandas as pd
import pytest

import jumpopt
from jumpopt.config import MUSCLES, config_hash, loads_resolved, with_overrides
from jumpopt.errors import RunDirError
from jumpopt.ga import GeneticAlgorithm, genome_from_hex, genome_keys
from jumpopt.io import read_parquet
from jumpopt.runner import (
    EVALUATION_COLUMNS,
    GENERATION_COLUMNS,
    GENERATION_TIMING_COLUMNS,
    TIMING_COLUMNS,
    Evaluator,
    make_ga,
    optimize,
)
from jumpopt.runner.evaluator import _SIMULATORS

from runner_helpers import snapshot, tiny_config

P1 = (0.0556, 0.05, 0.0, 0.0285, 0.0, 0.0184)
GUARD = (0.1109, 0.1082, 0.0980, 0.1008, 0.0953, 0.0879)   # soleus to the 0.3 guard (test_against_scipy)


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    """One finished tiny serial run: (config, summary, run directory)."""
    root = tmp_path_factory.mktemp("runs")
    config = tiny_config(root)
    summary = optimize(config)
    return config, summary, root / "tiny"


def test_evaluator_returns_the_simulation(hill_config, make_sim):
    """fitness = height of Simulator.run; failures keep their status and a finite height; small pickle."""
    ev = Evaluator(hill_config)
    r = ev(P1)
    ref = make_sim(hill_config).run(P1, record=False)
    assert r["fitness"] == r["height"] == ref.height
    assert (r["takeoff_time"], r["pushoff_from_switch"], r["pushoff_from_motion"]) == \
        (ref.takeoff_time, ref.pushoff_from_switch, ref.pushoff_from_motion)
    assert r["status"] == "ok" and r["seconds"] > 0 and r["worker"].endswith(":" + str(__import__("os").getpid()))
    bad = ev(GUARD)
    assert bad["status"] == "lcerel_out" and np.isfinite(bad["fitness"]) and bad["fitness"] == bad["height"]
    blob = pickle.dumps(ev)
    assert len(blob) < 20_000 and b"Simulator" not in blob       # the simulator stays in the process
    again = pickle.loads(blob)
    assert again.simulator() is _SIMULATORS[ev.key] is ev.simulator()


def test_layout_and_columns(tiny_run):
    """The run directory holds every documented file; columns, rows and hex genomes are as documented."""
    config, summary, path = tiny_run
    names = {p.name for p in path.iterdir()}
    assert names == {"config.toml", "config_hash", "evaluations", "generations.parquet", "checkpoint.json",
                     "best.json", "best_trajectory.parquet", "provenance.json"}
    assert (path / "config_hash").read_text().strip() == config_hash(config) == summary["config_hash"]
    resolved = loads_resolved((path / "config.toml").read_text(), base_dir=config.base_dir)
    assert config_hash(resolved) == config_hash(config)
    files = sorted((path / "evaluations").iterdir())
    assert [f.name for f in files] == [f"gen_{g:05d}.parquet" for g in range(6)]
    ev, gen = jumpopt.load_run(path)
    assert list(ev.columns) == list(EVALUATION_COLUMNS + TIMING_COLUMNS)
    assert list(gen.columns) == list(GENERATION_COLUMNS + GENERATION_TIMING_COLUMNS)
    assert len(ev) == 6 * 12 and (ev.groupby("generation")["index"].apply(list) == [list(range(12))] * 6).all()
    assert ev["genome"].str.fullmatch(r"[0-9a-f]{24}").all()
    ga = make_ga(config)
    x = np.array([ga.decode(genome_from_hex(h, 16, 6)) for h in ev["genome"]])
    np.testing.assert_array_equal(x, ev[[f"t_{m}" for m in MUSCLES]].to_numpy())
    assert (ev["fitness"] == ev["height"]).all() and ev["status"].isin(["ok", "t_max", "lcerel_out", "non_finite",
                                                                        "step_cap"]).all()
    assert ev.loc[ev["cache_hit"], "seconds"].isna().all() and (ev.loc[~ev["cache_hit"], "seconds"] > 0).all()


def test_cache_hits_and_summary_are_consistent(tiny_run):
    """A cache hit repeats an earlier simulation of its genome; the summary counts what the rows say."""
    config, summary, path = tiny_run
    ev, gen = jumpopt.load_run(path)
    first = ev[~ev["cache_hit"]]
    assert first["genome"].is_unique                         # each genome simulated once
    assert ev["genome"].map(lambda g: g in set(first["genome"])).all()
    hits = ev[ev["cache_hit"]].merge(first, on="genome", suffixes=("", "_first"))
    for c in ("fitness", "height", "takeoff_time", "pushoff_from_motion", "status"):
        assert (hits[c] == hits[c + "_first"]).all()
    assert (hits["generation"] >= hits["generation_first"]).all()
    by = ev.groupby("generation")
    np.testing.assert_array_equal(gen["simulations"], by["cache_hit"].apply(lambda h: (~h).sum()))
    np.testing.assert_array_equal(gen["cache_hits"], by["cache_hit"].sum())
    np.testing.assert_array_equal(gen["simulations_total"], np.cumsum(gen["simulations"]))
    np.testing.assert_array_equal(gen["generation_best"], by["fitness"].max())
    np.testing.assert_array_equal(gen["best"], np.maximum.accumulate(gen["generation_best"]))
    np.testing.assert_allclose(gen["mean"], by["fitness"].mean(), rtol=1e-14)
    np.testing.assert_array_equal(gen["failures"], by["status"].apply(lambda s: (s != "ok").sum()))
    assert summary["simulations"] == len(first) == gen["simulations_total"].iloc[-1]
    assert summary["cache_hits"] == int(ev["cache_hit"].sum()) and summary["generations"] == 6


def test_best_json_and_trajectory(tiny_run, make_sim):
    """best.json is the best logged row; re-simulating it gives its height; the trajectory ends at take-off."""
    config, summary, path = tiny_run
    run = jumpopt.load_run(path)
    best = run.best
    row = run.evaluations.loc[run.evaluations["fitness"].idxmax()]
    assert best["genome"] == row["genome"] == run.generations["best_genome"].iloc[-1]
    assert best["height"] == row["height"] == summary["best"]["height"]
    assert best["found_in_generation"] == int(run.evaluations.loc[run.evaluations["genome"] == row["genome"],
                                                                  "generation"].min())
    T = [best["switch_times"][m] for m in MUSCLES]
    assert make_sim(config).run(T, record=False).height == best["height"]
    assert run.trajectory["t"].iloc[-1] == pytest.approx(best["takeoff_time"], abs=1e-12)
    assert run.finished and best["stop_reason"] == "max_generations" and best["generations"] == 6
    assert json.loads((path / "checkpoint.json").read_text())["memo_size"] == summary["simulations"]


def test_simulation_budget_counts_simulations_not_cache_hits(tmp_path):
    """With max_evaluations = 40 the run stops before a generation that would pass 40 simulations."""
    config = tiny_config(tmp_path, ga__max_generations=0, ga__max_evaluations=40)
    summary = optimize(config)
    gen = jumpopt.load_run(tmp_path / "tiny").generations
    assert summary["stop_reason"] == "max_evaluations"
    assert summary["simulations"] == gen["simulations_total"].iloc[-1] <= 40
    run = jumpopt.load_run(tmp_path / "tiny")
    nxt = GeneticAlgorithm.from_state(run.checkpoint["ga"])          # the generation that was not run
    memo = set(run.evaluations["genome"])
    misses = {k for k in genome_keys(nxt.ask()[0]) if k not in memo}
    assert summary["simulations"] + len(misses) > 40                  # ... because its misses would pass 40
    assert gen["cache_hits"].sum() > 0 and len(gen) * 12 > summary["simulations"]


def test_run_directory_refusals_leave_it_untouched(tiny_run, tmp_path):
    """Same config without --resume, another config, a foreign folder, nothing to resume: refused, no write."""
    config, _, path = tiny_run
    before = snapshot(path)
    with pytest.raises(RunDirError, match="a run of this config exists .finished after generation 5.; add --resume"):
        optimize(config)
    other = with_overrides(config, {"ga.seed": 8})
    with pytest.raises(RunDirError, match="holds a run of another config"):
        optimize(other)
    with pytest.raises(RunDirError, match="holds a run of another config"):
        optimize(other, resume=True)
    assert snapshot(path) == before
    foreign = tmp_path / "tiny"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("mine")
    with pytest.raises(RunDirError, match="not a jumpopt run directory"):
        optimize(with_overrides(config, {"run.runs_dir": str(tmp_path)}))
    with pytest.raises(RunDirError, match="no run to resume"):
        optimize(with_overrides(config, {"run.runs_dir": str(tmp_path), "run.name": "new"}), resume=True)
    assert [p.name for p in tmp_path.iterdir()] == ["tiny"] and (foreign / "notes.txt").read_text() == "mine"


def test_resuming_a_finished_run_changes_nothing(tiny_run):
    """--resume on a finished run re-checks the stopping rule and evaluates nothing."""
    config, summary, path = tiny_run
    logs = sorted((path / "evaluations").iterdir())
    before = {f.name: read_parquet(f) for f in logs}
    again = optimize(config, resume=True)
    assert again["new_simulations"] == 0 and again["generations"] == 6 and again["resumed_from"] == 6
    assert again["best"] == summary["best"]
    for f in logs:
        pd.testing.assert_frame_equal(read_parquet(f), before[f.name])


def test_hash_ignores_execution_fields(hill_config):
    """executor, workers, scheduler, chunk size, run folder and progress do not change the hash; the seed does."""
    h = config_hash(hill_config)
    for key, value in (("run.executor", "dask"), ("run.workers", 7), ("run.chunksize", 3), ("run.runs_dir", "x"),
                       ("run.name", "other"), ("run.progress", False), ("run.retries", 0),
                       ("run.connect_timeout", 1.0), ("run.checkpoint_seconds", 0.0)):
        ov = {key: value}
        if key == "run.executor":
            ov["run.scheduler"] = "tcp://somewhere:8786"
        assert config_hash(with_overrides(hill_config, ov)) == h, key
    for key, value in (("ga.seed", 1), ("ga.population", 50), ("ga.coding", "binary"), ("ga.t_hi", 0.4)):
        assert config_hash(with_overrides(hill_config, {key: value})) != h, key
