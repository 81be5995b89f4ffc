"""How the finalize of a campaign scales with its size: time and peak memory of the main
process for a finished campaign and for a copy of it k times as large.

The large copy is built from the campaign's own shards, each written k times with its
``episode_id`` and ``config_id`` shifted (so the statistics pool k times the episodes, with the
same values), and the plan tiled to match. Each size is finalized in a fresh process, which
reports its wall time and peak RSS (``ru_maxrss``: imports, robot model and plan included) and
its RSS just before the finalize. Prints one JSON object, per size: ``episodes``,
``finalize_s``, ``rss_before_mb``, ``peak_rss_mb``; and the ratios of the large to the small.

    python3 benchmarks/finalize_scale.py OUT_DIR --copies 20

OUT_DIR is a finished single-arm campaign (``run-campaign scenarios/paper-random.toml``);
the copy is written under ``--work`` (about k × the campaign's size on disk) and removed.
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq

from harness.campaign import store


def scaled_copy(out_dir: Path, target: Path, copies: int) -> tuple[int, int]:
    """Write ``copies`` copies of every shard of ``out_dir`` into ``target``; return the
    (episodes, configurations) of one copy (the shifts)."""
    episodes = pq.read_table(out_dir / store.EPISODES, columns=["episode_id"])
    n_episodes = int(pc.max(episodes["episode_id"]).as_py()) + 1
    n_configs = store.read_json(out_dir / store.MANIFEST)["scenario"]["sampling"]["n_configs"]
    for folder in (store.EPISODES, store.TRACES):
        (target / folder).mkdir(parents=True)
        for path in sorted((out_dir / folder).glob("*.parquet")):
            table = pq.read_table(path)
            for k in range(copies):
                shifted = table
                for column, step in (("episode_id", n_episodes), ("config_id", n_configs)):
                    if column in shifted.column_names:
                        i = shifted.schema.get_field_index(column)
                        moved = pc.add(shifted[column], pa.scalar(k * step, shifted.schema.field(i).type))
                        shifted = shifted.set_column(i, shifted.schema.field(i), moved)
                name = f"{path.stem}-copy{k:03d}.parquet"
                pq.write_table(shifted, target / folder / name, compression="zstd")
    shutil.copy(out_dir / store.MANIFEST, target / store.MANIFEST)
    return n_episodes, n_configs


def measure(out_dir: Path, copies: int) -> dict[str, float]:
    """Finalize ``out_dir`` (a campaign, or a copy of one ``copies`` times as large) in this
    process and report its cost."""
    import dataclasses
    import resource
    import time

    import numpy as np

    from harness.campaign import runner

    try:
        from harness.scenario.loader import load_scenario
    except ImportError:  # a checkout before the scenario package, for a before/after comparison
        from harness.campaign.loading import load_scenario  # type: ignore[no-redef]

    manifest = store.read_json(out_dir / store.MANIFEST)
    scenario = load_scenario(Path(manifest["scenario_file"]))
    plan = runner.plan_campaign(scenario, manifest["shard_configs"])
    plan = dataclasses.replace(
        plan, q_star=np.tile(plan.q_star, (copies, 1)), self_collision=np.tile(plan.self_collision, copies)
    )
    scenario = dataclasses.replace(scenario, n_configs=scenario.n_configs * copies)
    rss_before = int(Path("/proc/self/status").read_text().split("VmRSS:")[1].split()[0]) / 1024
    start = time.perf_counter()
    runner.finalize(scenario, plan, out_dir)
    return {
        "finalize_s": round(time.perf_counter() - start, 2),
        "rss_before_mb": round(rss_before),
        "peak_rss_mb": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024),
    }


def run_measure(out_dir: Path, copies: int) -> dict[str, float]:
    command = [sys.executable, __file__, str(out_dir), "--measure", str(copies)]
    result = subprocess.run(command, capture_output=True, text=True, check=True)
    return json.loads(result.stdout)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("out_dir", type=Path, help="a finished single-arm campaign")
    parser.add_argument("--copies", type=int, default=20, help="size of the large copy, in campaigns")
    parser.add_argument("--work", type=Path, default=None, help="where to write the copies")
    parser.add_argument("--measure", type=int, default=None, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.measure is not None:
        print(json.dumps(measure(args.out_dir, args.measure)))
        return
    work = Path(tempfile.mkdtemp(prefix="finalize-scale-", dir=args.work))
    try:
        results = {}
        for copies in (1, args.copies):
            target = work / f"x{copies}"
            n_episodes, _ = scaled_copy(args.out_dir, target, copies)
            results[f"x{copies}"] = {"episodes": n_episodes * copies, **run_measure(target, copies)}
            shutil.rmtree(target)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    small, large = results["x1"], results[f"x{args.copies}"]
    results["ratios"] = {key: round(large[key] / small[key], 2) for key in ("finalize_s", "peak_rss_mb")}
    print(json.dumps(results, indent=1))


if __name__ == "__main__":
    main()
