"""Compile (or load) the kernels that jump configs need before they are used, over processes (docs/model.md §8.1).

A jump compiles two independent parts: the integrator's address form (`integrators.address_kernel`, which takes
the CE's rhs and advance as addresses, so it never links their code) and the CE model (its rhs and advance, compiled
when its module is imported, and the set-up functions the `Simulator` calls from Python). They compile in separate
processes into the one Numba cache that every process reads (NUMBA_CACHE_DIR, else the package's `__pycache__`,
docs/model.md §8); a helper one process has compiled and written is loaded, not compiled again, by the other. A
later run loads every kernel, as after a serial compile: the cached code is the same.

`precompile` runs the units longest first (`COST_S`, measured, only an order) over spawned processes, each unit
a task, so that the cold compile of all seven jump kernels takes about half its serial time on two cores
(`jumpopt compile`). `kernel_beside` is the same for one config: the run layer builds its Simulator (the CE)
while a second interpreter compiles the integrator kernel, when the cache does not hold it.
"""
from __future__ import annotations

import multiprocessing
import os
import signal
import subprocess
import sys
import time
from contextlib import contextmanager
from typing import NamedTuple

from ..config import Config, from_dict
from ..model.ce_options import CE_TABLE

# the CE models whose setup asks for the ranged Heun kernel (CESetup.dy_ranges; tests/test_precompile.py checks it)
RANGED_CE = frozenset({"huxley"})

# cold-compile seconds of each unit in `jumpopt bench`'s 2-process pass (2-core VM, 07:29, docs/model.md §8.1), the
# CE units without the shared skeleton and set-up that the first of them compiles (~5 s): the queue's order only
COST_S = {"kernel:dopri5": 12.3, "kernel:heun+heun_ranged": 7.5, "kernel:heun": 4.8, "kernel:heun_ranged": 4.4,
          "ce:huxley-fast": 9.0, "ce:biophysical": 8.2, "ce:huxley-dm": 6.5, "ce:huxley": 4.7, "ce:hill": 1.5,
          "ce:biophysical-dm": 0.6}


class Unit(NamedTuple):
    """One independent compile: an integrator kernel (`kind` "kernel") or a config's CE model and set-up ("ce")."""

    kind: str
    name: str                  # the kernel(s) (dopri5, heun, heun_ranged; "heun+heun_ranged") or the CE model
    config: Config | None      # the config whose Simulator compiles a "ce" unit (None for a kernel)

    @property
    def label(self) -> str:
        """kind:name, e.g. kernel:dopri5 or ce:hill."""
        return f"{self.kind}:{self.name}"


def kernel_name(config: Config) -> str:
    """The integrator kernel a config's Simulator runs: the method registry's, ranged for a RANGED_CE model."""
    from . import integrators  # its kernels compile only when asked for (address_kernel)
    method = integrators.METHODS[config.integrator.method]
    return method.kernel_for(config.model.muscle in RANGED_CE).py_func.__name__


def all_jump_configs() -> list[Config]:
    """One default config per CE model and integrator method: every jump kernel there is."""
    return [from_dict({"model": {"muscle": muscle}, "integrator": {"method": method}})
            for muscle in CE_TABLE for method in ("adaptive", "heun")]


def units(configs) -> list[Unit]:
    """The distinct compile units of the configs, in the order they are queued.

    One kernel unit per integrator kernel, the two Heun kernels in one (they share their helpers, which two
    processes would compile twice); one CE unit per CE model and model / initial-state options (what decides which
    set-up functions the Simulator compiles), so the adaptive and Heun configs of one CE share it. Queued: the
    longest kernel, the longest CE unit (it compiles the shared skeleton and set-up functions, which the other CE
    units then load), then the rest longest first (COST_S).
    """
    kernels, ces = {}, {}
    for c in configs:
        kernels.setdefault(kernel_name(c), None)
        ces.setdefault((c.model, c.initial_state), Unit("ce", c.model.muscle, c))
    names = list(kernels)
    if "heun" in names and "heun_ranged" in names:
        names = [k for k in names if k not in ("heun", "heun_ranged")] + ["heun+heun_ranged"]
    def by_cost(us):
        return sorted(us, key=lambda u: -COST_S.get(u.label, 5.0))
    ks, cs = by_cost([Unit("kernel", k, None) for k in names]), by_cost(list(ces.values()))
    return ks[:1] + cs[:1] + by_cost(ks[1:] + cs[1:])


def compile_unit(unit: Unit) -> tuple[str, float, int]:
    """Compile (or load) one unit in this process: (label, seconds, pid)."""
    t0 = time.perf_counter()
    if unit.kind == "kernel":
        from . import integrators
        for name in unit.name.split("+"):
            integrators.address_kernel(getattr(integrators, name))
    else:
        from . import Simulator
        Simulator(unit.config)
    return unit.label, time.perf_counter() - t0, os.getpid()


def precompile(configs=None, workers: int = 2, progress=None) -> dict:
    """Compile the kernels of the configs (None: every jump kernel) over `workers` spawned processes.

    Returns {"wall_s", "workers", "units": {label: seconds}}; progress(label, seconds, done, total) after each unit.
    workers = 1 compiles in this process. Ctrl-C stops the processes (the cache stays valid: Numba writes each
    entry whole).
    """
    todo = units(all_jump_configs() if configs is None else configs)
    if workers < 1:
        raise ValueError(f"workers: expected a positive integer, got {workers}")
    labels = _unique_labels(todo)
    t0 = time.perf_counter()
    done: dict = {}

    def report(i, seconds):
        done[i] = round(seconds, 3)
        if progress is not None:
            progress(labels[i], seconds, len(done), len(todo))

    if workers == 1 or len(todo) <= 1:
        for i, u in enumerate(todo):
            report(i, compile_unit(u)[1])
    else:
        # spawned processes that leave Ctrl-C to this one, which then stops them (Numba writes each cache entry
        # whole, by a rename, so a stopped compile leaves no broken entry); units handed out in order, one at a time
        pool = multiprocessing.get_context("spawn").Pool(min(workers, len(todo)), initializer=_leave_sigint)
        try:
            for i, seconds, _ in pool.imap_unordered(_compile_indexed, list(enumerate(todo)), chunksize=1):
                report(i, seconds)
            pool.close()
        except BaseException:
            pool.terminate()
            raise
        finally:
            pool.join()
    return {"wall_s": round(time.perf_counter() - t0, 3), "workers": workers,
            "units": {labels[i]: done[i] for i in range(len(todo)) if i in done}}


def _leave_sigint() -> None:
    """Pool worker start: ignore SIGINT (Ctrl-C is the parent's, which stops the pool)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _compile_indexed(item):
    """compile_unit of an (index, unit) pair: (index, seconds, pid)."""
    i, unit = item
    _, seconds, pid = compile_unit(unit)
    return i, seconds, pid


def _unique_labels(todo) -> list[str]:
    """The units' labels, a second CE unit of one CE model numbered (ce:hill, ce:hill#2)."""
    seen: dict = {}
    out = []
    for u in todo:
        seen[u.label] = seen.get(u.label, 0) + 1
        out.append(u.label if seen[u.label] == 1 else f"{u.label}#{seen[u.label]}")
    return out


def is_cached(dispatcher) -> bool:
    """True when Numba's cache holds a fresh entry of the dispatcher (its index read and its stamp checked)."""
    try:
        return bool(dispatcher._cache._cache_file._load_index())
    except Exception:                    # no cache (cache=False) or another Numba's layout: treat as not cached
        return False


@contextmanager
def kernel_beside(config: Config):
    """Compile the config's integrator kernel in a second process while the with-body runs (it builds the CE).

    Only when the Numba cache lacks the kernel and this process may start one (not a daemon, e.g. a Dask worker);
    otherwise the body runs alone and the first run loads or compiles the kernel as always. The helper is a fresh
    interpreter (`python -c`), not a multiprocessing child, so a caller's script without a `__main__` guard is not
    run again. On leaving, the kernel is in the cache; a helper that failed leaves the compile, and its error, to
    the first run in this process. If the body raises, the helper is stopped (Numba writes each entry whole).
    """
    from . import integrators
    name = kernel_name(config)
    if multiprocessing.current_process().daemon or is_cached(integrators.ADDRESS_KERNELS[name]):
        yield
        return
    code = "import sys; from jumpopt.simulate.precompile import compile_unit, Unit; compile_unit(Unit('kernel', sys.argv[1], None))"
    # the helper imports this jumpopt (the folder that holds the package first on its path), wherever it came from
    root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(p for p in (root, os.environ.get("PYTHONPATH")) if p))
    try:
        helper = subprocess.Popen([sys.executable, "-c", code, name], env=env,
                                  stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    except OSError:                      # no second process here: the first run compiles the kernel
        yield
        return
    try:
        yield
        helper.wait()
    except BaseException:                # the body's error, or Ctrl-C while waiting: stop the helper
        helper.kill()
        helper.wait()
        raise
