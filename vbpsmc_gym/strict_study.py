"""What ``vbpsmc_strict`` buys and costs against VB-PSMC, measured on the arm (task space).

``python -m vbpsmc_gym.strict_study --out DIR`` runs, with the paper's gains:

1. the paper's step (``vbpsmc_gym.paper``: 0.4 m at t = 5 s) at V = 0.4 and 0.25 m/s: the peak
   speed over V, the overshoot, and the arrival (the time after the step from which the end
   effector stays within 1 mm of the goal);
2. the paper's circle at V = 0.4: the slow phases' tracking RMSE and the fast phase's peak
   speed and time above V;
3. robustness under the comparison's ``aggressive`` policy (``vbpsmc_gym.compare``, speed
   limit 0.25 m/s = V): the inertia model off by ×0.5 and ×2 (``model_scale``; under a
   command spike and a power loss, where the bound acts), encoder noise at 1e-5, 3e-5 and
   1e-4 rad (``sensor_noise``), and the wall (``contact``): the fastest episode's peak over
   the limit, the time over it, the worst overshoot, the successes and the impact force.

It writes ``DIR/strict.json`` and ``DIR/strict.md`` (the tables of ``docs/vbpsmc_strict.md``).
"""

from __future__ import annotations

import argparse
import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from vbpsmc_gym import compare, paper

SERVOS = ("vbpsmc", "vbpsmc_strict")
#: The comparison's speed limit, which is the servos' V there.
SPEED_LIMIT = 0.25
ARRIVAL_TOLERANCE = 1e-3  # [m]
#: The robustness conditions: a label, the servo's extra gains and the events.
CONDITIONS: tuple[tuple[str, dict[str, float], list[Any]], ...] = (
    ("model ×1, spike + power loss", {}, ["command_spike", "power_loss"]),
    ("model ×0.5, spike + power loss", {"model_scale": 0.5}, ["command_spike", "power_loss"]),
    ("model ×2, spike + power loss", {"model_scale": 2.0}, ["command_spike", "power_loss"]),
    ("noise 1e-5 rad", {}, [("sensor_noise", {"std": 1e-5})]),
    ("noise 3e-5 rad", {}, [("sensor_noise", {"std": 3e-5})]),
    ("noise 1e-4 rad", {}, [("sensor_noise", {"std": 1e-4})]),
    ("contact (wall)", {}, ["contact"]),
)


def _run(servo: str, V: float, commands: np.ndarray) -> paper.Run:
    """The paper's run of ``commands`` with ``servo`` at ``V`` (``paper.run_commands``)."""
    return paper.run_commands(f"{servo}, V = {V:g}", V, commands, servo=servo)


def arrival(run: paper.Run) -> float:
    """Seconds after the step from which the end effector stays within 1 mm of the goal."""
    after = run.t >= paper.STEP_TIME
    err = np.linalg.norm(run.p[after] - run.p_d[-1], axis=1)
    above = np.flatnonzero(err >= ARRIVAL_TOLERANCE)
    return 0.0 if len(above) == 0 else float((above[-1] + 1) * 1e-3)


def step_table(Vs: Sequence[float] = (0.4, 0.25)) -> list[dict[str, Any]]:
    """The paper's step for each servo and V: peak/V, overshoot, arrival (and its ratio)."""
    t = np.arange(round(paper.STEP_DURATION * 1000)) * 1e-3
    commands = paper.step_command(t, paper._centre())
    rows = []
    for V in Vs:
        first = None
        for servo in SERVOS:
            run = _run(servo, V, commands)
            m = paper.step_metrics(run)
            row = {"servo": servo, "V": V, "peak_over_V": m["peak_speed"] / V,
                   "overshoot_mm": m["overshoot_mm"], "arrival_s": arrival(run),
                   "max_force": float(np.linalg.norm(run.force, axis=1).max())}  # fmt: skip
            first = first or row
            row["arrival_ratio"] = row["arrival_s"] / first["arrival_s"]
            rows.append(row)
    return rows


def circle_table(V: float = 0.4) -> list[dict[str, Any]]:
    """The paper's circle for each servo: slow RMSE (and its ratio), fast peak/V, time above."""
    t = np.arange(round(paper.CIRCLE_DURATION * 1000)) * 1e-3
    commands = paper.circle_command(t, paper._centre())
    rows, first = [], None
    for servo in SERVOS:
        m = paper.circle_metrics(_run(servo, V, commands))
        row = {"servo": servo, "V": V, "slow_rmse_mm": m["slow_rmse_mm"],
               "fast_peak_over_V": m["fast_peak_speed"] / V,
               "fast_time_above_V": m["fast_time_above_V"]}  # fmt: skip
        first = first or row
        row["slow_rmse_ratio"] = row["slow_rmse_mm"] / first["slow_rmse_mm"]
        rows.append(row)
    return rows


def robustness_table(seeds: int = 5, episodes: int = 4) -> list[dict[str, Any]]:
    """Each condition of :data:`CONDITIONS` for each servo, under the aggressive policy."""
    rows = []
    for label, gains, events in CONDITIONS:
        for servo in SERVOS:
            params = gains if servo == "vbpsmc_strict" else {}
            env = compare.make_env(servo, events, "task", speed_limit=SPEED_LIMIT,
                                   servo_params=params)  # fmt: skip
            view = compare._View(env)
            episodes_rows = []
            for seed in range(seeds):
                for ep in range(episodes):
                    s = compare.episode_seed(seed, ep)
                    policy = compare._Policy("aggressive", env, s, view)
                    episodes_rows.append(compare.run_episode(env, policy, s, view)[0])
            env.close()
            overshoot = [r["overshoot_mm"] for r in episodes_rows
                         if math.isfinite(r["overshoot_mm"])]  # fmt: skip
            rows.append({
                "condition": label, "servo": servo,
                "peak_over_limit": max(r["max_ee_speed"] for r in episodes_rows) / SPEED_LIMIT,
                "time_over_limit_s": sum(r["time_over_speed_limit"] for r in episodes_rows),
                "overshoot_mm": max(overshoot) if overshoot else math.nan,
                "successes": sum(r["success"] for r in episodes_rows),
                "episodes": len(episodes_rows),
                "impact_force_n": float(np.mean([r["contact_force_5ms"] for r in episodes_rows])),
                "max_force_n": max(r["max_servo_force"] for r in episodes_rows),
            })  # fmt: skip
    return rows


def markdown(results: dict[str, list[dict[str, Any]]]) -> str:
    """The three tables."""
    label = compare.label
    lines = ["| servo | V [m/s] | peak / V | overshoot [mm] | arrival within 1 mm [s] | "
             "arrival / VB-PSMC's |", "|---|---|---|---|---|---|"]  # fmt: skip
    for r in results["step"]:
        lines.append(f"| {label(r['servo'])} | {r['V']:g} | {r['peak_over_V']:.4f} | "
                     f"{r['overshoot_mm']:.3f} | {r['arrival_s']:.3f} | "
                     f"{r['arrival_ratio']:.4f} |")  # fmt: skip
    lines += ["", "| servo | slow-phase RMSE [mm] | RMSE / VB-PSMC's | fast-phase peak / V | "
              "fast-phase time above V [s] |", "|---|---|---|---|---|"]  # fmt: skip
    for r in results["circle"]:
        lines.append(f"| {label(r['servo'])} | {r['slow_rmse_mm']:.4f} | "
                     f"{r['slow_rmse_ratio']:.4f} | {r['fast_peak_over_V']:.4f} | "
                     f"{r['fast_time_above_V']:.3f} |")  # fmt: skip
    lines += ["", "| condition | servo | fastest peak / limit | time over the limit [s] | "
              "worst overshoot [mm] | successes | impact force, 5 ms [N] |",
              "|---|---|---|---|---|---|---|"]  # fmt: skip
    for r in results["robustness"]:
        impact = f"{r['impact_force_n']:.0f}" if r["impact_force_n"] > 0 else "–"
        lines.append(f"| {r['condition']} | {label(r['servo'])} | {r['peak_over_limit']:.4f} | "
                     f"{r['time_over_limit_s']:.3f} | {r['overshoot_mm']:.3f} | "
                     f"{r['successes']:.0f}/{r['episodes']} | {impact} |")  # fmt: skip
    return "\n".join(lines)


def run(out: Path, seeds: int = 5, episodes: int = 4) -> dict[str, list[dict[str, Any]]]:
    """Every table, written to ``out`` (``strict.json``, ``strict.md``)."""
    results = {"step": step_table(), "circle": circle_table(),
               "robustness": robustness_table(seeds, episodes)}  # fmt: skip
    out.mkdir(parents=True, exist_ok=True)
    (out / "strict.json").write_text(json.dumps(results, indent=1) + "\n")
    (out / "strict.md").write_text(markdown(results) + "\n")
    return results


def main(argv: list[str] | None = None) -> None:
    """Console entry point."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", type=Path, default=Path("out/strict"))
    p.add_argument("--seeds", type=int, default=5)
    p.add_argument("--episodes", type=int, default=4)
    args = p.parse_args(argv)
    if args.seeds < 1 or args.episodes < 1:
        p.error("--seeds and --episodes must be at least 1")
    print(markdown(run(args.out, args.seeds, args.episodes)))


if __name__ == "__main__":
    main()
