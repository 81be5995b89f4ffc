"""``run-campaign [SCENARIO] [--out DIR] ...``: run a campaign (or a sweep) and print its table.

``python -m harness.cli`` runs it too."""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

from harness.cli.command_line import ArgumentParser
from harness.errors import CampaignInterruptedError, HarnessError
from harness.paper import PAPER_CONTROLLER, PAPER_STATIC

if TYPE_CHECKING:
    from harness.campaign.runner import Progress

SCENARIOS_DIR = Path(__file__).resolve().parents[2] / "scenarios"
DEFAULT_SCENARIO = SCENARIOS_DIR / "paper-random.toml"


def _name_width(names: Any) -> int:
    """The controller column's width: 20, or more for a longer name (a plugin's)."""
    return max([20, *(len(str(name)) + 2 for name in names)])


def summary_table(summary: dict[str, Any]) -> str:
    """The end-of-campaign table: kept counts and static errors [µm] beside the paper's."""
    w = _name_width(summary["controllers"])
    header = (
        f"{'controller':<{w}}{'axis':<6}{'kept':>6}{'n':>7}"
        f"{'online med':>12}{'online IQR':>12}{'apriori med':>13}{'apriori IQR':>13}"
        f"{'exact med':>12}{'exact IQR':>12}{'|dev| med':>11}"
        f"{'paper med':>11}{'paper IQR':>11}"
    )
    lines = [
        f"configurations: {summary['configs']['sampled']} sampled, "
        f"{summary['configs']['self_collision']} self-colliding",
        "static error ‖ε̂‖ - ‖ε_s‖ in µm (|dev| in mm)",
        header,
        "-" * len(header),
    ]
    for controller, entry in summary["controllers"].items():
        for axis, stats in entry["axes"].items():
            online, apriori = stats["online"], stats["apriori"]
            exact = stats.get("exact", {"median": math.nan, "iqr": math.nan})
            paper = PAPER_STATIC.get(axis) if controller == PAPER_CONTROLLER else None
            lines.append(
                f"{controller:<{w}}{axis:<6}{entry['kept_configs']:>6}{online['n']:>7}"
                f"{online['median'] * 1e6:>12.4g}{online['iqr'] * 1e6:>12.4g}"
                f"{apriori['median'] * 1e6:>13.4g}{apriori['iqr'] * 1e6:>13.4g}"
                f"{exact['median'] * 1e6:>12.4g}{exact['iqr'] * 1e6:>12.4g}"
                f"{stats['deviation_norm']['median'] * 1e3:>11.3g}"
                + (f"{paper[0]:>11.2f}{paper[1]:>11.2f}" if paper else f"{'':>11}{'':>11}")
            )
        excluded = {k: v for k, v in entry["episodes_by_status"].items() if k != "ok"}
        lines.append(f"{'':<{w}}excluded episodes: {excluded or 'none'}")
        if "exact_prediction" in entry:
            lines.append(f"{'':<{w}}{exact_prediction_line(entry['exact_prediction'])}")
        if entry.get("limits", {}).get("with_active_limit"):
            lines.append(f"{'':<{w}}{limits_line(entry['limits'])}")
    if "linearity" in summary:
        lines += linearity_lines(summary["linearity"])
    return "\n".join(lines)


def limits_line(limits: dict[str, Any]) -> str:
    """The episodes that ended with a joint at its limit, and the predictions' median errors
    on them [µm], in one line."""
    medians = ", ".join(
        f"{name} {stats['median'] * 1e6:.3g}" if stats else f"{name} —"
        for name, stats in limits["limited"].items()
    )
    return (
        f"joint at a limit: {limits['with_active_limit']} of {limits['episodes']} kept episodes; "
        f"median error there [µm]: {medians}"
    )


def exact_prediction_line(stats: dict[str, Any]) -> str:
    """How the exact prediction went for one controller, in one line."""
    agreement = stats["q_agreement_rad"]
    text = f"exact prediction: {stats['predict_failed']} of {stats['predicted']} predict_failed"
    if agreement is not None:
        text += f", |q_pred - q_final| median {agreement:.2g} rad over ok episodes"
    return text


def linearity_lines(linearity: dict[str, Any]) -> list[str]:
    """The largest force at which the linear a-priori prediction stays within tolerance of the
    exact one, per controller."""
    tolerance, quantile = linearity["tolerance"], linearity["quantile"]
    lines = [
        f"linear a-priori prediction (eq. 8/13/18 at q*) within {tolerance * 100:g} % of the exact one "
        f"for {quantile} % of the episodes, up to:"
    ]
    for controller, entry in linearity["controllers"].items():
        forces = entry["forces_n"]
        limit, crossing = entry["limit_n"], entry["limit_interpolated_n"]
        if limit is None:
            text = f"below {min(forces):g} N, the smallest force tested" if forces else "no data"
        elif crossing is None:
            text = f"{limit:g} N, the largest force tested, and beyond"
        else:
            text = f"{limit:g} N tested (the {tolerance * 100:g} % crossing interpolated at {crossing:.3g} N)"
        if forces and entry["p95"][0] is not None:
            text += f"; p95 {entry['p95'][0]:.2g} at {forces[0]:g} N"
        lines.append(f"{controller:<{_name_width(linearity['controllers'])}}{text}")
    return lines


def sweep_summary_table(table: Any) -> str:
    """The end-of-sweep table: per point and controller, kept configurations and the static
    online error's median, IQR and 95th percentile [µm], all axes pooled."""
    header = (
        f"{'point':<34}{'controller':<20}{'kept':>6}{'n':>7}{'median':>11}{'IQR':>11}{'p95':>11}"
        f"{'|err| p95':>11}{'|dev| med':>11}"
    )
    lines = ["static error ‖ε̂‖ - ‖ε_s‖ (H at the settled configuration) in µm, |dev| in mm", header]
    lines.append("-" * len(header))
    for row in table.itertuples():
        lines.append(
            f"{row.point:<34}{row.controller:<20}{row.kept_configs:>6}{row.n:>7}"
            f"{row.median * 1e6:>11.4g}{row.iqr * 1e6:>11.4g}{row.p95 * 1e6:>11.4g}"
            f"{row.abs_p95 * 1e6:>11.4g}{row.dev_median * 1e3:>11.3g}"
        )
    return "\n".join(lines)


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
    from harness.campaign.arms_campaign import ARMS_SHARD_CONFIGS
    from harness.campaign.arms_scenario import ArmsScenario
    from harness.campaign.executors import EXECUTORS
    from harness.campaign.loading import load_campaign_scenario
    from harness.campaign.runner import (
        DEFAULT_SHARD_EPISODES,
        MIN_SHARDS_PER_WORKER,
        default_shard_configs,
        default_workers,
        run_campaign,
    )
    from harness.campaign.scenario import Scenario
    from harness.campaign.two_arm_campaign import TWO_ARM_SHARD_CONFIGS
    from harness.campaign.two_arm_scenario import TwoArmScenario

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
        help=f"configurations per shard (default: about {DEFAULT_SHARD_EPISODES} episodes' worth, fewer "
        f"for a campaign too small to give every worker {MIN_SHARDS_PER_WORKER} shards; "
        f"{TWO_ARM_SHARD_CONFIGS} for a two-arm campaign, whose configurations have an episode per gain "
        "variant)",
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
        scenario = load_campaign_scenario(args.scenario)
        out_dir = args.out if args.out is not None else Path("results") / scenario.name
        start = time.perf_counter()
        if isinstance(scenario, TwoArmScenario):
            log(
                f"two-arm campaign {scenario.name}: {scenario.n_configs} configurations, "
                f"{len(scenario.variants())} gain variants -> {out_dir} ({executor} executor)"
            )
        elif isinstance(scenario, ArmsScenario):
            log(
                f"{scenario.n_arms}-arm campaign {scenario.name}: {scenario.n_configs} configurations, "
                f"{len(scenario.variants())} gain variants on {len(scenario.plants)} plants -> {out_dir} "
                f"({executor} executor)"
            )
        else:
            log(
                f"campaign {scenario.name}: {scenario.n_configs} configurations, "
                f"{len(scenario.forces.steps())} force steps, "
                f"{len(scenario.controllers)} controllers -> {out_dir} ({executor} executor)"
            )
        options: dict[str, Any] = dict(
            executor=executor,
            workers=args.workers,
            scheduler=args.scheduler,
            shard_configs=args.shard_configs
            or (
                TWO_ARM_SHARD_CONFIGS
                if isinstance(scenario, TwoArmScenario)
                else ARMS_SHARD_CONFIGS
                if isinstance(scenario, ArmsScenario)
                else default_shard_configs(scenario, args.workers)
            ),
            overwrite=args.overwrite,
            progress=_progress(start),
            log=log,
            scenario_file=Path(args.scenario),
        )
        if isinstance(scenario, Scenario) and scenario.sweep is not None:
            from harness.campaign.sweep import run_sweep

            log(f"sweep: {len(scenario.sweep.points)} points, each a campaign under {out_dir}/<point>/")
            table = run_sweep(scenario, out_dir, run_point=run_campaign, **options)
            print(sweep_summary_table(table))
            print(f"wall time {time.perf_counter() - start:.1f} s; results in {out_dir}")
            return 0
        summary = run_campaign(scenario, out_dir, **options)
    except CampaignInterruptedError as exc:
        print(f"run-campaign: {exc}", file=sys.stderr)
        return 130
    except HarnessError as exc:
        print(f"run-campaign: error: {exc}", file=sys.stderr)
        return 2
    from harness.campaign import store

    if summary.get("kind") == store.TWO_ARM_KIND:
        from harness.analysis.report_two_arms import summary_table as two_arm_table

        print(two_arm_table(summary))
    elif summary.get("kind") == store.ARMS_KIND:
        from harness.analysis.report_arms import summary_table as arms_table

        print(arms_table(summary))
    else:
        print(summary_table(summary))
    print(f"wall time {time.perf_counter() - start:.1f} s; results in {out_dir}")
    return 0


def run_campaign_entry() -> None:
    sys.exit(run_campaign_main())
