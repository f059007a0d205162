"""Calling MuJoCo's C functions ``mj_step1``/``mj_step2`` from numba-compiled code.

The env's 1 kHz loop runs as one compiled call per ``env.step``: the servo tick, then
``mj_step2`` and ``mj_step1`` of the very ``libmujoco`` the Python bindings loaded (``dlopen`` of
the same file returns the same library), through their addresses. The addresses are passed as
arguments, so the compiled loop can be cached on disk and reused across processes.

MuJoCo *errors* (not warnings) raised inside such a call are not turned into Python exceptions
as the bindings do; MuJoCo's default handler then ends the process. The arm model raises none
in practice (its memory is sized statically); divergence is a *warning*, which the loop checks.
"""

from __future__ import annotations

import ctypes
from pathlib import Path

import mujoco
from llvmlite import ir
from numba import types
from numba.extending import intrinsic


def _library() -> ctypes.CDLL | None:
    folder = Path(mujoco.__file__).resolve().parent
    for pattern in ("libmujoco.so*", "libmujoco*.dylib", "mujoco.dll"):
        for path in sorted(folder.glob(pattern)):
            try:
                return ctypes.CDLL(str(path))
            except OSError:  # pragma: no cover - a broken install
                continue
    return None  # pragma: no cover - only where the wheel's layout differs


_LIB = _library()


def function_address(name: str) -> int:
    """Address of a MuJoCo C function, or 0 if the library could not be located."""
    if _LIB is None:  # pragma: no cover
        return 0
    return int(ctypes.cast(getattr(_LIB, name), ctypes.c_void_p).value)


STEP1 = function_address("mj_step1")
STEP2 = function_address("mj_step2")


@intrinsic
def call_model_data(typingctx, fn, m, d):  # pragma: no cover - compiled
    """Call ``void fn(const mjModel* m, mjData* d)`` given the three addresses as int64."""
    sig = types.void(types.int64, types.int64, types.int64)

    def codegen(context, builder, signature, args):
        fn_addr, m_addr, d_addr = args
        ptr = ir.IntType(8).as_pointer()
        fnty = ir.FunctionType(ir.VoidType(), [ptr, ptr])
        callee = builder.inttoptr(fn_addr, fnty.as_pointer())
        builder.call(callee, [builder.inttoptr(m_addr, ptr), builder.inttoptr(d_addr, ptr)])
        return context.get_dummy_value()

    return sig, codegen
