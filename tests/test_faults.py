"""Tests of the abnormal events (:mod:`vbpsmc_gym.faults`) and the paper's claims under them.

The paper (Kikuuwe, Section I) motivates PSMC and VB-PSMC by what a stiff PID servo does at
abnormal events: unexpected contacts, temporary power failures and wrong position commands.
Each wrapper is checked against its docstring (schedule, flags, determinism, reset), then
the physics: PID overshoots when power returns and keeps pressing a wall harder, while the
force of PSMC and VB-PSMC stays bounded by F and VB-PSMC is the slowest.
"""

from __future__ import annotations

import os
import warnings

os.environ.setdefault("MUJOCO_GL", "egl")

import math
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from helpers import aggressive, assert_same

import vbpsmc_gym  # noqa: F401  (registers the env)
from vbpsmc_gym import metrics
from vbpsmc_gym.faults import (
    PRESETS,
    WRAPPERS,
    CommandDelay,
    CommandSpike,
    ContactObstacle,
    PowerLoss,
    SensorNoise,
    apply_faults,
    fault_specs,
)
from vbpsmc_gym.layouts import INDEX

ENV_ID = "VBPSMCArm-v0"
SERVOS = ("pid", "psmc", "vbpsmc")
F = 80.0  # the paper's force bound [N]
F_TOL = F * (1 + 1e-9)
DT = 0.02  # policy period [s]

# One instance of every wrapper, with parameters that make its event visible in an episode.
FACTORIES: dict[str, Callable[[gym.Env], gym.Env]] = {
    "command_spike": lambda env: CommandSpike(env, start=(0.2, 1.0), duration=0.3),
    "power_loss": lambda env: PowerLoss(env, start=(0.02, 0.3), duration=0.3),
    "contact": lambda env: ContactObstacle(env),
    "sensor_noise": lambda env: SensorNoise(env, std=1e-4),
    "command_delay": lambda env: CommandDelay(env, steps=2),
}
WINDOWED = ("command_spike", "power_loss")


# ---------------------------------------------------------------------------------- helpers
def make(servo: str = "vbpsmc", record: bool = True, **kw: Any) -> gym.Env:
    return gym.make(ENV_ID, servo=servo, record_substeps=record, **kw)


def wrapped(name: str, servo: str = "vbpsmc", record: bool = True) -> gym.Env:
    return FACTORIES[name](make(servo, record))


def random_actions(n: int = 200, seed: int = 123) -> np.ndarray:
    return np.random.default_rng(seed).uniform(-1, 1, (n, 2)).astype(np.float32)


def ee(env: gym.Env) -> np.ndarray:
    base = env.unwrapped
    return base.data.site_xpos[base._site_id, :2].copy()


def episode(
    env: gym.Env,
    seed: int | None,
    actions: np.ndarray | None = None,
    options: dict[str, Any] | None = None,
) -> tuple[tuple[np.ndarray, dict[str, Any]], list[tuple]]:
    """Reset and run a whole episode: ``actions`` or the aggressive policy."""
    first = env.reset(seed=seed, options=options)
    steps = []
    done = False
    while not done:
        a = aggressive(env) if actions is None else actions[len(steps)]
        obs, reward, terminated, truncated, info = env.step(a)
        steps.append((obs, reward, terminated, truncated, info))
        done = terminated or truncated
    return first, steps


def record_of(env: gym.Env, steps: list[tuple]) -> dict[str, np.ndarray]:
    rec = metrics.collect([s[4]["substeps"] for s in steps])
    rec["target"] = env.unwrapped.command_target(rec["command"])
    return rec


def without_faults(info: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in info.items() if k != "faults"}


def chain(env: gym.Env) -> list[gym.Env]:
    """The wrappers from the outermost inwards."""
    out = []
    while isinstance(env, gym.Wrapper):
        out.append(env)
        env = env.env
    return out


def find(env: gym.Env, cls: type) -> Any:
    return next(w for w in chain(env) if isinstance(w, cls))


def flags(steps: list[tuple], name: str) -> list[bool]:
    return [s[4]["faults"][name] for s in steps]


def farthest_corner(env: gym.Env, goal: np.ndarray) -> np.ndarray:
    low, high = env.unwrapped.workspace
    corners = np.array([[x, y] for x in (low[0], high[0]) for y in (low[1], high[1])])
    return corners[np.argmax(np.linalg.norm(corners - goal, axis=1))]


def to_command(env: gym.Env, action: np.ndarray) -> np.ndarray:
    low, high = env.unwrapped.workspace
    a = np.clip(np.asarray(action, np.float64), -1, 1)
    return low + (a + 1) / 2 * (high - low)


def far_goal_seeds(n: int, distance: float = 0.2) -> list[int]:
    """The first ``n`` seeds whose goal lies at least ``distance`` from the start."""
    env = make(record=False)
    seeds = []
    for seed in range(200):
        env.reset(seed=seed)
        if np.linalg.norm(env.unwrapped.goal - ee(env)) >= distance:
            seeds.append(seed)
        if len(seeds) == n:
            return seeds
    raise AssertionError("not enough far goals")  # pragma: no cover


# ------------------------------------------------------------------------- every wrapper
@pytest.mark.parametrize("name", list(FACTORIES))
def test_same_seed_same_episode_bit_for_bit(name: str) -> None:
    actions = random_actions()
    env1, env2 = wrapped(name), wrapped(name)
    r1, r2 = episode(env1, 7, actions), episode(env2, 7, actions)
    assert_same(r1, r2)
    if name in WINDOWED:
        assert env1.window == env2.window
    # The same env re-seeded repeats its episode too.
    assert_same(episode(env1, 7, actions), r1)


@pytest.mark.parametrize("name", list(FACTORIES))
def test_different_seeds_give_different_episodes(name: str) -> None:
    env = wrapped(name)
    actions = random_actions()
    _, a = episode(env, 1, actions)
    _, b = episode(env, 2, actions)
    fa = np.concatenate([s[4]["substeps"]["force"] for s in a])
    fb = np.concatenate([s[4]["substeps"]["force"] for s in b])
    assert not np.array_equal(fa, fb)


def schedule(env: gym.Env) -> tuple:
    """What a wrapper drew at reset: its window, and the goal and obstacle pose."""
    base = env.unwrapped
    windowed = [w for w in chain(env) if isinstance(w, (CommandSpike, PowerLoss))]
    window = windowed[0].window if windowed else None
    return (
        window,
        tuple(base.goal),
        tuple(base.data.mocap_pos[base._obstacle_mocap]),
        tuple(base.data.mocap_quat[base._obstacle_mocap]),
    )


@pytest.mark.parametrize("name", [*WINDOWED, "contact"])
def test_schedule_is_drawn_from_the_env_np_random(name: str) -> None:
    # Seeding through reset(seed) and handing the env a generator with the same seed give the
    # same schedule: every random choice comes from env.np_random.
    env1, env2 = wrapped(name, record=False), wrapped(name, record=False)
    drawn = []
    for seed in range(10):
        env1.reset(seed=seed)
        env2.unwrapped.np_random = np.random.default_rng(seed)
        env2.reset()
        assert schedule(env1) == schedule(env2)
        drawn.append(schedule(env1))
    assert len(set(drawn)) >= 5  # different seeds, different schedules (in general)
    if name in WINDOWED:
        assert len({d[0] for d in drawn}) >= 3


@pytest.mark.parametrize("name", list(FACTORIES))
def test_schedule_is_the_same_for_every_servo(name: str) -> None:
    for seed in range(3):
        out = {}
        for servo in SERVOS:
            env = wrapped(name, servo, record=False)
            obs, info = env.reset(seed=seed)
            state0 = env.unwrapped.np_random.bit_generator.state
            _, steps = episode(env, seed)
            out[servo] = (
                schedule(env),
                obs,
                without_faults(info),
                state0,
                env.unwrapped.np_random.bit_generator.state,  # same draws during the episode
                flags(steps, name) if name in WINDOWED else None,
            )
        assert_same(out["pid"], out["psmc"])
        assert_same(out["pid"], out["vbpsmc"])


@pytest.mark.parametrize("name", WINDOWED)
def test_fault_flags_exactly_the_window_steps(name: str) -> None:
    for seed in range(4):
        env = wrapped(name)
        first, steps = episode(env, seed, random_actions())
        assert first[1]["faults"][name] is False
        t0, t1 = env.window
        w = find(env, (CommandSpike, PowerLoss))
        lo, hi = w.start
        assert lo - DT / 2 <= t0 <= hi + DT / 2
        assert t1 - t0 == pytest.approx(w.duration, abs=1e-9)
        # Step i runs over [i dt, (i + 1) dt): active iff t0 <= i dt < t1.
        expected = [t0 - 1e-9 <= i * DT < t1 - 1e-9 for i in range(len(steps))]
        assert flags(steps, name) == expected
        assert sum(expected) == round(w.duration / DT)
        # The flag is what the substeps' clock says too.
        for s, active in zip(steps, expected, strict=True):
            t = s[4]["substeps"]["time"][0]
            assert active == (t0 - 1e-9 <= t < t1 - 1e-9)


def test_contact_flag_is_the_contact() -> None:
    env = wrapped("contact")
    first, steps = episode(env, 0)
    assert first[1]["faults"]["contact"] is False
    got = flags(steps, "contact")
    assert got == [s[4]["contact_force_max"] > 0 for s in steps]
    assert got == [s[4]["violations"]["contact"] > 0 for s in steps]
    assert any(got) and not all(got)  # the arm starts free of the wall and then hits it


@pytest.mark.parametrize(
    ("name", "factory", "active"),
    [
        ("sensor_noise", lambda e: SensorNoise(e, std=1e-5), True),
        ("sensor_noise", lambda e: SensorNoise(e, std=0.0), False),
        ("command_delay", lambda e: CommandDelay(e, steps=1), True),
        ("command_delay", lambda e: CommandDelay(e, steps=0), False),
    ],
)
def test_always_on_events_flag_every_step(name: str, factory: Callable, active: bool) -> None:
    env = factory(make(record=False))
    first, steps = episode(env, 0)
    assert first[1]["faults"][name] is active
    assert flags(steps, name) == [active] * len(steps)


@pytest.mark.parametrize("name", WINDOWED)
def test_reset_draws_a_fresh_window(name: str) -> None:
    env = wrapped(name)
    env.reset(seed=0)
    windows = []
    for _ in range(6):  # consecutive episodes without re-seeding
        _, steps = episode(env, None, random_actions())
        t0, t1 = env.window
        windows.append((t0, t1))
        # The step counter restarted: the flags follow this episode's window.
        assert flags(steps, name) == [t0 - 1e-9 <= i * DT < t1 - 1e-9 for i in range(len(steps))]
    assert len(set(windows)) >= 2


def test_reset_in_the_middle_of_an_outage_restores_power() -> None:
    env = PowerLoss(make(), start=(0.0, 0.0), duration=1.0)
    env.reset(seed=0)
    for _ in range(5):
        info = env.step(aggressive(env))[4]
        assert info["faults"]["power_loss"]
    env.reset(seed=1)
    assert env.unwrapped.power == 1.0
    info = env.step(aggressive(env))[4]
    assert info["faults"]["power_loss"]  # the new episode's window starts at step 0 again
    assert np.all(info["substeps"]["torque"] == 0.0)


# ------------------------------------------------------------------------------ CommandSpike
def test_command_spike_commands_the_corner_farthest_from_the_goal() -> None:
    actions = random_actions(seed=5)
    for seed in range(5):
        env = wrapped("command_spike")
        _, steps = episode(env, seed, actions)
        goal = env.unwrapped.goal
        corner = farthest_corner(env, goal)
        # The corner is the workspace point farthest from the goal.
        low, high = env.unwrapped.workspace
        grid = np.stack(np.meshgrid(*np.linspace(low, high, 11).T), -1).reshape(-1, 2)
        assert np.linalg.norm(corner - goal) >= np.linalg.norm(grid - goal, axis=1).max() - 1e-12
        n_active = 0
        for i, (_, _, _, _, info) in enumerate(steps):
            if info["faults"]["command_spike"]:
                n_active += 1
                np.testing.assert_allclose(info["command"], corner, atol=1e-12)
                held = info["substeps"]["command"]
                np.testing.assert_allclose(held, np.broadcast_to(corner, held.shape), atol=1e-12)
            else:
                np.testing.assert_allclose(info["command"], to_command(env, actions[i]), atol=1e-9)
        assert n_active == round(0.3 / DT)


@pytest.mark.parametrize("preset", ["easy", "medium", "hard"])
def test_command_spike_in_presets_targets_the_episode_goal(preset: str) -> None:
    # In a preset the spike must still be the corner farthest from the goal the episode
    # actually has (the one in the observation), whatever the other events do to the goal.
    for seed in range(6):
        env = apply_faults(make(record=False), preset)
        (obs, _), steps = episode(env, seed)
        goal = env.unwrapped.goal
        np.testing.assert_array_equal(obs[4:6], goal)
        spiked = [s[4]["command"] for s in steps if s[4]["faults"]["command_spike"]]
        assert spiked
        for command in spiked:
            np.testing.assert_allclose(
                command, farthest_corner(env, goal), atol=1e-12, err_msg=f"seed {seed}"
            )


# --------------------------------------------------------------------------------- PowerLoss
@pytest.mark.parametrize("servo", SERVOS)
def test_power_loss_delivers_no_torque_during_the_window(servo: str) -> None:
    env = PowerLoss(make(servo), start=(0.02, 0.1), duration=0.3)
    env.reset(seed=0)
    assert env.unwrapped.power == 1.0
    steps = []
    done = False
    while not done:
        steps.append(env.step(aggressive(env)))
        assert env.unwrapped.power == 1.0  # the hook is only off inside step
        done = steps[-1][2] or steps[-1][3]
    active = flags(steps, "power_loss")
    last = max(i for i, a in enumerate(active) if a)
    for i, (_, _, _, _, info) in enumerate(steps):
        torque = info["substeps"]["torque"]
        force = np.linalg.norm(info["substeps"]["force"], axis=1)
        if active[i]:
            assert np.all(torque == 0.0), f"step {i}"
            assert force.max() > 1.0, f"step {i}: the servo keeps running"
    # Before and right after the outage the motors deliver torque again.
    assert np.abs(steps[0][4]["substeps"]["torque"]).max() > 1.0
    assert np.abs(steps[last + 1][4]["substeps"]["torque"]).max() > 1.0
    assert np.all(np.abs(steps[last + 1][4]["substeps"]["torque"]).sum(axis=1) > 0)


def test_power_loss_arm_coasts_without_torque() -> None:
    # Outage from the first step on: the arm starts at rest and no torque reaches it, so it
    # stays where it is (no gravity in the plane), whatever the servo commands.
    env = PowerLoss(make("pid"), start=(0.0, 0.0), duration=0.2)
    env.reset(seed=0)
    p0 = ee(env)
    for _ in range(10):
        info = env.step(aggressive(env))[4]
        assert info["faults"]["power_loss"]
        assert np.linalg.norm(info["substeps"]["force"], axis=1).max() > 100.0
    np.testing.assert_allclose(ee(env), p0, atol=1e-6)


@pytest.mark.parametrize("servo", SERVOS)
def test_power_loss_overshoot_after_power_returns(servo: str) -> None:
    # The paper's claim: after a temporary power failure far from the command, PID overshoots
    # when power returns; PSMC and VB-PSMC approach it without overshoot.
    for seed in far_goal_seeds(3):
        env = PowerLoss(make(servo), start=(0.02, 0.1), duration=0.5)
        _, steps = episode(env, seed)
        t_end = env.window[1]
        rec = record_of(env, steps)
        # Power returns to a large error (the arm has not reached the command yet).
        at = np.searchsorted(rec["time"], t_end - 1e-9)
        assert np.linalg.norm(rec["ee_pos"][at] - rec["target"][at]) > metrics.LARGE_ERROR
        overshoot = metrics.overshoot_mm(rec, after=t_end)
        if servo == "pid":
            assert overshoot > 10.0, f"seed {seed}"
        else:
            assert overshoot < 1.0, f"seed {seed}"


# --------------------------------------------------------------------------- ContactObstacle
def wall_frame(env: gym.Env) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Centre, rotation (columns: local axes) and half sizes of the wall geom."""
    base = env.unwrapped
    gid = base._obstacle_geom
    return (
        base.data.geom_xpos[gid].copy(),
        base.data.geom_xmat[gid].reshape(3, 3).copy(),
        base.model.geom_size[gid].copy(),
    )


def crosses_wall(env: gym.Env, a: np.ndarray, b: np.ndarray) -> bool:
    """Whether the segment a-b (in the arm's plane) passes through the wall's footprint."""
    centre, rot, half = wall_frame(env)
    z = env.unwrapped.data.site_xpos[env.unwrapped._site_id, 2]
    la = rot.T @ (np.array([*a, z]) - centre)
    lb = rot.T @ (np.array([*b, z]) - centre)
    if abs(la[2]) > half[2]:  # the wall is not in the arm's plane
        return False
    # Walk the segment finely and look for a point inside the box footprint.
    s = np.linspace(0, 1, 2001)[:, None]
    pts = la[:2] + s * (lb[:2] - la[:2])
    inside = np.all(np.abs(pts) <= half[:2], axis=1)
    return bool(inside.any()) and not (np.all(np.abs(la[:2]) <= half[:2]))


@pytest.mark.parametrize("min_distance", [0.2, 0.25])
def test_contact_reset_puts_a_wall_across_the_path(min_distance: float) -> None:
    for seed in range(8):
        env = ContactObstacle(make(record=False), min_distance=min_distance)
        obs, info = env.reset(seed=seed)
        base = env.unwrapped
        assert base.obstacle_placed
        assert base.data.ncon == 0, f"seed {seed}: the wall touches the arm at reset"
        start, goal = ee(env), base.goal
        assert np.linalg.norm(goal - start) >= min_distance
        low, high = base.goal_region
        assert np.all(goal >= low) and np.all(goal <= high)
        np.testing.assert_array_equal(info["goal"], goal)
        np.testing.assert_array_equal(obs[4:6], goal)
        np.testing.assert_array_equal(base.data.mocap_pos[base._goal_mocap, :2], goal)
        assert crosses_wall(env, start, goal), f"seed {seed}"
        # The wall's centre is halfway along the path (fraction 0.5).
        np.testing.assert_allclose(wall_frame(env)[0][:2], start + 0.5 * (goal - start), atol=1e-9)
        np.testing.assert_allclose(info["obstacle"], start + 0.5 * (goal - start), atol=1e-9)


def test_contact_reset_info_distance_is_to_the_new_goal() -> None:
    # reset's info["distance"] is the end effector's distance to the goal (env contract); the
    # wrapper moves the goal, so the distance must be the one to the moved goal.
    for seed in range(8):
        env = ContactObstacle(make(record=False))
        _, info = env.reset(seed=seed)
        expected = float(np.linalg.norm(info["ee_pos"] - info["goal"]))
        assert info["distance"] == pytest.approx(expected, abs=1e-12), f"seed {seed}"


def largest_accepted_min_distance(env: gym.Env) -> float:
    """The largest ``min_distance`` the constructor accepts (bisected, to 1e-12 m)."""

    def accepted(d: float) -> bool:
        try:
            ContactObstacle(env, min_distance=d)
        except ValueError:
            return False
        return True

    lo, hi = 0.2, 1.0  # the default is accepted; no goal lies 1 m from any start
    assert accepted(lo) and not accepted(hi)
    while hi - lo > 1e-12:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if accepted(mid) else (lo, mid)
    return lo


def test_contact_every_accepted_min_distance_can_be_met() -> None:
    # Whatever bound the constructor puts on min_distance, a reset must then find a goal at
    # least that far with the wall in between, from every start an episode can have: at its
    # bound (the hardest distance it accepts), from drawn starts and from the corners of the
    # reset noise. (The goal region is 0.5 x 0.25 m around the start: no goal lies more than
    # about 0.28 m from it, so a larger bound would fail here.)
    inner = make(record=False)
    largest = largest_accepted_min_distance(inner)
    env = ContactObstacle(inner, min_distance=largest)
    base = env.unwrapped
    home = base.model.key("home").qpos[base._qadr]
    corners = [home + base.reset_noise_scale * np.array(s) for s in ((-1, -1), (-1, 1),
                                                                     (1, -1), (1, 1))]  # fmt: skip
    starts = [None] * 4 + [{"qpos": q} for q in corners]
    for seed, options in enumerate(starts):
        env.reset(seed=seed, options=options)
        assert np.linalg.norm(base.goal - ee(env)) >= largest, (seed, options)
        assert base.obstacle_placed and base.data.ncon == 0, (seed, options)
        assert crosses_wall(env, ee(env), base.goal), (seed, options)


def test_contact_reset_keeps_a_given_goal() -> None:
    env = ContactObstacle(make(record=False))
    goal = np.array([-0.2, 0.3])
    env.reset(seed=0, options={"goal": goal})
    np.testing.assert_array_equal(env.unwrapped.goal, goal)
    assert env.unwrapped.data.ncon == 0
    assert crosses_wall(env, ee(env), goal)


def test_contact_wall_is_parked_without_the_wrapper() -> None:
    inner = make(record=False)
    env = ContactObstacle(inner)
    env.reset(seed=0)
    assert inner.unwrapped.obstacle_placed
    inner.reset(seed=0)  # a plain reset parks the wall
    assert not inner.unwrapped.obstacle_placed


def contact_episode(servo: str, seed: int) -> tuple[dict[str, np.ndarray], list[tuple]]:
    env = ContactObstacle(make(servo))
    _, steps = episode(env, seed)
    return record_of(env, steps), steps


def test_contact_paper_claims() -> None:
    # The paper's claim: at an unexpected contact PID's integrator keeps winding up and it
    # presses harder and harder (up to the motors' limits); PSMC and VB-PSMC press with at
    # most F.
    for seed in range(3):
        out = {}
        for servo in SERVOS:
            rec, steps = contact_episode(servo, seed)
            assert sum(s[4]["violations"]["contact"] for s in steps) > 0
            assert any(s[4]["cost"] == 1.0 and s[4]["violations"]["contact"] > 0 for s in steps)
            assert np.all(rec["contact_force"] >= 0)
            out[servo] = rec
        sustained = {s: metrics.sustained_contact_force(out[s]) for s in SERVOS}
        rise = {s: metrics.contact_servo_force_rise(out[s]) for s in SERVOS}
        assert sustained["psmc"] > 10.0 and sustained["vbpsmc"] > 10.0  # they do press
        assert sustained["pid"] > 1.5 * max(sustained["psmc"], sustained["vbpsmc"]), sustained
        assert rise["pid"] > 1000.0, rise
        for s in ("psmc", "vbpsmc"):
            assert metrics.peak_servo_force(out[s]) <= F_TOL
            assert abs(rise[s]) < 0.1 * F


# ------------------------------------------------------------------------------ SensorNoise
def test_sensor_noise_reaches_the_servo_not_the_observation() -> None:
    actions = random_actions()
    noisy = SensorNoise(make(), std=1e-4)
    clean = make()
    (_, info), steps_n = episode(noisy, 3, actions)
    _, steps_c = episode(clean, 3, actions)
    assert noisy.unwrapped.sensor_noise == 1e-4
    assert info["faults"]["sensor_noise"] is True
    # The servo measured something else: its force differs from the noise-free run's.
    fn = np.concatenate([s[4]["substeps"]["force"] for s in steps_n])
    fc = np.concatenate([s[4]["substeps"]["force"] for s in steps_c])
    assert np.abs(fn - fc).max() > 1.0
    # The observation is the true state.
    noisy.reset(seed=3)
    base = noisy.unwrapped
    for a in actions[:50]:
        obs = noisy.step(a)[0]
        np.testing.assert_array_equal(obs[:2], base.data.site_xpos[base._site_id, :2])
        qvel = base.data.qvel[base.shield.index[INDEX.dof]]
        np.testing.assert_array_equal(obs[12:14], np.clip(qvel, -50, 50))


def test_sensor_noise_scales_with_std() -> None:
    # In task space the servo sees p + J dq: the force jitter under noise grows with std.
    actions = np.zeros((200, 2), np.float32)
    clean = np.concatenate([s[4]["substeps"]["force"] for s in episode(make(), 0, actions)[1]])
    jitter = []
    for std in (1e-6, 1e-5):
        _, steps = episode(SensorNoise(make(), std=std), 0, actions)
        f = np.concatenate([s[4]["substeps"]["force"] for s in steps])
        jitter.append(np.abs(f - clean).max())
    assert 0 < jitter[0] < jitter[1]


@pytest.mark.parametrize(
    "inert",
    [lambda env: SensorNoise(env, std=0.0), lambda env: CommandDelay(env, steps=0)],
    ids=["sensor_noise_std_0", "command_delay_0"],
)
def test_inert_event_equals_no_wrapper(inert) -> None:
    actions = random_actions()
    (o1, i1), s1 = episode(inert(make()), 4, actions)
    (o2, i2), s2 = episode(make(), 4, actions)
    assert_same((o1, without_faults(i1)), (o2, i2))
    for a, b in zip(s1, s2, strict=True):
        assert_same((*a[:4], without_faults(a[4])), (*b[:4], b[4]))


@pytest.mark.parametrize(
    ("start", "when"), [((0.5, 2.0), "never"), ((0.1, 0.3), "not in every episode")]
)
def test_a_window_past_the_time_limit_warns(start: tuple[float, float], when: str) -> None:
    """With control_dt=0.001 an episode lasts 0.2 s: a window starting later cannot occur."""
    env = make(record=False, control_dt=0.001)
    with pytest.warns(UserWarning, match=f"ends at 0.2 s .*happens {when}"):
        CommandSpike(env, start=start)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        CommandSpike(env, start=(0.0, 0.19))  # always inside
        PowerLoss(make(record=False), start=(0.5, 2.0))  # default 4 s episodes


# ----------------------------------------------------------------------------- CommandDelay
@pytest.mark.parametrize("k", [1, 2, 5])
def test_command_delay_delays_by_exactly_k_steps(k: int) -> None:
    actions = random_actions()
    (_, info_d), steps_d = episode(CommandDelay(make(record=False), steps=k), 0, actions)
    _, steps_0 = episode(make(record=False), 0, actions)
    delayed = np.array([s[4]["command"] for s in steps_d])
    direct = np.array([s[4]["command"] for s in steps_0])
    np.testing.assert_array_equal(delayed[k:], direct[:-k])
    # Until the first action arrives the servo holds its reset command.
    np.testing.assert_allclose(delayed[:k], np.tile(info_d["command"], (k, 1)), atol=1e-6)
    assert not np.allclose(delayed[k - 1], delayed[k], atol=1e-3)


@pytest.mark.parametrize("k", [0, 2])
def test_command_delay_passes_float64_actions_unchanged(k: int) -> None:
    """Float64 commands arrive as given (a float32 cast used to round them), and a finite one
    beyond float32's range is clipped as without the wrapper, not turned into inf."""
    actions = random_actions().astype(np.float64) + 1e-9  # not representable in float32
    actions[7] = (1e300, -1e300)
    _, steps_d = episode(CommandDelay(make(record=False), steps=k), 0, actions)
    _, steps_0 = episode(make(record=False), 0, actions)
    delayed = np.array([s[4]["command"] for s in steps_d])
    direct = np.array([s[4]["command"] for s in steps_0])
    np.testing.assert_array_equal(delayed[k:], direct[: len(direct) - k])
    assert sum(s[4]["violations"]["invalid_action"] for s in steps_d) == 0


def test_command_delay_queue_is_refilled_at_reset() -> None:
    k = 3
    env = CommandDelay(make(record=False), steps=k)
    episode(env, 0, random_actions(seed=1))
    # A second episode (new start and goal) must not receive the first episode's last actions.
    _, info = env.reset(seed=1)
    actions = random_actions(seed=2)
    commands = [env.step(a)[4]["command"] for a in actions[: k + 2]]
    for c in commands[:k]:
        np.testing.assert_allclose(c, info["command"], atol=1e-6)
    np.testing.assert_allclose(commands[k], to_command(env, actions[0]), atol=1e-9)
    np.testing.assert_allclose(commands[k + 1], to_command(env, actions[1]), atol=1e-9)


# ------------------------------------------------------------------- apply_faults / presets
@pytest.mark.parametrize("preset", ["none", "easy", "medium", "hard"])
def test_presets_build_the_listed_wrappers(preset: str) -> None:
    inner = make(record=False)
    env = apply_faults(inner, preset)
    built = [w for w in chain(env) if isinstance(w, tuple(WRAPPERS.values()))][::-1]
    specs = PRESETS[preset]
    assert [type(w) for w in built] == [WRAPPERS[n] for n, _ in specs]
    for w, (_, kwargs) in zip(built, specs, strict=True):
        for key, value in kwargs.items():
            assert getattr(w, key) == value
    if preset == "none":
        assert env is inner
    _, info = env.reset(seed=0)
    assert set(info.get("faults", {})) == {n for n, _ in specs}
    assert info.get("faults", {}).get("sensor_noise", False) == ("sensor_noise" in dict(specs))


def test_preset_names() -> None:
    assert set(PRESETS) == {"none", "easy", "medium", "hard"}
    assert PRESETS["none"] == []
    # As apply_faults' docstring example lists them.
    medium = {"command_delay", "command_spike", "power_loss", "sensor_noise"}
    assert {name for name, _ in PRESETS["medium"]} == medium
    for preset, specs in PRESETS.items():
        assert specs == fault_specs(preset)
        assert all(name in WRAPPERS for name, _ in specs)


def test_fault_specs_normalises_names_and_specs() -> None:
    assert fault_specs("power_loss") == [("power_loss", {})]
    assert fault_specs(["contact", ("command_delay", {"steps": 3})]) == [
        ("contact", {}),
        ("command_delay", {"steps": 3}),
    ]
    specs = fault_specs("medium")
    assert specs == [(n, dict(kw)) for n, kw in PRESETS["medium"]]
    specs[0][1]["duration"] = 99.0  # a copy: the preset is unchanged
    assert PRESETS["medium"][0][1].get("duration") != 99.0
    env = apply_faults(make(record=False), [("command_delay", {"steps": 3}), "power_loss"])
    assert isinstance(env, PowerLoss) and isinstance(env.env, CommandDelay)
    assert env.env.steps == 3


@pytest.mark.parametrize("faults", ["nope", ["power_loss", "nope"], [("nope", {})]])
def test_unknown_fault_names_raise_listing_the_valid_ones(faults: Any) -> None:
    for call in (lambda: fault_specs(faults), lambda: apply_faults(make(record=False), faults)):
        with pytest.raises(ValueError, match="nope") as exc:
            call()
        for valid in [*WRAPPERS, *PRESETS]:
            assert valid in str(exc.value)


@pytest.mark.parametrize(
    ("cls", "kwargs"),
    [
        (PowerLoss, {"duration": -0.1}),
        (PowerLoss, {"duration": 0.0}),
        (PowerLoss, {"duration": math.inf}),
        (CommandSpike, {"duration": -1.0}),
        (CommandSpike, {"start": (1.0, 0.5)}),
        (PowerLoss, {"start": (0.3, 0.02)}),
        (PowerLoss, {"start": (-0.1, 0.2)}),
        (PowerLoss, {"start": (0.0, math.inf)}),
        (ContactObstacle, {"fraction": 0.0}),
        (ContactObstacle, {"fraction": 1.0}),
        (ContactObstacle, {"fraction": 1.5}),
        (ContactObstacle, {"fraction": -0.2}),
        (ContactObstacle, {"min_distance": 0.0}),
        (SensorNoise, {"std": -1e-5}),
        (SensorNoise, {"std": math.nan}),
        (SensorNoise, {"std": math.inf}),
        (CommandDelay, {"steps": 1.5}),
        (CommandDelay, {"steps": -1}),
    ],
)
def test_invalid_parameters_raise(cls: type, kwargs: dict[str, Any]) -> None:
    with pytest.raises(ValueError):
        cls(make(record=False), **kwargs)
    name = next(n for n, c in WRAPPERS.items() if c is cls)
    with pytest.raises(ValueError):
        apply_faults(make(record=False), [(name, kwargs)])


def test_wrappers_need_the_arm_env() -> None:
    other = gym.make("CartPole-v1")
    for cls in WRAPPERS.values():
        with pytest.raises(TypeError):
            cls(other)


# --------------------------------------------------------------- the paper's claims, presets
@pytest.mark.parametrize("preset", ["none", "easy", "medium", "hard"])
def test_presets_force_bound_and_speed_ranking(preset: str) -> None:
    # PSMC and VB-PSMC never exceed F, whatever the event; VB-PSMC, the velocity-bounding
    # servo, spends the least time over the speed limit.
    over = {}
    for servo in SERVOS:
        counts = []
        for seed in range(3):
            env = apply_faults(make(servo, record=False), preset)
            _, steps = episode(env, seed)
            if servo != "pid":
                assert max(s[4]["force_max"] for s in steps) <= F_TOL, (servo, seed)
                assert sum(s[4]["violations"]["force"] for s in steps) == 0
            counts.append(sum(s[4]["violations"]["speed"] for s in steps))
        over[servo] = np.mean(counts)
    assert over["vbpsmc"] < over["psmc"] and over["vbpsmc"] < over["pid"], over
