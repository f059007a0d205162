"""The servo as a wrapper: any Gymnasium MuJoCo env's motors behind a 1 kHz position servo.

:class:`ServoShield` wraps a Gymnasium ``MujocoEnv`` whose actuators are motors on hinge or
slide joints (Reacher-v5, Pusher-v5). The policy's action becomes a position command for those
joints; a :class:`~vbpsmc_gym.shield.Shield` runs the servo (VB-PSMC by default) at every
1 ms tick in its compiled loop; the peer's own observation and reward follow, as its ``step``
computes them (``_get_obs``, ``_get_rew``).

What changes in the peer's dynamics: its physics is re-timed to the servo's tick, 1 ms, and
its ``frame_skip`` scaled so that ``dt`` stays the same (Reacher: 10 ms × 2 becomes
1 ms × 20). The loop steps MuJoCo with ``mj_step1``/``mj_step2``, which integrate with
semi-implicit Euler whatever the model's integrator (MuJoCo's RK4 needs the whole step): the
model's integrator is set to Euler, so that every step of the wrapped env, the loop's and
MuJoCo's own, integrates alike (Reacher's RK4 at 10 ms becomes Euler at 1 ms; Pusher is
Euler already).

Default gains (``servo_params=None``), from the model at the peer's initial pose: each servoed
joint's inertia ``I`` is its diagonal entry of the joint-space mass matrix (armature
included); with a bandwidth ``ω`` = 50 rad/s and a damping ratio ``ζ`` = 2, ``K = I ω²``,
``B = 2 ζ I ω``, ``L = K ω / 20``; ``F`` is the motor's torque limit (the smaller end of its
control range times its gear); ``V`` the joint speed ``joint_speed`` (2 rad/s); ``H`` and ``T``
the paper's 0.2 s and the 1 ms tick; bounds per joint (``norm="axis"``); ``otg_pid``'s ``A``
and ``J`` follow ``V`` (:func:`~vbpsmc_gym.servos.otg_limits`). Each servo takes the gains it
has. The paper's gains
(80,000 N/m ... on a 1-2 kg arm) are the template: the same ratios ``B/K``, ``L/K`` scaled to
each joint's inertia (the paper's ``K``, ``B``, ``L`` as they stand make Pusher's joints chatter
in a torque-saturated limit cycle, standing still).

Task space (``space="task"``, a planar arm of two hinges: Reacher's fingertip in x-y): the
same rule on the task-space inertia ``Λ = (J M⁻¹ Jᵀ)⁻¹``, whose smallest eigenvalue over the
reach (Reacher: 21 kg; the heaviest direction, towards the stretched arm, exceeds 800 kg) is
the design mass; ``F`` the largest force whose ``Jᵀ f`` every motor delivers anywhere in the
reach; ``V`` the point's speed limit; ``norm="l2"`` (:func:`task_gains`). The action is
mapped onto a box clear of the base (:meth:`Annulus.box`; Reacher: ``x ∈ [0.039, 0.144]``,
``|y| ≤ 0.123`` m), so that no straight path of the proxy crosses the singular poses. Its
targets outside that box cannot be reached: for the reach task, use joint space.
"""

from __future__ import annotations

import inspect
import math
import numbers
from collections.abc import Mapping
from typing import Any, NamedTuple, SupportsFloat

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium import spaces

from vbpsmc_gym.layouts import CFG, STATS
from vbpsmc_gym.robot import DIVERGENCE_WARNINGS
from vbpsmc_gym.servos import PAPER_GAINS, SERVOS, Servo
from vbpsmc_gym.shield import Shield, of_shield

#: The servo's tick [s]: the physics timestep of a wrapped env.
TICK = 0.001
#: The default gains' bandwidth [rad/s] and damping ratio, and the joint speed bound [rad/s].
BANDWIDTH, DAMPING, JOINT_SPEED = 50.0, 2.0, 2.0
#: The part of each joint's range left out at either end of the action map.
MARGIN = 0.05
#: The part of the point's reach left out at either end of the task-space annulus.
TASK_MARGIN = 0.1
#: Speeds up to this fraction above the limit are not counted (as in ``VBPSMCArm-v0``).
SPEED_TOLERANCE = 0.01
# The action map of a joint without limits (Reacher's shoulder): one turn.
_UNLIMITED = (-math.pi, math.pi)


def default_gains(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    dofs: np.ndarray,
    actuators: np.ndarray,
    joint_speed: float = JOINT_SPEED,
) -> dict[str, Any]:
    """Per-joint gains from the model at ``data``'s state (see the module docstring).

    Args:
        model: The peer's model.
        data: Its data at the initial pose (forward-computed).
        dofs: The servoed joints' dof addresses.
        actuators: Their motors' ids.
        joint_speed: The joints' speed bound ``V`` [rad/s or m/s].

    Raises:
        ValueError: Unless ``joint_speed`` is a positive number.
    """
    joint_speed = _positive("joint_speed", joint_speed)
    full = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, full)
    inertia = full[dofs, dofs]
    w, zeta = BANDWIDTH, DAMPING
    K = inertia * w * w
    low, high = model.actuator_ctrlrange[actuators].T
    limited = model.actuator_ctrllimited[actuators].astype(bool)
    torque = np.where(limited, np.minimum(-low, high), np.inf) * np.abs(
        model.actuator_gear[actuators, 0]
    )
    V, H = np.full(len(dofs), float(joint_speed)), np.full(len(dofs), PAPER_GAINS["H"])
    gains = {"K": K, "B": 2 * zeta * inertia * w, "L": K * w / 20.0, "F": torque, "V": V, "H": H}
    out: dict[str, Any] = {k: tuple(float(x) for x in v) for k, v in gains.items()}
    out.update(T=TICK, norm="axis")
    return out


class Annulus(NamedTuple):
    """The task-space reach of a planar arm: radii about its base joint's axis (x-y) [m]."""

    centre: tuple[float, float]  # the base joint's axis, in the x-y plane
    r_low: float
    r_high: float
    bearing: float  # the point's bearing at the initial pose [rad]

    def box(self) -> tuple[np.ndarray, np.ndarray]:
        """The task-space command box: the largest rectangle in the annulus past ``r_low``.

        In the frame turned by :attr:`bearing`: ``x ∈ [r_low, r_high cos φ]``, ``|y| ≤
        r_high sin φ``, ``φ`` maximising the area. Convex and clear of the base, so that the
        proxy's straight path between two commands stays in it, away from the singular poses
        (a path across the base would fold the arm onto its elbow's limit).
        """
        phi = np.linspace(0.0, math.pi / 2, 9001)
        area = (self.r_high * np.cos(phi) - self.r_low) * np.sin(phi)
        best = float(phi[int(np.argmax(area))])
        x, y = self.r_high * math.cos(best), self.r_high * math.sin(best)
        return np.array([self.r_low, -y]), np.array([x, y])


#: Samples of the elbow's range, for the reach and the task-space gains.
_REACH_SAMPLES = 721


def planar_annulus(model: mujoco.MjModel, data: mujoco.MjData, robot: PeerRobot) -> Annulus:
    """The reach of a planar two-hinge arm (Reacher) less :data:`TASK_MARGIN`, at ``data``.

    The point's distance from the base joint's axis over the elbow's range, ``r_min`` to
    ``r_max``; the annulus is ``[r_min + m r_max, (1 - m) r_max]`` (``m`` the margin), which
    keeps the command clear of the singular poses: the arm stretched out and the arm folded
    onto its base.

    Raises:
        ValueError: Unless the arm is two hinges about the z axis (a point in the x-y plane),
            the first of them unlimited; for more joints (a redundant arm: no null-space rule
            is offered).
    """
    n = len(robot.ids)
    if n > 2:
        raise ValueError(
            f"task space is offered for two joints (a planar arm's point in x-y); {n} joints "
            f"({', '.join(robot.joints)}) are redundant for a point, and no null-space rule "
            "is offered: use space='joint'"
        )
    hinge = mujoco.mjtJoint.mjJNT_HINGE
    planar = all(
        model.jnt_type[j] == hinge and abs(abs(data.xaxis[j, 2]) - 1.0) < 1e-9 for j in robot.ids
    )
    if n != 2 or not planar:
        raise ValueError(
            "task space is offered for a planar arm of two hinges about the z axis "
            f"(Reacher's), got joints {robot.joints}"
        )
    base = robot.ids[0]
    if model.jnt_limited[base]:
        raise ValueError(f"task space needs a base joint that turns freely, {robot.joints[0]!r} "
                         "is limited")  # fmt: skip
    centre = data.xanchor[base, :2].copy()
    d = point_position(data, robot)[:2] - centre
    radii = [float(np.linalg.norm(point_position(scratch, robot)[:2] - centre))
             for scratch in _elbow_poses(model, data, robot)]  # fmt: skip
    r_min, r_max = min(radii), max(radii)
    low, high = r_min + TASK_MARGIN * r_max, (1.0 - TASK_MARGIN) * r_max
    if not low < high:
        raise ValueError(f"the point's reach [{r_min:.3g}, {r_max:.3g}] m leaves no annulus")
    return Annulus((float(centre[0]), float(centre[1])), low, high, math.atan2(d[1], d[0]))


def task_gains(
    model: mujoco.MjModel, robot: PeerRobot, reach: Annulus, speed: float
) -> dict[str, Any]:
    """Task-space gains for a planar arm over its annulus (``norm="l2"``).

    The design mass ``m`` is the smallest eigenvalue of the task-space inertia
    ``Λ = (J M⁻¹ Jᵀ)⁻¹`` over the annulus (the lightest direction anywhere: no direction is
    stiffer than the bandwidth), then ``K = m ω²``, ``B = 2 ζ m ω``, ``L = K ω / 20`` as in
    joint space; ``F`` the largest force whose torques ``Jᵀ f`` every motor can deliver
    anywhere in the annulus (``min_i τ_i / max ‖J_i‖``); ``V`` the speed limit.
    """
    data = mujoco.MjData(model)
    masses, lever = [], np.zeros(len(robot.ids))
    full = np.zeros((model.nv, model.nv))
    jac = np.zeros((3, model.nv))
    for scratch in _elbow_poses(model, data, robot, reach):
        mujoco.mj_fullM(model, scratch, full)
        _jacobian(model, scratch, robot, jac)
        J = jac[:2, robot.dofs]
        inv = J @ np.linalg.inv(full)[np.ix_(robot.dofs, robot.dofs)] @ J.T
        masses.append(1.0 / float(np.linalg.eigvalsh(inv)[-1]))
        lever = np.maximum(lever, np.linalg.norm(J, axis=0))
    lever[0] = max(lever[0], reach.r_high)  # the base's lever is the radius: at most r_high
    joint = default_gains(model, data, robot.dofs, robot.actuators)
    m, w, zeta = min(masses), BANDWIDTH, DAMPING
    K = m * w * w
    force = float(np.min(np.asarray(joint["F"]) / lever))
    return {"K": K, "B": 2 * zeta * m * w, "L": K * w / 20.0, "F": force, "V": float(speed),
            "H": PAPER_GAINS["H"], "T": TICK, "norm": "l2"}  # fmt: skip


def _elbow_poses(
    model: mujoco.MjModel, data: mujoco.MjData, robot: PeerRobot, reach: Annulus | None = None
) -> Any:
    """Scratch data at ``data``'s pose with the elbow over its range, forward-computed.

    With ``reach``: only the poses whose point lies in the annulus.
    """
    elbow = robot.ids[1]
    lo, hi = model.jnt_range[elbow] if model.jnt_limited[elbow] else _UNLIMITED
    scratch = mujoco.MjData(model)
    adr = model.jnt_qposadr[elbow]
    for q in np.linspace(lo, hi, _REACH_SAMPLES):
        scratch.qpos[:], scratch.qvel[:] = data.qpos, 0.0
        scratch.qpos[adr] = q
        mujoco.mj_forward(model, scratch)
        if reach is not None:
            r = float(np.linalg.norm(point_position(scratch, robot)[:2] - reach.centre))
            if not reach.r_low <= r <= reach.r_high:
                continue
        yield scratch


def _jacobian(
    model: mujoco.MjModel, data: mujoco.MjData, robot: PeerRobot, out: np.ndarray
) -> None:
    """The watched point's translational Jacobian into ``out`` (3 × nv)."""
    if robot.body_point:
        mujoco.mj_jacBody(model, data, out, None, robot.point_id)
    else:
        mujoco.mj_jacSite(model, data, out, None, robot.point_id)


class ServoShield(gym.Wrapper[Any, np.ndarray, Any, np.ndarray], gym.utils.RecordConstructorArgs):
    """A Gymnasium MuJoCo env's motors behind a 1 kHz position servo (joint or task space).

    The action ``Box(-1, 1, (nu,))`` is mapped onto each servoed joint's range less
    :data:`MARGIN` at either end (one turn, ``±π``, for a joint without limits), or in task
    space onto the box of :meth:`Annulus.box`; a non-finite
    action is not applied (the last valid command is held and ``info["invalid_action"]`` is
    True), as in ``VBPSMCArm-v0``. The peer's observation and reward are its own; its control
    cost, computed from the action in the peer, is computed from the controls the motors
    applied: ``_get_rew`` receives, per motor, the root mean square of its ``ctrl`` over the
    step's ticks, so that ``Σ action²`` is the step's mean ``Σ ctrl²`` (what it was when the
    action was the control held for the step).

    ``info``: the peer's keys, then ``ee_pos`` and ``ee_speed_max`` (the point: ``site`` or
    ``body``), ``force_max``, ``force_ratio_max``, ``command``, ``proxy``, ``cost``,
    ``violations``, ``invalid_action`` and ``sim_unstable``, with ``record_substeps`` also
    ``substeps`` (``time``, ``qvel`` of the servoed joints, ``ee_pos``, ``ee_vel``,
    ``command``, ``proxy``, ``force``, ``torque``). The servo is ``get_wrapper_attr("servo")``.

    Args:
        env: A Gymnasium ``MujocoEnv`` (its ``unwrapped``) with a motor on each actuated hinge
            or slide joint, whose step is ``do_simulation``, ``_get_obs()``, ``_get_rew(action)``.
        servo: A servo name (:data:`~vbpsmc_gym.servos.SERVOS`) or a ``Servo``.
        space: ``"joint"`` (each actuated joint servoed on its own, ``norm="axis"``) or
            ``"task"``: the point's x-y position, for a planar arm of two hinges about z
            (Reacher), ``τ = Jᵀ f``, ``norm="l2"``; the action is mapped onto a box in the
            arm's reach (:meth:`Annulus.box`), and the default gains are
            :func:`task_gains`' (``V``: the speed limit).
        servo_params: Gains overriding the defaults from the model (module docstring).
        speed_limit: The point's speed limit [m/s] that ``violations["speed"]`` counts;
            ``None``: the fastest the joints can move it at ``joint_speed`` from the initial
            pose (``Σ V_j r_j``, ``r_j`` the point's distance from joint ``j``'s axis), the
            same for every servo.
        record_substeps: Whether ``info["substeps"]`` holds every tick.
        site: The point whose speed is watched: a site; ``body``: or a body's origin; neither:
            the deepest body moved by the last actuated joint (Reacher's fingertip).
        joint_speed: ``V`` of the default gains [rad/s, or m/s for a slide].

    Raises:
        TypeError: For an env that is not a Gymnasium ``MujocoEnv``, or whose step is not
            ``_get_obs``/``_get_rew(action)``.
        ValueError: For actuators that are not motors of hinge or slide joints, an unknown
            site or body, an unknown servo or parameter, a ``dt`` that is not a whole number
            of ticks, or ``space="task"`` on an arm that is not planar with two hinges (a
            redundant arm among them: no null-space rule is offered).

    Example:
        >>> import gymnasium as gym
        >>> from vbpsmc_gym.wrappers import ServoShield
        >>> env = ServoShield(gym.make("Reacher-v5"))
        >>> obs, info = env.reset(seed=0)
        >>> obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        >>> env.unwrapped.frame_skip, env.unwrapped.dt, bool(info["force_ratio_max"] <= 1 + 1e-9)
        (20, 0.02, True)
    """

    def __init__(
        self,
        env: gym.Env,
        servo: Any = "vbpsmc",
        space: str = "joint",
        servo_params: Mapping[str, Any] | None = None,
        speed_limit: float | None = None,
        record_substeps: bool = False,
        site: str | None = None,
        body: str | None = None,
        joint_speed: float = JOINT_SPEED,
    ) -> None:
        gym.utils.RecordConstructorArgs.__init__(
            self, servo=servo, space=space, servo_params=servo_params, speed_limit=speed_limit,
            record_substeps=record_substeps, site=site, body=body, joint_speed=joint_speed,
        )  # fmt: skip
        gym.Wrapper.__init__(self, env)
        peer = mujoco_env_of(env, "ServoShield")
        #: The time limit of ``env``'s own ``TimeLimit`` (the wrapper steps the peer itself,
        #: so it truncates in its place); ``None``: none inside.
        self.max_episode_steps = _inner_time_limit(env)
        self._elapsed = 0
        for name, arity in (("_get_obs", 0), ("_get_rew", 1)):
            method = getattr(peer, name, None)
            if method is None or len(inspect.signature(method).parameters) != arity:
                raise TypeError(
                    f"{type(peer).__name__} has no {name}() of {arity} argument(s): ServoShield "
                    "needs a step of the form do_simulation, _get_obs(), _get_rew(action)"
                )
        if space not in ("joint", "task"):
            raise ValueError(f"space must be 'joint' or 'task', got {space!r}")
        model, data = peer.model, peer.data
        robot = peer_robot(model, site, body)
        joints, ids, actuators = robot.joints, robot.ids, robot.actuators
        ticks = peer.dt / TICK
        if abs(ticks - round(ticks)) > 1e-9 * ticks or round(ticks) < 1:
            raise ValueError(f"dt = {peer.dt} s is not a whole number of {TICK} s ticks")
        #: The task-space annulus (``None`` in joint space).
        self.reach: Annulus | None = None
        with _at_initial_pose(peer):  # the default gains and speed limit: of the initial pose
            self._defaults = default_gains(model, data, robot.dofs, actuators, joint_speed)
            #: The point's speed limit [m/s] that ``violations["speed"]`` counts.
            self.speed_limit = checked_speed_limit(
                speed_limit, model, data, robot, self._defaults["V"]
            )
            if space == "task":
                self.reach = planar_annulus(model, data, robot)
                self._defaults = task_gains(model, robot, self.reach, self.speed_limit)
        #: The peer's own timestep, frame skip and integrator, before the re-timing.
        self.peer_timestep, self.peer_frame_skip = float(model.opt.timestep), int(peer.frame_skip)
        self.peer_integrator = int(model.opt.integrator)
        model.opt.timestep = TICK
        model.opt.integrator = mujoco.mjtIntegrator.mjINT_EULER
        peer.frame_skip = round(ticks)
        try:
            self.shield = Shield(
                model, data, joints=joints, actuators=None, space=space, servo=servo,
                servo_params=servo_params, defaults=self._gains_for,
                force_bound=self._bound_for(servo), n_substeps=peer.frame_skip,
                record_substeps=record_substeps, dims=2 if self.reach else 3,
                **robot.point,  # (record_substeps: a bool, checked)
            )  # fmt: skip
        except BaseException:  # refused (gains, names): the caller's env as it was
            model.opt.timestep, model.opt.integrator = self.peer_timestep, self.peer_integrator
            peer.frame_skip = self.peer_frame_skip
            raise
        self.shield.cfg[CFG.speed_thr, 0] = self.speed_limit * (1.0 + SPEED_TOLERANCE)
        if self.reach is None:
            low, high = self._ranges(model, ids)
        else:  # the box, in the frame turned by the bearing
            low, high = self.reach.box()
            self._turn = (math.cos(self.reach.bearing), math.sin(self.reach.bearing))
        self._cmd_low, self._cmd_half = low, (high - low) / 2.0
        # (low, half) per coordinate, for the step's Python arithmetic
        self._map = tuple(zip(low.tolist(), self._cmd_half.tolist(), strict=True))
        self.action_space = spaces.Box(-1.0, 1.0, (len(joints),), np.float32)
        self._command = np.zeros(self.shield.n)
        self._robot = robot

    @staticmethod
    def _ranges(model: mujoco.MjModel, ids: list[int]) -> tuple[np.ndarray, np.ndarray]:
        """Each joint's range less :data:`MARGIN` at either end (``±π`` where unlimited)."""
        low, high = np.empty(len(ids)), np.empty(len(ids))
        for i, j in enumerate(ids):
            lo, hi = model.jnt_range[j] if model.jnt_limited[j] else _UNLIMITED
            pad = MARGIN * (hi - lo)
            low[i], high[i] = lo + pad, hi - pad
        return low, high

    def _gains_for(self, name: str) -> dict[str, Any]:
        """The model's default gains that servo ``name`` takes (the shield's ``defaults``)."""
        names = SERVOS[name].Config.param_names()
        return {k: v for k, v in self._defaults.items() if k in names}

    def _bound_for(self, servo: Any) -> Any:
        """The force counted against: the servo's ``F``, else (PID) the motors' torque limits.

        ``None`` (the servo's ``F``) also for a servo the shield will refuse.
        """
        cls = SERVOS.get(servo) if isinstance(servo, str) else type(servo)
        if not (isinstance(cls, type) and issubclass(cls, Servo)):
            return None
        return None if "F" in cls.Config.param_names() else self._defaults["F"]

    # --------------------------------------------------------------------------- the API
    @property
    def servo(self) -> Any:
        """The servo (``env.get_wrapper_attr("servo")``)."""
        return self.shield.servo

    def command_of(self, action: np.ndarray) -> np.ndarray:
        """The command an action in ``[-1, 1]`` maps onto (joint positions, or the point)."""
        return np.array(self._mapped(np.asarray(action, dtype=np.float64).tolist()))

    def _mapped(self, values: list[float]) -> list[float]:
        """The action map on a few numbers: ``low + (clip(a) + 1) · half`` per coordinate.

        In task space those are the point in the box's frame (:meth:`Annulus.box`), then
        turned by the bearing about the base. Python's arithmetic on a list costs less than
        numpy's calls on a few numbers.
        """
        mapped = [lo + (min(max(v, -1.0), 1.0) + 1.0) * h
                  for v, (lo, h) in zip(values, self._map, strict=True)]  # fmt: skip
        if self.reach is None:
            return mapped
        (u, w), (x, y), (c, s) = mapped, self.reach.centre, self._turn
        return [x + c * u - s * w, y + s * u + c * w]

    def set_servo(self, servo: Any, servo_params: Mapping[str, Any] | None = None) -> None:
        """Another servo, from the model's default gains for a name (see ``ServoShield``)."""
        self.shield.set_servo(servo, servo_params, force_bound=self._bound_for(servo))

    # The abnormal events' hooks (vbpsmc_gym.faults), as the arm has them.
    power = of_shield("power", "Fraction of the motors' torque delivered (0: cut).", True)
    sensor_noise = of_shield(
        "sensor_noise", "Encoder noise on the joints [rad], drawn from the peer's RNG.", True
    )

    @property
    def dt(self) -> float:
        """The peer's step [s] (unchanged by the re-timing)."""
        return self.env.unwrapped.dt

    @property
    def held_action(self) -> np.ndarray:
        """The action of the held command (the ``command_delay`` event holds it at reset)."""
        return self.action_for(self._command)

    def action_for(self, command: Any) -> np.ndarray:
        """The action that :meth:`command_of` maps onto ``command`` (unclipped).

        In task space, of the point in the box's frame: a point outside the box gives an
        action outside ``[-1, 1]``.
        """
        held = np.asarray(command, dtype=np.float64)
        if self.reach is not None:
            (u, w), (c, s) = held - np.asarray(self.reach.centre), self._turn
            held = np.array([c * u + s * w, -s * u + c * w])
        return (held - self._cmd_low) / self._cmd_half - 1.0

    def spike_from(self) -> np.ndarray:
        """The action a wrong command is farthest from (``command_spike``): the held one."""
        return np.clip(self.held_action, -1.0, 1.0)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        """Reset the peer, then the servo at the state it set up (holding still there).

        The encoders' noise (``sensor_noise``) is drawn from the peer's ``np_random``, so
        that the same seed gives the same trajectory.
        """
        obs, info = self.env.reset(seed=seed, options=options)
        self.shield.rng = self.env.unwrapped.np_random
        self.shield.power, self.shield.sensor_noise = 1.0, 0.0  # the events set them anew
        self._command[:] = self.shield.restart()
        self._elapsed = 0
        return obs, info

    def step(self, action: np.ndarray) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        """The command of ``action`` held for ``frame_skip`` ticks, then the peer's terms."""
        a = np.asarray(action)
        if a.dtype.kind not in "fiu":
            raise TypeError(f"action must hold real numbers, got dtype {a.dtype}")
        if a.shape != self.action_space.shape:
            raise ValueError(f"action must have shape {self.action_space.shape}, got {a.shape}")
        # A few numbers: Python's arithmetic on a list costs less than numpy's calls on them.
        values = a.tolist()
        invalid = not all(map(math.isfinite, values))
        if not invalid:
            self._command[:] = command = self._mapped(values)
        else:
            command = self._command.tolist()
        peer = self.env.unwrapped
        info = self.shield.hold(command)
        info["invalid_action"] = invalid
        info["violations"]["invalid_action"] = int(invalid)
        if invalid:
            info["cost"] = 1.0  # as the arm counts it
        obs = peer._get_obs()
        ticks = max(int(self.shield.stats[STATS.n_done]), 1)
        rms = [math.sqrt(s / ticks) for s in self.shield.ctrl_sq.tolist()]
        reward, reward_info = peer._get_rew(np.array(rms))
        info["ee_pos"] = point_position(self.shield.data, self._robot)
        terminated = bool(info["sim_unstable"])  # diverged: the episode cannot go on
        self._elapsed += 1
        truncated = self.max_episode_steps is not None and self._elapsed >= self.max_episode_steps
        if peer.render_mode == "human":
            peer.render()
        return obs, reward, terminated, truncated, {**reward_info, **info}

    def __deepcopy__(self, memo: dict) -> Any:
        """Refused: a copy would step other physics than its observation reads.

        Gymnasium's MuJoCo envs copy themselves anew from their arguments.
        """
        raise TypeError("a ServoShield cannot be copied or pickled; make another")

    def __reduce_ex__(self, protocol: Any) -> Any:
        """Refused, as :meth:`__deepcopy__`."""
        raise TypeError("a ServoShield cannot be copied or pickled; make another")


class SafetyMonitor(gym.Wrapper[Any, Any, Any, Any], gym.utils.RecordConstructorArgs):
    """The shield's safety figures on a Gymnasium MuJoCo env without a shield.

    So that "with and without the shield" is measured the same way: after every MuJoCo step of
    the peer (each of its ``frame_skip`` frames, stepped one at a time, which changes no
    number), the watched point's speed, the motors' torques (``gear · ctrl`` as MuJoCo applies
    them, clamped to the control range) and the actuated joints' limits are checked as the
    shield checks them, and ``info`` gains ``ee_pos``, ``ee_speed_max``, ``force_max``,
    ``force_ratio_max`` (against ``force_bound``), ``cost`` and ``violations`` (``speed``,
    ``force``, ``joint_limit``, ``contact`` (0: no sensor), ``invalid_action`` (a non-finite
    action, which the peer then steps as it would)). The figures are sampled at the peer's own
    timestep (Reacher-v5: every 10 ms, where the shield samples every 1 ms).

    Args:
        env: A Gymnasium ``MujocoEnv`` with a motor on each actuated joint.
        speed_limit: The point's speed limit [m/s]; ``None``: as :class:`ServoShield`'s
            default (``Σ V_j r_j`` at ``joint_speed``).
        force_bound: Per motor [N m or N]; ``None``: its torque limit (as the shield's ``F``).
        site, body, joint_speed: As :class:`ServoShield`'s.
        record_frames: Whether ``info["substeps"]`` holds every frame (``time``, ``qvel``,
            ``ee_pos``, ``ee_vel``, ``torque``, and ``force``: the torque, the force the
            policy applies), as a shielded env's record does at every tick; each sample is the
            state after its frame, at its own ``time``.

    Example:
        >>> import gymnasium as gym
        >>> from vbpsmc_gym.wrappers import SafetyMonitor
        >>> env = SafetyMonitor(gym.make("Reacher-v5"))
        >>> _ = env.reset(seed=0)
        >>> info = env.step(env.action_space.sample())[4]
        >>> sorted(info["violations"])
        ['contact', 'force', 'invalid_action', 'joint_limit', 'speed']
    """

    def __init__(
        self,
        env: gym.Env,
        speed_limit: float | None = None,
        force_bound: Any = None,
        site: str | None = None,
        body: str | None = None,
        joint_speed: float = JOINT_SPEED,
        record_frames: bool = False,
    ) -> None:
        gym.utils.RecordConstructorArgs.__init__(
            self, speed_limit=speed_limit, force_bound=force_bound, site=site, body=body,
            joint_speed=joint_speed, record_frames=record_frames,
        )  # fmt: skip
        if not isinstance(record_frames, bool | np.bool_):
            raise TypeError(f"record_frames must be a bool, got {record_frames!r}")
        self.record_frames = bool(record_frames)
        self._frames: list[tuple[np.ndarray, ...]] = []
        gym.Wrapper.__init__(self, env)
        peer = mujoco_env_of(env, "SafetyMonitor")
        link = env
        while link is not peer:  # a shielded env measures itself; its peer never steps alone
            if isinstance(link, ServoShield):
                raise TypeError("SafetyMonitor is for an env without a ServoShield, which "
                                "reports these figures itself")  # fmt: skip
            link = link.env
        if getattr(peer._step_mujoco_simulation, "_monitored", False):
            raise ValueError("this env is watched by a SafetyMonitor already")
        model, data = peer.model, peer.data
        self._robot = robot = peer_robot(model, site, body)
        with _at_initial_pose(peer):
            start = default_gains(model, data, robot.dofs, robot.actuators, joint_speed)
            self.speed_limit = checked_speed_limit(speed_limit, model, data, robot, start["V"])
        bound = np.broadcast_to(
            np.asarray(start["F"] if force_bound is None else force_bound, np.float64),
            (len(robot.ids),),
        ).copy()
        if not np.all(bound > 0):
            raise ValueError(f"force_bound must be positive, got {force_bound!r}")
        self.force_bound = bound
        self._gear = model.actuator_gear[robot.actuators, 0].copy()
        self._limits = np.array([model.jnt_range[j] if model.jnt_limited[j] else (-np.inf, np.inf)
                                 for j in robot.ids])  # fmt: skip
        self._qpos = model.jnt_qposadr[robot.ids]
        self._jac = np.zeros((3, model.nv))
        self._stats = _MonitorStats()
        step_frames = peer._step_mujoco_simulation

        def frame_by_frame(ctrl: Any, n_frames: int) -> None:
            for _ in range(n_frames):
                step_frames(ctrl, 1)
                self._watch(model, data)

        frame_by_frame._monitored = True  # type: ignore[attr-defined]
        peer._step_mujoco_simulation = frame_by_frame  # the peer's own steps, one at a time

    def _watch(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        """One frame's figures, into the step's statistics."""
        robot, st = self._robot, self._stats
        _jacobian(model, data, robot, self._jac)
        velocity = self._jac @ data.qvel
        speed = float(np.linalg.norm(velocity))
        torque = data.actuator_force[robot.actuators] * self._gear
        ratio = float(np.max(np.abs(torque) / self.force_bound))
        q = data.qpos[self._qpos]
        st.speed_max = max(st.speed_max, speed)
        st.force_max = max(st.force_max, float(np.linalg.norm(torque)))
        st.ratio_max = max(st.ratio_max, ratio)
        st.speed += speed > self.speed_limit * (1.0 + SPEED_TOLERANCE)
        st.force += ratio > 1.0 + 1e-9
        st.limit += bool(np.any((q < self._limits[:, 0]) | (q > self._limits[:, 1])))
        if self.record_frames:
            self._frames.append((data.time, data.qvel[self._robot.dofs].copy(),
                                 point_position(data, robot), velocity, torque))  # fmt: skip

    def close(self) -> None:
        """Close the env, and give the peer its own step back."""
        self.env.unwrapped.__dict__.pop("_step_mujoco_simulation", None)
        super().close()

    def __deepcopy__(self, memo: dict) -> Any:
        """Refused: a copy of the peer would be made anew, without the frame-by-frame watch."""
        raise TypeError("a SafetyMonitor cannot be copied or pickled; make another")

    def __reduce_ex__(self, protocol: Any) -> Any:
        """Refused, as :meth:`__deepcopy__`."""
        raise TypeError("a SafetyMonitor cannot be copied or pickled; make another")

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        """The peer's step, watched frame by frame; its info with the safety figures."""
        self._stats, self._frames = _MonitorStats(), []
        invalid = not np.all(np.isfinite(np.asarray(action, dtype=np.float64)))
        warned = _divergences(self.env.unwrapped.data)
        obs, reward, terminated, truncated, info = self.env.step(action)
        st = self._stats
        violations = {"speed": st.speed, "force": st.force, "joint_limit": st.limit,
                      "contact": 0, "invalid_action": int(invalid)}  # fmt: skip
        info = {**info, "ee_pos": point_position(self.env.unwrapped.data, self._robot),
                "ee_speed_max": st.speed_max, "force_max": st.force_max,
                "force_ratio_max": st.ratio_max, "violations": violations,
                "cost": float(any(violations.values())),
                # MuJoCo diverged (and reset its state) during the step, as the shield tells
                "sim_unstable": _divergences(self.env.unwrapped.data) != warned}  # fmt: skip
        if self.record_frames:
            columns = zip(*self._frames, strict=True)
            frames = dict(zip(("time", "qvel", "ee_pos", "ee_vel", "torque"),
                              map(np.array, columns), strict=True))  # fmt: skip
            # (each sample's time is its state's: the end of its frame)
            info["substeps"] = {**frames, "force": frames["torque"].copy()}
        return obs, reward, terminated, truncated, info


def _divergences(data: mujoco.MjData) -> int:
    """MuJoCo's divergence warnings so far (its reset after one counts one more)."""
    return sum(data.warning[w].number for w in DIVERGENCE_WARNINGS)


class _MonitorStats:
    """One step's figures in :class:`SafetyMonitor` (the shield's ``STATS``, in Python)."""

    def __init__(self) -> None:
        self.speed_max = self.force_max = self.ratio_max = 0.0
        self.speed = self.force = self.limit = 0


#: The keywords that go to :class:`ServoShield` (the others go to the peer env).
SHIELD_KEYWORDS = ("servo", "space", "servo_params", "speed_limit", "record_substeps", "site",
                   "body", "joint_speed")  # fmt: skip
#: Those of them that :class:`SafetyMonitor` takes too (the others are the servo's).
MONITOR_KEYWORDS = ("speed_limit", "site", "body", "joint_speed")


def _shielded(peer: type, kwargs: dict[str, Any]) -> ServoShield:
    """The peer env made with its keywords, behind a :class:`ServoShield` made with its own."""
    own = {k: kwargs.pop(k) for k in SHIELD_KEYWORDS if k in kwargs}
    return ServoShield(peer(**kwargs), **own)


def shielded_reacher(**kwargs: Any) -> ServoShield:
    """``VBPSMCReacher-v0``: Gymnasium's ``Reacher-v5`` behind the servo (joint space).

    Keywords: :class:`ServoShield`'s (:data:`SHIELD_KEYWORDS`), then ``ReacherEnv``'s.
    """
    from gymnasium.envs.mujoco.reacher_v5 import ReacherEnv

    return _shielded(ReacherEnv, kwargs)


def shielded_pusher(**kwargs: Any) -> ServoShield:
    """``VBPSMCPusher-v0``: Gymnasium's ``Pusher-v5`` behind the servo (joint space).

    Keywords: :class:`ServoShield`'s (:data:`SHIELD_KEYWORDS`), then ``PusherEnv``'s.
    """
    from gymnasium.envs.mujoco.pusher_v5 import PusherEnv

    return _shielded(PusherEnv, kwargs)


def mujoco_env_of(env: gym.Env, wrapper: str) -> Any:
    """``env.unwrapped``, a Gymnasium ``MujocoEnv``; ``TypeError`` naming ``wrapper`` if not."""
    from gymnasium.envs.mujoco import MujocoEnv

    peer = env.unwrapped
    if not isinstance(peer, MujocoEnv):
        raise TypeError(f"{wrapper} wraps a Gymnasium MujocoEnv, got {type(peer).__name__}")
    return peer


def _inner_time_limit(env: gym.Env) -> int | None:
    """The ``TimeLimit`` of ``env``'s chain; ``ValueError`` for any wrapper but ``gym.make``'s.

    The wrapper steps the peer itself: a wrapper between them would be skipped.
    """
    from gymnasium.wrappers import OrderEnforcing, PassiveEnvChecker, TimeLimit

    limit, link = None, env
    while link is not link.unwrapped:
        if isinstance(link, TimeLimit):
            limit = link._max_episode_steps
        elif not isinstance(link, OrderEnforcing | PassiveEnvChecker):
            raise ValueError(
                f"ServoShield steps the MuJoCo env itself, so {type(link).__name__} inside it "
                "would be skipped: wrap the env itself (or gym.make's) and put other wrappers "
                "outside the ServoShield"
            )
        link = link.env
    return limit


class _at_initial_pose:  # noqa: N801  (a context manager, used as a function)
    """The peer's data at its initial pose (``init_qpos``, at rest), forward-computed; restored."""

    def __init__(self, peer: Any) -> None:
        self.peer = peer

    def __enter__(self) -> None:
        model, data = self.peer.model, self.peer.data
        self.state = np.zeros(mujoco.mj_stateSize(model, _FULL))
        mujoco.mj_getState(model, data, self.state, _FULL)
        data.qpos[:], data.qvel[:] = self.peer.init_qpos, 0.0
        mujoco.mj_forward(model, data)

    def __exit__(self, *exc: Any) -> None:
        model, data = self.peer.model, self.peer.data
        mujoco.mj_setState(model, data, self.state, _FULL)
        mujoco.mj_forward(model, data)


_FULL = mujoco.mjtState.mjSTATE_FULLPHYSICS


class PeerRobot(NamedTuple):
    """A peer env's actuated joints, their motors and the point whose speed is watched."""

    joints: list[str]  # the actuated joints' names, in actuator order
    ids: list[int]  # their joint ids
    dofs: np.ndarray  # their dof addresses
    actuators: np.ndarray  # their motors' ids
    point: dict[str, str]  # {"site": name} or {"body": name}
    point_id: int  # the site's or the body's id
    body_point: bool  # whether the point is a body's origin (data.xpos) rather than a site


def peer_robot(model: mujoco.MjModel, site: str | None, body: str | None) -> PeerRobot:
    """The actuated joints (one motor each, on a named joint) and the watched point.

    The point: ``site``, or ``body``, or neither: the deepest body that the last actuated
    joint moves (Reacher's fingertip). The motors themselves are checked by the shield.

    Raises:
        ValueError: For an actuator that drives no joint, a joint with no name or with two
            actuators, an unknown site or body.
    """
    joints = []
    for a in range(model.nu):
        if model.actuator_trntype[a] != mujoco.mjtTrn.mjTRN_JOINT:
            raise ValueError(f"actuator {a} does not drive a joint (transmission "
                             f"{mujoco.mjtTrn(model.actuator_trntype[a]).name})")  # fmt: skip
        j = int(model.actuator_trnid[a, 0])
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, j)
        if not name:
            raise ValueError(f"joint {j}, driven by actuator {a}, has no name")
        joints.append(name)
    if len(set(joints)) != len(joints):
        raise ValueError(f"every actuated joint must have one motor, got {joints}")
    ids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, j) for j in joints]
    if site is not None and body is not None:
        raise ValueError(f"give a site= or a body=, not both (got {site!r}, {body!r})")
    if site is None and body is None:
        last = model.jnt_bodyid[ids[-1]]
        chain = [b for b in range(model.nbody) if _descends(model, b, last)]
        body = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, max(chain))
    kind, name = ("site", site) if site is not None else ("body", body)
    if not isinstance(name, str):
        raise ValueError(f"{kind} must be a {kind}'s name (str), got {name!r}")
    obj = mujoco.mjtObj.mjOBJ_SITE if kind == "site" else mujoco.mjtObj.mjOBJ_BODY
    point_id = mujoco.mj_name2id(model, obj, name)
    if point_id < 0:
        raise ValueError(f"the model has no {kind} {name!r}")
    return PeerRobot(joints, ids, model.jnt_dofadr[ids], np.arange(model.nu), {kind: name},
                     point_id, kind == "body")  # fmt: skip


def point_position(data: mujoco.MjData, robot: PeerRobot) -> np.ndarray:
    """The watched point's position [m] (a copy)."""
    return (data.xpos if robot.body_point else data.site_xpos)[robot.point_id].copy()


def checked_speed_limit(
    speed_limit: Any, model: mujoco.MjModel, data: mujoco.MjData, robot: PeerRobot, V: Any
) -> float:
    """``speed_limit``, checked; ``None``: ``Σ V_j r_j`` at the current pose.

    The point's fastest speed with joint speeds ``V`` (the default gains', ``joint_speed``,
    so that every servo, and an env without one, is counted against the same limit); ``r_j``
    the point's distance from joint ``j``'s axis (a slide moves it at ``V_j``).

    Raises:
        ValueError: Unless ``speed_limit`` is a positive number or ``None``.
    """
    if speed_limit is None:
        p = point_position(data, robot)
        speed_limit = 0.0
        for v, j in zip(V, robot.ids, strict=True):
            if model.jnt_type[j] == mujoco.mjtJoint.mjJNT_SLIDE:
                speed_limit += v
                continue
            r, axis = p - data.xanchor[j], data.xaxis[j]
            speed_limit += v * float(np.linalg.norm(r - np.dot(r, axis) * axis))
    return _positive("speed_limit", speed_limit, "a positive number or None")


def _positive(name: str, value: Any, kind: str = "a positive number") -> float:
    """``value`` as a float; ``ValueError`` naming ``name`` unless it is a finite number > 0."""
    if isinstance(value, bool) or not (isinstance(value, numbers.Real) and 0 < value < math.inf):
        raise ValueError(f"{name} must be {kind}, got {value!r}")
    return float(value)


def _descends(model: mujoco.MjModel, body: int, ancestor: int) -> bool:
    while body > 0:
        if body == ancestor:
            return True
        body = model.body_parentid[body]
    return body == ancestor
