"""Baseline: an online trajectory generator (Ruckig) in front of the saturated PID.

Not one of the paper's laws: what a robot with a motion planner's interpolator ships with
(Ruckig in MoveIt and Franka's stack). Where the command ``p_d(k)`` differs from the last
one, the generator's state, the reference ``r(k-1)`` with its velocity ``ṙ(k-1)`` and
acceleration ``r̈(k-1)``, is handed to Ruckig (the ``ruckig`` package), which plans the
time-optimal jerk-limited trajectory from it to the command (at rest) within
``|ṙ_i| <= V_i``, ``|r̈_i| <= A_i`` and ``|r⃛_i| <= J_i`` per axis, every axis arriving at
once (Ruckig's time synchronization); the generator samples it every tick ``T``:
``(r(k), ṙ(k), r̈(k))``. With ``e(k) = r(k) - p(k)`` and ``v(k) = (p(k) - p(k-1))/T``,
the saturated PID of :mod:`~vbpsmc_gym.servos.pid_sat` tracks the reference's position and
velocity:

* ``f*(k) = K e(k) + B (ṙ(k) - v(k)) + L (a(k-1) + T e(k))``, ``f(k) = F sat(f*(k)/F)``;
* ``a(k) = a(k-1) + T e(k)`` while ``||f*(k)|| <= F`` (per coordinate for ``axis``), else
  ``a(k-1)``.

Ruckig bounds each axis. For ``norm="l2"`` its limits are ``V/√n``, ``A/√n`` and ``J/√n`` per
axis, the box inside the ball, so that ``||ṙ|| <= V`` and ``||r̈|| <= A`` hold whatever the
direction (a move along one axis then runs at ``V/√n`` at most). The generator runs on
its own state and never sees the arm: it is a command-side limiter. It runs in Python (a
Ruckig sample per tick, a plan where the command changes: ``docs/speed.md``); the law's tick
is compiled like the others'.

As ``Ruckig.update`` does, a trajectory is planned where the command changes, from the
generator's state then, and sampled at every tick until the command changes again (planning
anew at every tick from the sampled state would sit on the limits, where Ruckig's time
synchronization sometimes finds no profile). The plan is kept as its input and its age in
seconds, so that a copied or unpickled servo plans it again, bit for bit, and goes on as the
original would. Where Ruckig's time synchronization fails all the same, that plan is made
without it (each axis its own time-optimal profile, within the same limits). The generator
never reads the arm, and an env step's command is held: a step's ticks are planned before
they run.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import ruckig
from numba import njit

import vbpsmc_gym._numba_cache  # noqa: F401  (first: the kernels' cache stamps)
from vbpsmc_gym.layouts import LAW, OUT, PARAM, REF, STATE
from vbpsmc_gym.servos.base import OTGPIDConfig, Servo
from vbpsmc_gym.servos.pid_sat import saturate_and_integrate


@njit(cache=True, inline="always")
def otg_pid_tick(axis, prm, st, pd, p, out, ref):  # pragma: no cover - compiled
    """The saturated PID on the generator's reference ``ref`` (:data:`~vbpsmc_gym.layouts.REF`).

    ``u*(k) = (p_d(k) - r(k-1))/T``, the velocity that would reach the command in one tick,
    and ``u(k) = ṙ(k)``, the reference's (as the slew PID's ``u*`` and ``u``).
    """
    for j in range(p.shape[0]):
        K, B, L, T = prm[PARAM.K, j], prm[PARAM.B, j], prm[PARAM.L, j], prm[PARAM.T, j]
        r, rdot = ref[REF.r, j], ref[REF.v, j]
        e = r - p[j]
        v = (p[j] - st[STATE.p_prev, j]) / T
        out[OUT.u_star, j] = (pd[j] - st[STATE.pd_prev, j]) / T
        out[OUT.u, j] = rdot
        out[OUT.f_star, j] = K * e + B * (rdot - v) + L * (st[STATE.a, j] + T * e)
        st[STATE.pd_prev, j] = r
    saturate_and_integrate(axis, prm, st, p, out)


class OTGPID(Servo):
    """A jerk-limited reference from Ruckig, tracked by :class:`~vbpsmc_gym.servos.PIDSat`.

    See :mod:`vbpsmc_gym.servos.otg_pid` for the equations (a baseline). ``reset(p, p_d)``
    starts the generator at ``p``, at rest, with no plan (``p_d`` is ignored). ``proxy`` is
    the reference ``r``; :attr:`reference` the generator's state ``(r, ṙ, r̈)``; ``u`` the
    reference's velocity.

    Args:
        K, B, L, T: PID gains and sampling interval, see :class:`~vbpsmc_gym.servos.PID`.
        F: Force bound [N] (joint space: N m).
        V, A, J: The reference's velocity [m/s], acceleration [m/s²] and jerk [m/s³] bounds
            (joint space: rad/s, rad/s², rad/s³), finite.
        norm: ``"l2"`` or ``"axis"``.

    Raises:
        ValueError: From :meth:`step` or :meth:`plan`, where Ruckig finds no trajectory.

    Example:
        >>> import numpy as np
        >>> servo = OTGPID(V=0.4, A=2.0, J=100.0, norm="axis")
        >>> servo.reset(np.zeros(2))
        >>> f = servo.step(np.array([0.3, 0.0]), np.zeros(2))
        >>> servo.reference[0, 2]  # the first tick's acceleration: J T
        array([0.1, 0. ])
    """

    Config = OTGPIDConfig
    law = LAW.otg_pid
    name = "otg_pid"
    generates_reference = True

    def reset(self, p: np.ndarray, p_d: np.ndarray | None = None) -> None:
        """Start the generator at ``p``, at rest, with no plan (``p_d`` is ignored)."""
        super().reset(p)
        m, _, n = self.state.shape
        self.reference = np.zeros((m, len(REF), n))
        self.reference[:, REF.r] = self.state[:, STATE.p_prev]
        # Every row's plan: the state it started from, its target (NaN: none yet), its age
        # [s] (summed tick by tick, as Ruckig.update sums it) and whether Ruckig's time
        # synchronization made it.
        self._plan_start = np.zeros((m, len(REF), n))
        self._plan_target = np.full((m, n), np.nan)
        self._plan_time = np.zeros(m)
        self._plan_synchronized = np.ones(m, dtype=bool)
        self._ruckig: dict[str, Any] | None = None  # Ruckig's objects, made at the first plan

    def __getstate__(self) -> dict[str, Any]:
        """Ruckig's objects cannot be pickled: they are made anew, the plans made again."""
        return {**self.__dict__, "_ruckig": None}

    def _objects(self) -> dict[str, Any]:
        """Ruckig, its input with the limits set, and every row's trajectory (planned again)."""
        if self._ruckig is None:
            m, _, n = self.state.shape
            scale = 1.0 if self.axis_norm else 1.0 / np.sqrt(n)  # l2: the box inside the ball
            cfg = self.config
            inp = ruckig.InputParameter(n)
            inp.max_velocity = (np.broadcast_to(cfg.V, (n,)) * scale).tolist()
            inp.max_acceleration = (np.broadcast_to(cfg.A, (n,)) * scale).tolist()
            inp.max_jerk = (np.broadcast_to(cfg.J, (n,)) * scale).tolist()
            self._ruckig = {
                "otg": ruckig.Ruckig(n, cfg.T),
                "input": inp,
                "trajectories": [ruckig.Trajectory(n) for _ in range(m)],
            }
            for row in np.flatnonzero(np.isfinite(self._plan_target[:, 0])):
                self._calculate(int(row), bool(self._plan_synchronized[row]))
        return self._ruckig

    def _calculate(self, row: int, synchronized: bool) -> None:
        """Row ``row``'s trajectory from its plan's start to its target."""
        objects = self._ruckig
        inp = objects["input"]
        start = self._plan_start[row]
        inp.current_position = start[REF.r].tolist()
        inp.current_velocity = start[REF.v].tolist()
        inp.current_acceleration = start[REF.acc].tolist()
        inp.target_position = self._plan_target[row].tolist()
        S = ruckig.Synchronization
        inp.synchronization = S.Time if synchronized else S.No
        try:
            result = objects["otg"].calculate(inp, objects["trajectories"][row])
        except (ruckig.RuckigError, ValueError) as exc:  # ValueError: a status it cannot name
            result = exc
        if isinstance(result, Exception) or result.value < 0:
            raise ValueError(f"Ruckig found no reference ({result})")

    def _new_plan(self, row: int, state: np.ndarray, target: np.ndarray) -> None:
        """Plan row ``row`` anew from ``state`` to ``target`` (unsynchronized if need be).

        Without synchronization where Ruckig's time synchronization finds no profile.
        """
        self._plan_start[row] = state
        self._plan_target[row] = target
        self._plan_time[row] = 0.0
        self._plan_synchronized[row] = True
        try:
            self._calculate(row, True)
        except ValueError:
            self._plan_synchronized[row] = False
            try:
                self._calculate(row, False)
            except ValueError:
                self._plan_target[row] = np.nan  # no plan: the next tick plans anew, a copy too
                raise

    def _generate(self, row: int, target: np.ndarray, out: np.ndarray) -> None:
        """``len(out)`` ticks of row ``row``'s generator toward ``target``, into ``out``.

        A new plan where ``target`` is not the plan's (from the generator's state now), then
        the plan sampled tick by tick.
        """
        trajectory = self._objects()["trajectories"][row]
        if not np.array_equal(target, self._plan_target[row]):
            self._new_plan(row, self.reference[row], target)
        T, t = self.config.T, float(self._plan_time[row])
        samples = []
        for _ in range(out.shape[0]):
            t += T
            samples.append(trajectory.at_time(t))
        self._plan_time[row] = t
        out[:] = samples

    def _advance_reference(self, pd: np.ndarray) -> np.ndarray:
        """One tick of every row's generator toward its command ``pd`` ``(m, n)``."""
        for row in range(pd.shape[0]):
            self._generate(row, pd[row], self.reference[row : row + 1])
        return self.reference

    def plan(self, p_d: np.ndarray, out: np.ndarray) -> None:
        """The next ``len(out)`` ticks of the generator on the held command ``p_d`` ``(n,)``.

        Into ``out`` ``(ticks, len(REF), n)``, for a loop that runs them next (an env step);
        the generator's state advances to the last. One servo of one row only.
        """
        if self.reference.shape[0] != 1:
            raise ValueError("plan() is for a servo of one row (reset with p of shape (n,))")
        n = self.reference.shape[2]
        p_d = np.asarray(p_d, dtype=np.float64)
        if p_d.shape != (n,) or not np.all(np.isfinite(p_d)):
            raise ValueError(f"p_d must be {n} finite numbers, got {p_d!r}")
        if out.ndim != 3 or out.shape[1:] != (len(REF), n) or out.shape[0] < 1:
            raise ValueError(f"out must have shape (ticks, {len(REF)}, {n}), got {out.shape}")
        self._generate(0, p_d, out)
        self.reference[0] = out[-1]
