"""The shield as a layer on a robot other than the arm (vbpsmc_gym.shield.Shield).

The robot here has a hinge about z, a hinge about y and a slide, a motor with gear 2 and a
site moving in 3-D: what the arm's model never exercises (slide joints, gears, 3 Jacobian
rows). Each loop is checked against an independent replay: MuJoCo's own Jacobian
(``mj_jacSite``), the standalone servo classes and the motors' arithmetic written out here.
"""

from __future__ import annotations

import copy

import mujoco
import numpy as np
import pytest

from vbpsmc_gym.servos import SERVOS, make_servo
from vbpsmc_gym.servos.vbpsmc_strict import inverse_inertia_of
from vbpsmc_gym.shield import Shield

ROBOT = """
<mujoco model="three_axis">
  <compiler angle="radian"/>
  <option timestep="0.001"/>
  <worldbody>
    <body name="base">
      <joint name="yaw" type="hinge" axis="0 0 1" range="-2 2" damping="0.5"/>
      <geom type="capsule" fromto="0 0 0 0.3 0 0" size="0.03" mass="1.5"/>
      <body name="upper" pos="0.3 0 0">
        <joint name="pitch" type="hinge" axis="0 1 0" range="-1.5 1.5" damping="0.5"/>
        <geom type="capsule" fromto="0 0 0 0.25 0 0" size="0.025" mass="1"/>
        <body name="slider" pos="0.25 0 0">
          <joint name="reach" type="slide" axis="1 0 0" range="-0.1 0.2" damping="2"/>
          <geom type="box" size="0.04 0.02 0.02" mass="0.5"/>
          <site name="tip" pos="0.05 0 0"/>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor name="yaw" joint="yaw" ctrlrange="-40 40"/>
    <motor name="pitch" joint="pitch" gear="2" ctrlrange="-25 25"/>
    <motor name="reach" joint="reach" ctrlrange="-60 60"/>
  </actuator>
</mujoco>
"""
JOINTS = ("yaw", "pitch", "reach")
GAINS = {  # per joint: N m/rad for the hinges, N/m for the slide
    "joint": {"K": (400.0, 300.0, 2000.0), "B": (20.0, 15.0, 60.0), "L": (2000.0, 1500.0, 8000.0),
              "F": (30.0, 40.0, 50.0), "H": (0.1, 0.1, 0.1), "V": (1.0, 1.0, 0.3), "norm": "axis"},
    "task": {"K": 3000.0, "B": 80.0, "L": 20000.0, "F": 40.0, "H": 0.1, "V": 0.3},
}  # fmt: skip


def robot() -> tuple[mujoco.MjModel, mujoco.MjData]:
    model = mujoco.MjModel.from_xml_string(ROBOT)
    data = mujoco.MjData(model)
    data.qpos[:] = (0.3, -0.4, 0.05)
    return model, data


def gains(servo: str, space: str) -> dict:
    """The gains of ``GAINS`` that the law takes."""
    return {k: v for k, v in GAINS[space].items() if k in SERVOS[servo].Config.param_names()}


def make(servo: str, space: str, **kwargs) -> Shield:
    model, data = robot()
    params = gains(servo, space)
    shield = Shield(model, data, joints=JOINTS, actuators=JOINTS, site="tip", space=space,
                    dims=3, servo=servo, servo_params=params, n_substeps=20,
                    record_substeps=True, **kwargs)  # fmt: skip
    shield.reset()
    return shield


def commands(space: str, shield: Shield) -> list[np.ndarray]:
    """A far command, then back to the start: saturates F and V."""
    start = shield.command.copy()
    far = start + (np.array([1.0, 0.8, 0.12]) if space == "joint" else np.array([-0.2, 0.2, 0.1]))
    return [far] * 15 + [start] * 15


@pytest.mark.parametrize("space", ["joint", "task"])
@pytest.mark.parametrize("servo", list(SERVOS))
def test_the_loop_equals_an_independent_replay(servo: str, space: str) -> None:
    # A copy of MjData is stepped with the recorded torques; on its state the standalone servo
    # must give the recorded forces, and MuJoCo's Jacobian the recorded torques.
    if SERVOS[servo].needs_inertia and space == "joint":
        with pytest.raises(ValueError, match="space='task'"):
            make(servo, space)
        return
    shield = make(servo, space)
    m, twin = shield.model, copy.copy(shield.data)
    ref = make_servo(servo, **gains(servo, space), T=0.001)
    assert ref.config == shield.servo.config
    ref.reset(shield.measure())
    gear = m.actuator_gear[:, 0]
    jac = np.zeros((3, m.nv))
    peak = 0.0
    for command in commands(space, shield):
        sub = shield.step(command)["substeps"]
        for k in range(len(sub["time"])):
            p = twin.qpos.copy() if space == "joint" else twin.site_xpos[shield.site_id].copy()
            if ref.needs_inertia:  # the model's at the twin's state, as the loop's
                mujoco.mj_jacSite(m, twin, jac, None, shield.site_id)
                ref.inverse_inertia = inverse_inertia_of(m, twin, jac)
            f = ref.step(command, p)
            peak = max(peak, float(np.max(np.abs(f))))
            if space == "joint":
                np.testing.assert_array_equal(sub["force"][k], f)
                tau = f
            else:
                np.testing.assert_allclose(sub["force"][k], f, rtol=0, atol=1e-9)
                mujoco.mj_jacSite(m, twin, jac, None, shield.site_id)
                tau = jac.T @ sub["force"][k]
            control = np.clip(tau / gear, m.actuator_ctrlrange[:, 0], m.actuator_ctrlrange[:, 1])
            np.testing.assert_allclose(sub["torque"][k], control * gear, rtol=0, atol=1e-9)
            if ref.needs_inertia:  # its Λ⁻¹ summed in another order: the last bits differ
                np.testing.assert_allclose(sub["proxy"][k], ref.proxy, rtol=0, atol=1e-14)
            else:
                np.testing.assert_array_equal(sub["proxy"][k], ref.proxy)
            twin.ctrl[:] = sub["torque"][k] / gear
            mujoco.mj_step2(m, twin)
            mujoco.mj_step1(m, twin)
        np.testing.assert_array_equal(twin.qpos, shield.data.qpos)
    assert peak > 1.0  # the commands moved the robot


def test_the_python_loop_is_the_compiled_one_bit_for_bit() -> None:
    fast, slow = make("vbpsmc", "task"), make("vbpsmc", "task", python_loop=True)
    for command in commands("task", fast):
        a, b = fast.step(command), slow.step(command)
        for key in ("force", "torque", "ee_pos", "ee_vel", "proxy"):
            np.testing.assert_array_equal(a["substeps"][key], b["substeps"][key])
    np.testing.assert_array_equal(fast.data.qpos, slow.data.qpos)


@pytest.mark.parametrize("space", ["joint", "task"])
def test_bounds_hold_and_violations_are_counted(space: str) -> None:
    shield = make("vbpsmc", space, speed_limit=0.05)
    infos = [shield.step(c) for c in commands(space, shield)]
    assert sum(i["violations"]["joint_limit"] for i in infos) == 0  # the commands are inside
    assert max(i["force_ratio_max"] for i in infos) > 0.99  # F is reached ...
    assert max(i["force_ratio_max"] for i in infos) <= 1.0 + 1e-9  # ... and never passed
    assert sum(i["violations"]["force"] for i in infos) == 0
    speeds = np.concatenate([np.linalg.norm(i["substeps"]["ee_vel"], axis=1) for i in infos])
    assert sum(i["violations"]["speed"] for i in infos) == np.count_nonzero(speeds > 0.0505)
    assert max(i["ee_speed_max"] for i in infos) == pytest.approx(speeds.max(), rel=1e-12)
    assert all(i["cost"] == float(any(i["violations"].values())) for i in infos)
    shield.power = 0.0  # the motors deliver nothing: the record says so
    info = shield.step(shield.command)
    assert not np.any(info["substeps"]["torque"])


def test_encoder_noise_reaches_the_servo() -> None:
    quiet, noisy = make("pid", "joint"), make("pid", "joint")
    noisy.sensor_noise = 1e-3
    noisy.reset(seed=0)
    quiet.reset(seed=0)
    a, b = quiet.step(quiet.command), noisy.step(noisy.command)
    assert not np.array_equal(a["substeps"]["force"], b["substeps"]["force"])
    with pytest.raises(ValueError, match="sensor_noise"):
        noisy.sensor_noise = -1.0


def test_bad_input_is_refused_by_name() -> None:
    model, data = robot()
    kw = {"joints": JOINTS, "actuators": JOINTS, "site": "tip"}
    with pytest.raises(ValueError, match="no joints"):
        Shield(model, data, **{**kw, "joints": ("yaw", "nope", "reach")})
    with pytest.raises(ValueError, match="must drive joint"):
        Shield(model, data, **{**kw, "actuators": ("pitch", "yaw", "reach")})
    with pytest.raises(ValueError, match="no site"):
        Shield(model, data, **{**kw, "site": "nope"})
    with pytest.raises(ValueError, match="space"):
        Shield(model, data, **kw, space="cartesian")
    with pytest.raises(ValueError, match="dims"):
        Shield(model, data, **kw, dims=4)
    with pytest.raises(ValueError, match="T="):
        Shield(model, data, **kw, servo="pid", servo_params={"T": 0.002})
    with pytest.raises(ValueError, match="coordinates"):
        Shield(model, data, **kw, servo="pid", servo_params={"K": (1.0, 2.0), "norm": "axis"})
    with pytest.raises(ValueError, match="unknown servo"):
        Shield(model, data, **kw, servo="pd")
    with pytest.raises(TypeError, match="n_substeps"):
        Shield(model, data, **kw, n_substeps=2.5)
    shield = Shield(model, data, **kw, servo="pid")
    with pytest.raises(RuntimeError, match="reset"):
        shield.step(np.zeros(3))
    shield.reset()
    with pytest.raises(ValueError, match="finite"):
        shield.step(np.array([0.0, np.nan, 0.0]))
    with pytest.raises(ValueError, match="shape"):
        shield.step(np.zeros(2))


def test_planar_task_space_on_three_joints_and_a_force_bound() -> None:
    # n = 2 coordinates (the site's x-y) on nj = 3 joints; a given force bound is counted.
    model, data = robot()
    shield = Shield(model, data, joints=JOINTS, actuators=JOINTS, site="tip", space="task",
                    dims=2, servo="pid", servo_params=gains("pid", "task"), n_substeps=20,
                    force_bound=5.0, record_substeps=True)  # fmt: skip
    shield.reset()
    info = shield.step(shield.command + np.array([0.05, 0.0]))
    assert info["substeps"]["force"].shape == (20, 2) and info["substeps"]["torque"].shape == (
        20, 3)  # fmt: skip
    over = np.linalg.norm(info["substeps"]["force"], axis=1) > 5.0 * (1 + 1e-9)
    assert info["violations"]["force"] == np.count_nonzero(over) > 0
    with pytest.raises(ValueError, match="force_bound"):
        Shield(model, data, joints=JOINTS, actuators=JOINTS, site="tip", space="task",
               dims=2, servo="pid", servo_params=gains("pid", "task"),
               force_bound=(1.0, 2.0, 3.0))  # fmt: skip


def test_every_divergence_is_reported() -> None:
    # MuJoCo resets its data (and zeroes its warning counters) when it diverges: each of
    # several divergences, with resets between, must be reported.
    model, data = robot()
    model.actuator_ctrllimited[:] = 0  # unlimited motors, and gains far too stiff for 1 ms
    stiff = {"K": 1e9, "B": 1e6, "L": 1e9, "norm": "axis"}
    shield = Shield(model, data, joints=JOINTS, actuators=JOINTS, site="tip", servo="pid",
                    servo_params=stiff, n_substeps=20)  # fmt: skip
    for attempt in range(3):
        data.qpos[:] = (0.3, -0.4, 0.05)
        data.qvel[:] = 0.0
        shield.reset()
        unstable = False
        for _ in range(5):
            unstable = shield.step(shield.command + 0.5)["sim_unstable"]
            if unstable:
                break
        assert unstable, f"attempt {attempt}"
        with pytest.raises(RuntimeError, match="reset"):
            shield.step(shield.command)


def test_a_copied_or_pickled_shield_steps_its_own_data_bit_for_bit() -> None:
    import pickle

    from helpers import assert_same

    shield = make("vbpsmc", "task")
    shield.sensor_noise = 1e-4  # drawn from the shield's rng, which the copies carry on
    shield.step(shield.command + 0.02)
    twins = [copy.deepcopy(shield), pickle.loads(pickle.dumps(shield))]
    qpos = shield.data.qpos.copy()
    runs = [[twin.step(twin.command + 0.03) for _ in range(4)] for twin in twins]
    assert np.array_equal(shield.data.qpos, qpos)  # the original did not move
    own = [shield.step(shield.command + 0.03) for _ in range(4)]
    for run in runs:
        assert_same(own, run)
    with pytest.raises(TypeError, match=r"copy\.deepcopy"):
        copy.copy(shield)  # would share the loop's arrays


def test_the_robot_must_fit_the_shield() -> None:
    extra = ROBOT.replace(
        "  </worldbody>",
        '    <body name="side" pos="0 1 0"><joint name="free_hinge" axis="0 0 1"/>'
        '<geom type="sphere" size="0.05" mass="0.2"/></body>\n  </worldbody>',
    ).replace(
        "  </actuator>",
        '    <position name="servo" joint="free_hinge" kp="10"/>\n'
        '    <motor name="side" joint="free_hinge"/>\n  </actuator>',
    )
    model = mujoco.MjModel.from_xml_string(extra)
    data = mujoco.MjData(model)
    kw = {"site": "tip", "servo": "pid"}
    with pytest.raises(ValueError, match="does not move site"):
        Shield(model, data, joints=("yaw", "free_hinge"), actuators=("yaw", "side"), **kw)
    with pytest.raises(ValueError, match="must be a <motor>"):
        Shield(model, data, joints=("free_hinge",), actuators=("servo",), **kw)
    with pytest.raises(ValueError, match="names"):
        Shield(model, data, joints=("yaw", None), actuators=("yaw", "pitch"), **kw)
    with pytest.raises(ValueError, match="site"):
        Shield(model, data, joints=("yaw",), actuators=("yaw",), site=None, servo="pid")
    with pytest.raises(ValueError, match="distinct"):
        Shield(model, data, joints=("yaw", "yaw"), actuators=("yaw", "yaw"), **kw)
    with pytest.raises(TypeError, match="record_substeps"):
        Shield(model, data, joints=("yaw",), actuators=("yaw",), record_substeps="no", **kw)
    shield = Shield(model, data, joints=("yaw",), actuators=("yaw",), **kw)
    shield.reset()
    with pytest.raises(TypeError, match="real numbers"):
        shield.step(np.array([1 + 2j]))
    with pytest.raises(TypeError, match="MjData"):
        shield.data = "data"
    shield.data = robot()[1]  # another model's data (a new robot is a new shield)
    with pytest.raises(ValueError, match="not the model's"):
        shield.step(shield.command)


def test_a_body_point_and_unnamed_motors_give_the_named_sites_loop() -> None:
    # A body's origin as the point (data.xpos) and the joints' own motors found without names
    # (Gymnasium's Reacher names neither a site at the tip nor its motors) run the same loop
    # as a site at that origin and the motors by name, bit for bit.
    from helpers import assert_same

    with_site = ROBOT.replace('<site name="tip" pos="0.05 0 0"/>',
                              '<site name="tip" pos="0.05 0 0"/><site name="origin"/>')  # fmt: skip
    unnamed = with_site
    for name in JOINTS:
        unnamed = unnamed.replace(f'<motor name="{name}" joint="{name}"', f'<motor joint="{name}"')
    runs = []
    for xml, point, actuators in ((with_site, {"site": "origin"}, JOINTS),
                                  (unnamed, {"body": "slider"}, None)):  # fmt: skip
        model = mujoco.MjModel.from_xml_string(xml)
        data = mujoco.MjData(model)
        data.qpos[:] = (0.3, -0.4, 0.05)
        shield = Shield(model, data, joints=JOINTS, actuators=actuators, space="task", dims=3,
                        servo="vbpsmc", servo_params=gains("vbpsmc", "task"), n_substeps=20,
                        record_substeps=True, speed_limit=0.3, **point)  # fmt: skip
        shield.reset(seed=1)
        shield.sensor_noise = 1e-4
        runs.append([shield.step(c) for c in commands("task", shield)])
    assert_same(*runs)
    assert runs[0][0]["substeps"]["ee_pos"].shape == (20, 3)
    twice = ROBOT.replace("  </actuator>", '    <motor joint="yaw"/>\n  </actuator>')
    model = mujoco.MjModel.from_xml_string(twice)
    with pytest.raises(ValueError, match="'yaw' is driven by 2 actuators"):
        Shield(model, mujoco.MjData(model), joints=JOINTS, actuators=None, site="tip")
    with pytest.raises(ValueError, match="site= or a body="):
        Shield(model, mujoco.MjData(model), joints=JOINTS, actuators=JOINTS, site="tip",
               body="slider")  # fmt: skip
    with pytest.raises(ValueError, match="no body"):
        Shield(model, mujoco.MjData(model), joints=JOINTS, actuators=JOINTS, body="nope")
