"""Generated test recordings: the harness's own imperfect plant recorded as a lab would.

A scenario with explicit configurations (``scenarios/paper-table1.toml``: the Table I protocol
at the ISO-cube corners) is simulated under dry Coulomb friction at a scale ``S`` that the
recording does not tell: its Coulomb torques (the published ones for the Panda when the
scenario has none) times ``S``. Every episode is the scenario's (the move from q0, the hold,
the force step, the release; the paper's fixed force step, ``timing.force`` long), and the
episodes follow each other in time, the robot put back at q0 between two (the joint states
jump there, at rest and without force). What is recorded, as real devices would:

- the joint states at the control rate (1 kHz), with white encoder noise;
- the wrench at the tool point, in a sensor frame fixed on the flange, at another rate, with
  white noise, a constant bias and an offset of the sensor's clock (none of which the
  recording TOML tells);

written as Parquet tables or as a ROS 2 (sqlite3 or MCAP) or ROS 1 bag, with its
``RECORDING.toml`` and ``truth.parquet``: per episode the generating simulation's own
deviation, force and status, for checking what the analysis finds.
"""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow as pa

from harness.campaign import store
from harness.campaign.shard import start_configurations
from harness.errors import RecordingError
from harness.recording.measurement import ToolKinematics
from harness.recording.schema import JOINTS, WRENCH
from harness.recording.writers import TOPICS, RecordingWriter
from harness.robot.model import load_robot
from harness.scenario.loader import load_scenario
from harness.scenario.model import Scenario
from harness.simulation.episodes import simulate_episodes
from harness.simulation.friction import GAZ2019_COULOMB_NM
from harness.simulation.lockstep import Timeline

RECORDING_TOML = "RECORDING.toml"
TRUTH = "truth.parquet"
SENSOR_FRAME = "ft_sensor"


@dataclass(frozen=True)
class Devices:
    """How the generated recording's devices measure.

    Attributes:
        encoder_noise_rad: standard deviation of the joint positions' white noise [rad].
        wrench_rate_hz: the sensor's sample rate [Hz].
        force_noise_n, torque_noise_nm: the wrench's white noise [N], [N·m].
        bias_n, bias_nm: the largest bias of each force and moment component, drawn uniformly
            within ± these once per recording [N], [N·m].
        clock_offset_s: the sensor's clock runs ahead of the joint states' by this [s].
    """

    encoder_noise_rad: float = 1e-5
    wrench_rate_hz: float = 500.0
    force_noise_n: float = 0.1
    torque_noise_nm: float = 0.005
    bias_n: float = 2.0
    bias_nm: float = 0.1
    clock_offset_s: float = 0.0043


def sensor_mount(robot_name: str, tcp_frame: str) -> tuple[str, tuple[float, ...]]:
    """Where the generated sensor sits: the Panda's flange (``panda_link8``), turned by −45°
    about z as its hand; another robot's tool frame, 5 cm back along its z axis."""
    if robot_name == "panda":
        return "panda_link8", (0.0, 0.0, 0.0, 0.0, 0.0, -math.pi / 4)
    return tcp_frame, (0.0, 0.0, -0.05, 0.0, 0.0, 0.3)


def generating_scenario(scenario: Scenario, friction_scale: float) -> Scenario:
    """The scenario as the generator runs it: its plant under Coulomb friction at
    ``friction_scale`` (the published Panda torques when it has none), the fixed force step,
    every control step recorded, no sweep.

    Raises:
        RecordingError: no explicit configurations, not one controller, or no Coulomb
            torques to scale on a robot other than the Panda.
    """
    where = f"scenario {scenario.name!r}"
    if scenario.configurations is None:
        raise RecordingError(f"{where}: needs explicit configurations ([sampling] configurations)")
    if len(scenario.controllers) != 1:
        raise RecordingError(f"{where}: a recording runs one controller; it has {len(scenario.controllers)}")
    plant = scenario.plant
    if plant.friction != "coulomb" or not np.any(plant.joint("coulomb_nm", load_robot(scenario.robot).nv)):
        if scenario.robot.name != "panda":
            raise RecordingError(f"{where}: needs [plant] coulomb_nm, the Coulomb torques to scale")
        plant = dataclasses.replace(plant, friction="coulomb", coulomb_nm=GAZ2019_COULOMB_NM)
    plant = dataclasses.replace(plant, friction_scale=float(friction_scale))
    timing = dataclasses.replace(
        scenario.timing, force_max=scenario.timing.force, record_rate_hz=1.0 / scenario.timing.dt
    )
    return dataclasses.replace(scenario, plant=plant, timing=timing, sweep=None)


def generate_recording(
    scenario_path: Path,
    friction_scale: float,
    out_dir: Path,
    *,
    fmt: str = "parquet",
    seed: int = 0,
    storage: str = "sqlite3",
    devices: Devices | None = None,
    chunk: int = 60,
    log=lambda message: None,
) -> Path:
    """Simulate the scenario's protocol and write it as a recording; return its TOML's path.

    Args:
        scenario_path: a scenario with explicit configurations.
        friction_scale: the hidden scale of the plant's Coulomb torques (0: the ideal plant).
        out_dir: the recording's folder (created; files in it are replaced).
        fmt: ``parquet``, ``ros2`` or ``ros1``.
        seed: the devices' noise and bias.
        storage: a ROS 2 bag's storage, ``sqlite3`` or ``mcap``.
        devices: the devices' noise, rates, bias and clock offset.
        chunk: episodes simulated and written at a time (memory).
        log: called with a line per chunk.
    """
    devices = devices or Devices()
    scenario = generating_scenario(load_scenario(scenario_path), friction_scale)
    robot = load_robot(scenario.robot)
    spec = scenario.controllers[0]
    tl = scenario.timing
    move = 0.0 if scenario.trajectory is None else scenario.trajectory.duration
    timeline = Timeline.from_seconds(
        tl.dt, tl.hold, tl.force, tl.release, 1.0 / tl.dt, scenario.criteria.settle_window, None, move
    )
    explicit = scenario.explicit_configurations()
    assert explicit is not None
    steps = scenario.forces.steps()
    forces = scenario.forces.vectors()
    n_episodes = len(explicit) * len(steps)
    config_of = np.repeat(np.arange(len(explicit)), len(steps))
    force_of = np.tile(np.arange(len(steps)), len(explicit))
    rng = np.random.default_rng(seed)
    bias = np.concatenate(
        [rng.uniform(-devices.bias_n, devices.bias_n, 3), rng.uniform(-devices.bias_nm, devices.bias_nm, 3)]
    )
    parent, pose = sensor_mount(robot.name, scenario.robot.tcp_frame)
    kin = ToolKinematics(robot, parent, pose)
    episode_steps = timeline.end  # samples 0 .. end - 1 of each episode
    period = episode_steps * tl.dt
    writer = RecordingWriter(out_dir, fmt, robot.joint_names, SENSOR_FRAME, storage)
    truth: dict[str, list] = {
        k: []
        for k in (
            "episode",
            "config_id",
            "axis",
            "force_n",
            "force",
            "status",
            "dev_sim",
            "q_final",
            "t_onset",
        )
    }
    model = robot.mujoco_model(tl.dt, stops=scenario.plant.stops)
    wrench_period = 1.0 / devices.wrench_rate_hz
    try:
        for first in range(0, n_episodes, chunk):
            rows = np.arange(first, min(first + chunk, n_episodes))
            q_star = explicit[config_of[rows]]
            f_world = forces[force_of[rows]]
            results = simulate_episodes(
                model,
                spec.build(),
                q_star,
                f_world,
                timeline,
                settle_tol=scenario.criteria.settle_tol,
                max_joint_speed=scenario.criteria.max_joint_speed,
                stops=scenario.plant.stops,
                plant=scenario.plant,
                start=start_configurations(scenario, len(rows)),
            )
            for k, e in enumerate(rows):
                t0 = e * period
                q_true = results.trace_q[k, :episode_steps]
                q_true = np.where(np.isfinite(q_true), q_true, q_true[np.isfinite(q_true).all(axis=1)][-1])
                t_joint = t0 + np.arange(episode_steps) * tl.dt
                writer.write(
                    JOINTS, t_joint, q_true + rng.normal(0.0, devices.encoder_noise_rad, q_true.shape)
                )
                # The sensor's samples over this episode, on the true clock, then stamped late.
                first_m = math.ceil(t0 / wrench_period - 1e-9)
                last_m = math.ceil((t0 + period) / wrench_period - 1e-9)
                tau = np.arange(first_m, last_m) * wrench_period
                index = np.clip(np.floor((tau - t0) / tl.dt + 1e-9).astype(int), 0, episode_steps - 1)
                acting = (index >= timeline.force_on) & (index < timeline.force_off)
                wrench = np.zeros((len(tau), 6))
                if acting.any():
                    p_tcp, _, R_sensor = kin.poses(q_true[index[acting]])
                    p_sensor = kin.sensor_positions(q_true[index[acting]])
                    f = f_world[k]
                    wrench[acting, :3] = np.einsum("kji,j->ki", R_sensor, f)
                    moment = np.cross(p_tcp - p_sensor, f)
                    wrench[acting, 3:] = np.einsum("kji,kj->ki", R_sensor, moment)
                noise = np.concatenate(
                    [
                        rng.normal(0.0, devices.force_noise_n, (len(tau), 3)),
                        rng.normal(0.0, devices.torque_noise_nm, (len(tau), 3)),
                    ],
                    axis=1,
                )
                writer.write(WRENCH, tau + devices.clock_offset_s, wrench + bias + noise)
                truth["episode"].append(int(e))
                truth["config_id"].append(int(config_of[e]))
                truth["axis"].append(steps[force_of[e]][0])
                truth["force_n"].append(float(steps[force_of[e]][1]))
                truth["force"].append(f_world[k])
                truth["status"].append(int(results.status[k]))
                truth["dev_sim"].append(results.dev_sim[k])
                truth["q_final"].append(results.q_final[k])
                truth["t_onset"].append(t0 + timeline.force_on * tl.dt)
            log(f"episodes {rows[0] + 1}-{rows[-1] + 1} of {n_episodes} written")
    finally:
        writer.close()
    store.write_parquet(
        pa.table(
            {
                "episode": pa.array(truth["episode"], pa.int64()),
                "config_id": pa.array(truth["config_id"], pa.int32()),
                "axis": pa.array(truth["axis"], pa.string()),
                "force_n": pa.array(truth["force_n"], pa.float64()),
                "force": store.vectors(np.array(truth["force"])),
                "status": pa.array(truth["status"], pa.int8()),
                "dev_sim": store.vectors(np.array(truth["dev_sim"])),
                "q_final": store.vectors(np.array(truth["q_final"])),
                "t_onset": pa.array(truth["t_onset"], pa.float64()),
            }
        ),
        out_dir / TRUTH,
    )
    toml = out_dir / RECORDING_TOML
    toml.write_text(_recording_toml(scenario, friction_scale, fmt, writer, parent, pose, devices, seed))
    return toml


def _toml_value(value) -> str:
    return json.dumps(value)


def _recording_toml(
    scenario: Scenario,
    friction_scale: float,
    fmt: str,
    writer: RecordingWriter,
    parent: str,
    pose: tuple[float, ...],
    devices: Devices,
    seed: int,
) -> str:
    robot = scenario.robot
    spec = scenario.controllers[0]
    lines = [
        f"# Generated by make-recording from scenario {scenario.name!r} (seed {seed}): what a lab would",
        "# know of its run. The plant's friction scale, the sensor's bias, noise and clock offset are",
        f"# not told here (the friction scale was {friction_scale:g}; see truth.parquet).",
        f"name = {_toml_value(f'{scenario.name}-recording')}",
        f"description = {_toml_value(f'{scenario.description} (generated)')}",
        "",
        "[robot]",
    ]
    if robot.model is not None:
        lines.append(f"model = {_toml_value(robot.model)}")
    else:
        lines.append(f"urdf = {_toml_value(str(robot.urdf))}")
        if robot.srdf is not None:
            lines.append(f"srdf = {_toml_value(str(robot.srdf))}")
    lines.append(f"tcp_frame = {_toml_value(robot.tcp_frame)}")
    if any(robot.base_pose):
        lines.append(f"base_pose = {_toml_value(list(robot.base_pose))}")
    lines += ["", f"[controllers.{spec.name}]"]
    if spec.recorded_class:
        lines.append(f"class = {_toml_value(spec.class_path)}")
    lines += [
        f"{key} = {_toml_value(values if isinstance(values, bool) else list(values))}"
        for key, values in spec.gains
    ]
    lines += ["", "[timing]", f"dt = {scenario.timing.dt!r}", "", "[recording]"]
    if fmt == "parquet":
        lines += ["", "[joints]", f'file = "{writer.table_path(JOINTS).name}"', "", "[wrench]"]
        lines.append(f'file = "{writer.table_path(WRENCH).name}"')
    else:
        lines.insert(len(lines), f'bag = "{writer.bag_path.name}"')
        lines += [
            "",
            "[joints]",
            f'topic = "{TOPICS[JOINTS]}"',
            "",
            "[wrench]",
            f'topic = "{TOPICS[WRENCH]}"',
        ]
    lines += [f'frame = "{SENSOR_FRAME}"', f'parent = "{parent}"', f"pose = {_toml_value(list(pose))}"]
    t = scenario.timing
    lines += [
        "",
        "[segmentation]",
        f"rest_s = {min(0.5, 0.5 * t.hold)!r}",
        f"plateau_s = {min(0.5, 0.4 * t.force)!r}",
        f"margin_s = {min(0.1, 0.1 * t.force)!r}",
        "",
        "[steps]",
        f"configurations = {_toml_value([list(q) for q in scenario.configurations or ()])}",
        f"magnitudes_n = {_toml_value(list(scenario.forces.magnitudes_n))}",
        "",
    ]
    if fmt == "parquet":
        lines.remove("[recording]")
    return "\n".join(lines)
