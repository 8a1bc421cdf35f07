"""notebooks/analysis.ipynb executes (nbclient) on a tiny run that the test makes, and shows that run."""
from pathlib import Path

from jumpopt.runner import optimize

from runner_helpers import execute_notebook, tiny_config

NOTEBOOK = Path(__file__).resolve().parents[1] / "notebooks" / "analysis.ipynb"


def test_analysis_notebook_executes(tmp_path, monkeypatch):
    """Every cell runs; the printed best height is the run's; the three figures are drawn."""
    summary = optimize(tiny_config(tmp_path, "nb", ga__population=8, ga__max_generations=4))
    monkeypatch.setenv("JUMPOPT_RUN", str(tmp_path / "nb"))
    monkeypatch.setenv("MPLBACKEND", "Agg")
    text, images = execute_notebook(NOTEBOOK)
    assert f"4 generations, 32 evaluations, {summary['simulations']} simulations, finished (max_generations)" in text
    assert f"best height {summary['best']['height']:.6f} m" in text
    assert images == 3
