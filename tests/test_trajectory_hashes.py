"""Bit-for-bit behaviour pinned by hashes of whole trajectories.

Every servo x space x event preset (``none``, ``hard``) of ``VBPSMCArm-v0`` runs one
seeded episode with a seeded, partly saturating policy (one NaN action included) and the
substep record on; the native vector env runs the ``hard`` preset across an autoreset. Each
run's observations, rewards, terminations and every ``info`` number (the substep record
included) are hashed; the hashes in ``trajectory_hashes.json`` were recorded before the
shield-layer redesign, so any refactor that changes a trajectory fails here.

Entries that ``info`` gained after the hashes were recorded (:data:`ADDED`) are left out of
them: they add numbers, and change none of those recorded.

A change of arithmetic that an issue asks for is the only reason to record them anew:
``VBPSMC_WRITE_HASHES=1 pytest tests/test_trajectory_hashes.py`` rewrites the file, and the
commit says which trajectories changed and why.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

import vbpsmc_gym  # noqa: F401  (registers the env)
from vbpsmc_gym.faults import apply_faults

HASHES = Path(__file__).with_name("trajectory_hashes.json")
SERVOS = ("pid", "psmc", "vbpsmc")
SPACES = ("task", "joint")
PRESETS = ("none", "hard")
STEPS = 200  # one whole episode (the registered time limit)
VECTOR_ARMS, VECTOR_STEPS = 3, 230  # past the first autoreset
#: ``info["substeps"]`` keys added since the hashes were recorded (with the vector env's masks).
ADDED = {"qvel", "_qvel"}


def _as_recorded(info: dict[str, Any]) -> dict[str, Any]:
    """``info`` without the entries added since the hashes were recorded (:data:`ADDED`)."""
    if "substeps" not in info:
        return info
    return {**info, "substeps": {k: v for k, v in info["substeps"].items() if k not in ADDED}}


def _feed(h: Any, value: Any) -> None:
    """Feed ``value`` into the hash ``h`` exactly: dtype, shape and bytes; keys sorted."""
    if isinstance(value, dict):
        for key in sorted(value, key=str):
            h.update(f"<{key}>".encode())
            _feed(h, value[key])
    elif isinstance(value, np.ndarray) and value.dtype == object:
        h.update(f"object{value.shape}".encode())
        for item in value.ravel():
            _feed(h, item)
    elif isinstance(value, np.ndarray):
        array = np.ascontiguousarray(value)
        h.update(f"{array.dtype.str}{array.shape}".encode())
        h.update(array.tobytes())
    elif isinstance(value, bool | np.bool_):
        h.update(b"T" if value else b"F")
    elif isinstance(value, float | np.floating):
        h.update(float(value).hex().encode())
    elif isinstance(value, int | np.integer):
        h.update(f"i{int(value)}".encode())
    elif value is None:
        h.update(b"None")
    elif isinstance(value, list | tuple):
        h.update(f"seq{len(value)}".encode())
        for item in value:
            _feed(h, item)
    else:  # pragma: no cover - a new info type must be hashed on purpose
        raise TypeError(f"cannot hash {type(value).__name__}: {value!r}")


def _actions(seed: int, shape: tuple[int, ...], n: int) -> np.ndarray:
    """A seeded policy: uniform in [-1.3, 1.3] (so some actions clip), one NaN action."""
    rng = np.random.default_rng(seed)
    actions = rng.uniform(-1.3, 1.3, (n, *shape))
    actions[n // 3] = np.nan  # held command, invalid_action, cost 1
    return actions


def single_hash(servo: str, space: str, preset: str) -> str:
    """The hash of one seeded episode of the single env (``gym.make``, time limit included)."""
    env = gym.make("VBPSMCArm-v0", servo=servo, space=space, record_substeps=True)
    if preset != "none":
        env = apply_faults(env, preset)
    h = hashlib.sha256()
    obs, info = env.reset(seed=7)
    _feed(h, obs)
    _feed(h, info)
    for action in _actions(11, (2,), STEPS):
        obs, reward, terminated, truncated, info = env.step(action)
        for value in (obs, reward, terminated, truncated, _as_recorded(info)):
            _feed(h, value)
        if terminated or truncated:
            break
    env.close()
    return h.hexdigest()


def vector_hash(servo: str, space: str) -> str:
    """The hash of the native vector env with the ``hard`` preset across an autoreset."""
    envs = gym.make_vec(
        "VBPSMCArm-v0",
        num_envs=VECTOR_ARMS,
        vectorization_mode="vector_entry_point",
        servo=servo,
        space=space,
        faults="hard",
        record_substeps=True,
    )
    h = hashlib.sha256()
    obs, info = envs.reset(seed=3)
    _feed(h, obs)
    _feed(h, info)
    for actions in _actions(5, (VECTOR_ARMS, 2), VECTOR_STEPS):
        *out, info = envs.step(actions)
        for value in (*out, _as_recorded(info)):
            _feed(h, value)
    envs.close()
    return h.hexdigest()


CASES = [f"{s}-{sp}-{p}" for s in SERVOS for sp in SPACES for p in PRESETS]
VECTOR_CASES = [f"vector-{s}-{sp}-hard" for s in SERVOS for sp in SPACES]


def _compute(case: str) -> str:
    kind, *rest = case.split("-")
    if kind == "vector":
        return vector_hash(rest[0], rest[1])
    return single_hash(kind, *rest)


def _recorded() -> dict[str, str]:
    return json.loads(HASHES.read_text()) if HASHES.exists() else {}


@pytest.mark.parametrize("case", CASES + VECTOR_CASES)
def test_trajectory_hash(case: str) -> None:
    digest = _compute(case)
    if os.environ.get("VBPSMC_WRITE_HASHES") == "1":
        table = _recorded()
        table[case] = digest
        HASHES.write_text(json.dumps(dict(sorted(table.items())), indent=1) + "\n")
        pytest.skip("hash recorded")
    recorded = _recorded()
    assert case in recorded, f"no recorded hash for {case}; see this module's docstring"
    assert digest == recorded[case], f"{case}: the trajectory changed"


def test_every_case_is_recorded_and_none_is_stale() -> None:
    assert set(_recorded()) == set(CASES + VECTOR_CASES)


def test_the_hash_sees_one_bit() -> None:
    # One ulp in one number of one info changes the digest (the hash is exact, not rounded).
    a, b = hashlib.sha256(), hashlib.sha256()
    info = {"x": np.array([0.1, 0.2]), "y": 0.3, "z": {"k": 1}}
    _feed(a, info)
    _feed(b, {**info, "y": np.nextafter(0.3, 1.0)})
    assert a.hexdigest() != b.hexdigest()
