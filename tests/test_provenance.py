"""Run provenance: provenance.json records the code; a resume with other code is refused unless allowed."""
import importlib.metadata
import json
import platform
import subprocess
import sys

import numpy as np
import pytest
import scipy

from jumpopt.analysis import load_run
from jumpopt.errors import RunDirError
from jumpopt.runner import optimize, provenance

from runner_helpers import ROOT, snapshot, tiny_config, tiny_toml


def _git(*args):
    """git output in the repository root, or None when it is not a repository."""
    p = subprocess.run(["git", "-C", str(ROOT), *args], capture_output=True, text=True)
    return p.stdout.strip() if p.returncode == 0 else None


def test_run_records_the_code_that_made_it(tmp_path):
    """provenance.json: installed version, git commit and dirty state, python/numpy/numba/scipy; load_run has it."""
    optimize(tiny_config(tmp_path, "p", ga__max_generations=1))
    prov = json.loads((tmp_path / "p" / "provenance.json").read_text())
    assert prov["jumpopt_version"] == importlib.metadata.version("jumpopt")
    assert prov["python"] == platform.python_version() and prov["numpy"] == np.__version__
    assert prov["scipy"] == scipy.__version__ and prov["numba"] == importlib.metadata.version("numba")
    commit = _git("rev-parse", "HEAD")
    if commit is None:
        assert "git_commit" not in prov
    else:
        assert prov["git_commit"] == commit
        assert prov["git_dirty"] == bool(_git("status", "--porcelain", "--untracked-files=no"))
    assert load_run(tmp_path / "p").provenance == prov


def test_version_has_one_source():
    """jumpopt.__version__ is the package metadata's, not a second literal."""
    import jumpopt
    assert jumpopt.__version__ == importlib.metadata.version("jumpopt")
    assert "__version__ =" not in (ROOT / "jumpopt" / "__init__.py").read_text()


@pytest.mark.parametrize("field,value", [("jumpopt_version", "0.0.1"), ("git_commit", "0" * 40),
                                         ("git_dirty", "flipped")])
def test_resume_with_other_code_is_refused_unless_allowed(tmp_path, field, value):
    """Other version, commit or dirty state: one-line RunDirError, nothing touched; allowed: resumed and logged."""
    config = tiny_config(tmp_path, "r", ga__max_generations=2)
    optimize(config)
    path = tmp_path / "r" / "provenance.json"
    prov = json.loads(path.read_text())
    prov[field] = (not prov.get("git_dirty")) if value == "flipped" else value
    path.write_text(json.dumps(prov))
    before = snapshot(tmp_path / "r")
    with pytest.raises(RunDirError, match=rf"made by other code \({field} .* -> .*\); add --allow-code-change") as e:
        optimize(config, resume=True)
    assert "\n" not in str(e.value) and snapshot(tmp_path / "r") == before
    summary = optimize(config, resume=True, allow_code_change=True)
    assert summary["resumed_from"] == 2
    changes = json.loads(path.read_text())["code_changes"]
    assert len(changes) == 1 and changes[0]["resumed_at_generation"] == 2
    assert provenance.code(changes[0]) == provenance.code(provenance.current())
    optimize(config, resume=True)       # the latest generations' code is this code: no refusal
    assert len(json.loads(path.read_text())["code_changes"]) == 1


def test_cli_resume_refuses_other_code_and_allow_flag_logs(tmp_path):
    """`jumpopt optimize --resume`: exit 2 naming --allow-code-change; with the flag, exit 0 and a warning line."""
    cfg = tiny_toml(tmp_path / "c.toml", max_generations=1)
    argv = [sys.executable, "-m", "jumpopt.cli", "optimize", str(cfg), "--runs-dir", str(tmp_path / "runs"),
            "--name", "c", "--executor", "serial", "--no-progress"]
    assert subprocess.run(argv, capture_output=True).returncode == 0
    path = tmp_path / "runs" / "c" / "provenance.json"
    path.write_text(json.dumps(dict(json.loads(path.read_text()), jumpopt_version="9.9")))
    p = subprocess.run(argv + ["--resume"], capture_output=True, text=True)
    assert p.returncode == 2 and "jumpopt_version 9.9 ->" in p.stderr and "--allow-code-change" in p.stderr
    assert "Traceback" not in p.stderr and len(p.stderr.strip().splitlines()) == 1
    p = subprocess.run(argv + ["--resume", "--allow-code-change"], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    assert "with other code (jumpopt_version 9.9 ->" in p.stderr
