"""Velocity-bounding proxy-based sliding mode control (VB-PSMC), eq. (28) of the paper."""

from __future__ import annotations

from numba import njit

import vbpsmc_gym._numba_cache  # noqa: F401  (first: the kernels' cache stamps)
from vbpsmc_gym.servos.base import Servo, VBPSMCConfig
from vbpsmc_gym.servos.sat import scaled_sat


@njit(cache=True, inline="always")
def vbpsmc_tick(axis, prm, st, pd, p, out):  # pragma: no cover - compiled
    """One tick of eq. (28) for one vector; see :mod:`vbpsmc_gym.servos.base` for layouts.

    State rows ``st``: 0 a(k-1), 1 ∇a(k-1), 2 p(k-1), 3 p_d(k-1); output rows ``out``:
    0 f, 1 u*, 2 f*, 3 u. (Indexed in place: views would cost more than the arithmetic.)
    """
    n = p.shape[0]
    for j in range(n):
        T, H = prm[3, j], prm[5, j]
        v = (p[j] - st[2, j]) / T  # v(k) = ∇p(k)/T
        vd = (pd[j] - st[3, j]) / T  # v_d(k) = ∇p_d(k)/T
        # (28a): u*(k) = (p_d - p + H v_d + T v - ∇a(k-1)/T) / (H + T)
        out[1, j] = (pd[j] - p[j] + H * vd + T * v - st[1, j] / T) / (H + T)
    scaled_sat(out, 1, prm, 6, axis, out, 3)  # (28b): u(k) = V sat(u*(k)/V)
    for j in range(n):
        K, B, L, T = prm[0, j], prm[1, j], prm[2, j], prm[3, j]
        v = (p[j] - st[2, j]) / T
        # (28c): f* = L a(k-1) + (LT + K) ∇a(k-1)/T + (LT² + KT + B)(u - v)
        out[2, j] = (
            L * st[0, j] + (L * T + K) * st[1, j] / T + (L * T * T + K * T + B) * (out[3, j] - v)
        )
    scaled_sat(out, 2, prm, 4, axis, out, 0)  # (28d): f(k) = F sat(f*(k)/F)
    for j in range(n):
        K, B, L, T = prm[0, j], prm[1, j], prm[2, j], prm[3, j]
        # (28e) written as (22) plus a(k) = a(k-1) + ∇a(k): algebraically identical, and ∇a
        # is not the difference of two large integrals.
        da_new = (T * T * out[0, j] - L * T * T * st[0, j] + B * st[1, j]) / (L * T * T + K * T + B)
        st[0, j] += da_new
        st[1, j] = da_new
        st[2, j] = p[j]
        st[3, j] = pd[j]


class VBPSMC(Servo):
    """Velocity-bounding proxy-based sliding mode control, eq. (28).

    An extension of PID (34) with a force bound ``F``, a velocity bound ``V`` on the proxy and an
    overdamped recovery with time constant ``H``. Equal to PSMC (29) while ``||u*|| <= V``, and
    so, while also ``||f*|| <= F``, to PID (34) up to the decaying transient of eqs. (32)-(33)
    (the paper's "analytically equivalent to PID").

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
        >>> round(float(np.linalg.norm(servo.u)), 9)  # the proxy's velocity reference is bounded
        0.25
    """

    Config = VBPSMCConfig
    law = 2
    name = "vbpsmc"
