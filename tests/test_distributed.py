"""The comparison and the training sweep on Ray: the local pool's outputs, byte for byte.

The tests start their own Ray head on 127.0.0.1 (``ray start --head --block`` in a process
group of its own, stopped at the end) with token authentication on and a fresh token that
only they can read, and run every Ray test in one pytest-xdist worker (one head).
"""

from __future__ import annotations

import json
import os
import secrets
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest

from vbpsmc_gym import compare
from vbpsmc_gym.distributed import Backend, load_script, local_ray_head, run_tasks

ROOT = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.xdist_group("ray")

#: A comparison small enough for a test: two laws and a baseline, with and without an event.
COMPARE = [
    "--servos",
    "pid",
    "vbpsmc",
    "otg_pid",
    "--faults",
    "none",
    "command_spike",
    "--seeds",
    "2",
    "--episodes",
    "2",
    "--no-plots",
]
#: A two-run sweep of tiny runs, each evaluated.
SWEEP = [
    "--servos",
    "pid",
    "vbpsmc",
    "--seeds",
    "0",
    "--total-timesteps",
    "512",
    "--final-episodes",
    "2",
    "--matrix-servos",
    "pid",
    "vbpsmc",
    "--matrix-faults",
    "none",
    "--matrix-episodes",
    "1",
]
RUN_ARGS = ["--", "--n-envs", "2", "--eval-freq", "256", "--eval-episodes", "2"]
#: What a run writes that must not depend on the backend (report.md names the model's path).
RUN_FILES = (
    "metrics.csv",
    "evaluations.npz",
    "eval_final/episodes.csv",
    "eval_final/summary.csv",
    "eval_matrix/episodes.csv",
    "eval_matrix/summary.csv",
)


@pytest.fixture(scope="module")
def ray_token() -> Path:
    """A fresh token file, readable by this user only; clients and the head read it."""
    folder = Path(tempfile.mkdtemp(prefix="vbpsmc-ray-token-"))
    path = folder / "token"
    path.touch(mode=0o600)
    path.write_text(secrets.token_hex(32))
    assert path.stat().st_mode & 0o077 == 0  # (the folder too: mkdtemp makes it 0700)
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("RAY_AUTH_MODE", "token")
        mp.setenv("RAY_AUTH_TOKEN_PATH", str(path))
        yield path
    shutil.rmtree(folder, ignore_errors=True)


@pytest.fixture(scope="module")
def ray_head(ray_token: Path) -> str:
    """A Ray head on 127.0.0.1 with two CPUs, in its own process group; its address."""
    with local_ray_head(num_cpus=2) as address:
        yield address


def _no_local_pool(*args, **kwargs):
    raise AssertionError("the ray backend ran the local pool")


def _assert_same_files(a: Path, b: Path, names: tuple[str, ...]) -> None:
    for name in names:
        assert (a / name).read_bytes() == (b / name).read_bytes(), name


def test_importing_the_package_does_not_import_ray() -> None:
    code = (
        "import sys, vbpsmc_gym, vbpsmc_gym.compare, vbpsmc_gym.distributed; "
        "assert 'ray' not in sys.modules, 'ray imported'"
    )
    subprocess.run([sys.executable, "-c", code], check=True, timeout=120)


def test_a_backend_is_validated() -> None:
    with pytest.raises(ValueError, match="unknown backend"):
        Backend("slurm")
    with pytest.raises(ValueError, match="workers"):
        Backend("local", workers=0)
    with pytest.raises(ValueError, match="ray backend"):
        Backend("local", ray_address="127.0.0.1:6379")
    with pytest.raises(ValueError, match="num_cpus"):
        list(run_tasks(abs, [(1,)], Backend(), num_cpus=0))
    with pytest.raises(SystemExit):
        compare.parse_args(["--ray-address", "127.0.0.1:6379"])


def test_a_failing_task_is_captured_or_raised() -> None:
    outcomes = sorted(
        run_tasks(int, [("1",), ("x",)], Backend(), capture_errors=True), key=lambda o: o.index
    )
    assert outcomes[0].result == 1 and outcomes[0].error is None
    assert isinstance(outcomes[1].error, ValueError)
    with pytest.raises(ValueError):
        list(run_tasks(int, [("1",), ("x",)], Backend()))


def test_compare_on_a_ray_cluster_writes_the_local_pools_outputs(
    ray_head: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    compare.run(compare.parse_args([*COMPARE, "--workers", "2", "--out", str(tmp_path / "local")]))
    monkeypatch.setattr("vbpsmc_gym.distributed._local_tasks", _no_local_pool)
    compare.run(
        compare.parse_args(
            [
                *COMPARE,
                "--backend",
                "ray",
                "--ray-address",
                ray_head,
                "--out",
                str(tmp_path / "ray"),
            ]
        )
    )
    _assert_same_files(
        tmp_path / "local", tmp_path / "ray", ("episodes.csv", "summary.csv", "report.md")
    )


def test_compare_on_a_local_ray_instance_writes_the_same(
    ray_token: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    compare.run(compare.parse_args([*COMPARE, "--workers", "1", "--out", str(tmp_path / "one")]))
    monkeypatch.setattr("vbpsmc_gym.distributed._local_tasks", _no_local_pool)
    monkeypatch.setenv("HOME", str(tmp_path))  # the instance's token is the test's, not ~/.ray's
    session = Path(tempfile.mkdtemp(prefix="ray-", dir="/tmp"))  # (short: Ray's socket paths)
    monkeypatch.setenv("RAY_TMPDIR", str(session))  # its session folder, removed below
    compare.run(
        compare.parse_args(
            [*COMPARE, "--backend", "ray", "--workers", "2", "--out", str(tmp_path / "ray")]
        )
    )
    _assert_same_files(
        tmp_path / "one", tmp_path / "ray", ("episodes.csv", "summary.csv", "report.md")
    )
    assert not (tmp_path / ".ray").exists()
    shutil.rmtree(session, ignore_errors=True)


def test_a_client_without_the_token_is_refused(ray_head: str, tmp_path: Path) -> None:
    env = {k: v for k, v in os.environ.items() if not k.startswith("RAY_AUTH_TOKEN")}
    env["HOME"] = str(tmp_path)  # no ~/.ray/auth_token either
    code = f"import ray; ray.init(address={ray_head!r})"
    proc = subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120
    )
    assert proc.returncode != 0
    assert "AuthenticationError" in proc.stderr


def _sweep(args: list[str], cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, str(ROOT / "train" / "sweep.py"), *args],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=600,
        check=False,
    )


@pytest.mark.slow
def test_a_sweep_on_ray_trains_the_local_pools_runs(ray_head: str, tmp_path: Path) -> None:
    local = _sweep(
        [*SWEEP, "--out", "local", "--workers", "2", "--results", "results", *RUN_ARGS], tmp_path
    )
    assert local.returncode == 0, local.stderr
    ray = _sweep(
        [*SWEEP, "--out", "ray", "--backend", "ray", "--ray-address", ray_head, *RUN_ARGS], tmp_path
    )
    assert ray.returncode == 0, ray.stderr
    for servo in ("pid", "vbpsmc"):
        name = f"VBPSMCArm-v0__{servo}__0"
        assert f"{name}: trained, eval_final, eval_matrix" in ray.stdout
        _assert_same_files(tmp_path / "local" / name, tmp_path / "ray" / name, RUN_FILES)
        saved = json.loads((tmp_path / "ray" / name / "args.json").read_text())
        assert saved["servo"] == servo and saved["total_timesteps"] == 512
    assert (tmp_path / "results" / "final_success.csv").is_file()
    assert (tmp_path / "results" / "matrix.md").is_file()


def _sweep_module():
    return load_script(ROOT / "train" / "sweep.py")


@pytest.mark.slow
def test_a_failed_run_is_reported_the_others_complete_and_a_rerun_skips_them(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture
) -> None:
    sweep = _sweep_module()
    ppo = sweep.script("ppo")
    train = ppo.train
    trained, failing = [], {"pid"}

    def flaky(args, *rest, **kwargs):
        trained.append(args.servo)
        if args.servo in failing:
            raise RuntimeError("the power went out")
        return train(args, *rest, **kwargs)

    monkeypatch.setattr(ppo, "train", flaky)
    argv = [*SWEEP, "--out", str(tmp_path / "runs"), "--workers", "1", *RUN_ARGS]
    assert sweep.main(argv) == 1
    out = capsys.readouterr().out
    assert "VBPSMCArm-v0__pid__0 FAILED (ppo.py --env-id VBPSMCArm-v0 --servo pid --seed 0" in out
    assert "RuntimeError: the power went out" in out
    assert "VBPSMCArm-v0__vbpsmc__0: trained, eval_final, eval_matrix" in out
    assert "the power went out" in (tmp_path / "runs/VBPSMCArm-v0__pid__0/sweep.log").read_text()
    assert not sweep.complete(tmp_path / "runs/VBPSMCArm-v0__pid__0")
    assert sweep.complete(tmp_path / "runs/VBPSMCArm-v0__vbpsmc__0")

    # The rerun trains what failed and skips what is complete.
    metrics = (tmp_path / "runs/VBPSMCArm-v0__vbpsmc__0/metrics.csv").stat().st_mtime_ns
    trained.clear()
    failing.clear()
    assert sweep.main(argv) == 0
    out = capsys.readouterr().out
    assert "VBPSMCArm-v0__vbpsmc__0: complete already" in out
    assert "VBPSMCArm-v0__pid__0: trained, eval_final, eval_matrix" in out
    assert trained == ["pid"]
    assert (tmp_path / "runs/VBPSMCArm-v0__vbpsmc__0/metrics.csv").stat().st_mtime_ns == metrics

    # Collected elsewhere (another folder), the complete runs are still theirs.
    shutil.copytree(tmp_path / "runs", tmp_path / "moved")
    moved = [a if a != str(tmp_path / "runs") else str(tmp_path / "moved") for a in argv]
    trained.clear()
    assert sweep.main(moved) == 0
    assert capsys.readouterr().out.count("complete already") == 2
    # Another evaluation is done again, without training.
    more = [a if a != "--final-episodes" else "--final-episodes" for a in moved]
    more[more.index("--final-episodes") + 1] = "3"
    assert sweep.main(more) == 0
    assert "VBPSMCArm-v0__vbpsmc__0: eval_final\n" in capsys.readouterr().out
    assert trained == []

    # A complete run is not reused for other settings; --force retrains it, and a forced
    # run that fails leaves no complete folder behind.
    other = [a if a != "512" else "768" for a in argv]
    assert sweep.main(other) == 1
    assert "holds a complete run trained with other settings" in capsys.readouterr().out
    failing.add("vbpsmc")
    assert sweep.main([*other[: other.index("--")], "--force", *RUN_ARGS]) == 1
    assert not sweep.complete(tmp_path / "runs/VBPSMCArm-v0__vbpsmc__0")
    failing.clear()
    trained.clear()
    assert sweep.main(other) == 0
    out = capsys.readouterr().out
    assert "VBPSMCArm-v0__pid__0: complete already" in out
    assert trained == ["vbpsmc"]
    saved = json.loads((tmp_path / "runs/VBPSMCArm-v0__vbpsmc__0/args.json").read_text())
    assert saved["total_timesteps"] == 768


@pytest.mark.slow
def test_a_failed_run_on_ray_is_reported_and_relative_paths_are_the_drivers(
    ray_head: str, tmp_path: Path
) -> None:
    hyperparams = (ROOT / "train" / "hyperparams" / "ppo.yml").read_text()
    arm = hyperparams[hyperparams.index("VBPSMCArm-v0:") : hyperparams.index("# Gymnasium's")]
    (tmp_path / "arm_only.yml").write_text(arm)  # nothing for VBPSMCReacher-v0: its run fails
    proc = _sweep(
        ["--servos", "pid", "--env-id", "VBPSMCArm-v0", "VBPSMCReacher-v0", "--total-timesteps",
         "256", "--final-episodes", "0", "--matrix-episodes", "0", "--out", "runs",
         "--results", "results", "--backend", "ray", "--ray-address", ray_head, "--",
         "--hyperparams", "arm_only.yml", "--n-envs", "2", "--eval-freq", "100000"],
        tmp_path,
    )  # fmt: skip
    assert proc.returncode == 1, proc.stderr
    assert "VBPSMCArm-v0__pid__0: trained" in proc.stdout
    assert "VBPSMCReacher-v0__pid__0 FAILED (ppo.py --env-id VBPSMCReacher-v0" in proc.stdout
    assert "KeyError: 'VBPSMCReacher-v0' (traceback:" in proc.stdout  # the task's own error
    assert "no summary" in proc.stdout and not (tmp_path / "results").exists()


def test_a_task_that_exits_fails_and_a_fresh_process_is_one_per_task() -> None:
    outcomes = list(run_tasks(sys.exit, [(3,)], Backend(), capture_errors=True))
    assert isinstance(outcomes[0].error, RuntimeError)
    assert "exited with status 3" in str(outcomes[0].error)
    pids = [o.result for o in run_tasks(os.getpid, [()] * 3, Backend(workers=2),
                                        fresh_process=True)]  # fmt: skip
    assert len(set(pids)) == 3 and os.getpid() not in pids


def test_an_error_stops_the_local_pool(tmp_path: Path) -> None:
    from helpers import touch_then_sleep

    tasks = [(str(tmp_path / str(i)), 0.0 if i == 0 else 2.0, i == 0) for i in range(6)]
    start = time.monotonic()
    with pytest.raises(ValueError, match="task 0"):
        list(run_tasks(touch_then_sleep, tasks, Backend(workers=2)))
    assert time.monotonic() - start < 10  # not the 5 x 2 s of the others
    assert len(list(tmp_path.iterdir())) <= 2  # the failing task and the one beside it


def test_a_sweep_plans_one_run_per_folder_and_refuses_bad_arguments(
    capsys: pytest.CaptureFixture,
) -> None:
    sweep = _sweep_module()
    args, extra = sweep.parse_args(
        [
            "--servos",
            "pid",
            "vbpsmc_strict",
            "--seeds",
            "0",
            "1",
            "--spaces",
            "task",
            "joint",
            "--env-id",
            "VBPSMCArm-v0",
            "Reacher-v5",
            "--lagrangian",
            "pid:5",
            "--",
            "--n-envs",
            "2",
        ]
    )
    names = [run.name() for run in sweep.plan(args, extra)]
    assert "vbpsmc_strict is left out of VBPSMCArm-v0 in joint space" in capsys.readouterr().out
    assert names == [
        "VBPSMCArm-v0__pid__0",
        "VBPSMCArm-v0__vbpsmc_strict__0",
        "VBPSMCArm-v0__pid-lagrangian5__0",
        "VBPSMCArm-v0__pid__1",
        "VBPSMCArm-v0__vbpsmc_strict__1",
        "VBPSMCArm-v0__pid-lagrangian5__1",
        "VBPSMCArm-v0__pid-joint__0",
        "VBPSMCArm-v0__pid-lagrangian5-joint__0",
        "VBPSMCArm-v0__pid-joint__1",
        "VBPSMCArm-v0__pid-lagrangian5-joint__1",
        "Reacher-v5__none__0",
        "Reacher-v5__none-lagrangian5__0",
        "Reacher-v5__none__1",
        "Reacher-v5__none-lagrangian5__1",
    ]
    for bad in (
        ["--lagrangian", "pid"],
        ["--lagrangian", "nope:0"],
        ["--workers", "0"],
        ["--ray-address", "x:1"],
        ["--final-episodes", "-1"],
        ["--servos", "nope"],
    ):
        with pytest.raises(SystemExit):
            sweep.parse_args(bad)
