"""The paper's three torque controllers, each with its static-compliance prediction H(q).

Every controller computes its torques for a whole batch of simulations at once and carries
the compliance ``H`` that maps a tool-point force to the static tool-point deviation,
``ε̂ = H f`` (position only, world frame), so the control law and its prediction stay side by
side. The compliance is a pure function of the mass matrix and the tool Jacobian: the harness
evaluates it on Pinocchio's, independently of the simulator.
"""

from controllers.base import Controller
from controllers.cartesian_ct import CartesianComputedTorque
from controllers.cartesian_qp import CartesianQP
from controllers.jacobian_transpose import JacobianTranspose
from controllers.joint_ct import JointComputedTorque

CONTROLLERS: dict[str, type[Controller]] = {
    JointComputedTorque.name: JointComputedTorque,
    CartesianComputedTorque.name: CartesianComputedTorque,
    JacobianTranspose.name: JacobianTranspose,
    CartesianQP.name: CartesianQP,
}

__all__ = [
    "CONTROLLERS",
    "CartesianComputedTorque",
    "CartesianQP",
    "Controller",
    "JacobianTranspose",
    "JointComputedTorque",
]
