"""The servo as a layer: the 1 kHz position servo on the joints of any MuJoCo robot.

:class:`Shield` is the Physics side of the project (dm_control's split): given an ``MjModel``
and its ``MjData``, the names of the hinge or slide joints to servo, their motors and a site,
it holds a command and runs, at every physics tick, the measurement ``p(k)`` (the joint
positions, or the site's position in 2 or 3 coordinates), the servo law (PID, PSMC or
VB-PSMC: :mod:`vbpsmc_gym.servos`), the motors' controls (``τ = f`` or ``τ = Jᵀ f``; the
control ``τ / gear`` within each motor's control range), MuJoCo's step, and the safety
statistics (speed, force, joint limits, divergence) and the substep record. It knows nothing
of a goal, a reward or an observation: a task sits on top of it, as ``VBPSMCArm-v0``'s reach
task does (:class:`~vbpsmc_gym.envs.arm.VBPSMCArmEnv`).

The ticks of one step run in one compiled call (:mod:`vbpsmc_gym.envs._kernels`), whose
arrays are declared by name in :mod:`vbpsmc_gym.layouts`. A task that must run inside that
call (the arm's action map, observation and reward, computed once per step without leaving
compiled code) adds its arrays to the call with :meth:`Shield.attach_task`.

Example:
    >>> import mujoco, numpy as np
    >>> from vbpsmc_gym.shield import Shield
    >>> from vbpsmc_gym.assets import model_path
    >>> model = mujoco.MjModel.from_xml_path(str(model_path()))
    >>> data = mujoco.MjData(model)
    >>> shield = Shield(model, data, joints=("shoulder", "elbow"), actuators=("shoulder", "elbow"),
    ...                 site="end_effector", servo="vbpsmc", servo_params={"F": 20.0, "V": 0.5,
    ...                 "norm": "axis"}, n_substeps=20)
    >>> shield.reset()
    >>> info = shield.step(shield.command + np.array([0.3, 0.0]))  # 0.3 rad away
    >>> bool(info["force_ratio_max"] <= 1.0 + 1e-9), info["violations"]["force"]
    (True, 0)
"""

from __future__ import annotations

import math
import numbers
import operator
import warnings
from collections.abc import Callable, Mapping, Sequence
from typing import Any, ClassVar

import mujoco
import numpy as np

from vbpsmc_gym.envs import _kernels as kern
from vbpsmc_gym.envs import _mjcall
from vbpsmc_gym.layouts import (
    CFG,
    CTX,
    INDEX,
    LIMIT,
    PARAM,
    REF,
    STATS,
    VIOLATIONS,
    record_offsets,
)
from vbpsmc_gym.robot import (
    DIVERGENCE_WARNINGS,
    HINGE,
    SLIDE,
    check_servo_period,
    checked_power,
    checked_sensor_noise,
    contact_sensor_address,
    servoed_joints,
)
from vbpsmc_gym.servos import SERVOS, Servo, check_law

#: A task's part of the compiled step: the arrays (by :data:`~vbpsmc_gym.layouts.CTX` name)
#: and the values it adds to the context row, computed anew at every binding.
TaskColumns = Callable[[], tuple[dict[str, np.ndarray], dict[str, Any]]]


class PythonLoopWarning(RuntimeWarning):
    """A servo loop steps in Python (its ``python_loop_reason`` says why)."""


# MuJoCo's warnings for constraints and contacts left out of a step (its arena was full).
_ARENA_FULL = (int(mujoco.mjtWarning.mjWARN_CNSTRFULL), int(mujoco.mjtWarning.mjWARN_CONTACTFULL))
# The statistics that every step's info reads, in this order.
_INFO_STATS = operator.itemgetter(
    STATS.speed_max, STATS.force_max, STATS.force_ratio_max, STATS.contact_max, STATS.unstable,
    STATS.n_done, STATS.cost,
)  # fmt: skip
# info_of() spells out the violations in this order.
if tuple(VIOLATIONS) != ("speed", "force", "joint_limit", "contact", "invalid_action"):
    raise ImportError("Shield.info_of spells out the violations in another order")


class Shield:
    """A position servo between commands and a MuJoCo robot's motors, at every physics tick.

    Args:
        model: The robot's model; its timestep is the servo's sampling period ``T``.
        data: Its data (stepped in place).
        joints: Names of the servoed joints, each with one dof, of ``joint_types``.
        actuators: Names of the ``<motor>`` actuators driving them, one per joint in the
            same order (``torque = gear · control``, within the control range), or ``None``:
            each joint's one actuator (models whose motors have no names, such as
            Gymnasium's Reacher).
        site: Name of the site whose position the servo controls in ``space="task"``, and
            whose speed (from the servoed joints' velocities, ``J q̇``) counts against
            ``speed_limit``; every joint must move it.
        body: Instead of ``site``, a body whose origin is that point (one of the two).
        space: ``"joint"`` (the servo acts on the joint positions, ``f`` is the joint torque
            or force) or ``"task"`` (on the site's position, ``τ = Jᵀ f``).
        dims: Coordinates of the site that count: 2 (x-y, a planar robot) or 3.
        servo: A servo name (:data:`vbpsmc_gym.servos.SERVOS`) or a ``Servo`` instance (a
            fresh copy of its configuration is used).
        servo_params: Gains overriding the law's defaults (the paper's task-space gains);
            choose them for the robot. ``T`` defaults to the model's timestep.
        defaults: The gains a servo name starts from, by name (a task's choice for its
            robot, as :func:`checked_servo` takes it; here and in :meth:`set_servo`).
        n_substeps: Ticks per :meth:`step` (the command is held over them).
        speed_limit: Site speed limit [m/s] for counting speed violations (``inf``: none).
        speed_tolerance: Relative tolerance of that count.
        force_bound: Force bound for counting force violations, one number or one per
            coordinate (default: the servo's ``F``; PID has none, so give one to count them).
        record_substeps: Add ``info["substeps"]`` to every step.
        contact_sensor: Name of a MuJoCo contact sensor (``found``, then the net force)
            whose contacts are counted (``None``: none).
        python_loop: Step with MuJoCo's Python bindings instead of the compiled loop, where
            MuJoCo's errors (a full arena) must raise instead of ending the process.
        joint_types: The joint types the robot may servo (MuJoCo's ``mjtJoint``; default
            hinges and slides).
        arena_floor: The arena [bytes] MuJoCo sizes itself for the robot's model file: a model
            with a smaller one (set by its ``<size>``) is stepped in Python, with a
            :class:`PythonLoopWarning`, since MuJoCo's out-of-memory error would end the
            process inside the compiled loop (0: no check).
        model_file: The file the model was loaded from, named in that warning.

    Raises:
        ValueError: For an unknown name, a joint that is not a hinge or slide, a site or
            space that does not fit, invalid gains or counts.
        TypeError: For arguments of the wrong type.
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        data: mujoco.MjData,
        *,
        joints: Sequence[str],
        actuators: Sequence[str] | None,
        site: str | None = None,
        body: str | None = None,
        space: str = "joint",
        dims: int = 3,
        servo: str | Servo = "vbpsmc",
        servo_params: Mapping[str, Any] | None = None,
        defaults: Callable[[str], Mapping[str, Any]] | None = None,
        n_substeps: int = 1,
        speed_limit: float = math.inf,
        speed_tolerance: float = 0.01,
        force_bound: float | Sequence[float] | None = None,
        record_substeps: bool = False,
        contact_sensor: str | None = None,
        python_loop: bool = False,
        joint_types: Sequence[int] = (HINGE, SLIDE),
        arena_floor: int = 0,
        model_file: str | None = None,
        _stacklevel: int = 3,
    ) -> None:
        if not isinstance(model, mujoco.MjModel) or not isinstance(data, mujoco.MjData):
            raise TypeError("model and data must be a mujoco.MjModel and its mujoco.MjData")
        if space not in ("joint", "task"):
            raise ValueError(f"space must be 'joint' or 'task', got {space!r}")
        if dims not in (2, 3):
            raise ValueError(f"dims must be 2 or 3, got {dims!r}")
        if isinstance(n_substeps, bool) or not isinstance(n_substeps, numbers.Integral):
            raise TypeError(f"n_substeps must be an int, got {n_substeps!r}")
        if n_substeps < 1:
            raise ValueError(f"n_substeps must be >= 1, got {n_substeps}")
        for name, value in (("speed_limit", speed_limit), ("speed_tolerance", speed_tolerance)):
            if isinstance(value, bool) or not isinstance(value, numbers.Real) or not value >= 0:
                raise ValueError(f"{name} must be a number >= 0, got {value!r}")
        for name, value in (("record_substeps", record_substeps), ("python_loop", python_loop)):
            if not isinstance(value, bool | np.bool_):
                raise TypeError(f"{name} must be a bool, got {value!r}")
        self._model, self._data = model, data
        self.space, self.joint_space, self.dims = space, space == "joint", int(dims)
        self._n_substeps = int(n_substeps)
        self._tick = model.opt.timestep  # what the servo's T and n_substeps were made for
        robot = servoed_joints(model, joints, actuators, site, tuple(joint_types), body)
        self.site_id, self.index, self.limits = robot.site, robot.index, robot.limits
        #: Whether the point is a body's origin (``data.xpos``) rather than a site.
        self.body_point = robot.body_point
        nj = self.index.shape[1]
        self.n = nj if self.joint_space else self.dims  # the servo's coordinates
        #: The loop's float configuration (rows :data:`~vbpsmc_gym.layouts.CFG`); a task's
        #: rows (the action map, the reward's weights) are the task's to fill.
        self.cfg = np.zeros((len(CFG), max(self.n, nj)))
        self.cfg[CFG.speed_thr, 0] = float(speed_limit) * (1.0 + float(speed_tolerance))
        self.cfg[CFG.power, 0] = 1.0
        self.cfg[CFG.joint_low, :nj] = self.limits[LIMIT.low]
        self.cfg[CFG.joint_high, :nj] = self.limits[LIMIT.high]
        self.cfg[CFG.ctrl_low, :nj], self.cfg[CFG.ctrl_high, :nj] = robot.ctrl_low, robot.ctrl_high
        self.cfg[CFG.gear, :nj] = robot.gear
        self.sensor_adr = -1
        if contact_sensor is not None:
            self.sensor_adr = contact_sensor_address(model, contact_sensor)
        self._command = np.zeros(self.n)
        #: The proxy ``p_s`` (eq. 14e) after the last step.
        self.proxy = np.zeros(self.n)
        #: The last step's statistics (:data:`~vbpsmc_gym.layouts.STATS`).
        self.stats = np.zeros(len(STATS))
        #: The last step's violation counts (:data:`~vbpsmc_gym.layouts.VIOLATIONS`' order).
        self.counts = np.zeros(len(VIOLATIONS), dtype=np.int64)
        #: The encoder noise of the coming step, per tick and joint (drawn while
        #: ``sensor_noise > 0``).
        self.noise = np.zeros((self.n_substeps, nj))
        #: The last step's squared control of each servoed motor, summed over its ticks (the
        #: ``ctrl`` MuJoCo applied, within the control range; a task's control cost).
        self.ctrl_sq = np.zeros(nj)
        self._p, self._jac = np.zeros(self.n), np.zeros((self.dims, nj))
        self._rec_cols = np.array(record_offsets(self.n, nj, self.dims), dtype=np.int64)
        self._rec = np.zeros((self.n_substeps, int(self._rec_cols[-1])))
        self._no_rec = np.zeros((1, int(self._rec_cols[-1])))
        self._warn_ids = np.array(DIVERGENCE_WARNINGS, dtype=np.int64)
        self.record_substeps = bool(record_substeps)
        self._needs_reset = True
        self._sensor_noise = 0.0
        self._warnings0 = 0  # MuJoCo's divergence warnings at the last restart()
        self.rng = np.random.default_rng()
        self._force_bound_arg = force_bound
        self._task: TaskColumns | None = None
        self._python_asked = bool(python_loop)
        self.arena_floor = int(arena_floor)
        self.model_file = model_file
        #: Why this loop may not step in Python, if it may not (raised with the reason that
        #: would make it; a vector env's arms, stepped in one compiled call).
        self.compiled_only: str | None = None
        self._attach()
        self.python_loop_reason: str | None = None
        self.python_loop = False
        self._decide_loop(stacklevel=_stacklevel)
        self.defaults = defaults
        self.set_servo(servo, servo_params)

    # ------------------------------------------------------------------------------ servo
    def set_servo(
        self,
        servo: str | Servo,
        servo_params: Mapping[str, Any] | None = None,
        *,
        force_bound: float | Sequence[float] | None = None,
    ) -> None:
        """Use another servo law or gains (reset at the current state, holding the command).

        Args:
            servo: A servo name or a ``Servo`` instance (a fresh copy is used).
            servo_params: Gains overriding the law's defaults (``T``: the model's timestep; a
                name starts from the shield's ``defaults``).
            force_bound: The force bound to count violations against (default: the one the
                shield was made with, else the servo's ``F``).

        Raises:
            TypeError: If ``servo_params`` is not a mapping.
            ValueError: As :func:`checked_servo`, or for an invalid force bound. The shield is
                then unchanged.
        """
        new = checked_servo(servo, servo_params, n=self.n, timestep=self.model.opt.timestep,
                            defaults=self.defaults, joint_space=self.joint_space)  # fmt: skip
        arg = self._force_bound_arg if force_bound is None else force_bound
        bound = self._checked_bound(new, arg)
        self.servo, self.force_bound = new, bound
        self.cfg[CFG.force_bound, : self.n] = bound
        self._ctx[CTX.begun] = 0  # a step begun for the old servo (and not run) is dropped
        if not self._needs_reset:
            new.reset(self.measure(), self._command)

    def _checked_bound(self, servo: Servo, arg: Any) -> np.ndarray:
        """The force bound per coordinate: ``arg`` (one number or one each), else the ``F``."""
        if arg is None:
            bound = servo.params[PARAM.F].copy()
        else:
            what = "a number or a pair" if self.n == 2 else f"one number or {self.n} numbers"
            try:
                bound = np.asarray(arg, np.float64)
            except (TypeError, ValueError):
                raise TypeError(f"force_bound must be {what}, got {arg!r}") from None
            if bound.ndim > 1 or bound.size not in (1, self.n):
                raise ValueError(f"force_bound must be {what}, got {arg!r}")
            bound = np.broadcast_to(bound.reshape(-1), (self.n,)).copy()
        if np.any(~(bound > 0)):
            raise ValueError(f"force_bound must be positive, got {arg!r}")
        if servo.axis_norm is False and np.any(bound != bound[0]):
            raise ValueError("with norm='l2' the force bound must be a scalar")
        return bound

    # ------------------------------------------------------------------------------- loop
    def measure(self) -> np.ndarray:
        """``p`` in the servo's space at the current (forward-computed) state."""
        if self.joint_space:
            return self.data.qpos[self.index[INDEX.qpos]].copy()
        return self.point_positions()[self.site_id, : self.dims].copy()

    def point_positions(self) -> np.ndarray:
        """The array holding the point's position: ``data.site_xpos``, or ``data.xpos``."""
        return self.data.xpos if self.body_point else self.data.site_xpos

    def reset(self, seed: int | None = None) -> None:
        """Hold still at the robot's current state (``mj_forward`` first).

        The command and the proxy start at the measured position; ``seed`` reseeds
        :attr:`rng` (the encoder noise). MuJoCo's divergence warnings are cleared
        (``data.warning[...].number``): a divergence is seen as their rise, and MuJoCo's own
        reset after one leaves them at 1.
        """
        self.check_timestep()
        if seed is not None:
            self.rng = np.random.default_rng(seed)
        for w in DIVERGENCE_WARNINGS:
            self.data.warning[w].number = 0
        mujoco.mj_forward(self.model, self.data)
        self.restart()

    def restart(self) -> np.ndarray:
        """Hold still at the state ``data`` holds, already forward-computed; ``p(0)``.

        :meth:`reset` without ``mj_forward``, for a task that has just set the state up. A
        divergence is counted from MuJoCo's warnings as they are now.
        """
        p0 = self.measure()
        self._command[:] = p0
        self.servo.reset(p0)
        self._ctx[CTX.begun] = 0  # a step begun and never run (stopped half-way) is dropped
        self._bind_if_stale()
        self._warnings0 = self._warning_count()  # of the data just bound
        self._ctx[CTX.warnings0] = self._warnings0
        self._needs_reset = False
        return p0

    def step(self, command: Any) -> dict[str, Any]:
        """Hold ``command`` for ``n_substeps`` ticks (servo space: joints, or the site).

        Returns:
            The step's info: ``command``, ``proxy`` (eq. 14e), ``ee_speed_max`` [m/s] and
            ``force_max``/``force_ratio_max`` over the ticks, ``contact_force_max``,
            ``violations`` (counts of ticks: ``speed``, ``force``, ``joint_limit``,
            ``contact``), ``cost`` (1 if any), ``sim_unstable`` (MuJoCo diverged and reset
            its state: call :meth:`reset`), and ``substeps`` with ``record_substeps``.

        Raises:
            RuntimeError: Before :meth:`reset`, or after a diverged step.
            ValueError: For a command of another shape, or one that is not finite.
        """
        cmd = np.asarray(command)
        if cmd.dtype.kind not in "fiu":
            raise TypeError(f"command must hold real numbers, got dtype {cmd.dtype}")
        cmd = cmd.astype(np.float64)
        if cmd.shape != (self.n,):
            raise ValueError(f"command must have shape ({self.n},), got {cmd.shape}")
        values = cmd.tolist()
        if not all(map(math.isfinite, values)):  # a few numbers: cheaper than numpy's
            raise ValueError(f"command must be finite, got {cmd!r}")
        return self.hold(values)

    def hold(self, command: Sequence[float]) -> dict[str, Any]:
        """:meth:`step` on a command already checked: ``n`` finite numbers (a list is cheapest).

        For a task on top of the shield that checks its own input (``ServoShield``).

        Raises:
            RuntimeError: Before :meth:`reset`, or after a diverged step.
        """
        if self._needs_reset:
            raise RuntimeError("call reset() before step()")
        self.check_timestep()
        self._command[:] = command
        if self._sensor_noise > 0.0:
            self.noise[:] = self.rng.normal(0.0, self._sensor_noise, self.noise.shape)
        t0 = self.data.time
        # The divergence baseline is taken anew at every step: MuJoCo's reset after a divergence
        # zeroes its counters, and data may have been reset outside the shield. (A binding in
        # run() writes it too.)
        self._warnings0 = self._ctx[CTX.warnings0] = self._warning_count()
        self.run()
        info = self.info_of(self.stats.tolist(), t0)
        del info["violations"]["invalid_action"]  # the shield takes no actions
        return info

    def run(self) -> None:
        """Run one step's ticks on the held command, unchecked (:meth:`step` checks it).

        For a task on top of the shield (its step checks its own input): the compiled call,
        or the Python loop (:attr:`python_loop`), after binding anything replaced since.

        Raises:
            mujoco.FatalError: From MuJoCo, in the Python loop (the shield needs a reset).
            ValueError: Where a servo law's own kernel raised (the shield needs a reset).
        """
        self._bind_if_stale()
        if self.servo.generates_reference and not self._ctx[CTX.begun]:
            self.plan()  # (unless planned already, by a vector env or the caller)
        if not self.python_loop:
            try:
                kern.run_row(self._ctx)
            except ValueError:  # a servo law's kernel raised: the step stopped half-way
                self._stopped()
                raise
            return
        full = self._warning_count(_ARENA_FULL)
        try:
            kern.python_loop(self.model, self.data, self._ctx, self.n_substeps)
        except (mujoco.FatalError, ValueError):
            self._stopped()  # the step stopped half-way: MjData is inconsistent
            raise
        if self._warning_count(_ARENA_FULL) != full:  # one text: Python's filter shows it once
            warnings.warn(
                "MuJoCo ran out of arena memory for constraints and left some out: contacts "
                "may have been missed (how often: data.warning[mujoco.mjtWarning."
                "mjWARN_CNSTRFULL].number, and mjWARN_CONTACTFULL); increase <size memory> in "
                "the model",
                RuntimeWarning,
                stacklevel=3,
            )

    def plan(self) -> None:
        """Begin the step, then plan its ticks' reference (a servo with a reference generator).

        The step's beginning (the task's action becomes the held command) runs compiled
        first, then the servo's generator plans the ticks on that command in Python
        (:meth:`~vbpsmc_gym.servos.Servo.plan`); the loop runs them without beginning again.
        :meth:`run` calls this; a vector env calls it for each arm before its compiled call.

        Raises:
            TypeError: For a servo without a reference generator (nothing is begun).
            ValueError: Where the generator found no reference (the shield needs a reset).
        """
        if not self.servo.generates_reference:
            raise TypeError(f"{type(self.servo).__name__} has no reference generator to plan")
        kern.begin_row(self._ctx)
        self._ctx[CTX.begun] = 1
        try:
            self.servo.plan(self._command, self._ref)
        except BaseException:  # also an interrupt: the next step must not skip its beginning
            self._stopped()
            raise

    def _stopped(self) -> None:
        """A step stopped half-way: the next must begin anew, after a reset."""
        self._ctx[CTX.begun] = 0
        self._needs_reset = True

    def info_of(self, stats: list[float], t0: float) -> dict[str, Any]:
        """The step's info from its statistics ``stats`` (``self.stats.tolist()``).

        ``t0``: the time at the step's start (for ``substeps["time"]``). After a divergence
        the shield needs a reset.
        """
        speed_max, force_max, ratio_max, contact_max, unstable, n_done, cost = _INFO_STATS(stats)
        n_speed, n_force, n_limit, n_contact, n_invalid = self.counts.tolist()  # ints
        info: dict[str, Any] = {
            "ee_speed_max": speed_max,
            "force_max": force_max,
            "force_ratio_max": ratio_max,
            "contact_force_max": contact_max,
            "command": self._command.copy(),
            "proxy": self.proxy.copy(),
            "cost": cost,
            "violations": {  # VIOLATIONS spelt out (its order is checked at import)
                "speed": n_speed,
                "force": n_force,
                "joint_limit": n_limit,
                "contact": n_contact,
                "invalid_action": n_invalid,
            },
            "sim_unstable": unstable != 0.0,
        }
        if self.record_substeps:
            k = int(n_done)  # k < n_substeps if the simulation diverged
            substeps = {"time": t0 + self.model.opt.timestep * np.arange(k)}
            for key, cols in kern.record_fields(self.n, self.index.shape[1], self.dims).items():
                substeps[key] = self._rec[:k, cols].copy()
            info["substeps"] = substeps
        if unstable:
            self._needs_reset = True
        return info

    def check_timestep(self) -> None:
        """Raise ``ValueError`` where the model's timestep is not the one the loop was made for.

        The servo's sampling period ``T`` (it runs once per physics tick) and the ticks per
        step follow from ``model.opt.timestep`` when the shield is made: a timestep changed
        afterwards stops the loop instead of running it with the wrong ``T``; putting it
        back lets it go on.
        """
        timestep = self.model.opt.timestep
        if timestep != self._tick:
            raise ValueError(
                f"model.opt.timestep is {timestep}, but the servo loop was made for {self._tick} "
                f"(the servo's T, {self.n_substeps} ticks per step of "
                f"{self.n_substeps * self._tick:g} s); make a new env or Shield for another "
                "timestep"
            )
        check_servo_period(self.servo, timestep)

    def _warning_count(self, ids: Sequence[int] = DIVERGENCE_WARNINGS) -> int:
        """How often MuJoCo has raised the warnings ``ids`` (default: the divergence ones)."""
        data = self._data  # the current data's, bound or not yet
        if self._warned[0] is not data:  # (making the view costs more than reading it)
            self._warned = (data, data.warning.number)
        number = self._warned[1].tolist()
        return sum(number[w] for w in ids)

    # ------------------------------------------------------------------ the fault hooks
    # The abnormal events' hooks (vbpsmc_gym.faults), where the compiled step reads them.
    @property
    def power(self) -> float:
        """Fraction of the servo's torque that the motors deliver (1 normally, 0 power cut)."""
        return float(self.cfg[CFG.power, 0])

    @power.setter
    def power(self, value: float) -> None:
        self.cfg[CFG.power, 0] = checked_power(value)

    @property
    def sensor_noise(self) -> float:
        """Standard deviation of the encoder noise on the measured joints [rad or m] (0: none)."""
        return self._sensor_noise

    @sensor_noise.setter
    def sensor_noise(self, value: float) -> None:
        self._sensor_noise = value = checked_sensor_noise(value)
        self._ctx[CTX.noisy] = value > 0.0

    # -------------------------------------------------------------------------- the robot
    @property
    def model(self) -> mujoco.MjModel:
        """The robot's model.

        Another one (a copy, or the same robot with other options) may be given: it must
        have the same joints, actuators and sites, as the ids were looked up once. The loop
        is bound to it, and decides anew whether it steps in Python, at the next step.
        """
        return self._model

    @model.setter
    def model(self, model: mujoco.MjModel) -> None:
        if not isinstance(model, mujoco.MjModel):
            raise TypeError(f"model must be a mujoco.MjModel, got {model!r}")
        self._model = model
        self._opt = model.opt

    @property
    def data(self) -> mujoco.MjData:
        """The robot's data, stepped in place.

        Another one (a copy: a saved state restored) may be given; the loop follows it at the
        next step. Stepped or reset outside the shield, the data needs ``mj_forward`` before
        the next step (which measures the state it finds); :meth:`reset` does that.
        """
        return self._data

    @data.setter
    def data(self, data: mujoco.MjData) -> None:
        if not isinstance(data, mujoco.MjData):
            raise TypeError(f"data must be a mujoco.MjData, got {data!r}")
        self._data = data

    @property
    def n_substeps(self) -> int:
        """Ticks per :meth:`step` (fixed)."""
        return self._n_substeps

    @property
    def command(self) -> np.ndarray:
        """The held command in the servo's space (a copy; :meth:`step` sets it)."""
        return self._command.copy()

    def _decide_loop(self, stacklevel: int) -> None:
        """Compiled loop or Python loop, for the current model (made, or re-bound to another).

        The Python loop where asked for, where MuJoCo's C library was not found, or where
        the model's arena is smaller than :attr:`arena_floor`.
        """
        model = self.model
        if _mjcall.STEP1 == 0 or _mjcall.STEP2 == 0:  # pragma: no cover - another wheel layout
            reason: str | None = "MuJoCo's C library was not found"
        elif model.narena < self.arena_floor:
            reason = (
                f"the model's <size> gives MuJoCo an arena of {model.narena} bytes, less than "
                f"the {self.arena_floor} it sizes itself for {self.model_file or 'the model'}"
            )
        elif self._python_asked:
            reason = "python_loop=True"
        else:
            reason = None
        if reason is not None and self.compiled_only is not None:
            raise ValueError(f"{reason}: {self.compiled_only}")
        self._decided_for = model
        if reason is not None and reason != self.python_loop_reason and not self._python_asked:
            warnings.warn(
                f"{reason}: the servo steps its 1 kHz loop in Python, about 2.7x slower, "
                "where MuJoCo's errors (such as running out of arena memory) raise "
                "mujoco.FatalError instead of ending the process, and constraints MuJoCo leaves "
                "out for want of memory are reported. For the compiled loop, leave <size memory> "
                "unset or at least as large",
                PythonLoopWarning,
                stacklevel=stacklevel,
            )
        self.python_loop_reason = reason
        self.python_loop = reason is not None

    def require_compiled(self, why: str) -> None:
        """Refuse the Python loop from now on: ``ValueError`` with ``why`` where it would run.

        For a loop stepped by someone else's compiled call (a vector env's arm). Raises at
        once where the current model needs the Python loop, else at the binding to a model
        that does.
        """
        self.compiled_only = why
        self._decide_loop(stacklevel=3)

    # ----------------------------------------------------------------------------- binding
    def attach_task(self, columns: TaskColumns | None) -> None:
        """Run a task's part of the step inside the compiled call (``None``: no task).

        ``columns()`` gives the task's arrays and values of the context row (the action map's
        input ``act_in`` and output ``action``, ``goal``, ``obs``, its bounds ...; ``has_task``
        on); it is called at every binding (the next one at the next step), after the
        shield's own columns, so that views into a replaced ``data`` are taken anew.
        """
        self._task = columns
        self._bound = (None,) * 6  # bound at the next step

    # The arrays that use_buffers() may replace, by its keyword, and the attribute.
    _BUFFERS: ClassVar[dict[str, str]] = {
        "context": "_ctx", "stats": "stats", "counts": "counts", "command": "_command",
        "proxy": "proxy", "noise": "noise",
    }  # fmt: skip

    def use_buffers(self, **buffers: np.ndarray) -> None:
        """Keep the loop's arrays in ``buffers`` instead of the shield's own (rows of a batch).

        For a vector env owning batched arrays of which each loop's are views: ``context``
        (the compiled step's row), ``stats``, ``counts``, ``command``, ``proxy`` and
        ``noise``. Each takes the current values and must have the shape and dtype of the
        array it replaces and be C-contiguous; the loop is bound to them at once. The caller
        keeps them alive.

        Raises:
            ValueError: For an unknown name, or an array of another shape, dtype or layout.
        """
        check_buffers([(self, self._BUFFERS)], buffers)
        self._bind()

    # What points into MjData's memory or holds addresses: derived anew, never pickled.
    _DERIVED = ("_ctx", "_held", "_bound", "_decided_for", "_opt", "_task", "_ref", "_warned",
                "_minv", "_solve")  # fmt: skip

    def _attach(self) -> None:
        """A fresh context row and views (at creation and unpickling); bound at first use."""
        self._ctx = np.zeros(len(CTX), dtype=np.int64)
        self._held: dict[Any, Any] = {}
        self._bound: tuple[Any, ...] = (None,) * 6
        self._decided_for = self._model  # the model whose arena chose the loop
        self._opt = self._model.opt  # for the tasks' check of the timestep at every step
        self._task = None
        # A reference generator's ticks of the coming step (otg_pid), planned before them.
        self._ref = np.zeros((self.n_substeps, len(REF), self.n))
        # A law reading the inverse inertia (vbpsmc_strict): it, and mj_solveM's scratch.
        self._minv = np.zeros((self.n, self.n))
        self._solve = np.zeros((2 * self.dims, self._model.nv))
        self._warned: tuple[Any, Any] = (None, None)  # a data and its warnings' counts

    def __getstate__(self) -> dict[str, Any]:
        """Pickling and ``copy.deepcopy``: everything but the addresses (a task re-attaches)."""
        return {k: v for k, v in self.__dict__.items() if k not in self._DERIVED}

    def __copy__(self) -> Any:
        """Refused: a shallow copy would step the same arrays and MjData as the original."""
        raise TypeError("a Shield cannot be copied shallowly; use copy.deepcopy")

    def __setstate__(self, state: dict[str, Any]) -> None:
        """A pickled or copied shield, bound to its own arrays and MjData at its first step."""
        # Pickled before sites had an alternative (body=) and the arena warning named the file,
        # and before the loop summed the squared controls.
        nj = state["index"].shape[1]
        self.__dict__.update({"body_point": False, "model_file": None, "ctrl_sq": np.zeros(nj),
                              "defaults": None, **state})  # fmt: skip
        self._attach()

    def _bind_if_stale(self) -> None:
        """Re-bind if the servo or its arrays, the record switch, the model or data changed."""
        servo = self.servo
        state, out, params, record, data, model = self._bound
        if (
            servo.state is not state
            or servo.out is not out
            or servo.params is not params
            or self.record_substeps is not record
            or self._data is not data
            or self._model is not model
        ):
            self._bind()

    def _bind(self) -> None:
        """Write the loop's context row (see :data:`vbpsmc_gym.layouts.CTX`).

        Every array whose address goes into the row is held by the shield, its servo or its
        task, and every step re-binds first whenever one was replaced, so the row never points
        at freed memory.
        """
        model, data, servo = self._model, self._data, self.servo
        if model is not self._decided_for:
            self._decide_loop(stacklevel=6)  # before the row changes: a refusal keeps it
        if data is not self._bound[4] or model is not self._bound[5]:
            if _sizes_of(data) != _sizes_of(model):  # MuJoCo would step past its arrays
                raise ValueError("data is not the model's (mujoco.MjData(model))")
        self.check_timestep()
        check_law(servo)  # also one assigned to .servo directly
        if servo.needs_inertia:  # (checked_servo says so for a new servo; here: any servo)
            if self.joint_space:
                raise ValueError(f"{type(servo).__name__} servos a point in task space, not "
                                 "joints: use space='task'")  # fmt: skip
            if not _mjcall.SOLVEM:  # pragma: no cover - only where the wheel's layout differs
                raise RuntimeError(f"{type(servo).__name__} needs MuJoCo's mj_solveM, whose C "
                                   "library was not found")  # fmt: skip
        rec = self._rec if self.record_substeps else self._no_rec
        if self._solve.shape[1] != model.nv:  # another model's (its scratch for mj_solveM)
            self._solve = np.zeros((2 * self.dims, model.nv))
        arrays, values = kern.loop_columns(model, data, servo)
        if self.body_point:  # the loop reads "the site" from the bodies' positions
            arrays["xpos"], values["n_site"] = data.xpos, model.nbody
        arrays.update({
            "cmd": self._command, "p": self._p, "index": self.index, "cfg": self.cfg,
            "stats": self.stats, "jac": self._jac, "rec": rec, "rec_cols": self._rec_cols,
            "noise": self.noise, "warn_ids": self._warn_ids, "proxy": self.proxy,
            "counts": self.counts, "limits": self.limits, "ref": self._ref,
            "ctrl_sq": self.ctrl_sq, "minv": self._minv, "solve": self._solve,
        })  # fmt: skip
        values.update({
            "n_sub": self.n_substeps, "joint_space": self.joint_space,
            "record": self.record_substeps, "site": self.site_id,
            "sensor_adr": self.sensor_adr, "noisy": self._sensor_noise > 0.0,
            "warnings0": self._warnings0, "n": self.n, "nj": self.index.shape[1],
            "dims": self.dims, "cfg_width": self.cfg.shape[1], "n_rec": rec.shape[0],
            "n_col": rec.shape[1], "n_warn_ids": len(self._warn_ids),
            "inertia": servo.needs_inertia, "fn_solve": _mjcall.SOLVEM,
        })  # fmt: skip
        if self._task is None:
            arrays.update(_no_task(self.n))
            values.update({"has_task": False, "flags": 0, "contact_bit": 0, "contact_own": 0,
                           "cons": False, "constraint_bit": 0, "constraint_own": 0,
                           "n_obs": 1})  # fmt: skip
        else:
            task_arrays, task_values = self._task()
            arrays.update(task_arrays)
            values.update({"has_task": True, **task_values})
        self._held = kern.write_row(self._ctx, self._held, arrays, values)
        self._bound = (servo.state, servo.out, servo.params, self.record_substeps, data, model)


def of_shield(name: str, doc: str, settable: bool = False) -> property:
    """A task's property ``name`` that is its shield's (``self.shield``), set there too."""

    def get(task: Any) -> Any:
        return getattr(task.shield, name)

    def put(task: Any, value: Any) -> None:
        setattr(task.shield, name, value)

    return property(get, put if settable else None, doc=doc)


def checked_servo(
    servo: str | Servo,
    servo_params: Mapping[str, Any] | None,
    *,
    n: int,
    timestep: float,
    defaults: Callable[[str], Mapping[str, Any]] | None = None,
    joint_space: bool = False,
) -> Servo:
    """A new servo from a name or an instance, checked for a loop of ``n`` coordinates.

    Its arrays are allocated (it is reset at zero); the loop resets it at the robot's state.

    Args:
        servo: A servo name (:data:`~vbpsmc_gym.servos.SERVOS`) or a ``Servo`` instance (a
            fresh copy of its configuration).
        servo_params: Gains overriding the defaults, or the instance's.
        n: The loop's coordinates (gains for another number are refused).
        timestep: The model's timestep: the servo's ``T`` (by default, and checked).
        defaults: The gains a name starts from (a task's choice for its robot).
        joint_space: Whether the loop servos joints (a law of a point's speed is refused).

    Raises:
        TypeError: If ``servo_params`` is not a mapping.
        ValueError: For an unknown name or parameter (listing the valid ones), invalid gains,
            a ``T`` other than ``timestep``, gains for another number of coordinates, or a law
            that needs the task-space inertia (``vbpsmc_strict``) in joint space.
    """
    if servo_params is not None and not isinstance(servo_params, Mapping):
        raise TypeError(f"servo_params must be a dict or None, got {servo_params!r}")
    law = SERVOS.get(servo) if isinstance(servo, str) else type(servo)
    if joint_space and getattr(law, "needs_inertia", False):  # (before its gains are checked)
        raise ValueError(
            f"{law.__name__} bounds the speed of a point in task space, from the task-space "
            "inertia; in joint space per-joint bounds would couple through M⁻¹ (a QP per "
            "tick), which it does not solve: use space='task'"
        )
    params = dict(servo_params or {})
    if isinstance(servo, str):
        if servo not in SERVOS:
            raise ValueError(f"unknown servo {servo!r}; valid: {list(SERVOS)}")
        valid = SERVOS[servo].Config.param_names()
        unknown = sorted(set(params) - set(valid))
        if unknown:
            raise ValueError(
                f"unknown servo_params {unknown} for servo {servo!r}; valid: {list(valid)}"
            )
        start = {"T": timestep, **(defaults(servo) if defaults else {})}
        new = SERVOS[servo](**{**start, **params})
    elif isinstance(servo, Servo):
        new = servo.replace(**params)
    else:
        raise ValueError(f"servo must be one of {list(SERVOS)} or a Servo instance, got {servo!r}")
    check_law(new)
    check_servo_period(new, timestep)
    if new.config.n not in (None, n):
        raise ValueError(f"servo gains are for {new.config.n} coordinates; the loop has {n}")
    new.reset(np.zeros(n))  # allocate; a reset at the robot's state follows
    return new


def _sizes_of(obj: mujoco.MjModel | mujoco.MjData) -> tuple[int, ...]:
    """The sizes that a model and its data share (of the arrays the step touches)."""
    if isinstance(obj, mujoco.MjModel):
        return (obj.nq, obj.nv, obj.na, obj.nu, obj.nbody, obj.njnt, obj.ngeom, obj.nsite,
                obj.nmocap, obj.nsensordata)  # fmt: skip
    return (obj.qpos.size, obj.qvel.size, obj.act.size, obj.ctrl.size, len(obj.xpos),
            len(obj.xanchor), len(obj.geom_xpos), len(obj.site_xpos), len(obj.mocap_pos),
            obj.sensordata.size)  # fmt: skip


def _no_task(n: int) -> dict[str, np.ndarray]:
    """Placeholders for a task's arrays, where the loop runs without one (never read)."""
    return {"goal": np.zeros(2), "action": np.zeros(n), "act_in": np.zeros(n),
            "obs_low": np.zeros(1), "obs_high": np.zeros(1), "obs": np.zeros(1),
            "mocap": np.zeros(3), "home": np.zeros(3)}  # fmt: skip


def check_buffers(
    targets: Sequence[tuple[Any, Mapping[str, str]]], buffers: Mapping[str, np.ndarray]
) -> None:
    """Put each of ``buffers`` in the place of an owner's array, all checked first.

    ``targets`` pairs each owner with its keywords and the attributes they replace. Each
    buffer takes the current values and must have the shape and dtype of the array it
    replaces and be C-contiguous.

    Raises:
        ValueError: For an unknown key, or an array of another shape, dtype or layout; then
            nothing is replaced.
    """
    where = {key: (owner, attr) for owner, names in targets for key, attr in names.items()}
    unknown = sorted(set(buffers) - set(where))
    if unknown:
        raise ValueError(f"unknown buffers {unknown}; valid: {list(where)}")
    for name, array in buffers.items():
        own = getattr(*where[name])
        if not (
            isinstance(array, np.ndarray)
            and array.shape == own.shape
            and array.dtype == own.dtype
            and array.flags.c_contiguous
        ):
            raise ValueError(
                f"buffer {name!r} must be a C-contiguous {own.dtype} array of shape "
                f"{own.shape}, got {array!r}"
            )
    for name, array in buffers.items():
        owner, attr = where[name]
        array[...] = getattr(owner, attr)
        setattr(owner, attr, array)


__all__ = [
    "DIVERGENCE_WARNINGS",
    "PythonLoopWarning",
    "Shield",
    "TaskColumns",
    "checked_servo",
    "of_shield",
]
