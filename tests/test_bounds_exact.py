"""The force bound holds in floating point, not only up to rounding."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import vbpsmc_gym  # noqa: F401
from vbpsmc_gym.servos import sat

finite = st.floats(-1e9, 1e9, allow_nan=False, allow_infinity=False)


@settings(max_examples=300, deadline=None)
@given(st.lists(finite, min_size=1, max_size=4), st.floats(1e-6, 1e6))
def test_saturated_norm_never_exceeds_the_bound(x: list[float], bound: float) -> None:
    y = sat(np.array(x), bound)
    assert np.linalg.norm(y) <= bound
    assert np.sqrt(np.sum(y * y)) <= bound


@pytest.mark.parametrize("servo", ["psmc", "vbpsmc"])
def test_env_force_max_never_exceeds_F(servo: str) -> None:
    env = gym.make("VBPSMCArm-v0", servo=servo, record_substeps=True)
    env.reset(seed=0)
    base = env.unwrapped
    for t in range(100):
        target = (-0.25, 0.25) if (t // 25) % 2 else (0.25, 0.5)  # far commands back and forth
        _, _, _, _, info = env.step(np.clip(base.action_for(target), -1, 1))
        assert info["force_max"] <= 80.0
        assert np.linalg.norm(info["substeps"]["force"], axis=1).max() <= 80.0
        assert info["violations"]["force"] == 0
