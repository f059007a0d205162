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
        {"servo": "otg_pid", "record_substeps": True},  # its reference planned in Python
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


@pytest.mark.parametrize("dtype", [np.complex128, np.bool_, object, np.str_])
def test_actions_that_are_not_real_numbers_are_refused(dtype: type) -> None:
    """As the single env: complex (its imaginary part would be lost), bool, object, str."""
    envs = gym.make_vec("VBPSMCArm-v0", num_envs=3, vectorization_mode="vector_entry_point")
    envs.reset(seed=9)
    with pytest.raises(TypeError, match="real numbers"):
        envs.step(np.ones((3, 2)).astype(dtype))
    envs.close()


@pytest.mark.parametrize("dtype", [np.float32, np.int64, np.int8])
def test_actions_of_other_dtypes_step_as_their_float64_values(dtype: type) -> None:
    """float32 and integer actions give what the same actions as float64 give."""
    values = np.array([[1, 0], [0, 1], [-1, 1]])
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


def test_sb3_adapter_resets_with_options_and_reset_infos_as_dummy_vec_env() -> None:
    """``set_options`` (one per env, or one for all) and ``seed`` for the next reset only, and
    ``reset_infos`` from every reset, autoresets included: the same as ``DummyVecEnv``'s."""
    from stable_baselines3.common.env_util import make_vec_env

    from vbpsmc_gym.sb3 import make_sb3_vec_env

    dummy = make_vec_env("VBPSMCArm-v0", n_envs=3, env_kwargs={"max_episode_steps": 5})
    native = make_sb3_vec_env(3, max_episode_steps=5)
    per_env = [{"goal": [0.1, 0.3]}, {}, {"qpos": [0.4, -0.8], "goal": [-0.2, 0.45]}]
    rng = np.random.default_rng(5)
    for options, seed in ((per_env, 8), ({"ee_pos": [0.05, 0.35]}, None), (None, None)):
        for venv in (dummy, native):
            if seed is not None:
                venv.seed(seed)
            if options is not None:
                venv.set_options(options)
        assert_same(native.reset(), dummy.reset())  # the third: options and seeds used once
        assert_same(native.reset_infos, dummy.reset_infos)
        assert native._options == [{}] * 3 and native._seeds == [None] * 3
        for _ in range(6):  # through an autoreset
            actions = rng.uniform(-1, 1, (3, 2)).astype(np.float32)
            (o1, r1, d1, _), (o2, r2, d2, _) = dummy.step(actions), native.step(actions)
            assert_same((o2, r2, d2), (o1, r1, d1))
            assert_same(native.reset_infos, dummy.reset_infos)
    goals = [info["goal"] for info in native.reset_infos]
    assert not np.array_equal(goals[0], goals[1])  # the reset infos are each arm's own
    native.set_options([{}] * 2)
    with pytest.raises(ValueError, match="expected 3 options"):
        native.reset()
    dummy.close()
    native.close()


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


class _SubstepsAside(gym.Wrapper):
    """Takes ``info["substeps"]`` out of a single env's info and keeps it (``None``: reset).

    So that ``SyncVectorEnv`` batches the rest: it cannot batch the substep rows of arms that
    ran different numbers of ticks (a diverged arm runs fewer).
    """

    def reset(self, **kwargs):
        self.substeps = None
        return self.env.reset(**kwargs)

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        self.substeps = info.pop("substeps", None)
        return obs, reward, terminated, truncated, info


def _sync_substeps_aside(n: int, **kwargs) -> gym.vector.SyncVectorEnv:
    return gym.vector.SyncVectorEnv(
        [lambda: _SubstepsAside(gym.make("VBPSMCArm-v0", **kwargs))] * n
    )


def _with_substeps(sync: gym.vector.SyncVectorEnv, info: dict) -> dict:
    """``info`` with its single envs' substeps put back as the native env batches them.

    Arms that ran the same number of ticks: Gymnasium's own batching (``_add_info``); else one
    object array per key, of each arm's own arrays, ``None`` for the arms reset instead.
    """
    subs = [env.substeps for env in sync.envs]
    stepped = [i for i, sub in enumerate(subs) if sub is not None]
    if not stepped:
        return info
    mask = np.isin(np.arange(sync.num_envs), stepped)
    batched: dict = {}
    if len({len(subs[i]["time"]) for i in stepped}) == 1:
        for i in stepped:
            batched = sync._add_info(batched, subs[i], i)
    else:
        for key in subs[stepped[0]]:
            batched[key] = np.full(sync.num_envs, None, dtype=object)
            for i in stepped:
                batched[key][i] = subs[i][key]
            batched[f"_{key}"] = mask.copy()
    return {**info, "substeps": batched, "_substeps": mask}


def _plain(x):
    """Object arrays as lists, for assert_same (numpy compares them element by element)."""
    if isinstance(x, dict):
        return {k: _plain(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return type(x)(_plain(v) for v in x)
    if isinstance(x, np.ndarray) and x.dtype == object:
        return ["object array", *x.tolist()]
    return x


@pytest.mark.parametrize("record", [False, True])
def test_diverging_arms_terminate_as_in_sync_vector_env(unlimited_model, record: bool) -> None:
    """MuJoCo's divergence inside the threaded step: reported per arm, then autoreset.

    With ``record_substeps`` a diverged arm's substep rows are the ticks it ran, as its single
    env's.
    """
    # B = 5e4 diverges on some arms and not others: the reset arms' infos then merge into the
    # step's (per-key masks).
    kwargs = {"servo": "pid", "servo_params": {"B": 5e4}, "model_file": str(unlimited_model),
              "record_substeps": record}  # fmt: skip
    native = gym.make_vec("VBPSMCArm-v0", num_envs=3, vectorization_mode="vector_entry_point",
                          **kwargs)  # fmt: skip
    sync = _sync_substeps_aside(3, **kwargs)
    assert_same(native.reset(seed=2), sync.reset(seed=2))
    diverged, mixed, short = np.zeros(3, dtype=bool), False, False
    for _ in range(8):
        actions = np.full((3, 2), 0.5, np.float32)
        out_native, out_sync = native.step(actions), sync.step(actions)
        if record:
            out_sync = (*out_sync[:4], _with_substeps(sync, out_sync[4]))
            subs = [env.substeps for env in sync.envs]
            short |= any(sub is not None and len(sub["time"]) < 20 for sub in subs)
        assert_same(_plain(out_native), _plain(out_sync))
        terminated, info = out_native[2], out_native[4]
        if terminated.any():
            assert info["sim_unstable"][terminated].all()
        diverged |= terminated
        mixed |= 0 < terminated.sum() < 3
    assert diverged.all() and mixed
    assert short == record  # the diverged arms' records did stop early


@pytest.mark.parametrize("n", [1, 3])
def test_diverged_arm_records_only_the_ticks_it_ran(n: int) -> None:
    """An arm kicked into divergence mid-step: its substep rows are the ticks it ran (here 1),
    as the single env's, not the full step with the last step's rows (and made-up times).

    One arm: ``(1, k, ...)`` arrays, as ``SyncVectorEnv`` gives. Three, the others running
    all 20 ticks: one object array per key, each arm's own rows.
    """
    native = VBPSMCArmVectorEnv(n, record_substeps=True)
    sync = _sync_substeps_aside(n, record_substeps=True)
    assert_same(native.reset(seed=0), sync.reset(seed=0))
    rng = np.random.default_rng(4)
    for t in range(7):
        actions = rng.uniform(-1, 1, (n, 2))
        if t == 5:
            actions[0] = -1.0
            for env in (native.envs[0], sync.envs[0].unwrapped):
                env.data.qvel[0] = 1e11  # diverges at the first tick
        out_native, out_sync = native.step(actions), sync.step(actions)
        out_sync = (*out_sync[:4], _with_substeps(sync, out_sync[4]))
        assert_same(_plain(out_native), _plain(out_sync))
        if t == 5:
            sub = out_native[4]["substeps"]
            assert out_native[2][0] and out_native[4]["sim_unstable"][0]
            assert len(sub["command"][0]) == len(sub["time"][0]) == 1
            assert sub["command"].dtype == (object if n > 1 else np.float64)
            if n > 1:
                assert sub["command"][1].shape == (20, 2)
        if t == 6 and n > 1:  # arm 0 reset instead: the others' full rows, batched again
            assert out_native[4]["substeps"]["command"].shape == (n, 20, 2)
    if n == 1:  # a plain SyncVectorEnv batches a single arm's short rows the same way
        plain = gym.make_vec("VBPSMCArm-v0", num_envs=1, vectorization_mode="sync",
                             record_substeps=True)  # fmt: skip
        ref = VBPSMCArmVectorEnv(1, record_substeps=True)
        assert_same(ref.reset(seed=3), plain.reset(seed=3))
        for env in (ref.envs[0], plain.envs[0].unwrapped):
            env.data.qvel[0] = 1e11
        assert_same(ref.step(-np.ones((1, 2))), plain.step(-np.ones((1, 2))))
        plain.close()
    native.close()
    sync.close()


@pytest.mark.parametrize(
    ("faults", "skip"),
    [("medium", False), ("hard", False), (["power_loss", "command_delay"], False), ("hard", True)],
)
@pytest.mark.parametrize("servo", ["vbpsmc", "otg_pid"])
def test_vector_env_with_events_equals_sync_vector_env(faults, skip: bool, servo: str) -> None:
    """The event wrappers' hooks around the batched step: the same as wrapped single envs.

    Also with ``skip_parked_collisions`` on the native side only: it changes no number.
    """
    from gymnasium.vector import SyncVectorEnv

    from vbpsmc_gym.faults import apply_faults

    n = 3
    native = gym.make_vec("VBPSMCArm-v0", num_envs=n, vectorization_mode="vector_entry_point",
                          faults=faults, record_substeps=True, servo=servo,
                          skip_parked_collisions=skip)  # fmt: skip
    arm = {"record_substeps": True, "servo": servo}
    sync = SyncVectorEnv([lambda: apply_faults(gym.make("VBPSMCArm-v0", **arm), faults)] * n)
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


def test_a_model_the_single_env_steps_in_python_is_refused(sized_model) -> None:
    import warnings

    import mujoco

    from vbpsmc_gym.envs.arm import PythonLoopWarning

    path = str(sized_model("1M"))  # an arena below MuJoCo's own sizing (test_env.py)
    with warnings.catch_warnings():
        warnings.simplefilter("error", PythonLoopWarning)  # refused before an arm would warn
        with pytest.raises(ValueError, match="SyncVectorEnv"):
            gym.make_vec("VBPSMCArm-v0", num_envs=2, vectorization_mode="vector_entry_point",
                         model_file=path)  # fmt: skip
    with pytest.warns(PythonLoopWarning, match="Python"):  # the single envs take it
        sync = gym.make_vec("VBPSMCArm-v0", num_envs=2, vectorization_mode="sync", model_file=path)
    sync.reset(seed=0)
    sync.step(sync.action_space.sample())
    # An arm given such a model later is refused when it would step.
    native = VBPSMCArmVectorEnv(2)
    native.reset(seed=0)
    arm = native.envs[1]
    arm.model = mujoco.MjModel.from_xml_path(path)
    arm.data = mujoco.MjData(arm.model)
    with pytest.raises(ValueError, match="compiled code only"):
        native.step(native.action_space.sample())


def test_a_plan_that_raises_stops_every_arm_planned_in_that_step() -> None:
    """otg_pid's arms are planned one by one before the batched call: where one raises, the
    arms planned before it have begun a step that will not run, so every one needs a reset."""
    venv = gym.make_vec("VBPSMCArm-v0", num_envs=3, vectorization_mode="vector_entry_point",
                        servo="otg_pid").unwrapped  # fmt: skip
    venv.reset(seed=0)
    venv.step(np.zeros((3, 2), np.float32))

    def fails(p_d: np.ndarray, out: np.ndarray) -> None:
        raise ValueError("Ruckig found no reference (test)")

    venv.envs[1].servo.plan = fails
    with pytest.raises(ValueError, match="test"):
        venv.step(np.full((3, 2), 0.5, np.float32))
    del venv.envs[1].servo.plan
    with pytest.raises(RuntimeError, match="reset"):
        venv.step(np.full((3, 2), 0.5, np.float32))
    venv.reset(seed=0)
    _, _, _, _, info = venv.step(np.full((3, 2), 0.5, np.float32))
    commands = info["command"]
    assert np.all(commands == commands[0]) and not np.allclose(commands[0], info["proxy"][0])
