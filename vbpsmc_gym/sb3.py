"""stable-baselines3 adapter for the native vector env.

SB3 has its own vector API (``VecEnv``: reset at once when an episode ends, the final
observation in ``info["terminal_observation"]``, one info dict per env). :class:`SB3VecEnv`
presents :class:`~vbpsmc_gym.envs.vector.VBPSMCArmVectorEnv` that way, so that PPO can train on
N arms stepped by one compiled call:

    >>> from stable_baselines3 import PPO
    >>> from vbpsmc_gym.sb3 import make_sb3_vec_env
    >>> venv = make_sb3_vec_env(8, servo="vbpsmc")
    >>> model = PPO("MlpPolicy", venv, n_steps=16, batch_size=64, device="cpu", seed=0)
    >>> model = model.learn(256)  # two rollouts of 16 steps of the 8 arms
    >>> model.get_env() is venv, model.n_envs, model.num_timesteps
    (True, 8, 256)
    >>> model.logger.name_to_value["train/n_updates"]  # trained: 10 epochs on each rollout
    20
"""

from __future__ import annotations

import operator
import time
import warnings
from collections.abc import Sequence
from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices

from vbpsmc_gym.envs.vector import FLAG_INFO, FLOAT_INFO, VBPSMCArmVectorEnv

# The float and the bool entries passed on, in the order step_wait's dict literal unpacks them.
_FLOAT_KEYS = ("cost", "ee_speed_max", "force_max", "distance")
_FLAG_KEYS = ("is_success", "sim_unstable")
#: The per-step info entries passed on to SB3 (callbacks and Monitor read them).
INFO_KEYS = _FLOAT_KEYS + _FLAG_KEYS
# Pick their rows out of the vector env's blocks (as lists).
_FLOAT_ROWS = operator.itemgetter(*(FLOAT_INFO.index(k) for k in _FLOAT_KEYS))
_FLAG_ROWS = operator.itemgetter(*(FLAG_INFO.index(k) for k in _FLAG_KEYS))


class SB3VecEnv(VecEnv):
    """A :class:`VBPSMCArmVectorEnv` behind stable-baselines3's ``VecEnv`` interface.

    Like SB3's ``Monitor`` on every single env, it adds ``info["episode"]`` (return ``r``,
    rounded to 6 digits, length ``l``, time ``t`` since the start) at the end of an episode, with
    the return summed over the float64 rewards, so no ``VecMonitor`` is needed.

    The per-step infos carry only :data:`INFO_KEYS` (``cost``, ``ee_speed_max``,
    ``force_max``, ``distance``, ``is_success``, ``sim_unstable``) and ``violations``, plus
    SB3's ``terminal_observation``, ``TimeLimit.truncated`` and ``episode`` at an episode's
    end (for speed: SB3 takes a dict per arm and step). Not there: ``ee_pos``, ``command``,
    ``proxy``, ``goal``, ``reward_dist``, ``reward_action_rate``, ``force_ratio_max``,
    ``contact_force_max``, ``invalid_action``, ``faults`` and ``substeps`` (use SB3's
    ``DummyVecEnv`` of the single envs for them).
    Resets are as ``DummyVecEnv``'s: :meth:`seed` and ``set_options`` (one dict for all envs
    or one per env) apply to the next :meth:`reset` only, and ``reset_infos[i]`` is env
    ``i``'s whole reset info, from :meth:`reset` and from every reset at an episode's end.

    Args:
        venv: A vector env made with ``autoreset_mode=SAME_STEP``.
    """

    def __init__(self, venv: VBPSMCArmVectorEnv) -> None:
        if venv.metadata["autoreset_mode"] != AutoresetMode.SAME_STEP:
            raise ValueError("SB3VecEnv needs a vector env with autoreset_mode=SAME_STEP")
        self.venv = venv
        super().__init__(venv.num_envs, venv.single_observation_space, venv.single_action_space)
        self._actions: np.ndarray | None = None
        self._returns = np.zeros(venv.num_envs)  # float64 sums, as Python's floats
        self._lengths = np.zeros(venv.num_envs, dtype=np.int64)
        self._start = time.time()

    def reset(self) -> np.ndarray:
        """Reset all envs, as ``DummyVecEnv``: the seeds and options set before, once."""
        # As DummyVecEnv: an env's options only where they are not empty.
        options = [opts if opts else None for opts in self._options]
        obs, self.reset_infos = self.venv._reset_arms(self._seeds, options)
        self._reset_seeds()
        self._reset_options()
        self._returns[:] = 0.0
        self._lengths[:] = 0
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        """Remember the actions for :meth:`step_wait`."""
        self._actions = np.asarray(actions)

    def step_wait(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[dict[str, Any]]]:
        """Step all envs; ended episodes are reset at once (SB3 convention).

        Builds SB3's per-env info dicts straight from the vector env's arrays (its Gymnasium
        ``info`` is not needed here).
        """
        venv = self.venv
        r = venv._advance(self._actions)
        obs, rewards = r.obs, r.rewards
        dones = r.terminated | r.truncated
        # One list per entry (_FLOAT_KEYS, _FLAG_KEYS, then the violations), one item per arm:
        # whole blocks to lists, then rows picked (cheaper than numpy's fancy index first). The
        # dicts are literals, cheaper than dict(zip(keys, values)) per arm (docs/speed.md).
        fl, flags = r.fl.tolist(), r.flags.tolist()
        cost, speed, force, dist = _FLOAT_ROWS(fl)
        success, unstable = _FLAG_ROWS(flags)
        infos = [
            {"cost": c, "ee_speed_max": s, "force_max": f, "distance": d, "is_success": ok,
             "sim_unstable": u, "violations": {"speed": vs, "force": vf, "joint_limit": vl,
                                               "contact": vc, "invalid_action": vi}}
            for c, s, f, d, ok, u, vs, vf, vl, vc, vi in zip(
                cost, speed, force, dist, success, unstable, *r.ints.tolist(), strict=True
            )
        ]  # fmt: skip
        self._returns += rewards
        self._lengths += 1
        if np.count_nonzero(dones):
            final_obs, reset_infos = venv._reset_done(dones, obs)
            for i in np.flatnonzero(dones):
                self.reset_infos[i] = reset_infos[i]  # as DummyVecEnv at its resets
                d = infos[i]
                d["terminal_observation"] = final_obs[i]
                d["TimeLimit.truncated"] = bool(r.truncated[i] and not r.terminated[i])
                d["episode"] = {"r": round(float(self._returns[i]), 6),
                                "l": int(self._lengths[i]),
                                "t": round(time.time() - self._start, 6)}  # fmt: skip
                self._returns[i], self._lengths[i] = 0.0, 0
        return obs, rewards.astype(np.float32), dones, infos

    def get_images(self) -> Sequence[np.ndarray | None]:
        """One frame per arm (``render_mode="rgb_array"``).

        For SB3's ``render``, which tiles them, and ``VecVideoRecorder``. As SB3's
        ``DummyVecEnv``: a warning and ``None`` for each arm without that render
        mode.
        """
        if self.render_mode != "rgb_array":
            warnings.warn(
                f"The render mode is {self.render_mode}, but this method assumes it is "
                "`rgb_array` to obtain images.",
                stacklevel=2,
            )
            return [None] * self.num_envs
        return list(self.venv.render())

    def close(self) -> None:
        """Close the vector env."""
        self.venv.close()

    def _targets(self, indices: VecEnvIndices) -> list[Any]:
        return [self.venv.envs[i] for i in self._get_indices(indices)]

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        """Attribute of the single envs."""
        return [getattr(env, attr_name) for env in self._targets(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        """Set an attribute of the single envs."""
        for env in self._targets(indices):
            setattr(env, attr_name, value)

    def env_method(
        self, method_name: str, *method_args: Any, indices: VecEnvIndices = None, **kwargs: Any
    ) -> list[Any]:
        """Call a method of the single envs."""
        return [getattr(env, method_name)(*method_args, **kwargs) for env in self._targets(indices)]

    def env_is_wrapped(self, wrapper_class: type, indices: VecEnvIndices = None) -> list[bool]:
        """True for SB3's ``Monitor`` and its base classes, False for any other wrapper.

        This adapter reports Monitor's ``info["episode"]``. SB3 asks this to know whether that
        entry exists: ``evaluate_policy`` then takes the episodes' returns and lengths from it,
        as from ``Monitor``-wrapped single envs.
        """
        wrapped = isinstance(wrapper_class, type) and issubclass(Monitor, wrapper_class)
        return [wrapped for _ in self._get_indices(indices)]


def make_sb3_vec_env(num_envs: int, **env_kwargs: Any) -> SB3VecEnv:
    """An :class:`SB3VecEnv` of ``num_envs`` arms (``env_kwargs`` as for ``gym.make``)."""
    return SB3VecEnv(
        VBPSMCArmVectorEnv(num_envs, autoreset_mode=AutoresetMode.SAME_STEP, **env_kwargs)
    )
