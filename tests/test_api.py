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


def test_a_hill_jump_imports_and_loads_only_the_hill_kernels():
    """A fresh interpreter's Hill jump imports no other CE module, task or runner, and compiles/loads only DOPRI5's address form.

    The warm start (docs/model.md §8.1) is then numpy, numba and Numba's target set-up, plus this path alone."""
    code = ("import sys; from jumpopt.config import load_config; from jumpopt.simulate import Simulator, integrators as I; "
            f"Simulator(load_config({str(CONFIGS / 'hill.toml')!r})).run(record=False); "
            "print(sorted(m for m in sys.modules if m.startswith('jumpopt'))); "
            "print(len(I.dopri5_at.overloads), len(I.dopri5.overloads), len(I.heun_at.overloads), "
            "len(I.heun_ranged_at.overloads), len(I.heun.overloads), len(I.heun_ranged.overloads))")
    mods, counts = fresh(code).splitlines()
    loaded = set(eval(mods))
    assert "jumpopt.simulate.ce_hill" in loaded
    others = {m for m in loaded if m.startswith(("jumpopt.simulate.ce_", "jumpopt.fibre", "jumpopt.pendulum",
                                                 "jumpopt.runner", "jumpopt.analysis"))} - {"jumpopt.simulate.ce_hill"}
    assert not others and not loaded & {"jumpopt.simulate.lce_balance", "jumpopt.model.biophysical",
                                         "jumpopt.model.huxley", "jumpopt.crossbridge", "jumpopt.ga.cmaes"}
    assert counts == "1 0 0 0 0 0"


def test_the_command_line_parser_imports_no_kernel():
    """Building and using the CLI's parser imports neither numba nor pandas nor any CE module (it once imported
    jumpopt.studies for --only's choices, which compiled or loaded the Huxley reference CE at every command)."""
    out = fresh("import sys; from jumpopt.cli import build_parser; "
                "build_parser().parse_args(['optimize', 'configs/quick.toml']); "
                "build_parser().parse_args(['study', 'accuracy', '--only', 'P1']); "
                "print(sorted(m for m in sys.modules if m.split('.')[0] in ('numba', 'pandas') "
                "or m.startswith(('jumpopt.simulate', 'jumpopt.studies'))))")
    assert out == "[]"


def test_validating_a_config_compiles_nothing():
    """In a fresh interpreter, after jumpopt.load_config of every shipped jump config, numba is not imported.

    The pendulum configs (configs/pendulum-*.toml) are the pendulum task's own schema (docs/model.md §15)."""
    configs = sorted(str(p) for p in CONFIGS.rglob("*.toml") if not p.name.startswith("pendulum"))
    assert len(configs) >= 10
    out = fresh(f"import sys, jumpopt\nfor p in {configs!r}: jumpopt.load_config(p)\n"
                "print('numba' in sys.modules, 'jumpopt.simulate' in sys.modules)")
    assert out == "False False"


def test_imports_go_one_way_model_never_imports_config():
    """jumpopt.model (physics, muscle names, parameter sets, CE options) imports no jumpopt.config."""
    out = fresh("import sys, jumpopt.model.params, jumpopt.model.ce_options, jumpopt.model.parameter_sets, "
                "jumpopt.model.huxley, jumpopt.model.moments; print('jumpopt.config' in sys.modules)")
    assert out == "False"


def test_every_registered_ce_model_has_its_options_entry():
    """Each CE_TABLE line names a real config section (or None) and a kernel module that defines the seam."""
    import ast
    import importlib.util

    from jumpopt.config import Config
    from jumpopt.model.ce_options import CE_TABLE
    sections = {f for f in Config.__dataclass_fields__}
    for name, (section, module) in CE_TABLE.items():
        assert section is None or section in sections, name
        spec = importlib.util.find_spec(f"jumpopt.simulate.{module}")
        assert spec is not None, name
        tree = ast.parse(open(spec.origin).read())
        defined = {n.name for n in tree.body if isinstance(n, ast.FunctionDef)}
        assert {"rhs", "advance", "setup"} <= defined, (name, module)
