"""Tool-point kinematics and dynamics terms of a whole batch, read from MuJoCo's derived fields.

Everything here is vectorised over the simulations of a ``mujoco.batch.Batch`` (leading axis
``n``) and assumes a serial chain: dof ``j`` moves body ``j + 1`` and every dof is an
ancestor of the tool site. MuJoCo expresses the motion axes ``cdof`` (angular; linear) at the
subtree centre of mass of the chain's root body, ``O`` below; the Jacobian of a world point
``p`` is then ``[cdof_lin + cdof_ang x (p - O); cdof_ang]``.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from harness.simulation.batch_linalg import MassFactor

# What a controller may ask the reader for, beyond the tool pose and Jacobian.
JDOT_QDOT = "jdot_qdot"
MASS_MATRIX = "mass_matrix"
MASS_FACTOR = "mass_factor"
GRAVITY = "gravity"
BIAS = "bias"
JACOBIAN_BATCH_LAST = "jacobian_batch_last"
TWIST = "twist"
NEEDS = frozenset((JDOT_QDOT, MASS_MATRIX, MASS_FACTOR, GRAVITY, BIAS, JACOBIAN_BATCH_LAST, TWIST))


@dataclass
class BatchKinematics:
    """Preallocated arrays of one control step, (n, ...) each, refreshed by
    :meth:`KinematicsReader.update`. Only the fields the reader was asked for are kept
    current; the others stay zero.

    Attributes:
        p_world_tcp: tool-point position [m], (n, 3).
        R_world_tcp: tool orientation, (n, 3, 3).
        J_world_tcp: world-aligned tool Jacobian, linear rows first [m/rad; 1], (n, 6, nv).
        Jt_batch_last: its transpose with the batch axis last, (nv, 6, n), for
            :mod:`harness.simulation.batch_linalg`.
        twist: tool twist J q̇ [m/s; rad/s], (n, 6).
        Jdot_qdot: classical tool acceleration at zero joint acceleration, J̇q̇ [m/s²; rad/s²],
            (n, 6).
        M: joint-space inertia [kg·m²], (n, nv, nv).
        mass_factor: MuJoCo's factor M = Lᵀ D L, batch-last.
        bias: Coriolis, centrifugal and gravity torques h + g [N·m], (n, nv).
        gravity: gravity torques g [N·m], (n, nv).
    """

    p_world_tcp: np.ndarray
    R_world_tcp: np.ndarray
    J_world_tcp: np.ndarray
    Jt_batch_last: np.ndarray
    twist: np.ndarray
    Jdot_qdot: np.ndarray
    M: np.ndarray
    mass_factor: MassFactor
    bias: np.ndarray
    gravity: np.ndarray


def _cross(a: np.ndarray, b: np.ndarray, out: np.ndarray) -> np.ndarray:
    """a x b over the last axis, broadcast, into out (np.cross is several times slower)."""
    out[..., 0] = a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1]
    out[..., 1] = a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2]
    out[..., 2] = a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]
    return out


class KinematicsReader:
    """Reads :class:`BatchKinematics` out of a batch's bound fields; ids resolved once.

    Args:
        model: the arm.
        batch: the batch whose fields are read.
        site: the tool site.
        needs: the optional fields to compute (see :data:`NEEDS`).
    """

    def __init__(
        self, model: mujoco.MjModel, batch: mujoco.batch.Batch, site: str, needs: frozenset[str] = NEEDS
    ) -> None:
        n, nv = batch.nsim, model.nv
        if not np.array_equal(model.dof_bodyid, np.arange(1, nv + 1)):
            raise ValueError("KinematicsReader expects a serial chain with one dof per body")
        unknown = set(needs) - NEEDS
        if unknown:
            raise ValueError(f"unknown kinematics fields {sorted(unknown)}; available: {sorted(NEEDS)}")
        self._needs = needs
        self._site = model.site(site).id
        self._qvel = batch.bind("qvel")
        self._cdof = batch.bind("cdof")
        self._subtree_com = batch.bind("subtree_com")
        self._site_xpos = batch.bind("site_xpos")
        self._site_xmat = batch.bind("site_xmat")
        # Bind only what is needed: every bound output is copied out after each step.
        sources = {
            JDOT_QDOT: ("cdof_dot",),
            MASS_MATRIX: ("M",),
            MASS_FACTOR: ("qLD", "qLDiagInv"),
            BIAS: ("qfrc_bias",),
        }
        self._fields = {field: batch.bind(field) for need in needs for field in sources.get(need, ())}
        # Sparse lower-triangular M -> dense: flat indices of (row, col) and (col, row).
        rows = np.repeat(np.arange(nv), model.M_rownnz)
        self._M_lower = rows * nv + model.M_colind
        self._M_upper = model.M_colind * nv + rows
        # Gravity torque of dof j: the weight of the subtree it carries, vertical [N].
        self._subtree_weight = model.body_subtreemass[1:] * -model.opt.gravity[2]
        if np.any(model.opt.gravity[:2]):
            raise ValueError("KinematicsReader expects gravity along -z")
        self._r = np.zeros((n, 1, 3))
        self._ang_x_r = np.zeros((n, nv, 3))
        self._tmp3 = np.zeros((n, 3))
        self.state = BatchKinematics(
            p_world_tcp=np.zeros((n, 3)),
            R_world_tcp=np.zeros((n, 3, 3)),
            J_world_tcp=np.zeros((n, 6, nv)),
            Jt_batch_last=np.zeros((nv, 6, n)),
            twist=np.zeros((n, 6)),
            Jdot_qdot=np.zeros((n, 6)),
            M=np.zeros((n, nv, nv)),
            mass_factor=MassFactor(model, n),
            bias=np.zeros((n, nv)),
            gravity=np.zeros((n, nv)),
        )

    def update(self) -> BatchKinematics:
        """Refresh and return the state from the batch's current derived fields."""
        s, needs = self.state, self._needs
        ang, lin = self._cdof[:, :, :3], self._cdof[:, :, 3:]
        origin = self._subtree_com[:, 1:2, :]  # O, (n, 1, 3)
        s.p_world_tcp[:] = self._site_xpos[:, self._site]
        s.R_world_tcp.reshape(-1, 9)[:] = self._site_xmat[:, self._site]
        r = np.subtract(s.p_world_tcp[:, None, :], origin, out=self._r)
        J_lin = lin + _cross(ang, r, self._ang_x_r)
        s.J_world_tcp[:, :3, :] = J_lin.transpose(0, 2, 1)
        s.J_world_tcp[:, 3:, :] = ang.transpose(0, 2, 1)

        if TWIST in needs or JDOT_QDOT in needs:
            s.twist[:] = np.matmul(s.J_world_tcp, self._qvel[:, :, None])[:, :, 0]
        if JDOT_QDOT in needs:
            # Spatial acceleration at O from cdof_dot, moved to the tool point, plus the
            # classical term ω × v of the tool point.
            a_spatial = np.matmul(self._fields["cdof_dot"].transpose(0, 2, 1), self._qvel[:, :, None])[
                :, :, 0
            ]
            twist = s.twist
            s.Jdot_qdot[:, :3] = a_spatial[:, 3:] + _cross(a_spatial[:, :3], r[:, 0], self._tmp3)
            s.Jdot_qdot[:, :3] += _cross(twist[:, 3:], twist[:, :3], self._tmp3)
            s.Jdot_qdot[:, 3:] = a_spatial[:, :3]
        if MASS_MATRIX in needs:
            M = s.M.reshape(len(s.M), -1)
            M[:, self._M_lower] = self._fields["M"]
            M[:, self._M_upper] = self._fields["M"]
        if MASS_FACTOR in needs:
            s.mass_factor.update(self._fields["qLD"], self._fields["qLDiagInv"])
        if JACOBIAN_BATCH_LAST in needs:
            s.Jt_batch_last[:] = s.J_world_tcp.transpose(2, 1, 0)
        if BIAS in needs:
            s.bias[:] = self._fields["qfrc_bias"]
        if GRAVITY in needs:
            # z-component of column j of the Jacobian at subtree j's centre of mass.
            r_com = self._subtree_com[:, 1:, :] - origin  # (n, nv, 3)
            jz = lin[:, :, 2] + ang[:, :, 0] * r_com[:, :, 1] - ang[:, :, 1] * r_com[:, :, 0]
            np.multiply(jz, self._subtree_weight, out=s.gravity)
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
