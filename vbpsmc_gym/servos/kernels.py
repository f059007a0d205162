"""Compiled dispatch over the servo laws, shared by ``Servo.step`` and the environments.

The built-in laws (:data:`~vbpsmc_gym.layouts.LAW`) are compiled into the dispatch; a law of
one's own is a compiled function too (:func:`compiled_law`), which the dispatch calls through
its address (:data:`~vbpsmc_gym.layouts.EXTERNAL_LAW`): in ``Servo.step``, the env's 1 kHz
loop and the vector env alike, without leaving compiled code.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from llvmlite import ir
from numba import carray, cfunc, njit, types
from numba.extending import intrinsic

import vbpsmc_gym._numba_cache  # noqa: F401  (first: the kernels' cache stamps)
from vbpsmc_gym.layouts import EXTERNAL_LAW, LAW, OUT, PARAM, STATE
from vbpsmc_gym.servos.cascade import cascade_tick
from vbpsmc_gym.servos.otg_pid import otg_pid_tick
from vbpsmc_gym.servos.pid import pid_tick
from vbpsmc_gym.servos.pid_sat import pid_sat_tick, slew_pid_tick
from vbpsmc_gym.servos.psmc import psmc_tick
from vbpsmc_gym.servos.vbpsmc import vbpsmc_tick
from vbpsmc_gym.servos.vbpsmc_strict import vbpsmc_strict_tick

# The C signature of a law's kernel: int64 law(int64 axis, int64 n, double* params,
# double* state, double* p_d, double* p, double* out), with params (10, n), state (4, n) and
# out (4, n) row-major (PARAM, STATE, OUT) and p_d, p of n numbers; it returns 0, or 1 where
# the tick raised (a C function cannot raise: the dispatch raises instead).
LAW_SIGNATURE = types.int64(types.int64, types.int64, *(types.CPointer(types.float64),) * 5)
N_PARAM, N_STATE, N_OUT = len(PARAM), len(STATE), len(OUT)
# The kernels made by compiled_law, by address: only those may be called (and they stay alive).
_KERNELS: dict[int, Any] = {}


@intrinsic
def _call_law(typingctx, fn, axis, n, prm, st, pd, p, out):  # pragma: no cover - compiled
    """Call the kernel at address ``fn`` (:data:`LAW_SIGNATURE`) on the arrays' data; its status."""
    arrays = (prm, st, pd, p, out)
    if not all(
        isinstance(a, types.Array) and a.dtype == types.float64 and a.layout == "C" for a in arrays
    ):
        return None  # the kernel reads them as contiguous doubles: nothing else compiles
    sig = types.int64(types.int64, types.int64, types.int64, *arrays)

    def codegen(context, builder, signature, args):
        dbl = ir.DoubleType().as_pointer()
        i64 = ir.IntType(64)
        data = [
            builder.bitcast(context.make_array(ty)(context, builder, value).data, dbl)
            for ty, value in zip(signature.args[3:], args[3:], strict=True)
        ]
        fnty = ir.FunctionType(i64, [i64, i64] + [dbl] * 5)
        callee = builder.inttoptr(args[0], fnty.as_pointer())
        return builder.call(callee, [args[1], args[2], *data])

    return sig, codegen


@njit(cache=True, inline="always")
def tick(law, fn, axis, prm, st, pd, p, out, ref, minv):  # pragma: no cover - compiled
    """One tick of law ``law`` (:data:`~vbpsmc_gym.layouts.LAW`) for one vector.

    ``fn``: the address of an external law's kernel (``law`` = ``EXTERNAL_LAW``), else 0;
    ``ref``: the tick's reference from a generator (:data:`~vbpsmc_gym.layouts.REF`, made in
    Python before the tick: ``otg_pid``; the other laws do not read it); ``minv``: the
    task-space inverse inertia ``(n, n)`` at the tick (``vbpsmc_strict``; the others do not
    read it). Every array is C-contiguous (the loop's, or rows of ``Servo``'s).

    Raises:
        ValueError: For a law id with no kernel (no fallback to another law), or an external
            kernel that raised.
    """
    if law == LAW.pid:
        pid_tick(axis, prm, st, pd, p, out)
    elif law == LAW.psmc:
        psmc_tick(axis, prm, st, pd, p, out)
    elif law == LAW.vbpsmc:
        vbpsmc_tick(axis, prm, st, pd, p, out)
    elif law == LAW.pid_sat:
        pid_sat_tick(axis, prm, st, pd, p, out)
    elif law == LAW.slew_pid:
        slew_pid_tick(axis, prm, st, pd, p, out)
    elif law == LAW.cascade:
        cascade_tick(axis, prm, st, pd, p, out)
    elif law == LAW.otg_pid:
        otg_pid_tick(axis, prm, st, pd, p, out, ref)
    elif law == LAW.vbpsmc_strict:
        vbpsmc_strict_tick(prm, st, pd, p, out, minv)
    elif law == EXTERNAL_LAW and fn != 0:
        axis_flag = np.int64(1 if axis else 0)
        if _call_law(fn, axis_flag, np.int64(p.shape[0]), prm, st, pd, p, out) != 0:
            raise ValueError("the servo law's kernel raised (see the message printed above)")
    else:
        raise ValueError("unknown servo law id (see vbpsmc_gym.layouts.LAW)")


@njit(cache=True)
def step_rows(law, fn, axis, prm, st, pd, p, out, ref, minv):  # pragma: no cover - compiled
    """One tick for every row of ``(m, n)`` inputs with ``(m, 4, n)`` state and outputs.

    ``ref``: every row's reference of the tick ``(m, len(REF), n)``; ``minv``: every row's
    inverse inertia ``(m, n, n)`` (see :func:`tick`).
    """
    for i in range(p.shape[0]):
        tick(law, fn, axis, prm, st[i], pd[i], p[i], out[i], ref[i], minv[i])


def compiled_law(law_tick: Callable[..., None]) -> Any:
    """A servo law's kernel, from a numba ``@njit`` tick of the built-in laws' form.

    ``law_tick(axis, prm, st, pd, p, out)``: ``axis`` (bool) whether bounds act per
    coordinate; ``prm`` the gains ``(10, n)`` (rows :data:`~vbpsmc_gym.layouts.PARAM`); ``st``
    the state ``(4, n)`` (:data:`~vbpsmc_gym.layouts.STATE`: it must leave ``p_prev`` and
    ``pd_prev`` at ``p`` and ``pd``); ``pd``, ``p`` the command and the measured position; it
    writes ``out`` ``(4, n)`` (:data:`~vbpsmc_gym.layouts.OUT`: ``f`` and the internal terms).
    A ``Servo`` subclass holding the result as its ``kernel`` runs it in ``Servo.step`` and in
    the envs' compiled loops (``docs/extending.md``). Where the tick raises, ``Servo.step`` or
    the env's step raises ``ValueError`` (numba prints the tick's own exception first; the env
    then needs a reset).

    Returns:
        A numba ``cfunc`` of :data:`LAW_SIGNATURE` (compiled now; ``.address`` is its address).
    """

    def law(axis, n, prm, st, pd, p, out):  # pragma: no cover - compiled
        try:
            law_tick(
                axis != 0,
                carray(prm, (N_PARAM, n)),
                carray(st, (N_STATE, n)),
                carray(pd, n),
                carray(p, n),
                carray(out, (N_OUT, n)),
            )
        except Exception:  # a C function cannot raise: the status says it, the dispatch raises
            return 1
        return 0

    kernel = cfunc(LAW_SIGNATURE)(law)
    _KERNELS[kernel.address] = kernel
    return kernel


def is_law_kernel(kernel: Any) -> bool:
    """Whether ``kernel`` was made by :func:`compiled_law` (so its signature is the loop's)."""
    return kernel is not None and _KERNELS.get(getattr(kernel, "address", None)) is kernel
