"""rl-zoo3 trains PPO on ``VBPSMCArm-v0`` from ``train/hyperparams/ppo.yml``, as its header says.

One rollout (2048 steps: 8 envs x 256), in a subprocess, offline, headless, without evaluation;
then the log folder rl-zoo3 writes is checked and its model loaded.
"""

from __future__ import annotations

import csv
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
ENV_ID = "VBPSMCArm-v0"
STEPS = 2048
N_ENVS = 8  # the file's n_envs


@pytest.fixture(scope="module")
def trained(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, subprocess.CompletedProcess]:
    logs = tmp_path_factory.mktemp("zoo")
    argv = [sys.executable, "-m", "rl_zoo3.train", "--algo", "ppo", "--gym-packages", "vbpsmc_gym",
            "--env", ENV_ID, "-conf", str(ROOT / "train" / "hyperparams" / "ppo.yml"),
            "-n", str(STEPS), "--eval-freq", "-1", "--save-freq", "-1", "--seed", "0",
            "--device", "cpu", "--num-threads", "1", "--vec-env", "dummy",
            "--log-folder", str(logs)]  # fmt: skip
    # Offline: the Hugging Face hub (rl-zoo3 imports its client) and W&B (not tracked) stay off.
    env = {**os.environ, "MUJOCO_GL": "egl", "OMP_NUM_THREADS": "1", "HF_HUB_OFFLINE": "1",
           "WANDB_MODE": "disabled"}  # fmt: skip
    done = subprocess.run(argv, cwd=logs, env=env, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    return logs, done


def test_rl_zoo3_writes_the_model_and_its_run_folder(trained: tuple) -> None:
    logs, done = trained
    # rl-zoo3's layout: <log folder>/<algo>/<env>_<run id>/, the model zip and the monitor
    # files there, the hyperparameters and VecNormalize statistics one folder below.
    run = logs / "ppo" / f"{ENV_ID}_1"
    assert [p.name for p in (logs / "ppo").iterdir()] == [run.name]
    assert (run / f"{ENV_ID}.zip").is_file()
    params = run / ENV_ID
    assert {"args.yml", "config.yml", "vecnormalize.pkl"} <= {p.name for p in params.iterdir()}
    assert "n_steps" in (params / "config.yml").read_text()
    monitors = sorted(run.glob("*.monitor.csv"))
    assert len(monitors) == N_ENVS
    for path in monitors:  # 256 steps per env: one whole episode (200 steps) each
        with path.open() as fh:
            next(fh)  # the monitor's JSON header
            episodes = list(csv.DictReader(fh))
        assert len(episodes) == 1 and int(episodes[0]["l"]) == 200
    assert f"Log path: {run}" in done.stdout
    assert not (run / "vecnormalize.pkl").exists()  # (not beside the zip, as train/ppo.py's)


def test_compare_applies_the_zoo_runs_normalisation(trained: tuple) -> None:
    import gymnasium as gym

    from vbpsmc_gym import compare

    logs, _ = trained
    env = gym.make(ENV_ID)
    policy = compare._Policy(str(logs / "ppo" / f"{ENV_ID}_1" / f"{ENV_ID}.zip"), env, 0)
    assert policy.norm is not None and policy.norm.obs_rms.count > STEPS
    env.close()


def test_the_zoo_model_acts_on_the_env(trained: tuple) -> None:
    import gymnasium as gym
    from stable_baselines3 import PPO

    import vbpsmc_gym  # noqa: F401

    logs, _ = trained
    run = logs / "ppo" / f"{ENV_ID}_1"
    model = PPO.load(run / f"{ENV_ID}.zip", device="cpu")
    assert model.num_timesteps == STEPS
    env = gym.make(ENV_ID)
    obs, _ = env.reset(seed=0)
    action, _ = model.predict(obs, deterministic=True)
    assert action.shape == env.action_space.shape and np.all(np.isfinite(action))
    env.close()
