"""Gymnasium's own MuJoCo test utilities (``gymnasium.envs.mujoco.utils``) on our envs.

(Its ``set_state`` passes ``spec=`` to ``mujoco.mj_setState``, which MuJoCo 4 calls ``sig``:
Gymnasium 1.4's helper fails on MuJoCo 4 for any env, so only its reset check is used.)
"""

from __future__ import annotations

import gymnasium as gym
import mujoco
import pytest
from gymnasium.envs.mujoco.utils import check_mujoco_reset_state

import vbpsmc_gym  # noqa: F401 - registers the envs

ENVS = [
    ("VBPSMCArm-v0", {"servo": "vbpsmc"}),
    ("VBPSMCArm-v0", {"servo": "pid", "space": "joint"}),
    ("VBPSMCReacher-v0", {"servo": "vbpsmc"}),
    ("VBPSMCPusher-v0", {"servo": "psmc"}),
]
STATES = (mujoco.mjtState.mjSTATE_INTEGRATION, mujoco.mjtState.mjSTATE_FULLPHYSICS)


@pytest.mark.parametrize("state_type", STATES)
@pytest.mark.parametrize(("env_id", "kwargs"), ENVS)
def test_a_reset_is_not_affected_by_the_steps_before_it(env_id, kwargs, state_type) -> None:
    env = gym.make(env_id, **kwargs)
    check_mujoco_reset_state(env, seed=7, state_type=state_type)
    env.close()
