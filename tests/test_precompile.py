"""`jumpopt compile` and the run layer's cold start: kernels compiled over processes, then only loaded (§8.1)."""
import json
import os
import subprocess
import sys

import pytest

from jumpopt.config import from_dict, load_config, with_overrides
from jumpopt.model.ce_options import CE_TABLE
from jumpopt.simulate import Simulator, integrators as I, precompile as P

from conftest import CONFIGS

# a fresh process: run the config's jump once and count the jumpopt functions Numba compiles (not loads) meanwhile
COUNT = """
import json, sys
from numba.core import event
compiled = []
class Listener(event.Listener):
    def on_start(self, e):
        d = e.data["dispatcher"]
        compiled.append(d.py_func.__module__ + "." + d.py_func.__name__)
    def on_end(self, e):
        pass
event.register("numba:compile", Listener())
from jumpopt.config import load_config, with_overrides
from jumpopt.runner.evaluator import Evaluator
if __name__ == "__main__":
    ev = Evaluator(with_overrides(load_config(sys.argv[1]), json.loads(sys.argv[2])))
    ev.warm()
    r = ev.simulator().run(None, record=False)
    print(json.dumps({"compiled": [c for c in compiled if c.startswith("jumpopt")], "height": r.height,
                      "n_rhs": r.n_rhs}))
"""


def fresh(tmp_path, name):
    """The environment of a process with an empty Numba cache of its own."""
    return dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / name))


def count_compiles(env, config, over) -> dict:
    """COUNT in a fresh process."""
    p = subprocess.run([sys.executable, "-c", COUNT, str(config), json.dumps(over)], env=env, capture_output=True,
                       text=True)
    assert p.returncode == 0, p.stderr
    return json.loads(p.stdout.strip().splitlines()[-1])


@pytest.mark.parametrize("method", ["adaptive", "heun"])
def test_kernel_name_is_the_simulators_kernel(method):
    """For every CE model, the kernel a unit compiles is the one the Simulator runs (RANGED_CE = dy_ranges)."""
    for muscle in CE_TABLE:
        config = from_dict({"model": {"muscle": muscle}, "integrator": {"method": method}})
        sim = Simulator(config)
        assert P.kernel_name(config) == sim.kernel.py_func.__name__, muscle
        assert (muscle in P.RANGED_CE) == sim.setup.dy_ranges, muscle


def test_units_are_distinct_and_queued_longest_first():
    """Every jump kernel: 3 integrator kernels (Heun's two in one unit) and 6 CE units, each CE once."""
    labels = [u.label for u in P.units(P.all_jump_configs())]
    assert labels == ["kernel:dopri5", "ce:huxley-fast", "ce:biophysical", "kernel:heun+heun_ranged", "ce:huxley-dm",
                      "ce:huxley", "ce:hill", "ce:biophysical-dm"]
    hill = load_config(CONFIGS / "hill.toml")
    assert [u.label for u in P.units([hill, load_config(CONFIGS / "quick.toml")])] == ["kernel:dopri5", "ce:hill"]
    heun = with_overrides(hill, {"integrator.method": "heun"})
    assert [u.label for u in P.units([heun])] == ["kernel:heun", "ce:hill"]
    # another initial state is another CE unit (its set-up compiles other functions), numbered in the report
    other = with_overrides(hill, {"initial_state.com_over_toe": False})
    assert P._unique_labels(P.units([hill, other])) == ["kernel:dopri5", "ce:hill", "ce:hill#2"]


def test_compile_then_a_fresh_process_only_loads(tmp_path):
    """`jumpopt compile` on 2 processes into an empty cache; then a jump in a new process compiles nothing of
    jumpopt and gives the height of this process's (separately compiled or loaded) kernels."""
    env = fresh(tmp_path, "cache")
    config, over = CONFIGS / "hill.toml", {"integrator.method": "heun"}
    p = subprocess.run([sys.executable, "-m", "jumpopt.cli", "compile", str(config), "--set", "integrator.method=heun",
                        "--workers", "2", "--json"], env=env, capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    report = json.loads(p.stdout)
    assert report["workers"] == 2 and list(report["units"]) == ["kernel:heun", "ce:hill"]
    after = count_compiles(env, config, over)
    assert after["compiled"] == []
    here = Simulator(with_overrides(load_config(config), over)).run(record=False)
    assert after["height"] == here.height and after["n_rhs"] == here.n_rhs


def test_cold_warm_compiles_the_kernel_in_a_second_process(tmp_path):
    """Evaluator.warm on an empty cache: this process compiles the CE, the helper the integrator kernel."""
    env = fresh(tmp_path, "cache")
    config, over = CONFIGS / "hill.toml", {"integrator.method": "heun"}
    cold = count_compiles(env, config, over)
    assert "jumpopt.simulate.ce_hill.rhs" in cold["compiled"]
    assert not any(c.startswith("jumpopt.simulate.integrators.heun") for c in cold["compiled"])
    here = Simulator(with_overrides(load_config(config), over)).run(record=False)
    assert cold["height"] == here.height and cold["n_rhs"] == here.n_rhs


def test_no_helper_when_the_kernel_is_cached_or_in_a_daemon(monkeypatch):
    """kernel_beside starts no process when the cache holds the kernel, or when this process is a daemon."""
    config = with_overrides(load_config(CONFIGS / "hill.toml"), {"integrator.method": "heun"})
    I.address_kernel(I.heun)                                 # compiled or loaded here: now in the cache
    assert P.is_cached(I.ADDRESS_KERNELS["heun"])

    def no_process(*args, **kwargs):
        raise AssertionError("a helper process was started")
    monkeypatch.setattr(P.subprocess, "Popen", no_process)
    with P.kernel_beside(config):
        pass
    monkeypatch.setattr(P, "is_cached", lambda dispatcher: False)
    monkeypatch.setattr(P.multiprocessing.current_process(), "daemon", True, raising=False)
    with P.kernel_beside(config):
        pass


def test_compile_cli_errors():
    """Bad input: one line naming the option or file, exit code 2."""
    for args, expected in ((["--workers", "0"], "--workers: expected a positive integer, got 0"),
                           (["nope.toml"], "nope.toml: config file not found")):
        p = subprocess.run([sys.executable, "-m", "jumpopt.cli", "compile", *args], capture_output=True, text=True)
        assert p.returncode == 2 and expected in p.stderr and len(p.stderr.strip().splitlines()) == 1
    for args, expected in ((["study", "accuracy", "--only", "P9"], "--only: unknown pattern 'P9' (expected some of "
                                                                     "P1, P4, P7)"),):
        p = subprocess.run([sys.executable, "-m", "jumpopt.cli", *args], capture_output=True, text=True)
        assert p.returncode == 2 and expected in p.stderr and len(p.stderr.strip().splitlines()) == 1
