"""The recordings' commands: ``validate-recording``, ``calibrate-plant`` and ``make-recording``.

Bad input (a recording that cannot be used, a bad TOML key, an unwritable output) prints one
line naming the file and the key, topic or column, and exits with status 2.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path
from typing import Any

from harness.errors import HarnessError, ScenarioError
from harness.recording.config import load_plant_file


def _log(message: str) -> None:
    print(message, file=sys.stderr, flush=True)


def validate_main(argv: list[str] | None = None) -> int:
    """``validate-recording RECORDING.toml [--out DIR] [--replay PLANT.toml]``."""
    parser = argparse.ArgumentParser(
        prog="validate-recording",
        description="Find the force steps of a robot's recording, measure their deviations the paper's way, "
        "predict them, and write a campaign-like output directory (campaign-report and check-regression "
        "read it).",
    )
    parser.add_argument("recording", type=Path, help="the recording TOML")
    parser.add_argument("--out", type=Path, default=None, help="output directory (default: results/<name>)")
    parser.add_argument(
        "--replay", type=Path, default=None, help="simulate every step under this [plant] (a TOML file)"
    )
    args = parser.parse_args(argv)
    start = time.perf_counter()
    try:
        from harness.recording import kind
        from harness.recording.config import load_recording_spec
        from harness.robot.model import load_robot

        spec = load_recording_spec(args.recording)
        robot = load_robot(spec.robot)
        plant = None if args.replay is None else load_plant_file(args.replay, robot.nv, robot.name)
        out_dir = args.out if args.out is not None else Path("results") / spec.name
        _log(f"recording {spec.name}: {robot.name}, {spec.controller.name} -> {out_dir}")
        summary = kind.run(spec, out_dir, plant)
    except HarnessError as exc:
        print(f"validate-recording: error: {exc}", file=sys.stderr)
        return 2
    print(kind.console_table(summary))
    print(f"wall time {time.perf_counter() - start:.1f} s; results in {out_dir}")
    return 0


def _toml_plant(plant: dict[str, Any]) -> str:
    lines = ["[plant]"]
    for key, value in plant.items():
        lines.append(f"{key} = {json.dumps(value)}")
    return "\n".join(lines) + "\n"


def calibrate_main(argv: list[str] | None = None) -> int:
    """``calibrate-plant RECORDING.toml [--json] [--plant PLANT.toml] [--write FILE]``."""
    parser = argparse.ArgumentParser(
        prog="calibrate-plant",
        description="Fit the plant's dry friction to a recording's measured deviations through its "
        "simulation "
        "twin: friction_scale with a 95 %% confidence interval, per-joint Coulomb torques when identifiable, "
        "the residual, the fraction of the prediction's overestimation explained, the fitted [plant].",
    )
    parser.add_argument("recording", type=Path, help="the recording TOML")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument(
        "--plant",
        type=Path,
        default=None,
        help="the base plant whose Coulomb torques are scaled (default: the recording's [plant], else the "
        "Panda's published torques)",
    )
    parser.add_argument("--max-scale", type=float, default=4.0, help="largest scale searched (default: 4)")
    parser.add_argument("--no-per-joint", action="store_true", help="fit the scale only")
    parser.add_argument(
        "--write", type=Path, default=None, help="write the fitted [plant] section to this file"
    )
    args = parser.parse_args(argv)
    if not (math.isfinite(args.max_scale) and args.max_scale > 0):
        parser.error("--max-scale must be a number > 0")
    start = time.perf_counter()
    try:
        from harness.recording import kind
        from harness.recording.calibration import base_plant, calibrate
        from harness.recording.config import load_recording_spec
        from harness.robot.model import load_robot

        spec = load_recording_spec(args.recording)
        robot = load_robot(spec.robot)
        plant = spec.plant if args.plant is None else load_plant_file(args.plant, robot.nv, robot.name)
        base = base_plant(plant, robot.name, robot.nv, str(args.plant or args.recording))
        recording = kind.plan(spec)
        result = calibrate(
            recording, base, max_scale=args.max_scale, per_joint=not args.no_per_joint, log=_log
        )
        if args.write is not None:
            try:
                args.write.write_text(_toml_plant(result.plant))
            except OSError as exc:
                raise ScenarioError(args.write, None, f"cannot be written ({exc.strerror or exc})") from None
    except HarnessError as exc:
        print(f"calibrate-plant: error: {exc}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps(result.as_json()))
        return 0
    lo, hi = result.friction_scale_ci
    print(f"{result.steps} ok steps, {result.evaluations} twin batches, {time.perf_counter() - start:.1f} s")
    print(f"friction_scale {result.friction_scale:.4f} (95 % interval {lo:.4f} - {hi:.4f})")
    if result.coulomb_nm is not None and result.coulomb_nm_se is not None:
        pairs = ", ".join(
            f"{c:.4f} ± {s:.4f}" for c, s in zip(result.coulomb_nm, result.coulomb_nm_se, strict=True)
        )
        print(f"per-joint Coulomb torques [N·m]: {pairs}")
    elif args.no_per_joint:
        print("per-joint Coulomb torques: not fitted (--no-per-joint)")
    else:
        print("per-joint Coulomb torques: not identifiable from these steps")
    print(
        f"residual rms ‖ε_twin − ε‖ {result.residual_m * 1e6:.2f} µm "
        f"(ideal plant: {result.residual_ideal_m * 1e6:.2f} µm)"
    )
    explained = result.overestimation_explained
    print(
        f"overestimation ‖ε̂‖ − ‖ε‖ {result.overestimation_m * 1e3:.3f} mm on average; "
        "explained by the fitted "
        f"friction: {'—' if explained is None else f'{100 * explained:.1f} %'}"
    )
    print(_toml_plant(result.plant), end="")
    return 0


def make_main(argv: list[str] | None = None) -> int:
    """``make-recording SCENARIO --friction-scale S --out DIR [--format F] [--seed N]``."""
    from harness.recording.writers import FORMATS, STORAGES

    parser = argparse.ArgumentParser(
        prog="make-recording",
        description="Simulate a scenario's protocol (explicit configurations) under Coulomb friction at a "
        "scale "
        "the recording does not tell, and write it as a robot would record it, with its RECORDING.toml.",
    )
    parser.add_argument("scenario", type=Path, help="a scenario with explicit configurations")
    parser.add_argument("--friction-scale", type=float, required=True, help="the hidden scale (0: ideal)")
    parser.add_argument("--out", type=Path, required=True, help="the recording's folder")
    parser.add_argument("--format", choices=FORMATS, default="parquet", help="default: parquet")
    parser.add_argument("--storage", choices=STORAGES, default="sqlite3", help="a ROS 2 bag's storage")
    parser.add_argument("--seed", type=int, default=0, help="the devices' noise and bias (default: 0)")
    args = parser.parse_args(argv)
    if not (math.isfinite(args.friction_scale) and args.friction_scale >= 0):
        parser.error("--friction-scale must be a number >= 0")
    if args.seed < 0:
        parser.error("--seed must be >= 0")
    start = time.perf_counter()
    try:
        from harness.recording.generator import generate_recording

        toml = generate_recording(
            args.scenario,
            args.friction_scale,
            args.out,
            fmt=args.format,
            seed=args.seed,
            storage=args.storage,
            log=_log,
        )
    except HarnessError as exc:
        print(f"make-recording: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:
        print(
            f"make-recording: error: {args.out}: cannot be written ({exc.strerror or exc})", file=sys.stderr
        )
        return 2
    print(f"{toml} ({time.perf_counter() - start:.1f} s)")
    return 0


def validate_entry() -> None:
    """The ``validate-recording`` console script."""
    sys.exit(validate_main())


def calibrate_entry() -> None:
    """The ``calibrate-plant`` console script."""
    sys.exit(calibrate_main())


def make_entry() -> None:
    """The ``make-recording`` console script."""
    sys.exit(make_main())
