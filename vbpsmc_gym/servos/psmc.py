"""Proxy-based sliding mode control (PSMC), eq. (29) of the paper."""

from __future__ import annotations

from numba import njit

import vbpsmc_gym._numba_cache  # noqa: F401  (first: the kernels' cache stamps)
from vbpsmc_gym.layouts import LAW, OUT, PARAM, STATE
from vbpsmc_gym.servos.base import PSMCConfig, Servo
from vbpsmc_gym.servos.sat import scaled_sat


@njit(cache=True, inline="always")
def psmc_tick(axis, prm, st, pd, p, out):  # pragma: no cover - compiled
    """One tick of eq. (29) for one vector; see :func:`~vbpsmc_gym.servos.vbpsmc.vbpsmc_tick`."""
    for j in range(p.shape[0]):
        K, B, L = prm[PARAM.K, j], prm[PARAM.B, j], prm[PARAM.L, j]
        T, H = prm[PARAM.T, j], prm[PARAM.H, j]
        v = (p[j] - st[STATE.p_prev, j]) / T  # v(k) = ∇p(k)/T
        vd = (pd[j] - st[STATE.pd_prev, j]) / T  # v_d(k) = ∇p_d(k)/T
        c = L * T * T + K * T + B
        # (29a)
        out[OUT.f_star, j] = (
            c / (H + T) * (pd[j] - p[j] + H * (vd - v))
            + L * st[STATE.a, j]
            + ((K + L * T) * H - B) / (T * (H + T)) * st[STATE.da, j]
        )
        # (28a), for plotting and comparison with VB-PSMC; PSMC does not bound it.
        out[OUT.u_star, j] = (pd[j] - p[j] + H * vd + T * v - st[STATE.da, j] / T) / (H + T)
        out[OUT.u, j] = out[OUT.u_star, j]
    scaled_sat(out, OUT.f_star, prm, PARAM.F, axis, out, OUT.f)  # (29b): f(k) = F sat(f*(k)/F)
    for j in range(p.shape[0]):
        K, B, L, T = prm[PARAM.K, j], prm[PARAM.B, j], prm[PARAM.L, j], prm[PARAM.T, j]
        c = L * T * T + K * T + B
        # (29c) written as (22) plus a(k) = a(k-1) + ∇a(k): algebraically identical, and ∇a
        # is not the difference of two large integrals.
        da_new = (T * T * out[OUT.f, j] - L * T * T * st[STATE.a, j] + B * st[STATE.da, j]) / c
        st[STATE.a, j] += da_new
        st[STATE.da, j] = da_new
        st[STATE.p_prev, j] = p[j]
        st[STATE.pd_prev, j] = pd[j]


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
        >>> f = psmc.step(np.array([0.6, 0.6]), np.zeros(2))  # large error: force saturates
        >>> bool(np.linalg.norm(psmc.f_star) > 80.0)  # the unbounded force f*(k), eq. (29a)
        True
        >>> bool(np.linalg.norm(f) <= 80.0), bool(np.sqrt(f @ f) <= 80.0)  # ||f|| <= F, exactly
        (True, True)
        >>> round(float(np.linalg.norm(f)), 9)  # and ||f|| = F but for rounding
        80.0

        (For this error ``f* · F/||f*||`` has a norm one ulp above ``F``: the saturation
        shrinks it, see :func:`~vbpsmc_gym.servos.sat.scaled_sat`.)
    """

    Config = PSMCConfig
    law = LAW.psmc
    name = "psmc"
