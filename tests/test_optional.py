"""Optional dependencies: without them, the commands that need them end in one line naming the extra."""
import os
import subprocess
import sys

import pytest

from conftest import CONFIGS

ROOT = CONFIGS.parent


@pytest.fixture()
def hidden(tmp_path):
    """An environment in which `import matplotlib` and `import distributed` fail as if not installed."""
    for name in ("matplotlib", "distributed"):
        (tmp_path / name).mkdir()
        (tmp_path / name / "__init__.py").write_text(
            f"raise ModuleNotFoundError(\"No module named '{name}'\", name='{name}')\n")
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(tmp_path), str(ROOT)]))
    return env


def cli(env, *args):
    """Run the CLI with env."""
    return subprocess.run([sys.executable, "-m", "jumpopt.cli", *args], capture_output=True, text=True, env=env)


@pytest.mark.parametrize("args,needle", [
    (("simulate", str(CONFIGS / "hill.toml"), "--plot", "{tmp}/x.png"), "--plot needs matplotlib"),
    (("fit-fv", str(CONFIGS / "hill.toml"), "--plot", "{tmp}/x.png"), "--plot needs matplotlib"),
    (("study", "convergence", str(CONFIGS / "huxley.toml")), "study convergence needs matplotlib"),
    (("optimize", str(CONFIGS / "quick.toml"), "--executor", "dask", "--runs-dir", "{tmp}/runs"),
     "run.executor = 'dask' needs dask[distributed]"),
])
def test_missing_optional_dependency_is_one_line_naming_the_extra(hidden, tmp_path, args, needle):
    """Exit 2, one line, the pip command with the extra; nothing written, no traceback."""
    args = [a.replace("{tmp}", str(tmp_path)) for a in args]
    p = cli(hidden, *args)
    assert p.returncode == 2, p.stderr
    extra = "dask" if "dask" in needle else "plot"
    assert needle in p.stderr and f"pip install -e '.[{extra}]'" in p.stderr
    assert "Traceback" not in p.stderr and len(p.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "x.png").exists() and not (tmp_path / "runs").exists()


def test_plot_works_after_a_plain_install():
    """matplotlib is a core dependency: the README's `pip install -e .` is enough for --plot."""
    import tomllib
    deps = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["dependencies"]
    assert any(d.startswith("matplotlib") for d in deps)
