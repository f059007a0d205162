"""Proxy-based sliding mode control (PSMC), eq. (29) of the paper."""

from __future__ import annotations

from numba import njit

import vbpsmc_gym._numba_cache  # noqa: F401  (first: the kernels' cache stamps)
from vbpsmc_gym.servos.base import PSMCConfig, Servo
from vbpsmc_gym.servos.sat import scaled_sat


@njit(cache=True, inline="always")
def psmc_tick(axis, prm, st, pd, p, out):  # pragma: no cover - compiled
    """One tick of eq. (29) for one vector; see :func:`~vbpsmc_gym.servos.vbpsmc.vbpsmc_tick`."""
    for j in range(p.shape[0]):
        K, B, L, T, H = prm[0, j], prm[1, j], prm[2, j], prm[3, j], prm[5, j]
        v = (p[j] - st[2, j]) / T  # v(k) = ∇p(k)/T
        vd = (pd[j] - st[3, j]) / T  # v_d(k) = ∇p_d(k)/T
        c = L * T * T + K * T + B
        # (29a)
        out[2, j] = (
            c / (H + T) * (pd[j] - p[j] + H * (vd - v))
            + L * st[0, j]
            + ((K + L * T) * H - B) / (T * (H + T)) * st[1, j]
        )
        # (28a), for plotting and comparison with VB-PSMC; PSMC does not bound it.
        out[1, j] = (pd[j] - p[j] + H * vd + T * v - st[1, j] / T) / (H + T)
        out[3, j] = out[1, j]
    scaled_sat(out, 2, prm, 4, axis, out, 0)  # (29b): f(k) = F sat(f*(k)/F)
    for j in range(p.shape[0]):
        K, B, L, T = prm[0, j], prm[1, j], prm[2, j], prm[3, j]
        c = L * T * T + K * T + B
        # (29c) written as (22) plus a(k) = a(k-1) + ∇a(k): algebraically identical, and ∇a
        # is not the difference of two large integrals.
        da_new = (T * T * out[0, j] - L * T * T * st[0, j] + B * st[1, j]) / c
        st[0, j] += da_new
        st[1, j] = da_new
        st[2, j] = p[j]
        st[3, j] = pd[j]


class PSMC(Servo):
    """Proxy-based sliding mode control, eq. (29) (Kikuuwe et al., linear sliding manifold).

    While ``||f*|| <= F`` it is PID (34) plus the transient ``C_0 (H / (H + T))^(k - k_0)`` of
    eqs. (32)-(33), which decays with time constant ~``H`` (zero after ``reset(p)`` with
    ``p_d`` omitted or equal to ``p``). It recovers from large errors along the first-order
    manifold ``p_d - p_s + H (v_d - v_s) = 0`` (time constant ``H``) with ``||f|| <= F``.
    ``F = inf`` gives eqs. (30)-(33), PID as ``k -> inf``.

    Args:
        K, B, L, T: PID gains and sampling interval, see :class:`~vbpsmc_gym.servos.PID`.
        F: Force bound [N]; ``inf`` = none. H: Recovery time constant [s].
        norm: ``"l2"`` (paper) or ``"axis"`` (per-coordinate bounds and gains).

    Example:
        >>> import numpy as np
        >>> psmc = PSMC()
        >>> psmc.reset(np.zeros(2))
        >>> f = psmc.step(np.array([0.5, 0.0]), np.zeros(2))  # large error: force saturates
        >>> round(float(np.linalg.norm(f)), 9)  # ||f|| <= F, to the last bit
        80.0
    """

    Config = PSMCConfig
    law = 1
    name = "psmc"
