"""`jumpopt optimize`: malformed configs and options fail in one line with exit code 2 and touch no run;
the summary and --json output; Ctrl-C leaves a resumable run and prints the command that resumes it."""
import contextlib
import io
import json
import os
import shlex
import shutil
import signal
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor

import pytest

from jumpopt.config import load_config, with_overrides
from jumpopt.runner import optimize
from jumpopt.runner.rundir import RunDir

from runner_helpers import HILL, assert_same_run, snapshot, tiny_toml

CLI = [sys.executable, "-m", "jumpopt.cli", "optimize"]


@pytest.fixture(scope="module")
def world(tmp_path_factory):
    """A tiny config file, a finished run of it in runs/tiny, and a few malformed config files."""
    root = tmp_path_factory.mktemp("cli")
    good = tiny_toml(root / "tiny.toml")
    runs = root / "runs"
    optimize(with_overrides(load_config(good), {"run.runs_dir": str(runs), "run.name": "tiny",
                                                "run.executor": "serial", "run.progress": False}))
    tiny_toml(root / "unknown_key.toml", foo=1)
    tiny_toml(root / "wrong_type.toml", population="many")
    tiny_toml(root / "bounds.toml", t_lo=0.3, t_hi=0.2)
    (root / "broken.toml").write_text(HILL.read_text() + "\n[ga\nseed = 1\n")
    return root


# (config file, extra arguments, the one line expected on stderr)
CASES = {
    "unknown key": ("unknown_key.toml", (), "ga.foo: unknown key (expected one of bits, population,"),
    "wrong type": ("wrong_type.toml", (), "ga.population: expected an integer, got 'many'"),
    "t_lo >= t_hi": ("bounds.toml", (), "optimizer.t_lo/t_hi: expected t_lo < t_hi, got 0.3 >= 0.2 (sol)"),
    "invalid TOML": ("broken.toml", (), "broken.toml: not valid TOML"),
    "missing file": ("missing.toml", (), "missing.toml: config file not found"),
    "population < 2": ("tiny.toml", ("--set", "ga.population=1"), "ga.population: expected an integer >= 2, got 1"),
    "bits > 32": ("tiny.toml", ("--set", "ga.bits=33"), "ga.bits: expected an integer in 1..32, got 33"),
    "bits = 0": ("tiny.toml", ("--set", "ga.bits=0"), "ga.bits: expected an integer in 1..32, got 0"),
    "non-numeric --set": ("tiny.toml", ("--set", "ga.crossover_rate=high"),
                          "ga.crossover_rate: expected a number, got 'high'"),
    "--set without =": ("tiny.toml", ("--set", "optimizer.seed"), "--set: expected key=value, got 'optimizer.seed'"),
    "unparseable --set": ("tiny.toml", ("--set", "optimizer.seed=[1,"), "--set: cannot parse value '[1,'"),
    "unknown section": ("tiny.toml", ("--set", "gaa.seed=1"), "gaa.seed: unknown section 'gaa'"),
    "probability > 1": ("tiny.toml", ("--set", "ga.mutation_rate=1.5"),
                        "ga.mutation_rate: expected a probability in [0, 1], got 1.5"),
    "n_elite >= population": ("tiny.toml", ("--set", "ga.n_elite=12"), "ga.n_elite: expected an integer in 0..11, got 12"),
    "no stopping rule": ("tiny.toml", ("--set", "ga.max_generations=0"),
                         "ga.max_generations/optimizer.max_evaluations/ga.stall_generations: expected at least one stopping rule"),
    "bad vector": ("tiny.toml", ("--set", "optimizer.t_lo_muscles=[0, 0]"), "optimizer.t_lo_muscles: expected 6 values, got 2"),
    "unknown executor": ("tiny.toml", ("--executor", "threads"),
                         "run.executor: expected one of 'serial', 'process', 'dask', got 'threads'"),
    "negative workers": ("tiny.toml", ("--workers", "-1"), "run.workers: expected an integer >= 0, got -1"),
    "non-integer workers": ("tiny.toml", ("--workers", "two"), "argument --workers: invalid int value: 'two'"),
    "bad run name": ("tiny.toml", ("--name", "a/b"), "run.name: expected a plain directory name, got 'a/b'"),
    "scheduler without dask": ("tiny.toml", ("--executor", "process", "--scheduler", "tcp://127.0.0.1:9"),
                               "run.scheduler: only used with run.executor = 'dask', not 'process'"),
    "run dir of another config": ("tiny.toml", ("--seed", "8"), "runs/tiny: holds a run of another config"),
    "run exists, no --resume": ("tiny.toml", (), "runs/tiny: a run of this config exists (finished after generation 5)"),
    "nothing to resume": ("tiny.toml", ("--name", "nothing", "--resume"), "runs/nothing: no run to resume"),
    "unreachable scheduler": ("tiny.toml", ("--resume", "--scheduler", "tcp://127.0.0.1:9", "--set",
                                            "run.connect_timeout=1"),
                              "run.scheduler: cannot connect to 'tcp://127.0.0.1:9' within 1 s"),
}


# these also run as real processes (the rest call jumpopt.cli.main in this process, the same code path)
IN_SUBPROCESS = ("missing file", "non-numeric --set", "non-integer workers", "run dir of another config",
                 "unreachable scheduler")


def _in_process(argv):
    """(exit code, stdout, stderr) of jumpopt.cli.main(argv)."""
    from jumpopt.cli import main
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = main(argv)
        except SystemExit as exc:      # argparse errors
            code = exc.code
    return subprocess.CompletedProcess(argv, code, out.getvalue(), err.getvalue())


@pytest.fixture(scope="module")
def outcomes(world):
    """Every case against the existing runs/tiny (in this process and, for some, as a subprocess); snapshots."""
    runs = world / "runs"
    before = snapshot(runs)

    def argv(case):
        cfg, extra, _ = CASES[case]
        return ["optimize", str(world / cfg), "--runs-dir", str(runs), "--name", "tiny", "--no-progress", *extra]

    results = {(case, "main"): _in_process(argv(case)) for case in CASES if case != "unreachable scheduler"}
    with ThreadPoolExecutor(3) as pool:
        procs = pool.map(lambda c: subprocess.run(CLI + argv(c)[1:], capture_output=True, text=True, timeout=120),
                         IN_SUBPROCESS)
        results.update({(case, "subprocess"): p for case, p in zip(IN_SUBPROCESS, procs)})
    return results, before, snapshot(runs)


@pytest.mark.parametrize("case,how", [(c, "main") for c in CASES if c != "unreachable scheduler"]
                         + [(c, "subprocess") for c in IN_SUBPROCESS])
def test_malformed_input_is_one_line_exit_2(outcomes, case, how):
    """One line on stderr naming the field, exit code 2, no traceback, nothing on stdout."""
    p = outcomes[0][case, how]
    assert p.returncode == 2, p.stderr
    assert CASES[case][2] in p.stderr
    assert len(p.stderr.strip().splitlines()) == 1 and "Traceback" not in p.stderr
    assert p.stdout == ""


def test_malformed_input_leaves_the_run_untouched(outcomes):
    """No case wrote, renamed or created anything under runs/ (runs/tiny byte-identical, same mtimes)."""
    _, before, after = outcomes
    assert after == before and before


def test_summary_and_json(world):
    """A tiny serial optimisation: --json prints the summary; the text form names height, times and folder."""
    runs = world / "runs"
    argv = CLI + [str(world / "tiny.toml"), "--runs-dir", str(runs), "--executor", "serial", "--no-progress"]
    p = subprocess.run(argv + ["--name", "json", "--json"], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    summary = json.loads(p.stdout)
    best = json.loads((runs / "json" / "best.json").read_text())
    assert summary["best"] == best and summary["run_dir"] == str(runs / "json")
    assert summary["generations"] == 6 and summary["stop_reason"] == "max_generations"
    p = subprocess.run(argv + ["--name", "text"], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    assert f"best height   {best['height']:.6f} m" in p.stdout          # same seed, same best
    assert "switch times  sol " + f"{best['switch_times']['sol']:.4f}" in p.stdout
    assert f"run dir       {runs / 'text'}" in p.stdout


def test_ctrl_c_prints_the_resume_command_that_finishes_the_run(world, tmp_path):
    """SIGINT to the process group (as Ctrl-C) of a 2-process run: exit 130, a resumable run, the exact command."""
    cfg = tiny_toml(tmp_path / "long.toml", max_generations=12)
    runs = tmp_path / "runs"
    argv = CLI + [str(cfg), "--runs-dir", str(runs), "--name", "interrupted", "--executor", "process",
                  "--workers", "2", "--no-progress", "--set", "run.checkpoint_seconds=0"]   # a commit per generation
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    rd = RunDir(runs / "interrupted")
    deadline = time.monotonic() + 120
    while rd.committed_generations() < 2 and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.01)
    os.killpg(proc.pid, signal.SIGINT)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    done = rd.committed_generations()
    assert 2 <= done < 12
    lines = err.strip().splitlines()
    assert f"holds {done} complete generation(s). Resume with:" in lines[-2] and "Traceback" not in err
    command = shlex.split(lines[-1])
    assert command[:3] == ["jumpopt", "optimize", str(cfg)] and command[-1] == "--resume"
    exe = [shutil.which("jumpopt")] if shutil.which("jumpopt") else [sys.executable, "-m", "jumpopt.cli"]
    p = subprocess.run(exe + command[1:] + ["--json"], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    assert json.loads(p.stdout)["resumed_from"] == done
    optimize(with_overrides(load_config(cfg), {"run.runs_dir": str(runs), "run.name": "reference",
                                               "run.executor": "serial", "run.progress": False}))
    assert_same_run(runs / "interrupted", runs / "reference")


def test_runs_dir_through_a_file_is_refused_before_work(world):
    """--runs-dir naming a file, or run.runs_dir with a file on its path (optimize, reproduce): one line naming the
    path, exit code 2, and the file untouched."""
    afile = world / "afile"
    afile.write_text("not a folder")
    tiny = ["optimize", str(world / "tiny.toml"), "--name", "tiny", "--no-progress"]
    cases = [
        (tiny + ["--runs-dir", str(afile)], f"argument --runs-dir: {afile}: expected a folder, found a file"),
        (tiny + ["--set", f"run.runs_dir={afile / 'sub'}"],
         f"run.runs_dir / run.name: {afile / 'sub' / 'tiny'}: cannot write here, {afile} is a file"),
        (["reproduce", "--runs-dir", str(afile)], f"argument --runs-dir: {afile}: expected a folder, found a file"),
    ]
    for argv, needle in cases:
        p = _in_process(argv)
        assert p.returncode == 2, argv
        assert needle in p.stderr and len(p.stderr.strip().splitlines()) == 1, p.stderr
    assert afile.read_text() == "not a folder"
