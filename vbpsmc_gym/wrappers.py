"""Gymnasium wrappers of vbpsmc-gym."""

from __future__ import annotations

from typing import Any, SupportsFloat

import gymnasium as gym
from gymnasium.core import ActType, ObsType

from vbpsmc_gym.servo_shield import SafetyMonitor, ServoShield
from vbpsmc_gym.servos import Servo


class SwapServo(gym.Wrapper[ObsType, ActType, ObsType, ActType], gym.utils.RecordConstructorArgs):
    """Swap the servo of a made ``VBPSMCArm-v0`` env for PID, PSMC, VB-PSMC or an instance.

    The wrapped env then behaves exactly as if it had been made with
    ``servo=servo, servo_params=servo_params`` (the other keywords unchanged): the same
    default gains for its space, the same force bound for counting violations and, for the
    same seed, the same trajectory. The servo's state is cleared by every :meth:`reset`.

    Args:
        env: An env whose ``unwrapped`` is a :class:`~vbpsmc_gym.envs.VBPSMCArmEnv`.
        servo: ``"pid"``, ``"psmc"``, ``"vbpsmc"`` or a :class:`~vbpsmc_gym.servos.Servo`.
        servo_params: Gains overriding the env's defaults for that servo.

    Raises:
        ValueError: For an unknown servo name or parameter, or a servo whose ``T`` differs from
            the model timestep.
        TypeError: If the env is not a VBPSMCArm env.

    Example:
        >>> import gymnasium as gym
        >>> import vbpsmc_gym
        >>> from vbpsmc_gym.wrappers import SwapServo
        >>> env = SwapServo(gym.make("VBPSMCArm-v0"), "pid")
        >>> type(env.unwrapped.servo).__name__
        'PID'
        >>> obs, info = env.reset(seed=0)
    """

    def __init__(
        self,
        env: gym.Env[ObsType, ActType],
        servo: str | Servo,
        servo_params: dict[str, Any] | None = None,
    ) -> None:
        gym.utils.RecordConstructorArgs.__init__(self, servo=servo, servo_params=servo_params)
        gym.Wrapper.__init__(self, env)
        base = env.unwrapped
        if not hasattr(base, "set_servo"):
            raise TypeError(f"SwapServo needs a VBPSMCArm env, got {type(base).__name__}")
        base.set_servo(servo, servo_params)  # type: ignore[attr-defined]

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[ObsType, dict[str, Any]]:
        """Reset the env; the env's reset also resets the swapped-in servo."""
        return self.env.reset(seed=seed, options=options)

    def step(self, action: ActType) -> tuple[ObsType, SupportsFloat, bool, bool, dict[str, Any]]:
        """Step the env with the swapped-in servo."""
        return self.env.step(action)


class Gymnasium2SafetyGymnasium(
    gym.Wrapper[ObsType, ActType, ObsType, ActType], gym.utils.RecordConstructorArgs
):
    """Safety-Gymnasium API: ``step`` gives ``(obs, reward, cost, terminated, truncated, info)``.

    The cost is the env's ``info["cost"]`` (1.0 if any constraint was violated during the
    step). Mirrors ``safety_gymnasium.wrappers.Gymnasium2SafetyGymnasium`` without the
    dependency.

    Example:
        >>> import gymnasium as gym
        >>> import vbpsmc_gym
        >>> from vbpsmc_gym.wrappers import Gymnasium2SafetyGymnasium
        >>> env = Gymnasium2SafetyGymnasium(gym.make("VBPSMCArm-v0"))
        >>> obs, info = env.reset(seed=0)
        >>> obs, reward, cost, terminated, truncated, info = env.step(env.action_space.sample())
        >>> cost == info["cost"]
        True
    """

    def __init__(self, env: gym.Env[ObsType, ActType]) -> None:
        gym.utils.RecordConstructorArgs.__init__(self)
        gym.Wrapper.__init__(self, env)

    def step(  # type: ignore[override]
        self, action: ActType
    ) -> tuple[ObsType, SupportsFloat, float, bool, bool, dict[str, Any]]:
        """Step and return the 6-tuple with the cost third."""
        obs, reward, terminated, truncated, info = self.env.step(action)
        return obs, reward, float(info["cost"]), terminated, truncated, info


class SafetyGymnasium2Gymnasium(
    gym.Wrapper[ObsType, ActType, ObsType, ActType], gym.utils.RecordConstructorArgs
):
    """Back to Gymnasium's 5-tuple from a Safety-Gymnasium-style env; the cost goes to info.

    Example:
        >>> import gymnasium as gym
        >>> import vbpsmc_gym
        >>> from vbpsmc_gym.wrappers import Gymnasium2SafetyGymnasium, SafetyGymnasium2Gymnasium
        >>> env = SafetyGymnasium2Gymnasium(Gymnasium2SafetyGymnasium(gym.make("VBPSMCArm-v0")))
        >>> obs, info = env.reset(seed=0)
        >>> len(env.step(env.action_space.sample()))
        5
    """

    def __init__(self, env: gym.Env[ObsType, ActType]) -> None:
        gym.utils.RecordConstructorArgs.__init__(self)
        gym.Wrapper.__init__(self, env)

    def step(self, action: ActType) -> tuple[ObsType, SupportsFloat, bool, bool, dict[str, Any]]:
        """Step the 6-tuple env and move the cost into ``info["cost"]``."""
        obs, reward, cost, terminated, truncated, info = self.env.step(action)  # type: ignore[misc]
        return obs, reward, terminated, truncated, {**info, "cost": float(cost)}


__all__ = [
    "Gymnasium2SafetyGymnasium",
    "SafetyGymnasium2Gymnasium",
    "SafetyMonitor",
    "ServoShield",
    "SwapServo",
]
