"""Gymnasium environments of vbpsmc-gym."""

from vbpsmc_gym.envs.arm import VBPSMCArmEnv

__all__ = ["VBPSMCArmEnv"]
