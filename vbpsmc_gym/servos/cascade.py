"""Baseline: the industrial drive cascade, a position loop over a velocity PI loop.

Not one of the paper's laws. A position loop turns the error into a velocity reference,
bounded by ``V``; a velocity PI loop turns the velocity error into the force, bounded by ``F``
with conditional integration. Per tick, ``v(k) = (p(k) - p(k-1))/T`` and
``v_d(k) = (p_d(k) - p_d(k-1))/T``:

* ``u*(k) = v_d(k) + (K/B) (p_d(k) - p(k))`` [m/s], ``u(k) = V sat(u*(k)/V)``;
* ``f*(k) = B (u(k) - v(k)) + (L B/K) (a(k-1) + T (u(k) - v(k)))``, ``f(k) = F sat(f*(k)/F)``;
* ``a(k) = a(k-1) + T (u(k) - v(k))`` while ``||f*(k)|| <= F`` (per coordinate for ``axis``),
  else ``a(k-1)``: ``a`` is the integral of the velocity error [m].

The gains are PID (34)'s, mapped so that below the bounds the cascade *is* PID (34) plus a
stiffness ``L B/K`` (750 N/m with the paper's gains, under 1% of ``K``): the position gain
``K/B`` (133 s⁻¹, a 7.5 ms time constant) makes ``B (u - v) = K e + B (v_d - v)``, and the
velocity loop's integral gain ``L B/K`` makes its integral ``(L B/K) ∫(u - v) = L ∫e + (L B/K) e``.
That is the fair tuning: the same small-signal stiffness and damping as every other servo of
the comparison, with the bounds ``F`` and ``V`` where VB-PSMC has them. It re-anchors on the
measured position (its reference velocity follows the error), which makes it the strongest
simple competitor. ``proxy`` is the command (``∇a = T (p_d - p)``, stored for the proxy only).
"""

from __future__ import annotations

import numpy as np
from numba import njit

import vbpsmc_gym._numba_cache  # noqa: F401  (first: the kernels' cache stamps)
from vbpsmc_gym.layouts import LAW, OUT, PARAM, STATE
from vbpsmc_gym.servos.base import SlewPIDConfig, TracksCommand
from vbpsmc_gym.servos.sat import scaled_sat


@njit(cache=True, inline="always")
def cascade_tick(axis, prm, st, pd, p, out):  # pragma: no cover - compiled
    """One tick of the cascade for one vector (layouts: :data:`~vbpsmc_gym.layouts.PARAM`)."""
    n = p.shape[0]
    for j in range(n):
        K, B, T = prm[PARAM.K, j], prm[PARAM.B, j], prm[PARAM.T, j]
        vd = (pd[j] - st[STATE.pd_prev, j]) / T
        out[OUT.u_star, j] = vd + K / B * (pd[j] - p[j])  # the position loop's reference
    scaled_sat(out, OUT.u_star, prm, PARAM.V, axis, out, OUT.u)  # bounded by V
    for j in range(n):
        K, B, L, T = prm[PARAM.K, j], prm[PARAM.B, j], prm[PARAM.L, j], prm[PARAM.T, j]
        ev = out[OUT.u, j] - (p[j] - st[STATE.p_prev, j]) / T  # the velocity error
        out[OUT.f_star, j] = B * ev + L * B / K * (st[STATE.a, j] + T * ev)
    scaled_sat(out, OUT.f_star, prm, PARAM.F, axis, out, OUT.f)
    sq = 0.0
    for j in range(n):
        sq += out[OUT.f_star, j] * out[OUT.f_star, j]
    free = np.sqrt(sq) <= prm[PARAM.F, 0]
    for j in range(n):
        T = prm[PARAM.T, j]
        if (abs(out[OUT.f_star, j]) <= prm[PARAM.F, j]) if axis else free:
            st[STATE.a, j] += T * (out[OUT.u, j] - (p[j] - st[STATE.p_prev, j]) / T)
        st[STATE.da, j] = T * (pd[j] - p[j])
        st[STATE.p_prev, j] = p[j]
        st[STATE.pd_prev, j] = pd[j]


class Cascade(TracksCommand):
    """Position loop (velocity reference bounded by ``V``) over a velocity PI loop (``F``).

    A baseline; see :mod:`vbpsmc_gym.servos.cascade` for the equations and the tuning.
    ``u_star`` and ``u`` are the velocity reference before and after its bound; ``proxy`` is
    the command, also after ``reset(p, p_d)`` (``∇a`` serves only the proxy here).

    Args:
        K, B, L, T: PID (34)'s gains and sampling interval, mapped onto the loops (above).
        F: Force bound [N] (joint space: N m). V: Velocity reference bound [m/s] (rad/s).
        norm: ``"l2"`` or ``"axis"``.

    Example:
        >>> import numpy as np
        >>> servo = Cascade(V=0.25)
        >>> servo.reset(np.zeros(2))
        >>> f = servo.step(np.array([0.3, 0.0]), np.zeros(2))
        >>> servo.u  # the velocity reference, at its bound
        array([0.25, 0.  ])
    """

    Config = SlewPIDConfig
    law = LAW.cascade
    name = "cascade"
