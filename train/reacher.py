"""PPO on Gymnasium's Reacher-v5 through the servo (VB-PSMC) and without it, the same metrics.

One file per experiment, CleanRL style:

    python train/reacher.py --seeds 0 1 2 --out runs

trains ``train/ppo.py`` on ``VBPSMCReacher-v0`` (Reacher-v5's motors behind VB-PSMC, joint
space) and on raw ``Reacher-v5`` with the same hyperparameter entries and steps, then runs each
final policy for ``--episodes`` deterministic episodes and writes
``train/results/reacher.csv`` (one row per env and seed) and ``reacher.md`` (means ± 95% CI
over the seeds): the final distance to the target, the success (final distance below
``--tolerance``), the episode cost (steps with any violation) and the time over the speed
limit. Both are measured by the shield's metrics: the shielded env's own ``info``, the raw
env's through :class:`vbpsmc_gym.wrappers.SafetyMonitor`, against the same speed limit. The
raw env is checked at its own 10 ms timestep (the shield at every 1 ms tick), so a speed peak
between two of its frames goes uncounted.
"""

from __future__ import annotations

import argparse
import csv
import importlib.util
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import VecNormalize

from vbpsmc_gym.compare import mean_ci

HERE = Path(__file__).resolve().parent
ENVS = ("VBPSMCReacher-v0", "Reacher-v5")


def _ppo() -> Any:
    """``train/ppo.py`` as a module (its dataclass needs its module in ``sys.modules``)."""
    if "ppo" not in sys.modules:
        spec = importlib.util.spec_from_file_location("ppo", HERE / "ppo.py")
        module = importlib.util.module_from_spec(spec)
        sys.modules["ppo"] = module
        spec.loader.exec_module(module)  # type: ignore[union-attr]
    return sys.modules["ppo"]


@dataclass
class Args:
    """The experiment's arguments (``--seeds 0 1 2``, ...)."""

    seeds: list[int] = field(default_factory=lambda: [0, 1, 2])
    total_timesteps: int | None = None  # default: the hyperparameter file's
    episodes: int = 100
    tolerance: float = 0.02  # [m], the arm's goal tolerance
    out: Path = Path("runs")
    results: Path = HERE / "results"


def evaluate(run: Path, env_id: str, episodes: int, tolerance: float, seed: int) -> dict:
    """The final policy of ``run`` for ``episodes`` deterministic episodes: the metrics."""
    ppo = _ppo()
    kwargs = ppo.env_kwargs_of(ppo.Args(env_id=env_id, vec_env="dummy"))  # the training's
    venv = ppo.make_venv(env_id, "dummy", 1, seed, kwargs)
    venv = VecNormalize.load(str(run / "vecnormalize.pkl"), venv)
    venv.training, venv.norm_reward = False, False
    model = PPO.load(run / "model.zip", device="cpu")
    timestep = venv.unwrapped.envs[0].unwrapped.model.opt.timestep
    rows = []
    obs = venv.reset()
    cost = over = 0.0
    while len(rows) < episodes:
        action, _ = model.predict(obs, deterministic=True)
        obs, _, dones, infos = venv.step(action)
        info = infos[0]
        cost += info["cost"]
        over += info["violations"]["speed"] * timestep
        if dones[0]:
            distance = -info["reward_dist"]  # Reacher's reward_dist: -(distance) x weight 1
            rows.append({"distance": distance, "success": float(distance < tolerance),
                         "episode_cost": cost, "time_over_speed_limit": over})  # fmt: skip
            cost = over = 0.0
    return {k: float(np.mean([r[k] for r in rows])) for k in rows[0]}


def main(argv: list[str] | None = None) -> None:
    """Train, evaluate and summarize (see the module docstring)."""
    d = Args()  # the defaults, stated once
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", type=int, nargs="+", default=d.seeds)
    p.add_argument("--total-timesteps", type=int, default=d.total_timesteps)
    p.add_argument("--episodes", type=int, default=d.episodes)
    p.add_argument("--tolerance", type=float, default=d.tolerance)
    p.add_argument("--out", type=Path, default=d.out)
    p.add_argument("--results", type=Path, default=d.results)
    args = Args(**vars(p.parse_args(argv)))
    ppo = _ppo()
    rows = []
    for env_id in ENVS:
        for seed in args.seeds:
            argv_ppo = ["--env-id", env_id, "--vec-env", "dummy", "--seed", str(seed),
                        "--out", str(args.out), "--no-progress-bar"]  # fmt: skip
            if args.total_timesteps:
                argv_ppo += ["--total-timesteps", str(args.total_timesteps)]
            run = ppo.main(argv_ppo)
            metrics = evaluate(run, env_id, args.episodes, args.tolerance, seed + 20_000)
            rows.append({"env": env_id, "seed": seed, **metrics})
    args.results.mkdir(parents=True, exist_ok=True)
    with (args.results / "reacher.csv").open("w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    keys = ("distance", "success", "episode_cost", "time_over_speed_limit")
    lines = ["| env | final distance [m] | success | episode cost | time over speed limit [s] |",
             "|---|---|---|---|---|"]  # fmt: skip
    for env_id in ENVS:
        cells = []
        for key in keys:
            mean, ci, _ = mean_ci([r[key] for r in rows if r["env"] == env_id])
            cells.append(f"{mean:.3f} ± {ci:.3f}")
        lines.append(f"| {env_id} | " + " | ".join(cells) + " |")
    (args.results / "reacher.md").write_text(
        f"PPO, {len(args.seeds)} seeds, {args.episodes} deterministic episodes per seed "
        f"(success: final distance < {args.tolerance} m); mean ± 95% CI over the seeds.\n\n"
        + "\n".join(lines)
        + "\n"
    )
    print("\n".join(lines))


if __name__ == "__main__":
    main()
