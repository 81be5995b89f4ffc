"""Campaigns never lose work: shards are written atomically as they finish, a rerun resumes,
damaged shards are recomputed, another scenario is refused, and the Dask executor gives the
same data as the local one."""

from __future__ import annotations

import concurrent.futures
import contextlib
import os
import queue
import signal
import struct
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any, cast

import psutil
import pyarrow as pa
import pytest

from harness.campaign import store
from harness.campaign.runner import Progress, run_campaign
from harness.errors import HarnessError, OutputError
from harness.scenario.loader import load_scenario
from tests.conftest import SMALL_SCENARIO, assert_same_dataset, rewrite_column, write_scenario

# The tiny scenario on 6 configurations, one per shard: 12 shards of 4 episodes.
SCENARIO = SMALL_SCENARIO.replace("n_configs = 3", "n_configs = 6")
ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> tuple[Path, Path]:
    """The scenario file and one uninterrupted run of it."""
    root = tmp_path_factory.mktemp("reference")
    path = write_scenario(root, SCENARIO)
    out = root / "out"
    run_campaign(load_scenario(path), out, workers=1, shard_configs=1)
    return path, out


def _resume(worker: psutil.Process) -> None:
    """SIGCONT to a worker the test stopped, unless it is already gone: once the campaign
    has reacted (shutting its pool down, or restarting it after the other worker's death),
    whether a stopped worker still exists is not what these tests check; they check what the
    campaign then does."""
    with contextlib.suppress(psutil.NoSuchProcess):
        worker.resume()


def _command(scenario: Path, out: Path, *extra: str) -> list[str]:
    return [
        sys.executable,
        "-m",
        "harness.cli",
        str(scenario),
        "--out",
        str(out),
        "--shard-configs",
        "1",
        *extra,
    ]


def _start(command: list[str]) -> subprocess.Popen:
    return subprocess.Popen(
        command, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True
    )


def _wait_for_shards(out: Path, count: int, process: subprocess.Popen, timeout: float = 60.0) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and process.poll() is None:
        if len(list((out / store.EPISODES).glob("*.parquet"))) >= count:
            return
        time.sleep(0.01)
    raise AssertionError(f"no {count} shards in {out} in time (exit {process.poll()})")


def _campaign_pool_workers(pid: int) -> list[psutil.Process]:
    """The worker processes of the local pool of a campaign run as its own process ``pid``
    (a fresh ``run-campaign``, which starts no other multiprocessing children): its children
    that run multiprocessing's spawned main, not its resource tracker."""
    return [
        child
        for child in psutil.Process(pid).children()
        if any("spawn_main" in part for part in child.cmdline())
    ]


def _stopped_workers(out: Path, process: subprocess.Popen) -> list[psutil.Process]:
    """Once two shards of a two-worker campaign are on disk, its two pool workers, stopped
    (SIGSTOP): the campaign cannot finish while they are (see :func:`_release`)."""
    _wait_for_shards(out, 2, process)
    workers = _campaign_pool_workers(process.pid)
    assert len(workers) == 2
    for worker in workers:
        worker.suspend()
    return workers


@contextlib.contextmanager
def _recorded_pools(
    monkeypatch: pytest.MonkeyPatch,
) -> Iterator[list[concurrent.futures.ProcessPoolExecutor]]:
    """The process pools the local executor starts in this process, as they are made: their
    own worker processes, not any other child of the test process (a Dask worker left by an
    earlier test runs multiprocessing's spawned main too)."""
    pools: list[concurrent.futures.ProcessPoolExecutor] = []

    class Recorded(concurrent.futures.ProcessPoolExecutor):
        def __init__(self, *args: Any, **kwargs: Any) -> None:
            super().__init__(*args, **kwargs)
            pools.append(self)

    monkeypatch.setattr(concurrent.futures, "ProcessPoolExecutor", Recorded)
    yield pools


def _workers_of(pool: concurrent.futures.ProcessPoolExecutor) -> list[psutil.Process]:
    """A pool's live worker processes (from the pool's own table of them)."""
    return [psutil.Process(p.pid) for p in list(cast(Any, pool)._processes.values()) if p.is_alive()]


def _release(processes: list[psutil.Process]) -> None:
    """Let stopped processes go on, whatever the test's outcome (a failed assertion must not
    leave them stopped for the rest of the session)."""
    for process in processes:
        _resume(process)


def _end(process: subprocess.Popen) -> None:
    """Kill a campaign's process group if it still runs (after a failed assertion)."""
    if process.poll() is None:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(process.pid, signal.SIGKILL)
        process.wait(timeout=60)


def test_killed_campaign_resumes_to_the_uninterrupted_dataset(reference, tmp_path):
    """SIGKILL part-way through, then the same command again: finished shards are kept, the
    rest run, and every table equals an uninterrupted run's.

    The campaign is stopped (SIGSTOP) before it is killed, so the shards on disk are counted
    while it cannot write another: none finishes between the count and the kill."""
    scenario, expected = reference
    out = tmp_path / "out"
    process = _start(_command(scenario, out, "--workers", "1"))
    try:
        _wait_for_shards(out, 3, process)
        os.kill(process.pid, signal.SIGSTOP)
        kept = len(list((out / store.EPISODES).glob("*.parquet")))
        os.killpg(process.pid, signal.SIGKILL)
        process.wait()
    finally:
        _end(process)
    assert process.returncode == -signal.SIGKILL
    assert 3 <= kept < 12
    resumed = subprocess.run(
        _command(scenario, out, "--workers", "1"), cwd=ROOT, capture_output=True, text=True
    )
    assert resumed.returncode == 0, resumed.stderr
    assert f"resuming: {kept} of 12 shards already done" in resumed.stderr
    assert_same_dataset(out, expected)


def test_ctrl_c_stops_cleanly_and_says_how_to_resume(reference, tmp_path):
    """SIGINT (Ctrl-C) to a two-worker run: exit 130 with a message on how to resume; the
    finished shards stay whole, and resuming completes the dataset.

    The campaign is still running when the signal arrives, by construction rather than by
    luck: once two shards are on disk the workers are stopped (SIGSTOP), so that besides the
    at most two shards already on their way (four of twelve in all) nothing can finish, and
    they only go on (SIGCONT) once the campaign has said it is stopping."""
    scenario, expected = reference
    out = tmp_path / "out"
    process = _start(_command(scenario, out, "--workers", "2"))
    lines: queue.Queue[str] = queue.Queue()

    def read_stderr() -> None:
        assert process.stderr is not None
        for line in process.stderr:
            lines.put(line)

    reader = threading.Thread(target=read_stderr, daemon=True)
    reader.start()
    workers: list[psutil.Process] = []
    try:
        workers = _stopped_workers(out, process)
        os.killpg(process.pid, signal.SIGINT)
        seen: list[str] = []
        while not any("interrupted: stopping the workers" in line for line in seen):
            seen.append(lines.get(timeout=60))
        _release(workers)
        process.wait(timeout=60)
    finally:
        _release(workers)
        _end(process)
    reader.join(timeout=10)
    stderr = "".join(seen) + "".join(lines.queue)
    assert process.returncode == 130, stderr
    assert "run the same command again to resume" in stderr and "Traceback" not in stderr
    assert len(list((out / store.EPISODES).glob("*.parquet"))) <= 4
    run_campaign(load_scenario(scenario), out, workers=1, shard_configs=1)
    assert_same_dataset(out, expected)


@pytest.mark.parametrize("signum", [signal.SIGKILL, signal.SIGTERM], ids=["SIGKILL", "SIGTERM"])
def test_a_killed_campaign_leaves_no_worker_running(reference, tmp_path, signum):
    """A signal to the campaign's process alone (not its group, as `kill PID` or a batch
    system's stop sends it): its pool's workers end too, instead of running on as orphans.
    SIGTERM stops the campaign as Ctrl-C does (exit 130, the finished shards kept); after
    SIGKILL the kernel ends the workers with their parent.

    The campaign cannot finish first, by construction: once two shards are on disk its two
    workers are stopped (SIGSTOP), with shards still to run, until the signal has been sent
    (and for SIGTERM, until the campaign has said it is stopping)."""
    scenario, _ = reference
    out = tmp_path / "out"
    process = _start(_command(scenario, out, "--workers", "2"))
    workers: list[psutil.Process] = []
    try:
        workers = _stopped_workers(out, process)
        os.kill(process.pid, signum)
        if signum == signal.SIGTERM:
            # Read in a thread: orphaned workers would hold the pipe open, and a read block.
            lines: queue.Queue[str] = queue.Queue()
            stderr = process.stderr
            assert stderr is not None
            threading.Thread(target=lambda: list(map(lines.put, stderr)), daemon=True).start()
            while "interrupted: stopping the workers" not in lines.get(timeout=60):
                pass
        _release(workers)
        process.wait(timeout=60)
        _, alive = psutil.wait_procs(workers, timeout=30)
    finally:
        _release(workers)
        _end(process)
        for worker in workers:
            with contextlib.suppress(psutil.NoSuchProcess):
                worker.kill()
    assert not alive, f"workers still running after the campaign's {signal.Signals(signum).name}"
    assert process.returncode == (130 if signum == signal.SIGTERM else -signal.SIGKILL)


def test_damaged_shard_is_recomputed_on_resume(reference, tmp_path):
    """A truncated shard file, and one whose column is not of its declared type (a traces file
    rewritten with float64 ``t``), are detected on resume, named in the log with what is wrong,
    and recomputed."""
    scenario, expected = reference
    out = tmp_path / "out"
    run_campaign(load_scenario(scenario), out, workers=1, shard_configs=1)
    victim = sorted((out / store.EPISODES).glob("*.parquet"))[3]
    victim.write_bytes(victim.read_bytes()[: victim.stat().st_size // 2])
    retyped = sorted((out / store.TRACES).glob("*.parquet"))[5]
    rewrite_column(retyped, "t", pa.float64())
    lines: list[str] = []
    run_campaign(load_scenario(scenario), out, workers=1, shard_configs=1, log=lines.append)
    assert any(victim.stem in line and "damaged" in line and "recomputing" in line for line in lines)
    assert any(retyped.stem in line and "column 't' is double, not float" in line for line in lines)
    assert any("resuming: 10 of 12 shards already done" in line for line in lines)
    assert_same_dataset(out, expected)


def test_resumed_run_estimates_its_time_from_the_shards_it_computes(reference, tmp_path):
    """On a resumed run the shards kept from before took no time in this one: the estimate
    of the time left is this run's elapsed time per shard it computed, times the shards left,
    never diluted by the kept ones."""
    scenario, expected = reference
    out = tmp_path / "out"
    run_campaign(load_scenario(scenario), out, workers=1, shard_configs=1)
    for victim in sorted((out / store.EPISODES).glob("*.parquet"))[:3]:
        victim.unlink()
    seen: list[Progress] = []
    run_campaign(load_scenario(scenario), out, workers=1, shard_configs=1, progress=seen.append)
    assert [(p.done, p.total, p.kept_before) for p in seen] == [(10, 12, 9), (11, 12, 9), (12, 12, 9)]
    assert seen[0].eta_s(6.0) == pytest.approx(12.0)  # 1 shard computed in 6 s, 2 left
    assert seen[1].eta_s(12.0) == pytest.approx(6.0)
    assert seen[2].eta_s(18.0) == 0.0
    assert_same_dataset(out, expected)


def test_another_scenario_is_refused_unless_overwrite(reference, tmp_path):
    """An output directory holding another scenario is refused with a message naming both;
    --overwrite empties it and runs the new one."""
    _, expected = reference
    other = write_scenario(tmp_path, SCENARIO.replace("seed = 7", "seed = 8"), "other.toml")
    copy = tmp_path / "copy"
    run_campaign(load_scenario(other), copy, workers=1)
    with pytest.raises(OutputError, match="holds another campaign") as info:
        run_campaign(load_scenario(reference[0]), copy, workers=1, shard_configs=1)
    assert "--overwrite" in str(info.value)
    run_campaign(load_scenario(reference[0]), copy, workers=1, shard_configs=1, overwrite=True)
    assert_same_dataset(copy, expected)


def test_dask_local_cluster_gives_the_local_dataset(reference, tmp_path):
    """The dask executor on a two-worker LocalCluster, with another shard size, writes the
    same rows and values as the local executor."""
    scenario, expected = reference
    out = tmp_path / "dask"
    run_campaign(load_scenario(scenario), out, executor="dask", workers=2, shard_configs=2)
    assert_same_dataset(out, expected)
    assert store.read_json(out / store.MANIFEST)["executor"] == "dask"


def _run_in_thread(**kwargs) -> tuple[threading.Thread, list[BaseException]]:
    errors: list[BaseException] = []

    def target() -> None:
        try:
            run_campaign(**kwargs)
        except BaseException as exc:  # reported by the test
            errors.append(exc)

    thread = threading.Thread(target=target)
    thread.start()
    return thread, errors


def _wait_for_files(out: Path, count: int, thread: threading.Thread) -> None:
    deadline = time.monotonic() + 60
    while len(list((out / store.EPISODES).glob("*.parquet"))) < count:
        assert thread.is_alive() and time.monotonic() < deadline, "campaign ended before the kill"
        time.sleep(0.01)


def test_local_worker_killed_mid_shard_only_loses_that_shard(reference, tmp_path, monkeypatch):
    """SIGKILL one of the local worker processes while the campaign runs: the pool is started
    again, the lost shards rerun, and the dataset equals the uninterrupted one."""
    scenario, expected = reference
    out = tmp_path / "out"
    workers: list[psutil.Process] = []
    with _recorded_pools(monkeypatch) as pools:
        thread, errors = _run_in_thread(
            scenario=load_scenario(scenario), out_dir=out, workers=2, shard_configs=1
        )
        try:
            _wait_for_files(out, 2, thread)
            # Both workers stopped first: the campaign cannot end before the kill.
            workers = _workers_of(pools[0])
            assert len(workers) == 2
            for worker in workers:
                worker.suspend()
            workers[0].kill()
        finally:
            _release(workers)
            thread.join(timeout=120)
    assert not errors, errors
    assert_same_dataset(out, expected)


def test_dask_worker_killed_mid_shard_only_loses_that_shard(reference, tmp_path):
    """SIGKILL a Dask worker of an existing cluster while the campaign runs: the scheduler
    reruns its shard elsewhere, and the dataset equals the uninterrupted one."""
    distributed = pytest.importorskip("distributed")
    scenario, expected = reference
    out = tmp_path / "out"
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, dashboard_address=None) as cluster:
        with distributed.Client(cluster) as client:
            pids = list(client.run(os.getpid).values())
        thread, errors = _run_in_thread(
            scenario=load_scenario(scenario),
            out_dir=out,
            executor="dask",
            scheduler=cluster.scheduler_address,
            shard_configs=1,
        )
        workers = [psutil.Process(pid) for pid in pids]
        try:
            _wait_for_files(out, 2, thread)
            # Both workers stopped first: the campaign cannot end before the kill.
            for worker in workers:
                worker.suspend()
            workers[0].kill()
        finally:
            _release(workers)
            thread.join(timeout=120)
    assert not errors, errors
    assert_same_dataset(out, expected)


def test_dask_without_the_extra_says_how_to_install_it(reference, tmp_path, monkeypatch):
    """Without Dask distributed installed, asking for the dask executor fails with a message
    giving the install command, before any shard runs; the local executor needs nothing."""
    monkeypatch.setitem(sys.modules, "distributed", None)  # import distributed -> ImportError
    with pytest.raises(HarnessError, match=r'pip install -e "\.\[cluster\]"'):
        run_campaign(load_scenario(reference[0]), tmp_path / "out", executor="dask", shard_configs=1)
    assert not list((tmp_path / "out" / store.EPISODES).glob("*.parquet"))


def _send_half_a_result_and_die() -> None:
    """In a pool worker: start a message on the results pipe (a header promising 1 MiB, then a
    few bytes) and die, as a worker killed while sending its shard does."""
    import gc
    import multiprocessing.queues

    results = next(o for o in gc.get_objects() if isinstance(o, multiprocessing.queues.SimpleQueue))
    cast(Any, results)._writer._send(struct.pack("!i", 1 << 20) + b"partial")
    os._exit(1)


def test_a_worker_dead_while_sending_its_result_does_not_hang_the_exit():
    """The pool's manager thread, which the interpreter waits for at exit, blocks reading the
    rest of a message that will never come; stopping the pool ends it, so the campaign's
    process can exit. Deterministic: the worker has written a partial message and died before
    the pool is stopped."""
    import concurrent.futures
    import multiprocessing

    from harness.campaign import executors

    pool = concurrent.futures.ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("spawn"))
    # The pool's private parts, as executors._stop reaches them (typeshed types them loosely).
    results = cast(Any, pool)._result_queue
    future = pool.submit(_send_half_a_result_and_die)
    manager_thread = cast(threading.Thread, cast(Any, pool)._executor_manager_thread)
    try:
        (worker,) = list(pool._processes.values())  # started by the submission
        worker.join(timeout=60)
        assert worker.exitcode == 1
        manager_thread.join(timeout=1)
        assert manager_thread.is_alive() and not future.done()  # stuck in the message
        executors._stop(pool)
        assert not manager_thread.is_alive()
    finally:
        results._writer.close()  # what the fix does: never leave this test's process hanging
