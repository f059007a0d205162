"""The native vector env equals N single envs under SyncVectorEnv, bit for bit."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode
from helpers import assert_same

import vbpsmc_gym  # noqa: F401
from vbpsmc_gym.envs.vector import VBPSMCArmVectorEnv


@pytest.mark.parametrize(
    "kwargs",
    [
        {},
        {"servo": "pid", "space": "joint"},
        {"servo": "psmc", "record_substeps": True, "control_dt": 0.01},
    ],
)
def test_vector_env_equals_sync_vector_env(kwargs: dict) -> None:
    n = 3
    native = gym.make_vec("VBPSMCArm-v0", num_envs=n, vectorization_mode="vector_entry_point",
                          **kwargs)  # fmt: skip
    assert isinstance(native.unwrapped, VBPSMCArmVectorEnv)
    sync = gym.make_vec("VBPSMCArm-v0", num_envs=n, vectorization_mode="sync", **kwargs)
    assert_same(native.reset(seed=11), sync.reset(seed=11))
    rng = np.random.default_rng(1)
    steps = 2 * native.unwrapped.max_episode_steps + 5  # two autoresets
    for t in range(steps):
        actions = rng.uniform(-1.3, 1.3, (n, 2)).astype(np.float32)
        if t == 3:
            actions[1, 0] = np.nan  # held command, flagged, on one arm only
        out_native, out_sync = native.step(actions), sync.step(actions)
        for a, b in zip(out_native[:4], out_sync[:4], strict=True):
            assert np.array_equal(a, b), t
        assert_same(out_native[4], out_sync[4])
    native.close()
    sync.close()


def test_step_outputs_are_not_overwritten_by_the_next_step() -> None:
    """Every step hands out fresh arrays: what a step returned (rewards, flags, the info's
    rows) stays as it was after the following steps, as with SyncVectorEnv."""
    import copy

    envs = gym.make_vec("VBPSMCArm-v0", num_envs=3, vectorization_mode="vector_entry_point")
    envs.reset(seed=5)
    rng = np.random.default_rng(2)
    kept = [envs.step(rng.uniform(-1, 1, (3, 2))) for _ in range(3)]
    frozen = copy.deepcopy(kept)
    for _ in range(3):
        envs.step(rng.uniform(-1, 1, (3, 2)))
    for out, before in zip(kept, frozen, strict=True):
        assert_same(out, before)
    envs.close()


def test_sb3_step_outputs_are_not_overwritten_by_the_next_step() -> None:
    """The SB3 adapter reuses the compiled step's output arrays; what it returns is copied
    out of them (episode ends included: the time limit is 4 steps here)."""
    import copy

    from vbpsmc_gym.sb3 import make_sb3_vec_env

    venv = make_sb3_vec_env(3, max_episode_steps=4)
    venv.seed(5)
    venv.reset()
    rng = np.random.default_rng(2)
    kept = []
    for _ in range(5):
        venv.step_async(rng.uniform(-1, 1, (3, 2)))
        kept.append(venv.step_wait())
    assert kept[3][2].all() and "episode" in kept[3][3][0]  # the episodes ended at step 4
    frozen = copy.deepcopy(kept)
    for _ in range(5):
        venv.step_async(rng.uniform(-1, 1, (3, 2)))
        venv.step_wait()
    for out, before in zip(kept, frozen, strict=True):
        assert_same(list(out), list(before))
    venv.close()


@pytest.mark.parametrize("dtype", [np.float32, np.int64, np.bool_, object])
def test_actions_of_other_dtypes_step_as_their_float64_values(dtype: type) -> None:
    """float32, integer, bool and object actions give what the same actions as float64 give."""
    values = np.array([[1, 0], [0, 1], [-1, 1]]) if dtype is not np.bool_ else np.eye(3, 2)
    outs = []
    for actions in (values.astype(dtype), values.astype(np.float64)):
        envs = gym.make_vec("VBPSMCArm-v0", num_envs=3, vectorization_mode="vector_entry_point")
        envs.reset(seed=9)
        outs.append([envs.step(actions) for _ in range(3)])
        envs.close()
    assert_same(outs[0], outs[1])


def test_metadata_spaces_and_errors() -> None:
    envs = gym.make_vec("VBPSMCArm-v0", num_envs=4)
    assert envs.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    assert envs.observation_space.shape == (4, 14) and envs.action_space.shape == (4, 2)
    envs.reset(seed=0)
    with pytest.raises(ValueError, match="shape"):
        envs.step(np.zeros((3, 2)))
    with pytest.raises(ValueError, match="num_envs"):
        VBPSMCArmVectorEnv(0)
    with pytest.raises(ValueError, match="render_mode"):
        VBPSMCArmVectorEnv(2, render_mode="human")
    with pytest.raises(ValueError, match="render_mode"):
        VBPSMCArmVectorEnv(2, render_mode="depth")


def test_an_arms_timestep_changed_after_make_stops_the_vector_env() -> None:
    # As the single env (test_env.py): raised before any arm moves; put back, the same steps
    # as a vector env that was never touched.
    ref, envs = (gym.make_vec("VBPSMCArm-v0", num_envs=3) for _ in range(2))
    actions = np.tile([0.3, -0.2], (3, 1))
    for e in (ref, envs):
        e.reset(seed=5)
        e.step(actions)
    arm = envs.unwrapped.envs[1]
    arm.model.opt.timestep = 0.0005
    qpos = [env.data.qpos.copy() for env in envs.unwrapped.envs]
    with pytest.raises(ValueError, match=r"timestep is 0\.0005"):
        envs.step(actions)
    for env, q in zip(envs.unwrapped.envs, qpos, strict=True):
        np.testing.assert_array_equal(env.data.qpos, q)
    arm.model.opt.timestep = 0.001
    for _ in range(3):
        assert_same(envs.step(actions), ref.step(actions))


def test_rgb_array_frames_equal_sync_vector_env() -> None:
    """``render()``: one frame per arm, the same pixels as ``SyncVectorEnv``'s (EGL)."""
    kwargs = {"num_envs": 2, "render_mode": "rgb_array", "width": 64, "height": 48}
    native = gym.make_vec("VBPSMCArm-v0", vectorization_mode="vector_entry_point", **kwargs)
    sync = gym.make_vec("VBPSMCArm-v0", vectorization_mode="sync", **kwargs)
    assert native.render_mode == sync.render_mode == "rgb_array"
    native.reset(seed=3)
    sync.reset(seed=3)
    actions = np.array([[0.9, -0.9], [-0.5, 0.7]])
    for _ in range(4):
        frames = native.render()
        assert_same(frames, sync.render())
        assert len(frames) == 2 and frames[0].shape == (48, 64, 3)
        assert not np.array_equal(frames[0], frames[1])  # two arms, two states
        native.step(actions)
        sync.step(actions)
    assert not np.array_equal(frames[0], native.render()[0])  # the arm moved
    native.close()
    sync.close()


def test_same_step_autoreset_reports_final_observation() -> None:
    envs = VBPSMCArmVectorEnv(2, max_episode_steps=3, autoreset_mode="SameStep")
    envs.reset(seed=0)
    for _ in range(2):
        _, _, term, trunc, info = envs.step(np.zeros((2, 2), np.float32))
        assert not (term | trunc).any() and "final_obs" not in info
    obs, _, _, trunc, info = envs.step(np.zeros((2, 2), np.float32))
    assert trunc.all() and info["_final_obs"].all()
    assert info["final_info"]["cost"].shape == (2,)
    # The returned observations are the reset ones: the episodes start again at once.
    assert not np.array_equal(obs[0], info["final_obs"][0])


def test_sb3_adapter_equals_dummy_vec_env() -> None:
    from stable_baselines3.common.env_util import make_vec_env

    from vbpsmc_gym.sb3 import INFO_KEYS, make_sb3_vec_env

    dummy, native = make_vec_env("VBPSMCArm-v0", n_envs=3), make_sb3_vec_env(3)
    dummy.seed(4)
    native.seed(4)
    assert np.array_equal(dummy.reset(), native.reset())
    rng = np.random.default_rng(0)
    for _ in range(210):
        actions = rng.uniform(-1, 1, (3, 2)).astype(np.float32)
        (o1, r1, d1, i1), (o2, r2, d2, i2) = dummy.step(actions), native.step(actions)
        assert np.array_equal(o1, o2) and np.array_equal(r1, r2) and np.array_equal(d1, d2)
        for a, b in zip(i1, i2, strict=True):
            ended = {"terminal_observation", "episode", "TimeLimit.truncated"}
            assert set(b) - ended == {*INFO_KEYS, "violations"}
            for key in (*INFO_KEYS, "violations"):
                assert a[key] == b[key] and type(a[key]) is type(b[key]), key
            if "terminal_observation" in a:
                assert np.array_equal(a["terminal_observation"], b["terminal_observation"])
                assert a["episode"]["r"] == b["episode"]["r"]
                assert a["episode"]["l"] == b["episode"]["l"]
                assert a["TimeLimit.truncated"] == b["TimeLimit.truncated"]


def test_sb3_adapter_renders_as_dummy_vec_env() -> None:
    """SB3's ``render`` tiles the arms' frames: the same image as ``DummyVecEnv``'s."""
    from stable_baselines3.common.env_util import make_vec_env

    from vbpsmc_gym.sb3 import make_sb3_vec_env

    kwargs = {"render_mode": "rgb_array", "width": 64, "height": 48}
    dummy, native = (
        make_vec_env("VBPSMCArm-v0", n_envs=3, env_kwargs=kwargs),
        make_sb3_vec_env(3, **kwargs),
    )
    assert native.render_mode == dummy.render_mode == "rgb_array"
    dummy.seed(6)
    native.seed(6)
    dummy.reset()
    native.reset()
    actions = np.tile([0.8, -0.6], (3, 1)).astype(np.float32)
    for _ in range(3):
        dummy.step(actions)
        native.step(actions)
    image = native.render()
    assert image.shape == (96, 128, 3)  # 3 frames tiled 2 x 2, as SB3 does
    assert_same(image, dummy.render())
    plain = make_sb3_vec_env(2)
    plain.reset()
    with pytest.warns(UserWarning, match="render mode"):
        assert plain.get_images() == [None, None]


class _ObsPolicy:
    """A deterministic stand-in for an SB3 model: the action is a function of the observation."""

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        return np.tanh(3.0 * obs[:, 4:6]).astype(np.float32), None


def test_sb3_adapter_evaluates_as_monitor_wrapped_dummy_vec_env() -> None:
    """SB3's evaluate_policy reads the adapter's info["episode"] as Monitor's: same episodes."""
    import warnings

    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.evaluation import evaluate_policy
    from stable_baselines3.common.monitor import Monitor

    from vbpsmc_gym.sb3 import make_sb3_vec_env

    dummy, native = make_vec_env("VBPSMCArm-v0", n_envs=3), make_sb3_vec_env(3)
    assert native.env_is_wrapped(Monitor) == dummy.env_is_wrapped(Monitor) == [True] * 3
    assert native.env_is_wrapped(gym.wrappers.TimeLimit) == [False] * 3
    results = []
    for venv in (dummy, native):
        venv.seed(7)
        with warnings.catch_warnings():
            warnings.simplefilter("error")  # no "not wrapped with a Monitor" warning
            # 5 episodes on 3 arms: SB3 splits them 1, 2, 2.
            results.append(evaluate_policy(_ObsPolicy(), venv, 5, return_episode_rewards=True))
    assert results[0] == results[1]
    returns, lengths = results[0]
    assert len(returns) == 5 and lengths == [200] * 5 and len(set(returns)) == 5


def test_diverging_arms_terminate_as_in_sync_vector_env(unlimited_model) -> None:
    """MuJoCo's divergence inside the threaded step: reported per arm, then autoreset."""
    # B = 5e4 diverges on some arms and not others: the reset arms' infos then merge into the
    # step's (per-key masks).
    kwargs = {"servo": "pid", "servo_params": {"B": 5e4}, "model_file": str(unlimited_model)}
    native = gym.make_vec("VBPSMCArm-v0", num_envs=3, vectorization_mode="vector_entry_point",
                          **kwargs)  # fmt: skip
    sync = gym.make_vec("VBPSMCArm-v0", num_envs=3, vectorization_mode="sync", **kwargs)
    assert_same(native.reset(seed=2), sync.reset(seed=2))
    diverged, mixed = np.zeros(3, dtype=bool), False
    for _ in range(8):
        actions = np.full((3, 2), 0.5, np.float32)
        out_native, out_sync = native.step(actions), sync.step(actions)
        assert_same(out_native, out_sync)
        terminated, info = out_native[2], out_native[4]
        if terminated.any():
            assert info["sim_unstable"][terminated].all()
        diverged |= terminated
        mixed |= 0 < terminated.sum() < 3
    assert diverged.all() and mixed


@pytest.mark.parametrize(
    ("faults", "skip"),
    [("medium", False), ("hard", False), (["power_loss", "command_delay"], False), ("hard", True)],
)
def test_vector_env_with_events_equals_sync_vector_env(faults, skip: bool) -> None:
    """The event wrappers' hooks around the batched step: the same as wrapped single envs.

    Also with ``skip_parked_collisions`` on the native side only: it changes no number.
    """
    from gymnasium.vector import SyncVectorEnv

    from vbpsmc_gym.faults import apply_faults

    n = 3
    native = gym.make_vec("VBPSMCArm-v0", num_envs=n, vectorization_mode="vector_entry_point",
                          faults=faults, record_substeps=True,
                          skip_parked_collisions=skip)  # fmt: skip
    sync = SyncVectorEnv(
        [lambda: apply_faults(gym.make("VBPSMCArm-v0", record_substeps=True), faults)] * n
    )
    assert_same(native.reset(seed=5), sync.reset(seed=5))
    rng = np.random.default_rng(3)
    seen = set()
    for _ in range(native.unwrapped.max_episode_steps + 30):  # through an autoreset
        actions = rng.uniform(-1, 1, (n, 2)).astype(np.float32)
        out_native, out_sync = native.step(actions), sync.step(actions)
        assert_same(out_native, out_sync)
        faults_info = out_native[4].get("faults", {})
        seen |= {k for k, v in faults_info.items() if not k.startswith("_") and v.any()}
    assert seen  # the events did happen
    native.close()
    sync.close()


def test_parallel_kernel_steps_every_arm_once_as_the_serial_one() -> None:
    """The threads claim arms (own block, then the others'): the same numbers as one loop.

    Nine arms (more than threads, an odd number), the ``hard`` events (contacts make some arms
    cost more) and the time limit (arms reset instead of stepped, NEXT_STEP). Also with
    numba's pool lowered to one thread at run time, where one thread runs every loop.
    """
    import numba

    n = 9
    kwargs = {"num_envs": n, "vectorization_mode": "vector_entry_point", "faults": "hard"}
    envs = [gym.make_vec("VBPSMCArm-v0", **kwargs) for _ in range(3)]
    assert all(e.unwrapped._threads > 1 for e in envs) or numba.config.NUMBA_NUM_THREADS == 1
    envs[1].unwrapped._threads = 1  # the serial loop
    outs = [e.reset(seed=21) for e in envs]
    assert_same(outs[0], outs[1])
    rng = np.random.default_rng(8)
    threads = numba.get_num_threads()
    try:
        for _ in range(envs[0].unwrapped.max_episode_steps + 10):
            actions = rng.uniform(-1, 1, (n, 2))
            outs = [e.step(actions) for e in envs[:2]]
            numba.set_num_threads(1)
            outs.append(envs[2].step(actions))
            numba.set_num_threads(threads)
            assert_same(outs[0], outs[1])
            assert_same(outs[0], outs[2])
    finally:
        numba.set_num_threads(threads)
    for e in envs:
        e.close()


@pytest.mark.parametrize("threads", [1, 2, 3, 5, 12])
def test_parallel_kernel_claims_each_active_arm_once(threads: int) -> None:
    """Any number of blocks (fewer or more than arms, than numba's threads): each active arm is
    stepped exactly once (its clock advances one env step), an inactive one not at all."""
    from vbpsmc_gym.envs import vector

    n = 9
    env = VBPSMCArmVectorEnv(n)
    env.reset(seed=4)
    active = np.ones(n, dtype=bool)
    active[[2, 7]] = False
    step = env.envs[0].n_substeps * env.envs[0].model.opt.timestep
    for k in range(1, 4):
        vector.run_batch_parallel(active, env._table, threads)
        times = np.array([e.data.time for e in env.envs])
        np.testing.assert_allclose(times[active], k * step, rtol=0, atol=1e-12)
        assert np.all(times[~active] == 0.0)
    env.close()
