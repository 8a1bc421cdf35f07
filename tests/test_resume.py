"""Exact resume: after Ctrl-C, and after SIGKILL at three generations, the run ends as an uninterrupted one."""
import json
import os
import signal
import subprocess
import sys
import time
import tomllib

import pytest

import jumpopt
from jumpopt.config import load_config, with_overrides
from jumpopt.io import read_parquet
from jumpopt.runner import Evaluator, RunInterrupted, optimize
from jumpopt.runner.rundir import RunDir

from runner_helpers import assert_same_run, run_state, tiny_toml

GENERATIONS = 12


@pytest.fixture(scope="module")
def setup(tmp_path_factory):
    """A tiny config file (12 generations of 12) and its uninterrupted serial run."""
    root = tmp_path_factory.mktemp("resume")
    cfg_file = tiny_toml(root / "tiny.toml", max_generations=GENERATIONS)
    ref = optimize(_config(cfg_file, root, "ref"))
    assert ref["generations"] == GENERATIONS
    return cfg_file, root, root / "ref"


def _config(cfg_file, root, name):
    """The config file run serially in root/name."""
    return with_overrides(load_config(cfg_file), {"run.runs_dir": str(root), "run.name": name,
                                                  "run.executor": "serial", "run.progress": False})


class InterruptAt(Evaluator):
    """The real evaluator, but the call number `at` raises KeyboardInterrupt (a Ctrl-C)."""

    def __init__(self, config, at):
        super().__init__(config)
        self.at, self.calls = at, 0

    def __call__(self, switch_times):
        self.calls += 1
        if self.calls == self.at:
            raise KeyboardInterrupt
        return super().__call__(switch_times)


def test_ctrl_c_then_resume_equals_uninterrupted(setup):
    """Ctrl-C mid-generation twice: RunInterrupted names the committed generations; resuming ends identically."""
    cfg_file, root, ref = setup
    config = _config(cfg_file, root, "ctrl_c")
    with pytest.raises(RunInterrupted) as info:
        optimize(config, evaluator=InterruptAt(config, 30))
    first = info.value.generations
    assert 0 < first < GENERATIONS and RunDir(info.value.run_dir).committed_generations() == first
    with pytest.raises(RunInterrupted) as info:
        optimize(config, resume=True, evaluator=InterruptAt(config, 25))
    assert info.value.generations > first
    summary = optimize(config, resume=True)
    assert summary["resumed_from"] == info.value.generations and summary["generations"] == GENERATIONS
    assert_same_run(root / "ctrl_c", ref)


def test_ctrl_c_commits_the_last_finished_generation(setup):
    """With commits throttled out of the run (checkpoint_seconds huge), Ctrl-C still commits every finished generation."""
    cfg_file, root, ref = setup
    config = with_overrides(_config(cfg_file, root, "throttled"), {"run.checkpoint_seconds": 1e9})
    with pytest.raises(RunInterrupted) as info:
        optimize(config, evaluator=InterruptAt(config, 40))
    rd = RunDir(info.value.run_dir)
    finished = len(list(rd.evaluations_dir.glob("gen_*.parquet")))
    assert 0 < finished < GENERATIONS
    assert info.value.generations == rd.committed_generations() == finished
    assert len(rd.read_generations()) == finished and rd.read_best()["generations"] == finished
    summary = optimize(config, resume=True)
    assert summary["resumed_from"] == finished and summary["generations"] == GENERATIONS
    assert_same_run(root / "throttled", ref)


def _readable(path):
    """Every parquet, JSON and TOML file of the run directory parses."""
    for f in path.rglob("*.parquet"):
        read_parquet(f)
    for f in path.rglob("*.json"):
        json.loads(f.read_text())
    tomllib.loads((path / "config.toml").read_text())
    jumpopt.load_run(path)


def _cli(cfg_file, root, *extra):
    return [sys.executable, "-m", "jumpopt.cli", "optimize", str(cfg_file), "--executor", "serial",
            "--runs-dir", str(root), "--name", "killed", "--no-progress", "--set", "run.checkpoint_seconds=0", *extra]


def test_sigkill_at_three_generations_then_resume(setup):
    """SIGKILL once generation 2, 5 and 8 are committed; every file stays readable; the resumed run is identical."""
    cfg_file, root, ref = setup
    path = root / "killed"
    rd = RunDir(path)
    seen = []
    for i, target in enumerate((2, 5, 8)):
        proc = subprocess.Popen(_cli(cfg_file, root, *(("--resume",) if i else ())),
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        try:
            deadline = time.monotonic() + 120
            while rd.committed_generations() < target:
                assert proc.poll() is None, proc.stderr.read().decode()
                assert time.monotonic() < deadline
                time.sleep(0.005)
            os.kill(proc.pid, signal.SIGKILL)
        finally:
            proc.wait()
        assert proc.returncode == -signal.SIGKILL
        done = rd.committed_generations()
        assert target <= done < GENERATIONS
        seen.append(done)
        _readable(path)
    assert seen == sorted(set(seen))                      # three different generations
    p = subprocess.run(_cli(cfg_file, root, "--resume", "--json"), capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    summary = json.loads(p.stdout)
    assert summary["resumed_from"] == seen[-1] and summary["generations"] == GENERATIONS
    assert_same_run(path, ref)
    assert rd.temporary_files() == []
    a, b = run_state(path), run_state(ref)
    assert a["best"]["genome"] == b["best"]["genome"] and a["ga"]["rng"] == b["ga"]["rng"]
