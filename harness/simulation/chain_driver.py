"""N arms carrying one load in lockstep, each arm its own controller: the driver of every scene.

The episodes are those of the lockstep loop (:func:`~harness.simulation.episodes.run_lockstep`):
hold, a load step, release, each episode on its own clock. :class:`ChainDriver` drives a
:class:`~harness.robot.scene.Scene` of any number of arms:

- each arm runs its own controller, which knows only its own arm: its kinematics are read from
  its own block of the model (:class:`~harness.robot.kinematics.KinematicsReader` with its dof
  range), whose mass matrix, bias and gravity are the arm's alone; the constraint forces of the
  welds, the other arms and the object are in none of them;
- the load: with an object, a wrench at the hook in world axes (a weight m·g downward, say),
  applied to the object's body as the force and the torque it makes about the body's centre of
  mass (MuJoCo's ``xfrc_applied``, re-evaluated every step as the object turns); a single arm
  without an object takes a force at its tool point, as the joint torques Jᵀ f;
- the watched point is the load point (the hook, or the tool point): its displacement is the
  deviation, its stillness ends the load step; ``rot_sim`` is the load frame's rotation (the
  object's, or the tool's);
- the plant: a single arm's imperfections are :class:`~harness.simulation.plant_loop.PlantLoop`'s
  (all of them); arms holding an object have each their own plant
  (:class:`~harness.simulation.chain_plant.ChainPlant`: friction, torque errors, delay, and the
  scene's substeps);
- a move before the hold (``start`` and ``timeline.move_steps``): each arm tracks its own
  minimum-jerk reference to its q* (:class:`~harness.simulation.trajectory.JointMove`); in a
  closed chain the start must hold the object too, and the welds carry the internal forces the
  arms' independent references make on the way.

With an object, the object has its weight from the start: during the hold it sags onto the
arms, which come to rest under it; the deviation, measured from the state just before the load
step, is the load's alone. An episode whose load point still moved by more than ``settle_tol``
over the settle window before the step is ``not_settled``.

It records, at the onset and at the static state, each arm's tool point and, with an object,
each arm's commanded joint torques and the weld's force on its joints (to estimate each arm's
share of the load: from the torques as on a real robot, or from the weld itself, which holds
under friction too) and the welds' residuals: the position and the rotation by which each arm's
tool frame is off its end of the object.

One arm without an object gives, bit for bit, what :func:`~harness.simulation.episodes.simulate_episodes`
gives; two arms holding an object what :func:`~harness.simulation.two_arms.simulate_two_arm_episodes`
gives (tests check both).
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Sequence
from typing import TYPE_CHECKING

import mujoco
import mujoco.batch
import numpy as np

from harness.robot.kinematics import BatchKinematics, KinematicsReader, rotation_log
from harness.robot.model import TCP_SITE
from harness.robot.rigid_body import RigidBodyModel
from harness.robot.scene import OBJECT, Scene, end_site
from harness.scenario.plant import Plant
from harness.simulation.chain_plant import ChainPlant, chain_plant_model
from harness.simulation.chain_results import ChainResults
from harness.simulation.lockstep import Status, Timeline, run_lockstep, step_batch
from harness.simulation.plant import plant_model
from harness.simulation.plant_loop import PlantLoop
from harness.simulation.trajectory import JointMove

if TYPE_CHECKING:
    from controllers import Controller


class ChainDriver:
    """The lockstep driver of :func:`simulate_chain_episodes` (see the module's docstring).

    Args:
        scene: the arms and the object.
        model: the scene's MuJoCo model, as the controllers know it.
        sim_model: the simulated one (``model`` itself for the ideal plant).
        batch: the batch of ``sim_model``, reset.
        controllers: each arm's control law.
        qpos: every episode's initial ``qpos`` at q* (every arm at its q*, the object where
            the tools hold it), (n, nq).
        timeline: the episode timeline (for a move).
        plants: each arm's plant; None for the ideal plant.
        noise_seeds: one seed sequence per episode, for a noisy plant.
        start: where the episodes start at rest, ``qpos`` (n, nq), moving to q*; None: at q*.
    """

    def __init__(
        self,
        scene: Scene,
        model: mujoco.MjModel,
        sim_model: mujoco.MjModel,
        batch: mujoco.batch.Batch,
        controllers: Sequence[Controller],
        qpos: np.ndarray,
        timeline: Timeline,
        plants: tuple[Plant, ...] | None = None,
        noise_seeds: Sequence[np.random.SeedSequence] | None = None,
        start: np.ndarray | None = None,
    ) -> None:
        n = len(qpos)
        r = scene.n_arms
        if len(controllers) != r:
            raise ValueError(f"{len(controllers)} controllers for {r} arms")
        if len({id(c) for c in controllers}) != r:
            raise ValueError("each arm needs its own controller object: a law holds one arm's targets")
        self._scene = scene
        self._batch = batch
        self._controllers = tuple(controllers)
        self._dt, self._move_steps = timeline.dt, timeline.move_steps
        self._qpos, self._qvel = batch.bind("qpos"), batch.bind("qvel")
        self._qfrc_applied = batch.bind("qfrc_applied")
        self._site_xpos = batch.bind("site_xpos")
        self._site_xmat = batch.bind("site_xmat")
        self._object = scene.has_object
        # A single arm's plant is PlantLoop's; arms holding an object have ChainPlant.
        self._loop: PlantLoop | None = None
        self._chain_plant: ChainPlant | None = None
        if plants is not None and not self._object:
            controller = self._controllers[0]
            step_needs = controller.step_needs if controller.step_needs is not None else controller.needs
            self._loop = PlantLoop(
                plants[0], model, sim_model, batch, n, timeline.dt, noise_seeds, step_needs
            )
        elif plants is not None:
            self._chain_plant = ChainPlant(plants, scene, sim_model, batch, n, noise_seeds)
        if self._object:
            self._q = tuple(self._qpos[:, d.start : d.stop] for d in scene.dofs)
            self._v = tuple(self._qvel[:, d.start : d.stop] for d in scene.dofs)
            self._readers = tuple(
                KinematicsReader(sim_model, batch, site, c.needs, dofs=dofs)
                for site, c, dofs in zip(scene.tool_sites, self._controllers, scene.dofs, strict=True)
            )
            self._xfrc_applied = batch.bind("xfrc_applied")
            self._xipos = batch.bind("xipos")
            self._body = sim_model.body(OBJECT).id
            self._ends = np.array([sim_model.site(end_site(i)).id for i in range(r)])
            self._wrench = np.zeros((n, 6))
            self._qfrc_constraint = batch.bind("qfrc_constraint")
        else:
            self._q, self._v = (self._qpos,), (self._qvel,)
            # A controller that computes from its own model needs only the plant's tool pose
            # and Jacobian (for the force and the measurements), not its dynamics.
            needs = self._controllers[0].needs
            if self._loop is not None and not self._loop.reads_plant_dynamics:
                needs = frozenset()
            self._readers = (KinematicsReader(sim_model, batch, TCP_SITE, needs),)
        self._tools = np.array([sim_model.site(s).id for s in scene.tool_sites])
        self._load = sim_model.site(scene.load_site).id
        q_star = qpos[:, : scene.nv_arms]
        self._qpos[:] = qpos if start is None else start
        self._qvel[:] = 0.0
        batch.forward(stage=mujoco.mjtStage.mjSTAGE_VEL)
        self._kin = tuple(reader.update() for reader in self._readers)
        self._moves: tuple[JointMove, ...] = ()
        self._reset(model, q_star, plants, start, timeline)
        self._step = 0
        self._views: tuple[BatchKinematics, ...] = self._kin
        self._q_ctrl, self._v_ctrl = self._q, self._v
        self._measure(None)
        self._applied: tuple[np.ndarray, ...] = ()
        if not self._object:
            self._force_torque = np.zeros((n, scene.nv_arms))
            self._applied = (self._force_torque,)
        self.point = self._site_xpos[:, self._load].copy() if self._object else self._kin[0].p_world_tcp
        self.q_record = self._qpos[:, : scene.nv_arms] if self._object else self._qpos
        self.R_before = self._load_rotation().copy()
        self.R_final = np.full((n, 3, 3), np.nan)
        self.p_tcp_before = np.full((n, r, 3), np.nan)
        self.p_tcp_final = np.full((n, r, 3), np.nan)
        self.tau_before = tuple(np.full((n, arm.nv), np.nan) for arm in scene.arms)
        self.tau_final = tuple(np.full((n, arm.nv), np.nan) for arm in scene.arms)
        self.weld_torque_before = tuple(np.full((n, arm.nv), np.nan) for arm in scene.arms)
        self.weld_torque_final = tuple(np.full((n, arm.nv), np.nan) for arm in scene.arms)
        n_welds = r if self._object else 0
        self.weld_before = np.full((n, n_welds), np.nan)
        self.weld_final = np.full((n, n_welds), np.nan)
        self.weld_rotation_final = np.full((n, n_welds), np.nan)

    def _reset(
        self,
        model: mujoco.MjModel,
        q_star: np.ndarray,
        plants: tuple[Plant, ...] | None,
        start: np.ndarray | None,
        timeline: Timeline,
    ) -> None:
        """Start each arm's controller at its q*; with a move or a single arm's plant, from its
        own model's kinematics at q* (whatever it measures), then tracking its move."""
        scene = self._scene
        if start is None and (plants is None or self._object):
            for controller, kin, q in zip(self._controllers, self._kin, scene.split(q_star), strict=True):
                controller.reset(q if not self._object else np.ascontiguousarray(q), kin)
            return
        n = len(q_star)
        moves = []
        for i, (controller, q) in enumerate(zip(self._controllers, scene.split(q_star), strict=True)):
            nv = len(scene.dofs[i])
            arm_model = model if not self._object else scene.arms[i].mujoco_model(model.opt.timestep)
            armature = (
                plants[i].predictor_armature(nv)
                if plants is not None and not self._object
                else arm_model.dof_armature
            )
            own_model = RigidBodyModel.from_mujoco(arm_model, TCP_SITE, armature=armature)
            at_target = BatchKinematics.zeros(n, nv)
            own_model.evaluate(q, np.zeros_like(q), at_target, np.arange(n))
            controller.reset(q, at_target)
            if start is not None:
                q_start = start[:, scene.dofs[i].start : scene.dofs[i].stop]
                move = JointMove.between(q_start, q, timeline.move_steps * timeline.dt, own_model)
                controller.track(move.reference)
                moves.append(move)
        self._moves = tuple(moves)

    @property
    def failed(self) -> np.ndarray:
        failed = self._controllers[0].failed
        for controller in self._controllers[1:]:
            failed = failed | controller.failed
        return failed

    def _load_rotation(self) -> np.ndarray:
        """The load frame's orientation (the object's, or the tool's), (n, 3, 3)."""
        if self._object:
            return self._site_xmat[:, self._load].reshape(-1, 3, 3)
        return self._kin[0].R_world_tcp

    def _measure(self, ids: np.ndarray | None) -> None:
        """What each controller reads at this step: the plant's state, or a single arm's loop's
        view of it (noisy, filtered, delayed, or its own model's dynamics)."""
        if self._loop is not None:
            q_now, v_now = np.ascontiguousarray(self._q[0]), np.ascontiguousarray(self._v[0])
            view, q, v = self._loop.measure(self._step, self._kin[0], q_now, v_now, ids)
            self._views, self._q_ctrl, self._v_ctrl = (view,), (q,), (v,)
        else:
            self._views = self._kin

    def apply(self, ids: np.ndarray | None, active: np.ndarray, force_active: np.ndarray) -> None:
        for move in self._moves:
            if self._step <= self._move_steps:
                move.update(self._step * self._dt, active)
        if self._object:
            self._apply_chain(ids, active, force_active)
            return
        tau = self._controllers[0].torque(self._views[0], self._q_ctrl[0], self._v_ctrl[0], ids)
        # The external force at the tool point, as joint torques: Jᵀ f.
        force_torque = self._force_torque
        np.matmul(force_active[:, None, :], self._kin[0].J_world_tcp[:, :3, :], out=force_torque[:, None, :])
        if self._loop is not None:
            applied = self._loop.actuate(self._step, tau, ids)
            applied += force_torque
            self._applied = (applied,)
        elif ids is None:
            self._qfrc_applied[:] = tau + force_torque
        else:
            self._qfrc_applied[active] = tau[active] + force_torque[active]

    def _apply_chain(self, ids: np.ndarray | None, active: np.ndarray, force_active: np.ndarray) -> None:
        rows = slice(None) if ids is None else active
        for i, (controller, kin, q, v, dofs) in enumerate(
            zip(self._controllers, self._views, self._q_ctrl, self._v_ctrl, self._scene.dofs, strict=True)
        ):
            tau = controller.torque(kin, q, v, ids)
            if self._chain_plant is not None:
                self._chain_plant.actuate(i, self._step, tau, ids)
            else:
                self._qfrc_applied[rows, dofs.start : dofs.stop] = tau[rows]
        # The load at the hook, moved to the object's centre of mass: the same force, and its
        # moment (p_hook − p_com) × f added to the torque.
        wrench = self._wrench
        wrench[:] = force_active
        a = self.point - self._xipos[:, self._body]
        f = force_active
        wrench[:, 3] += a[:, 1] * f[:, 2] - a[:, 2] * f[:, 1]
        wrench[:, 4] += a[:, 2] * f[:, 0] - a[:, 0] * f[:, 2]
        wrench[:, 5] += a[:, 0] * f[:, 1] - a[:, 1] * f[:, 0]
        self._xfrc_applied[rows, self._body] = wrench[rows]

    def advance(self, ids: np.ndarray | None) -> np.ndarray:
        if self._loop is None and self._chain_plant is None:
            return step_batch(self._batch, ids)
        failed = np.zeros(len(self._qpos), dtype=bool)
        if self._loop is not None:
            failed[self._loop.advance(self._batch, self._applied[0], ids)] = True
        else:
            assert self._chain_plant is not None
            failed[self._chain_plant.advance(self._batch, ids)] = True
        return failed

    def update(self, ids: np.ndarray | None) -> None:
        self._kin = tuple(reader.update(ids) for reader in self._readers)
        self._step += 1
        if self._object:
            self.point[:] = self._site_xpos[:, self._load]
            self._views = self._kin
        elif self._loop is not None:
            self._measure(ids)

    def on_onset(self, rows: np.ndarray) -> None:
        self.R_before[rows] = self._load_rotation()[rows]
        self.p_tcp_before[rows] = self._site_xpos[rows][:, self._tools]
        if self._object:
            for arm, tau in enumerate(self._torques(rows)):
                self.tau_before[arm][rows] = tau
                d = self._scene.dofs[arm]
                self.weld_torque_before[arm][rows] = self._qfrc_constraint[rows, d.start : d.stop]
            self.weld_before[rows] = self._weld_residuals(rows)[0]

    def on_static(self, rows: np.ndarray) -> None:
        self.R_final[rows] = self._load_rotation()[rows]
        self.p_tcp_final[rows] = self._site_xpos[rows][:, self._tools]
        if self._object:
            for arm, tau in enumerate(self._torques(rows)):
                self.tau_final[arm][rows] = tau
                d = self._scene.dofs[arm]
                self.weld_torque_final[arm][rows] = self._qfrc_constraint[rows, d.start : d.stop]
            self.weld_final[rows], self.weld_rotation_final[rows] = self._weld_residuals(rows)

    def _torques(self, rows: np.ndarray) -> list[np.ndarray]:
        """Each arm's controller torques at the current state of ``rows``, (k, nv_i) each.

        The controllers' torque buffers are overwritten: this is called between a step's
        update and the next step's ``apply``, which computes them again.
        """
        return [
            c.torque(kin, q, v, rows)[rows].copy()
            for c, kin, q, v in zip(self._controllers, self._views, self._q_ctrl, self._v_ctrl, strict=True)
        ]

    def _weld_residuals(self, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Each weld's position [m] and rotation [rad] residual at the current state, (k, r)."""
        xpos, xmat = self._site_xpos[rows], self._site_xmat[rows].reshape(len(rows), -1, 3, 3)
        distance = np.linalg.norm(xpos[:, self._tools] - xpos[:, self._ends], axis=2)
        relative = np.matmul(xmat[:, self._tools], xmat[:, self._ends].transpose(0, 1, 3, 2))
        cos_angle = np.clip((np.trace(relative, axis1=2, axis2=3) - 1.0) / 2.0, -1.0, 1.0)
        # arccos loses precision near 0: the angle from the antisymmetric part instead.
        sin_axis = 0.5 * np.stack(
            (
                relative[..., 2, 1] - relative[..., 1, 2],
                relative[..., 0, 2] - relative[..., 2, 0],
                relative[..., 1, 0] - relative[..., 0, 1],
            ),
            axis=-1,
        )
        angle = np.arctan2(np.linalg.norm(sin_axis, axis=-1), cos_angle)
        return distance, angle


@functools.lru_cache(maxsize=2)
def chain_batch(model: mujoco.MjModel, n: int, nthread: int) -> mujoco.batch.Batch:
    """One batch per model, size and thread count, reused (after a reset) by every call (in
    mujoco 4 a Batch whose fields were bound is never freed; see the single-arm episodes')."""
    return mujoco.batch.Batch(model, n, nthread, persistent=True)


def simulate_chain_episodes(
    scene: Scene,
    controllers: Sequence[Controller],
    qpos: np.ndarray,
    load: np.ndarray,
    timeline: Timeline,
    *,
    settle_tol: float,
    max_joint_speed: float,
    settle_tol_rad: float | None = None,
    nthread: int = 1,
    plants: Sequence[Plant] | None = None,
    noise_seeds: Sequence[np.random.SeedSequence] | None = None,
    start: np.ndarray | None = None,
) -> ChainResults:
    """Run load-step episodes of a scene in lockstep.

    Args:
        scene: the arms and the object.
        controllers: each arm's control law (each for every episode; per-episode gains are
            different controllers, hence different batches, unless the law takes per-episode
            gains).
        qpos: every episode's initial ``qpos`` at q* (see :meth:`Scene.qpos`), (n, nq).
        load: the load during the load step: with an object a wrench at the hook, (force [N];
            torque [N·m]) in world axes, (n, 6); without one a force at the tool point [N],
            (n, 3).
        timeline: the episode timeline.
        settle_tol: largest spread of the load point over the settle window that counts as at
            rest [m], before the load step and at its end.
        max_joint_speed: speed of any dof above which an episode counts as diverged [rad/s].
        settle_tol_rad: largest spread of a recorded joint over the settle window that still
            counts as at rest [rad]; None: only the load point is checked.
        nthread: MuJoCo threads stepping the batch.
        plants: each arm's plant (one for all when a single one is given); None or ideal
            plants: the ideal plant.
        noise_seeds: one seed sequence per episode, for a noisy plant.
        start: where the episodes start at rest, ``qpos`` (n, nq), moving to ``qpos`` over
            ``timeline.move_steps``; None: they start at ``qpos``.
    """
    if (start is None) != (timeline.move_steps == 0):
        raise ValueError("a start configuration goes with a move of the timeline, and back")
    plant_tuple = _plants(scene, plants)
    stops = plant_tuple is not None and plant_tuple[0].stops
    model = scene.mujoco_model(timeline.dt, stops=stops)
    if plant_tuple is None:
        sim_model = model
    elif scene.has_object:
        sim_model = chain_plant_model(model, scene, plant_tuple)
    else:
        sim_model = plant_model(model, plant_tuple[0])
    batch = chain_batch(sim_model, len(qpos), nthread)
    batch.reset(stage=mujoco.mjtStage.mjSTAGE_NONE)
    driver = ChainDriver(
        scene, model, sim_model, batch, controllers, qpos, timeline, plant_tuple, noise_seeds, start
    )
    results = run_lockstep(
        sim_model,
        batch,
        driver,
        load,
        timeline,
        settle_tol=settle_tol,
        max_joint_speed=max_joint_speed,
        settle_tol_rad=settle_tol_rad,
        stops=stops,
        noisy=plant_tuple is not None and any(p.noisy for p in plant_tuple),
    )
    if scene.has_object:
        moving = (results.status == Status.ok) & ~(results.hold_spread <= settle_tol)
        results.status[moving] = Status.not_settled
    lost = np.isnan(results.q_final).any(axis=1)
    rot_sim = rotation_log(np.matmul(driver.R_final, driver.R_before.transpose(0, 2, 1)))
    rot_sim[lost] = np.nan
    failed = (results.status == Status.joint_limit) | (results.status == Status.unstable)
    for array in (
        driver.p_tcp_final,
        driver.weld_final,
        driver.weld_rotation_final,
        *driver.tau_final,
        *driver.weld_torque_final,
    ):
        array[failed] = np.nan
    return ChainResults(
        episodes=dataclasses.replace(results, rot_sim=rot_sim),
        p_tcp_before=driver.p_tcp_before,
        p_tcp_final=driver.p_tcp_final,
        tau_before=driver.tau_before,
        tau_final=driver.tau_final,
        weld_torque_before=driver.weld_torque_before,
        weld_torque_final=driver.weld_torque_final,
        weld_before=driver.weld_before,
        weld_final=driver.weld_final,
        weld_rotation_final=driver.weld_rotation_final,
    )


def _plants(scene: Scene, plants: Sequence[Plant] | None) -> tuple[Plant, ...] | None:
    """One plant per arm, or None where every arm's is ideal."""
    if plants is None:
        return None
    if len(plants) == 1:
        plants = tuple(plants) * scene.n_arms
    if len(plants) != scene.n_arms:
        raise ValueError(f"{len(plants)} plants for {scene.n_arms} arms")
    if all(p.is_ideal(arm.nv) for p, arm in zip(plants, scene.arms, strict=True)):
        return None
    return tuple(plants)
