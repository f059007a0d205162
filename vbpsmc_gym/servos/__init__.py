"""The servo laws of Kikuuwe, "Velocity-Bounding Stiff Position Controller".

* :class:`PID`, eq. (34);
* :class:`PSMC`, eq. (29);
* :class:`VBPSMC`, eq. (28);

sharing :func:`sat` (eq. 3). :func:`make_servo` builds one by name.
"""

from __future__ import annotations

from typing import Any

from vbpsmc_gym.servos.base import (
    PAPER_GAINS,
    PIDConfig,
    PSMCConfig,
    Servo,
    VBPSMCConfig,
)
from vbpsmc_gym.servos.pid import PID
from vbpsmc_gym.servos.psmc import PSMC
from vbpsmc_gym.servos.sat import sat
from vbpsmc_gym.servos.vbpsmc import VBPSMC

SERVOS: dict[str, type[Servo]] = {"pid": PID, "psmc": PSMC, "vbpsmc": VBPSMC}


def make_servo(name: str, **params: Any) -> Servo:
    """Build a servo by name (``"pid"``, ``"psmc"``, ``"vbpsmc"``) with keyword gains.

    Raises:
        ValueError: For an unknown name (listing the valid ones) or invalid gains.
    """
    try:
        cls = SERVOS[name]
    except (KeyError, TypeError):
        raise ValueError(f"unknown servo {name!r}; valid: {list(SERVOS)}") from None
    return cls(**params)


__all__ = [
    "PAPER_GAINS",
    "PID",
    "PSMC",
    "SERVOS",
    "VBPSMC",
    "PIDConfig",
    "PSMCConfig",
    "Servo",
    "VBPSMCConfig",
    "make_servo",
    "sat",
]
