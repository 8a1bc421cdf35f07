"""The numerical studies: convergence of the reference Huxley solver and accuracy of the fast solvers."""
import pytest

from jumpopt.config import with_overrides
from jumpopt.errors import ConfigError
from jumpopt.studies import accuracy_study, convergence_study, plot_accuracy, plot_convergence, save_study

from conftest import CONFIGS, load_phi0


def test_convergence_study_small(tmp_path):
    """On a coarse grid the height error against the finest run shrinks with dx and with dt; files written."""
    cfg = with_overrides(load_phi0(CONFIGS / "huxley.toml"), {"huxley.dx": 0.05})
    table = convergence_study(cfg, dxs=(0.025, 0.05, 0.1), dts=(5e-6, 1e-5, 2e-5), progress=False)
    dx = table[table.study == "dx"].sort_values("dx")
    dt = table[table.study == "dt"].sort_values("dt")
    assert dx["height_error"].iloc[0] == 0.0 and dt["height_error"].iloc[0] == 0.0
    assert dx["height_error"].iloc[1] < dx["height_error"].iloc[2]
    assert dt["height_error"].iloc[1] < dt["height_error"].iloc[2]
    assert (table["status"] == "ok").all() and (table["balance_max"] < 1e-3).all()
    assert dx["bins_per_muscle"].iloc[0] > 3 * dx["bins_per_muscle"].iloc[2]
    table_path, fig = save_study(table, tmp_path, "convergence", plot_convergence)
    assert table_path.exists() and fig.stat().st_size > 10_000


def test_convergence_study_needs_the_reference_model():
    """Only the reference Huxley CE has a bin grid to refine."""
    with pytest.raises(ConfigError, match="model.muscle"):
        convergence_study(load_phi0(CONFIGS / "hill.toml"))


def test_accuracy_study_fast_vs_coarse_reference(tmp_path):
    """huxley-fast against a (coarse, quick) reference: the columns the harness reports, errors small."""
    ref = with_overrides(load_phi0(CONFIGS / "huxley.toml"), {"huxley.dx": 0.02})
    fast = load_phi0(CONFIGS / "huxley-fast.toml")
    table = accuracy_study(ref, {"huxley-fast": fast}, patterns={"P1": (0.0556, 0.05, 0.0, 0.0285, 0.0, 0.0184)},
                           progress=False)
    row = table.iloc[0]
    assert row.status == row.status_ref == "ok"
    assert abs(row.dheight) < 2e-3 and abs(row.dtakeoff) < 2e-4 and row.max_dF < 1e-2
    assert row.rms_dF_vas <= row.max_dF_vas
    _, fig = save_study(table, tmp_path, "accuracy", plot_accuracy)
    assert fig.stat().st_size > 10_000


def test_unstable_step_is_reported_not_a_false_takeoff():
    """Heun at dt = 1e-4 is unstable for the reference scheme: status diverged, not an 'ok' from garbage."""
    cfg = with_overrides(load_phi0(CONFIGS / "huxley.toml"), {"huxley.dx": 0.05, "integrator.dt": 1e-4})
    from jumpopt.simulate import Simulator
    res = Simulator(cfg).run(record=False)
    assert str(res.status) == "diverged"
