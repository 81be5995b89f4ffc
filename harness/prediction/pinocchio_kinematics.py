"""The controllers' kinematics, :class:`~harness.robot.kinematics.BatchKinematics`, from
Pinocchio instead of the simulator, at rest or at small joint velocities.

The exact prediction evaluates each controller's own control law, the code that drives the
simulation, away from the simulator: this module fills the same arrays the simulation's
:class:`~harness.robot.kinematics.KinematicsReader` fills from MuJoCo, with Pinocchio's
model of the same URDF. At rest (q̇ = 0) the tool twist and J̇q̇ vanish and the bias is gravity
alone, h + g = g. At a joint velocity q̇ the twist is J q̇; J̇q̇ and the Coriolis and centrifugal
torques are quadratic in q̇ and left out: what is filled is exact to first order in q̇, which is
all a linearisation at rest needs.

Pinocchio works one configuration at a time: each :meth:`PinocchioKinematics.update` row
costs one forward-kinematics, Jacobian, mass-matrix and gravity call (about 5.5 µs for the
Panda on this project's machine).
"""

from __future__ import annotations

import numpy as np
import pinocchio

from harness.robot.kinematics import BIAS, GRAVITY, MASS_MATRIX, NEEDS, BatchKinematics
from harness.robot.model import Robot


class PinocchioKinematics:
    """Fills :class:`BatchKinematics` from Pinocchio's model of a robot.

    Args:
        robot: the arm; its tool point is ``robot.tcp_frame_id``.
        armature: rotor inertia on M's diagonal [kg·m²], (nv,): the one a controller's model
            includes (a plant's ``armature_known``); None: the URDF's model as it is.
    """

    def __init__(self, robot: Robot, armature: np.ndarray | None = None) -> None:
        self.robot = robot
        self.nv = robot.nv
        self._model = robot.pin_model
        if armature is not None and np.any(armature):
            self._model = robot.pin_model.copy()
            self._model.armature[:] = armature
        self._data = self._model.createData()
        self._frame = robot.tcp_frame_id
        self._lower = np.tril_indices(self.nv, -1)
        self._frame_in_joint = self._model.frames[self._frame].placement
        self._joint = self._model.frames[self._frame].parentJoint

    def at_rest(self, q: np.ndarray) -> BatchKinematics:
        """The kinematics at configurations q [rad] (n, nv), at rest (q̇ = 0); NaN in the rows
        of configurations that are not finite (a rest not found has no pose)."""
        kin = BatchKinematics.zeros(len(q), self.nv)
        missing = ~np.isfinite(q).all(axis=1)
        for field in (kin.p_world_tcp, kin.R_world_tcp, kin.J_world_tcp, kin.M, kin.gravity):
            field[missing] = np.nan
        self.update(kin, q, np.arange(len(q)))
        return kin

    def update(
        self, kin: BatchKinematics, q: np.ndarray, rows: np.ndarray, needs: frozenset[str] = NEEDS
    ) -> None:
        """Refresh rows ``rows`` of ``kin`` at rest at configurations q [rad] (len(rows), nv).

        The other rows keep what they held. Configurations that are not finite leave their
        rows as they were. ``needs`` (:data:`harness.robot.kinematics.NEEDS`) may leave the mass
        matrix out (NaN then), and gravity and bias when it has neither, as the simulation's
        reader leaves out what a controller does not read.
        """
        model, data, frame = self._model, self._data, self._frame
        world_aligned = pinocchio.ReferenceFrame.LOCAL_WORLD_ALIGNED
        finite = np.isfinite(q).all(axis=1)
        rows, q = rows[finite], q[finite]
        mass, gravity = MASS_MATRIX in needs, bool({GRAVITY, BIAS} & needs)
        for row, qi in zip(rows, self.robot.pin_configuration(q), strict=True):
            pinocchio.computeJointJacobians(model, data, qi)
            placement = pinocchio.updateFramePlacement(model, data, frame)
            kin.p_world_tcp[row] = placement.translation
            kin.R_world_tcp[row] = placement.rotation
            J = pinocchio.getFrameJacobian(model, data, frame, world_aligned)
            kin.J_world_tcp[row] = J.reshape(6, -1)  # a one-joint arm's 6 × 1 comes back as a vector
            if mass:
                kin.M[row] = pinocchio.crba(model, data, qi)
            if gravity:
                kin.gravity[row] = pinocchio.computeGeneralizedGravity(model, data, qi)
        if mass:  # crba fills the upper triangle only.
            M = kin.M[rows]
            M[:, self._lower[0], self._lower[1]] = M[:, self._lower[1], self._lower[0]]
            kin.M[rows] = M
        else:
            kin.M[rows] = np.nan
        if not gravity:
            kin.gravity[rows] = np.nan
        kin.bias[rows] = kin.gravity[rows]
        kin.twist[rows] = 0.0
        kin.Jdot_qdot[rows] = 0.0

    def static_torque_derivative(self, q: np.ndarray, wrench_world: np.ndarray) -> np.ndarray:
        """∂(g(q) - J(q)ᵀ w)/∂q [N·m/rad], (n, nv, nv), for a wrench w fixed in the world.

        Pinocchio's analytic derivative of the static torque (``computeStaticTorqueDerivatives``)
        holds the external wrench fixed in its joint's frame, a follower load. A wrench fixed in
        the world turns in that frame as the joint moves, which adds
        -Jᵀ [f x ω_j; m x ω_j] to column j (ω_j the j-th angular column of J, world axes).

        Args:
            q: configurations [rad], (n, nv).
            wrench_world: wrench applied to the robot at the tool point, world axes: force [N]
                then moment [N·m], (n, 6).
        """
        model, data, frame = self._model, self._data, self._frame
        world_aligned = pinocchio.ReferenceFrame.LOCAL_WORLD_ALIGNED
        follower = np.zeros((len(q), self.nv, self.nv))
        J = np.zeros((len(q), 6, self.nv))
        fext = [pinocchio.Force.Zero() for _ in range(model.njoints)]
        for i, qi in enumerate(self.robot.pin_configuration(q)):
            pinocchio.computeJointJacobians(model, data, qi)
            R = pinocchio.updateFramePlacement(model, data, frame).rotation
            J[i] = pinocchio.getFrameJacobian(model, data, frame, world_aligned).reshape(6, -1)
            # The wrench at the tool point in the tool frame's axes, then in its joint's frame.
            local = pinocchio.Force(R.T @ wrench_world[i, :3], R.T @ wrench_world[i, 3:])
            fext[self._joint] = self._frame_in_joint.act(local)
            follower[i] = pinocchio.computeStaticTorqueDerivatives(model, data, qi, fext)
        omega = J[:, 3:]  # (n, 3, nv)
        turning = np.matmul(J[:, :3].transpose(0, 2, 1), np.cross(wrench_world[:, :3, None], omega, axis=1))
        turning += np.matmul(omega.transpose(0, 2, 1), np.cross(wrench_world[:, 3:, None], omega, axis=1))
        return follower - turning


_FIELDS = ("p_world_tcp", "R_world_tcp", "J_world_tcp", "twist", "Jdot_qdot", "M", "bias", "gravity")


def take_rows(kin: BatchKinematics, rows: np.ndarray) -> BatchKinematics:
    """A new :class:`BatchKinematics` holding copies of rows ``rows`` of ``kin``."""
    out = BatchKinematics.zeros(len(rows), kin.M.shape[1])
    copy_rows(out, np.arange(len(rows)), kin, rows)
    return out


def copy_rows(dst: BatchKinematics, dst_rows: np.ndarray, src: BatchKinematics, src_rows: np.ndarray) -> None:
    """Copy rows ``src_rows`` of ``src`` into rows ``dst_rows`` of ``dst``, every field."""
    for name in _FIELDS:
        getattr(dst, name)[dst_rows] = getattr(src, name)[src_rows]
