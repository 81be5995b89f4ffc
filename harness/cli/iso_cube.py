"""``iso-cube [--margin RAD] [--floor M] [--json]``: the ISO 9283 test cube of the Panda with
the tool down, and its test points' configurations (:mod:`harness.robot.iso_cube`)."""

from __future__ import annotations

import json
import sys

import numpy as np

from harness.cli.command_line import ArgumentParser
from harness.robot.iso_cube import ToolDownIK, largest_cube
from harness.robot.model import load_robot


def argument_parser() -> ArgumentParser:
    """The command line of ``iso-cube``."""
    parser = ArgumentParser(
        prog="iso-cube",
        description="The ISO 9283 test cube of the Panda with the tool down, its test points P2-P5 "
        "and their configurations by inverse kinematics (the paper's Table I protocol).",
    )
    parser.add_numbers_argument(
        "--margin", type=float, default=0.1, help="distance to the joint limits [rad], >= 0"
    )
    parser.add_numbers_argument(
        "--floor", type=float, default=0.05, help="lowest tool-point height [m] (may be negative)"
    )
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    return parser


def main(argv: list[str] | None = None) -> int:
    """``iso-cube [--margin RAD] [--floor M] [--json]``."""
    parser = argument_parser()
    args = parser.parse_args(argv)
    if not np.isfinite(args.margin) or args.margin < 0:
        parser.error(f"--margin: must be a number >= 0 [rad], got {args.margin}")
    if not np.isfinite(args.floor):
        parser.error(f"--floor: must be a finite height [m], got {args.floor}")
    robot = load_robot()
    ik = ToolDownIK(robot, margin=args.margin)
    cube = largest_cube(ik, floor=args.floor)
    points = cube.test_points()
    configurations = [ik.solve(p) for p in points]
    if any(q is None for q in configurations) or cube.side == 0.0:
        print("iso-cube: error: no cube found", file=sys.stderr)
        return 1
    out = {
        "centre_m": cube.centre.round(4).tolist(),
        "side_m": round(cube.side, 4),
        "plane_corners_m": cube.plane_corners().round(4).tolist(),
        "test_points_m": points.round(4).tolist(),
        "configurations_rad": [np.round(q, 6).tolist() for q in configurations if q is not None],
        "margin_rad": args.margin,
        "floor_m": args.floor,
    }
    if args.json:
        print(json.dumps(out, indent=2))
        return 0
    print(
        f"# ISO 9283 cube, tool pointing down: centre {out['centre_m']} m, side {out['side_m']} m "
        f"(joint-limit margin {args.margin} rad, tool point above {args.floor} m)"
    )
    print("# diagonal plane corners: " + "; ".join(str(c) for c in out["plane_corners_m"]))
    for i, p in enumerate(out["test_points_m"]):
        print(f"# P{i + 2} = {p} m")
    print("configurations = [")
    for q in out["configurations_rad"]:
        print("    [" + ", ".join(f"{v:.6f}" for v in q) + "],")
    print("]")
    return 0


def entry() -> None:
    """The ``iso-cube`` console script."""
    sys.exit(main())
