"""Wall time of the same sweeps on the local pool and on Ray, on this machine.

    python train/sweep_timing.py --runs 2 4 8 --out /tmp/sweep_timing

times, each as the command a user types (a fresh Python process):

* ``make demo``'s comparison (``python -m vbpsmc_gym.compare``, its defaults but plots);
* ``train/sweep.py`` over ``N`` short PPO runs (``--total-timesteps``, no evaluations), for
  each ``N`` of ``--runs``;

with ``--backend local`` (``--workers`` processes), ``--backend ray`` joining a running head
on this machine (``vbpsmc_gym.distributed.local_ray_head``, ``--workers`` CPUs) and
``--backend ray`` starting its own local instance, each the median of ``--repeat`` runs
(the head idles meanwhile). Prints a markdown table
(``docs/distributed.md``) and writes it with the raw seconds to ``OUT/timing.json``. The
overhead per task is (Ray's wall time - the local pool's) / tasks. Token authentication stays
on: the head and the clients share a fresh token in ``OUT``.
"""

from __future__ import annotations

import argparse
import json
import os
import secrets
import shutil
import statistics
import subprocess
import sys
import time
from pathlib import Path

from vbpsmc_gym import compare
from vbpsmc_gym.distributed import local_ray_head

HERE = Path(__file__).resolve().parent


def _timed(argv: list[str], repeat: int) -> float:
    """The median wall time of ``repeat`` runs of ``python ARGV``."""
    seconds = []
    for _ in range(repeat):
        start = time.perf_counter()
        subprocess.run([sys.executable, *argv], check=True, stdout=subprocess.DEVNULL,
                       stderr=subprocess.DEVNULL)  # fmt: skip
        seconds.append(time.perf_counter() - start)
    return statistics.median(seconds)


def main(argv: list[str] | None = None) -> None:
    """Run the measurements; print and save the table."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--runs", nargs="+", type=int, default=[2, 4, 8])
    p.add_argument("--total-timesteps", type=int, default=4096)
    p.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    p.add_argument("--repeat", type=int, default=3, help="runs of each command (the median)")
    p.add_argument("--out", type=Path, default=Path("/tmp/sweep_timing"))
    args = p.parse_args(argv)
    shutil.rmtree(args.out, ignore_errors=True)
    args.out.mkdir(parents=True)
    token = args.out / "token"
    token.touch(mode=0o600)
    token.write_text(secrets.token_hex(32))
    os.environ.update(RAY_AUTH_MODE="token", RAY_AUTH_TOKEN_PATH=str(token))

    workers = ["--workers", str(args.workers)]
    demo_tasks = len(compare.laws_for("task")) * len(compare.DEFAULT_FAULTS) * 5  # (5 seeds)
    # (name, tasks, the command, what follows its own options: a sweep's arguments of the runs)
    jobs: list[tuple[str, int, list[str], list[str]]] = [
        (
            "compare (make demo)",
            demo_tasks,
            ["-m", "vbpsmc_gym.compare", "--no-plots", *workers],
            [],
        )
    ]
    for n in args.runs:
        seeds = [str(s) for s in range((n + 1) // 2)]
        sweep = [str(HERE / "sweep.py"), "--servos", "pid", "vbpsmc", "--seeds", *seeds,
                 "--total-timesteps", str(args.total_timesteps), "--final-episodes", "0",
                 "--matrix-episodes", "0", "--force", *workers]  # fmt: skip
        runs = ["--", "--n-envs", "2", "--eval-freq", str(10 * args.total_timesteps)]
        jobs.append((f"sweep of {2 * len(seeds)} PPO runs", 2 * len(seeds), sweep, runs))
    rows = []
    with local_ray_head(args.workers) as address:
        for name, tasks, job, runs in jobs:
            out = ["--out", str(args.out / "o")]
            local = _timed([*job, *out, *runs], args.repeat)
            ray_ = [*job, *out, "--backend", "ray"]
            joined = _timed([*ray_, "--ray-address", address, *runs], args.repeat)
            own = _timed([*ray_, *runs], args.repeat)
            rows.append({"job": name, "tasks": tasks, "local_s": local, "ray_joined_s": joined,
                         "ray_own_instance_s": own})  # fmt: skip
    lines = [
        "| job | tasks | local pool [s] | Ray, running head [s] | Ray, own instance [s] "
        "| overhead per task, running head [s] |",
        "|---|---|---|---|---|---|",
    ]
    for r in rows:
        per_task = (r["ray_joined_s"] - r["local_s"]) / r["tasks"]
        lines.append(f"| {r['job']} | {r['tasks']} | {r['local_s']:.1f} | {r['ray_joined_s']:.1f} "
                     f"| {r['ray_own_instance_s']:.1f} | {per_task:+.2f} |")  # fmt: skip
    table = "\n".join(lines)
    (args.out / "timing.json").write_text(json.dumps({"rows": rows, "table": table}, indent=2))
    print(table)


if __name__ == "__main__":
    main()
