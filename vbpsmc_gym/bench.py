"""Speed of the 1 kHz servo loop relative to raw MuJoCo physics.

``python -m vbpsmc_gym.bench`` times, in one run on the same model:

1. ``env.step`` of ``VBPSMCArm-v0`` (``n_substeps`` servo ticks) against raw
   ``mujoco.mj_step(model, data, nstep=n_substeps)``, for every servo and space;
2. the same for 10, 20 and 50 substeps per step (``control_dt`` 0.01, 0.02, 0.05 s);
3. the native vector env of N = 1, 4, 16, 64 arms (time per arm and step) against MuJoCo's
   multithreaded ``mujoco.batch.Batch`` stepping the same N arms (``nstep=20``).

Timings are the best of ``--repeats`` blocks of ``--steps`` calls each, which filters out
scheduler noise; ``--json`` writes every row.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import gymnasium as gym
import mujoco
import numpy as np

import vbpsmc_gym  # noqa: F401  (registers the env)
from vbpsmc_gym.envs import VBPSMCArmEnv


def _best_time(fn, steps: int, repeats: int) -> float:
    best = np.inf
    for _ in range(repeats):
        start = time.perf_counter()
        fn(steps)
        best = min(best, (time.perf_counter() - start) / steps)
    return best


def measure(
    servo: str, space: str, steps: int = 2000, repeats: int = 5, wrapped: bool = False
) -> dict[str, float]:
    """Time one configuration; returns seconds per step and the ratio to raw physics."""
    env = gym.make("VBPSMCArm-v0", servo=servo, space=space) if wrapped else None
    base = env.unwrapped if env is not None else VBPSMCArmEnv(servo=servo, space=space)
    stepper = env if env is not None else base
    stepper.reset(seed=0)
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, (50, 2)).astype(np.float32)

    def run_env(n: int) -> None:
        for i in range(n):
            _, _, term, trunc, _ = stepper.step(actions[(i // 25) % 50])
            if term or trunc:
                stepper.reset()

    model = base.model
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, 0)
    nsub = base.n_substeps

    def run_raw(n: int) -> None:
        for _ in range(n):
            mujoco.mj_step(model, data, nstep=nsub)

    run_env(200)  # warm-up: numba kernels loaded, caches hot
    run_raw(200)
    t_env = _best_time(run_env, steps, repeats)
    t_raw = _best_time(run_raw, steps, repeats)
    return {"env_step_us": t_env * 1e6, "raw_mj_step_us": t_raw * 1e6, "ratio": t_env / t_raw}


def measure_substeps(nsub: int, steps: int, repeats: int) -> dict[str, float]:
    """VB-PSMC in task space with ``nsub`` ticks per env step, against ``mj_step(nstep=nsub)``."""
    env = VBPSMCArmEnv(control_dt=nsub * 0.001)
    env.reset(seed=0)
    actions = np.random.default_rng(0).uniform(-1, 1, (50, 2)).astype(np.float32)

    def run_env(n: int) -> None:
        for i in range(n):
            env.step(actions[(i // 25) % 50])

    data = mujoco.MjData(env.model)
    mujoco.mj_resetDataKeyframe(env.model, data, 0)

    def run_raw(n: int) -> None:
        for _ in range(n):
            mujoco.mj_step(env.model, data, nstep=nsub)

    run_env(100)
    run_raw(100)
    t_env, t_raw = _best_time(run_env, steps, repeats), _best_time(run_raw, steps, repeats)
    return {"env_step_us": t_env * 1e6, "raw_mj_step_us": t_raw * 1e6, "ratio": t_env / t_raw}


def measure_vector(n_envs: int, steps: int, repeats: int) -> dict[str, float]:
    """The native vector env of ``n_envs`` arms against ``mujoco.batch.Batch`` (per arm)."""
    from mujoco import batch

    from vbpsmc_gym.envs.vector import VBPSMCArmVectorEnv

    venv = VBPSMCArmVectorEnv(n_envs)
    venv.reset(seed=0)
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, (50, n_envs, 2)).astype(np.float32)

    def run_env(n: int) -> None:
        for i in range(n):
            venv.step(actions[(i // 25) % 50])

    b = batch.Batch(venv.envs[0].model, nsim=n_envs)
    b.reset(keyframe=0)

    def run_raw(n: int) -> None:
        for _ in range(n):
            b.step(nstep=20)

    run_env(50)
    run_raw(50)
    t_env = _best_time(run_env, steps, repeats) / n_envs
    t_raw = _best_time(run_raw, steps, repeats) / n_envs
    return {"env_step_us_per_arm": t_env * 1e6, "batch_step_us_per_arm": t_raw * 1e6,
            "ratio": t_env / t_raw}  # fmt: skip


def main(argv: list[str] | None = None) -> None:
    """Print (and optionally save) the table of env-step / raw-physics ratios."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=2000, help="env steps per timing block")
    parser.add_argument("--repeats", type=int, default=5, help="timing blocks (best is kept)")
    parser.add_argument("--servos", nargs="+", default=["vbpsmc", "psmc", "pid"])
    parser.add_argument("--spaces", nargs="+", default=["task", "joint"])
    parser.add_argument("--substeps", nargs="+", type=int, default=[10, 20, 50])
    parser.add_argument("--num-envs", nargs="+", type=int, default=[1, 4, 16, 64])
    parser.add_argument("--json", type=Path, default=None, help="write the results here")
    args = parser.parse_args(argv)

    rows = []
    print(f"{'servo':8} {'space':6} {'env':>8} {'env.step':>10} {'mj_step x20':>12} {'ratio':>6}")
    for space in args.spaces:
        for servo in args.servos:
            for wrapped in (False, True):
                r = measure(servo, space, args.steps, args.repeats, wrapped)
                label = "make" if wrapped else "raw"
                rows.append({"table": "single", "servo": servo, "space": space, "env": label,
                             **r})  # fmt: skip
                print(
                    f"{servo:8} {space:6} {label:>8} {r['env_step_us']:8.1f}us "
                    f"{r['raw_mj_step_us']:10.1f}us {r['ratio']:6.2f}"
                )
    print(
        "raw = VBPSMCArmEnv.step; make = gym.make(...) with Gymnasium's TimeLimit, "
        "OrderEnforcing and PassiveEnvChecker wrappers."
    )
    print(f"\n{'substeps':>8} {'env.step':>10} {'mj_step xN':>11} {'ratio':>6}  (vbpsmc, task)")
    for nsub in args.substeps:
        r = measure_substeps(nsub, args.steps, args.repeats)
        rows.append({"table": "substeps", "substeps": nsub, **r})
        print(f"{nsub:8d} {r['env_step_us']:8.1f}us {r['raw_mj_step_us']:9.1f}us {r['ratio']:6.2f}")
    print(f"\n{'N arms':>6} {'vector env':>12} {'Batch x20':>11} {'ratio':>6}  (per arm and step)")
    for n_envs in args.num_envs:
        r = measure_vector(n_envs, max(20, args.steps // n_envs), args.repeats)
        rows.append({"table": "vector", "num_envs": n_envs, **r})
        print(f"{n_envs:6d} {r['env_step_us_per_arm']:10.1f}us "
              f"{r['batch_step_us_per_arm']:9.1f}us {r['ratio']:6.2f}")  # fmt: skip
    if args.json is not None:
        args.json.write_text(json.dumps(rows, indent=2))


if __name__ == "__main__":
    main()
