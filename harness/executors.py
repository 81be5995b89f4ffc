"""Where shards run: in this process, or in a pool of local worker processes.

An executor takes shard tasks and yields their reports as they finish, in any order. Shards
are independent and their results do not depend on where they ran.
"""

from __future__ import annotations

import concurrent.futures
import multiprocessing
from collections.abc import Iterable, Iterator

from harness.shard import ShardReport, ShardTask, run_shard


def run_local(tasks: Iterable[ShardTask], workers: int) -> Iterator[ShardReport]:
    """Run the tasks on ``workers`` processes of this machine (in this process for 1)."""
    tasks = list(tasks)
    if workers <= 1 or len(tasks) <= 1:
        for task in tasks:
            yield run_shard(task)
        return
    context = multiprocessing.get_context("spawn")
    with concurrent.futures.ProcessPoolExecutor(max_workers=workers, mp_context=context) as pool:
        futures = [pool.submit(run_shard, task) for task in tasks]
        try:
            for future in concurrent.futures.as_completed(futures):
                yield future.result()
        except BaseException:
            for future in futures:
                future.cancel()
            raise
