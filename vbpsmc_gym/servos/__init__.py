"""The servo laws of Kikuuwe, "Velocity-Bounding Stiff Position Controller".

* :class:`PID`, eq. (34);
* :class:`PSMC`, eq. (29);
* :class:`VBPSMC`, eq. (28);

sharing :func:`sat` (eq. 3). :func:`make_servo` builds one by name.
"""

from __future__ import annotations

from typing import Any

from vbpsmc_gym.layouts import LAW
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

#: The servo laws by name; each one's compiled law id is its name's in :data:`LAW`.
SERVOS: dict[str, type[Servo]] = {cls.name: cls for cls in (PID, PSMC, VBPSMC)}
if any(getattr(LAW, name, None) != cls.law for name, cls in SERVOS.items()):  # pragma: no cover
    raise ImportError("vbpsmc_gym.servos.SERVOS and vbpsmc_gym.layouts.LAW disagree")


def check_law(servo: Servo) -> None:
    """Raise ``ValueError`` unless ``servo``'s law has a compiled kernel (:data:`LAW`).

    The envs' compiled loops can run no other law; a ``Servo`` subclass of one's own must be
    added as a built-in (``docs/extending.md``).
    """
    if servo.law not in range(len(LAW)):
        raise ValueError(
            f"{type(servo).__name__} has law id {servo.law}, which no compiled kernel runs; "
            f"the compiled laws: {dict(LAW._asdict())}"
        )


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
    "check_law",
    "make_servo",
    "sat",
]
