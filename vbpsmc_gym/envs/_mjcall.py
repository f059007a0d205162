"""Calling MuJoCo's C functions ``mj_step1``/``mj_step2`` from numba-compiled code.

The env's 1 kHz loop runs as one compiled call per ``env.step``: the servo tick, then
``mj_step2`` and ``mj_step1`` of the very ``libmujoco`` the Python bindings loaded (``dlopen`` of
the same file returns the same library), through their addresses. The addresses are passed as
arguments, so the compiled loop can be cached on disk and reused across processes.

MuJoCo *errors* (not warnings) raised inside such a call are not turned into Python exceptions
as the bindings do; MuJoCo's default handler then ends the process. The one the arm runs into
in practice is an arena too small for its contacts, so the env steps a model whose ``<size>``
makes the arena smaller than MuJoCo's own sizing in Python (``VBPSMCArmEnv.python_loop_reason``);
divergence is a *warning*, which the loop checks.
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
SOLVEM = function_address("mj_solveM")

# MuJoCo's global timer callback. MuJoCo calls it around every stage of mj_step (about 30
# times per step) to fill mjData.timer; the Python bindings install one that reads the clock.
_TIMER = None if _LIB is None else ctypes.c_void_p.in_dll(_LIB, "mjcb_time")
_BINDINGS_TIMER = None if _TIMER is None else _TIMER.value


def set_mujoco_timers(enabled: bool) -> bool:
    """Switch MuJoCo's profiling timers on or off for the whole process.

    MuJoCo's Python bindings install a clock as ``mjcb_time``, which MuJoCo reads about 30
    times per ``mj_step`` to fill ``mjData.timer``. For a model as small as the arm that clock
    is a third of the physics' cost (``make bench`` measures both). Off sets ``mjcb_time`` to
    NULL: MuJoCo then skips the timing (``data.timer`` stays 0, also for a callback installed
    with ``mujoco.set_mjcb_time``) and nothing else changes, the simulation is bit-identical.
    On restores the callback found when this module was imported.

    Args:
        enabled: Whether MuJoCo times its stages.

    Returns:
        Whether the timers were on before the call.

    Raises:
        RuntimeError: If MuJoCo's C library could not be located.
    """
    if _TIMER is None:  # pragma: no cover - only where the wheel's layout differs
        raise RuntimeError("MuJoCo's C library was not found; its timers cannot be switched")
    was_on = _TIMER.value is not None
    _TIMER.value = _BINDINGS_TIMER if enabled else None
    return was_on


# Offset of mjOption.disableflags from the start of mjModel, once found (see below).
_FLAGS_OFFSET: int | None = None


def _flags_field(model: mujoco.MjModel, address: int) -> bool:
    """Whether the int32 at ``address`` follows ``model.opt.disableflags`` (restored after)."""
    field = ctypes.c_int32.from_address(address)
    old = model.opt.disableflags
    try:
        for probe in (0x2A5A, 0x1C3):
            model.opt.disableflags = probe
            if field.value != probe:
                return False
    finally:
        model.opt.disableflags = old
    return field.value == old


def disableflags_address(model: mujoco.MjModel) -> int:
    """Address of ``model.opt.disableflags`` inside the mjModel struct, or 0 if not found.

    The compiled step writes MuJoCo's collision flag itself (``skip_parked_collisions``), so it
    needs the field's address, which the bindings do not expose. It is found by setting the
    field to probe values and looking for them among the ints that follow ``opt.gravity`` (a
    field of the same struct whose address numpy gives): the one place that follows every
    probe. The offset found once serves every later model, each checked the same way.
    """
    global _FLAGS_OFFSET
    if _FLAGS_OFFSET is not None and _flags_field(model, model._address + _FLAGS_OFFSET):
        return model._address + _FLAGS_OFFSET
    start = model.opt.gravity.ctypes.data  # mjOption's ints come after its doubles
    window = (ctypes.c_int32 * 128).from_address(start)  # inside mjModel (mjVisual follows)
    old = model.opt.disableflags
    found = set(range(len(window)))
    try:
        for probe in (0x2A5A, 0x1C3, 0x7FF0):
            model.opt.disableflags = probe
            found &= {i for i in found if window[i] == probe}
    finally:
        model.opt.disableflags = old
    if len(found) != 1:  # pragma: no cover - only for a MuJoCo with another layout
        return 0
    address = start + 4 * found.pop()
    if not _flags_field(model, address):  # pragma: no cover - as above
        return 0
    _FLAGS_OFFSET = address - model._address
    return address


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


@intrinsic
def call_solve_m(typingctx, fn, m, d, x, y, n):  # pragma: no cover - compiled
    """Call ``void mj_solveM(const mjModel* m, mjData* d, mjtNum* x, const mjtNum* y, int n)``.

    Every argument an int64: the function's, the structs' and the arrays' addresses, and the
    number of right-hand sides (``x = M⁻¹ y`` for ``n`` rows of ``nv``).
    """
    sig = types.void(types.int64, types.int64, types.int64, types.int64, types.int64,
                     types.int64)  # fmt: skip

    def codegen(context, builder, signature, args):
        fn_addr, m_addr, d_addr, x_addr, y_addr, count = args
        ptr = ir.IntType(8).as_pointer()
        dbl = ir.DoubleType().as_pointer()
        i32 = ir.IntType(32)
        fnty = ir.FunctionType(ir.VoidType(), [ptr, ptr, dbl, dbl, i32])
        callee = builder.inttoptr(fn_addr, fnty.as_pointer())
        builder.call(callee, [builder.inttoptr(m_addr, ptr), builder.inttoptr(d_addr, ptr),
                              builder.inttoptr(x_addr, dbl), builder.inttoptr(y_addr, dbl),
                              builder.trunc(count, i32)])  # fmt: skip
        return context.get_dummy_value()

    return sig, codegen
