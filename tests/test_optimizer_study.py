"""`jumpopt study optimizers`, small: GA, CMA-ES and DE at equal budgets, checked against independent evaluations."""
import json
import subprocess
import sys

import pandas as pd
import pytest

from jumpopt.config import GAConfig, load_config, with_overrides
from jumpopt.ga import GeneticAlgorithm
from jumpopt.ga.cmaes import CMAES
from jumpopt.simulate import Simulator
from jumpopt.studies import optimizer_study

from conftest import CONFIGS

BUDGET = 120


@pytest.fixture(scope="module")
def study():
    """Two seeds of each optimiser on configs/hill.toml, 120 simulations, best reported at 60 and 120."""
    cfg = with_overrides(load_config(CONFIGS / "hill.toml"), {"run.executor": "serial"})
    return cfg, *optimizer_study(cfg, seeds=2, max_evaluations=BUDGET, checkpoints=(60,), progress=False)


def test_table_shape_and_order(study):
    """Every method and seed at each checkpoint; the best never falls with more simulations; median within range."""
    _, summary, runs = study
    assert list(summary["method"].unique()) == ["ga", "cma", "de"] and set(summary["simulations"]) == {60, BUDGET}
    assert (summary["seeds"] == 2).all()
    # no run exceeds the budget; a generation that would is not run (the GA: 100, CMA-ES: 13 x 9)
    assert runs.groupby("method")["simulations_run"].max().to_dict() == {"cma": 117, "de": BUDGET, "ga": 100}
    assert (summary["min"] <= summary["median"]).all() and (summary["median"] <= summary["max"]).all()
    wide = runs.pivot_table(index=["method", "seed"], columns="simulations", values="best")
    assert (wide[BUDGET] >= wide[60]).all() and (wide[60] > 0.9).all() and (wide[BUDGET] < 1.52).all()


def test_first_generation_best_matches_independent_simulations(study):
    """The GA's and CMA-ES's best after their first candidates equals a direct simulation of those candidates."""
    cfg, _, runs = study
    sim = Simulator(cfg)
    g = GAConfig()
    ga = GeneticAlgorithm(*cfg.optimizer.bounds(), seed=1, bits=g.bits, population_size=g.population)
    x = ga.ask()[1]
    assert len(x) == 100
    # the GA evaluates its 100 genomes first: the best at 60 is the max of the first 60 distinct ones
    first = [sim.run(t, record=False).height for t in x[:60]]
    got = runs[(runs.method == "ga") & (runs.seed == 1) & (runs.simulations == 60)]["best"].item()
    assert got == max(first)
    cma = CMAES(*cfg.optimizer.bounds(), seed=0, sigma0=cfg.cma.sigma0)
    xs = cma.ask()[1]
    got = runs[(runs.method == "cma") & (runs.seed == 0) & (runs.simulations == 60)]["best"].item()
    heights = [sim.run(t, record=False).height for t in xs]
    assert got >= max(heights)                 # 60 > 9: the first generation is inside


def test_cli_writes_table_and_figure(tmp_path):
    """The command prints the summary and writes optimizers.parquet, optimizers_runs.parquet and the figure."""
    p = subprocess.run([sys.executable, "-m", "jumpopt.cli", "study", "optimizers", str(CONFIGS / "hill.toml"),
                        "--seeds", "1", "--max-evaluations", "30", "--executor", "serial", "--out", str(tmp_path),
                        "--no-progress"], capture_output=True, text=True, check=False)
    assert p.returncode == 0, p.stderr
    table = pd.read_parquet(tmp_path / "optimizers.parquet")
    assert list(table.columns) == ["method", "simulations", "median", "min", "max", "seeds"]
    assert list(table["simulations"]) == [30, 30, 30]
    assert (tmp_path / "optimizers_runs.parquet").exists() and (tmp_path / "optimizers.png").stat().st_size > 10_000
    bad = subprocess.run([sys.executable, "-m", "jumpopt.cli", "study", "optimizers", str(CONFIGS / "hill.toml"),
                          "--seeds", "0"], capture_output=True, text=True, check=False)
    assert bad.returncode == 2 and bad.stderr.count("\n") == 1 and "--seeds" in bad.stderr
    assert json.dumps(table["median"].tolist())
