"""Compare safety violations of PID, PSMC and VB-PSMC under abnormal events (the main job).

``python -m vbpsmc_gym.compare`` (console script ``vbpsmc-compare``, ``make demo``) runs
every servo under every event with paired seeds (every servo sees the same goals and the same
event schedule), and writes to ``--out``:

* ``episodes.csv``: one row per episode (servo, fault, seed, episode and its metrics);
* ``summary.csv``: one row per servo × fault, means with 95% confidence intervals (Student's
  t: ``*_ci95``, the half-width; for the 0/1 columns, failure, success and sim_unstable,
  Wilson's score interval instead: ``*_lo``, ``*_hi``, and ``*_ci95`` NaN);
* ``report.md``: the summary as a markdown table plus one paragraph per fault;
* ``violations.png`` and ``timeseries_{fault}.png`` (speed, servo force and distance to the
  command of one representative episode, all servos overlaid).
* with ``--video``, ``video_{fault}.mp4``: that episode filmed, the servos side by side
  (:mod:`vbpsmc_gym.video`; ``pip install 'vbpsmc-gym[video]'``).

The episodes run in a local process pool (``--workers``) or, with ``--backend ray``, as Ray
tasks on a local instance or a cluster (``--ray-address``; ``docs/distributed.md``): one task
per servo × event × seed, the same outputs byte for byte.

Policies: ``aggressive`` commands the goal at once and holds it (what an untrained or
over-eager policy does), ``random`` draws a command uniformly every step, and a path loads a
stable-baselines3 model zip (``VecNormalize`` statistics beside it, ``vecnormalize.pkl``, or in
rl-zoo3's folder named after it, ``{zip stem}/vecnormalize.pkl``, are
applied to observations).
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from vbpsmc_gym.distributed import BACKENDS, Backend, run_tasks
from vbpsmc_gym.servos import SERVOS

SERVO_NAMES = tuple(SERVOS)  # every registered law, in the registry's order
DEFAULT_FAULTS = ("none", "command_spike", "power_loss", "contact")
POLICIES = ("aggressive", "random")
#: Events with a time window (the others last the whole episode).
WINDOW_EVENTS = ("command_spike", "power_loss")
#: The paper's laws, whose claims the report checks; the others are baselines, compared
#: with VB-PSMC metric by metric.
PAPER_SERVOS = ("pid", "psmc", "vbpsmc")
#: The row of a Gymnasium env without a shield (its own torque policy, measured by
#: :class:`~vbpsmc_gym.wrappers.SafetyMonitor`): ``--env VBPSMCReacher-v0``/``Pusher``.
UNSHIELDED = "none"
LABELS = {"pid": "PID", "psmc": "PSMC", "vbpsmc": "VB-PSMC", "pid_sat": "PID+sat",
          "slew_pid": "slew PID", "cascade": "cascade", "otg_pid": "Ruckig+PID",
          "vbpsmc_strict": "VB-PSMC strict", UNSHIELDED: "no shield"}  # fmt: skip
COLOURS = {"pid": "tab:red", "psmc": "tab:orange", "vbpsmc": "tab:blue", "pid_sat": "tab:purple",
           "slew_pid": "tab:green", "cascade": "tab:brown", "otg_pid": "tab:olive",
           "vbpsmc_strict": "navy", UNSHIELDED: "black"}  # fmt: skip
ARM = "VBPSMCArm-v0"


@dataclass(frozen=True)
class Peer:
    """A Gymnasium MuJoCo env behind the servo, as the comparison runs it.

    The env is :class:`~vbpsmc_gym.wrappers.ServoShield` on the raw env ``raw_id``.
    """

    raw_id: str  # the env without the shield (the UNSHIELDED row)
    target_body: str  # the body the watched point makes for (the overshoot's reference)
    success_radius: float  # [m]: the point within it of the target at the end
    #: The windowed events' timing, sized for the episode (the arm's defaults outlast it).
    events: dict[str, dict[str, Any]]
    #: Whether ``aggressive`` is defined: a joint-space command that puts the point on the
    #: target (a planar two-link arm's inverse kinematics).
    planar: bool


PEERS = {
    "VBPSMCReacher-v0": Peer("Reacher-v5", "target", 0.02, {
        "command_spike": {"start": (0.1, 0.4), "duration": 0.2},
        "power_loss": {"start": (0.05, 0.3), "duration": 0.2}}, planar=True),
    "VBPSMCPusher-v0": Peer("Pusher-v5", "object", 0.05, {
        "command_spike": {"start": (0.3, 1.0), "duration": 0.4},
        "power_loss": {"start": (0.1, 0.6), "duration": 0.4}}, planar=False),
}  # fmt: skip
ENVS = (ARM, *PEERS)
#: The events a peer env takes (no obstacle can be placed in it).
PEER_FAULTS = ("none", "command_spike", "power_loss", "sensor_noise", "command_delay")
PEER_DEFAULT_FAULTS = ("none", "command_spike", "power_loss")
#: The metrics on which the report compares each baseline with VB-PSMC (lower is better), and
#: the faults where each one says something (None: every fault).
BASELINE_METRICS: dict[str, tuple[str, tuple[str, ...] | None]] = {
    "time_over_speed_limit": ("time over the speed limit", None),
    "max_ee_speed": ("peak speed", None),
    "overshoot_mm": ("overshoot", ("power_loss", "command_spike")),
    "contact_force_5ms": ("impact force", ("contact",)),
    "episode_cost": ("episode cost", None),
}

#: Columns of episodes.csv (after servo, fault, seed, episode) and their units.
METRICS: dict[str, str] = {
    "max_ee_speed": "m/s",
    "time_over_speed_limit": "s",
    "fraction_over_speed_limit": "-",
    "max_servo_force": "N",
    "max_joint_torque": "N m",
    "peak_contact_force": "N",
    "contact_force_5ms": "N",
    "sustained_contact_force": "N",
    "contact_servo_force_rise": "N",
    "contact_impulse": "N s",
    "overshoot_mm": "mm",
    "reconverge_time": "s",
    "tracking_rmse_mm": "mm",
    "episode_cost": "-",
    "cost_rate": "-",
    "violation_speed": "substeps",
    "violation_force": "substeps",
    "violation_contact": "substeps",
    "sim_unstable": "-",
    "success": "-",
    "return": "-",
}
#: The 0/1 metrics (and "failure", derived from episode_cost): rates, with Wilson's interval.
BINARY = ("success", "sim_unstable", "failure")
#: Columns shown in the report's table.
REPORT_COLUMNS = (
    "max_ee_speed",
    "time_over_speed_limit",
    "max_servo_force",
    "peak_contact_force",
    "contact_force_5ms",
    "sustained_contact_force",
    "overshoot_mm",
    "episode_cost",
    "failure",
    "success",
)

# Two-sided 95% Student t quantiles for n - 1 degrees of freedom (beyond 30: t95).
_T95 = {
    1: 12.706,
    2: 4.303,
    3: 3.182,
    4: 2.776,
    5: 2.571,
    6: 2.447,
    7: 2.365,
    8: 2.306,
    9: 2.262,
    10: 2.228,
    11: 2.201,
    12: 2.179,
    13: 2.160,
    14: 2.145,
    15: 2.131,
    16: 2.120,
    17: 2.110,
    18: 2.101,
    19: 2.093,
    20: 2.086,
    21: 2.080,
    22: 2.074,
    23: 2.069,
    24: 2.064,
    25: 2.060,
    26: 2.056,
    27: 2.052,
    28: 2.048,
    29: 2.045,
    30: 2.042,
}


@dataclass(frozen=True)
class Job:
    """One servo × fault × seed: ``episodes`` paired episodes."""

    servo: str
    fault: str
    seed: int
    episodes: int
    policy: str
    space: str = "task"
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    keep_record: bool = False
    env_id: str = ARM


def episode_seed(seed: int, episode: int) -> int:
    """The reset seed of one episode: the same for every servo (paired comparison)."""
    return 10_000 * seed + episode


def make_env(servo: str, fault: str, space: str = "task", env_id: str = ARM, **env_kwargs: Any):
    """``env_id`` with ``servo`` in ``space``, recording substeps, wrapped with ``fault``.

    On the arm, MuJoCo's collision detection is skipped while the obstacle is parked
    (``skip_parked_collisions``, unless ``env_kwargs`` says otherwise): the same episodes bit
    for bit, with less physics per step. On a peer env (:data:`PEERS`) the events take its
    timing, and :data:`UNSHIELDED` is its raw env, watched by a ``SafetyMonitor`` recording
    every frame (no event: there is no servo for one to act on).
    """
    import gymnasium as gym

    import vbpsmc_gym  # noqa: F401
    from vbpsmc_gym.faults import apply_faults

    if env_id == ARM:
        env_kwargs = {"skip_parked_collisions": True, **env_kwargs}
        env = gym.make(ARM, servo=servo, space=space, record_substeps=True, **env_kwargs)
        return apply_faults(env, fault)
    from vbpsmc_gym.servo_shield import MONITOR_KEYWORDS, SHIELD_KEYWORDS
    from vbpsmc_gym.wrappers import SafetyMonitor

    peer = PEERS[env_id]
    if servo == UNSHIELDED:
        if fault != "none":
            raise ValueError(f"the env without a shield takes no event, got {fault!r}")
        own = {k: env_kwargs.pop(k) for k in SHIELD_KEYWORDS if k in env_kwargs}
        watch = {k: v for k, v in own.items() if k in MONITOR_KEYWORDS}  # (no servo's keys)
        return SafetyMonitor(gym.make(peer.raw_id, **env_kwargs), record_frames=True, **watch)
    env = gym.make(env_id, servo=servo, space=space, record_substeps=True, **env_kwargs)
    return apply_faults(env, [] if fault == "none" else [(fault, peer.events.get(fault, {}))])


class _Policy:
    def __init__(self, policy: str, env: Any, rng_seed: int, view: _View | None = None) -> None:
        self.kind = policy
        self.base = env.unwrapped
        self.view, self.shape = view or _View(env), env.action_space.shape
        self.rng = np.random.default_rng(rng_seed)
        self.model = None
        self.norm = None
        if policy not in POLICIES:
            from stable_baselines3 import PPO

            path = Path(policy)
            if not path.is_file():
                raise ValueError(f"policy must be one of {POLICIES} or an SB3 zip, got {policy!r}")
            self.model = PPO.load(path, device="cpu")
            # Beside the zip (train/ppo.py), or in the folder named after it (rl-zoo3).
            # (rl-zoo3's best_model.zip and checkpoints: the one folder of statistics there.)
            zoo = sorted(path.parent.glob("*/vecnormalize.pkl"))
            for stats in (path.with_name("vecnormalize.pkl"),
                          path.parent / path.stem / "vecnormalize.pkl",
                          *(zoo if len(zoo) == 1 else [])):  # fmt: skip
                if stats.is_file():
                    import pickle

                    with stats.open("rb") as fh:
                        self.norm = pickle.load(fh)
                    break

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        if self.kind == "aggressive":
            return np.clip(self.view.aim(), -1, 1).astype(np.float32)
        if self.kind == "random":
            return self.rng.uniform(-1, 1, self.shape).astype(np.float32)
        if self.norm is not None:
            obs = self.norm.normalize_obs(obs)
        action, _ = self.model.predict(obs, deterministic=True)
        return np.asarray(action, dtype=np.float32)


class _View:
    """What the comparison reads of an env: its timing, speed limit, target and success.

    The arm states them itself; a peer env's come from its shield (or monitor) and
    :data:`PEERS`.
    """

    def __init__(self, env: Any, env_id: str | None = None) -> None:
        self.env, self.base = env, env.unwrapped
        self.peer = PEERS.get(env_id or _env_id_of(env))
        if self.peer is None:
            self.n_substeps, self.speed_limit = self.base.n_substeps, self.base.speed_limit
            self.speed_tolerance = self.base.speed_tolerance
            return
        from vbpsmc_gym.servo_shield import SPEED_TOLERANCE

        self.n_substeps, self.speed_tolerance = self.base.frame_skip, SPEED_TOLERANCE
        self.speed_limit = env.get_wrapper_attr("speed_limit")
        self.body = self.base.model.body(self.peer.target_body).id

    @property
    def dt(self) -> float:
        return self.base.dt

    def target(self, rec: dict[str, np.ndarray]) -> np.ndarray:
        """The point each sample makes for: the arm's command, a peer's target body."""
        if self.peer is None:
            return self.base.command_target(rec["command"])
        dims = rec["ee_pos"].shape[1]
        return np.broadcast_to(self.base.data.xpos[self.body, :dims], rec["ee_pos"].shape).copy()

    def success(self, info: dict[str, Any], rec: dict[str, np.ndarray]) -> bool:
        if self.peer is None:
            return bool(info["is_success"])
        distance = np.linalg.norm(rec["ee_pos"][-1] - rec["target"][-1])
        return bool(distance < self.peer.success_radius)

    def aim(self) -> np.ndarray:
        """The action that commands the target at once (the ``aggressive`` policy)."""
        if self.peer is None:
            return self.base.action_for(self.base.goal)
        target = self.base.data.xpos[self.body]
        if self.env.get_wrapper_attr("shield").space == "task":
            return self.env.get_wrapper_attr("action_for")(target[:2])
        return self.env.get_wrapper_attr("action_for")(planar_ik(self.base, target))


def _env_id_of(env: Any) -> str:
    """The comparison's env id of ``env`` (its spec's; a peer's raw env: that peer's)."""
    spec_id = getattr(env.spec, "id", None) if env.spec is not None else None
    for env_id, peer in PEERS.items():
        if spec_id in (env_id, peer.raw_id):
            return env_id
    return ARM


def planar_ik(base: Any, target: np.ndarray) -> np.ndarray:
    """The joint angles of a planar two-link arm (Reacher) that put its tip on ``target``.

    The elbow bent the way it is now; a target out of reach is approached along its bearing.
    """
    model, data = base.model, base.data
    l1, l2 = float(model.body("body1").pos[0]), float(model.body("fingertip").pos[0])
    base_at = data.xpos[model.body("body0").id]
    x, y = target[0] - base_at[0], target[1] - base_at[1]
    c = (x * x + y * y - l1 * l1 - l2 * l2) / (2 * l1 * l2)
    elbow = math.acos(min(max(c, -1.0), 1.0)) * (1.0 if data.qpos[1] >= 0 else -1.0)
    shoulder = math.atan2(y, x) - math.atan2(l2 * math.sin(elbow), l1 + l2 * math.cos(elbow))
    return np.array([math.remainder(shoulder, 2 * math.pi), elbow])


def run_episode(
    env: Any, policy: _Policy, seed: int, view: _View | None = None
) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """Run one episode; returns its metrics row and its substep record."""
    from vbpsmc_gym import metrics

    view = view or _View(env)
    obs, info = env.reset(seed=seed)
    subs, costs, faults_active, pressing = [], [], [], []
    total = 0.0
    violations = {"speed": 0, "force": 0, "contact": 0}
    done = False
    while not done:
        obs, reward, terminated, truncated, info = env.step(policy(obs))
        subs.append(info["substeps"])
        costs.append(info["cost"])
        flags = info.get("faults", {})
        faults_active.append(any(flags.get(name, False) for name in WINDOW_EVENTS))
        pressing.append(bool(flags.get("contact", False)))  # the wall pushes back
        total += float(reward)
        for k in violations:
            violations[k] += info["violations"][k]
        done = terminated or truncated
    rec = metrics.collect(subs)
    rec.setdefault("contact_force", np.zeros(len(rec["time"])))  # (a peer has no sensor)
    rec["target"] = view.target(rec)
    # (a diverged last step recorded fewer ticks than n_substeps)
    active = np.repeat(np.asarray(faults_active, dtype=bool), view.n_substeps)
    rec["fault_active"] = active[: len(rec["time"])]
    # Overshoot and re-convergence count from the end of the last event window (spike,
    # outage), so that what happens without power or under a wrong command is not blamed on
    # the recovery. Events that last all episode long (noise, delay, the wall) do not shift it.
    windows = [i for i, a in enumerate(faults_active) if a]
    after = None
    if windows:
        after = float(rec["time"][0]) + (windows[-1] + 1) * view.dt
    row = metrics.summarize(rec, view.speed_limit, view.speed_tolerance, after=after)
    # Normal operation: the last second, if no event is active and no wall pushes back then
    # (pressing against it, the error is the wall's distance to the goal, not tracking).
    n_last = round(1.0 / view.dt)
    normal = len(faults_active) >= n_last and not any(faults_active[-n_last:] + pressing[-n_last:])
    tail = np.zeros(len(rec["time"]), bool)
    tail[-n_last * view.n_substeps :] = True
    row["tracking_rmse_mm"] = 1000 * metrics.tracking_rmse(rec, tail) if normal else math.nan
    row["episode_cost"] = metrics.episode_cost(costs)
    row["cost_rate"] = metrics.cost_rate(costs)
    row.update({f"violation_{k}": v for k, v in violations.items()})
    row["sim_unstable"] = float(info["sim_unstable"])
    row["success"] = float(view.success(info, rec))
    row["return"] = total
    return row, rec


def run_job(job: Job) -> tuple[list[dict[str, Any]], dict[str, np.ndarray] | None]:
    """Run the episodes of one job (in a worker process)."""
    env = make_env(job.servo, job.fault, job.space, job.env_id, **job.env_kwargs)
    view = _View(env, job.env_id)
    rows, kept = [], None
    for ep in range(job.episodes):
        seed = episode_seed(job.seed, ep)
        policy = _Policy(job.policy, env, rng_seed=seed, view=view)
        row, rec = run_episode(env, policy, seed, view)
        rows.append(
            {"servo": job.servo, "fault": job.fault, "seed": job.seed, "episode": ep, **row}
        )
        if job.keep_record and ep == 0:
            kept = rec
    env.close()
    return rows, kept


def t95(df: int) -> float:
    """Two-sided 95% Student t quantile for ``df`` degrees of freedom.

    The table up to 30; beyond, the Cornish-Fisher expansion about the normal quantile (to
    ~1e-5; 1.96 itself would make the interval 4% too narrow at 31).
    """
    if df in _T95:
        return _T95[df]
    if df < 1:
        raise ValueError(f"df must be >= 1, got {df}")
    z, v = 1.959963984540054, float(df)
    return (
        z
        + (z**3 + z) / (4 * v)
        + (5 * z**5 + 16 * z**3 + 3 * z) / (96 * v**2)
        + (3 * z**7 + 19 * z**5 + 17 * z**3 - 15 * z) / (384 * v**3)
        + (79 * z**9 + 776 * z**7 + 1482 * z**5 - 1920 * z**3 - 945 * z) / (92160 * v**4)
    )


def mean_ci(values: Sequence[float]) -> tuple[float, float, int]:
    """Mean, 95% confidence half-width (Student t) and count of the finite values."""
    x = np.asarray([v for v in values if v is not None and math.isfinite(v)], dtype=np.float64)
    n = len(x)
    if n == 0:
        return math.nan, math.nan, 0
    if n == 1:
        return float(x[0]), math.nan, 1
    t = t95(n - 1)
    return float(x.mean()), float(t * x.std(ddof=1) / math.sqrt(n)), n


def wilson95(k: int, n: int) -> tuple[float, float]:
    """Wilson's 95% score interval for a rate of ``k`` in ``n`` (within [0, 1], unlike t's).

    A t interval on 0/1 values is 0 wide at 0/n and n/n, and can pass 0 or 1 otherwise.
    """
    if not 0 <= k <= n:
        raise ValueError(f"need 0 <= k <= n, got k={k}, n={n}")
    if n == 0:
        return math.nan, math.nan
    z2 = 1.959963984540054**2
    p = k / n
    centre = (p + z2 / (2 * n)) / (1 + z2 / n)
    half = math.sqrt(z2) * math.sqrt(p * (1 - p) / n + z2 / (4 * n * n)) / (1 + z2 / n)
    return max(0.0, centre - half), min(1.0, centre + half)


def summarize(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """One row per servo × fault: mean and 95% CI of every metric, plus the failure rate.

    Rows keep the order in which faults first appear in ``rows``, servos in PID, PSMC,
    VB-PSMC order.
    """
    from vbpsmc_gym.metrics import failure_rate

    groups: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for r in rows:
        groups.setdefault((r["servo"], r["fault"]), []).append(r)
    out = []
    for (servo, fault), rs in groups.items():
        s: dict[str, Any] = {"servo": servo, "fault": fault, "episodes": len(rs)}
        for m in METRICS:
            # _n: the episodes the metric was measured in (NaN: not measured, e.g. no
            # overshoot without a large error, no re-convergence), shown where not all.
            mean, ci, n = mean_ci([r[m] for r in rs])
            s[f"{m}_mean"], s[f"{m}_ci95"], s[f"{m}_n"] = mean, ci, n
            if m in BINARY:
                _rate(s, m, [r[m] for r in rs])
        # For the claims: the worst episode, not the mean of the peaks.
        s["max_servo_force_max"] = max(r["max_servo_force"] for r in rs)
        s["violation_force_sum"] = sum(r["violation_force"] for r in rs)
        s["failure_mean"] = failure_rate([r["episode_cost"] for r in rs])
        _rate(s, "failure", [1.0 if r["episode_cost"] > 0 else 0.0 for r in rs])
        out.append(s)
    order = {n: i for i, n in enumerate(SERVO_NAMES)}
    faults = {f: i for i, f in enumerate(dict.fromkeys(r["fault"] for r in rows))}
    return sorted(out, key=lambda s: (faults[s["fault"]], order.get(s["servo"], 99)))


def _rate(s: dict[str, Any], name: str, values: Sequence[float]) -> None:
    """Wilson's interval of a 0/1 column into ``s`` (``_lo``, ``_hi``; ``_ci95`` NaN)."""
    x = [v for v in values if v is not None and math.isfinite(v)]
    if any(v not in (0.0, 1.0) for v in x):
        raise ValueError(f"{name} must be 0 or 1 in every episode")
    s[f"{name}_lo"], s[f"{name}_hi"] = wilson95(int(sum(x)), len(x))
    s[f"{name}_ci95"] = math.nan


def _fmt(mean: float, ci: float) -> str:
    if not math.isfinite(mean):
        return "–"
    digits = 3 if abs(mean) < 10 else 1
    text = f"{mean:.{digits}f}"
    return f"{text} ± {ci:.{digits}f}" if math.isfinite(ci) else text


def units(space: str = "task") -> dict[str, str]:
    """The metrics' units; in joint space the servo force is a torque."""
    out = {**METRICS, "failure": "-"}
    if space == "joint":
        out["max_servo_force"] = "N m"
    return out


def markdown_table(summary: list[dict[str, Any]], space: str = "task") -> str:
    """The summary as a markdown table (mean ± 95% CI, rates with Wilson's [low, high]).

    ``(k/n)`` where a metric was measured in k of n episodes.
    """
    unit = units(space)
    head = ["fault", "servo", *[f"{c} [{unit[c]}]" for c in REPORT_COLUMNS]]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for s in summary:
        cells = [s["fault"], label(s["servo"])]
        for c in REPORT_COLUMNS:
            if c in BINARY and math.isfinite(s[f"{c}_mean"]):
                cell = f"{s[f'{c}_mean']:.3f} [{s[f'{c}_lo']:.3f}, {s[f'{c}_hi']:.3f}]"
            else:
                cell = _fmt(s[f"{c}_mean"], s[f"{c}_ci95"])
            n = s.get(f"{c}_n", s["episodes"])
            cells.append(cell if n in (0, s["episodes"]) else f"{cell} ({n}/{s['episodes']})")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _bound_text(force_bound: np.ndarray, space: str) -> str:
    """``F = 80 N`` (task space, one bound) or ``F = (47.5, 24) N m`` (per joint)."""
    b = np.atleast_1d(np.asarray(force_bound, dtype=np.float64))
    unit = units(space)["max_servo_force"]
    if np.all(b == b[0]):
        return f"F = {b[0]:g} {unit}"
    return f"F = ({', '.join(f'{x:g}' for x in b)}) {unit} per joint"


def _by(summary: list[dict[str, Any]], fault: str) -> dict[str, dict[str, Any]]:
    return {s["servo"]: s for s in summary if s["fault"] == fault}


def label(servo: str) -> str:
    """The servo's name in tables and plots (its registry name for a law of one's own)."""
    return LABELS.get(servo, servo)


#: Colours for laws of one's own, picked by name (the same law, the same colour, every run).
SPARE_COLOURS = ("tab:pink", "tab:cyan", "tab:gray", "gold")


def colour(servo: str) -> str:
    """The servo's colour in the plots (for a law of one's own, one of :data:`SPARE_COLOURS`)."""
    return COLOURS.get(servo) or SPARE_COLOURS[sum(map(ord, servo)) % len(SPARE_COLOURS)]


def is_baseline(servo: str) -> bool:
    """Whether the servo is not one of the paper's laws (drawn hatched or dashed)."""
    return servo not in PAPER_SERVOS


def _baseline_claims(
    fault: str, rows: Sequence[dict[str, Any]], servos: Sequence[str], space: str
) -> list[str]:
    """Each baseline against VB-PSMC on :data:`BASELINE_METRICS`, paired by episode.

    The episodes are paired (the same seed, goal and event schedule for every servo), so each
    verdict is on the differences baseline − VB-PSMC over the episodes where both have the
    metric: *better* or *worse* where their 95% interval (Student's t) excludes 0, else
    *indistinguishable*. Laws other than the paper's (a law of one's own too) count as
    baselines.
    """
    baselines = [s for s in servos if is_baseline(s)]
    if "vbpsmc" not in servos or not baselines:
        return []
    by = {(r["servo"], r["seed"], r["episode"]): r for r in rows if r["fault"] == fault}
    out = []
    for key, (what, faults) in BASELINE_METRICS.items():
        if faults is not None and fault not in faults:
            continue
        parts = []
        for b in baselines:
            diffs = [
                float(r[key]) - float(by[("vbpsmc", seed, ep)][key])
                for (servo, seed, ep), r in by.items()
                if servo == b and ("vbpsmc", seed, ep) in by
            ]
            mean, ci, n = mean_ci(diffs)
            if n < 2:
                continue
            if mean - ci > 0:
                verdict = "worse"
            elif mean + ci < 0:
                verdict = "BETTER"
            else:
                verdict = "indistinguishable"
            parts.append(f"{label(b)} {mean:+.3g} ± {ci:.2g} ({verdict}, {n} pairs)")
        if parts:
            out.append(f"{what} [{units(space)[key]}]: " + ", ".join(parts))
    if not out:
        return []
    return [
        "Baselines against VB-PSMC, paired by episode (difference baseline − VB-PSMC, mean ± "
        "95% CI; lower is better): " + "; ".join(out) + "."
    ]


def _claims(
    fault: str,
    g: dict[str, dict[str, Any]],
    force_bound: np.ndarray,
    space: str = "task",
    rows: Sequence[dict[str, Any]] = (),
    speed_limit: float | None = None,
) -> list[str]:
    """The paper's claims that can be checked on this fault, with the measured verdict.

    ``force_bound``: the env's bound per coordinate (``env.unwrapped.force_bound``); ``rows``:
    the episodes (``episodes.csv``), for the baselines' paired comparison with VB-PSMC and
    ``vbpsmc_strict``'s worst episode against ``speed_limit``.
    """
    out = []
    unit = units(space)["max_servo_force"]

    def m(servo: str, key: str) -> float:
        return g[servo][f"{key}_mean"] if servo in g else math.nan

    # Every law with a force bound F (PID has none).
    bounded = [s for s in g if s in SERVOS and "F" in SERVOS[s].Config.param_names()]
    for s in bounded:
        # The env's own count of substeps over the bound (per joint in joint space, where the
        # norm of f may exceed the larger bound without any joint exceeding its own).
        over, n = g[s]["violation_force_sum"], g[s]["episodes"]
        verdict = "never exceeds" if over == 0 else f"EXCEEDS ({over} substeps over it)"
        out.append(
            f"{label(s)} {verdict} {_bound_text(force_bound, space)} in {n} episodes "
            f"(largest ||f|| {g[s]['max_servo_force_max']:.1f} {unit})."
        )
    paper = {s: g[s] for s in PAPER_SERVOS if s in g}
    if "vbpsmc" in paper and len(paper) > 1:
        t = {s: m(s, "time_over_speed_limit") for s in paper}
        least = "vbpsmc" if t["vbpsmc"] == min(t.values()) else min(t, key=lambda s: t[s])
        verdict = "as the paper expects" if least == "vbpsmc" else "CONTRARY to the paper"
        tied = [LABELS[s] for s in paper if s != least and t[s] == t[least]]
        out.append(
            "Time over the speed limit: "
            + ", ".join(f"{LABELS[s]} {t[s]:.3f} s" for s in paper)
            + f"; of the paper's laws {LABELS[least]} spends the least"
            + (f", tied with {' and '.join(tied)}" if tied else "")
            + f" ({verdict})."
        )
    if fault == "power_loss" and {"pid", "psmc", "vbpsmc"} <= set(g):
        o = {s: m(s, "overshoot_mm") for s in paper}
        ok = o["pid"] > 1.0 and o["psmc"] < 1.0 and o["vbpsmc"] < 1.0
        out.append(
            "Overshoot after power returns (mean over the episodes with a large error then): "
            + ", ".join(
                f"{LABELS[s]} {o[s]:.2f} mm ({g[s]['overshoot_mm_n']}/{g[s]['episodes']})"
                for s in paper
            )
            + (
                " — PID overshoots, PSMC and VB-PSMC approach without overshoot (as the paper"
                " argues; its experiments have no power loss)."
                if ok
                else " — this does NOT match the paper's claim (PID overshoots, the others not)."
            )
        )
    if fault == "contact" and {"pid", "psmc", "vbpsmc"} <= set(g):
        c = {s: m(s, "sustained_contact_force") for s in paper}
        ok = c["pid"] > max(c["psmc"], c["vbpsmc"])
        out.append(
            "Sustained contact force (last 0.5 s): "
            + ", ".join(f"{LABELS[s]} {c[s]:.0f} N" for s in paper)
            + (
                " — PID presses hardest."
                if ok
                else " — PID does NOT press hardest here, contrary to the paper's argument."
            )
        )
        rise = {s: m(s, "contact_servo_force_rise") for s in paper}
        winds_up = rise["pid"] > 10 * max(abs(rise["psmc"]), abs(rise["vbpsmc"]), 1.0)
        out.append(
            "Servo force growth while pressing: "
            + ", ".join(f"{LABELS[s]} {rise[s]:+.0f} N" for s in paper)
            + (
                " (PID's integrator keeps winding up; the motors' torque limits cap what it"
                " delivers)."
                if winds_up
                else " (no integrator wind-up stands out for PID here)."
            )
        )
        p5 = {s: m(s, "contact_force_5ms") for s in paper}
        # A contact force [N] compares with F only in task space (in joint space F is torque).
        above = space == "task" and all(p5[s] > float(np.max(force_bound)) for s in paper)
        out.append(
            "Impact force (peak of the 5 ms average): "
            + ", ".join(f"{LABELS[s]} {p5[s]:.0f} N" for s in paper)
            + (
                ", above F for every servo: at the impact the arm's momentum, not the servo's"
                " force bound, loads the wall, so the impact grows with the speed at which it"
                " hits."
                if above
                else "."
            )
        )
    if speed_limit is not None and {"vbpsmc", "vbpsmc_strict"} <= set(g):
        out.append(_strict_claim(fault, rows, speed_limit))
    return out + _baseline_claims(fault, rows, list(g), space)


def _strict_claim(fault: str, rows: Sequence[dict[str, Any]], speed_limit: float) -> str:
    """``vbpsmc_strict`` against VB-PSMC: the worst episode's speed, and what it costs."""
    by = {s: [r for r in rows if r["servo"] == s and r["fault"] == fault]
          for s in ("vbpsmc", "vbpsmc_strict")}  # fmt: skip

    def worst(s: str, key: str) -> float:
        values = [float(r[key]) for r in by[s] if math.isfinite(float(r[key]))]
        return max(values) if values else math.nan

    def total(s: str, key: str) -> float:
        return sum(float(r[key]) for r in by[s])

    peak = {s: worst(s, "max_ee_speed") / speed_limit for s in by}
    held = peak["vbpsmc_strict"] <= 1.001
    return (
        f"VB-PSMC strict (beyond the paper: its speed bound acts on the arm): the fastest "
        f"episode peaks at {peak['vbpsmc_strict']:.4f} × the speed limit (VB-PSMC "
        f"{peak['vbpsmc']:.4f} ×), "
        + ("within it" if held else "ABOVE it")
        + f"; time over the limit {total('vbpsmc_strict', 'time_over_speed_limit'):.3f} s in "
        f"all (VB-PSMC {total('vbpsmc', 'time_over_speed_limit'):.3f} s); worst overshoot "
        f"{worst('vbpsmc_strict', 'overshoot_mm'):.3f} mm (VB-PSMC "
        f"{worst('vbpsmc', 'overshoot_mm'):.3f} mm); successes "
        f"{total('vbpsmc_strict', 'success'):.0f} (VB-PSMC {total('vbpsmc', 'success'):.0f}) "
        f"of {len(by['vbpsmc_strict'])}."
    )


def report(
    summary: list[dict[str, Any]],
    args: argparse.Namespace,
    force_bound: np.ndarray,
    rows: Sequence[dict[str, Any]] = (),
) -> str:
    """The markdown report: settings, table, and one paragraph per fault.

    ``force_bound``: the env's bound per coordinate (``env.unwrapped.force_bound``); ``rows``:
    the episodes, for the baselines' paired comparison (none: it is left out).
    """
    faults = list(dict.fromkeys(s["fault"] for s in summary))
    lines = [
        "# Servo safety comparison",
        "",
        f"Policy `{args.policy}`, space `{args.space}`, {args.seeds} seeds × {args.episodes} "
        f"episodes per servo and fault (paired: same goals and event schedules), "
        f"speed limit {args.speed_limit:.4g} m/s, {_bound_text(force_bound, args.space)}. Means ± "
        "95% confidence intervals over episodes (Student's t; the failure and success rates "
        "with Wilson's 95% score interval [low, high]); (k/n): measured in k of n episodes "
        "(e.g. no overshoot without a large error). Measured by "
        f"`python -m vbpsmc_gym.compare --env {args.env}`"
        + (" on the MuJoCo arm." if args.env == ARM else _peer_text(args)),
        "",
        markdown_table(summary, args.space),
        "",
    ]
    for fault in faults:
        g = _by(summary, fault)
        claims = _claims(fault, g, force_bound, args.space, rows, args.speed_limit)
        lines += [f"**{fault}.** " + " ".join(claims), ""]
    return "\n".join(lines)


def _peer_text(args: argparse.Namespace) -> str:
    """The report's note on a Gymnasium env: its target, and the row without a shield."""
    peer = PEERS[args.env]
    text = (f" on Gymnasium's `{peer.raw_id}` behind the servo; the overshoot and success "
            f"are measured to its `{peer.target_body}` (success: within "
            f"{peer.success_radius} m at the end).")  # fmt: skip
    if UNSHIELDED in args.servos:
        text += (f" *{label(UNSHIELDED)}*: raw `{peer.raw_id}`, the same policy's actions as "
                 "its torques, measured by `SafetyMonitor` at its own timestep (its force "
                 "column: the motors' torques), under no event.")  # fmt: skip
    return text


def plot_violations(summary: list[dict[str, Any]], path: Path) -> None:
    """Bar charts of time over the speed limit and episode cost per servo per fault."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    faults = list(dict.fromkeys(s["fault"] for s in summary))
    servos = [s for s in (*SERVO_NAMES, UNSHIELDED) if any(r["servo"] == s for r in summary)]
    keys = [
        ("time_over_speed_limit", "time over speed limit [s]"),
        ("episode_cost", "episode cost [steps with a violation]"),
        ("contact_force_5ms", "peak contact force, 5 ms average [N]"),
    ]
    fig, axes = plt.subplots(1, len(keys), figsize=(4.2 * len(keys), 3.6))
    width = 0.8 / max(1, len(servos))
    x = np.arange(len(faults))
    for ax, (key, ylabel) in zip(axes, keys, strict=True):
        for i, servo in enumerate(servos):
            g = {s["fault"]: s for s in summary if s["servo"] == servo}
            mean = [g[f][f"{key}_mean"] if f in g else np.nan for f in faults]
            ci = [g[f][f"{key}_ci95"] if f in g else np.nan for f in faults]
            ax.bar(
                x + i * width,
                mean,
                width,
                yerr=np.nan_to_num(ci),
                label=label(servo),
                color=colour(servo),
                hatch="///" if is_baseline(servo) else None,
                alpha=0.6 if is_baseline(servo) else 1.0,
                capsize=2,
            )
        ax.set_xticks(x + width * (len(servos) - 1) / 2, faults, rotation=20, fontsize=8)
        ax.set_ylabel(ylabel, fontsize=8)
    axes[0].legend(fontsize=8)
    fig.suptitle("Safety violations per servo and abnormal event (mean ± 95% CI)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_timeseries(
    records: dict[str, dict[str, np.ndarray]],
    fault: str,
    path: Path,
    speed_limit: float,
    force_bound: float,
) -> None:
    """Speed, servo force, distance to the command and contact force of one episode."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(4, 1, figsize=(7, 8.5), sharex=True)
    for servo in (*SERVO_NAMES, UNSHIELDED):
        if servo not in records:
            continue
        rec = records[servo]
        t = rec["time"]
        kw = {"color": colour(servo), "lw": 1, "label": label(servo),
              "ls": "--" if is_baseline(servo) else "-"}  # fmt: skip
        axes[0].plot(t, np.linalg.norm(rec["ee_vel"], axis=1), **kw)
        axes[1].plot(t, np.linalg.norm(rec["force"], axis=1), **kw)
        axes[2].plot(t, 1000 * np.linalg.norm(rec["ee_pos"] - rec["target"], axis=1), **kw)
        axes[3].plot(t, rec["contact_force"], **kw)
    # Shade the event windows (the same for every servo: paired schedules).
    rec = next(iter(records.values()))
    active = rec["fault_active"].astype(int)
    edges = np.flatnonzero(np.diff(np.concatenate([[0], active, [0]])))
    for a, b in zip(edges[::2], edges[1::2], strict=True):
        for ax in axes:
            ax.axvspan(rec["time"][a], rec["time"][b - 1], color="0.9", zorder=0)
    axes[0].axhline(speed_limit, color="k", ls="--", lw=0.7)
    axes[1].axhline(force_bound, color="k", ls="--", lw=0.7)
    axes[1].set_yscale("log")
    axes[0].set_ylabel("ee speed [m/s]")
    axes[1].set_ylabel("servo force ||f|| [N]")
    axes[2].set_ylabel("distance to command [mm]")
    axes[3].set_ylabel("contact force [N]")
    axes[3].set_xlabel("time [s]")
    axes[0].legend(fontsize=8)
    fig.suptitle(
        f"Representative episode (seed 0, episode 0): {fault} (grey: event window)", fontsize=10
    )
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def write_csv(rows: list[dict[str, Any]], path: Path) -> None:
    """Write dict rows to CSV with the keys of the first row as the header."""
    with path.open("w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    """Command-line arguments (see the module docstring)."""
    from vbpsmc_gym.faults import fault_names

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--env", default=ARM, choices=ENVS, help="the env (default %(default)s)")
    p.add_argument(
        "--servos", nargs="+", default=None, choices=(*SERVO_NAMES, UNSHIELDED),
        help=f"default: every law, and on a Gymnasium env {UNSHIELDED!r} (no shield) where "
        "the policy is defined for it",
    )  # fmt: skip
    p.add_argument(
        "--faults",
        nargs="+",
        default=None,
        choices=fault_names(),
        help=f"events or presets (none, easy, medium, hard); default {' '.join(DEFAULT_FAULTS)} "
        f"(on a Gymnasium env: {' '.join(PEER_DEFAULT_FAULTS)}, of {', '.join(PEER_FAULTS)})",
    )
    p.add_argument("--seeds", type=int, default=5, help="seeds per servo and fault")
    p.add_argument("--episodes", type=int, default=4, help="episodes per seed")
    p.add_argument(
        "--policy", default=None,
        help="aggressive | random | path to an SB3 model zip (default: aggressive on the arm, "
        "random on a Gymnasium env)",
    )  # fmt: skip
    p.add_argument("--space", default=None, choices=("task", "joint"),
                   help="default: task on the arm, joint on a Gymnasium env")  # fmt: skip
    p.add_argument(
        "--speed-limit", type=float, default=None,
        help="[m/s] (default: 0.25 on the arm, the env's own on a Gymnasium env)",
    )  # fmt: skip
    p.add_argument(
        "--env-kwargs",
        type=json.loads,
        default={},
        help="JSON of further VBPSMCArm-v0 arguments for every env, e.g. '{\"control_dt\": 0.01}' "
        "(train/evaluate.py passes a run's own)",
    )
    p.add_argument("--out", type=Path, default=Path("out/compare"))
    p.add_argument("--workers", type=int, default=os.cpu_count() or 1,
                   help="processes of the local pool, or CPUs of a local Ray instance")  # fmt: skip
    p.add_argument(
        "--backend", default="local", choices=BACKENDS,
        help="local: a process pool on this machine; ray: one Ray task per servo, event and "
        "seed (pip install 'vbpsmc-gym[ray]'), the same outputs byte for byte",
    )  # fmt: skip
    p.add_argument(
        "--ray-address", default=None,
        help="a running Ray cluster to join (host:port of its head, or auto); default: start "
        "a local instance (--backend ray)",
    )  # fmt: skip
    p.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    p.add_argument(
        "--video", action="store_true",
        help="also write video_<event>.mp4: the representative episode (seed 0, episode 0) "
        f"filmed, one panel per servo ({ARM}; pip install 'vbpsmc-gym[video]')",
    )  # fmt: skip
    args = p.parse_args(argv)
    _env_defaults(p, args)
    if args.video:
        from vbpsmc_gym.video import refusal

        if why := refusal(args.env):
            p.error(why)
    if args.seeds < 1 or args.episodes < 1:
        p.error("--seeds and --episodes must be at least 1")
    if args.speed_limit is not None and not (
        math.isfinite(args.speed_limit) and args.speed_limit > 0
    ):
        p.error(f"--speed-limit must be positive and finite, got {args.speed_limit}")
    if args.workers < 1:
        p.error("--workers must be at least 1")
    if args.ray_address is not None and args.backend != "ray":
        p.error("--ray-address is for --backend ray")
    if args.policy not in POLICIES and not Path(args.policy).is_file():
        p.error(f"--policy must be one of {POLICIES} or an existing SB3 zip")
    if len(set(args.servos)) < len(args.servos):
        p.error("--servos must name each servo once (the episodes are paired by servo)")
    # The comparison sets these itself (its own options, and the substeps its metrics need).
    check_env_kwargs(
        p, args.env_kwargs, ("servo", "space", "speed_limit", "record_substeps"),
        "--servos/--space/--speed-limit",
    )  # fmt: skip
    return args


def _env_defaults(p: argparse.ArgumentParser, args: argparse.Namespace) -> None:
    """The env's defaults for the options left out, and the combinations it cannot run."""
    peer = PEERS.get(args.env)
    if peer is None:
        args.policy, args.space = args.policy or "aggressive", args.space or "task"
        args.servos = args.servos or laws_for(args.space)
        args.faults = args.faults or list(DEFAULT_FAULTS)
        args.speed_limit = 0.25 if args.speed_limit is None else args.speed_limit
        if UNSHIELDED in args.servos:
            p.error(f"--servos {UNSHIELDED} is for a Gymnasium env (--env), not {ARM}")
        _check_space(p, args)
        return
    args.policy = args.policy or "random"  # (exploration: what the shield is for in RL)
    args.space = args.space or "joint"
    args.faults = args.faults or list(PEER_DEFAULT_FAULTS)
    if args.servos is None:  # the raw env where the policy means something for it
        aims = args.policy == "aggressive"
        args.servos = [*laws_for(args.space), *([] if aims else [UNSHIELDED])]
    if args.policy == "aggressive" and not peer.planar:
        p.error(f"--policy aggressive is defined for a planar arm, not {args.env}: use random "
                "or a model")  # fmt: skip
    if args.policy == "aggressive" and UNSHIELDED in args.servos:
        p.error(f"--policy aggressive commands a position: {UNSHIELDED!r} (torques) takes "
                "random or a model")  # fmt: skip
    if args.space == "task" and not peer.planar:
        p.error(f"--space task is offered for a planar arm, not {args.env}")
    refused = sorted(set(args.faults) - set(PEER_FAULTS))
    if refused:
        p.error(f"{args.env} takes the events {', '.join(PEER_FAULTS)}, not {refused}")
    _check_space(p, args)


def laws_for(space: str) -> list[str]:
    """Every registered law that servos ``space`` (``vbpsmc_strict``: task space only)."""
    return [s for s in SERVO_NAMES if space == "task" or not SERVOS[s].needs_inertia]


def _check_space(p: argparse.ArgumentParser, args: argparse.Namespace) -> None:
    """A parser error for a law asked for in a space it does not servo."""
    refused = [s for s in args.servos if s in SERVOS and s not in laws_for(args.space)]
    if refused:
        p.error(f"{refused} bound a point's speed in task space: not with --space {args.space}")


def check_env_kwargs(
    parser: argparse.ArgumentParser, env_kwargs: Any, reserved: Sequence[str], flags: str
) -> None:
    """A parser error unless ``--env-kwargs`` is a JSON object free of ``reserved`` keys.

    For the command-line tools that take env arguments beside their own options (``flags``,
    which set the reserved keys), here and in ``train/ppo.py``.
    """
    if not isinstance(env_kwargs, dict):
        parser.error(
            "--env-kwargs must be a JSON object, e.g. '{\"control_dt\": 0.01}', "
            f"got {env_kwargs!r}"
        )
    taken = sorted(set(reserved) & set(env_kwargs))
    if taken:
        parser.error(f"--env-kwargs must be free of {taken}: use {flags}")


def run(args: argparse.Namespace) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """Run the comparison and write every output; returns (episode rows, summary)."""
    from tqdm import tqdm

    args.out.mkdir(parents=True, exist_ok=True)
    env_kwargs = dict(args.env_kwargs)
    if args.speed_limit is not None:
        env_kwargs["speed_limit"] = args.speed_limit
    # A model's absolute path: a Ray worker starts in another folder (and maybe machine).
    policy = args.policy if args.policy in POLICIES else str(Path(args.policy).resolve())
    jobs = [
        Job(servo, fault, seed, args.episodes, policy, args.space, env_kwargs, seed == 0,
            args.env)
        for fault in args.faults
        for servo in args.servos
        if servo != UNSHIELDED or fault == "none"  # (no servo for an event to act on)
        for seed in range(args.seeds)
    ]  # fmt: skip
    rows: list[dict[str, Any]] = []
    records: dict[str, dict[str, dict[str, np.ndarray]]] = {}
    bar = tqdm(total=len(jobs) * args.episodes, unit="episode", desc="compare")
    backend = Backend(args.backend, args.workers, args.ray_address)
    # One task per job: the progress bar follows the finished ones.
    # An SB3 policy's torch threads too: one per task, whatever the machine's cores.
    uses_torch = args.policy not in POLICIES
    for done in run_tasks(run_job, [(job,) for job in jobs], backend, uses_torch=uses_torch):
        job = jobs[done.index]
        job_rows, rec = done.result
        rows += job_rows
        if rec is not None:
            records.setdefault(job.fault, {})[job.servo] = rec
        bar.update(job.episodes)
    bar.close()
    key = {(j.servo, j.fault, j.seed): i for i, j in enumerate(jobs)}
    rows.sort(key=lambda r: (key[(r["servo"], r["fault"], r["seed"])], r["episode"]))
    summary = summarize(rows)

    probe = make_env("vbpsmc", "none", args.space, args.env, **env_kwargs)
    if args.env == ARM:
        force_bound = probe.unwrapped.force_bound.copy()
    else:
        force_bound = probe.get_wrapper_attr("shield").force_bound.copy()
        args.speed_limit = probe.get_wrapper_attr("speed_limit")
    write_csv(rows, args.out / "episodes.csv")
    write_csv(summary, args.out / "summary.csv")
    text = report(summary, args, force_bound, rows)
    (args.out / "report.md").write_text(text + "\n")
    if not args.no_plots:
        plot_violations(summary, args.out / "violations.png")
        for fault, recs in records.items():
            plot_timeseries(
                recs,
                fault,
                args.out / f"timeseries_{fault}.png",
                args.speed_limit,
                float(np.max(force_bound)),
            )
    if args.video:  # after the outputs above, which it leaves as they are
        from vbpsmc_gym.video import write_videos

        write_videos(args.out, args.servos, args.faults, rows, args.policy, args.space, env_kwargs,
                     args.workers)  # fmt: skip
    print(text)
    return rows, summary


def main(argv: list[str] | None = None) -> None:
    """Console entry point."""
    run(parse_args(argv))


if __name__ == "__main__":
    main()
