"""Where shards run: this machine's processes, or a Dask cluster.

An executor takes shard tasks and yields their outputs as they finish, in any order; the
campaign writes each one as it arrives. Shards are independent and pure, so where they ran,
and how often, does not change their results.
"""

from __future__ import annotations

import concurrent.futures
import multiprocessing
import signal
import threading
from collections.abc import Iterable, Iterator

from harness.campaign.shard import AnyTask, ShardOutput, run_shard
from harness.errors import HarnessError

EXECUTORS = ("local", "dask")
_POOL_RESTARTS = 3
POLL_S = 0.2  # [s] between two looks at the interrupt flag while shards run


def _check(interrupted: threading.Event | None) -> None:
    """Raise KeyboardInterrupt once the campaign was interrupted."""
    if interrupted is not None and interrupted.is_set():
        raise KeyboardInterrupt


def _ignore_sigint() -> None:
    # Ctrl-C is the campaign's to handle: it stops the pool itself, workers included.
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def run_local(
    tasks: Iterable[AnyTask], workers: int, interrupted: threading.Event | None = None
) -> Iterator[ShardOutput]:
    """Run the tasks on ``workers`` processes of this machine (in this process for 1).

    A worker process that dies (killed, out of memory) loses only the shard it was running,
    which runs again in a fresh pool, up to a few times. Once ``interrupted`` is set, the
    pool is stopped and KeyboardInterrupt raised, within :data:`POLL_S` of it.
    """
    pending = {task.name: task for task in tasks}
    if workers <= 1:
        for task in pending.values():
            _check(interrupted)
            yield run_shard(task)
        return
    context = multiprocessing.get_context("spawn")
    for attempt in range(_POOL_RESTARTS + 1):
        pool = concurrent.futures.ProcessPoolExecutor(workers, mp_context=context, initializer=_ignore_sigint)
        futures = {pool.submit(run_shard, task): name for name, task in pending.items()}
        try:
            while futures:
                _check(interrupted)
                finished, _ = concurrent.futures.wait(futures, timeout=POLL_S, return_when="FIRST_COMPLETED")
                for future in finished:
                    output = future.result()  # raises BrokenProcessPool if its worker died
                    # Drop our references at once: a kept future keeps its shard's tables alive.
                    del pending[futures.pop(future)]
                    yield output
        except concurrent.futures.process.BrokenProcessPool:
            if attempt == _POOL_RESTARTS:
                raise HarnessError(f"worker processes kept dying; {len(pending)} shards not run") from None
            continue
        finally:
            _stop(pool)
        return


def _stop(pool: concurrent.futures.ProcessPoolExecutor) -> None:
    """Shut the pool down now, ending the shards still running (they wrote nothing)."""
    processes = list(getattr(pool, "_processes", {}).values())
    # Taken before the shutdown, which drops the pool's references to them.
    manager = getattr(pool, "_executor_manager_thread", None)
    results = getattr(pool, "_result_queue", None)
    pool.shutdown(wait=False, cancel_futures=True)
    for process in processes:
        if process.is_alive():
            process.terminate()
    for process in processes:
        process.join(timeout=10)
    # A worker ended while it was sending a result leaves the pool's manager thread waiting
    # for the rest of that message, forever, and the interpreter waits for that thread at
    # exit (Python 3.11's concurrent.futures). With the workers gone, closing this process's
    # end of the results pipe, the last writer, gives that thread end-of-file: it ends.
    if manager is not None:
        manager.join(timeout=1)
        writer = getattr(results, "_writer", None)
        if manager.is_alive() and writer is not None:
            writer.close()
            manager.join(timeout=10)


def run_dask(
    tasks: Iterable[AnyTask],
    *,
    scheduler: str | None = None,
    workers: int = 1,
    interrupted: threading.Event | None = None,
) -> Iterator[ShardOutput]:
    """Run the tasks on a Dask cluster.

    Args:
        tasks: the shards.
        scheduler: address of an existing scheduler (``tcp://HOST:PORT``); when None, a
            ``distributed.LocalCluster`` of ``workers`` single-threaded processes is started
            for the run and stopped after it.
        workers: worker processes of the local cluster.
        interrupted: once set, the run stops (KeyboardInterrupt) within :data:`POLL_S`.

    The scheduler reruns the shard of a worker that dies on another worker.
    """
    try:
        import distributed
    except ImportError:
        raise HarnessError(
            "the dask executor needs Dask distributed: install it with "
            '`python3 -m pip install -e ".[cluster]"`'
        ) from None
    cluster = None
    try:
        if scheduler is None:
            cluster = distributed.LocalCluster(
                n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None
            )
            client = distributed.Client(cluster)
        else:
            try:
                client = distributed.Client(scheduler, timeout="20s")
            except OSError as exc:
                raise HarnessError(f"cannot reach the Dask scheduler at {scheduler}: {exc}") from None
        with client:
            # pure=False: a rerun after an interruption must really run again.
            futures = {client.submit(run_shard, task, key=f"shard-{task.name}", pure=False) for task in tasks}
            while futures:
                _check(interrupted)
                try:
                    finished = distributed.wait(futures, timeout=POLL_S, return_when="FIRST_COMPLETED").done
                except distributed.TimeoutError:
                    continue
                for future in finished:
                    futures.discard(future)
                    output = future.result()
                    future.release()  # the cluster may forget the shard's tables now
                    yield output
    finally:
        if cluster is not None:
            cluster.close()
