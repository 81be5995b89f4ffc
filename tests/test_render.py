"""Pictures of episodes: replays that reproduce the campaign, and real pixels: the deflected
arm, the force arrow at the tool, the frame count of a video, both arms of a two-arm scene, the
polytope at the tool, the report's strips; and no renderer, no failure.

The pixel tests need an OpenGL renderer (EGL here, as on CI): without one they fail with the
one-line reason, never skip. The no-renderer tests switch it off (``MUJOCO_GL=off``, or a
backend that cannot start whatever the machine) in a subprocess.
"""

from __future__ import annotations

import math
import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import mujoco
import numpy as np
import pandas as pd
import pytest
from PIL import Image

from harness.analysis.report.robot_sections import choose_episodes
from harness.campaign import store
from harness.cli.render import main as render_main
from harness.kinds.registry import kind_of_output, load_campaign_scenario, run_campaign
from harness.render import backend, camera, video
from harness.render.film import EpisodeFilm, View, frame_samples, magnification, nice
from harness.render.kinds import Replayer, replay_episodes
from harness.render.renderer import Renderer
from harness.render.replay import RenderInputError, Scenarios, open_campaign
from harness.scenario.loader import load_scenario
from tests.conftest import write_scenario

SIZE = (160, 120)


def _scenarios(out: Path) -> Scenarios:
    """How the campaign's kind reads its scenario files, as render-episode finds it."""
    return _replay(out).scenarios


def _replay(out: Path) -> Replayer:
    """The replay of the campaign's kind, as render-episode finds it."""
    replay = kind_of_output(out).replay
    assert replay is not None
    return replay


TWO_ARMS = """
name = "render-two-arms"
seed = 3

[two_arms]
base_pose_1 = [-0.725, 0.0, 0.0, 0.0, 0.0, 0.0]
base_pose_2 = [0.725, 0.0, 0.0, 0.0, 0.0, 3.141592653589793]

[interface]
mass_kg = 0.5
size_m = [0.3, 0.06, 0.06]

[[configurations]]
name = "quasi-neutral"
interface_pose = [0.0, 0.0, 0.45, 0.0, 0.0, 0.0]

[load]
mass_kg = 2.0

[controller]
name = "cartesian_ct"
posture_kp = 100.0

[gains]
pairs = [[500, 500], [250, 500]]

[timing]
hold = 1.0
force = 0.5
force_max = 3.0
release = 0.05
record_rate_hz = 20.0
"""


@pytest.fixture(scope="module")
def renderer_ok() -> None:
    """A renderer runs here; else the test fails with the one-line reason."""
    reason = backend.unavailable_reason()
    if reason is not None:
        pytest.fail(f"no renderer: {reason}")


@pytest.fixture(scope="module")
def arm_campaign(tmp_path_factory) -> tuple[Path, Path]:
    """The tiny one-arm scenario run once, its file recorded as run-campaign records it:
    (campaign directory, scenario file)."""
    root = tmp_path_factory.mktemp("render")
    scenario = write_scenario(root)
    run_campaign(load_scenario(scenario), root / "out", workers=1, scenario_file=scenario)
    return root / "out", scenario


@pytest.fixture(scope="module")
def two_arm_campaign(tmp_path_factory) -> tuple[Path, Path]:
    """A tiny two-arm scenario (one configuration, two gain pairs) run once."""
    root = tmp_path_factory.mktemp("render-two")
    scenario = write_scenario(root, TWO_ARMS)
    run_campaign(load_campaign_scenario(scenario), root / "out", workers=1)
    return root / "out", scenario


@pytest.fixture(scope="module")
def arm_replays(arm_campaign):
    """Every simulated episode of the tiny campaign, replayed."""
    out, scenario = arm_campaign
    episodes = store.read_episodes(out)
    ids = [int(i) for i in episodes.loc[episodes["status"] != "self_collision", "episode_id"]]
    return replay_episodes(open_campaign(out, scenario, scenarios=_scenarios(out)), ids, _replay(out))


def _one_arm_ok(replays, controller: str = "cartesian_ct"):
    return next(r for r in replays if r.status == "ok" and r.title == controller)


def test_replay_reproduces_every_episode_of_the_campaign(arm_campaign, arm_replays):
    """A batch re-simulation from the scenario and the episode's configuration is the campaign's
    episode again: the same status and the same static deviation (to the bit here: MuJoCo's
    batch is bit-identical to one simulation, whatever the batch's other members)."""
    assert arm_replays
    for r in arm_replays:
        assert r.replayed_status == r.status
        assert r.replay_mismatch_m <= 1e-12, (r.episode_id, r.dev_replayed, r.dev_stored)
        assert len(r.joints) == len(r.times) and r.times[r.onset] == 0.0


def test_two_arm_replay_reproduces_the_campaign(two_arm_campaign):
    """The two-arm episodes, replayed with each arm's stored K_Px, give the campaign's hook
    deviation and status."""
    out, scenario = two_arm_campaign
    ids = [int(i) for i in store.read_episodes_table(out)["episode_id"]]
    replays = replay_episodes(open_campaign(out, scenario, scenarios=_scenarios(out)), ids, _replay(out))
    for r in replays:
        assert r.replayed_status == r.status
        assert r.replay_mismatch_m <= 1e-12


def test_a_scenario_of_another_campaign_is_refused(arm_campaign, tmp_path):
    """The scenario file must be the one the campaign ran (its digest), and one that cannot be
    found is named as missing, in one message."""
    out, _ = arm_campaign
    other = write_scenario(tmp_path, (Path(__file__).parent.parent / "scenarios" / "smoke.toml").read_text())
    with pytest.raises(RenderInputError, match="is not the scenario"):
        open_campaign(out, other, scenarios=_scenarios(out))


def test_the_recorded_scenario_file_is_found_and_checked(arm_campaign, tmp_path):
    """The manifest records the file the scenario was read from: a campaign of a user's own
    file, outside scenarios/, replays without --scenario. A recorded file changed since (another
    digest) is not used, and the message names it; a manifest without a file says so."""
    out, scenario = arm_campaign
    manifest = store.read_json(out / store.MANIFEST)
    assert manifest["scenario_file"] == str(scenario.resolve())
    assert open_campaign(out, scenarios=_scenarios(out)).scenario_path == scenario.resolve()
    copy = tmp_path / "out"
    shutil.copytree(out, copy)
    changed = tmp_path / "changed.toml"
    changed.write_text(scenario.read_text().replace("seed = 7", "seed = 8"))
    store.write_json(manifest | {"scenario_file": str(changed)}, copy / store.MANIFEST)
    with pytest.raises(RenderInputError, match=r"changed\.toml is gone or was changed since"):
        open_campaign(copy, scenarios=_scenarios(out))
    store.write_json(manifest | {"scenario_file": None}, copy / store.MANIFEST)
    with pytest.raises(RenderInputError, match=r"the manifest names no file.*pass --scenario FILE"):
        open_campaign(copy, scenarios=_scenarios(out))


def test_a_deflected_arm_shows_in_the_pixels(renderer_ok, arm_replays):
    """Under the force the arm moves: the static frame differs from the frame before the force
    (arm only, no drawing, no text), while two frames of the hold, with no force, are the same
    picture."""
    r = _one_arm_ok(arm_replays)
    film = EpisodeFilm(r, View(*SIZE, decorations=False, text=False))
    assert film.k * np.linalg.norm(r.dev_replayed) > 0.02  # visible: a few pixels at least
    with Renderer(r.model, *SIZE) as renderer:
        before = film.frame(renderer, r.onset - 1).astype(int)
        earlier = film.frame(renderer, r.onset // 2).astype(int)
        static = film.frame(renderer, r.static).astype(int)
    assert np.array_equal(before, earlier)
    changed = (np.abs(static - before).max(axis=2) > 40).mean()
    assert changed > 0.005, changed


def test_the_force_arrow_starts_at_the_tool_and_points_along_the_force(renderer_ok, arm_replays):
    """The arrow's pixels (red where the same frame without the arrow is not) begin where the
    tool point projects with the camera's matrices and run along the projected force; before
    the onset the arrow is not red (the force is not acting yet)."""
    r = _one_arm_ok(arm_replays, "jacobian_transpose")
    width, height = 320, 240
    with Renderer(r.model, width, height) as renderer:
        film = EpisodeFilm(r, View(width, height, text=False), renderer)
        bare = EpisodeFilm(r, View(width, height, text=False, force_arrow=False), renderer)
        bare.camera = film.camera
        image = film.frame(renderer, r.static).astype(int)
        without = bare.frame(renderer, r.static).astype(int)
        film.draw(renderer, r.static)
        tool = film.data.site(r.point_site).xpos.copy()
        uv = camera.project(
            renderer.scene, np.stack([tool, tool + r.force * film.arrow_scale]), width, height
        )
        hold = film.frame(renderer, r.onset - 1).astype(int)
    red = (image[..., 0] > 120) & (image[..., 0] > image[..., 1] + 70) & (image[..., 0] > image[..., 2] + 70)
    arrow = red & (np.abs(image - without).max(axis=2) > 30)
    rows, columns = np.nonzero(arrow)
    assert len(rows) > 20
    pixels = np.stack([columns, rows], axis=1).astype(float)
    start, end = uv
    assert np.min(np.linalg.norm(pixels - start, axis=1)) < 8.0  # the hand may hide the first pixels
    along = (pixels - start) @ (end - start) / np.linalg.norm(end - start)
    assert np.median(along) > 0 and np.max(along) <= np.linalg.norm(end - start) + 4
    hold_red = (hold[..., 0] > 120) & (hold[..., 0] > hold[..., 1] + 70) & (hold[..., 0] > hold[..., 2] + 70)
    assert not (hold_red & arrow).any()


def test_a_video_has_one_frame_per_period_of_the_timeline(renderer_ok, arm_campaign, tmp_path, capsys):
    """``render-episode`` writes an MP4 and a GIF whose frame count, read back, is one frame
    per 1/fps s of the episode's hold, force and release (here 1.1 s at 10 fps: 12)."""
    out, scenario = arm_campaign
    timing = load_scenario(scenario).timing
    expected = math.floor((timing.hold + timing.force + timing.release) * 10 + 1e-9) + 1
    assert expected == 12
    episode = int(store.read_episodes(out).query("status == 'ok'")["episode_id"].iloc[0])
    for suffix in (".mp4", ".gif"):
        path = tmp_path / f"episode{suffix}"
        argv = [str(out), str(episode), "--out", str(path), "--fps", "10", "--size", "160x120"]
        assert render_main([*argv, "--scenario", str(scenario)]) == 0
        assert video.count_frames(path) == expected
        assert f"{expected} frames at 10 fps" in capsys.readouterr().out
    import imageio_ffmpeg

    reader = imageio_ffmpeg.read_frames(str(tmp_path / "episode.mp4"))
    meta = next(reader)
    assert tuple(meta["size"]) == (160, 120)
    reader.close()


def test_frames_strip_shows_the_chosen_instants(renderer_ok, arm_campaign, tmp_path):
    """``--frames`` writes one PNG: four pictures side by side (before the force, peak
    transient, static, after release)."""
    out, scenario = arm_campaign
    episode = int(store.read_episodes(out).query("status == 'ok'")["episode_id"].iloc[0])
    path = tmp_path / "strip.png"
    argv = [str(out), str(episode), "--frames", "--out", str(path), "--size", "160x120"]
    assert render_main([*argv, "--scenario", str(scenario)]) == 0
    with Image.open(path) as image:
        assert image.width == 4 * 160 and image.height > 120


def test_a_two_arm_episode_shows_both_arms_and_the_object(renderer_ok, two_arm_campaign, tmp_path):
    """Both arms and the carried object are in the picture: each covers pixels of the rendered
    frame (by segmentation of the same view), and those pixels are not the sky's."""
    out, scenario = two_arm_campaign
    (r,) = replay_episodes(open_campaign(out, scenario, scenarios=_scenarios(out)), [0], _replay(out))
    model = r.model
    with Renderer(model, *SIZE) as renderer:
        film = EpisodeFilm(r, View(*SIZE, text=False), renderer)
        image = film.frame(renderer, r.static)
        types, ids = renderer.render_segmentation()
    geom = types == mujoco.mjtObj.mjOBJ_GEOM
    names = np.array([model.geom(i).name for i in range(model.ngeom)])
    shown = names[ids[geom]]
    for prefix in ("arm1/", "arm2/", "interface"):
        assert (np.char.startswith(shown.astype(str), prefix)).sum() > 20, prefix
    arm2 = np.zeros(types.shape, dtype=bool)
    arm2[geom] = np.char.startswith(shown.astype(str), "arm2/")
    assert (image[arm2][:, 2].astype(int) - image[arm2][:, 0].astype(int)).mean() > 20  # arm 2 is blue
    argv = [str(out), "0", "--frames", "--out", str(tmp_path / "two.png"), "--size", "160x120"]
    assert render_main([*argv, "--scenario", str(scenario)]) == 0


def test_deviation_polytope_render_draws_the_polytope_at_the_tool(renderer_ok, tmp_path):
    """``deviation-polytope --render`` writes one picture per controller, with the
    polytope's orange faces around where the tool point projects."""
    from harness.cli.polytope import main as polytope_main

    path = tmp_path / "polytope.png"
    q = "1.91,1.08,-0.13,-1.18,0.03,2.19,1.87"
    argv = [
        "--controller",
        "all",
        "--q",
        q,
        "--force-box",
        "20,20,20",
        "--max-deviation",
        "0.002,0.002,0.002",
    ]
    assert polytope_main([*argv, "--render", str(path)]) == 0
    with Image.open(path) as picture:
        image = np.asarray(picture.convert("RGB")).astype(int)
    assert image.shape[1] == 4 * 480
    panel = image[:360, :480]
    orange = (
        (panel[..., 0] > 130) & (panel[..., 1] > panel[..., 2] + 20) & (panel[..., 0] > panel[..., 2] + 60)
    )
    assert orange.sum() > 200


def test_report_strips_link_their_videos(renderer_ok, arm_campaign, tmp_path):
    """With the scenario at hand, the report's robots section has a controller's strip (a
    picture per chosen episode, legible) and, with videos, a link per episode to a video that
    exists next to the page and holds a frame per 1/25 s of the timeline."""
    from harness.analysis.report.robot_sections import PANEL, robots_section

    out, scenario = arm_campaign
    text = robots_section(
        out, ["cartesian_ct"], tmp_path, videos=True, scenario_path=scenario, replayer=_replay(out)
    )
    assert 'src="robots-cartesian_ct.png"' in text and "median error" in text
    links = [part.split('"')[0] for part in text.split('<a href="')[1:] if part.startswith("videos/")]
    with Image.open(tmp_path / "robots-cartesian_ct.png") as image:
        assert image.width == len(links) * PANEL[0] >= 600 and image.height >= 300
    timing = load_scenario(scenario).timing
    for link in links:
        assert (
            video.count_frames(tmp_path / link)
            == math.floor((timing.hold + timing.force + timing.release) * 25) + 1
        )


def test_choose_episodes_median_worst_and_one_per_exclusion():
    """The strip's episodes: the kept one of the (lower) median error, the largest |error|, and
    the first episode of each failing status; a configuration with a failure is not kept."""
    frame = pd.DataFrame(
        {
            "episode_id": range(8),
            "config_id": [0, 0, 1, 1, 2, 2, 3, 3],
            "controller": ["c"] * 8,
            "status": ["ok", "ok", "ok", "ok", "ok", "unstable", "joint_limit", "unstable"],
            "err": [1.0, -5.0, 2.0, 3.0, 100.0, np.nan, np.nan, np.nan],
        }
    )
    picks = choose_episodes(frame, "c", "err")
    assert [(p.role, p.episode_id) for p in picks] == [
        ("median error", 0),
        ("worst kept", 1),
        ("excluded: unstable", 5),
        ("excluded: joint_limit", 6),
    ]


def test_magnification_and_frame_counts():
    """Magnification factors are 1-2-5 numbers that bring a deviation to the visible size;
    a timeline of n samples dt apart gives ⌊(n − 1) dt fps⌋ + 1 frames."""
    assert [nice(x) for x in (0.9, 1.0, 1.3, 3.0, 7.0, 42.0)] == [1.0, 1.0, 2.0, 5.0, 10.0, 50.0]
    assert len(frame_samples(1101, 0.001, 10.0)) == 12
    assert len(frame_samples(3001, 0.001, 25.0)) == 76
    assert frame_samples(3001, 0.001, 25.0)[-1] == 3000
    assert magnification.__doc__


def _run(args: list[str], env: dict[str, str]) -> subprocess.CompletedProcess:
    """Python code ``args[0]`` with arguments, in a subprocess whose environment has ``env``
    (and no ``MUJOCO_GL`` unless ``env`` sets it)."""
    base = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "PYOPENGL_PLATFORM")}
    return subprocess.run(
        [sys.executable, "-c", textwrap.dedent(args[0]), *args[1:]],
        env={**base, **env},
        capture_output=True,
        text=True,
        timeout=600,
    )


RENDER = "import sys; from harness.cli.render import main; sys.exit(main(sys.argv[1:]))"


def test_without_a_renderer_commands_say_so_in_one_line(arm_campaign, tmp_path):
    """With rendering switched off, or a backend that cannot start on any machine (OSMesa
    with PyOpenGL told to use EGL), ``render-episode`` and ``deviation-polytope --render``
    print one line naming the backend and exit 2; ``campaign-report`` builds the page without
    pictures and says why."""
    out, scenario = arm_campaign
    episode = str(int(store.read_episodes(out)["episode_id"].iloc[0]))
    for env, words in (
        ({"MUJOCO_GL": "off"}, "rendering is switched off"),
        ({"MUJOCO_GL": "osmesa", "PYOPENGL_PLATFORM": "egl"}, "no OpenGL renderer (MUJOCO_GL=osmesa)"),
    ):
        done = _run(
            [RENDER, str(out), episode, "--scenario", str(scenario), "--out", str(tmp_path / "e.mp4")], env
        )
        assert done.returncode == 2, done.stderr
        assert done.stderr.count("\n") == 1 and words in done.stderr and "Traceback" not in done.stderr
        assert not (tmp_path / "e.mp4").exists()
    # Plain OSMesa fails where its library is missing (here): one line then too.
    path = tmp_path / "o.mp4"
    done = _run(
        [RENDER, str(out), episode, "--scenario", str(scenario), "--out", str(path)], {"MUJOCO_GL": "osmesa"}
    )
    assert (done.returncode, done.stderr.count("\n")) == (2, 1) or (done.returncode == 0 and path.exists())
    assert "Traceback" not in done.stderr
    polytope = "import sys; from harness.cli.polytope import main; sys.exit(main(sys.argv[1:]))"
    argv = [
        "--controller",
        "cartesian_ct",
        "--q",
        "1.91,1.08,-0.13,-1.18,0.03,2.19,1.87",
        "--force-box",
        "20,20,20",
    ]
    done = _run([polytope, *argv, "--render", str(tmp_path / "p.png")], {"MUJOCO_GL": "off"})
    assert done.returncode == 2 and done.stderr.count("\n") == 1 and "switched off" in done.stderr
    page = "import sys; from harness.cli.report import main; sys.exit(main(sys.argv[1:]))"
    done = _run([page, str(out), "--scenario", str(scenario)], {"MUJOCO_GL": "off"})
    assert done.returncode == 0, done.stderr
    text = (out / "report" / "index.html").read_text()
    assert '<section id="robots">' in text and "No pictures: rendering is switched off" in text


def test_a_campaign_never_touches_opengl(tmp_path):
    """``run-campaign`` imports neither the render package nor OpenGL (``MUJOCO_GL`` unset: set
    to ``egl``, importing mujoco loads its EGL module itself)."""
    scenario = write_scenario(tmp_path)
    argv = [str(scenario), "--out", str(tmp_path / "out"), "--workers", "1"]
    code = f"""
        import sys
        from harness.cli.campaign import run_campaign_main
        assert run_campaign_main({argv!r}) == 0
        loaded = [m for m in sys.modules if m.startswith(("OpenGL", "harness.render", "mujoco.egl"))]
        assert not loaded, loaded
    """
    done = _run([code], {})
    assert done.returncode == 0, done.stderr[-2000:]
