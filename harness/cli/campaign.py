"""``run-campaign [SCENARIO] [--out DIR] ...``: run a campaign (or a sweep) and print its table.

``python -m harness.cli`` runs it too."""

from __future__ import annotations

import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING

from harness.cli.command_line import ArgumentParser
from harness.errors import CampaignInterruptedError, HarnessError

if TYPE_CHECKING:
    from harness.campaign.runner import Progress

SCENARIOS_DIR = Path(__file__).resolve().parents[2] / "scenarios"
DEFAULT_SCENARIO = SCENARIOS_DIR / "paper-random.toml"


def _progress(start: float):
    def report(progress: Progress) -> None:
        elapsed = time.perf_counter() - start
        shard = progress.shard
        ok = shard.status_counts.get("ok", 0)
        total_episodes = sum(shard.status_counts.values())
        print(
            f"[{progress.done}/{progress.total}] {shard.name}: {ok}/{total_episodes} ok, "
            f"{shard.wall_s:.1f} s; elapsed {elapsed:.0f} s, about {progress.eta_s(elapsed):.0f} s left",
            file=sys.stderr,
            flush=True,
        )

    return report


def run_campaign_main(argv: list[str] | None = None) -> int:
    """``run-campaign [SCENARIO] [--out DIR] [--workers N] [--executor local|dask] ...``."""
    from harness.campaign.executors import EXECUTORS
    from harness.campaign.runner import default_workers
    from harness.kinds import registry

    parser = ArgumentParser(
        prog="run-campaign",
        description="Run a force-step validation campaign and print its static-error table. "
        "Run again on the same output directory to resume an interrupted campaign.",
    )
    parser.add_argument(
        "scenario", nargs="?", default=str(DEFAULT_SCENARIO), help="scenario TOML file (default: %(default)s)"
    )
    parser.add_argument(
        "--out", type=Path, default=None, help="output directory (default: results/<scenario name>)"
    )
    parser.add_argument(
        "--workers",
        type=int,
        default=default_workers(),
        help="worker processes (default: %(default)s, the CPU count)",
    )
    parser.add_argument(
        "--executor",
        choices=EXECUTORS,
        default=None,
        help="where shards run (default: local; dask with --scheduler)",
    )
    parser.add_argument(
        "--scheduler", default=None, help="address of a running Dask scheduler, tcp://HOST:PORT"
    )
    parser.add_argument(
        "--shard-configs",
        type=int,
        default=None,
        help="configurations per shard (default: the kind's; "
        + "; ".join(kind.shard_configs_help for kind in reversed(registry.KINDS) if kind.shard_configs_help)
        + ")",
    )
    parser.add_argument(
        "--overwrite", action="store_true", help="delete what the output directory holds, start afresh"
    )
    args = parser.parse_args(argv)
    if args.workers < 1:
        parser.error("--workers must be at least 1")
    if args.shard_configs is not None and args.shard_configs < 1:
        parser.error("--shard-configs must be at least 1")
    executor = args.executor or ("dask" if args.scheduler else "local")
    if args.scheduler and executor != "dask":
        parser.error("--scheduler goes with --executor dask")

    def log(message: str) -> None:
        print(message, file=sys.stderr, flush=True)

    try:
        kind, scenario = registry.load_scenario(args.scenario)
        out_dir = args.out if args.out is not None else Path("results") / scenario.name
        start = time.perf_counter()
        log(kind.describe(scenario, out_dir, executor))
        result = kind.run(
            scenario,
            out_dir,
            executor=executor,
            workers=args.workers,
            scheduler=args.scheduler,
            shard_configs=args.shard_configs,  # None: the kind's default for the workers
            overwrite=args.overwrite,
            progress=_progress(start),
            log=log,
            scenario_file=Path(args.scenario),
        )
    except CampaignInterruptedError as exc:
        print(f"run-campaign: {exc}", file=sys.stderr)
        return 130
    except HarnessError as exc:
        print(f"run-campaign: error: {exc}", file=sys.stderr)
        return 2
    print(kind.console_table(result))
    print(f"wall time {time.perf_counter() - start:.1f} s; results in {out_dir}")
    return 0


def run_campaign_entry() -> None:
    sys.exit(run_campaign_main())
