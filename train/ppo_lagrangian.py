"""PPO-Lagrangian on VBPSMCArm-v0: constrained RL, the standard alternative to a shield.

One readable file, CleanRL style, on ``train/ppo.py``'s pieces (its arguments, envs,
hyperparameters, evaluation and metrics):

    python train/ppo_lagrangian.py --servo pid --seed 0 --cost-limit 0

The agent maximises the return of the shaped reward ``r(t) - λ c(t)``, ``c(t)`` the env's
``info["cost"]`` (1 for a step with any safety violation), and the multiplier ``λ >= 0`` is
updated after every rollout from ``Ĉ``, the mean episode cost of the episodes that ended in
it (no episode ended: no update), against the limit ``d`` (``--cost-limit``, steps per
episode):

* ``--multiplier gradient`` (default): gradient ascent on the Lagrangian's dual,
  ``λ ← max(0, λ + η (Ĉ - d))``, ``η`` = ``--lagrangian-lr``;
* ``--multiplier pid``: the PID Lagrangian of Stooke, Achiam & Abbeel (ICML 2020,
  Algorithm 2): with ``e = Ĉ - d``, ``I ← max(0, I + e)``, ``D = max(0, Ĉ - Ĉ_prev)``,
  ``λ = max(0, K_p e + K_i I + K_d D)`` (``--kp``, ``--lagrangian-lr`` as ``K_i``, ``--kd``).

The shaping sits below the reward normalisation (``VecNormalize``), so that the penalty is on
the reward's own scale. The run folder is ``ppo.py``'s, named
``{env}__{servo}-lagrangian{d}__{seed}`` (then ``-pid`` and every multiplier setting that is
not the default, e.g. ``pid-lagrangian0-lr0.01``); its ``metrics.csv`` has
``lagrange_multiplier`` (the ``λ`` of the episode's end) beside ``episode_cost``, its ``return`` is
the task's (unshaped), and TensorBoard logs ``lagrangian/lambda`` and
``lagrangian/rollout_episode_cost``. ``train/evaluate.py`` and the comparison load its policy
like any other.
"""

from __future__ import annotations

import argparse
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3.common.vec_env import VecEnvWrapper

from vbpsmc_gym.distributed import load_script

HERE = Path(__file__).resolve().parent


ppo = load_script(HERE / "ppo.py")  # (its dataclass needs its module in sys.modules)
MULTIPLIERS = ("gradient", "pid")


@dataclass
class Args(ppo.Args):
    cost_limit: float = 0.0
    """The episode cost the agent may incur (d), in steps with a violation per episode."""
    lagrangian_lr: float = 0.05
    """The multiplier's step size (η; the PID Lagrangian's K_i)."""
    lagrange_init: float = 0.0
    """λ at the start of training."""
    multiplier: str = "gradient"
    """gradient (λ ← max(0, λ + η (Ĉ - d))) or pid (Stooke et al. 2020)."""
    kp: float = 0.0
    """The PID Lagrangian's proportional gain K_p."""
    kd: float = 0.0
    """The PID Lagrangian's derivative gain K_d (on the cost's rise)."""

    def check(self, parser: argparse.ArgumentParser) -> None:
        """A parser error for a multiplier's argument that does not fit."""
        if self.multiplier not in MULTIPLIERS:
            parser.error(f"--multiplier must be one of {MULTIPLIERS}, got {self.multiplier!r}")
        for name in ("cost_limit", "lagrangian_lr", "lagrange_init", "kp", "kd"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                parser.error(f"--{name.replace('_', '-')} must be a finite number >= 0")
        if self.multiplier == "gradient" and (self.kp or self.kd):
            parser.error("--kp and --kd are the PID Lagrangian's: give --multiplier pid")

    def variant(self) -> str:
        """``-lagrangian{d}``, then ``-pid`` and every multiplier setting that is not the
        default (``-lr0.01``, ``-init2``, ``-kp0.1``, ``-kd0.2``): one folder per setting."""
        name = f"-lagrangian{_number(self.cost_limit)}"
        if self.multiplier == "pid":
            name += "-pid"
        for tag, field_name in (("lr", "lagrangian_lr"), ("init", "lagrange_init"),
                                ("kp", "kp"), ("kd", "kd")):  # fmt: skip
            value = getattr(self, field_name)
            if value != type(self).__dataclass_fields__[field_name].default:
                name += f"-{tag}{_number(value)}"
        return name


def _number(value: float) -> str:
    """``value`` in a run's name: as short as it is exact (``0``, ``5``, ``0.05``, ``1e-05``)."""
    return repr(float(value)).removesuffix(".0")


class Multiplier:
    """The Lagrange multiplier ``λ`` and its update from a rollout's mean episode cost."""

    def __init__(self, args: Args) -> None:
        self.kind, self.limit = args.multiplier, args.cost_limit
        self.lr, self.kp, self.kd = args.lagrangian_lr, args.kp, args.kd
        self.value = args.lagrange_init
        self.integral = args.lagrange_init / args.lagrangian_lr if args.lagrangian_lr else 0.0
        self.previous = 0.0  # Stooke et al.'s J_C,prev: the first rise is the first cost

    def update(self, episode_cost: float) -> float:
        """One update from ``Ĉ`` (module docstring); returns the new ``λ``."""
        error = episode_cost - self.limit
        if self.kind == "gradient":
            self.value = max(0.0, self.value + self.lr * error)
        else:
            self.integral = max(0.0, self.integral + error)
            rise = max(0.0, episode_cost - self.previous)
            self.value = max(0.0, self.kp * error + self.lr * self.integral + self.kd * rise)
        self.previous = episode_cost
        return self.value


class LagrangianReward(VecEnvWrapper):
    """The training env's rewards shaped to ``r - λ c``; each ``info["task_reward"]`` is ``r``.

    Example:
        >>> from vbpsmc_gym.sb3 import make_sb3_vec_env
        >>> venv = make_sb3_vec_env(2)
        >>> shaped = LagrangianReward(venv, Multiplier(Args(lagrange_init=2.0)))
        >>> _ = shaped.reset()
        >>> _, rewards, _, infos = shaped.step(np.zeros((2, 2), np.float32))
        >>> bool(np.allclose(rewards, [i["task_reward"] - 2.0 * i["cost"] for i in infos]))
        True
    """

    def __init__(self, venv: Any, multiplier: Multiplier | None) -> None:
        super().__init__(venv)
        #: ``None``: the rewards as they are (the evaluation env's, for the same chain).
        self.multiplier = multiplier

    def reset(self) -> Any:
        return self.venv.reset()

    def step_wait(self) -> Any:
        obs, rewards, dones, infos = self.venv.step_wait()
        if self.multiplier is None:
            return obs, rewards, dones, infos
        lam = self.multiplier.value
        shaped = np.array(rewards, dtype=np.float64, copy=True)
        for i, info in enumerate(infos):
            info["task_reward"] = float(rewards[i])
            shaped[i] -= lam * float(info["cost"])
        return obs, shaped.astype(np.asarray(rewards).dtype), dones, infos


class LagrangianMetrics(ppo.SafetyMetricsCallback):
    """``ppo.py``'s metrics, plus ``λ`` per episode and its update after every rollout."""

    def __init__(self, csv_path: Path, timestep: float, multiplier: Multiplier) -> None:
        super().__init__(csv_path, timestep)
        self.multiplier = multiplier
        self._ended = 0  # the rows (episodes) when the rollout began

    def episode_extras(self) -> dict[str, Any]:
        return {"lagrange_multiplier": self.multiplier.value}

    def _on_rollout_start(self) -> None:
        self._ended = len(self.rows)

    def _on_rollout_end(self) -> None:
        costs = [row["episode_cost"] for row in self.rows[self._ended :]]
        if costs:
            mean = float(np.mean(costs))
            self.logger.record("lagrangian/rollout_episode_cost", mean)
            self.multiplier.update(mean)
        self.logger.record("lagrangian/lambda", self.multiplier.value)


def main(argv: list[str] | None = None) -> Path:
    """Train (see the module docstring); returns the run folder."""
    args = ppo.parse_args(argv, Args, __doc__.splitlines()[0])
    multiplier = Multiplier(args)  # one for the run: the env shapes with it, the callback updates
    return ppo.train(
        args,
        wrap=lambda env, training: LagrangianReward(env, multiplier if training else None),
        metrics=lambda path, timestep, _args: LagrangianMetrics(path, timestep, multiplier),
    )


if __name__ == "__main__":
    main()
