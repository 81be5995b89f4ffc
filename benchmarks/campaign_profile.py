"""Where a campaign's wall time goes: a profile of every part, and its ratio to the floor.

Runs a whole campaign in this process (``run_campaign``, its worker processes included, the
interpreter's start and the imports counted as ``run-campaign`` counts them), then MuJoCo's
bare step beside it (:mod:`floor`, before and after the campaign). Every shard times its parts
(``ShardOutput.timings``); the campaign times its own (``manifest.json``'s ``timings``); each
shard says when it started and on which worker. From these, the share of the campaign's
capacity, workers × wall time, spent in:

- ``mujoco_step``: MuJoCo's step (with a plant's physics: substeps, friction);
- ``control``: the control laws, the external force's torques and a plant's actuation;
- ``kinematics``: the kinematics read from the batch (and a plant's measurement);
- ``bookkeeping``: the lockstep loop's own work and the simulation's set-up per shard;
- ``settle``: the settle checks;
- ``predict_exact``, ``predict_linear``, ``predict_limits``, ``predict_traces``: each
  predictor (the exact equilibrium; eq. 8/13/18 a priori, online and at the fixed step; the
  limit-aware ones; eq. 8/13/18 along the traces);
- ``traces``: recording the trace samples in the loop;
- ``writing``: building the shards' Arrow tables in the workers, and writing them (Parquet),
  in the main process while the workers run on;
- ``startup``: the interpreter's start, the imports, the campaign's plan (configurations,
  collision checks), then each worker's start: its process, its imports and the compilation
  (or loading) of the kernels, until its first shard;
- ``finalize``: configs, profile and summary, after the last shard;
- ``idle``: workers waiting, at the end of the run for the last shard of another;
- ``other``: what is left (results sent between processes, the pool's own work).

The main process writes while the workers run: ``writing``'s main-process part overlaps them
and is counted apart from the rest (``main_writing_s``); the other shares add up to 1.

Prints one JSON object: ``wall_s``, ``workers``, ``shares`` and ``seconds`` per part,
``simulated_steps``, ``bare_us_per_step`` (the median of measurements before and after),
``floor_s``, ``wall_over_floor``; and in processor time, which other work on a shared machine
leaves nearly alone, ``shards_cpu_over_wall`` (the share of a processor the shards' processes
had), ``bare_cpu_us_per_step`` and ``shards_cpu_over_floor`` (the shards' processor time over
the campaign's steps at the bare step's). With ``--markdown``, the table on stderr; with
``--shards FILE``, every shard's timers in a JSON file.

    python3 benchmarks/campaign_profile.py [SCENARIO] [--workers N] [--out DIR] [--markdown]
"""

from __future__ import annotations

import time

STARTED = time.time()  # before the imports: run-campaign's own start-up counts them

import argparse  # noqa: E402
import json  # noqa: E402
import statistics  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
from pathlib import Path  # noqa: E402

from floor import bare_step_times, floor_s, shard_nsim, simulated_steps  # noqa: E402

from harness.campaign import store  # noqa: E402
from harness.campaign.runner import (  # noqa: E402
    Progress,
    default_shard_configs,
    default_workers,
    run_campaign,
)
from harness.campaign.shard import ShardOutput  # noqa: E402
from harness.scenario.loader import load_scenario  # noqa: E402

IMPORTED = time.time()

# Rows of the profile: (name, the shard timers it sums).
SHARD_ROWS = (
    ("mujoco_step", ("mujoco_step_s",)),
    ("control", ("control_s",)),
    ("kinematics", ("kinematics_s",)),
    ("bookkeeping", ("bookkeeping_s", "setup_s")),
    ("settle", ("settle_s",)),
    ("predict_exact", ("predict_exact_s",)),
    ("predict_linear", ("predict_linear_s",)),
    ("predict_limits", ("predict_limits_s",)),
    ("predict_traces", ("predict_traces_s",)),
    ("traces", ("traces_s",)),
    ("writing", ("tables_s",)),
)
LABELS = {
    "mujoco_step": "MuJoCo's step",
    "control": "control laws (and the force's torques)",
    "kinematics": "kinematics",
    "bookkeeping": "lockstep bookkeeping (and the simulation's set-up)",
    "settle": "settle checks",
    "predict_exact": "predictor: exact equilibrium",
    "predict_linear": "predictor: linear (a priori, online, fixed step)",
    "predict_limits": "predictor: limit-aware",
    "predict_traces": "predictor: linear, along the traces",
    "traces": "traces (recording)",
    "writing": "writing (the workers' Arrow tables)",
    "startup": "start-up and compilation",
    "finalize": "finalize (configs, profile, summary)",
    "idle": "idle workers",
    "other": "other (results between processes, the pool)",
}


def profile(
    outputs: list[ShardOutput], timings: dict[str, float], workers: int, run_started: float, wall_s: float
) -> dict[str, float]:
    """Seconds of the campaign's capacity (workers × wall) per part (see the module's docstring).

    Args:
        outputs: every shard the run computed.
        timings: the campaign's own timers (``manifest.json``'s ``timings``).
        workers: the worker processes.
        run_started: when the campaign's process started (``time.time()``) [s].
        wall_s: the campaign's wall time, from ``run_started`` [s].
    """
    seconds = {name: sum(o.timings.get(k, 0.0) for o in outputs for k in keys) for name, keys in SHARD_ROWS}
    before_run = wall_s - timings["run_s"] - timings["finalize_s"]  # start, imports, plan, checks
    run_start = run_started + before_run
    run_end = run_start + timings["run_s"]
    seconds["startup"] = workers * before_run
    seconds["idle"] = 0.0
    by_worker: dict[int, list[ShardOutput]] = {}
    for output in outputs:
        by_worker.setdefault(output.worker_pid, []).append(output)
    for shards in by_worker.values():
        first = min(o.started for o in shards)
        last = max(o.started + o.wall_s for o in shards)
        seconds["startup"] += first - run_start
        seconds["idle"] += run_end - last
    # Workers that never ran a shard (fewer shards than workers) idled through the run.
    seconds["idle"] += max(0, workers - len(by_worker)) * timings["run_s"]
    seconds["finalize"] = workers * timings["finalize_s"]
    seconds["other"] = workers * wall_s - sum(seconds.values())
    return seconds


def markdown(seconds: dict[str, float], capacity_s: float) -> str:
    """The profile as a Markdown table: part, seconds, share of workers × wall."""
    lines = ["| part | s | share |", "|---|---|---|"]
    for name, value in seconds.items():
        lines.append(f"| {LABELS[name]} | {value:.1f} | {100 * value / capacity_s:.1f} % |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("scenario", nargs="?", default="scenarios/paper-random.toml")
    parser.add_argument("--out", type=Path, default=None, help="output directory (default: a temporary one)")
    parser.add_argument("--workers", type=int, default=default_workers())
    parser.add_argument("--bare-repeat", type=int, default=5, help="bare-step measurements, before and after")
    parser.add_argument("--markdown", action="store_true", help="also print the table (stderr)")
    parser.add_argument("--shards", type=Path, default=None, help="every shard's timers to this JSON file")
    args = parser.parse_args(argv)
    scenario = load_scenario(args.scenario)
    outputs: list[ShardOutput] = []

    def collect(progress: Progress) -> None:
        outputs.append(progress.shard)
        print(f"[{progress.done}/{progress.total}] {progress.shard.name}", file=sys.stderr, flush=True)

    with tempfile.TemporaryDirectory() as tmp:
        out = args.out if args.out is not None else Path(tmp) / "out"
        shard_configs = default_shard_configs(scenario, args.workers)  # as run-campaign's
        nsim = shard_nsim(scenario, shard_configs)
        bare = bare_step_times(scenario, nsim, repeat=args.bare_repeat)
        # The campaign's wall time: its start-up (to the imports) and its run, not the bare steps.
        start_s = IMPORTED - STARTED
        run_start, run_start_epoch = time.perf_counter(), time.time()
        run_campaign(
            scenario, out, workers=args.workers, shard_configs=shard_configs, overwrite=True, progress=collect
        )
        wall_s = start_s + time.perf_counter() - run_start
        bare += bare_step_times(scenario, nsim, repeat=args.bare_repeat)
        timings = store.read_json(out / store.MANIFEST)["timings"]
        steps = simulated_steps(scenario, out)
    bare_s = statistics.median(wall for wall, _ in bare)
    bare_cpu_s = statistics.median(cpu for _, cpu in bare)
    # The shards' clocks count from the campaign's start; the bare steps before it are left out.
    seconds = profile(outputs, timings, args.workers, run_start_epoch - start_s, wall_s)
    capacity = args.workers * wall_s
    floor = floor_s(steps, bare_s, args.workers)
    shard_wall = sum(o.wall_s for o in outputs)
    shard_cpu = sum(o.timings["cpu_s"] for o in outputs)
    figures = {
        "scenario": scenario.name,
        "workers": args.workers,
        "wall_s": round(wall_s, 2),
        "shares": {name: round(value / capacity, 4) for name, value in seconds.items()},
        "seconds": {name: round(value, 2) for name, value in seconds.items()},
        "main_writing_s": round(timings["write_s"], 2),
        "simulated_steps": steps,
        "bare_us_per_step": round(bare_s * 1e6, 3),
        "floor_s": round(floor, 6),
        "wall_over_floor": round(wall_s / floor, 3),
        # Processor time: the shards' own, against the bare step's (what a quiet machine gives).
        "shards_cpu_over_wall": round(shard_cpu / shard_wall, 3),
        "bare_cpu_us_per_step": round(bare_cpu_s * 1e6, 3),
        "shards_cpu_over_floor": round(shard_cpu / (steps * bare_cpu_s), 3),
    }
    print(json.dumps(figures))
    if args.markdown:
        print(markdown(seconds, capacity), file=sys.stderr)
        print(f"| writing (main process, beside the workers) | {timings['write_s']:.1f} | |", file=sys.stderr)
    if args.shards is not None:
        shards = [
            {"name": o.name, "wall_s": o.wall_s, "started": o.started, "worker": o.worker_pid, **o.timings}
            for o in outputs
        ]
        args.shards.write_text(json.dumps({"figures": figures, "timings": timings, "shards": shards}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
