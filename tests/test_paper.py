"""The paper's claims (Section III, Figs. 9 and 10), measured on the MuJoCo arm."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from vbpsmc_gym import paper


@pytest.fixture(scope="module")
def step_runs() -> dict[str, paper.Run]:
    return {r.label: r for r in paper.step_runs()}


@pytest.fixture(scope="module")
def circle_runs() -> dict[str, paper.Run]:
    return {r.label: r for r in paper.circle_runs()}


def _speed(run: paper.Run) -> np.ndarray:
    return np.linalg.norm(run.v, axis=1)


def test_fit_time_constant_recovers_a_synthetic_exponential() -> None:
    t = np.arange(0, 3, 1e-3)
    d = 0.05 * np.exp(-t / 0.137)
    assert paper.fit_time_constant(t, d) == pytest.approx(0.137, rel=1e-6)
    assert math.isnan(paper.fit_time_constant(t, np.full_like(t, 0.5)))


def test_circle_command_is_the_papers_circle() -> None:
    c = np.array([0.0, 0.375])
    t = np.linspace(0, 20, 2001)
    p = paper.circle_command(t, c)
    assert np.allclose(np.linalg.norm(p - c, axis=1), 0.1)
    speed = np.linalg.norm(np.gradient(p, t, axis=0), axis=1)
    assert 9 < t[np.argmax(speed)] < 11  # fastest around t = 10 s
    assert speed[t < 6].max() < 0.15 and speed[t > 14].max() < 0.15


@pytest.mark.parametrize("V", [0.4, 0.8])
def test_step_cruises_at_V(step_runs: dict[str, paper.Run], V: float) -> None:
    run = step_runs[paper._v_label(V)]
    m = paper.step_metrics(run)
    assert m["cruise_speed"] == pytest.approx(V, rel=0.02)
    # Independent of the metric's window: the speed sits within 2% of V for a good while.
    near = np.abs(_speed(run) - V) < 0.02 * V
    assert np.count_nonzero(near) * 1e-3 > 0.5 * (0.4 - 1.5 * V * 0.2) / V


@pytest.mark.parametrize("V", paper.STEP_VS)
def test_step_overshoot_under_1mm_and_first_order_approach(
    step_runs: dict[str, paper.Run], V: float
) -> None:
    run = step_runs[paper._v_label(V)]
    goal = run.p_d[-1, 0]
    assert run.p[:, 0].max() - goal < 1e-3
    assert abs(run.p[-1, 0] - goal) < 1e-3  # converged by the end
    assert paper.step_metrics(run)["time_constant"] == pytest.approx(0.2, rel=0.1)  # H


def test_psmc_is_not_speed_bounded_and_pid_overshoots(step_runs: dict[str, paper.Run]) -> None:
    assert _speed(step_runs[paper._v_label(math.inf)]).max() > 0.8 * 1.2
    pid = step_runs["PID"]
    assert pid.p[:, 0].max() - pid.p_d[-1, 0] > 0.01


def test_tracking_slow_phase_same_as_psmc(circle_runs: dict[str, paper.Run]) -> None:
    vb = paper.circle_metrics(circle_runs[paper._v_label(0.4)])
    ps = paper.circle_metrics(circle_runs[paper._v_label(math.inf)])
    assert vb["slow_rmse_mm"] == pytest.approx(ps["slow_rmse_mm"], rel=0.05)
    assert ps["slow_rmse_mm"] < 1.0  # accurate tracking in the slow phases


def test_tracking_fast_phase_speed_bounded_only_with_vbpsmc(
    circle_runs: dict[str, paper.Run],
) -> None:
    fast = (circle_runs[paper._v_label(0.4)].t >= 8) & (circle_runs[paper._v_label(0.4)].t < 13)
    vb = _speed(circle_runs[paper._v_label(0.4)])[fast]
    ps = _speed(circle_runs[paper._v_label(math.inf)])[fast]
    assert vb.max() < 0.4 * 1.05  # bounded near V
    assert ps.max() > 0.4 * 1.5  # PSMC follows the fast command


def test_reproduce_writes_figures_and_json(tmp_path) -> None:
    result = paper.reproduce(tmp_path)
    for name in ("fig9.png", "fig10.png"):
        assert (tmp_path / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    saved = json.loads((tmp_path / "paper.json").read_text())
    assert saved == json.loads(json.dumps(result))
    assert set(saved["fig9_point_to_point"]) == {
        "V = 0.4 m/s",
        "V = 0.8 m/s",
        "V = ∞ (PSMC)",
        "PID",
    }
