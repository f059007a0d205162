"""Safety-Gymnasium conversion wrappers."""

from __future__ import annotations

import gymnasium as gym
import numpy as np

import vbpsmc_gym  # noqa: F401
from vbpsmc_gym.wrappers import Gymnasium2SafetyGymnasium, SafetyGymnasium2Gymnasium


def test_six_tuple_carries_the_cost_and_round_trips() -> None:
    plain = gym.make("VBPSMCArm-v0", servo="pid")
    safe = Gymnasium2SafetyGymnasium(gym.make("VBPSMCArm-v0", servo="pid"))
    back = SafetyGymnasium2Gymnasium(
        Gymnasium2SafetyGymnasium(gym.make("VBPSMCArm-v0", servo="pid"))
    )
    for env in (plain, safe, back):
        env.reset(seed=3)
    action = np.array([1.0, 1.0], np.float32)  # PID at a far command violates the speed limit
    costs = []
    for _ in range(5):
        o1, r1, t1, tr1, i1 = plain.step(action)
        o2, r2, c2, t2, tr2, _ = safe.step(action)
        o3, r3, t3, tr3, i3 = back.step(action)
        assert np.array_equal(o1, o2) and np.array_equal(o1, o3)
        assert r1 == r2 == r3 and t1 == t2 == t3 and tr1 == tr2 == tr3
        assert c2 == i1["cost"] == i3["cost"]
        costs.append(c2)
    assert max(costs) == 1.0
