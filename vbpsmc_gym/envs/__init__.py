"""Gymnasium environments of vbpsmc-gym."""

from typing import Any

__all__ = ["VBPSMCArmEnv"]


def __getattr__(name: str) -> Any:
    # Imported on first use: the arm stands on vbpsmc_gym.shield, which needs this package's
    # kernels first (an eager import here would go round in a circle).
    if name == "VBPSMCArmEnv":
        from vbpsmc_gym.envs.arm import VBPSMCArmEnv

        return VBPSMCArmEnv
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
