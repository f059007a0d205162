"""Helpers shared by the test modules (``tests/`` is on ``sys.path`` under pytest)."""

from __future__ import annotations

from typing import Any

import numpy as np


def assert_same(a: Any, b: Any, path: str = "") -> None:
    """Bit-identical comparison of nested dicts / tuples / arrays / scalars."""
    if isinstance(a, dict):
        assert isinstance(b, dict) and set(a) == set(b), f"{path}: keys {set(a) ^ set(b)}"
        for k in a:
            assert_same(a[k], b[k], f"{path}.{k}")
    elif isinstance(a, (list, tuple)):
        assert isinstance(b, type(a)) and len(a) == len(b), path
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            assert_same(x, y, f"{path}[{i}]")
    elif isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        np.testing.assert_array_equal(a, b, err_msg=path, strict=True)
    else:
        assert type(a) is type(b) and (a == b or (a != a and b != b)), f"{path}: {a!r} != {b!r}"


def aggressive(env: Any) -> np.ndarray:
    """Command the goal at once and hold it (an over-eager policy)."""
    base = env.unwrapped
    return np.clip(base.action_for(base.goal), -1, 1)


def pre_shield_state(env: Any) -> dict[str, Any]:
    """``env.__getstate__()`` as the env pickled it before it stood on a ``Shield``.

    Then the env held the loop's arrays, the servo, the model and data under its own names
    (``SHIELD_FROM_ENV``), and decided the loop itself (``_fused``, ``_in_vector``).
    """
    from vbpsmc_gym.envs._pickles import SHIELD_FROM_ENV

    state = env.__getstate__()
    shield = state.pop("shield").__getstate__()
    for key, old in SHIELD_FROM_ENV.items():
        state[old] = shield[key]
    state["_fused"] = not shield["python_loop"]
    state["_in_vector"] = shield["compiled_only"] is not None
    state["_model_file"] = ""
    del state["_timestep"]
    return state


def touch_then_sleep(path: str, seconds: float, fail: bool) -> None:
    """A task of the local pool's tests: mark that it started, then fail or take a while."""
    import time
    from pathlib import Path

    Path(path).touch()
    if fail:
        raise ValueError(f"task {Path(path).name} failed")
    time.sleep(seconds)
