"""Smoke test of the training pipeline: train/ppo.py, then train/evaluate.py on the result."""

from __future__ import annotations

import csv
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]


def _run(args: list[str], cwd: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "MUJOCO_GL": "egl", "OMP_NUM_THREADS": "1"}
    return subprocess.run(
        [sys.executable, *args],
        cwd=cwd,
        env=env,
        check=True,
        capture_output=True,
        text=True,
        timeout=600,
    )


@pytest.mark.slow
def test_train_then_evaluate(tmp_path: Path) -> None:
    _run(
        [
            str(ROOT / "train" / "ppo.py"),
            "--servo",
            "psmc",
            "--seed",
            "3",
            "--total-timesteps",
            "2048",
            "--n-envs",
            "2",
            "--eval-freq",
            "1024",
            "--eval-episodes",
            "2",
            "--checkpoint-freq",
            "1024",
            "--no-progress-bar",
            "--env-kwargs",
            '{"speed_limit": 0.3}',
            "--out",
            str(tmp_path / "runs"),
        ],
        cwd=tmp_path,
    )
    run = tmp_path / "runs" / "VBPSMCArm-v0__psmc__3"
    for name in (
        "model.zip",
        "vecnormalize.pkl",
        "evaluations.npz",
        "metrics.csv",
        "args.json",
        "timing.json",
    ):
        assert (run / name).is_file(), name
    assert list((run / "checkpoints").glob("model_*_steps.zip"))
    events = list((run / "tb").rglob("events.out.tfevents.*"))
    assert events
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    scalars = EventAccumulator(str(events[0].parent)).Reload().Tags()["scalars"]
    # The safety metrics beside SB3's own (docs/training.md says so).
    for tag in ("safety/episode_cost", "safety/time_over_speed_limit", "safety/max_servo_force",
                "safety/success", "rollout/ep_rew_mean"):  # fmt: skip
        assert tag in scalars, (tag, scalars)
    saved = json.loads((run / "args.json").read_text())
    assert saved["servo"] == "psmc" and saved["env_kwargs"] == {"speed_limit": 0.3}
    assert saved["resolved"]["env_kwargs"] == {
        "servo": "psmc", "space": "task", "skip_parked_collisions": True, "speed_limit": 0.3,
    }  # fmt: skip
    evals = np.load(run / "evaluations.npz")
    assert evals["timesteps"].tolist() == [1024, 2048]
    assert evals["successes"].shape == (2, 2)
    with (run / "metrics.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    # 2048 steps over 2 envs of 200-step episodes: 5 finished episodes per env.
    assert len(rows) == 10
    assert all(float(r["max_servo_force"]) <= 80 * (1 + 1e-9) for r in rows)  # PSMC bounds F
    timing = json.loads((run / "timing.json").read_text())
    assert 0 < timing["env_share_of_wall_time"] < 1 and timing["env_steps"] == 2048
    # The evaluation env's time counts too: 2 evaluations of 2 episodes of 200 steps.
    assert timing["eval_env_steps"] == 2 * 2 * 200
    assert 0 < timing["eval_env_seconds"] and 0 < timing["train_env_seconds"]
    assert timing["env_seconds"] == timing["train_env_seconds"] + timing["eval_env_seconds"]

    out = tmp_path / "eval"
    _run(
        [
            str(ROOT / "train" / "evaluate.py"),
            str(run),
            "--servos",
            "pid",
            "vbpsmc",
            "--faults",
            "none",
            "--episodes",
            "2",
            "--workers",
            "1",
            "--no-plots",
            "--out",
            str(out),
        ],
        cwd=tmp_path,
    )
    with (out / "episodes.csv").open() as fh:
        eps = list(csv.DictReader(fh))
    assert sorted({r["servo"] for r in eps}) == ["pid", "vbpsmc"] and len(eps) == 4
    assert (out / "summary.csv").is_file() and (out / "report.md").is_file()


@pytest.mark.slow
def test_native_and_dummy_vec_envs_train_the_same_policy(tmp_path: Path) -> None:
    """train/ppo.py's default (native vector env) and SB3's DummyVecEnv: the same bits.

    The same policy, episodes and evaluations (3 episodes on 3 arms at once, returns and lengths
    from the native adapter's ``info["episode"]`` and from SB3's ``Monitor``), also with MuJoCo's
    collision detection running all the time (``--no-skip-parked-collisions``).
    """
    import zipfile

    runs = []
    for vec_env, extra in (("native", []), ("dummy", ["--no-skip-parked-collisions"])):
        out = tmp_path / vec_env
        _run(
            [str(ROOT / "train" / "ppo.py"), "--seed", "1", "--total-timesteps", "1024",
             "--n-envs", "4", "--eval-freq", "512", "--eval-episodes", "3", "--no-progress-bar",
             "--vec-env", vec_env, "--out", str(out), *extra],
            cwd=tmp_path,
        )  # fmt: skip
        run = out / "VBPSMCArm-v0__vbpsmc__1"
        with zipfile.ZipFile(run / "model.zip") as f:
            weights = f.read("policy.pth")
        evals = dict(np.load(run / "evaluations.npz"))
        runs.append((weights, (run / "metrics.csv").read_text(), evals))
    (w1, m1, e1), (w2, m2, e2) = runs
    assert w1 == w2 and m1 == m2
    assert e1["timesteps"].tolist() == [512, 1024] and e1["successes"].shape == (2, 3)
    assert sorted(e1) == sorted(e2)
    for key in e1:
        assert np.array_equal(e1[key], e2[key]), key


def _ppo_module():
    from vbpsmc_gym.distributed import load_script

    return load_script(ROOT / "train" / "ppo.py")


@pytest.mark.parametrize(
    "argv",
    [
        ["--eval-envs", "0"],
        ["--eval-envs", "-2"],
        ["--servo", "lqr"],
        ["--vec-env", "ray"],
        ["--space", "cartesian"],
        ["--n-envs", "0"],  # not the hyperparameter file's 8
        ["--total-timesteps", "-5"],
        ["--total-timesteps", "0"],
        ["--eval-freq", "0"],  # not an evaluation at every step
        ["--eval-episodes", "0"],
        ["--checkpoint-freq", "-1"],
        ["--env-kwargs", "[1]"],
        ["--env-kwargs", '"speed_limit"'],
        ["--env-kwargs", '{"servo": "pid"}'],  # the run would be named after --servo
        ["--env-kwargs", '{"space": "joint"}'],
        ["--env-id", "Reacher-v5"],  # the native vector env steps VBPSMCArm-v0 only
    ],
)
def test_ppo_rejects_bad_arguments(argv: list[str], capsys) -> None:
    with pytest.raises(SystemExit):
        _ppo_module().parse_args(argv)
    assert "must be" in capsys.readouterr().err


def test_ppo_eval_envs_default_and_override() -> None:
    ppo = _ppo_module()
    assert ppo.parse_args([]).eval_envs is None  # one arm per evaluation episode
    assert ppo.parse_args(["--eval-envs", "4"]).eval_envs == 4
    assert ppo.parse_args([]).skip_parked_collisions is True
    assert ppo.parse_args(["--no-skip-parked-collisions"]).skip_parked_collisions is False


def test_evaluate_passes_the_runs_env_kwargs(tmp_path: Path, monkeypatch) -> None:
    """A policy trained with other env arguments is evaluated with them, not the defaults."""
    from vbpsmc_gym import compare
    from vbpsmc_gym.distributed import load_script

    evaluate = load_script(ROOT / "train" / "evaluate.py")
    run = tmp_path / "VBPSMCArm-v0__psmc__0"
    run.mkdir()
    (run / "model.zip").write_bytes(b"")
    saved = {"space": "joint", "env_kwargs": {"speed_limit": 0.3, "control_dt": 0.01}}
    (run / "args.json").write_text(json.dumps(saved))
    seen = []
    monkeypatch.setattr(compare, "run", seen.append)
    evaluate.main([str(run), "--episodes", "1"])
    (args,) = seen
    assert args.space == "joint" and args.speed_limit == 0.3
    assert args.env_kwargs == {"control_dt": 0.01}


@pytest.mark.slow
def test_ppo_trains_through_the_shield_and_without_it_with_the_same_metrics(
    tmp_path: Path,
) -> None:
    """``train/reacher.py``'s two runs, tiny: VBPSMCReacher-v0 and raw Reacher-v5 (through
    SafetyMonitor) train, and their final policies are measured by the same metrics."""
    _run([str(ROOT / "train" / "reacher.py"), "--seeds", "0", "--total-timesteps", "1024",
          "--episodes", "2", "--out", str(tmp_path / "runs"),
          "--results", str(tmp_path / "results")], cwd=tmp_path)  # fmt: skip
    for name in ("VBPSMCReacher-v0__vbpsmc__0", "Reacher-v5__none__0"):
        run = tmp_path / "runs" / name
        assert (run / "model.zip").is_file() and (run / "vecnormalize.pkl").is_file()
        with (run / "metrics.csv").open() as fh:
            row = next(csv.DictReader(fh))
        assert set(row) >= {"episode_cost", "time_over_speed_limit", "max_servo_force"}
    with (tmp_path / "results" / "reacher.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert [r["env"] for r in rows] == ["VBPSMCReacher-v0", "Reacher-v5"]
    for r in rows:
        assert 0.0 <= float(r["distance"]) < 0.5 and float(r["success"]) in (0.0, 0.5, 1.0)
        assert float(r["episode_cost"]) >= 0 and float(r["time_over_speed_limit"]) >= 0
    assert "| Reacher-v5 |" in (tmp_path / "results" / "reacher.md").read_text()


def test_ppo_refuses_a_space_for_the_shielded_envs(capsys) -> None:
    with pytest.raises(SystemExit):
        _ppo_module().parse_args(["--env-id", "VBPSMCReacher-v0", "--vec-env", "dummy",
                                  "--space", "joint"])  # fmt: skip
    assert "--space must be left out" in capsys.readouterr().err
