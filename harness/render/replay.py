"""Episodes of a finished campaign replayed for their pictures: what a picture needs, by kind.

A campaign's episode is a pure function of its scenario and of its configuration: the replay
simulates it again, as its shard did, through the simulation's public functions
(:func:`~harness.simulation.episodes.simulate_episodes`,
:func:`~harness.simulation.two_arms.simulate_two_arm_episodes`), recording the configuration at
every step of the episode's fixed timeline. MuJoCo's batch results are bit-identical to one
simulation's, so the replayed static deviation equals the campaign's; each replay carries both
(:attr:`Replay.dev_stored`, :attr:`Replay.dev_replayed`), and what shows it says so.

**The scenario.** ``manifest.json`` records the resolved scenario, its digest and the file it was
read from (``scenario_file``). The replay takes the file given (``--scenario``), else the
recorded file, else the shipped ``scenarios/<name>.toml``, else any shipped scenario (a sweep's
points included) whose digest is the manifest's: a file whose digest differs is refused, so a
replay never runs another campaign's settings.

**Kinds.** How an episode is replayed depends on the campaign's kind: each experiment kind
carries its replay (:attr:`harness.kinds.base.ExperimentKind.replay`, a
:data:`harness.render.kinds.Replayer`), which its caller passes to
:func:`harness.render.kinds.replay_episodes`.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
import pandas as pd
import pyarrow.dataset as ds

from harness.campaign import store
from harness.campaign.shard import timeline_of
from harness.errors import HarnessError
from harness.simulation.lockstep import Timeline

SCENARIOS_DIR = Path(__file__).resolve().parent.parent.parent / "scenarios"


class RenderInputError(HarnessError):
    """A campaign, episode or scenario a picture cannot be made from; the message names it."""


@dataclass(frozen=True)
class Replay:
    """One episode replayed: its recorded configurations and what to draw with them.

    Samples are the steps of the episode's fixed timeline (see
    :mod:`harness.simulation.episodes`): the time it spent settling beyond ``timing.force`` is
    not among them; :attr:`settling_cut_s` says how long that was.

    Attributes:
        episode_id: the campaign's episode id.
        config_id: its configuration.
        title: what ran (the controller, or the two-arm variant).
        status: the campaign's status of the episode.
        replayed_status: the replay's.
        model: the picture's model (:mod:`harness.render.scene_model`).
        pose: sets a ``MjData`` of ``model`` at joints (nj,) and computes its kinematics.
        joints: the recorded joints at each sample [rad], (n_samples, nj); NaN after a failure.
        q_star: the commanded joints [rad], (nj,).
        point: the watched point at each sample, world frame [m], (n_samples, 3).
        point_site: its site in ``model`` (the tool point, or the hook of a carried object).
        force: the force at that point while it acts, world frame [N], (3,).
        times: each sample's time from the force onset [s], (n_samples,).
        onset: the sample of the force onset; ``static``: the sample of the static state (the
            end of the shortest force phase, where the tool was found still).
        dt: the sample period [s].
        force_s: how long the force acted [s] (NaN where the episode failed before).
        settling_cut_s: how much of it the samples leave out [s].
        dev_stored: the campaign's static deviation [m], (3,); ``dev_replayed``: the replay's.
        dev_pred: the prediction drawn [m], (3,), named by ``pred_label``.
        errors: the episode's errors to caption [m], by name.
        peak: the peak of the transient (:func:`peak_sample`), or
            None.
        base: where the arm(s) stand [m], (3,).
        highlight: geoms of ``model`` to show in red (the links of a self-collision).
        across: a horizontal direction the automatic camera sees side-on when the deviation
            is vertical (two arms: the line between their bases), or None.
        simulated: False where the episode has no simulation to show (self-colliding q*).
    """

    episode_id: int
    config_id: int
    title: str
    status: str
    replayed_status: str
    model: mujoco.MjModel
    pose: Callable[[mujoco.MjData, np.ndarray], None]
    joints: np.ndarray
    q_star: np.ndarray
    point: np.ndarray
    point_site: str
    force: np.ndarray
    times: np.ndarray
    onset: int
    static: int
    dt: float
    force_s: float
    settling_cut_s: float
    dev_stored: np.ndarray
    dev_replayed: np.ndarray
    dev_pred: np.ndarray
    pred_label: str
    errors: dict[str, float]
    peak: int | None
    base: np.ndarray
    highlight: tuple[int, ...] = ()
    simulated: bool = True
    across: np.ndarray | None = None

    @property
    def last(self) -> int:
        """The last sample with a recorded state (a failed episode's trace ends early)."""
        finite = np.flatnonzero(np.isfinite(self.joints).all(axis=1))
        return int(finite[-1]) if len(finite) else 0

    @property
    def replay_mismatch_m(self) -> float:
        """|replayed − stored| static deviation [m]: 0 for a faithful replay, NaN where there
        is none to compare (both NaN counts as agreeing)."""
        if np.isnan(self.dev_stored).all() and np.isnan(self.dev_replayed).all():
            return 0.0
        return float(np.linalg.norm(self.dev_replayed - self.dev_stored))

    def instants(self) -> dict[str, int]:
        """The samples a strip shows: before the force, peak transient, static, after release;
        a failed episode's last two are its last recorded state."""
        if not self.simulated:
            return {"commanded": 0}
        last = self.last
        out = {"before force": max(0, self.onset - 1)}
        if self.peak is not None and self.peak <= last:
            out["peak transient"] = self.peak
        if self.static <= last:
            out["static"] = self.static
            out["after release"] = last
        else:
            out["last state"] = last
        return out


@dataclass(frozen=True)
class CampaignSource:
    """A finished campaign and the scenario it ran (checked by digest).

    Attributes:
        out_dir: the campaign directory.
        manifest: its ``manifest.json``.
        scenario: the scenario it ran.
        scenario_path: the file the scenario was read from.
    """

    out_dir: Path
    manifest: dict[str, Any]
    scenario: Any
    scenario_path: Path

    def timeline(self) -> Timeline:
        """The episodes' timeline, recording every step."""
        return dataclasses.replace(timeline_of(self.scenario), record_every=1)


def _scenario_candidates(name: str) -> list[Path]:
    first = SCENARIOS_DIR / f"{name}.toml"
    others = sorted(p for p in SCENARIOS_DIR.glob("*.toml") if p != first)
    return ([first] if first.exists() else []) + others


# The scenarios of a file that may be campaign ``name``'s (None: any): the kind's
# :meth:`harness.render.kinds.Replayer.scenarios`.
Scenarios = Callable[[Path, "str | None"], list[Any]]


def _matching(path: Path, name: str, digest: str, scenarios: Scenarios) -> Any | None:
    """The scenario of ``path`` (or one of its sweep's points) whose digest is ``digest``."""
    try:
        candidates = scenarios(path, name)
    except HarnessError:
        return None
    return next((c for c in candidates if c.digest() == digest), None)


def open_campaign(
    out_dir: Path, scenario_path: Path | None = None, *, scenarios: Scenarios
) -> CampaignSource:
    """A finished campaign and its scenario, read by its kind's ``scenarios``
    (:meth:`harness.render.kinds.Replayer.scenarios`).

    Raises:
        RenderInputError: no campaign there, or no scenario file with the manifest's digest
            (the given one differs, or none of the shipped ones matches).
    """
    manifest = store.read_json_object(
        out_dir / store.MANIFEST, RenderInputError, "a campaign's manifest", f"; is {out_dir} a campaign?"
    )
    try:
        digest, name = str(manifest["scenario_digest"]), str(manifest["scenario"]["name"])
    except (KeyError, TypeError):
        raise RenderInputError(
            f"{out_dir / store.MANIFEST}: no scenario digest; is it a campaign's?"
        ) from None
    if scenario_path is not None:
        given = scenarios(scenario_path, None)
        scenario = next((c for c in given if c.digest() == digest), None)
        if scenario is None:
            theirs = ", ".join(c.digest()[:12] for c in given) or "none"
            raise RenderInputError(
                f"--scenario: {scenario_path} is not the scenario {out_dir} ran (digest "
                f"{theirs}, the campaign's {digest[:12]})"
            )
        return CampaignSource(out_dir, manifest, scenario, scenario_path)
    recorded = manifest.get("scenario_file")
    candidates = _scenario_candidates(name)
    if isinstance(recorded, str) and Path(recorded).is_file():
        candidates.insert(0, Path(recorded))
    for path in candidates:
        found = _matching(path, name, digest, scenarios)
        if found is not None:
            return CampaignSource(out_dir, manifest, found, path)
    where = f"its file {recorded} is gone or was changed since" if recorded else "the manifest names no file"
    raise RenderInputError(
        f"no scenario file found for {out_dir} ('{name}', digest {digest[:12]}): {where}, and no shipped "
        "scenario matches; pass --scenario FILE, the scenario it ran"
    )


def read_episodes(out_dir: Path, episode_ids: list[int]) -> pd.DataFrame:
    """The campaign's rows of these episodes, in the order asked.

    Raises:
        RenderInputError: the episodes cannot be read, or an id is not in the campaign.
    """
    path = out_dir / store.EPISODES
    try:
        table = ds.dataset(path, format="parquet").to_table(
            filter=ds.field("episode_id").isin(list(episode_ids))
        )
    except (OSError, ValueError) as exc:
        raise RenderInputError(f"{path}: cannot be read as the campaign's episodes ({exc})") from None
    rows = table.to_pandas().set_index("episode_id", drop=False)
    missing = [i for i in episode_ids if i not in rows.index]
    if missing:
        raise RenderInputError(f"{path}: no episode {missing[0]} in this campaign")
    return rows.loc[list(episode_ids)].reset_index(drop=True)


OVERSHOOT = 0.01  # an overshoot by more than this share of the static deviation is the peak


def peak_sample(point: np.ndarray, onset: int, static: int) -> int | None:
    """The peak of the transient while the shortest force phase lasts: the sample of the
    largest deviation when it overshoots the static one by more than :data:`OVERSHOOT`, else
    the sample where the point moves fastest (the middle of a response that never
    overshoots); None when nothing was recorded then.

    Args:
        point: the watched point at each sample [m], (n_samples, 3).
        onset, static: the samples of the force onset and of the static state.
    """
    during = point[onset : static + 1]
    deviation = np.linalg.norm(during - point[onset], axis=1)
    if not np.isfinite(deviation).any():
        return None
    largest = int(np.nanargmax(deviation))
    end = deviation[np.flatnonzero(np.isfinite(deviation))[-1]]
    if deviation[largest] > (1 + OVERSHOOT) * end or len(during) < 3:
        return onset + largest
    speed = np.linalg.norm(np.diff(during, axis=0), axis=1)
    if not np.isfinite(speed).any():
        return onset + largest
    return onset + int(np.nanargmax(speed)) + 1
