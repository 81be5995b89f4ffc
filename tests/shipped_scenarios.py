"""Every shipped scenario, shrunk so that it runs in seconds with every phase and output kept.

:func:`shrink` rewrites a scenario file of ``scenarios/`` into a small one of the same shape:
two configurations, the shortest timeline that still has every phase (the move when there is
one, the hold, the force step with its settling check when the file has one, the release), few
force steps, one point of a sweep (or the first value of each swept key), and for two or N arms
two configurations and two gain pairs or tuples (the compensation's reference among them). Robot, plant,
controllers and gains are kept. The shrunk scenario is not a measurement; it exercises the
file's whole pipeline, and its datasets are deterministic, so that two versions of the harness
can be compared on them.

``python -m tests.shipped_scenarios record OUT_DIR`` runs every shipped scenario shrunk into
``OUT_DIR/<file stem>/`` (the shrunk file beside it as ``OUT_DIR/<file stem>.toml``);
``python -m tests.shipped_scenarios compare A B`` then says whether two such recordings hold
the same rows and values in every table (exit 0), or lists what differs (exit 1).
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import math
import re
import sys
import tomllib
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pandas as pd

from harness.campaign import store
from harness.campaign.sweep import SWEEP_MANIFEST, SWEEP_TABLE

SCENARIOS = Path(__file__).resolve().parent.parent / "scenarios"

# The shrunk timeline [s] and settling. The settle window is two settling checks (every
# 10 ms) long; a variable force step has the time to come to rest to 10 µm (a computed-torque
# loop at 500 1/s² does in about 0.5 s), a fixed one is long enough for it, so that the shrunk
# runs keep episodes and exercise the statistics of kept ones. A two-arm hold keeps a few
# tenths of a second: the interface's weight settles onto the arms, and the hook must be still
# before the load.
DT_MAX = 0.001
HOLD = 0.05
TWO_ARM_HOLD = 0.3
FORCE = 0.2
FORCE_MAX = 1.0
FIXED_FORCE = 0.6
RELEASE = 0.05
MOVE = 1.0  # a minimum-jerk move over 1 s stays below a few rad/s from mid-range
SETTLE_WINDOW = 0.02
SETTLE_TOL = 1e-5  # [m], at least
RECORD_RATE_HZ = 100.0
N_CONFIGS = 2


def shipped() -> list[Path]:
    """Every scenario file shipped in ``scenarios/``, by name."""
    return sorted(SCENARIOS.glob("*.toml"))


def shrink(path: Path, *, every_sweep_key: bool = False) -> str:
    """The TOML text of ``path`` shrunk (see the module's docstring): a sweep keeps its first
    point, or with ``every_sweep_key`` the first value of each of its keys."""
    data = tomllib.loads(Path(path).read_text())
    two_arms = "two_arms" in data or "arms" in data
    if "arms" in data:
        _shrink_arms(data)
    elif two_arms:
        _shrink_two_arms(data)
    else:
        _shrink_one_arm(data, every_sweep_key)
    _shrink_timeline(data, two_arms)
    return dumps(data)


def _shrink_one_arm(data: dict[str, Any], every_sweep_key: bool) -> None:
    sampling = data.setdefault("sampling", {})
    if "configurations" in sampling:
        sampling["configurations"] = sampling["configurations"][:N_CONFIGS]
        if "repetitions" in sampling:
            sampling["repetitions"] = min(sampling["repetitions"], 2)
    else:
        sampling["n_configs"] = N_CONFIGS
    forces = data.setdefault("forces", {})
    box_only = "box_n" in forces and "magnitudes_n" not in forces and "axes" not in forces
    if not box_only:
        # Two magnitudes (both signs where the file has both: the error profile pools them),
        # one axis.
        magnitudes = forces.get("magnitudes_n", [20.0, -20.0])
        signed = [m for m in magnitudes if m > 0][:1] + [m for m in magnitudes if m < 0][:1]
        forces["magnitudes_n"] = signed if len(signed) == 2 else magnitudes[:2]
        forces["axes"] = forces.get("axes", ["x", "y", "z"])[:1]
    if "box_interior" in forces:
        forces["box_interior"] = min(forces["box_interior"], 1)
    if "trajectory" in data:
        data["trajectory"]["duration"] = MOVE
    if "sweep" in data:
        entries = list(data["sweep"].items())
        data["sweep"] = {key: values[:1] for key, values in (entries if every_sweep_key else entries[:1])}


def _shrink_two_arms(data: dict[str, Any]) -> None:
    named = data.get("configurations", [])
    if named:
        data["configurations"] = named[:N_CONFIGS]
        data.pop("random", None)
    else:
        data["random"]["n_configs"] = N_CONFIGS
    pairs = data["gains"]["pairs"]
    reference = data.get("compensation", {}).get("reference")
    kept = [reference] if reference in pairs else []
    kept += [p for p in pairs if p not in kept][: 2 - len(kept)]
    data["gains"]["pairs"] = kept


def _shrink_arms(data: dict[str, Any]) -> None:
    """An N-arm scenario: two configurations, two gain tuples (the compensation's reference
    among them), every compensation variant and plant kept."""
    named = data.get("configurations", [])
    if named:
        data["configurations"] = named[:N_CONFIGS]
        data.pop("random", None)
    else:
        data["random"]["n_configs"] = N_CONFIGS
    tuples = data["gains"]["tuples"]
    reference = data.get("compensation", {}).get("reference")
    kept = [reference] if reference in tuples else []
    kept += [t for t in tuples if t not in kept][: 2 - len(kept)]
    data["gains"]["tuples"] = kept


def _shrink_timeline(data: dict[str, Any], two_arms: bool) -> None:
    timing = data.setdefault("timing", {})
    criteria = data.setdefault("criteria", {})
    force = timing.get("force", 2.0)
    fixed = "force_max" in timing and timing["force_max"] <= force
    timing["dt"] = min(timing.get("dt", DT_MAX), DT_MAX)
    timing["hold"] = TWO_ARM_HOLD if two_arms else HOLD
    timing["force"] = FIXED_FORCE if fixed else FORCE
    timing["force_max"] = FIXED_FORCE if fixed else FORCE_MAX
    timing["release"] = RELEASE
    timing["record_rate_hz"] = min(timing.get("record_rate_hz", RECORD_RATE_HZ), RECORD_RATE_HZ)
    criteria["settle_window"] = SETTLE_WINDOW
    criteria["settle_tol"] = max(criteria.get("settle_tol", 0.0), SETTLE_TOL)


def promised_outputs(path: Path) -> list[str]:
    """The files and folders (relative to a campaign's output folder) that the scenario file
    promises: every campaign's, ``polytopes.parquet`` with a force box, ``table1.parquet``
    with explicit configurations. A sweep promises them in each point's folder."""
    data = tomllib.loads(Path(path).read_text())
    out = [store.EPISODES, store.TRACES, store.CONFIGS, store.PROFILE, store.SUMMARY, store.MANIFEST]
    if "box_n" in data.get("forces", {}):
        out.append(store.POLYTOPES)
    if "configurations" in data.get("sampling", {}):
        out.append(store.TABLE1)
    return out


def campaign_folders(out_dir: Path) -> list[Path]:
    """The campaign folders under a run's output: the folder itself, or each sweep point's."""
    sweep = out_dir / SWEEP_MANIFEST
    if sweep.is_file():
        return [out_dir / point["name"] for point in store.read_json(sweep)["points"]]
    return [out_dir]


def run(path: Path, out_dir: Path, *, report: bool = True, every_sweep_key: bool = False) -> str:
    """Run the scenario file ``path`` shrunk into ``out_dir`` (the shrunk file written as
    ``out_dir`` with a ``.toml`` suffix), one worker, one shard per controller, as
    ``run-campaign`` does; then its report, as ``campaign-report`` does (a sweep's page and
    each point's). Returns what the commands printed.

    Raises:
        AssertionError: a command exited with another status than 0.
    """
    from harness.cli import report as campaign_report
    from harness.cli.campaign import run_campaign_main

    shrunk = out_dir.with_suffix(".toml")
    shrunk.parent.mkdir(parents=True, exist_ok=True)
    shrunk.write_text(shrink(path, every_sweep_key=every_sweep_key))
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed), contextlib.redirect_stderr(printed):
        status = run_campaign_main(
            [str(shrunk), "--out", str(out_dir), "--workers", "1", "--shard-configs", "64"]
        )
        assert status == 0, f"run-campaign {shrunk} exited {status}:\n{printed.getvalue()}"
        if report:
            folders = (
                [out_dir, *campaign_folders(out_dir)] if (out_dir / SWEEP_MANIFEST).is_file() else [out_dir]
            )
            for folder in folders:
                status = campaign_report.main([str(folder)])
                assert status == 0, f"campaign-report {folder} exited {status}:\n{printed.getvalue()}"
    return printed.getvalue()


# Tables compared by `compare`, with the columns that sort their rows into one order.
_TABLES: dict[str, list[str]] = {
    store.CONFIGS: ["config_id"],
    store.PROFILE: [],
    store.POLYTOPES: ["config_id", "controller"],
    store.TABLE1: [],
    SWEEP_TABLE: [],
}


def _campaigns(root: Path) -> Iterator[Path]:
    for manifest in sorted(root.rglob(store.MANIFEST)):
        yield manifest.parent


def _sorted(frame: pd.DataFrame, keys: list[str]) -> pd.DataFrame:
    if keys and all(k in frame for k in keys):
        frame = frame.sort_values(keys, kind="stable")
    return frame.reset_index(drop=True)


def compare(first: Path, second: Path) -> list[str]:
    """What differs between two recordings of :func:`record`: every campaign's episodes and
    traces, its other Parquet tables and a sweep's table, exactly (rows in a canonical order);
    an empty list when they are the same."""
    problems: list[str] = []
    a = {p.relative_to(first) for p in _campaigns(first)}
    b = {p.relative_to(second) for p in _campaigns(second)}
    problems += [f"{name}: only in {first}" for name in sorted(a - b, key=str)]
    problems += [f"{name}: only in {second}" for name in sorted(b - a, key=str)]
    for name in sorted(a & b, key=str):
        x, y = first / name, second / name
        tables = {
            store.EPISODES: (store.read_episodes_table(x), store.read_episodes_table(y)),
            store.TRACES: tuple(
                _sorted(pd.read_parquet(d / store.TRACES), ["episode_id", "t"]) for d in (x, y)
            ),
        }
        for table, keys in _TABLES.items():
            if (x / table).is_file() != (y / table).is_file():
                problems.append(f"{name}/{table}: in one recording only")
            elif (x / table).is_file():
                tables[table] = (
                    _sorted(pd.read_parquet(x / table), keys),
                    _sorted(pd.read_parquet(y / table), keys),
                )
        for table, (left, right) in tables.items():
            try:
                pd.testing.assert_frame_equal(left, right, check_exact=True, obj=f"{name}/{table}")
            except AssertionError as exc:
                problems.append(str(exc).strip())
    return problems


def record(out_dir: Path, names: list[str] | None = None, *, every_sweep_key: bool = False) -> list[Path]:
    """Run every shipped scenario (or those whose file stem is in ``names``) shrunk, into
    ``out_dir/<stem>/``, without reports. Returns the output folders."""
    done = []
    for path in shipped():
        if names and path.stem not in names:
            continue
        target = out_dir / path.stem
        print(f"{path.name} -> {target}", file=sys.stderr, flush=True)
        run(path, target, report=False, every_sweep_key=every_sweep_key)
        done.append(target)
    return done


def main(argv: list[str] | None = None) -> int:
    """``python -m tests.shipped_scenarios record OUT_DIR [NAME...]`` or ``compare A B``."""
    parser = argparse.ArgumentParser(
        prog="python -m tests.shipped_scenarios", description=__doc__.split("\n")[0]
    )
    commands = parser.add_subparsers(dest="command", required=True)
    rec = commands.add_parser("record", help="run every shipped scenario shrunk into OUT_DIR/<name>/")
    rec.add_argument("out_dir", type=Path)
    rec.add_argument("names", nargs="*", help="only these scenarios (file stems)")
    rec.add_argument(
        "--every-sweep-key", action="store_true", help="run the first value of every swept key, not one point"
    )
    cmp = commands.add_parser("compare", help="compare two recordings table by table")
    cmp.add_argument("first", type=Path)
    cmp.add_argument("second", type=Path)
    shrunk = commands.add_parser("shrink", help="print a scenario file shrunk")
    shrunk.add_argument("path", type=Path)
    args = parser.parse_args(argv)
    if args.command == "record":
        record(args.out_dir, args.names, every_sweep_key=args.every_sweep_key)
        return 0
    if args.command == "shrink":
        print(shrink(args.path), end="")
        return 0
    problems = compare(args.first, args.second)
    for problem in problems:
        print(problem)
    print("same datasets" if not problems else f"{len(problems)} differences", file=sys.stderr)
    return 1 if problems else 0


# A minimal TOML writer for the values scenario files hold (tomllib only reads).
_BARE_KEY = re.compile(r"^[A-Za-z0-9_-]+$")


def _key(key: str) -> str:
    return key if _BARE_KEY.match(key) else json.dumps(key)


def _value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, list):
        return "[" + ", ".join(_value(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{ " + ", ".join(f"{_key(k)} = {_value(v)}" for k, v in value.items()) + " }"
    raise TypeError(f"no TOML form for {value!r}")


def _is_table_array(value: Any) -> bool:
    return isinstance(value, list) and bool(value) and all(isinstance(v, dict) for v in value)


def dumps(data: dict[str, Any], prefix: str = "") -> str:
    """TOML text whose ``tomllib.loads`` is ``data``: plain keys first, then tables and arrays
    of tables, each under its dotted name."""
    lines = [
        f"{_key(k)} = {_value(v)}"
        for k, v in data.items()
        if not isinstance(v, dict) and not _is_table_array(v)
    ]
    text = "\n".join(lines) + ("\n" if lines else "")
    for k, v in data.items():
        name = f"{prefix}.{_key(k)}" if prefix else _key(k)
        if isinstance(v, dict):
            body = dumps(v, name)
            if any(not isinstance(x, dict) for x in v.values()) or not v:
                text += f"\n[{name}]\n" + body
            else:
                text += body
        elif _is_table_array(v):
            for table in v:
                text += f"\n[[{name}]]\n" + dumps(table, name)
    return text


if __name__ == "__main__":
    sys.exit(main())
