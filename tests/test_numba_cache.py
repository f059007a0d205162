"""Numba's on-disk cache follows edits of every file compiled into a kernel (_numba_cache)."""

from __future__ import annotations

import importlib
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numba
from numba.core.caching import FunctionCache

import vbpsmc_gym
from vbpsmc_gym import _numba_cache

PACKAGE = Path(vbpsmc_gym.__file__).resolve().parent


# Numba code outside the kernels: the bench's empty physics, a cfunc it installs by address.
_NOT_IN_KERNELS = {"bench.py"}
# No numba code, but compiled into the kernels: numba freezes its layouts' indices.
_FROZEN_INTO_KERNELS = {"layouts.py", "robot.py"}


def test_every_file_with_a_cached_kernel_is_stamped_by_all_of_them() -> None:
    numba_code = {
        path.relative_to(PACKAGE).as_posix()
        for path in PACKAGE.rglob("*.py")
        if re.search(r"@(njit|jit|intrinsic|cfunc|generated_jit|overload)\b", path.read_text())
    }
    with_kernels = {name for name in numba_code if "cache=True" in (PACKAGE / name).read_text()}
    assert _numba_cache.INSTALLED
    # Every file whose numba code can be compiled into a cached kernel is hashed into its stamp.
    kernel_sources = set(_numba_cache.KERNEL_SOURCES)
    assert with_kernels and numba_code - _NOT_IN_KERNELS == kernel_sources - _FROZEN_INTO_KERNELS
    assert _FROZEN_INTO_KERNELS <= kernel_sources
    n = 0
    for name in with_kernels:
        module = importlib.import_module("vbpsmc_gym." + name[:-3].replace("/", "."))
        for obj in vars(module).values():
            if isinstance(obj, numba.core.dispatcher.Dispatcher) and isinstance(
                obj._cache, FunctionCache
            ):
                locator = obj._cache._impl.locator
                assert isinstance(locator, _numba_cache._WholeSourceStamp), obj
                assert locator.get_source_stamp() == _numba_cache.sources_digest()
                n += 1
    assert n >= len(with_kernels)


# PSMC's force for a 0.3 m error: the gains saturate it at F = 80 N (eq. 29), through sat
# (servos/sat.py), which numba compiles into the servo's kernel (servos/kernels.py).
_FORCE = """
import numpy as np
import vbpsmc_gym
from vbpsmc_gym.servos import PSMC
assert vbpsmc_gym.__file__.startswith(%r), vbpsmc_gym.__file__
servo = PSMC()
servo.reset(np.zeros(2))
print(servo.step(np.array([0.3, 0.0]), np.zeros(2))[0])
"""


def test_an_edit_in_another_file_recompiles_the_kernel_that_inlines_it(tmp_path: Path) -> None:
    copy = tmp_path / "vbpsmc_gym"
    shutil.copytree(PACKAGE, copy, ignore=shutil.ignore_patterns("__pycache__"))
    env = {**os.environ, "PYTHONPATH": str(tmp_path), "NUMBA_DEBUG_CACHE": "1"}
    env.pop("NUMBA_CACHE_DIR", None)  # the copy's own __pycache__

    def force() -> tuple[float, str]:
        # In tmp_path: python -c puts the working directory first on sys.path.
        run = subprocess.run([sys.executable, "-c", _FORCE % str(copy)], capture_output=True,
                             text=True, env=env, cwd=tmp_path, timeout=300)  # fmt: skip
        assert run.returncode == 0, run.stderr[-3000:]
        *log, value = run.stdout.strip().splitlines()
        return float(value), "\n".join(log)

    value, log = force()
    assert 79.9 < value <= 80.0 and "data saved" in log
    value_again, log = force()  # nothing edited: loaded, not compiled again
    assert value_again == value and "data loaded" in log and "data saved" not in log, log
    sat = copy / "servos" / "sat.py"
    text = sat.read_text()
    line = "            out[orow, j] = x[xr, j] * scale\n"
    assert text.count(line) == 1
    sat.write_text(text.replace(line, "            out[orow, j] = 0.5 * x[xr, j] * scale\n"))
    halved, log = force()
    assert "data saved" in log
    assert abs(halved - value / 2) < 1e-9  # numba's per-file stamps would keep 80 N here


def test_the_kernels_are_ours_through_a_symbolic_link(tmp_path: Path) -> None:
    link = tmp_path / "linked"
    link.symlink_to(PACKAGE / "servos", target_is_directory=True)
    assert _numba_cache._ours(str(link / "sat.py"))
    assert not _numba_cache._ours(str(PACKAGE / "bench.py"))
