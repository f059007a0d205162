"""``otg_pid``: Ruckig's reference tracked by the saturated PID, against its equations.

The literal transcription below drives Ruckig through its own online interface
(``Ruckig.update``, which plans where the target changes and samples the plan every tick), not
through the servo's code, and writes the tracking law in the plain form of the docstring.
"""

from __future__ import annotations

import copy
import pickle

import gymnasium as gym
import numpy as np
import pytest
import ruckig
from test_baselines import sat, sequence, within

import vbpsmc_gym  # noqa: F401
from vbpsmc_gym.layouts import REF
from vbpsmc_gym.servos import OTGPID, PAPER_GAINS, SERVOS, make_servo

T = 0.001
GAINS = {"K": 80000.0, "B": 600.0, "L": 100000.0, "T": T, "F": 80.0, "V": 0.25, "A": 1.25,
         "J": 62.5}  # fmt: skip
AXIS = {"K": (80000.0, 40000.0), "B": (600.0, 300.0), "L": (100000.0, 50000.0), "T": T,
        "F": (47.5, 24.0), "V": (0.28, 0.5), "A": (1.4, 2.5), "J": (70.0, 125.0),
        "norm": "axis"}  # fmt: skip


class Literal:
    """Ruckig's online trajectory (``update``) and the saturated PID on its position, velocity."""

    def __init__(self, gains: dict, p0: np.ndarray) -> None:
        n = p0.shape[0]
        self.norm = gains.get("norm", "l2")
        self.K, self.B, self.L, self.F, V, A, J = (
            np.broadcast_to(np.asarray(gains[k], float), (n,)) for k in "KBLFVAJ"
        )
        scale = 1.0 if self.norm == "axis" else 1.0 / np.sqrt(n)  # the box inside the ball
        self.otg = ruckig.Ruckig(n, T)
        self.inp, self.out = ruckig.InputParameter(n), ruckig.OutputParameter(n)
        self.inp.max_velocity, self.inp.max_acceleration, self.inp.max_jerk = (
            (x * scale).tolist() for x in (V, A, J)
        )
        self.inp.current_position = p0.tolist()
        self.a, self.p_prev = np.zeros(n), p0.copy()

    def step(self, pd: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The force, the reference ``r(k)`` and its velocity and acceleration."""
        self.inp.target_position = pd.tolist()
        assert self.otg.update(self.inp, self.out).value >= 0
        self.out.pass_to_input(self.inp)
        r, rdot, rddot = (
            np.array(x) for x in (self.out.new_position, self.out.new_velocity,
                                  self.out.new_acceleration)
        )  # fmt: skip
        e, v = r - p, (p - self.p_prev) / T
        f_star = self.K * e + self.B * (rdot - v) + self.L * (self.a + T * e)
        f = sat(f_star, self.F, self.norm)
        if self.norm == "axis":
            self.a = np.where(np.abs(f_star) <= self.F, self.a + T * e, self.a)
        elif np.linalg.norm(f_star) <= self.F[0]:
            self.a = self.a + T * e
        self.p_prev = p.copy()
        return f, r, np.array([rdot, rddot])


@pytest.mark.parametrize("gains", [GAINS, AXIS], ids=["l2", "axis"])
def test_otg_pid_is_its_equations_tick_by_tick_and_its_bounds_hold(gains: dict) -> None:
    norm = gains.get("norm", "l2")
    F, V, A = (np.broadcast_to(np.asarray(gains[k]), (2,)) for k in "FVA")
    per_axis = V if norm == "axis" else V / np.sqrt(2)  # Ruckig's limits (l2: inside the ball)
    for seed in range(3):
        commands, positions = sequence(seed, 2, steps=1500)
        commands[: 2 * 500] = np.repeat(commands[::500][:2], 500, axis=0)  # two long holds
        servo = make_servo("otg_pid", **gains)
        servo.reset(positions[0])
        literal = Literal(gains, positions[0])
        saturated = at_speed = 0
        for pd, p in zip(commands, positions, strict=True):
            f = servo.step(pd, p)
            f_ref, r, rates = literal.step(pd, p)
            np.testing.assert_allclose(f, f_ref, rtol=1e-9, atol=1e-9 * np.max(F))
            np.testing.assert_allclose(servo.proxy, r, rtol=1e-9, atol=1e-12)
            np.testing.assert_allclose(servo.reference[0, 1:], rates, rtol=1e-9, atol=1e-12)
            np.testing.assert_array_equal(servo.u, servo.reference[0, REF.v])
            assert within(f, F * (1 + 1e-12), norm)  # ||f|| <= F
            assert within(servo.reference[0, REF.v], V * (1 + 1e-9), norm)  # ||ṙ|| <= V
            assert within(servo.reference[0, REF.acc], A * (1 + 1e-9), norm)  # ||r̈|| <= A
            saturated += not within(servo.f_star, F, norm)
            at_speed += np.any(np.abs(servo.reference[0, REF.v]) >= per_axis * (1 - 1e-9))
        assert saturated > 0  # the force bound was reached
        assert at_speed > 0  # so was the speed bound, on some axis


def test_a_planned_step_is_its_ticks_one_by_one() -> None:
    """``plan`` (a loop's step on a held command) gives what ``step`` gives tick by tick."""
    planned, ticked = OTGPID(**GAINS), OTGPID(**GAINS)
    for servo in (planned, ticked):
        servo.reset(np.array([0.1, -0.1]))
    rng = np.random.default_rng(2)
    command = np.zeros(2)
    for _ in range(40):
        command = rng.uniform(-0.3, 0.3, 2) if rng.random() < 0.7 else command  # some held
        out = np.empty((20, len(REF), 2))
        planned.plan(command, out)
        for i in range(20):
            ticked.step(command, np.zeros(2))
            assert np.array_equal(out[i], ticked.reference[0])
    assert np.array_equal(planned.reference, ticked.reference)
    with pytest.raises(ValueError, match="one row"):
        batch = OTGPID()
        batch.reset(np.zeros((3, 2)))
        batch.plan(np.zeros(2), out)
    with pytest.raises(TypeError, match="no reference generator"):
        make_servo("pid_sat").plan(np.zeros(2), out)


@pytest.mark.parametrize("how", ["pickle", "deepcopy"])
def test_a_copied_servo_goes_on_bit_for_bit_in_the_middle_of_a_plan(how: str) -> None:
    commands, positions = sequence(4, 2)
    servo = OTGPID(**GAINS)
    servo.reset(positions[0])
    for k in range(150):  # a plan made at tick 100, 50 ticks old
        servo.step(commands[k], positions[k])
    copied = pickle.loads(pickle.dumps(servo)) if how == "pickle" else copy.deepcopy(servo)
    for pd, p in zip(commands[150:], positions[150:], strict=True):
        assert np.array_equal(servo.step(pd, p), copied.step(pd, p))
        assert np.array_equal(servo.reference, copied.reference)


def test_a_batch_of_servos_is_each_servo_on_its_own() -> None:
    commands = np.stack([sequence(s, 2)[0] for s in range(3)], axis=1)  # (steps, 3, 2)
    batch = OTGPID(**AXIS)
    batch.reset(np.zeros((3, 2)))
    single = [OTGPID(**AXIS) for _ in range(3)]
    for s in single:
        s.reset(np.zeros(2))
    for pd in commands[:300]:
        f = batch.step(pd, np.zeros((3, 2)))
        for i, s in enumerate(single):
            assert np.array_equal(f[i], s.step(pd[i], np.zeros(2)))


# A state on the acceleration limit from which ruckig 0.19.4's time synchronization finds no
# profile (the l2 limits of GAINS for two coordinates: V/√2, A/√2, J/√2).
EDGE = {"r": [-0.05080871611391328, 0.03816834634256655],
        "v": [0.16719443587115812, -0.01815214954271636],
        "acc": [-0.34387476560350283, -0.8838834764831843],
        "target": [0.3431321907145256, -0.3663658077200645]}  # fmt: skip


def test_where_time_synchronization_fails_the_plan_is_made_without_it() -> None:
    inp = ruckig.InputParameter(2)
    s = 1.0 / np.sqrt(2.0)
    inp.max_velocity, inp.max_acceleration, inp.max_jerk = ([GAINS[k] * s] * 2 for k in "VAJ")
    inp.current_position, inp.current_velocity = EDGE["r"], EDGE["v"]
    inp.current_acceleration, inp.target_position = EDGE["acc"], EDGE["target"]
    try:
        ruckig.Ruckig(2, T).calculate(inp, ruckig.Trajectory(2))
    except ruckig.RuckigError:
        pass
    else:  # pragma: no cover - another Ruckig
        pytest.skip("this Ruckig synchronizes this input: the fallback is not needed for it")
    servo = OTGPID(**GAINS)
    servo.reset(np.zeros(2))
    servo.reference[0] = [EDGE["r"], EDGE["v"], EDGE["acc"]]
    target = np.array(EDGE["target"])
    for _ in range(4000):
        servo.step(target, np.zeros(2))
        assert within(servo.reference[0, REF.v], np.array([0.25 * (1 + 1e-9)]), "l2")
        assert within(servo.reference[0, REF.acc], np.array([1.25 * (1 + 1e-9)]), "l2")
    assert not servo._plan_synchronized[0]  # made without it
    np.testing.assert_allclose(servo.proxy, target, atol=1e-12)  # and it arrived


def test_bad_gains_are_refused_naming_them() -> None:
    for key in ("A", "J", "V"):
        with pytest.raises(ValueError, match=f"{key} must be positive and finite"):
            make_servo("otg_pid", **{key: np.inf})
        with pytest.raises(ValueError, match=key):
            make_servo("otg_pid", **{key: 0.0})
    for name in set(SERVOS) - {"otg_pid"}:  # A and J only for otg_pid
        with pytest.raises(ValueError, match=r"unknown parameter.*valid"):
            make_servo(name, A=1.0)
    with pytest.raises(ValueError, match="unknown servo_params"):
        gym.make("VBPSMCArm-v0", servo="vbpsmc", servo_params={"J": 1.0})


def test_the_default_limits_follow_v_and_h() -> None:
    """A = V/H, J = 10 A/H (H the paper's 0.2 s) for whatever V, unless given."""
    H = PAPER_GAINS["H"]

    def follows(cfg: object) -> None:
        np.testing.assert_allclose(np.divide(cfg.A, cfg.V), 1 / H, rtol=1e-15)
        np.testing.assert_allclose(np.divide(cfg.J, cfg.A), 10 / H, rtol=1e-15)

    assert OTGPID().config.A == PAPER_GAINS["V"] / H  # the paper's V: 2 m/s², 100 m/s³
    for servo in (OTGPID(V=0.25), OTGPID(V=0.25).replace(V=0.5), OTGPID(V=(0.2, 0.4), norm="axis")):
        follows(servo.config)
    given = OTGPID(V=0.25, A=3.0).replace(V=0.5).config
    assert given.A == 3.0 and given.J == 10 * 2.5 / H  # a given A stays; J still follows V
    for space in ("task", "joint"):
        follows(gym.make("VBPSMCArm-v0", servo="otg_pid", space=space).unwrapped.servo.config)
        env = gym.make("VBPSMCArm-v0", servo="otg_pid", space=space, servo_params={"V": 0.5})
        follows(env.unwrapped.servo.config)


@pytest.mark.parametrize("space", ["task", "joint"])
def test_the_arms_reference_is_the_generator_on_the_arms_commands(space: str) -> None:
    """The env plans each step's ticks before running them: its per-tick proxy is the
    reference a standalone servo gives for the same commands (the generator never sees the
    arm), and in task space its forces are the law's on the recorded positions."""
    env = gym.make("VBPSMCArm-v0", servo="otg_pid", space=space, record_substeps=True)
    env.reset(seed=1)
    servo = copy.deepcopy(env.unwrapped.servo)  # reset at the arm's start, no plan yet
    rng = np.random.default_rng(0)
    for t in range(60):
        action = rng.uniform(-1, 1, 2) if t % 7 else np.array([np.nan, 0.0])  # some held
        sub = env.step(action)[4]["substeps"]
        for i in range(sub["proxy"].shape[0]):
            p = sub["ee_pos"][i] if space == "task" else np.zeros(2)
            f = servo.step(sub["command"][i], p)
            assert np.array_equal(servo.proxy, sub["proxy"][i]), (t, i)
            if space == "task":
                assert np.array_equal(f, sub["force"][i]), (t, i)


def test_a_failed_plan_leaves_no_plan_and_a_step_stopped_half_way_begins_anew() -> None:
    """Where Ruckig finds no trajectory the servo keeps no plan (a copy behaves the same), and
    a step whose plan raised leaves nothing begun: after the reset the action is applied."""
    servo = OTGPID(**GAINS)
    servo.reset(np.zeros(2))
    servo.step(np.array([0.1, 0.0]), np.zeros(2))
    with pytest.raises(ValueError, match="Ruckig found no reference"):
        servo.step(np.array([1e12, 0.0]), np.zeros(2))  # no trajectory of this length
    assert np.all(np.isnan(servo._plan_target))
    twin = copy.deepcopy(servo)
    for s in (servo, twin):
        s.reset(np.zeros(2))
    assert np.array_equal(servo.step(np.ones(2) * 0.1, np.zeros(2)),
                          twin.step(np.ones(2) * 0.1, np.zeros(2)))  # fmt: skip
    env = gym.make("VBPSMCArm-v0", servo="otg_pid").unwrapped
    env.reset(seed=0)
    env.servo.plan = lambda p_d, out: (_ for _ in ()).throw(KeyboardInterrupt)  # interrupted
    with pytest.raises(KeyboardInterrupt):
        env.step(np.array([0.5, 0.5]))
    del env.servo.plan
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.array([0.5, 0.5]))
    env.set_servo("vbpsmc")
    env.reset(seed=0)
    held = env.shield.command.copy()
    info = env.step(np.array([0.5, 0.5]))[4]
    assert not np.allclose(info["command"], held)  # the action was applied: the step began
    with pytest.raises(TypeError, match="no reference generator"):
        env.shield.plan()  # and nothing is begun for a law without one
    after = env.step(np.array([-0.5, 0.5]))[4]
    assert after["command"][0] < info["command"][0]  # applied too
