"""`jumpopt reproduce` on the tiny study (2 seeds, 300 simulations): report, table, figures, resume, bad input, notebook."""
import json
from pathlib import Path

import pytest

from jumpopt import reproduce
from jumpopt.cli import main
from jumpopt.config import MUSCLES
from jumpopt.simulate import Simulator

from runner_helpers import execute_notebook

TINY = ["--seeds", "2", "--max-evaluations", "300", "--gap-evaluations", "10", "--executor", "serial", "--no-progress"]
NOTEBOOK = Path(__file__).resolve().parents[1] / "notebooks" / "paper.ipynb"
CONFIGS = Path(__file__).resolve().parents[1] / "configs"


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    """One tiny study run straight through (GA at the paper's settings, 300 simulations per seed)."""
    runs = tmp_path_factory.mktemp("studies")
    assert main(["reproduce", "--runs-dir", str(runs), "--name", "tiny", *TINY, "--json"]) == 0
    return runs / "tiny"


def _table(path) -> dict:
    data = json.loads((Path(path) / "table.json").read_text())
    return {k: data[k] for k in ("table", "gap", "bands")}


def test_report_holds_table_and_seven_figures(tiny):
    """report.md has the table beside the paper's numbers and links the seven PNGs, which exist."""
    text = (tiny / "report.md").read_text()
    runs = reproduce.load_runs(tiny)
    assert sorted(runs["model"]) == ["hill", "hill", "huxley", "huxley"]
    assert (runs["simulations"] <= 300).all() and runs["finished"].all()
    hill, hux = (runs.loc[runs["model"] == m, "height"].max() for m in ("hill", "huxley"))
    assert f"| optimal height (m) | {hill:.6f} | {hux:.6f} | 1.516 | 1.508 |" in text
    assert f"{1e3 * (hux - hill):+.2f} mm" in text
    for row in ("height above upright standing", "push-off from the first switch", "push-off from the start of motion",
                "spread over seeds", "loss when the other model's optimum is used", "Huxley − Hill",
                "simulations (all seeds)", "## Cost", "wall time (s)", "## Residual gap", "## Acceptance bands"):
        assert row in text, row
    for m in MUSCLES:
        assert f"| CE work {m} (J) |" in text
    for name in reproduce.FIGURES:
        assert f"]({name})" in text
        assert (tiny / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert len(list(tiny.glob("*.png"))) == 7


def test_stages_are_the_models_own_simulations(tiny):
    """Crossing over, the reference solver and the optima are what simulating the best seeds gives."""
    study = reproduce.load_study(tiny)
    spec = reproduce.StudySpec(**study.spec)
    t_hill = reproduce.best_switch_times(study.runs, "hill")
    t_hux = reproduce.best_switch_times(study.runs, "huxley")
    on_hux = Simulator(reproduce.base_config(spec, "huxley")).run(t_hill, record=False)
    assert study.crossover["hill_on_huxley"]["height"] == pytest.approx(on_hux.height, abs=1e-12)
    assert study.crossover["hill_on_huxley"]["loss"] == pytest.approx(study.runs.query("model == 'huxley'")["height"].max()
                                                                      - on_hux.height, abs=1e-12)
    on_hill = Simulator(reproduce.base_config(spec, "hill")).run(t_hux, record=False)
    assert study.crossover["huxley_on_hill"]["height"] == pytest.approx(on_hill.height, abs=1e-12)
    hill = Simulator(reproduce.base_config(spec, "hill")).run(t_hill, record=False)
    assert study.optima["hill"]["ce_work"] == pytest.approx(list(hill.ce_work), rel=1e-12)
    assert hill.height == pytest.approx(study.runs.query("model == 'hill'")["height"].max(), abs=1e-12)
    # the reference solver is another discretisation of the same CE: within 1 mm of huxley-fast on the same pattern
    fast = study.runs.query("model == 'huxley'")["height"].max()
    assert study.reference["height"] == pytest.approx(fast, abs=1e-3)
    assert study.reference["height"] != fast
    nx = study.reference_nx
    assert set(nx.columns) == {"t", "x", "n"} and nx["t"].nunique() > 5 and nx["n"].max() <= 1.0 + 1e-9
    # every gap row is present; varied rows change the model they name and carry a re-optimisation
    keys = [g["key"] for g in study.gap]
    assert keys == [d.key for d in reproduce.GAP_DETAILS]
    eps = next(g for g in study.gap if g["key"] == "eps")["models"]
    assert list(eps) == ["huxley"] and eps["huxley"]["fixed_change"] != 0.0 and eps["huxley"]["simulations"] <= 10


def test_killed_then_resumed_gives_the_same_table(tiny, tmp_path):
    """A study stopped after its first run, then resumed, ends with the table of the straight-through study."""
    args = ["reproduce", "--runs-dir", str(tmp_path), "--name", "tiny", *TINY]
    assert main(args + ["--stop-after-runs", "1"]) == 130
    assert (tmp_path / "tiny" / "hill-s1" / "best_trajectory.parquet").is_file()
    assert not (tmp_path / "tiny" / "hill-s2").exists() and not (tmp_path / "tiny" / "report.md").exists()
    assert main(args + ["--resume"]) == 0
    assert _table(tmp_path / "tiny") == _table(tiny)


def test_bad_input_is_one_line_exit_2(tiny, tmp_path, capsys):
    """An existing study is never overwritten; wrong options name the option."""
    base = ["reproduce", "--runs-dir", str(tiny.parent), "--no-progress"]
    before = (tiny / "report.md").read_text()
    cases = [(base + ["--name", "tiny", *TINY[:4]], "a study exists; add --resume"),
             (base + ["--name", "tiny", "--seeds", "3", "--max-evaluations", "300", "--gap-evaluations", "10",
                      "--resume"], "the study was started with seeds = 2, not 3"),
             (base + ["--name", "tiny", *TINY[:6], "--resume", "--hill-config", str(CONFIGS / "hill.toml")],
              "the study was started with hill_config_hash"),
             (base + ["--name", "missing", "--resume"], "no study to resume"),
             (base + ["--name", "x", "--seeds", "0"], "--seeds: expected a positive integer"),
             (base + ["--name", "x", "--max-evaluations", "-5"], "expected a positive integer"),
             (base + ["--name", "x", "--gap-evaluations", "-1"], "--gap-evaluations"),
             (base + ["--name", "x", "--hill-config", str(tmp_path / "nope.toml")], "nope.toml")]
    for argv, message in cases:
        capsys.readouterr()
        assert main(argv) == 2, argv
        err = capsys.readouterr().err
        assert message in err and err.count("\n") == 1, (argv, err)
    assert (tiny / "report.md").read_text() == before
    assert not (tiny.parent / "x").exists() and not (tiny.parent / "missing").exists()
    with pytest.raises(SystemExit) as exc:
        main(base + ["--name", "x", "--optimizer", "bfgs"])
    assert exc.value.code == 2


def test_paper_notebook_executes(tiny, monkeypatch):
    """notebooks/paper.ipynb renders the study's table and its seven figures."""
    monkeypatch.setenv("JUMPOPT_STUDY", str(tiny))
    text, images = execute_notebook(NOTEBOOK)
    hill = reproduce.load_runs(tiny).query("model == 'hill'")["height"].max()
    assert f"optimal height (m) {hill:.6f}" in " ".join(text.split())
    assert images == 7
