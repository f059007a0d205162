"""Reproduce the paper's experiments (Fig. 9 and Fig. 10) on the MuJoCo arm, through the env.

``python -m vbpsmc_gym.paper --out DIR`` runs, in task space with the paper's gains
(K = 80000 N/m, B = 600 N s/m, L = 100000 N/(m s), F = 80 N, H = 0.2 s, T = 1 ms):

1. point-to-point (Fig. 9): the command steps at t = 5 s from ``c - (0.2, 0)`` to
   ``c + (0.2, 0)`` m (``c`` the workspace centre) with V = 0.4, 0.8 and ∞ (∞ = PSMC, eq. 29),
   plus PID (34) for contrast;
2. tracking (Fig. 10): the paper's circle of radius 0.1 m around ``c`` with time-varying
   frequency (fastest around t = 10 s), V = 0.4 and ∞.

The command is updated at every 1 ms tick (``control_dt = 0.001``), as in the paper. It writes
``DIR/fig9.png``, ``DIR/fig10.png`` and ``DIR/paper.json`` with the measured figures.
"""

from __future__ import annotations

import argparse
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from vbpsmc_gym.envs import VBPSMCArmEnv

STEP_TIME = 5.0  # [s] the command steps at t = 5 s (paper, Section III)
STEP_DURATION = 8.0  # [s] simulated; the approach is over well before
STEP_HALF = 0.2  # [m] the step goes from c - 0.2 to c + 0.2 in x
STEP_VS = (0.4, 0.8, math.inf)
CIRCLE_DURATION = 20.0  # [s]
CIRCLE_VS = (0.4, math.inf)
# Slow phases of the circle as the paper names them (before 8 s, after 13 s); the first second
# is left out so that the start from rest does not count as tracking error.
SLOW_PHASES = ((1.0, 8.0), (13.0, 20.0))
FAST_PHASE = (8.0, 13.0)
SPEED_TOLERANCE = 0.01  # time "above V" counts speeds above V (1 + 1%)


@dataclass
class Run:
    """One recorded run at 1 kHz: time [s], command, end-effector position and velocity."""

    label: str
    V: float
    t: np.ndarray
    p_d: np.ndarray
    p: np.ndarray
    v: np.ndarray
    force: np.ndarray
    gains: dict[str, float]  # what the env's servo ran with (its config)


def circle_command(t: np.ndarray | float, c: np.ndarray) -> np.ndarray:
    """The paper's tracking command: a 0.1 m circle around ``c``, fastest around t = 10 s."""
    t = np.asarray(t, dtype=np.float64)
    w = 4.0 * np.exp(-((t - 10.0) ** 2) / 4.0) + 1.0
    x = 0.1 * np.cos(w * (np.abs(t - 10.0) - np.pi))
    y = 0.1 * np.sin(w * (t - 10.0 - np.sign(t - 10.0) * np.pi))
    return c + np.stack([x, y], axis=-1)


def _servo(V: float, pid: bool = False) -> tuple[str, dict[str, float]]:
    if pid:
        return "pid", {}
    if math.isinf(V):
        return "psmc", {}  # the paper: V = ∞ means PSMC (29)
    return "vbpsmc", {"V": V}


def run_commands(
    label: str, V: float, commands: np.ndarray, pid: bool = False, servo: str | None = None
) -> Run:
    """Drive the env's arm with one command per 1 ms tick, starting at rest at the first one.

    ``servo``: a law of ``V`` other than the paper's (``vbpsmc_strict``), at ``V``.
    """
    servo, params = _servo(V, pid) if servo is None else (servo, {"V": V})
    env = VBPSMCArmEnv(
        servo=servo,
        servo_params=params,
        control_dt=0.001,
        speed_limit=V if math.isfinite(V) else 0.4,
        record_substeps=True,
    )
    low, high = env.workspace
    env.reset(seed=0, options={"ee_pos": commands[0], "goal": commands[-1]})
    n = len(commands)
    p, v, f = np.zeros((n, 2)), np.zeros((n, 2)), np.zeros((n, 2))
    actions = 2.0 * (commands - low) / (high - low) - 1.0
    for k in range(n):
        _, _, terminated, _, info = env.step(actions[k])
        if terminated:
            raise RuntimeError(f"{label}: simulation diverged at t = {k * 1e-3:.3f} s")
        sub = info["substeps"]
        # The record holds the state at which the servo measured p(k), i.e. time k.
        p[k], v[k], f[k] = sub["ee_pos"][0], sub["ee_vel"][0], sub["force"][0]
    env.close()
    t = np.arange(n) * 1e-3
    config = env.servo.config
    gains = {k: getattr(config, k) for k in ("K", "B", "L", "F", "H", "T") if hasattr(config, k)}
    return Run(label, V, t, commands, p, v, f, gains)


def step_command(t: np.ndarray, c: np.ndarray) -> np.ndarray:
    """The paper's step command: ``c - (0.2, 0)`` before t = 5 s, ``c + (0.2, 0)`` after."""
    half = np.array([STEP_HALF, 0.0])
    return np.where((np.asarray(t) < STEP_TIME)[:, None], c - half, c + half)


def step_runs() -> list[Run]:
    """The point-to-point experiment for V = 0.4, 0.8, ∞ and PID."""
    t = np.arange(round(STEP_DURATION * 1000)) * 1e-3
    cmd = step_command(t, _centre())
    runs = [run_commands(_v_label(V), V, cmd) for V in STEP_VS]
    runs.append(run_commands("PID", math.inf, cmd, pid=True))
    return runs


def circle_runs() -> list[Run]:
    """The tracking experiment for V = 0.4 and ∞."""
    t = np.arange(round(CIRCLE_DURATION * 1000)) * 1e-3
    cmd = circle_command(t, _centre())
    return [run_commands(_v_label(V), V, cmd) for V in CIRCLE_VS]


def _centre() -> np.ndarray:
    low, high = VBPSMCArmEnv().workspace
    return (low + high) / 2.0


def _v_label(V: float) -> str:
    return "V = ∞ (PSMC)" if math.isinf(V) else f"V = {V:g} m/s"


def step_metrics(run: Run) -> dict[str, Any]:
    """Cruise speed, peak speed, time above V, overshoot and the final time constant."""
    goal = float(run.p_d[-1, 0])
    start = float(run.p_d[0, 0])
    span = goal - start
    after = run.t >= STEP_TIME
    x, speed = run.p[after, 0], np.linalg.norm(run.v[after], axis=1)
    t = run.t[after] - STEP_TIME
    out: dict[str, Any] = {
        "peak_speed": float(speed.max()),
        "overshoot_mm": float(max(0.0, x.max() - goal) * 1000.0),
        "final_error_mm": float(abs(x[-1] - goal) * 1000.0),
    }
    if math.isfinite(run.V):
        # Cruise: from a quarter of the way until the sliding phase ends, a distance of about
        # V*H before the goal (1.25 V H leaves a margin).
        cruise = (x - start > 0.25 * span) & (goal - x > 1.25 * run.V * 0.2)
        out["cruise_speed"] = float(np.median(speed[cruise]))
        out["time_above_V"] = float(np.count_nonzero(speed > run.V * (1 + SPEED_TOLERANCE)) * 1e-3)
    if run.label != "PID":  # PID oscillates: no first-order approach to fit
        out["time_constant"] = fit_time_constant(t, goal - x)
    return out


def fit_time_constant(t: np.ndarray, d: np.ndarray, hi: float = 0.02, lo: float = 2e-4) -> float:
    """First-order time constant of the final approach ``d(t) = d0 exp(-t / tau)``.

    Fits ``log d`` linearly over the samples after ``d`` first falls below ``hi`` [m] and while
    it stays above ``lo`` [m]; NaN if fewer than 10 samples qualify.
    """
    below = np.flatnonzero(d < hi)
    if len(below) == 0:
        return math.nan
    tail = np.arange(len(d)) >= below[0]
    window = tail & (d > lo) & (d < hi)
    if np.count_nonzero(window) < 10:
        return math.nan
    slope = np.polyfit(t[window], np.log(d[window]), 1)[0]
    return float(-1.0 / slope)


def circle_metrics(run: Run) -> dict[str, Any]:
    """Slow-phase tracking RMSE and fast-phase peak speed."""
    err = np.linalg.norm(run.p - run.p_d, axis=1)
    speed = np.linalg.norm(run.v, axis=1)
    slow = np.zeros(len(run.t), bool)
    for a, b in SLOW_PHASES:
        slow |= (run.t >= a) & (run.t < b)
    fast = (run.t >= FAST_PHASE[0]) & (run.t < FAST_PHASE[1])
    cmd_speed = np.linalg.norm(np.gradient(run.p_d, 1e-3, axis=0), axis=1)
    out = {
        "slow_rmse_mm": float(np.sqrt(np.mean(err[slow] ** 2)) * 1000.0),
        "fast_peak_speed": float(speed[fast].max()),
        "fast_peak_command_speed": float(cmd_speed[fast].max()),
        "fast_rmse_mm": float(np.sqrt(np.mean(err[fast] ** 2)) * 1000.0),
    }
    if math.isfinite(run.V):
        out["fast_time_above_V"] = float(
            np.count_nonzero(speed[fast] > run.V * (1 + SPEED_TOLERANCE)) * 1e-3
        )
    return out


def _colours() -> list[str]:
    return ["tab:blue", "tab:orange", "tab:green", "tab:red"]


def plot_fig9(runs: list[Run], path: Path) -> None:
    """Fig. 9: x position and x velocity against time, command in grey."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax_p, ax_v) = plt.subplots(2, 1, figsize=(6.5, 6.0), sharex=True)
    window = (runs[0].t >= 4.5) & (runs[0].t <= 7.5)
    t = runs[0].t[window]
    vd = np.gradient(runs[0].p_d[:, 0], 1e-3)
    ax_p.plot(t, runs[0].p_d[window, 0], color="0.7", lw=5, label="$p_d$")
    ax_v.plot(t, vd[window].clip(-2, 2), color="0.7", lw=5, label="$v_d$")
    for run, col in zip(runs, _colours(), strict=False):
        style = ":" if run.label == "PID" else "-"
        ax_p.plot(t, run.p[window, 0], style, color=col, label=run.label)
        ax_v.plot(t, run.v[window, 0], style, color=col, label=run.label)
    for V in STEP_VS:
        if math.isfinite(V):
            ax_v.axhline(V, color="k", lw=0.5, ls="--")
    ax_p.set_ylabel("x position [m]")
    ax_v.set_ylabel("x velocity [m/s]")
    ax_v.set_xlabel("time [s]")
    ax_v.set_ylim(-0.5, 1.6)
    ax_p.set_title("(a) position in x direction versus time (grey: $p_d$)", fontsize=9)
    ax_v.set_title("(b) velocity in x direction versus time (grey: $v_d$)", fontsize=9)
    ax_p.legend(fontsize=8, loc="lower right")
    fig.suptitle("Fig. 9 (MuJoCo arm): point-to-point reaching", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot_fig10(runs: list[Run], path: Path) -> None:
    """Fig. 10: x position, x velocity and speed against time, command in grey."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(3, 1, figsize=(6.5, 7.5), sharex=True)
    t = runs[0].t
    vd = np.gradient(runs[0].p_d, 1e-3, axis=0)
    axes[0].plot(t, runs[0].p_d[:, 0], color="0.7", lw=5, label="$p_d$")
    axes[1].plot(t, vd[:, 0], color="0.7", lw=5, label="$v_d$")
    axes[2].plot(t, np.linalg.norm(vd, axis=1), color="0.7", lw=5, label="$||v_d||$")
    for run, col in zip(runs, _colours(), strict=False):
        axes[0].plot(t, run.p[:, 0], color=col, lw=1, label=run.label)
        axes[1].plot(t, run.v[:, 0], color=col, lw=1, label=run.label)
        axes[2].plot(t, np.linalg.norm(run.v, axis=1), color=col, lw=1, label=run.label)
    axes[2].axhline(0.4, color="k", lw=0.5, ls="--")
    axes[0].set_ylabel("x position [m]")
    axes[1].set_ylabel("x velocity [m/s]")
    axes[2].set_ylabel("speed [m/s]")
    axes[2].set_xlabel("time [s]")
    axes[0].set_title("(a) position in x direction versus time (grey: $p_d$)", fontsize=9)
    axes[1].set_title("(b) velocity in x direction versus time (grey: $v_d$)", fontsize=9)
    axes[2].set_title("(c) end-effector speed (dashed: V = 0.4 m/s)", fontsize=9)
    axes[2].legend(fontsize=8, loc="upper right")
    fig.suptitle("Fig. 10 (MuJoCo arm): circle tracking", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def reproduce(out: Path) -> dict[str, Any]:
    """Run both experiments, write the figures and ``paper.json``; returns the figures."""
    out.mkdir(parents=True, exist_ok=True)
    steps, circles = step_runs(), circle_runs()
    # The gains read back from the servos that ran (the same in every PSMC/VB-PSMC run).
    gains = [r.gains for r in steps + circles if r.label != "PID"]
    if any(g != gains[0] for g in gains):
        raise RuntimeError(f"the runs' gains differ: {gains}")
    result = {
        "gains": gains[0],
        "fig9_point_to_point": {r.label: step_metrics(r) for r in steps},
        "fig10_tracking": {r.label: circle_metrics(r) for r in circles},
    }
    plot_fig9(steps, out / "fig9.png")
    plot_fig10(circles, out / "fig10.png")
    (out / "paper.json").write_text(json.dumps(result, indent=2, ensure_ascii=False))
    return result


def main(argv: list[str] | None = None) -> None:
    """Command-line entry point."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("out/paper"), help="output folder")
    args = parser.parse_args(argv)
    result = reproduce(args.out)
    print(json.dumps(result, indent=2, ensure_ascii=False))
    print(f"wrote {args.out / 'fig9.png'}, {args.out / 'fig10.png'}, {args.out / 'paper.json'}")


if __name__ == "__main__":
    main()
