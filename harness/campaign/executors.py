"""Where shards run: this machine's processes, or a Dask cluster.

An executor takes shard tasks and yields their outputs as they finish, in any order; the
campaign writes each one as it arrives. Shards are independent and pure, so where they ran,
and how often, does not change their results.

On several workers, the kernels are compiled once, not once per worker: each controller's
warm-up (:func:`~harness.campaign.shard.warm_up_tasks`, a shard of one configuration over a
timeline of a few steps) runs first, the warm-ups side by side on the workers, and Numba
writes what they compile to its disk cache; a shard starts once its controller's warm-up is
done (or when nothing else is left to start), and loads the kernels from there. The
outputs of the warm-ups are dropped.
"""

from __future__ import annotations

import concurrent.futures
import ctypes
import math
import multiprocessing
import os
import signal
import sys
import threading
import time
from collections.abc import Hashable, Iterable, Iterator

from harness.campaign.shard import AnyTask, ShardOutput, kernel_key, run_shard, warm_up_tasks
from harness.errors import HarnessError

EXECUTORS = ("local", "dask")
_POOL_RESTARTS = 3
POLL_S = 0.2  # [s] between two looks at the interrupt flag while shards run


def _check(interrupted: threading.Event | None) -> None:
    """Raise KeyboardInterrupt once the campaign was interrupted."""
    if interrupted is not None and interrupted.is_set():
        raise KeyboardInterrupt


def _start_worker(campaign_pid: int) -> None:
    """A pool worker's set-up: Ctrl-C is the campaign's to handle (it stops the pool itself,
    workers included), and the worker ends with the campaign's process, however that ends.

    A campaign killed outright (SIGKILL, or SIGTERM before its handler is installed) stops
    no pool; its workers would run on, orphans, to the end of their shards and beyond. On
    Linux the kernel kills a worker when its parent dies (PR_SET_PDEATHSIG); elsewhere a
    thread of the worker watches its parent. Checked after the request, so that a campaign
    that died before it leaves no worker either.
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if sys.platform.startswith("linux"):
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL)
    else:
        threading.Thread(target=_watch_parent, args=(campaign_pid,), daemon=True).start()
    if os.getppid() != campaign_pid:
        os._exit(1)


_PR_SET_PDEATHSIG = 1  # from <sys/prctl.h>


def _watch_parent(campaign_pid: int) -> None:
    while os.getppid() == campaign_pid:
        time.sleep(1.0)
    os._exit(1)


class Schedule:
    """The order tasks are handed to the workers.

    The warm-ups first; then the longest shard first, so that the shards left when the workers
    start to run out of work are the shortest, and no worker runs a long one alone at the end.
    A shard's time is estimated as its episodes times the time per episode of its controller's
    shards done so far; a controller none of whose shards has started goes first, so that its
    time is learnt early, one whose shards are all still running counts at the mean of the
    others. A shard waits while a warm-up of its kernels runs, unless nothing else is left.

    Args:
        tasks: the shards to run.
        warm_ups: the warm-ups that compile their kernels.
    """

    def __init__(self, tasks: Iterable[AnyTask], warm_ups: Iterable[AnyTask] = ()) -> None:
        self._warm_ups = list(warm_ups)
        self._tasks = list(tasks)
        self._warming: list[Hashable] = []
        self._started: set[Hashable] = set()
        self._seconds: dict[Hashable, float] = {}  # by kernel key: shard seconds, episodes done
        self._episodes: dict[Hashable, int] = {}

    def __bool__(self) -> bool:
        return bool(self._warm_ups or self._tasks)

    def next(self) -> tuple[AnyTask, bool]:
        """The next task to start, and whether it is a warm-up."""
        if self._warm_ups:
            task = self._warm_ups.pop(0)
            self._warming.append(kernel_key(task))
            return task, True
        ready = [i for i, t in enumerate(self._tasks) if kernel_key(t) not in self._warming]
        index = max(ready or range(len(self._tasks)), key=lambda i: (self._estimate(self._tasks[i]), -i))
        task = self._tasks.pop(index)
        self._started.add(kernel_key(task))
        return task, False

    def _estimate(self, task: AnyTask) -> float:
        """The task's expected time, in seconds per episode of the campaign so far."""
        key = kernel_key(task)
        if key not in self._started:
            return math.inf
        if key in self._episodes:
            per_episode = self._seconds[key] / self._episodes[key]
        elif self._episodes:
            per_episode = sum(self._seconds.values()) / sum(self._episodes.values())
        else:
            per_episode = 1.0
        return task.expected_rows[0] * per_episode

    def warmed(self, task: AnyTask) -> None:
        """A warm-up is done: its kernels are in the cache."""
        self._warming.remove(kernel_key(task))

    def done(self, task: AnyTask, output: ShardOutput) -> None:
        """A shard is done, in ``output.wall_s``: its controller's time per episode."""
        key = kernel_key(task)
        self._seconds[key] = self._seconds.get(key, 0.0) + output.wall_s
        self._episodes[key] = self._episodes.get(key, 0) + max(1, task.expected_rows[0])


def run_local(
    tasks: Iterable[AnyTask], workers: int, interrupted: threading.Event | None = None
) -> Iterator[ShardOutput]:
    """Run the tasks on ``workers`` processes of this machine (in this process for 1).

    A worker process that dies (killed, out of memory) loses only the shard it was running,
    which runs again in a fresh pool, up to a few times. Once ``interrupted`` is set, the
    pool is stopped and KeyboardInterrupt raised, within :data:`POLL_S` of it. Each worker
    has a task running and one waiting (the next starts while the campaign writes).
    """
    pending = {task.name: task for task in tasks}
    if workers <= 1:
        for task in pending.values():
            _check(interrupted)
            yield run_shard(task)
        return
    context = multiprocessing.get_context("spawn")
    warm_ups = warm_up_tasks(pending.values())
    for attempt in range(_POOL_RESTARTS + 1):
        pool = concurrent.futures.ProcessPoolExecutor(
            workers, mp_context=context, initializer=_start_worker, initargs=(os.getpid(),)
        )
        # The kernels are in the disk cache once the first pool has compiled them.
        schedule = Schedule(pending.values(), warm_ups if attempt == 0 else ())
        futures: dict[concurrent.futures.Future[ShardOutput], tuple[AnyTask, bool]] = {}
        try:
            while futures or schedule:
                while schedule and len(futures) < 2 * workers:
                    task, warm_up = schedule.next()
                    futures[pool.submit(run_shard, task)] = task, warm_up
                _check(interrupted)
                finished, _ = concurrent.futures.wait(futures, timeout=POLL_S, return_when="FIRST_COMPLETED")
                for future in finished:
                    output = future.result()  # raises BrokenProcessPool if its worker died
                    # Drop our references at once: a kept future keeps its shard's tables alive.
                    task, warm_up = futures.pop(future)
                    if warm_up:
                        schedule.warmed(task)
                        continue
                    schedule.done(task, output)
                    del pending[task.name]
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
            tasks = list(tasks)
            schedule = Schedule(tasks, warm_up_tasks(tasks))
            # Tasks are handed to the cluster a few at a time, so that the client holds the
            # futures of a few shards, not of the whole campaign.
            futures: dict[distributed.Future, tuple[AnyTask, bool]] = {}
            while futures or schedule:
                limit = 2 * max(workers, len(client.scheduler_info().get("workers", ())))
                while schedule and len(futures) < limit:
                    task, warm_up = schedule.next()
                    key = f"{'warm-up' if warm_up else 'shard'}-{task.name}"
                    # pure=False: a rerun after an interruption must really run again.
                    futures[client.submit(run_shard, task, key=key, pure=False)] = task, warm_up
                _check(interrupted)
                try:
                    finished = distributed.wait(
                        list(futures), timeout=POLL_S, return_when="FIRST_COMPLETED"
                    ).done
                except distributed.TimeoutError:
                    continue
                for future in finished:
                    task, warm_up = futures.pop(future)
                    output = future.result()
                    future.release()  # the cluster may forget the shard's tables now
                    if warm_up:
                        schedule.warmed(task)
                        continue
                    schedule.done(task, output)
                    yield output
    finally:
        if cluster is not None:
            cluster.close()
