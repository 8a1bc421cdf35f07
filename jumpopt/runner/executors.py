"""Executors: map a picklable callable over a batch, in submission order, in chunks.

A `Pool` wraps any `concurrent.futures.Executor`: the batch is cut into chunks (one task each, so
the per-task overhead stays small against a millisecond simulation), the chunks are submitted,
and the results come back in submission order whatever finished first. Three kinds:

- `SerialPool`: runs in the calling process (`SerialExecutor`, a synchronous Executor).
- `ProcessPool`: a `ProcessPoolExecutor` (spawned workers, started with SIGINT blocked, so Ctrl-C
  is the parent's alone from the first instruction of a worker on). The callable travels once, to each
  worker's initializer, and a task carries only its chunk. Its optional ``warm()``
  runs once in the parent before the pool starts (so the Numba cache is compiled once, not raced
  by the workers) and then in each worker's initializer (which loads it). A worker that dies
  (`BrokenProcessPool`) costs only a new pool: the chunks not yet returned are resubmitted, up to
  ``retries`` times per batch.
- `DaskPool`: ``distributed.Client(address, timeout=...).get_executor()``, or a `LocalCluster`
  (processes, one thread each) when no address is given; the cluster's threads, and so every worker
  they spawn (restarts included), start with SIGINT blocked. Dask reschedules the tasks of a dead
  worker itself; chunks that fail anyway (`KilledWorker`, a lost connection) are resubmitted.

The callable knows nothing of the executor; any picklable callable of one item works.
"""
from __future__ import annotations

import concurrent.futures as cf
import contextlib
import logging
import math
import multiprocessing
import os
import signal
from concurrent.futures.process import BrokenProcessPool

from .._optional import require
from ..errors import JumpoptError


class ExecutorError(JumpoptError):
    """An executor cannot be started or reached, or lost its workers too often."""


def _apply(fn, chunk):
    """One task: fn over a chunk of items."""
    return [fn(item) for item in chunk]


_WORKER_FN = None     # in a ProcessPool worker: the callable its initializer received


def _apply_worker_fn(chunk):
    """One ProcessPool task: the worker's own fn over a chunk (fn travels once, with the initializer)."""
    return [_WORKER_FN(item) for item in chunk]


def _warm(fn) -> None:
    """Call fn.warm() when fn has one (builds and compiles what a worker needs)."""
    warm = getattr(fn, "warm", None)
    if warm is not None:
        warm()


def _worker_init(fn) -> None:
    """Process-pool initializer: leave Ctrl-C to the parent, keep fn for the tasks, then warm it."""
    global _WORKER_FN
    signal.signal(signal.SIGINT, signal.SIG_IGN)   # also drops a SIGINT pending since the spawn
    _WORKER_FN = fn
    _warm(fn)


def cpu_count() -> int:
    """CPUs this process may use."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


@contextlib.contextmanager
def _sigint_blocked():
    """SIGINT blocked in this thread meanwhile: processes and threads started now inherit the block.

    A Ctrl-C that arrives meanwhile is not lost: it stays pending and reaches the parent when the
    block is lifted. A spawned worker keeps the inherited block through exec, so it never sees the
    SIGINT sent to the process group, whatever it is doing (importing, compiling, simulating).
    """
    previous = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, previous)


class SerialExecutor(cf.Executor):
    """A concurrent.futures.Executor that runs each task when it is submitted, in the calling thread."""

    def submit(self, fn, /, *args, **kwargs):
        future = cf.Future()
        try:
            future.set_result(fn(*args, **kwargs))
        except Exception as exc:  # KeyboardInterrupt and SystemExit propagate
            future.set_exception(exc)
        return future


class Pool:
    """fn mapped over batches on a concurrent.futures.Executor, in chunks, results in submission order.

    fn : picklable callable of one item (and optionally ``warm()``).
    executor : the Executor; workers : how many tasks run at once (sets the automatic chunk size).
    chunksize : items per task; 0 = guided (each task a 1/(2 workers) share of what is left; `chunk_sizes`).
    retries : resubmissions of lost chunks per batch before `ExecutorError`.
    """

    kind = "executor"
    LOST: tuple = ()          # exception types meaning a worker was lost (the chunk is resubmitted)

    def __init__(self, fn, executor: cf.Executor, workers: int = 1, chunksize: int = 0, retries: int = 3):
        self.fn = fn
        self.executor = executor
        self.workers = max(int(workers), 1)
        self.chunksize = int(chunksize)
        self.retries = int(retries)
        self.restarts = 0     # workers lost and recovered over the pool's life

    def chunk_sizes(self, n: int) -> list[int]:
        """Items per task for a batch of n, in submission order (they sum to n)."""
        if self.chunksize > 0:
            return [min(self.chunksize, n - i) for i in range(0, n, self.chunksize)]
        # guided: each task takes 1/(2 workers) of what is left, so the first tasks are long (little overhead) and
        # the last hold one item each (the workers finish together). Replayed from the logged simulation times of
        # 1e5-simulation runs on 2 workers (0.2 ms per task): speed-up 1.95 (Hill) and 1.98 (huxley-fast), against
        # 1.92 and 1.95 for 8 equal tasks per worker (docs/model.md §8.1)
        sizes, left = [], n
        while left > 0:
            sizes.append(min(left, math.ceil(left / (2 * self.workers))))
            left -= sizes[-1]
        return sizes

    def map(self, items) -> list:
        """fn(item) for every item, in order; lost chunks are resubmitted."""
        items = list(items)
        if not items:
            return []
        chunks, start = [], 0
        for size in self.chunk_sizes(len(items)):
            chunks.append(items[start:start + size])
            start += size
        out = [None] * len(chunks)
        todo = list(range(len(chunks)))
        losses = 0
        while todo:
            futures = [(i, self._submit(chunks[i])) for i in todo]
            lost, error = [], None
            for i, future in futures:
                try:
                    out[i] = future.result()
                except self.LOST as exc:
                    lost.append(i)
                    error = exc
            if lost:
                losses += 1
                if losses > self.retries:
                    raise ExecutorError(f"run.retries: workers were lost {losses} times in one batch of "
                                        f"{len(items)} (last: {type(error).__name__}: {error})")
                self.restarts += 1
                self.restart()
            todo = lost
        return [r for chunk in out for r in chunk]

    def _submit(self, chunk) -> cf.Future:
        """One task on the executor."""
        return self.executor.submit(_apply, self.fn, chunk)

    def restart(self) -> None:
        """Replace lost workers (nothing to do for executors that heal themselves)."""

    def close(self) -> None:
        """Shut the executor down, cancelling what has not started."""
        self.executor.shutdown(wait=False, cancel_futures=True)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def __repr__(self) -> str:
        return f"{type(self).__name__}(workers={self.workers}, fn={self.fn!r})"


class SerialPool(Pool):
    """Everything in the calling process, one chunk per batch."""

    kind = "serial"

    def __init__(self, fn, chunksize: int = 0, retries: int = 0):
        super().__init__(fn, SerialExecutor(), 1, chunksize, retries)

    def chunk_sizes(self, n: int) -> list[int]:
        return super().chunk_sizes(n) if self.chunksize > 0 else [n]


class ProcessPool(Pool):
    """A local pool of spawned worker processes, warmed by an initializer, rebuilt when a worker dies."""

    kind = "process"
    LOST = (BrokenProcessPool,)

    def __init__(self, fn, workers: int = 0, chunksize: int = 0, retries: int = 3, start_method: str = "spawn"):
        _warm(fn)  # in the parent, before any worker exists: the Numba cache is compiled once
        self._context = multiprocessing.get_context(start_method)
        workers = workers or cpu_count()
        super().__init__(fn, None, workers, chunksize, retries)
        self.executor = self._start()

    def _start(self) -> cf.ProcessPoolExecutor:
        return cf.ProcessPoolExecutor(max_workers=self.workers, mp_context=self._context,
                                      initializer=_worker_init, initargs=(self.fn,))

    def _submit(self, chunk) -> cf.Future:
        """One task (the chunk alone: fn is the worker's); SIGINT is blocked meanwhile, since submit may spawn a
        worker (and its manager thread)."""
        with _sigint_blocked():
            return self.executor.submit(_apply_worker_fn, chunk)

    def restart(self) -> None:
        """Drop the broken pool and start a new one."""
        self.executor.shutdown(wait=False, cancel_futures=True)
        self.executor = self._start()


def _dask_lost() -> tuple:
    """Dask's exception types for a lost worker or connection."""
    from distributed import KilledWorker
    from distributed.comm.core import CommClosedError
    return (KilledWorker, CommClosedError, cf.CancelledError)


class DaskPool(Pool):
    """Dask distributed: a scheduler at ``scheduler`` (timeout ``connect_timeout`` s), else a LocalCluster.

    client : an existing `distributed.Client` to use instead (not closed by `close`).
    """

    kind = "dask"

    def __init__(self, fn, workers: int = 0, scheduler: str = "", connect_timeout: float = 10.0,
                 chunksize: int = 0, retries: int = 3, client=None):
        distributed = require("distributed", "run.executor = 'dask'")
        self.LOST = _dask_lost()
        _warm(fn)
        self.cluster = None
        self._own_client = client is None
        if client is None:
            if scheduler:
                try:
                    client = distributed.Client(scheduler, timeout=connect_timeout)
                except Exception as exc:
                    raise ExecutorError(f"run.scheduler: cannot connect to {scheduler!r} within "
                                        f"{connect_timeout:g} s ({type(exc).__name__}: "
                                        f"{str(exc).splitlines()[0] if str(exc) else ''})") from None
            else:
                with _sigint_blocked():   # the cluster's loop thread and all its workers inherit it
                    self.cluster = distributed.LocalCluster(n_workers=workers or cpu_count(), threads_per_worker=1,
                                                            processes=True, dashboard_address=None,
                                                            silence_logs=logging.ERROR)
                    client = distributed.Client(self.cluster)
        self.client = client
        nthreads = sum(w.get("nthreads", 1) for w in client.scheduler_info()["workers"].values())
        client.run(_warm, fn)  # every worker loads the compiled kernels before the first batch
        super().__init__(fn, client.get_executor(pure=False), nthreads or 1, chunksize, retries)

    def close(self) -> None:
        """Cancel pending tasks; close the client and the LocalCluster if this pool started them."""
        self.executor.shutdown(wait=False)
        if self._own_client:
            self.client.close()
            if self.cluster is not None:
                self.cluster.close()


def make_pool(fn, kind: str = "serial", *, workers: int = 0, scheduler: str = "", connect_timeout: float = 10.0,
              chunksize: int = 0, retries: int = 3) -> Pool:
    """A Pool of the given kind ("serial", "process" or "dask") for fn."""
    if kind == "serial":
        return SerialPool(fn, chunksize)
    if kind == "process":
        return ProcessPool(fn, workers, chunksize, retries)
    if kind == "dask":
        return DaskPool(fn, workers, scheduler, connect_timeout, chunksize, retries)
    raise ExecutorError(f"run.executor: expected one of 'serial', 'process', 'dask', got {kind!r}")


def pool_from_config(fn, run_config, kind: str | None = None) -> Pool:
    """A Pool for fn as the config's [run] section says (kind overrides run.executor)."""
    rc = run_config
    return make_pool(fn, kind or rc.executor, workers=rc.workers, scheduler=rc.scheduler,
                     connect_timeout=rc.connect_timeout, chunksize=rc.chunksize, retries=rc.retries)
