"""Proxy-based sliding mode control (PSMC), eq. (29) of the paper."""

from __future__ import annotations

from numba import njit

from vbpsmc_gym.servos.base import PSMCConfig, Servo
from vbpsmc_gym.servos.sat import scaled_sat


@njit(cache=True)
def psmc_tick(axis, prm, st, pd, p, out):  # pragma: no cover - compiled
    """One tick of eq. (29) for one vector; see :mod:`vbpsmc_gym.servos.base` for layouts."""
    a, da, p_prev, pd_prev = st[0], st[1], st[2], st[3]
    f, u_star, f_star = out[0], out[1], out[2]
    for j in range(p.shape[0]):
        K, B, L, T, H = prm[0, j], prm[1, j], prm[2, j], prm[3, j], prm[5, j]
        v = (p[j] - p_prev[j]) / T  # v(k) = ∇p(k)/T
        vd = (pd[j] - pd_prev[j]) / T  # v_d(k) = ∇p_d(k)/T
        c = L * T * T + K * T + B
        # (29a)
        f_star[j] = (
            c / (H + T) * (pd[j] - p[j] + H * (vd - v))
            + L * a[j]
            + ((K + L * T) * H - B) / (T * (H + T)) * da[j]
        )
        # (28a), for plotting and comparison with VB-PSMC; PSMC does not bound it.
        u_star[j] = (pd[j] - p[j] + H * vd + T * v - da[j] / T) / (H + T)
        out[3, j] = u_star[j]
    scaled_sat(f_star, prm[4], axis, f)  # (29b): f(k) = F sat(f*(k)/F)
    for j in range(p.shape[0]):
        K, B, L, T = prm[0, j], prm[1, j], prm[2, j], prm[3, j]
        c = L * T * T + K * T + B
        # (29c) written as (22) plus a(k) = a(k-1) + ∇a(k): algebraically identical, and ∇a
        # is not the difference of two large integrals.
        da_new = (T * T * f[j] - L * T * T * a[j] + B * da[j]) / c
        a[j] += da_new
        da[j] = da_new
        p_prev[j] = p[j]
        pd_prev[j] = pd[j]


class PSMC(Servo):
    """Proxy-based sliding mode control, eq. (29) (Kikuuwe et al., linear sliding manifold).

    Behaves exactly like PID (34) while ``||f*|| <= F`` and recovers from large errors along
    the first-order manifold ``p_d - p_s + H (v_d - v_s) = 0`` (time constant ``H``) with
    ``||f|| <= F``. ``F = inf`` tends to PID, eq. (33).

    Args:
        K, B, L, T: PID gains and sampling interval, see :class:`~vbpsmc_gym.servos.PID`.
        F: Force bound [N]; ``inf`` = none. H: Recovery time constant [s].
        norm: ``"l2"`` (paper) or ``"axis"`` (per-coordinate bounds and gains).

    Example:
        >>> import numpy as np
        >>> psmc = PSMC()
        >>> psmc.reset(np.zeros(2))
        >>> f = psmc.step(np.array([0.5, 0.0]), np.zeros(2))  # large error: force saturates
        >>> float(np.linalg.norm(f))
        80.0
    """

    Config = PSMCConfig
    law = 1
    name = "psmc"
