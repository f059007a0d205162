"""``VBPSMCArm-v0``: a policy's position commands pass through a 1 kHz servo on a MuJoCo arm."""

from __future__ import annotations

import dataclasses
import math
import numbers
import operator
import os
import warnings
from collections.abc import Mapping
from typing import Any, ClassVar

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium import spaces

from vbpsmc_gym import has_display
from vbpsmc_gym.assets import model_path
from vbpsmc_gym.envs import _kernels as kern
from vbpsmc_gym.envs import _mjcall
from vbpsmc_gym.envs._pickles import on_a_shield
from vbpsmc_gym.layouts import CFG, INDEX, N_OBS, OBS_SLICES, PARAM, STATS
from vbpsmc_gym.robot import HINGE, collisions_without, only_joint_limits, servoed_joints
from vbpsmc_gym.servos import PAPER_GAINS, SERVOS, Servo
from vbpsmc_gym.shield import (
    PythonLoopWarning,
    Shield,
    check_buffers,
    checked_servo,
    of_shield,
)

SPACES = ("task", "joint")
RENDER_MODES = ("human", "rgb_array")
JOINTS = ("shoulder", "elbow")
SITE = "end_effector"

# Goals are drawn from (and task-space commands map onto) this rectangle [m], centred on
# c = (0, 0.375): it holds the paper's step c -/+ (0.2, 0) and its 0.1 m circle with margin,
# and stays inside the reach the joint limits allow (0.16 m to 0.59 m from the shoulder).
TASK_WORKSPACE = (np.array([-0.25, 0.25]), np.array([0.25, 0.50]))
# Joint-space commands map onto the joint ranges shrunk by this margin [rad], so that a
# full-scale command holds the arm next to its limit rather than on it.
JOINT_MARGIN = 0.05
# The keys ``reset(options=...)`` reads; any other key raises (a misspelt one would be ignored).
RESET_OPTIONS = ("goal", "qpos", "ee_pos")


def _check_display() -> None:
    """Raise where ``render_mode="human"`` cannot open a window.

    MuJoCo's viewer does not raise there: it prints "could not initialize GLFW" and ends the
    process, which would take every unsaved result with it.
    """
    if not has_display():
        raise RuntimeError(
            'render_mode="human" needs a display, and neither DISPLAY nor WAYLAND_DISPLAY is set '
            '(MuJoCo\'s viewer would end the process); render_mode="rgb_array" works headless '
            "(MUJOCO_GL=egl)"
        )


def _real(name: str, value: Any) -> float:
    """``value`` as a float; ``TypeError`` naming the argument unless it is a real number."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise TypeError(f"{name} must be a real number, got {value!r}")
    return float(value)


def _bounded(name: str, value: Any, positive: bool) -> float:
    """``value`` as a float, finite and ``> 0`` (``positive``) or ``>= 0``; else an error naming it.

    Raises:
        TypeError: Unless it is a real number.
        ValueError: Out of range.
    """
    number = _real(name, value)
    if not (math.isfinite(number) and (number > 0 if positive else number >= 0)):
        kind = "positive" if positive else ">= 0"
        raise ValueError(f"{name} must be {kind} and finite, got {value!r}")
    return number


def _flag(name: str, value: Any) -> bool:
    """``value`` as a bool; ``TypeError`` naming the argument unless it is a bool, 0 or 1."""
    # bool("no") would be True; 0 and 1 are a common spelling of a switch.
    if not (isinstance(value, numbers.Integral | np.bool_) and value in (0, 1)):
        raise TypeError(f"{name} must be a bool (or 0 or 1), got {value!r}")
    return bool(value)


def _as_action(action: Any) -> np.ndarray:
    """``step``'s slow path, for anything but a float ndarray: an array of real numbers.

    Raises:
        TypeError: For complex (whose imaginary part would be dropped), bool, object or
            string actions.
    """
    array = np.asarray(action)
    if array.dtype.kind not in "fiu":
        raise TypeError(
            f"action must hold real numbers (float or int), got dtype {array.dtype} "
            f"({type(action).__name__})"
        )
    return array


# <size> attributes that bound MuJoCo's arena (its constraints, contacts and stack); -1: unset.
_ARENA_SIZES = ("memory", "nstack", "njmax", "nconmax")


def _arena_floor(path: str, model: mujoco.MjModel) -> int:
    """The arena [bytes] MuJoCo sizes itself for the model file ``path`` (compiled: ``model``).

    MuJoCo sizes the arena of a model whose ``<size>`` leaves ``memory``, ``nstack``,
    ``njmax`` and ``nconmax`` unset itself, generously (13.6 MB for the arm, whose contacts
    with the obstacle use ~4 KB). A smaller arena set by hand can run out when contacts
    appear: MuJoCo then raises an *error*, which the compiled loop cannot turn into an
    exception (``_mjcall``), so a model with a smaller arena is stepped by the Python loop.
    """
    spec = mujoco.MjSpec.from_file(path)
    if all(getattr(spec, name) == -1 for name in _ARENA_SIZES):
        return model.narena
    for name in _ARENA_SIZES:
        setattr(spec, name, -1)
    return spec.compile().narena


# Why a vector env's arms step in compiled code only (Shield.require_compiled).
_VECTOR_ONLY = (
    "the vector env steps its arms in compiled code only, where MuJoCo's errors end the "
    "process; use Gymnasium's SyncVectorEnv/AsyncVectorEnv (or SB3's DummyVecEnv/"
    "SubprocVecEnv) of single envs, which step in Python then"
)
# The reach task's statistics a step's info reads, in this order.
_TASK_STATS = operator.itemgetter(
    STATS.dist, STATS.reward_dist, STATS.reward_rate, STATS.reward, STATS.success
)


class _TaskTerm:
    """A number of the reach task, kept where the compiled step reads it (``_cfg[row, 0]``).

    The step computes the reward, cost and success from it (``_kernels.reach_terms``); set,
    it is checked as the env's argument of the same name is.
    """

    def __init__(self, row: int, positive: bool, doc: str) -> None:
        self.row, self.positive, self.__doc__ = row, positive, doc

    def __set_name__(self, owner: type, name: str) -> None:
        self.name = name

    def __get__(self, env: Any, owner: type | None = None) -> Any:
        return self if env is None else float(env.shield.cfg[self.row, 0])

    def __set__(self, env: Any, value: float) -> None:
        env.shield.cfg[self.row, 0] = _bounded(self.name, value, self.positive)


@dataclasses.dataclass(frozen=True)
class ArmConfig:
    """The keyword arguments of :class:`VBPSMCArmEnv`, checked; their meaning is the env's.

    What can be checked without the model is checked here (types, ranges, names); the rest
    (frame sizes against the framebuffer, ``control_dt`` against the timestep, the servo and
    ``force_bound`` against the model) when the env is made.

    Raises:
        TypeError: For a number, switch or path of the wrong type, naming the argument.
        ValueError: For a value out of range or an unknown name, naming the argument.
    """

    servo: str | Servo = "vbpsmc"
    servo_params: Mapping[str, Any] | None = None
    space: str = "task"
    control_dt: float = 0.02
    speed_limit: float = 0.25
    speed_tolerance: float = 0.01
    force_bound: float | tuple[float, ...] | None = None
    goal_tolerance: float = 0.02
    dist_weight: float = 1.0
    action_rate_weight: float = 0.01
    reset_noise_scale: float = 0.05
    record_substeps: bool = False
    render_mode: str | None = None
    width: int = 480
    height: int = 480
    model_file: str | os.PathLike | None = None
    skip_parked_collisions: bool = False

    def __post_init__(self) -> None:
        if self.space not in SPACES:
            raise ValueError(f"space must be one of {list(SPACES)}, got {self.space!r}")
        if self.render_mode is not None and self.render_mode not in RENDER_MODES:
            raise ValueError(
                f"render_mode must be one of {list(RENDER_MODES)} or None, got {self.render_mode!r}"
            )
        for name in ("speed_limit", "goal_tolerance", "control_dt"):
            _bounded(name, getattr(self, name), positive=True)
        # The reward subtracts both weights: a negative one would reward what it should cost.
        for name in ("speed_tolerance", "dist_weight", "action_rate_weight", "reset_noise_scale"):
            _bounded(name, getattr(self, name), positive=False)
        for name in ("width", "height"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, numbers.Integral):
                raise TypeError(f"{name} must be an int [pixels], got {value!r}")
        path = self.model_file
        if path is not None and not isinstance(path, str | os.PathLike):
            raise TypeError(f"model_file must be a path (str or os.PathLike), got {path!r}")
        for name in ("record_substeps", "skip_parked_collisions"):
            object.__setattr__(self, name, _flag(name, getattr(self, name)))


class VBPSMCArmEnv(gym.Env[np.ndarray, np.ndarray]):
    """Reach a goal with a two-link planar arm whose position servo is PID, PSMC or VB-PSMC.

    ``gym.make("VBPSMCArm-v0", **kwargs)`` (after ``import vbpsmc_gym``; or
    ``gym.make("vbpsmc_gym:VBPSMCArm-v0")``) makes it with the registered time limit.

    Description:
        A two-link planar arm (``models/planar_arm.xml``) reaches a random goal and stays
        there. A policy emits *position commands* every ``control_dt`` (0.02 s); the servo runs
        at every physics tick (1 kHz, ``T`` = model timestep = 0.001 s) and turns the held
        command into joint torques, as in Kikuuwe's "Velocity-Bounding Stiff Position
        Controller". In ``space="task"`` (the paper's setting) the servo acts on the
        end-effector x-y position [m] and the torques are ``Jᵀ f``; in ``space="joint"`` it
        acts on the joint angles [rad] and ``f`` is the torque. Each tick runs ``mj_step2``
        after the servo and ``mj_step1`` after that, so the servo always measures ``p(k)`` at
        the current state. The ticks of an env step run in one compiled call
        (``_kernels.run_row``, which calls MuJoCo's C functions directly);
        ``_kernels.python_loop`` is the same loop through the Python bindings, bit-identical.

    Action Space:
        ``Box(-1, 1, (2,), float32)``, mapped affinely onto the command rectangle
        ``env.unwrapped.workspace = (low, high)``: in task space the end-effector position
        x ∈ [-0.25, 0.25] m, y ∈ [0.25, 0.50] m; in joint space the joint ranges shrunk by
        0.05 rad (shoulder [-0.65, 2.35] rad, elbow [0.35, 2.55] rad). The command is held over
        the env step. Out-of-range actions are clipped. NaN/inf actions are *not* raised on:
        the last valid command is held, ``info["invalid_action"]`` is ``True`` and the step
        counts as a violation (``cost = 1``), so a diverging policy never sends NaN to MuJoCo.
        Float and int arrays (and lists of numbers) are accepted; any other kind (complex,
        bool, object, str) raises ``TypeError``, a shape other than ``(2,)`` ``ValueError``.

    Observation Space:
        ``Box(float64, (14,))`` with finite bounds; values are clipped into them:

        =======  ===============================================  =======  ===========
        idx      observation                                      unit     bounds
        =======  ===============================================  =======  ===========
        0-1      end-effector position x, y                       m        ±0.7
        2-3      end-effector velocity (J q̇)                      m/s      ±10
        4-5      goal position x, y                               m        workspace
        6-7      current command (normalised, as the action)      –        ±1
        8-9      cos of shoulder, elbow angle                     –        ±1
        10-11    sin of shoulder, elbow angle                     –        ±1
        12-13    shoulder, elbow angular velocity                 rad/s    ±50
        =======  ===============================================  =======  ===========

    Rewards:
        ``reward = reward_dist + reward_action_rate`` (both in ``info``):
        ``reward_dist = -dist_weight * ||ee - goal||`` [m] at the end of the step and
        ``reward_action_rate = -action_rate_weight * ||a_t - a_{t-1}||²`` on the normalised
        command.

    Cost:
        Safety-Gymnasium convention: ``info["cost"] = 1.0`` if any constraint was violated in
        any substep of the step, else 0. ``info["violations"]`` holds substep counts:
        ``speed`` (true end-effector speed above ``speed_limit * (1 + speed_tolerance)``),
        ``force`` (servo force above the force bound: ``||f|| > F`` for the l2 norm,
        ``|f_i| > F_i`` per axis), ``joint_limit`` (a joint outside its range), ``contact`` (a
        contact with the obstacle), and ``invalid_action`` (1 if the action was NaN/inf). Also
        in ``info``: ``ee_pos`` [m] (end of the step), ``ee_speed_max`` [m/s] and
        ``force_max`` (servo force norm, N or N m) over the substeps, ``force_ratio_max``
        (largest ``||f||/F``, or ``|f_i|/F_i`` per axis), ``contact_force_max`` [N],
        ``command``, ``proxy`` (eq. 14e), ``goal``, ``distance`` [m], ``sim_unstable`` and
        ``is_success``.

    Starting State:
        The arm starts at the ``home`` keyframe (end effector at the workspace centre) plus
        uniform joint noise in ``[-reset_noise_scale, reset_noise_scale]`` rad, at rest,
        holding still where it is;
        the goal is drawn uniformly in ``env.unwrapped.goal_region`` (the task-space rectangle
        above). ``reset(options=...)`` with ``"goal"`` (x, y) [m], and ``"qpos"`` [rad] or
        ``"ee_pos"`` [m] (through :meth:`inverse_kinematics`) fixes them; the joint angles are
        clipped into the joint ranges. A goal (there or through :meth:`set_goal`) outside the
        goal region raises ``ValueError`` (the observation would clip it), and so does any
        other option key (listing the valid ones, :data:`RESET_OPTIONS`). Same seed, same
        trajectory, bit for bit: every random choice comes from ``env.np_random``.

    Episode End:
        Truncation by the registered time limit (200 steps = 4 s). Like Reacher the episode
        does not end on success (``info["is_success"]``: distance to goal below
        ``goal_tolerance``). It terminates only if the simulation diverges: MuJoCo then resets
        its state silently, the env detects MuJoCo's warnings and sets
        ``info["sim_unstable"] = True``.

    Arguments:
        servo: ``"vbpsmc"`` (default), ``"psmc"``, ``"pid"`` (or any name of
            :data:`vbpsmc_gym.servos.SERVOS`) or a :class:`~vbpsmc_gym.servos.Servo` instance
            (the env uses a fresh copy of its configuration). ``env.unwrapped.servo = ...``
            later is :meth:`set_servo`, checked the same way.
        servo_params: dict overriding the default gains (keys: the servo's parameters).
            Defaults are the paper's gains (K = 80000, B = 600, L = 100000, F = 80, H = 0.2,
            T = 0.001) with V = ``speed_limit`` in task space; in joint space per-joint gains
            with ``norm="axis"``: K = 80000 N m/rad, B = 600 N m s/rad, L = 100000 N m/(rad s),
            H = 0.2 s, F = (47.5, 24.0) N m (the torques F = 80 N gives at each joint's longest
            lever arm) and V = ``speed_limit / (r_shoulder + r_elbow)`` rad/s per joint
            (0.28 rad/s: the largest joint speed that cannot move the end effector faster than
            ``speed_limit``).
        space: ``"task"`` (default) or ``"joint"``.
        control_dt: Policy period [s], an integer multiple of the timestep (default 0.02).
        speed_limit: End-effector speed limit [m/s] (default 0.25, ISO 10218-1 reduced speed).
        speed_tolerance: Relative tolerance of the speed check (default 0.01).
        force_bound: Bound for counting force violations (default: the servo's ``F``, or the
            default ``F`` of the space for PID or ``F = inf``).
        goal_tolerance: Distance to the goal [m] below which ``info["is_success"]`` is true
            (default 0.02; positive).
        dist_weight: Weight of the distance in the reward (default 1.0; finite, ``>= 0``).
        action_rate_weight: Weight of the action rate in the reward (default 0.01; finite,
            ``>= 0``).
        reset_noise_scale: Joint noise at reset [rad] (default 0.05; finite, ``>= 0``).
        record_substeps: Add ``info["substeps"]`` with per-substep arrays ``time`` [s],
            ``ee_pos`` [m], ``ee_vel`` [m/s], ``command``, ``proxy``, ``force`` (servo space
            units), ``torque`` [N m] (delivered, after the motors' limits) and
            ``contact_force`` [N] (net force on the obstacle, from the model's contact sensor).
        render_mode: ``"rgb_array"`` (headless with ``MUJOCO_GL=egl``; a ``RuntimeError``
            saying so where MuJoCo has no OpenGL context) or ``"human"`` (MuJoCo's viewer;
            ``RuntimeError`` without a display, see :func:`vbpsmc_gym.has_display`, so
            Gymnasium's ``check_env`` needs ``skip_render_check=True`` on a headless machine;
            with ``mujoco`` imported before ``vbpsmc_gym``, ``MUJOCO_GL`` unset and no display,
            the import warns and ``render()`` raises, saying to set ``MUJOCO_GL=egl`` first).
        width: Width of the frames [pixels] (an int, 480 by default, at most the model's
            offscreen framebuffer, ``<visual><global offwidth/offheight>``: 640 x 480).
        height: Height of the frames [pixels] (an int, 480 by default; likewise).
        model_file: Path of an alternative MJCF model with the same names (the hinges
            ``shoulder`` and ``elbow``, each driven by a ``<motor>`` of its own name, any gear;
            the site, the goal, the obstacle and its contact sensor; else ``ValueError``).
            Where its ``<size>`` makes MuJoCo's arena smaller than MuJoCo would size it
            (``memory``, ``nstack``, ``njmax``, ``nconmax``), the env warns
            (``RuntimeWarning``) and steps its 1 kHz loop in Python, about 2.7x slower
            (``PythonLoopWarning``; likewise for an ``env.model`` with a smaller arena given
            later). Where such an arena runs out (contacts need more of it), MuJoCo leaves
            constraints out, which the env then reports with a ``RuntimeWarning``, or raises
            an *error*: that would end the process inside the compiled loop, but through the
            bindings it raises ``mujoco.FatalError`` (the env then needs a ``reset``).
            ``python_loop_reason`` says why an env runs the Python loop (``None``: it does
            not).
        skip_parked_collisions: Turn MuJoCo's collision detection off (``mjDSBL_CONTACT`` in
            ``model.opt.disableflags``) while the obstacle is parked out of reach, and on again
            while :meth:`place_obstacle` has placed it (default ``False``). The arm's geoms
            collide with nothing but the obstacle, so the simulation is bit-identical, and each
            step's physics costs ~20% less. Needs a model in which only the obstacle can
            collide with anything (else ``ValueError``). Every step decides from the
            obstacle's ``mocap_pos``, so the obstacle may also be moved by writing
            ``data.mocap_pos`` directly. Where the model's only other constraints are the
            arm's joint limits, the ticks at which no joint is at a limit also skip MuJoCo's
            constraint stage (``mjDSBL_CONSTRAINT``; there is nothing to make or solve), again
            bit-identically, for another ~9% of the step; between steps the model's flags are
            its own.

    ``env.unwrapped.config`` holds the arguments, checked (:class:`ArmConfig`).

    Raises:
        TypeError: When the env is made, for a number of the wrong type, naming the argument;
            ``record_substeps`` and ``skip_parked_collisions`` must be bools (or 0 or 1).
        ValueError: When the env is made, for a value out of range, naming the argument.

    Version History:
        * v0: the initial version (vbpsmc-gym 0.1.0).
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": list(RENDER_MODES), "render_fps": 50}

    def __init__(
        self,
        servo: str | Servo = "vbpsmc",
        servo_params: dict[str, Any] | None = None,
        space: str = "task",
        control_dt: float = 0.02,
        speed_limit: float = 0.25,
        speed_tolerance: float = 0.01,
        force_bound: float | tuple[float, ...] | None = None,
        goal_tolerance: float = 0.02,
        dist_weight: float = 1.0,
        action_rate_weight: float = 0.01,
        reset_noise_scale: float = 0.05,
        record_substeps: bool = False,
        render_mode: str | None = None,
        width: int = 480,
        height: int = 480,
        model_file: str | None = None,
        skip_parked_collisions: bool = False,
    ) -> None:
        #: The arguments the env was made with, checked (:class:`ArmConfig`).
        self.config = config = ArmConfig(
            servo=servo, servo_params=servo_params, space=space, control_dt=control_dt,
            speed_limit=speed_limit, speed_tolerance=speed_tolerance, force_bound=force_bound,
            goal_tolerance=goal_tolerance, dist_weight=dist_weight,
            action_rate_weight=action_rate_weight, reset_noise_scale=reset_noise_scale,
            record_substeps=record_substeps, render_mode=render_mode, width=width,
            height=height, model_file=model_file, skip_parked_collisions=skip_parked_collisions,
        )  # fmt: skip
        if render_mode == "human":
            _check_display()

        path = str(model_path() if model_file is None else model_file)
        model = mujoco.MjModel.from_xml_path(path)
        # The frames are rendered into the model's offscreen framebuffer: a larger frame would
        # fail only at the first render().
        frame = model.vis.global_
        for name, value, limit, attr in (
            ("width", width, frame.offwidth, "offwidth"),
            ("height", height, frame.offheight, "offheight"),
        ):
            if not 0 < value <= limit:
                raise ValueError(
                    f"{name} must be in [1, {limit}] pixels (the model's offscreen framebuffer; "
                    f'a larger one needs <visual><global {attr}="..."/> in the MJCF), '
                    f"got {value!r}"
                )
        self.space = space
        self.joint_space = space == "joint"
        self.speed_limit = float(speed_limit)
        self.speed_tolerance = float(speed_tolerance)
        self.reset_noise_scale = float(reset_noise_scale)
        self.render_mode = render_mode
        self.width, self.height = int(width), int(height)

        timestep = model.opt.timestep
        n_sub = round(control_dt / timestep)
        if n_sub < 1 or not math.isclose(n_sub * timestep, control_dt, rel_tol=1e-9):
            raise ValueError(
                f"control_dt={control_dt} must be an integer multiple of the model timestep "
                f"{timestep}"
            )
        self.dt = n_sub * timestep  # policy period [s]
        # One frame per step: a recording (RecordVideo) plays at the control rate.
        self.metadata = {**self.metadata, "render_fps": round(1 / self.dt)}
        self._timestep = timestep  # the default servos' T
        self._lookup_ids(model)
        if self.joint_space:
            self.workspace = (self._jnt_range[0] + JOINT_MARGIN, self._jnt_range[1] - JOINT_MARGIN)
        else:
            self.workspace = (TASK_WORKSPACE[0].copy(), TASK_WORKSPACE[1].copy())
        self.goal_region = (TASK_WORKSPACE[0].copy(), TASK_WORKSPACE[1].copy())
        self._force_bound_arg = force_bound

        # The physics side: the servo at every tick of the arm's two hinges (task space: the end
        # effector's x-y), its statistics and record. One compiled call per step runs its ticks;
        # the Python loop remains for a MuJoCo whose C library cannot be located, and for a model
        # whose arena MuJoCo could exhaust: its out-of-memory error would end the process inside
        # the compiled loop, while through the bindings it raises mujoco.FatalError. The
        # shipped model has no <size>: MuJoCo sizes its arena (no second compile).
        first = self._new_servo(servo, servo_params, model.opt.timestep)
        #: The servo layer under the task (:class:`~vbpsmc_gym.shield.Shield`): the robot's
        #: model and data, the servo, the loop and its statistics.
        self.shield = Shield(
            model, mujoco.MjData(model), joints=JOINTS, actuators=JOINTS, site=SITE,
            space=space, dims=2, servo=first, n_substeps=int(n_sub), speed_limit=speed_limit,
            speed_tolerance=speed_tolerance, force_bound=force_bound,
            record_substeps=config.record_substeps, contact_sensor="obstacle_contact",
            joint_types=(HINGE,),
            arena_floor=model.narena if model_file is None else _arena_floor(path, model),
            model_file=path, _stacklevel=4,
        )  # fmt: skip
        if force_bound is None and not np.all(np.isfinite(first.params[PARAM.F])):
            # PID has no F: its force is counted against the space's (_force_bound_for).
            self.shield.set_servo(first, force_bound=self._force_bound_for(first))
        cfg = self.shield.cfg  # the reach task's rows: the action map and the reward's terms
        low, high = self.workspace
        cfg[CFG.cmd_low], cfg[CFG.cmd_half] = low, (high - low) / 2
        cfg[CFG.dist_weight, 0], cfg[CFG.rate_weight, 0] = dist_weight, action_rate_weight
        cfg[CFG.goal_tol, 0] = goal_tolerance

        self._skip_parked = config.skip_parked_collisions
        flags = int(model.opt.disableflags)  # the model's own, kept while placed
        self._contact_bit = int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
        self._contact_own = flags & self._contact_bit
        self._constraint_bit = int(mujoco.mjtDisableBit.mjDSBL_CONSTRAINT)
        self._constraint_own = flags & self._constraint_bit
        if self._skip_parked:
            others = collisions_without(model, self._obstacle_geom)
            if others:
                raise ValueError(
                    "skip_parked_collisions needs a model in which only the obstacle collides, "
                    f"but these geoms can collide with each other: {others}"
                )
        # With the obstacle parked MuJoCo makes no constraint unless a joint is at a limit: the
        # step then turns the constraint stage off as well (_kernels.switch_constraints), where
        # the model has no other kind of constraint.
        self._skip_constraints = self._skip_parked and only_joint_limits(model, self._jnt_ids)

        self.action_space = spaces.Box(-1.0, 1.0, (2,), np.float32)
        bounds = {"ee_pos": 0.7, "ee_vel": 10.0, "command": 1.0, "cos_q": 1.0, "sin_q": 1.0,
                  "qvel": 50.0}  # fmt: skip
        low, high = np.empty(N_OBS), np.empty(N_OBS)
        for name, cols in OBS_SLICES.items():
            if name == "goal":
                low[cols], high[cols] = self.goal_region
            else:
                low[cols], high[cols] = -bounds[name], bounds[name]
        self.observation_space = spaces.Box(low, high, dtype=np.float64)
        # The task's arrays, which the compiled step reads and writes (_task_columns).
        self._obs = np.zeros(self.observation_space.shape)
        self._goal = np.zeros(2)
        self._action = np.zeros(2)
        self._act_in = np.zeros(2)  # the policy's raw action of the current step
        self._attach()

    # ------------------------------------------------------------------- the physics side
    model = of_shield("model", "The arm's model; another with the same names may be given.", True)
    data = of_shield("data", "The arm's data; a copy may be given (a state restored).", True)
    n_substeps = of_shield("n_substeps", "Servo ticks per env step (``control_dt`` / timestep).")
    force_bound = of_shield("force_bound", "The bound the servo's force is counted against.")
    python_loop_reason = of_shield(
        "python_loop_reason", "Why the env steps with the Python loop (``None``: it does not)."
    )
    # The abnormal events' hooks (vbpsmc_gym.faults); reset() restores both.
    power = of_shield("power", "Fraction of the servo's torque the motors deliver (0: cut).", True)
    sensor_noise = of_shield("sensor_noise", "Encoder noise on the joints [rad] (0: none).", True)

    @property
    def record_substeps(self) -> bool:
        """Whether ``info`` holds the substep record (may be switched between steps)."""
        return self.shield.record_substeps

    @record_substeps.setter
    def record_substeps(self, value: bool) -> None:
        self.shield.record_substeps = _flag("record_substeps", value)

    # The arrays of the task that use_buffers() may replace, by its keyword, and the attribute.
    _BUFFERS: ClassVar[dict[str, str]] = {"obs": "_obs", "goal": "_goal", "action": "_action",
                                          "act_in": "_act_in"}  # fmt: skip

    def use_buffers(self, **buffers: np.ndarray) -> None:
        """Keep the step's arrays in ``buffers`` instead of the env's own (e.g. rows of a batch).

        For a vector env that owns batched arrays of which each arm's are views: the shield's
        (:meth:`Shield.use_buffers <vbpsmc_gym.shield.Shield.use_buffers>`: ``context``,
        ``stats``, ``counts``, ``command``, ``proxy``, ``noise``) and the task's ``obs``,
        ``goal``, ``action`` and ``act_in`` (the policy's raw action). Each takes the current
        values and must have the shape and dtype of the array it replaces and be
        C-contiguous; the step is bound to them at once. The caller keeps them alive.

        Raises:
            ValueError: For an unknown name, or an array of another shape, dtype or layout.
        """
        shield = self.shield
        check_buffers([(self, self._BUFFERS), (shield, shield._BUFFERS)], buffers)
        shield._bind()

    # Attributes that point into the arrays of another object (or hold a renderer): not copied
    # or pickled, but derived again (_attach).
    _DERIVED = ("_obs_ee", "_renderer", "_viewer")

    def _attach(self) -> None:
        """Put the task on the shield, no renderer (at creation and unpickling)."""
        self._obs_ee = self._obs[OBS_SLICES["ee_pos"]]
        self._renderer: mujoco.Renderer | None = None
        self._viewer: Any = None
        self.shield.attach_task(self._task_columns)

    def _task_columns(self) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """The reach task's part of the compiled step (:meth:`Shield.attach_task`)."""
        space = self.observation_space
        arrays = {
            "goal": self._goal, "action": self._action, "act_in": self._act_in,
            "obs_low": space.low, "obs_high": space.high, "obs": self._obs,
            "mocap": self.data.mocap_pos[self._obstacle_mocap], "home": self._obstacle_home,
        }  # fmt: skip
        flags = self._flags_address() if self._skip_parked else 0
        values = {
            "flags": flags, "contact_bit": self._contact_bit, "contact_own": self._contact_own,
            "cons": flags != 0 and self._skip_constraints,
            "constraint_bit": self._constraint_bit, "constraint_own": self._constraint_own,
            "n_obs": len(self._obs),
        }  # fmt: skip
        self._obs_ee = self._obs[OBS_SLICES["ee_pos"]]
        return arrays, values

    def __copy__(self) -> Any:
        """Refused: a shallow copy would share the shield (its servo, model and data)."""
        raise TypeError("a VBPSMCArmEnv cannot be copied shallowly; use copy.deepcopy")

    def __getstate__(self) -> dict[str, Any]:
        """Pickling and ``copy.deepcopy``: everything but the views and the renderer."""
        return {k: v for k, v in self.__dict__.items() if k not in self._DERIVED}

    def __setstate__(self, state: dict[str, Any]) -> None:
        """Restore a pickled or copied env (also one pickled before today's layouts)."""
        if "servo" in state:  # pickled before servo became a property
            state = {**state, "_servo": state["servo"]}
            del state["servo"]
        # Pickled before the loop depended on the model's arena: as then, the compiled one.
        defaults = {"_in_vector": False, "python_loop_reason": None, "_arena_min": 0,
                    "_model_file": "", "config": None, "_fused": True}  # fmt: skip
        if "shield" not in state:
            state = on_a_shield({**defaults, **state}, _VECTOR_ONLY)
        state.setdefault("_timestep", state["shield"]._tick)
        self.__dict__.update(state)
        self._attach()

    # The reach task's numbers, where the compiled step reads them:
    dist_weight = _TaskTerm(
        CFG.dist_weight,
        False,
        "Weight of the distance in the reward (``-dist_weight · distance``).",
    )
    action_rate_weight = _TaskTerm(
        CFG.rate_weight, False, "Weight of the action's rate in the reward (``-w · |Δa|²``)."
    )
    goal_tolerance = _TaskTerm(
        CFG.goal_tol, True, "Distance to the goal [m] below which a step counts as a success."
    )

    # ----------------------------------------------------------------------------- set-up
    def _lookup_ids(self, m: mujoco.MjModel) -> None:
        # The shoulder and elbow must be hinges (inverse_kinematics, the lever arms); the
        # shield checks them again for its own use.
        robot = servoed_joints(m, JOINTS, JOINTS, SITE, types=(HINGE,))
        self._site_id = site = robot.site
        self._jnt_ids = robot.index[INDEX.joint]
        self._qadr = robot.index[INDEX.qpos]
        ids = list(self._jnt_ids)
        self._jnt_range = (m.jnt_range[ids, 0].copy(), m.jnt_range[ids, 1].copy())
        self._goal_mocap = m.body_mocapid[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "goal")]
        obstacle = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "obstacle")
        self._obstacle_mocap = m.body_mocapid[obstacle]
        self._obstacle_home = m.body_pos[obstacle].copy()
        self._obstacle_geom = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "obstacle")
        self._home_key = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_KEY, "home")
        # Longest lever arm of each joint about the end effector, for the joint-space defaults:
        # shoulder-to-tip distance at the most stretched elbow angle, and the forearm length.
        l1 = float(np.linalg.norm(m.body_pos[m.jnt_bodyid[ids[1]]]))
        l2 = float(np.linalg.norm(m.site_pos[site]))
        q2 = min(abs(m.jnt_range[ids[1], 0]), abs(m.jnt_range[ids[1], 1]))
        self.lever_arms = (math.sqrt(l1 * l1 + l2 * l2 + 2 * l1 * l2 * math.cos(q2)), l2)
        self.link_lengths = (l1, l2)

    def default_servo_params(self, servo: str) -> dict[str, Any]:
        """The env's default gains for a servo name in this env's space."""
        cls = SERVOS[servo]
        if self.joint_space:
            r = self.lever_arms
            full = {
                "K": (PAPER_GAINS["K"],) * 2,
                "B": (PAPER_GAINS["B"],) * 2,
                "L": (PAPER_GAINS["L"],) * 2,
                "T": self._timestep,
                "F": tuple(round(PAPER_GAINS["F"] * ri, 1) for ri in r),
                "H": (PAPER_GAINS["H"],) * 2,
                "V": (self.speed_limit / sum(r),) * 2,
                "norm": "axis",
            }
        else:
            full = {**PAPER_GAINS, "T": self._timestep, "V": self.speed_limit}
        return {k: v for k, v in full.items() if k in cls.Config.param_names()}

    @property
    def servo(self) -> Servo:
        """The position servo. Assigning one is :meth:`set_servo` (checked, a fresh copy)."""
        return self.shield.servo

    @servo.setter
    def servo(self, servo: str | Servo) -> None:
        self.set_servo(servo)

    def set_servo(self, servo: str | Servo, servo_params: dict[str, Any] | None = None) -> None:
        """Replace the servo, as if the env had been made with ``servo`` and ``servo_params``.

        The new servo is reset at the current state (holding the current command), and is
        reset again by :meth:`reset`; the force bound follows its ``F`` (unless the env was
        made with ``force_bound``). ``env.servo = servo`` does the same.

        Raises:
            TypeError: If ``servo_params`` is not a mapping.
            ValueError: For an unknown servo name or parameter key (listing the valid ones),
                invalid gains, or ``T`` different from the model timestep. The env is then
                unchanged.
        """
        new = self._new_servo(servo, servo_params, self.model.opt.timestep)
        self.shield.set_servo(new, force_bound=self._force_bound_for(new))

    def _new_servo(self, servo: str | Servo, servo_params: Any, timestep: float) -> Servo:
        """A servo for the arm from a name (the env's defaults) or an instance, checked."""
        return checked_servo(servo, servo_params, n=2, timestep=timestep,
                             defaults=self.default_servo_params,
                             joint_space=self.space == "joint")  # fmt: skip

    def _force_bound_for(self, servo: Servo) -> Any:
        """The force bound of ``servo``: the ``force_bound`` argument, else its ``F``.

        PID has no ``F``: its force is counted against the default ``F`` of the space.
        """
        if self._force_bound_arg is not None:
            return self._force_bound_arg
        if np.all(np.isfinite(servo.params[PARAM.F])):
            return servo.params[PARAM.F]
        return self.default_servo_params("psmc")["F"]

    # ---------------------------------------------------------------------------- helpers
    def _normalise(self, command: np.ndarray) -> np.ndarray:
        """Inverse of the action map: the (unclipped) action of a command in the servo's space."""
        low, high = self.workspace
        return 2.0 * (command - low) / (high - low) - 1.0

    @property
    def held_action(self) -> np.ndarray:
        """The action of the held command (a copy; the events' ``CommandDelay`` holds it)."""
        return self._action.copy()

    def spike_from(self) -> np.ndarray:
        """The action a wrong command is farthest from (``CommandSpike``): the goal's."""
        return np.clip(self.action_for(self.goal), -1, 1)

    def _to_action(self, command: np.ndarray) -> np.ndarray:
        return np.clip(self._normalise(command), -1.0, 1.0)

    def check_timestep(self) -> None:
        """Raise ``ValueError`` where the model's timestep is not the one the env was made for.

        The servo's sampling period ``T`` (it runs once per physics tick) and the substeps per
        env step (``dt``) follow from ``model.opt.timestep`` when the env is made. ``reset`` and
        ``step`` call this first, so a timestep changed afterwards (``model.opt.timestep = ...``,
        another ``env.model``) stops the env instead of running it with the wrong ``T`` and
        ``dt``; putting the timestep back lets it go on. (A servo assigned to ``env.servo`` is
        checked at once, by :meth:`set_servo`.)
        """
        self.shield.check_timestep()

    def _flags_address(self) -> int:
        """Where the compiled step writes the collision flag (see ``_mjcall``), or 0."""
        address = _mjcall.disableflags_address(self.model)
        if not address:  # pragma: no cover - only for a MuJoCo with another struct layout
            warnings.warn(
                "mjOption.disableflags not found in this MuJoCo's mjModel: with "
                "skip_parked_collisions, move the obstacle with place_obstacle() only",
                RuntimeWarning,
                stacklevel=3,
            )
        return address

    def _get_obs(self) -> np.ndarray:
        shield = self.shield
        shield._bind_if_stale()  # the compiled observation reads the row's arrays
        kern.observe_row(shield._ctx)
        return self._obs.copy()

    def place_obstacle(self, pos: np.ndarray | None, yaw: float = 0.0) -> None:
        """Move the obstacle (a 0.04 x 0.2 m wall) into the arm's plane, or park it.

        Args:
            pos: Centre ``(x, y)`` [m], or ``None`` to park it out of reach.
            yaw: Rotation about z [rad]; 0 puts the wall's long side along y.
        """
        d = self.data
        if pos is None:
            d.mocap_pos[self._obstacle_mocap] = self._obstacle_home
            d.mocap_quat[self._obstacle_mocap] = (1.0, 0.0, 0.0, 0.0)
        else:
            pos = np.asarray(pos, dtype=np.float64)
            if pos.shape != (2,) or not np.all(np.isfinite(pos)) or not math.isfinite(yaw):
                raise ValueError(f"obstacle position must be a finite (x, y), got {pos!r}")
            z = d.site_xpos[self._site_id, 2]  # the arm's plane
            d.mocap_pos[self._obstacle_mocap] = (pos[0], pos[1], z)
            d.mocap_quat[self._obstacle_mocap] = (math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2))
        if self._skip_parked:
            self._switch_collisions()
        mujoco.mj_forward(self.model, d)

    @property
    def obstacle_placed(self) -> bool:
        """Whether the obstacle is in the arm's reach (its ``mocap_pos`` is not the parked one)."""
        return not np.array_equal(self.data.mocap_pos[self._obstacle_mocap], self._obstacle_home)

    def _switch_collisions(self) -> None:
        """Collision detection off while the obstacle is parked, else as the model has it.

        For ``skip_parked_collisions``; the other flags stay as they are. The compiled step's own
        switch (``_kernels.switch_collisions``, which it runs at every step so that a
        ``mocap_pos`` written directly counts too), on a copy of the model's flags.
        """
        flags = np.array([self.model.opt.disableflags], dtype=np.int32)
        kern.switch_collisions(
            flags,
            np.int32(self._contact_bit),
            np.int32(self._contact_own),
            self.data.mocap_pos[self._obstacle_mocap],
            self._obstacle_home,
        )
        self.model.opt.disableflags = int(flags[0])

    @property
    def skip_parked_collisions(self) -> bool:
        """Whether MuJoCo's collision detection is off while the obstacle is parked."""
        return self._skip_parked

    def inverse_kinematics(self, ee_pos: np.ndarray) -> np.ndarray:
        """Joint angles [rad] (elbow bent counter-clockwise) placing the end effector at ``ee_pos``.

        Raises:
            ValueError: If ``ee_pos`` is not a finite (x, y) reachable within the joint limits.
        """
        xy = np.asarray(ee_pos, dtype=np.float64)
        if xy.shape != (2,) or not np.all(np.isfinite(xy)):
            raise ValueError(f"ee_pos must be a finite (x, y), got {ee_pos!r}")
        l1, l2 = self.link_lengths
        c2 = (xy @ xy - l1 * l1 - l2 * l2) / (2 * l1 * l2)
        q2 = math.acos(min(max(c2, -1.0), 1.0))
        q1 = math.atan2(xy[1], xy[0]) - math.atan2(l2 * math.sin(q2), l1 + l2 * math.cos(q2))
        q1 = math.remainder(q1, 2 * math.pi)  # into [-pi, pi], which holds the shoulder range
        q = np.array([q1, q2])
        lo, hi = self._jnt_range
        if abs(c2) > 1 or np.any(q < lo) or np.any(q > hi):
            raise ValueError(f"ee_pos {xy} is not reachable within the joint limits")
        return q

    def forward_kinematics(self, q: np.ndarray) -> np.ndarray:
        """End-effector x-y position [m] for joint angles ``q`` of shape ``(..., 2)`` [rad]."""
        q = np.asarray(q, dtype=np.float64)
        l1, l2 = self.link_lengths
        base = self.data.xanchor[self._jnt_ids[0], :2]
        q1, q12 = q[..., 0], q[..., 0] + q[..., 1]
        x = base[0] + l1 * np.cos(q1) + l2 * np.cos(q12)
        y = base[1] + l1 * np.sin(q1) + l2 * np.sin(q12)
        return np.stack([x, y], axis=-1)

    def command_target(self, command: np.ndarray) -> np.ndarray:
        """Commanded end-effector position [m] of commands ``(..., 2)`` in the servo's space."""
        return self.forward_kinematics(command) if self.joint_space else np.asarray(command)

    def action_for(self, ee_pos: np.ndarray) -> np.ndarray:
        """The (unclipped) action whose command puts the end effector at ``ee_pos`` [m].

        In task space this inverts the affine map onto the workspace; in joint space it goes
        through :meth:`inverse_kinematics`. Values outside [-1, 1] mean "not commandable".
        """
        target = np.asarray(ee_pos, dtype=np.float64)
        if self.joint_space:
            target = self.inverse_kinematics(target)
        return self._normalise(target).astype(np.float32)

    def set_goal(self, goal: np.ndarray) -> None:
        """Move the goal (and its marker) to ``goal = (x, y)`` [m].

        Raises:
            ValueError: If ``goal`` is not a finite (x, y) inside the goal region (the
                observation's goal bounds, which would clip it).
        """
        goal = self._checked_goal(goal, "goal")
        self._goal[:] = goal  # in place: the compiled loop (and a vector env) hold the array
        self.data.mocap_pos[self._goal_mocap, :2] = goal

    def _checked_goal(self, goal: Any, name: str) -> np.ndarray:
        """``goal`` as a float64 (x, y); ``ValueError`` naming ``name`` unless it is observable.

        The observation clips the goal into its bounds (``goal_region`` when the env was made):
        a goal outside would be seen by the policy at another place than reward and info use.
        """
        xy = np.asarray(goal, dtype=np.float64)
        if xy.shape != (2,) or not np.all(np.isfinite(xy)):
            raise ValueError(f"{name} must be a finite (x, y), got {goal!r}")
        goal = OBS_SLICES["goal"]
        low, high = self.observation_space.low[goal], self.observation_space.high[goal]
        if np.any(xy < low) or np.any(xy > high):
            raise ValueError(
                f"{name} {xy.tolist()} is outside the goal region x in [{low[0]}, {high[0]}], "
                f"y in [{low[1]}, {high[1]}] m (the observation's goal bounds)"
            )
        return xy

    def observation(self) -> np.ndarray:
        """The observation of the current state (what ``step`` and ``reset`` return)."""
        return self._get_obs()

    @property
    def goal(self) -> np.ndarray:
        """Current goal position [m]."""
        return self._goal.copy()

    @property
    def command(self) -> np.ndarray:
        """Current held command in the servo's space (m or rad)."""
        return self.shield.command

    # ------------------------------------------------------------------------------- API
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode: arm near ``home`` at rest, servo holding still, new goal.

        Raises:
            TypeError: If ``options`` is not a dict.
            ValueError: For an option key other than ``"goal"``, ``"qpos"``, ``"ee_pos"``,
                both ``"qpos"`` and ``"ee_pos"``, a goal outside the goal region, or a bad
                value; nothing is changed then.
        """
        self.check_timestep()  # before anything changes
        q, goal = self._reset_options(options)  # so are the options
        super().reset(seed=seed)
        m, d = self.model, self.data
        mujoco.mj_resetDataKeyframe(m, d, self._home_key)
        if q is None:
            noise = self.np_random.uniform(-self.reset_noise_scale, self.reset_noise_scale, 2)
            q = d.qpos[self._qadr] + noise
        d.qpos[self._qadr] = np.clip(q, *self._jnt_range)
        d.qvel[:] = 0.0
        if goal is None:
            goal = self.np_random.uniform(*self.goal_region)
        self.set_goal(goal)
        self.power = 1.0
        self.sensor_noise = 0.0
        self.place_obstacle(None)  # also runs mj_forward
        p0 = self.shield.restart()  # holding still: the command is p(0)
        self._action[:] = self._to_action(p0)  # in place, like the goal
        if self.render_mode == "human":
            self.render()
        return self._get_obs(), self._info_reset()

    def _reset_options(
        self, options: dict[str, Any] | None
    ) -> tuple[np.ndarray | None, np.ndarray | None]:
        """The joint angles and goal that ``options`` fixes (``None``: drawn), checked."""
        if options is None:
            return None, None
        if not isinstance(options, Mapping):
            raise TypeError(f"options must be a dict or None, got {options!r}")
        unknown = [key for key in options if key not in RESET_OPTIONS]
        if unknown:
            raise ValueError(f"unknown reset options {unknown}; valid: {list(RESET_OPTIONS)}")
        if "qpos" in options and "ee_pos" in options:
            raise ValueError("give options['qpos'] or options['ee_pos'], not both")
        q = goal = None
        if "qpos" in options:
            q = np.asarray(options["qpos"], dtype=np.float64)
            if q.shape != (2,) or not np.all(np.isfinite(q)):
                raise ValueError(f"options['qpos'] must be two finite angles, got {q!r}")
        elif "ee_pos" in options:
            q = self.inverse_kinematics(options["ee_pos"])
        if "goal" in options:
            goal = self._checked_goal(options["goal"], "options['goal']")
        return q, goal

    def _info_reset(self) -> dict[str, Any]:
        return {
            "ee_pos": self.data.site_xpos[self._site_id, :2].copy(),
            "goal": self._goal.copy(),
            "command": self.shield.command,
            "distance": float(np.linalg.norm(self.data.site_xpos[self._site_id, :2] - self._goal)),
        }

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Hold the command given by ``action`` for ``n_substeps`` servo ticks.

        Gymnasium's ``reacher_v5`` shape: the shield runs the ticks (``do_simulation``); the
        observation and the reach task's terms come out of the same compiled call
        (:func:`~vbpsmc_gym.envs._kernels.observe`, :func:`~vbpsmc_gym.envs._kernels.reach_terms`)
        and the info from the shield's (:meth:`~vbpsmc_gym.shield.Shield.info_of`) plus the
        task's entries.
        """
        shield = self.shield
        if shield._needs_reset:
            raise RuntimeError("call reset() before step()")
        if shield._opt.timestep != shield._tick:  # inlined check_timestep(): every step
            shield.check_timestep()
        if type(action) is not np.ndarray or action.dtype.kind != "f":
            action = _as_action(action)  # the type check costs nothing on a float ndarray
        if action.shape != (2,):
            raise ValueError(f"action must have shape (2,), got {action.shape}")
        self._act_in[...] = action  # clipped, mapped and checked by the compiled step
        t0 = shield._data.time if shield.record_substeps else 0.0
        if shield._sensor_noise > 0.0:
            self._draw_noise()
        # The substep loop, one compiled call: at every physics tick the servo runs on the state
        # that mj_step1 has just computed (positions, velocities at time k), then mj_step2
        # applies its torques, resolves contacts and integrates to k + 1, then mj_step1.
        shield.run()
        stats = shield.stats.tolist()
        info = shield.info_of(stats, t0)
        dist, reward_dist, reward_rate, reward, success = _TASK_STATS(stats)
        info["ee_pos"] = self._obs_ee.copy()
        info["goal"] = self._goal.copy()
        info["distance"] = dist
        info["reward_dist"] = reward_dist
        info["reward_action_rate"] = reward_rate
        info["invalid_action"] = info["violations"]["invalid_action"] != 0
        info["is_success"] = success != 0.0
        if self.render_mode == "human":
            self.render()
        return self._obs.copy(), reward, info["sim_unstable"], False, info

    def _draw_noise(self) -> None:
        """This step's encoder noise, one draw per tick and joint from ``np_random``."""
        noise = self.shield.noise
        noise[:] = self.np_random.normal(0.0, self.shield.sensor_noise, noise.shape)

    # ---------------------------------------------------------------------------- render
    def render(self) -> np.ndarray | None:
        """An RGB frame from the ``top`` camera (``rgb_array``) or a viewer update (``human``)."""
        if self.render_mode is None:
            gym.logger.warn(
                "render() called without a render_mode; make the env with "
                'render_mode="rgb_array" or "human"'
            )
            return None
        if self.render_mode == "rgb_array":
            if self._renderer is None:
                try:
                    self._renderer = mujoco.Renderer(self.model, self.height, self.width)
                except mujoco.FatalError as err:
                    # MuJoCo picks its OpenGL backend once, when it is first imported: GLFW
                    # (which needs a display) unless MUJOCO_GL says otherwise.
                    raise RuntimeError(
                        f"MuJoCo could not create an OpenGL context ({err}). Without a display, "
                        "set MUJOCO_GL=egl (or osmesa) in the environment before mujoco is "
                        "first imported; vbpsmc_gym sets it only if it is imported first"
                    ) from err
            self._renderer.update_scene(self.data, camera="top")
            return self._renderer.render()
        if self._viewer is None:  # pragma: no cover - needs a display
            _check_display()  # again: DISPLAY may have gone since the env was made
            from mujoco import viewer

            self._viewer = viewer.launch_passive(self.model, self.data)
        self._viewer.sync()  # pragma: no cover
        return None

    def close(self) -> None:
        """Release the renderer and viewer."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        if self._viewer is not None:  # pragma: no cover
            self._viewer.close()
            self._viewer = None


__all__ = ["ArmConfig", "PythonLoopWarning", "VBPSMCArmEnv"]
