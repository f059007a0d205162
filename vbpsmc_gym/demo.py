"""Short rollout of each servo under an over-eager policy: peak speed and force.

``python -m vbpsmc_gym.demo`` (``make step``) runs, for PID, PSMC and VB-PSMC in task space,
the paper's point-to-point step: the arm starts at ``c - (0.2, 0)`` m and the policy commands
``c + (0.2, 0)`` m at once (``c`` the workspace centre), for 3 s. It prints, per servo, the
peak end-effector speed, the time spent above the speed limit, the peak servo force, the
overshoot past the commanded position, and the episode cost (Safety-Gymnasium convention).
Every number is measured in this run on the MuJoCo arm.
"""

from __future__ import annotations

import argparse

import numpy as np

from vbpsmc_gym.envs import VBPSMCArmEnv
from vbpsmc_gym.servos import SERVOS


def step_rollout(servo: str, seconds: float = 3.0, speed_limit: float = 0.25) -> dict[str, float]:
    """Run the paper's step command with one servo; returns the measured safety figures."""
    env = VBPSMCArmEnv(servo=servo, speed_limit=speed_limit)
    low, high = env.workspace
    c = (low + high) / 2
    half_step = np.array([0.2, 0.0])
    start, goal = c - half_step, c + half_step
    env.reset(seed=0, options={"ee_pos": start, "goal": goal})
    action = 2 * (goal - low) / (high - low) - 1
    peak_speed = peak_force = overshoot = cost = 0.0
    over = 0
    for _ in range(round(seconds / env.dt)):
        _, _, terminated, _, info = env.step(action)
        peak_speed = max(peak_speed, info["ee_speed_max"])
        peak_force = max(peak_force, info["force_max"])
        overshoot = max(overshoot, info["ee_pos"][0] - goal[0])
        over += info["violations"]["speed"]
        cost += info["cost"]
        if terminated:
            break
    env.close()
    return {
        "peak_speed": peak_speed,
        "time_over_speed_limit": over * env.model.opt.timestep,
        "peak_force": peak_force,
        "overshoot_mm": 1000 * overshoot,
        "cost": cost,
        "final_error_mm": 1000 * info["distance"],
    }


def main(argv: list[str] | None = None) -> None:
    """Print the table of measured safety figures, one row per servo."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=3.0)
    parser.add_argument("--speed-limit", type=float, default=0.25)
    args = parser.parse_args(argv)
    print(
        f"Paper's step of 0.4 m, commanded at once, speed limit {args.speed_limit} m/s, "
        "F = 80 N (task space)"
    )
    print(
        f"{'servo':8} {'peak speed':>11} {'t > limit':>10} {'peak force':>11} "
        f"{'overshoot':>10} {'cost':>5} {'final err':>10}"
    )
    for servo in SERVOS:
        r = step_rollout(servo, args.seconds, args.speed_limit)
        print(
            f"{servo:8} {r['peak_speed']:9.3f}m/s {r['time_over_speed_limit']:9.3f}s "
            f"{r['peak_force']:10.1f}N {r['overshoot_mm']:8.2f}mm {r['cost']:5.0f} "
            f"{r['final_error_mm']:8.2f}mm"
        )


if __name__ == "__main__":
    main()
