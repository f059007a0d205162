"""Train a stable-baselines3 PPO agent on VBPSMCArm-v0 with a chosen servo in the loop.

One readable file per experiment, CleanRL style:

    python train/ppo.py --servo vbpsmc --seed 0 --total-timesteps 300000

writes ``runs/VBPSMCArm-v0__vbpsmc__0/`` with ``model.zip``, ``vecnormalize.pkl``,
``evaluations.npz`` (SB3's EvalCallback: returns, lengths and successes on a separately seeded
eval env), ``metrics.csv`` (one row per training episode: return, success, episode cost, time
over the speed limit, peak force), ``timing.json`` (throughput and the environment's share of
wall time, training and evaluation envs together, and each apart), ``checkpoints/``,
TensorBoard logs and the exact arguments (``args.json``).
Hyperparameters come from ``train/hyperparams/ppo.yml`` (rl-zoo3's format, keyed by env id).

Besides the arm, ``--env-id`` takes Gymnasium's MuJoCo envs behind the servo
(``VBPSMCReacher-v0``, ``VBPSMCPusher-v0``: ``--servo`` in joint space; ``--vec-env dummy`` or
``subproc``, the native vector env being the arm's) and the same envs without one
(``Reacher-v5``, ``Pusher-v5``, with ``vbpsmc_gym.wrappers.SafetyMonitor`` for the same safety
metrics; the run is named ``{env}__none__{seed}``).
"""

from __future__ import annotations

import argparse
import ast
import csv
import dataclasses
import inspect
import itertools
import json
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import yaml
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback, CheckpointCallback, EvalCallback
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import VecEnvWrapper, VecNormalize

import vbpsmc_gym  # registers VBPSMCArm-v0
from vbpsmc_gym.compare import check_env_kwargs
from vbpsmc_gym.envs.arm import SPACES
from vbpsmc_gym.sb3 import make_sb3_vec_env
from vbpsmc_gym.servos import SERVOS

HERE = Path(__file__).resolve().parent
#: Gymnasium's MuJoCo envs behind the servo (joint space), and the same without it.
SHIELDED = ("VBPSMCReacher-v0", "VBPSMCPusher-v0")
UNSHIELDED = ("Reacher-v5", "Pusher-v5")


@dataclass
class Args:
    env_id: str = "VBPSMCArm-v0"
    """Gymnasium id of the environment."""
    servo: str = "vbpsmc"
    """Servo in the loop: pid, psmc or vbpsmc."""
    space: str = "task"
    """Servo space: task (end-effector position) or joint (joint angles)."""
    total_timesteps: int | None = None
    """Environment steps to train for (default: n_timesteps of the hyperparameter file)."""
    n_envs: int | None = None
    """Parallel environments (default: n_envs of the hyperparameter file)."""
    seed: int = 0
    """Seed of PPO, of the training envs (seed + rank) and of the eval env (seed + 10000)."""
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    """Extra environment keywords as JSON, e.g. '{"speed_limit": 0.4}'."""
    out: Path = Path("runs")
    """Folder that receives the run folder {env}__{servo}__{seed}."""
    device: str = "cpu"
    """Torch device; an MLP policy trains fastest on the CPU."""
    hyperparams: Path = HERE / "hyperparams" / "ppo.yml"
    """rl-zoo3-style hyperparameter file."""
    eval_freq: int = 10_000
    """Evaluate every this many environment steps (in total over all envs)."""
    eval_episodes: int = 20
    """Episodes per evaluation."""
    eval_envs: int | None = None
    """Arms of the evaluation env, stepped together (default: eval_episodes, one episode each;
    SB3's evaluate_policy splits the episodes evenly over them)."""
    checkpoint_freq: int = 50_000
    """Save a checkpoint every this many environment steps."""
    progress_bar: bool = True
    """Show SB3's progress bar."""
    mujoco_timers: bool = False
    """Keep MuJoCo's profiling timers (mjData.timer). Off (the default) makes the physics about
    1.5x faster and changes no result (vbpsmc_gym.set_mujoco_timers)."""
    skip_parked_collisions: bool = True
    """Skip MuJoCo's collision detection while the obstacle is parked out of reach (the env's
    skip_parked_collisions, which also skips the constraint stage while no joint is at a limit):
    the same simulation bit for bit, ~30% less physics per step."""
    vec_env: str = "native"
    """native (vbpsmc-gym's vector env: all arms in one compiled, multithreaded call), dummy
    (SB3's DummyVecEnv: envs one after the other in this process) or subproc (one process per
    env). native and dummy train bit-identical policies; native spends less time in the env."""

    def check(self, parser: argparse.ArgumentParser) -> None:
        """A parser error for arguments of a variant's own that do not fit (none here)."""

    def variant(self) -> str:
        """What the run name adds to the servo for a variant of the algorithm (none here)."""
        return ""


def _field_docs(cls: type) -> dict[str, str]:
    """The attribute docstrings of a dataclass (the string literal after each field)."""
    tree = ast.parse(inspect.getsource(cls))
    body = tree.body[0].body  # type: ignore[attr-defined]
    docs = {}
    for node, nxt in itertools.pairwise(body):
        if isinstance(node, ast.AnnAssign) and isinstance(nxt, ast.Expr):
            docs[node.target.id] = nxt.value.value  # type: ignore[union-attr]
    return docs


def parse_args(
    argv: list[str] | None = None, cls: type[Args] = Args, description: str | None = None
) -> Any:
    """``cls`` (``Args`` or a subclass) from the command line (``--total-timesteps``, ...)."""
    parser = argparse.ArgumentParser(description=description or __doc__.splitlines()[0])
    # argparse %-formats help strings: a literal % ("~30% less") must be doubled.
    docs = {}
    for klass in reversed([k for k in cls.__mro__ if dataclasses.is_dataclass(k)]):
        docs.update({k: v.replace("%", "%%") for k, v in _field_docs(klass).items()})
    for f in dataclasses.fields(cls):
        flag = "--" + f.name.replace("_", "-")
        default = f.default if f.default is not dataclasses.MISSING else f.default_factory()
        if f.type in ("bool",):
            parser.add_argument(
                flag, action=argparse.BooleanOptionalAction, default=default, help=docs.get(f.name)
            )
            continue
        kind = {"int": int, "int | None": int, "float": float, "Path": Path,
                "dict[str, Any]": json.loads}.get(f.type, str)  # fmt: skip
        parser.add_argument(flag, type=kind, default=default, help=docs.get(f.name))
    args = cls(**vars(parser.parse_args(argv)))
    if args.servo not in SERVOS:
        parser.error(f"--servo must be one of {list(SERVOS)}")
    if args.vec_env not in ("dummy", "subproc", "native"):
        parser.error("--vec-env must be dummy, subproc or native")
    if args.space not in SPACES:
        parser.error(f"--space must be one of {list(SPACES)}")
    # Each count must be positive: 0 would silently fall back to the hyperparameter file's
    # value (n_envs, total_timesteps) or evaluate/checkpoint at every step (the frequencies).
    counts = ("n_envs", "total_timesteps", "eval_envs", "eval_freq", "eval_episodes",
              "checkpoint_freq")  # fmt: skip
    for name in counts:  # None (the first three): their defaults
        value = getattr(args, name)
        if value is not None and value < 1:
            parser.error(f"--{name.replace('_', '-')} must be a positive integer")
    # The run is named after --servo and --space: the env kwargs must not contradict them.
    check_env_kwargs(parser, args.env_kwargs, ("servo", "space"), "--servo/--space")
    if args.vec_env == "native" and args.env_id != "VBPSMCArm-v0":
        parser.error("--vec-env must be dummy or subproc for an --env-id but VBPSMCArm-v0")
    if args.env_id in SHIELDED + UNSHIELDED and args.space != "task":
        parser.error("--space must be left out for these envs (the servo runs in joint space)")
    args.check(parser)
    return args


def env_kwargs_of(args: Args) -> dict[str, Any]:
    """The keywords of every env of the run, training and evaluation."""
    if args.env_id in UNSHIELDED:
        return dict(args.env_kwargs)
    if args.env_id in SHIELDED:
        return {"servo": args.servo, **args.env_kwargs}
    return {"servo": args.servo, "space": args.space,
            "skip_parked_collisions": args.skip_parked_collisions, **args.env_kwargs}  # fmt: skip


def load_hyperparams(path: Path, env_id: str) -> dict[str, Any]:
    """The rl-zoo3-style hyperparameters of ``env_id`` (``policy_kwargs`` as a dict)."""
    hp = dict(yaml.safe_load(path.read_text())[env_id])
    kwargs = hp.get("policy_kwargs", "dict()")
    if isinstance(kwargs, str):  # rl-zoo3 writes it as a Python expression
        hp["policy_kwargs"] = eval(kwargs, {"__builtins__": {}}, {"dict": dict})
    return hp


class EnvTimer(VecEnvWrapper):
    """Measures the wall time spent inside the vectorised environment's ``step``/``reset``."""

    def __init__(self, venv: Any) -> None:
        super().__init__(venv)
        self.seconds = 0.0
        self.steps = 0

    def reset(self) -> Any:
        start = time.perf_counter()
        obs = self.venv.reset()
        self.seconds += time.perf_counter() - start
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._start = time.perf_counter()
        self.venv.step_async(actions)

    def step_wait(self) -> Any:
        out = self.venv.step_wait()
        self.seconds += time.perf_counter() - self._start
        self.steps += self.num_envs
        return out


class SafetyMetricsCallback(BaseCallback):
    """Per training episode: return, success and the safety metrics, to TensorBoard and CSV.

    Episode cost (Safety-Gymnasium: steps with any violation), time over the speed limit
    (substeps over the limit times the timestep) and the peak servo force.
    """

    def __init__(self, csv_path: Path, timestep: float, args: Args | None = None) -> None:
        super().__init__()
        self.csv_path = csv_path
        self.timestep = timestep
        self.rows: list[dict[str, Any]] = []

    def _on_training_start(self) -> None:
        n = self.training_env.num_envs
        self._cost = np.zeros(n)
        self._over = np.zeros(n)
        self._force = np.zeros(n)
        self._return = np.zeros(n)

    def _on_step(self) -> bool:
        infos, dones = self.locals["infos"], self.locals["dones"]
        rewards = (
            self.training_env.get_original_reward()
            if isinstance(self.training_env, VecNormalize)
            else self.locals["rewards"]
        )
        for i, info in enumerate(infos):
            self._cost[i] += info["cost"]
            self._over[i] += info["violations"]["speed"]
            self._force[i] = max(self._force[i], info["force_max"])
            # The env's reward (a variant's shaping keeps it there: the return is the task's).
            self._return[i] += info.get("task_reward", rewards[i])
            if dones[i]:
                row = {
                    "timesteps": self.num_timesteps,
                    "return": float(self._return[i]),
                    "success": float(info.get("is_success", False)),
                    "episode_cost": float(self._cost[i]),
                    "time_over_speed_limit": float(self._over[i] * self.timestep),
                    "max_servo_force": float(self._force[i]),
                }
                row.update(self.episode_extras())
                self.rows.append(row)
                for key in ("episode_cost", "time_over_speed_limit", "max_servo_force", "success"):
                    self.logger.record_mean(f"safety/{key}", row[key])
                self._cost[i] = self._over[i] = self._force[i] = self._return[i] = 0.0
        return True

    def episode_extras(self) -> dict[str, Any]:
        """A variant's columns of a finished episode's row (none here)."""
        return {}

    def _on_training_end(self) -> None:
        if self.rows:
            with self.csv_path.open("w", newline="") as fh:
                writer = csv.DictWriter(fh, fieldnames=list(self.rows[0]))
                writer.writeheader()
                writer.writerows(self.rows)


def make_venv(env_id: str, kind: str, n: int, seed: int, env_kwargs: dict[str, Any]) -> Any:
    """``n`` envs as an SB3 ``VecEnv`` of ``kind``: native, dummy or subproc.

    Env ``i`` is seeded ``seed + i``; each reports Monitor's ``info["episode"]``.
    """
    if kind == "native":
        venv = make_sb3_vec_env(n, **env_kwargs)  # reports info["episode"] as Monitor
        venv.seed(seed)
        return venv
    vec_cls = None
    if kind == "subproc":
        from stable_baselines3.common.vec_env import SubprocVecEnv

        vec_cls = SubprocVecEnv
    from vbpsmc_gym.wrappers import SafetyMonitor

    return make_vec_env(
        env_id,
        n_envs=n,
        seed=seed,
        env_kwargs=env_kwargs,
        vec_env_cls=vec_cls,
        # Only the arm has a success; an env without the servo is measured by SafetyMonitor.
        monitor_kwargs={"info_keywords": ("is_success",)} if env_id == "VBPSMCArm-v0" else {},
        wrapper_class=SafetyMonitor if env_id in UNSHIELDED else None,
    )


def run_name(args: Args) -> str:
    """``{env}__{servo}__{seed}``, with the space appended when it is not the default.

    ``none`` for the servo of an env without one.
    """
    servo = ("none" if args.env_id in UNSHIELDED else args.servo) + args.variant()
    if args.space != "task":
        servo += f"-{args.space}"
    return f"{args.env_id}__{servo}__{args.seed}"


def main(argv: list[str] | None = None) -> Path:
    """Train, evaluate periodically, save everything; returns the run folder."""
    return train(parse_args(argv))


def train(args: Args, wrap: Any = None, metrics: Any = SafetyMetricsCallback) -> Path:
    """The run of ``args``; returns its folder.

    For a variant of the algorithm (``train/ppo_lagrangian.py``): ``wrap(env, training)``
    wraps the training env (``training=True``) below the reward normalisation, the rewards PPO
    learns from, and the evaluation env alike (``False``: SB3 syncs the normalisation through
    wrapper chains of the same depth), and ``metrics(csv_path, timestep, args)`` is its
    per-episode callback. MuJoCo's timers (a process-wide switch) are as they were after it.
    """
    try:  # this process (subproc workers keep them)
        timers_were = vbpsmc_gym.set_mujoco_timers(args.mujoco_timers)
    except RuntimeError as err:  # pragma: no cover - a MuJoCo whose C library is not found
        print(f"warning: {err}; training with MuJoCo's timers")
        return _train(args, wrap, metrics)
    try:
        return _train(args, wrap, metrics)
    finally:
        vbpsmc_gym.set_mujoco_timers(timers_were)


def resolve(args: Args) -> tuple[dict[str, Any], dict[str, Any]]:
    """The run's settings: PPO's keywords, and all of them as ``args.json`` records them.

    From the hyperparameter file, where ``args`` leaves them out (``n_envs``,
    ``total_timesteps``); the record (``"resolved"``) also has the env's keywords.
    """
    hp = load_hyperparams(args.hyperparams, args.env_id)
    n_envs = args.n_envs or int(hp.pop("n_envs", 8))
    hp.pop("n_envs", None)
    total = args.total_timesteps or int(float(hp.pop("n_timesteps", 300_000)))
    hp.pop("n_timesteps", None)
    normalize = bool(hp.pop("normalize", False))
    policy = hp.pop("policy", "MlpPolicy")
    resolved = {
        "n_envs": n_envs,
        "total_timesteps": total,
        "normalize": normalize,
        "policy": policy,
        "eval_envs": args.eval_envs or args.eval_episodes,
        "env_kwargs": env_kwargs_of(args),
        **hp,
    }
    return hp, resolved


def _train(args: Args, wrap: Any, metrics: Any) -> Path:
    """:func:`train` with MuJoCo's timers set."""
    hp, resolved = resolve(args)
    n_envs, total = resolved["n_envs"], resolved["total_timesteps"]
    normalize, policy = resolved["normalize"], resolved["policy"]
    n_eval, env_kwargs = resolved["eval_envs"], resolved["env_kwargs"]
    run_dir = args.out / run_name(args)
    run_dir.mkdir(parents=True, exist_ok=True)
    (run_dir / "args.json").write_text(
        json.dumps({**dataclasses.asdict(args), "resolved": resolved}, indent=2, default=str)
    )
    venv = make_venv(args.env_id, args.vec_env, n_envs, args.seed, env_kwargs)
    timer = EnvTimer(venv)
    shaped = timer if wrap is None else wrap(timer, True)
    env = VecNormalize(shaped, gamma=hp.get("gamma", 0.99)) if normalize else shaped
    # All evaluation episodes at once, one per arm: the policy then runs on a batch of
    # observations per step instead of one (the default run: 67-73 s instead of 96 s). Single
    # envs in this process also for subproc: 20 processes would not pay off.
    eval_kind = "native" if args.vec_env == "native" else "dummy"
    eval_env = make_venv(args.env_id, eval_kind, n_eval, args.seed + 10_000, env_kwargs)
    # The same wrapper chain as training (SB3 syncs the normalization through it), and its time
    # is environment time too: evaluation is part of the default run.
    eval_timer = eval_env = EnvTimer(eval_env)
    if wrap is not None:
        eval_env = wrap(eval_env, False)
    if normalize:
        eval_env = VecNormalize(eval_env, training=False, norm_reward=False)

    model = PPO(
        policy,
        env,
        seed=args.seed,
        device=args.device,
        tensorboard_log=str(run_dir / "tb"),
        verbose=0,
        **hp,
    )
    timestep = gym.make(args.env_id, **env_kwargs).unwrapped.model.opt.timestep
    callbacks = [
        EvalCallback(
            eval_env,
            n_eval_episodes=args.eval_episodes,
            eval_freq=max(1, args.eval_freq // n_envs),
            log_path=str(run_dir),
            deterministic=True,
            verbose=0,
        ),
        metrics(run_dir / "metrics.csv", timestep, args),
        CheckpointCallback(
            max(1, args.checkpoint_freq // n_envs),
            str(run_dir / "checkpoints"),
            name_prefix="model",
            save_vecnormalize=normalize,
        ),
    ]
    start = time.perf_counter()
    model.learn(
        total_timesteps=total, callback=callbacks, progress_bar=args.progress_bar, tb_log_name="ppo"
    )
    wall = time.perf_counter() - start
    model.save(run_dir / "model.zip")
    if normalize:
        env.save(str(run_dir / "vecnormalize.pkl"))
    timing = {
        "wall_seconds": wall,
        "env_steps": timer.steps,
        "steps_per_second": timer.steps / wall,
        "env_seconds": timer.seconds + eval_timer.seconds,
        "env_share_of_wall_time": (timer.seconds + eval_timer.seconds) / wall,
        "train_env_seconds": timer.seconds,
        "eval_env_steps": eval_timer.steps,
        "eval_env_seconds": eval_timer.seconds,
    }
    (run_dir / "timing.json").write_text(json.dumps(timing, indent=2))
    print(json.dumps({"run": str(run_dir), **timing}, indent=2))
    env.close()
    eval_env.close()
    return run_dir


if __name__ == "__main__":
    main()
