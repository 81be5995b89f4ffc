"""Tool-point kinematics and dynamics terms of a whole batch, read from MuJoCo's derived fields.

Everything here is vectorised over the simulations of a ``mujoco.batch.Batch`` (leading axis
``n``) and assumes a serial chain: dof ``j`` moves body ``j + 1`` and every dof is an
ancestor of the tool site. MuJoCo expresses the motion axes ``cdof`` (angular; linear) at the
subtree centre of mass of the chain's root body, ``O`` below; the Jacobian of a world point
``p`` is then ``[cdof_lin + cdof_ang x (p - O); cdof_ang]``. A model of several arms (a scene
whose trees are the arms and the objects they hold) is read one arm at a time: the reader is
given the arm's dof range, whose dof ``j`` moves the arm's body ``b0 + j``, and reads that
block of every field, with ``O`` at the subtree centre of mass of the arm's own root body. The
arms' trees are separate, so the mass matrix is block-diagonal and the block is the arm's own;
the forces that close a chain (equality constraints) are in none of the fields read here.
The reading runs in one compiled loop over the simulations
(:mod:`harness.numerics.small_linalg`), over all of them or over the ones still running.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import mujoco.batch
import numpy as np

from harness.numerics.small_linalg import jit, kernel_cache

# What a controller may ask the reader for, beyond the tool pose and Jacobian.
JDOT_QDOT = "jdot_qdot"
MASS_MATRIX = "mass_matrix"
GRAVITY = "gravity"
BIAS = "bias"
TWIST = "twist"
NEEDS = frozenset((JDOT_QDOT, MASS_MATRIX, GRAVITY, BIAS, TWIST))


@dataclass
class BatchKinematics:
    """Preallocated arrays of one control step, (n, ...) each, refreshed by
    :meth:`KinematicsReader.update`. Only the fields the reader was asked for are kept
    current; the others stay zero.

    Attributes:
        p_world_tcp: tool-point position [m], (n, 3).
        R_world_tcp: tool orientation, (n, 3, 3).
        J_world_tcp: world-aligned tool Jacobian, linear rows first [m/rad; 1], (n, 6, nv).
        twist: tool twist J q̇ [m/s; rad/s], (n, 6).
        Jdot_qdot: classical tool acceleration at zero joint acceleration, J̇q̇ [m/s²; rad/s²],
            (n, 6).
        M: joint-space inertia [kg·m²], (n, nv, nv).
        bias: Coriolis, centrifugal and gravity torques h + g [N·m], (n, nv).
        gravity: gravity torques g [N·m], (n, nv).
    """

    p_world_tcp: np.ndarray
    R_world_tcp: np.ndarray
    J_world_tcp: np.ndarray
    twist: np.ndarray
    Jdot_qdot: np.ndarray
    M: np.ndarray
    bias: np.ndarray
    gravity: np.ndarray

    @classmethod
    def zeros(cls, n: int, nv: int) -> BatchKinematics:
        """Arrays for ``n`` simulations of an arm of ``nv`` joints."""
        return cls(
            p_world_tcp=np.zeros((n, 3)),
            R_world_tcp=np.zeros((n, 3, 3)),
            J_world_tcp=np.zeros((n, 6, nv)),
            twist=np.zeros((n, 6)),
            Jdot_qdot=np.zeros((n, 6)),
            M=np.zeros((n, nv, nv)),
            bias=np.zeros((n, nv)),
            gravity=np.zeros((n, nv)),
        )


class KinematicsReader:
    """Reads :class:`BatchKinematics` out of a batch's bound fields; ids resolved once.

    Args:
        model: the arm.
        batch: the batch whose fields are read.
        site: the tool site.
        needs: the optional fields to compute (see :data:`NEEDS`).
        dofs: the arm's dofs in a model of several trees, consecutive; all of the model's when
            None (a model of one arm).
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        batch: mujoco.batch.Batch,
        site: str,
        needs: frozenset[str] = NEEDS,
        *,
        dofs: range | None = None,
    ) -> None:
        n = batch.nsim
        dofs = range(model.nv) if dofs is None else dofs
        nv, dof0 = len(dofs), dofs.start
        body0 = int(model.dof_bodyid[dof0]) if nv else 1
        if dofs.step != 1 or not np.array_equal(
            model.dof_bodyid[dofs.start : dofs.stop], np.arange(body0, body0 + nv)
        ):
            raise ValueError("KinematicsReader expects a serial chain with one dof per body")
        if np.any(model.body_parentid[body0 + 1 : body0 + nv] != np.arange(body0, body0 + nv - 1)):
            raise ValueError("KinematicsReader expects a serial chain: each dof's body the child of the last")
        self._blocks = np.array([dof0, body0, model.body_rootid[body0]], dtype=np.int64)
        unknown = set(needs) - NEEDS
        if unknown:
            raise ValueError(f"unknown kinematics fields {sorted(unknown)}; available: {sorted(NEEDS)}")
        if np.any(model.opt.gravity[:2]):
            raise ValueError("KinematicsReader expects gravity along -z")
        self._flags = np.array([need in needs for need in (TWIST, JDOT_QDOT, MASS_MATRIX, BIAS, GRAVITY)])
        self._flags[0] |= self._flags[1]  # J̇q̇ needs the twist
        self._site = model.site(site).id
        self._all = np.arange(n)
        self._qpos = batch.bind("qpos")
        self._qvel = batch.bind("qvel")
        self._no_state = np.zeros((0, nv))
        self._cdof = batch.bind("cdof")
        self._subtree_com = batch.bind("subtree_com")
        self._site_xpos = batch.bind("site_xpos")
        self._site_xmat = batch.bind("site_xmat")
        # Bind only what is needed: every bound output is copied out after each step. What is
        # not is zeros, read-only as the bound fields are, so that the kernel sees the same
        # types whatever the needs, and is compiled once.
        self._cdof_dot = batch.bind("cdof_dot") if JDOT_QDOT in needs else _read_only((n, model.nv, 6))
        self._qM = batch.bind("M") if MASS_MATRIX in needs else _read_only((n, model.nM))
        self._qfrc_bias = batch.bind("qfrc_bias") if BIAS in needs else _read_only((n, model.nv))
        # Sparse lower-triangular M: (row, col) of each stored value, the arm's block only.
        rows = np.repeat(np.arange(model.nv), model.M_rownnz)
        self._M_index = np.flatnonzero((rows >= dofs.start) & (rows < dofs.stop))
        self._M_rows = rows[self._M_index] - dof0
        self._M_cols = model.M_colind[self._M_index] - dof0
        # Gravity torque of dof j: the weight of the subtree it carries, vertical [N].
        self._subtree_weight = model.body_subtreemass[body0 : body0 + nv] * -model.opt.gravity[2]
        self._kernel = _reader_kernel(nv)
        self.state = BatchKinematics.zeros(n, nv)

    def update(
        self, ids: np.ndarray | None = None, state_out: tuple[np.ndarray, np.ndarray] | None = None
    ) -> BatchKinematics:
        """Refresh and return the state from the batch's current derived fields.

        Args:
            ids: the simulations to refresh (the others keep their values); all when None.
            state_out: C-ordered (n, k) arrays given the first k coordinates of the batch's
                ``qpos`` and ``qvel`` for the same simulations, in the same pass over the batch
                (a driver's copy of the state for its controller); None: none.
        """
        s = self.state
        q_out, v_out = (self._no_state, self._no_state) if state_out is None else state_out
        self._kernel(
            self._all if ids is None else ids,
            self._flags,
            self._blocks,
            self._site,
            self._qvel,
            self._cdof,
            self._cdof_dot,
            self._subtree_com,
            self._site_xpos,
            self._site_xmat,
            self._qM,
            self._M_index,
            self._M_rows,
            self._M_cols,
            self._qfrc_bias,
            self._subtree_weight,
            s.p_world_tcp,
            s.R_world_tcp,
            s.J_world_tcp,
            s.twist,
            s.Jdot_qdot,
            s.M,
            s.bias,
            s.gravity,
            self._qpos,
            q_out,
            v_out,
        )
        return s


def _read_only(shape: tuple[int, ...]) -> np.ndarray:
    """Zeros that cannot be written, as a batch's bound outputs."""
    zeros = np.zeros(shape)
    zeros.setflags(write=False)
    return zeros


def kinematics_at(
    model: mujoco.MjModel, q: np.ndarray, qdot: np.ndarray | None = None, site: str = "tcp"
) -> BatchKinematics:
    """The kinematics of configurations q [rad] (n, nv) at velocities ``qdot`` [rad/s] (at
    rest when None), every field, read through a batch of their own (for checks and
    benchmarks; a simulation reads its own batch)."""
    batch = mujoco.batch.Batch(model, len(q), 1, persistent=True)
    reader = KinematicsReader(model, batch, site)
    batch.bind("qpos")[:] = q
    batch.bind("qvel")[:] = 0.0 if qdot is None else qdot
    batch.forward(stage=mujoco.mjtStage.mjSTAGE_VEL)
    return reader.update()


@kernel_cache
def _reader_kernel(nv: int, stamp: int):
    """The reading loop for an arm of ``nv`` joints (see :class:`KinematicsReader`): ``blocks``
    holds the arm's first dof, first body and root body."""

    @jit
    def kernel(
        ids, flags, blocks, site, qvel, cdof, cdof_dot, subtree_com, site_xpos, site_xmat, qM, M_index,
        M_rows, M_cols, qfrc_bias, subtree_weight, p, R, J, twist, jdq, M, bias, gravity, qpos, q_out,
        v_out,
    ):  # fmt: skip
        _ = stamp  # keys the disk cache to the inlined routines' sources
        d0, b0, root = blocks[0], blocks[1], blocks[2]
        want_twist, want_jdq, want_M, want_bias, want_gravity = (
            flags[0],
            flags[1],
            flags[2],
            flags[3],
            flags[4],
        )
        r = np.empty(3)
        a = np.empty(6)
        copy_state = q_out.shape[0] > 0
        for s in ids:
            if copy_state:
                for j in range(q_out.shape[1]):
                    q_out[s, j] = qpos[s, j]
                    v_out[s, j] = qvel[s, j]
            for i in range(3):
                p[s, i] = site_xpos[s, site, i]
                r[i] = p[s, i] - subtree_com[s, root, i]  # the tool point from O
                for j in range(3):
                    R[s, i, j] = site_xmat[s, site, 3 * i + j]
            for j in range(nv):
                wx, wy, wz = cdof[s, d0 + j, 0], cdof[s, d0 + j, 1], cdof[s, d0 + j, 2]
                J[s, 0, j] = cdof[s, d0 + j, 3] + wy * r[2] - wz * r[1]
                J[s, 1, j] = cdof[s, d0 + j, 4] + wz * r[0] - wx * r[2]
                J[s, 2, j] = cdof[s, d0 + j, 5] + wx * r[1] - wy * r[0]
                J[s, 3, j] = wx
                J[s, 4, j] = wy
                J[s, 5, j] = wz
            if want_twist:
                for i in range(6):
                    acc = 0.0
                    for j in range(nv):
                        acc += J[s, i, j] * qvel[s, d0 + j]
                    twist[s, i] = acc
            if want_jdq:
                # Spatial acceleration at O from cdof_dot, moved to the tool point, plus the
                # classical term ω × v of the tool point.
                for i in range(6):
                    acc = 0.0
                    for j in range(nv):
                        acc += cdof_dot[s, d0 + j, i] * qvel[s, d0 + j]
                    a[i] = acc
                w0, w1, w2 = twist[s, 3], twist[s, 4], twist[s, 5]
                v0, v1, v2 = twist[s, 0], twist[s, 1], twist[s, 2]
                jdq[s, 0] = a[3] + a[1] * r[2] - a[2] * r[1] + w1 * v2 - w2 * v1
                jdq[s, 1] = a[4] + a[2] * r[0] - a[0] * r[2] + w2 * v0 - w0 * v2
                jdq[s, 2] = a[5] + a[0] * r[1] - a[1] * r[0] + w0 * v1 - w1 * v0
                jdq[s, 3] = a[0]
                jdq[s, 4] = a[1]
                jdq[s, 5] = a[2]
            if want_M:
                for k in range(len(M_rows)):
                    M[s, M_rows[k], M_cols[k]] = qM[s, M_index[k]]
                    M[s, M_cols[k], M_rows[k]] = qM[s, M_index[k]]
            if want_bias:
                for j in range(nv):
                    bias[s, j] = qfrc_bias[s, d0 + j]
            if want_gravity:
                # z-component of column j of the Jacobian at subtree j's centre of mass.
                for j in range(nv):
                    rx = subtree_com[s, b0 + j, 0] - subtree_com[s, root, 0]
                    ry = subtree_com[s, b0 + j, 1] - subtree_com[s, root, 1]
                    gravity[s, j] = (
                        cdof[s, d0 + j, 5] + cdof[s, d0 + j, 0] * ry - cdof[s, d0 + j, 1] * rx
                    ) * subtree_weight[j]

    return kernel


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
