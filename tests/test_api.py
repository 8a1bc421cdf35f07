"""The public API: `jumpopt` exports what a user needs, lazily (importing it compiles nothing)."""
import subprocess
import sys

import pytest

import jumpopt

from conftest import CONFIGS

REQUIRED = ("simulate", "Simulator", "load_config", "optimize", "load_run", "Status", "ConfigError",
            "GeneticAlgorithm", "Evaluator")


def fresh(code: str) -> str:
    """stdout of code run in a fresh interpreter."""
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    return p.stdout.strip()


def test_all_lists_the_api_and_every_name_resolves():
    """Every required name is in __all__ and is the object of the module that defines it."""
    from jumpopt.analysis.runs import load_run
    from jumpopt.errors import ConfigError
    from jumpopt.ga.algorithm import GeneticAlgorithm
    from jumpopt.runner.evaluator import Evaluator
    from jumpopt.runner.optimize import optimize
    from jumpopt.simulate import Simulator, simulate
    from jumpopt.simulate.result import Status
    assert set(REQUIRED) <= set(jumpopt.__all__)
    for name in jumpopt.__all__:
        assert getattr(jumpopt, name) is not None
    assert (jumpopt.simulate, jumpopt.Simulator, jumpopt.Status, jumpopt.optimize, jumpopt.load_run,
            jumpopt.ConfigError, jumpopt.GeneticAlgorithm, jumpopt.Evaluator) == (
        simulate, Simulator, Status, optimize, load_run, ConfigError, GeneticAlgorithm, Evaluator)
    assert not [n for n in jumpopt.__all__ if n not in REQUIRED and n.startswith("_") and n != "__version__"]
    with pytest.raises(AttributeError, match="no attribute 'nonsense'"):
        jumpopt.nonsense


def test_import_jumpopt_compiles_nothing():
    """In a fresh interpreter `import jumpopt` imports neither numba nor any jumpopt submodule."""
    out = fresh("import sys, jumpopt; print(sorted(m for m in sys.modules if m.split('.')[0] in "
                "('numba', 'jumpopt', 'pandas', 'scipy')))")
    assert out == "['jumpopt']"


def test_public_names_work_from_the_top_level():
    """jumpopt.simulate(path, T) runs and returns an ok Status from the same enum jumpopt.Status."""
    res = jumpopt.simulate(CONFIGS / "hill.toml", record=False)
    assert res.status is jumpopt.Status.OK and 1.50 < res.height < 1.51
