"""The deviation of each step measured the paper's way, and its status.

The tool pose is Pinocchio's forward kinematics of the measured joints (or the external pose,
when the recording has one); the step's deviation is the plateau mean minus the rest mean of
the tool point's position, world frame. The sensor's bias is the rest window's mean wrench; the
step's force is the plateau mean of the bias-free force turned into the world frame through the
sensor's orientation at each sample, R_world_sensor(q(t)) (f(t) − b).

Statuses, the first that applies:

- ``saturated``: a wrench component reached the sensor's range (``wrench.range``), or a
  measured joint torque its limit, between the rest window and the plateau's end;
- ``too_short``: the windows do not fit (:mod:`harness.recording.segmentation`);
- ``not_settled``: the tool moved over the plateau or the rest: its least-squares drift over
  the window is beyond ``settle_tol`` plus three standard errors of the fit (so noise alone is
  not motion, as a campaign's noise-aware settling);
- ``ok``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio

from harness.recording.alignment import AlignedRecording
from harness.recording.config import RecordingSpec
from harness.recording.segmentation import Step
from harness.robot.kinematics import rotation_log
from harness.robot.model import Robot

NOISE_SIGMAS = 3.0
OK, TOO_SHORT, NOT_SETTLED, SATURATED = "ok", "too_short", "not_settled", "saturated"
STATUSES = (OK, TOO_SHORT, NOT_SETTLED, SATURATED)
SATURATION_FRACTION = 0.999  # of a range or a torque limit: reached


class ToolKinematics:
    """The tool point's and the sensor's poses of measured configurations, with Pinocchio.

    Args:
        robot: the arm (tool point ``tcp_frame``).
        sensor_parent: the robot's frame the sensor is fixed to.
        sensor_pose: its pose there, x, y, z [m], roll, pitch, yaw [rad].
    """

    def __init__(self, robot: Robot, sensor_parent: str, sensor_pose: tuple[float, ...]) -> None:
        self.robot = robot
        self._model = robot.pin_model
        self._data = self._model.createData()
        self._tcp = robot.tcp_frame_id
        self._parent = self._model.getFrameId(sensor_parent)
        x, y, z, roll, pitch, yaw = sensor_pose
        self._sensor_in_parent = pinocchio.SE3(
            pinocchio.rpy.rpyToMatrix(roll, pitch, yaw), np.array([x, y, z])
        )

    def sensor_positions(self, q: np.ndarray) -> np.ndarray:
        """The sensor frame's origin in the world [m], (k, 3), at configurations q [rad]."""
        out = np.zeros((len(q), 3))
        for i, qi in enumerate(self.robot.pin_configuration(q)):
            pinocchio.framesForwardKinematics(self._model, self._data, qi)
            out[i] = (self._data.oMf[self._parent] * self._sensor_in_parent).translation
        return out

    def poses(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(p_world_tcp [m] (k, 3), R_world_tcp (k, 3, 3), R_world_sensor (k, 3, 3)) at
        configurations q [rad] (k, nv)."""
        k = len(q)
        p, R, R_sensor = np.zeros((k, 3)), np.zeros((k, 3, 3)), np.zeros((k, 3, 3))
        model, data = self._model, self._data
        for i, qi in enumerate(self.robot.pin_configuration(q)):
            pinocchio.framesForwardKinematics(model, data, qi)
            tcp = data.oMf[self._tcp]
            p[i], R[i] = tcp.translation, tcp.rotation
            R_sensor[i] = (data.oMf[self._parent] * self._sensor_in_parent).rotation
        return p, R, R_sensor


def window_drift(t: np.ndarray, p: np.ndarray) -> tuple[float, float]:
    """The least-squares drift of positions p [m] (w, 3) at times t [s] (w,) over the window
    (slope times its duration, norm over the axes) and its standard error [m]."""
    tc = t - t.mean()
    sxx = float(tc @ tc)
    if len(t) < 3 or sxx == 0.0:
        return 0.0, 0.0
    pc = p - p.mean(axis=0)
    slope = tc @ pc / sxx
    residual = pc - np.outer(tc, slope)
    se = np.sqrt((residual**2).sum(axis=0) / (len(t) - 2) / sxx)
    span = t[-1] - t[0]
    return float(np.linalg.norm(slope) * span), float(np.linalg.norm(se) * span)


def _quat_matrix(quat_xyzw: np.ndarray) -> np.ndarray:
    x, y, z, w = quat_xyzw
    return pinocchio.Quaternion(w, x, y, z).normalized().toRotationMatrix()


@dataclass(frozen=True)
class Measurements:
    """What each step measured, (n, ...) each.

    Attributes:
        t_onset, t_release: the step's transitions [s].
        q_rest, q_plateau: mean measured configurations over the rest and the plateau [rad].
        dev: plateau mean minus rest mean of the tool point, world frame [m], (n, 3).
        rot: the tool's rotation over the step, log(R_plateau R_restᵀ), world frame [rad].
        dev_after: the release window's mean minus the rest mean [m] (what stayed).
        force: plateau mean of the bias-free force, world frame, applied to the robot [N].
        force_std: the force's standard deviation over the plateau, norm over the axes [N].
        bias: the sensor's bias, the rest window's mean wrench, sensor frame [N, N·m], (n, 6).
        dev_se: the standard error of ``dev`` from the windows' sample noise, norm over the axes
            [m] (white noise assumed: the noise level the deviation is measured to).
        settle_spread: the tool's spread over the plateau (norm of the per-axis range) [m].
        settle_drift: its least-squares drift over the plateau [m]; ``rest_drift`` the rest's.
        status: one of :data:`STATUSES` per step.
        profiles: the bias-free world force of each step's rise [N], one (m, 3) array per step
            at the joint states' times, from the onset until the force first reaches the
            plateau's level within three of its standard deviations; the plateau's mean follows
            (the twin's force, :mod:`harness.recording.twin`).
        profile_dt: the median joint-state period [s].
    """

    t_onset: np.ndarray
    t_release: np.ndarray
    q_rest: np.ndarray
    q_plateau: np.ndarray
    dev: np.ndarray
    rot: np.ndarray
    dev_after: np.ndarray
    dev_se: np.ndarray
    force: np.ndarray
    force_std: np.ndarray
    bias: np.ndarray
    settle_spread: np.ndarray
    settle_drift: np.ndarray
    rest_drift: np.ndarray
    status: np.ndarray
    profiles: tuple[np.ndarray, ...]
    profile_dt: float

    def __len__(self) -> int:
        return len(self.t_onset)


def measure_steps(
    spec: RecordingSpec, robot: Robot, rec: AlignedRecording, steps: list[Step]
) -> Measurements:
    """Measure every step (see the module's docstring)."""
    kin = ToolKinematics(robot, spec.wrench_frame.parent, spec.wrench_frame.pose)
    tol = spec.segmentation.settle_tol
    effort_limit = np.asarray(robot.joint_limits().effort)
    n, nv = len(steps), robot.nv
    out: dict[str, np.ndarray] = {
        "q_rest": np.zeros((n, nv)),
        "q_plateau": np.zeros((n, nv)),
        "dev": np.zeros((n, 3)),
        "rot": np.zeros((n, 3)),
        "dev_after": np.full((n, 3), np.nan),
        "dev_se": np.zeros(n),
        "force": np.zeros((n, 3)),
        "force_std": np.zeros(n),
        "bias": np.zeros((n, 6)),
        "settle_spread": np.zeros(n),
        "settle_drift": np.zeros(n),
        "rest_drift": np.zeros(n),
    }
    status = np.full(n, OK, dtype=object)
    profiles = []
    for k, step in enumerate(steps):
        rest, plateau = slice(*step.rest), slice(*step.plateau)
        if step.too_short:
            status[k] = TOO_SHORT
        if rest.stop - rest.start < 2 or plateau.stop - plateau.start < 2:
            for key in out:
                out[key][k] = np.nan
            profiles.append(np.zeros((0, 3)))
            continue
        p_rest, R_rest, Rs_rest = kin.poses(rec.q[rest])
        p_plat, R_plat, Rs_plat = kin.poses(rec.q[plateau])
        if rec.pose is not None:
            p_rest, p_plat = rec.pose[rest, :3], rec.pose[plateau, :3]
            R_rest = np.array([_quat_matrix(x) for x in rec.pose[rest, 3:]])
            R_plat = np.array([_quat_matrix(x) for x in rec.pose[plateau, 3:]])
        out["q_rest"][k] = rec.q[rest].mean(axis=0)
        out["q_plateau"][k] = rec.q[plateau].mean(axis=0)
        out["dev"][k] = p_plat.mean(axis=0) - p_rest.mean(axis=0)
        variance = p_plat.var(axis=0, ddof=1) / len(p_plat) + p_rest.var(axis=0, ddof=1) / len(p_rest)
        out["dev_se"][k] = float(np.sqrt(variance.sum()))
        out["rot"][k] = rotation_log((_mean_rotation(R_plat) @ _mean_rotation(R_rest).T)[None])[0]
        bias = rec.wrench[rest].mean(axis=0)
        out["bias"][k] = bias
        force_world = np.einsum("kij,kj->ki", Rs_plat, rec.wrench[plateau, :3] - bias[:3])
        out["force"][k] = force_world.mean(axis=0)
        out["force_std"][k] = float(np.linalg.norm(force_world.std(axis=0)))
        out["settle_spread"][k] = float(np.linalg.norm(p_plat.max(axis=0) - p_plat.min(axis=0)))
        drift, se = window_drift(rec.t[plateau], p_plat)
        rest_drift, rest_se = window_drift(rec.t[rest], p_rest)
        out["settle_drift"][k], out["rest_drift"][k] = drift, rest_drift
        after = slice(*step.after)
        if after.stop - after.start >= 2:
            p_after = kin.poses(rec.q[after])[0] if rec.pose is None else rec.pose[after, :3]
            out["dev_after"][k] = p_after.mean(axis=0) - p_rest.mean(axis=0)
        # The rise: from the onset until the force first reaches the plateau's level (within
        # three of its standard deviations); the plateau's mean from there on.
        rising = (rec.wrench[step.onset : step.plateau[0], :3] - bias[:3]) @ _mean_rotation(Rs_rest).T
        level = float(np.linalg.norm(out["force"][k]))
        along = rising @ (out["force"][k] / level) if level > 0 else np.zeros(len(rising))
        reached = np.flatnonzero(along >= level - NOISE_SIGMAS * out["force_std"][k])
        profiles.append(rising[: reached[0] if len(reached) else len(rising)])
        span = slice(step.rest[0], step.plateau[1])
        # |w| as the sensor reported it (the sign only flips it), against its range.
        saturated = spec.wrench_frame.range is not None and bool(
            (np.abs(rec.wrench[span]) >= SATURATION_FRACTION * np.asarray(spec.wrench_frame.range)).any()
        )
        if rec.effort is not None:
            saturated |= bool((np.abs(rec.effort[span]) >= SATURATION_FRACTION * effort_limit).any())
        if saturated:
            status[k] = SATURATED
        elif status[k] == OK and (
            drift > tol + NOISE_SIGMAS * se or rest_drift > tol + NOISE_SIGMAS * rest_se
        ):
            status[k] = NOT_SETTLED
    return Measurements(
        t_onset=np.array([s.t_onset for s in steps]),
        t_release=np.array([s.t_release for s in steps]),
        status=status,
        profiles=tuple(profiles),
        profile_dt=float(np.median(np.diff(rec.t))),
        **out,
    )


def _mean_rotation(R: np.ndarray) -> np.ndarray:
    """The rotation nearest to the mean of rotations (k, 3, 3) (its polar factor)."""
    U, _, Vt = np.linalg.svd(R.mean(axis=0))
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt))])
    return U @ D @ Vt
