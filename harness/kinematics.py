"""Tool-point kinematics and dynamics terms of a whole batch, read from MuJoCo's derived fields.

Everything here is vectorised over the simulations of a ``mujoco.batch.Batch`` (leading axis
``n``) and assumes the Panda's serial chain: dof ``j`` moves body ``j + 1`` and every dof is an
ancestor of the tool site. MuJoCo expresses the motion axes ``cdof`` (angular; linear) at the
subtree centre of mass of the chain's root body, ``O`` below; the Jacobian of a world point
``p`` is then ``[cdof_lin + cdof_ang x (p - O); cdof_ang]``.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np


@dataclass
class BatchKinematics:
    """Preallocated arrays of one control step, (n, ...) each, refreshed by :func:`update`.

    Attributes:
        p_world_tcp: tool-point position [m], (n, 3).
        R_world_tcp: tool orientation, (n, 3, 3).
        J_world_tcp: world-aligned tool Jacobian, linear rows first [m/rad; 1], (n, 6, 7).
        Jdot_qdot: classical tool acceleration at zero joint acceleration, J̇q̇ [m/s²; rad/s²],
            (n, 6).
        M: joint-space inertia [kg·m²], (n, 7, 7).
        bias: Coriolis, centrifugal and gravity torques h + g [N·m], (n, 7).
        gravity: gravity torques g [N·m], (n, 7).
    """

    p_world_tcp: np.ndarray
    R_world_tcp: np.ndarray
    J_world_tcp: np.ndarray
    Jdot_qdot: np.ndarray
    M: np.ndarray
    bias: np.ndarray
    gravity: np.ndarray


class KinematicsReader:
    """Reads :class:`BatchKinematics` out of a batch's bound fields; ids resolved once."""

    def __init__(self, model: mujoco.MjModel, batch: mujoco.batch.Batch, site: str) -> None:
        n, nv = batch.nsim, model.nv
        if not np.array_equal(model.dof_bodyid, np.arange(1, nv + 1)):
            raise ValueError("KinematicsReader expects a serial chain with one dof per body")
        self._site = model.site(site).id
        self._qvel = batch.bind("qvel")
        self._cdof = batch.bind("cdof")
        self._cdof_dot = batch.bind("cdof_dot")
        self._subtree_com = batch.bind("subtree_com")
        self._site_xpos = batch.bind("site_xpos")
        self._site_xmat = batch.bind("site_xmat")
        self._M_sparse = batch.bind("M")
        self._qfrc_bias = batch.bind("qfrc_bias")
        # Sparse lower-triangular M -> dense: flat indices of (row, col) and (col, row).
        rows = np.repeat(np.arange(nv), model.M_rownnz)
        cols = model.M_colind
        self._M_lower = rows * nv + cols
        self._M_upper = cols * nv + rows
        # Gravity torque of dof j: the weight of the subtree it carries, m_j g, through the
        # Jacobian at that subtree's centre of mass.
        self._subtree_weight = model.body_subtreemass[1:, None] * -model.opt.gravity  # [N]
        self.state = BatchKinematics(
            p_world_tcp=np.zeros((n, 3)),
            R_world_tcp=np.zeros((n, 3, 3)),
            J_world_tcp=np.zeros((n, 6, nv)),
            Jdot_qdot=np.zeros((n, 6)),
            M=np.zeros((n, nv, nv)),
            bias=np.zeros((n, nv)),
            gravity=np.zeros((n, nv)),
        )

    def update(self) -> BatchKinematics:
        """Refresh and return the state from the batch's current derived fields."""
        s = self.state
        qvel = self._qvel
        ang, lin = self._cdof[:, :, :3], self._cdof[:, :, 3:]
        origin = self._subtree_com[:, 1:2, :]  # O, (n, 1, 3)
        s.p_world_tcp[:] = self._site_xpos[:, self._site]
        s.R_world_tcp[:] = self._site_xmat[:, self._site].reshape(-1, 3, 3)
        r = s.p_world_tcp[:, None, :] - origin  # (n, 1, 3)
        s.J_world_tcp[:, :3, :] = (lin + np.cross(ang, r)).transpose(0, 2, 1)
        s.J_world_tcp[:, 3:, :] = ang.transpose(0, 2, 1)

        # J̇q̇: spatial acceleration at O from cdof_dot, moved to the tool point, plus the
        # classical term ω × v of the tool point.
        a_spatial = np.matmul(self._cdof_dot.transpose(0, 2, 1), qvel[:, :, None])[:, :, 0]
        twist = np.matmul(s.J_world_tcp, qvel[:, :, None])[:, :, 0]
        v_tcp, w_tcp = twist[:, :3], twist[:, 3:]
        s.Jdot_qdot[:, :3] = a_spatial[:, 3:] + np.cross(a_spatial[:, :3], r[:, 0]) + np.cross(w_tcp, v_tcp)
        s.Jdot_qdot[:, 3:] = a_spatial[:, :3]

        M = s.M.reshape(len(s.M), -1)
        M[:, self._M_lower] = self._M_sparse
        M[:, self._M_upper] = self._M_sparse
        s.bias[:] = self._qfrc_bias

        r_com = self._subtree_com[:, 1:, :] - origin  # (n, 7, 3)
        j_com = lin + np.cross(ang, r_com)  # column j of the Jacobian at subtree j's COM
        s.gravity[:] = np.einsum("njk,jk->nj", j_com, self._subtree_weight)
        return s


def rotation_log(R: np.ndarray) -> np.ndarray:
    """Rotation vectors of rotation matrices, log: SO(3) -> R³, (n, 3, 3) -> (n, 3) [rad].

    Accurate for angles well below π, which is all a servo error ever reaches here.
    """
    cos_angle = np.clip((np.trace(R, axis1=1, axis2=2) - 1.0) / 2.0, -1.0, 1.0)
    angle = np.arccos(cos_angle)
    sin_axis = 0.5 * np.stack(
        (R[:, 2, 1] - R[:, 1, 2], R[:, 0, 2] - R[:, 2, 0], R[:, 1, 0] - R[:, 0, 1]), axis=1
    )
    sin_angle = np.sin(angle)
    small = angle < 1e-6
    scale = np.where(small, 1.0 + angle**2 / 6.0, angle / np.where(small, 1.0, sin_angle))
    return sin_axis * scale[:, None]


def pose_error(
    p_world_target: np.ndarray, R_world_target: np.ndarray, p_world: np.ndarray, R_world: np.ndarray
) -> np.ndarray:
    """The paper's ``x* ⊖ x`` in the world frame: (p* - p; log(R* Rᵀ)), (n, 6) [m; rad].

    The position part is the plain difference of positions, so a static deviation of the tool
    point is exactly the position part of this error.
    """
    R_err = np.matmul(R_world_target, R_world.transpose(0, 2, 1))
    return np.concatenate((p_world_target - p_world, rotation_log(R_err)), axis=1)
