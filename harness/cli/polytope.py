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
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

from controllers import Controller
from controllers.base import JOINT, TASK
from harness.analysis.deviation_polytope import PolytopeInputError, Request, analyse, plot
from harness.analysis.deviation_polytope_text import to_json, to_text
from harness.cli.command_line import ArgumentParser, parse_numbers
from harness.errors import HarnessError
from harness.numerics.box import Box

PROG = "deviation-polytope"


def _positive_box(text: str, option: str, unit: str) -> Box:
    values = parse_numbers(text, option)
    if len(values) != 3:
        raise PolytopeInputError(f"{option}: needs 3 values (x, y, z) [{unit}], got {len(values)}")
    if not (values > 0).all():
        raise PolytopeInputError(
            f"{option}: half-widths must be > 0 [{unit}] (the box is ±value), got {text!r}"
        )
    return Box.symmetric(values)


def parse_request(argv: list[str] | None) -> tuple[Request, argparse.Namespace]:
    """Read and check the command line (exits 2 on a usage error)."""
    from harness.cli.campaign import DEFAULT_SCENARIO
    from harness.scenario.loader import load_scenario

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


def main(argv: list[str] | None = None) -> int:
    """``deviation-polytope ...``; returns the exit status (2 on bad input)."""
    try:
        request, args = parse_request(argv)
        analyses = analyse(request)
        if args.plot is not None:
            try:
                plot(request, analyses, args.plot)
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
