"""Abnormal events of the paper, as Gymnasium wrappers: wrong commands, power loss, contacts.

The paper's motivation (Section I) is what a stiff position servo does at *abnormal events*:
"unexpected environment contacts, temporal power failures, and wrong position commands from a
higher-level controller". Each wrapper here injects one kind of event into a ``VBPSMCArm-v0``
env; every random choice is drawn from the env's ``np_random`` in :meth:`reset`, so a seed fixes
the whole schedule, and the schedule does not depend on the servo (paired comparisons).

Events act at the policy period (``env.unwrapped.dt``, 0.02 s): a window starts at a policy
step and lasts a whole number of steps. Each wrapper reports ``info["faults"][name]`` (``True``
while its event is active). Wrap the env returned by ``gym.make`` directly (before any
observation wrapper): :class:`ContactObstacle` re-reads the observation after moving the goal.

The events, by name:

- ``command_spike`` (:class:`CommandSpike`): the command jumps to the corner far from the goal;
- ``power_loss`` (:class:`PowerLoss`): the motors deliver no torque; the servo keeps running;
- ``contact`` (:class:`ContactObstacle`): a wall stands between the arm and its goal;
- ``sensor_noise`` (:class:`SensorNoise`): Gaussian encoder noise on the measured joint angles;
- ``command_delay`` (:class:`CommandDelay`): the policy's commands arrive k policy steps late.

Presets (:data:`PRESETS`): ``none``, ``easy``, ``medium``, ``hard``; :func:`apply_faults`
wraps an env with a preset or a list of event names. :func:`register_event` adds an event
of one's own.

The events other than ``contact`` also act on Gymnasium's MuJoCo envs behind a
:class:`~vbpsmc_gym.wrappers.ServoShield` (``VBPSMCReacher-v0``, ``VBPSMCPusher-v0``): the
spike goes to the corner of the joints' box farthest from the command held at reset, the
noise is drawn from the peer's ``np_random``; ``contact`` needs the arm's wall (``TypeError``).

Every wrapper's ``step`` is ``before_step`` (the event's change to the action or to the env's
fault hooks), the env's step, then ``after_step`` (undo, and whether the event was active).
The native vector env runs the same two hooks around its batched step
(``VBPSMCArmVectorEnv(N, faults=...)``), so the events act there exactly as here.
"""

from __future__ import annotations

import collections
import math
import warnings
from collections.abc import Sequence
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
from gymnasium.core import ActType, ObsType

FaultSpec = tuple[str, dict[str, Any]]


def _base(env: gym.Env) -> Any:
    """What the events act on: the arm (``env.unwrapped``), or a ``ServoShield`` in the chain.

    Either has the events' hooks: ``power``, ``sensor_noise``, ``dt``, ``held_action`` and
    ``spike_from`` (the action a wrong command is farthest from).
    """
    link = env
    while True:
        if hasattr(link, "set_servo") and hasattr(link, "spike_from"):
            return link
        inner = getattr(link, "env", None)
        if inner is None or inner is link:
            break
        link = inner
    raise TypeError(
        "fault wrappers need a VBPSMCArm env or a ServoShield (vbpsmc_gym.wrappers), got "
        f"{type(env.unwrapped).__name__}"
    )


def _mark(info: dict[str, Any], name: str, active: bool) -> dict[str, Any]:
    info.setdefault("faults", {})[name] = active
    return info


def _check_window(start: tuple[float, float], duration: float) -> tuple[tuple[float, float], float]:
    lo, hi = (float(start[0]), float(start[1]))
    if not (0 <= lo <= hi and math.isfinite(hi)):
        raise ValueError(f"start must be a range 0 <= low <= high [s], got {start!r}")
    if not (duration > 0 and math.isfinite(duration)):
        raise ValueError(f"duration must be positive [s], got {duration!r}")
    return (lo, hi), float(duration)


class Event(gym.Wrapper[ObsType, ActType, ObsType, ActType], gym.utils.RecordConstructorArgs):
    """Base of the event wrappers: ``step`` = ``before_step``, the env's step, ``after_step``."""

    name = ""

    def __init__(self, env: gym.Env[ObsType, ActType]) -> None:
        gym.utils.RecordConstructorArgs.__init__(self)
        gym.Wrapper.__init__(self, env)
        self.base = _base(env)  # TypeError unless it wraps the arm

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[ObsType, dict[str, Any]]:
        """Reset the env; the event is inactive at the start (``info["faults"][name]``)."""
        obs, info = self.env.reset(seed=seed, options=options)
        return obs, _mark(info, self.name, False)

    def before_step(self, action: ActType) -> ActType:
        """This step's action, and the event's changes to the env (none by default)."""
        return action

    def after_step(self, info: dict[str, Any] | None) -> bool:
        """Undo this step's changes; whether the event was active (``info``: the step's)."""
        return False

    def step(self, action: ActType) -> tuple[ObsType, SupportsFloat, bool, bool, dict[str, Any]]:
        """Step the env with the event."""
        action = self.before_step(action)
        info = None
        try:
            obs, reward, terminated, truncated, info = self.env.step(action)
        finally:  # the event's changes never outlive the step, even if it raised
            active = self.after_step(info)
        return obs, reward, terminated, truncated, _mark(info, self.name, active)


class _WindowFault(Event[ObsType, ActType]):
    """An event active during ``[t0, t0 + duration)``, ``t0`` drawn uniformly in ``start`` [s]."""

    def __init__(
        self, env: gym.Env[ObsType, ActType], start: tuple[float, float], duration: float
    ) -> None:
        gym.utils.RecordConstructorArgs.__init__(self, start=start, duration=duration)
        gym.Wrapper.__init__(self, env)
        self.base = _base(env)
        self.start, self.duration = _check_window(start, duration)
        self._t = 0
        self._first = self._last = -1
        # Windows are in seconds and episodes in steps: with a short policy period (control_dt)
        # the default windows can lie past the time limit, and the event would silently not occur.
        steps = getattr(env.spec, "max_episode_steps", None)
        if steps is not None and self.start[1] >= steps * self.base.dt:
            horizon = steps * self.base.dt
            when = "never" if self.start[0] >= horizon else "not in every episode"
            warnings.warn(
                f"{type(self).__name__}: start={self.start} s but an episode ends at "
                f"{horizon:g} s ({steps} steps of {self.base.dt:g} s): the event happens {when}",
                stacklevel=3,  # the caller of the event's constructor
            )

    def _draw_window(self) -> None:
        dt = self.base.dt
        t0 = self.np_random.uniform(*self.start)
        self._first = round(t0 / dt)
        self._last = self._first + max(1, round(self.duration / dt))  # exclusive
        self._t = 0

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[ObsType, dict[str, Any]]:
        """Reset the env and draw this episode's event window."""
        obs, info = self.env.reset(seed=seed, options=options)
        self._draw_window()
        self._after_reset()
        return obs, _mark(info, self.name, False)

    def _after_reset(self) -> None:
        """Per-event set-up once the env is reset and the window drawn."""

    @property
    def window(self) -> tuple[float, float]:
        """This episode's event window ``(t_start, t_end)`` [s] in env time."""
        return self._first * self.base.dt, self._last * self.base.dt

    def _active(self) -> bool:
        return self._first <= self._t < self._last

    def after_step(self, info: dict[str, Any] | None) -> bool:
        """Count the step; whether the event was active in it."""
        active = self._active()
        self._t += 1
        return active


class CommandSpike(_WindowFault[ObsType, ActType]):
    """Wrong position commands: for ``duration`` s the command jumps to a far point, then returns.

    The far point is the corner of the command rectangle (``env.unwrapped.workspace``) farthest
    from the goal, the worst wrong command the action space allows; the policy's own commands
    resume afterwards. Behind a ``ServoShield`` (whose peer's goal is not a joint command) it is
    the corner of the joints' box farthest from the command held at reset.

    Args:
        env: A ``VBPSMCArm-v0`` env.
        start: Range [s] in which the spike starts (uniform).
        duration: Length of the spike [s].

    Example:
        >>> import gymnasium as gym, vbpsmc_gym
        >>> from vbpsmc_gym.faults import CommandSpike
        >>> env = CommandSpike(gym.make("VBPSMCArm-v0"), start=(0.5, 1.0), duration=0.3)
        >>> obs, info = env.reset(seed=0)
        >>> round(env.window[1] - env.window[0], 2)
        0.3
    """

    name = "command_spike"

    def __init__(
        self,
        env: gym.Env[ObsType, ActType],
        start: tuple[float, float] = (0.5, 2.0),
        duration: float = 0.4,
    ) -> None:
        super().__init__(env, start, duration)
        self._spike = np.zeros(2, np.float32)

    def _after_reset(self) -> None:
        # The corner farthest from the action in every coordinate (ties: -1).
        away = np.asarray(self.base.spike_from())
        self._spike = np.where(away < 0, 1.0, -1.0).astype(np.float32)

    def before_step(self, action: ActType) -> ActType:
        """The spike instead of the policy's action while the event is active."""
        return self._spike.copy() if self._active() else action  # type: ignore[return-value]


class PowerLoss(_WindowFault[ObsType, ActType]):
    """Temporary power failure: the motors deliver no torque for ``duration`` s.

    The servo keeps running, unaware, as a real controller would (its integrator may wind
    up); when power returns, the command has moved on. The default window starts early in
    the episode, while the arm is still far from the goal the policy already commands, so
    that power returns to a large error (the paper's scenario); without torque the arm
    coasts, slowed only by the joints' damping.

    Args:
        env: A ``VBPSMCArm-v0`` env.
        start: Range [s] in which the power fails (uniform).
        duration: Length of the outage [s].

    Example:
        >>> import gymnasium as gym, vbpsmc_gym
        >>> from vbpsmc_gym.faults import PowerLoss
        >>> env = PowerLoss(gym.make("VBPSMCArm-v0"), start=(0.0, 0.0), duration=0.2)
        >>> obs, info = env.reset(seed=0)
        >>> obs, r, term, trunc, info = env.step(env.action_space.sample())
        >>> info["faults"]["power_loss"], env.unwrapped.power
        (True, 1.0)
    """

    name = "power_loss"

    def __init__(
        self,
        env: gym.Env[ObsType, ActType],
        start: tuple[float, float] = (0.02, 0.3),
        duration: float = 0.5,
    ) -> None:
        super().__init__(env, start, duration)

    def before_step(self, action: ActType) -> ActType:
        """Cut the power while the event is active."""
        self.base.power = 0.0 if self._active() else 1.0
        return action

    def after_step(self, info: dict[str, Any] | None) -> bool:
        """Restore the power, count the step; whether it was cut."""
        self.base.power = 1.0
        return super().after_step(info)


class ContactObstacle(Event[ObsType, ActType]):
    """Unexpected contact: a wall stands between the arm and its goal from the start.

    At reset the goal is redrawn (uniformly in the goal region, from ``np_random``) until it
    lies at least ``min_distance`` from the end effector and the obstacle (a 0.04 m thick,
    0.2 m wide wall), placed across the straight path at ``fraction`` of the way, does not
    touch the arm; the commanded goal then lies behind the wall.

    Args:
        env: A ``VBPSMCArm-v0`` env.
        fraction: Where along the start-goal segment the wall's centre stands (0-1).
        min_distance: Minimum start-goal distance [m], 0.1 to 0.25.

    Example:
        >>> import gymnasium as gym, vbpsmc_gym
        >>> from vbpsmc_gym.faults import ContactObstacle
        >>> env = ContactObstacle(gym.make("VBPSMCArm-v0"))
        >>> obs, info = env.reset(seed=0)
        >>> env.unwrapped.obstacle_placed
        True
    """

    name = "contact"

    def __init__(
        self, env: gym.Env[ObsType, ActType], fraction: float = 0.5, min_distance: float = 0.2
    ) -> None:
        gym.utils.RecordConstructorArgs.__init__(self, fraction=fraction, min_distance=min_distance)
        gym.Wrapper.__init__(self, env)
        if not 0.0 < fraction < 1.0:
            raise ValueError(f"fraction must be in (0, 1), got {fraction!r}")
        # 0.25 m: from anywhere near the workspace centre (where episodes start) some goal of
        # the 0.5 x 0.25 m goal region is that far.
        if not 0.1 <= min_distance <= 0.25:
            raise ValueError(f"min_distance must be in [0.1, 0.25] m, got {min_distance!r}")
        self.base = _base(env)
        if not hasattr(self.base, "place_obstacle"):  # a ServoShield's peer has no wall to place
            raise TypeError(
                f"the contact event needs VBPSMCArm-v0's obstacle; {type(env.unwrapped).__name__}"
                " has none (the events for a ServoShield: command_spike, power_loss, "
                "sensor_noise, command_delay)"
            )
        self.fraction, self.min_distance = float(fraction), float(min_distance)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[ObsType, dict[str, Any]]:
        """Reset the env, move the goal away if needed and put the wall in the way."""
        obs, info = self.env.reset(seed=seed, options=options)
        base = self.base
        ee = base.data.site_xpos[base._site_id, :2].copy()
        goal = base.goal
        fixed = options is not None and "goal" in options
        for _ in range(1000):
            if np.linalg.norm(goal - ee) >= self.min_distance or fixed:
                path = goal - ee
                centre = ee + self.fraction * path
                # The wall's long side (local y) across the path.
                base.place_obstacle(centre, yaw=math.atan2(path[1], path[0]))
                if base.data.ncon == 0:  # the wall must not cut through the arm at the start
                    break
                if fixed:
                    raise ValueError("the wall would intersect the arm for this goal")
            goal = self.np_random.uniform(*base.goal_region)
        else:  # pragma: no cover - the goal region makes this practically impossible
            raise RuntimeError("could not place the wall between the arm and a goal")
        base.set_goal(goal)
        obs = base.observation()  # the goal may have moved
        ee_now = base.data.site_xpos[base._site_id, :2]
        info = {**info, "goal": base.goal, "obstacle": centre,
                "distance": float(np.linalg.norm(ee_now - base.goal))}  # fmt: skip
        return obs, _mark(info, self.name, False)

    def after_step(self, info: dict[str, Any] | None) -> bool:
        """Whether the arm touched the wall in this step."""
        return info is not None and info["contact_force_max"] > 0


class SensorNoise(Event[ObsType, ActType]):
    """Encoder noise: the servo measures joint angles with Gaussian noise of ``std`` rad.

    Drawn at every 1 kHz tick from ``np_random``; in task space the servo sees
    ``p + J δq``. The observation is not noisy (the policy's own sensing is a separate matter).

    Args:
        env: A ``VBPSMCArm-v0`` env.
        std: Standard deviation of the angle noise [rad].

    Example:
        >>> import gymnasium as gym, vbpsmc_gym
        >>> from vbpsmc_gym.faults import SensorNoise
        >>> env = SensorNoise(gym.make("VBPSMCArm-v0"), std=1e-5)
        >>> obs, info = env.reset(seed=0)
        >>> env.unwrapped.sensor_noise
        1e-05
    """

    name = "sensor_noise"

    def __init__(self, env: gym.Env[ObsType, ActType], std: float = 3e-5) -> None:
        gym.utils.RecordConstructorArgs.__init__(self, std=std)
        gym.Wrapper.__init__(self, env)
        if not (std >= 0 and math.isfinite(std)):
            raise ValueError(f"std must be >= 0 [rad], got {std!r}")
        self.base = _base(env)
        self.std = float(std)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[ObsType, dict[str, Any]]:
        """Reset the env (which clears the noise) and switch the noise on."""
        obs, info = self.env.reset(seed=seed, options=options)
        self.base.sensor_noise = self.std
        return obs, _mark(info, self.name, self.std > 0)

    def after_step(self, info: dict[str, Any] | None) -> bool:
        """Whether the encoders are noisy (the env draws the noise at every tick)."""
        return self.std > 0


class CommandDelay(Event[ObsType, ActType]):
    """Commands arrive ``steps`` policy steps late (an RWRL-style delay).

    Until the first delayed action arrives the servo keeps holding its reset command (as the
    action space's float32). Later actions arrive unchanged, in their own dtype.

    Args:
        env: A ``VBPSMCArm-v0`` env.
        steps: Delay in policy steps (0 = none).

    Example:
        >>> import gymnasium as gym, numpy as np, vbpsmc_gym
        >>> from vbpsmc_gym.faults import CommandDelay
        >>> env = CommandDelay(gym.make("VBPSMCArm-v0"), steps=2)
        >>> obs, info = env.reset(seed=0)
        >>> held = info["command"]
        >>> obs, r, term, trunc, info = env.step(np.ones(2, np.float32))
        >>> bool(np.allclose(info["command"], held))
        True
    """

    name = "command_delay"

    def __init__(self, env: gym.Env[ObsType, ActType], steps: int = 1) -> None:
        gym.utils.RecordConstructorArgs.__init__(self, steps=steps)
        gym.Wrapper.__init__(self, env)
        if int(steps) != steps or steps < 0:
            raise ValueError(f"steps must be a non-negative integer, got {steps!r}")
        self.base = _base(env)
        self.steps = int(steps)
        self._queue: collections.deque[np.ndarray] = collections.deque()

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[ObsType, dict[str, Any]]:
        """Reset the env and fill the queue with the hold command."""
        obs, info = self.env.reset(seed=seed, options=options)
        hold = self.base.held_action.astype(np.float32)
        self._queue = collections.deque([hold.copy() for _ in range(self.steps)])
        return obs, _mark(info, self.name, self.steps > 0)

    def before_step(self, action: ActType) -> ActType:
        """The action given ``steps`` steps ago; this one joins the queue, as given."""
        if not self.steps:
            return action
        # A copy in the action's own dtype: a float32 cast would round float64 commands and
        # turn finite values beyond float32's range into inf (held as invalid, not clipped).
        self._queue.append(np.array(action, copy=True))
        return self._queue.popleft()  # type: ignore[return-value]

    def after_step(self, info: dict[str, Any] | None) -> bool:
        """Whether commands are delayed."""
        return self.steps > 0


WRAPPERS: dict[str, type[Event]] = {
    "command_spike": CommandSpike,
    "power_loss": PowerLoss,
    "contact": ContactObstacle,
    "sensor_noise": SensorNoise,
    "command_delay": CommandDelay,
}

#: Presets combining the events; parameters in the wrappers' units (s, rad, policy steps).
PRESETS: dict[str, list[FaultSpec]] = {
    "none": [],
    "easy": [
        ("command_spike", {"duration": 0.2}),
        ("sensor_noise", {"std": 1e-5}),
    ],
    "medium": [
        ("command_spike", {"duration": 0.4}),
        ("power_loss", {"duration": 0.3}),
        ("sensor_noise", {"std": 3e-5}),
        ("command_delay", {"steps": 1}),
    ],
    "hard": [
        ("contact", {}),  # first: it may move the goal, which the spike then aims away from
        ("command_spike", {"duration": 0.6}),
        ("power_loss", {"duration": 0.6}),
        ("sensor_noise", {"std": 1e-4}),
        ("command_delay", {"steps": 2}),
    ],
}


def fault_names() -> list[str]:
    """Every event and preset by name, sorted (the command lines' choices; registered ones too)."""
    return sorted({*WRAPPERS, *PRESETS})


def register_event(name: str, cls: type[Event]) -> type[Event]:
    """Register an event wrapper by ``name``, for :func:`apply_faults` and ``faults=``.

    An event with parameters records them for its spec as the built-in ones do, with
    ``gym.utils.RecordConstructorArgs.__init__(self, **kwargs)`` in its ``__init__``. Its
    hooks then run in the single env (``apply_faults``) and in the native vector env
    (``VBPSMCArmVectorEnv(faults=...)``) alike; ``info["faults"][name]`` reports it. The
    vector env runs only an event's ``before_step`` and ``after_step``, so an event that
    overrides ``step`` is refused there.

    Returns:
        ``cls``, whose ``name`` is set to ``name``.

    Raises:
        TypeError: If ``cls`` is not a subclass of :class:`Event`.
        ValueError: For a name that is taken (an event or a preset) or not an identifier.

    Example:
        >>> import gymnasium as gym, vbpsmc_gym
        >>> from vbpsmc_gym.faults import Event, apply_faults, register_event
        >>> class Nothing(Event):
        ...     pass
        >>> _ = register_event("nothing_doc", Nothing)
        >>> env = apply_faults(gym.make("VBPSMCArm-v0"), ["nothing_doc"])
        >>> obs, info = env.reset(seed=0)
        >>> info["faults"]
        {'nothing_doc': False}
        >>> from vbpsmc_gym.faults import WRAPPERS
        >>> _ = WRAPPERS.pop("nothing_doc")  # this example's clean-up
    """
    if not (isinstance(cls, type) and issubclass(cls, Event)):
        raise TypeError(f"an event must be a subclass of vbpsmc_gym.faults.Event, got {cls!r}")
    if not (isinstance(name, str) and name.isidentifier()):
        raise ValueError(f"an event's name must be an identifier, got {name!r}")
    if name in WRAPPERS or name in PRESETS:
        raise ValueError(f"the name {name!r} is taken; taken: {[*WRAPPERS, *PRESETS]}")
    if cls in WRAPPERS.values():  # its name is what info["faults"] reports: one per class
        raise ValueError(f"{cls.__name__} is registered already, as {cls.name!r}")
    cls.name = name
    WRAPPERS[name] = cls
    return cls


def fault_specs(faults: str | Sequence[str | FaultSpec]) -> list[FaultSpec]:
    """Normalise a preset name, an event name or a list of names/specs to ``(name, kwargs)``.

    Raises:
        ValueError: For an unknown preset or event name, listing the valid ones.
    """
    if isinstance(faults, str):
        if faults in PRESETS:
            return [(n, dict(kw)) for n, kw in PRESETS[faults]]
        faults = [faults]
    specs: list[FaultSpec] = []
    for item in faults:
        name, kwargs = (item, {}) if isinstance(item, str) else (item[0], dict(item[1]))
        if name not in WRAPPERS:
            raise ValueError(
                f"unknown fault {name!r}; valid events: {list(WRAPPERS)}, presets: {list(PRESETS)}"
            )
        specs.append((name, kwargs))
    return specs


def apply_faults(env: gym.Env, faults: str | Sequence[str | FaultSpec]) -> gym.Env:
    """Wrap ``env`` with a preset (``"none"``, ``"easy"``, ``"medium"``, ``"hard"``) or events.

    ``contact`` is applied innermost, whatever its place in the list: it may move the goal at
    reset, and the other events (the spike's target) must see the final goal.

    Example:
        >>> import gymnasium as gym, vbpsmc_gym
        >>> from vbpsmc_gym.faults import apply_faults
        >>> env = apply_faults(gym.make("VBPSMCArm-v0"), "medium")
        >>> obs, info = env.reset(seed=0)
        >>> sorted(info["faults"])
        ['command_delay', 'command_spike', 'power_loss', 'sensor_noise']
    """
    specs = fault_specs(faults)
    specs.sort(key=lambda spec: spec[0] != "contact")  # stable: the others keep their order
    for name, kwargs in specs:
        env = WRAPPERS[name](env, **kwargs)
    return env
