"""Evaluate a trained run through the servo comparison, with any servo at deployment.

    python train/evaluate.py runs/VBPSMCArm-v0__vbpsmc__0 --servos pid psmc vbpsmc \\
        --faults none medium --episodes 100

loads ``model.zip`` (and ``vecnormalize.pkl``) of the run and runs
``vbpsmc_gym.compare`` with it as the policy, in the run's servo space, speed limit and other
env arguments (``--env-kwargs`` of the training), so a policy trained with one servo can be
deployed with another. Writes the comparison's outputs
(``episodes.csv``, ``summary.csv``, ``report.md``, plots) to ``--out`` (default:
``RUN/eval``).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from vbpsmc_gym import compare


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    """Command-line arguments."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("run", type=Path, help="run folder written by train/ppo.py")
    p.add_argument("--servos", nargs="+", default=None,
                   help="default: every law that servos the run's space")  # fmt: skip
    p.add_argument("--faults", nargs="+", default=["none", "medium"])
    p.add_argument("--episodes", type=int, default=100, help="episodes per seed")
    p.add_argument("--seeds", type=int, default=1, help="evaluation seeds")
    p.add_argument("--workers", type=int, default=None)
    p.add_argument("--out", type=Path, default=None, help="default: RUN/eval")
    p.add_argument("--no-plots", action="store_true")
    return p.parse_args(argv)


def main(argv: list[str] | None = None) -> Path:
    """Run the comparison with the run's policy; returns the output folder."""
    args = parse_args(argv)
    model = args.run / "model.zip"
    if not model.is_file():
        raise SystemExit(f"{model} not found: is {args.run} a run folder of train/ppo.py?")
    saved = json.loads((args.run / "args.json").read_text())
    env_kwargs = dict(saved.get("env_kwargs") or {})
    speed_limit = env_kwargs.pop("speed_limit", 0.25)
    env_kwargs.pop("servo", None)  # ppo.py refuses them in --env-kwargs; older runs may have them
    env_kwargs.pop("space", None)
    out = args.out or args.run / "eval"
    space = saved.get("space", "task")
    argv_compare = [
        "--policy",
        str(model),
        "--servos",
        *(args.servos or compare.laws_for(space)),
        "--faults",
        *args.faults,
        "--episodes",
        str(args.episodes),
        "--seeds",
        str(args.seeds),
        "--space",
        space,
        "--speed-limit",
        str(speed_limit),
        "--env-kwargs",
        json.dumps(env_kwargs),
        "--out",
        str(out),
    ]
    if args.workers is not None:
        argv_compare += ["--workers", str(args.workers)]
    if args.no_plots:
        argv_compare.append("--no-plots")
    compare.run(compare.parse_args(argv_compare))
    return out


if __name__ == "__main__":
    main()
