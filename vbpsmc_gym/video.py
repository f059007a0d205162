r"""Videos of one paired episode: the servos side by side, under one abnormal event.

``python -m vbpsmc_gym.compare --video`` writes ``video_<event>.mp4`` into ``--out`` for
every event of the comparison: its representative episode (seed 0, episode 0, the one the
``timeseries_<event>.png`` plots), one panel per servo. ``python -m vbpsmc_gym.video``
films the same episode for servos and an event of one's choice, as MP4 or GIF; the
README's ``docs/power_loss.gif`` is::

    python -m vbpsmc_gym.video --fault power_loss --servos pid psmc vbpsmc --fps 25 \
        --seconds 3 --out docs/power_loss.gif

Each panel is the arm's ``top`` camera, the one ``render_mode="rgb_array"`` renders
(headless with ``MUJOCO_GL=egl``), without its shadows, reflections and multisampling
(:class:`Stage`), with the goal (a green ring about the model's goal sphere) and the held
command (a yellow cross) drawn on it, and as text the servo's name, the time, the
end-effector speed (red above the speed limit), the servo's force ``||f||`` and the events
active. One frame per env step: the env's control rate (``metadata["render_fps"]``, 50 Hz
at the default ``control_dt``), so that the video plays in real time.

The filming leaves the episode as it is: the episode runs as the comparison runs it
(:func:`vbpsmc_gym.compare.run_episode` on :func:`vbpsmc_gym.compare.make_env`, with the
same arguments, seed, policy and events), and a wrapper records the arm's pose after every
step; the frames are rendered from those poses afterwards, on MuJoCo data of their own.
(Rendering while it runs would hold every panel's frames in memory until the last servo's
episode is done: 370 MB per event for the eight built-in laws.) The comparison checks that
the filmed episode's metrics are its row of ``episodes.csv`` (:func:`check_episode`).

MP4 needs ``imageio-ffmpeg`` (``pip install 'vbpsmc-gym[video]'``); GIF is written by
Pillow.
"""

from __future__ import annotations

import argparse
import copy
import functools
import json
import math
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

#: The panel size of ``compare --video`` [pixels]: small, so that a video costs seconds.
PANEL = (320, 240)
#: The episode that is filmed: seed 0, episode 0 (the comparison's ``keep_record`` one).
SEED, EPISODE = 0, 0
#: What the panels call the events while they are active (others: their name).
EVENT_TEXT = {
    "command_spike": "WRONG COMMAND",
    "power_loss": "POWER OFF",
    "contact": "CONTACT",
    "sensor_noise": "SENSOR NOISE",
    "command_delay": "COMMAND DELAY",
}
CAMERA = "top"
GOAL_COLOUR = (40, 230, 40)
COMMAND_COLOUR = (255, 215, 0)
OVER_COLOUR = (255, 70, 60)
TEXT_COLOUR = (255, 255, 255)
#: Radius [m] of the goal's ring: around the model's goal sphere (0.02 m).
GOAL_RING = 0.03
INSTALL_HINT = "pip install 'vbpsmc-gym[video]'"


@dataclass(frozen=True)
class Still:
    """The arm after a step (or the reset): its pose, and what its panel says."""

    time: float  # [s]
    qpos: np.ndarray
    mocap_pos: np.ndarray  # the goal's and the obstacle's
    mocap_quat: np.ndarray
    goal: np.ndarray  # [m], x-y
    command: np.ndarray  # [m], x-y: the commanded end-effector position
    speed: float  # [m/s], end of the step
    over: bool  # the speed above the env's limit (with its tolerance)
    force: float  # ||f|| of the servo, end of the step (N, or N m in joint space)
    events: tuple[str, ...]  # the events active in the step


class Recorder(gym.Wrapper):
    """Records a :class:`Still` after ``reset`` and after every ``step``; changes nothing.

    Wrap the env that the episode runs on (outermost, so that the goal an event moves at
    reset is the one recorded); it needs ``record_substeps`` (the speed and force).
    """

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        self.stills: list[Still] = []

    def reset(self, **kwargs: Any) -> tuple[Any, dict[str, Any]]:
        """Reset the env; the first still is the arm at rest."""
        obs, info = self.env.reset(**kwargs)
        self.stills = [self._still(info, 0.0, 0.0)]
        return obs, info

    def step(self, action: Any) -> tuple[Any, Any, bool, bool, dict[str, Any]]:
        """Step the env, then record the arm."""
        obs, reward, terminated, truncated, info = self.env.step(action)
        subs = info["substeps"]
        last = len(subs["time"]) - 1  # (a diverged step has fewer ticks, maybe none)
        speed = float(np.linalg.norm(subs["ee_vel"][last])) if last >= 0 else math.nan
        force = float(np.linalg.norm(subs["force"][last])) if last >= 0 else math.nan
        self.stills.append(self._still(info, speed, force))
        return obs, reward, terminated, truncated, info

    def _still(self, info: Mapping[str, Any], speed: float, force: float) -> Still:
        base = self.env.unwrapped
        data = base.data
        events = tuple(name for name, on in info.get("faults", {}).items() if on)
        return Still(
            time=float(data.time), qpos=data.qpos.copy(), mocap_pos=data.mocap_pos.copy(),
            mocap_quat=data.mocap_quat.copy(), goal=np.array(info["goal"], dtype=np.float64),
            command=np.asarray(base.command_target(info["command"]), dtype=np.float64),
            speed=speed, over=speed > base.speed_limit * (1 + base.speed_tolerance),
            force=force, events=events,
        )  # fmt: skip


@dataclass
class Take:
    """One servo's filmed episode: its metrics row and its stills, and its env's settings."""

    servo: str
    row: dict[str, Any]
    stills: list[Still] = field(repr=False)
    model: Any = field(repr=False)  # the env's MjModel (to render the stills on)
    dt: float  # [s], the env step: one still each
    speed_limit: float  # [m/s]
    unit: str  # of the servo's force: N (task space), N m (joint space)


def refusal(env_id: str) -> str | None:
    """Why ``compare --video`` cannot run for ``env_id`` here (``None``: it can).

    Only the arm is filmed (its top camera, on which the command and goal are drawn); MP4
    needs ``imageio-ffmpeg``.
    """
    from vbpsmc_gym.compare import ARM

    if env_id != ARM:
        return f"--video films {ARM} (its top camera, command and goal marked), not {env_id}"
    try:
        import imageio_ffmpeg  # noqa: F401
    except ImportError:
        return f"--video writes MP4 through imageio-ffmpeg, which is not installed: {INSTALL_HINT}"
    return None


def film(
    servo: str,
    fault: str,
    policy: str = "aggressive",
    space: str = "task",
    env_kwargs: Mapping[str, Any] | None = None,
) -> Take:
    """Run the representative episode (:data:`SEED`, :data:`EPISODE`) of ``servo`` under ``fault``.

    The comparison's episode: :func:`~vbpsmc_gym.compare.make_env` with its arguments and
    :func:`~vbpsmc_gym.compare.run_episode` with its seed, policy and events; an SB3
    policy's torch threads pinned to one, as in a comparison's task.

    Example:
        >>> take = film("vbpsmc", "power_loss")
        >>> len(take.stills), take.row["sim_unstable"], take.unit
        (201, 0.0, 'N')
    """
    from vbpsmc_gym import compare
    from vbpsmc_gym.distributed import pinned_threads

    env = compare.make_env(servo, fault, space, compare.ARM, **(env_kwargs or {}))
    recorder = Recorder(env)
    seed = compare.episode_seed(SEED, EPISODE)
    try:
        with pinned_threads(1, torch_too=policy not in compare.POLICIES):
            view = compare._View(env, compare.ARM)
            policy_of = compare._Policy(policy, env, rng_seed=seed, view=view)
            row, _ = compare.run_episode(recorder, policy_of, seed, view)
    finally:
        env.close()
    base = env.unwrapped
    unit = "N m" if base.joint_space else "N"
    return Take(servo, row, recorder.stills, base.model, base.dt, base.speed_limit, unit)


def check_episode(take: Take, fault: str, rows: Iterable[Mapping[str, Any]]) -> None:
    """Raise ``RuntimeError`` unless ``take`` is the comparison's episode in ``rows``.

    Its metrics must equal those of the row of its servo, ``fault``, seed :data:`SEED` and
    episode :data:`EPISODE` exactly (NaN equal to NaN): the video shows the episode whose
    numbers ``episodes.csv`` holds.
    """
    from vbpsmc_gym.compare import METRICS

    mine = [
        r for r in rows
        if (r["servo"], r["fault"], r["seed"], r["episode"]) == (take.servo, fault, SEED, EPISODE)
    ]  # fmt: skip
    if len(mine) != 1:
        raise RuntimeError(f"{len(mine)} rows of {take.servo} under {fault}, seed {SEED}, "
                           f"episode {EPISODE} in the comparison (need one)")  # fmt: skip
    ref = mine[0]
    differ = [k for k in METRICS if not _same(take.row[k], ref[k])]
    if differ:
        raise RuntimeError(
            f"the filmed episode of {take.servo} under {fault} is not the comparison's: "
            + ", ".join(f"{k} {take.row[k]!r} != {ref[k]!r}" for k in differ)
        )


def _same(a: Any, b: Any) -> bool:
    a, b = float(a), float(b)
    return a == b or (math.isnan(a) and math.isnan(b))


class Stage:
    """Renders stills of the arm through its :data:`CAMERA` camera, on data of its own.

    MuJoCo's renderer, as the env's ``render_mode="rgb_array"`` uses it (headless with
    ``MUJOCO_GL=egl``), with shadows and reflections off and without multisampling: a
    software OpenGL (Mesa's, on a machine without a GPU) spends most of a frame on them
    (34 ms of a 320 x 240 frame, 2.6 ms without), and the camera, looking straight down,
    shows little of the shadows and reflections.

    Args:
        model: the arm's ``MjModel`` (a take's; the stage renders a copy of its own); the
            frame size is bounded by its offscreen framebuffer (640 x 480).
        width, height: the frame size [pixels].

    Raises:
        RuntimeError: Where MuJoCo cannot create an OpenGL context (saying what to set).

    Example:
        >>> import gymnasium as gym, vbpsmc_gym
        >>> stage = Stage(gym.make("VBPSMCArm-v0").unwrapped.model, 64, 48)
        >>> stage.render(None).shape
        (48, 64, 3)
        >>> above = stage.data.camera(CAMERA).xpos  # straight above: the frame's centre
        >>> stage.project(np.array([above[0], above[1], stage.plane()])).tolist()
        [32.0, 24.0]
        >>> stage.close()
    """

    def __init__(self, model: Any, width: int, height: int) -> None:
        import mujoco

        model = copy.deepcopy(model)  # (its visual settings changed below; the take's kept)
        model.vis.quality.offsamples = 0  # no multisampling: half the time of a frame
        self.model, self.data = model, mujoco.MjData(model)
        self.width, self.height = int(width), int(height)
        try:
            self.renderer = mujoco.Renderer(model, self.height, self.width)
        except mujoco.FatalError as err:
            raise RuntimeError(
                f"MuJoCo could not create an OpenGL context ({err}): set MUJOCO_GL=egl (or "
                "osmesa) in the environment before mujoco is first imported"
            ) from err
        flags = self.renderer.scene.flags  # (update_scene leaves them as set)
        flags[mujoco.mjtRndFlag.mjRND_SHADOW] = False
        flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = False
        mujoco.mj_forward(model, self.data)

    def pose(self, still: Still) -> None:
        """Put the arm, goal and obstacle where ``still`` has them."""
        import mujoco

        self.data.qpos[:] = still.qpos
        self.data.mocap_pos[:] = still.mocap_pos
        self.data.mocap_quat[:] = still.mocap_quat
        mujoco.mj_forward(self.model, self.data)  # the bodies', sites' and camera's poses

    def render(self, still: Still | None) -> np.ndarray:
        """The frame of ``still`` (``None``: the pose as it is), ``(height, width, 3)`` uint8."""
        if still is not None:
            self.pose(still)
        self.renderer.update_scene(self.data, camera=CAMERA)
        return self.renderer.render()

    def project(self, points: np.ndarray) -> np.ndarray:
        """Pixel coordinates ``(u, v)`` (from the top left) of world ``points`` (..., 3) [m].

        MuJoCo's pinhole model of the camera: ``fovy`` is the vertical field of view, the
        camera looks along its local -z.
        """
        cam = self.model.camera(CAMERA).id
        rotation = self.data.cam_xmat[cam].reshape(3, 3)  # the camera's axes, in the world
        local = (np.asarray(points, dtype=np.float64) - self.data.cam_xpos[cam]) @ rotation
        depth = -local[..., 2]
        f = 0.5 * self.height / math.tan(math.radians(self.model.cam_fovy[cam]) / 2)
        u = 0.5 * self.width + f * local[..., 0] / depth
        v = 0.5 * self.height - f * local[..., 1] / depth
        return np.stack([u, v], axis=-1)

    def plane(self) -> float:
        """The height [m] of the arm's plane (its end effector's), for the marks."""
        return float(self.data.site("end_effector").xpos[2])

    def close(self) -> None:
        """Release the renderer."""
        self.renderer.close()


@functools.lru_cache(maxsize=8)
def _font(size: int, bold: bool = False) -> Any:
    """DejaVu Sans, which matplotlib ships (Pillow's own font has one size)."""
    from matplotlib import font_manager
    from PIL import ImageFont

    prop = font_manager.FontProperties(family="DejaVu Sans", weight="bold" if bold else "normal")
    return ImageFont.truetype(font_manager.findfont(prop), size)


@functools.lru_cache(maxsize=4096)
def _lettering(text: str, size: int, bold: bool, anchor: str) -> tuple[Any, tuple[int, int]]:
    """``text`` as a mask (Pillow ``L`` image) and its offset from the anchor point [pixels].

    Cached: the names, the legend, the badges and the time (the same in every panel of a
    frame) are drawn once, not at every frame, which would cost about a third of a panel.
    """
    from PIL import Image, ImageDraw

    face = _font(size, bold)
    left, top, right, bottom = face.getbbox(text, anchor=anchor)
    mask = Image.new("L", (max(1, right - left), max(1, bottom - top)))
    ImageDraw.Draw(mask).text((-left, -top), text, font=face, fill=255, anchor=anchor)
    return mask, (left, top)


def render_still(stage: Stage, take: Take, still: Still) -> np.ndarray:
    """The panel of ``take`` showing ``still``: the rendered arm, the marks and the text."""
    from matplotlib.colors import to_rgb
    from PIL import Image, ImageDraw

    from vbpsmc_gym.compare import colour, label

    w, h = stage.width, stage.height
    size = max(9, round(h / 18))
    x, y, step = size // 2, size // 2 + 2, round(1.25 * size)
    speed = OVER_COLOUR if still.over else TEXT_COLOUR
    texts = [  # (anchor point, text, font size, bold, colour, anchor)
        ((x, y), label(take.servo), size + 1, True, TEXT_COLOUR, "la"),
        ((x, y + step), f"t {still.time:.2f} s", size, False, TEXT_COLOUR, "la"),
        ((x, y + 2 * step), f"speed {still.speed:.3f} m/s", size, False, speed, "la"),
        ((x, y + 3 * step), f"force {still.force:.1f} {take.unit}", size, False, TEXT_COLOUR,
         "la"),
        ((x, h - size // 2), f"+ command   o goal   limit {take.speed_limit:g} m/s",
         max(8, size - 3), False, TEXT_COLOUR, "ld"),
    ] + [
        ((w - x, y + i * step), EVENT_TEXT.get(name, name.upper()), size + 1, True, OVER_COLOUR,
         "ra")
        for i, name in enumerate(still.events)
    ]  # fmt: skip
    placed = []
    for (tx, ty), text, points, bold, fill, anchor in texts:
        mask, (left, top) = _lettering(text, points, bold, anchor)
        placed.append((mask, (tx + left, ty + top), fill))
    pixels = stage.render(still)
    # The scene darkened (halved) behind the text: legible anywhere, and cheaper than outlined
    # text (Pillow renders an outline as a second text, at every frame).
    for mask, (left, top), _ in placed:
        pixels[
            max(0, top - 2) : top + mask.height + 2, max(0, left - 3) : left + mask.width + 3
        ] //= 2
    image = Image.fromarray(pixels)
    draw = ImageDraw.Draw(image)
    z = stage.plane()
    ring = [still.goal[0] + GOAL_RING, still.goal[1], z]
    (gu, gv), (cu, cv), (ru, _) = stage.project(
        np.array([[*still.goal, z], [*still.command, z], ring])
    )
    r = max(3.0, ru - gu)
    draw.ellipse((gu - r, gv - r, gu + r, gv + r), outline=GOAL_COLOUR, width=2)
    # A cross on whole pixels, of odd widths (centred on its pixel), outlined in black so that
    # it shows on the arm too.
    cu, cv, c = round(cu), round(cv), max(4, round(h / 40))
    for fill, width in (((0, 0, 0), 5), (COMMAND_COLOUR, 3)):
        draw.line((cu - c, cv, cu + c, cv), fill=fill, width=width)
        draw.line((cu, cv - c, cu, cv + c), fill=fill, width=width)
    rgb = tuple(round(255 * v) for v in to_rgb(colour(take.servo)))
    draw.rectangle((0, 0, w, max(2, h // 60)), fill=rgb)  # the plots' colour of the servo
    for mask, corner, fill in placed:
        image.paste(fill, corner, mask)
    return np.asarray(image)


def frames(
    stage: Stage, takes: Sequence[Take], stride: int = 1, n_frames: int | None = None
) -> Iterator[np.ndarray]:
    """The video's frames: the takes' panels side by side, every ``stride``-th still.

    A take that ended early (a diverged simulation) holds its last still. ``n_frames``: at
    most that many frames (default: all).
    """
    longest = max(len(t.stills) for t in takes)
    for i in range(0, longest, stride)[:n_frames]:
        panels = [render_still(stage, t, t.stills[min(i, len(t.stills) - 1)]) for t in takes]
        yield np.concatenate(panels, axis=1)


def write_video(path: Path, images: Iterable[np.ndarray], fps: float) -> int:
    """Write ``images`` to ``path``: MP4 (H.264, imageio-ffmpeg) or, ending ``.gif``, a GIF.

    Returns:
        The number of frames written.

    Raises:
        RuntimeError: For MP4 without imageio-ffmpeg (saying how to install it).
    """
    path = Path(path)
    if path.suffix.lower() == ".gif":
        return _write_gif(path, list(images), fps)
    try:
        import imageio_ffmpeg  # noqa: F401
    except ImportError as err:
        raise RuntimeError(f"MP4 is written through imageio-ffmpeg: {INSTALL_HINT}") from err
    import imageio.v2 as imageio

    n = 0
    # macro_block_size 2: H.264's 4:2:0 needs even sizes only (16 would rescale others).
    # veryfast: half the encoding time of x264's default preset, for a file as small.
    options = {"fps": fps, "codec": "libx264", "quality": 7, "macro_block_size": 2,
               "ffmpeg_log_level": "error", "ffmpeg_params": ["-preset", "veryfast"]}  # fmt: skip
    with imageio.get_writer(path, format="FFMPEG", mode="I", **options) as writer:
        for image in images:
            writer.append_data(image)
            n += 1
    return n


def _write_gif(path: Path, images: list[np.ndarray], fps: float, colours: int = 64) -> int:
    """A looping GIF of ``images`` in one palette (drawn from a few of them), undithered.

    One palette and no dithering keep the file small: the unchanged parts of successive
    frames stay the same bytes. The marks' and the text's colours are put into the sample
    in large patches, so that the palette holds them exactly (their few pixels would not win
    a colour of their own).
    """
    from PIL import Image

    sample = np.concatenate(images[:: max(1, len(images) // 8)], axis=0)
    marks = (GOAL_COLOUR, COMMAND_COLOUR, OVER_COLOUR, TEXT_COLOUR, (0, 0, 0))
    patches = np.repeat(np.array(marks, np.uint8), sample.size // (3 * len(marks) * 4), axis=0)
    sample = np.concatenate([sample.reshape(-1, 3), patches])[None]
    palette = Image.fromarray(sample).quantize(colours, method=Image.Quantize.MEDIANCUT)
    gif = [Image.fromarray(im).quantize(palette=palette, dither=Image.Dither.NONE) for im in images]
    gif[0].save(path, save_all=True, append_images=gif[1:], duration=round(1000 / fps), loop=0)
    return len(gif)


def write_episode_video(
    path: Path,
    servos: Sequence[str],
    fault: str,
    policy: str = "aggressive",
    space: str = "task",
    env_kwargs: Mapping[str, Any] | None = None,
    size: tuple[int, int] = PANEL,
    fps: float | None = None,
    seconds: float | None = None,
    rows: Iterable[Mapping[str, Any]] | None = None,
) -> int:
    """Film the representative episode of ``servos`` under ``fault`` into ``path``.

    Args:
        path: ``.mp4`` or ``.gif``.
        servos: one panel each, in this order.
        fault: an event or preset (:mod:`vbpsmc_gym.faults`).
        policy: ``aggressive``, ``random`` or an SB3 model zip, as the comparison's.
        space: the servo's space, ``task`` or ``joint``.
        env_kwargs: further arguments of every env (the comparison's, its speed limit too).
        size: a panel's (width, height) [pixels], even.
        fps: at most this frame rate (a whole fraction of the control rate); default: the
            control rate, one frame per step.
        seconds: only the episode's first ``seconds``; default: all of it.
        rows: the comparison's episodes: each take is checked against its row
            (:func:`check_episode`).

    Returns:
        The number of frames written.
    """
    takes = [film(servo, fault, policy, space, env_kwargs) for servo in servos]
    if rows is not None:
        rows = list(rows)
        for take in takes:
            check_episode(take, fault, rows)
    rate = 1.0 / takes[0].dt
    # At most fps: every k-th still, k the smallest with rate / k <= fps.
    stride = 1 if fps is None else max(1, math.ceil(rate / fps - 1e-9))
    n_frames = None if seconds is None else math.floor(seconds * rate / stride) + 1
    stage = Stage(takes[0].model, *size)
    try:
        return write_video(path, frames(stage, takes, stride, n_frames), rate / stride)
    finally:
        stage.close()


def write_videos(
    out: Path,
    servos: Sequence[str],
    faults: Sequence[str],
    rows: Iterable[Mapping[str, Any]] | None = None,
    policy: str = "aggressive",
    space: str = "task",
    env_kwargs: Mapping[str, Any] | None = None,
    workers: int = 1,
) -> list[Path]:
    """``out/video_<fault>.mp4`` for every fault: ``compare --video``'s call.

    ``rows``: the comparison's episodes, against which every filmed episode is checked.
    ``workers``: processes of this machine that film the faults side by side (a local
    pool, :mod:`vbpsmc_gym.distributed`, whatever the comparison's backend: the frames are
    rendered where the videos are written).
    """
    from vbpsmc_gym.distributed import Backend, run_tasks

    rows = None if rows is None else list(rows)
    paths = [Path(out) / f"video_{fault}.mp4" for fault in faults]
    tasks = []
    for path, fault in zip(paths, faults, strict=True):
        mine = None if rows is None else [
            r for r in rows if (r["fault"], r["seed"], r["episode"]) == (fault, SEED, EPISODE)
        ]  # fmt: skip
        tasks.append((path, servos, fault, policy, space, env_kwargs, PANEL, None, None, mine))
    backend = Backend("local", max(1, min(workers, len(tasks))))
    for _ in run_tasks(write_episode_video, tasks, backend):
        pass
    return paths


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    """Command-line arguments (see the module docstring)."""
    from vbpsmc_gym.compare import PAPER_SERVOS, POLICIES, SERVO_NAMES
    from vbpsmc_gym.faults import fault_names

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--fault", default="power_loss", choices=fault_names())
    p.add_argument("--servos", nargs="+", default=list(PAPER_SERVOS), choices=SERVO_NAMES)
    p.add_argument("--policy", default="aggressive",
                   help=f"{' | '.join(POLICIES)} | path to an SB3 model zip")  # fmt: skip
    p.add_argument("--space", default="task", choices=("task", "joint"))
    p.add_argument("--speed-limit", type=float, default=0.25, help="[m/s]")
    p.add_argument("--env-kwargs", type=json.loads, default={},
                   help="JSON of further VBPSMCArm-v0 arguments")  # fmt: skip
    p.add_argument("--width", type=int, default=PANEL[0], help="of a panel [pixels], even")
    p.add_argument("--height", type=int, default=PANEL[1], help="[pixels], even")
    p.add_argument("--fps", type=float, default=None,
                   help="at most this frame rate (default: the control rate, 50 Hz)")  # fmt: skip
    p.add_argument("--seconds", type=float, default=None, help="the episode's first seconds")
    p.add_argument("--out", type=Path, required=True, help=".mp4 or .gif")
    args = p.parse_args(argv)
    if min(args.width, args.height) < 2 or args.width % 2 or args.height % 2:
        p.error("--width and --height must be even and positive")
    for name in ("fps", "seconds"):
        value = getattr(args, name)
        if value is not None and not (math.isfinite(value) and value > 0):
            p.error(f"--{name} must be positive")
    if args.out.suffix.lower() not in (".mp4", ".gif"):
        p.error("--out must end in .mp4 or .gif")
    if args.out.suffix.lower() == ".mp4" and (why := refusal("VBPSMCArm-v0")):
        p.error(why)
    if args.policy not in POLICIES and not Path(args.policy).is_file():
        p.error(f"--policy must be one of {POLICIES} or an existing SB3 zip")
    from vbpsmc_gym.compare import check_env_kwargs, laws_for

    check_env_kwargs(p, args.env_kwargs, ("servo", "space", "speed_limit", "record_substeps"),
                     "--servos/--space/--speed-limit")  # fmt: skip
    refused = [s for s in args.servos if s not in laws_for(args.space)]
    if refused:
        p.error(f"{refused} bound a point's speed in task space: not with --space {args.space}")
    if len(set(args.servos)) < len(args.servos):
        p.error("--servos must name each servo once")
    return args


def main(argv: list[str] | None = None) -> None:
    """Console entry point: film one event."""
    args = parse_args(argv)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    env_kwargs = {**args.env_kwargs, "speed_limit": args.speed_limit}
    n = write_episode_video(
        args.out, args.servos, args.fault, args.policy, args.space, env_kwargs,
        (args.width, args.height), args.fps, args.seconds,
    )  # fmt: skip
    print(f"{args.out}: {n} frames, {args.out.stat().st_size / 1e6:.2f} MB")


if __name__ == "__main__":
    main()
