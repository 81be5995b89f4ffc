"""The deviation polytope of a controller at a configuration (eq. 19), its admissible forces
(eq. 20), the gains for a tolerance, and the simulated and exact deviations at the box's
vertices: what ``deviation-polytope`` computes (:mod:`harness.cli.polytope` reads its command
line, :mod:`harness.analysis.deviation_polytope_text` writes its output).

For one controller of a scenario (or every one) at one configuration q, with the controller's
gains (a controller without a compliance formula, a plugin, gets the one computed from its law,
:mod:`harness.prediction.compliance`):

- the deviation polytope of eq. 19 for a box of forces (or of wrenches, the compliance then
  3 × 6): its vertices, volume, the largest deviation and its direction;
- with a deviation box, the admissible force polytope of eq. 20 (the forces whose static
  deviation stays in that box, whatever the torque in the load box's torque part);
- with a tolerance, the smallest stiffness gains (those the controller declares as such) that
  keep the whole deviation polytope in the tolerance box (:mod:`harness.prediction.gains`);
- with ``exact``, the exact deviations at the box's vertices: the controlled robot's static
  equilibrium under each vertex load (:mod:`harness.prediction.exact`);
- with ``simulate``, the settled deviations that MuJoCo simulates for the box's vertex forces.

Per-vertex deviations are columns of one table (:attr:`ControllerAnalysis.vertex_deviations`,
name -> (V, 3) [m], the prediction first): an option that adds another (``simulate`` does)
fills one entry, and the text table and the JSON's ``vertex_deviations`` show it.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from controllers import Controller
from harness.errors import CommandLineError
from harness.numerics.box import Box
from harness.prediction.compliance import FORCE, WRENCH, compliance
from harness.prediction.compliance_polytopes import admissible_forces, eroded_tolerance
from harness.prediction.dynamics import PinocchioDynamics
from harness.prediction.gains import ToleranceGains, gains_for_tolerance
from harness.prediction.polytopes import PolytopeSummary, SingularComplianceError, Zonotopes, zonotopes

AXES = ("x", "y", "z")


class PolytopeInputError(CommandLineError):
    """Input the command cannot use; the message names the option and the problem."""


@dataclass(frozen=True)
class Request:
    """What the command was asked, checked.

    Attributes:
        controllers: the controllers to analyse.
        q: the configuration [rad], (nv,).
        load_box: forces [N] (3) or forces then torques [N; N·m] (6).
        max_deviation: the deviation box of eq. 20 [m], or None.
        tolerance: the tolerance box of the gains [m], or None.
        margin: the polytope is fitted scaled by (1 + margin) [dimensionless].
        min_gain: a floor on computed gains (0: none).
        simulate: simulate the vertex forces.
        exact: solve the controlled robot's equilibrium under each vertex force.
        gains: each controller's gains, as a scenario sets them.
        scenario: the scenario the robot, default gains, timing and criteria come from.
    """

    controllers: tuple[str, ...]
    q: np.ndarray
    load_box: Box
    max_deviation: Box | None
    tolerance: Box | None
    margin: float
    min_gain: float
    simulate: bool
    gains: dict[str, dict[str, Any]]
    scenario: Any
    exact: bool = False


@dataclass(frozen=True)
class Simulation:
    """The vertex forces simulated at q.

    Attributes:
        status: each episode's status name.
        dev_sim: settled deviations [m], (V, 3).
        h_change: |(H(q_final) - H(q*)) f| per axis [m], (V, 3): how far the change of H
            over the deviation moves the prediction.
    """

    status: list[str]
    dev_sim: np.ndarray
    h_change: np.ndarray


@dataclass
class ControllerAnalysis:
    """One controller's results.

    Attributes:
        name: the controller.
        gains: its gains in force (the computed ones with ``--tolerance``).
        polytope: the deviation polytope (a batch of one) [m].
        admissible: the admissible force polytope (eq. 20) [N], or None.
        tuned: the gains-for-tolerance result, or None.
        vertex_deviations: per-vertex deviations [m], name -> (V, 3), ``predicted`` first.
        simulation: the simulated vertex forces, or None.
    """

    name: str
    gains: dict[str, Any]
    polytope: Zonotopes
    admissible: Zonotopes | None = None
    tuned: ToleranceGains | None = None
    vertex_deviations: dict[str, np.ndarray] = field(default_factory=dict)
    simulation: Simulation | None = None

    @property
    def summary(self) -> PolytopeSummary:
        return PolytopeSummary.of(self.polytope)

    @property
    def max_admissible_force(self) -> np.ndarray | None:
        """The largest force magnitude along +x, +y, +z that keeps the deviation in the box [N]."""
        if self.admissible is None:
            return None
        return np.array([self.admissible.ray_extent(u)[0] for u in np.eye(3)])


def load_compliance(
    controller: Controller, dynamics: PinocchioDynamics, q: np.ndarray, wrench: bool
) -> np.ndarray:
    """H at each q, (n, 3, 3), or the 3 × 6 wrench compliance with ``wrench``."""
    return compliance(controller, dynamics, q, WRENCH if wrench else FORCE)


def analyse(request: Request) -> list[ControllerAnalysis]:
    """Every controller's polytopes, gains and simulation, as the request asks."""
    from harness.robot.model import load_robot

    robot = load_robot(request.scenario.robot)
    dynamics = PinocchioDynamics(robot)
    q = request.q[None]
    wrench = request.load_box.dim == 6
    out = []
    for name in request.controllers:
        gains = request.gains[name]
        spec = next(s for s in request.scenario.controllers if s.name == name)

        def make(values: Any, spec: Any = spec) -> Controller:
            return dataclasses.replace(spec, gains=tuple(values.items())).build()

        tuned = None
        if request.tolerance is not None:
            tuned = gains_for_tolerance(
                make,
                gains,
                dynamics,
                request.q,
                request.load_box,
                request.tolerance,
                margin=request.margin,
                min_gain=request.min_gain,
            )
            gains = tuned.gains
        controller = make(gains)
        polytope = zonotopes(load_compliance(controller, dynamics, q, wrench), request.load_box)
        analysis = ControllerAnalysis(name=name, gains=gains, polytope=polytope, tuned=tuned)
        analysis.vertex_deviations["predicted"] = polytope.vertex_points[0]
        if request.max_deviation is not None:
            analysis.admissible = _admissible(controller, dynamics, request, name)
        if request.exact:
            analysis.vertex_deviations["exact"] = _exact(robot, controller, request)
        if request.simulate:
            analysis.simulation = _simulate(robot, controller, dynamics, request, polytope)
            analysis.vertex_deviations["simulated"] = analysis.simulation.dev_sim
        out.append(analysis)
    return out


def _admissible(
    controller: Controller, dynamics: PinocchioDynamics, request: Request, name: str
) -> Zonotopes:
    assert request.max_deviation is not None
    box = request.max_deviation
    box = Box(box.lo / (1.0 + request.margin), box.hi / (1.0 + request.margin))
    if request.load_box.dim == 6:
        H6 = load_compliance(controller, dynamics, request.q[None], True)[0]
        torques = Box(request.load_box.lo[3:], request.load_box.hi[3:])
        try:
            box = eroded_tolerance(box, H6[:, 3:], torques)
        except ValueError as exc:
            raise PolytopeInputError(f"--max-deviation: for {name}, {exc}") from None
    try:
        return admissible_forces(load_compliance(controller, dynamics, request.q[None], False), box)
    except SingularComplianceError as exc:
        q = ", ".join(f"{v:g}" for v in request.q)
        raise PolytopeInputError(
            f"--max-deviation: the compliance H of {name} at q = [{q}] is singular (condition number "
            f"{exc.cond[0]:.3g}): no admissible-force polytope (eq. 20)"
        ) from None


def _exact(robot: Any, controller: Controller, request: Request) -> np.ndarray:
    """The tool deviations [m] (V, 3) at the equilibria under the box's vertex loads; NaN
    where no rest was found."""
    from harness.prediction.exact import predict_exact
    from harness.prediction.pinocchio_kinematics import PinocchioKinematics

    loads = request.load_box.vertices()
    q_star = np.broadcast_to(request.q, (len(loads), robot.nv)).copy()
    prediction = predict_exact(
        controller, PinocchioKinematics(robot), q_star, loads, dt=request.scenario.timing.dt
    )
    return prediction.dev_world


def _simulate(
    robot, controller: Controller, dynamics: PinocchioDynamics, request: Request, polytope: Zonotopes
):
    from harness.campaign.shard import timeline_of
    from harness.simulation.episodes import simulate_episodes
    from harness.simulation.lockstep import Status

    scenario = request.scenario
    forces = request.load_box.vertices()
    q_star = np.broadcast_to(request.q, (len(forces), robot.nv)).copy()
    results = simulate_episodes(
        robot.mujoco_model(scenario.timing.dt),
        controller,
        q_star,
        forces,
        timeline_of(scenario),
        settle_tol=scenario.criteria.settle_tol,
        max_joint_speed=scenario.criteria.max_joint_speed,
        settle_tol_rad=scenario.criteria.settle_tol_rad,
    )
    status = [Status(int(s)).name for s in results.status]
    ok = np.isfinite(results.q_final).all(axis=1)
    change = np.full((len(forces), 3), np.nan)
    if ok.any():
        online = np.einsum(
            "kij,kj->ki", load_compliance(controller, dynamics, results.q_final[ok], False), forces[ok]
        )
        change[ok] = np.abs(online - polytope.vertex_points[0][ok])
    return Simulation(status=status, dev_sim=results.dev_sim, h_change=change)


def plot(request: Request, analyses: list[ControllerAnalysis], path: Path) -> None:
    """A 3-D picture of each controller's polytope (and its simulated vertices) [PNG]."""
    from harness.analysis.polytope_figures import Panel, polytope_grid_figure

    panels = []
    for a in analyses:
        points = a.simulation.dev_sim if a.simulation is not None else np.zeros((0, 3))
        labels = (("simulated", slice(None)),) if a.simulation is not None else ()
        panels.append(Panel(a.polytope, 0, a.name, points=points, point_labels=labels))
    q = ", ".join(f"{v:g}" for v in request.q)
    polytope_grid_figure([panels], path, suptitle=f"{request.scenario.robot.name}, q = [{q}]")
