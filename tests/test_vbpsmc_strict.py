"""``vbpsmc_strict``: VB-PSMC with the force projected onto {‖f‖ <= F, nᵀf <= β}."""

from __future__ import annotations

import json
import math
from pathlib import Path

import gymnasium as gym
import mujoco
import numpy as np
import pytest
from numba import njit

import vbpsmc_gym  # noqa: F401  (registers the envs)
from vbpsmc_gym import compare, paper, strict_study
from vbpsmc_gym.layouts import OUT, PARAM
from vbpsmc_gym.servos import SERVOS, VBPSMC, VBPSMCStrict, make_servo
from vbpsmc_gym.servos.vbpsmc_strict import inverse_inertia_of, project


@njit(cache=False)
def _project(fs, n_hat, beta, F):
    """:func:`project` on plain vectors (its rows held in a ``(2, m)`` array)."""
    m = fs.shape[0]
    rows = np.zeros((2, m))
    rows[0] = fs
    prm = np.full((len(PARAM), m), np.inf)
    prm[PARAM.F] = F
    n = np.zeros(3)
    n[:m] = n_hat
    piece = project(rows, 0, 1, prm, n[0], n[1], n[2], beta)
    return rows[1].copy(), piece


def _ball(x: np.ndarray, F: float) -> np.ndarray:
    norm = np.linalg.norm(x)
    return x if norm <= F else x * (F / norm)


def dual_projection(fs: np.ndarray, n: np.ndarray, beta: float, F: float) -> np.ndarray:
    """The projection by its dual: ``f(μ) = P_ball(fs - μ n)``, ``μ >= 0`` found by bisection
    on ``nᵀ f(μ) = β`` (decreasing in μ). Where no ``μ`` meets it (``β < -F``): ``-F n``."""
    if n @ _ball(fs, F) <= beta:
        return _ball(fs, F)
    if beta < -F:
        return -F * n
    lo, hi = 0.0, 1.0
    while n @ _ball(fs - hi * n, F) > beta:
        hi *= 2.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if n @ _ball(fs - mid * n, F) > beta else (lo, mid)
    return _ball(fs - hi * n, F)


@pytest.mark.parametrize("m", [2, 3])
def test_the_closed_form_projection_equals_the_dual_one(m: int) -> None:
    rng = np.random.default_rng(m)
    pieces = set()
    for trial in range(1500):
        fs = rng.normal(0.0, 100.0, m)
        n = rng.normal(size=m)
        n /= np.linalg.norm(n)
        F = float(rng.uniform(20.0, 120.0))
        beta = float(rng.uniform(-1.3, 1.3) * F)
        if trial % 47 == 0:  # f* along n: the circle's every point is as near
            fs = -3.0 * F * n if trial % 2 else 3.0 * F * n
        f, piece = _project(fs, n, beta, F)
        pieces.add(piece)
        expected = dual_projection(fs, n, beta, F)
        if trial % 47 == 0 and piece == 3:  # (any point of the circle: the distance is one)
            assert np.linalg.norm(f - fs) == pytest.approx(np.linalg.norm(expected - fs))
            assert np.linalg.norm(f) == pytest.approx(F) and n @ f == pytest.approx(beta)
            continue
        np.testing.assert_allclose(f, expected, rtol=0, atol=1e-9 * max(1.0, F))
        assert np.linalg.norm(f) <= F  # in floating point, as VB-PSMC's (28d)
        if piece != 4:
            assert n @ f <= beta + 1e-9 * F
    assert pieces == {0, 1, 2, 3, 4}  # every case of the closed form was taken


def _random_inverse_inertia(rng: np.random.Generator, n: int) -> np.ndarray:
    a = rng.normal(size=(n, n))
    return (a @ a.T + 0.2 * np.eye(n)) / 2.0  # symmetric positive definite [1/kg]


def test_it_is_vbpsmc_tick_by_tick_wherever_its_half_space_does_not_cut() -> None:
    """From the same state, every tick: where the half-space leaves (28d)'s ``f`` alone, the
    law's outputs and state are (28)'s bit for bit; where it cuts, ``f`` stays within F."""
    rng = np.random.default_rng(0)
    strict, paper_law = VBPSMCStrict(V=0.25), VBPSMC(V=0.25)
    p = np.zeros(2)
    strict.reset(p)
    cut = same = 0
    for k in range(3000):
        if k % 300 == 0:
            command = rng.uniform(-0.3, 0.3, 2)
        p = p + rng.normal(0.0, 2e-4, 2) + 2e-4 * (command - p)  # a robot of its own
        strict.inverse_inertia = _random_inverse_inertia(rng, 2)
        paper_law.reset(p)
        paper_law.state[...] = strict.state
        f28 = paper_law.step(command, p)
        f = strict.step(command, p)
        np.testing.assert_array_equal(strict.f_star, paper_law.f_star)
        np.testing.assert_array_equal(strict.u, paper_law.u)
        assert np.linalg.norm(f) <= 80.0
        if np.array_equal(f, f28):
            same += 1
            np.testing.assert_array_equal(strict.state, paper_law.state)
        else:
            cut += 1
            assert np.linalg.norm(f - strict.f_star) >= np.linalg.norm(f28 - strict.f_star)
    assert same > 500 and cut > 50, (same, cut)


def test_the_loop_computes_the_models_inverse_inertia() -> None:
    """Every tick begins with ``Λ⁻¹ = J M⁻¹ Jᵀ`` of the state it measures: one tick run at the
    state a step left (forward-computed by its last ``mj_step1``) leaves that state's."""
    from vbpsmc_gym.envs import _kernels as kern
    from vbpsmc_gym.layouts import CTX

    env = gym.make("VBPSMCArm-v0", servo="vbpsmc_strict")
    env.reset(seed=1)
    base = env.unwrapped
    shield, model, data = base.shield, base.model, base.data
    jac = np.zeros((3, model.nv))
    for _ in range(5):
        env.step(env.action_space.sample())
        mujoco.mj_jacSite(model, data, jac, None, shield.site_id)
        expected = inverse_inertia_of(model, data, jac[:2])
        assert shield._ctx[CTX.inertia] == 1
        shield._minv[...] = 0.0
        kern.tick_row(shield._ctx, 0)
        np.testing.assert_allclose(shield._minv, expected, rtol=1e-12)
        assert np.all(np.linalg.eigvalsh(expected) > 0)
    assert gym.make("VBPSMCArm-v0").unwrapped.shield._ctx[CTX.inertia] == 0  # (others: none)


def test_the_speed_bound_holds_on_the_arm_under_the_comparisons_policy() -> None:
    for fault in ("none", "command_spike", "power_loss"):
        env = compare.make_env("vbpsmc_strict", fault, "task", speed_limit=0.25)
        for ep in range(2):
            seed = compare.episode_seed(0, ep)
            row, rec = compare.run_episode(env, compare._Policy("aggressive", env, seed), seed)
            assert row["max_ee_speed"] <= 0.25 * 1.001, (fault, row["max_ee_speed"])
            assert row["time_over_speed_limit"] == 0.0 and row["success"] == 1.0
            assert np.linalg.norm(rec["force"], axis=1).max() <= 80.0 * (1 + 1e-12)
            assert not (row["overshoot_mm"] >= 1.0)  # < 1 mm, or not measured (NaN)


def test_the_papers_step_stays_within_v_and_arrives_as_vbpsmc_does() -> None:
    rows = strict_study.step_table(Vs=(0.4,))
    vb, strict = rows
    assert vb["servo"] == "vbpsmc" and vb["peak_over_V"] > 1.05  # the paper's law overshoots V
    assert strict["peak_over_V"] <= 1.001
    assert strict["arrival_ratio"] <= 1.1 and strict["overshoot_mm"] < 1.0
    assert strict["max_force"] <= 80.0 * (1 + 1e-12)


def test_bad_input_is_refused() -> None:
    with pytest.raises(ValueError, match="norm='l2'"):
        VBPSMCStrict(norm="axis")
    for name in ("tau_v", "mass", "model_scale"):
        with pytest.raises(ValueError, match=name):
            VBPSMCStrict(**{name: 0.0})
    with pytest.raises(ValueError, match="space='task'"):
        gym.make("VBPSMCArm-v0", servo="vbpsmc_strict", space="joint")
    with pytest.raises(ValueError, match="space='task'"):
        gym.make("VBPSMCReacher-v0", servo="vbpsmc_strict")  # joint space by default
    servo = VBPSMCStrict()
    with pytest.raises(ValueError, match="1 to 3 coordinates"):
        servo.step(np.zeros(4), np.zeros(4))
    servo = VBPSMCStrict()
    servo.reset(np.zeros(2))
    servo.inverse_inertia = np.eye(3)
    with pytest.raises(ValueError, match="inverse_inertia must be"):
        servo.step(np.ones(2), np.zeros(2))
    servo.inverse_inertia = np.full((2, 2), np.nan)
    with pytest.raises(ValueError, match="finite"):
        servo.step(np.ones(2), np.zeros(2))
    for bad in (np.array([[1.0, 0.5], [0.0, 1.0]]), np.diag([1.0, -1.0])):
        servo.inverse_inertia = bad
        with pytest.raises(ValueError, match="symmetric positive semi-definite"):
            servo.step(np.ones(2), np.zeros(2))
    with pytest.raises(ValueError, match="tau_v must be at least T"):
        VBPSMCStrict(tau_v=0.0005)
    # A servo set on a joint-space loop directly (past checked_servo) is refused as it binds.
    env = gym.make("VBPSMCArm-v0", space="joint")
    env.reset(seed=0)
    shield = env.unwrapped.shield
    shield.servo = VBPSMCStrict()
    shield.servo.reset(np.zeros(2))
    with pytest.raises(ValueError, match="space='task'"):
        shield.step(shield.command)


def test_it_runs_by_name_alone_and_behind_the_shield_in_task_space() -> None:
    servo = make_servo("vbpsmc_strict", V=0.25, mass=2.0)
    servo.reset(np.zeros(2))
    f = servo.step(np.array([0.4, 0.0]), np.zeros(2))
    assert np.linalg.norm(f) == pytest.approx(80.0)  # at rest: the ball, as (28d)
    assert SERVOS["vbpsmc_strict"] is VBPSMCStrict and servo.out[0, OUT.f, 0] > 0
    env = gym.make("VBPSMCReacher-v0", servo="vbpsmc_strict", space="task", record_substeps=True)
    env.reset(seed=0)
    limit = env.get_wrapper_attr("speed_limit")
    peak = 0.0
    for t in range(50):
        info = env.step(np.array([1.0, 1.0]) if (t // 25) % 2 else np.array([-1.0, -1.0]))[4]
        peak = max(peak, info["ee_speed_max"])
        assert not info["sim_unstable"]
    # Within 1% here (measured 1.0023): the barrier leaves out the forces other than f (on
    # Reacher's stiff, heavy joints the Coriolis and damping terms), which the arm's hold too.
    assert peak <= limit * 1.01


def test_the_study_writes_its_tables(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(strict_study, "CONDITIONS", strict_study.CONDITIONS[:2])
    monkeypatch.setattr(paper, "CIRCLE_DURATION", 2.0)
    monkeypatch.setattr(paper, "SLOW_PHASES", ((1.0, 2.0),))
    monkeypatch.setattr(paper, "FAST_PHASE", (1.0, 2.0))
    strict_study.main(["--out", str(tmp_path), "--seeds", "1", "--episodes", "1"])
    results = json.loads((tmp_path / "strict.json").read_text())
    assert [len(results[k]) for k in ("step", "circle", "robustness")] == [4, 2, 4]
    text = (tmp_path / "strict.md").read_text()
    starts = [line.split("|")[1].strip() for line in text.splitlines() if line.startswith("|")]
    assert starts.count("VB-PSMC strict") == 2 + 1 and "model ×0.5" in text
    assert all(math.isfinite(r["peak_over_limit"]) for r in results["robustness"])
