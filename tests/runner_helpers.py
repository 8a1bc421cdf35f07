"""Helpers of the run-layer tests: tiny configs, injectable evaluators that die, run comparisons.

Importable by worker processes (spawned process-pool and Dask workers get the parent's sys.path).
"""
from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

import pandas as pd

from jumpopt.config import LEGACY_GA_KEYS, load_config, with_overrides
from jumpopt.runner import GENERATION_TIMING_COLUMNS, TIMING_COLUMNS, Evaluator
from jumpopt.runner.rundir import RunDir

ROOT = Path(__file__).resolve().parents[1]
HILL = ROOT / "configs" / "hill.toml"

# A tiny GA: 12 individuals, 6 generations (about 60 simulations, a few seconds serially).
TINY = {"ga.population": 12, "ga.n_elite": 2, "ga.max_generations": 6, "ga.stall_generations": 0,
        "optimizer.seed": 7, "run.progress": False, "run.executor": "serial"}


def tiny_config(runs_dir, name="tiny", **overrides):
    """configs/hill.toml with the TINY GA, run in runs_dir/name."""
    ov = dict(TINY, **{"run.runs_dir": str(runs_dir), "run.name": name})
    ov.update({k.replace("__", "."): v for k, v in overrides.items()})
    return with_overrides(load_config(HILL), ov)


def tiny_toml(path, **ga) -> Path:
    """configs/hill.toml's model sections with a tiny [ga] (overrides by keyword; seed and bounds to [optimizer])."""
    values = {"population": 12, "n_elite": 2, "max_generations": 6, "stall_generations": 0, "seed": 7}
    values.update(ga)
    opt = {k: values.pop(k) for k in LEGACY_GA_KEYS if k in values}
    text = (HILL.read_text().split("\n[optimizer]")[0] + "\n[optimizer]\n"
            + "".join(f"{k} = {json.dumps(v)}\n" for k, v in opt.items())
            + "\n[ga]\n" + "".join(f"{k} = {json.dumps(v)}\n" for k, v in values.items()))
    path = Path(path)
    path.write_text(text)
    return path


def deterministic(frame: pd.DataFrame) -> pd.DataFrame:
    """A log frame without its timing columns."""
    return frame.drop(columns=[c for c in TIMING_COLUMNS + GENERATION_TIMING_COLUMNS if c in frame.columns])


def run_state(path) -> dict:
    """What must match between two runs of one config: logs (no timing), GA and controller state, best."""
    rd = RunDir(path)
    ck = rd.read_checkpoint()
    best = rd.read_best()
    return {"evaluations": deterministic(rd.read_evaluations()), "generations": deterministic(rd.read_generations()),
            "ga": ck.get("ga"), "cma": cma_state(ck), "controller": ck["controller"], "memo_size": ck["memo_size"],
            "stop_reason": ck["stop_reason"], "best": best}


def cma_state(ck: dict):
    """The deterministic part of a checkpoint's CMA-ES state (the strategy's timers are wall time), or None."""
    if "cma" not in ck:
        return None
    import base64
    import pickle
    st = pickle.loads(base64.b64decode(ck["cma"]))
    es = st["es"]
    return {"mean": es.mean.tolist(), "sigma": float(es.sigma), "C": es.C.tolist() if hasattr(es.C, "tolist") else None,
            "countiter": es.countiter, "countevals": es.countevals, "randn": es.opts["randn"].rs.get_state()[1].tolist(),
            "rng": st["rng"], "generation": st["generation"], "best": st["best"], "restarts": st["restarts"]}


def assert_same_run(a, b) -> None:
    """Two run directories hold the same run (timing columns ignored)."""
    sa, sb = run_state(a), run_state(b)
    pd.testing.assert_frame_equal(sa.pop("evaluations"), sb.pop("evaluations"), check_exact=True)
    pd.testing.assert_frame_equal(sa.pop("generations"), sb.pop("generations"), check_exact=True)
    differ = {k: (sa[k], sb[k]) for k in sa if sa[k] != sb[k]}
    assert not differ, differ


def snapshot(path) -> dict:
    """Every file under path -> (sha256, mtime_ns), to show a directory was not touched."""
    out = {}
    for f in sorted(Path(path).rglob("*")):
        if f.is_file():
            out[str(f.relative_to(path))] = (hashlib.sha256(f.read_bytes()).hexdigest(), f.stat().st_mtime_ns)
    return out


class DieOnce(Evaluator):
    """The real evaluator, except that the `at_call`-th call in some worker process exits it (os._exit).

    Exactly one worker dies over the whole run: the first to create `marker` (O_EXCL). The parent
    process (pid `parent`) never dies, so its warm-up is safe.
    """

    def __init__(self, config, marker, at_call: int = 5):
        super().__init__(config)
        self.marker, self.at_call, self.parent = str(marker), at_call, os.getpid()

    def __call__(self, switch_times):
        global _CALLS
        _CALLS += 1
        if os.getpid() != self.parent and _CALLS >= self.at_call:
            try:
                fd = os.open(self.marker, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
            except FileExistsError:
                pass
            else:
                os.write(fd, str(os.getpid()).encode())
                os.close(fd)
                os._exit(17)
        return super().__call__(switch_times)


class AlwaysDie(Evaluator):
    """Kills every worker process at its first evaluation."""

    def __init__(self, config):
        super().__init__(config)
        self.parent = os.getpid()

    def __call__(self, switch_times):
        if os.getpid() != self.parent:
            os._exit(18)
        return super().__call__(switch_times)


class Slow:
    """Picklable callable: returns (item, pid) after sleeping longer for earlier items."""

    def __init__(self, n: int, warm_log=None):
        self.n, self.warm_log = n, warm_log

    def warm(self):
        if self.warm_log:
            with open(self.warm_log, "a") as fh:
                fh.write(f"{os.getpid()}\n")

    def __call__(self, item):
        import time
        time.sleep(0.002 * (self.n - item))
        return item, os.getpid()


class WaitForOthers:
    """Picklable callable: item 0 returns only once every other item has run (each leaves a file in `folder`)."""

    def __init__(self, n: int, folder, timeout: float = 60.0):
        self.n, self.folder, self.timeout = n, str(folder), timeout

    def __call__(self, item):
        import time
        if item != 0:
            Path(self.folder, str(item)).touch()
            return item, os.getpid(), 0
        t0 = time.monotonic()
        while len(os.listdir(self.folder)) < self.n - 1:
            if time.monotonic() - t0 > self.timeout:
                raise TimeoutError(f"item 0 waited {self.timeout} s for the other {self.n - 1} items")
            time.sleep(0.005)
        return item, os.getpid(), len(os.listdir(self.folder))


class Unpicklable:
    """Picklable callable whose results do not pickle (a lambda)."""

    def __call__(self, item):
        return lambda: item


class RaisesAt:
    """Picklable callable: item `bad` raises ValueError, the others return item * 2."""

    def __init__(self, bad: int):
        self.bad = bad

    def __call__(self, item):
        if item == self.bad:
            raise ValueError(f"item {item} is bad")
        return item * 2


_CALLS = 0


def execute_notebook(path: Path) -> tuple[str, int]:
    """Run a notebook stored without outputs (skipped without nbclient): its printed text and its number of PNGs."""
    import pytest
    nbformat = pytest.importorskip("nbformat")
    nbclient = pytest.importorskip("nbclient")
    nb = nbformat.read(path, as_version=4)
    assert all(not c.get("outputs") for c in nb.cells if c.cell_type == "code")    # stored without outputs
    nbclient.NotebookClient(nb, timeout=300, kernel_name="python3",
                            resources={"metadata": {"path": str(path.parent)}}).execute()
    outputs = [o for c in nb.cells if c.cell_type == "code" for o in c.outputs]
    assert not [o for o in outputs if o.output_type == "error"]
    text = "".join(o.get("text", "") for o in outputs if o.output_type == "stream")
    return text, sum(1 for o in outputs if "image/png" in o.get("data", {}))
