"""The replay of two-arm episodes: both arms and the object they hold, each episode with the
gains it ran (each arm's K_Px as the campaign stored it, compensations included).

The traces record the arms' joints, not the object's pose: a picture places the object where
arm 1's hand holds it (the weld's give, nanometres, is not drawn).
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pandas as pd

from harness.campaign.two_arm_shard import ArmLaws
from harness.render import scene_model
from harness.render.replay import CampaignSource, Replay, peak_sample
from harness.robot.two_arms import HOOK_SITE, TOOL_SITES, TwoArmScene, load_scene, quat_wxyz
from harness.scenario.two_arms import TwoArmScenario
from harness.simulation.lockstep import Status
from harness.simulation.two_arms import TwoArmResults, simulate_two_arm_episodes

_ERRORS = ("err_6d", "err_6d_apriori", "err_eq22")


def _laws(scenario: TwoArmScenario, scene: TwoArmScene, rows: pd.DataFrame) -> tuple[ArmLaws, ArmLaws]:
    """Each arm's laws over ``rows``: its K_Px per episode where the campaign stored one."""
    laws = []
    for arm in (1, 2):
        K = np.stack(rows[f"kp_matrix_{arm}"].to_numpy()).astype(float).reshape(-1, 6, 6)
        laws.append(
            ArmLaws(
                scenario.controller,
                scene.nv_arm,
                dict(scenario.controller_gains),
                rows[f"kp_{arm}"].to_numpy(dtype=float),
                None if np.isnan(K).any() else K,
            )
        )
    return laws[0], laws[1]


def _simulate(scenario: TwoArmScenario, scene: TwoArmScene, rows: pd.DataFrame, timeline) -> TwoArmResults:
    """Episodes of one gain group in one batch."""
    laws = _laws(scenario, scene, rows)
    everyone = np.arange(len(rows))
    q_1, q_2 = (np.stack(rows[f"q_star_{arm}"].to_numpy()).astype(float) for arm in (1, 2))
    poses = [scenario.configurations[int(c)].T_world_I for c in rows["config_id"]]
    return simulate_two_arm_episodes(
        scene,
        (laws[0].controller(everyone), laws[1].controller(everyone)),
        scene.qpos(q_1, q_2, poses),
        np.stack(rows["wrench"].to_numpy()).astype(float),
        timeline,
        settle_tol=scenario.criteria.settle_tol,
        max_joint_speed=scenario.criteria.max_joint_speed,
    )


def _poser(scene: TwoArmScene):
    """Sets a picture's data at both arms' joints, the object where arm 1's hand holds it."""
    n = 2 * scene.nv_arm
    T = scene.T_I_tcp[0]
    R_I_tcp, p_I_tcp = np.asarray(T.rotation), np.asarray(T.translation)

    def pose(data: mujoco.MjData, joints: np.ndarray) -> None:
        model = data.model
        data.qpos[:n] = joints
        mujoco.mj_kinematics(model, data)
        site = data.site(TOOL_SITES[0])
        R_tcp = site.xmat.reshape(3, 3)
        R_I = R_tcp @ R_I_tcp.T
        data.qpos[n : n + 3] = site.xpos - R_I @ p_I_tcp
        data.qpos[n + 3 : n + 7] = quat_wxyz(R_I)
        mujoco.mj_kinematics(model, data)

    return pose


def replay(source: CampaignSource, rows: pd.DataFrame) -> list[Replay]:
    """Replay two-arm episodes: one batch with per-episode K_Px, else one per gain pair."""
    scenario: TwoArmScenario = source.scenario
    scene = load_scene(scenario.scene)
    model = scene_model.two_arm_model(scenario.scene)
    timeline = source.timeline()
    full = not np.isnan(np.stack(rows["kp_matrix_1"].to_numpy()).astype(float)).any()
    groups = [rows.index] if full else [g.index for _, g in rows.groupby(["kp_1", "kp_2"], sort=False)]
    results: dict[int, tuple[TwoArmResults, int]] = {}
    for index in groups:
        group = rows.loc[index]
        batch = _simulate(scenario, scene, group, timeline)
        for k, episode_id in enumerate(group["episode_id"]):
            results[int(episode_id)] = (batch, k)
    pose = _poser(scene)
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    # Between the arms' first moving bodies.
    bases = data.xpos[model.jnt_bodyid[0]].copy(), data.xpos[model.jnt_bodyid[scene.nv_arm]].copy()
    base = 0.5 * (bases[0] + bases[1])
    out = []
    for row in rows.itertuples(index=False):
        batch, k = results[int(row.episode_id)]
        e = batch.episodes
        q_star = np.concatenate([np.asarray(row.q_star_1, float), np.asarray(row.q_star_2, float)])
        hook = _hook(pose, data, e.q_before[k])
        online, apriori = np.asarray(row.dev_pred_6d, float), np.asarray(row.dev_pred_6d_apriori, float)
        use_online = bool(np.isfinite(online).all())
        force_s = float(e.force_s[k])
        point = e.trace_dev[k] + hook
        out.append(
            Replay(
                episode_id=int(row.episode_id),
                config_id=int(row.config_id),
                title=f"{row.controller} {row.variant}",
                status=str(row.status),
                replayed_status=Status(int(e.status[k])).name,
                model=model,
                pose=pose,
                joints=e.trace_q[k],
                q_star=q_star,
                point=point,
                point_site=HOOK_SITE,
                force=np.asarray(row.wrench, float)[:3],
                times=timeline.sample_times,
                onset=timeline.force_on,
                static=timeline.force_off,
                dt=timeline.dt,
                force_s=force_s,
                settling_cut_s=max(0.0, force_s - scenario.timing.force) if math.isfinite(force_s) else 0.0,
                dev_stored=np.asarray(row.dev_sim, float),
                dev_replayed=e.dev_sim[k],
                dev_pred=online if use_online else apriori,
                pred_label="6-D online" if use_online else "6-D a priori",
                errors={name: float(getattr(row, name)) for name in _ERRORS if hasattr(row, name)},
                peak=peak_sample(point, timeline.force_on, timeline.force_off),
                base=base,
                across=bases[1] - bases[0],
            )
        )
    return out


def _hook(pose, data: mujoco.MjData, joints: np.ndarray) -> np.ndarray:
    """The hook at both arms' joints [m], (3,); NaN where they are not known."""
    if not np.isfinite(joints).all():
        return np.full(3, np.nan)
    pose(data, joints)
    return data.site(HOOK_SITE).xpos.copy()
