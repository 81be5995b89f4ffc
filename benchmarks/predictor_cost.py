"""What the exact a-priori prediction adds to a campaign's wall time.

Runs a whole campaign (``run_campaign``, its workers included) and collects the timers every
shard keeps: ``predict_exact_s`` (the equilibrium solver, the deviations and the stability of
all its episodes), ``predict_limits_s`` (the limit-aware predictions), ``simulate_s`` (its
lockstep simulation) and its whole wall time. Workers run
shards side by side, so the predictor's share of the summed shard time is the share of the
campaign's wall time it adds. Ratios come from timers of the same shards in the same run,
which a shared machine's drifting speed leaves comparable. Prints one JSON object: per
controller and in all, the summed seconds and ``predict_over_shard``,
``predict_over_simulate`` and ``limits_over_shard``; ``wall_s``, ``scenario``, ``workers``.

    python3 benchmarks/predictor_cost.py [SCENARIO] [--out DIR] [--workers N]
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

from harness.campaign.runner import Progress, default_workers, run_campaign
from harness.scenario.loader import load_scenario


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("scenario", nargs="?", default="scenarios/paper-random.toml")
    parser.add_argument("--out", type=Path, default=None, help="output directory (default: a temporary one)")
    parser.add_argument("--workers", type=int, default=default_workers())
    args = parser.parse_args(argv)
    scenario = load_scenario(args.scenario)
    totals: dict[str, dict[str, float]] = {}

    def collect(progress: Progress) -> None:
        output = progress.shard
        controller = output.name.rsplit("-", 2)[0]
        entry = totals.setdefault(
            controller,
            {"shards": 0, "shard_s": 0.0, "simulate_s": 0.0, "predict_exact_s": 0.0, "predict_limits_s": 0.0},
        )
        entry["shards"] += 1
        entry["shard_s"] += output.wall_s
        entry["simulate_s"] += output.timings["simulate_s"]
        entry["predict_exact_s"] += output.timings["predict_exact_s"]
        entry["predict_limits_s"] += output.timings["predict_limits_s"]
        print(f"[{progress.done}/{progress.total}] {output.name}", file=sys.stderr, flush=True)

    with tempfile.TemporaryDirectory() as tmp:
        out = args.out if args.out is not None else Path(tmp) / "out"
        start = time.perf_counter()
        run_campaign(scenario, out, workers=args.workers, overwrite=True, progress=collect)
        wall = time.perf_counter() - start
    keys = ("shards", "shard_s", "simulate_s", "predict_exact_s", "predict_limits_s")
    overall = {key: sum(entry[key] for entry in totals.values()) for key in keys}
    figures = {
        "controllers": {name: _ratios(entry) for name, entry in totals.items()},
        "all": _ratios(overall),
        "wall_s": round(wall, 1),
        "scenario": scenario.name,
        "workers": args.workers,
    }
    print(json.dumps(figures))
    return 0


def _ratios(entry: dict[str, float]) -> dict[str, float]:
    """The summed timers [s] of some shards, rounded, and the predictor's shares."""
    return {
        **{key: round(value, 3) for key, value in entry.items()},
        "predict_over_shard": round(entry["predict_exact_s"] / entry["shard_s"], 4),
        "predict_over_simulate": round(entry["predict_exact_s"] / entry["simulate_s"], 4),
        "limits_over_shard": round(entry["predict_limits_s"] / entry["shard_s"], 4),
    }


if __name__ == "__main__":
    sys.exit(main())
