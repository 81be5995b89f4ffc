"""The compiled loop of the controller's own rigid-body model (:mod:`harness.robot.rigid_body`):
forward kinematics, the tool's pose, Jacobian, twist and J̇q̇, the mass matrix, bias and gravity
torques, for a batch of states, from the model's arrays (MuJoCo's conventions)."""

from __future__ import annotations

import numpy as np

from harness.numerics.small_linalg import jit, kernel_cache


@kernel_cache
def model_kernel(nv: int, stamp: int):
    """The evaluation loop of :class:`harness.robot.rigid_body.RigidBodyModel` for an arm of ``nv``
    joints."""

    @jit
    def kernel(
        ids, flags, q, v, body_pos, body_rot, jnt_pos, jnt_axis, z_axis, qpos0, mass, com, inertia, armature,
        tool_pos, tool_rot, gravity, p_out, R_out, J_out, twist_out, jdq_out, M_out, bias_out, g_out,
    ):  # fmt: skip
        want_tool, want_jdq, want_M, want_bias, want_gravity = (
            flags[0],
            flags[1],
            flags[2],
            flags[3],
            flags[4],
        )
        R = np.empty((nv, 3, 3))  # body orientations
        a = np.empty((nv, 3))  # joint anchors
        z = np.empty((nv, 3))  # joint axes
        za = np.empty((nv, 3))  # z_k × a_k
        c = np.empty((nv, 3))  # centres of mass
        Iw = np.empty((nv, 3, 3))  # inertias about the centres of mass, world axes
        w = np.empty((nv, 3))  # angular velocities
        wd = np.empty((nv, 3))  # angular accelerations at q̈ = 0
        al = np.empty((nv, 3))  # accelerations of the anchors at q̈ = 0, gravity included
        Rj = np.empty((3, 3))
        tmp = np.empty(3)
        f = np.zeros(3)
        n = np.zeros(3)
        ptool = np.empty(3)
        pp = np.empty(3)
        w_prev = np.empty(3)
        wd_prev = np.empty(3)
        al_prev = np.empty(3)
        a_prev = np.empty(3)
        cs = np.empty(3)  # subtree first moment Σ m c
        IO = np.empty((3, 3))  # subtree inertia about the world origin
        for s in ids:
            # Forward kinematics, in scalars: the parent's rotation r.. and origin p.
            r00, r01, r02, r10, r11, r12, r20, r21, r22 = 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0
            px = py = pz = 0.0
            for k in range(nv):
                # The body frame before its joint turns: Rb = R_parent body_rot, pb.
                b00, b01, b02 = body_rot[k, 0, 0], body_rot[k, 0, 1], body_rot[k, 0, 2]
                b10, b11, b12 = body_rot[k, 1, 0], body_rot[k, 1, 1], body_rot[k, 1, 2]
                b20, b21, b22 = body_rot[k, 2, 0], body_rot[k, 2, 1], body_rot[k, 2, 2]
                q00 = r00 * b00 + r01 * b10 + r02 * b20
                q01 = r00 * b01 + r01 * b11 + r02 * b21
                q02 = r00 * b02 + r01 * b12 + r02 * b22
                q10 = r10 * b00 + r11 * b10 + r12 * b20
                q11 = r10 * b01 + r11 * b11 + r12 * b21
                q12 = r10 * b02 + r11 * b12 + r12 * b22
                q20 = r20 * b00 + r21 * b10 + r22 * b20
                q21 = r20 * b01 + r21 * b11 + r22 * b21
                q22 = r20 * b02 + r21 * b12 + r22 * b22
                bx, by, bz = body_pos[k, 0], body_pos[k, 1], body_pos[k, 2]
                pbx = px + r00 * bx + r01 * by + r02 * bz
                pby = py + r10 * bx + r11 * by + r12 * bz
                pbz = pz + r20 * bx + r21 * by + r22 * bz
                # The joint's anchor and axis in the world.
                jx, jy, jz = jnt_pos[k, 0], jnt_pos[k, 1], jnt_pos[k, 2]
                ux, uy, uz = jnt_axis[k, 0], jnt_axis[k, 1], jnt_axis[k, 2]
                ax = pbx + q00 * jx + q01 * jy + q02 * jz
                ay = pby + q10 * jx + q11 * jy + q12 * jz
                az = pbz + q20 * jx + q21 * jy + q22 * jz
                zx = q00 * ux + q01 * uy + q02 * uz
                zy = q10 * ux + q11 * uy + q12 * uz
                zz = q20 * ux + q21 * uy + q22 * uz
                a[k, 0], a[k, 1], a[k, 2] = ax, ay, az
                z[k, 0], z[k, 1], z[k, 2] = zx, zy, zz
                za[k, 0] = zy * az - zz * ay
                za[k, 1] = zz * ax - zx * az
                za[k, 2] = zx * ay - zy * ax
                # Turned about the joint axis (body frame) by q - qpos0.
                angle = q[s, k] - qpos0[k]
                ca, sa = np.cos(angle), np.sin(angle)
                if z_axis[k]:
                    # About the body's z axis: R = Rb Rz, two columns combined.
                    r00, r01, r02 = ca * q00 + sa * q01, ca * q01 - sa * q00, q02
                    r10, r11, r12 = ca * q10 + sa * q11, ca * q11 - sa * q10, q12
                    r20, r21, r22 = ca * q20 + sa * q21, ca * q21 - sa * q20, q22
                else:
                    # Rodrigues: R = Rb Rj.
                    t = 1.0 - ca
                    j00, j01, j02 = ca + ux * ux * t, ux * uy * t - uz * sa, ux * uz * t + uy * sa
                    j10, j11, j12 = uy * ux * t + uz * sa, ca + uy * uy * t, uy * uz * t - ux * sa
                    j20, j21, j22 = uz * ux * t - uy * sa, uz * uy * t + ux * sa, ca + uz * uz * t
                    r00 = q00 * j00 + q01 * j10 + q02 * j20
                    r01 = q00 * j01 + q01 * j11 + q02 * j21
                    r02 = q00 * j02 + q01 * j12 + q02 * j22
                    r10 = q10 * j00 + q11 * j10 + q12 * j20
                    r11 = q10 * j01 + q11 * j11 + q12 * j21
                    r12 = q10 * j02 + q11 * j12 + q12 * j22
                    r20 = q20 * j00 + q21 * j10 + q22 * j20
                    r21 = q20 * j01 + q21 * j11 + q22 * j21
                    r22 = q20 * j02 + q21 * j12 + q22 * j22
                R[k, 0, 0], R[k, 0, 1], R[k, 0, 2] = r00, r01, r02
                R[k, 1, 0], R[k, 1, 1], R[k, 1, 2] = r10, r11, r12
                R[k, 2, 0], R[k, 2, 1], R[k, 2, 2] = r20, r21, r22
                # The body origin: the anchor, less the turned anchor offset; the centre of mass.
                px = ax - (r00 * jx + r01 * jy + r02 * jz)
                py = ay - (r10 * jx + r11 * jy + r12 * jz)
                pz = az - (r20 * jx + r21 * jy + r22 * jz)
                cx_, cy_, cz_ = com[k, 0], com[k, 1], com[k, 2]
                c[k, 0] = px + r00 * cx_ + r01 * cy_ + r02 * cz_
                c[k, 1] = py + r10 * cx_ + r11 * cy_ + r12 * cz_
                c[k, 2] = pz + r20 * cx_ + r21 * cy_ + r22 * cz_
                # World inertia R I Rᵀ (symmetric: the lower triangle is mirrored).
                for i in range(3 if want_bias or want_M else 0):
                    for j in range(3):
                        acc = 0.0
                        for m in range(3):
                            acc += R[k, i, m] * inertia[k, m, j]
                        Rj[i, j] = acc  # scratch: R I
                for i in range(3 if want_bias or want_M else 0):
                    for j in range(i + 1):
                        acc = 0.0
                        for m in range(3):
                            acc += Rj[i, m] * R[k, j, m]
                        Iw[k, i, j] = acc
                        Iw[k, j, i] = acc
            pp[0], pp[1], pp[2] = px, py, pz
            if want_tool:
                # The tool pose.
                last = nv - 1
                for i in range(3):
                    acc = pp[i]
                    for j in range(3):
                        acc += R[last, i, j] * tool_pos[j]
                        acc2 = 0.0
                        for m in range(3):
                            acc2 += R[last, i, m] * tool_rot[m, j]
                        R_out[s, i, j] = acc2
                    ptool[i] = acc
                    p_out[s, i] = acc
                # Tool Jacobian and twist.
                for k in range(nv):
                    rx = ptool[0] - a[k, 0]
                    ry = ptool[1] - a[k, 1]
                    rz = ptool[2] - a[k, 2]
                    J_out[s, 0, k] = z[k, 1] * rz - z[k, 2] * ry
                    J_out[s, 1, k] = z[k, 2] * rx - z[k, 0] * rz
                    J_out[s, 2, k] = z[k, 0] * ry - z[k, 1] * rx
                    J_out[s, 3, k] = z[k, 0]
                    J_out[s, 4, k] = z[k, 1]
                    J_out[s, 5, k] = z[k, 2]
                for i in range(6):
                    acc = 0.0
                    for k in range(nv):
                        acc += J_out[s, i, k] * v[s, k]
                    twist_out[s, i] = acc
            if want_jdq or want_bias:
                # Velocities and accelerations at q̈ = 0 (recursive Newton-Euler, forward pass).
                for i in range(3):
                    w_prev[i] = 0.0
                    wd_prev[i] = 0.0
                    a_prev[i] = 0.0
                    al_prev[i] = -gravity[i]
                for k in range(nv):
                    for i in range(3):
                        tmp[i] = a[k, i] - a_prev[i]
                    # ω_{k-1} × d, then ω_{k-1} × (ω_{k-1} × d)
                    cx = w_prev[1] * tmp[2] - w_prev[2] * tmp[1]
                    cy = w_prev[2] * tmp[0] - w_prev[0] * tmp[2]
                    cz = w_prev[0] * tmp[1] - w_prev[1] * tmp[0]
                    al[k, 0] = (
                        al_prev[0]
                        + (wd_prev[1] * tmp[2] - wd_prev[2] * tmp[1])
                        + (w_prev[1] * cz - w_prev[2] * cy)
                    )
                    al[k, 1] = (
                        al_prev[1]
                        + (wd_prev[2] * tmp[0] - wd_prev[0] * tmp[2])
                        + (w_prev[2] * cx - w_prev[0] * cz)
                    )
                    al[k, 2] = (
                        al_prev[2]
                        + (wd_prev[0] * tmp[1] - wd_prev[1] * tmp[0])
                        + (w_prev[0] * cy - w_prev[1] * cx)
                    )
                    vz0, vz1, vz2 = z[k, 0] * v[s, k], z[k, 1] * v[s, k], z[k, 2] * v[s, k]
                    wd[k, 0] = wd_prev[0] + (w_prev[1] * vz2 - w_prev[2] * vz1)
                    wd[k, 1] = wd_prev[1] + (w_prev[2] * vz0 - w_prev[0] * vz2)
                    wd[k, 2] = wd_prev[2] + (w_prev[0] * vz1 - w_prev[1] * vz0)
                    w[k, 0] = w_prev[0] + vz0
                    w[k, 1] = w_prev[1] + vz1
                    w[k, 2] = w_prev[2] + vz2
                    for i in range(3):
                        w_prev[i] = w[k, i]
                        wd_prev[i] = wd[k, i]
                        al_prev[i] = al[k, i]
                        a_prev[i] = a[k, i]
            if want_jdq:
                # The tool's J̇q̇: its acceleration at q̈ = 0, gravity's uniform field taken out.
                rx = ptool[0] - a[last, 0]
                ry = ptool[1] - a[last, 1]
                rz = ptool[2] - a[last, 2]
                w0, w1, w2 = w[last, 0], w[last, 1], w[last, 2]
                cx = w1 * rz - w2 * ry
                cy = w2 * rx - w0 * rz
                cz = w0 * ry - w1 * rx
                jdq_out[s, 0] = (
                    al[last, 0] + gravity[0] + (wd[last, 1] * rz - wd[last, 2] * ry) + (w1 * cz - w2 * cy)
                )
                jdq_out[s, 1] = (
                    al[last, 1] + gravity[1] + (wd[last, 2] * rx - wd[last, 0] * rz) + (w2 * cx - w0 * cz)
                )
                jdq_out[s, 2] = (
                    al[last, 2] + gravity[2] + (wd[last, 0] * ry - wd[last, 1] * rx) + (w0 * cy - w1 * cx)
                )
                jdq_out[s, 3] = wd[last, 0]
                jdq_out[s, 4] = wd[last, 1]
                jdq_out[s, 5] = wd[last, 2]
            # Backward pass: forces and moments about the anchors; subtree composites.
            f[:] = 0.0
            n[:] = 0.0
            ms = 0.0
            cs[:] = 0.0
            IO[:] = 0.0
            for k in range(nv - 1, -1, -1):
                if want_bias:
                    rx = c[k, 0] - a[k, 0]
                    ry = c[k, 1] - a[k, 1]
                    rz = c[k, 2] - a[k, 2]
                    w0, w1, w2 = w[k, 0], w[k, 1], w[k, 2]
                    cx = w1 * rz - w2 * ry
                    cy = w2 * rx - w0 * rz
                    cz = w0 * ry - w1 * rx
                    ac0 = al[k, 0] + (wd[k, 1] * rz - wd[k, 2] * ry) + (w1 * cz - w2 * cy)
                    ac1 = al[k, 1] + (wd[k, 2] * rx - wd[k, 0] * rz) + (w2 * cx - w0 * cz)
                    ac2 = al[k, 2] + (wd[k, 0] * ry - wd[k, 1] * rx) + (w0 * cy - w1 * cx)
                    F0, F1, F2 = mass[k] * ac0, mass[k] * ac1, mass[k] * ac2
                    Iw0 = Iw[k, 0, 0] * w0 + Iw[k, 0, 1] * w1 + Iw[k, 0, 2] * w2
                    Iw1 = Iw[k, 1, 0] * w0 + Iw[k, 1, 1] * w1 + Iw[k, 1, 2] * w2
                    Iw2 = Iw[k, 2, 0] * w0 + Iw[k, 2, 1] * w1 + Iw[k, 2, 2] * w2
                    N0 = (
                        Iw[k, 0, 0] * wd[k, 0]
                        + Iw[k, 0, 1] * wd[k, 1]
                        + Iw[k, 0, 2] * wd[k, 2]
                        + (w1 * Iw2 - w2 * Iw1)
                    )
                    N1 = (
                        Iw[k, 1, 0] * wd[k, 0]
                        + Iw[k, 1, 1] * wd[k, 1]
                        + Iw[k, 1, 2] * wd[k, 2]
                        + (w2 * Iw0 - w0 * Iw2)
                    )
                    N2 = (
                        Iw[k, 2, 0] * wd[k, 0]
                        + Iw[k, 2, 1] * wd[k, 1]
                        + Iw[k, 2, 2] * wd[k, 2]
                        + (w0 * Iw1 - w1 * Iw0)
                    )
                    # Moment of the child's force about this anchor: (a_{k+1} − a_k) × f_{k+1}.
                    if k < nv - 1:
                        dx = a[k + 1, 0] - a[k, 0]
                        dy = a[k + 1, 1] - a[k, 1]
                        dz = a[k + 1, 2] - a[k, 2]
                        n0 = n[0] + (dy * f[2] - dz * f[1])
                        n1 = n[1] + (dz * f[0] - dx * f[2])
                        n2 = n[2] + (dx * f[1] - dy * f[0])
                    else:
                        n0 = n1 = n2 = 0.0
                    n[0] = n0 + N0 + (ry * F2 - rz * F1)
                    n[1] = n1 + N1 + (rz * F0 - rx * F2)
                    n[2] = n2 + N2 + (rx * F1 - ry * F0)
                    f[0] += F0
                    f[1] += F1
                    f[2] += F2
                    bias_out[s, k] = z[k, 0] * n[0] + z[k, 1] * n[1] + z[k, 2] * n[2]
                # Composite of the subtree of joint k.
                ms += mass[k]
                for i in range(3):
                    cs[i] += mass[k] * c[k, i]
                if want_M:
                    c2 = c[k, 0] * c[k, 0] + c[k, 1] * c[k, 1] + c[k, 2] * c[k, 2]
                    for i in range(3):
                        for j in range(3):
                            IO[i, j] += Iw[k, i, j] - mass[k] * c[k, i] * c[k, j]
                        IO[i, i] += mass[k] * c2
                if want_gravity or want_M:
                    # Gravity torque: z_k · ((c_s − m_s a_k) × (−g)).
                    gx = cs[0] - ms * a[k, 0]
                    gy = cs[1] - ms * a[k, 1]
                    gz = cs[2] - ms * a[k, 2]
                    if want_gravity:
                        g_out[s, k] = (
                            z[k, 0] * (gz * gravity[1] - gy * gravity[2])
                            + z[k, 1] * (gx * gravity[2] - gz * gravity[0])
                            + z[k, 2] * (gy * gravity[0] - gx * gravity[1])
                        )
                if want_M:
                    # Column k of M: the wrench of a unit q̈_k on the subtree, about each anchor i ≤ k.
                    zx, zy, zz = z[k, 0], z[k, 1], z[k, 2]
                    # F = z × (c_s − m_s a_k)
                    Fx = zy * gz - zz * gy
                    Fy = zz * gx - zx * gz
                    Fz = zx * gy - zy * gx
                    # N = I_O z − c_s × (z × a_k)
                    ux, uy, uz = za[k, 0], za[k, 1], za[k, 2]
                    Nx = IO[0, 0] * zx + IO[0, 1] * zy + IO[0, 2] * zz - (cs[1] * uz - cs[2] * uy)
                    Ny = IO[1, 0] * zx + IO[1, 1] * zy + IO[1, 2] * zz - (cs[2] * ux - cs[0] * uz)
                    Nz = IO[2, 0] * zx + IO[2, 1] * zy + IO[2, 2] * zz - (cs[0] * uy - cs[1] * ux)
                    for i in range(k + 1):
                        # z_i · (N − a_i × F) = z_i · N − (z_i × a_i) · F
                        value = (
                            z[i, 0] * Nx
                            + z[i, 1] * Ny
                            + z[i, 2] * Nz
                            - (za[i, 0] * Fx + za[i, 1] * Fy + za[i, 2] * Fz)
                        )
                        M_out[s, i, k] = value
                        M_out[s, k, i] = value
                    M_out[s, k, k] += armature[k]

    return kernel
