"""A training sweep: one PPO run per servo × seed × space × env, on this machine or on Ray.

    python train/sweep.py --servos pid psmc vbpsmc --seeds 0 1 2 --out runs \\
        --backend ray --ray-address HEAD:6379 --results train/results

runs ``train/ppo.py`` (``--lagrangian SERVO:COST_LIMIT``: ``train/ppo_lagrangian.py``) once
per combination, as a function call in a pool process or a Ray task, each writing its usual
run folder ``OUT/{env}__{servo}__{seed}/``; then, as ``train/reproduce.sh`` did, evaluates
every run of the arm (``eval_final/``: ``--final-episodes`` with the training servo, and
``eval_matrix/``: deployed through ``--matrix-servos`` under ``--matrix-faults``) and, with
``--results``, writes ``train/summarize.py``'s summary there. Arguments after ``--`` go to
every run (``-- --eval-freq 5000``).

* **Determinism**: a run's seed comes from ``--seeds`` and its threads are pinned to
  ``--cpus-per-run`` (each run in a fresh process), so a run's ``metrics.csv`` is the same
  on either backend.
* **Failures**: a run that raises is reported with its combination (its traceback in the
  run folder's ``sweep.log``) and the others complete; the sweep then exits with status 1.
* **Reruns**: a run whose folder is complete (``timing.json``, written last, and the
  evaluations asked for) is skipped unless ``--force``; an interrupted sweep loses no
  finished run, and a complete folder trained with other arguments is an error, not
  reused.
* **Resources**: each run reserves ``--cpus-per-run`` cores (Ray's ``num_cpus``), so a
  cluster packs the runs by the cores they use; locally ``--workers // --cpus-per-run``
  runs go at once.

``docs/distributed.md`` shows a multi-node cluster.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import json
import os
import shutil
import sys
import traceback
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym

import vbpsmc_gym  # noqa: F401 - registers the envs
from vbpsmc_gym.compare import ARM, laws_for
from vbpsmc_gym.distributed import BACKENDS, Backend, call_script, load_script, run_tasks
from vbpsmc_gym.faults import fault_names
from vbpsmc_gym.servos import SERVOS

HERE = Path(__file__).resolve().parent
#: ``train/reproduce.sh``'s deployment matrix.
MATRIX_SERVOS = ("pid", "psmc", "vbpsmc", "pid_sat", "slew_pid", "cascade", "otg_pid")


def script(name: str) -> Any:
    """``train/{name}.py`` as a module, loaded once per process."""
    return load_script(HERE / f"{name}.py")


@dataclass(frozen=True)
class Run:
    """One training run of the sweep: the script and its command line."""

    script: str
    argv: tuple[str, ...]

    def args(self) -> Any:
        """The run's parsed ``Args`` (its script's dataclass)."""
        ppo = script("ppo")
        cls = script(self.script).Args if self.script != "ppo" else ppo.Args
        return ppo.parse_args(list(self.argv), cls)

    def name(self) -> str:
        """The run folder's name, ``{env}__{servo}__{seed}``."""
        return script("ppo").run_name(self.args())


@dataclass(frozen=True)
class Stages:
    """What follows a run's training: its evaluations (0 episodes: none)."""

    final_episodes: int = 100
    matrix_servos: tuple[str, ...] = MATRIX_SERVOS
    matrix_faults: tuple[str, ...] = ("none", "medium")
    matrix_episodes: int = 20
    force: bool = False
    #: The driver's working folder: a run's relative paths (``-- --hyperparams my.yml``) mean
    #: the same in a pool process or a Ray worker, which starts elsewhere.
    cwd: str = "."

    def evaluations(self, servo: str) -> list[tuple[str, tuple[str, ...], tuple[str, ...], int]]:
        """(folder, servos, faults, episodes) of each evaluation of a run through ``servo``."""
        return [
            ("eval_final", (servo,), ("none",), self.final_episodes),
            ("eval_matrix", self.matrix_servos, self.matrix_faults, self.matrix_episodes),
        ]


def plan(args: argparse.Namespace, extra: list[str]) -> list[Run]:
    """The runs of the sweep, one per distinct run folder, in the order of the arguments.

    A law that bounds a point's speed in task space (``vbpsmc_strict``) is left out of joint
    space with a notice; Gymnasium's envs without a servo train once per seed (``none``).
    """
    common = ["--out", str(args.out), "--no-progress-bar"]
    if args.total_timesteps is not None:
        common += ["--total-timesteps", str(args.total_timesteps)]
    unshielded = script("ppo").UNSHIELDED  # (their runs are named none: any servo will do)
    runs: list[Run] = []
    left_out = set()
    for env_id in args.env_ids:
        spaces = args.spaces if env_id == ARM else ["task"]  # (the others: joint space)
        for space in spaces:
            methods = [("ppo", servo, []) for servo in args.servos]
            for spec in args.lagrangian:
                servo, limit = spec.split(":")
                methods.append(("ppo_lagrangian", servo, ["--cost-limit", limit]))
            # The space the servo runs in (none on Gymnasium's own envs: any servo will do).
            servo_space = space if env_id == ARM else "joint"
            for seed in args.seeds:
                for name, servo, own in methods:
                    if env_id not in unshielded and servo not in laws_for(servo_space):
                        left_out.add((servo, servo_space, env_id))
                        continue
                    argv = ["--env-id", env_id, "--servo", servo, "--seed", str(seed), *own]
                    if env_id == ARM:
                        argv += ["--space", space]
                    elif "--vec-env" not in extra:  # (the native vector env is the arm's)
                        argv += ["--vec-env", "dummy"]
                    runs.append(Run(name, (*argv, *common, *extra)))
    for servo, space, env_id in sorted(left_out):
        print(f"sweep: {servo} is left out of {env_id} in {space} space (task space only)")
    named = {}  # the first run of each name
    for run in runs:
        named.setdefault(run.name(), run)
    return list(named.values())


def complete(run_dir: Path) -> bool:
    """Whether a run's training finished (``timing.json`` is written after the model)."""
    return (run_dir / "timing.json").is_file() and (run_dir / "model.zip").is_file()


#: ``args.json`` fields that do not change what a run trains (the folder it is in, the
#: hyperparameter file's path: its values are compared instead, in ``resolved``).
NOT_COMPARED = ("out", "progress_bar", "hyperparams")


def _settings(args: Any, resolved: dict[str, Any]) -> dict[str, Any]:
    record = json.loads(json.dumps({**args, "resolved": resolved}, default=str))
    return {k: v for k, v in record.items() if k not in NOT_COMPARED}


def _same_args(run: Run, run_dir: Path) -> bool:
    """Whether the complete run in ``run_dir`` was trained with ``run``'s settings.

    Its arguments and the hyperparameters they resolve to, wherever the folder and the
    hyperparameter file lie (a run folder collected from a cluster node is reused).
    """
    saved = json.loads((run_dir / "args.json").read_text())
    args = run.args()
    _, resolved = script("ppo").resolve(args)
    wanted = _settings(dataclasses.asdict(args), resolved)
    return _settings(saved, saved.pop("resolved", {})) == wanted


def execute_task(run: dict[str, Any], stages: dict[str, Any]) -> list[str]:
    """:func:`execute` from plain data (the task of ``distributed.call_script``)."""
    return execute(Run(**run), Stages(**stages))


def execute(run: Run, stages: Stages) -> list[str]:
    """Train and evaluate one run (in a worker); returns what it did, e.g. ``["trained"]``.

    A run trains afresh in an emptied folder (an interrupted or forced one leaves nothing
    stale behind). Its output (and progress bars) go to the run folder's ``sweep.log``, with
    the traceback if it fails.
    """
    os.chdir(stages.cwd)
    args = run.args()
    run_dir = args.out / script("ppo").run_name(args)
    fresh = stages.force or not complete(run_dir)
    if fresh and run_dir.exists():
        shutil.rmtree(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    with (
        (run_dir / "sweep.log").open("a") as log,
        contextlib.redirect_stdout(log),
        contextlib.redirect_stderr(log),
    ):
        try:
            return _stages(run, stages, args, run_dir, fresh)
        except BaseException:
            log.write(traceback.format_exc())
            raise


def _stages(run: Run, stages: Stages, args: Any, run_dir: Path, fresh: bool) -> list[str]:
    done = []
    if fresh:
        script(run.script).main(list(run.argv))
        done.append("trained")
    elif not _same_args(run, run_dir):
        raise RuntimeError(
            f"{run_dir} holds a complete run trained with other settings than "
            f"{' '.join(run.argv)}: --force retrains it, or give another --out"
        )
    if args.env_id != ARM:  # the evaluations are the arm's comparison
        return done
    for folder, servos, faults, episodes in stages.evaluations(args.servo):
        out = run_dir / folder
        # An evaluation is done when its report is there for the same servos, events and
        # episodes (another --matrix-* redoes it).
        spec = {"servos": list(servos), "faults": list(faults), "episodes": episodes}
        record = out / "sweep.json"
        if not episodes or (
            (out / "report.md").is_file()
            and record.is_file()
            and json.loads(record.read_text()) == spec
        ):
            continue
        if out.exists():
            shutil.rmtree(out)
        script("evaluate").main(
            [str(run_dir), "--servos", *servos, "--faults", *faults, "--episodes",
             str(episodes), "--out", str(out), "--workers", "1", "--no-plots"]
        )  # fmt: skip
        record.write_text(json.dumps(spec) + "\n")
        done.append(folder)
    return done


def parse_args(argv: list[str] | None = None) -> tuple[argparse.Namespace, list[str]]:
    """The sweep's arguments, and those after ``--`` for every run."""
    argv = list(sys.argv[1:] if argv is None else argv)
    extra = argv[argv.index("--") + 1 :] if "--" in argv else []
    own = argv[: argv.index("--")] if "--" in argv else argv
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--servos", nargs="+", default=["vbpsmc"], choices=list(SERVOS))
    p.add_argument("--seeds", nargs="+", type=int, default=[0])
    p.add_argument(
        "--spaces",
        nargs="+",
        default=["task"],
        choices=("task", "joint"),
        help="servo spaces of the arm's runs (the other envs: joint space)",
    )
    p.add_argument(
        "--env-id",
        dest="env_ids",
        nargs="+",
        default=[ARM],
        help="envs: VBPSMCArm-v0, VBPSMCReacher-v0, Reacher-v5, ...",
    )
    p.add_argument(
        "--lagrangian",
        nargs="+",
        default=[],
        metavar="SERVO:COST_LIMIT",
        help="PPO-Lagrangian runs (train/ppo_lagrangian.py) besides PPO's, e.g. pid:0 vbpsmc:5",
    )
    p.add_argument("--total-timesteps", type=int, default=None)
    p.add_argument(
        "--final-episodes", type=int, default=100, help="episodes of eval_final/ (0: none)"
    )
    p.add_argument("--matrix-servos", nargs="+", default=list(MATRIX_SERVOS), choices=list(SERVOS))
    p.add_argument("--matrix-faults", nargs="+", default=["none", "medium"],
                   choices=fault_names())  # fmt: skip
    p.add_argument(
        "--matrix-episodes",
        type=int,
        default=20,
        help="episodes per seed and cell of eval_matrix/ (0: none)",
    )
    p.add_argument("--out", type=Path, default=Path("runs"))
    p.add_argument(
        "--results", type=Path, default=None, help="write train/summarize.py's summary of OUT here"
    )
    p.add_argument("--backend", default="local", choices=BACKENDS)
    p.add_argument(
        "--ray-address",
        default=None,
        help="a running Ray cluster (host:port of its head, or auto); default: a local instance",
    )
    p.add_argument(
        "--workers",
        type=int,
        default=os.cpu_count() or 1,
        help="cores of this machine for the local pool or local Ray instance",
    )
    p.add_argument(
        "--cpus-per-run",
        type=int,
        default=1,
        help="cores each run uses and reserves (its torch and numba threads)",
    )
    p.add_argument("--force", action="store_true", help="retrain complete runs")
    args = p.parse_args(own)
    for name in ("total_timesteps", "workers", "cpus_per_run"):
        value = getattr(args, name)
        if value is not None and value < 1:
            p.error(f"--{name.replace('_', '-')} must be a positive integer")
    if args.final_episodes < 0 or args.matrix_episodes < 0:
        p.error("--final-episodes and --matrix-episodes must be at least 0")
    if args.ray_address is not None and args.backend != "ray":
        p.error("--ray-address is for --backend ray")
    for spec in args.lagrangian:
        servo, _, limit = spec.partition(":")
        try:
            float(limit)
        except ValueError:
            p.error(f"--lagrangian takes SERVO:COST_LIMIT, e.g. pid:0, got {spec!r}")
        if servo not in SERVOS:
            p.error(f"--lagrangian {spec!r}: unknown servo {servo!r}, one of {list(SERVOS)}")
    unknown = [e for e in args.env_ids if e not in gym.registry]
    if unknown:
        p.error(f"--env-id {unknown}: not registered Gymnasium envs")
    for space in args.spaces if ARM in args.env_ids else []:
        refused = sorted(set(args.matrix_servos) - set(laws_for(space)))
        if refused and args.matrix_episodes:
            p.error(f"--matrix-servos {refused} do not servo {space} space (--spaces)")
    if "--out" in extra:
        p.error("--out is the sweep's own: give it before --")
    args.out = args.out.resolve()  # (the same folder for every worker, wherever it runs)
    return args, extra


def main(argv: list[str] | None = None) -> int:
    """Run the sweep; returns the exit status (1 if a run failed)."""
    from tqdm import tqdm

    args, extra = parse_args(argv)
    runs = plan(args, extra)
    if not runs:
        raise SystemExit("sweep: no run to train (every combination was left out)")
    stages = Stages(args.final_episodes, tuple(args.matrix_servos), tuple(args.matrix_faults),
                    args.matrix_episodes, args.force, os.getcwd())  # fmt: skip
    backend = Backend(args.backend, args.workers, args.ray_address)
    names = [run.name() for run in runs]
    failed = []
    bar = tqdm(total=len(runs), unit="run", desc="sweep")
    # Plain data for the task (distributed.call_script loads this file in the worker).
    me, plain = str(Path(__file__).resolve()), dataclasses.asdict(stages)
    tasks = [(me, "execute_task", dataclasses.asdict(run), plain) for run in runs]
    pinned = {"num_cpus": args.cpus_per_run, "fresh_process": True, "uses_torch": True}
    for outcome in run_tasks(call_script, tasks, backend, capture_errors=True, **pinned):
        name, run = names[outcome.index], runs[outcome.index]
        if outcome.error is None:
            bar.write(f"{name}: {', '.join(outcome.result) or 'complete already'}")
        else:
            failed.append(name)
            bar.write(f"{name} FAILED ({run.script}.py {' '.join(run.argv)}): "
                      f"{type(outcome.error).__name__}: {outcome.error} "
                      f"(traceback: {args.out / name / 'sweep.log'})")  # fmt: skip
        bar.update()
    bar.close()
    if args.results is not None and not failed:
        script("summarize").main(["--runs", str(args.out), "--out", str(args.results)])
    elif args.results is not None:
        print(f"sweep: no summary in {args.results} while runs fail (rerun the sweep)")
    if failed:
        print(f"sweep: {len(failed)} of {len(runs)} runs failed: {' '.join(failed)}")
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
