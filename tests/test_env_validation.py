"""Bad input to ``VBPSMCArm-v0`` gets a clear error, never a silent change of meaning.

Goals the observation would clip, servos assigned directly, constructor arguments, reset
options, action dtypes and MuJoCo imported before the package (no OpenGL backend).
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import pickle
import subprocess
import sys
import textwrap
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np
import pytest
from helpers import assert_same, pre_shield_state

import vbpsmc_gym  # noqa: F401  (registers the env)
from vbpsmc_gym.assets import model_path
from vbpsmc_gym.envs.arm import RESET_OPTIONS, VBPSMCArmEnv
from vbpsmc_gym.faults import ContactObstacle, apply_faults
from vbpsmc_gym.servos import PID, VBPSMC

ENV_ID = "VBPSMCArm-v0"
CENTRE = np.array([0.0, 0.375])


def _outside(env: VBPSMCArmEnv) -> list[np.ndarray]:
    """The goal region's corners, each moved just outside across one edge."""
    low, high = env.goal_region
    out = []
    for axis in range(2):
        for edge, away in ((low, -np.inf), (high, np.inf)):
            goal = CENTRE.copy()
            goal[axis] = np.nextafter(edge[axis], away)
            out.append(goal)
    return out


def _rollout(env: gym.Env, n: int = 5, **reset_kw: Any) -> list:
    rng = np.random.default_rng(7)
    out = [env.reset(seed=3, **reset_kw)]
    out += [env.step(rng.uniform(-1, 1, 2).astype(np.float32)) for _ in range(n)]
    return out


# ------------------------------------------------------------------------------ 1. goals
@pytest.mark.parametrize("space", ["task", "joint"])
def test_a_goal_outside_the_observation_bounds_is_refused(space: str) -> None:
    env = VBPSMCArmEnv(space=space)
    env.reset(seed=0)
    goal, qpos = env.goal, env.data.qpos.copy()
    rng = env.np_random.bit_generator.state
    for bad in _outside(env):
        with pytest.raises(ValueError, match=r"options\['goal'\].*outside the goal region"):
            env.reset(seed=1, options={"goal": bad})
        with pytest.raises(ValueError, match=r"goal .*outside the goal region x in \[-0\.25"):
            env.set_goal(bad)
    # Nothing changed: not the goal, the state, nor the random generator (seed=1 not applied).
    np.testing.assert_array_equal(env.goal, goal)
    np.testing.assert_array_equal(env.data.qpos, qpos)
    assert env.np_random.bit_generator.state == rng
    # The edges themselves are inside, and the policy sees the goal that reward and info use.
    low, high = env.goal_region
    for corner in (low, high, np.array([low[0], high[1]])):
        obs, info = env.reset(seed=0, options={"goal": corner})
        np.testing.assert_array_equal(obs[4:6], corner)
        np.testing.assert_array_equal(info["goal"], corner)


def test_a_wrapper_with_a_fixed_goal_outside_the_region_is_refused() -> None:
    env = ContactObstacle(gym.make(ENV_ID))
    with pytest.raises(ValueError, match="outside the goal region"):
        env.reset(seed=0, options={"goal": [0.45, 0.05]})
    obs, info = env.reset(seed=0, options={"goal": [-0.2, 0.3]})  # inside: kept
    np.testing.assert_array_equal(obs[4:6], info["goal"])


# ------------------------------------------------------------------------------ 2. servo
def test_a_servo_assigned_before_reset_is_set_servo() -> None:
    made = VBPSMCArmEnv(servo_params={"F": 50.0})
    assigned = VBPSMCArmEnv()
    servo = VBPSMC(T=0.001, F=50.0, V=assigned.speed_limit)
    assigned.servo = servo
    assert assigned.servo is not servo  # a fresh copy, as set_servo makes
    assert assigned.servo.config == made.servo.config
    np.testing.assert_array_equal(assigned.force_bound, [50.0, 50.0])
    assert_same(_rollout(assigned), _rollout(made))


def test_a_servo_assigned_after_reset_updates_the_force_bound() -> None:
    assigned, swapped = VBPSMCArmEnv(), VBPSMCArmEnv()
    for env in (assigned, swapped):
        env.reset(seed=0)
        env.step(np.array([0.5, -0.5], np.float32))
    assigned.servo = VBPSMC(T=0.001, F=50.0)
    swapped.set_servo(VBPSMC(T=0.001, F=50.0))
    np.testing.assert_array_equal(assigned.force_bound, [50.0, 50.0])
    action = np.ones(2, np.float32)
    for _ in range(3):
        a, b = assigned.step(action), swapped.step(action)
        assert_same(a, b)
    assert a[4]["force_ratio_max"] == pytest.approx(a[4]["force_max"] / 50.0)
    assigned.servo = "pid"  # a name, as set_servo takes
    assert isinstance(assigned.servo, PID)
    np.testing.assert_array_equal(assigned.force_bound, [80.0, 80.0])  # PSMC's F for PID
    fixed = VBPSMCArmEnv(force_bound=70.0)
    fixed.servo = VBPSMC(T=0.001, F=50.0)
    np.testing.assert_array_equal(fixed.force_bound, [70.0, 70.0])  # the argument wins


def test_step_reads_the_servo_without_the_property(monkeypatch: pytest.MonkeyPatch) -> None:
    env = VBPSMCArmEnv()
    env.reset(seed=0)

    def boom(self: VBPSMCArmEnv) -> None:
        raise AssertionError("step went through the servo property")

    monkeypatch.setattr(VBPSMCArmEnv, "servo", property(boom))
    env.step(np.zeros(2, np.float32))


def test_an_env_pickled_with_a_servo_attribute_unpickles() -> None:
    env = VBPSMCArmEnv()
    env.reset(seed=0)
    state = pre_shield_state(env)
    state["servo"] = state.pop("_servo")  # the layout before servo was a property
    old = VBPSMCArmEnv.__new__(VBPSMCArmEnv)
    old.__setstate__(state)
    twin = pickle.loads(pickle.dumps(env))
    action = np.array([0.3, 0.1], np.float32)
    assert_same(old.step(action), twin.step(action))


def test_an_env_pickled_before_the_arena_check_unpickles() -> None:
    env = VBPSMCArmEnv()
    env.reset(seed=0)
    state = pre_shield_state(env)
    for key in ("_in_vector", "python_loop_reason", "_arena_min", "_model_file"):
        del state[key]  # the layout before the loop depended on the model's arena
    old = VBPSMCArmEnv.__new__(VBPSMCArmEnv)
    old.__setstate__(state)
    assert not old.shield.python_loop and old.python_loop_reason is None
    twin = pickle.loads(pickle.dumps(env))
    action = np.array([0.3, 0.1], np.float32)
    assert_same(old.step(action), twin.step(action))
    old.model = mujoco.MjModel.from_xml_path(str(model_path()))  # re-bound: decided anew
    old.data = mujoco.MjData(old.model)
    old.reset(seed=0)
    assert not old.shield.python_loop


# ------------------------------------------------------------------- 3. constructor args
@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"dist_weight": np.nan}, "dist_weight"),
        ({"dist_weight": np.inf}, "dist_weight"),
        ({"dist_weight": -1.0}, "dist_weight"),
        ({"action_rate_weight": -0.01}, "action_rate_weight"),
        ({"action_rate_weight": np.nan}, "action_rate_weight"),
        ({"reset_noise_scale": -1.0}, "reset_noise_scale"),
        ({"reset_noise_scale": np.nan}, "reset_noise_scale"),
        ({"reset_noise_scale": np.inf}, "reset_noise_scale"),
        ({"speed_tolerance": np.nan}, "speed_tolerance"),
        ({"goal_tolerance": np.inf}, "goal_tolerance"),
        ({"width": 0}, "width"),
        ({"width": -5}, "width"),
        ({"width": 641}, "width"),
        ({"height": 0}, "height"),
        ({"height": 481}, "height"),
        ({"force_bound": (1.0, 2.0, 3.0)}, "force_bound"),
        ({"force_bound": np.nan}, "force_bound"),
    ],
)
def test_out_of_range_arguments_raise_value_error_by_name(kwargs: dict, name: str) -> None:
    with pytest.raises(ValueError, match=name):
        VBPSMCArmEnv(**kwargs)


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"dist_weight": "1"}, "dist_weight"),
        ({"control_dt": None}, "control_dt"),
        ({"speed_limit": True}, "speed_limit"),
        ({"width": 96.0}, "width"),
        ({"height": True}, "height"),
        ({"record_substeps": "no"}, "record_substeps"),
        ({"skip_parked_collisions": 2}, "skip_parked_collisions"),
        ({"record_substeps": None}, "record_substeps"),
        ({"model_file": 3}, "model_file"),
        ({"servo_params": [("K", 1.0)]}, "servo_params"),
        ({"force_bound": "abc"}, "force_bound"),
    ],
)
def test_arguments_of_the_wrong_type_raise_type_error_by_name(kwargs: dict, name: str) -> None:
    with pytest.raises(TypeError, match=name):
        VBPSMCArmEnv(**kwargs)


def test_boundary_arguments_are_accepted() -> None:
    env = VBPSMCArmEnv(dist_weight=0.0, action_rate_weight=0.0, reset_noise_scale=0.0,
                       speed_tolerance=0.0, record_substeps=np.bool_(True))  # fmt: skip
    env.reset(seed=0)
    np.testing.assert_array_equal(env.data.qpos, env.model.key_qpos[0])  # no noise: home
    *_, info = env.step(np.ones(2, np.float32))
    assert info["reward_dist"] == 0.0 and info["reward_action_rate"] == 0.0
    assert "substeps" in info
    frame = env.model.vis.global_
    env = VBPSMCArmEnv(render_mode="rgb_array", width=frame.offwidth, height=frame.offheight)
    env.reset(seed=0)
    assert env.render().shape == (frame.offheight, frame.offwidth, 3)
    env.close()


# ------------------------------------------------------------------------ 4. reset options
@pytest.mark.parametrize(
    "make", [lambda: gym.make(ENV_ID), lambda: apply_faults(gym.make(ENV_ID), "hard")]
)
def test_unknown_reset_options_list_the_valid_keys(make: Any) -> None:
    env = make()
    env.reset(seed=0)
    base = env.unwrapped
    qpos, rng = base.data.qpos.copy(), base.np_random.bit_generator.state
    with pytest.raises(ValueError, match=r"unknown reset options \['gaol'\]") as err:
        env.reset(seed=1, options={"gaol": [0.0, 0.3]})
    for key in RESET_OPTIONS:
        assert repr(key) in str(err.value)
    np.testing.assert_array_equal(base.data.qpos, qpos)
    assert base.np_random.bit_generator.state == rng
    with pytest.raises(TypeError, match="options"):
        env.reset(seed=1, options=[("goal", [0.0, 0.3])])
    for options in (None, {}, {"goal": [0.0, 0.3], "ee_pos": [0.1, 0.4]}):
        env.reset(seed=1, options=options)


def test_reset_qpos_outside_the_joint_ranges_is_clipped_into_them() -> None:
    """Documented handling: the joint angles of options["qpos"] are clipped into the ranges."""
    env = gym.make(ENV_ID)
    base = env.unwrapped
    low, high = base._jnt_range
    env.reset(seed=0, options={"qpos": [10.0, -10.0]})
    np.testing.assert_array_equal(base.data.qpos[base._qadr], [high[0], low[1]])
    # the observation is that of the clipped state, and the arm steps on from it
    np.testing.assert_array_equal(base.observation()[8:10], np.cos([high[0], low[1]]))
    obs, *_ = env.step(np.zeros(2, np.float32))
    assert np.all(np.isfinite(obs))


# ----------------------------------------------------------------------------- 5. actions
@pytest.mark.parametrize(
    "action",
    [
        np.array([1 + 1j, 0]),
        np.array([True, False]),
        [True, False],
        np.array([0.5, 0.5], dtype=object),
        np.array(["0.5", "0.5"]),
        None,
    ],
    ids=["complex", "bool", "bool-list", "object", "str", "None"],
)
def test_actions_that_are_not_real_numbers_raise_type_error(action: Any) -> None:
    env = VBPSMCArmEnv()
    env.reset(seed=0)
    command, time = env.command, env.data.time
    with pytest.raises(TypeError, match="action must hold real numbers"):
        env.step(action)
    np.testing.assert_array_equal(env.command, command)
    assert env.data.time == time
    env.step(np.array([1, 0], np.uint8))  # unsigned ints are numbers too
    np.testing.assert_array_equal(env._action, [1.0, 0.0])


# ------------------------------------------------------------------------ 6. MUJOCO_GL
def _fresh(code: str, **variables: str) -> subprocess.CompletedProcess:
    """``code`` in a new interpreter on a headless machine, MUJOCO_GL unset unless given."""
    env = {k: v for k, v in os.environ.items()
           if k not in ("DISPLAY", "WAYLAND_DISPLAY", "MUJOCO_GL")}  # fmt: skip
    return subprocess.run(
        [sys.executable, "-c", textwrap.dedent(code)], env={**env, **variables},
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip


@pytest.mark.skipif(sys.platform != "linux", reason="a display is always there elsewhere")
def test_mujoco_imported_first_headless_warns_and_render_explains() -> None:
    res = _fresh(
        """
        import warnings
        import mujoco
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            import vbpsmc_gym
        assert any(issubclass(w.category, RuntimeWarning) and "MUJOCO_GL=egl" in str(w.message)
                   for w in caught), [str(w.message) for w in caught]
        import gymnasium as gym
        env = gym.make("VBPSMCArm-v0", render_mode="rgb_array", width=32, height=32)
        env.reset(seed=0)
        try:
            env.render()
        except RuntimeError as err:
            assert "MUJOCO_GL=egl" in str(err), err
            assert isinstance(err.__cause__, mujoco.FatalError), repr(err.__cause__)
            print("OK")
        """
    )
    assert res.returncode == 0 and res.stdout.strip().endswith("OK"), res.stderr


@pytest.mark.parametrize(
    ("code", "variables"),
    [("import vbpsmc_gym, mujoco", {}), ("import mujoco, vbpsmc_gym", {"MUJOCO_GL": "egl"})],
)
def test_no_warning_where_mujoco_gl_is_chosen_in_time(code: str, variables: dict) -> None:
    res = _fresh(f"import warnings; warnings.simplefilter('error')\n{code}", **variables)
    assert res.returncode == 0, res.stderr


def test_a_missing_opengl_context_at_render_is_a_runtime_error(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    def renderer(*args: Any, **kwargs: Any) -> None:
        raise mujoco.FatalError("an OpenGL platform library has not been loaded")

    monkeypatch.setattr(mujoco, "Renderer", renderer)
    env = VBPSMCArmEnv(render_mode="rgb_array", width=32, height=32)
    env.reset(seed=0)
    with pytest.raises(RuntimeError, match="set MUJOCO_GL=egl") as err:
        env.render()
    assert isinstance(err.value.__cause__, mujoco.FatalError)
    assert env._renderer is None


# ----------------------------------------------------------- the arm on its shield (review)
def test_force_bound_of_another_shape_is_refused_naming_it() -> None:
    for bad in ([[10.0, 20.0]], np.ones((1, 2)), "abc", (1.0, 2.0, 3.0)):
        with pytest.raises((ValueError, TypeError), match="force_bound must be a number or a pair"):
            VBPSMCArmEnv(servo="psmc", servo_params={"norm": "axis"}, force_bound=bad)


def test_a_shallow_copy_is_refused_as_it_would_share_the_shield() -> None:
    import copy

    env = VBPSMCArmEnv()
    with pytest.raises(TypeError, match="deepcopy"):
        copy.copy(env)
    twin = copy.deepcopy(env)
    twin.set_servo("pid")
    assert type(env.servo).__name__ == "VBPSMC"  # the original keeps its own


def test_a_divergence_on_replaced_data_is_reported() -> None:
    # The baseline of MuJoCo's divergence warnings is the data's that the step runs on, not
    # the one it replaced (which may carry warnings of its own).
    env = VBPSMCArmEnv()
    env.reset(seed=0)
    env.data.warning[mujoco.mjtWarning.mjWARN_BADQVEL].number = 5
    env.data = mujoco.MjData(env.model)
    env.reset(seed=0)
    env.data.qvel[:] = np.nan  # MuJoCo warns and resets its state at the next tick
    *_, terminated, _, info = env.step(np.zeros(2, np.float32))
    assert info["sim_unstable"] and terminated


def test_data_of_another_model_is_refused_before_it_is_stepped() -> None:
    env = VBPSMCArmEnv()
    env.reset(seed=0)
    bigger = mujoco.MjSpec.from_file(str(model_path()))
    bigger.worldbody.add_body(name="extra", pos=[1, 1, 0]).add_geom(size=[0.01, 0, 0])
    env.model = bigger.compile()  # the old data is 2 bodies short of it
    with pytest.raises(ValueError, match="data is not the model's"):
        env.step(np.zeros(2, np.float32))
