"""A whole campaign: sample the configurations, cut the episodes into shards, run the shards
not done yet, write each as it finishes, then gather the statistics from the files.

An output directory belongs to one scenario, recorded by the digest of the resolved scenario
in ``manifest.json``. Running the same scenario again on it resumes: whole shards are kept,
missing or damaged ones are run. Another scenario is refused unless ``overwrite`` is set.
"""

from __future__ import annotations

import math
import os
import signal
import subprocess
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path
from typing import Any, Protocol

import numpy as np
import pyarrow as pa

from harness.campaign import containment, schemas, statistics, store, table1
from harness.campaign.executors import run_dask, run_local
from harness.campaign.shard import AnyTask, Shard, ShardOutput, ShardTask
from harness.errors import CampaignInterruptedError, OutputError
from harness.prediction.dynamics import PinocchioDynamics, conditioning
from harness.robot.collision import SelfCollisionChecker
from harness.robot.model import load_robot
from harness.scenario.model import Scenario
from harness.stopwatch import Stopwatch

DEFAULT_SHARD_CONFIGS = 128
# Episodes per shard that a new campaign aims at: MuJoCo's batch step costs more per episode in
# larger batches when two workers share a processor's caches (benchmarks/README.md, "shard size").
DEFAULT_SHARD_EPISODES = 256
MIN_SHARDS_PER_WORKER = 4  # of a small campaign, so that no worker idles long at its end
_VERSIONED = ("mujoco", "pin", "example-robot-data", "numpy", "pandas", "pyarrow")


class CampaignScenario(Protocol):
    """What the runner reads of a campaign's scenario, of any kind: its name, seed and robot
    for the manifest, its resolved form and digest for resuming."""

    @property
    def name(self) -> str: ...

    @property
    def seed(self) -> int: ...

    @property
    def robot(self) -> Any: ...

    def digest(self) -> str: ...

    def resolved(self) -> dict[str, Any]: ...


class CampaignKind(Protocol):
    """What the runner needs of an experiment kind (the whole interface is
    :class:`harness.kinds.base.ExperimentKind`): plan the campaign, cut it into shard tasks,
    and write the kind's datasets and summary once every shard is written. The caller passes
    the kind, so that the runner knows no kind but the single-arm default."""

    def default_shard_configs(self, scenario: Any, workers: int) -> int: ...

    def plan(self, scenario: Any, shard_configs: int) -> Any: ...

    def shard_tasks(self, scenario: Any, plan: Any) -> list[AnyTask]: ...

    def finalize(self, scenario: Any, plan: Any, out_dir: Path) -> dict[str, Any]: ...


@dataclass(frozen=True)
class CampaignPlan:
    """The sampled configurations and the shards that cover every episode.

    Attributes:
        q_star: commanded configurations [rad], (n_configs, nv).
        self_collision: whether each collides with itself, (n_configs,).
        shards: the shards, controller-major.
    """

    q_star: np.ndarray
    self_collision: np.ndarray
    shards: tuple[Shard, ...]


def plan_campaign(scenario: Scenario, shard_configs: int = DEFAULT_SHARD_CONFIGS) -> CampaignPlan:
    """Sample the configurations from the scenario's seed and cut the campaign into shards of
    at most ``shard_configs`` configurations."""
    robot = load_robot(scenario.robot)
    rng = np.random.default_rng(scenario.seed)
    explicit = scenario.explicit_configurations()
    q_star = robot.sample_configurations(rng, scenario.n_configs) if explicit is None else explicit
    self_collision = SelfCollisionChecker(robot).collides(q_star)
    shards = tuple(
        Shard(
            controller_index=c, first_config=first, stop_config=min(first + shard_configs, scenario.n_configs)
        )
        for c in range(len(scenario.controllers))
        for first in range(0, scenario.n_configs, shard_configs)
    )
    return CampaignPlan(q_star=q_star, self_collision=self_collision, shards=shards)


def default_shard_configs(scenario: Scenario, workers: int) -> int:
    """Configurations per shard for a new campaign on ``workers`` workers: about
    :data:`DEFAULT_SHARD_EPISODES` episodes (42 configurations of the default campaign's six
    force steps), or fewer for a small campaign, so that it has at least
    :data:`MIN_SHARDS_PER_WORKER` shards per worker, each controller's configurations cut into
    pieces of equal size. With fewer shards than that, one worker would run the last shard
    alone while the others wait (a shard's episodes do not depend on its size)."""
    largest = max(1, DEFAULT_SHARD_EPISODES // max(1, len(scenario.forces.steps())))
    pieces = math.ceil(MIN_SHARDS_PER_WORKER * max(1, workers) / max(1, len(scenario.controllers)))
    return max(1, min(largest, math.ceil(scenario.n_configs / pieces)))


def shard_tasks(scenario: Scenario, plan: CampaignPlan) -> list[ShardTask]:
    """The worker task of every shard of the plan."""
    return [
        ShardTask(
            scenario=scenario,
            shard=shard,
            q_star=plan.q_star[shard.first_config : shard.stop_config],
            self_collision=plan.self_collision[shard.first_config : shard.stop_config],
        )
        for shard in plan.shards
    ]


class SingleArmCampaign:
    """The single-arm force-step campaign as a :class:`CampaignKind`: :func:`plan_campaign`,
    :func:`shard_tasks` and :func:`finalize`; :func:`run_campaign`'s default."""

    def default_shard_configs(self, scenario: Scenario, workers: int) -> int:
        return default_shard_configs(scenario, workers)

    def plan(self, scenario: Scenario, shard_configs: int) -> CampaignPlan:
        return plan_campaign(scenario, shard_configs)

    def shard_tasks(self, scenario: Scenario, plan: CampaignPlan) -> list[AnyTask]:
        return list(shard_tasks(scenario, plan))

    def finalize(self, scenario: Scenario, plan: CampaignPlan, out_dir: Path) -> dict[str, Any]:
        return finalize(scenario, plan, out_dir)


SINGLE_ARM_CAMPAIGN = SingleArmCampaign()


def prepare_output(out_dir: Path) -> None:
    """Create the output directory, or say clearly why it cannot be written."""
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
        probe = out_dir / ".write-test.tmp"
        probe.write_text("")
        probe.unlink()
    except OSError as exc:
        raise OutputError(f"cannot write to the output directory {out_dir}: {exc.strerror or exc}") from None


def open_output(
    scenario: CampaignScenario,
    out_dir: Path,
    shard_configs: int,
    overwrite: bool,
    log: Callable[[str], None],
    scenario_file: Path | None = None,
) -> dict[str, Any]:
    """Check that ``out_dir`` may receive this campaign; return the manifest to run under.

    A directory with the same scenario resumes under its recorded shard size; another
    scenario's is refused, or emptied when ``overwrite`` is set.
    """
    prepare_output(out_dir)
    manifest_path = out_dir / store.MANIFEST
    if overwrite:
        store.remove_campaign(out_dir)
    if manifest_path.exists():
        try:
            old = store.read_json(manifest_path)
            digest, name = old["scenario_digest"], old["scenario"]["name"]
            recorded_shard_configs = int(old["shard_configs"])
        except (OSError, ValueError, KeyError, TypeError) as exc:
            raise OutputError(
                f"{manifest_path} is unreadable ({exc.__class__.__name__}); pass --overwrite to start afresh"
            ) from None
        if digest != scenario.digest():
            raise OutputError(
                f"{out_dir} holds another campaign ('{name}', scenario digest {digest[:12]}), not "
                f"'{scenario.name}' ({scenario.digest()[:12]}): choose another --out, or pass "
                "--overwrite to delete it and start afresh"
            )
        if recorded_shard_configs != shard_configs:
            log(f"resuming with the recorded shard size of {recorded_shard_configs} configurations")
        old["shard_configs"] = recorded_shard_configs
        if scenario_file is not None:
            old["scenario_file"] = str(scenario_file.resolve())
        return old
    if any(
        (out_dir / folder).exists() and any((out_dir / folder).iterdir())
        for folder in (store.EPISODES, store.TRACES)
    ):
        raise OutputError(
            f"{out_dir} holds campaign files but no {store.MANIFEST}: choose another --out, or pass "
            "--overwrite to delete them"
        )
    return _new_manifest(scenario, shard_configs, scenario_file)


def run_campaign(
    scenario: CampaignScenario,
    out_dir: Path,
    *,
    executor: str = "local",
    workers: int = 1,
    scheduler: str | None = None,
    shard_configs: int | None = None,
    overwrite: bool = False,
    progress: Callable[[Progress], None] | None = None,
    log: Callable[[str], None] = lambda message: None,
    scenario_file: Path | None = None,
    kind: CampaignKind = SINGLE_ARM_CAMPAIGN,
) -> dict[str, Any]:
    """Run every shard not yet done, then write configs, profile, summary and manifest.

    Args:
        scenario: the campaign, of the kind ``kind``.
        out_dir: its output directory.
        executor: ``local`` (this machine's processes) or ``dask``.
        workers: worker processes (``local``, or ``dask`` without ``scheduler``).
        scheduler: address of a running Dask scheduler (``dask`` only).
        shard_configs: configurations per shard, for a new output directory; None for the
            kind's default on ``workers`` workers (``kind.default_shard_configs``, the one
            ``run-campaign`` uses). A resumed directory keeps its own.
        overwrite: delete what ``out_dir`` holds and start afresh.
        progress: called after each shard with its :class:`Progress`.
        log: called with a line for each notable event (resume, damaged shard).
        scenario_file: the file the scenario was read from, recorded in the manifest
            (``scenario_file``, absolute) for the renderer's replays.
        kind: the experiment kind that plans, cuts and finalises the campaign (the registry's,
            :func:`harness.kinds.registry.kind_of`); the single-arm campaign by default.

    Returns:
        The summary (as written to ``summary.json``). The manifest records the wall time and,
        in ``timings``, this process's own [s]: ``plan_s`` (sampling the configurations, their
        collision checks, the shard tasks), ``check_s`` (reading the shards already written),
        ``run_s`` (the shards' run, writing included), ``write_s`` (writing them) and
        ``finalize_s`` (configs, profile and summary).

    Raises:
        OutputError: ``out_dir`` cannot be written or holds another campaign.
        CampaignInterruptedError: on Ctrl-C; the shards finished so far are kept.
    """
    start = time.perf_counter()
    watch = Stopwatch()
    if shard_configs is None:
        shard_configs = kind.default_shard_configs(scenario, workers)
    manifest = open_output(scenario, out_dir, shard_configs, overwrite, log, scenario_file)
    plan = kind.plan(scenario, manifest["shard_configs"])
    tasks = kind.shard_tasks(scenario, plan)
    watch.lap("plan_s")
    removed = store.remove_temporary_files(out_dir)
    if removed:
        log(f"removed {removed} partly written files of an interrupted run")
    todo = []
    for task in tasks:
        damage = store.shard_damage(
            out_dir, task.name, task.expected_rows, task.episode_ids, task.declared_schemas
        )
        if damage is None:
            continue
        if damage != "missing":
            log(f"shard {task.name} is damaged ({damage}): recomputing it")
        todo.append(task)
    done = len(tasks) - len(todo)
    if done:
        log(f"resuming: {done} of {len(tasks)} shards already done in {out_dir}")
    manifest.update(complete=False, executor=executor, workers=workers)
    store.write_json(manifest, out_dir / store.MANIFEST)
    kept_before = done
    watch.lap("check_s")
    write_s = 0.0
    # Shards run in this process only with one local worker: Ctrl-C may then interrupt the
    # shard at once; a pool or a cluster is left to stop on the flag at a safe point.
    in_process = executor == "local" and workers <= 1
    with interrupt_flag(log, raise_at_once=in_process) as interrupted:
        try:
            for output in _execute(todo, executor, workers, scheduler, interrupted):
                write_start = time.perf_counter()
                store.write_shard(out_dir, output.name, output.episodes, output.traces)
                write_s += time.perf_counter() - write_start
                done += 1
                if progress is not None:
                    progress(Progress(done, len(tasks), kept_before, output))
                if interrupted.is_set():
                    raise KeyboardInterrupt
            if interrupted.is_set():
                raise KeyboardInterrupt
        except KeyboardInterrupt:
            raise CampaignInterruptedError(done, len(tasks), out_dir) from None
    watch.lap("run_s")
    summary = kind.finalize(scenario, plan, out_dir)
    watch.lap("finalize_s")
    manifest["complete"] = True
    manifest["wall_time_s"] = time.perf_counter() - start
    manifest["timings"] = watch.seconds | {"write_s": write_s}
    store.write_json(manifest, out_dir / store.MANIFEST)
    return summary


def _execute(
    tasks: list[AnyTask], executor: str, workers: int, scheduler: str | None, interrupted: threading.Event
) -> Iterator[ShardOutput]:
    if executor == "dask":
        return run_dask(tasks, scheduler=scheduler, workers=workers, interrupted=interrupted)
    return run_local(tasks, workers, interrupted)


@dataclass(frozen=True)
class Progress:
    """Where a campaign stands after a shard.

    Attributes:
        done: shards finished, those kept from an earlier run included.
        total: shards in all.
        kept_before: shards kept from an earlier run (not computed by this one).
        shard: the shard just finished.
    """

    done: int
    total: int
    kept_before: int
    shard: ShardOutput

    def eta_s(self, elapsed_s: float) -> float:
        """Seconds left, at the pace of the shards this run computed in ``elapsed_s`` [s]."""
        computed = self.done - self.kept_before
        return elapsed_s / computed * (self.total - self.done)


@contextmanager
def interrupt_flag(log: Callable[[str], None], *, raise_at_once: bool) -> Iterator[threading.Event]:
    """Ctrl-C (SIGINT), and SIGTERM (what a batch system sends a job it stops), recorded for
    the duration of a campaign, so that none is ever lost.

    The handler sets the event; the executors check it while they wait, the loop after each
    shard, and stop. With ``raise_at_once`` it also raises KeyboardInterrupt, as Python's own
    handler does, for shards running in this process. Not otherwise: an exception raised
    wherever the main thread happens to be can leave a lock of the process pool held (inside
    ``concurrent.futures.wait``, say), and its manager thread, which the interpreter waits for
    at exit, then waits forever. Python may also run a handler where an exception is ignored
    (a finalizer, a weakref callback), which the event survives. Outside the main thread
    (where no handler can be installed) the event is never set and Ctrl-C keeps Python's
    default.
    """
    event = threading.Event()

    def handler(signum: int, frame: object) -> None:
        if not event.is_set():
            log("interrupted: stopping the workers; the finished shards are kept")
        event.set()
        if raise_at_once:
            raise KeyboardInterrupt

    try:
        previous = {signum: signal.signal(signum, handler) for signum in (signal.SIGINT, signal.SIGTERM)}
    except ValueError:  # not the main thread
        yield event
        return
    try:
        yield event
    finally:
        for signum, action in previous.items():
            signal.signal(signum, action)


def finalize(scenario: Scenario, plan: CampaignPlan, out_dir: Path) -> dict[str, Any]:
    """Write ``configs.parquet``, ``profile.parquet`` and ``summary.json`` from the shards, and
    ``polytopes.parquet`` when the forces have a box."""
    if scenario.forces.box_n is not None or scenario.configurations is not None:
        episodes = store.read_episodes(out_dir)  # containment and Table I read the vectors
    else:  # the statistics read a few values per episode, not the vectors: memory stays small
        episodes = store.read_episodes_compact(out_dir, statistics.measures, statistics.VECTORS_READ)
    configs: dict[str, Any] = {
        "config_id": pa.array(np.arange(scenario.n_configs), pa.int32()),
        "q_star": store.vectors(plan.q_star),
        "exclusion": pa.array(["self_collision" if c else None for c in plan.self_collision], pa.string()),
    }
    measures = conditioning(PinocchioDynamics(load_robot(scenario.robot)), plan.q_star)
    for column, values in vars(measures).items():
        configs[column] = pa.array(values, pa.float64())
    for spec in scenario.controllers:
        rows = episodes[episodes["controller"] == spec.name]
        first_failure = rows[rows["status"] != "ok"].groupby("config_id")["status"].first()
        status = first_failure.reindex(np.arange(scenario.n_configs)).fillna("ok")
        configs[f"status_{spec.name}"] = pa.array(status.to_numpy(dtype=object), pa.string())
    configs_schema = schemas.configs_schema(plan.q_star.shape[1], [c.name for c in scenario.controllers])
    store.write_parquet(schemas.table(configs, configs_schema), out_dir / store.CONFIGS)
    blocks = store.trace_error_blocks(out_dir, statistics.profile_episode_ids(episodes))
    profile = statistics.error_profile(episodes, blocks)
    store.write_parquet(schemas.table_from_frame(profile, schemas.profile_schema()), out_dir / store.PROFILE)
    summary = statistics.summarize(episodes, scenario.n_configs, scenario.reductions())
    summary["scenario"] = scenario.name
    summary["kept_episodes"] = int(statistics.kept_episodes(episodes).sum())
    if scenario.forces.box_n is not None:
        polytopes = containment.polytope_table(scenario, plan.q_star, episodes)
        store.write_parquet(containment.to_arrow(polytopes), out_dir / store.POLYTOPES)
        summary["polytopes"] = containment.summarize(polytopes, scenario.forces.box_inside_tol)
    if scenario.configurations is not None:
        rows = table1.table1_frame(episodes, scenario.repetitions)
        store.write_parquet(schemas.table_from_frame(rows, schemas.table1_schema()), out_dir / table1.TABLE1)
        summary["table1"] = table1.overall(rows, episodes)
    store.write_json(summary, out_dir / store.SUMMARY)
    return summary


def _new_manifest(
    scenario: CampaignScenario, shard_configs: int, scenario_file: Path | None
) -> dict[str, Any]:
    versions: dict[str, str | None] = {}
    for name in _VERSIONED:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = None
    return {
        "scenario": scenario.resolved(),
        "scenario_digest": scenario.digest(),
        "scenario_file": None if scenario_file is None else str(scenario_file.resolve()),
        "robot": scenario.robot.resolved() | {"joints": list(load_robot(scenario.robot).joint_names)},
        "seed": scenario.seed,
        "versions": versions,
        "git_commit": _git_commit(),
        "shard_configs": shard_configs,
        "started": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "complete": False,
        "wall_time_s": None,
    }


def _git_commit() -> str | None:
    try:
        out = subprocess.run(
            ["git", "rev-parse", "HEAD"],
            cwd=Path(__file__).resolve().parent,
            capture_output=True,
            text=True,
            timeout=5,
            check=True,
        )
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip() or None


def default_workers() -> int:
    """This machine's CPU count."""
    return os.cpu_count() or 1
