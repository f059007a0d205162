"""The env's 1 kHz loop replayed outside it: the standalone servos give the recorded forces.

``test_fast_path`` compares the compiled loop with the Python loop, but both run the same
per-tick kernel (``vbpsmc_gym/envs/_kernels.py``), so a bug there (say, reading tick 0's
encoder noise at every tick) is invisible to it. Here nothing of that kernel is used, only the
servo law (``Servo.step``): the physics is replayed in a copy of the env's ``MjData`` from the
recorded torques (``mj_step2`` then ``mj_step1``, the env's order), the measured position
``p(k)`` is computed from that replay (joint angles, or the site's x-y plus ``J δq`` with
MuJoCo's own ``mj_jacSite``), the encoder noise ``δq`` is drawn from a copy of the env's
``np_random`` as documented (``normal(0, std, (n_substeps, 2))`` per step), and a standalone
servo (``make_servo``, the env's default gains) gets ``step(command, p)`` at every tick. Its
forces must be the recorded ones.
"""

from __future__ import annotations

import copy
import os

os.environ.setdefault("MUJOCO_GL", "egl")

from typing import Any

import gymnasium as gym
import mujoco
import numpy as np
import pytest
from helpers import aggressive

import vbpsmc_gym  # noqa: F401  (registers the env)
from vbpsmc_gym.faults import PRESETS, SensorNoise, apply_faults
from vbpsmc_gym.servos import SERVOS, Servo, make_servo
from vbpsmc_gym.servos.vbpsmc_strict import inverse_inertia_of

ENV_ID = "VBPSMCArm-v0"
JOINTS = ("shoulder", "elbow")
SITE = "end_effector"
#: The noisy preset replayed: every event at once (a wall, a command spike, a power cut, a
#: command delay) and the largest encoder noise.
PRESET = "hard"
#: Task space only (joint space is compared bit for bit). ``mj_jacSite`` computes the Jacobian
#: through ``cdof`` and the subtree's centre of mass, the env as ``axis × (site - anchor)``: the
#: two differ in the last bits, so ``p + J δq`` can differ by an ulp of ``p`` (1.1e-16 m below
#: 0.7 m). One ulp of ``p`` moves the force by ``(L T² + K T + B) / T`` = 6.8e5 N/m times it,
#: ~7.5e-11 N, and later ticks inherit it through ``v(k)`` and the integral: measured up to
#: 1.5e-10 N (PID). 1e-9 N is ~13 ulps' worth, and 1e-11 of the forces' size; a wrong noise row
#: (std 1e-4 rad) changes the force by newtons.
FORCE_ATOL = 1e-9  # [N]
PROXY_ATOL = 1e-14  # [m]: p's ulps; ∇a/T inherits only T/(L T² + K T + B) of the force error
TORQUE_ATOL = 1e-9  # [N m]: Jᵀ f with f and J as above, lever arms below 0.6 m


class Replay:
    """A copy of the env's ``MjData`` stepped with the env's recorded torques, tick by tick."""

    def __init__(self, base: Any) -> None:
        m = self.model = base.model
        self.data = copy.deepcopy(base.data)  # the state the env's first tick will see
        joints = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, name) for name in JOINTS]
        self.qadr = m.jnt_qposadr[joints]
        self.dofs = m.jnt_dofadr[joints]
        self.actuators = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, n) for n in JOINTS]
        self.site = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, SITE)
        self.joint_space = base.space == "joint"
        self._jacp = np.zeros((3, m.nv))

    def jacobian(self) -> np.ndarray:
        """The site's x-y Jacobian over the two joints, from MuJoCo (``mj_jacSite``)."""
        mujoco.mj_jacSite(self.model, self.data, self._jacp, None, self.site)
        return self._jacp[:2][:, self.dofs]

    def inverse_inertia(self) -> np.ndarray:
        """``J M⁻¹ Jᵀ`` of the site's x-y at the replay's state (``vbpsmc_strict``)."""
        mujoco.mj_jacSite(self.model, self.data, self._jacp, None, self.site)
        return inverse_inertia_of(self.model, self.data, self._jacp[:2])

    def true_position(self) -> np.ndarray:
        """``p`` without noise: the joint angles, or the end effector's x-y [m]."""
        d = self.data
        return (d.qpos[self.qadr] if self.joint_space else d.site_xpos[self.site, :2]).copy()

    def measured(self, dq: np.ndarray) -> np.ndarray:
        """``p(k)`` with encoder noise ``dq`` [rad]: ``q + δq``, or ``x + J δq`` (first order)."""
        p = self.true_position()
        return p + dq if self.joint_space else p + self.jacobian() @ dq

    def torque(self, force: np.ndarray, power: float) -> np.ndarray:
        """What the motors deliver for the servo force: ``power · clip(f or Jᵀ f)``."""
        tau = force if self.joint_space else self.jacobian().T @ force
        low, high = self.model.actuator_ctrlrange[self.actuators].T
        return power * np.clip(tau, low, high)

    def tick(self, torque: np.ndarray) -> None:
        """The env's tick after the servo: ``mj_step2`` with ``torque``, then ``mj_step1``."""
        self.data.ctrl[self.actuators] = torque
        mujoco.mj_step2(self.model, self.data)
        mujoco.mj_step1(self.model, self.data)


def noise_std(preset: str) -> float:
    """The preset's encoder noise [rad], from its definition (not from the env)."""
    return float(dict(PRESETS[preset])["sensor_noise"]["std"])


def standalone(base: Any, name: str, p0: np.ndarray) -> Servo:
    """A servo of the env's law and default gains, outside the env, holding still at ``p0``."""
    servo = make_servo(name, **base.default_servo_params(name))
    assert servo.config == base.servo.config  # the law the env runs, not another one
    servo.reset(p0)
    return servo


@pytest.mark.parametrize("space", ["task", "joint"])
@pytest.mark.parametrize("servo", list(SERVOS))  # every registered law
def test_standalone_servo_replays_the_recorded_forces(servo: str, space: str) -> None:
    if SERVOS[servo].needs_inertia and space == "joint":
        with pytest.raises(ValueError, match="space='task'"):
            gym.make(ENV_ID, servo=servo, space=space)
        return
    env = apply_faults(gym.make(ENV_ID, servo=servo, space=space, record_substeps=True), PRESET)
    env.reset(seed=4)
    base = env.unwrapped
    std = noise_std(PRESET)
    assert base.sensor_noise == std > 0
    replay = Replay(base)
    p0 = replay.true_position()  # reset measures without noise; the wrapper switches it on
    # The servo the issue's mutation would make: tick 0's noise at every tick. It must *not*
    # reproduce the record, or this test could not see that bug.
    replayed, frozen = standalone(base, servo, p0), standalone(base, servo, p0)
    worst = 0.0  # the frozen servo's largest force error [N]
    active: set[str] = set()  # the events that happened
    exact = space == "joint"  # p = q + δq: the same single addition as the env, bit for bit
    # Half an episode pressing towards the goal behind the wall, then random commands.
    steps = env.spec.max_episode_steps
    actions = np.random.default_rng(0).uniform(-1, 1, (steps, 2))
    actions[: steps // 2] = aggressive(env)
    ticks = 0
    for action in actions.astype(np.float32):
        rng = copy.deepcopy(base.np_random)  # the env draws this step's noise from it
        *_, terminated, truncated, info = env.step(action)
        rec = info["substeps"]
        noise = rng.normal(0.0, std, (base.n_substeps, len(JOINTS)))
        power = 0.0 if info["faults"]["power_loss"] else 1.0
        got: dict[str, list[np.ndarray]] = {"force": [], "proxy": [], "torque": []}
        for k in range(len(rec["force"])):
            if replayed.needs_inertia:  # the model's, at the replay's state (as the env's)
                replayed.inverse_inertia = frozen.inverse_inertia = replay.inverse_inertia()
            f = replayed.step(rec["command"][k], replay.measured(noise[k]))
            got["force"].append(f)
            got["proxy"].append(replayed.proxy)
            got["torque"].append(replay.torque(f, power))
            f_frozen = frozen.step(rec["command"][k], replay.measured(noise[0]))
            worst = max(worst, float(np.max(np.abs(f_frozen - rec["force"][k]))))
            replay.tick(rec["torque"][k])  # the torques the env applied
            ticks += 1
        for key, atol in (("force", FORCE_ATOL), ("proxy", PROXY_ATOL), ("torque", TORQUE_ATOL)):
            where = f"{key} at t = {rec['time'][0]:.3f} s"
            if exact:
                np.testing.assert_array_equal(got[key], rec[key], err_msg=where)
            else:
                np.testing.assert_allclose(got[key], rec[key], rtol=0, atol=atol, err_msg=where)
        # The replay is the env's trajectory (so its p(k) were the env's states).
        np.testing.assert_array_equal(replay.data.qpos, base.data.qpos)
        np.testing.assert_array_equal(replay.data.qvel, base.data.qvel)
        active |= {name for name, on in info["faults"].items() if on}
        if terminated or truncated:
            break
    assert active == {name for name, _ in PRESETS[PRESET]}  # every event happened
    assert ticks == steps * base.n_substeps  # a whole episode
    assert worst > 1e3 * FORCE_ATOL, worst  # the frozen noise is seen


def test_the_noise_the_servo_saw_is_new_at_every_tick_with_the_documented_std() -> None:
    """``δq`` recovered from the recorded forces alone, without the env's random generator.

    PID's force is affine in ``p(k)`` (eq. 34, per joint in joint space):
    ``∂f/∂p = -(L T + K + B/T)``. So the standalone PID, stepped at the true angles of the
    replay, gives ``f_true``, and the servo saw ``p = q + (f_true - f)/(L T + K + B/T)``.
    That noise must be N(0, std²) as :class:`~vbpsmc_gym.faults.SensorNoise` documents,
    independent from tick to tick and between the joints.
    """
    env = SensorNoise(gym.make(ENV_ID, servo="pid", space="joint", record_substeps=True))
    env.reset(seed=5)
    base = env.unwrapped
    replay = Replay(base)
    servo = standalone(base, "pid", replay.true_position())
    K, B, L = (np.asarray(getattr(servo.config, g)) for g in "KBL")
    T = servo.config.T
    slope = L * T + K + B / T
    recovered = []
    for action in np.random.default_rng(1).uniform(-1, 1, (100, 2)).astype(np.float32):
        *_, info = env.step(action)
        rec = info["substeps"]
        for k in range(len(rec["force"])):
            q = replay.true_position()
            f_true = copy.deepcopy(servo).step(rec["command"][k], q)
            dq = (f_true - rec["force"][k]) / slope
            # The recovered p reproduces the record (so dq is what the servo measured), but for
            # the rounding of the division (1e-16 rad, times the slope: 1e-10 N).
            f = servo.step(rec["command"][k], q + dq)
            np.testing.assert_allclose(f, rec["force"][k], rtol=0, atol=1e-9)
            recovered.append(dq)
            replay.tick(rec["torque"][k])
    dq = np.array(recovered)  # (ticks, joints)
    n = dq.shape[0]
    std = env.std
    assert n == 100 * base.n_substeps and std > 0
    assert np.all(dq[1:] != dq[:-1])  # a new draw at every tick, for every joint
    # Gaussian with the given std: 4000 draws, each statistic within 5 standard errors.
    z = dq / std
    assert abs(np.mean(z)) < 5 / np.sqrt(z.size)
    assert abs(np.std(z) - 1.0) < 5 / np.sqrt(2 * z.size)
    for within, share in ((1.0, 0.6826894921370859), (2.0, 0.9544997361036416)):
        frac = np.mean(np.abs(z) < within)  # P(|z| < 1), P(|z| < 2) of the normal law
        assert abs(frac - share) < 5 * np.sqrt(share * (1 - share) / z.size), (within, frac)
    for j in range(2):
        lag1 = np.corrcoef(z[1:, j], z[:-1, j])[0, 1]
        assert abs(lag1) < 5 / np.sqrt(n), lag1  # tick to tick: independent
    assert abs(np.corrcoef(z[:, 0], z[:, 1])[0, 1]) < 5 / np.sqrt(n)  # joints: independent
