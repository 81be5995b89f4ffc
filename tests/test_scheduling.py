"""Which shard runs when: warm-ups first, longest first, and shards that keep every worker busy.

Where and in which order shards run never changes their results (each shard is a pure
function of its task): these tests check the order itself.
"""

from __future__ import annotations

import math

import numpy as np

from harness.campaign.executors import Schedule
from harness.campaign.runner import DEFAULT_SHARD_EPISODES, default_shard_configs, plan_campaign, shard_tasks
from harness.campaign.shard import (
    AnyTask,
    ShardOutput,
    ShardTask,
    kernel_key,
    run_shard,
    timeline_of,
    warm_up_tasks,
)
from harness.scenario.loader import load_scenario
from harness.simulation.lockstep import Status
from tests.conftest import SMALL_SCENARIO, write_scenario


def _tasks(tmp_path, n_configs=6, shard_configs=2):
    """The small scenario's shard tasks, two controllers, forces held until still."""
    text = SMALL_SCENARIO.replace("n_configs = 3", f"n_configs = {n_configs}")
    text = text.replace("force_max = 1.0", "force_max = 3.0")
    scenario = load_scenario(write_scenario(tmp_path, text))
    return scenario, shard_tasks(scenario, plan_campaign(scenario, shard_configs))


def _first_config(task: AnyTask) -> int:
    assert isinstance(task, ShardTask)
    return task.shard.first_config


def _output(name: str, wall_s: float) -> ShardOutput:
    return ShardOutput(name=name, episodes=None, traces=None, status_counts={}, wall_s=wall_s)  # type: ignore[arg-type]


def test_warm_ups_are_one_short_single_configuration_shard_per_controller(tmp_path):
    """One warm-up per controller, of one configuration that does not collide with itself,
    over a timeline of a few tens of steps that still has every phase and a settle check;
    it runs the whole shard pipeline."""
    scenario, tasks = _tasks(tmp_path)
    warm_ups = warm_up_tasks(tasks)
    assert [kernel_key(w) for w in warm_ups] == [0, 1]
    for warm_up in warm_ups:
        assert warm_up.q_star.shape == (1, 7) and not warm_up.self_collision.any()
        timeline = timeline_of(warm_up.scenario)
        assert 0 < timeline.force_on < timeline.force_off < timeline.force_off_max < timeline.end + 30 < 100
        output = run_shard(warm_up)
        assert output.episodes.num_rows == len(scenario.forces.steps())
        assert set(output.episodes.column("status").to_pylist()) <= {s.name for s in Status}


def test_the_schedule_starts_warm_ups_first_and_holds_back_their_shards(tmp_path):
    """Warm-ups are handed out first; while a controller's warm-up runs, its shards wait for
    another controller's, and only go when nothing else is left."""
    _, tasks = _tasks(tmp_path)
    warm_ups = warm_up_tasks(tasks)
    schedule = Schedule(tasks, warm_ups)
    assert [schedule.next() for _ in warm_ups] == [(w, True) for w in warm_ups]
    schedule.warmed(warm_ups[1])
    first, warm = schedule.next()
    assert not warm and kernel_key(first) == 1  # controller 0 still compiling
    while any(kernel_key(t) == 1 for t in schedule._tasks):
        assert kernel_key(schedule.next()[0]) == 1
    # Only controller 0's shards are left: they go, compiled or not.
    assert kernel_key(schedule.next()[0]) == 0


def test_the_schedule_runs_the_longest_shard_first(tmp_path):
    """A controller not started yet goes first (one shard of each, to learn its time); then
    the shard expected to take longest, its episodes times its controller's seconds per
    episode so far, so that the shortest are left for the end."""
    _, tasks = _tasks(tmp_path, n_configs=5, shard_configs=2)  # 2, 2 and 1 configurations each
    schedule = Schedule(tasks)
    first, second = schedule.next()[0], schedule.next()[0]
    assert [(kernel_key(t), _first_config(t)) for t in (first, second)] == [(0, 0), (1, 0)]
    schedule.done(first, _output(first.name, 1.0))  # controller 0: 1 s for 8 episodes
    schedule.done(second, _output(second.name, 10.0))  # controller 1: 10 s for 8 episodes
    order = [schedule.next()[0] for _ in range(len(tasks) - 2)]
    # Expected: 10 s, 5 s (controller 1's 2 and 1 configurations), then 1 s and 0.5 s.
    assert [(kernel_key(t), _first_config(t)) for t in order] == [(1, 2), (1, 4), (0, 2), (0, 4)]
    assert not schedule


def test_a_small_campaign_gets_at_least_four_shards_per_worker(tmp_path):
    """The default shard size holds about DEFAULT_SHARD_EPISODES episodes for a large campaign
    and cuts a small one into equal pieces, at least four shards per worker in all."""
    scenario, _ = _tasks(tmp_path, n_configs=64)
    for workers in (1, 2, 3, 8):
        size = default_shard_configs(scenario, workers)
        shards = len(scenario.controllers) * math.ceil(scenario.n_configs / size)
        assert shards >= 4 * workers or size == 1
        assert np.ptp(np.diff([*range(0, scenario.n_configs, size), scenario.n_configs])) <= size
    default = load_scenario("scenarios/paper-random.toml")
    assert default_shard_configs(default, 2) == DEFAULT_SHARD_EPISODES // len(default.forces.steps()) == 42
