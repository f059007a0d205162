"""The servo as a layer: the 1 kHz position servo on the joints of any MuJoCo robot.

:class:`Shield` is the Physics side of the project (dm_control's split): given an ``MjModel``
and its ``MjData``, the names of the hinge or slide joints to servo, their motors and
(optionally) a site, it holds a command and runs, at every physics tick, the measurement
``p(k)`` (the joint positions, or the site's position in 2 or 3 coordinates), the servo law
(PID, PSMC or VB-PSMC: :mod:`vbpsmc_gym.servos`), the motors' controls (``τ = f`` or
``τ = Jᵀ f``; the control ``τ / gear`` within each motor's control range), MuJoCo's step,
and the safety statistics (speed, force, joint limits, divergence) and the substep record.
It knows nothing of a goal, a reward or an observation: a task sits on top of it.

The ticks of one :meth:`Shield.step` run in one compiled call, the same kernels as
``VBPSMCArm-v0``'s (:mod:`vbpsmc_gym.envs._kernels`), whose arrays are declared by name in
:mod:`vbpsmc_gym.layouts`; :func:`~vbpsmc_gym.envs._kernels.write_row` binds them, for both.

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
from collections.abc import Mapping, Sequence
from typing import Any

import mujoco
import numpy as np

from vbpsmc_gym.envs import _kernels as kern
from vbpsmc_gym.envs import _mjcall
from vbpsmc_gym.layouts import CFG, CTX, INDEX, LIMIT, PARAM, STATS, VIOLATIONS, record_offsets
from vbpsmc_gym.robot import (
    DIVERGENCE_WARNINGS,
    FaultHooks,
    check_servo_period,
    contact_sensor_address,
    servoed_joints,
)
from vbpsmc_gym.servos import SERVOS, Servo, check_law


class Shield(FaultHooks):
    """A position servo between commands and a MuJoCo robot's motors, at every physics tick.

    Args:
        model: The robot's model; its timestep is the servo's sampling period ``T``.
        data: Its data (stepped in place).
        joints: Names of the servoed joints, hinge or slide, each with one dof.
        actuators: Names of the ``<motor>`` actuators driving them, one per joint in the
            same order (``torque = gear · control``, within the control range).
        site: Name of the site whose position the servo controls in ``space="task"``, and
            whose speed (from the servoed joints' velocities, ``J q̇``) counts against
            ``speed_limit``; required, and every joint must move it.
        space: ``"joint"`` (the servo acts on the joint positions, ``f`` is the joint torque
            or force) or ``"task"`` (on the site's position, ``τ = Jᵀ f``).
        dims: Coordinates of the site that count: 2 (x-y, a planar robot) or 3.
        servo: A servo name (:data:`vbpsmc_gym.servos.SERVOS`) or a ``Servo`` instance (a
            fresh copy of its configuration is used).
        servo_params: Gains overriding the law's defaults (the paper's task-space gains);
            choose them for the robot. ``T`` defaults to the model's timestep.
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
        actuators: Sequence[str],
        site: str,
        space: str = "joint",
        dims: int = 3,
        servo: str | Servo = "vbpsmc",
        servo_params: Mapping[str, Any] | None = None,
        n_substeps: int = 1,
        speed_limit: float = math.inf,
        speed_tolerance: float = 0.01,
        force_bound: float | Sequence[float] | None = None,
        record_substeps: bool = False,
        contact_sensor: str | None = None,
        python_loop: bool = False,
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
        self._model, self._data = model, data
        self.space, self.joint_space, self.dims = space, space == "joint", int(dims)
        self._n_substeps = int(n_substeps)
        robot = servoed_joints(model, joints, actuators, site)
        self.site_id, self.index, self.limits = robot.site, robot.index, robot.limits
        nj = self.index.shape[1]
        self.n = nj if self.joint_space else self.dims  # the servo's coordinates
        self._cfg = np.zeros((len(CFG), max(self.n, nj)))
        self._cfg[CFG.speed_thr, 0] = float(speed_limit) * (1.0 + float(speed_tolerance))
        self._cfg[CFG.power, 0] = 1.0
        self._cfg[CFG.joint_low, :nj] = self.limits[LIMIT.low]
        self._cfg[CFG.joint_high, :nj] = self.limits[LIMIT.high]
        self._cfg[CFG.ctrl_low, :nj], self._cfg[CFG.ctrl_high, :nj] = (
            robot.ctrl_low,
            robot.ctrl_high,
        )
        self._cfg[CFG.gear, :nj] = robot.gear
        self.sensor_adr = -1
        if contact_sensor is not None:
            self.sensor_adr = contact_sensor_address(model, contact_sensor)
        # The loop's own arrays, and the task's (unused here: has_task is off).
        self._command = np.zeros(self.n)
        self.proxy = np.zeros(self.n)
        self.stats = np.zeros(len(STATS))
        self.counts = np.zeros(len(VIOLATIONS), dtype=np.int64)
        self.noise = np.zeros((self.n_substeps, nj))
        self._p, self._jac = np.zeros(self.n), np.zeros((self.dims, nj))
        self._rec_cols = np.array(record_offsets(self.n, nj, self.dims), dtype=np.int64)
        self._rec = np.zeros((self.n_substeps, int(self._rec_cols[-1])))
        self._no_rec = np.zeros((1, int(self._rec_cols[-1])))
        self._warn_ids = np.array(DIVERGENCE_WARNINGS, dtype=np.int64)
        self._unused = {"goal": np.zeros(2), "action": np.zeros(self.n),
                        "act_in": np.zeros(self.n), "obs_low": np.zeros(1),
                        "obs_high": np.zeros(1), "obs": np.zeros(1), "mocap": np.zeros(3),
                        "home": np.zeros(3)}  # fmt: skip
        for name, value in (("record_substeps", record_substeps), ("python_loop", python_loop)):
            if not isinstance(value, bool | np.bool_):
                raise TypeError(f"{name} must be a bool, got {value!r}")
        self.record_substeps = bool(record_substeps)
        self.python_loop = bool(python_loop) or _mjcall.STEP1 == 0 or _mjcall.STEP2 == 0
        self._sensor_noise = 0.0
        self._needs_reset = True
        self._ctx = np.zeros(len(CTX), dtype=np.int64)
        self._held: dict[Any, Any] = {}
        self.rng = np.random.default_rng()
        self._force_bound_arg = force_bound
        self.set_servo(servo, servo_params)

    # ------------------------------------------------------------------------------ servo
    def set_servo(self, servo: str | Servo, servo_params: Mapping[str, Any] | None = None) -> None:
        """Use another servo law or gains (reset at the current state, holding the command).

        Raises:
            ValueError: For an unknown name or parameter, invalid gains, a ``T`` other than
                the model's timestep, or gains for another number of coordinates.
        """
        params = dict(servo_params or {})
        if isinstance(servo, str):
            if servo not in SERVOS:
                raise ValueError(f"unknown servo {servo!r}; valid: {list(SERVOS)}")
            new = SERVOS[servo](**{"T": self.model.opt.timestep, **params})
        elif isinstance(servo, Servo):
            new = servo.replace(**params)
        else:
            raise ValueError(f"servo must be one of {list(SERVOS)} or a Servo, got {servo!r}")
        check_law(new)
        check_servo_period(new, self.model.opt.timestep)
        if new.config.n not in (None, self.n):
            raise ValueError(
                f"servo gains are for {new.config.n} coordinates; the shield has {self.n}"
            )
        new.reset(np.zeros(self.n))  # allocate; reset() puts it at the robot's state
        if self._force_bound_arg is None:
            bound = new.params[PARAM.F].copy()
        else:
            bound = np.asarray(self._force_bound_arg, np.float64).reshape(-1)
            if bound.size not in (1, self.n):
                raise ValueError(
                    f"force_bound must be one number or {self.n}, got {self._force_bound_arg!r}"
                )
            bound = np.broadcast_to(bound, (self.n,)).copy()
        if np.any(~(bound > 0)):
            raise ValueError(f"force_bound must be positive, got {self._force_bound_arg!r}")
        self.servo, self.force_bound = new, bound
        self._cfg[CFG.force_bound, : self.n] = bound
        if not self._needs_reset:
            new.reset(self.measure(), self._command)
        self._bind()

    # ------------------------------------------------------------------------------- loop
    def measure(self) -> np.ndarray:
        """``p`` in the servo's space at the current (forward-computed) state."""
        if self.joint_space:
            return self.data.qpos[self.index[INDEX.qpos]].copy()
        return self.data.site_xpos[self.site_id, : self.dims].copy()

    def reset(self, seed: int | None = None) -> None:
        """Hold still at the robot's current state (``mj_forward`` first).

        The command and the proxy start at the measured position; ``seed`` reseeds
        :attr:`rng` (the encoder noise). MuJoCo's divergence warnings are cleared
        (``data.warning[...].number``): a divergence is seen as their rise, and MuJoCo's own
        reset after one leaves them at 1.
        """
        if seed is not None:
            self.rng = np.random.default_rng(seed)
        for w in DIVERGENCE_WARNINGS:
            self.data.warning[w].number = 0
        mujoco.mj_forward(self.model, self.data)
        p0 = self.measure()
        self._command[:] = p0
        self.servo.reset(p0)
        self._needs_reset = False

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
        if self._needs_reset:
            raise RuntimeError("call reset() before step()")
        cmd = np.asarray(command)
        if cmd.dtype.kind not in "fiu":
            raise TypeError(f"command must hold real numbers, got dtype {cmd.dtype}")
        cmd = cmd.astype(np.float64)
        if cmd.shape != (self.n,):
            raise ValueError(f"command must have shape ({self.n},), got {cmd.shape}")
        if not np.all(np.isfinite(cmd)):
            raise ValueError(f"command must be finite, got {cmd!r}")
        self._command[:] = cmd
        if self._sensor_noise > 0.0:
            self.noise[:] = self.rng.normal(0.0, self._sensor_noise, self.noise.shape)
        if self._bound != self._binding():
            self._bind()
        t0 = self.data.time
        # The divergence baseline is taken anew at every step: MuJoCo's reset after a divergence
        # zeroes its counters, and data may have been reset outside the shield.
        self._ctx[CTX.warnings0] = self._warning_count()
        if self.python_loop:
            try:
                kern.python_loop(self.model, self.data, self._ctx, self.n_substeps)
            except mujoco.FatalError:
                self._needs_reset = True  # the step stopped half-way
                raise
        else:
            kern.run_row(self._ctx)
        stats = STATS.__class__._make(self.stats.tolist())
        counts = dict(zip(VIOLATIONS, self.counts.tolist(), strict=True))
        del counts["invalid_action"]  # the shield takes no actions
        info: dict[str, Any] = {
            "command": self._command.copy(),
            "proxy": self.proxy.copy(),
            "ee_speed_max": stats.speed_max,
            "force_max": stats.force_max,
            "force_ratio_max": stats.force_ratio_max,
            "contact_force_max": stats.contact_max,
            "violations": counts,
            "cost": stats.cost,
            "sim_unstable": bool(stats.unstable),
        }
        if self.record_substeps:
            k = int(stats.n_done)
            info["substeps"] = {"time": t0 + self.model.opt.timestep * np.arange(k)}
            for key, cols in kern.record_fields(self.n, self.index.shape[1], self.dims).items():
                info["substeps"][key] = self._rec[:k, cols].copy()
        if stats.unstable:
            self._needs_reset = True
        return info

    def _warning_count(self) -> int:
        number = self.data.warning.number
        return sum(int(number[w]) for w in DIVERGENCE_WARNINGS)

    @property
    def model(self) -> mujoco.MjModel:
        """The robot's model (fixed: a shield for another model is a new ``Shield``)."""
        return self._model

    @property
    def data(self) -> mujoco.MjData:
        """The robot's data, stepped in place (fixed, as the model).

        Stepped or reset outside the shield, the data needs ``mj_forward`` before the next
        :meth:`step` (which measures the state it finds); :meth:`reset` does that.
        """
        return self._data

    @property
    def n_substeps(self) -> int:
        """Ticks per :meth:`step` (fixed)."""
        return self._n_substeps

    @property
    def command(self) -> np.ndarray:
        """The held command in the servo's space (a copy; :meth:`step` sets it)."""
        return self._command.copy()

    def __getstate__(self) -> dict[str, Any]:
        """Refused: the shield's compiled loop holds addresses into its own MjData."""
        raise TypeError(
            "a Shield cannot be pickled or copied (its loop holds the addresses of its "
            "arrays and of MjData); make a new Shield on a copy of the data"
        )

    def _binding(self) -> tuple[Any, ...]:
        servo = self.servo
        return (id(servo.state), id(servo.out), id(servo.params), self.record_substeps)

    def _bind(self) -> None:
        """Write the loop's context row (see :data:`vbpsmc_gym.layouts.CTX`)."""
        rec = self._rec if self.record_substeps else self._no_rec
        arrays, values = kern.loop_columns(self.model, self.data, self.servo)
        arrays.update({
            "cmd": self._command, "p": self._p, "index": self.index, "cfg": self._cfg,
            "stats": self.stats, "jac": self._jac, "rec": rec, "rec_cols": self._rec_cols,
            "noise": self.noise, "warn_ids": self._warn_ids, "proxy": self.proxy,
            "counts": self.counts, "limits": self.limits, **self._unused,
        })  # fmt: skip
        values.update({
            "n_sub": self.n_substeps, "joint_space": self.joint_space,
            "record": self.record_substeps, "site": self.site_id, "has_task": False,
            "sensor_adr": self.sensor_adr, "flags": 0, "contact_bit": 0, "contact_own": 0,
            "cons": False, "constraint_bit": 0, "constraint_own": 0,
            "noisy": self._sensor_noise > 0.0, "warnings0": self._warning_count(),
            "n": self.n, "nj": self.index.shape[1], "dims": self.dims,
            "cfg_width": self._cfg.shape[1], "n_rec": rec.shape[0], "n_col": rec.shape[1],
            "n_warn_ids": len(self._warn_ids), "n_obs": 1,
        })  # fmt: skip
        self._held = kern.write_row(self._ctx, self._held, arrays, values)
        self._bound = self._binding()


__all__ = ["DIVERGENCE_WARNINGS", "Shield"]
