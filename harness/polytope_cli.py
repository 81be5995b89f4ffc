"""``deviation-polytope``: how far a bounded push can move the tool, and which gains keep it in.

For one controller of a scenario (or ``all``) at one configuration q, with the controller's
gains (``--kp``, a scenario's, or the default scenario's), it prints (a controller without a
compliance formula, a plugin, gets the one computed from its law,
:mod:`harness.prediction.compliance`):

- the deviation polytope of eq. 19 for a box of forces (``--force-box``, and ``--torque-box``
  for a wrench box, the compliance then 3 × 6): its vertices, volume, the largest deviation
  and its direction;
- with ``--max-deviation``, the admissible force polytope of eq. 20 (the forces whose static
  deviation stays in that box, whatever the torque in ``--torque-box``): its vertices and the
  largest admissible force along x, y and z;
- with ``--tolerance``, the smallest stiffness gains (those the controller declares as such)
  that keep the whole deviation polytope in the tolerance box (:mod:`harness.prediction.gains`),
  and the polytope they give, which the rest of the output then describes;
- with ``--exact``, the exact deviations at the box's vertices: the controlled robot's static
  equilibrium under each vertex load (:mod:`harness.prediction.exact`);
- with ``--simulate``, the settled deviations that MuJoCo simulates for the box's vertex
  forces with those gains, beside the predicted vertices.

Per-vertex deviations are columns of one table (``ControllerAnalysis.vertex_deviations``,
name -> (V, 3) [m], the prediction first): an option that adds another (``--simulate`` does)
fills one entry, and the text table and the JSON's ``vertex_deviations`` show it.

Bad input (a wrong number of joints, q outside the joint limits, a zero or negative box, an
unknown controller, a singular H for eq. 20, ...) prints one line naming the problem and exits
with status 2.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from controllers import Controller
from controllers.base import JOINT, TASK, Gain
from harness.command_line import ArgumentParser, parse_numbers
from harness.errors import CommandLineError, HarnessError
from harness.prediction.compliance import FORCE, WRENCH, compliance
from harness.prediction.dynamics import PinocchioDynamics
from harness.prediction.gains import ToleranceGains, gains_for_tolerance
from harness.prediction.polytopes import (
    Box,
    PolytopeSummary,
    SingularComplianceError,
    Zonotopes,
    admissible_forces,
    eroded_tolerance,
    zonotopes,
)

PROG = "deviation-polytope"
AXES = ("x", "y", "z")


class PolytopeInputError(CommandLineError):
    """Input the command cannot use; the message names the option and the problem."""


def _positive_box(text: str, option: str, unit: str) -> Box:
    values = parse_numbers(text, option)
    if len(values) != 3:
        raise PolytopeInputError(f"{option}: needs 3 values (x, y, z) [{unit}], got {len(values)}")
    if not (values > 0).all():
        raise PolytopeInputError(
            f"{option}: half-widths must be > 0 [{unit}] (the box is ±value), got {text!r}"
        )
    return Box.symmetric(values)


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


def parse_request(argv: list[str] | None) -> tuple[Request, argparse.Namespace]:
    """Read and check the command line (exits 2 on a usage error)."""
    from harness.campaign.scenario import load_scenario
    from harness.cli import DEFAULT_SCENARIO

    parser = ArgumentParser(
        prog=PROG,
        description="The deviation polytope (eq. 19) of a controller at a configuration for a box of "
        "forces, the admissible forces for a deviation box (eq. 20), and the smallest gains for a "
        "deviation tolerance. Lengths in m, forces in N, torques in N·m, angles in rad.",
    )
    parser.add_argument(
        "--controller",
        required=True,
        help="the name of one of the scenario's [controllers.<name>] tables, or all (every one)",
    )
    parser.add_numbers_argument("--q", required=True, help="the configuration, comma-separated [rad]")
    parser.add_numbers_argument(
        "--kp",
        help="the controller's stiffness gain (kp for the built-ins), its declared length: one per "
        "joint for joint_ct [1/s²]; 6 (x, y, z, then rotation) for cartesian_ct [1/s²] and "
        "jacobian_transpose [N/m, N·m/rad], or 3: the translational ones, the rotation keeping the "
        "scenario's (default: the scenario's)",
    )
    parser.add_argument(
        "--scenario",
        help="scenario TOML whose robot, gains, timing and criteria to use "
        f"(default: {DEFAULT_SCENARIO.name})",
    )
    parser.add_numbers_argument(
        "--force-box", required=True, help="FX,FY,FZ: forces within ±FX, ±FY, ±FZ along world x, y, z [N]"
    )
    parser.add_numbers_argument(
        "--torque-box", help="TX,TY,TZ: tool torques within ± these [N·m]: the compliance becomes 3 × 6"
    )
    parser.add_numbers_argument(
        "--max-deviation", help="EX,EY,EZ: print the forces keeping the deviation within ± these [m]"
    )
    parser.add_numbers_argument(
        "--tolerance",
        help="EX,EY,EZ: compute the smallest gains keeping the deviation polytope within ± these [m]",
    )
    parser.add_numbers_argument(
        "--margin",
        type=float,
        default=0.0,
        help="fit the polytope scaled by 1 + MARGIN, for the change of H over the deviation "
        "(summary.json's margin_apriori_scale) [dimensionless, default 0: off]",
    )
    parser.add_numbers_argument(
        "--min-gain", type=float, default=0.0, help="floor on computed gains [the gain's unit, default 0]"
    )
    parser.add_argument(
        "--simulate",
        action="store_true",
        help="simulate the box's vertex forces in MuJoCo with these gains (the scenario's timeline) "
        "and print the settled deviations",
    )
    parser.add_argument(
        "--exact",
        action="store_true",
        help="also the exact deviations at the box's vertices: the controlled robot's static "
        "equilibrium under each vertex load, solved with Pinocchio",
    )
    parser.add_argument("--json", action="store_true", help="print one JSON object instead of text")
    parser.add_argument("--plot", type=Path, help="write a 3-D picture of the polytope(s) to this PNG")
    parser.add_argument(
        "--render",
        type=Path,
        help="write a rendered picture of the arm at q with each polytope at its tool point to this PNG "
        "(the admissible forces beside it with --max-deviation)",
    )
    args = parser.parse_args(argv)

    if not np.isfinite(args.margin) or args.margin < 0:
        raise PolytopeInputError(f"--margin: must be >= 0, got {args.margin}")
    if not np.isfinite(args.min_gain) or args.min_gain < 0:
        raise PolytopeInputError(f"--min-gain: must be >= 0, got {args.min_gain}")
    scenario = load_scenario(args.scenario or DEFAULT_SCENARIO)
    from harness.robot.model import load_robot

    robot = load_robot(scenario.robot)
    q = parse_numbers(args.q, "--q")
    if len(q) != robot.nv:
        raise PolytopeInputError(f"--q: the {robot.name} has {robot.nv} joints, got {len(q)} values")
    outside = robot.limited & ((q < robot.q_lower) | (q > robot.q_upper))
    if outside.any():
        j = int(np.flatnonzero(outside)[0])
        raise PolytopeInputError(
            f"--q: joint {j + 1} ({robot.joint_names[j]}) = {q[j]:g} rad is outside its range "
            f"[{robot.q_lower[j]:g}, {robot.q_upper[j]:g}]"
        )
    force_box = _positive_box(args.force_box, "--force-box", "N")
    load_box = force_box
    if args.torque_box is not None:
        torque_box = _positive_box(args.torque_box, "--torque-box", "N·m")
        load_box = Box(
            np.concatenate([force_box.lo, torque_box.lo]), np.concatenate([force_box.hi, torque_box.hi])
        )
        if args.simulate:
            raise PolytopeInputError("--simulate applies the box's vertex forces only: drop --torque-box")
    max_deviation = (
        None if args.max_deviation is None else _positive_box(args.max_deviation, "--max-deviation", "m")
    )
    tolerance = None if args.tolerance is None else _positive_box(args.tolerance, "--tolerance", "m")

    specs = {spec.name: spec for spec in scenario.controllers}
    names = tuple(specs) if args.controller == "all" else (args.controller,)
    gains: dict[str, dict[str, Any]] = {}
    for name in names:
        if name not in specs:
            from controllers.registry import registered

            what = "for its gains" if name in registered() else "(unknown controller)"
            raise PolytopeInputError(
                f"--controller: unknown controller {name!r} in the scenario {scenario.name!r}: it has no "
                f"[controllers.{name}] table {what}; its controllers: {', '.join(specs)}, all"
            )
        gains[name] = dict(specs[name].gains)
    if args.kp is not None:
        if len(names) != 1:
            raise PolytopeInputError("--kp: give one --controller, not all")
        spec = specs[names[0]]
        gains[names[0]].update(_kp(args.kp, spec.name, spec.build(), robot.nv))
    if tolerance is not None:
        for name in names:
            if not specs[name].controller_class().stiffness_gains():
                raise PolytopeInputError(f"--tolerance: {name} declares no stiffness gain to tune")
    request = Request(
        controllers=names,
        q=q,
        load_box=load_box,
        max_deviation=max_deviation,
        tolerance=tolerance,
        margin=float(args.margin),
        min_gain=float(args.min_gain),
        simulate=bool(args.simulate),
        gains=gains,
        scenario=scenario,
        exact=bool(args.exact),
    )
    return request, args


def _kp(text: str, name: str, controller: Controller, n_joints: int) -> dict[str, tuple[float, ...]]:
    """The controller's stiffness gain set from ``--kp``: {gain name: values}."""
    stiffness = type(controller).stiffness_gains()
    if len(stiffness) != 1:
        raise PolytopeInputError(
            f"--kp: {name} declares {len(stiffness)} stiffness gains"
            + (f" ({', '.join(g.name for g in stiffness)}): set them in the scenario" if stiffness else "")
        )
    gain = stiffness[0]
    values = parse_numbers(text, "--kp")
    length = gain.length(n_joints)
    if gain.kind == TASK and len(values) == 3:
        values = np.concatenate([values, np.ravel(getattr(controller, gain.name))[3:]])
    elif len(values) != length:
        what = (
            f"one per joint ({n_joints})"
            if gain.kind == JOINT
            else "6 (x, y, z, then rotation) or 3 (x, y, z)"
        )
        if gain.kind not in (JOINT, TASK):
            what = str(length)
        raise PolytopeInputError(f"--kp: {name} takes {what} values, got {len(values)}")
    if not (values > 0).all():
        raise PolytopeInputError(f"--kp: gains must be > 0, got {text!r}")
    return {gain.name: tuple(float(v) for v in values)}


def _compliance(
    controller: Controller, dynamics: PinocchioDynamics, q: np.ndarray, wrench: bool
) -> np.ndarray:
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
        polytope = zonotopes(_compliance(controller, dynamics, q, wrench), request.load_box)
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
        H6 = _compliance(controller, dynamics, request.q[None], True)[0]
        torques = Box(request.load_box.lo[3:], request.load_box.hi[3:])
        try:
            box = eroded_tolerance(box, H6[:, 3:], torques)
        except ValueError as exc:
            raise PolytopeInputError(f"--max-deviation: for {name}, {exc}") from None
    try:
        return admissible_forces(_compliance(controller, dynamics, request.q[None], False), box)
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
            "kij,kj->ki", _compliance(controller, dynamics, results.q_final[ok], False), forces[ok]
        )
        change[ok] = np.abs(online - polytope.vertex_points[0][ok])
    return Simulation(status=status, dev_sim=results.dev_sim, h_change=change)


# -- output -----------------------------------------------------------------------------------


def to_json(request: Request, analyses: list[ControllerAnalysis]) -> dict[str, Any]:
    """The JSON object of the command: one controller's keys, or ``controllers`` for ``all``."""
    objects = {a.name: _analysis_json(request, a) for a in analyses}
    if len(analyses) == 1:
        return next(iter(objects.values()))
    common = {
        key: value
        for key, value in next(iter(objects.values())).items()
        if key in ("robot", "q", "force_box", "torque_box")
    }
    return {**common, "controllers": objects}


def _analysis_json(request: Request, a: ControllerAnalysis) -> dict[str, Any]:
    s = a.summary
    box = request.load_box
    mask = a.polytope.is_vertex[0]
    obj: dict[str, Any] = {
        "controller": a.name,
        "robot": request.scenario.robot.name,
        "q": request.q.tolist(),
        "force_box": box.hi[:3].tolist(),
        "torque_box": box.hi[3:].tolist() if box.dim == 6 else None,
        "kp": _stiffness_values(request, a),
        "vertices": s.vertices.tolist(),
        "vertex_forces": s.vertex_inputs.tolist(),
        "volume": s.volume,
        "max_deviation": s.max_deviation,
        "max_direction": s.max_direction.tolist(),
        "max_vertex": s.max_vertex.tolist(),
        "vertex_deviations": {k: np.asarray(v)[mask].tolist() for k, v in a.vertex_deviations.items()},
        "units": {"vertices": "m", "volume": "m³", "max_deviation": "m", "forces": "N", "torques": "N·m"},
    }
    if a.admissible is not None:
        assert request.max_deviation is not None
        obj["max_deviation_box"] = request.max_deviation.hi.tolist()
        obj["admissible_force_vertices"] = a.admissible.vertices(0).tolist()
        obj["max_admissible_force"] = a.max_admissible_force.tolist()  # type: ignore[union-attr]
    if a.tuned is not None:
        assert request.tolerance is not None
        obj["gains"] = [float(v) for v in a.tuned.kp]
        obj["tolerance"] = request.tolerance.hi.tolist()
        obj["margin"] = request.margin
        obj["held"] = list(a.tuned.held)
    if a.simulation is not None:
        sim = a.simulation
        ok = mask & np.array([status == "ok" for status in sim.status])
        obj["simulation"] = {
            "status": [sim.status[i] for i in np.flatnonzero(mask)],
            "worst_deviation": np.abs(sim.dev_sim[ok]).max(axis=0).tolist() if ok.any() else None,
            "max_change_of_H": sim.h_change[ok].max(axis=0).tolist() if ok.any() else None,
        }
    return obj


_W = 11  # characters per number of the vertex table


def _cell(title: str, numbers: int) -> str:
    return f"{title:>{_W * numbers}}"


def to_text(request: Request, analyses: list[ControllerAnalysis]) -> str:
    """The command's report for people: lengths in mm, forces in N."""
    box = request.load_box
    q = ", ".join(f"{v:g}" for v in request.q)
    load = f"forces within ±[{', '.join(f'{v:g}' for v in box.hi[:3])}] N"
    if box.dim == 6:
        load += f", torques within ±[{', '.join(f'{v:g}' for v in box.hi[3:])}] N·m"
    lines = [f"{request.scenario.robot.name} at q = [{q}] rad; {load} (world axes, at the tool point)"]
    for a in analyses:
        lines += ["", *_controller_text(request, a)]
    return "\n".join(lines)


def _stiffness(request: Request, a: ControllerAnalysis) -> tuple[Gain, ...]:
    spec = next(s for s in request.scenario.controllers if s.name == a.name)
    return spec.controller_class().stiffness_gains()


def _stiffness_values(request: Request, a: ControllerAnalysis) -> list[float]:
    """The controller's stiffness gains in force, one after the other (its kp, for a built-in)."""
    if a.tuned is not None:
        return [float(v) for v in a.tuned.kp]
    spec = next(s for s in request.scenario.controllers if s.name == a.name)
    controller = dataclasses.replace(spec, gains=tuple(a.gains.items())).build()
    return [float(v) for g in _stiffness(request, a) for v in np.ravel(getattr(controller, g.name))]


def _controller_text(request: Request, a: ControllerAnalysis) -> list[str]:
    s = a.summary
    P = a.polytope
    stiffness = _stiffness(request, a)
    title = " ".join(g.name for g in stiffness) or "no stiffness gain"
    unit = f" [{'; '.join(g.unit for g in stiffness)}]" if stiffness else ""
    values = ", ".join(f"{v:.6g}" for v in _stiffness_values(request, a))
    lines = [f"== {a.name}: {title} {values}{unit}"]
    if a.tuned is not None:
        assert request.tolerance is not None
        tol = ", ".join(f"{v * 1e3:g}" for v in request.tolerance.hi)
        margin = (
            f", margin {request.margin:g} (polytope scaled by {1 + request.margin:g})"
            if request.margin
            else ""
        )
        lines.append(f"gains for a tolerance of ±[{tol}] mm{margin}: the smallest {title} above")
        if a.tuned.held:
            several = len(a.tuned.held) > 1
            kinds = {g.kind for g in stiffness}
            if kinds == {JOINT}:
                what = "joints" if several else "joint"
            elif kinds == {TASK}:
                what = "task axes" if several else "task axis"
            else:
                what = "gain values" if several else "gain value"
            held = ", ".join(str(i + 1) for i in a.tuned.held)
            verb = "keep their gains" if several else "keeps its gain"
            them = "them" if several else "it"
            lines.append(f"  ({what} {held} {verb}: the position tolerance leaves {them} free)")
    lines += [
        f"deviation polytope (eq. 19): {s.n_vertices} vertices, {int(P.facet_valid[0].sum())} facets",
        f"  volume {s.volume:.4g} m³",
        f"  largest deviation {s.max_deviation * 1e3:.4g} mm along "
        f"[{', '.join(f'{v:+.4f}' for v in s.max_direction)}]",
    ]
    mask = P.is_vertex[0]
    inputs = P.box.vertices()[mask]
    names = list(a.vertex_deviations)
    head = "  " + _cell("force [N]", 3)
    if P.box.dim == 6:
        head += "  " + _cell("torque [N·m]", 3)
    head += "".join("  " + _cell(f"{name} [mm]", 3) for name in names)
    lines.append(head)
    for row, v in enumerate(np.flatnonzero(mask)):
        cells = "  " + "".join(f"{f:>{_W}.4g}" for f in inputs[row, :3])
        if P.box.dim == 6:
            cells += "  " + "".join(f"{t:>{_W}.4g}" for t in inputs[row, 3:])
        for n in names:
            cells += "  " + "".join(f"{d * 1e3:>{_W}.4f}" for d in np.asarray(a.vertex_deviations[n])[v])
        if a.simulation is not None and a.simulation.status[v] != "ok":
            cells += f"  ({a.simulation.status[v]})"
        lines.append(cells)
    if a.admissible is not None:
        assert request.max_deviation is not None
        dev = ", ".join(f"{v * 1e3:g}" for v in request.max_deviation.hi)
        lines.append(
            f"admissible forces for deviations within ±[{dev}] mm (eq. 20): "
            f"{int(a.admissible.is_vertex[0].sum())} vertices [N]"
        )
        lines.append("  " + _cell("force [N]", 3))
        for vertex in a.admissible.vertices(0):
            lines.append("  " + "".join(f"{f:>{_W}.4g}" for f in vertex))
        largest = a.max_admissible_force
        assert largest is not None
        lines.append(
            "  largest admissible force along "
            + ", ".join(f"{ax} {f:.4g} N" for ax, f in zip(AXES, largest, strict=True))
        )
    if a.simulation is not None:
        sim = a.simulation
        ok = mask & np.array([status == "ok" for status in sim.status])
        if not ok.any():
            lines.append(f"simulated: none of the {int(mask.sum())} episodes ended ok")
            return lines
        worst = np.abs(sim.dev_sim[ok]).max(axis=0)
        change = sim.h_change[ok].max(axis=0)
        lines.append(
            f"simulated ({int(ok.sum())} of {int(mask.sum())} episodes ok): worst |deviation| per axis "
            f"[{', '.join(f'{w * 1e3:.4f}' for w in worst)}] mm over the ok ones; change of H at their "
            f"settled configurations up to [{', '.join(f'{c * 1e3:.4f}' for c in change)}] mm"
        )
        if request.tolerance is not None:
            excess = np.maximum(np.abs(sim.dev_sim[ok]) - request.tolerance.hi, 0.0).max(axis=0)
            lines.append(
                "  beyond the tolerance by at most "
                f"[{', '.join(f'{e * 1e6:.2f}' for e in excess)}] µm per axis"
            )
    return lines


def _plot(request: Request, analyses: list[ControllerAnalysis], path: Path) -> None:
    from harness.analysis.polytope_figures import Panel, polytope_grid_figure

    panels = []
    for a in analyses:
        points = a.simulation.dev_sim if a.simulation is not None else np.zeros((0, 3))
        labels = (("simulated", slice(None)),) if a.simulation is not None else ()
        panels.append(Panel(a.polytope, 0, a.name, points=points, point_labels=labels))
    q = ", ".join(f"{v:g}" for v in request.q)
    polytope_grid_figure([panels], path, suptitle=f"{request.scenario.robot.name}, q = [{q}]")


def main(argv: list[str] | None = None) -> int:
    """``deviation-polytope ...``; returns the exit status (2 on bad input)."""
    try:
        request, args = parse_request(argv)
        analyses = analyse(request)
        if args.plot is not None:
            try:
                _plot(request, analyses, args.plot)
            except OSError as exc:
                raise PolytopeInputError(f"--plot: cannot write {args.plot}: {exc.strerror or exc}") from None
        if args.render is not None:
            from harness.render.polytope import render_polytopes

            panels = [(a.name, a.polytope, a.admissible) for a in analyses]
            render_polytopes(request.scenario.robot, request.q, panels, args.render)
    except HarnessError as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps(to_json(request, analyses)))
    else:
        print(to_text(request, analyses))
        if args.plot is not None:
            print(f"\npicture: {args.plot}")
        if args.render is not None:
            print(f"rendered: {args.render}")
    return 0


def entry() -> None:
    """The ``deviation-polytope`` console script."""
    sys.exit(main())
