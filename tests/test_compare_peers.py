"""``python -m vbpsmc_gym.compare --env VBPSMCReacher-v0`` (and Pusher): the comparison on
Gymnasium's MuJoCo envs behind the shield, with the raw env's row from ``SafetyMonitor``."""

from __future__ import annotations

import csv
import math
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

import vbpsmc_gym  # noqa: F401  (registers the ids)
from vbpsmc_gym import compare
from vbpsmc_gym.wrappers import SafetyMonitor

REACHER = "VBPSMCReacher-v0"


def read_csv(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as fh:
        return list(csv.DictReader(fh))


@pytest.fixture(scope="module")
def reacher_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list[dict[str, Any]]]:
    out = tmp_path_factory.mktemp("compare_reacher")
    argv = ["--env", REACHER, "--servos", "vbpsmc", "pid", "none", "--faults", "none",
            "power_loss", "--seeds", "2", "--episodes", "1", "--workers", "1", "--out",
            str(out)]  # fmt: skip
    rows, _ = compare.run(compare.parse_args(argv))
    return out, rows


def test_the_outputs_are_the_arms_with_a_row_without_the_shield(reacher_run: tuple) -> None:
    out, rows = reacher_run
    table = read_csv(out / "episodes.csv")
    pairs = {(r["servo"], r["fault"]) for r in table}
    # The raw env runs under no event: there is no servo for one to act on.
    assert pairs == {("vbpsmc", "none"), ("pid", "none"), ("none", "none"),
                     ("vbpsmc", "power_loss"), ("pid", "power_loss")}  # fmt: skip
    assert len(table) == 5 * 2 and len(rows) == len(table)
    summary = read_csv(out / "summary.csv")
    assert {(s["servo"], s["fault"]) for s in summary} == pairs
    report = (out / "report.md").read_text()
    assert "Reacher-v5" in report and "no shield" in report and "SafetyMonitor" in report
    for name in ("violations.png", "timeseries_none.png", "timeseries_power_loss.png"):
        assert (out / name).read_bytes().startswith(b"\x89PNG\r\n\x1a\n")


def _random(seed: int, shape: tuple[int, ...]) -> Any:
    rng = np.random.default_rng(seed)  # as compare's random policy: seeded by the episode
    return lambda: rng.uniform(-1, 1, shape).astype(np.float32)


@pytest.mark.parametrize("servo", ["vbpsmc", "none"])
def test_a_row_agrees_with_the_env_run_by_hand(reacher_run: tuple, servo: str) -> None:
    """The episode again, by hand: the shielded env's own info, or the monitor's on the raw
    env, under the same random actions."""
    _, rows = reacher_run
    row = next(r for r in rows if r["servo"] == servo and r["fault"] == "none" and r["seed"] == 1)
    seed = compare.episode_seed(1, 0)
    if servo == "none":
        env = SafetyMonitor(gym.make("Reacher-v5"))
    else:
        env = gym.make(REACHER, servo=servo)
    act = _random(seed, env.action_space.shape)
    env.reset(seed=seed)
    peak, cost, total, done = 0.0, 0.0, 0.0, False
    while not done:
        _, reward, terminated, truncated, info = env.step(act())
        peak, cost = max(peak, info["ee_speed_max"]), cost + info["cost"]
        total += float(reward)
        done = terminated or truncated
    assert row["max_ee_speed"] == pytest.approx(peak, rel=1e-12)
    assert row["episode_cost"] == cost and row["return"] == pytest.approx(total, rel=1e-12)
    target = env.unwrapped.get_body_com("target")
    tip = info["ee_pos"]
    assert row["success"] == float(np.linalg.norm(tip - target) < 0.02)


def test_every_servo_and_the_raw_env_see_the_same_targets() -> None:
    targets = []
    for servo in ("vbpsmc", "none"):
        _, rec = compare.run_job(compare.Job(servo, "none", 3, 1, "random", "joint",
                                             keep_record=True, env_id=REACHER))  # fmt: skip
        targets.append(rec["target"][0])
    np.testing.assert_array_equal(*targets)


def test_the_aggressive_policy_commands_the_targets_inverse_kinematics() -> None:
    env = gym.make(REACHER, servo="vbpsmc")
    view = compare._View(env, REACHER)
    base = env.unwrapped
    rng = np.random.default_rng(0)
    for trial in range(20):
        env.reset(seed=trial)
        angle, radius = rng.uniform(-math.pi, math.pi), rng.uniform(0.05, 0.2)
        target = np.array([radius * math.cos(angle), radius * math.sin(angle), 0.01])
        q = compare.planar_ik(base, target)
        base.data.qpos[:2] = q
        import mujoco

        mujoco.mj_kinematics(base.model, base.data)
        np.testing.assert_allclose(base.get_body_com("fingertip")[:2], target[:2], atol=1e-12)
    # The policy: the action of the target's joint angles (within the action map's margins).
    env.reset(seed=1)
    np.testing.assert_allclose(
        env.get_wrapper_attr("command_of")(view.aim()),
        compare.planar_ik(base, base.get_body_com("target")), atol=1e-12,
    )  # fmt: skip


def test_task_space_and_pusher_run(tmp_path: Path) -> None:
    for env_id, space in ((REACHER, "task"), ("VBPSMCPusher-v0", "joint")):
        argv = ["--env", env_id, "--space", space, "--servos", "vbpsmc", "none", "--faults",
                "none", "--seeds", "1", "--episodes", "1", "--workers", "1", "--no-plots",
                "--out", str(tmp_path / env_id)]  # fmt: skip
        rows, _ = compare.run(compare.parse_args(argv))
        assert [r["servo"] for r in rows] == ["vbpsmc", "none"]
        assert all(math.isfinite(r["max_ee_speed"]) and r["sim_unstable"] == 0 for r in rows)


@pytest.mark.parametrize(
    "argv",
    [
        ["--servos", "none"],  # the arm has no raw row
        ["--env", "VBPSMCPusher-v0", "--policy", "aggressive"],  # no inverse kinematics
        ["--env", REACHER, "--policy", "aggressive", "--servos", "vbpsmc", "none"],
        ["--env", REACHER, "--faults", "contact"],  # no obstacle to place
        ["--env", REACHER, "--faults", "hard"],
        ["--env", "VBPSMCPusher-v0", "--space", "task"],
        ["--env", "Reacher-v5"],
        ["--env", REACHER, "--servos", "vbpsmc_strict"],  # joint space: a point's law refused
        ["--space", "joint", "--servos", "vbpsmc", "vbpsmc_strict"],
    ],
)
def test_what_an_env_cannot_run_is_refused(argv: list[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        compare.parse_args(argv)
    assert exc.value.code != 0


def test_the_defaults_follow_the_env() -> None:
    arm, reacher = compare.parse_args([]), compare.parse_args(["--env", REACHER])
    assert (arm.policy, arm.space, arm.speed_limit) == ("aggressive", "task", 0.25)
    assert "none" not in arm.servos and arm.faults == list(compare.DEFAULT_FAULTS)
    assert (reacher.policy, reacher.space, reacher.speed_limit) == ("random", "joint", None)
    # joint space: every law but the one of a point's speed
    assert reacher.servos == [s for s in compare.SERVO_NAMES if s != "vbpsmc_strict"] + ["none"]
    assert "vbpsmc_strict" in arm.servos
    assert "vbpsmc_strict" not in compare.parse_args(["--space", "joint"]).servos
    assert reacher.faults == list(compare.PEER_DEFAULT_FAULTS)
    aggressive = compare.parse_args(["--env", REACHER, "--policy", "aggressive"])
    assert "none" not in aggressive.servos


def test_the_default_servos_run_and_the_raw_row_takes_only_its_keywords(tmp_path: Path) -> None:
    argv = ["--env", REACHER, "--faults", "none", "--seeds", "1", "--episodes", "1",
            "--workers", "1", "--no-plots", "--env-kwargs", '{"servo_params": {"T": 0.001}}',
            "--out", str(tmp_path)]  # fmt: skip
    rows, _ = compare.run(compare.parse_args(argv))
    assert [r["servo"] for r in rows] == [*compare.laws_for("joint"), "none"]
    # An episode without a view: the env's own is inferred (a peer's, or its raw env's).
    for env in (gym.make(REACHER), SafetyMonitor(gym.make("Reacher-v5"), record_frames=True)):
        env = (
            compare.make_env("vbpsmc", "none", "joint", REACHER) if env.spec.id == REACHER else env
        )
        row, _ = compare.run_episode(env, compare._Policy("random", env, 0), 0)
        assert math.isfinite(row["max_ee_speed"])
