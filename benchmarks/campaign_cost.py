"""Wall time and peak memory of a whole campaign, workers included.

Runs ``run-campaign`` as a subprocess and samples, every 0.2 s, the memory of it and of all
its descendants (from /proc, Linux only), summed. Prints one JSON object: ``wall_s``,
``peak_pss_mb`` (the largest sum of proportional set sizes seen: shared library pages counted
once, the fair total), ``peak_rss_mb`` (the same with resident set sizes, which count the
libraries every worker maps again), ``scenario``, ``workers``.

    python3 benchmarks/campaign_cost.py [SCENARIO] [--out DIR] [--workers N]
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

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


def tree_memory_bytes(pid: int) -> tuple[int, int]:
    """(PSS, RSS) of a process and all its descendants, summed [bytes]."""
    tree, pss, rss, todo = _children(), 0, 0, [pid]
    while todo:
        p = todo.pop()
        with contextlib.suppress(OSError, IndexError, ValueError):  # the process just ended
            rss += int(Path(f"/proc/{p}/statm").read_text().split()[1]) * _PAGE
            pss += _pss_bytes(p)
        todo.extend(tree.get(p, []))
    return pss, rss


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("scenario", nargs="?", default="scenarios/paper-random.toml")
    parser.add_argument("--out", default=None, help="output directory (default: a temporary one)")
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    args = parser.parse_args(argv)
    out = args.out or tempfile.mkdtemp(prefix="campaign-cost-")
    command = [
        sys.executable,
        "-m",
        "harness.cli",
        args.scenario,
        "--out",
        out,
        "--workers",
        str(args.workers),
    ]
    start = time.perf_counter()
    process = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    peak_pss = peak_rss = 0
    while process.poll() is None:
        pss, rss = tree_memory_bytes(process.pid)
        peak_pss, peak_rss = max(peak_pss, pss), max(peak_rss, rss)
        time.sleep(0.2)
    wall = time.perf_counter() - start
    result = {
        "scenario": args.scenario,
        "workers": args.workers,
        "returncode": process.returncode,
        "wall_s": wall,
        "peak_pss_mb": peak_pss / 2**20,
        "peak_rss_mb": peak_rss / 2**20,
        "out": out,
    }
    json.dump(result, sys.stdout, indent=2)
    print()
    return process.returncode


if __name__ == "__main__":
    sys.exit(main())
