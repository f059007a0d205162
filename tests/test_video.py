"""Tests of the videos (:mod:`vbpsmc_gym.video`, ``compare --video``) and of the arm's frames.

The comparison runs small (two servos, two events, one episode each) with and without
``--video``; the videos are read back, and the marks on a panel are checked against MuJoCo's
own rendering of the goal.
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import sys
from pathlib import Path

import gymnasium as gym
import imageio.v2 as imageio
import numpy as np
import pytest
from PIL import Image

import vbpsmc_gym
from vbpsmc_gym import compare, video

ROOT = Path(__file__).resolve().parents[1]
SERVOS = ("pid", "vbpsmc")
FAULTS = ("none", "power_loss")
STEPS = vbpsmc_gym.MAX_EPISODE_STEPS
OUTPUTS = ("episodes.csv", "summary.csv", "report.md")


def compare_argv(out: Path, *extra: str) -> list[str]:
    return ["--servos", *SERVOS, "--faults", *FAULTS, "--seeds", "2", "--episodes", "1",
            "--workers", "1", "--no-plots", "--out", str(out), *extra]  # fmt: skip


def read_video(path: Path) -> tuple[list[np.ndarray], dict]:
    with imageio.get_reader(path, format="FFMPEG") as reader:
        # (iter_data: the reader's length is inf for ffmpeg, which list() would allocate)
        return list(reader.iter_data()), reader.get_meta_data()


def aggressive(env: gym.Env) -> np.ndarray:
    base = env.unwrapped
    return np.clip(base.action_for(base.goal), -1, 1).astype(np.float32)


def greenish(pixel: np.ndarray) -> bool:
    r, g, b = (int(x) for x in pixel[:3])
    return g > 100 and g > r + 40 and g > b + 40


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, list]:
    plain, filmed = tmp_path_factory.mktemp("plain"), tmp_path_factory.mktemp("filmed")
    compare.run(compare.parse_args(compare_argv(plain)))
    rows, _ = compare.run(compare.parse_args(compare_argv(filmed, "--video")))
    return plain, filmed, rows


# ----------------------------------------------------------------------------- compare --video
def test_video_writes_one_playable_mp4_per_event(runs: tuple) -> None:
    plain, filmed, _ = runs
    assert not list(plain.glob("*.mp4"))
    assert sorted(p.name for p in filmed.glob("*.mp4")) == sorted(f"video_{f}.mp4" for f in FAULTS)
    width, height = video.PANEL
    for fault in FAULTS:
        images, meta = read_video(filmed / f"video_{fault}.mp4")
        assert len(images) == STEPS + 1  # the reset, then one frame per step
        assert images[0].shape == (height, len(SERVOS) * width, 3)
        assert meta["fps"] == 50 and meta["codec"] == "h264"  # the control rate
        assert not np.array_equal(images[0], images[50])  # the arms move
        # Two panels, two servos: the arms part at some frame (PID is the faster).
        halves = [np.abs(im[:, :width].astype(int) - im[:, width:]).mean() for im in images]
        assert max(halves) > min(halves) + 1


def test_outputs_are_byte_identical_with_and_without_video(runs: tuple) -> None:
    plain, filmed, _ = runs
    for name in OUTPUTS:
        assert (plain / name).read_bytes() == (filmed / name).read_bytes(), name


@pytest.mark.parametrize("env_id", list(compare.PEERS))
def test_video_is_refused_for_a_peer_env(env_id: str, capsys: pytest.CaptureFixture) -> None:
    with pytest.raises(SystemExit) as exc:
        compare.parse_args(["--env", env_id, "--video"])
    assert exc.value.code == 2
    assert "--video films VBPSMCArm-v0" in capsys.readouterr().err


def test_without_imageio_ffmpeg_video_says_how_to_install_it(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture, tmp_path: Path
) -> None:
    compare.parse_args(["--video"])  # here it is installed
    monkeypatch.setitem(sys.modules, "imageio_ffmpeg", None)  # import fails: as if not
    with pytest.raises(SystemExit) as exc:
        compare.parse_args(["--video"])
    assert exc.value.code == 2
    assert "pip install 'vbpsmc-gym[video]'" in capsys.readouterr().err
    with pytest.raises(RuntimeError, match=r"pip install 'vbpsmc-gym\[video\]'"):
        video.write_video(tmp_path / "x.mp4", [np.zeros((4, 4, 3), np.uint8)], 50)
    # GIF needs Pillow alone.
    assert video.write_video(tmp_path / "x.gif", [np.zeros((4, 4, 3), np.uint8)] * 2, 25) == 2


def test_the_filmed_episode_is_the_comparisons(runs: tuple) -> None:
    _, _, rows = runs
    take = video.film("vbpsmc", "power_loss")
    video.check_episode(take, "power_loss", rows)
    assert len(take.stills) == STEPS + 1
    times = np.array([s.time for s in take.stills])
    np.testing.assert_allclose(np.diff(times), take.dt, rtol=1e-9)
    off = [i for i, s in enumerate(take.stills) if "power_loss" in s.events]
    assert off and off == list(range(off[0], off[-1] + 1))  # one window
    # A row that differs in one metric, in the last bits, is not the filmed episode.
    tampered = [
        {**r, "max_ee_speed": np.nextafter(r["max_ee_speed"], 1.0)}
        if (r["servo"], r["fault"]) == ("vbpsmc", "power_loss") else r
        for r in rows
    ]  # fmt: skip
    with pytest.raises(RuntimeError, match="max_ee_speed"):
        video.check_episode(take, "power_loss", tampered)
    with pytest.raises(RuntimeError, match="0 rows"):
        video.check_episode(take, "contact", rows)


def test_marks_sit_on_the_goal_and_the_command() -> None:
    take = video.film("vbpsmc", "command_spike")
    stage = video.Stage(take.model, *video.PANEL)
    try:
        # At the reset the arm stands away from the goal, and holds still: the command is
        # where it stands.
        first = take.stills[0]
        raw = stage.render(first)  # without the marks
        z = stage.plane()
        (gu, gv), (eu, ev) = np.round(stage.project(
            np.array([[*first.goal, z], [*first.command, z]]))).astype(int)  # fmt: skip
        assert np.hypot(gu - eu, gv - ev) > 20
        # MuJoCo's own goal sphere is where project() puts the goal; the ring is about it.
        assert greenish(raw[gv, gu]) and not greenish(raw[gv, gu + 7])
        panel = video.render_still(stage, take, first)
        assert any(greenish(panel[gv, gu + dx]) for dx in range(5, 10))
        assert tuple(panel[ev, eu]) == video.COMMAND_COLOUR
        # The wrong command: far from the goal, the cross on it.
        still = next(s for s in take.stills if "command_spike" in s.events)
        assert np.linalg.norm(still.command - still.goal) > 0.2
        panel = video.render_still(stage, take, still)
        cu, cv = np.round(stage.project(np.array([*still.command, z]))).astype(int)
        assert tuple(panel[cv, cu]) == video.COMMAND_COLOUR
        assert panel.shape == raw.shape == (240, 320, 3)
    finally:
        stage.close()


# --------------------------------------------------------------------------- python -m video
def test_the_command_writes_a_gif(tmp_path: Path) -> None:
    out = tmp_path / "clip.gif"
    argv = ["--fault", "power_loss", "--servos", "pid", "vbpsmc", "--width", "64", "--height",
            "48", "--fps", "25", "--seconds", "1", "--out", str(out)]  # fmt: skip
    video.main(argv)
    with Image.open(out) as gif:
        assert gif.size == (2 * 64, 48)
        assert gif.n_frames == 26  # 0 to 1 s every other step
        assert gif.info["duration"] == 40 and gif.info["loop"] == 0


@pytest.mark.parametrize(
    "argv",
    [
        ["--width", "63"],
        ["--height", "0"],
        ["--fps", "0"],
        ["--seconds", "nan"],
        ["--servos", "lqr"],
        ["--policy", "/nonexistent.zip"],
        ["--env-kwargs", "[1]"],
        ["--out", "clip.avi"],
        ["--env-kwargs", '{"speed_limit": 0.4}'],  # (--speed-limit's)
        ["--servos", "vbpsmc_strict", "--space", "joint"],
        ["--servos", "pid", "pid"],
    ],
)
def test_the_command_refuses(argv: list[str], tmp_path: Path) -> None:
    video.parse_args(["--out", str(tmp_path / "x.mp4")])
    with pytest.raises(SystemExit) as exc:
        video.parse_args(["--out", str(tmp_path / "x.mp4"), *argv])
    assert exc.value.code == 2


def test_the_readme_gif_is_small_and_side_by_side() -> None:
    with Image.open(ROOT / "docs" / "power_loss.gif") as gif:
        assert gif.format == "GIF" and gif.n_frames > 25
        assert gif.size[0] == 3 * gif.size[1] * 4 // 3  # PID, PSMC, VB-PSMC: 4:3 panels
    assert (ROOT / "docs" / "power_loss.gif").stat().st_size < 2_000_000


# ------------------------------------------------------------------ the arm's frames (Gymnasium)
def test_rgb_array_frames_show_the_arm_and_the_goal() -> None:
    env = gym.make("VBPSMCArm-v0", render_mode="rgb_array", width=160, height=120)
    try:
        env.reset(seed=0)
        first = env.render()
        assert first.shape == (120, 160, 3) and first.dtype == np.uint8 and first.std() > 0
        for _ in range(25):
            env.step(aggressive(env))
        later = env.render()
        assert not np.array_equal(first, later)  # the arm moved
        # The env's frame is the one the videos are drawn on (with shadows, here).
        env.reset(seed=0)  # (the arm may stand on the goal by now)
        stage = video.Stage(env.unwrapped.model, 160, 120)
        u, v = np.round(stage.project(env.unwrapped.data.site("goal").xpos)).astype(int)
        stage.close()
        assert greenish(env.render()[v, u])
    finally:
        env.close()


def test_record_video_wrapper_writes_an_mp4(tmp_path: Path) -> None:
    from gymnasium.wrappers import RecordVideo

    env = gym.make("VBPSMCArm-v0", render_mode="rgb_array", width=160, height=120)
    folder = tmp_path / "videos"  # (a new one: RecordVideo warns of an existing one)
    env = RecordVideo(env, str(folder), episode_trigger=lambda ep: ep == 0, name_prefix="arm")
    env.reset(seed=0)
    for _ in range(30):
        env.step(aggressive(env))
    env.close()  # ends the recording: the file is written
    assert [p.name for p in folder.iterdir()] == ["arm-episode-0.mp4"]
    images, meta = read_video(folder / "arm-episode-0.mp4")
    assert len(images) == 31  # the reset and 30 steps
    assert images[0].shape == (120, 160, 3) and meta["fps"] == 50
    assert images[-1].std() > 0


def test_the_frames_per_second_are_at_most_asked_and_follow_the_control_period() -> None:
    assert gym.make("VBPSMCArm-v0").unwrapped.metadata["render_fps"] == 50
    slow = gym.make("VBPSMCArm-v0", control_dt=0.04).unwrapped
    assert slow.metadata["render_fps"] == 25  # RecordVideo plays it in real time
    assert type(slow).metadata["render_fps"] == 50  # (the class's stays the default's)


def test_compare_refuses_a_servo_named_twice() -> None:
    with pytest.raises(SystemExit):
        compare.parse_args(["--servos", "pid", "vbpsmc", "pid"])
