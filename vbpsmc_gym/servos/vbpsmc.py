"""Velocity-bounding proxy-based sliding mode control (VB-PSMC), eq. (28) of the paper."""

from __future__ import annotations

from numba import njit

import vbpsmc_gym._numba_cache  # noqa: F401  (first: the kernels' cache stamps)
from vbpsmc_gym.layouts import LAW, OUT, PARAM, STATE
from vbpsmc_gym.servos.base import Servo, VBPSMCConfig
from vbpsmc_gym.servos.sat import scaled_sat


@njit(cache=True, inline="always")
def proxy_velocity(axis, prm, st, pd, p, out):  # pragma: no cover - compiled
    """(28a) and (28b): ``u*`` and the proxy's velocity ``u = V sat(u*/V)`` into ``out``."""
    n = p.shape[0]
    for j in range(n):
        T, H = prm[PARAM.T, j], prm[PARAM.H, j]
        v = (p[j] - st[STATE.p_prev, j]) / T  # v(k) = ∇p(k)/T
        vd = (pd[j] - st[STATE.pd_prev, j]) / T  # v_d(k) = ∇p_d(k)/T
        # (28a): u*(k) = (p_d - p + H v_d + T v - ∇a(k-1)/T) / (H + T)
        out[OUT.u_star, j] = (pd[j] - p[j] + H * vd + T * v - st[STATE.da, j] / T) / (H + T)
    scaled_sat(out, OUT.u_star, prm, PARAM.V, axis, out, OUT.u)  # (28b): u(k) = V sat(u*(k)/V)


@njit(cache=True, inline="always")
def force_star(prm, st, p, out):  # pragma: no cover - compiled
    """(28c): the unbounded force ``f*`` into ``out``, from ``u`` and the measured velocity."""
    n = p.shape[0]
    for j in range(n):
        K, B, L, T = prm[PARAM.K, j], prm[PARAM.B, j], prm[PARAM.L, j], prm[PARAM.T, j]
        v = (p[j] - st[STATE.p_prev, j]) / T
        # (28c): f* = L a(k-1) + (LT + K) ∇a(k-1)/T + (LT² + KT + B)(u - v)
        out[OUT.f_star, j] = (
            L * st[STATE.a, j]
            + (L * T + K) * st[STATE.da, j] / T
            + (L * T * T + K * T + B) * (out[OUT.u, j] - v)
        )


@njit(cache=True, inline="always")
def integrate(prm, st, pd, p, out):  # pragma: no cover - compiled
    """(28e): the proxy's integral ``a`` and ``∇a`` from the bounded ``f``, and the inputs kept."""
    n = p.shape[0]
    for j in range(n):
        K, B, L, T = prm[PARAM.K, j], prm[PARAM.B, j], prm[PARAM.L, j], prm[PARAM.T, j]
        # (28e) written as (22) plus a(k) = a(k-1) + ∇a(k): algebraically identical, and ∇a
        # is not the difference of two large integrals.
        da_new = (T * T * out[OUT.f, j] - L * T * T * st[STATE.a, j] + B * st[STATE.da, j]) / (
            L * T * T + K * T + B
        )
        st[STATE.a, j] += da_new
        st[STATE.da, j] = da_new
        st[STATE.p_prev, j] = p[j]
        st[STATE.pd_prev, j] = pd[j]


@njit(cache=True, inline="always")
def vbpsmc_tick(axis, prm, st, pd, p, out):  # pragma: no cover - compiled
    """One tick of eq. (28) for one vector; layouts: :data:`~vbpsmc_gym.layouts.PARAM` etc.

    Rows are indexed in place: views would cost more than the arithmetic. The pieces
    other than (28d) are shared with ``vbpsmc_strict``, which replaces the force bound.
    """
    proxy_velocity(axis, prm, st, pd, p, out)
    force_star(prm, st, p, out)
    scaled_sat(out, OUT.f_star, prm, PARAM.F, axis, out, OUT.f)  # (28d): f(k) = F sat(f*(k)/F)
    integrate(prm, st, pd, p, out)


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
    law = LAW.vbpsmc
    name = "vbpsmc"
