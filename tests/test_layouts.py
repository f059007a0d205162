"""The named layouts (vbpsmc_gym.layouts) and the loud extension points built on them."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from vbpsmc_gym import layouts
from vbpsmc_gym.faults import Event, apply_faults, register_event
from vbpsmc_gym.servos import SERVOS, PIDConfig, Servo
from vbpsmc_gym.servos.kernels import step_rows


def test_rows_number_their_fields_in_order() -> None:
    for table in (layouts.PARAM, layouts.STATE, layouts.OUT, layouts.STATS, layouts.CTX,
                  layouts.CFG, layouts.INDEX, layouts.LIMIT, layouts.LAW):  # fmt: skip
        assert list(table) == list(range(len(table)))
        assert len(set(table._fields)) == len(table)


def test_offsets_lay_fields_end_to_end() -> None:
    slices, total = layouts.offsets([("a", 2), ("b", 0), ("c", 3)])
    assert slices == {"a": slice(0, 2), "b": slice(2, 2), "c": slice(2, 5)} and total == 5
    with pytest.raises(ValueError, match="negative"):
        layouts.offsets([("a", -1)])


def test_record_layout_follows_the_dimensions() -> None:
    slices, width = layouts.record_slices(3, 4)
    assert slices["command"] == slice(4, 7) and slices["torque"] == slice(13, 17)
    assert slices["contact_force"] == slice(17, 18) and slices["qvel"] == slice(18, 22)
    assert width == 22
    assert layouts.record_offsets(3, 4) == [0, 2, 4, 7, 10, 13, 17, 18, 22]


def test_the_registry_and_the_compiled_law_ids_agree() -> None:
    assert tuple(SERVOS) == layouts.LAW._fields
    for name, cls in SERVOS.items():
        assert cls.law == getattr(layouts.LAW, name) and cls.name == name


def test_an_unknown_law_id_raises_instead_of_running_another_law() -> None:
    class Unknown(Servo):
        Config = PIDConfig
        law = len(layouts.LAW)  # no compiled kernel has this id

    servo = Unknown()
    servo.reset(np.zeros(2))
    with pytest.raises(ValueError, match="unknown servo law id"):
        servo.step(np.ones(2), np.zeros(2))
    prm = np.ones((len(layouts.PARAM), 2))
    st, out = np.zeros((1, 4, 2)), np.zeros((1, 4, 2))
    with pytest.raises(ValueError, match="unknown servo law id"):
        step_rows(
            -1,
            0,
            False,
            prm,
            st,
            np.ones((1, 2)),
            np.zeros((1, 2)),
            out,
            np.zeros((1, 3, 2)),
            np.zeros((1, 2, 2)),
        )


# An event defined here and registered through the public API: it records what its
# after_step sees and moves nothing.
SEEN: list[dict] = []


class _Spy(Event):
    def after_step(self, info):
        SEEN.append(info)
        return bool(info["cost"])


@pytest.fixture
def registry(monkeypatch: pytest.MonkeyPatch) -> None:
    """Events registered in a test live in a copy of the registry, for that test only."""
    from vbpsmc_gym import faults

    monkeypatch.setattr(faults, "WRAPPERS", dict(faults.WRAPPERS))
    register_event("spy_for_tests", _Spy)


def _comparable(info: dict) -> dict:
    return {
        k: (sorted(v.items()) if isinstance(v, dict) else np.asarray(v)) for k, v in info.items()
    }


def test_a_registered_event_sees_the_same_step_info_in_the_vector_env(registry: None) -> None:
    # after_step gets the arm's whole step info in the native vector env, as in the single env
    # (substeps aside), and its flag reaches info["faults"] in both.
    actions = np.random.default_rng(0).uniform(-1, 1, (30, 2)).astype(np.float32)
    SEEN.clear()
    single = apply_faults(gym.make("VBPSMCArm-v0"), ["spy_for_tests", "power_loss"])
    single.reset(seed=3)
    flags_single = [single.step(a)[4]["faults"]["spy_for_tests"] for a in actions]
    from_single = list(SEEN)
    SEEN.clear()
    envs = gym.make_vec("VBPSMCArm-v0", num_envs=1, vectorization_mode="vector_entry_point",
                        faults=["spy_for_tests", "power_loss"])  # fmt: skip
    envs.reset(seed=3)
    flags_vector = [bool(envs.step(a[None])[4]["faults"]["spy_for_tests"][0]) for a in actions]
    assert len(SEEN) == len(from_single) == len(actions)
    for a, b in zip(from_single, SEEN, strict=True):
        assert set(a) == set(b) - {"faults"} | ({"faults"} & set(a))
        for key, value in _comparable(a).items():
            if key != "faults":
                np.testing.assert_array_equal(value, _comparable(b)[key], err_msg=key)
    assert flags_single == flags_vector and any(flags_single)


def test_register_event_refuses_taken_names_and_non_events(registry: None) -> None:
    with pytest.raises(ValueError, match="taken"):
        register_event("power_loss", _Spy)
    with pytest.raises(ValueError, match="taken"):
        register_event("hard", _Spy)
    with pytest.raises(TypeError, match="subclass"):
        register_event("not_an_event", dict)
    with pytest.raises(ValueError, match="identifier"):
        register_event("two words", _Spy)


def test_vector_env_refuses_an_event_that_overrides_step(registry: None) -> None:
    class OwnStep(Event):
        def step(self, action):
            return self.env.step(action)

    register_event("own_step_for_tests", OwnStep)
    with pytest.raises(TypeError, match=r"own_step_for_tests.*overrides step"):
        gym.make_vec("VBPSMCArm-v0", num_envs=1, vectorization_mode="vector_entry_point",
                     faults=["own_step_for_tests"])  # fmt: skip


def test_an_env_pickled_before_the_named_layouts_unpickles() -> None:
    import pickle

    from helpers import assert_same, pre_shield_state

    from vbpsmc_gym.envs.arm import VBPSMCArmEnv
    from vbpsmc_gym.layouts import CFG, STATS

    env = VBPSMCArmEnv(space="joint", dist_weight=2.0, goal_tolerance=0.03)
    env.reset(seed=0)
    state = pre_shield_state(env)
    # The layout before the names: flat configuration and indices, weights as attributes.
    cfg = state.pop("_cfg")
    state["_fcfg"] = np.concatenate([cfg[CFG.speed_thr, :1], cfg[CFG.power, :1],
                                     *(cfg[r] for r in (CFG.force_bound, CFG.joint_low,
                                                        CFG.joint_high, CFG.ctrl_low,
                                                        CFG.ctrl_high, CFG.cmd_low,
                                                        CFG.cmd_half))])  # fmt: skip
    index = state.pop("_index")
    state["_idx"] = np.concatenate([[env._site_id], index[:4].ravel()])  # no type row then
    del state["_rec_cols"]
    weights = {"dist_weight": CFG.dist_weight, "action_rate_weight": CFG.rate_weight,
               "goal_tolerance": CFG.goal_tol}  # fmt: skip
    for name, row in weights.items():
        state[name] = float(cfg[row, 0])
    state["_stats"] = state["_stats"][: STATS.dist + 1].copy()
    old = VBPSMCArmEnv.__new__(VBPSMCArmEnv)
    old.__setstate__(state)
    assert old.dist_weight == 2.0 and old.goal_tolerance == 0.03
    twin = pickle.loads(pickle.dumps(env))
    for action in np.random.default_rng(1).uniform(-1, 1, (5, 2)).astype(np.float32):
        assert_same(old.step(action), twin.step(action))


def test_reward_weights_set_later_reach_the_compiled_step() -> None:
    from vbpsmc_gym.envs.arm import VBPSMCArmEnv

    env = VBPSMCArmEnv()
    env.reset(seed=0)
    env.dist_weight, env.action_rate_weight, env.goal_tolerance = 3.0, 0.0, 1.0
    _, reward, _, _, info = env.step(np.zeros(2, np.float32))
    assert info["reward_dist"] == -3.0 * info["distance"] and info["reward_action_rate"] == 0.0
    assert reward == info["reward_dist"] and info["is_success"]  # 1 m: every distance
    for name in ("dist_weight", "action_rate_weight", "goal_tolerance"):
        with pytest.raises(ValueError, match=name):
            setattr(env, name, -1.0)
        with pytest.raises(TypeError, match=name):
            setattr(env, name, "1")


def test_a_servo_without_a_compiled_law_is_refused_where_it_is_set() -> None:
    from vbpsmc_gym.envs.arm import VBPSMCArmEnv
    from vbpsmc_gym.servos import PSMC

    class Unknown(PSMC):
        law = len(layouts.LAW)

    env = VBPSMCArmEnv()
    with pytest.raises(ValueError, match="no compiled kernel"):
        env.set_servo(Unknown())
    with pytest.raises(ValueError, match="no compiled kernel"):
        VBPSMCArmEnv(servo=Unknown())


def test_register_event_refuses_a_class_registered_already(registry: None) -> None:
    from vbpsmc_gym.faults import CommandDelay

    with pytest.raises(ValueError, match="registered already"):
        register_event("delay_alias", CommandDelay)
    assert CommandDelay.name == "command_delay"


def test_vector_arms_keep_their_own_reward_weights() -> None:
    # Each arm's reward uses its own weights, as N single envs under SyncVectorEnv do.
    weights = (0.5, 2.0, 4.0)
    envs = gym.make_vec("VBPSMCArm-v0", num_envs=3, vectorization_mode="vector_entry_point")
    sync = gym.vector.SyncVectorEnv([lambda: gym.make("VBPSMCArm-v0") for _ in weights])
    for vec_arm, single, w in zip(envs.unwrapped.envs, sync.envs, weights, strict=True):
        vec_arm.dist_weight = single.unwrapped.dist_weight = w
    envs.reset(seed=0)
    sync.reset(seed=0)
    for action in np.random.default_rng(2).uniform(-1, 1, (5, 3, 2)).astype(np.float32):
        a, b = envs.step(action), sync.step(action)
        np.testing.assert_array_equal(a[1], b[1])
        np.testing.assert_array_equal(a[4]["reward_dist"], b[4]["reward_dist"])


def test_the_envs_arguments_are_one_checked_config() -> None:
    import dataclasses

    from vbpsmc_gym.envs.arm import ArmConfig, VBPSMCArmEnv

    env = VBPSMCArmEnv(space="joint", speed_limit=0.3, record_substeps=1)
    assert env.config == ArmConfig(space="joint", speed_limit=0.3, record_substeps=True)
    assert env.config.record_substeps is True  # 1 is a spelling of True
    assert [f.name for f in dataclasses.fields(ArmConfig)] == list(
        VBPSMCArmEnv.__init__.__code__.co_varnames[1 : len(dataclasses.fields(ArmConfig)) + 1]
    )
    with pytest.raises(ValueError, match="speed_limit"):
        ArmConfig(speed_limit=0.0)
    with pytest.raises(TypeError, match="skip_parked_collisions"):
        ArmConfig(skip_parked_collisions="yes")
    with pytest.raises(dataclasses.FrozenInstanceError):
        env.config.space = "task"


@pytest.mark.parametrize("name", ["command_spike", "power_loss", "contact", "sensor_noise",
                                  "command_delay"])  # fmt: skip
def test_every_event_alone_gives_the_single_envs_numbers_in_the_vector_env(name: str) -> None:
    from helpers import assert_same

    from vbpsmc_gym.faults import WRAPPERS

    assert name in WRAPPERS
    native = gym.make_vec("VBPSMCArm-v0", num_envs=2, vectorization_mode="vector_entry_point",
                          faults=[name])  # fmt: skip
    sync = gym.vector.SyncVectorEnv([lambda: apply_faults(gym.make("VBPSMCArm-v0"), [name])] * 2)
    assert_same(native.reset(seed=11), sync.reset(seed=11))
    rng, active = np.random.default_rng(4), False
    for _ in range(native.unwrapped.max_episode_steps + 10):
        actions = rng.uniform(-1, 1, (2, 2)).astype(np.float32)
        out = native.step(actions)
        assert_same(out, sync.step(actions))
        active = active or bool(out[4]["faults"][name].any())
    assert active, f"{name} never happened"


def test_the_built_in_events_are_the_registry() -> None:
    from vbpsmc_gym.faults import WRAPPERS

    assert list(WRAPPERS) == ["command_spike", "power_loss", "contact", "sensor_noise",
                              "command_delay"]  # fmt: skip


def test_use_buffers_puts_the_step_in_rows_of_a_batch() -> None:
    from vbpsmc_gym.envs.arm import VBPSMCArmEnv

    env, twin = VBPSMCArmEnv(), VBPSMCArmEnv()
    stats = np.zeros((3, len(layouts.STATS)))
    obs = np.zeros((3, twin._obs.shape[0]))
    env.use_buffers(stats=stats[1], obs=obs[1])
    a, b = env.reset(seed=0), twin.reset(seed=0)
    np.testing.assert_array_equal(a[0], b[0])
    action = np.array([0.5, -0.5], np.float32)
    out, ref = env.step(action), twin.step(action)
    np.testing.assert_array_equal(obs[1], ref[0])  # the step wrote into the batch's row
    assert stats[1, layouts.STATS.dist] == ref[4]["distance"] and not stats[0].any()
    np.testing.assert_array_equal(out[0], ref[0])
    with pytest.raises(ValueError, match="unknown buffers"):
        env.use_buffers(goals=np.zeros(2))
    with pytest.raises(ValueError, match="shape"):
        env.use_buffers(stats=np.zeros(3))
    with pytest.raises(ValueError, match="C-contiguous"):
        env.use_buffers(obs=obs[:, 0])
