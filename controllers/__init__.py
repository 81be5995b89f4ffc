"""The harness's torque controllers, each with its static-compliance prediction H(q).

Every controller computes its torques for a whole batch of simulations at once. The built-ins
carry the compliance ``H`` that maps a tool-point force to the static tool-point deviation,
``ε̂ = H f`` (position only, world frame), as a formula, so the control law and its prediction
stay side by side; a controller without one gets it computed from its control law
(:mod:`harness.prediction.compliance`). The harness evaluates compliances on Pinocchio's model,
independently of the simulator.

Controllers are registered through the entry-point group ``force_deviation.controllers``
(:mod:`controllers.registry`); :data:`CONTROLLERS` maps every registered name to its class.
"""

from controllers.base import JOINT, REQUIRED, SCALAR, TASK, Controller, Flag, Gain
from controllers.cartesian_ct import CartesianComputedTorque
from controllers.cartesian_qp import CartesianQP
from controllers.jacobian_transpose import JacobianTranspose
from controllers.joint_ct import JointComputedTorque
from controllers.registry import Registry

CONTROLLERS = Registry()

__all__ = [
    "CONTROLLERS",
    "JOINT",
    "REQUIRED",
    "SCALAR",
    "TASK",
    "CartesianComputedTorque",
    "CartesianQP",
    "Controller",
    "Flag",
    "Gain",
    "JacobianTranspose",
    "JointComputedTorque",
]
