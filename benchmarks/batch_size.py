"""MuJoCo's bare batch step per episode against the batch size, alone and with other
processes stepping at the same time, as a campaign's workers do.

For each batch size, ``--processes`` processes (spawned, started together on a barrier)
each measure the bare step of the scenario's robot (:func:`floor.bare_step_times`: zero
torques, one thread, ``mjSTAGE_VEL``); the figure is the median over the processes and
repetitions [µs per episode and step]. With two processes on two cores the per-episode step
grows with the batch when the batches' data outgrow the caches the cores share; the shard
size of a new campaign (``harness.campaign.runner.DEFAULT_SHARD_EPISODES``) comes from here.
Prints one JSON object: ``us_per_step`` by process count, then batch size.

    python3 benchmarks/batch_size.py [--nsim 64,256,768] [--processes 1,2] [--repeat 5]
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import statistics
import sys
from typing import Any

from floor import bare_step_times

from harness.scenario.loader import load_scenario


def _measure(scenario_path: str, nsim: int, repeat: int, barrier: Any, out: Any) -> None:
    scenario = load_scenario(scenario_path)
    bare_step_times(scenario, nsim, steps=20, repeat=1)  # the model built and the caches warm
    barrier.wait()
    out.put([wall for wall, _ in bare_step_times(scenario, nsim, repeat=repeat)])


def step_us(scenario_path: str, nsim: int, processes: int, repeat: int) -> float:
    """The median bare step per episode [µs] of ``processes`` processes stepping at once."""
    context = mp.get_context("spawn")
    barrier, out = context.Barrier(processes), context.Queue()
    workers = [
        context.Process(target=_measure, args=(scenario_path, nsim, repeat, barrier, out))
        for _ in range(processes)
    ]
    for worker in workers:
        worker.start()
    times = [t for _ in workers for t in out.get()]
    for worker in workers:
        worker.join()
    return statistics.median(times) * 1e6


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--scenario", default="scenarios/paper-random.toml", help="the robot and time step")
    parser.add_argument("--nsim", default="64,128,256,512,768", help="batch sizes, comma-separated")
    parser.add_argument("--processes", default="1,2", help="processes stepping at once, comma-separated")
    parser.add_argument("--repeat", type=int, default=5, help="measurements per process")
    args = parser.parse_args(argv)
    sizes = [int(n) for n in args.nsim.split(",")]
    result = {
        "scenario": args.scenario,
        "us_per_step": {
            p: {n: step_us(args.scenario, n, p, args.repeat) for n in sizes}
            for p in (int(p) for p in args.processes.split(","))
        },
    }
    json.dump(result, sys.stdout, indent=2)
    print()
    return 0


if __name__ == "__main__":
    sys.exit(main())
