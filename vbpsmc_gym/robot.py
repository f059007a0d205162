"""The servoed joints of a MuJoCo robot, looked up and checked once for the 1 kHz loop.

:func:`servoed_joints` turns joint, motor and site names into the tables the compiled loop
reads (:data:`~vbpsmc_gym.layouts.INDEX`, :data:`~vbpsmc_gym.layouts.LIMIT`, the control
ranges and gears), refusing what the loop cannot servo. :class:`~vbpsmc_gym.shield.Shield`
and :class:`~vbpsmc_gym.envs.arm.VBPSMCArmEnv` both take their joints from here.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from typing import Any, NamedTuple

import mujoco
import numpy as np

from vbpsmc_gym.layouts import INDEX, LIMIT

HINGE, SLIDE = int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE)
#: MuJoCo's warnings for a diverged simulation (it then resets mjData silently).
DIVERGENCE_WARNINGS = (
    int(mujoco.mjtWarning.mjWARN_BADQPOS),
    int(mujoco.mjtWarning.mjWARN_BADQVEL),
    int(mujoco.mjtWarning.mjWARN_BADQACC),
    int(mujoco.mjtWarning.mjWARN_BADCTRL),
)


class ServoedJoints(NamedTuple):
    """The loop's view of the servoed joints (one column per joint)."""

    site: int  #: the point's id: a site's, or a body's where ``body_point``
    index: np.ndarray  #: (len(INDEX), nj) int64: dof, qpos address, actuator, joint, type
    limits: np.ndarray  #: (len(LIMIT), nj): MuJoCo's limit test (±inf: not limited)
    ctrl_low: np.ndarray  #: the motors' control ranges (±inf: not limited)
    ctrl_high: np.ndarray
    gear: np.ndarray  #: torque = gear · control
    body_point: bool = False  #: the point is a body's origin (``data.xpos``), not a site


def _ids(model: mujoco.MjModel, kind: mujoco.mjtObj, names: Sequence[str], what: str) -> list:
    if isinstance(names, str) or not names or not all(isinstance(n, str) for n in names):
        raise ValueError(f"{what} must be a non-empty sequence of names (str), got {names!r}")
    if len(set(names)) != len(names):
        raise ValueError(f"{what} must be distinct, got {names!r}")
    ids = [mujoco.mj_name2id(model, kind, name) for name in names]
    missing = [name for name, i in zip(names, ids, strict=True) if i < 0]
    if missing:
        raise ValueError(f"the model has no {what} {missing}")
    return ids


def _own_actuator(model: mujoco.MjModel, joint: str, j: int) -> int:
    """The one actuator driving joint ``j`` (named ``joint``), or ``ValueError``."""
    trn, target = model.actuator_trntype, model.actuator_trnid[:, 0]
    driving = [a for a in range(model.nu) if trn[a] == mujoco.mjtTrn.mjTRN_JOINT and target[a] == j]
    if len(driving) != 1:
        raise ValueError(
            f"joint {joint!r} is driven by {len(driving)} actuators; name its motor (actuators=)"
        )
    return driving[0]


def servoed_joints(
    model: mujoco.MjModel,
    joints: Sequence[str],
    actuators: Sequence[str] | None,
    site: str | None,
    types: Sequence[int] = (HINGE, SLIDE),
    body: str | None = None,
) -> ServoedJoints:
    """Look up and check the joints the loop servos, their motors and the site.

    Args:
        model: The robot's model.
        joints: The joints' names; each of one of ``types`` (MuJoCo's ``mjtJoint``).
        actuators: The names of the ``<motor>`` actuators driving them, one per joint, or
            ``None``: each joint's one actuator (for models whose motors have no names).
        site: The site whose position is servoed in task space; every joint must move it.
        body: Instead of a site, the body whose origin is that point (``data.xpos``).
        types: The joint types allowed (default: hinges and slides).

    Raises:
        ValueError: Naming what does not fit: an unknown or repeated name, a joint of another
            type, an actuator that is not a plain motor of its joint (``force = gear · ctrl``,
            gear not 0), or a joint that does not move the site.
    """
    jnt = _ids(model, mujoco.mjtObj.mjOBJ_JOINT, joints, "joints")
    if actuators is None:
        act = [_own_actuator(model, joint, j) for joint, j in zip(joints, jnt, strict=True)]
        actuators = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_ACTUATOR, a) or f"actuator {a}"
                     for a in act]  # fmt: skip
    else:
        act = _ids(model, mujoco.mjtObj.mjOBJ_ACTUATOR, actuators, "actuators")
    if len(act) != len(jnt):
        raise ValueError(f"one actuator per joint: {len(jnt)} joints, {len(act)} actuators")
    kinds = {HINGE: "a hinge", SLIDE: "a slide"}
    for name, joint, j, a in zip(actuators, joints, jnt, act, strict=True):
        if int(model.jnt_type[j]) not in types:
            raise ValueError(f"joint {joint!r} must be {' or '.join(kinds[t] for t in types)}")
        motor = (
            model.actuator_dyntype[a] == mujoco.mjtDyn.mjDYN_NONE
            and model.actuator_gaintype[a] == mujoco.mjtGain.mjGAIN_FIXED
            and model.actuator_biastype[a] == mujoco.mjtBias.mjBIAS_NONE
            and model.actuator_gainprm[a, 0] == 1.0
            and model.actuator_gear[a, 0] != 0.0
        )
        if not motor:  # the loop writes ctrl = τ / gear, the control of a plain motor
            raise ValueError(f"actuator {name!r} must be a <motor> (force = gear · ctrl)")
        drives = model.actuator_trntype[a] == mujoco.mjtTrn.mjTRN_JOINT
        if not (drives and model.actuator_trnid[a, 0] == j):
            raise ValueError(f"actuator {name!r} must drive joint {joint!r}")
    if (site is None) == (body is None):
        raise ValueError(
            f"give a site= or a body= (the point the servo moves in task space), got site="
            f"{site!r}, body={body!r}"
        )
    kind, point = ("site", site) if body is None else ("body", body)
    if not isinstance(point, str):
        raise ValueError(f"{kind} must be a {kind}'s name (str), got {point!r}")
    obj = mujoco.mjtObj.mjOBJ_SITE if body is None else mujoco.mjtObj.mjOBJ_BODY
    site_id = mujoco.mj_name2id(model, obj, point)
    if site_id < 0:
        raise ValueError(f"the model has no {kind} {point!r}")
    ancestors = set()
    parent = int(model.site_bodyid[site_id]) if body is None else site_id
    while parent > 0:
        ancestors.add(parent)
        parent = int(model.body_parentid[parent])
    for joint, j in zip(joints, jnt, strict=True):
        if int(model.jnt_bodyid[j]) not in ancestors:  # its Jacobian column would be wrong
            raise ValueError(f"joint {joint!r} does not move {kind} {point!r}")
    index = np.zeros((len(INDEX), len(jnt)), dtype=np.int64)
    index[INDEX.dof], index[INDEX.qpos] = model.jnt_dofadr[jnt], model.jnt_qposadr[jnt]
    index[INDEX.actuator], index[INDEX.joint] = act, jnt
    index[INDEX.type] = model.jnt_type[jnt]
    limited = model.jnt_limited[jnt].astype(bool)
    limits = np.zeros((len(LIMIT), len(jnt)))
    limits[LIMIT.low] = np.where(limited, model.jnt_range[jnt, 0], -np.inf)
    limits[LIMIT.high] = np.where(limited, model.jnt_range[jnt, 1], np.inf)
    limits[LIMIT.margin] = model.jnt_margin[jnt]
    ctrl_limited = model.actuator_ctrllimited[act].astype(bool)
    ctrl = model.actuator_ctrlrange[act]
    return ServoedJoints(
        site=site_id,
        index=index,
        limits=limits,
        ctrl_low=np.where(ctrl_limited, ctrl[:, 0], -np.inf),
        ctrl_high=np.where(ctrl_limited, ctrl[:, 1], np.inf),
        gear=model.actuator_gear[act, 0].copy(),
        body_point=body is not None,
    )


def contact_sensor_address(model: mujoco.MjModel, name: str) -> int:
    """Where the contact sensor ``name`` writes ``found`` and the net force in ``sensordata``.

    Raises:
        ValueError: Unless the model has a contact sensor of that name with those 4 numbers
            (``data="found force"``), which the loop reads.
    """
    sid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SENSOR, name)
    if (
        sid < 0
        or model.sensor_type[sid] != mujoco.mjtSensor.mjSENS_CONTACT
        or (model.sensor_dim[sid] < 4)
    ):
        raise ValueError(
            f"the model has no contact sensor {name!r} reporting found and the net force "
            "(data='found force', 4 numbers)"
        )
    return int(model.sensor_adr[sid])


def check_servo_period(servo: Any, timestep: float) -> None:
    """Raise ``ValueError`` unless the servo's sampling period ``T`` is the model's timestep."""
    if not math.isclose(servo.config.T, timestep, rel_tol=1e-12):
        raise ValueError(f"servo T={servo.config.T} must equal the model timestep {timestep}")


def checked_power(value: float) -> float:
    """The fault hook ``power`` (the fraction of the torque the motors deliver), checked.

    Raises:
        ValueError: Unless it lies in [0, 1].
    """
    value = float(value)
    if not 0.0 <= value <= 1.0:
        raise ValueError(f"power must be in [0, 1], got {value!r}")
    return value


def checked_sensor_noise(value: float) -> float:
    """The fault hook ``sensor_noise`` (the encoders' noise, a standard deviation), checked.

    Raises:
        ValueError: Unless it is finite and ``>= 0``.
    """
    value = float(value)
    if not (value >= 0.0 and math.isfinite(value)):
        raise ValueError(f"sensor_noise must be >= 0 and finite, got {value!r}")
    return value


def only_joint_limits(model: mujoco.MjModel, joints: Sequence[int]) -> bool:
    """Whether the model's constraints are contacts and the limits of ``joints`` only.

    MuJoCo's other kinds (``mj_makeConstraint``): equality constraints, friction loss of dofs
    and tendons, limits of other joints and of tendons, and flexes. Where it holds, a tick at
    which no contact is possible and no joint is at its limit makes no constraint at all.
    """
    m = model
    others = [j for j in range(m.njnt) if m.jnt_limited[j] and j not in set(joints)]
    return (
        m.neq == 0
        and not np.any(m.dof_frictionloss > 0)
        and not (np.any(m.tendon_limited) or np.any(m.tendon_frictionloss > 0))
        and not others
        and m.nflex == 0
    )


def collisions_without(model: mujoco.MjModel, geom: int) -> list[tuple[str, str]]:
    """The pairs of geoms other than ``geom`` that MuJoCo's filters let collide, by name.

    Conservative: MuJoCo also filters geoms of one body and of a parent and its child; these
    count here. Explicit ``<pair>`` contacts count unless they involve ``geom``.
    """
    m = model
    ids = [g for g in range(m.ngeom) if g != geom]
    found = [
        (i, j)
        for i, j in itertools.combinations(ids, 2)
        if (m.geom_contype[i] & m.geom_conaffinity[j])
        or (m.geom_contype[j] & m.geom_conaffinity[i])
    ]
    found += [
        (int(g1), int(g2))
        for g1, g2 in zip(m.pair_geom1, m.pair_geom2, strict=True)
        if geom not in (g1, g2)
    ]

    def name(g: int) -> str:
        return mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g) or f"geom {g}"

    return [(name(i), name(j)) for i, j in found]
