"""VB-PSMC whose speed bound holds on the robot itself (``vbpsmc_strict``), beyond the paper.

The paper's VB-PSMC (28) bounds the *proxy's* velocity by ``V``; the robot follows the proxy
through the PID coupling, and after a large error it catches up faster than ``V`` (the arm's
end effector peaks at 1.09-1.26 ``V``). This law keeps (28a)-(28c) and (28e) and replaces the
force saturation (28d), the projection of ``f*`` onto the ball ``‖f‖ <= F``, by the projection
onto a convex set that also bounds the acceleration *along the motion*:

    C(k) = {f : ‖f‖ <= F,  n(k)ᵀ f <= β(k)}
    w = Λ̂⁻¹ v / ‖v‖,   n = w / ‖w‖,   β = (V - ‖v‖) / (τ_v ‖w‖)

with ``v = ∇p(k)/T`` the measured velocity, ``Λ̂⁻¹ = J M̂⁻¹ Jᵀ`` the task-space inverse inertia
of the model at ``q(k)`` (``M̂ = model_scale · M``) and ``τ_v`` a time constant [s]. ``‖w‖ nᵀ f``
is the acceleration that ``f`` gives along ``v`` (the other forces on the robot left out), so
``nᵀ f <= β`` is a discrete barrier on ``h = V - ‖v‖``: the speed approaches ``V`` no faster
than with time constant ``τ_v``, and a speed above ``V`` is braked. Where ``v = 0`` the set is
the ball, and wherever the half-space does not cut ``f*`` the law is (28) exactly. Because
(28e) integrates the projected ``f``, the proxy absorbs the cut as it absorbs the ``F`` bound.

The projection, in closed form (:func:`project`): ``f*`` itself if it lies in ``C``; else the
ball's projection ``F f*/‖f*‖`` if that satisfies the half-space; else the half-space's
projection ``f* - (nᵀf* - β) n`` if that lies in the ball; else the nearest point of the
intersection of the sphere ``‖f‖ = F`` and the plane ``nᵀf = β``: ``β n + √(F² - β²) t``, ``t``
the unit direction of ``f*``'s component across ``n``. Where ``β < -F`` (a speed so far above
``V`` that no force within ``F`` meets the barrier in one tick) ``C`` is empty and the law
brakes with all it has, ``f = -F n``.

In an env the shield supplies ``Λ̂⁻¹`` at every tick (``mj_solveM`` on the site's Jacobian);
the servo alone (``Servo.step``) takes an isotropic constant inertia, ``mass`` [kg]. Task
space only, ``norm="l2"``: in joint space per-joint bounds couple through ``M⁻¹``, and a bound
per joint would need a small QP at every tick, which this law does not solve.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numba import njit

import vbpsmc_gym._numba_cache  # noqa: F401  (first: the kernels' cache stamps)
from vbpsmc_gym.layouts import LAW, OUT, PARAM, STATE
from vbpsmc_gym.servos.base import Servo, VBPSMCStrictConfig
from vbpsmc_gym.servos.sat import scaled_sat
from vbpsmc_gym.servos.vbpsmc import force_star, integrate, proxy_velocity


@njit(cache=True, inline="always")
def project(out, src, dst, prm, n0, n1, n2, beta):  # pragma: no cover - compiled
    """Row ``src`` of ``out`` projected onto ``{‖f‖ <= F, nᵀ f <= beta}`` into row ``dst``.

    ``F = prm[PARAM.F, 0]`` (``inf``: no ball); ``n = (n0, n1, n2)`` a unit vector (its
    components past the rows' length 0). The ball's projection is VB-PSMC's own (28d),
    :func:`~vbpsmc_gym.servos.sat.scaled_sat`, bit for bit, and so is every result's norm
    check: ``‖f‖ <= F`` holds in floating point. Rows are indexed in place (no array is made:
    the loop allocates none). Returns the piece taken: 0 the row itself, 1 the ball's
    projection, 2 the half-space's, 3 the sphere-plane intersection's, 4 the empty set's
    braking ``-F n``.
    """
    m = out.shape[1]
    F = prm[PARAM.F, 0]
    x0 = out[src, 0]
    x1 = out[src, 1] if m > 1 else 0.0
    x2 = out[src, 2] if m > 2 else 0.0
    norm = math.sqrt(x0 * x0 + x1 * x1 + x2 * x2)
    scaled_sat(out, src, prm, PARAM.F, False, out, dst)  # the ball's projection, (28d)
    y0 = out[dst, 0]
    y1 = out[dst, 1] if m > 1 else 0.0
    y2 = out[dst, 2] if m > 2 else 0.0
    if n0 * y0 + n1 * y1 + n2 * y2 <= beta:
        return 1 if norm > F else 0
    along = n0 * x0 + n1 * x1 + n2 * x2
    if beta < -F:
        y0, y1, y2, piece = -F * n0, -F * n1, -F * n2, 4
    else:
        d = along - beta
        y0, y1, y2, piece = x0 - d * n0, x1 - d * n1, x2 - d * n2, 2
        if y0 * y0 + y1 * y1 + y2 * y2 > F * F:
            # On the sphere's circle in the plane: beta n + r t, t across n towards the row.
            r = math.sqrt(max(F * F - beta * beta, 0.0))
            t0, t1, t2 = x0 - along * n0, x1 - along * n1, x2 - along * n2
            across = math.sqrt(t0 * t0 + t1 * t1 + t2 * t2)
            if across == 0.0:  # the row along n: every direction across it is as near
                t0, t1, t2 = _across(n0, n1, n2, m)
                across = 1.0
            y0 = beta * n0 + r * t0 / across
            y1 = beta * n1 + r * t1 / across
            y2 = beta * n2 + r * t2 / across
            piece = 3
    # On (or at) the sphere: a few ulps inside it, so that ‖f‖ <= F however it is computed.
    ny = math.sqrt(y0 * y0 + y1 * y1 + y2 * y2)
    if ny > F * (1.0 - 2.0**-50):
        shrink = F * (1.0 - 2.0**-49) / ny
        y0, y1, y2 = y0 * shrink, y1 * shrink, y2 * shrink
    out[dst, 0] = y0
    if m > 1:
        out[dst, 1] = y1
    if m > 2:
        out[dst, 2] = y2
    return piece


@njit(cache=True, inline="always")
def _across(n0, n1, n2, m):  # pragma: no cover - compiled
    """A unit vector across ``(n0, n1, n2)`` in ``m`` coordinates (1: none, 0)."""
    if m == 1:
        return 0.0, 0.0, 0.0
    if m == 2:
        return -n1, n0, 0.0
    # n × e, e the axis along which n is smallest (never parallel to it)
    if abs(n0) <= abs(n1) and abs(n0) <= abs(n2):
        c0, c1, c2 = 0.0, n2, -n1
    elif abs(n1) <= abs(n2):
        c0, c1, c2 = -n2, 0.0, n0
    else:
        c0, c1, c2 = n1, -n0, 0.0
    s = math.sqrt(c0 * c0 + c1 * c1 + c2 * c2)
    return c0 / s, c1 / s, c2 / s


# Not inlined into the dispatch, unlike the other laws: compiled once, and called, its
# projection's branches would otherwise be compiled into every kernel of the loop anew
# (docs/speed.md: what that costs a cold start).
@njit(cache=True)
def vbpsmc_strict_tick(prm, st, pd, p, out, minv):  # pragma: no cover - compiled
    """One tick of the law (module docstring) for one vector of up to 3 coordinates (l2).

    ``minv``: the task-space inverse inertia ``Λ⁻¹`` ``(n, n)`` at ``q(k)`` (the model's;
    ``model_scale`` is applied here).
    """
    n = p.shape[0]
    T, V = prm[PARAM.T, 0], prm[PARAM.V, 0]
    proxy_velocity(False, prm, st, pd, p, out)  # (28a), (28b), as VB-PSMC's (Euclidean norm)
    force_star(prm, st, p, out)  # (28c), as VB-PSMC's
    speed_sq = 0.0
    for j in range(n):
        v = (p[j] - st[STATE.p_prev, j]) / T
        speed_sq += v * v
    speed = math.sqrt(speed_sq)
    # (28d'): the projection onto C(k); w = Λ̂⁻¹ v / ‖v‖, Λ̂⁻¹ = Λ⁻¹ / model_scale
    w0 = w1 = w2 = 0.0
    if speed > 0.0:
        c = 1.0 / (speed * prm[PARAM.model_scale, 0])
        for b in range(n):
            v = (p[b] - st[STATE.p_prev, b]) / T
            w0 += minv[0, b] * v * c
            if n > 1:
                w1 += minv[1, b] * v * c
            if n > 2:
                w2 += minv[2, b] * v * c
    wnorm = math.sqrt(w0 * w0 + w1 * w1 + w2 * w2)
    if wnorm > 0.0:
        beta = (V - speed) / (prm[PARAM.tau_v, 0] * wnorm)
        project(out, OUT.f_star, OUT.f, prm, w0 / wnorm, w1 / wnorm, w2 / wnorm, beta)
    else:  # at rest (or no inertia along v): the ball, as (28d)
        project(out, OUT.f_star, OUT.f, prm, 0.0, 0.0, 0.0, math.inf)
    integrate(prm, st, pd, p, out)  # (28e) as VB-PSMC's, with the projected f


class VBPSMCStrict(Servo):
    """VB-PSMC whose speed bound holds on the robot itself (module docstring).

    Args:
        K, B, L, T, F, H, V: As :class:`~vbpsmc_gym.servos.VBPSMC`'s (``V`` now bounds the
            robot's measured speed too).
        tau_v: The speed barrier's time constant [s].
        mass: The isotropic inertia [kg] of the servo alone (``Servo.step``); in an env the
            shield supplies the model's task-space inertia at every tick instead.
        model_scale: The inertia model's error, ``M̂ = model_scale · M`` (1: the model's).
        norm: ``"l2"`` only.

    Example:
        >>> import numpy as np
        >>> servo = VBPSMCStrict(V=0.25, mass=2.0)
        >>> servo.reset(np.zeros(2))
        >>> f = servo.step(np.array([0.4, 0.0]), np.zeros(2))
        >>> bool(np.linalg.norm(f) <= servo.config.F)
        True
    """

    Config = VBPSMCStrictConfig
    law = LAW.vbpsmc_strict
    name = "vbpsmc_strict"
    #: The law reads the task-space inverse inertia at every tick (the shield supplies it).
    needs_inertia = True

    #: The task-space inverse inertia ``Λ⁻¹`` [1/kg] that :meth:`step` uses, ``(n, n)`` or one
    #: per row ``(..., n, n)``; ``None``: ``I / mass``. (In an env the shield computes it from
    #: the model at every tick; set here, the servo alone replays that. A copy made by
    #: ``replace`` starts from ``None``, like its state.)
    inverse_inertia: np.ndarray | None = None

    def _inertia_input(self, rows: int, n: int) -> np.ndarray:
        """Every row's inverse inertia for :meth:`step`: :attr:`inverse_inertia`, or ``I/mass``.

        Raises:
            ValueError: For more than 3 coordinates (a point's), or an inverse inertia of
                another shape or not finite.
        """
        if n > 3:
            raise ValueError(f"vbpsmc_strict servos a point: 1 to 3 coordinates, got {n}")
        given = self.inverse_inertia
        if given is None:
            given = np.eye(n) / float(np.atleast_1d(self.config.mass)[0])  # (l2: one mass)
        given = np.asarray(given, dtype=np.float64)
        try:
            minv = np.broadcast_to(given, (*self.batch_shape, n, n)).reshape(rows, n, n)
        except ValueError:
            raise ValueError(f"inverse_inertia must be ({n}, {n}) or one per row, got shape "
                             f"{given.shape}") from None  # fmt: skip
        if not np.all(np.isfinite(minv)):
            raise ValueError("inverse_inertia must be finite")
        if self.inverse_inertia is not None and (
            not np.allclose(minv, np.swapaxes(minv, -1, -2), rtol=1e-9, atol=0.0)
            or np.any(np.linalg.eigvalsh(minv) < 0.0)
        ):
            raise ValueError("inverse_inertia must be symmetric positive semi-definite "
                             "(J M⁻¹ Jᵀ)")  # fmt: skip
        return np.ascontiguousarray(minv)


def inverse_inertia_of(model: Any, data: Any, jacobian: np.ndarray) -> np.ndarray:
    """``Λ⁻¹ = J M⁻¹ Jᵀ`` for a point's Jacobian ``(dims, nv)`` at ``data``'s state.

    What the shield computes at every tick for this law (with MuJoCo's ``mj_solveM`` on the
    factorised mass matrix: ``data`` forward-computed at its state), for the servo alone
    (:attr:`VBPSMCStrict.inverse_inertia`) and for checks.
    """
    import mujoco

    jac = np.ascontiguousarray(jacobian, dtype=np.float64)
    solved = np.zeros_like(jac)
    mujoco.mj_solveM(model, data, solved, jac)
    return jac @ solved.T
