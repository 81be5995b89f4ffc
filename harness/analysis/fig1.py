"""The paper's Fig. 1 (``paper-fig1``), deviation polytopes of the three controllers at its two
configurations, redrawn from this harness's Panda and predictions.

The paper (section IV-A): a unit cube of input forces, joint gains K_Pq = diag(1, ..., 7) for
``joint_ct``, K_Px = diag(1, 2, 3) for ``cartesian_ct`` and K_Px = I₃ for
``jacobian_transpose``, at q = [1.91, 1.08, -0.13, -1.18, 0.03, 2.19, 1.87] (first row) and
[-2.21, -1.64, -0.35, -1.81, -1.64, 1.67, 0.95] (second row). The unit cube is read as
|f_i| ≤ 1 N on each world axis (a cube of side 2 N; a side of 1 N divides each volume by 8
and each deviation by 2). The rotational gains of the Cartesian controllers do not enter the
3 × 3 position compliance; they are set to 1.

It writes a 2 × 3 grid of 3-D polytopes (axes in metres, each panel with its volume and
largest deviation) and prints the same figures, or one JSON object with ``--json``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from controllers import CONTROLLERS
from harness.numerics.box import Box
from harness.prediction.dynamics import PinocchioDynamics
from harness.prediction.polytopes import Zonotopes, zonotopes
from harness.robot.model import load_robot

CONFIGURATIONS = (
    (1.91, 1.08, -0.13, -1.18, 0.03, 2.19, 1.87),
    (-2.21, -1.64, -0.35, -1.81, -1.64, 1.67, 0.95),
)
GAINS: dict[str, dict[str, list[float]]] = {
    "joint_ct": {"kp": [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0]},
    "cartesian_ct": {"kp": [1.0, 2.0, 3.0, 1.0, 1.0, 1.0]},
    "jacobian_transpose": {"kp": [1.0, 1.0, 1.0, 1.0, 1.0, 1.0]},
}
FORCE_BOX = Box.symmetric([1.0, 1.0, 1.0])  # [N]
DEFAULT_OUT = Path("results") / "fig1" / "fig1-polytopes.png"


@dataclass(frozen=True)
class Fig1Panel:
    """One panel of Fig. 1.

    Attributes:
        configuration: its row, 0 or 1.
        controller: its controller.
        kp: the gains.
        polytope: the deviation polytope (a batch of one) [m].
    """

    configuration: int
    controller: str
    kp: list[float]
    polytope: Zonotopes

    def figures(self) -> dict[str, object]:
        """Its numbers, JSON-ready: volume [m³], largest deviation [m], direction, vertices [m]."""
        norm, vertex, _ = self.polytope.max_deviation()
        return {
            "configuration": self.configuration + 1,
            "q": list(CONFIGURATIONS[self.configuration]),
            "controller": self.controller,
            "kp": self.kp,
            "volume": float(self.polytope.volume[0]),
            "max_deviation": float(norm[0]),
            "max_direction": self.polytope.max_direction()[0].tolist(),
            "max_vertex": vertex[0].tolist(),
            "vertices": self.polytope.vertices(0).tolist(),
        }


def fig1_panels() -> list[Fig1Panel]:
    """The six panels, row by row."""
    robot = load_robot()
    M, J = PinocchioDynamics(robot).mass_and_jacobian(np.array(CONFIGURATIONS))
    panels = []
    for row in range(len(CONFIGURATIONS)):
        for name, gains in GAINS.items():
            controller = CONTROLLERS[name](robot.nv, **gains)
            H = controller.compliance(M[row : row + 1], J[row : row + 1])
            assert H is not None  # the paper's three controllers have their formulas
            panels.append(Fig1Panel(row, name, gains["kp"], zonotopes(H, FORCE_BOX)))
    return panels
