"""The baseline servos against literal transcriptions of their equations, and their bounds.

``pid_sat``, ``slew_pid`` and ``cascade`` (``vbpsmc_gym/servos/pid_sat.py``, ``cascade.py``)
are written here again from the equations of their docstrings, in the plain form (``v``,
``v_d``, ``e``), not in the compiled kernels' arithmetic (``∇a``), and stepped side by side
with the servos tick by tick on random sequences that saturate both bounds.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from vbpsmc_gym.servos import PID, SERVOS, Cascade, PIDSat, SlewPID, make_servo

T = 0.001
GAINS = {"K": 80000.0, "B": 600.0, "L": 100000.0, "T": T, "F": 80.0, "V": 0.25}
AXIS = {"K": (80000.0, 40000.0), "B": (600.0, 300.0), "L": (100000.0, 50000.0), "T": T,
        "F": (47.5, 24.0), "V": (0.28, 0.5), "norm": "axis"}  # fmt: skip


def sat(x: np.ndarray, bound: np.ndarray, norm: str) -> np.ndarray:
    """``X sat(x / X)`` of eq. (3): on the Euclidean norm, or per coordinate."""
    if norm == "axis":
        return np.clip(x, -bound, bound)
    size = np.linalg.norm(x)
    return x if size <= bound[0] else x * (bound[0] / size)


def within(x: np.ndarray, bound: np.ndarray, norm: str) -> bool:
    return bool(np.all(np.abs(x) <= bound)) if norm == "axis" else np.linalg.norm(x) <= bound[0]


class Literal:
    """The baselines as their docstrings state them, one tick at a time (numpy)."""

    def __init__(self, name: str, gains: dict, p0: np.ndarray) -> None:
        self.name, self.norm = name, gains.get("norm", "l2")
        n = p0.shape[0]
        self.K, self.B, self.L, self.F, self.V = (
            np.broadcast_to(np.asarray(gains[k], float), (n,)) for k in "KBLFV"
        )
        self.a = np.zeros(n)  # the integral: of e (pid_sat, slew_pid) or of u - v (cascade)
        self.p_prev, self.pd_prev, self.r = p0.copy(), p0.copy(), p0.copy()

    def step(self, pd: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The force and the reference (``r``; the command for ``pid_sat`` and ``cascade``)."""
        K, B, L, F, V, norm = self.K, self.B, self.L, self.F, self.V, self.norm
        v = (p - self.p_prev) / T
        if self.name == "cascade":
            vd = (pd - self.pd_prev) / T
            u = sat(vd + K / B * (pd - p), V, norm)
            ev = u - v
            f_star = B * ev + L * B / K * (self.a + T * ev)
            gain, ref = T * ev, pd
        else:
            if self.name == "slew_pid":  # r(k) = r(k-1) + V T sat((p_d - r(k-1)) / (V T))
                ref = self.r + V * T * sat((pd - self.r) / (V * T), np.ones_like(V), norm)
            else:
                ref = pd
            e = ref - p
            vd = (ref - self.r) / T if self.name == "slew_pid" else (pd - self.pd_prev) / T
            f_star = K * e + B * (vd - v) + L * (self.a + T * e)
            gain = T * e
        f = sat(f_star, F, norm)
        if norm == "axis":
            self.a = np.where(np.abs(f_star) <= F, self.a + gain, self.a)
        elif np.linalg.norm(f_star) <= F[0]:
            self.a = self.a + gain
        self.p_prev, self.pd_prev, self.r = p.copy(), pd.copy(), ref.copy()
        return f, ref


def sequence(seed: int, n: int, steps: int = 600) -> tuple[np.ndarray, np.ndarray]:
    """Commands that jump (saturating F and V) and positions that wander after them."""
    rng = np.random.default_rng(seed)
    commands = np.repeat(rng.uniform(-0.3, 0.3, (steps // 100, n)), 100, axis=0)
    commands += rng.normal(0, 1e-4, commands.shape)
    positions = np.zeros((steps, n))
    for k in range(1, steps):  # a sluggish plant, so that errors last
        positions[k] = positions[k - 1] + 0.004 * (commands[k - 1] - positions[k - 1])
    return commands, positions + rng.normal(0, 1e-5, positions.shape)


@pytest.mark.parametrize("gains", [GAINS, AXIS], ids=["l2", "axis"])
@pytest.mark.parametrize("name", ["pid_sat", "slew_pid", "cascade"])
def test_each_baseline_is_its_equations_tick_by_tick(name: str, gains: dict) -> None:
    params = {k: v for k, v in gains.items() if k in SERVOS[name].Config.param_names()}
    for seed in range(3):
        commands, positions = sequence(seed, 2)
        servo = make_servo(name, **params)
        servo.reset(positions[0])
        literal = Literal(name, gains, positions[0])
        saturated = integral_held = 0
        for pd, p in zip(commands, positions, strict=True):
            a_before = servo.integral.copy()
            f = servo.step(pd, p)
            f_ref, ref = literal.step(pd, p)
            scale = np.max(np.abs(gains["F"]))
            np.testing.assert_allclose(f, f_ref, rtol=1e-9, atol=1e-9 * scale)
            np.testing.assert_allclose(servo.proxy, ref, rtol=1e-9, atol=1e-12)
            bound = np.broadcast_to(np.asarray(gains["F"]), (2,))
            assert within(f, bound * (1 + 1e-12), gains.get("norm", "l2"))  # ||f|| <= F
            if not within(servo.f_star, bound, gains.get("norm", "l2")):
                saturated += 1
                integral_held += np.array_equal(servo.integral, a_before)
        assert saturated > 0  # the bound was reached
        if gains.get("norm", "l2") == "l2":
            assert integral_held == saturated  # conditional integration held it every time


@pytest.mark.parametrize(
    ("unbounded", "law"),
    [(lambda: PIDSat(F=np.inf), PID), (lambda: SlewPID(V=np.inf), PIDSat)],
    ids=["pid_sat-F=inf-is-pid", "slew_pid-V=inf-is-pid_sat"],
)
def test_a_baseline_without_its_bound_is_the_law_below_it_bit_for_bit(
    unbounded: Any, law: Any
) -> None:
    commands, positions = sequence(7, 2)
    free, plain = unbounded(), law()
    for servo in (free, plain):
        servo.reset(positions[0])
    for pd, p in zip(commands, positions, strict=True):
        assert np.array_equal(free.step(pd, p), plain.step(pd, p))
        assert np.array_equal(free.integral, plain.integral)
        assert np.array_equal(free.proxy, plain.proxy)


@pytest.mark.parametrize("gains", [GAINS, AXIS], ids=["l2", "axis"])
def test_the_velocity_bounds_hold(gains: dict) -> None:
    norm = gains.get("norm", "l2")
    V = np.broadcast_to(np.asarray(gains["V"]), (2,))
    commands, positions = sequence(3, 2)
    slew, cascade = SlewPID(**gains), Cascade(**gains)
    for servo in (slew, cascade):
        servo.reset(positions[0])
    r_prev, fast = positions[0], 0
    for pd, p in zip(commands, positions, strict=True):
        slew.step(pd, p)
        cascade.step(pd, p)
        r = slew.proxy
        assert within((r - r_prev) / T, V * (1 + 1e-9), norm)  # the reference's speed <= V
        assert within(cascade.u, V * (1 + 1e-12), norm)  # the velocity reference <= V
        fast += not within(cascade.u_star, V, norm)
        r_prev = r
    assert fast > 0


def test_reset_sets_the_previous_error_and_the_reference() -> None:
    p, pd = np.array([0.1, -0.2]), np.array([0.15, -0.2])
    servo = PIDSat()
    servo.reset(p, pd)  # e(k-1) = p_d - p: holding the same error gives no derivative term
    f = servo.step(pd, p)
    e = pd - p
    np.testing.assert_allclose(f, sat(80000 * e + 100000 * T * e, np.array([80.0]), "l2"))
    slew = SlewPID()
    slew.reset(p, pd)  # the reference starts at p, whatever the command was
    np.testing.assert_array_equal(slew.proxy, p)
    for servo in (PIDSat(), Cascade()):  # their proxy is the command they track
        servo.reset(p, pd)
        np.testing.assert_allclose(servo.proxy, pd, rtol=1e-15)


@pytest.mark.parametrize("name", ["pid_sat", "slew_pid", "cascade"])
def test_bad_gains_are_refused_naming_them(name: str) -> None:
    with pytest.raises(ValueError, match="F"):
        make_servo(name, F=-1.0)
    with pytest.raises(ValueError, match="unknown parameter"):
        make_servo(name, H=0.2)  # no recovery time constant
    if name != "pid_sat":
        with pytest.raises(ValueError, match="V"):
            make_servo(name, V=0.0)


ONE_JOINT = """
<mujoco model="one_joint">
  <option timestep="0.001" integrator="Euler"/>
  <worldbody>
    <body name="link">
      <joint name="hinge" type="hinge" axis="0 0 1" damping="0.05"/>
      <geom type="capsule" fromto="0 0 0 0.3 0 0" size="0.02" mass="1.2"/>
    </body>
  </worldbody>
  <actuator>{actuator}</actuator>
</mujoco>
"""


def test_pid_sat_is_mujocos_position_actuator_with_a_force_range() -> None:
    # MuJoCo's <position kp kv forcerange>: f = clip(kp (ctrl - q) - kv q', ±F) at the current
    # state. pid_sat with L ≈ 0, reset with p_d = the command (so that e(k-1) = p_d - p and no
    # derivative kick), gives K e - B v with v the backward difference of q, which under the
    # Euler integrator (q(k) = q(k-1) + T q'(k)) is q'(k) up to rounding. They agree to
    # rounding on a held command; they differ where the command moves (pid_sat's derivative
    # acts on v_d - v, MuJoCo's kv on -q' only), under other integrators (RK4, implicit
    # damping) and with an integral term (MuJoCo's <position> has none).
    import mujoco

    K, B, F, command = 40.0, 2.0, 3.0, 0.8
    position = mujoco.MjModel.from_xml_string(
        ONE_JOINT.format(
            actuator=f'<position joint="hinge" kp="{K}" kv="{B}" forcerange="-{F} {F}"/>'
        )
    )
    motor = mujoco.MjModel.from_xml_string(ONE_JOINT.format(actuator='<motor joint="hinge"/>'))
    d_pos, d_mot = mujoco.MjData(position), mujoco.MjData(motor)
    servo = PIDSat(K=K, B=B, L=1e-12, F=F, T=0.001)  # gains are positive: L's term ~1e-15
    servo.reset(np.zeros(1), np.full(1, command))
    saturated = 0
    for _ in range(1500):
        d_pos.ctrl[0] = command
        d_mot.ctrl[0] = servo.step(np.full(1, command), d_mot.qpos.copy())[0]
        saturated += abs(d_mot.ctrl[0]) >= F * (1 - 1e-12)
        mujoco.mj_step(position, d_pos)
        mujoco.mj_step(motor, d_mot)
        np.testing.assert_allclose(d_mot.qpos, d_pos.qpos, rtol=0, atol=1e-9)
        np.testing.assert_allclose(d_mot.actuator_force, d_pos.actuator_force, atol=1e-6)
    assert saturated > 50 and abs(d_pos.qpos[0] - command) < 1e-3  # bound reached; arrived
