"""Smoke tests of the command-line tools (their numbers are measured, not asserted)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from vbpsmc_gym import bench, demo

# The bench's JSON rows: their labels, then their measurements (the columns of each table).
_TIMES = {"env_step_us", "raw_mj_step_us", "raw_same_trajectory_us"}
_RATIOS = {"ratio", "ratio_same_trajectory"}
_BENCH_COLUMNS = {
    "single": ({"servo", "space", "env"}, _TIMES | _RATIOS),
    "substeps": ({"substeps"}, _TIMES | _RATIOS),
    "vector": ({"num_envs"}, {"env_step_us_per_arm", "batch_step_us_per_arm",
                              "raw_same_trajectory_us_per_arm"} | _RATIOS),
    "breakdown": ({"servo", "space"}, {"env_step_us", "compiled_step_us",
                                       "servo_and_bookkeeping_us", "python_us"}),
    "baselines": ({"servo", "space"}, _TIMES | _RATIOS),
    "generator": ({"servo"}, {"plan_per_step_us", "plan_per_tick_us"}),
    "peers": ({"env_id"}, _TIMES | _RATIOS | {"peer_step_us", "peer_ratio"}),
    "no_timers": ({"servo", "space"}, _TIMES | _RATIOS),
    "no_timers_skip_parked": ({"servo", "space"}, _TIMES | _RATIOS | {"physics_saved"}),
}  # fmt: skip


def test_bench_writes_every_table(tmp_path: Path) -> None:
    """Every table, its rows for the arguments and its columns, in their units.

    Structure and units only: how fast things are is the bench's to measure (20 steps timed
    once are at the mercy of the machine's load).
    """
    import math

    out = tmp_path / "bench.json"
    bench.main(["--steps", "20", "--repeats", "1", "--servos", "vbpsmc", "--spaces", "task",
                "--substeps", "10", "--num-envs", "2", "--baselines", "otg_pid",
                "--peers", "VBPSMCReacher-v0", "--json", str(out)])  # fmt: skip
    rows = json.loads(out.read_text())

    def labels(table: str, **values: object) -> tuple:
        return table, tuple(sorted(values.items()))

    found = sorted(labels(r["table"], **{k: r[k] for k in _BENCH_COLUMNS[r["table"]][0]})
                   for r in rows)  # fmt: skip
    one = {"servo": "vbpsmc", "space": "task"}
    assert found == sorted([*(labels("single", env=env, **one) for env in ("raw", "reset", "make")),
                            labels("substeps", substeps=10), labels("vector", num_envs=2),
                            labels("breakdown", **one), labels("no_timers", **one),
                            labels("baselines", servo="otg_pid", space="task"),
                            labels("generator", servo="otg_pid"),
                            labels("peers", env_id="VBPSMCReacher-v0"),
                            labels("no_timers_skip_parked", **one)])  # fmt: skip
    for r in rows:
        label_keys, columns = _BENCH_COLUMNS[r["table"]]
        assert set(r) == {"table"} | label_keys | columns, r
        for key in columns:
            value = r[key]
            assert isinstance(value, float) and math.isfinite(value), (r["table"], key, value)
            if key == "python_us":  # env.step minus the compiled step: a difference, any sign
                continue
            if key.endswith(("_us", "_us_per_arm")):
                # Microseconds per env step (10-20 ticks): in seconds or milliseconds the step
                # (~1e-4 s) or its servo's share (~1e-3 ms) would fall below 0.05.
                assert 0.05 < value < 1e6, (r["table"], key, value)
            elif key == "physics_saved":
                assert value < 1.0  # a fraction of the physics (printed as a percentage)
            else:
                assert value > 0  # time over time
    # the timers were switched back on
    import vbpsmc_gym

    assert vbpsmc_gym.set_mujoco_timers(True) is True


def test_demo_rollout_reports_the_servos_bounds() -> None:
    r = demo.step_rollout("vbpsmc", seconds=1.0)
    assert r["peak_force"] <= 80.0 and 0.25 <= r["peak_speed"] < 0.4
    assert demo.step_rollout("pid", seconds=1.0)["peak_force"] > 80.0


@pytest.mark.parametrize(
    "argv",
    [["--steps", "0"], ["--repeats", "0"], ["--substeps", "20", "0"], ["--num-envs", "0"],
     ["--servos", "lqr"], ["--spaces", "cartesian"]],
)  # fmt: skip
def test_bench_rejects_bad_arguments(argv: list[str], capsys: pytest.CaptureFixture) -> None:
    with pytest.raises(SystemExit) as exc:
        bench.main(argv)  # before any timing
    assert exc.value.code == 2 and "error" in capsys.readouterr().err


def test_the_benchs_episodes_replay_the_env_through_its_resets() -> None:
    """``record_trajectory`` with a time limit: each episode, replayed raw from its reset
    state, ends where an env stepped the same way (and reset at the same steps) is."""
    import mujoco
    import numpy as np
    from mujoco import rollout

    from vbpsmc_gym.envs import VBPSMCArmEnv

    states, controls = bench.record_trajectory([VBPSMCArmEnv()], 30, seed=5, episode_steps=10)
    assert states.shape[0] == 3 and controls.shape[:2] == (3, 10 * 20)
    ref = VBPSMCArmEnv()
    ref.reset(seed=5)
    m, spec, ends = ref.model, mujoco.mjtState.mjSTATE_FULLPHYSICS, []
    for k, action in enumerate(bench._schedule(30)):
        ref.step(action)
        if k % 10 == 9:
            end = np.zeros(mujoco.mj_stateSize(m, spec))
            mujoco.mj_getState(m, ref.data, end, spec)
            ends.append(end)
            ref.reset()
    replayed, _ = rollout.rollout(m, mujoco.MjData(m), states, controls)
    np.testing.assert_array_equal(replayed[:, -1], np.array(ends))
    assert not np.array_equal(states[1], states[2])  # every episode from its own reset


@pytest.mark.parametrize(
    "argv",
    [["-m", "vbpsmc_gym.compare"], ["-m", "vbpsmc_gym.bench"], ["-m", "vbpsmc_gym.paper"],
     ["train/ppo.py"], ["train/evaluate.py"], ["train/summarize.py"]],
)  # fmt: skip
def test_every_command_prints_its_help(argv: list[str]) -> None:
    """``--help`` (argparse formats each help text with ``%``: a stray one used to crash it)."""
    import subprocess
    import sys

    root = Path(__file__).resolve().parents[1]
    done = subprocess.run(
        [sys.executable, *argv, "--help"], cwd=root, capture_output=True, text=True, timeout=120
    )
    assert done.returncode == 0, done.stderr
    assert done.stdout.startswith("usage:") and "--help" in done.stdout


def test_summarize_finds_the_first_evaluation_at_90_percent(tmp_path: Path) -> None:
    """Success pooled over the seeds' episodes: 17 + 18 + 19 of 60 is 0.9 exactly (the mean
    of the seeds' rates rounds to just below it)."""
    import csv
    import importlib.util

    import numpy as np

    root = Path(__file__).resolve().parents[1]
    spec = importlib.util.spec_from_file_location("summarize", root / "train" / "summarize.py")
    summarize = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(summarize)
    for seed, wins in enumerate(((10, 17, 20), (12, 18, 20), (14, 19, 20))):
        run = tmp_path / "runs" / f"VBPSMCArm-v0__vbpsmc__{seed}"
        run.mkdir(parents=True)
        successes = np.array([[i < w for i in range(20)] for w in wins])
        zeros = np.zeros((3, 20))
        np.savez(run / "evaluations.npz", timesteps=np.array([10, 20, 30]),
                 successes=successes, results=zeros, ep_lengths=zeros)  # fmt: skip
    summarize.main(["--runs", str(tmp_path / "runs"), "--out", str(tmp_path / "out")])
    with open(tmp_path / "out" / "first_success_90.csv") as fh:
        (row,) = csv.DictReader(fh)
    assert row == {"servo": "vbpsmc", "seeds": "3", "episodes_per_eval": "60",
                   "first_timesteps": "20"}  # fmt: skip
