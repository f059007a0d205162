"""The compiled loop (MuJoCo called from numba) equals the Python-level loop bit for bit."""

from __future__ import annotations

import math
import sys

import gymnasium as gym
import mujoco
import numpy as np
import pytest
from helpers import assert_same

import vbpsmc_gym
from vbpsmc_gym.envs import _mjcall
from vbpsmc_gym.faults import apply_faults


def _rollout(fused: bool, servo: str, space: str, faults: str, steps: int = 60) -> list:
    env = apply_faults(
        gym.make("VBPSMCArm-v0", servo=servo, space=space, record_substeps=True), faults
    )
    env.unwrapped.shield.python_loop = not fused
    obs, info = env.reset(seed=7)
    rng = np.random.default_rng(0)
    out = [obs]
    for _ in range(steps):
        obs, reward, term, _, info = env.step(rng.uniform(-1, 1, 2).astype(np.float32))
        out += [obs, reward, term, info["violations"], info["force_max"],
                info["contact_force_max"], *info["substeps"].values()]  # fmt: skip
        if term:
            break
    return out


def test_the_fast_path_is_available() -> None:
    assert _mjcall.STEP1 != 0 and _mjcall.STEP2 != 0
    assert not gym.make("VBPSMCArm-v0").unwrapped.shield.python_loop


@pytest.mark.parametrize("servo", ["pid", "psmc", "vbpsmc", "otg_pid"])  # otg_pid: planned
@pytest.mark.parametrize("space", ["task", "joint"])
@pytest.mark.parametrize("faults", ["none", "hard"])
def test_fused_and_python_loops_are_bit_identical(servo: str, space: str, faults: str) -> None:
    fast, plain = _rollout(True, servo, space, faults), _rollout(False, servo, space, faults)
    assert len(fast) == len(plain)
    for a, b in zip(fast, plain, strict=True):
        if isinstance(a, np.ndarray):
            assert np.array_equal(a, b)
        else:
            assert a == b


def test_contact_sensor_matches_the_contacts_net_force() -> None:
    """MuJoCo's contact sensor is the vector sum of the obstacle's contact forces."""
    import mujoco

    env = apply_faults(gym.make("VBPSMCArm-v0", servo="pid", record_substeps=True), "contact")
    env.reset(seed=1)
    base = env.unwrapped
    action = np.clip(base.action_for(base.goal), -1, 1)
    pressed = 0
    for _ in range(40):
        env.step(action)
        m, d = base.model, base.data
        # Resolve the current state as the loop does; d.contact and efc_force then belong to
        # the same state as the sensor (integration does not touch them).
        mujoco.mj_step2(m, d)
        if d.ncon == 0:
            mujoco.mj_step1(m, d)
            continue
        net = np.zeros(3)
        buf = np.zeros(6)
        obstacle = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "obstacle")
        for i in range(d.ncon):
            mujoco.mj_contactForce(m, d, i, buf)
            con = d.contact[i]
            f = con.frame.reshape(3, 3).T @ buf[:3]
            net += f if con.geom1 == obstacle else -f
        adr = base.shield.sensor_adr
        assert d.sensordata[adr] == d.ncon
        sensed = d.sensordata[adr + 1 : adr + 4]
        assert np.allclose(np.abs(sensed), np.abs(net), rtol=1e-9, atol=1e-9)
        assert np.linalg.norm(net) > 0
        pressed += 1
        mujoco.mj_step1(m, d)
    assert pressed > 10


def _switching_rollout(fused: bool) -> list:
    """Swap servos, toggle the record and change the power mid-episode."""
    env = gym.make("VBPSMCArm-v0", servo="vbpsmc").unwrapped
    env.shield.python_loop = not fused
    env.reset(seed=3)
    rng = np.random.default_rng(1)
    out = []
    for t in range(48):
        if t == 10:
            env.set_servo("pid")
        if t == 20:
            env.record_substeps = True
        if t == 25:
            env.set_servo("psmc", {"F": 40.0})
        if t == 30:
            env.power, env.sensor_noise = 0.5, 1e-4
        if t == 36:
            env.record_substeps = False
            env.reset()
        obs, reward, _, _, info = env.step(rng.uniform(-1, 1, 2))
        out += [obs, reward, info["force_max"], info["proxy"], info["command"]]
        out += list(info.get("substeps", {}).values())
    return out


def test_the_compiled_step_follows_replaced_servos_and_records() -> None:
    """The compiled step reads the env's arrays by address; replacing them must re-bind."""
    fast, plain = _switching_rollout(True), _switching_rollout(False)
    assert len(fast) == len(plain)
    for a, b in zip(fast, plain, strict=True):
        assert np.array_equal(a, b)


@pytest.mark.parametrize("servo", ["pid", "vbpsmc"])
@pytest.mark.parametrize("space", ["task", "joint"])
def test_raw_mujoco_replaying_the_servos_torques_reproduces_the_env(servo: str, space: str) -> None:
    """The env is MuJoCo plus the servo: nothing else acts on the physics.

    The bench's "same trajectory" baseline relies on this: ``mujoco.rollout`` fed the torques
    the servo applied at every tick reproduces the env's states bit for bit.
    """
    import mujoco
    from mujoco import rollout

    env = gym.make("VBPSMCArm-v0", servo=servo, space=space, record_substeps=True).unwrapped
    env.reset(seed=4)
    m, spec = env.model, mujoco.mjtState.mjSTATE_FULLPHYSICS
    state0 = np.zeros(mujoco.mj_stateSize(m, spec))
    mujoco.mj_getState(m, env.data, state0, spec)
    rng = np.random.default_rng(2)
    torques, states = [], []
    for _ in range(30):
        *_, info = env.step(rng.uniform(-1, 1, 2))
        torques.append(info["substeps"]["torque"])
        state = np.zeros_like(state0)
        mujoco.mj_getState(m, env.data, state, spec)
        states.append(state)
    replayed, _ = rollout.rollout(m, mujoco.MjData(m), state0[None], np.concatenate(torques)[None])
    ends = replayed[0, env.n_substeps - 1 :: env.n_substeps]
    assert np.array_equal(ends, np.array(states))


def test_mujoco_timers_switch_off_without_changing_the_simulation() -> None:
    import mujoco

    stage = int(mujoco.mjtTimer.mjTIMER_STEP)
    runs = {}
    try:
        for enabled in (True, False):
            assert vbpsmc_gym.set_mujoco_timers(enabled) is True  # they were on
            env = gym.make("VBPSMCArm-v0", record_substeps=True).unwrapped
            env.reset(seed=6)
            env.data.timer[stage].duration = 0.0
            out = [env.step(np.array([0.4, -0.6]))[0] for _ in range(10)]
            out.append(env.data.qpos.copy())
            mujoco.mj_step(env.model, env.data)  # the raw bindings are affected as well
            runs[enabled] = (out, env.data.timer[stage].duration)
    finally:
        vbpsmc_gym.set_mujoco_timers(True)
    assert runs[True][1] > 0.0 and runs[False][1] == 0.0
    for a, b in zip(runs[True][0], runs[False][0], strict=True):
        assert np.array_equal(a, b)


@pytest.mark.parametrize("how", ["deepcopy", "pickle"])
@pytest.mark.parametrize("servo", ["vbpsmc", "otg_pid"])  # otg_pid: mid-plan, planned again
def test_copied_env_steps_its_own_data(how: str, servo: str) -> None:
    """A copy must not step the original's MjData through stale addresses."""
    import copy
    import pickle

    env = gym.make("VBPSMCArm-v0", record_substeps=True, servo=servo).unwrapped
    env.reset(seed=8)
    for _ in range(5):
        env.step(np.array([0.6, -0.4]))
    twin = copy.deepcopy(env) if how == "deepcopy" else pickle.loads(pickle.dumps(env))
    qpos = env.data.qpos.copy()
    # The same command first (otg_pid goes on with its plan), then another (a new plan).
    actions = [np.array([0.6, -0.4])] * 3 + [np.array([-0.5, 0.9])] * 15
    twin_out = [twin.step(a)[0] for a in actions]
    assert np.array_equal(env.data.qpos, qpos)  # the original did not move
    env_out = [env.step(a)[0] for a in actions]
    for a, b in zip(env_out, twin_out, strict=True):
        assert np.array_equal(a, b)


def test_vector_env_refuses_to_be_copied() -> None:
    import copy

    venv = gym.make_vec("VBPSMCArm-v0", num_envs=2, vectorization_mode="vector_entry_point")
    with pytest.raises(TypeError, match="cannot be pickled or copied"):
        copy.deepcopy(venv)


def test_replaced_mjdata_is_stepped_not_the_old_one() -> None:
    """``env.data = copy`` (a state restore): the compiled step follows the new MjData."""
    import copy

    env = gym.make("VBPSMCArm-v0").unwrapped
    env.reset(seed=9)
    for _ in range(3):
        env.step(np.array([0.2, 0.7]))
    saved = copy.deepcopy(env.data)
    for _ in range(4):
        env.step(np.array([-0.8, 0.1]))
    old = env.data
    old_time, old_qpos, saved_time = old.time, old.qpos.copy(), saved.time
    env.data = saved
    obs, *_ = env.step(np.array([-0.8, 0.1]))
    assert old.time == old_time and np.array_equal(old.qpos, old_qpos)  # left alone
    assert saved.time == pytest.approx(saved_time + env.dt)  # the new data was stepped
    assert np.array_equal(obs[0:2], np.clip(saved.site_xpos[env._site_id, :2], -0.7, 0.7))


def _trajectory(env: gym.Env, seed: int, actions: np.ndarray) -> list:
    out = [env.reset(seed=seed)[0]]
    for a in actions:
        obs, reward, *_, info = env.step(a)
        out += [obs, reward, info["force_max"]]
    return out


def test_interleaved_envs_in_one_process_step_as_each_alone() -> None:
    """No process-global state: envs of different servos stepped in turn keep their own runs."""
    actions = np.random.default_rng(3).uniform(-1, 1, (40, 2)).astype(np.float32)
    kwargs = [{"servo": "vbpsmc"}, {"servo": "pid", "space": "joint"}, {"servo": "psmc"}]
    alone = [_trajectory(gym.make("VBPSMCArm-v0", **kw), i, actions) for i, kw in enumerate(kwargs)]
    envs = [gym.make("VBPSMCArm-v0", **kw) for kw in kwargs]
    together: list[list] = [[env.reset(seed=i)[0]] for i, env in enumerate(envs)]
    for a in actions:
        for env, out in zip(envs, together, strict=True):
            obs, reward, *_, info = env.step(a)
            out += [obs, reward, info["force_max"]]
    for a, b in zip(alone, together, strict=True):
        for x, y in zip(a, b, strict=True):
            assert np.array_equal(x, y)


@pytest.mark.slow
def test_subproc_vec_env_equals_dummy_vec_env() -> None:
    """The compiled step in worker processes (SB3's SubprocVecEnv) gives the same numbers."""
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import SubprocVecEnv

    actions = np.random.default_rng(4).uniform(-1, 1, (30, 2, 2)).astype(np.float32)
    dummy = make_vec_env("VBPSMCArm-v0", n_envs=2, seed=5)
    # "module:id" makes the fresh worker processes import vbpsmc_gym (which registers the id).
    subproc = make_vec_env("vbpsmc_gym:VBPSMCArm-v0", n_envs=2, seed=5, vec_env_cls=SubprocVecEnv,
                           vec_env_kwargs={"start_method": "spawn"})  # fmt: skip
    try:
        assert np.array_equal(dummy.reset(), subproc.reset())
        for a in actions:
            (o1, r1, d1, i1), (o2, r2, d2, i2) = dummy.step(a), subproc.step(a)
            assert np.array_equal(o1, o2) and np.array_equal(d1, d2)
            assert np.array_equal(r1, r2.astype(np.float32))  # DummyVecEnv keeps float32
            assert [i["force_max"] for i in i1] == [i["force_max"] for i in i2]
    finally:
        subproc.close()


def _contact_rollout(skip: bool, servo: str, faults: str) -> tuple[list, int]:
    """Two episodes that aim straight at the goal (through the wall where there is one)."""
    env = apply_faults(
        gym.make("VBPSMCArm-v0", servo=servo, record_substeps=True, skip_parked_collisions=skip),
        faults,
    )
    out, contacts = [], 0
    for seed in (3, 4):
        out.append(env.reset(seed=seed))
        base = env.unwrapped
        for _ in range(100):
            step = env.step(np.clip(base.action_for(base.goal), -1, 1))
            out.append(step)
            contacts += step[4]["violations"]["contact"]
    return out, contacts


@pytest.mark.parametrize("servo", ["pid", "vbpsmc"])
@pytest.mark.parametrize("faults", ["none", "hard"])
def test_skipping_parked_collisions_changes_nothing(servo: str, faults: str) -> None:
    """Collision detection off while the wall is parked: the same steps, contacts included."""
    (skipped, n_skipped), (full, n_full) = (_contact_rollout(s, servo, faults) for s in (1, 0))
    assert_same(skipped, full)
    assert n_skipped == n_full
    assert (n_full > 0) == (faults == "hard")  # the hard preset places the wall on the path


def test_parked_collisions_switch_with_the_obstacle(tmp_path) -> None:
    import mujoco

    from vbpsmc_gym.assets import model_path

    contact = int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
    env = gym.make("VBPSMCArm-v0", skip_parked_collisions=True).unwrapped
    assert env.skip_parked_collisions
    env.reset(seed=0)
    assert env.model.opt.disableflags == contact
    env.place_obstacle(np.array([0.0, 0.4]))
    assert env.model.opt.disableflags == 0
    env.place_obstacle(None)
    assert env.model.opt.disableflags == contact
    assert gym.make("VBPSMCArm-v0").unwrapped.skip_parked_collisions is False
    env.reset(seed=0)
    assert gym.make("VBPSMCArm-v0").unwrapped.model.opt.disableflags == 0
    # A model's own flags are kept: its collisions stay off with the obstacle placed.
    xml = model_path().read_text()
    off = tmp_path / "no_contact.xml"
    option = 'integrator="implicitfast"'
    off.write_text(xml.replace(f"{option}/>", f'{option}><flag contact="disable"/></option>'))
    env = gym.make("VBPSMCArm-v0", model_file=str(off), skip_parked_collisions=True).unwrapped
    env.reset(seed=0)
    env.place_obstacle(np.array([0.0, 0.4]))
    assert env.model.opt.disableflags == contact


def _limit_rollout(skip: bool, servo: str, fused: bool = True, model_file: str | None = None):
    """Bang-bang commands that drive PID into the joint limits, the wall placed a while."""
    kwargs = {} if model_file is None else {"model_file": model_file}
    env = gym.make("VBPSMCArm-v0", servo=servo, record_substeps=True,
                   skip_parked_collisions=skip, **kwargs).unwrapped  # fmt: skip
    env.shield.python_loop = not fused
    rng = np.random.default_rng(0)
    out, limits, contacts = [env.reset(seed=0)], 0, 0
    for k in range(300):
        if k % 100 == 0:
            action = rng.choice([-1.0, 1.0], 2)
        if k % 7 == 0:
            action = np.clip(action + rng.normal(0, 0.5, 2), -1, 1)
        if k in (150, 230):
            env.place_obstacle(np.array([0.05, 0.5]) if k == 150 else None)
        step = env.step(action)
        # Between steps the model's flags are its own: mj_forward sees every constraint.
        assert not env.model.opt.disableflags & int(mujoco.mjtDisableBit.mjDSBL_CONSTRAINT)
        out.append((*step, env.data.qpos.copy(), env.data.qvel.copy(), env.data.qacc.copy()))
        limits += step[4]["violations"]["joint_limit"]
        contacts += step[4]["violations"]["contact"]
    return out, limits, contacts, env


@pytest.mark.parametrize("servo", ["pid", "vbpsmc"])
@pytest.mark.parametrize("fused", [True, False])
def test_skipping_the_constraint_stage_changes_nothing(servo: str, fused: bool) -> None:
    """With the obstacle parked and the joints inside their limits the step turns MuJoCo's
    constraint stage off as well: the same steps, limits hit (PID) and contacts included."""
    skipped, n_lim, n_con, env = _limit_rollout(True, servo, fused)
    full, n_lim_full, n_con_full, _ = _limit_rollout(False, servo, fused)
    assert env.shield._ctx[vbpsmc_gym.layouts.CTX.cons] == 1
    assert_same(skipped, full)
    assert (n_lim, n_con) == (n_lim_full, n_con_full)
    assert (n_lim > 0) == (servo == "pid")  # PID overshoots into the limits, VB-PSMC does not


def test_the_constraint_stage_runs_for_models_with_other_constraints(tmp_path) -> None:
    """Friction loss is a constraint at every tick: skipping the stage would drop it."""
    from vbpsmc_gym.assets import model_path

    xml = model_path().read_text()
    joint = '<joint armature="0.8" damping="1.0" range="-0.7 2.4"/>'
    assert joint in xml
    path = tmp_path / "friction.xml"
    path.write_text(xml.replace(joint, joint.replace("/>", ' frictionloss="2.0"/>')))
    skipped, *_, env = _limit_rollout(True, "pid", model_file=str(path))
    full, *_ = _limit_rollout(False, "pid", model_file=str(path))
    assert not env._skip_constraints and env.shield._ctx[vbpsmc_gym.layouts.CTX.cons] == 0
    assert_same(skipped, full)
    weld = tmp_path / "equality.xml"
    weld.write_text(xml.replace("<actuator>", '<equality><joint joint1="elbow" polycoef="1 0 0 0 0"'
                                              "/></equality>\n  <actuator>"))  # fmt: skip
    assert not gym.make("VBPSMCArm-v0", model_file=str(weld),
                        skip_parked_collisions=True).unwrapped._skip_constraints  # fmt: skip


def _moved_by_hand(env: gym.Env, steps: int = 150) -> tuple[list, int]:
    """Steps toward a goal behind the wall, the wall written into ``data.mocap_pos`` directly
    (no ``place_obstacle``, no ``mj_forward``) at step 10 and parked the same way at 120."""
    base = env.unwrapped
    out, contacts = [env.reset(seed=3)], 0
    wall = np.array([0.0, 0.45, base.data.site_xpos[base._site_id, 2]])
    for k in range(steps):
        if k in (10, 120):
            base.data.mocap_pos[base._obstacle_mocap] = wall if k == 10 else base._obstacle_home
        step = env.step(np.clip(base.action_for(np.array([0.0, 0.6])), -1, 1))
        out.append((*step, base.data.qpos.copy(), base.data.qvel.copy()))
        contacts += step[4]["violations"]["contact"]
    return out, contacts


@pytest.mark.parametrize("fused", [True, False])
def test_an_obstacle_written_into_mocap_pos_collides_with_skipping_on(fused: bool) -> None:
    """Every step switches the detection from where the obstacle is: the same steps as
    without skipping, contacts included, in the compiled and in the Python loop."""
    import mujoco

    contact = int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
    skipping = gym.make("VBPSMCArm-v0", skip_parked_collisions=True)
    skipping.unwrapped.shield.python_loop = not fused
    # Another of the model's flags, set after construction, is left alone.
    gravity = int(mujoco.mjtDisableBit.mjDSBL_GRAVITY)
    full = gym.make("VBPSMCArm-v0")
    for env in (skipping, full):
        env.unwrapped.model.opt.disableflags |= gravity
    (skipped, n_skipped), (ref, n_ref) = _moved_by_hand(skipping), _moved_by_hand(full)
    assert n_ref > 0  # the wall was hit
    assert_same(skipped, ref)
    assert n_skipped == n_ref
    model = skipping.unwrapped.model
    assert model.opt.disableflags == contact | gravity  # parked again at the end
    assert not skipping.unwrapped.obstacle_placed


def test_an_obstacle_written_into_mocap_pos_collides_in_the_vector_env() -> None:
    from vbpsmc_gym.envs.vector import VBPSMCArmVectorEnv

    venv = VBPSMCArmVectorEnv(2, skip_parked_collisions=True)
    venv.reset(seed=3)
    arm = venv.envs[1]
    wall = np.array([0.0, 0.45, arm.data.site_xpos[arm._site_id, 2]])
    single = [gym.make("VBPSMCArm-v0") for _ in range(2)]
    for i, env in enumerate(single):
        env.reset(seed=3 + i)
    hits = 0
    for k in range(60):
        if k == 10:
            for env in (arm, single[1].unwrapped):
                env.data.mocap_pos[env._obstacle_mocap] = wall
        actions = np.array([np.clip(e.unwrapped.action_for(np.array([0.0, 0.6])), -1, 1)
                            for e in single])  # fmt: skip
        _, rewards, *_, info = venv.step(actions)
        steps = [env.step(a) for env, a in zip(single, actions, strict=True)]
        assert rewards.tolist() == [s[1] for s in steps]
        assert info["violations"]["contact"].tolist() == [
            s[4]["violations"]["contact"] for s in steps
        ]
        hits += steps[1][4]["violations"]["contact"]
    for env, ref in zip(venv.envs, single, strict=True):
        np.testing.assert_array_equal(env.data.qpos, ref.unwrapped.data.qpos)
        np.testing.assert_array_equal(env.data.qvel, ref.unwrapped.data.qvel)
    assert hits > 0  # the wall was hit


def test_the_collision_flag_is_found_in_the_model_struct() -> None:
    import ctypes

    import mujoco

    envs = [gym.make("VBPSMCArm-v0").unwrapped for _ in range(2)]
    addresses = [_mjcall.disableflags_address(env.model) for env in envs]
    assert addresses[0] != addresses[1]
    for env, address in zip(envs, addresses, strict=True):
        field = ctypes.c_int32.from_address(address)
        assert field.value == env.model.opt.disableflags == 0  # found, and restored
        field.value = int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
        assert env.model.opt.disableflags == int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
        field.value = 0
    envs[0].reset(seed=0)
    assert envs[0].shield._ctx[vbpsmc_gym.layouts.CTX.flags] == 0  # not switched: skipping off
    skipping = gym.make("VBPSMCArm-v0", skip_parked_collisions=True).unwrapped
    skipping.reset(seed=0)
    flags = skipping.shield._ctx[vbpsmc_gym.layouts.CTX.flags]
    assert flags == _mjcall.disableflags_address(skipping.model) != 0


def test_skipping_parked_collisions_needs_a_model_where_only_the_obstacle_collides(
    tmp_path,
) -> None:
    from vbpsmc_gym.assets import model_path

    xml = model_path().read_text()
    floor = 'material="grid" contype="0" conaffinity="0"'
    assert floor in xml
    path = tmp_path / "floor.xml"
    path.write_text(xml.replace(floor, 'material="grid" contype="1" conaffinity="1"'))
    gym.make("VBPSMCArm-v0", model_file=str(path))  # fine with collisions always on
    with pytest.raises(ValueError, match=r"skip_parked_collisions.*floor"):
        gym.make("VBPSMCArm-v0", model_file=str(path), skip_parked_collisions=True)
    pair = tmp_path / "pair.xml"
    pair.write_text(xml.replace("<actuator>", '<contact><pair geom1="upper_arm" geom2="base"/>'
                                              "</contact>\n  <actuator>"))  # fmt: skip
    with pytest.raises(ValueError, match=r"upper_arm.*base|base.*upper_arm"):
        gym.make("VBPSMCArm-v0", model_file=str(pair), skip_parked_collisions=True)


def cpython_311_hypot(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """``math.hypot(x, y)`` of CPython 3.10 and 3.11, elementwise (for every Python's tests).

    ``vector_norm`` of their ``Modules/mathmodule.c`` for two coordinates, statement for
    statement: scaling by a power of two, Veltkamp-Dekker squaring with three compensation
    terms, one differential correction of the square root; below the smallest normal it divides
    by the largest coordinate instead. (3.12 squares with ``fma`` and rescales subnormals by
    ``DBL_MIN``.) Each numpy operation is one IEEE operation on doubles, as each of the C's.
    """
    T27 = 134217729.0  # 2**27 + 1
    vec = (np.abs(x), np.abs(y))
    found_nan = np.isnan(vec[0]) | np.isnan(vec[1])
    largest = np.fmax(vec[0], vec[1])  # C: the largest of the non-NaN ones
    max_e = np.frexp(largest)[1]
    with np.errstate(all="ignore"):  # each branch is computed everywhere, and kept where taken
        # max_e >= -1023
        csum, frac1, frac2, frac3 = np.ones_like(largest), 0.0, 0.0, 0.0
        scale = np.ldexp(1.0, -max_e)
        for v in vec:
            v = v * scale
            t = v * T27
            hi = t - (t - v)
            lo = v - hi
            v = hi * hi
            old, csum = csum, csum + v
            frac1 = frac1 + ((old - csum) + v)
            v = 2.0 * hi * lo
            old, csum = csum, csum + v
            frac2 = frac2 + ((old - csum) + v)
            frac3 = frac3 + lo * lo
        h = np.sqrt(csum - 1.0 + (frac1 + frac2 + frac3))
        t = h * T27
        hi = t - (t - h)
        lo = h - hi
        v = -hi * hi
        old, csum = csum, csum + v
        frac1 = frac1 + ((old - csum) + v)
        v = -2.0 * hi * lo
        old, csum = csum, csum + v
        frac2 = frac2 + ((old - csum) + v)
        v = -lo * lo
        old, csum = csum, csum + v
        frac3 = frac3 + ((old - csum) + v)
        v = csum - 1.0 + (frac1 + frac2 + frac3)
        normal = (h + v / (2.0 * h)) / scale
        # max_e < -1023: ldexp(1.0, -max_e) would overflow
        csum, frac1 = np.ones_like(largest), 0.0
        for v in vec:
            v = v / largest
            v = v * v
            old, csum = csum, csum + v
            frac1 = frac1 + ((old - csum) + v)
        tiny = largest * np.sqrt(csum - 1.0 + frac1)
    out = np.where(max_e < -1023, tiny, normal)
    out = np.where(largest == 0.0, largest, out)
    out = np.where(found_nan, np.nan, out)
    return np.where(np.isinf(largest), largest, out)  # inf before NaN, as in C


#: Whether this Python's ``math.hypot`` is the one the env's distance ports (3.10, 3.11).
PORTED_HYPOT = (3, 10) <= sys.version_info[:2] < (3, 12)


def test_compiled_hypot_is_cpython_311s_bit_for_bit() -> None:
    """The distance of every env (``_kernels.hypot``) is CPython 3.10/3.11's ``math.hypot``.

    To the bit, on every Python: against :func:`cpython_311_hypot`, which on 3.10 and 3.11 is
    checked against ``math.hypot`` itself, and which later Pythons' ``math.hypot`` may differ
    from by one ulp (no more: both are faithfully rounded). Inputs from the env's range
    (centimetres to a metre, one coordinate much smaller than the other), random bit patterns
    (every exponent, NaNs, infinities), subnormals (CPython's division branch), huge values and
    the special values pairwise.
    """
    from vbpsmc_gym.envs import _kernels as kern

    rng = np.random.default_rng(3)
    n = 100_000
    special = [0.0, -0.0, 1.0, -3.0, 4.0, math.inf, -math.inf, math.nan, 5e-324,
               2.2250738585072014e-308, 2.225073858507201e-308, 1.7976931348623157e308, 1e-160,
               1e160]  # fmt: skip
    sx, sy = np.meshgrid(special, special)
    families = {
        "env": (rng.normal(0, 0.2, n), rng.normal(0, 0.2, n) * 10.0 ** rng.uniform(-8, 1, n)),
        "bits": tuple(rng.integers(0, 2**64, (2, n), dtype=np.uint64).view(np.float64)),
        "subnormal": tuple(rng.uniform(-1, 1, (2, n)) * 2.0 ** rng.integers(-1074, -1000, (2, n))),
        "huge": tuple(rng.uniform(-1, 1, (2, n)) * 2.0 ** rng.integers(1000, 1024, (2, n))),
        "special": (sx.ravel(), sy.ravel()),
    }

    def mismatch(got: np.ndarray, want: np.ndarray, ulps: int = 0) -> np.ndarray:
        """Where ``got`` is more than ``ulps`` from ``want`` (NaN equals NaN)."""
        # Both are >= 0 or NaN: their bit patterns count the doubles between them.
        apart = np.abs(got.view(np.int64) - want.view(np.int64))
        return (apart > ulps) & ~(np.isnan(got) & np.isnan(want))

    for name, (xs, ys) in families.items():
        pairs = list(zip(xs.tolist(), ys.tolist(), strict=True))
        got = np.array([kern.hypot(x, y) for x, y in pairs])
        here = np.array([math.hypot(x, y) for x, y in pairs])
        for label, want, ulps in (("the port", cpython_311_hypot(xs, ys), 0),
                                  ("math.hypot", here, 0 if PORTED_HYPOT else 1)):  # fmt: skip
            bad = mismatch(got, want, ulps)
            assert not bad.any(), (name, label, xs[bad][:3], ys[bad][:3], got[bad][:3])
