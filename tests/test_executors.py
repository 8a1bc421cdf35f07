"""Executors: submission order, the same run on serial / 2 processes / a 2-worker Dask LocalCluster,
and a worker killed mid-generation (os._exit) whose tasks are retried without changing the run."""
import logging
import os
import signal
import threading
import time

import pytest

from jumpopt.runner import DaskPool, ExecutorError, Pool, ProcessPool, SerialExecutor, SerialPool, optimize
from jumpopt.runner.rundir import RunDir

from runner_helpers import AlwaysDie, DieOnce, RaisesAt, Slow, Unpicklable, WaitForOthers, assert_same_run, tiny_config


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The tiny run, serially: (runs folder, run directory)."""
    root = tmp_path_factory.mktemp("executors")
    optimize(tiny_config(root, "serial"))
    return root, root / "serial"


@pytest.fixture(scope="module")
def dask_client():
    """A 2-worker Dask LocalCluster (processes, one thread each), shared through a Client."""
    distributed = pytest.importorskip("distributed")
    cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
                                       silence_logs=logging.ERROR)
    client = distributed.Client(cluster)
    yield client
    client.close()
    cluster.close()


def _workers(path):
    """The worker ids (host:pid) that ran the simulations of a run."""
    ev = RunDir(path).read_evaluations()
    return set(ev.loc[~ev["cache_hit"], "worker"])


def test_pool_keeps_submission_order_and_warms_parent_first(tmp_path):
    """Later items finish first, yet results come back in order; warm() runs in the parent, then in each worker."""
    log = tmp_path / "warm.log"
    with ProcessPool(Slow(24, str(log)), workers=2, chunksize=3) as pool:
        out = pool.map(range(24))
        assert pool.chunk_sizes(24) == [3] * 8
    assert [i for i, _ in out] == list(range(24))
    pids = {pid for _, pid in out}
    assert 1 <= len(pids) <= 2 and os.getpid() not in pids
    warmed = [int(line) for line in log.read_text().split()]
    assert warmed[0] == os.getpid() and pids <= set(warmed[1:])
    assert SerialPool(Slow(3)).map([2, 0, 1]) == [(2, os.getpid()), (0, os.getpid()), (1, os.getpid())]
    assert SerialPool(Slow(1)).chunk_sizes(100) == [100]                  # serial: one task per batch
    guided = Pool(Slow(1), SerialExecutor(), workers=2).chunk_sizes(100)   # a quarter of what is left, then ones
    assert guided == [25, 19, 14, 11, 8, 6, 5, 3, 3, 2, 1, 1, 1, 1] and sum(guided) == 100
    assert Pool(Slow(1), SerialExecutor(), workers=2, chunksize=30).chunk_sizes(100) == [30, 30, 30, 10]


def test_process_workers_pull_their_items(tmp_path):
    """Item 0 blocks until all 39 others have run: only a pool whose free worker takes the next item finishes.

    A fixed split (20 items each, or the guided 10, 8, ... tasks) would leave items behind the blocked one.
    """
    folder = tmp_path / "done"
    folder.mkdir()
    with ProcessPool(WaitForOthers(40, folder), workers=2) as pool:
        assert pool.chunk_sizes(40) == [1] * 40
        out = pool.map(range(40))
    assert [r[0] for r in out] == list(range(40)) and out[0][2] == 39
    blocked = out[0][1]
    assert all(pid != blocked for _, pid, _ in out[1:])     # the other worker ran every other item


def test_process_worker_exception_reaches_the_caller_and_the_pool_lives_on():
    """fn raising in a worker: the same exception in the parent; the next batch runs on the same workers."""
    with ProcessPool(RaisesAt(5), workers=2) as pool:
        with pytest.raises(ValueError, match=r"^item 5 is bad$"):
            pool.map(range(12))
        assert pool.map([1, 2, 3]) == [2, 4, 6]
        assert pool.map(range(6, 30)) == [2 * i for i in range(6, 30)] and pool.restarts == 0
    with ProcessPool(Unpicklable(), workers=2) as pool:        # results that cannot travel: an error, not a lost worker
        with pytest.raises(ExecutorError, match=r"^a result of .* cannot be sent to the parent"):
            pool.map(range(4))
        assert pool.restarts == 0


def test_same_seed_same_run_on_every_executor(reference):
    """Identical deterministic columns, GA state and best with serial, 2 processes and 2 Dask workers."""
    root, serial = reference
    config = tiny_config(root, "process", run__executor="process", run__workers=2)
    summary = optimize(config)
    assert summary["executor"] == "process" and summary["workers"] == 2
    assert_same_run(root / "process", serial)
    assert os.getpid() not in {int(w.split(":")[1]) for w in _workers(root / "process")}

    config = tiny_config(root, "dask", run__executor="dask", run__workers=2)   # its own LocalCluster
    summary = optimize(config)
    assert summary["executor"] == "dask" and summary["workers"] == 2
    assert_same_run(root / "dask", serial)
    assert os.getpid() not in {int(w.split(":")[1]) for w in _workers(root / "dask")}


def test_worker_killed_mid_generation_is_retried(reference, tmp_path):
    """A process-pool worker exits during generation 1: the pool is rebuilt, the run is unchanged."""
    root, serial = reference
    config = tiny_config(root, "killed_worker", run__executor="process", run__workers=2)
    marker = tmp_path / "died"
    summary = optimize(config, evaluator=DieOnce(config, marker, at_call=7))
    assert marker.exists() and int(marker.read_text()) != os.getpid()
    assert summary["worker_restarts"] == 1
    assert_same_run(root / "killed_worker", serial)


def test_dask_worker_killed_mid_generation_is_retried(reference, dask_client, tmp_path):
    """A Dask worker exits during a generation: its tasks run again elsewhere, the run is unchanged."""
    root, serial = reference
    config = tiny_config(root, "killed_dask_worker", run__executor="dask")
    marker = tmp_path / "died"
    pool = DaskPool(DieOnce(config, marker, at_call=7), client=dask_client)
    optimize(config, executor=pool)
    assert marker.exists()
    assert_same_run(root / "killed_dask_worker", serial)


def test_workers_lost_on_every_try_is_an_error(reference, tmp_path):
    """Workers that always die: after run.retries rebuilds, ExecutorError; no generation is committed."""
    root, _ = reference
    config = tiny_config(tmp_path, "always", run__executor="process", run__workers=2, run__retries=1)
    with pytest.raises(ExecutorError, match=r"run.retries: workers were lost 2 times"):
        optimize(config, evaluator=AlwaysDie(config))
    assert RunDir(tmp_path / "always").committed_generations() == 0


def test_unreachable_scheduler_is_a_one_line_error():
    """A scheduler that does not answer: ExecutorError naming run.scheduler, after connect_timeout."""
    pytest.importorskip("distributed")
    with pytest.raises(ExecutorError, match=r"^run.scheduler: cannot connect to 'tcp://127.0.0.1:9' within 1 s") as e:
        DaskPool(Slow(1), scheduler="tcp://127.0.0.1:9", connect_timeout=1.0)
    assert "\n" not in str(e.value)


def _interrupt_new_pids(log, stop) -> None:
    """Send SIGINT to every pid that appears in log until stop is set (as Ctrl-C reaches a worker)."""
    sent = set()
    while not stop.is_set():
        pids = {int(p) for p in log.read_text().split()} if log.exists() else set()
        for pid in pids - sent:
            time.sleep(0.2)                # well inside the worker's 2 s import
            os.kill(pid, signal.SIGINT)
            sent.add(pid)
        time.sleep(0.02)


def test_sigint_reaching_an_importing_process_worker_is_ignored(tmp_path, monkeypatch):
    """SIGINT to a spawned worker while it still imports (before the initializer): it lives on, no traceback."""
    import slow_import
    log = tmp_path / "imports.log"
    monkeypatch.setenv("JUMPOPT_TEST_IMPORT_LOG", str(log))
    monkeypatch.setenv("JUMPOPT_TEST_PARENT", str(os.getpid()))
    stop = threading.Event()
    thread = threading.Thread(target=_interrupt_new_pids, args=(log, stop), daemon=True)
    thread.start()
    try:
        with ProcessPool(slow_import.SigintProbe(), workers=2, chunksize=1, retries=0) as pool:
            out = pool.map(range(8))
    finally:
        stop.set()
        thread.join()
    imported = [int(p) for p in log.read_text().split()]
    assert [r[0] for r in out] == list(range(8)) and pool.restarts == 0
    assert {r[1] for r in out} <= set(imported) and len(imported) == len(set(imported)) <= 2
    assert all(blocked and ignored for _, _, blocked, ignored in out)


def test_dask_local_cluster_workers_leave_sigint_to_the_parent():
    """The LocalCluster's workers start with SIGINT blocked and survive a SIGINT."""
    pytest.importorskip("distributed")
    import slow_import
    with DaskPool(slow_import.SigintProbe(), workers=2, chunksize=1) as pool:
        first = pool.map(range(6))
        assert all(blocked for _, _, blocked, _ in first)
        pids = {r[1] for r in first}
        assert os.getpid() not in pids
        for pid in pids:
            os.kill(pid, signal.SIGINT)
        time.sleep(0.5)
        again = pool.map(range(6))
    assert [r[0] for r in again] == list(range(6)) and {r[1] for r in again} <= pids
