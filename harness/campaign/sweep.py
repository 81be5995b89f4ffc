"""Sensitivity sweeps: one scenario run once per value of plant keys, each run a campaign.

A scenario's ``[sweep]`` table maps dotted plant keys to lists of values, swept one at a time
from the scenario's own ``[plant]``:

    [sweep]
    "plant.friction_scale" = [0.25, 0.5, 1, 2]
    "plant.control_delay_steps" = [1, 2, 4]

gives seven points, each the scenario with that one key changed. Several keys joined by commas
move together, each value a list of one value per key:

    "plant.friction,plant.friction_scale" = [["gaz2019", 1.0], ["gaz2019", 2.0]]

Each point is a campaign of its own under ``<out>/<point>/`` (manifest, shards, summary:
resumable and Dask-able as any campaign); ``<out>/sweep.json`` records the sweep (its
scenario's digest, the points) and ``<out>/sweep.parquet`` the static errors of every point
and controller (see ``results/README.md``). Every value is checked when the scenario is read,
with the message naming the sweep key (:mod:`harness.scenario.sweep`).
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pyarrow as pa

from harness.campaign import statistics, store
from harness.campaign.runner import plan_campaign, prepare_output, shard_tasks
from harness.errors import OutputError
from harness.scenario.model import Scenario
from harness.scenario.sweep import SweepPoint

SWEEP_MANIFEST = "sweep.json"
SWEEP_TABLE = "sweep.parquet"


def point_scenario(scenario: Scenario, point: SweepPoint) -> Scenario:
    """The campaign of one sweep point: the scenario with the point's plant, without the sweep."""
    return dataclasses.replace(scenario, plant=point.plant, sweep=None)


def run_sweep(
    scenario: Scenario,
    out_dir: Path,
    *,
    overwrite: bool = False,
    log: Callable[[str], None] = lambda message: None,
    run_point: Callable[..., dict[str, Any]],
    **campaign_options: Any,
) -> pd.DataFrame:
    """Run every point of a sweep not finished yet, then write ``sweep.parquet``.

    Args:
        scenario: the scenario, with its sweep.
        out_dir: the sweep's directory; point ``p`` runs in ``out_dir / p``.
        overwrite: start every point afresh.
        log: called with a line per notable event.
        run_point: runs one campaign (:func:`harness.campaign.runner.run_campaign`).
        campaign_options: passed to ``run_point`` (executor, workers, progress...).

    Returns:
        The sweep table (as written).

    Raises:
        OutputError: ``out_dir`` holds another sweep or campaign.
        CampaignInterruptedError: on Ctrl-C; finished points and shards are kept.
    """
    sweep = scenario.sweep
    assert sweep is not None
    prepare_output(out_dir)
    manifest_path = out_dir / SWEEP_MANIFEST
    if (out_dir / store.MANIFEST).exists() and not overwrite:
        raise OutputError(
            f"{out_dir} holds a campaign, not a sweep: choose another --out, or pass --overwrite"
        )
    if manifest_path.exists() and not overwrite:
        try:
            old = store.read_json(manifest_path)
            digest = old["scenario_digest"]
        except (OSError, ValueError, KeyError, TypeError) as exc:
            raise OutputError(
                f"{manifest_path} is unreadable ({exc.__class__.__name__}); pass --overwrite to start afresh"
            ) from None
        if digest != scenario.digest():
            raise OutputError(
                f"{out_dir} holds another sweep (scenario digest {digest[:12]}), not '{scenario.name}' "
                f"({scenario.digest()[:12]}): choose another --out, or pass --overwrite to start afresh"
            )
    if overwrite:
        store.remove_campaign(out_dir)
    manifest: dict[str, Any] = {
        "scenario": scenario.resolved(),
        "scenario_digest": scenario.digest(),
        "points": [
            {
                "name": p.name,
                "entry": p.entry,
                "keys": list(p.keys),
                "values": list(p.values),
                "label": p.label,
                "scenario_digest": point_scenario(scenario, p).digest(),
            }
            for p in sweep.points
        ],
        "started": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "complete": False,
    }
    store.write_json(manifest, manifest_path)
    start = time.perf_counter()
    for i, point in enumerate(sweep.points):
        point_dir = out_dir / point.name
        log(f"sweep point {i + 1}/{len(sweep.points)}: {point.name}")
        if not overwrite and _finished(point_scenario(scenario, point), point_dir):
            log(f"  {point.name} already finished in {point_dir}")
            continue
        run_point(
            point_scenario(scenario, point), point_dir, overwrite=overwrite, log=log, **campaign_options
        )
    table = sweep_table(out_dir, manifest)
    store.write_parquet(pa.Table.from_pandas(table, preserve_index=False), out_dir / SWEEP_TABLE)
    manifest["complete"] = True
    manifest["wall_time_s"] = time.perf_counter() - start
    store.write_json(manifest, manifest_path)
    return table


def _finished(scenario: Scenario, point_dir: Path) -> bool:
    """Whether a point's campaign is complete under its scenario's digest and every shard of it
    is whole, as a campaign run again checks them; a damaged shard makes the point run again,
    which recomputes that shard only."""
    try:
        manifest = store.read_json(point_dir / store.MANIFEST)
        shard_configs = int(manifest["shard_configs"])
    except (OSError, ValueError, KeyError, TypeError):
        return False
    if not manifest.get("complete") or manifest.get("scenario_digest") != scenario.digest():
        return False
    tasks = shard_tasks(scenario, plan_campaign(scenario, shard_configs))
    return all(store.shard_damage(point_dir, t.name, t.expected_rows, t.episode_ids) is None for t in tasks)


def sweep_table(out_dir: Path, manifest: dict[str, Any]) -> pd.DataFrame:
    """One row per point and controller: the point, its kept configurations, and the static
    online error ‖ε̂‖ − ‖ε_s‖ over its kept episodes (all axes pooled) [m]: ``n``,
    quantiles, ``iqr``, ``abs_p95`` (95th percentile of |err|), ``dev_median`` (median ‖ε_s‖)."""
    rows = []
    for order, point in enumerate(manifest["points"]):
        point_dir = out_dir / point["name"]
        try:
            episodes = store.read_episodes(point_dir)
        except (OSError, ValueError, pa.ArrowException) as exc:
            raise OutputError(
                f"{point_dir}: its episodes cannot be read ({exc.__class__.__name__}): run the sweep "
                "again, which recomputes the damaged shards"
            ) from None
        kept = statistics.kept_episodes(episodes)
        for controller, group in episodes.groupby("controller", sort=False):
            rows_kept = group[kept[group.index]]
            err = rows_kept["err_online"].to_numpy()
            stats = statistics.describe(err)
            dev = (
                np.linalg.norm(store.column_matrix(rows_kept, "dev_sim"), axis=1)
                if len(rows_kept)
                else np.zeros(0)
            )
            configs = group.groupby("config_id")["status"].agg(lambda s: (s == "ok").all())
            rows.append(
                {
                    "order": order,
                    "point": point["name"],
                    "entry": point["entry"],
                    "label": point["label"],
                    "controller": controller,
                    "kept_configs": int(configs.sum()),
                    **{k: stats[k] for k in ("n", *statistics.QUANTILES, "iqr")},
                    "abs_p95": float(np.percentile(np.abs(err), 95)) if len(err) else np.nan,
                    "dev_median": float(np.median(dev)) if len(dev) else np.nan,
                }
            )
    return pd.DataFrame(rows)
