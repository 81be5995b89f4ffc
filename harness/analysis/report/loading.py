"""What a campaign's report reads from its directory: :func:`load_campaign` and the
:class:`Campaign` it returns, every missing file or key one :class:`ReportInputError` line."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pyarrow as pa

from harness.campaign import dataset_schemas, statistics, store
from harness.errors import HarnessError

_MANIFEST_FIELDS = (
    "scenario.name",
    "scenario.sampling.n_configs",
    "scenario.timing.dt",
    "scenario.timing.hold",
    "scenario.timing.force",
    "scenario.timing.release",
    "scenario.timing.record_rate_hz",
    "scenario.forces.magnitudes_n",
    "scenario.forces.axes",
    "scenario.criteria",
    "scenario.controllers",
    "scenario_digest",
    "seed",
    "versions",
    "complete",
    "wall_time_s",
)
PREDICTED_FLAGS = ("pred_joint_limit", "pred_stable")
_Block = tuple[np.ndarray, np.ndarray]
_STAT_FIELDS = tuple(
    f"{kind}.{stat}"
    for kind in ("online", "apriori", "deviation_norm")
    for stat in ("n", "p05", "q25", "median", "q75", "p95", "iqr")
)


class ReportInputError(HarnessError):
    """A campaign directory the report cannot use: missing or unreadable files, the file named."""


@dataclass(frozen=True)
class Campaign:
    """What the report reads from a campaign directory.

    Attributes:
        out_dir: the campaign directory.
        manifest: ``manifest.json``.
        summary: ``summary.json`` (statistics [m]).
        configs: ``configs.parquet``, one row per sampled configuration.
        static: one row per kept episode: ``controller``, ``axis``, ``force_n`` [N],
            ``deviation`` (‖ε_s‖ [m]), ``err_online``, ``err_apriori`` [m].
        profile: error profile pooled over the force signs: ``controller``, ``axis``, ``t``
            [s from the onset], ``n`` and quantiles [m].
        polytopes: ``polytopes.parquet`` for a campaign with a force box, else None.
        box_deviations: its box episodes that ended ``ok``: ``controller``, ``config_id``,
            ``axis`` (``vertex`` or ``interior``), ``dev_sim`` [m], else None.
        confusion: the a-priori flags against the simulated statuses, by flag
            (``pred_joint_limit``, ``pred_stable``), see
            :func:`harness.campaign.statistics.confusion`; empty for a campaign without the
            exact prediction.
        table1: ``table1.parquet`` for a campaign with explicit configurations, else None.
    """

    out_dir: Path
    manifest: dict[str, Any]
    summary: dict[str, Any]
    configs: pd.DataFrame
    static: pd.DataFrame
    profile: pd.DataFrame
    polytopes: pd.DataFrame | None = None
    box_deviations: pd.DataFrame | None = None
    confusion: dict[str, pd.DataFrame] = field(default_factory=dict)
    table1: pd.DataFrame | None = None

    @property
    def scenario(self) -> dict[str, Any]:
        """The resolved scenario of the manifest."""
        return self.manifest["scenario"]

    @property
    def controllers(self) -> list[str]:
        """The controllers run, in the scenario's order."""
        return list(self.scenario["controllers"])

    @property
    def robot_title(self) -> str:
        """The robot's name for the page's subtitle."""
        robot = self.manifest.get("robot") or {"model": "panda"}
        names = {"panda": "Franka Panda", "ur5": "UR5", "xarm7": "xArm7", "kinova": "Kinova Jaco 2"}
        return names.get(robot["model"], robot["model"] or "Robot")

    @property
    def axes(self) -> list[str]:
        """The force axes, in the scenario's order, then the box's ``vertex`` and ``interior``."""
        forces = self.scenario["forces"]
        box = []
        if "box_n" in forces:
            box = ["vertex"] + (["interior"] if forces.get("box_interior", 0) else [])
        return list(forces["axes"]) + box

    @property
    def forces_per_config(self) -> int:
        """Force episodes of a configuration and controller."""
        forces = self.scenario["forces"]
        box = 8 + int(forces.get("box_interior", 0)) if "box_n" in forces else 0
        return len(forces["magnitudes_n"]) * len(forces["axes"]) + box

    @property
    def first_entry(self) -> dict[str, Any]:
        """The summary entry of the first controller (empty when none)."""
        return next(iter(self.summary["controllers"].values()), {})


def _missing_field(doc: Any, dotted: str) -> bool:
    for key in dotted.split("."):
        if not isinstance(doc, dict) or key not in doc:
            return True
        doc = doc[key]
    return False


def _check_fields(doc: Any, path: Path, fields: tuple[str, ...], prefix: str = "") -> None:
    for dotted in fields:
        if _missing_field(doc, dotted):
            raise ReportInputError(f"{path}: missing key '{prefix}{dotted}'; is it a campaign's file?")


def _read_json(path: Path) -> dict[str, Any]:
    return store.read_json_object(
        path, ReportInputError, "a campaign file", f"; is {path.parent} a finished campaign?"
    )


def _read_table(path: Path, read: Callable[[], pd.DataFrame]) -> pd.DataFrame:
    if not path.exists():
        raise ReportInputError(f"{path}: no such file or directory; is {path.parent} a finished campaign?")
    try:
        return read()
    except (OSError, ValueError, KeyError, pa.ArrowException) as exc:
        raise ReportInputError(f"{path}: cannot be read as the campaign's Parquet data ({exc})") from None


def _guarded(path: Path, blocks: Iterator[_Block]) -> Iterator[_Block]:
    """The blocks of traces read from ``path``, a read failure raised as ReportInputError."""
    try:
        yield from blocks
    except (OSError, ValueError, KeyError, pa.ArrowException) as exc:
        raise ReportInputError(f"{path}: cannot be read as the campaign's traces ({exc})") from None


def load_campaign(out_dir: Path) -> Campaign:
    """Read what the report needs from a campaign directory.

    Raises:
        ReportInputError: the directory, or one of its files, is missing or unreadable.
        DatasetSchemaError: a dataset lacks a declared column or holds it with another type.
    """
    if not out_dir.is_dir():
        raise ReportInputError(f"{out_dir}: no such campaign directory")
    manifest = _read_json(out_dir / store.MANIFEST)
    _check_fields(manifest, out_dir / store.MANIFEST, _MANIFEST_FIELDS)
    summary = _read_json(out_dir / store.SUMMARY)
    _check_fields(summary, out_dir / store.SUMMARY, ("configs.sampled", "controllers"))
    for controller, entry in summary["controllers"].items():
        _check_fields(entry, out_dir / store.SUMMARY, ("kept_configs", "axes"), f"controllers.{controller}.")
        for axis, stats in entry["axes"].items():
            _check_fields(
                stats, out_dir / store.SUMMARY, _STAT_FIELDS, f"controllers.{controller}.axes.{axis}."
            )
    # Every column read below is declared: a file that lacks one is refused here, named.
    dataset_schemas.check(out_dir, dataset_schemas.single_arm(out_dir, manifest))
    configs = _read_table(out_dir / store.CONFIGS, lambda: pd.read_parquet(out_dir / store.CONFIGS))
    episodes = _read_table(out_dir / store.EPISODES, lambda: store.read_episodes(out_dir))
    kept = statistics.kept_episodes(episodes)
    errors = ["err_online", "err_apriori"] + [c for c in ("err_exact",) if c in episodes.columns]
    static = episodes.loc[kept, ["controller", "axis", "force_n", *errors]]
    static = static.assign(
        deviation=np.linalg.norm(store.column_matrix(episodes.loc[kept], "dev_sim"), axis=1)
    )
    # The paper's Fig. 2 pools both force signs: fold them into one before the quantiles.
    pooled = episodes.assign(force_n=episodes["force_n"].abs())
    traces = out_dir / store.TRACES
    if not traces.exists():
        raise ReportInputError(f"{traces}: no such directory; is {out_dir} a finished campaign?")
    blocks = store.trace_error_blocks(out_dir, statistics.profile_episode_ids(pooled))
    profile = statistics.error_profile(pooled, _guarded(traces, blocks)).drop(columns="sign")
    if "trajectory" in manifest["scenario"]:
        # The move before the hold is no part of the force step's profile.
        profile = profile[profile["t"] >= -manifest["scenario"]["timing"]["hold"] - 1e-9].reset_index(
            drop=True
        )
    polytopes = box_deviations = None
    if (out_dir / store.POLYTOPES).exists() or "box_n" in manifest["scenario"]["forces"]:
        path = out_dir / store.POLYTOPES
        polytopes = _read_table(path, lambda: pd.read_parquet(path))
        _check_fields(summary, out_dir / store.SUMMARY, ("polytopes.controllers", "polytopes.inside_tol"))
        box = episodes["axis"].isin(("vertex", "interior")) & (episodes["status"] == "ok")
        box_deviations = episodes.loc[box, ["controller", "config_id", "axis", "dev_sim"]].reset_index(
            drop=True
        )
    flags = [f for f in PREDICTED_FLAGS if {f, "pred_status"} <= set(episodes.columns)]
    confusion = {flag: statistics.confusion(episodes, flag) for flag in flags}
    table1 = None
    if (out_dir / store.TABLE1).exists():
        table1 = _read_table(out_dir / store.TABLE1, lambda: pd.read_parquet(out_dir / store.TABLE1))
    return Campaign(
        out_dir,
        manifest,
        summary,
        configs,
        static.reset_index(drop=True),
        profile,
        polytopes,
        box_deviations,
        confusion,
        table1,
    )
