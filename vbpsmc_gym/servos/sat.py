"""The saturation function of the paper, eq. (3), in the one place every law uses it.

``sat(x) = x / ||x||`` if ``||x|| > 1`` else ``x`` (eq. 3). The servo laws need it scaled,
``X sat(x / X)`` (eqs. 20, 28b, 28d, 29b), which :func:`scaled_sat` computes without dividing by
``X`` so that ``X = inf`` ("no bound") returns ``x`` exactly instead of ``inf * 0 = nan``.

Two norms are supported:

* ``"l2"``: the paper's multidimensional saturation on the Euclidean norm of the vector;
* ``"axis"``: each coordinate saturated on its own (``clip(x, -X, X)``), i.e. ``n`` independent
  one-dimensional laws, the per-joint bounds named as future work in the paper's conclusion.
"""

from __future__ import annotations

import numpy as np
from numba import njit

import vbpsmc_gym._numba_cache  # noqa: F401  (first: the kernels' cache stamps)

NORMS = ("l2", "axis")


@njit(cache=True, inline="always")
def scaled_sat(x, xr, bound, br, axis, out, orow):  # pragma: no cover - compiled
    """Write ``X sat(x / X)`` for the vector ``x[xr]`` into ``out[orow]``.

    Rows of 2-D arrays rather than 1-D views, because creating array views costs more than
    the arithmetic in a compiled 1 kHz loop.

    Args:
        x: Array of shape ``(m, n)``.
        xr: The row of ``x`` to saturate.
        bound: Bounds ``X`` of shape ``(k, n)``; ``inf`` means no bound.
        br: The row of ``bound`` to use; with ``axis=False`` only ``bound[br, 0]`` is used.
        axis: ``False`` for the Euclidean norm (eq. 3), ``True`` for per-coordinate bounds.
        out: Output array.
        orow: The row of ``out`` to write; not the same row of the same array as ``x``.
    """
    n = x.shape[1]
    if axis:
        for j in range(n):
            out[orow, j] = min(max(x[xr, j], -bound[br, j]), bound[br, j])
        return
    sq = 0.0
    for j in range(n):
        sq += x[xr, j] * x[xr, j]
    norm = np.sqrt(sq)
    X = bound[br, 0]
    if norm > X:
        scale = X / norm
        # Rounding can leave ||x * X/||x|||| an ulp above X. Shrink the scale by ulps until the
        # norm is 2 ulps below X, so that ||f|| <= F holds in floating point however the norm is
        # computed afterwards (with or without fused multiply-adds), not only approximately.
        target = X * (1.0 - 2.0**-51)
        for _ in range(16):
            sq2 = 0.0
            for j in range(n):
                y = x[xr, j] * scale
                sq2 += y * y
            if np.sqrt(sq2) <= target:
                break
            scale *= 1.0 - 2.0**-52
        for j in range(n):
            out[orow, j] = x[xr, j] * scale
    else:
        for j in range(n):
            out[orow, j] = x[xr, j]


@njit(cache=True)
def _sat_rows(x, bound, axis, out):  # pragma: no cover - compiled
    for i in range(x.shape[0]):
        scaled_sat(x, i, bound, 0, axis, out, i)


def sat(x: np.ndarray, bound: float | np.ndarray = 1.0, norm: str = "l2") -> np.ndarray:
    """Saturate every vector of ``x`` (last axis) to norm ``X``, i.e. ``X·sat(x/X)``, eq. (3).

    Args:
        x: Array of shape ``(..., n)``; every leading index is an independent vector.
        bound: ``X > 0`` (``inf`` allowed): a scalar, or shape ``(n,)`` with ``norm="axis"``.
            The default 1 is the paper's unit saturation ``sat(x)``.
        norm: ``"l2"`` (eq. 3) or ``"axis"`` (per coordinate).

    Returns:
        Array of the shape of ``x``.

    Raises:
        ValueError: For an unknown norm or a non-positive/NaN bound.
    """
    if norm not in NORMS:
        raise ValueError(f"norm must be one of {NORMS}, got {norm!r}")
    x = np.asarray(x, dtype=np.float64)
    if x.ndim == 0:
        raise ValueError("x must have at least one dimension (..., n)")
    n = x.shape[-1]
    b = np.broadcast_to(np.asarray(bound, dtype=np.float64), (n,)).copy()
    if np.any(np.isnan(b)) or np.any(b <= 0):
        raise ValueError(f"bound must be positive (inf allowed), got {bound!r}")
    if norm == "l2" and np.any(b != b[0]):
        raise ValueError("with norm='l2' the bound must be a scalar")
    x2 = np.ascontiguousarray(x.reshape(-1, n))
    out = np.empty_like(x2)
    _sat_rows(x2, b.reshape(1, n), norm == "axis", out)
    return out.reshape(x.shape)
