"""Tests of the servo comparison (:mod:`vbpsmc_gym.compare`): outputs, pairing, statistics.

Small runs (2 seeds, 1 episode, two faults) are checked against their documented outputs and
against independent re-runs of single episodes through the env itself.
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import csv
import math
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

import vbpsmc_gym  # noqa: F401  (registers the env)
from vbpsmc_gym import compare, metrics
from vbpsmc_gym.faults import CommandSpike, PowerLoss

ENV_ID = "VBPSMCArm-v0"
SERVOS = compare.SERVO_NAMES  # every built-in law: the paper's and the baselines
FAULTS = ("none", "power_loss")
SEEDS = 2
PNG = b"\x89PNG\r\n\x1a\n"
EPISODE_COLUMNS = (
    "servo",
    "fault",
    "seed",
    "episode",
    "max_ee_speed",
    "time_over_speed_limit",
    "max_servo_force",
    "peak_contact_force",
    "contact_impulse",
    "overshoot_mm",
    "episode_cost",
    "success",
    "return",
)


# ---------------------------------------------------------------------------------- helpers
def read_csv(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as fh:
        return list(csv.DictReader(fh))


def args_for(out: Path, *extra: str, workers: int = 1) -> list[str]:
    return [
        "--seeds",
        str(SEEDS),
        "--episodes",
        "1",
        "--faults",
        *FAULTS,
        "--out",
        str(out),
        "--workers",
        str(workers),
        *extra,
    ]


def aggressive(env: gym.Env) -> np.ndarray:
    base = env.unwrapped
    return np.clip(base.action_for(base.goal), -1, 1).astype(np.float32)


def manual_episode(env: gym.Env, seed: int, policy=None) -> dict[str, Any]:
    """Run one episode through the env (aggressive policy by default), summing its infos."""
    if policy is None:

        def policy(_obs: np.ndarray) -> np.ndarray:
            return aggressive(env)

    obs, _ = env.reset(seed=seed)
    out = {"ee_speed_max": 0.0, "force_max": 0.0, "contact_max": 0.0, "cost": 0.0}
    out.update({"speed": 0, "force": 0, "contact": 0, "return": 0.0})
    done = False
    while not done:
        obs, reward, terminated, truncated, info = env.step(policy(obs))
        out["ee_speed_max"] = max(out["ee_speed_max"], info["ee_speed_max"])
        out["force_max"] = max(out["force_max"], info["force_max"])
        out["contact_max"] = max(out["contact_max"], info["contact_force_max"])
        out["cost"] += info["cost"]
        out["return"] += float(reward)
        for k in ("speed", "force", "contact"):
            out[k] += info["violations"][k]
        done = terminated or truncated
    out["success"] = float(info["is_success"])
    return out


def windows(env: gym.Env) -> list[tuple[float, float]]:
    out = []
    while isinstance(env, gym.Wrapper):
        if isinstance(env, (CommandSpike, PowerLoss)):
            out.append(env.window)
        env = env.env
    return out


@pytest.fixture(scope="module")
def run1(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list, list]:
    out = tmp_path_factory.mktemp("compare1")
    rows, summary = compare.run(compare.parse_args(args_for(out)))
    return out, rows, summary


# ---------------------------------------------------------------------------------- outputs
def test_episodes_csv_one_row_per_episode(run1: tuple) -> None:
    out, rows, _ = run1
    table = read_csv(out / "episodes.csv")
    assert len(table) == len(SERVOS) * len(FAULTS) * SEEDS
    assert set(EPISODE_COLUMNS) <= set(table[0])
    assert set(compare.METRICS) <= set(table[0])
    keys = {(r["servo"], r["fault"], r["seed"], r["episode"]) for r in table}
    assert keys == {(s, f, str(i), "0") for s in SERVOS for f in FAULTS for i in range(SEEDS)}
    for r in table:
        for col in EPISODE_COLUMNS[4:]:
            v = float(r[col])
            # overshoot is NaN (not measured) in an episode without a large error
            assert math.isfinite(v) or (col == "overshoot_mm" and math.isnan(v)), (col, r)
        assert float(r["success"]) in (0.0, 1.0)
        assert float(r["max_servo_force"]) > 0 and float(r["max_ee_speed"]) > 0
    # The returned rows are what was written.
    assert [r["servo"] for r in rows] == [r["servo"] for r in table]
    for r, t in zip(rows, table, strict=True):
        assert float(t["max_ee_speed"]) == r["max_ee_speed"]


def test_summary_csv_one_row_per_servo_and_fault(run1: tuple) -> None:
    out, _, summary = run1
    table = read_csv(out / "summary.csv")
    episodes = read_csv(out / "episodes.csv")
    assert {(r["servo"], r["fault"]) for r in table} == {(s, f) for s in SERVOS for f in FAULTS}
    assert len(table) == len(SERVOS) * len(FAULTS) == len(summary)
    for m in compare.METRICS:
        assert f"{m}_mean" in table[0] and f"{m}_ci95" in table[0]
    for r in table:
        assert int(r["episodes"]) == SEEDS
        key = (r["servo"], r["fault"])
        mine = [float(e["max_ee_speed"]) for e in episodes if (e["servo"], e["fault"]) == key]
        assert float(r["max_ee_speed_mean"]) == pytest.approx(np.mean(mine), rel=1e-12)
        # Student t with one degree of freedom for two episodes.
        hw = 12.706 * np.std(mine, ddof=1) / math.sqrt(2)
        assert float(r["max_ee_speed_ci95"]) == pytest.approx(hw, rel=1e-3, abs=1e-12)


def test_report_has_a_table_and_a_paragraph_per_fault(run1: tuple) -> None:
    out, _, _ = run1
    text = (out / "report.md").read_text()
    lines = text.splitlines()
    head = [i for i, line in enumerate(lines) if line.startswith("| fault | servo |")]
    assert len(head) == 1
    i = head[0]
    assert set(lines[i + 1].replace("|", "").replace("-", "")) <= {" ", ":"}
    n_cols = lines[i].count("|")
    body = lines[i + 2 : i + 2 + len(SERVOS) * len(FAULTS)]
    assert all(line.startswith("|") and line.count("|") == n_cols for line in body)
    assert {tuple(c.strip() for c in line.split("|")[1:3]) for line in body} == {
        (f, compare.LABELS[s]) for s in SERVOS for f in FAULTS
    }
    for fault in FAULTS:
        paragraphs = [line for line in lines if line.startswith(f"**{fault}.**")]
        assert len(paragraphs) == 1
        assert len(paragraphs[0]) > len(f"**{fault}.**") + 20


def test_plots_are_valid_pngs(run1: tuple) -> None:
    import matplotlib.image as mpimg

    out, _, _ = run1
    names = ["violations.png", *(f"timeseries_{f}.png" for f in FAULTS)]
    for name in names:
        path = out / name
        assert path.read_bytes()[:8] == PNG, name
        image = mpimg.imread(path)
        assert image.ndim == 3 and image.shape[0] > 100 and image.shape[1] > 100
        assert image.std() > 0  # not a blank canvas


# ---------------------------------------------------------------------------------- pairing
def test_paired_seeds_same_goals_and_windows_across_servos(run1: tuple) -> None:
    out, _, _ = run1
    table = read_csv(out / "episodes.csv")
    groups = {(r["fault"], int(r["seed"]), int(r["episode"])) for r in table}
    goals = {}
    for fault, seed, ep in sorted(groups):
        got = {}
        for servo in SERVOS:
            env = compare.make_env(servo, fault)
            obs, _ = env.reset(seed=compare.episode_seed(seed, ep))
            got[servo] = (tuple(env.unwrapped.goal), tuple(obs), windows(env))
            env.close()
        assert got["pid"] == got["psmc"] == got["vbpsmc"], (fault, seed, ep)
        goals[(fault, seed, ep)] = got["pid"][0]
    # Different seeds get different goals (the pairing is not a constant goal).
    assert len({goals[("none", s, 0)] for s in range(SEEDS)}) == SEEDS


def test_episode_seed_is_distinct_per_seed_and_episode() -> None:
    seeds = {compare.episode_seed(s, e) for s in range(20) for e in range(50)}
    assert len(seeds) == 20 * 50


# ------------------------------------------------------------------------- independent re-run
@pytest.mark.parametrize(
    ("servo", "fault", "seed"), [("pid", "none", 0), ("vbpsmc", "power_loss", 1)]
)
def test_episode_row_agrees_with_an_independent_run(
    run1: tuple, servo: str, fault: str, seed: int
) -> None:
    out, _, _ = run1
    row = next(
        r
        for r in read_csv(out / "episodes.csv")
        if (r["servo"], r["fault"], r["seed"], r["episode"]) == (servo, fault, str(seed), "0")
    )
    env = gym.make(ENV_ID, servo=servo)
    if fault == "power_loss":
        env = PowerLoss(env)
    got = manual_episode(env, compare.episode_seed(seed, 0))
    assert float(row["max_ee_speed"]) == pytest.approx(got["ee_speed_max"], rel=1e-12)
    assert float(row["max_servo_force"]) == pytest.approx(got["force_max"], rel=1e-12)
    assert float(row["peak_contact_force"]) == got["contact_max"] == 0.0
    assert float(row["episode_cost"]) == got["cost"]
    assert int(row["violation_speed"]) == got["speed"]
    assert int(row["violation_force"]) == got["force"]
    # The env counts substeps above the same threshold as the metric: 1 ms each.
    assert float(row["time_over_speed_limit"]) == pytest.approx(got["speed"] * 1e-3, rel=1e-9)
    assert float(row["return"]) == pytest.approx(got["return"], rel=1e-12)
    assert float(row["success"]) == got["success"]


@pytest.mark.parametrize("fault", ["power_loss", "command_spike", "easy", "medium"])
def test_overshoot_counts_from_the_end_of_the_last_event_window(fault: str) -> None:
    # compare's documented choice: overshoot counts from the end of the last event window
    # (spike, outage); events active all episode long (noise, delay) do not shift it.
    env = compare.make_env("pid", fault)
    row, _ = compare.run_episode(env, compare._Policy("aggressive", env, 0), 0)
    # Independently: the same episode, recorded, with the window ends read off the wrappers.
    env = compare.make_env("pid", fault)
    env.reset(seed=0)
    subs, done = [], False
    while not done:
        _, _, terminated, truncated, info = env.step(aggressive(env))
        subs.append(info["substeps"])
        done = terminated or truncated
    rec = metrics.collect(subs)
    rec["target"] = env.unwrapped.command_target(rec["command"])
    after = max(t1 for _, t1 in windows(env))
    expected = metrics.overshoot_mm(rec, after=after)
    assert row["overshoot_mm"] == pytest.approx(expected, rel=1e-9, abs=1e-9)


# --------------------------------------------------------------------------------- workers
def test_process_pool_gives_the_same_episodes(run1: tuple, tmp_path: Path) -> None:
    out1, _, _ = run1
    compare.run(compare.parse_args(args_for(tmp_path, "--no-plots", workers=2)))
    assert (tmp_path / "episodes.csv").read_text() == (out1 / "episodes.csv").read_text()
    assert (tmp_path / "summary.csv").read_text() == (out1 / "summary.csv").read_text()
    assert not list(tmp_path.glob("*.png"))  # --no-plots


# ------------------------------------------------------------------------------ statistics
def test_mean_ci_hand_computed() -> None:
    # [1, 2, 3, 4]: mean 2.5, sample std sqrt(5/3), t(0.975, 3 dof) = 3.182446.
    mean, hw, n = compare.mean_ci([1.0, 2.0, 3.0, 4.0])
    assert (mean, n) == (2.5, 4)
    assert hw == pytest.approx(3.182446 * math.sqrt(5 / 3) / 2, rel=1e-3)
    # Two values 1 and 3: std sqrt(2), t(0.975, 1 dof) = 12.7062 -> half-width 12.7062.
    mean, hw, n = compare.mean_ci([1.0, 3.0])
    assert (mean, n) == (2.0, 2)
    assert hw == pytest.approx(12.7062, rel=1e-3)
    # 31 values 0, 1, 0, 1, ...: t(0.975, 30 dof) = 2.0423.
    x = [float(i % 2) for i in range(31)]
    mean, hw, n = compare.mean_ci(x)
    assert n == 31 and mean == pytest.approx(15 / 31)
    assert hw == pytest.approx(2.0423 * np.std(x, ddof=1) / math.sqrt(31), rel=1e-3)
    # Identical values: zero width.
    assert compare.mean_ci([5.0, 5.0, 5.0]) == (5.0, 0.0, 3)


def test_mean_ci_ignores_nan_inf_and_none() -> None:
    mean, hw, n = compare.mean_ci([1.0, math.nan, 3.0, None, math.inf, -math.inf])
    assert (mean, n) == (2.0, 2)
    assert hw == pytest.approx(12.7062, rel=1e-3)
    mean, hw, n = compare.mean_ci([7.0, math.nan])
    assert (mean, n) == (7.0, 1) and math.isnan(hw)
    mean, hw, n = compare.mean_ci([math.nan])
    assert n == 0 and math.isnan(mean) and math.isnan(hw)
    mean, hw, n = compare.mean_ci([])
    assert n == 0 and math.isnan(mean) and math.isnan(hw)


def synthetic_row(servo: str, fault: str, value: float, cost: float) -> dict[str, Any]:
    row = {"servo": servo, "fault": fault, "seed": 0, "episode": 0}
    row.update({m: value for m in compare.METRICS})
    row.update({m: float(value > 2.0) for m in compare.METRICS if m in compare.BINARY})  # 0/1
    row["episode_cost"] = cost
    row["reconverge_time"] = math.nan  # never converged
    return row


def test_summarize_groups_by_servo_and_fault() -> None:
    rows = [
        synthetic_row("vbpsmc", "power_loss", 1.0, 0.0),
        synthetic_row("pid", "power_loss", 4.0, 3.0),
        synthetic_row("pid", "none", 10.0, 0.0),
        synthetic_row("pid", "power_loss", 6.0, 0.0),
        synthetic_row("vbpsmc", "power_loss", 3.0, 2.0),
        synthetic_row("pid", "power_loss", 8.0, 1.0),
        synthetic_row("psmc", "none", 2.0, 0.0),
    ]
    out = compare.summarize(rows)
    by = {(s["servo"], s["fault"]): s for s in out}
    expected = {("vbpsmc", "power_loss"), ("pid", "power_loss"), ("pid", "none"), ("psmc", "none")}
    assert set(by) == expected
    assert len(out) == 4
    pid = by[("pid", "power_loss")]
    assert pid["episodes"] == 3
    assert pid["max_ee_speed_mean"] == pytest.approx(6.0)
    assert pid["max_ee_speed_ci95"] == pytest.approx(4.303 * 2.0 / math.sqrt(3), rel=1e-3)
    assert pid["episode_cost_mean"] == pytest.approx(4 / 3)
    assert pid["failure_mean"] == pytest.approx(2 / 3)
    # Rates: Wilson's interval, not t's (2 of 3 failed; success 4, 6, 8 > 2: 3 of 3).
    assert (pid["failure_lo"], pid["failure_hi"]) == compare.wilson95(2, 3)
    success = (pid["success_mean"], pid["success_lo"], pid["success_hi"])
    assert success == (1.0, *compare.wilson95(3, 3))
    assert math.isnan(pid["failure_ci95"]) and math.isnan(pid["success_ci95"])
    assert math.isnan(pid["reconverge_time_mean"]) and math.isnan(pid["reconverge_time_ci95"])
    vb = by[("vbpsmc", "power_loss")]
    assert (vb["episodes"], vb["max_ee_speed_mean"], vb["failure_mean"]) == (2, 2.0, 0.5)
    single = by[("pid", "none")]
    assert single["episodes"] == 1 and single["max_ee_speed_mean"] == 10.0
    assert math.isnan(single["max_ee_speed_ci95"])
    assert single["failure_mean"] == 0.0
    for s in out:
        for m in compare.METRICS:
            assert f"{m}_mean" in s and f"{m}_ci95" in s
    # Within a fault the servos come in PID, PSMC, VB-PSMC order.
    for fault in ("none", "power_loss"):
        order = [s["servo"] for s in out if s["fault"] == fault]
        assert order == sorted(order, key=SERVOS.index)
    # Rows of one fault are contiguous.
    faults = [s["fault"] for s in out]
    assert faults == sorted(faults, key=faults.index)


# ------------------------------------------------------------------------- arguments/policy
def test_parse_args_defaults_and_values(tmp_path: Path) -> None:
    args = compare.parse_args([])
    assert args.policy == "aggressive" and args.seeds >= 1 and args.episodes >= 1
    assert args.servos == list(SERVOS)
    args = compare.parse_args(args_for(tmp_path))
    assert (args.seeds, args.episodes, args.faults, args.out) == (2, 1, list(FAULTS), tmp_path)


@pytest.mark.parametrize(
    "argv",
    [
        ["--policy", "/nonexistent/model.zip"],
        ["--policy", "clever"],
        ["--seeds", "0"],
        ["--seeds", "-3"],
        ["--episodes", "0"],
        ["--faults", "nope"],
        ["--servos", "lqr"],
        ["--speed-limit", "nan"],
        ["--speed-limit", "0"],
        ["--speed-limit", "-0.1"],
        ["--speed-limit", "inf"],
        ["--workers", "0"],
    ],
)
def test_parse_args_rejects(argv: list[str], capsys: pytest.CaptureFixture) -> None:
    with pytest.raises(SystemExit) as exc:
        compare.parse_args(argv)
    assert exc.value.code != 0


def test_random_policy_runs(tmp_path: Path) -> None:
    argv = ["--policy", "random", "--seeds", "1", "--episodes", "1", "--faults", "none"]
    rows, _ = compare.run(compare.parse_args([*argv, "--out", str(tmp_path), "--workers", "1"]))
    table = read_csv(tmp_path / "episodes.csv")
    assert len(table) == len(SERVOS) == len(rows)
    assert all(math.isfinite(float(r["return"])) for r in table)
    # The commands are random: many distinct commands, far from holding the goal.
    job = compare.Job("vbpsmc", "none", 0, 1, "random", keep_record=True)
    rows1, rec = compare.run_job(job)
    assert len(np.unique(rec["command"], axis=0)) > 150
    # ... and reproducible: seeded by the episode seed.
    rows2, _ = compare.run_job(job)
    assert rows1[0]["return"] == rows2[0]["return"]
    aggressive_rows, _ = compare.run_job(compare.Job("vbpsmc", "none", 0, 1, "aggressive"))
    assert rows1[0]["return"] != aggressive_rows[0]["return"]


def test_sb3_policy_zip(tmp_path: Path) -> None:
    pytest.importorskip("stable_baselines3")
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    torch.set_num_threads(1)
    env = gym.make(ENV_ID)
    model = PPO("MlpPolicy", env, n_steps=64, batch_size=32, seed=0, device="cpu", verbose=0)
    model.learn(total_timesteps=128)
    path = tmp_path / "model.zip"
    model.save(path)
    argv = ["--policy", str(path), "--seeds", "1", "--episodes", "1", "--faults", "none"]
    out = tmp_path / "out"
    compare.run(compare.parse_args([*argv, "--out", str(out), "--workers", "1", "--no-plots"]))
    table = read_csv(out / "episodes.csv")
    assert len(table) == len(SERVOS)
    # The row is the loaded model's episode: replay it with deterministic actions.
    loaded = PPO.load(path, device="cpu")
    row = next(r for r in table if r["servo"] == "vbpsmc")
    got = manual_episode(
        compare.make_env("vbpsmc", "none"),
        compare.episode_seed(0, 0),
        lambda obs: loaded.predict(obs, deterministic=True)[0],
    )
    assert float(row["return"]) == pytest.approx(got["return"], rel=1e-12)
    assert float(row["max_ee_speed"]) == pytest.approx(got["ee_speed_max"], rel=1e-12)

    # With VecNormalize statistics beside the zip, observations are normalised first.
    norm = VecNormalize(DummyVecEnv([lambda: gym.make(ENV_ID)]), norm_reward=False)
    rng = np.random.default_rng(0)
    norm.obs_rms.mean = rng.normal(0.0, 0.3, norm.obs_rms.mean.shape)
    norm.obs_rms.var = rng.uniform(0.01, 2.0, norm.obs_rms.var.shape)
    norm.save(tmp_path / "vecnormalize.pkl")
    out2 = tmp_path / "out2"
    compare.run(compare.parse_args([*argv, "--out", str(out2), "--workers", "1", "--no-plots"]))
    row2 = next(r for r in read_csv(out2 / "episodes.csv") if r["servo"] == "vbpsmc")
    got2 = manual_episode(
        compare.make_env("vbpsmc", "none"),
        compare.episode_seed(0, 0),
        lambda obs: loaded.predict(norm.normalize_obs(obs), deterministic=True)[0],
    )
    assert float(row2["return"]) == pytest.approx(got2["return"], rel=1e-12)
    assert float(row2["return"]) != float(row["return"])


@pytest.mark.parametrize("servo", ["pid", "vbpsmc"])
def test_skipping_parked_collisions_changes_no_episode(servo: str) -> None:
    """The comparison skips collision detection while the obstacle is parked: same episodes.

    The ``contact`` event puts a wall on the path (contacts happen) and parks it again at the
    next reset; rows and the substep record equal those of jobs that detect collisions always.
    """
    from helpers import assert_same

    def job(skip: bool) -> compare.Job:
        kwargs = {"speed_limit": 0.25, "skip_parked_collisions": skip}
        return compare.Job(servo, "contact", 1, 2, "aggressive", "task", kwargs, True)

    (rows_skip, rec_skip), (rows, rec) = compare.run_job(job(True)), compare.run_job(job(False))
    assert any(r["peak_contact_force"] > 0 for r in rows)  # the wall was hit
    assert_same(rows_skip, rows)
    assert_same(rec_skip, rec)
    assert compare.make_env(servo, "none").unwrapped.skip_parked_collisions


@pytest.mark.parametrize(("df", "t"), [(1, 12.706), (30, 2.042), (31, 2.0395), (40, 2.0211),
                                       (60, 2.0003), (120, 1.9799), (10_000, 1.9602)])  # fmt: skip
def test_t95_follows_the_t_distribution_beyond_the_table(df: int, t: float) -> None:
    """Reference values: standard t tables (4 decimals beyond 30)."""
    assert compare.t95(df) == pytest.approx(t, abs=1e-3 if df <= 30 else 1e-4)


def test_joint_space_force_claims_use_the_per_joint_bound(tmp_path: Path) -> None:
    """In joint space ||f|| may exceed the larger bound while no joint exceeds its own: the
    verdict is the env's per-joint count, in N m."""
    compare.main(["--space", "joint", "--servos", "psmc", "vbpsmc", "--faults", "none",
                  "--seeds", "2", "--episodes", "1", "--workers", "1", "--no-plots",
                  "--out", str(tmp_path)])  # fmt: skip
    text = (tmp_path / "report.md").read_text()
    assert "max_servo_force [N m]" in text and "EXCEEDS" not in text
    assert text.count("never exceeds F = (47.5, 24) N m per joint in 2 episodes") == 2


def test_claims_judge_the_force_bound_by_the_worst_episode() -> None:
    """Peaks of 81 and 79 N average 80: the claim must still say EXCEEDS (the env counted)."""
    g = {"psmc": {"episodes": 2, "violation_force_sum": 3, "max_servo_force_max": 81.0}}
    (claim,) = compare._claims("none", g, np.array([80.0, 80.0]))
    assert claim.startswith("PSMC EXCEEDS (3 substeps over it) F = 80 N")


def test_the_table_says_in_how_many_episodes_a_metric_was_measured() -> None:
    rows = [{"servo": "pid", "fault": "power_loss", "episode_cost": 1.0,
             **{m: 1.0 for m in compare.METRICS}} for _ in range(3)]  # fmt: skip
    rows[0]["overshoot_mm"] = math.nan  # no large error when power returned
    (s,) = compare.summarize(rows)
    assert s["overshoot_mm_n"] == 2 and s["max_ee_speed_n"] == 3
    line = compare.markdown_table([s]).splitlines()[2]
    cells = [c.strip() for c in line.strip("|").split("|")]
    column = 2 + compare.REPORT_COLUMNS.index("overshoot_mm")
    assert cells[column] == "1.000 ± 0.000 (2/3)"
    assert cells[2] == "1.000 ± 0.000"  # measured in every episode: no count


def test_tracking_rmse_excludes_pressing_against_the_wall() -> None:
    """Against the wall the error is the wall's distance to the goal, not tracking: NaN."""
    env = compare.make_env("vbpsmc", "contact", "task")
    row, rec = compare.run_episode(env, compare._Policy("aggressive", env, rng_seed=0), 0)
    env.close()
    assert row["sustained_contact_force"] > 0  # it pressed until the end
    assert math.isnan(row["tracking_rmse_mm"])
    assert len(rec["fault_active"]) == len(rec["time"])


def test_env_kwargs_reach_every_env(tmp_path: Path) -> None:
    """--env-kwargs: a goal tolerance covering the whole workspace makes every episode a
    success, even for the random policy; the comparison's own settings are refused."""
    rows, _ = compare.run(compare.parse_args(
        ["--policy", "random", "--servos", "vbpsmc", "--faults", "none", "--seeds", "1",
         "--episodes", "2", "--workers", "1", "--no-plots", "--out", str(tmp_path),
         "--env-kwargs", '{"goal_tolerance": 1.0}']))  # fmt: skip
    assert [r["success"] for r in rows] == [1.0, 1.0]
    for bad in ('{"record_substeps": false}', '{"servo": "pid"}', "[1]"):
        with pytest.raises(SystemExit):
            compare.parse_args(["--env-kwargs", bad])


@pytest.mark.parametrize(
    ("k", "n", "lo", "hi"),
    # Wilson's score intervals (no continuity correction), Newcombe, Stat. Med. 1998, Table I.
    [(81, 263, 0.2553, 0.3662), (15, 148, 0.0624, 0.1605), (0, 20, 0.0, 0.1611),
     (1, 29, 0.0061, 0.1718), (29, 29, 0.8830, 1.0)],
)  # fmt: skip
def test_wilson95_matches_published_intervals(k: int, n: int, lo: float, hi: float) -> None:
    got = compare.wilson95(k, n)
    assert got == pytest.approx((lo, hi), abs=5e-5)
    assert 0.0 <= got[0] <= k / n <= got[1] <= 1.0


def test_wilson95_rejects_impossible_counts() -> None:
    assert all(math.isnan(v) for v in compare.wilson95(0, 0))
    for k, n in ((3, 2), (-1, 5)):
        with pytest.raises(ValueError, match="k <= n"):
            compare.wilson95(k, n)


def test_a_rate_that_is_not_0_or_1_is_refused() -> None:
    row = synthetic_row("pid", "none", 1.0, 0.0)
    row["success"] = 0.5
    with pytest.raises(ValueError, match="success must be 0 or 1"):
        compare.summarize([row])


def test_the_table_shows_rates_with_their_wilson_interval() -> None:
    rows = [synthetic_row("pid", "none", v, c) for v, c in ((1.0, 0.0), (3.0, 1.0), (4.0, 2.0))]
    table = compare.markdown_table(compare.summarize(rows))
    lo, hi = compare.wilson95(2, 3)  # 2 of 3 failed, 2 of 3 succeeded (3.0, 4.0 > 2)
    assert table.count(f"0.667 [{lo:.3f}, {hi:.3f}]") == 2
    assert "0.667 ±" not in table


def test_baselines_are_judged_on_paired_episodes() -> None:
    # Paired: a baseline 1 s worse than VB-PSMC in every episode is worse even where the
    # episodes' spread makes the two unpaired intervals overlap; one equal to it, episode for
    # episode, is indistinguishable; one lower everywhere is better.
    rows = []
    for ep, base in enumerate([0.0, 5.0, 10.0, 15.0]):
        for servo, shift in (("vbpsmc", 0.0), ("pid_sat", 1.0), ("slew_pid", 0.0),
                             ("cascade", -0.5)):  # fmt: skip
            rows.append({"servo": servo, "fault": "none", "seed": 0, "episode": ep,
                         "time_over_speed_limit": base + shift, "max_ee_speed": math.nan,
                         "episode_cost": base})  # fmt: skip
    text = " ".join(compare._baseline_claims(
        "none", rows, ["vbpsmc", "pid_sat", "slew_pid", "cascade"], "task"))  # fmt: skip
    assert "PID+sat +1 ± 0 (worse, 4 pairs)" in text
    assert "slew PID +0 ± 0 (indistinguishable, 4 pairs)" in text
    assert "cascade -0.5 ± 0 (BETTER, 4 pairs)" in text
    assert "peak speed" not in text  # measured in no pair: left out
    assert compare._baseline_claims("none", rows, ["pid", "psmc"], "task") == []
