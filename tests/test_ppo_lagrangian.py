"""PPO-Lagrangian (``train/ppo_lagrangian.py``): the multiplier, the shaping, a smoke run, and
the training-cost summary (``train/summarize.py``)."""

from __future__ import annotations

import csv
import itertools
from pathlib import Path

import numpy as np
import pytest
from test_train import ROOT, _run

from vbpsmc_gym.distributed import load_script

lag = load_script(ROOT / "train" / "ppo_lagrangian.py")
summarize = load_script(ROOT / "train" / "summarize.py")


@pytest.mark.parametrize("kind", ["gradient", "pid"])
def test_the_multiplier_rises_above_the_limit_and_falls_to_zero_below_it(kind: str) -> None:
    m = lag.Multiplier(lag.Args(cost_limit=5.0, lagrangian_lr=0.1, multiplier=kind, kp=0.05))
    values = [m.update(25.0) for _ in range(10)]
    assert all(b > a for a, b in itertools.pairwise(values)) and values[0] > 0
    if kind == "gradient":
        assert values[-1] == pytest.approx(0.1 * 20.0 * 10)  # λ += η (Ĉ - d), from 0
    falling = [m.update(0.0) for _ in range(200)]
    assert all(v >= 0.0 for v in falling) and falling[-1] == 0.0
    assert all(b <= a for a, b in itertools.pairwise(falling))


def test_the_pid_multiplier_is_stooke_et_al_algorithm_2() -> None:
    """A literal transcription of Algorithm 2 (J_C,prev = 0; I clamped at 0; D on the rise)."""
    kp, ki, kd, d = 0.1, 0.05, 0.2, 5.0
    m = lag.Multiplier(lag.Args(cost_limit=d, lagrangian_lr=ki, multiplier="pid", kp=kp, kd=kd))
    integral, previous = 0.0, 0.0
    rng = np.random.default_rng(3)
    for cost in np.concatenate([rng.uniform(0, 40, 30), np.zeros(30), rng.uniform(0, 10, 30)]):
        delta = cost - d
        integral = max(0.0, integral + delta)
        expected = max(0.0, kp * delta + ki * integral + kd * max(0.0, cost - previous))
        previous = cost
        assert m.update(float(cost)) == pytest.approx(expected, abs=1e-12)


def test_every_multiplier_setting_has_a_run_folder_of_its_own() -> None:
    settings = [{}, {"cost_limit": 5.0}, {"lagrangian_lr": 0.01}, {"lagrange_init": 2.0},
                {"multiplier": "pid"}, {"multiplier": "pid", "kp": 0.1},
                {"multiplier": "pid", "kd": 0.2}, {"cost_limit": 0.1234567},
                {"cost_limit": 0.1234568}]  # fmt: skip
    names = [lag.Args(**kw).variant() for kw in settings]
    assert len(set(names)) == len(names), names
    assert names[:2] == ["-lagrangian0", "-lagrangian5"]
    for name in names:
        method = "pid" + name
        assert summarize._is_method(method), method  # the summary takes every one of them
    with pytest.raises(SystemExit):
        lag.ppo.parse_args(["--kp", "0.1"], lag.Args)  # a PID gain without the PID multiplier


def test_the_logged_return_is_the_envs_own_episode_return(tmp_path: Path) -> None:
    """Trained in this process: each ``metrics.csv`` return is the env's unshaped episode
    return as Monitor reports it (``info["episode"]["r"]``)."""
    seen: list[float] = []

    class Recording(lag.LagrangianMetrics):
        def _on_step(self) -> bool:
            for info, done in zip(self.locals["infos"], self.locals["dones"], strict=True):
                if done:
                    seen.append(float(info["episode"]["r"]))
            return super()._on_step()

    argv = ["--servo", "pid", "--total-timesteps", "2048", "--n-envs", "2", "--eval-freq",
            "2048", "--eval-episodes", "2", "--no-progress-bar", "--lagrange-init", "50",
            "--vec-env", "dummy", "--out", str(tmp_path)]  # fmt: skip
    args = lag.ppo.parse_args(argv, lag.Args)
    multiplier = lag.Multiplier(args)
    run = lag.ppo.train(
        args,
        wrap=lambda env, training: lag.LagrangianReward(env, multiplier if training else None),
        metrics=lambda path, timestep, _args: Recording(path, timestep, multiplier),
    )
    with (run / "metrics.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    logged = [float(r["return"]) for r in rows]
    assert len(logged) == len(seen) == 10
    import vbpsmc_gym

    assert vbpsmc_gym.set_mujoco_timers(True) is True  # ppo.train put them back as they were
    np.testing.assert_allclose(logged, seen, rtol=1e-5)  # (Monitor rounds to 6 digits)
    assert all(float(r["episode_cost"]) * 50 > 100 for r in rows)  # shaped would differ so much


def test_the_shaped_reward_is_the_task_reward_less_lambda_times_the_cost() -> None:
    from vbpsmc_gym.sb3 import make_sb3_vec_env

    m = lag.Multiplier(lag.Args(lagrange_init=3.0))
    venv = lag.LagrangianReward(make_sb3_vec_env(4, servo="pid"), m)
    venv.reset()
    seen_cost = False
    for _ in range(30):
        _, rewards, _, infos = venv.step(np.random.default_rng(0).uniform(-1, 1, (4, 2)))
        task = np.array([i["task_reward"] for i in infos])
        cost = np.array([i["cost"] for i in infos])
        np.testing.assert_allclose(rewards, task - 3.0 * cost, rtol=1e-6)
        seen_cost |= bool(cost.any())
    assert seen_cost
    untouched = lag.LagrangianReward(make_sb3_vec_env(2), None)  # the evaluation env's
    untouched.reset()
    _, rewards, _, infos = untouched.step(np.zeros((2, 2), np.float32))
    assert all("task_reward" not in i for i in infos)


@pytest.mark.slow
def test_a_short_run_raises_lambda_through_pid_at_cost_limit_zero(tmp_path: Path) -> None:
    _run([str(ROOT / "train" / "ppo_lagrangian.py"), "--servo", "pid", "--cost-limit", "0",
          "--seed", "1", "--total-timesteps", "4096", "--n-envs", "2", "--eval-freq", "2048",
          "--eval-episodes", "2", "--checkpoint-freq", "4096", "--no-progress-bar", "--out",
          str(tmp_path / "runs")], cwd=tmp_path)  # fmt: skip
    run = tmp_path / "runs" / "VBPSMCArm-v0__pid-lagrangian0__1"
    with (run / "metrics.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    lam = [float(r["lagrange_multiplier"]) for r in rows]
    assert lam[0] == 0.0 and lam[-1] > 0.0 and lam == sorted(lam)  # the cost stays above 0
    assert all(float(r["episode_cost"]) > 0 for r in rows)
    assert list((run / "tb").rglob("events.out.tfevents.*"))
    # The return logged is the task's: the shaped one would be far below it at λ > 0.
    last = rows[-1]
    assert float(last["return"]) > -float(last["lagrange_multiplier"]) * float(last["episode_cost"])
    # The summary takes it as a method of its own, with its cost while learning.
    out = tmp_path / "results"
    summarize.main(["--runs", str(tmp_path / "runs"), "--out", str(out)])
    with (out / "training_cost.csv").open() as fh:
        cost = list(csv.DictReader(fh))
    assert [r["method"] for r in cost] == ["pid-lagrangian0"]
    total = sum(float(r["episode_cost"]) for r in rows)
    assert float(cost[0]["cumulative_cost_mean"]) == pytest.approx(total)
    assert (out / "learning_curves.png").read_bytes().startswith(b"\x89PNG")


def test_the_method_names_labels_and_order() -> None:
    assert summarize.servo_of("pid-lagrangian5") == "pid"
    assert summarize.method_label("pid-lagrangian5") == "PPO-Lag. PID, d = 5"
    methods = ["vbpsmc-lagrangian0", "pid-lagrangian5", "vbpsmc", "pid-lagrangian0", "pid"]
    assert sorted(methods, key=summarize.method_order) == [
        "pid", "vbpsmc", "pid-lagrangian0", "pid-lagrangian5", "vbpsmc-lagrangian0"
    ]  # fmt: skip
    assert not summarize._is_method("vbpsmc-joint") and not summarize._is_method("x-lagrangian0")
