"""A servo law of one's own, written and registered here as ``docs/extending.md`` says.

The law is a saturated PD controller, ``f = sat_F(K (p_d - p) - B v)``, with ``v`` the
backward difference of ``p``: compiled by :func:`~vbpsmc_gym.servos.compiled_law`, held as a
``Servo`` subclass's ``kernel`` and registered with :func:`~vbpsmc_gym.servos.register_servo`.
It must give its numpy reference in ``Servo.step``, the forces the env records (replayed
outside the env, ``test_substep_replay``), and in the native vector env the single envs'
numbers.
"""

from __future__ import annotations

import os
from collections.abc import Iterator

os.environ.setdefault("MUJOCO_GL", "egl")

import gymnasium as gym
import numpy as np
import pytest
from helpers import assert_same
from numba import njit

import vbpsmc_gym  # noqa: F401  (registers the env)
from vbpsmc_gym.layouts import OUT, PARAM, STATE
from vbpsmc_gym.servos import (
    PSMC,
    SERVOS,
    PSMCConfig,
    Servo,
    check_law,
    compiled_law,
    register_servo,
)

NAME = "sat_pd_for_tests"


@njit(cache=False)
def sat_pd_tick(axis, prm, st, pd, p, out):  # pragma: no cover - compiled
    """``f* = K (p_d - p) - B v``; ``f`` is ``f*`` within ``F`` (per axis, or its l2 norm)."""
    n = p.shape[0]
    sq = 0.0
    for j in range(n):
        v = (p[j] - st[STATE.p_prev, j]) / prm[PARAM.T, j]
        out[OUT.f_star, j] = prm[PARAM.K, j] * (pd[j] - p[j]) - prm[PARAM.B, j] * v
        sq += out[OUT.f_star, j] * out[OUT.f_star, j]
    scale = 1.0
    if not axis and np.sqrt(sq) > prm[PARAM.F, 0]:
        scale = prm[PARAM.F, 0] / np.sqrt(sq)
    for j in range(n):
        f = out[OUT.f_star, j]
        bound = prm[PARAM.F, j]
        out[OUT.f, j] = min(max(f, -bound), bound) if axis else f * scale
        out[OUT.u_star, j] = np.nan  # no proxy velocity
        out[OUT.u, j] = np.nan
        st[STATE.p_prev, j] = p[j]
        st[STATE.pd_prev, j] = pd[j]


class SatPD(Servo):
    """A saturated PD law (K, B and F of PSMC's gains; L and H unused)."""

    Config = PSMCConfig
    kernel = compiled_law(sat_pd_tick)
    proxy_velocity = False


def reference(servo: Servo, commands: np.ndarray, positions: np.ndarray) -> np.ndarray:
    """The law in numpy, from the servo's gains, for ``(k, n)`` commands and positions."""
    c = servo.config
    n = positions.shape[1]
    K, B, F = (np.broadcast_to(getattr(c, name), (n,)) for name in ("K", "B", "F"))
    prev, forces = positions[0], []
    for pd, p in zip(commands, positions, strict=True):
        f = K * (pd - p) - B * (p - prev) / c.T
        if c.norm == "axis":
            f = np.clip(f, -F, F)
        elif np.linalg.norm(f) > F[0]:
            f = f * (F[0] / np.linalg.norm(f))
        forces.append(f)
        prev = p
    return np.array(forces)


@pytest.fixture
def registered() -> Iterator[None]:
    """The law registered for one test; the registry is as before afterwards."""
    before = dict(SERVOS)
    register_servo(NAME, SatPD)
    yield
    SERVOS.clear()
    SERVOS.update(before)
    SatPD.name = ""


@pytest.mark.parametrize("norm", ["axis", "l2"])
def test_the_law_steps_as_its_numpy_reference(norm: str) -> None:
    rng = np.random.default_rng(0)
    servo = SatPD(K=(900.0, 400.0), B=(30.0, 20.0), F=(8.0, 5.0), T=0.001, norm="axis")
    if norm == "l2":
        servo = SatPD(K=900.0, B=30.0, F=6.0, T=0.001)
    positions = np.cumsum(rng.normal(0, 1e-3, (400, 2)), axis=0)
    commands = positions + rng.normal(0, 0.02, (400, 2))
    servo.reset(positions[0])
    forces = np.array([servo.step(pd, p) for pd, p in zip(commands, positions, strict=True)])
    np.testing.assert_allclose(forces, reference(servo, commands, positions), rtol=1e-12)
    saturated = np.abs(forces).max(axis=0) if norm == "axis" else np.linalg.norm(forces, axis=1)
    assert np.any(saturated >= 5.0 - 1e-12)  # the bound was reached: the saturation ran
    assert np.all(np.isnan(servo.u_star))  # the law has no proxy velocity
    check_law(servo)


@pytest.mark.parametrize("space", ["task", "joint"])
def test_a_registered_law_runs_in_the_env_as_it_runs_alone(registered: None, space: str) -> None:
    from test_substep_replay import test_standalone_servo_replays_the_recorded_forces as replay

    env = gym.make("VBPSMCArm-v0", servo=NAME, space=space)
    assert type(env.unwrapped.servo) is SatPD and env.unwrapped.servo.law == SatPD.law
    replay(NAME, space)  # every tick, under the hard preset's events and noise


def test_a_registered_law_runs_in_the_vector_env_as_in_single_envs(registered: None) -> None:
    native = gym.make_vec("VBPSMCArm-v0", num_envs=2, vectorization_mode="vector_entry_point",
                          servo=NAME, space="joint")  # fmt: skip
    sync = gym.vector.SyncVectorEnv([lambda: gym.make("VBPSMCArm-v0", servo=NAME,
                                                      space="joint")] * 2)  # fmt: skip
    assert_same(native.reset(seed=5), sync.reset(seed=5))
    rng = np.random.default_rng(6)
    for _ in range(60):
        actions = rng.uniform(-1, 1, (2, 2)).astype(np.float32)
        out = native.step(actions)
        assert_same(out, sync.step(actions))
    assert np.any(out[4]["force_ratio_max"] > 0.0)


def test_register_servo_refuses_what_the_loops_cannot_run(registered: None) -> None:
    with pytest.raises(ValueError, match="taken"):
        register_servo("psmc", SatPD)
    with pytest.raises(ValueError, match="registered already"):
        register_servo("another_name", SatPD)
    with pytest.raises(ValueError, match="identifier"):
        register_servo("not a name", SatPD)
    with pytest.raises(TypeError, match="Servo subclass"):
        register_servo("a_function", sat_pd_tick)

    class NoKernel(Servo):
        Config = PSMCConfig

    with pytest.raises(TypeError, match="no compiled kernel"):
        register_servo("no_kernel", NoKernel)
    with pytest.raises(TypeError, match="compiled_law"):

        class PlainFunction(Servo):  # a kernel not made by compiled_law: its signature unknown
            Config = PSMCConfig
            kernel = sat_pd_tick

    class LoudPSMC(PSMC):  # a built-in law under another name and gains: registered as is
        pass

    register_servo("loud_psmc_for_tests", LoudPSMC)
    env = gym.make("VBPSMCArm-v0", servo="loud_psmc_for_tests", servo_params={"F": 40.0})
    env.reset(seed=0)
    assert env.unwrapped.servo.config.F == 40.0 and env.unwrapped.force_bound[0] == 40.0


@njit(cache=False)
def refusing_tick(axis, prm, st, pd, p, out):  # pragma: no cover - compiled
    """The saturated PD, raising for a command beyond 1 (a law's own check of its input)."""
    if pd[0] > 1.0:
        raise ValueError("command beyond 1")
    sat_pd_tick(axis, prm, st, pd, p, out)


class RefusingPD(SatPD):
    kernel = compiled_law(refusing_tick)


def test_a_law_that_raises_stops_the_step_instead_of_going_on(registered: None) -> None:
    servo = RefusingPD(K=900.0, B=30.0, F=6.0, T=0.001)
    servo.reset(np.zeros(2))
    servo.step(np.array([0.5, 0.0]), np.zeros(2))
    with pytest.raises(ValueError, match="kernel raised"):
        servo.step(np.array([1.5, 0.0]), np.zeros(2))  # numba prints the law's own message
    register_servo("refusing_pd_for_tests", RefusingPD)
    env = gym.make("VBPSMCArm-v0", servo="refusing_pd_for_tests", space="joint").unwrapped
    env.reset(seed=0)
    env.step(np.zeros(2, np.float32))  # joint angles well below 1 rad: it runs
    with pytest.raises(ValueError, match="kernel raised"):
        env.step(np.ones(2, np.float32))  # the shoulder's full-scale command: 2.35 rad
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(2, np.float32))  # the step stopped half-way


def test_a_kernel_set_on_an_instance_is_not_called(registered: None) -> None:
    servo = SatPD(K=900.0, B=30.0, F=6.0, T=0.001)
    servo.kernel = sat_pd_tick  # a plain function: its address would be a C signature unknown
    assert servo.kernel_address == 0
    with pytest.raises(ValueError, match="no compiled kernel"):
        check_law(servo)
    with pytest.raises(ValueError, match="unknown servo law"):
        servo.step(np.zeros(2), np.zeros(2))
