"""The replay of one-arm episodes: each controller's episodes in one lockstep batch, as their
shard ran them (the scenario's model, plant, noise seeds, move and criteria)."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pandas as pd

from harness.campaign.shard import noise_seeds, start_configurations
from harness.render import scene_model
from harness.render.replay import CampaignSource, Replay, peak_sample
from harness.robot.collision import SelfCollisionChecker
from harness.robot.model import TCP_SITE, load_robot
from harness.simulation.episodes import simulate_episodes
from harness.simulation.lockstep import EpisodeResults, Status

_ERRORS = ("err_online", "err_apriori", "err_exact")


def _simulate(source: CampaignSource, rows: pd.DataFrame) -> EpisodeResults:
    """The episodes of one controller, simulated again, recording every step."""
    scenario = source.scenario
    spec = next(s for s in scenario.controllers if s.name == rows["controller"].iloc[0])
    q_star = np.stack(rows["q_star"].to_numpy()).astype(float)
    return simulate_episodes(
        load_robot(scenario.robot).mujoco_model(scenario.timing.dt, stops=scenario.plant.stops),
        spec.build(),
        q_star,
        np.stack(rows["force"].to_numpy()).astype(float),
        source.timeline(),
        settle_tol=scenario.criteria.settle_tol,
        settle_tol_rad=scenario.criteria.settle_tol_rad,
        max_joint_speed=scenario.criteria.max_joint_speed,
        stops=scenario.plant.stops,
        plant=scenario.plant,
        noise_seeds=noise_seeds(scenario, rows["episode_id"].to_numpy()),
        start=start_configurations(scenario, len(rows)),
    )


def _pose(data: mujoco.MjData, joints: np.ndarray) -> None:
    data.qpos[:] = joints
    mujoco.mj_kinematics(data.model, data)


def replay(source: CampaignSource, rows: pd.DataFrame) -> list[Replay]:
    """Replay one-arm episodes: the self-colliding ones shown at q* (never simulated for the
    statistics), the others re-simulated, one batch per controller."""
    scenario = source.scenario
    model = scene_model.arm_model(scenario.robot)
    timeline = source.timeline()
    results: dict[int, tuple[EpisodeResults, int]] = {}
    simulated = rows[rows["status"] != Status.self_collision.name]
    for _, group in simulated.groupby("controller", sort=False):
        batch = _simulate(source, group)
        for k, episode_id in enumerate(group["episode_id"]):
            results[int(episode_id)] = (batch, k)
    data = mujoco.MjData(model)
    _pose(data, model.qpos0)
    base = data.xpos[1].copy()
    checker = None
    out = []
    for row in rows.itertuples(index=False):
        q_star = np.asarray(row.q_star, dtype=float)
        force = np.asarray(row.force, dtype=float)
        dev_stored = np.asarray(row.dev_sim, dtype=float)
        online, apriori = np.asarray(row.dev_pred_online, float), np.asarray(row.dev_pred_apriori, float)
        use_online = bool(np.isfinite(online).all())
        errors = {name: float(getattr(row, name)) for name in _ERRORS if hasattr(row, name)}
        common = dict(
            episode_id=int(row.episode_id),
            config_id=int(row.config_id),
            title=str(row.controller),
            status=str(row.status),
            model=model,
            pose=_pose,
            q_star=q_star,
            point_site=TCP_SITE,
            force=force,
            onset=timeline.force_on,
            static=timeline.force_off,
            dt=timeline.dt,
            dev_stored=dev_stored,
            dev_pred=online if use_online else apriori,
            pred_label="H(q_final) f" if use_online else "H(q*) f",
            errors=errors,
            base=base,
        )
        if row.episode_id not in results:
            # Self-colliding: its commanded configuration, the touching links in red.
            checker = checker or SelfCollisionChecker(load_robot(scenario.robot))
            links = {link for pair in checker.colliding_pairs(q_star) for link in pair}
            _pose(data, q_star)
            out.append(
                Replay(
                    **common,
                    replayed_status=Status.self_collision.name,
                    joints=q_star[None],
                    point=data.site(TCP_SITE).xpos.copy()[None],
                    times=np.zeros(1),
                    force_s=math.nan,
                    settling_cut_s=0.0,
                    dev_replayed=np.full(3, np.nan),
                    peak=None,
                    highlight=tuple(
                        i for i in range(model.ngeom) if model.geom(i).name.split("/")[0] in links
                    ),
                    simulated=False,
                ),
            )
            continue
        batch, k = results[int(row.episode_id)]
        force_s = float(batch.force_s[k])
        point = batch.trace_dev[k] + _tool(model, data, batch.q_before[k])
        out.append(
            Replay(
                **common,
                replayed_status=Status(int(batch.status[k])).name,
                joints=batch.trace_q[k],
                point=point,
                times=timeline.sample_times,
                force_s=force_s,
                settling_cut_s=max(0.0, force_s - scenario.timing.force) if math.isfinite(force_s) else 0.0,
                dev_replayed=batch.dev_sim[k],
                peak=peak_sample(point, timeline.force_on, timeline.force_off),
            )
        )
    return out


def _tool(model: mujoco.MjModel, data: mujoco.MjData, q: np.ndarray) -> np.ndarray:
    """The tool point at joints q [m], (3,); NaN where q is not known."""
    if not np.isfinite(q).all():
        return np.full(3, np.nan)
    _pose(data, q)
    return data.site(TCP_SITE).xpos.copy()
