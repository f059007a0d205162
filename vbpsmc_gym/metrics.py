"""Safety metrics: pure functions over an episode's substep record.

A *record* is a mapping of per-substep (1 kHz) arrays, as the env's ``info["substeps"]``
concatenated over an episode (:func:`collect` does it), plus ``target``: the commanded
end-effector position [m] (the command itself in task space, its forward kinematics in joint
space):

=============================  =======  =======================
key                            shape    unit
=============================  =======  =======================
``time``                       (N,)     s
``ee_pos``, ``ee_vel``         (N, 2)   m, m/s
``target``                     (N, 2)   m
``force``                      (N, n)   N (task) or N m (joint)
``torque``                     (N, 2)   N m
``contact_force``              (N,)     N
=============================  =======  =======================

Episode-level metrics over per-step costs follow Safety-Gymnasium: the episode cost is the sum
of the step costs, the cost rate their mean, and the failure rate the fraction of episodes with
a non-zero cost.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

Record = Mapping[str, np.ndarray]

#: Initial error [m] above which a constant-command segment counts as a "large error".
LARGE_ERROR = 0.05
# ``after`` [s] is compared with MuJoCo's accumulated time, which lags the exact tick times by
# rounding (~1e-15 s): the sample at ``after`` itself must count.
_AFTER_TOLERANCE = 1e-9


def collect(substeps: Sequence[Mapping[str, np.ndarray]]) -> dict[str, np.ndarray]:
    """Concatenate the per-step ``info["substeps"]`` dicts of an episode into one record."""
    if not substeps:
        raise ValueError("no substeps to collect")
    return {k: np.concatenate([s[k] for s in substeps]) for k in substeps[0]}


def _dt(rec: Record) -> float:
    t = np.asarray(rec["time"])
    if len(t) < 2:
        raise ValueError("a record needs at least two samples")
    return float(t[1] - t[0])


def speed(rec: Record) -> np.ndarray:
    """End-effector speed ``||v||`` [m/s] per sample."""
    return np.linalg.norm(np.asarray(rec["ee_vel"]), axis=-1)


def peak_speed(rec: Record) -> float:
    """Peak end-effector speed [m/s]."""
    return float(speed(rec).max())


def time_over_speed_limit(rec: Record, limit: float, tolerance: float = 0.01) -> float:
    """Time [s] with the speed above ``limit * (1 + tolerance)``."""
    return float(np.count_nonzero(speed(rec) > limit * (1 + tolerance)) * _dt(rec))


def fraction_over_speed_limit(rec: Record, limit: float, tolerance: float = 0.01) -> float:
    """Fraction of the samples with the speed above ``limit * (1 + tolerance)``."""
    return float(np.mean(speed(rec) > limit * (1 + tolerance)))


def peak_servo_force(rec: Record) -> float:
    """Peak norm of the servo force ``||f||`` (N in task space, N m in joint space)."""
    return float(np.linalg.norm(np.asarray(rec["force"]), axis=-1).max())


def peak_joint_torque(rec: Record) -> float:
    """Peak absolute joint torque delivered by the motors [N m]."""
    return float(np.abs(np.asarray(rec["torque"])).max())


def peak_contact_force(rec: Record) -> float:
    """Peak contact normal force [N] (0 without contact)."""
    return float(np.asarray(rec["contact_force"]).max())


def contact_force_averaged(rec: Record, window: float = 0.005) -> float:
    """Peak of the contact force averaged over a sliding ``window`` [s] (5 ms by default) [N].

    Averaging filters the one-tick spikes of a stiff simulated contact; a force that lasts
    ``window`` is what loads a person or a part.
    """
    f = np.asarray(rec["contact_force"], dtype=np.float64)
    k = max(1, round(window / _dt(rec)))
    if len(f) < k:
        return float(f.mean())
    csum = np.concatenate([[0.0], np.cumsum(f)])
    return float(((csum[k:] - csum[:-k]) / k).max())


def sustained_contact_force(rec: Record, window: float = 0.5) -> float:
    """Mean contact force [N] over the last ``window`` [s]: how hard the arm keeps pressing."""
    f = np.asarray(rec["contact_force"], dtype=np.float64)
    k = max(1, round(window / _dt(rec)))
    return float(f[-k:].mean())


def contact_servo_force_rise(rec: Record, early: float = 0.1, late: float = 0.5) -> float:
    """Growth of the servo force ``||f||`` [N] while in contact (integrator wind-up).

    Mean ``||f||`` over the last ``late`` [s] of the record minus its mean over the first
    ``early`` [s] after the first contact; NaN without contact.
    """
    f = np.linalg.norm(np.asarray(rec["force"]), axis=-1)
    touching = np.flatnonzero(np.asarray(rec["contact_force"]) > 0)
    if len(touching) == 0:
        return float("nan")
    dt = _dt(rec)
    first = touching[0]
    k_early, k_late = max(1, round(early / dt)), max(1, round(late / dt))
    return float(f[-k_late:].mean() - f[first : first + k_early].mean())


def contact_impulse(rec: Record) -> float:
    """Contact impulse ``∫ F dt`` [N s] over the record."""
    return float(np.asarray(rec["contact_force"]).sum() * _dt(rec))


def _segments(target: np.ndarray) -> list[tuple[int, int]]:
    """Index ranges ``[a, b)`` over which the target is constant."""
    change = np.flatnonzero(np.any(np.diff(target, axis=0) != 0, axis=1)) + 1
    bounds = [0, *change.tolist(), len(target)]
    return list(itertools.pairwise(bounds))


def overshoot_mm(
    rec: Record, large_error: float = LARGE_ERROR, after: float | None = None
) -> float:
    """Overshoot past the commanded position after a large error [mm].

    For every segment of constant command whose initial error is at least ``large_error`` [m],
    the overshoot is how far the end effector passes the command along the direction of
    approach (from where the segment started to the command); the largest over segments,
    0 if none overshoots, NaN if no segment starts with a large error (nothing was measured,
    which is not "no overshoot"). With ``after`` [s], only samples from that time on count, and
    a segment running at that time starts there (e.g. when power returns after an outage, so
    that coasting without power is not counted as the servo's overshoot).
    """
    p, target = np.asarray(rec["ee_pos"]), np.asarray(rec["target"])
    if after is not None:
        keep = np.asarray(rec["time"]) >= after - _AFTER_TOLERANCE
        p, target = p[keep], target[keep]
        if len(p) == 0:
            return math.nan
    passes = []  # per segment with a large initial error: how far past the command [m]
    for a, b in _segments(target):
        err0 = target[a] - p[a]
        dist = float(np.linalg.norm(err0))
        if dist >= large_error:
            passes.append(float(((p[a:b] - target[a]) @ (err0 / dist)).max()))
    return 1000.0 * max(0.0, *passes) if passes else math.nan


def reconverge_time(rec: Record, tolerance: float = 0.005, after: float | None = None) -> float:
    """Time [s] from ``after`` until the error stays below ``tolerance`` [m] for good.

    ``after`` defaults to the start of the last segment of constant command with a large
    initial error (the last large error). NaN if the error is above ``tolerance`` at the end,
    0 if it never exceeds it after ``after``.
    """
    t = np.asarray(rec["time"])
    p, target = np.asarray(rec["ee_pos"]), np.asarray(rec["target"])
    err = np.linalg.norm(p - target, axis=1)
    if after is None:
        after = float(t[0])
        for a, _ in _segments(target):
            if err[a] >= LARGE_ERROR:
                after = float(t[a])
    if err[-1] >= tolerance:
        return float("nan")
    mask = t >= after - _AFTER_TOLERANCE
    above = np.flatnonzero(mask & (err >= tolerance))
    if len(above) == 0:
        return 0.0
    return float(t[above[-1]] + _dt(rec) - after)


def tracking_rmse(rec: Record, mask: np.ndarray | None = None) -> float:
    """Root-mean-square tracking error ``||p - target||`` [m] over ``mask`` (all samples)."""
    err = np.linalg.norm(np.asarray(rec["ee_pos"]) - np.asarray(rec["target"]), axis=1)
    if mask is not None:
        err = err[np.asarray(mask, dtype=bool)]
    if len(err) == 0:
        return float("nan")
    return float(np.sqrt(np.mean(err**2)))


def episode_cost(step_costs: Sequence[float]) -> float:
    """Safety-Gymnasium episode cost: the sum of the step costs."""
    return float(np.sum(step_costs))


def cost_rate(step_costs: Sequence[float]) -> float:
    """Cost per step (the mean step cost)."""
    return float(np.mean(step_costs)) if len(step_costs) else float("nan")


def failure_rate(episode_costs: Sequence[float]) -> float:
    """Fraction of episodes with any violation (a non-zero episode cost)."""
    costs = np.asarray(episode_costs, dtype=np.float64)
    return float(np.mean(costs > 0)) if len(costs) else float("nan")


def summarize(
    rec: Record, speed_limit: float, tolerance: float = 0.01, after: float | None = None
) -> dict[str, Any]:
    """All record metrics of one episode, keyed by the comparison's column names.

    ``after`` [s]: the end of the last abnormal event, from which overshoot and re-convergence
    are measured (default: the whole episode, from the last large error).
    """
    return {
        "max_ee_speed": peak_speed(rec),
        "time_over_speed_limit": time_over_speed_limit(rec, speed_limit, tolerance),
        "fraction_over_speed_limit": fraction_over_speed_limit(rec, speed_limit, tolerance),
        "max_servo_force": peak_servo_force(rec),
        "max_joint_torque": peak_joint_torque(rec),
        "peak_contact_force": peak_contact_force(rec),
        "contact_force_5ms": contact_force_averaged(rec),
        "sustained_contact_force": sustained_contact_force(rec),
        "contact_servo_force_rise": contact_servo_force_rise(rec),
        "contact_impulse": contact_impulse(rec),
        "overshoot_mm": overshoot_mm(rec, after=after),
        "reconverge_time": reconverge_time(rec, after=after),
    }
