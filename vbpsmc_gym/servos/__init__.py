"""The servo laws of Kikuuwe, "Velocity-Bounding Stiff Position Controller".

* :class:`PID`, eq. (34);
* :class:`PSMC`, eq. (29);
* :class:`VBPSMC`, eq. (28);

and the baselines practitioners use, not from the paper: :class:`PIDSat` (PID with a
saturated force and conditional integration), :class:`SlewPID` (a slew-limited command
tracked by it), :class:`Cascade` (a position loop over a velocity PI loop) and
:class:`OTGPID` (a jerk-limited reference from Ruckig, tracked by the saturated PID);

sharing :func:`sat` (eq. 3). :func:`make_servo` builds one by name. A law of one's own
(a ``Servo`` subclass whose ``kernel`` is made by :func:`compiled_law`) joins them with
:func:`register_servo` and then runs wherever they do, compiled (``docs/extending.md``).
"""

from __future__ import annotations

from typing import Any

from vbpsmc_gym.layouts import EXTERNAL_LAW, LAW
from vbpsmc_gym.servos.base import (
    PAPER_GAINS,
    OTGPIDConfig,
    PIDConfig,
    PIDSatConfig,
    PSMCConfig,
    Servo,
    SlewPIDConfig,
    VBPSMCConfig,
    VBPSMCStrictConfig,
    otg_limits,
)
from vbpsmc_gym.servos.cascade import Cascade
from vbpsmc_gym.servos.kernels import compiled_law, is_law_kernel
from vbpsmc_gym.servos.otg_pid import OTGPID
from vbpsmc_gym.servos.pid import PID
from vbpsmc_gym.servos.pid_sat import PIDSat, SlewPID
from vbpsmc_gym.servos.psmc import PSMC
from vbpsmc_gym.servos.sat import sat
from vbpsmc_gym.servos.vbpsmc import VBPSMC
from vbpsmc_gym.servos.vbpsmc_strict import VBPSMCStrict

#: The servo laws by name; each built-in one's compiled law id is its name's in :data:`LAW`
#: (:func:`register_servo` adds others).
SERVOS: dict[str, type[Servo]] = {
    cls.name: cls for cls in (PID, PSMC, VBPSMC, PIDSat, SlewPID, Cascade, OTGPID, VBPSMCStrict)
}
if any(getattr(LAW, name, None) != cls.law for name, cls in SERVOS.items()):  # pragma: no cover
    raise ImportError("vbpsmc_gym.servos.SERVOS and vbpsmc_gym.layouts.LAW disagree")


def check_law(servo: Servo) -> None:
    """Raise ``ValueError`` unless ``servo``'s law has a compiled kernel.

    A built-in law (:data:`LAW`), or a law of one's own with its ``kernel``
    (:func:`compiled_law`); the envs' compiled loops can run no other.
    """
    external = servo.law == EXTERNAL_LAW and is_law_kernel(servo.kernel)
    if servo.law not in range(len(LAW)) and not external:
        raise ValueError(
            f"{type(servo).__name__} has law id {servo.law}, which no compiled kernel runs; "
            f"the built-in laws: {dict(LAW._asdict())}, or a kernel of its own "
            "(vbpsmc_gym.servos.compiled_law)"
        )


def register_servo(name: str, cls: type[Servo]) -> None:
    """Add the servo law ``cls`` to :data:`SERVOS` as ``name`` (``servo=name`` in the envs).

    Its ``name`` becomes ``name``. The envs' default gains for it are their defaults for the
    built-in laws, those of its ``Config``'s parameters.

    Raises:
        ValueError: For a name that is taken or not an identifier, a class registered already.
        TypeError: Unless ``cls`` is a ``Servo`` subclass whose law has a compiled kernel (a
            built-in law's, or its own ``kernel``).
    """
    if not isinstance(name, str) or not name.isidentifier():
        raise ValueError(f"a servo's name must be an identifier, got {name!r}")
    if name in SERVOS:
        raise ValueError(f"servo name {name!r} is taken (by {SERVOS[name].__name__})")
    if not (isinstance(cls, type) and issubclass(cls, Servo)):
        raise TypeError(f"a servo law must be a Servo subclass, got {cls!r}")
    if cls in SERVOS.values():
        raise ValueError(f"{cls.__name__} is registered already, as {cls.name!r}")
    external = cls.law == EXTERNAL_LAW and is_law_kernel(cls.kernel)
    if cls.law not in range(len(LAW)) and not external:
        raise TypeError(
            f"{cls.__name__} has no compiled kernel: subclass a built-in law, or give it a "
            "kernel = compiled_law(tick)"
        )
    cls.name = name
    SERVOS[name] = cls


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
    "OTGPID",
    "PAPER_GAINS",
    "PID",
    "PSMC",
    "SERVOS",
    "VBPSMC",
    "Cascade",
    "OTGPIDConfig",
    "PIDConfig",
    "PIDSat",
    "PIDSatConfig",
    "PSMCConfig",
    "Servo",
    "SlewPID",
    "SlewPIDConfig",
    "VBPSMCConfig",
    "VBPSMCStrict",
    "VBPSMCStrictConfig",
    "check_law",
    "compiled_law",
    "make_servo",
    "otg_limits",
    "register_servo",
    "sat",
]
