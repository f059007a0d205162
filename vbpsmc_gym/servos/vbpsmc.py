"""Velocity-bounding proxy-based sliding mode control (VB-PSMC), eq. (28) of the paper."""

from __future__ import annotations

from numba import njit

from vbpsmc_gym.servos.base import Servo, VBPSMCConfig
from vbpsmc_gym.servos.sat import scaled_sat


@njit(cache=True)
def vbpsmc_tick(axis, prm, st, pd, p, out):  # pragma: no cover - compiled
    """One tick of eq. (28) for one vector; see :mod:`vbpsmc_gym.servos.base` for layouts."""
    a, da, p_prev, pd_prev = st[0], st[1], st[2], st[3]
    f, u_star, f_star, u = out[0], out[1], out[2], out[3]
    n = p.shape[0]
    for j in range(n):
        T, H = prm[3, j], prm[5, j]
        v = (p[j] - p_prev[j]) / T  # v(k) = ∇p(k)/T
        vd = (pd[j] - pd_prev[j]) / T  # v_d(k) = ∇p_d(k)/T
        # (28a): u*(k) = (p_d - p + H v_d + T v - ∇a(k-1)/T) / (H + T)
        u_star[j] = (pd[j] - p[j] + H * vd + T * v - da[j] / T) / (H + T)
    scaled_sat(u_star, prm[6], axis, u)  # (28b): u(k) = V sat(u*(k)/V)
    for j in range(n):
        K, B, L, T = prm[0, j], prm[1, j], prm[2, j], prm[3, j]
        v = (p[j] - p_prev[j]) / T
        # (28c): f* = L a(k-1) + (LT + K) ∇a(k-1)/T + (LT² + KT + B)(u - v)
        f_star[j] = L * a[j] + (L * T + K) * da[j] / T + (L * T * T + K * T + B) * (u[j] - v)
    scaled_sat(f_star, prm[4], axis, f)  # (28d): f(k) = F sat(f*(k)/F)
    for j in range(n):
        K, B, L, T = prm[0, j], prm[1, j], prm[2, j], prm[3, j]
        # (28e) written as (22) plus a(k) = a(k-1) + ∇a(k): algebraically identical, and ∇a
        # is not the difference of two large integrals.
        da_new = (T * T * f[j] - L * T * T * a[j] + B * da[j]) / (L * T * T + K * T + B)
        a[j] += da_new
        da[j] = da_new
        p_prev[j] = p[j]
        pd_prev[j] = pd[j]


class VBPSMC(Servo):
    """Velocity-bounding proxy-based sliding mode control, eq. (28).

    An extension of PID (34) with a force bound ``F``, a velocity bound ``V`` on the proxy and an
    overdamped recovery with time constant ``H``; analytically equal to PID while
    ``||u*|| <= V`` and ``||f*|| <= F``, and to PSMC (29) while ``||u*|| <= V``.

    Args:
        K, B, L, T: PID gains and sampling interval, see :class:`~vbpsmc_gym.servos.PID`.
        F: Force bound [N]; ``inf`` = none. H: Recovery time constant [s].
        V: Velocity bound [m/s]; ``inf`` = none (PSMC).
        norm: ``"l2"`` (paper) or ``"axis"`` (per-coordinate bounds and gains).

    Example:
        >>> import numpy as np
        >>> servo = VBPSMC(V=0.25)
        >>> servo.reset(np.zeros(2))
        >>> f = servo.step(np.array([0.4, 0.0]), np.zeros(2))
        >>> float(np.linalg.norm(servo.u))  # the proxy's velocity reference is bounded
        0.25
    """

    Config = VBPSMCConfig
    law = 2
    name = "vbpsmc"
