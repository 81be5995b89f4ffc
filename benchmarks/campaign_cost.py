"""Wall time, peak memory and floor ratio of a whole campaign, workers included.

Runs ``run-campaign`` as a subprocess (its wall time counts the interpreter's start and the
imports) and samples, every 0.2 s, the memory of it and of all its descendants (from /proc,
Linux only), summed, and of the largest single process; then measures MuJoCo's bare step
(:mod:`floor`), before and after the campaign, and reads the campaign's simulated steps from
its own episodes. Prints one JSON object: ``wall_s``, ``cpu_s`` (the processor time of the
whole process tree), ``peak_pss_mb`` (the largest sum of proportional set sizes seen: shared
library pages counted once, the fair total), ``peak_rss_mb`` (the same with resident set
sizes, which count the libraries every worker maps again), ``peak_main_rss_mb`` (the
``run-campaign`` process alone) and ``peak_worker_rss_mb`` (the largest of any other),
``simulated_steps``, ``bare_us_per_step`` (measured in a batch of ``bare_nsim``, a shard's
episodes), ``floor_s`` (steps × bare step / workers) and
``wall_over_floor``; ``bare_cpu_us_per_step`` and ``cpu_over_floor`` (the tree's processor
time over steps × the bare step's processor time), the same ratio in processor time, which
other work on a shared machine leaves nearly alone; ``scenario``, ``workers``.

    python3 benchmarks/campaign_cost.py [SCENARIO] [--out DIR] [--workers N] [--executor dask]
                                       [--shard-configs N]
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from floor import bare_step_times, floor_s, shard_nsim, simulated_steps

from harness.campaign.runner import default_shard_configs
from harness.kinds.registry import load_campaign_scenario
from harness.scenario.model import Scenario

_PAGE = os.sysconf("SC_PAGE_SIZE")


def _children() -> dict[int, list[int]]:
    tree: dict[int, list[int]] = {}
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                ppid = int((entry / "stat").read_text().rsplit(")", 1)[1].split()[1])
            except (OSError, IndexError, ValueError):
                continue
            tree.setdefault(ppid, []).append(int(entry.name))
    return tree


def _pss_bytes(pid: int) -> int:
    for line in Path(f"/proc/{pid}/smaps_rollup").read_text().splitlines():
        if line.startswith("Pss:"):
            return int(line.split()[1]) * 1024
    return 0


def tree_memory_bytes(pid: int) -> tuple[int, int, int, int]:
    """(PSS, RSS) of a process and all its descendants, summed, the RSS of the process alone,
    and the largest RSS of a descendant [bytes]."""
    tree, pss, rss, todo = _children(), 0, 0, [pid]
    own = largest = 0
    while todo:
        p = todo.pop()
        with contextlib.suppress(OSError, IndexError, ValueError):  # the process just ended
            resident = int(Path(f"/proc/{p}/statm").read_text().split()[1]) * _PAGE
            rss += resident
            if p == pid:
                own = resident
            else:
                largest = max(largest, resident)
            pss += _pss_bytes(p)
        todo.extend(tree.get(p, []))
    return pss, rss, own, largest


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("scenario", nargs="?", default="scenarios/paper-random.toml")
    parser.add_argument("--out", default=None, help="output directory (default: a temporary one)")
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    parser.add_argument("--executor", default="local", choices=("local", "dask"))
    parser.add_argument(
        "--shard-configs", type=int, default=None, help="passed to run-campaign (default: its own)"
    )
    parser.add_argument("--bare-repeat", type=int, default=5, help="bare-step measurements, before and after")
    args = parser.parse_args(argv)
    scenario = load_campaign_scenario(args.scenario)
    out = args.out or tempfile.mkdtemp(prefix="campaign-cost-")
    command = [sys.executable, "-m", "harness.cli", args.scenario, "--out", out]
    command += ["--workers", str(args.workers), "--executor", args.executor, "--overwrite"]
    if args.shard_configs is not None:
        command += ["--shard-configs", str(args.shard_configs)]
    # The floor is a single-arm campaign's (one of more arms is measured without it), its bare
    # step measured at the campaign's shard size.
    single_arm = scenario if isinstance(scenario, Scenario) else None
    nsim, bare = 0, []
    if single_arm is not None:
        shard_configs = args.shard_configs or default_shard_configs(single_arm, args.workers)
        nsim = shard_nsim(single_arm, shard_configs)
        bare = bare_step_times(single_arm, nsim, repeat=args.bare_repeat)
    children_before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    process = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    peak_pss = peak_rss = peak_main = peak_worker = 0
    while process.poll() is None:
        pss, rss, main_rss, worker_rss = tree_memory_bytes(process.pid)
        peak_pss, peak_rss = max(peak_pss, pss), max(peak_rss, rss)
        peak_main, peak_worker = max(peak_main, main_rss), max(peak_worker, worker_rss)
        time.sleep(0.2)
    wall = time.perf_counter() - start
    children = resource.getrusage(resource.RUSAGE_CHILDREN)
    # Every process of the tree was waited for by its parent: their times are all in here.
    cpu = (children.ru_utime + children.ru_stime) - (children_before.ru_utime + children_before.ru_stime)
    result: dict[str, object] = {
        "scenario": args.scenario,
        "workers": args.workers,
        "executor": args.executor,
        "returncode": process.returncode,
        "wall_s": wall,
        "cpu_s": cpu,
        "peak_pss_mb": peak_pss / 2**20,
        "peak_rss_mb": peak_rss / 2**20,
        "peak_main_rss_mb": peak_main / 2**20,
        "peak_worker_rss_mb": peak_worker / 2**20,
        "out": out,
    }
    if process.returncode == 0 and single_arm is not None:
        bare += bare_step_times(single_arm, nsim, repeat=args.bare_repeat)
        bare_s = statistics.median(wall for wall, _ in bare)
        bare_cpu_s = statistics.median(cpu for _, cpu in bare)
        steps = simulated_steps(single_arm, Path(out))
        floor = floor_s(steps, bare_s, args.workers)
        result |= {
            "simulated_steps": steps,
            "bare_us_per_step": bare_s * 1e6,
            "bare_nsim": nsim,
            "floor_s": floor,
            "wall_over_floor": wall / floor,
            "bare_cpu_us_per_step": bare_cpu_s * 1e6,
            "cpu_over_floor": cpu / (steps * bare_cpu_s),
        }
    json.dump(result, sys.stdout, indent=2)
    print()
    return process.returncode


if __name__ == "__main__":
    sys.exit(main())
