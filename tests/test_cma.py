"""CMA-ES behind the controller: the optimiser alone, exact resume after SIGKILL, the same run on every executor,
restarts logged, and a checkpoint of another run refused before anything is unpickled."""
import json
import os
import pickle
import shlex
import shutil
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from jumpopt.config import load_config, with_overrides
from jumpopt.errors import RunDirError
from jumpopt.ga import genome_keys, run as run_controller
from jumpopt.ga.cmaes import CMAES, x_from_key
from jumpopt.runner import optimize
from jumpopt.runner.rundir import RunDir

from runner_helpers import HILL, assert_same_run, run_state

BUDGET = 90           # 10 generations of the default 9 candidates
LO, HI = [0.0] * 6, [0.5] * 6


def sphere(x):
    """A maximum of 0 at x = 0.123 in every coordinate."""
    return -np.sum((np.asarray(x) - 0.123) ** 2, axis=1)


def test_optimizer_alone_converges_restarts_and_restores_exactly():
    """On a sphere: converges to 1e-12, restarts (logged) from a new mean, and a restored state continues exactly."""
    opt = CMAES(LO, HI, seed=3, sigma0=0.1, tolfun=1e-11, tolx=1e-11)
    asks, snap = [], None
    for g in range(320):
        genomes, x = opt.ask()
        _, x2 = opt.ask()                                  # ask has no side effects
        np.testing.assert_array_equal(x, x2)
        assert (x >= 0).all() and (x <= 0.5).all()             # the package's BoundTransform keeps them inside
        assert [x_from_key(k).tolist() for k in genome_keys(genomes)] == x.tolist()   # the key is the exact x
        asks.append(x)
        opt.tell(sphere(x))
        if g == 40:
            snap = opt.state_bytes()
    assert opt.best.fitness > -1e-12
    np.testing.assert_allclose(opt.best.x, 0.123, atol=1e-6)
    assert len(opt.restarts) >= 1
    r = opt.restarts[0]
    assert r["reason"] == "tolfun" and r["evaluations"] == 9 * (r["generation"] + 1)
    # the generation after a restart starts around a new random mean, far from the optimum
    assert np.abs(asks[r["generation"] + 1].mean(axis=0) - 0.123).max() > 0.02
    back = CMAES.from_state_bytes(snap)
    for g in range(41, 320):
        _, x = back.ask()
        np.testing.assert_array_equal(x, asks[g])
        back.tell(sphere(x))
    assert back.restarts == opt.restarts and back.best.fitness == opt.best.fitness


def test_optimizer_ignores_the_global_random_state():
    """The same seed gives the same candidates whatever numpy's global RandomState does meanwhile."""
    a, b = CMAES(LO, HI, seed=5), CMAES(LO, HI, seed=5)
    for _ in range(5):
        xa = a.ask()[1]
        np.random.seed(123)
        np.random.standard_normal(17)
        xb = b.ask()[1]
        np.testing.assert_array_equal(xa, xb)
        a.tell(sphere(xa))
        b.tell(sphere(xb))
    assert not np.array_equal(CMAES(LO, HI, seed=6).ask()[1], CMAES(LO, HI, seed=5).ask()[1])


def test_controller_budget_and_memo():
    """Behind the GA's controller: the simulation budget is never exceeded; the best is the max told."""
    opt = CMAES(LO, HI, seed=1)
    res = run_controller(opt, sphere, max_evaluations=100)
    assert res.evaluations == 99 and res.stop_reason == "max_evaluations" and res.generations == 11
    assert res.best.fitness == max(res.state.memo.values())


# ------------------------------------------------------------------------------------------- runs


def cma_toml(path, **opt):
    """configs/hill.toml with [optimizer] method = "cma", seed 11, the BUDGET (overrides by keyword)."""
    values = {"method": "cma", "seed": 11, "max_evaluations": BUDGET}
    values.update(opt)
    text = (HILL.read_text().split("\n[optimizer]")[0] + "\n[optimizer]\n"
            + "".join(f"{k} = {json.dumps(v)}\n" for k, v in values.items()))
    path.write_text(text)
    return path


def _config(cfg_file, root, name, **run):
    ov = {"run.runs_dir": str(root), "run.name": name, "run.executor": "serial", "run.progress": False}
    ov.update({f"run.{k}": v for k, v in run.items()})
    return with_overrides(load_config(cfg_file), ov)


@pytest.fixture(scope="module")
def world(tmp_path_factory):
    """A CMA-ES config file and its uninterrupted serial run."""
    root = tmp_path_factory.mktemp("cma")
    cfg_file = cma_toml(root / "cma.toml")
    summary = optimize(_config(cfg_file, root, "ref"))
    assert summary["optimizer"] == "cma" and summary["simulations"] == BUDGET and summary["generations"] == 10
    return cfg_file, root, root / "ref"


def test_run_logs_and_best(world):
    """The run directory of a CMA-ES run: a log per generation, best.json with the exact x and the new keys."""
    rd = RunDir(world[2])
    ev = rd.read_evaluations()
    assert len(ev) == BUDGET and ev["generation"].max() == 9 and not ev["cache_hit"].any()
    best = rd.read_best()
    assert best["optimizer"] == "cma" and best["simulations"] == BUDGET and best["stop_reason"] == "max_evaluations"
    assert best["fitness"] == ev["fitness"].max() > 1.2
    x = x_from_key(best["genome"])
    assert x.tolist() == [best["switch_times"][m] for m in ("sol", "gas", "vas", "rec", "glu", "ham")]
    ck = rd.read_checkpoint()
    assert ck["optimizer"] == "cma" and "ga" not in ck and len(ck["cma_sha256"]) == 64


def _cli(cfg_file, root, *extra):
    return [sys.executable, "-m", "jumpopt.cli", "optimize", str(cfg_file), "--executor", "serial",
            "--runs-dir", str(root), "--name", "killed", "--no-progress", "--set", "run.checkpoint_seconds=0", *extra]


def test_sigkill_then_resume_is_exact(world):
    """SIGKILL after generations 3 and 6 are committed; the resumed run equals the uninterrupted one."""
    cfg_file, root, ref = world
    rd = RunDir(root / "killed")
    for i, target in enumerate((3, 6)):
        proc = subprocess.Popen(_cli(cfg_file, root, *(("--resume",) if i else ())),
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        try:
            deadline = time.monotonic() + 120
            while rd.committed_generations() < target:
                assert proc.poll() is None, proc.stderr.read().decode()
                assert time.monotonic() < deadline
                time.sleep(0.002)
            os.kill(proc.pid, signal.SIGKILL)
        finally:
            proc.wait()
        assert proc.returncode == -signal.SIGKILL and target <= rd.committed_generations() < 10
    p = subprocess.run(_cli(cfg_file, root, "--resume", "--json"), capture_output=True, text=True, check=False)
    assert p.returncode == 0, p.stderr
    assert json.loads(p.stdout)["generations"] == 10
    assert_same_run(root / "killed", ref)
    assert run_state(root / "killed")["cma"]["countevals"] == run_state(ref)["cma"]["countevals"]


def test_same_run_on_process_and_dask(world):
    """The same seed gives the same CMA-ES run on 2 processes and on a 2-worker Dask LocalCluster."""
    cfg_file, root, ref = world
    summary = optimize(_config(cfg_file, root, "process", executor="process", workers=2))
    assert summary["executor"] == "process" and summary["workers"] == 2
    assert_same_run(root / "process", ref)
    pytest.importorskip("distributed")
    summary = optimize(_config(cfg_file, root, "dask", executor="dask", workers=2))   # its own LocalCluster
    assert summary["executor"] == "dask" and summary["workers"] == 2
    assert_same_run(root / "dask", ref)


def test_foreign_checkpoint_is_refused_before_unpickling(world, tmp_path, monkeypatch):
    """A checkpoint copied from another run: one line, exit 2, and pickle.loads is never reached."""
    cfg_file, _, ref = world
    other = cma_toml(tmp_path / "other.toml", seed=12, max_evaluations=27)
    optimize(_config(other, tmp_path, "other"))
    victim = tmp_path / "victim"
    shutil.copytree(ref, victim)
    shutil.copy(tmp_path / "other" / "checkpoint.json", victim / "checkpoint.json")
    p = subprocess.run([sys.executable, "-m", "jumpopt.cli", "optimize", str(cfg_file), "--runs-dir", str(tmp_path),
                        "--name", "victim", "--executor", "serial", "--no-progress", "--resume"],
                       capture_output=True, text=True, check=False)
    assert p.returncode == 2 and p.stdout == ""
    assert p.stderr.count("\n") == 1 and "checkpoint.json: belongs to config" in p.stderr, p.stderr

    def no_unpickling(*a, **k):
        raise AssertionError("unpickled a foreign checkpoint")
    monkeypatch.setattr(pickle, "loads", no_unpickling)
    with pytest.raises(RunDirError, match="belongs to config"):
        optimize(_config(cfg_file, tmp_path, "victim"), resume=True)
    # a checkpoint of this run whose pickle was altered is refused by its recorded sha256, still before unpickling
    ck = json.loads((ref / "checkpoint.json").read_text())
    ck["cma"] = ck["cma"][:-8] + ("A" * 8 if not ck["cma"].endswith("A" * 8) else "B" * 8)
    (victim / "checkpoint.json").write_text(json.dumps(ck))
    with pytest.raises(RunDirError, match="sha256"):
        optimize(_config(cfg_file, tmp_path, "victim"), resume=True)


# ------------------------------------------------------------------------------------------- config and CLI


def test_optimizer_section_and_legacy_ga_keys(tmp_path):
    """[optimizer] is in the hash; older [ga] seed/budget/bounds load as [optimizer] keys; both at once is refused."""
    from jumpopt.config import config_hash
    from jumpopt.errors import ConfigError
    base = load_config(HILL)
    assert base.optimizer.method == "ga" and base.cma.sigma0 == 0.1
    cma = with_overrides(base, {"optimizer.method": "cma", "optimizer.max_evaluations": 100})
    assert config_hash(cma) != config_hash(with_overrides(base, {"optimizer.max_evaluations": 100}))
    assert config_hash(with_overrides(base, {"cma.sigma0": 0.2})) != config_hash(base)
    old = tmp_path / "old.toml"
    old.write_text(HILL.read_text().split("\n[optimizer]")[0]
                   + "\n[ga]\nseed = 4\nt_hi = 0.4\nmax_evaluations = 500\npopulation = 20\n")
    cfg = load_config(old)
    assert (cfg.optimizer.seed, cfg.optimizer.t_hi, cfg.optimizer.max_evaluations, cfg.ga.population) == (4, 0.4, 500, 20)
    assert with_overrides(cfg, {"ga.seed": 9}).optimizer.seed == 9
    both = tmp_path / "both.toml"
    both.write_text(old.read_text() + "\n[optimizer]\nseed = 5\n")
    with pytest.raises(ConfigError, match=r"ga.seed: also given as optimizer.seed"):
        load_config(both)
    with pytest.raises(ConfigError, match="optimizer.max_evaluations/cma.max_generations: expected at least one"):
        with_overrides(base, {"optimizer.method": "cma"})
    with pytest.raises(ConfigError, match="optimizer.method: expected one of 'ga', 'cma'"):
        with_overrides(base, {"optimizer.method": "nelder-mead"})


def test_cli_shorthands_and_resume_command(tmp_path):
    """--optimizer/--seed/--max-evaluations set [optimizer] and are repeated in the printed resume command."""
    from jumpopt.cli import _resume_command, build_parser
    args = build_parser().parse_args(["optimize", str(HILL), "--optimizer", "cma", "--seed", "3",
                                      "--max-evaluations", "27", "--name", "s3", "--runs-dir", str(tmp_path),
                                      "--executor", "serial", "--no-progress", "--json"])
    cmd = _resume_command(args)
    assert "--optimizer cma --seed 3 --max-evaluations 27 --name s3" in cmd and cmd.endswith("--resume")
    p = subprocess.run([sys.executable, "-m", "jumpopt.cli", *shlex.split(cmd)[1:-1], "--json"], capture_output=True,
                       text=True, check=False)
    assert p.returncode == 0, p.stderr
    summary = json.loads(p.stdout)
    assert summary["optimizer"] == "cma" and summary["simulations"] == 27 and summary["generations"] == 3
    best = summary["best"]
    T = np.array([best["switch_times"][m] for m in ("sol", "gas", "vas", "rec", "glu", "ham")])
    rel = np.array(list(best["switch_times_from_first"].values()))
    before = np.array(list(best["switch_times_before_takeoff"].values()))
    np.testing.assert_allclose(rel, T - T.min(), atol=1e-15)
    np.testing.assert_allclose(before, best["takeoff_time"] - T, atol=1e-15)
    assert RunDir(tmp_path / "s3").read_checkpoint()["optimizer"] == "cma"


def test_restarts_are_logged_in_the_run(tmp_path):
    """A strategy that converges (here: tolfun of 1 m) restarts from a new mean; best.json and --json log each."""
    cfg = cma_toml(tmp_path / "restart.toml", max_evaluations=54)
    config = with_overrides(_config(cfg, tmp_path, "restart"), {"cma.tolfun": 1.0})
    summary = optimize(config)
    restarts = summary["restarts"]
    assert restarts and restarts == summary["best"]["restarts"] == RunDir(tmp_path / "restart").read_checkpoint()["restarts"]
    assert all(set(r) == {"generation", "reason", "evaluations"} and "tolfun" in r["reason"] for r in restarts)
    assert [r["evaluations"] for r in restarts] == [9 * (r["generation"] + 1) for r in restarts]
    ev = RunDir(tmp_path / "restart").read_evaluations()
    g = restarts[0]["generation"]
    before = ev[ev.generation == g][["t_sol", "t_gas", "t_vas"]].to_numpy().mean(axis=0)
    after = ev[ev.generation == g + 1][["t_sol", "t_gas", "t_vas"]].to_numpy().mean(axis=0)
    assert np.abs(after - before).max() > 1e-3            # a new mean, not a continuation
