"""``ServoShield`` on Gymnasium's MuJoCo envs: ``VBPSMCReacher-v0`` and ``VBPSMCPusher-v0``."""

from __future__ import annotations

import warnings

import gymnasium as gym
import mujoco
import numpy as np
import pytest

import vbpsmc_gym  # noqa: F401  (registers the ids)
from vbpsmc_gym.layouts import PARAM
from vbpsmc_gym.wrappers import ServoShield

IDS = ("VBPSMCReacher-v0", "VBPSMCPusher-v0")
PEERS = {"VBPSMCReacher-v0": "Reacher-v5", "VBPSMCPusher-v0": "Pusher-v5"}
#: Each env in joint space, and Reacher in task space (its fingertip in x-y).
CASES = [(env_id, "joint") for env_id in IDS] + [("VBPSMCReacher-v0", "task")]


@pytest.mark.parametrize("env_id", IDS)
def test_the_physics_is_re_timed_to_the_tick_and_dt_kept(env_id: str) -> None:
    peer = gym.make(PEERS[env_id]).unwrapped
    env = gym.make(env_id)
    base = env.unwrapped
    assert base.model.opt.timestep == 0.001
    assert base.dt == pytest.approx(peer.dt, rel=1e-12)
    assert base.frame_skip == round(peer.dt / 0.001)
    assert base.model.opt.integrator == mujoco.mjtIntegrator.mjINT_EULER  # what the loop does
    assert env.action_space == gym.spaces.Box(-1.0, 1.0, peer.action_space.shape, np.float32)
    assert env.observation_space == peer.observation_space
    assert env.spec.max_episode_steps == gym.spec(PEERS[env_id]).max_episode_steps


@pytest.mark.parametrize(("env_id", "space"), CASES)
def test_info_has_the_peers_keys_and_the_shields(env_id: str, space: str) -> None:
    env = gym.make(env_id, record_substeps=True, space=space)
    env.reset(seed=0)
    _, _, _, _, peer_info = _peer_step(env_id)
    _, _, terminated, truncated, info = env.step(env.action_space.sample())
    assert set(peer_info) <= set(info)
    for key in ("ee_pos", "ee_speed_max", "force_max", "force_ratio_max", "command", "proxy",
                "cost", "violations", "sim_unstable", "invalid_action"):  # fmt: skip
        assert key in info, key
    n, k = env.action_space.shape[0], env.unwrapped.frame_skip
    sub = info["substeps"]
    assert {"time", "qvel", "ee_pos", "ee_vel", "command", "proxy", "force", "torque"} <= set(sub)
    dims = 3 if space == "joint" else 2  # (the servo's point: the fingertip in x-y)
    assert sub["qvel"].shape == sub["torque"].shape == (k, n)
    assert sub["ee_pos"].shape == (k, dims) and sub["proxy"].shape == (k, len(info["proxy"]))
    assert not terminated and not truncated
    assert env.get_wrapper_attr("servo") is env.get_wrapper_attr("shield").servo


def _peer_step(env_id: str) -> tuple:
    peer = gym.make(PEERS[env_id])
    peer.reset(seed=0)
    return peer.step(peer.action_space.sample())


@pytest.mark.parametrize(("env_id", "space"), CASES)
def test_the_control_cost_is_the_applied_controls(env_id: str, space: str) -> None:
    """``reward_ctrl`` is the peer's weight times the step's mean ``Σ ctrl²`` over its ticks."""
    env = gym.make(env_id, record_substeps=True, space=space)
    env.reset(seed=1)
    base = env.unwrapped
    weight = base._reward_control_weight
    gear = base.model.actuator_gear[:, 0]
    rng = np.random.default_rng(0)
    for _ in range(10):
        _, reward, _, _, info = env.step(rng.uniform(-1, 1, env.action_space.shape))
        ctrl = info["substeps"]["torque"] / gear  # the motors' controls, tick by tick
        expected = -weight * np.mean(np.sum(ctrl**2, axis=1))
        assert info["reward_ctrl"] == pytest.approx(expected, rel=1e-12, abs=1e-15)
        terms = [v for k, v in info.items() if k.startswith("reward_")]
        assert reward == pytest.approx(sum(terms), rel=1e-12)


@pytest.mark.parametrize("env_id", IDS)
def test_the_default_gains_hold_commands_across_the_joint_ranges(env_id: str) -> None:
    """Stable over the peer's ranges: every held command ends with the arm still, and where no
    new contact blocks it (Pusher's arm reaches the table), reached and held within F without
    the limit cycle the paper's gains give on Pusher (torque saturated standing still)."""
    env = gym.make(env_id, record_substeps=True)
    servo = env.get_wrapper_attr("servo")
    F = servo.params[PARAM.F]
    rng = np.random.default_rng(4)
    reached = 0
    for trial in range(5):
        env.reset(seed=trial)
        contacts = env.unwrapped.data.ncon
        action = rng.uniform(-1, 1, env.action_space.shape)
        for _ in range(round(3.0 / env.unwrapped.dt)):  # 3 s on one command
            _, _, terminated, _, info = env.step(action)
            assert not terminated
            assert np.all(np.abs(info["substeps"]["force"]) <= F * (1 + 1e-9))
        sub = info["substeps"]
        assert np.abs(sub["qvel"]).max() < 0.05  # still
        if env.unwrapped.data.ncon > contacts:
            continue  # pressing on what it met, at most F
        q = env.get_wrapper_attr("shield").measure()
        np.testing.assert_allclose(q, env.get_wrapper_attr("command_of")(action), atol=0.02)
        saturated = np.mean(np.abs(sub["force"]) >= F * (1 - 1e-6))
        assert saturated < 0.05, saturated
        reached += 1
    assert reached >= 2


@pytest.mark.parametrize("env_id", IDS)
def test_vbpsmc_bounds_the_joint_speed_where_pid_does_not(env_id: str) -> None:
    peaks = {}
    for servo in ("vbpsmc", "pid"):
        env = gym.make(env_id, servo=servo, record_substeps=True)
        env.reset(seed=0)
        peak = 0.0
        for t in range(40):
            action = np.full(env.action_space.shape, 0.9 if (t // 10) % 2 else -0.9)
            peak = max(peak, np.abs(env.step(action)[4]["substeps"]["qvel"]).max())
        peaks[servo] = peak
    V = gym.make(env_id).get_wrapper_attr("servo").params[PARAM.V]
    assert peaks["vbpsmc"] < 1.3 * V.max() < peaks["pid"], peaks


@pytest.mark.parametrize(("env_id", "space"), CASES)
def test_same_seed_same_trajectory_and_nan_actions_hold_the_command(
    env_id: str, space: str
) -> None:
    runs = []
    for _ in range(2):
        env = gym.make(env_id, space=space)
        obs, _ = env.reset(seed=3)
        out = [obs]
        rng = np.random.default_rng(1)
        held = None
        for t in range(30):
            action = rng.uniform(-1, 1, env.action_space.shape)
            if t == 7:
                action[0] = np.nan
            obs, reward, _, _, info = env.step(action)
            out += [obs, np.float64(reward), info["command"]]
            if t == 7:
                assert info["invalid_action"] and info["violations"]["invalid_action"] == 1
                np.testing.assert_array_equal(info["command"], held)
            held = info["command"]
        runs.append(out)
    for a, b in zip(*runs, strict=True):
        assert np.array_equal(a, b)


@pytest.mark.parametrize(("env_id", "space"), CASES)
def test_gymnasiums_and_sb3s_checkers_warn_no_more_than_for_the_peer(
    env_id: str, space: str
) -> None:
    from gymnasium.utils.env_checker import check_env
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    def warnings_of(env: gym.Env) -> set[str]:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            check_env(env, skip_render_check=True)
            sb3_check_env(env, warn=True)
        # Gymnasium's note that it checks a wrapper (``is different from the unwrapped
        # version``) says how the checker was called, not what the env does: ServoShield is a
        # wrapper by design, and it is checked as itself.
        return {
            str(w.message) for w in caught if "different from the unwrapped" not in str(w.message)
        }

    from vbpsmc_gym import servo_shield

    peer = warnings_of(gym.make(PEERS[env_id]).unwrapped)
    make = servo_shield.shielded_reacher if "Reacher" in env_id else servo_shield.shielded_pusher
    ours = warnings_of(make(space=space))  # ServoShield itself, without gym.make's wrappers
    assert ours <= peer, ours - peer


def test_keywords_pass_through_gym_make_and_bad_input_is_refused() -> None:
    env = gym.make("VBPSMCReacher-v0", servo="psmc", servo_params={"F": (50.0, 40.0)},
                   speed_limit=0.3, reward_control_weight=0.5)  # fmt: skip
    assert env.get_wrapper_attr("servo").name == "psmc"
    np.testing.assert_array_equal(env.get_wrapper_attr("servo").params[PARAM.F], [50.0, 40.0])
    assert env.get_wrapper_attr("speed_limit") == 0.3
    assert env.unwrapped._reward_control_weight == 0.5  # the peer's own keyword
    with pytest.raises(TypeError, match="MujocoEnv"):
        ServoShield(gym.make("CartPole-v1"))
    with pytest.raises(ValueError, match="space must be 'joint' or 'task'"):
        gym.make("VBPSMCReacher-v0", space="cartesian")
    with pytest.raises(ValueError, match=r"7 joints .*redundant.*null-space"):
        gym.make("VBPSMCPusher-v0", space="task")
    with pytest.raises(ValueError, match="unknown servo 'nope'"):
        gym.make("VBPSMCReacher-v0", servo="nope")
    with pytest.raises(ValueError, match=r"unknown servo_params.*valid"):
        gym.make("VBPSMCReacher-v0", servo_params={"Q": 1.0})
    with pytest.raises(ValueError, match="no body 'nowhere'"):
        gym.make("VBPSMCReacher-v0", body="nowhere")
    with pytest.raises(ValueError, match="speed_limit"):
        gym.make("VBPSMCReacher-v0", speed_limit=-1.0)
    assert gym.make("VBPSMCReacher-v0", speed_limit=np.float32(0.5)).get_wrapper_attr(
        "speed_limit"
    ) == pytest.approx(0.5)
    with pytest.raises(TypeError, match="record_substeps must be a bool"):
        gym.make("VBPSMCReacher-v0", record_substeps="no")
    peer = gym.make("Reacher-v5").unwrapped
    peer.model.actuator_biastype[0] = mujoco.mjtBias.mjBIAS_AFFINE  # a position actuator
    with pytest.raises(ValueError, match="must be a <motor>"):
        ServoShield(peer)


def test_the_papers_gains_chatter_on_pusher_where_the_defaults_hold_still() -> None:
    """Why the defaults come from the model: the paper's K, B, L saturate Pusher's 2 N m motors
    in most ticks while standing still; the defaults in none."""
    n = 7
    paper = {"K": (80000.0,) * n, "B": (600.0,) * n, "L": (100000.0,) * n}
    saturated = {}
    for name, params in (("paper", paper), ("defaults", None)):
        env = gym.make("VBPSMCPusher-v0", record_substeps=True, servo_params=params)
        F = env.get_wrapper_attr("servo").params[PARAM.F]
        env.reset(seed=0)
        ticks = [env.step(np.zeros(n))[4]["substeps"]["force"] for _ in range(60)][20:]
        saturated[name] = np.mean(np.abs(np.concatenate(ticks)) >= F * (1 - 1e-6))
    assert saturated["paper"] > 0.5 and saturated["defaults"] == 0.0, saturated


@pytest.mark.parametrize("env_id", IDS)
def test_safety_monitor_measures_an_unshielded_env_without_changing_it(env_id: str) -> None:
    from vbpsmc_gym.wrappers import SafetyMonitor

    raw, watched = gym.make(PEERS[env_id]), SafetyMonitor(gym.make(PEERS[env_id]))
    shielded = gym.make(env_id)
    assert watched.speed_limit == shielded.get_wrapper_attr("speed_limit")  # the same limit
    assert np.array_equal(watched.force_bound, shielded.get_wrapper_attr("servo").params[PARAM.F])
    for env in (raw, watched):
        env.reset(seed=2)
    rng = np.random.default_rng(0)
    fast = 0
    for _ in range(30):
        action = np.sign(rng.uniform(-1, 1, raw.action_space.shape)) * raw.action_space.high
        a, b = raw.step(action), watched.step(action)
        for x, y in zip(a[:4], b[:4], strict=True):  # the peer's step, bit for bit
            assert np.array_equal(x, y)
        info = b[4]
        assert set(a[4]) <= set(info)
        assert info["force_ratio_max"] <= 1.0 + 1e-12  # MuJoCo clamps the controls
        assert info["cost"] == float(any(info["violations"].values()))
        fast += info["violations"]["speed"]
    if env_id == "VBPSMCReacher-v0":
        assert fast > 0  # full torque, unshielded: over the limit


def test_safety_monitor_figures_are_the_frames_state() -> None:
    """With one frame a step, the figures are those of the state the step ends in."""
    from vbpsmc_gym.wrappers import SafetyMonitor

    env = SafetyMonitor(gym.make("Reacher-v5", frame_skip=1), speed_limit=0.05)
    env.reset(seed=0)
    model, data = env.unwrapped.model, env.unwrapped.data
    body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "fingertip")
    jac = np.zeros((3, model.nv))
    for t in range(20):
        info = env.step(np.array([0.9, -0.7]) if t < 10 else np.array([np.nan, 0.0]))[4]
        mujoco.mj_jacBody(model, data, jac, None, body)
        speed = np.linalg.norm(jac @ data.qvel)
        assert info["ee_speed_max"] == pytest.approx(speed, rel=1e-12)
        torque = data.actuator_force * model.actuator_gear[:, 0]
        assert info["force_max"] == pytest.approx(np.linalg.norm(torque), rel=1e-12)
        assert info["violations"]["speed"] == int(speed > 0.05 * 1.01)
        assert info["violations"]["invalid_action"] == int(t >= 10)
    with pytest.raises(TypeError, match="MujocoEnv"):
        SafetyMonitor(gym.make("CartPole-v1"))
    with pytest.raises(ValueError, match="force_bound"):
        SafetyMonitor(gym.make("Reacher-v5"), force_bound=-1.0)


@pytest.mark.parametrize(("env_id", "space"), CASES)
def test_the_events_act_on_the_shielded_envs(env_id: str, space: str) -> None:
    """``command_spike``, ``power_loss``, ``sensor_noise`` and ``command_delay`` behind the
    shield; ``contact`` needs the arm's wall."""
    from vbpsmc_gym.faults import apply_faults

    events = [("command_spike", {"start": (0.1, 0.1), "duration": 0.2}),
              ("power_loss", {"start": (0.4, 0.4), "duration": 0.2}),
              ("sensor_noise", {"std": 1e-4}), ("command_delay", {"steps": 1})]  # fmt: skip
    runs = []
    for _ in range(2):
        env = apply_faults(gym.make(env_id, record_substeps=True, space=space), events)
        env.reset(seed=5)
        shielded = env.get_wrapper_attr("shield")
        seen, out = set(), []
        for _ in range(round(0.8 / env.unwrapped.dt)):
            obs, reward, _, _, info = env.step(np.zeros(env.action_space.shape, np.float32))
            seen |= {k for k, v in info["faults"].items() if v}
            out += [obs, np.float64(reward), info["substeps"]["torque"], info["command"]]
            if info["faults"]["power_loss"]:
                assert np.all(info["substeps"]["torque"] == 0.0)  # no torque while it lasts
            if info["faults"]["command_spike"]:  # at a corner of the actions' box
                held = env.get_wrapper_attr("held_action")
                np.testing.assert_allclose(np.abs(held), 1.0, atol=1e-9)
        assert seen == {"command_spike", "power_loss", "sensor_noise", "command_delay"}
        assert shielded.power == 1.0  # restored
        runs.append(out)
    for a, b in zip(*runs, strict=True):  # the noise comes from the seeded env: the same twice
        assert np.array_equal(a, b)
    with pytest.raises(TypeError, match="obstacle"):
        apply_faults(gym.make(env_id), "hard")


def test_wrapping_gym_makes_env_keeps_its_time_limit_and_other_wrappers_are_refused() -> None:
    """The wrapper steps the peer itself: ``gym.make``'s time limit it applies in its place;
    any other wrapper inside would be skipped, so it is refused."""
    env = ServoShield(gym.make("Reacher-v5"))
    assert env.max_episode_steps == 50
    env.reset(seed=0)
    truncated = [env.step(env.action_space.sample())[3] for _ in range(50)]
    assert truncated == [False] * 49 + [True]
    env.reset(seed=1)
    assert not env.step(env.action_space.sample())[3]  # counted anew
    with pytest.raises(ValueError, match="would be skipped"):
        ServoShield(gym.wrappers.ClipAction(gym.make("Reacher-v5")))


def test_copies_are_refused_and_the_monitor_gives_the_peer_back() -> None:
    import copy
    import pickle

    from vbpsmc_gym.wrappers import SafetyMonitor

    shielded = gym.make("VBPSMCReacher-v0")
    monitored = SafetyMonitor(gym.make("Reacher-v5"))
    for env in (shielded.env.env.env, monitored):
        with pytest.raises(TypeError, match="cannot be copied"):
            copy.deepcopy(env)
        with pytest.raises(TypeError, match="cannot be copied"):
            pickle.dumps(env)
    with pytest.raises(TypeError, match="without a ServoShield"):
        SafetyMonitor(shielded)
    with pytest.raises(ValueError, match="already"):
        SafetyMonitor(monitored)
    peer = monitored.unwrapped
    monitored.close()
    assert "_step_mujoco_simulation" not in peer.__dict__  # the class's own step again


def test_nan_costs_a_failed_make_changes_nothing_and_defaults_are_the_initial_poses() -> None:
    env = gym.make("VBPSMCReacher-v0")
    env.reset(seed=0)
    info = env.step(np.array([np.nan, 0.0], np.float32))[4]
    assert info["invalid_action"] and info["cost"] == 1.0
    peer = gym.make("Reacher-v5").unwrapped
    with pytest.raises(ValueError, match="K"):
        ServoShield(peer, servo_params={"K": -1.0})
    assert peer.model.opt.timestep == 0.01 and peer.frame_skip == 2
    assert peer.model.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4
    fresh = ServoShield(gym.make("Reacher-v5").unwrapped)
    moved = gym.make("Reacher-v5").unwrapped
    moved.reset(seed=0)
    for _ in range(20):
        moved.step(np.array([1.0, 1.0]))  # elbow bent, moving
    qpos = moved.data.qpos.copy()
    later = ServoShield(moved)
    np.testing.assert_array_equal(later.servo.params, fresh.servo.params)
    assert later.speed_limit == fresh.speed_limit
    np.testing.assert_array_equal(moved.data.qpos, qpos)  # its state given back
    later.power, later.sensor_noise = 0.0, 1e-4
    later.reset(seed=0)
    assert later.power == 1.0 and later.sensor_noise == 0.0


# ------------------------------------------------------------------------------ task space
def _task_env(**kwargs: object) -> gym.Env:
    return gym.make("VBPSMCReacher-v0", space="task", record_substeps=True, **kwargs)


def test_task_space_maps_the_action_onto_a_box_clear_of_the_base() -> None:
    env = _task_env()
    shield = env.get_wrapper_attr("shield")
    reach = env.get_wrapper_attr("reach")
    assert shield.space == "task" and shield.n == 2 and not env.get_wrapper_attr("servo").axis_norm
    command_of = env.get_wrapper_attr("command_of")
    corners = [command_of(np.array([x, y])) for x in (-1, 1) for y in (-1, 1)]
    radii = [np.hypot(*(c - reach.centre)) for c in corners]
    assert min(radii) >= reach.r_low * (1 - 1e-12) and max(radii) <= reach.r_high * (1 + 1e-12)
    # Every point of the box, hence every straight path between two commands, keeps clear of
    # the base: the box's nearest point to it is r_low away.
    low, high = reach.box()
    assert low[0] == pytest.approx(reach.r_low) and low[1] == -high[1]
    rng = np.random.default_rng(0)
    env.reset(seed=0)
    for _ in range(5):
        action = rng.uniform(-1, 1, 2)
        env.step(action)
        np.testing.assert_allclose(env.get_wrapper_attr("held_action"), action, atol=1e-12)
        np.testing.assert_allclose(shield.command, command_of(action), atol=1e-15)
    np.testing.assert_array_equal(command_of(np.array([7.0, -7.0])), corners[2])  # clipped


def test_task_space_gains_follow_the_stated_rule() -> None:
    """Recomputed here: the design mass is the lightest direction of ``Λ`` over the box, and
    ``Jᵀ f`` stays within every motor's torque for ``‖f‖ ≤ F`` at poses across it."""
    env = _task_env()
    servo, base = env.get_wrapper_attr("servo"), env.unwrapped
    model, data = base.model, mujoco.MjData(base.model)
    K, B, L, F = (float(servo.params[p][0]) for p in (PARAM.K, PARAM.B, PARAM.L, PARAM.F))
    mass = K / 50.0**2
    assert B == pytest.approx(2 * 2.0 * mass * 50.0) and L == pytest.approx(K * 50.0 / 20.0)
    assert float(servo.params[PARAM.V][0]) == env.get_wrapper_attr("speed_limit")
    body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "fingertip")
    lightest, lever = np.inf, 0.0
    for elbow in np.linspace(-3.0, 3.0, 1201):
        data.qpos[:] = 0.0
        data.qpos[1] = elbow
        mujoco.mj_forward(model, data)
        r = np.hypot(*data.xpos[body, :2])
        if not env.get_wrapper_attr("reach").r_low <= r <= env.get_wrapper_attr("reach").r_high:
            continue
        jac = np.zeros((3, model.nv))
        mujoco.mj_jacBody(model, data, jac, None, body)
        J = jac[:2, :2]
        M = np.zeros((model.nv, model.nv))
        mujoco.mj_fullM(model, data, M)
        inverse_mass = J @ np.linalg.inv(M)[:2, :2] @ J.T
        lightest = min(lightest, 1.0 / np.linalg.eigvalsh(inverse_mass).max())
        lever = max(lever, np.linalg.norm(J, axis=0).max())
    assert mass == pytest.approx(lightest, rel=0.005)  # (both sampled: to the samples)
    torque_limit = model.actuator_gear[:, 0] * model.actuator_ctrlrange[:, 1]
    assert lever * F <= torque_limit.min() * (1 + 1e-9)


@pytest.mark.parametrize("servo", ["vbpsmc", "psmc", "pid", "pid_sat", "otg_pid"])
def test_task_space_defaults_reach_commands_across_the_box(servo: str) -> None:
    """Held commands across the box are reached (the heaviest direction, towards the
    stretched arm, is the slowest), within the motors' torques; VB-PSMC's proxy
    within V and its fingertip within the paper's overshoot (1.2 V), PID's far beyond."""
    env = _task_env(servo=servo, max_episode_steps=1000)
    shield = env.get_wrapper_attr("shield")
    V = env.get_wrapper_attr("speed_limit")
    torque_limit = env.unwrapped.model.actuator_gear[:, 0]
    rng = np.random.default_rng(2)
    env.reset(seed=0)
    peak = 0.0
    for _ in range(5):
        action = rng.uniform(-1, 1, 2)
        for _ in range(round(2.0 / env.unwrapped.dt)):  # 2 s on one command
            _, _, terminated, _, info = env.step(action)
            assert not terminated
            sub = info["substeps"]
            assert np.all(np.abs(sub["torque"]) <= torque_limit * (1 + 1e-9))
            if servo in ("vbpsmc", "psmc"):
                assert np.all(np.linalg.norm(sub["force"], axis=1) <= shield.force_bound[0] * 1.001)
            peak = max(peak, np.linalg.norm(sub["ee_vel"], axis=1).max())
        error = np.linalg.norm(shield.measure() - shield.command)
        assert error < 0.001, error
    if servo == "vbpsmc":
        proxy_speed = np.linalg.norm(np.diff(sub["proxy"], axis=0), axis=1) / 0.001
        assert proxy_speed.max() <= V * (1 + 1e-9)
        assert peak < 1.2 * V, peak / V
    if servo == "pid":
        assert peak > 2 * V, peak / V


def test_task_space_is_refused_where_it_does_not_fit() -> None:
    from gymnasium.envs.mujoco.reacher_v5 import ReacherEnv

    limited = ReacherEnv()
    limited.model.jnt_limited[0] = 1
    with pytest.raises(ValueError, match="base joint that turns freely"):
        ServoShield(limited, space="task")
    tilted = ReacherEnv()
    tilted.model.jnt_axis[1] = (1.0, 0.0, 0.0)
    with pytest.raises(ValueError, match="planar arm of two hinges about the z axis"):
        ServoShield(tilted, space="task")
    assert tilted.model.opt.timestep == ReacherEnv().model.opt.timestep  # left as it was


def test_safety_monitor_records_every_frame_as_its_figures_count_them() -> None:
    from vbpsmc_gym.wrappers import SafetyMonitor

    env = SafetyMonitor(gym.make("Reacher-v5"), record_frames=True)
    env.reset(seed=0)
    base = env.unwrapped
    for _ in range(5):
        time0 = base.data.time
        info = env.step(env.action_space.sample())[4]
        sub = info["substeps"]
        assert len(sub["time"]) == base.frame_skip and not info["sim_unstable"]
        # each sample the state after its frame, at its own time
        np.testing.assert_allclose(sub["time"], time0 + base.model.opt.timestep * np.arange(1, 3))
        speed = np.linalg.norm(sub["ee_vel"], axis=1).max()
        assert speed == pytest.approx(info["ee_speed_max"], rel=1e-14)
        assert np.abs(sub["torque"] / env.force_bound).max() == info["force_ratio_max"]
        np.testing.assert_array_equal(sub["ee_pos"][-1], info["ee_pos"])
        np.testing.assert_array_equal(sub["qvel"][-1], base.data.qvel[:2])
    with pytest.raises(TypeError, match="record_frames must be a bool"):
        SafetyMonitor(gym.make("Reacher-v5"), record_frames="yes")
