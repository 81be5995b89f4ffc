"""The recordings' done criteria, measured on generated recordings (issue 21).

For each hidden friction scale: ``make-recording`` the scenario (default the Table I protocol,
600 steps) as Parquet tables, ``validate-recording`` it, compare the steps found and the
measured deviations with the generating simulation's (``truth.parquet``), and
``calibrate-plant`` it; then one scale again as a ROS 2 bag of the same run (same seed),
validated and compared with the Parquet recording's episodes. Steps already done in ``--out``
(a folder per recording) are kept. Prints one JSON object.

    python3 benchmarks/recording_accuracy.py --out /tmp/recordings   # --scales 0,0.7,2.3 --bag-scale 0.7
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent


def _stack(column: pd.Series) -> np.ndarray:
    return np.stack(column.to_numpy())


def _run(args: list[str], log: Path) -> float:
    """Run a command, its stderr appended to ``log``; its wall time [s]."""
    start = time.perf_counter()
    with log.open("a") as err:
        subprocess.run(args, check=True, stdout=subprocess.DEVNULL, stderr=err)
    return time.perf_counter() - start


def compare_with_truth(recording: Path, output: Path) -> dict:
    """Steps found against the generating episodes, and measured against simulated deviations."""
    steps = pd.read_parquet(output / "episodes").sort_values("episode_id")
    truth = pd.read_parquet(recording / "truth.parquet")
    onsets = steps["t_onset"].to_numpy()
    nearest = np.array([int(np.argmin(np.abs(onsets - t))) for t in truth["t_onset"]])
    ok = (steps["status"].to_numpy()[nearest] == "ok") & (truth["status"].to_numpy() == 0)
    gap = np.linalg.norm(_stack(steps["dev_sim"].iloc[nearest]) - _stack(truth["dev_sim"]), axis=1)[ok]
    se = steps["dev_se"].to_numpy()[nearest][ok]
    return {
        "episodes": len(truth),
        "steps_found": len(steps),
        "steps_matched": len(set(nearest.tolist())),
        "false_steps": len(steps) - len(set(nearest.tolist())),
        "onset_error_max_s": float(np.abs(onsets[nearest] - truth["t_onset"].to_numpy()).max()),
        "same_status": float(
            np.mean((steps["status"].to_numpy()[nearest] == "ok") == (truth["status"] == 0))
        ),
        "ok_both": int(ok.sum()),
        "deviation_gap_m": {
            "median": float(np.median(gap)),
            "p95": float(np.percentile(gap, 95)),
            "max": float(gap.max()),
        },
        "noise_se_median_m": float(np.median(se)),
        "gap_over_se": {"median": float(np.median(gap / se)), "p95": float(np.percentile(gap / se, 95))},
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default=str(ROOT / "scenarios" / "paper-table1.toml"))
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--scales", default="0,0.7,2.3")
    parser.add_argument("--bag-scale", type=float, default=0.7)
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    log = args.out / "log.txt"
    result: dict = {"scales": {}}
    for scale in [float(s) for s in args.scales.split(",")]:
        rec, val = args.out / f"rec-{scale:g}", args.out / f"val-{scale:g}"
        entry: dict = {}
        if not (rec / "RECORDING.toml").exists():
            entry["make_recording_s"] = _run(
                [
                    str(BIN / "make-recording"),
                    args.scenario,
                    "--friction-scale",
                    str(scale),
                    "--out",
                    str(rec),
                    "--seed",
                    str(args.seed),
                ],
                log,
            )
        if not (val / "summary.json").exists():
            entry["validate_s"] = _run(
                [str(BIN / "validate-recording"), str(rec / "RECORDING.toml"), "--out", str(val)], log
            )
        entry.update(compare_with_truth(rec, val))
        calibration = args.out / f"cal-{scale:g}.json"
        if not calibration.exists():
            start = time.perf_counter()
            with calibration.open("w") as out, log.open("a") as err:
                subprocess.run(
                    [str(BIN / "calibrate-plant"), str(rec / "RECORDING.toml"), "--json"],
                    check=True,
                    stdout=out,
                    stderr=err,
                )
            entry["calibrate_s"] = time.perf_counter() - start
        entry["calibration"] = json.loads(calibration.read_text())
        result["scales"][f"{scale:g}"] = entry
    scale = args.bag_scale
    bag, valbag = args.out / f"bag-{scale:g}", args.out / f"valbag-{scale:g}"
    if not (bag / "RECORDING.toml").exists():
        result["make_bag_s"] = _run(
            [
                str(BIN / "make-recording"),
                args.scenario,
                "--friction-scale",
                str(scale),
                "--out",
                str(bag),
                "--seed",
                str(args.seed),
                "--format",
                "ros2",
            ],
            log,
        )
    if not (valbag / "summary.json").exists():
        result["validate_bag_s"] = _run(
            [str(BIN / "validate-recording"), str(bag / "RECORDING.toml"), "--out", str(valbag)], log
        )
    a = pd.read_parquet(args.out / f"val-{scale:g}" / "episodes").sort_values("episode_id")
    b = pd.read_parquet(valbag / "episodes").sort_values("episode_id")
    dev = np.linalg.norm(_stack(a["dev_sim"]) - _stack(b["dev_sim"]), axis=1)
    result["bag_against_parquet"] = {
        "steps": [len(a), len(b)],
        "same_status": float(np.mean(a["status"].to_numpy() == b["status"].to_numpy())),
        "deviation_difference_m": {"median": float(np.median(dev)), "max": float(dev.max())},
        "force_difference_max_n": float(
            np.linalg.norm(_stack(a["force"]) - _stack(b["force"]), axis=1).max()
        ),
        "onset_difference_max_s": float(np.abs(a["t_onset"].to_numpy() - b["t_onset"].to_numpy()).max()),
        "noise_se_median_m": float(np.median(a["dev_se"])),
    }
    print(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
