"""Executors: map a picklable callable over a batch, in submission order, in chunks.

The base `Pool` wraps any `concurrent.futures.Executor`: the batch is cut into chunks (one task each,
so the per-task overhead stays small against a millisecond simulation), the chunks are submitted,
and the results come back in submission order whatever finished first. Three kinds:

- `SerialPool`: runs in the calling process (`SerialExecutor`, a synchronous Executor).
- `ProcessPool`: spawned workers of its own (started with SIGINT blocked, so Ctrl-C is the parent's
  alone from the first instruction of a worker on) that pull their chunks from a shared counter: one
  pipe per worker, the batch pickled once, one answer per worker and batch, no dispatch thread in the
  parent (docs/model.md §12.2). The callable travels once, when a worker starts. Its optional ``warm()``
  runs once in the parent before the pool starts (so the Numba cache is compiled once, not raced
  by the workers) and then in each worker (which loads it). A worker that dies (`WorkerLost`) costs
  new workers and the batch again, up to ``retries`` times per batch.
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
import multiprocessing.connection
import os
import signal
from multiprocessing.reduction import ForkingPickler

from .._optional import require
from ..errors import JumpoptError


class ExecutorError(JumpoptError):
    """An executor cannot be started or reached, or lost its workers too often."""


def _lost_too_often(losses: int, n: int, last: BaseException) -> ExecutorError:
    """The one-line error after more than run.retries losses of workers in one batch of n items."""
    return ExecutorError(f"run.retries: workers were lost {losses} times in one batch of {n} "
                         f"(last: {type(last).__name__}: {last})")


def _apply(fn, chunk):
    """One task: fn over a chunk of items."""
    return [fn(item) for item in chunk]


def _warm(fn) -> None:
    """Call fn.warm() when fn has one (builds and compiles what a worker needs)."""
    warm = getattr(fn, "warm", None)
    if warm is not None:
        warm()


def _worker_init(fn) -> None:
    """Process-pool worker start: leave Ctrl-C to the parent, then warm fn."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)   # also drops a SIGINT pending since the spawn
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
                    raise _lost_too_often(losses, len(items), error)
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


class WorkerLost(ExecutorError):
    """A ProcessPool worker exited (or its pipe closed) before it answered a batch."""


def _pull_worker(conn, fn, claimed, lock) -> None:
    """ProcessPool worker: warm fn, then per batch claim chunks from the shared counter and answer once.

    A batch is (items, bounds): chunk k is items[bounds[k]:bounds[k + 1]]. The answer is ("ok", [(start,
    results), ...]) for the chunks this worker claimed, or ("error", exception) after fn raised (the counter is
    then moved past the end, so the other workers stop claiming). None ends the worker.
    """
    _worker_init(fn)
    while True:
        batch = conn.recv()
        if batch is None:
            return
        items, bounds = batch
        n_chunks, done = len(bounds) - 1, []
        try:
            while True:
                with lock:
                    k = claimed.value
                    claimed.value = k + 1
                if k >= n_chunks:
                    break
                lo, hi = bounds[k], bounds[k + 1]
                done.append((lo, [fn(item) for item in items[lo:hi]]))
        except Exception as exc:
            with lock:
                claimed.value = n_chunks
            try:
                conn.send(("error", exc))
            except Exception:  # an exception that does not pickle
                conn.send(("error", ExecutorError(f"{type(exc).__name__}: {exc}")))
            continue
        try:
            conn.send(("ok", done))
        except Exception as exc:  # a result that does not pickle: the caller learns what, the worker lives on
            conn.send(("error", ExecutorError(f"a result of {fn!r} cannot be sent to the parent "
                                              f"({type(exc).__name__}: {exc})")))


class ProcessPool(Pool):
    """Spawned worker processes that pull their own chunks: one pipe per worker and a shared claim counter.

    The parent pickles a batch once, sends it down every worker's pipe and sleeps until each worker has
    answered with the chunks it claimed (a lock-guarded counter in shared memory hands out the chunks, so no
    parent thread dispatches or collects tasks while the workers simulate, and a worker that finishes early
    takes the next chunk at once). The default chunk is one item (a claim costs a lock, about a microsecond).
    A worker that dies (`WorkerLost`) costs a new set of workers and the batch again, up to ``retries`` times.
    """

    kind = "process"
    LOST = (WorkerLost,)

    def __init__(self, fn, workers: int = 0, chunksize: int = 0, retries: int = 3, start_method: str = "spawn"):
        _warm(fn)  # in the parent, before any worker exists: the Numba cache is compiled once
        self._context = multiprocessing.get_context(start_method)
        workers = workers or cpu_count()
        super().__init__(fn, None, workers, chunksize, retries)
        self._procs, self._conns = [], []
        self._start()

    def chunk_sizes(self, n: int) -> list[int]:
        """Items per claim for a batch of n: chunksize, or 1 when it is 0."""
        size = self.chunksize if self.chunksize > 0 else 1
        return [min(size, n - i) for i in range(0, n, size)]

    def _start(self) -> None:
        """Spawn the workers (SIGINT blocked meanwhile, so they inherit the block) with a fresh counter."""
        self._claimed = self._context.RawValue("q", 0)
        self._busy = False
        self._lock = self._context.Lock()
        with _sigint_blocked():
            for _ in range(self.workers):
                parent_end, child_end = self._context.Pipe()
                proc = self._context.Process(target=_pull_worker, daemon=True,
                                             args=(child_end, self.fn, self._claimed, self._lock))
                proc.start()
                child_end.close()
                self._procs.append(proc)
                self._conns.append(parent_end)

    def _run_batch(self, payload: bytes) -> tuple[list, BaseException | None]:
        """Send the pickled batch to every worker; (the (start, results) pairs of all, fn's first exception)."""
        self._claimed.value = 0
        self._busy = True
        try:
            for conn in self._conns:
                conn.send_bytes(payload)
        except OSError as exc:
            raise WorkerLost(f"a worker's pipe closed ({exc})") from None
        done, error, waiting = [], None, list(self._conns)
        while waiting:
            for conn in multiprocessing.connection.wait(waiting):
                try:
                    kind, value = conn.recv()
                except (EOFError, OSError):
                    raise WorkerLost("a worker exited during a batch") from None
                waiting.remove(conn)
                if kind == "ok":
                    done.extend(value)
                elif error is None:
                    error = value
        self._busy = False
        return done, error

    def map(self, items) -> list:
        """fn(item) for every item, in order; a batch that lost a worker runs again on new workers."""
        items = list(items)
        if not items:
            return []
        bounds = [0]
        for size in self.chunk_sizes(len(items)):
            bounds.append(bounds[-1] + size)
        payload = bytes(ForkingPickler.dumps((items, bounds)))
        losses = 0
        while True:
            try:
                done, error = self._run_batch(payload)
                break
            except WorkerLost as exc:
                losses += 1
                if losses > self.retries:
                    raise _lost_too_often(losses, len(items), exc) from None
                self.restarts += 1
                self.restart()
        if error is not None:
            raise error
        out = [None] * len(items)
        for start, results in done:
            out[start:start + len(results)] = results
        return out

    def _stop(self, timeout: float) -> None:
        """Ask the workers to end, give them `timeout` s, then terminate the rest."""
        for conn in self._conns:
            with contextlib.suppress(OSError):
                conn.send(None)
        for proc in self._procs:
            proc.join(timeout)
            if proc.is_alive():
                proc.terminate()
                proc.join()
        for conn in self._conns:
            conn.close()
        self._procs, self._conns = [], []

    def restart(self) -> None:
        """Drop every worker (a survivor may be mid-batch) and start new ones."""
        self._stop(0.0)
        self._start()

    def close(self) -> None:
        """End the workers: idle ones by message, ones inside a batch (after Ctrl-C) by SIGTERM at once."""
        self._stop(0.0 if self._busy else 1.0)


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
