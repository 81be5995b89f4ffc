"""The plant's MuJoCo model: the nominal model with a scenario's ``[plant]``
(:class:`harness.scenario.plant.Plant`) applied where MuJoCo models it; the rest (dry and
sigmoid friction, noise, delay) acts in the step loop (:mod:`harness.simulation.plant_loop`)."""

from __future__ import annotations

import functools

import mujoco
import numpy as np

from harness.robot.model import TCP_SITE
from harness.scenario.plant import Plant


def plant_model(nominal: mujoco.MjModel, plant: Plant) -> mujoco.MjModel:
    """The MuJoCo model of the plant: a copy of the nominal model with the plant's viscous
    friction (joint damping, integrated implicitly by MuJoCo's Euler), armature, masses and
    payload, and time step dt / ``physics_substeps``. Dry and sigmoid friction, noise and
    delay act in the step loop (:mod:`harness.simulation.plant_loop`), not here.

    Mass changes keep each link's centre of mass: a link scaled by s has s times its mass and
    its inertia. The payload is a point mass on the tool's body; that body's mass, centre of
    mass and inertia become those of the pair (parallel-axis theorem), re-diagonalised as
    MuJoCo stores them.
    """
    return _plant_model(nominal, plant)


@functools.cache
def _plant_model(nominal: mujoco.MjModel, plant: Plant) -> mujoco.MjModel:
    model = nominal.__copy__()
    nv = model.nv
    model.opt.timestep = nominal.opt.timestep / plant.physics_substeps
    model.dof_damping[:] = plant.viscous(nv)
    model.dof_armature[:] = nominal.dof_armature + plant.joint("armature", nv)
    bodies = model.dof_bodyid
    scale = plant.joint("mass_scale", nv)
    model.body_mass[bodies] *= scale
    model.body_inertia[bodies] *= scale[:, None]
    if plant.payload_kg > 0:
        site = model.site(TCP_SITE).id
        body = model.site_bodyid[site]
        R_site = np.zeros(9)
        mujoco.mju_quat2Mat(R_site, model.site_quat[site])
        point = model.site_pos[site] + R_site.reshape(3, 3) @ np.asarray(plant.payload_com_m)
        _add_point_mass(model, body, plant.payload_kg, point)
    mujoco.mj_setConst(model, mujoco.MjData(model))
    return model


def _add_point_mass(model: mujoco.MjModel, body: int, mass: float, point: np.ndarray) -> None:
    """Merge a point mass at ``point`` (body frame) [kg, m] into a body's inertia."""
    m0, c0 = model.body_mass[body], model.body_ipos[body].copy()
    flat = np.zeros(9)
    mujoco.mju_quat2Mat(flat, model.body_iquat[body])
    R = flat.reshape(3, 3)
    I0 = R @ np.diag(model.body_inertia[body]) @ R.T  # about c0, body axes
    m = m0 + mass
    c = (m0 * c0 + mass * point) / m

    def shift(mass_i: float, r: np.ndarray) -> np.ndarray:
        return mass_i * (r @ r * np.eye(3) - np.outer(r, r))

    inertia = I0 + shift(m0, c0 - c) + shift(mass, point - c)
    moments, axes = np.linalg.eigh(inertia)
    if np.linalg.det(axes) < 0:
        axes[:, 0] *= -1.0
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, np.ascontiguousarray(axes).reshape(-1))
    model.body_mass[body] = m
    model.body_ipos[body] = c
    model.body_iquat[body] = quat
    model.body_inertia[body] = moments
