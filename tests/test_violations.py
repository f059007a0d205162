"""The env's violation counts and info entries, recomputed from the substep record.

Each count of ``info["violations"]`` and each peak in ``info`` is checked against what the
recorded substeps say it must be, for settings other than the defaults (a speed tolerance, a
force bound between F and F·1.001, per-joint bounds), so that a counter that ignores a setting
or counts the wrong thing fails here. Also the event windows' rounding and the wall's place.
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import gymnasium as gym
import numpy as np
import pytest
from helpers import aggressive

import vbpsmc_gym  # noqa: F401
from vbpsmc_gym.faults import ContactObstacle, PowerLoss, SensorNoise, apply_faults
from vbpsmc_gym.sb3 import make_sb3_vec_env

ENV_ID = "VBPSMCArm-v0"


def aggressive_episode(env: gym.Env, seed: int = 0, steps: int = 200) -> list[dict]:
    """Command the goal at once (a large error: fast, saturated servos); the infos."""
    env.reset(seed=seed)
    infos = []
    for _ in range(steps):
        *_, terminated, truncated, info = env.step(aggressive(env))
        infos.append(info)
        if terminated or truncated:
            break
    return infos


@pytest.mark.parametrize("tolerance", [0.0, 0.5])
def test_speed_violations_are_the_substeps_above_the_limit_with_its_tolerance(
    tolerance: float,
) -> None:
    env = gym.make(ENV_ID, servo="pid", speed_tolerance=tolerance, record_substeps=True)
    limit = env.unwrapped.speed_limit * (1 + tolerance)
    infos = aggressive_episode(env)
    counts = [i["violations"]["speed"] for i in infos]
    expected = [
        int(np.count_nonzero(np.linalg.norm(i["substeps"]["ee_vel"], axis=1) > limit))
        for i in infos
    ]
    assert counts == expected and sum(counts) > 0
    for i in infos:  # the peak speed too
        assert i["ee_speed_max"] == np.linalg.norm(i["substeps"]["ee_vel"], axis=1).max()


@pytest.mark.parametrize(
    ("space", "servo", "bound"),
    [
        ("task", "psmc", 79.95),
        ("task", "pid", None),
        ("joint", "pid", None),
        ("joint", "psmc", (47.5, 23.9)),
    ],
    ids=["task-psmc-just-below-F", "task-pid", "joint-pid", "joint-psmc-second-joint"],
)
def test_force_violations_are_the_substeps_over_the_bound(
    space: str, servo: str, bound: float | tuple[float, float] | None
) -> None:
    """PSMC holds ||f|| = 80 N exactly: against 79.95 N (ratio 1.0006) every saturated tick
    counts. In joint space each joint has its own bound: PSMC's elbow saturates at its F of
    24 N m, over a bound of 23.9 while the shoulder stays within 47.5."""
    env = gym.make(ENV_ID, servo=servo, space=space, force_bound=bound, record_substeps=True)
    base = env.unwrapped
    infos = aggressive_episode(env)
    counts = [i["violations"]["force"] for i in infos]
    if space == "joint":
        over = [np.any(np.abs(i["substeps"]["force"]) > base.force_bound, axis=1) for i in infos]
    else:
        over = [np.linalg.norm(i["substeps"]["force"], axis=1) > base.force_bound[0] for i in infos]
    assert counts == [int(np.count_nonzero(o)) for o in over] and sum(counts) > 0
    if bound is not None and space == "joint":  # the second joint's bound alone counts too
        second_only = [
            np.count_nonzero(
                (np.abs(i["substeps"]["force"][:, 1]) > base.force_bound[1])
                & (np.abs(i["substeps"]["force"][:, 0]) <= base.force_bound[0])
            )
            for i in infos
        ]
        assert sum(second_only) > 0


def test_contact_counts_every_pressing_substep_and_the_peak_force() -> None:
    env = ContactObstacle(gym.make(ENV_ID, servo="vbpsmc", record_substeps=True))
    infos = aggressive_episode(env, seed=3)
    pressing = [int(np.count_nonzero(i["substeps"]["contact_force"] > 0)) for i in infos]
    assert max(pressing) == env.unwrapped.n_substeps  # whole steps against the wall
    for i, n in zip(infos, pressing, strict=True):
        # found contacts include those without force yet: at least the pressing ticks
        assert i["violations"]["contact"] >= n
        assert i["contact_force_max"] == i["substeps"]["contact_force"].max()
        assert i["cost"] == float(any(v > 0 for v in i["violations"].values()))


def test_distance_is_the_euclidean_distance_to_the_goal() -> None:
    env = gym.make(ENV_ID, servo="vbpsmc")
    _, info = env.reset(seed=1)
    for i in [info, *aggressive_episode(env, seed=1, steps=30)]:
        expected = float(np.sqrt(np.sum((i["ee_pos"] - i["goal"]) ** 2)))
        assert i["distance"] == pytest.approx(expected, rel=1e-12, abs=1e-15)


def test_joint_velocities_in_the_observation_are_clipped_into_its_bounds() -> None:
    """Every entry, the last two (joint velocities, +-50 rad/s) included."""
    env = gym.make(ENV_ID, control_dt=0.001)  # one tick: the velocity has no time to decay
    base = env.unwrapped
    env.reset(seed=0)
    base.data.qvel[:] = (100.0, -100.0)  # beyond the bounds
    obs, *_ = env.step(np.zeros(2, np.float32))
    space = env.observation_space
    assert np.all(obs >= space.low) and np.all(obs <= space.high)
    np.testing.assert_array_equal(obs[12:14], (space.high[12], space.low[13]))


def test_sensor_noise_has_the_given_standard_deviation() -> None:
    std = 1e-3
    env = SensorNoise(gym.make(ENV_ID), std=std)
    base = env.unwrapped
    env.reset(seed=0)
    draws = []
    for _ in range(100):
        env.step(np.zeros(2, np.float32))
        draws.append(base.shield.noise.copy())  # this step's encoder noise, one row per tick
    sample = np.concatenate(draws)
    assert sample.shape == (100 * base.n_substeps, 2)
    # 4000 draws: the sample std lies within 5% of std with overwhelming probability
    assert np.std(sample) == pytest.approx(std, rel=0.05)
    assert abs(np.mean(sample)) < 5 * std / np.sqrt(sample.size)


def test_windows_are_rounded_to_whole_policy_steps() -> None:
    """0.58 s / 0.02 s is 28.999999999999996 in floats: the window starts at step 29 and
    lasts 29 steps (truncating would give 28 and 28)."""
    env = PowerLoss(gym.make(ENV_ID), start=(0.58, 0.58), duration=0.58)
    env.reset(seed=0)
    active = []
    for _ in range(80):
        *_, info = env.step(np.zeros(2, np.float32))
        active.append(info["faults"]["power_loss"])
    assert np.flatnonzero(active).tolist() == list(range(29, 58))


@pytest.mark.parametrize("fraction", [0.3, 0.7])
def test_the_wall_stands_at_its_fraction_of_the_path(fraction: float) -> None:
    env = ContactObstacle(gym.make(ENV_ID), fraction=fraction)
    _, info = env.reset(seed=2)
    base = env.unwrapped
    ee = base.data.site_xpos[base._site_id, :2]
    np.testing.assert_allclose(info["obstacle"], ee + fraction * (info["goal"] - ee), atol=1e-12)


def test_sb3_adapter_reset_restarts_the_episode_counts() -> None:
    """After a reset in mid-episode, Monitor's episode length and return start from zero."""
    venv = make_sb3_vec_env(2, servo="vbpsmc")
    venv.seed(0)
    venv.reset()
    zeros = np.zeros((2, 2), np.float32)
    for _ in range(3):
        venv.step(zeros)
    venv.seed(0)
    venv.reset()
    rewards = np.zeros(2)
    for _ in range(200):
        _, r, dones, infos = venv.step(zeros)
        rewards += r.astype(np.float64)
    assert dones.all()
    assert [i["episode"]["l"] for i in infos] == [200, 200]
    np.testing.assert_allclose([i["episode"]["r"] for i in infos], rewards, atol=1e-4)
    venv.close()


def test_the_hard_preset_keeps_cost_equal_to_any_violation() -> None:
    env = apply_faults(gym.make(ENV_ID, servo="pid", space="joint"), "hard")
    for seed in range(3):
        for i in aggressive_episode(env, seed=seed):
            assert i["cost"] == float(any(v > 0 for v in i["violations"].values()))


def test_joint_limit_violations_count_ticks_and_cost_on_their_own() -> None:
    """PID overshoots into both joints' upper limits, then the lower ones. With the speed and
    force bounds out of reach the joint limits are the only violation: each such step costs
    1, and a tick with both joints beyond counts once."""
    env = gym.make(ENV_ID, servo="pid", space="joint", force_bound=1e9, speed_limit=1e3)
    env.reset(seed=0)
    n = env.unwrapped.n_substeps
    counts = {}
    for phase, action in (("upper", (1.0, 1.0)), ("lower", (-1.0, -1.0))):
        counts[phase] = 0
        for _ in range(100):
            *_, info = env.step(np.array(action, np.float32))
            v = info["violations"]
            assert v["speed"] == v["force"] == v["contact"] == v["invalid_action"] == 0
            assert 0 <= v["joint_limit"] <= n
            assert info["cost"] == float(v["joint_limit"] > 0)
            counts[phase] += v["joint_limit"]
    assert counts["upper"] > 0 and counts["lower"] > 0


def test_reset_noise_is_uniform_within_its_scale_on_both_sides() -> None:
    scale = 0.05
    env = gym.make(ENV_ID, reset_noise_scale=scale)
    base = env.unwrapped
    home = base.model.key_qpos[base._home_key][base._qadr]
    offsets = []
    for seed in range(40):
        env.reset(seed=seed)
        offsets.append(base.data.qpos[base._qadr] - home)
    offsets = np.array(offsets)
    assert np.all(np.abs(offsets) <= scale)
    assert (offsets < -scale / 2).any() and (offsets > scale / 2).any()  # both sides, wide
