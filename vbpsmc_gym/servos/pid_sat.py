"""Baselines: PID with a saturated force and conditional integration, and its slew-limited form.

Not the paper's laws: the limiters a robot ships with, for the comparison against VB-PSMC.
Notation as in the paper: ``T`` the tick, ``e(k) = r(k) - p(k)`` with ``r`` the reference the
PID tracks, ``v(k) = (p(k) - p(k-1))/T``, ``sat`` eq. (3) (on the Euclidean norm for ``l2``,
per coordinate for ``axis``).

* :class:`PIDSat` (``pid_sat``), ``r = p_d``: ``f*(k) = K e(k) + B (v_d(k) - v(k)) +
  L (a(k-1) + T e(k))``, ``f(k) = F sat(f*(k)/F)``, and ``a(k) = a(k-1) + T e(k)`` only while
  ``||f*(k)|| <= F`` (per coordinate: ``|f*_i| <= F_i``): the textbook anti-windup of a drive
  with a torque limit. With ``F = inf`` it is PID (34), bit for bit, from ``reset(p)`` (after
  ``reset(p, p_d)`` with ``p_d != p`` it takes ``e(k-1) = p_d - p``, where PID takes 0).
* :class:`SlewPID` (``slew_pid``): the reference moves toward the command at most ``V T`` per
  tick, ``r(k) = r(k-1) + V T sat((p_d(k) - r(k-1))/(V T))`` (a velocity limit on the command,
  as MuJoCo's ``slewmax`` puts on a setpoint), and ``pid_sat`` tracks it (``v_d(k) =
  (r(k) - r(k-1))/T``). Where the bound is not active ``r(k) = p_d(k)`` exactly, so that with
  ``V = inf`` it is ``pid_sat`` bit for bit.

Both are written in PID (34)'s arithmetic: ``∇a(k) = T e(k)`` and ``f* = L (a(k-1) + ∇a(k)) +
K ∇a(k)/T + B (∇a(k) - ∇a(k-1))/T²``, which is the form above (``B (∇a(k) - ∇a(k-1))/T² =
B (v_d - v)``), so that ``p + ∇a/T = r``: the servo's ``proxy`` is the reference it tracks.
"""

from __future__ import annotations

import numpy as np
from numba import njit

import vbpsmc_gym._numba_cache  # noqa: F401  (first: the kernels' cache stamps)
from vbpsmc_gym.layouts import LAW, OUT, PARAM, STATE
from vbpsmc_gym.servos.base import PIDSatConfig, Servo, SlewPIDConfig, TracksCommand
from vbpsmc_gym.servos.sat import scaled_sat


@njit(cache=True, inline="always")
def _reference(st, out, T, slew, pd, j):  # pragma: no cover - compiled
    """Coordinate ``j`` of the tracked reference: ``p_d``, or the slewed ``r(k-1) + T u``.

    Where the slew bound is not active (``u = u*``) the reference is ``p_d`` itself, exactly:
    ``r(k-1) + T (p_d - r(k-1))/T`` would differ from it by rounding.
    """
    if slew and out[OUT.u, j] != out[OUT.u_star, j]:
        return st[STATE.pd_prev, j] + T * out[OUT.u, j]
    return pd[j]


@njit(cache=True, inline="always")
def _tracking(axis, prm, st, p, out, slew, pd):  # pragma: no cover - compiled
    """The saturated PID on the reference ``r``: ``pd``, or (``slew``) ``p_d(k-1) + T u``."""
    for j in range(p.shape[0]):
        K, B, L, T = prm[PARAM.K, j], prm[PARAM.B, j], prm[PARAM.L, j], prm[PARAM.T, j]
        r = _reference(st, out, T, slew, pd, j)
        da_new = T * (r - p[j])  # ∇a(k) = T e(k)
        out[OUT.f_star, j] = (
            L * (st[STATE.a, j] + da_new)
            + K * da_new / T
            + B * (da_new - st[STATE.da, j]) / (T * T)
        )
        st[STATE.pd_prev, j] = r  # the reference, which v_d(k+1) differentiates
    saturate_and_integrate(axis, prm, st, p, out)


@njit(cache=True, inline="always")
def saturate_and_integrate(axis, prm, st, p, out):  # pragma: no cover - compiled
    """``f(k) = F sat(f*(k)/F)`` and the conditional integration, on the reference ``r(k)``.

    ``out[OUT.f_star]`` holds ``f*(k)`` and ``st[STATE.pd_prev]`` the reference ``r(k)``:
    ``∇a(k) = T e(k) = T (r(k) - p(k))`` is added to ``a`` only while ``||f*(k)|| <= F`` (per
    coordinate for ``axis``); ``∇a`` and ``p(k-1)`` advance to ``k``.
    """
    n = p.shape[0]
    scaled_sat(out, OUT.f_star, prm, PARAM.F, axis, out, OUT.f)  # f(k) = F sat(f*(k)/F)
    sq = 0.0
    for j in range(n):
        sq += out[OUT.f_star, j] * out[OUT.f_star, j]
    free = np.sqrt(sq) <= prm[PARAM.F, 0]  # l2: the whole vector integrates, or none of it
    for j in range(n):
        da_new = prm[PARAM.T, j] * (st[STATE.pd_prev, j] - p[j])
        if (abs(out[OUT.f_star, j]) <= prm[PARAM.F, j]) if axis else free:
            st[STATE.a, j] += da_new  # conditional integration: held while saturated
        st[STATE.da, j] = da_new
        st[STATE.p_prev, j] = p[j]


@njit(cache=True, inline="always")
def pid_sat_tick(axis, prm, st, pd, p, out):  # pragma: no cover - compiled
    """One tick of the saturated PID for one vector (layouts: :data:`~vbpsmc_gym.layouts.PARAM`)."""
    for j in range(p.shape[0]):
        out[OUT.u_star, j] = out[OUT.u, j] = np.nan  # no proxy velocity
    _tracking(axis, prm, st, p, out, False, pd)


@njit(cache=True, inline="always")
def slew_pid_tick(axis, prm, st, pd, p, out):  # pragma: no cover - compiled
    """One tick of the slew-limited PID: the reference's step, then the saturated PID on it.

    ``u*(k) = (p_d(k) - r(k-1))/T``, ``u(k) = V sat(u*(k)/V)`` and ``r(k) = r(k-1) + T u(k)``:
    ``V T sat((p_d - r(k-1))/(V T))`` written as a velocity, as VB-PSMC's ``u*`` and ``u``.
    """
    for j in range(p.shape[0]):
        out[OUT.u_star, j] = (pd[j] - st[STATE.pd_prev, j]) / prm[PARAM.T, j]
    scaled_sat(out, OUT.u_star, prm, PARAM.V, axis, out, OUT.u)
    _tracking(axis, prm, st, p, out, True, pd)


class PIDSat(TracksCommand):
    """PID (34) with its force saturated at ``F`` and conditional integration (a baseline).

    See :mod:`vbpsmc_gym.servos.pid_sat` for the equations. ``reset(p, p_d)`` sets ``a = 0``,
    ``p(k-1) = p`` and ``p_d(k-1) = p_d`` (default ``p``), so that ``e(k-1) = p_d - p``.
    ``proxy`` is the command (the reference it tracks).

    Args:
        K, B, L, T: PID gains and sampling interval, see :class:`~vbpsmc_gym.servos.PID`.
        F: Force bound [N] (joint space: N m); ``inf`` = none (then PID (34) exactly).
        norm: ``"l2"`` or ``"axis"``.

    Example:
        >>> import numpy as np
        >>> servo = PIDSat(F=80.0)
        >>> servo.reset(np.zeros(2))
        >>> f = servo.step(np.array([0.3, 0.0]), np.zeros(2))  # large error: saturated
        >>> round(float(np.linalg.norm(f)), 9), float(servo.integral[0])  # integral held
        (80.0, 0.0)
    """

    Config = PIDSatConfig
    law = LAW.pid_sat
    name = "pid_sat"
    proxy_velocity = False


class SlewPID(Servo):
    """A slew-limited reference (at most ``V`` per second) tracked by :class:`PIDSat` (a baseline).

    See :mod:`vbpsmc_gym.servos.pid_sat` for the equations. ``reset(p, p_d)`` starts the
    reference at ``p`` (``p_d`` is ignored: ``r(k-1) = p``). ``proxy`` is the reference ``r``;
    ``u_star`` and ``u`` its unbounded and bounded velocities.

    Args:
        K, B, L, T: PID gains and sampling interval, see :class:`~vbpsmc_gym.servos.PID`.
        F: Force bound [N] (joint space: N m). V: Reference speed bound [m/s] (rad/s).
        norm: ``"l2"`` or ``"axis"``.

    Example:
        >>> import numpy as np
        >>> servo = SlewPID(V=0.25)
        >>> servo.reset(np.zeros(2))
        >>> f = servo.step(np.array([0.3, 0.0]), np.zeros(2))
        >>> servo.proxy  # the reference moved V T = 0.25 mm toward the command
        array([0.00025, 0.     ])
    """

    Config = SlewPIDConfig
    law = LAW.slew_pid
    name = "slew_pid"

    def reset(self, p: np.ndarray, p_d: np.ndarray | None = None) -> None:
        """Start the reference at ``p``, at rest."""
        super().reset(p)
