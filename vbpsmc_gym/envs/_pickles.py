"""Pickles of ``VBPSMCArmEnv`` from before today's layouts, read into today's.

An env pickled (or deep-copied) before the layouts had names kept its float configuration and
indices as flat arrays; one pickled before it stood on a :class:`~vbpsmc_gym.shield.Shield`
kept the loop's arrays, servo, model and data itself. :func:`on_a_shield` turns either into
today's state, which the env's ``__setstate__`` then restores.
"""

from __future__ import annotations

from typing import Any

import mujoco
import numpy as np

from vbpsmc_gym.layouts import CFG, INDEX, STATS, record_offsets
from vbpsmc_gym.shield import Shield

#: The arm's joints (the only layout the env ever pickled).
N_JOINTS = 2


def named_layouts(state: dict[str, Any]) -> dict[str, Any]:
    """An env's pickled state in today's layouts, from one pickled before they had names.

    Then the float configuration was one flat array (``_fcfg``), the MuJoCo indices another
    (``_idx``), the substep record's columns implicit, and the reach task's weights plain
    attributes; the statistics had no reward terms.
    """
    if "_fcfg" not in state:
        return state
    state = dict(state)
    flat, nj = state.pop("_fcfg"), N_JOINTS
    cfg = np.zeros((len(CFG), 2))
    cfg[CFG.speed_thr, 0], cfg[CFG.power, 0] = flat[0], flat[1]
    rows = (CFG.force_bound, CFG.joint_low, CFG.joint_high, CFG.ctrl_low, CFG.ctrl_high,
            CFG.cmd_low, CFG.cmd_half)  # fmt: skip
    for k, row in enumerate(rows):
        cfg[row] = flat[2 + 2 * k : 4 + 2 * k]
    cfg[CFG.gear] = 1.0  # the env ignored the gear then: control = torque
    cfg[CFG.dist_weight, 0] = state.pop("dist_weight")
    cfg[CFG.rate_weight, 0] = state.pop("action_rate_weight")
    cfg[CFG.goal_tol, 0] = state.pop("goal_tolerance")
    state["_cfg"] = cfg
    idx = state.pop("_idx")
    index = np.zeros((len(INDEX), nj), dtype=np.int64)
    for k, row in enumerate((INDEX.dof, INDEX.qpos, INDEX.actuator, INDEX.joint)):
        index[row] = idx[1 + k * nj : 1 + (k + 1) * nj]
    index[INDEX.type] = int(mujoco.mjtJoint.mjJNT_HINGE)  # the only kind the env took then
    state["_index"] = index
    state["_gear"] = np.ones(nj)  # as then, whatever the model's gear
    state["_rec_cols"] = np.array(record_offsets(2, nj), dtype=np.int64)
    stats = np.zeros(len(STATS))
    stats[: len(state["_stats"])] = state["_stats"]
    state["_stats"] = stats
    return state


# The shield's attributes, from the names the env kept them under before it stood on a Shield.
SHIELD_FROM_ENV = {
    "_model": "model", "_data": "data", "_n_substeps": "n_substeps", "_tick": "_tick",
    "site_id": "_site_id", "index": "_index", "limits": "_limits", "cfg": "_cfg",
    "sensor_adr": "_sensor_adr", "_command": "_command", "proxy": "_proxy", "stats": "_stats",
    "counts": "_counts", "noise": "_noise", "_p": "_p", "_jac": "_jacp", "_rec_cols": "_rec_cols",
    "_rec": "_rec", "_no_rec": "_no_rec", "_warn_ids": "_warning_ids",
    "record_substeps": "record_substeps", "_needs_reset": "_needs_reset",
    "_sensor_noise": "_sensor_noise", "_warnings0": "_warnings0",
    "_force_bound_arg": "_force_bound_arg", "arena_floor": "_arena_min",
    "python_loop_reason": "python_loop_reason", "servo": "_servo", "force_bound": "force_bound",
}  # fmt: skip
# What the env held then and has no more (the shield derives it), and what both hold.
PRE_SHIELD_ONLY = ("_dofs", "_ctrl_range", "_gear", "_model_file", "_fused", "_in_vector",
                    "_cmd_low", "_cmd_half", "_flags0")  # fmt: skip
ENV_AND_SHIELD = ("_site_id", "_force_bound_arg")


def on_a_shield(state: dict[str, Any], vector_only: str) -> dict[str, Any]:
    """An env's pickled state on a :class:`~vbpsmc_gym.shield.Shield`, from one before it.

    Then the env kept the loop's arrays, its servo and its model and data itself.
    ``vector_only``: what a vector env's arm refuses the Python loop with
    (:meth:`Shield.require_compiled <vbpsmc_gym.shield.Shield.require_compiled>`).
    """
    state = dict(named_layouts(state))
    own = {key: state[old] for key, old in SHIELD_FROM_ENV.items()}
    own.update(space=state["space"], joint_space=state["joint_space"], dims=2, n=N_JOINTS,
               rng=np.random.default_rng(), _python_asked=False, python_loop=not state["_fused"],
               compiled_only=vector_only if state["_in_vector"] else None)  # fmt: skip
    for key in (*SHIELD_FROM_ENV.values(), *PRE_SHIELD_ONLY):
        if key not in ENV_AND_SHIELD:
            state.pop(key, None)
    shield = Shield.__new__(Shield)
    shield.__setstate__(own)
    state["shield"] = shield
    return state
