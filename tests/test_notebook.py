"""notebooks/analysis.ipynb executes (nbclient) on a tiny run that the test makes, and shows that run."""
from pathlib import Path

import pytest

from jumpopt.runner import optimize

from runner_helpers import tiny_config

NOTEBOOK = Path(__file__).resolve().parents[1] / "notebooks" / "analysis.ipynb"


def test_analysis_notebook_executes(tmp_path, monkeypatch):
    """Every cell runs; the printed best height is the run's; the three figures are drawn."""
    nbformat = pytest.importorskip("nbformat")
    nbclient = pytest.importorskip("nbclient")
    summary = optimize(tiny_config(tmp_path, "nb", ga__population=8, ga__max_generations=4))
    monkeypatch.setenv("JUMPOPT_RUN", str(tmp_path / "nb"))
    monkeypatch.setenv("MPLBACKEND", "Agg")
    nb = nbformat.read(NOTEBOOK, as_version=4)
    assert all(not c.get("outputs") for c in nb.cells if c.cell_type == "code")    # stored without outputs
    nbclient.NotebookClient(nb, timeout=300, kernel_name="python3",
                            resources={"metadata": {"path": str(NOTEBOOK.parent)}}).execute()
    outputs = [o for c in nb.cells if c.cell_type == "code" for o in c.outputs]
    assert not [o for o in outputs if o.output_type == "error"]
    text = "".join(o.get("text", "") for o in outputs if o.output_type == "stream")
    assert f"4 generations, 32 evaluations, {summary['simulations']} simulations, finished (max_generations)" in text
    assert f"best height {summary['best']['height']:.6f} m" in text
    assert sum("image/png" in o.get("data", {}) for o in outputs) == 3
