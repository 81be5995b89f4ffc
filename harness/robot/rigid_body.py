"""The controller's own model of the arm: kinematics and dynamics at any state, compiled.

A real controller evaluates its model at the state it *measures*, not at the robot's true
state, and its model is the nominal one (the URDF's), not the robot's. When the simulated
plant differs from the model (a payload, scaled masses, rotor inertia the controller does not
know) or the controller reads a noisy or filtered state, the fields MuJoCo computes for the
plant are not what the controller would compute. :class:`RigidBodyModel` gives those: the
same :class:`~harness.robot.kinematics.BatchKinematics` as the MuJoCo reader, from the
nominal model's parameters, at any (q, q̇), for a whole batch in one compiled loop.

It follows MuJoCo's conventions (each body placed in its parent by ``body_pos``,
``body_quat``, then turned about its hinge ``jnt_axis`` through ``jnt_pos`` by q − qpos0; the
inertia principal in the frame ``body_iquat``) and computes, per simulation, with every
vector in world coordinates and ``a_k`` the point of joint k's axis:

- forward kinematics: body frames, joint axes ``z_k`` and anchors ``a_k``, the tool pose and
  its Jacobian, column k ``(z_k × (p − a_k); z_k)``;
- recursive Newton-Euler at q̈ = 0 with the base accelerating upwards by −gravity:
  ω_k = ω_{k−1} + z_k q̇_k, ω̇_k = ω̇_{k−1} + ω_{k−1} × z_k q̇_k, the anchors' accelerations
  α_k = α_{k−1} + ω̇_{k−1} × d + ω_{k−1} × (ω_{k−1} × d) (d = a_k − a_{k−1}), each body's force
  m_k a_{c,k} and moment I_k ω̇_k + ω_k × I_k ω_k carried back to the anchors: the bias h + g,
  and the tool's J̇q̇ from the same accelerations;
- the composite-body mass matrix: for the subtree of joint j (mass m_s, first moment c_s,
  inertia I_O about the world origin), a unit q̈_j needs the force F = z_j × (c_s − m_s a_j)
  and the moment about the origin N = I_O z_j − c_s × (z_j × a_j); M_ij = z_i · (N − a_i × F)
  = z_i · N − (z_i × a_i) · F for i ≤ j, plus the armature on the diagonal;
- gravity torques from the subtrees' first moments, g_k = z_k · ((c_s − m_s a_k) × (−g)).

A test checks every field against MuJoCo's at random states to round-off.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from harness.errors import RobotModelError
from harness.robot.kinematics import BIAS, GRAVITY, JDOT_QDOT, MASS_MATRIX, NEEDS, TWIST, BatchKinematics
from harness.robot.rigid_body_kernel import model_kernel


def _quat_matrix(quat: np.ndarray) -> np.ndarray:
    mat = np.zeros(9)
    mujoco.mju_quat2Mat(mat, np.asarray(quat, dtype=float))
    return mat.reshape(3, 3)


@dataclass(frozen=True)
class RigidBodyModel:
    """The parameters of a serial arm of hinge joints, one per body, read from MuJoCo.

    Attributes:
        nv: joints.
        body_pos: each body's origin in its parent's frame [m], (nv, 3).
        body_rot: each body's orientation in its parent's frame, (nv, 3, 3).
        jnt_pos: each joint's anchor in its body's frame [m], (nv, 3).
        jnt_axis: each joint's unit axis in its body's frame, (nv, 3).
        qpos0: the joint values at which the bodies sit at ``body_pos``, ``body_rot`` [rad], (nv,).
        mass: body masses [kg], (nv,).
        com: centres of mass in the body frames [m], (nv, 3).
        inertia: inertia tensors about the centres of mass, in the body frames [kg·m²],
            (nv, 3, 3).
        armature: rotor inertia added to M's diagonal [kg·m²], (nv,).
        tool_pos: the tool point in the last body's frame [m], (3,).
        tool_rot: the tool frame's orientation in the last body's frame, (3, 3).
        gravity: the gravity acceleration, world frame [m/s²], (3,).
    """

    nv: int
    body_pos: np.ndarray
    body_rot: np.ndarray
    jnt_pos: np.ndarray
    jnt_axis: np.ndarray
    qpos0: np.ndarray
    mass: np.ndarray
    com: np.ndarray
    inertia: np.ndarray
    armature: np.ndarray
    tool_pos: np.ndarray
    tool_rot: np.ndarray
    gravity: np.ndarray

    @property
    def z_axis(self) -> np.ndarray:
        """Whether each joint turns about its body's z axis (a faster rotation), (nv,)."""
        return np.all(self.jnt_axis == np.array([0.0, 0.0, 1.0]), axis=1)

    @classmethod
    def from_mujoco(
        cls, model: mujoco.MjModel, site: str, armature: np.ndarray | None = None
    ) -> RigidBodyModel:
        """The model of a MuJoCo arm, its tool point the site ``site``.

        Args:
            model: a serial chain of hinge joints, dof j moving body j + 1.
            site: the tool site, on the last body.
            armature: rotor inertia [kg·m²], (nv,); the model's own ``dof_armature`` when None.

        Raises:
            RobotModelError: the arm is not a serial chain of hinges with the tool on its last
                body.
        """
        nv = model.nv
        if model.nbody != nv + 1 or not np.array_equal(model.dof_bodyid, np.arange(1, nv + 1)):
            raise RobotModelError("the controller's model needs a serial chain with one joint per body")
        if not np.array_equal(model.body_parentid[1:], np.arange(nv)):
            raise RobotModelError("the controller's model needs a serial chain with one joint per body")
        if np.any(model.jnt_type != mujoco.mjtJoint.mjJNT_HINGE):
            raise RobotModelError("the controller's model handles hinge joints only")
        site_id = model.site(site).id
        if model.site_bodyid[site_id] != nv:
            raise RobotModelError(f"the tool site {site!r} must be on the last body")
        bodies = np.arange(1, nv + 1)
        inertia = np.empty((nv, 3, 3))
        for k, b in enumerate(bodies):
            R = _quat_matrix(model.body_iquat[b])
            inertia[k] = R @ np.diag(model.body_inertia[b]) @ R.T
        axes = model.jnt_axis / np.linalg.norm(model.jnt_axis, axis=1, keepdims=True)
        return cls(
            nv=nv,
            body_pos=model.body_pos[bodies].copy(),
            body_rot=np.stack([_quat_matrix(model.body_quat[b]) for b in bodies]),
            jnt_pos=model.jnt_pos.copy(),
            jnt_axis=axes,
            qpos0=model.qpos0.copy(),
            mass=model.body_mass[bodies].copy(),
            com=model.body_ipos[bodies].copy(),
            inertia=inertia,
            armature=(model.dof_armature.copy() if armature is None else np.asarray(armature, float).copy()),
            tool_pos=model.site_pos[site_id].copy(),
            tool_rot=_quat_matrix(model.site_quat[site_id]),
            gravity=model.opt.gravity.copy(),
        )

    def evaluate(
        self,
        q: np.ndarray,
        v: np.ndarray,
        out: BatchKinematics,
        ids: np.ndarray,
        needs: frozenset[str] = NEEDS,
    ) -> None:
        """Fill ``out`` at the states (q [rad], q̇ [rad/s]) of the simulations ``ids``, (n, nv) each.

        Args:
            q, v: the states.
            out: the fields written.
            ids: the simulations (int64); the rows of the others are left as they were.
            needs: the optional fields to compute (:data:`harness.robot.kinematics.NEEDS`); the
                tool pose and Jacobian with the twist or J̇q̇, or when ``needs`` is the default
                (everything: a controller that needs none of the tool's motion, the joint
                computed torque, does not read the tool either).
        """
        flags = np.array(
            [
                bool(needs & {TWIST, JDOT_QDOT}) or needs == NEEDS,
                JDOT_QDOT in needs,
                MASS_MATRIX in needs,
                BIAS in needs,
                GRAVITY in needs,
            ]
        )
        model_kernel(self.nv)(
            ids,
            flags,
            q,
            v,
            self.body_pos,
            self.body_rot,
            self.jnt_pos,
            self.jnt_axis,
            self.z_axis,
            self.qpos0,
            self.mass,
            self.com,
            self.inertia,
            self.armature,
            self.tool_pos,
            self.tool_rot,
            self.gravity,
            out.p_world_tcp,
            out.R_world_tcp,
            out.J_world_tcp,
            out.twist,
            out.Jdot_qdot,
            out.M,
            out.bias,
            out.gravity,
        )
