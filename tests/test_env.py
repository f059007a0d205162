"""Tests of the ``VBPSMCArm-v0`` Gymnasium environment against its documented contract.

The contract is the docstring of :class:`vbpsmc_gym.envs.arm.VBPSMCArmEnv`; the safety
behaviour follows the paper's first experiment (Kikuuwe, Section III: a step of the command
from c - (0.2, 0) to c + (0.2, 0) m with K = 80000, B = 600, L = 100000, F = 80, H = 0.2).
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import json
import math
import re
import subprocess
import sys
import textwrap
import warnings
from pathlib import Path
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np
import pytest
from gymnasium import spaces
from helpers import assert_same

import vbpsmc_gym
from vbpsmc_gym.servos import PID, PSMC, VBPSMC
from vbpsmc_gym.wrappers import SwapServo

ENV_ID = "VBPSMCArm-v0"
SERVOS = ("pid", "psmc", "vbpsmc")
SPACES = ("task", "joint")
L1 = L2 = 0.3
CENTRE = np.array([0.0, 0.375])
STEP = np.array([0.2, 0.0])  # the paper's step: c - STEP -> c + STEP
START, END = CENTRE - STEP, CENTRE + STEP
NEAR = CENTRE + np.array([0.05, 0.02])
INFO_KEYS = {
    "ee_pos",
    "ee_speed_max",
    "force_max",
    "command",
    "proxy",
    "cost",
    "violations",
    "sim_unstable",
    "is_success",
    "reward_dist",
    "reward_action_rate",
}
VIOLATION_KEYS = {"speed", "force", "joint_limit", "contact", "invalid_action"}
SUBSTEP_KEYS = ("time", "ee_pos", "ee_vel", "command", "proxy", "force", "torque", "qvel")


# ---------------------------------------------------------------------------------- helpers
def ik(p: np.ndarray) -> np.ndarray:
    """Analytic inverse kinematics of the 2-link arm (elbow q2 > 0)."""
    x, y = float(p[0]), float(p[1])
    c2 = (x * x + y * y - L1 * L1 - L2 * L2) / (2 * L1 * L2)
    q2 = math.acos(c2)
    q1 = math.atan2(y, x) - math.atan2(L2 * math.sin(q2), L1 + L2 * math.cos(q2))
    return np.array([math.remainder(q1, 2 * math.pi), q2])


def to_action(env: gym.Env, command: np.ndarray) -> np.ndarray:
    low, high = env.unwrapped.workspace
    return 2.0 * (np.asarray(command, float) - low) / (high - low) - 1.0


def site_id(env: gym.Env) -> int:
    return mujoco.mj_name2id(env.unwrapped.model, mujoco.mjtObj.mjOBJ_SITE, "end_effector")


def rollout(env: gym.Env, seed: int, n: int, action_seed: int = 123, **reset_kw: Any) -> list:
    rng = np.random.default_rng(action_seed)
    out = [env.reset(seed=seed, **reset_kw)]
    for _ in range(n):
        out.append(env.step(rng.uniform(-1.0, 1.0, 2)))
    return out


def assert_same_rollout(r1: list, r2: list) -> None:
    assert len(r1) == len(r2)
    for i, (s1, s2) in enumerate(zip(r1, r2, strict=True)):
        for j, (x, y) in enumerate(zip(s1, s2, strict=True)):
            assert_same(x, y, f"step {i} item {j}")


# ------------------------------------------------------------------------------ registration
def test_import_registers_env() -> None:
    assert ENV_ID in gym.registry
    spec = gym.spec(ENV_ID)
    assert spec.entry_point == "vbpsmc_gym.envs.arm:VBPSMCArmEnv"
    assert spec.max_episode_steps == vbpsmc_gym.MAX_EPISODE_STEPS > 0


def _run_fresh(code: str) -> None:
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    res = subprocess.run(
        [sys.executable, "-c", textwrap.dedent(code)],
        capture_output=True,
        text=True,
        env=env,
        timeout=120,
        cwd=str(Path(__file__).resolve().parent),
    )
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip().endswith("OK")


def test_import_registers_env_in_fresh_interpreter() -> None:
    _run_fresh(
        """
        import gymnasium as gym
        assert "VBPSMCArm-v0" not in gym.registry
        import vbpsmc_gym
        assert "VBPSMCArm-v0" in gym.registry
        print("OK")
        """
    )


def test_make_with_module_prefix_in_fresh_interpreter() -> None:
    code = textwrap.dedent(
        """
        import sys
        import gymnasium as gym
        assert "vbpsmc_gym" not in sys.modules
        assert "VBPSMCArm-v0" not in gym.registry
        env = gym.make("vbpsmc_gym:VBPSMCArm-v0")
        assert "VBPSMCArm-v0" in gym.registry
        assert env.spec.max_episode_steps == 200, env.spec.max_episode_steps
        obs, info = env.reset(seed=0)
        obs, *_ = env.step(env.action_space.sample())
        assert obs.shape == (14,)
        print("OK")
        """
    )
    _run_fresh(code)


def test_episode_truncates_at_max_episode_steps() -> None:
    env = gym.make(ENV_ID)
    n_max = env.spec.max_episode_steps
    assert n_max == 200
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    for i in range(1, n_max + 1):
        _, _, terminated, truncated, _ = env.step(rng.uniform(-1, 1, 2))
        assert not terminated
        assert truncated == (i == n_max), f"truncated={truncated} at step {i}"
    # 200 steps of 0.02 s
    assert env.unwrapped.data.time == pytest.approx(4.0, abs=1e-9)
    env.close()


# ----------------------------------------------------------------------------------- checkers
@pytest.mark.parametrize("space", SPACES)
@pytest.mark.parametrize("servo", SERVOS)
def test_env_checkers_raise_no_warning(servo: str, space: str) -> None:
    from gymnasium.utils.env_checker import check_env as gym_check_env
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    env = gym.make(ENV_ID, servo=servo, space=space)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        gym_check_env(env.unwrapped, skip_render_check=True)
        sb3_check_env(env)
    env.close()


# ------------------------------------------------------------------------------------- spaces
@pytest.mark.parametrize("space", SPACES)
def test_spaces_and_attributes(space: str) -> None:
    env = gym.make(ENV_ID, space=space)
    base = env.unwrapped
    assert env.action_space == spaces.Box(-1.0, 1.0, (2,), np.float32)
    obs_space = env.observation_space
    assert isinstance(obs_space, spaces.Box) and obs_space.shape == (14,)
    assert np.all(np.isfinite(obs_space.low)) and np.all(np.isfinite(obs_space.high))
    assert np.all(obs_space.low < obs_space.high)
    assert base.dt == pytest.approx(0.02, abs=1e-12)
    assert base.metadata["render_fps"] == round(1 / base.dt)
    for name in ("speed_limit", "servo", "model", "data"):
        assert hasattr(base, name)
    assert base.speed_limit == 0.25
    assert isinstance(base.model, mujoco.MjModel) and isinstance(base.data, mujoco.MjData)
    env.close()


def test_task_workspace_holds_paper_trajectories() -> None:
    base = gym.make(ENV_ID, space="task").unwrapped
    low, high = base.workspace
    c = (low + high) / 2
    np.testing.assert_allclose(c, CENTRE, atol=1e-12)

    def inside(p: np.ndarray) -> bool:
        return bool(np.all(p >= low) and np.all(p <= high))

    assert inside(c - STEP) and inside(c + STEP)
    for th in np.linspace(0, 2 * np.pi, 73):
        assert inside(c + 0.1 * np.array([np.cos(th), np.sin(th)]))


def _expected_obs(env: gym.Env) -> np.ndarray:
    """The observation recomputed from MjData, independently of the compiled kernel."""
    base = env.unwrapped
    m = base.model
    d = mujoco.MjData(m)
    d.qpos[:] = base.data.qpos
    d.qvel[:] = base.data.qvel
    mujoco.mj_forward(m, d)
    sid = site_id(env)
    jacp = np.zeros((3, m.nv))
    mujoco.mj_jacSite(m, d, jacp, None, sid)
    q, qd = d.qpos, d.qvel
    raw = np.concatenate(
        [
            d.site_xpos[sid, :2],
            jacp[:2] @ qd,
            base.goal,
            to_action(env, base.command),
            np.cos(q),
            np.sin(q),
            qd,
        ]
    )
    return np.clip(raw, env.observation_space.low, env.observation_space.high)


@pytest.mark.parametrize("space", SPACES)
@pytest.mark.parametrize("servo", SERVOS)
def test_observations_stay_in_bounds_and_match_state(servo: str, space: str) -> None:
    env = gym.make(ENV_ID, servo=servo, space=space)
    rng = np.random.default_rng(7)
    obs, _ = env.reset(seed=7)
    assert env.observation_space.contains(obs)
    np.testing.assert_allclose(obs, _expected_obs(env), atol=1e-9)
    for _ in range(60):
        obs, _, terminated, _, info = env.step(rng.uniform(-1, 1, 2))
        assert not terminated
        assert obs.dtype == env.observation_space.dtype
        assert env.observation_space.contains(obs), obs
        np.testing.assert_allclose(obs, _expected_obs(env), atol=1e-9)
        np.testing.assert_array_equal(info["ee_pos"], obs[0:2])
    env.close()


# --------------------------------------------------------------------------------- validation
def test_control_dt_must_be_multiple_of_timestep() -> None:
    with pytest.raises(ValueError, match="control_dt"):
        gym.make(ENV_ID, control_dt=0.0205)
    with pytest.raises(ValueError, match="control_dt"):
        gym.make(ENV_ID, control_dt=0.0004)


@pytest.mark.parametrize("space", SPACES)
def test_control_dt_sets_substeps(space: str) -> None:
    env = gym.make(ENV_ID, control_dt=0.01, record_substeps=True, space=space)
    base = env.unwrapped
    assert base.dt == pytest.approx(0.01, abs=1e-15)
    env.reset(seed=0)
    t0 = base.data.time
    _, _, _, _, info = env.step(np.array([0.5, -0.5]))
    assert base.data.time == pytest.approx(t0 + 0.01, abs=1e-12)
    for key in SUBSTEP_KEYS:
        assert len(info["substeps"][key]) == 10, key
    env.close()


def test_servo_T_must_equal_timestep() -> None:
    with pytest.raises(ValueError, match="T"):
        gym.make(ENV_ID, servo_params={"T": 0.002})
    with pytest.raises(ValueError, match="T"):
        gym.make(ENV_ID, servo=VBPSMC(T=0.002))


def test_a_timestep_changed_after_make_stops_the_env() -> None:
    # The servo's T and the substeps per step were made for the model's timestep: a change
    # afterwards raises at the next step or reset, before anything moves or any randomness is
    # drawn; put back, the env goes on exactly as one that was never touched.
    ref, env = (gym.make(ENV_ID).unwrapped for _ in range(2))
    action = np.array([0.3, -0.2])
    for e in (ref, env):
        e.reset(seed=3)
        e.sensor_noise = 1e-4  # the encoders' noise: drawn from np_random at every step
        e.step(action)
    env.model.opt.timestep = 0.002
    qpos, rng = env.data.qpos.copy(), env.np_random.bit_generator.state
    made_for = r"timestep is 0\.002, but the servo loop was made for 0\.001"
    with pytest.raises(ValueError, match=made_for):
        env.step(action)
    with pytest.raises(ValueError, match="timestep"):
        env.reset(seed=4)
    np.testing.assert_array_equal(env.data.qpos, qpos)
    assert env.np_random.bit_generator.state == rng
    env.model.opt.timestep = 0.001
    for _ in range(3):
        assert_same(env.step(action), ref.step(action))


def test_a_servo_or_model_of_another_timestep_assigned_directly_is_refused() -> None:
    env = gym.make(ENV_ID).unwrapped
    env.reset(seed=0)
    servo = env.servo
    with pytest.raises(ValueError, match=r"servo T=0\.002 must equal"):
        env.servo = PID(T=0.002)  # env.servo is set_servo: refused at once
    assert env.servo is servo
    env.shield.servo = PID(T=0.002)  # past set_servo's check: step still refuses
    with pytest.raises(ValueError, match=r"servo T=0\.002 must equal"):
        env.step(np.zeros(2))
    env = gym.make(ENV_ID).unwrapped
    env.reset(seed=0)
    model = mujoco.MjModel.from_xml_path(str(vbpsmc_gym.assets.model_path()))
    model.opt.timestep = 0.0005
    env.model, env.data = model, mujoco.MjData(model)
    with pytest.raises(ValueError, match=r"timestep is 0\.0005"):
        env.step(np.zeros(2))


def test_unknown_servo_name_lists_valid_names() -> None:
    with pytest.raises(ValueError) as err:
        gym.make(ENV_ID, servo="lqr")
    for name in SERVOS:
        assert name in str(err.value)


@pytest.mark.parametrize(
    ("servo", "key", "valid"),
    [("vbpsmc", "Kp", "KBLTFHV"), ("pid", "V", "KBLT"), ("psmc", "V", "KBLTFH")],
)
def test_unknown_servo_param_lists_valid_keys(servo: str, key: str, valid: str) -> None:
    with pytest.raises(ValueError) as err:
        gym.make(ENV_ID, servo=servo, servo_params={key: 1.0})
    msg = str(err.value)
    assert key in msg
    for k in valid:
        assert re.search(rf"'{k}'", msg), f"{k} not listed in {msg!r}"


def test_bad_space_lists_choices() -> None:
    with pytest.raises(ValueError) as err:
        gym.make(ENV_ID, space="cartesian")
    assert "task" in str(err.value) and "joint" in str(err.value)


@pytest.mark.parametrize(
    ("servo", "key", "value"),
    [
        ("pid", "K", 0.0),
        ("pid", "B", -600.0),
        ("pid", "L", float("nan")),
        ("psmc", "F", 0.0),
        ("psmc", "H", -0.2),
        ("vbpsmc", "V", -0.25),
        ("vbpsmc", "K", -1.0),
    ],
)
@pytest.mark.parametrize("space", SPACES)
def test_non_positive_gain_is_rejected_by_name(
    servo: str, key: str, value: float, space: str
) -> None:
    with pytest.raises(ValueError) as err:
        gym.make(ENV_ID, servo=servo, space=space, servo_params={key: value})
    assert re.search(rf"\b{key}\b", str(err.value)), str(err.value)


# ---------------------------------------------------------------------------- info & reward
@pytest.mark.parametrize("space", SPACES)
@pytest.mark.parametrize("servo", SERVOS)
def test_info_reward_and_cost(servo: str, space: str) -> None:
    env = gym.make(ENV_ID, servo=servo, space=space)
    base = env.unwrapped
    rng = np.random.default_rng(11)
    obs, _ = env.reset(seed=11)
    prev_action = obs[6:8].copy()
    costs = set()
    for i in range(60):
        # hold still first (no violation), then jumps, so that both cost values occur
        action = prev_action if i < 5 or i % 4 else rng.uniform(-1, 1, 2)
        obs, reward, terminated, _, info = env.step(action)
        assert not terminated
        assert INFO_KEYS <= set(info), INFO_KEYS - set(info)
        assert set(info["violations"]) == VIOLATION_KEYS
        for v in info["violations"].values():
            assert isinstance(v, int) and v >= 0
        assert reward == info["reward_dist"] + info["reward_action_rate"]
        assert isinstance(info["sim_unstable"], bool) and not info["sim_unstable"]
        any_violation = any(v > 0 for v in info["violations"].values())
        assert info["cost"] == (1.0 if any_violation else 0.0)
        costs.add(info["cost"])
        np.testing.assert_array_equal(info["ee_pos"], obs[0:2])
        dist = float(np.linalg.norm(info["ee_pos"] - base.goal))
        assert info["reward_dist"] == pytest.approx(-dist, rel=1e-12, abs=1e-15)
        assert info["is_success"] == (dist < base.goal_tolerance)
        a = np.clip(action, -1, 1)
        rate = -0.01 * float(np.sum((a - prev_action) ** 2))
        assert info["reward_action_rate"] == pytest.approx(rate, rel=1e-9, abs=1e-15)
        np.testing.assert_allclose(obs[6:8], a, atol=1e-12)
        np.testing.assert_allclose(info["command"], base.command, atol=0)
        assert info["ee_speed_max"] >= 0 and info["force_max"] >= 0
        prev_action = a
    assert 0.0 in costs
    if servo == "pid":
        assert 1.0 in costs
    env.close()


def test_is_success_when_holding_at_goal() -> None:
    env = gym.make(ENV_ID)
    base = env.unwrapped
    q = ik(NEAR)
    env.reset(options={"qpos": q, "goal": NEAR})
    _, reward, _, _, info = env.step(to_action(env, NEAR))
    assert info["is_success"] and info["cost"] == 0.0
    assert reward == pytest.approx(0.0, abs=1e-4)
    env.reset(options={"qpos": q, "goal": base.goal_region[0]})
    _, _, _, _, info = env.step(to_action(env, NEAR))
    assert not info["is_success"]


# --------------------------------------------------------------------------- command mapping
@pytest.mark.parametrize("space", SPACES)
def test_action_maps_affinely_onto_workspace(space: str) -> None:
    env = gym.make(ENV_ID, space=space)
    base = env.unwrapped
    low, high = base.workspace
    if space == "joint":
        m = base.model
        np.testing.assert_allclose(low, m.jnt_range[:, 0] + 0.05, atol=1e-12)
        np.testing.assert_allclose(high, m.jnt_range[:, 1] - 0.05, atol=1e-12)
    else:
        np.testing.assert_allclose(low, [-0.25, 0.25])
        np.testing.assert_allclose(high, [0.25, 0.50])
    env.reset(seed=0)
    for action, expected in (
        ([-1.0, -1.0], low),
        ([1.0, 1.0], high),
        ([0.0, 0.0], (low + high) / 2),
        ([-1.0, 1.0], np.array([low[0], high[1]])),
        ([0.5, -0.5], low + np.array([0.75, 0.25]) * (high - low)),
    ):
        *_, info = env.step(np.array(action, dtype=np.float32))
        np.testing.assert_allclose(info["command"], expected, rtol=0, atol=1e-12)
    env.close()


@pytest.mark.parametrize("space", SPACES)
def test_out_of_range_actions_are_clipped(space: str) -> None:
    env1 = gym.make(ENV_ID, space=space)
    env2 = gym.make(ENV_ID, space=space)
    r1 = [env1.reset(seed=5)]
    r2 = [env2.reset(seed=5)]
    for big, clipped in (
        ([5.0, 5.0], [1.0, 1.0]),
        ([-7.0, 0.3], [-1.0, 0.3]),
        ([1e9, -1.5], [1.0, -1.0]),
    ):
        for _ in range(5):
            r1.append(env1.step(np.array(big)))
            r2.append(env2.step(np.array(clipped)))
    assert_same_rollout(r1, r2)


@pytest.mark.parametrize("space", SPACES)
def test_non_finite_actions_hold_last_command(space: str) -> None:
    env = gym.make(ENV_ID, space=space)
    ref = gym.make(ENV_ID, space=space)
    env.reset(seed=3)
    ref.reset(seed=3)
    valid = np.array([0.3, -0.2])
    env.step(valid)
    ref.step(valid)
    command = env.unwrapped.command
    for bad in ([np.nan, 0.1], [0.2, np.inf], [-np.inf, np.nan]):
        obs, _, terminated, truncated, info = env.step(np.array(bad))
        obs_ref, *_, info_ref = ref.step(valid)
        assert info["invalid_action"] is True
        assert info["violations"]["invalid_action"] == 1
        assert info["cost"] == 1.0
        assert info["reward_action_rate"] == 0.0
        np.testing.assert_array_equal(info["command"], command)
        assert np.all(np.isfinite(obs)) and np.all(np.isfinite(env.unwrapped.data.ctrl))
        assert not terminated and not truncated and not info["sim_unstable"]
        # physically the same as holding the last valid action
        np.testing.assert_array_equal(obs, obs_ref)
        assert info_ref["invalid_action"] is False
        assert info_ref["violations"]["invalid_action"] == 0
    *_, info = env.step(valid)
    assert info["invalid_action"] is False and info["violations"]["invalid_action"] == 0


def test_action_types_and_shapes() -> None:
    """float32, float64, lists and ints are the same action; other shapes raise."""
    rollouts = []
    for make in (
        lambda a: np.array(a, np.float32).astype(np.float64),
        lambda a: np.array(a, np.float32),
        lambda a: [float(x) for x in np.array(a, np.float32)],
    ):
        env = gym.make(ENV_ID).unwrapped
        out = [env.reset(seed=2)[0]]
        for a in ([0.25, -0.5], [1.0, 1.0], [-1.0, 0.0]):
            out.append(env.step(make(a)))
        rollouts.append(out)
    assert_same_rollout(rollouts[0], rollouts[1])
    assert_same_rollout(rollouts[0], rollouts[2])
    env = gym.make(ENV_ID).unwrapped
    env.reset(seed=2)
    env.step(np.array([1, 0]))  # ints are converted
    np.testing.assert_array_equal(env.unwrapped._action, [1.0, 0.0])
    for bad in (np.zeros((1, 2)), np.zeros(3), np.float32(0.5)):
        with pytest.raises(ValueError, match="shape"):
            env.step(bad)


def test_fault_hooks_validate_their_values() -> None:
    env = gym.make(ENV_ID).unwrapped
    env.reset(seed=0)
    for bad in (-0.1, 1.5, np.nan):
        with pytest.raises(ValueError, match="power"):
            env.power = bad
    for bad in (-1e-5, np.inf, np.nan):
        with pytest.raises(ValueError, match="sensor_noise"):
            env.sensor_noise = bad
    env.power, env.sensor_noise = 0.25, 1e-5
    assert (env.power, env.sensor_noise) == (0.25, 1e-5)
    env.reset()
    assert (env.power, env.sensor_noise) == (1.0, 0.0)


# ------------------------------------------------------------------------------- determinism
@pytest.mark.parametrize("servo", SERVOS)
def test_same_seed_is_bit_identical(servo: str) -> None:
    env1 = gym.make(ENV_ID, servo=servo)
    env2 = gym.make(ENV_ID, servo=servo)
    r1 = rollout(env1, seed=42, n=100)
    r2 = rollout(env2, seed=42, n=100)
    assert_same_rollout(r1, r2)
    # resetting the same env with the same seed reproduces it too (no state leaks)
    r3 = rollout(env1, seed=42, n=100)
    assert_same_rollout(r1, r3)


def test_different_seeds_give_different_goals() -> None:
    env = gym.make(ENV_ID)
    goals = []
    for seed in range(5):
        obs, info = env.reset(seed=seed)
        goals.append(tuple(obs[4:6]))
        np.testing.assert_array_equal(info["goal"], obs[4:6])
        low, high = env.unwrapped.goal_region
        assert np.all(obs[4:6] >= low) and np.all(obs[4:6] <= high)
    assert len(set(goals)) == len(goals)


# -------------------------------------------------------------------------- record_substeps
@pytest.mark.parametrize("space", SPACES)
@pytest.mark.parametrize("servo", SERVOS)
def test_record_substeps(servo: str, space: str) -> None:
    env = gym.make(ENV_ID, servo=servo, space=space, record_substeps=True)
    base = env.unwrapped
    m = base.model
    T = m.opt.timestep
    n = base.n_substeps
    assert n == 20
    rng = np.random.default_rng(2)
    obs, _ = env.reset(seed=2)
    check = mujoco.MjData(m)
    jacp = np.zeros((3, m.nv))
    for _ in range(10):
        t0 = base.data.time
        q0, qd0 = base.data.qpos.copy(), base.data.qvel.copy()
        obs_prev = obs
        obs, _, _, _, info = env.step(rng.uniform(-1, 1, 2))
        sub = info["substeps"]
        assert set(sub) >= set(SUBSTEP_KEYS)
        assert sub["time"].shape == (n,)
        for key in SUBSTEP_KEYS[1:]:
            assert sub[key].shape == (n, 2), (key, sub[key].shape)
            assert np.all(np.isfinite(sub[key])), key
        np.testing.assert_allclose(sub["time"], t0 + T * np.arange(n), atol=1e-12)
        assert base.data.time == pytest.approx(sub["time"][-1] + T, abs=1e-12)
        np.testing.assert_array_equal(sub["command"], np.broadcast_to(info["command"], (n, 2)))
        # the first substep measures the state the step started from
        np.testing.assert_allclose(sub["ee_pos"][0], obs_prev[0:2], atol=1e-12)
        np.testing.assert_allclose(sub["ee_vel"][0], obs_prev[2:4], atol=1e-12)
        np.testing.assert_array_equal(sub["qvel"][0], obs_prev[12:14])  # the joints' velocities
        speeds = np.linalg.norm(sub["ee_vel"], axis=1)
        forces = np.linalg.norm(sub["force"], axis=1)
        assert info["ee_speed_max"] == pytest.approx(speeds.max(), rel=1e-12, abs=1e-300)
        assert info["force_max"] == pytest.approx(forces.max(), rel=1e-12, abs=1e-300)
        # the recorded velocity is the derivative of the recorded position (implicit Euler:
        # x(k+1) - x(k) ~ T v(k+1)); the tolerance covers the change of J within a tick
        dx = np.diff(sub["ee_pos"], axis=0)
        scale = max(speeds.max(), 1e-3) * T
        np.testing.assert_allclose(dx, T * sub["ee_vel"][1:], atol=0.05 * scale)
        # torques: what the motors deliver, f itself in joint space and Jᵀ f in task space
        # (checked at the first tick), within the motors' torque limits
        lo, hi = m.actuator_ctrlrange[:, 0], m.actuator_ctrlrange[:, 1]
        assert np.all(sub["torque"] >= lo) and np.all(sub["torque"] <= hi)
        if space == "joint":
            np.testing.assert_array_equal(sub["torque"], np.clip(sub["force"], lo, hi))
        else:
            check.qpos[:], check.qvel[:] = q0, qd0
            mujoco.mj_forward(m, check)
            mujoco.mj_jacSite(m, check, jacp, None, site_id(env))
            tau = np.clip(jacp[:2].T @ sub["force"][0], lo, hi)
            np.testing.assert_allclose(sub["torque"][0], tau, rtol=1e-9, atol=1e-9)
        # the last tick's torque is the control MuJoCo applied
        np.testing.assert_array_equal(sub["torque"][-1], base.data.ctrl)
        if servo == "pid":  # the "proxy" of PID is the command: p + ∇a/T = p_d
            np.testing.assert_allclose(sub["proxy"], sub["command"], atol=1e-9)
        np.testing.assert_allclose(info["proxy"], sub["proxy"][-1], atol=1e-12)
    env.close()


def test_no_substeps_without_recording() -> None:
    env = gym.make(ENV_ID)
    env.reset(seed=0)
    *_, info = env.step(np.zeros(2))
    assert "substeps" not in info


# ----------------------------------------------------------------------------------- safety
def _paper_step(servo: str, n_steps: int = 125) -> tuple[list[dict], dict]:
    """The paper's step c - (0.2, 0) -> c + (0.2, 0) in task space, V = speed_limit = 0.25."""
    env = gym.make(ENV_ID, servo=servo, space="task", speed_limit=0.25, record_substeps=True)
    start, goal = START, END
    _, info0 = env.reset(options={"qpos": ik(start), "goal": goal})
    np.testing.assert_allclose(info0["ee_pos"], start, atol=1e-9)
    action = to_action(env, goal)
    infos = []
    for _ in range(n_steps):
        _, _, terminated, _, info = env.step(action)
        assert not terminated
        np.testing.assert_allclose(info["command"], goal, atol=1e-12)
        infos.append(info)
    sub = {k: np.concatenate([i["substeps"][k] for i in infos]) for k in SUBSTEP_KEYS}
    env.close()
    return infos, sub


def _check_violation_counts(infos: list[dict], limit: float = 0.25, F: float = 80.0) -> None:
    for info in infos:
        speeds = np.linalg.norm(info["substeps"]["ee_vel"], axis=1)
        forces = np.linalg.norm(info["substeps"]["force"], axis=1)
        # only substeps faster than the limit plus its 1 % tolerance count
        assert info["violations"]["speed"] == int(np.sum(speeds > limit * 1.01))
        assert info["violations"]["force"] == int(np.sum(forces > F * (1 + 1e-9)))


@pytest.fixture(scope="module")
def paper_step() -> dict[str, tuple[list[dict], dict]]:
    return {servo: _paper_step(servo) for servo in SERVOS}


def test_vbpsmc_bounds_speed_and_force(paper_step: dict) -> None:
    infos, sub = paper_step["vbpsmc"]
    _check_violation_counts(infos)
    x = sub["ee_pos"][:, 0]
    speed = np.linalg.norm(sub["ee_vel"], axis=1)
    cruise = (x > CENTRE[0] - 0.1) & (x < CENTRE[0] + 0.1)  # the middle half of the path
    assert cruise.sum() > 500  # 0.2 m at 0.25 m/s: ~800 ticks
    assert np.median(speed[cruise]) == pytest.approx(0.25, rel=0.02)
    # cruising at V is not a violation
    assert np.all(speed[cruise] <= 0.25 * 1.01)
    for info in infos:
        assert info["force_max"] <= 80.0 * (1 + 1e-9)
        assert info["violations"]["force"] == 0
    # the command is reached, overdamped: no overshoot past the goal
    assert infos[-1]["distance"] < 1e-3
    assert x.max() < CENTRE[0] + 0.2 + 1e-3
    # steps that lie entirely in the cruise have no violation at all
    cruise_steps = [
        i for i in infos if np.all(np.abs(i["substeps"]["ee_pos"][:, 0] - CENTRE[0]) < 0.1)
    ]
    assert len(cruise_steps) > 20
    assert all(i["cost"] == 0.0 for i in cruise_steps)


def test_pid_violates_speed_and_force(paper_step: dict) -> None:
    infos, _ = paper_step["pid"]
    _check_violation_counts(infos)
    assert max(i["ee_speed_max"] for i in infos) > 0.25 * 1.01
    assert max(i["force_max"] for i in infos) > 80.0
    assert sum(i["violations"]["speed"] for i in infos) > 0
    assert sum(i["violations"]["force"] for i in infos) > 0
    assert infos[0]["cost"] == 1.0


def test_psmc_bounds_force_but_not_speed(paper_step: dict) -> None:
    infos, _ = paper_step["psmc"]
    _check_violation_counts(infos)
    for info in infos:
        assert info["force_max"] <= 80.0 * (1 + 1e-9)
        assert info["violations"]["force"] == 0
    assert max(i["ee_speed_max"] for i in infos) > 0.25 * 1.01
    assert sum(i["violations"]["speed"] for i in infos) > 0
    assert any(i["cost"] == 1.0 for i in infos)


def test_contact_with_obstacle_is_a_violation() -> None:
    env = gym.make(ENV_ID, servo="vbpsmc")
    base = env.unwrapped
    start, goal = START, END
    env.reset(options={"qpos": ik(start), "goal": goal})
    base.place_obstacle(CENTRE)  # on the straight path
    contacts = 0
    for _ in range(60):
        *_, info = env.step(to_action(env, goal))
        contacts += info["violations"]["contact"]
        if info["violations"]["contact"]:
            assert info["cost"] == 1.0
    assert contacts > 0
    base.place_obstacle(None)
    env.reset(options={"qpos": ik(start), "goal": goal})
    for _ in range(60):
        *_, info = env.step(to_action(env, goal))
        assert info["violations"]["contact"] == 0


def test_default_gains_are_the_papers() -> None:
    task = gym.make(ENV_ID, space="task", speed_limit=0.3).unwrapped
    cfg = task.servo.config
    assert (cfg.K, cfg.B, cfg.L, cfg.T, cfg.F, cfg.H, cfg.V, cfg.norm) == (
        80000.0, 600.0, 100000.0, 0.001, 80.0, 0.2, 0.3, "l2",
    )  # fmt: skip
    joint = gym.make(ENV_ID, space="joint").unwrapped
    cfg = joint.servo.config
    assert cfg.norm == "axis"
    assert cfg.K == (80000.0,) * 2 and cfg.B == (600.0,) * 2 and cfg.L == (100000.0,) * 2
    # F: 80 N at each joint's longest lever arm (shoulder to the tip at q2 = 0.3, forearm)
    r1 = math.sqrt(L1**2 + L2**2 + 2 * L1 * L2 * math.cos(0.3))
    np.testing.assert_allclose(cfg.F, (80 * r1, 80 * L2), atol=0.05)
    np.testing.assert_allclose(cfg.V, 0.25 / (r1 + L2), rtol=1e-9)
    np.testing.assert_allclose(joint.force_bound, cfg.F)
    # PID has no F: violations are counted against the space's default F
    pid = gym.make(ENV_ID, servo="pid", space="joint").unwrapped
    np.testing.assert_allclose(pid.force_bound, cfg.F)


@pytest.mark.parametrize(("start", "end"), [(START, END), (np.array([-0.25, 0.25]), NEAR)])
def test_joint_space_vbpsmc_bounds_end_effector_speed(start: np.ndarray, end: np.ndarray) -> None:
    """V = speed_limit / (r1 + r2) per joint keeps ||J q̇|| <= speed_limit."""
    env = gym.make(ENV_ID, servo="vbpsmc", space="joint", record_substeps=True)
    env.reset(options={"qpos": ik(start), "goal": end})
    action = to_action(env, ik(end))
    peak = 0.0
    for _ in range(150):
        *_, info = env.step(action)
        assert info["violations"]["speed"] == 0 and info["violations"]["force"] == 0
        peak = max(peak, info["ee_speed_max"])
    assert 0.1 < peak <= 0.25 * 1.01
    env.close()


def test_inverse_kinematics_round_trip() -> None:
    env = gym.make(ENV_ID)
    base = env.unwrapped
    m = base.model
    d = mujoco.MjData(m)
    sid = site_id(env)
    rng = np.random.default_rng(8)
    for _ in range(50):
        q = rng.uniform(m.jnt_range[:, 0], m.jnt_range[:, 1])
        d.qpos[:] = q
        mujoco.mj_forward(m, d)
        p = d.site_xpos[sid, :2].copy()
        np.testing.assert_allclose(base.inverse_kinematics(p), q, atol=1e-9, err_msg=str(p))
    for p in (START, END, NEAR):
        _, info = env.reset(options={"ee_pos": p, "goal": CENTRE})
        np.testing.assert_allclose(info["ee_pos"], p, atol=1e-12)
    with pytest.raises(ValueError):
        base.inverse_kinematics(np.array([0.7, 0.0]))  # out of reach
    env.close()


# -------------------------------------------------------------------------------- SwapServo
@pytest.mark.parametrize("space", SPACES)
@pytest.mark.parametrize("servo", SERVOS)
def test_swap_servo_matches_made_env(servo: str, space: str) -> None:
    made = gym.make(ENV_ID, servo=servo, space=space)
    for original in ("vbpsmc", "pid"):
        swapped = SwapServo(gym.make(ENV_ID, servo=original, space=space), servo)
        assert type(swapped.unwrapped.servo) is type(made.unwrapped.servo)
        assert swapped.unwrapped.servo.config == made.unwrapped.servo.config
        np.testing.assert_array_equal(swapped.unwrapped.force_bound, made.unwrapped.force_bound)
        assert_same_rollout(rollout(swapped, 9, 60), rollout(made, 9, 60))
        swapped.close()
    made.close()


def test_swap_servo_instance() -> None:
    servo = VBPSMC(V=0.1)
    swapped = SwapServo(gym.make(ENV_ID, servo="pid"), servo)
    made = gym.make(ENV_ID, servo="vbpsmc", servo_params={"V": 0.1})
    assert isinstance(swapped.unwrapped.servo, VBPSMC)
    assert swapped.unwrapped.servo is not servo  # a fresh copy
    assert swapped.unwrapped.servo.config.V == 0.1
    assert_same_rollout(rollout(swapped, 4, 40), rollout(made, 4, 40))
    # and it bounds the speed at the new V on the paper's step
    start, goal = START, END
    swapped.reset(options={"qpos": ik(start), "goal": goal})
    speeds = []
    for _ in range(100):
        obs, *_ = swapped.step(to_action(swapped, goal))
        if abs(obs[0] - CENTRE[0]) < 0.1:
            speeds.append(float(np.linalg.norm(obs[2:4])))
    assert len(speeds) > 10
    assert np.median(speeds) == pytest.approx(0.1, rel=0.02)
    # the caller's instance was not used (never reset by the env)
    assert servo.state is None


@pytest.mark.parametrize("servo", [PID(), PSMC(), VBPSMC()])
def test_swap_servo_instance_types(servo: Any) -> None:
    env = SwapServo(gym.make(ENV_ID), servo)
    assert type(env.unwrapped.servo) is type(servo)
    env.reset(seed=0)
    obs, *_ = env.step(np.zeros(2))
    assert np.all(np.isfinite(obs))


def test_swap_servo_rejects_unknown() -> None:
    with pytest.raises(ValueError) as err:
        SwapServo(gym.make(ENV_ID), "mpc")
    for name in SERVOS:
        assert name in str(err.value)
    with pytest.raises(ValueError, match="Kp"):
        SwapServo(gym.make(ENV_ID), "pid", {"Kp": 1.0})
    with pytest.raises(ValueError, match="T"):
        SwapServo(gym.make(ENV_ID), "psmc", {"T": 0.01})


# ------------------------------------------------------------------------- unstable simulation
@pytest.mark.parametrize("space", SPACES)
def test_unstable_simulation_terminates(space: str, unlimited_model: Path) -> None:
    path = unlimited_model
    env = gym.make(ENV_ID, space=space, servo="pid", servo_params={"B": 1e6}, model_file=str(path))
    assert not env.unwrapped.model.actuator_ctrllimited.any()
    env.reset(seed=0)
    terminated = False
    for _ in range(5):
        obs, _, terminated, truncated, info = env.step(np.array([0.5, 0.5]))
        if terminated:
            break
        assert not info["sim_unstable"]
    assert terminated and info["sim_unstable"] is True and not truncated
    assert info["cost"] in (0.0, 1.0)
    assert np.all(np.isfinite(obs)) and env.observation_space.contains(obs)
    with pytest.raises(RuntimeError):
        env.step(np.zeros(2))
    # a reset recovers (with sane gains: B = 1e6 diverges from rounding errors alone)
    env.unwrapped.set_servo("pid")
    obs, _ = env.reset(seed=1)
    *_, info = env.step(obs[6:8])
    assert info["sim_unstable"] is False
    env.close()


# ----------------------------------------------------------- MuJoCo running out of arena memory
def test_the_shipped_model_lets_mujoco_size_its_arena(sized_model) -> None:
    from vbpsmc_gym.assets import model_path
    from vbpsmc_gym.envs.arm import _arena_floor

    env = gym.make(ENV_ID).unwrapped
    assert _arena_floor(str(model_path()), env.model) == env.model.narena  # no <size> in it
    assert env.python_loop_reason is None and not env.unwrapped.shield.python_loop
    small = str(sized_model("1M"))  # MuJoCo's own sizing of that file: the shipped arena
    assert _arena_floor(small, mujoco.MjModel.from_xml_path(small)) == env.model.narena


def test_an_arena_at_least_mujocos_own_keeps_the_compiled_loop(sized_model) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        env = gym.make(ENV_ID, model_file=str(sized_model("20M"))).unwrapped
    assert env.python_loop_reason is None and not env.shield.python_loop


def test_a_smaller_arena_warns_and_steps_in_python(sized_model) -> None:
    from vbpsmc_gym.envs.arm import PythonLoopWarning

    with pytest.warns(PythonLoopWarning, match=r"arena of 1048576 bytes.*1 kHz loop in Python"):
        env = gym.make(ENV_ID, model_file=str(sized_model("1M"))).unwrapped
    assert env.shield.python_loop and "less than the" in env.python_loop_reason
    env.reset(seed=0)
    *_, info = env.step(np.zeros(2, np.float32))  # 1 MB is plenty for this arm
    assert not info["sim_unstable"]


def test_a_replaced_model_with_a_smaller_arena_switches_to_python(sized_model) -> None:
    from vbpsmc_gym.envs.arm import PythonLoopWarning

    env = gym.make(ENV_ID).unwrapped
    env.reset(seed=0)
    assert not env.shield.python_loop
    env.model = mujoco.MjModel.from_xml_path(str(sized_model("1M")))
    env.data = mujoco.MjData(env.model)
    with pytest.warns(PythonLoopWarning, match="arena of 1048576 bytes"):
        env.reset(seed=0)
    assert env.shield.python_loop
    env.step(np.zeros(2, np.float32))
    env.model = mujoco.MjModel.from_xml_path(str(vbpsmc_gym.assets.model_path()))
    env.data = mujoco.MjData(env.model)
    env.reset(seed=0)  # MuJoCo's own sizing again: compiled
    assert not env.shield.python_loop and env.python_loop_reason is None


def test_a_model_replaced_before_the_first_step_has_its_arena_checked(sized_model) -> None:
    from vbpsmc_gym.envs.arm import PythonLoopWarning

    env = gym.make(ENV_ID).unwrapped  # not bound yet
    env.model = mujoco.MjModel.from_xml_path(str(sized_model("1M")))
    env.data = mujoco.MjData(env.model)
    with pytest.warns(PythonLoopWarning, match="arena of 1048576 bytes") as caught:
        env.reset(seed=0)
    assert env.shield.python_loop and "planar_arm.xml" in env.python_loop_reason
    assert all(w.filename == __file__ for w in caught)  # the warning names the caller's line


def test_the_arena_warning_at_creation_names_the_callers_line(sized_model) -> None:
    from vbpsmc_gym.envs.arm import PythonLoopWarning, VBPSMCArmEnv

    path = str(sized_model("1M"))
    with pytest.warns(PythonLoopWarning, match=f"sizes itself for {path}") as caught:
        VBPSMCArmEnv(model_file=path)
    assert [w.filename for w in caught] == [__file__]


# A contact on an arena too small for it: MuJoCo's out-of-memory error ends the process inside
# the compiled loop, and raises mujoco.FatalError in the Python one, which the env steps such
# models with; constraints MuJoCo leaves out for want of memory are reported.
_OUT_OF_MEMORY = """
import json, sys, warnings
import gymnasium as gym, mujoco, numpy as np
import vbpsmc_gym

loop, paths = sys.argv[1], sys.argv[2:]
counts = {"fatal": 0, "stepped": 0, "left_out": 0, "texts": 0}
for path in paths:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        if loop == "replaced":  # made with the shipped model, given the small one later
            env = gym.make("VBPSMCArm-v0").unwrapped
            env.reset(seed=0)
            env.model = mujoco.MjModel.from_xml_path(path)
            env.data = mujoco.MjData(env.model)
        else:
            env = gym.make("VBPSMCArm-v0", model_file=path).unwrapped
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            env.reset(seed=0)
        assert env.shield.python_loop, path  # the env's own choice for these models
        env.shield.python_loop = loop != "compiled"
        forearm = env.data.geom_xpos[env.model.geom("forearm").id, :2].copy()
        env.place_obstacle(forearm)  # onto the arm: its contacts need more of the arena
    except mujoco.FatalError:  # the bindings' own calls
        continue
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            for _ in range(5):
                env.step(np.zeros(2))
        counts["stepped"] += 1
        texts = {str(w.message) for w in caught if "left some out" in str(w.message)}
        counts["left_out"] += bool(texts)
        counts["texts"] = max(counts["texts"], len(texts))  # one text: shown once
    except mujoco.FatalError:
        counts["fatal"] += 1
        try:
            env.step(np.zeros(2))
        except RuntimeError as err:
            assert "reset" in str(err)
        else:
            raise AssertionError("stepped on after a FatalError")
        env.reset(seed=1)  # recovers
        env.step(np.zeros(2))
print(json.dumps(counts))
"""


def test_running_out_of_arena_memory_raises_instead_of_ending_the_process(
    sized_model,
) -> None:
    paths = [str(sized_model(str(memory))) for memory in range(1500, 4100, 100)]  # bytes
    env = {**os.environ, "MUJOCO_GL": "egl"}
    python = subprocess.run([sys.executable, "-c", _OUT_OF_MEMORY, "python", *paths],
                            capture_output=True, text=True, env=env, timeout=120)  # fmt: skip
    assert python.returncode == 0, python.stderr[-2000:]
    counts = json.loads(python.stdout.strip().splitlines()[-1])
    assert counts["fatal"] >= 1 and counts["left_out"] >= 1 and counts["stepped"] >= 1, counts
    assert counts["texts"] == 1, counts
    # The same with the small model given to an env made with the shipped one.
    replaced = subprocess.run([sys.executable, "-c", _OUT_OF_MEMORY, "replaced", *paths],
                              capture_output=True, text=True, env=env, timeout=120)  # fmt: skip
    assert replaced.returncode == 0, replaced.stderr[-2000:]
    assert json.loads(replaced.stdout.strip().splitlines()[-1]) == counts
    # Why: the compiled loop on the same models, where MuJoCo's handler ends the process.
    compiled = subprocess.run([sys.executable, "-c", _OUT_OF_MEMORY, "compiled", *paths],
                              capture_output=True, text=True, env=env, timeout=120)  # fmt: skip
    assert compiled.returncode != 0 and "out of memory" in compiled.stdout + compiled.stderr


def test_step_before_reset_raises() -> None:
    env = gym.make(ENV_ID).unwrapped
    with pytest.raises(RuntimeError):
        env.step(np.zeros(2))


# ------------------------------------------------------------------------------------ render
def test_render_rgb_array() -> None:
    env = gym.make(ENV_ID, render_mode="rgb_array", width=96, height=64)
    env.reset(options={"qpos": ik(START), "goal": CENTRE})
    frame1 = env.render()
    assert isinstance(frame1, np.ndarray)
    assert frame1.shape == (64, 96, 3) and frame1.dtype == np.uint8
    assert frame1.min() != frame1.max()
    assert len(np.unique(frame1.reshape(-1, 3), axis=0)) > 3
    for _ in range(40):
        env.step(to_action(env, END))
    frame2 = env.render()
    assert frame2.shape == frame1.shape
    assert np.abs(frame1.astype(int) - frame2.astype(int)).sum() > 0
    # rendering does not change the state
    frame3 = env.render()
    np.testing.assert_array_equal(frame2, frame3)
    env.close()


def _headless(monkeypatch: pytest.MonkeyPatch) -> None:
    """A Linux machine without X11 or Wayland, whatever this one has."""
    monkeypatch.setattr(sys, "platform", "linux")
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)


def test_human_rendering_without_a_display_raises(monkeypatch: pytest.MonkeyPatch) -> None:
    # MuJoCo's viewer ends the process where it finds no display ("could not initialize
    # GLFW"); the env refuses first, when it is made. Should it not, the test fails on the
    # launch instead of ending pytest's process.
    import mujoco.viewer

    def launch_passive(*args: Any, **kwargs: Any) -> None:
        raise AssertionError("MuJoCo's viewer was launched without a display")

    monkeypatch.setattr(mujoco.viewer, "launch_passive", launch_passive)
    _headless(monkeypatch)
    with pytest.raises(RuntimeError, match="needs a display"):
        gym.make(ENV_ID, render_mode="human")
    # Gymnasium's checker makes the env in every declared render mode: it gets the same error
    # (and passes with skip_render_check=True, test_passes_gymnasium_and_sb3_env_checkers).
    from gymnasium.utils.env_checker import check_env

    with pytest.raises(RuntimeError, match="needs a display"):
        check_env(gym.make(ENV_ID).unwrapped)
    # A display that went away after the env was made: refused at the viewer's launch.
    monkeypatch.setenv("DISPLAY", ":0")
    env = gym.make(ENV_ID, render_mode="human").unwrapped
    monkeypatch.delenv("DISPLAY")
    with pytest.raises(RuntimeError, match="needs a display"):
        env.reset(seed=0)  # renders the first frame
    assert env._viewer is None
    env.close()


@pytest.mark.parametrize(
    ("platform", "variables", "expected"),
    [
        ("linux", {}, False),
        ("linux", {"DISPLAY": ":0"}, True),
        ("linux", {"WAYLAND_DISPLAY": "wayland-0"}, True),
        ("linux", {"DISPLAY": ""}, False),
        ("darwin", {}, True),  # no DISPLAY on macOS, yet windows open
        ("win32", {}, True),
    ],
)
def test_has_display(
    monkeypatch: pytest.MonkeyPatch, platform: str, variables: dict[str, str], expected: bool
) -> None:
    _headless(monkeypatch)
    monkeypatch.setattr(sys, "platform", platform)
    for name, value in variables.items():
        monkeypatch.setenv(name, value)
    assert vbpsmc_gym.has_display() is expected


@pytest.mark.parametrize(
    ("variables", "expected"),
    [({}, "egl"), ({"DISPLAY": ":0"}, None), ({"MUJOCO_GL": "osmesa"}, "osmesa")],
)
def test_importing_the_package_picks_egl_only_without_a_display(
    variables: dict[str, str], expected: str | None
) -> None:
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY",
                                                          "MUJOCO_GL")}  # fmt: skip
    code = "import os, vbpsmc_gym; print(os.environ.get('MUJOCO_GL'))"
    out = subprocess.run(
        [sys.executable, "-c", code], env={**env, **variables}, capture_output=True, text=True,
        check=True,
    ).stdout.strip()  # fmt: skip
    assert out == str(expected)


# ------------------------------------------------------------------------------------- PPO
@pytest.mark.slow
def test_ppo_learns_the_value_of_the_envs_returns() -> None:
    """PPO trains on the env, and what it learns is the env's: 2048 steps are far too few to
    reach goals, but they are enough for the critic to fit the returns of the rollouts
    (rewards of -0.1 to -0.3 m per step), which the untrained network misses by ~12 (its
    values start near 0). The updates change every weight, and the policy's action."""
    import copy

    import torch
    from stable_baselines3 import PPO

    env = gym.make(ENV_ID)
    model = PPO("MlpPolicy", env, n_steps=256, batch_size=64, device="cpu", seed=0, verbose=0)
    initial = copy.deepcopy(model.policy)
    obs, _ = env.reset(seed=0)
    action0, _ = model.predict(obs, deterministic=True)
    model.learn(total_timesteps=2048)
    buffer = model.rollout_buffer  # the last rollout, with its GAE returns
    observations = torch.as_tensor(buffer.observations.reshape(-1, *env.observation_space.shape))
    returns = torch.as_tensor(buffer.returns.reshape(-1))

    def value_error(policy: torch.nn.Module) -> float:
        """The critic's mean squared error on the rollout's returns."""
        with torch.no_grad():
            values = policy.predict_values(observations).flatten()
        return float(torch.mean((values - returns) ** 2))

    error = {"initial": value_error(initial), "trained": value_error(model.policy)}
    assert error["trained"] < 0.25 * error["initial"], error  # measured 5.4 against 146
    before, after = initial.state_dict(), model.policy.state_dict()
    assert all(torch.isfinite(w).all() for w in after.values())
    assert [k for k in before if torch.equal(before[k], after[k])] == []
    action, _ = model.predict(obs, deterministic=True)
    assert env.action_space.contains(action.astype(np.float32))
    assert not np.array_equal(action, action0)
    env.close()
