"""Conventional discrete-time PID control, eq. (34) of the paper."""

from __future__ import annotations

import numpy as np
from numba import njit

import vbpsmc_gym._numba_cache  # noqa: F401  (first: the kernels' cache stamps)
from vbpsmc_gym.servos.base import PIDConfig, Servo


@njit(cache=True, inline="always")
def pid_tick(axis, prm, st, pd, p, out):  # pragma: no cover - compiled
    """One tick of eq. (34) for one vector; see :mod:`vbpsmc_gym.servos.base` for layouts."""
    for j in range(p.shape[0]):
        K, B, L, T = prm[0, j], prm[1, j], prm[2, j], prm[3, j]
        da_new = T * (pd[j] - p[j])  # (34a): ∇a(k) = T (p_d(k) - p(k))
        a_new = st[0, j] + da_new
        # (34b): f(k) = L a(k) + K ∇a(k)/T + B ∇²a(k)/T²
        f = L * a_new + K * da_new / T + B * (da_new - st[1, j]) / (T * T)
        out[0, j] = f
        out[2, j] = f  # no saturation: f* = f
        out[1, j] = out[3, j] = np.nan  # PID has no proxy velocity u*
        st[0, j] = a_new
        st[1, j] = da_new
        st[2, j] = p[j]
        st[3, j] = pd[j]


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
    law = 0
    name = "pid"
