"""A recording as one more experiment kind, behind the functions every kind will expose
(issue 19's registry): :func:`plan`, :func:`tasks`, :func:`run_shard`, :func:`finalize`,
:func:`summarize`, :func:`console_table`, :func:`report_sections` and
:func:`regression_figures`; :func:`run` chains them for ``validate-recording``.

The output directory is a campaign's: ``manifest.json`` (``kind`` = ``recording``, the
resolved recording TOML, the digests of the recording's files), ``episodes/`` (one row per
step, the campaign's episodes schema: ``dev_sim`` holds the *measured* deviation), ``steps/``
(nothing else: a recording has no simulated traces), ``table1.parquet`` when the steps group
into configurations, axes and magnitudes, ``summary.json`` and ``report/``.

The predictions are a campaign's, for the recording's controller and gains, on Pinocchio's
model: the paper's linear one online (H at the plateau's configuration) and a priori (H at the
commanded configuration, or the measured rest when none is known), the exact equilibrium and
the limit-aware one (:mod:`harness.campaign.shard`'s columns).
"""

from __future__ import annotations

import subprocess
import time
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pyarrow as pa

from harness.analysis.regression import summary_figures
from harness.campaign import schemas, statistics, store, table1
from harness.campaign.runner import prepare_output
from harness.campaign.shard import (
    ShardOutput,
    predict_shard_exact,
    prediction_dynamics,
    prediction_kinematics,
)
from harness.campaign.shard_columns import episode_limit_columns, exact_columns
from harness.errors import OutputError
from harness.prediction.linear import predict_deviation
from harness.recording.alignment import AlignedRecording, align, read_streams
from harness.recording.config import RecordingSpec
from harness.recording.grouping import configurations, nominal_forces, world_axes
from harness.recording.measurement import OK, STATUSES, Measurements, measure_steps
from harness.recording.report import render_recording_report, sections
from harness.recording.schema import WRENCH
from harness.recording.segmentation import SEGMENTATION, Step, departure, find_steps
from harness.recording.twin import TwinResults, TwinSteps, simulate_twin
from harness.robot.model import Robot, load_robot
from harness.scenario.model import AXES, Scenario, Timing
from harness.scenario.plant import Plant

KIND = "recording"
SHARD = "recording"


@dataclass(frozen=True)
class RecordingPlan:
    """The recording read and its steps found and measured.

    Attributes:
        spec: the recording TOML.
        robot: the arm.
        aligned: the streams on the joint states' clock.
        steps: the steps found.
        measured: what each step measured.
        config_id: each step's configuration (a commanded one's index, or a group of rests).
        q_star: each step's commanded configuration (its measured rest when none is known).
        axis: each step's world axis (``x``, ``y``, ``z``) or ``vector``.
        force_n: the force's signed component along that axis (its norm for ``vector``) [N].
        nominal_n: the nominal force magnitude of its Table I cell [N].
    """

    spec: RecordingSpec
    robot: Robot
    aligned: AlignedRecording
    steps: list[Step]
    measured: Measurements
    config_id: np.ndarray
    q_star: np.ndarray
    axis: np.ndarray
    force_n: np.ndarray
    nominal_n: np.ndarray


def plan(spec: RecordingSpec) -> RecordingPlan:
    """Read, check and align the streams; find, measure and group the steps.

    Raises:
        RecordingError: the recording cannot be used (the message names the file, topic or
            column).
    """
    robot = load_robot(spec.robot)
    aligned = align(spec, read_streams(spec))
    steps = find_steps(aligned.t, aligned.wrench[:, :3], spec.segmentation, spec.streams[WRENCH].label())
    measured = measure_steps(spec, robot, aligned, steps)
    config_id, q_star = configurations(spec, measured.q_rest)
    axis, force_n = world_axes(measured.force)
    return RecordingPlan(
        spec, robot, aligned, steps, measured, config_id, q_star, axis, force_n, nominal_forces(spec, force_n)
    )


@dataclass(frozen=True)
class RecordingTask:
    """A recording's one shard: every step, predicted (and replayed under ``replay``)."""

    plan: RecordingPlan
    replay: Plant | None = None

    @property
    def name(self) -> str:
        """The shard's file stem."""
        return SHARD


def tasks(recording: RecordingPlan, replay: Plant | None = None) -> list[RecordingTask]:
    """The shards of a recording: one (its steps are few, and predicted in one batch)."""
    return [RecordingTask(recording, replay)]


def prediction_scenario(spec: RecordingSpec, n_steps: int) -> Scenario:
    """The recording as the campaign's predictors see it: its robot, controller and control
    period, the nominal model (the ideal plant)."""
    return Scenario(
        name=spec.name,
        seed=0,
        n_configs=max(1, n_steps),
        timing=Timing(dt=spec.dt),
        controllers=(spec.controller,),
        robot=spec.robot,
    )


def twin_steps(recording: RecordingPlan, rows: np.ndarray) -> TwinSteps:
    """What the twin replays of the steps ``rows``."""
    m = recording.measured
    return TwinSteps(
        q_rest=m.q_rest[rows],
        q_target=recording.q_star[rows],
        profiles=tuple(m.profiles[k] for k in rows),
        profile_dt=m.profile_dt,
        force=m.force[rows],
        duration_s=np.array(
            [recording.aligned.t[recording.steps[k].plateau[1] - 1] - m.t_onset[k] for k in rows]
        ),
    )


def replay(recording: RecordingPlan, plant: Plant, rows: np.ndarray | None = None) -> TwinResults:
    """The twin of the steps ``rows`` (those measured, by default) under ``plant``."""
    if rows is None:
        rows = measured_rows(recording)
    spec = recording.spec
    return simulate_twin(
        recording.robot,
        spec.controller.build(),
        twin_steps(recording, rows),
        plant,
        dt=spec.dt,
        settle_tol=spec.segmentation.settle_tol,
    )


def measured_rows(recording: RecordingPlan) -> np.ndarray:
    """The steps that have a measurement (rest and plateau windows), those a twin can replay."""
    m = recording.measured
    return np.flatnonzero(np.isfinite(m.q_rest).all(axis=1) & np.isfinite(m.force).all(axis=1))


def run_shard(task: RecordingTask) -> ShardOutput:
    """Predict every step's deviation (and replay it): the episodes table."""
    start = time.perf_counter()
    rec, spec = task.plan, task.plan.spec
    m = rec.measured
    n = len(m)
    scenario = prediction_scenario(spec, n)
    controller = spec.controller.build()
    force = m.force
    usable = np.isfinite(m.q_rest).all(axis=1) & np.isfinite(force).all(axis=1)
    q_star = np.where(usable[:, None], rec.q_star, np.nan)
    q_final = np.where(usable[:, None], m.q_plateau, np.nan)
    dev = np.where(usable[:, None], m.dev, np.nan)
    dynamics = prediction_dynamics(scenario)
    pred_online = predict_deviation(controller, dynamics, q_final, np.nan_to_num(force))
    pred_apriori = predict_deviation(controller, dynamics, q_star, np.nan_to_num(force))
    exact = predict_shard_exact(scenario, spec.controller.build(), q_star, np.nan_to_num(force))
    limits = episode_limit_columns(
        prediction_kinematics(scenario),
        spec.controller.build(),
        q_star,
        np.nan_to_num(force),
        q_final,
        dev,
        exact,
        pred_apriori,
    )
    norm = np.linalg.norm(dev, axis=1)
    columns: dict[str, Any] = {
        "episode_id": pa.array(np.arange(n), pa.int64()),
        "config_id": pa.array(rec.config_id, pa.int32()),
        "controller": pa.array([spec.controller.name] * n, pa.string()),
        "axis": pa.array(rec.axis, pa.string()),
        "force_n": pa.array(rec.force_n, pa.float64()),
        "force": store.vectors(force),
        "status": pa.array(m.status, pa.string()),
        "q_star": store.vectors(q_star),
        "q_final": store.vectors(q_final),
        "dev_sim": store.vectors(dev),
        "dev_pred_online": store.vectors(pred_online),
        "dev_pred_apriori": store.vectors(pred_apriori),
        "err_online": pa.array(np.linalg.norm(pred_online, axis=1) - norm, pa.float64()),
        "err_apriori": pa.array(np.linalg.norm(pred_apriori, axis=1) - norm, pa.float64()),
        "settle_spread": pa.array(m.settle_spread, pa.float64()),
        "force_s": pa.array(m.t_release - m.t_onset, pa.float64()),
        "settle_spread_rad": pa.array(np.full(n, np.nan), pa.float64()),
        "settle_drift": pa.array(m.settle_drift, pa.float64()),
        "dev_fixed": store.vectors(dev),
        "dev_pred_fixed": store.vectors(pred_online),
        **exact_columns(exact, dev, np.where(usable[:, None], m.rot, np.nan)),
        **limits,
        # The recording's own columns.
        "t_onset": pa.array(m.t_onset, pa.float64()),
        "t_release": pa.array(m.t_release, pa.float64()),
        "nominal_n": pa.array(rec.nominal_n, pa.float64()),
        "q_before": store.vectors(m.q_rest),
        "dev_se": pa.array(m.dev_se, pa.float64()),
        "dev_after": store.vectors(m.dev_after),
        "force_std": pa.array(m.force_std, pa.float64()),
        "rest_drift": pa.array(m.rest_drift, pa.float64()),
        "bias": store.vectors(m.bias),
    }
    if task.replay is not None:
        rows = measured_rows(rec)
        twin = replay(rec, task.replay, rows)
        dev_twin = np.full((n, 3), np.nan)
        dev_twin[rows] = twin.dev
        twin_status = np.full(n, None, dtype=object)
        twin_status[rows] = twin.status
        columns["dev_twin"] = store.vectors(dev_twin)
        columns["twin_status"] = pa.array(twin_status, pa.string())
        columns["err_twin"] = pa.array(np.linalg.norm(dev_twin, axis=1) - norm, pa.float64())
        columns["twin_gap"] = pa.array(np.linalg.norm(dev_twin - dev, axis=1), pa.float64())
    counts = {s: int((m.status == s).sum()) for s in STATUSES}
    return ShardOutput(
        name=SHARD,
        episodes=schemas.table(
            columns, schemas.recording_episodes_schema(q_star.shape[1], task.replay is not None)
        ),
        traces=pa.table({"episode_id": pa.array([], pa.int64())}),
        status_counts=counts,
        wall_s=time.perf_counter() - start,
    )


def summarize(episodes: pd.DataFrame, n_steps: int) -> dict[str, Any]:
    """The campaign's static statistics over the ``ok`` steps (each step its own
    configuration: a recording keeps every step that is ``ok``), and the recording's own."""
    per_step = episodes.assign(config_id=episodes["episode_id"])
    summary = statistics.summarize(per_step, n_steps)
    summary["kind"] = KIND
    summary["steps"] = {
        "found": len(episodes),
        "by_status": {s: int((episodes["status"] == s).sum()) for s in STATUSES},
        "configurations": int(episodes.loc[episodes["config_id"] >= 0, "config_id"].nunique()),
    }
    ok = episodes[episodes["status"] == OK]
    if len(ok):
        summary["steps"]["dev_se_median_m"] = float(np.median(ok["dev_se"]))
        summary["steps"]["dev_se_max_m"] = float(np.max(ok["dev_se"]))
        summary["steps"]["deviation_median_m"] = float(
            np.median(np.linalg.norm(np.stack(ok["dev_sim"]), axis=1))
        )
    if "dev_twin" in episodes:
        both = ok[ok["twin_status"] == "ok"]
        gap = both["twin_gap"].to_numpy()
        summary["twin"] = {
            "steps": len(both),
            "gap": statistics.describe(gap) if len(gap) else None,
            "rms_gap_m": float(np.sqrt(np.mean(gap**2))) if len(gap) else None,
            "err_twin": statistics.describe(both["err_twin"].to_numpy()) if len(gap) else None,
        }
    return summary


def finalize(recording: RecordingPlan, out_dir: Path) -> dict[str, Any]:
    """Write ``table1.parquet`` (when the steps group into Table I's cells) and
    ``summary.json`` from the episodes written."""
    episodes = store.read_episodes(out_dir)
    summary = summarize(episodes, len(episodes))
    summary["scenario"] = recording.spec.name
    axes_ok = episodes[(episodes["status"] == OK) & episodes["axis"].isin(AXES)]
    (out_dir / store.TABLE1).unlink(missing_ok=True)
    if len(axes_ok):
        cells = table1.table1_frame(episodes.assign(force_n=episodes["nominal_n"]), 1)
        cells = cells[cells["n"] > 0].reset_index(drop=True)
        store.write_parquet(schemas.table_from_frame(cells, schemas.table1_schema()), out_dir / store.TABLE1)
        summary["table1"] = table1.overall(cells, episodes)
    store.write_json(summary, out_dir / store.SUMMARY)
    write_segmentation(recording, out_dir)
    return summary


_PLOT_POINTS = 20_000


def write_segmentation(recording: RecordingPlan, out_dir: Path) -> None:
    """``segmentation.parquet``: the force's departure from its resting level over time [N],
    the largest of each of at most 20 000 bins (so no step is lost), for the report."""
    t = recording.aligned.t
    r = departure(recording.aligned.wrench[:, :3])
    bins = max(1, len(t) // _PLOT_POINTS)
    k = len(t) // bins * bins
    peak = r[:k].reshape(-1, bins).max(axis=1)
    times = t[:k].reshape(-1, bins)[:, 0]
    store.write_parquet(
        pa.table({"t": pa.array(times, pa.float64()), "departure_n": pa.array(peak, pa.float64())}),
        out_dir / SEGMENTATION,
    )


def _manifest(recording: RecordingPlan, replay_plant: Plant | None) -> dict[str, Any]:
    spec = recording.spec
    resolved = spec.resolved()
    if replay_plant is not None:
        resolved["replay_plant"] = replay_plant.resolved()
    files = spec.file_digests()
    digest = spec.digest(files)
    return {
        "kind": KIND,
        "scenario": resolved,
        "scenario_digest": digest,
        "recording": {
            "toml": str(spec.path),
            "files": files,
            "rates_hz": recording.aligned.rates_hz,
            "span_s": [float(recording.aligned.t[0]), float(recording.aligned.t[-1])],
        },
        "robot": spec.robot.resolved() | {"joints": list(recording.robot.joint_names)},
        "seed": None,
        "versions": _versions(),
        "git_commit": _git_commit(),
        "started": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "complete": False,
        "wall_time_s": None,
    }


def _versions() -> dict[str, str | None]:
    out: dict[str, str | None] = {}
    for name in ("mujoco", "pin", "numpy", "pandas", "pyarrow", "rosbags"):
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    return out


def _git_commit() -> str | None:
    try:
        done = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=Path(__file__).parent, capture_output=True, text=True, timeout=5
        )
    except (OSError, subprocess.SubprocessError):
        return None
    return done.stdout.strip() or None


def _refuse_other_output(spec: RecordingSpec, out_dir: Path) -> None:
    """A directory holding a campaign, or another recording's output, is not overwritten.

    Raises:
        OutputError: ``out_dir`` holds something else.
    """
    path = out_dir / store.MANIFEST
    if not path.exists():
        if any((out_dir / store.EPISODES).glob("*.parquet")):
            raise OutputError(f"{out_dir} holds episodes but no {store.MANIFEST}: choose another --out")
        return
    try:
        manifest = store.read_json(path)
        name = manifest["scenario"]["name"]
    except (OSError, ValueError, KeyError, TypeError):
        raise OutputError(f"{path} is unreadable: choose another --out") from None
    if not is_recording(manifest) or name != spec.name:
        what = "a recording's output" if is_recording(manifest) else "a campaign"
        raise OutputError(
            f"{out_dir} holds {what} ('{name}'), not recording '{spec.name}': choose another --out"
        )


def run(spec: RecordingSpec, out_dir: Path, replay_plant: Plant | None = None) -> dict[str, Any]:
    """``validate-recording``: plan, the one shard, finalize; the manifest last, complete."""
    start = time.perf_counter()
    prepare_output(out_dir)
    _refuse_other_output(spec, out_dir)
    recording = plan(spec)
    manifest = _manifest(recording, replay_plant)
    store.write_json(manifest, out_dir / store.MANIFEST)
    for task in tasks(recording, replay_plant):
        output = run_shard(task)
        for old in (out_dir / store.EPISODES).glob("*.parquet"):
            old.unlink()
        store.write_parquet(output.episodes, out_dir / store.EPISODES / f"{output.name}.parquet")
    summary = finalize(recording, out_dir)
    manifest.update(complete=True, wall_time_s=time.perf_counter() - start)
    store.write_json(manifest, out_dir / store.MANIFEST)
    return summary


def console_table(summary: dict[str, Any]) -> str:
    """The end-of-run table: the steps by status, the static errors over the ``ok`` steps."""
    steps = summary["steps"]
    lines = [
        f"steps found: {steps['found']} ("
        + ", ".join(f"{k} {v}" for k, v in steps["by_status"].items() if v)
        + f"), {steps['configurations']} configurations",
    ]
    if "dev_se_median_m" in steps:
        lines.append(
            f"measured deviations: median {steps['deviation_median_m'] * 1e3:.3f} mm; noise (standard error) "
            f"median {steps['dev_se_median_m'] * 1e6:.3f} µm, largest {steps['dev_se_max_m'] * 1e6:.3f} µm"
        )
    header = (
        f"{'controller':<20}{'axis':<8}{'n':>5}{'online med':>12}{'online IQR':>12}{'apriori med':>13}"
        f"{'exact med':>12}{'|dev| med':>11}"
    )
    lines += ["error ‖ε̂‖ − ‖ε‖ over the ok steps, in mm (|dev| in mm)", header, "-" * len(header)]
    for controller, entry in summary["controllers"].items():
        for axis, stats in entry["axes"].items():
            exact = stats.get("exact", {"median": float("nan")})
            lines.append(
                f"{controller:<20}{axis:<8}{stats['online']['n']:>5}{stats['online']['median'] * 1e3:>12.4g}"
                f"{stats['online']['iqr'] * 1e3:>12.4g}{stats['apriori']['median'] * 1e3:>13.4g}"
                f"{exact['median'] * 1e3:>12.4g}{stats['deviation_norm']['median'] * 1e3:>11.4g}"
            )
    for controller, figures in summary.get("table1", {}).get("controllers", {}).items():
        lines.append(
            f"Table I ({controller}, {figures['cells']} cells): "
            f"norm error {figures['norm_error_mean'] * 1e3:.2f} ± "
            f"{figures['norm_error_std'] * 1e3:.2f} mm, expected {figures['expected_norm_mean'] * 1e3:.2f} ± "
            f"{figures['expected_norm_std'] * 1e3:.2f} mm, "
            f"{100 * figures['overestimated']:.0f} % of the cells "
            "overestimated (paper: 2.35 ± 1.67, 12.21 ± 6.97 mm, 95 %)"
        )
    twin = summary.get("twin")
    if twin and twin["gap"]:
        lines.append(
            f"twin: {twin['steps']} steps, |ε_twin − ε| median {twin['gap']['median'] * 1e6:.3g} µm, "
            f"rms {twin['rms_gap_m'] * 1e6:.3g} µm"
        )
    return "\n".join(lines)


def report_sections(out_dir: Path, report_dir: Path) -> list[str]:
    """The report's sections (HTML) of a recording's output directory."""
    return sections(out_dir, report_dir)


def render_report(out_dir: Path, report_dir: Path) -> Path:
    """``campaign-report`` on a recording: the page of :mod:`harness.recording.report`."""
    return render_recording_report(out_dir, report_dir)


def regression_figures(summary: dict[str, Any], path: Path) -> dict[str, float | None]:
    """The figures ``check-regression`` compares: a campaign's (kept counts are the ``ok``
    steps, the errors' medians and IQRs per axis), and the number of steps found."""
    figures = summary_figures(summary, path)
    figures["steps.found.kept_configs"] = float(summary["steps"]["found"])
    return figures


def is_recording(manifest: Any) -> bool:
    """Whether a manifest is a recording's."""
    return isinstance(manifest, dict) and manifest.get("kind") == KIND
