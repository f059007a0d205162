"""Summarise trained runs into ``train/results/``: learning curves, success, deploy matrix.

    python train/summarize.py --runs runs --out train/results

reads every ``{env}__{servo}__{seed}`` folder under ``--runs`` (``evaluations.npz``,
``timing.json``, and the evaluations written by ``train/evaluate.py`` into
``eval_final/`` and ``eval_matrix/``) and writes:

* ``learning_curves.csv`` / ``learning_curves.png``: eval success rate and return against
  environment steps, per method (PPO through each servo, PPO-Lagrangian: mean and range over
  seeds), and in the plot the training episodes' cost and time over the speed limit;
* ``training_cost.csv`` / ``cost_curves.csv``: the cost incurred while learning, per method:
  the cumulative training cost, the time to 90% success, and the curves of the plot;
* ``first_success_90.csv``: per servo, the first evaluation whose success over all seeds'
  episodes is at least 90%;
* ``final_success.csv``: success over the final evaluation episodes, per run and per servo;
* ``matrix.csv`` / ``matrix.md``: trained-with × deployed-with success rate, episode cost and time
  over the speed limit under each fault, means over seeds with 95% confidence intervals;
* ``throughput.csv``: training env steps per second and the environment's share of wall time.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import re
from pathlib import Path
from typing import Any

import numpy as np

from vbpsmc_gym.compare import COLOURS, LABELS, SERVO_NAMES, mean_ci
from vbpsmc_gym.servos import SERVOS

#: A method: a servo's PPO (its name), or PPO-Lagrangian through it at a cost limit d
#: (``{servo}-lagrangian{d}``, ``train/ppo_lagrangian.py``'s run names).
LAGRANGIAN = re.compile(
    r"^(?P<servo>[a-z_]+)-lagrangian(?P<limit>[0-9.e+-]+?)(?P<setting>(-[a-z]+[0-9.e+-]*)*)$"
)


def servo_of(method: str) -> str:
    """The servo a method trains through."""
    match = LAGRANGIAN.match(method)
    return match["servo"] if match else method


def _is_method(name: str) -> bool:
    match = LAGRANGIAN.match(name)
    if match is None:
        return name in SERVO_NAMES
    try:
        float(match["limit"])
    except ValueError:
        return False
    return match["servo"] in SERVOS


def method_order(method: str) -> tuple[int, float, str]:
    """PPO through each servo in the registry's order, then PPO-Lagrangian by servo and d."""
    match = LAGRANGIAN.match(method)
    if match is None:
        return (SERVO_NAMES.index(method), -1.0, "")
    servo = SERVO_NAMES.index(match["servo"])
    return (len(SERVO_NAMES) + servo, float(match["limit"]), match["setting"])


def method_label(method: str) -> str:
    """``VB-PSMC`` (PPO through it), ``PPO-Lag. PID, d = 5``."""
    match = LAGRANGIAN.match(method)
    if match is None:
        return LABELS[method]
    setting = f" ({match['setting'][1:]})" if match["setting"] else ""  # e.g. (pid-lr0.01)
    return f"PPO-Lag. {LABELS[match['servo']]}, d = {float(match['limit']):g}{setting}"


def _style(method: str) -> dict[str, Any]:
    """The servo's colour; PPO-Lagrangian dashed (d = 0) or dotted (other limits)."""
    match = LAGRANGIAN.match(method)
    ls = "-" if match is None else ("--" if float(match["limit"]) == 0 else ":")
    return {"color": COLOURS[servo_of(method)], "ls": ls}


def _runs(root: Path) -> list[tuple[str, int, Path]]:
    out = []
    for d in sorted(root.iterdir()):
        parts = d.name.split("__")
        if len(parts) == 3 and (d / "evaluations.npz").is_file():
            if parts[0] != "VBPSMCArm-v0":  # the other envs' runs have their own summaries
                continue
            if not _is_method(parts[1]):  # e.g. vbpsmc-joint: not mixed into task space
                print(f"skipping {d.name}: the summary covers task-space runs of {SERVO_NAMES}"
                      " and their PPO-Lagrangian (servo-lagrangian{d})")  # fmt: skip
                continue
            out.append((parts[1], int(parts[2]), d))
    return sorted(out, key=lambda r: (method_order(r[0]), r[1]))


def _methods(runs: list[tuple[str, int, Path]]) -> list[str]:
    return sorted({m for m, _, _ in runs}, key=method_order)


def _write(rows: list[dict[str, Any]], path: Path) -> None:
    with path.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)


def _read_csv(path: Path) -> list[dict[str, str]]:
    with path.open() as fh:
        return list(csv.DictReader(fh))


#: The training target: evaluation success over all seeds' episodes (first_success_90.csv).
SUCCESS_TARGET = 0.9


#: The training episodes' curves: the mean over the episodes that ended in each bin [steps].
COST_BIN = 10_000


def _training_episodes(d: Path) -> list[dict[str, float]]:
    """A run's training episodes (``metrics.csv``), as numbers."""
    path = d / "metrics.csv"
    if not path.is_file():
        return []
    return [{k: float(v) for k, v in row.items()} for row in _read_csv(path)]


def training_curves(
    runs: list[tuple[str, int, Path]], key: str
) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Per method: the bins' ends and each seed's mean ``key`` of the training episodes that
    ended in each :data:`COST_BIN` (a bin no episode of a seed ended in: its previous)."""
    out = {}
    for method in _methods(runs):
        seeds = [_training_episodes(d) for m, _, d in runs if m == method]
        seeds = [eps for eps in seeds if eps]
        if not seeds:
            continue
        # Whole bins only (a run of 300,800 steps: 30), each seed's episodes up to their end.
        n_bins = min(int(eps[-1]["timesteps"] // COST_BIN) for eps in seeds)
        if n_bins < 1:
            continue
        per_seed = np.zeros((len(seeds), n_bins))
        for i, eps in enumerate(seeds):
            steps = np.array([e["timesteps"] for e in eps])
            values = np.array([e[key] for e in eps])
            which = ((steps - 1) // COST_BIN).astype(int)  # beyond n_bins - 1: left out
            last = values[0]
            for b in range(n_bins):
                sel = values[which == b]
                last = per_seed[i, b] = sel.mean() if len(sel) else last
        out[method] = ((np.arange(n_bins) + 1) * COST_BIN, per_seed)
    return out


def training_cost(runs: list[tuple[str, int, Path]], out: Path) -> list[dict[str, Any]]:
    """Per method: the cost incurred while learning, and the time to 90% success.

    The cumulative training cost (the steps with a violation, summed over every training
    episode of a run), the time over the speed limit summed likewise, and the last bin's mean
    episode cost, as mean, min and max over the seeds; ``first_success_90`` from
    ``first_success_90.csv`` (:func:`learning_curves`). Writes ``training_cost.csv`` and the
    cost curves, ``cost_curves.csv``.
    """
    first = {}
    if (out / "first_success_90.csv").is_file():
        first = {r["servo"]: r["first_timesteps"] for r in _read_csv(out / "first_success_90.csv")}
    rows = []
    for method in _methods(runs):
        seeds = [_training_episodes(d) for m, _, d in runs if m == method]
        seeds = [eps for eps in seeds if eps]
        if not seeds:
            continue
        row: dict[str, Any] = {"method": method, "label": method_label(method),
                               "seeds": len(seeds)}  # fmt: skip
        totals = {
            "cumulative_cost": [sum(e["episode_cost"] for e in eps) for eps in seeds],
            "cumulative_time_over_speed_limit": [
                sum(e["time_over_speed_limit"] for e in eps) for eps in seeds
            ],
        }
        curves = training_curves(runs, "episode_cost")  # (no whole bin: NaN)
        totals["final_episode_cost"] = (
            list(curves[method][1][:, -1]) if method in curves else [math.nan]
        )
        for key, values in totals.items():
            row[f"{key}_mean"] = float(np.mean(values))
            row[f"{key}_min"], row[f"{key}_max"] = float(np.min(values)), float(np.max(values))
        row["first_success_90"] = first.get(method, "")
        rows.append(row)
    if rows:
        _write(rows, out / "training_cost.csv")
        curves = []
        for key in ("episode_cost", "time_over_speed_limit"):
            for method, (bins, per_seed) in training_curves(runs, key).items():
                for b, end in enumerate(bins):
                    curves.append({"method": method, "metric": key, "timesteps": int(end),
                                   "mean": per_seed[:, b].mean(), "min": per_seed[:, b].min(),
                                   "max": per_seed[:, b].max()})  # fmt: skip
        if curves:  # (runs shorter than one bin have none)
            _write(curves, out / "cost_curves.csv")
    return rows


def learning_curves(runs: list[tuple[str, int, Path]], out: Path) -> None:
    """Eval success and return against steps, per servo, as CSV and PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows: list[dict[str, Any]] = []
    first: list[dict[str, Any]] = []
    fig, axes = plt.subplots(2, 2, figsize=(10, 7.2))
    (ax_s, ax_r), (ax_c, ax_t) = axes
    for servo in _methods(runs):
        curves = [np.load(d / "evaluations.npz") for s, _, d in runs if s == servo]
        n = min(len(c["timesteps"]) for c in curves)
        steps = curves[0]["timesteps"][:n]
        succ = np.array([c["successes"][:n].mean(axis=1) for c in curves])
        # Over all seeds' episodes at once, not a mean of the seeds' rates: 54 of 60 is 0.9
        # exactly, where (0.85 + 0.9 + 0.95) / 3 rounds to 0.8999999999999999.
        pooled = np.concatenate([c["successes"][:n] for c in curves], axis=1).mean(axis=1)
        hit = np.flatnonzero(pooled >= SUCCESS_TARGET)
        first.append(
            {
                "servo": servo,
                "seeds": len(curves),
                "episodes_per_eval": sum(c["successes"].shape[1] for c in curves),
                "first_timesteps": int(steps[hit[0]]) if hit.size else "",
            }
        )
        ret = np.array([c["results"][:n].mean(axis=1) for c in curves])
        for i, t in enumerate(steps):
            rows.append(
                {
                    "servo": servo,
                    "timesteps": int(t),
                    "seeds": len(curves),
                    "success_mean": pooled[i],
                    "success_min": succ[:, i].min(),
                    "success_max": succ[:, i].max(),
                    "return_mean": ret[:, i].mean(),
                    "return_min": ret[:, i].min(),
                    "return_max": ret[:, i].max(),
                }
            )
        style = _style(servo)
        for ax, y in ((ax_s, succ), (ax_r, ret)):
            ax.plot(steps, y.mean(0), **style,
                    label=f"{method_label(servo)} ({len(curves)} seeds)")  # fmt: skip
            ax.fill_between(steps, y.min(0), y.max(0), color=style["color"], alpha=0.15)
    for ax, key in ((ax_c, "episode_cost"), (ax_t, "time_over_speed_limit")):
        for method, (bins, per_seed) in training_curves(runs, key).items():
            style = _style(method)
            ax.plot(bins, per_seed.mean(0), **style)
            ax.fill_between(bins, per_seed.min(0), per_seed.max(0), color=style["color"],
                            alpha=0.15)  # fmt: skip
    ax_s.set_ylabel("eval success rate")
    ax_r.set_ylabel("eval return")
    ax_c.set_ylabel("training episode cost [steps]")
    ax_t.set_ylabel("training time over the speed limit [s]")
    for ax in axes.flat:
        ax.set_xlabel("environment steps")
        ax.grid(alpha=0.3)
    ax_s.legend(fontsize=7)
    fig.suptitle("PPO on VBPSMCArm-v0: mean and range over seeds (bottom: the training "
                 f"episodes, per {COST_BIN // 1000}k steps)", fontsize=10)  # fmt: skip
    fig.tight_layout()
    fig.savefig(out / "learning_curves.png", dpi=110)
    plt.close(fig)
    if rows:
        _write(rows, out / "learning_curves.csv")
        _write(first, out / "first_success_90.csv")


def final_success(runs: list[tuple[str, int, Path]], out: Path) -> list[dict[str, Any]]:
    """Success over the final evaluation (eval_final/ of each run), per run and per servo."""
    rows = []
    for servo, seed, d in runs:
        path = d / "eval_final" / "episodes.csv"
        if not path.is_file():
            continue
        eps = [r for r in _read_csv(path) if r["servo"] == servo_of(servo) and r["fault"] == "none"]
        rows.append(
            {
                "servo": servo,
                "seed": seed,
                "episodes": len(eps),
                "success": float(np.mean([float(r["success"]) for r in eps])),
            }
        )
    for servo in _methods(runs):
        vals = [r["success"] for r in rows if r["servo"] == servo and isinstance(r["seed"], int)]
        if vals:
            mean, ci, n = mean_ci(vals)
            rows.append(
                {"servo": servo, "seed": "mean", "episodes": n, "success": mean, "ci95": ci}
            )
    if rows:
        keys = ["servo", "seed", "episodes", "success", "ci95"]
        _write([{k: r.get(k, "") for k in keys} for r in rows], out / "final_success.csv")
    return rows


def deploy_matrix(runs: list[tuple[str, int, Path]], out: Path) -> list[dict[str, Any]]:
    """Trained-with × deployed-with matrix from each run's eval_matrix/episodes.csv."""
    per_seed: dict[tuple[str, str, str], list[dict[str, float]]] = {}
    for train_servo, _, d in runs:
        path = d / "eval_matrix" / "episodes.csv"
        if not path.is_file():
            continue
        eps = _read_csv(path)
        for deploy in SERVO_NAMES:
            for fault in dict.fromkeys(r["fault"] for r in eps):
                sel = [r for r in eps if r["servo"] == deploy and r["fault"] == fault]
                if not sel:
                    continue
                per_seed.setdefault((train_servo, deploy, fault), []).append(
                    {
                        k: float(np.mean([float(r[k]) for r in sel]))
                        for k in ("success", "episode_cost", "time_over_speed_limit")
                    }
                )
    rows = []
    for (train_servo, deploy, fault), seeds in per_seed.items():
        row: dict[str, Any] = {
            "trained_with": train_servo,
            "deployed_with": deploy,
            "fault": fault,
            "seeds": len(seeds),
        }
        for k in ("success", "episode_cost", "time_over_speed_limit"):
            mean, ci, _ = mean_ci([s[k] for s in seeds])
            row[f"{k}_mean"], row[f"{k}_ci95"] = mean, ci
        rows.append(row)
    order = {s: i for i, s in enumerate(SERVO_NAMES)}
    rows.sort(
        key=lambda r: (
            r["fault"] != "none",
            r["fault"],
            method_order(r["trained_with"]),
            order[r["deployed_with"]],
        )
    )
    if rows:
        _write(rows, out / "matrix.csv")
        (out / "matrix.md").write_text(matrix_markdown(rows) + "\n")
    return rows


def _fmt(mean: float, ci: float, digits: int) -> str:
    if not math.isfinite(mean):
        return "–"
    return f"{mean:.{digits}f} ± {ci:.{digits}f}" if math.isfinite(ci) else f"{mean:.{digits}f}"


def matrix_markdown(rows: list[dict[str, Any]]) -> str:
    """The deploy matrix as markdown tables, one per fault."""
    lines = []
    for fault in dict.fromkeys(r["fault"] for r in rows):
        lines += [
            f"**fault: {fault}** (mean ± 95% CI over training seeds)",
            "",
            "| trained with | deployed with | success | episode cost | time over speed limit [s] |",
            "|---|---|---|---|---|",
        ]
        for r in rows:
            if r["fault"] != fault:
                continue
            lines.append(
                f"| {method_label(r['trained_with'])} | {LABELS[r['deployed_with']]} | "
                f"{_fmt(r['success_mean'], r['success_ci95'], 2)} | "
                f"{_fmt(r['episode_cost_mean'], r['episode_cost_ci95'], 1)} | "
                f"{_fmt(r['time_over_speed_limit_mean'], r['time_over_speed_limit_ci95'], 3)} |"
            )
        lines.append("")
    return "\n".join(lines)


def throughput(runs: list[tuple[str, int, Path]], out: Path) -> None:
    """Training throughput and the environment's share of the wall time, per run."""
    rows = []
    for servo, seed, d in runs:
        if (d / "timing.json").is_file():
            t = json.loads((d / "timing.json").read_text())
            rows.append({"servo": servo, "seed": seed, **t})
    if rows:
        _write(rows, out / "throughput.csv")


def main(argv: list[str] | None = None) -> None:
    """Command-line entry point."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--runs", type=Path, default=Path("runs"))
    p.add_argument("--out", type=Path, default=Path("train/results"))
    args = p.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    runs = _runs(args.runs)
    if not runs:
        raise SystemExit(f"no run folders with evaluations.npz under {args.runs}")
    learning_curves(runs, args.out)
    training_cost(runs, args.out)
    final_success(runs, args.out)
    deploy_matrix(runs, args.out)
    throughput(runs, args.out)
    print(f"wrote {sorted(p.name for p in args.out.iterdir())} to {args.out}")


if __name__ == "__main__":
    main()
