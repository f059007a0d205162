"""Tests of models/planar_arm.xml and of the physics the env builds on it.

The model is checked against what the env and the paper's experiment (Kikuuwe, Section III:
a 2-DOF planar arm servoed at T = 1 ms with K = 80000, B = 600, L = 100000, F = 80, H = 0.2)
need: the names the env looks up, a horizontal plane (no gravity load), joint limits away
from the singular configurations, a reachable task workspace, and enough reflected inertia
for the paper's gains to be stable in joint space as well as in task space.
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import math
import re
from pathlib import Path

import gymnasium as gym
import mujoco
import numpy as np
import pytest

import vbpsmc_gym  # noqa: F401  (registers VBPSMCArm-v0)
from vbpsmc_gym.assets import model_path

L1 = L2 = 0.3  # link lengths [m]
CENTRE = np.array([0.0, 0.375])  # workspace centre c [m]
JOINTS = ("shoulder", "elbow")
SERVOS = ("pid", "psmc", "vbpsmc")
SPACES = ("task", "joint")
PAPER_B, PAPER_T = 600.0, 0.001


# ---------------------------------------------------------------------------------- helpers
def ik(p: np.ndarray) -> np.ndarray:
    """Analytic inverse kinematics of the arm, elbow bent counter-clockwise (q2 > 0)."""
    x, y = float(p[0]), float(p[1])
    c2 = (x * x + y * y - L1 * L1 - L2 * L2) / (2 * L1 * L2)
    if abs(c2) > 1:
        raise ValueError(f"{p} is out of reach")
    q2 = math.acos(c2)
    q1 = math.atan2(y, x) - math.atan2(L2 * math.sin(q2), L1 + L2 * math.cos(q2))
    q1 = math.remainder(q1, 2 * math.pi)  # in [-pi, pi]: the shoulder range is [-0.7, 2.4]
    return np.array([q1, q2])


def fk(q: np.ndarray) -> np.ndarray:
    """Analytic forward kinematics: end-effector x-y [m]."""
    return np.array(
        [
            L1 * math.cos(q[0]) + L2 * math.cos(q[0] + q[1]),
            L1 * math.sin(q[0]) + L2 * math.sin(q[0] + q[1]),
        ]
    )


@pytest.fixture(scope="module")
def model() -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_path(str(model_path()))


def _id(m: mujoco.MjModel, kind: mujoco.mjtObj, name: str) -> int:
    i = mujoco.mj_name2id(m, kind, name)
    assert i >= 0, f"model has no {kind.name} named {name!r}"
    return i


def _site(m: mujoco.MjModel) -> int:
    return _id(m, mujoco.mjtObj.mjOBJ_SITE, "end_effector")


def _workspace_grid(nx: int = 5, ny: int = 4) -> list[np.ndarray]:
    """Grid over the task workspace rectangle, corners included."""
    env = gym.make("VBPSMCArm-v0")
    low, high = env.unwrapped.workspace
    env.close()
    return [
        np.array([x, y])
        for x in np.linspace(low[0], high[0], nx)
        for y in np.linspace(low[1], high[1], ny)
    ]


# ------------------------------------------------------------------------------- structure
def test_model_loads_with_expected_options(model: mujoco.MjModel) -> None:
    assert model.opt.timestep == pytest.approx(0.001, abs=0.0)
    text = Path(model_path()).read_text()
    assert '<compiler angle="radian" autolimits="true"/>' in text
    assert model.nq == 2 and model.nv == 2 and model.nu == 2


def test_joints_are_z_hinges(model: mujoco.MjModel) -> None:
    d = mujoco.MjData(model)
    mujoco.mj_forward(model, d)
    for name in JOINTS:
        j = _id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
        assert model.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE
        np.testing.assert_allclose(model.jnt_axis[j], [0, 0, 1], atol=1e-12)
        # and vertical in the world too (no tilted parent body)
        np.testing.assert_allclose(d.xaxis[j], [0, 0, 1], atol=1e-12)
        assert model.jnt_limited[j]
        lo, hi = model.jnt_range[j]
        assert lo < hi


def test_actuators_are_limited_torque_motors_named_after_joints(model: mujoco.MjModel) -> None:
    for name in JOINTS:
        a = _id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, name)
        j = _id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
        assert model.actuator_trntype[a] == mujoco.mjtTrn.mjTRN_JOINT
        assert model.actuator_trnid[a, 0] == j, f"actuator {name} drives another joint"
        # a motor: force = gear * ctrl, no dynamics, no bias
        assert model.actuator_dyntype[a] == mujoco.mjtDyn.mjDYN_NONE
        assert model.actuator_gaintype[a] == mujoco.mjtGain.mjGAIN_FIXED
        assert model.actuator_biastype[a] == mujoco.mjtBias.mjBIAS_NONE
        assert model.actuator_gainprm[a, 0] == 1.0
        assert model.actuator_gear[a, 0] == 1.0
        assert model.actuator_ctrllimited[a]
        lo, hi = model.actuator_ctrlrange[a]
        assert lo < 0 < hi


def test_site_and_mocap_bodies(model: mujoco.MjModel) -> None:
    _site(model)
    for name in ("goal", "obstacle"):
        b = _id(model, mujoco.mjtObj.mjOBJ_BODY, name)
        assert model.body_mocapid[b] >= 0, f"{name} must be a mocap body"
    assert model.nmocap == 2
    assert model.nq == 2  # the goal is not part of qpos


def test_home_keyframe_at_workspace_centre(model: mujoco.MjModel) -> None:
    d = mujoco.MjData(model)
    key = _id(model, mujoco.mjtObj.mjOBJ_KEY, "home")
    mujoco.mj_resetDataKeyframe(model, d, key)
    mujoco.mj_forward(model, d)
    np.testing.assert_allclose(d.site_xpos[_site(model), :2], CENTRE, atol=1e-4)
    assert np.all(d.qpos >= model.jnt_range[:, 0]) and np.all(d.qpos <= model.jnt_range[:, 1])
    # the goal marker of the keyframe sits at the centre as well
    goal = model.body_mocapid[_id(model, mujoco.mjtObj.mjOBJ_BODY, "goal")]
    np.testing.assert_allclose(d.mocap_pos[goal, :2], CENTRE, atol=1e-4)


def test_obstacle_is_parked_in_the_plane_out_of_reach_and_view(model: mujoco.MjModel) -> None:
    # In the arm's plane (which keeps MuJoCo's broadphase cheap, see models/README.md), far
    # beyond the arm's reach and outside the top camera's view, at home and where envs park it.
    d = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, d, _id(model, mujoco.mjtObj.mjOBJ_KEY, "home"))
    mujoco.mj_forward(model, d)
    body = _id(model, mujoco.mjtObj.mjOBJ_BODY, "obstacle")
    parked = d.mocap_pos[model.body_mocapid[body]]
    np.testing.assert_array_equal(parked, model.body_pos[body])  # keyframe = default
    base = d.xpos[_id(model, mujoco.mjtObj.mjOBJ_BODY, "base")]
    assert parked[2] == base[2]
    assert np.linalg.norm(parked[:2] - base[:2]) > 5.0  # reach 0.6 m
    cam = _id(model, mujoco.mjtObj.mjOBJ_CAMERA, "top")
    height = d.cam_xpos[cam, 2] - parked[2]
    half_view = height * math.tan(math.radians(model.cam_fovy[cam] / 2)) * 640 / 480
    assert np.linalg.norm(parked[:2] - d.cam_xpos[cam, :2]) > 2 * half_view
    assert d.ncon == 0
    # The visualisation's size is the arm's, not stretched to the parked obstacle.
    assert model.stat.extent < 2.0


def test_link_lengths_and_forward_kinematics(model: mujoco.MjModel) -> None:
    """The analytic 2-link kinematics (l1 = l2 = 0.3) used by the tests is the model's."""
    d = mujoco.MjData(model)
    rng = np.random.default_rng(0)
    sid = _site(model)
    for _ in range(20):
        d.qpos[:] = rng.uniform(model.jnt_range[:, 0], model.jnt_range[:, 1])
        mujoco.mj_forward(model, d)
        np.testing.assert_allclose(d.site_xpos[sid, :2], fk(d.qpos), atol=1e-12)
        np.testing.assert_allclose(ik(fk(d.qpos)), d.qpos, atol=1e-9)


# ------------------------------------------------------------------------------------ physics
def test_gravity_does_not_load_the_joints(model: mujoco.MjModel) -> None:
    assert np.linalg.norm(model.opt.gravity) > 0  # gravity is on; the plane is horizontal
    d = mujoco.MjData(model)
    rng = np.random.default_rng(1)
    for _ in range(50):
        d.qpos[:] = rng.uniform(model.jnt_range[:, 0], model.jnt_range[:, 1])
        d.qvel[:] = 0.0
        mujoco.mj_forward(model, d)
        np.testing.assert_allclose(d.qfrc_bias, 0.0, atol=1e-9)


def test_joint_limits_avoid_singularities(model: mujoco.MjModel) -> None:
    elbow = _id(model, mujoco.mjtObj.mjOBJ_JOINT, "elbow")
    shoulder = _id(model, mujoco.mjtObj.mjOBJ_JOINT, "shoulder")
    q2s = np.linspace(*model.jnt_range[elbow], 201)
    assert np.all(np.abs(np.sin(q2s)) >= math.sin(0.3) - 1e-12)
    d = mujoco.MjData(model)
    sid = _site(model)
    jacp = np.zeros((3, model.nv))
    smin = math.inf
    for q1 in np.linspace(*model.jnt_range[shoulder], 13):
        for q2 in q2s[::5]:
            d.qpos[:] = q1, q2
            mujoco.mj_forward(model, d)
            mujoco.mj_jacSite(model, d, jacp, None, sid)
            smin = min(smin, float(np.linalg.svd(jacp[:2], compute_uv=False).min()))
    # 2-link arm: det J = l1 l2 sin(q2) >= 0.09 sin(0.3); sigma_min ~ 0.04 m/rad
    assert smin > 0.03


def test_task_workspace_is_reachable_inside_joint_limits(model: mujoco.MjModel) -> None:
    task = gym.make("VBPSMCArm-v0", space="task").unwrapped
    joint = gym.make("VBPSMCArm-v0", space="joint").unwrapped
    low, high = task.workspace
    jlo, jhi = model.jnt_range[:, 0], model.jnt_range[:, 1]
    d = mujoco.MjData(model)
    sid = _site(model)
    for x in np.linspace(low[0], high[0], 26):
        for y in np.linspace(low[1], high[1], 14):
            p = np.array([x, y])
            q = ik(p)
            assert np.all(q > jlo) and np.all(q < jhi), f"{p} needs q = {q} outside the limits"
            # ... and even inside the joint-space command rectangle
            assert np.all(q >= joint.workspace[0]) and np.all(q <= joint.workspace[1])
            d.qpos[:] = q
            mujoco.mj_forward(model, d)
            np.testing.assert_allclose(d.site_xpos[sid, :2], p, atol=1e-12)
    # The goal region is the same rectangle.
    np.testing.assert_array_equal(task.goal_region[0], low)
    np.testing.assert_array_equal(task.goal_region[1], high)
    task.close()
    joint.close()


def test_effective_inertia_exceeds_paper_damping_bound(model: mujoco.MjModel) -> None:
    """Joint-space paper gains (B = 600 N m s/rad, T = 1 ms) need M_ii > B T / 2 = 0.3."""
    d = mujoco.MjData(model)
    M = np.zeros((model.nv, model.nv))
    for q2 in np.linspace(*model.jnt_range[1], 23):
        d.qpos[:] = 0.3, q2
        mujoco.mj_forward(model, d)
        mujoco.mj_fullM(model, d, M)
        assert np.diag(M).min() > PAPER_B * PAPER_T / 2


# ---------------------------------------------------------------------- stability of holding
def _hold_after_kick(env: gym.Env, point: np.ndarray, kick: float = 0.05) -> dict:
    """Hold the arm at ``point`` after a joint-velocity kick for 0.5 s; diagnostics."""
    base = env.unwrapped
    q = ik(point)
    env.reset(options={"qpos": q, "goal": point})
    sid = _site(base.model)
    p0 = base.data.qpos.copy() if base.space == "joint" else base.data.site_xpos[sid, :2].copy()
    low, high = base.workspace
    action = 2.0 * (p0 - low) / (high - low) - 1.0
    assert np.all(np.abs(action) <= 1.0 + 1e-9)
    action = np.clip(action, -1.0, 1.0)
    base.data.qvel[:] = kick
    mujoco.mj_forward(base.model, base.data)
    speeds, unstable = [], False
    n_steps = round(0.5 / base.dt)
    for _ in range(n_steps):
        _, _, terminated, _, info = env.step(action)
        unstable |= bool(info["sim_unstable"]) or terminated
        speeds.append(float(np.abs(base.data.qvel).max()))
        if terminated:
            break
    p = base.data.qpos if base.space == "joint" else base.data.site_xpos[sid, :2]
    speeds = np.array(speeds)
    fifth = max(1, len(speeds) // 5)
    return {
        "unstable": unstable,
        "final_speed": float(speeds[-1]),
        "peak": float(speeds.max()),
        # the envelope at the end is larger than right after the kick
        "growth": bool(speeds[-fifth:].max() > speeds[:fifth].max()),
        "error": float(np.abs(p - p0).max()),
    }


def _stable(r: dict) -> bool:
    return (
        not r["unstable"]
        and not r["growth"]
        and r["final_speed"] < 1e-3
        and r["peak"] < 1.0
        and r["error"] < 1e-3
    )


@pytest.mark.parametrize("space", SPACES)
@pytest.mark.parametrize("servo", SERVOS)
def test_hold_is_stable_across_workspace(servo: str, space: str) -> None:
    env = gym.make("VBPSMCArm-v0", servo=servo, space=space)
    bad = {}
    for point in _workspace_grid():
        r = _hold_after_kick(env, point)
        if not _stable(r):
            bad[tuple(np.round(point, 3))] = r
    env.close()
    assert not bad, f"{servo}/{space} unstable at {bad}"


def _low_armature_model(tmp_path: Path, armature: float = 0.01) -> Path:
    xml = Path(model_path()).read_text()
    xml2, n = re.subn(r'armature="[^"]*"', f'armature="{armature}"', xml)
    assert n == 2
    path = tmp_path / "low_armature.xml"
    path.write_text(xml2)
    m = mujoco.MjModel.from_xml_path(str(path))
    np.testing.assert_array_equal(m.dof_armature, armature)
    return path


@pytest.mark.parametrize("servo", SERVOS)
def test_hold_check_detects_instability_with_low_armature(servo: str, tmp_path: Path) -> None:
    """The check above can fail: without the reflected rotor inertia the joint-space paper
    gains (B T / 2 = 0.3 kg m² > link inertia) do not settle."""
    path = _low_armature_model(tmp_path)
    env = gym.make("VBPSMCArm-v0", servo=servo, space="joint", model_file=str(path))
    results = [_hold_after_kick(env, p) for p in _workspace_grid(3, 2)]
    env.close()
    assert not any(_stable(r) for r in results), results


# -------------------------------------------------------------------------------- Jacobian
@pytest.mark.parametrize("space", SPACES)
def test_kernel_jacobian_matches_mj_jac_site(space: str) -> None:
    env = gym.make("VBPSMCArm-v0", space=space)
    base = env.unwrapped
    m = base.model
    check = mujoco.MjData(m)
    sid = _site(m)
    jacp = np.zeros((3, m.nv))
    rng = np.random.default_rng(3)
    for _ in range(15):
        q = rng.uniform(m.jnt_range[:, 0] + 0.1, m.jnt_range[:, 1] - 0.1)
        env.reset(seed=int(rng.integers(1 << 30)), options={"qpos": q})
        base.data.qvel[:] = rng.uniform(-3, 3, 2)
        mujoco.mj_forward(m, base.data)
        obs, *_ = env.step(rng.uniform(-1, 1, 2))
        # independent evaluation on a fresh MjData at the same state
        check.qpos[:] = base.data.qpos
        check.qvel[:] = base.data.qvel
        mujoco.mj_forward(m, check)
        mujoco.mj_jacSite(m, check, jacp, None, sid)
        v = jacp[:2] @ check.qvel
        assert np.linalg.norm(v) > 1e-3  # a state that actually moves
        np.testing.assert_allclose(obs[2:4], v, rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(obs[0:2], check.site_xpos[sid, :2], atol=1e-12)
        np.testing.assert_allclose(obs[12:14], check.qvel, atol=1e-12)
    env.close()
