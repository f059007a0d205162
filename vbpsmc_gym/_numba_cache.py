"""Numba's on-disk cache of the kernels, kept in step with every file they are compiled from.

Numba (``cache=True``) re-compiles a cached function when the source file that defines it
changes, but not when a function it calls from *another* file does: the servo laws
(``servos/pid.py``, ...) and ``sat`` (``servos/sat.py``) are compiled into the env's 1 kHz
loop (``envs/_kernels.py``) and the vector env's (``envs/vector.py``), so an edited law
would keep running in its old form there while ``Servo.step`` ran the new one. Every module
that defines cached kernels imports this one first: its cache locators (numba's own, for the
files of :data:`KERNEL_SOURCES` only) stamp each kernel with a hash of *all* those files, so
that an edit of any of them re-compiles every kernel once (tens of seconds), and nothing else
changes: where the cache lives, how numba names and loads its entries.
"""

from __future__ import annotations

import functools
import hashlib
import os
import warnings
from pathlib import Path
from typing import Any

import numba
from numba.core import caching

_PACKAGE = Path(__file__).resolve().parent
#: The files compiled into the kernels, relative to the package: those defining cached
#: kernels, ``_mjcall.py``, whose intrinsics they inline, and ``layouts.py`` and ``robot.py``,
#: whose constants numba freezes into them (tests/test_numba_cache.py checks that every file
#: with a cached kernel is here).
KERNEL_SOURCES = (
    "layouts.py",
    "robot.py",
    "servos/sat.py",
    "servos/pid.py",
    "servos/psmc.py",
    "servos/vbpsmc.py",
    "servos/pid_sat.py",
    "servos/cascade.py",
    "servos/otg_pid.py",
    "servos/vbpsmc_strict.py",
    "servos/kernels.py",
    "envs/_mjcall.py",
    "envs/_kernels.py",
    "envs/vector.py",
)
_PATHS = tuple(_PACKAGE / name for name in KERNEL_SOURCES)
# Real paths on both sides: a package imported through a symbolic link is still ours.
_KERNEL_FILES = frozenset(os.path.normcase(os.path.realpath(path)) for path in _PATHS)


@functools.cache
def _digest(stats: tuple[tuple[int, int], ...]) -> bytes:
    """SHA-256 over the kernel sources (keyed on their stats: an edit is hashed anew)."""
    sha = hashlib.sha256()
    for path in _PATHS:
        sha.update(path.read_bytes())
    return sha.digest()


def sources_digest() -> bytes:
    """The stamp of every kernel: a hash of all :data:`KERNEL_SOURCES` as they are now."""
    return _digest(tuple((s.st_mtime_ns, s.st_size) for s in map(os.stat, _PATHS)))


def _ours(py_file: str) -> bool:
    return os.path.normcase(os.path.realpath(py_file)) in _KERNEL_FILES


class _WholeSourceStamp:
    """A numba locator mixin: the stamp covers every kernel source, not the function's file."""

    def get_source_stamp(self) -> bytes:
        return sources_digest()

    @classmethod
    def from_function(cls, py_func: Any, py_file: str) -> Any:
        """The locator for one of the kernels; ``None`` hands any other function to numba's."""
        if not _ours(py_file):
            return None
        return super().from_function(py_func, py_file)


def _numba(name: str) -> Any:
    """One of numba's caching classes: public since numba 0.6x, underscored before."""
    return getattr(caching, name, None) or getattr(caching, "_" + name, None)


def _install() -> bool:
    """Put the locators ahead of numba's own, in numba's order; False where numba lacks them.

    Numba's classes then serve every other function. ``NUMBA_CACHE_LOCATOR_CLASSES``, where
    set, replaces the list: numba's per-file stamps apply then.
    """
    bases = [_numba(name) for name in ("UserProvidedCacheLocator", "InTreeCacheLocator",
                                       "UserWideCacheLocator")]  # fmt: skip
    impl = _numba("CacheImpl")
    if None in bases or impl is None or not isinstance(impl.__dict__.get("_locator_classes"), list):
        warnings.warn(
            f"numba {numba.__version__} has no cache locators that vbpsmc_gym knows: an edited "
            "kernel file re-compiles only its own kernels (delete __pycache__/*.nb? after edits)",
            RuntimeWarning,
            stacklevel=2,
        )
        return False
    ours = [type(f"_{b.__name__.lstrip('_')}", (_WholeSourceStamp, b), {}) for b in bases]
    classes = impl._locator_classes
    if not any(issubclass(c, _WholeSourceStamp) for c in classes):
        classes[:0] = ours
    return True


#: Whether the kernels' stamps cover all :data:`KERNEL_SOURCES` (False: numba's own, per file).
INSTALLED = _install()
