"""The simulated robot as it differs from its model: a scenario's ``[plant]`` section.

The controllers and the predictions keep the nominal model (the URDF's), as a user's would;
the plant is what the simulation steps. :class:`Plant` lists every difference:

- joint friction: ``"coulomb"``, dry friction with stiction (``coulomb_nm``) and viscous
  damping (``viscous_nms``), or ``"gaz2019"``, the Panda's identified sigmoid model (zero at
  rest, no stiction; :mod:`harness.simulation.friction`), both scaled by ``friction_scale``;
- rotor inertia (``armature``), known to the controller's model or not (``armature_known``);
- model errors the controller and the predictor do not know: a point payload at the hand
  (``payload_kg`` at ``payload_com_m`` in the tool frame) and scaled link masses and
  inertias (``mass_scale``, one factor or one per link);
- actuation and measurement: torque noise and bias, white noise on the joint positions the
  controller reads, a first-order low-pass on the velocities it reads, a delay of the
  torques, and the plant integrated in substeps.

Every key is declared once in :data:`PLANT_KEYS` (its kind, default, bounds, unit and
meaning): the parser, the resolved scenario and ``scenarios/README.md`` follow that table, so a
new key is one entry there and one field here. Keys left at their defaults stay out of
:meth:`Plant.resolved`: a scenario without a ``[plant]`` section, or with one at its
defaults, has the digest it had before the section existed, and runs the ideal plant.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from dataclasses import dataclass, fields
from typing import Any

import mujoco
import numpy as np

from harness.robot.model import TCP_SITE

FRICTION_MODELS = ("none", "coulomb", "gaz2019")
# "off": a joint that leaves its range excludes the episode (``joint_limit``); "stop": the
# model's joint stops hold it at its limit (MuJoCo's joint-range constraints).
JOINT_LIMITS = ("off", "stop")
# The stream of the plant's noise in the scenario's seed (the configurations use the seed
# itself, the interior box forces stream 1).
PLANT_NOISE_STREAM = 2


@dataclass(frozen=True)
class PlantKey:
    """How one ``[plant]`` key is read.

    Attributes:
        kind: ``choice`` (one of ``choices``), ``joint`` (a number or one per joint),
            ``number``, ``integer``, ``bool``, ``vector3`` (3 numbers) or ``optional`` (a
            number, absent by default).
        default: the value when the key is absent (a joint value as its scalar).
        minimum: the smallest value allowed, or None.
        strict: the minimum itself is excluded.
        maximum: the largest value allowed (a bound on what can be meant), or None.
        why_maximum: the reason for the maximum, for the message and the documentation.
        unit: the unit, for messages and the documentation.
        choices: the allowed values of a ``choice``.
    """

    kind: str
    default: Any
    minimum: float | None = None
    strict: bool = False
    unit: str = ""
    choices: tuple[str, ...] = ()
    maximum: float | None = None
    why_maximum: str = ""


PLANT_KEYS: dict[str, PlantKey] = {
    "friction": PlantKey("choice", "none", choices=FRICTION_MODELS),
    "coulomb_nm": PlantKey("joint", 0.0, minimum=0.0, unit="N·m"),
    "viscous_nms": PlantKey("joint", 0.0, minimum=0.0, unit="N·m·s/rad"),
    "friction_scale": PlantKey("number", 1.0, minimum=0.0),
    "armature": PlantKey("joint", 0.0, minimum=0.0, unit="kg·m²"),
    "armature_known": PlantKey("bool", False),
    "payload_kg": PlantKey("number", 0.0, minimum=0.0, unit="kg"),
    "payload_com_m": PlantKey("vector3", (0.0, 0.0, 0.0), unit="m"),
    "mass_scale": PlantKey("joint", 1.0, minimum=0.0, strict=True),
    "torque_noise_nm": PlantKey("joint", 0.0, minimum=0.0, unit="N·m"),
    "torque_bias_nm": PlantKey("joint", 0.0, unit="N·m"),
    "joint_noise_rad": PlantKey("joint", 0.0, minimum=0.0, unit="rad"),
    "velocity_filter_hz": PlantKey("optional", None, minimum=0.0, strict=True, unit="Hz"),
    # A delay of a second at 1 kHz is past any torque loop's stability; the delay line holds
    # one torque per step of it for every simulation.
    "control_delay_steps": PlantKey(
        "integer", 0, minimum=0, maximum=1000, why_maximum="1 s at 1 kHz: a longer delay cannot be meant"
    ),
    # 100 substeps integrate at 10 µs for a 1 kHz loop, and cost 100 times the plain step.
    "physics_substeps": PlantKey(
        "integer", 1, minimum=1, maximum=100, why_maximum="10 µs steps at 1 kHz, 100 times the cost"
    ),
    "joint_limits": PlantKey("choice", "off", choices=JOINT_LIMITS),
}


@dataclass(frozen=True)
class Plant:
    """The plant's differences from the model; the defaults are the ideal plant.

    Attributes:
        friction: ``"none"``, ``"coulomb"`` or ``"gaz2019"``.
        coulomb_nm: Coulomb (dry) friction torque of each joint, with stiction [N·m], (nv,)
            or a scalar for all; used by ``"coulomb"``.
        viscous_nms: viscous friction of each joint [N·m·s/rad]; used by ``"coulomb"``.
        friction_scale: factor on the friction model in force.
        armature: rotor inertia of each joint, added to the plant's M [kg·m²].
        armature_known: whether the controller's model (and the predictor) include it.
        payload_kg: a point mass at the hand, unknown to the controller [kg].
        payload_com_m: its position in the tool frame, from the tool point [m].
        mass_scale: factor on each link's mass and inertia (one for all, or one per link),
            unknown to the controller.
        torque_noise_nm: standard deviation of white noise on each applied torque [N·m].
        torque_bias_nm: constant offset of each applied torque [N·m].
        joint_noise_rad: standard deviation of white noise on each joint position the
            controller reads [rad].
        velocity_filter_hz: cut-off of a first-order low-pass on the joint velocities the
            controller reads [Hz]; None: unfiltered.
        control_delay_steps: the torque applied at a step is the one computed from the state
            this many control steps earlier.
        physics_substeps: the plant is integrated at dt / n, each control torque held for the
            n substeps.
        joint_limits: ``"off"`` (a joint leaving its range excludes the episode) or ``"stop"``
            (the joint stops hold it at its limit).
    """

    friction: str = "none"
    coulomb_nm: float | tuple[float, ...] = 0.0
    viscous_nms: float | tuple[float, ...] = 0.0
    friction_scale: float = 1.0
    armature: float | tuple[float, ...] = 0.0
    armature_known: bool = False
    payload_kg: float = 0.0
    payload_com_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    mass_scale: float | tuple[float, ...] = 1.0
    torque_noise_nm: float | tuple[float, ...] = 0.0
    torque_bias_nm: float | tuple[float, ...] = 0.0
    joint_noise_rad: float | tuple[float, ...] = 0.0
    velocity_filter_hz: float | None = None
    control_delay_steps: int = 0
    physics_substeps: int = 1
    joint_limits: str = "off"

    @property
    def stops(self) -> bool:
        """Whether joint stops hold the joints at their limits."""
        return self.joint_limits == "stop"

    def resolved(self) -> dict[str, Any]:
        """The keys that differ from their defaults (JSON-ready); empty for the ideal plant
        written out in full."""
        out: dict[str, Any] = {}
        for name, key in PLANT_KEYS.items():
            value = getattr(self, name)
            if value != key.default:
                out[name] = list(value) if isinstance(value, tuple) else value
        return out

    def joint(self, name: str, nv: int) -> np.ndarray:
        """A per-joint key as an array of ``nv`` values."""
        value = np.asarray(getattr(self, name), dtype=float)
        return np.full(nv, float(value)) if value.ndim == 0 else value.copy()

    def coulomb_torque(self, nv: int) -> np.ndarray:
        """The dry-friction bound of each joint in force [N·m]: zero unless ``coulomb``."""
        if self.friction != "coulomb":
            return np.zeros(nv)
        return self.joint("coulomb_nm", nv) * self.friction_scale

    def viscous(self, nv: int) -> np.ndarray:
        """The viscous friction of each joint in force [N·m·s/rad]: zero unless ``coulomb``."""
        if self.friction != "coulomb":
            return np.zeros(nv)
        return self.joint("viscous_nms", nv) * self.friction_scale

    @property
    def sigmoid_friction(self) -> bool:
        """Whether the Gaz et al. sigmoid friction acts."""
        return self.friction == "gaz2019" and self.friction_scale > 0

    @property
    def noisy(self) -> bool:
        """Whether any noise acts (then statics are window means, see
        :mod:`harness.simulation.lockstep`)."""
        return bool(
            np.any(np.asarray(self.torque_noise_nm) > 0) or np.any(np.asarray(self.joint_noise_rad) > 0)
        )

    def model_changes(self, nv: int) -> bool:
        """Whether the plant's MuJoCo model differs from the nominal one."""
        return bool(
            self.viscous(nv).any()
            or self.joint("armature", nv).any()
            or self.payload_kg > 0
            or np.any(self.joint("mass_scale", nv) != 1.0)
            or self.physics_substeps > 1
        )

    def controller_view_differs(self, nv: int) -> bool:
        """Whether what the controller computes from its model at its measurements differs
        from the plant's own fields at its true state beyond an unknown armature (which is
        taken off M's diagonal): mass errors, joint noise or a velocity filter."""
        return bool(
            self.payload_kg > 0
            or np.any(self.joint("mass_scale", nv) != 1.0)
            or np.any(self.joint("joint_noise_rad", nv) > 0)
            or self.velocity_filter_hz is not None
        )

    def is_ideal(self, nv: int) -> bool:
        """Whether the plant is the model: no effect at all (the step loop then runs exactly
        as without a ``[plant]`` section)."""
        return not (
            self.model_changes(nv)
            or self.controller_view_differs(nv)
            or self.coulomb_torque(nv).any()
            or self.sigmoid_friction
            or np.any(self.joint("torque_noise_nm", nv) > 0)
            or np.any(self.joint("torque_bias_nm", nv) != 0)
            or self.control_delay_steps > 0
        )

    def predictor_armature(self, nv: int) -> np.ndarray:
        """The armature in the controller's and the predictor's model [kg·m²]: the plant's
        when known, else none."""
        return self.joint("armature", nv) if self.armature_known else np.zeros(nv)


IDEAL_PLANT = Plant()


def parse_plant(table: dict[str, Any], nv: int, robot: str, error: Callable[[str, str], Exception]) -> Plant:
    """A :class:`Plant` from a scenario's ``[plant]`` table.

    Args:
        table: the table's keys and values.
        nv: the robot's joints (the length of per-joint values).
        robot: the robot's name, for the messages.
        error: makes the exception for a key (``plant.<key>``) and a problem.

    Raises:
        Whatever ``error`` makes: an unknown key, a wrong type, a value out of range (negative
            friction or noise), an unknown friction model, a per-joint list of the wrong length.
    """
    unknown = [k for k in table if k not in PLANT_KEYS]
    if unknown:
        raise error(f"plant.{unknown[0]}", f"unknown key; allowed here: {', '.join(PLANT_KEYS)}")
    values = {name: _value(name, table[name], nv, robot, error) for name in table}
    plant = Plant(**values)
    if plant.friction == "gaz2019" and robot != "panda":
        raise error(
            "plant.friction", f"'gaz2019' is the Franka Panda's identified model; the robot is {robot}"
        )
    return plant


def _number(name: str, value: Any, spec: PlantKey, error: Callable[[str, str], Exception]) -> float:
    full = f"plant.{name}"
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise error(full, f"must be a number{f' [{spec.unit}]' if spec.unit else ''}, got {value!r}")
    if spec.minimum is not None and (value < spec.minimum or (spec.strict and value == spec.minimum)):
        raise error(full, f"must be {'>' if spec.strict else '>='} {spec.minimum:g}, got {value!r}")
    return float(value)


def _value(name: str, value: Any, nv: int, robot: str, error: Callable[[str, str], Exception]) -> Any:
    spec = PLANT_KEYS[name]
    full = f"plant.{name}"
    if spec.kind == "choice":
        if value not in spec.choices:
            raise error(full, f"unknown value {value!r}; allowed: {', '.join(spec.choices)}")
        return value
    if spec.kind == "bool":
        if not isinstance(value, bool):
            raise error(full, f"must be true or false, got {value!r}")
        return value
    if spec.kind == "integer":
        if isinstance(value, bool) or not isinstance(value, int):
            raise error(full, f"must be an integer, got {value!r}")
        if spec.minimum is not None and value < spec.minimum:
            raise error(full, f"must be >= {spec.minimum:g}, got {value!r}")
        if spec.maximum is not None and value > spec.maximum:
            raise error(full, f"must be <= {spec.maximum:g} ({spec.why_maximum}), got {value!r}")
        return value
    if spec.kind == "vector3":
        if not isinstance(value, list) or len(value) != 3:
            raise error(full, f"must be 3 numbers [{spec.unit}], got {value!r}")
        return tuple(_number(name, v, spec, error) for v in value)
    if spec.kind == "joint":
        if isinstance(value, list):
            if len(value) != nv:
                raise error(
                    full,
                    f"must be a number or a list of {nv} numbers (one per joint: {robot} has {nv}), "
                    f"got {len(value)} values",
                )
            return tuple(_number(name, v, spec, error) for v in value)
        return _number(name, value, spec, error)
    return _number(name, value, spec, error)  # number, optional


assert set(PLANT_KEYS) == {f.name for f in fields(Plant)}, "PLANT_KEYS and Plant must list the same keys"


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
