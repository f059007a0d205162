"""Compiled dispatch over the three laws, shared by ``Servo.step`` and the environments."""

from __future__ import annotations

from numba import njit

import vbpsmc_gym._numba_cache  # noqa: F401  (first: the kernels' cache stamps)
from vbpsmc_gym.layouts import LAW
from vbpsmc_gym.servos.pid import pid_tick
from vbpsmc_gym.servos.psmc import psmc_tick
from vbpsmc_gym.servos.vbpsmc import vbpsmc_tick


@njit(cache=True, inline="always")
def tick(law, axis, prm, st, pd, p, out):  # pragma: no cover - compiled
    """One tick of law ``law`` (:data:`~vbpsmc_gym.layouts.LAW`) for one vector.

    Raises:
        ValueError: For a law id with no compiled kernel (no fallback to another law).
    """
    if law == LAW.pid:
        pid_tick(axis, prm, st, pd, p, out)
    elif law == LAW.psmc:
        psmc_tick(axis, prm, st, pd, p, out)
    elif law == LAW.vbpsmc:
        vbpsmc_tick(axis, prm, st, pd, p, out)
    else:
        raise ValueError("unknown servo law id (see vbpsmc_gym.layouts.LAW)")


@njit(cache=True)
def step_rows(law, axis, prm, st, pd, p, out):  # pragma: no cover - compiled
    """One tick for every row of ``(m, n)`` inputs with ``(m, 4, n)`` state and outputs."""
    for i in range(p.shape[0]):
        tick(law, axis, prm, st[i], pd[i], p[i], out[i])
