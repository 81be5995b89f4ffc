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

Every key is declared once in :data:`PLANT_KEYS` (a :class:`~harness.scenario.validator.Key`:
its kind, default, bounds and unit): the validator, the resolved scenario and
``scenarios/README.md`` follow that table, so a new key is one entry there and one field here.
Keys left at their defaults stay out of :meth:`Plant.resolved`: a scenario without a
``[plant]`` section, or with one at its defaults, has the digest it had before the section
existed, and runs the ideal plant.

The plant's MuJoCo model is :mod:`harness.simulation.plant`'s; what a closed chain's arms may
set (:func:`check_chain_plant`) is here, checked when the scenario is read.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from harness.errors import HarnessError
from harness.scenario.validator import Key, read

FRICTION_MODELS = ("none", "coulomb", "gaz2019")
# "off": a joint that leaves its range excludes the episode (``joint_limit``); "stop": the
# model's joint stops hold it at its limit (MuJoCo's joint-range constraints).
JOINT_LIMITS = ("off", "stop")
# The stream of the plant's noise in the scenario's seed (the configurations use the seed
# itself, the interior box forces stream 1).
PLANT_NOISE_STREAM = 2


PLANT_KEYS: dict[str, Key] = {
    "friction": Key("choice", "none", choices=FRICTION_MODELS),
    "coulomb_nm": Key("joint", 0.0, minimum=0.0, unit="N·m"),
    "viscous_nms": Key("joint", 0.0, minimum=0.0, unit="N·m·s/rad"),
    "friction_scale": Key("number", 1.0, minimum=0.0),
    "armature": Key("joint", 0.0, minimum=0.0, unit="kg·m²"),
    "armature_known": Key("bool", False),
    "payload_kg": Key("number", 0.0, minimum=0.0, unit="kg"),
    "payload_com_m": Key(
        "vector", (0.0, 0.0, 0.0), unit="m", length=3, wrong="must be 3 numbers [m], got {value!r}"
    ),
    "mass_scale": Key("joint", 1.0, minimum=0.0, strict=True),
    "torque_noise_nm": Key("joint", 0.0, minimum=0.0, unit="N·m"),
    "torque_bias_nm": Key("joint", 0.0, unit="N·m"),
    "joint_noise_rad": Key("joint", 0.0, minimum=0.0, unit="rad"),
    "velocity_filter_hz": Key("optional", None, minimum=0.0, strict=True, unit="Hz"),
    # A delay of a second at 1 kHz is past any torque loop's stability; the delay line holds
    # one torque per step of it for every simulation.
    "control_delay_steps": Key(
        "integer", 0, minimum=0, maximum=1000, why_maximum="1 s at 1 kHz: a longer delay cannot be meant"
    ),
    # 100 substeps integrate at 10 µs for a 1 kHz loop, and cost 100 times the plain step.
    "physics_substeps": Key(
        "integer", 1, minimum=1, maximum=100, why_maximum="10 µs steps at 1 kHz, 100 times the cost"
    ),
    "joint_limits": Key("choice", "off", choices=JOINT_LIMITS),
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
            friction or noise), an unknown friction model, a per-joint list of the wrong length
            (:func:`harness.scenario.validator.read` on :data:`PLANT_KEYS`).
    """
    plant = Plant(**read(table, "plant", PLANT_KEYS, error, nv=nv, robot=robot))
    if plant.friction == "gaz2019" and robot != "panda":
        raise error(
            "plant.friction", f"'gaz2019' is the Franka Panda's identified model; the robot is {robot}"
        )
    return plant


assert set(PLANT_KEYS) == {f.name for f in fields(Plant)}, "PLANT_KEYS and Plant must list the same keys"


# The [plant] keys a closed chain's arms may set.
CHAIN_PLANT_KEYS = (
    "friction",
    "coulomb_nm",
    "viscous_nms",
    "friction_scale",
    "torque_noise_nm",
    "torque_bias_nm",
    "control_delay_steps",
    "physics_substeps",
    "joint_limits",
)


class ChainPlantError(HarnessError):
    """A plant a scene of several arms cannot run yet: the message names the arm and the key."""


def check_chain_plant(plants: Sequence[Plant]) -> None:
    """Refuse what a closed chain's plant does not have (see the module), and substeps that
    differ between arms.

    Raises:
        ChainPlantError: naming the arm (``arms[i].plant.<key>``) and why.
    """
    for i, plant in enumerate(plants):
        for key in plant.resolved():
            if key not in CHAIN_PLANT_KEYS:
                raise ChainPlantError(
                    f"arms[{i}].plant.{key}: not available for arms holding an object yet "
                    f"(available: {', '.join(CHAIN_PLANT_KEYS)})"
                )
    substeps = {plant.physics_substeps for plant in plants}
    if len(substeps) > 1:
        raise ChainPlantError(
            f"arms[*].plant.physics_substeps: the arms share one physics step, got {sorted(substeps)}"
        )
