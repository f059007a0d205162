"""Conventional discrete-time PID control, eq. (34) of the paper."""

from __future__ import annotations

import numpy as np
from numba import njit

import vbpsmc_gym._numba_cache  # noqa: F401  (first: the kernels' cache stamps)
from vbpsmc_gym.layouts import LAW, OUT, PARAM, STATE
from vbpsmc_gym.servos.base import PIDConfig, Servo


@njit(cache=True, inline="always")
def pid_tick(axis, prm, st, pd, p, out):  # pragma: no cover - compiled
    """One tick of eq. (34) for one vector; see :mod:`vbpsmc_gym.servos.base` for layouts."""
    for j in range(p.shape[0]):
        K, B, L = prm[PARAM.K, j], prm[PARAM.B, j], prm[PARAM.L, j]
        T = prm[PARAM.T, j]
        da_new = T * (pd[j] - p[j])  # (34a): ∇a(k) = T (p_d(k) - p(k))
        a_new = st[STATE.a, j] + da_new
        # (34b): f(k) = L a(k) + K ∇a(k)/T + B ∇²a(k)/T²
        f = L * a_new + K * da_new / T + B * (da_new - st[STATE.da, j]) / (T * T)
        out[OUT.f, j] = f
        out[OUT.f_star, j] = f  # no saturation: f* = f
        out[OUT.u_star, j] = out[OUT.u, j] = np.nan  # PID has no proxy velocity u*
        st[STATE.a, j] = a_new
        st[STATE.da, j] = da_new
        st[STATE.p_prev, j] = p[j]
        st[STATE.pd_prev, j] = pd[j]


class PID(Servo):
    """Discrete PID position servo, eq. (34).

    ``a(k) = a(k-1) + T (p_d - p)`` and ``f = L a + K ∇a/T + B ∇²a/T²``. The "proxy" of
    PID is the command itself (``p + ∇a/T = p_d``).

    Args:
        K: Proportional gain [N/m]. B: Derivative gain [N s/m]. L: Integral gain [N/(m s)].
        T: Sampling interval [s]. norm: ``"l2"`` or ``"axis"`` (only matters for per-axis gains).

    Example:
        >>> import numpy as np
        >>> pid = PID()
        >>> pid.reset(np.zeros(2))
        >>> f = pid.step(np.array([0.001, 0.0]), np.zeros(2))  # 1 mm error: K e + B e/T + L T e
        >>> round(float(f[0]), 6)
        680.1
    """

    Config = PIDConfig
    law = LAW.pid
    name = "pid"
    proxy_velocity = False
