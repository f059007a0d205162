"""The compiled 1 kHz loop of :class:`~vbpsmc_gym.envs.arm.VBPSMCArmEnv`.

Every kernel works on one :data:`~vbpsmc_gym.layouts.Loop`: the arrays, scalars and switches
of one env's step, by name. :func:`run_row` builds it from an env's context row (the addresses
of its arrays, :data:`~vbpsmc_gym.layouts.CTX`), the one argument the env passes, and runs a
whole env step in one compiled call: :func:`begin` (the action becomes the held command), then
at every tick :func:`tick` (measure ``p(k)``, the servo law, the actuator controls and the
step's safety statistics), MuJoCo's ``mj_step2``, :func:`after_step2`, ``mj_step1`` (called
through their C addresses) and :func:`ticked`, and finally :func:`end` (the proxy, the
observation, the distance, the counts). The Python loop of the env runs the same kernels on
the same row (:func:`begin_row` ...), with MuJoCo called through its bindings.

The law itself is :func:`vbpsmc_gym.servos.kernels.tick`, the same code that ``Servo.step``
runs. The per-tick helpers are inlined into the loop (``inline="always"``), and the loop and
the step are compiled without numba's reference counting (``_nrt=False``): they receive every
array and allocate none (``docs/speed.md`` has what both save). Every index is a name of
:mod:`vbpsmc_gym.layouts`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import mujoco
import numpy as np
from llvmlite import ir
from numba import carray, njit, types
from numba.extending import intrinsic

import vbpsmc_gym._numba_cache  # noqa: F401  (first: the kernels' cache stamps)
from vbpsmc_gym.envs import _mjcall
from vbpsmc_gym.envs._mjcall import call_model_data, call_solve_m
from vbpsmc_gym.layouts import (
    CFG,
    CTX,
    INDEX,
    LIMIT,
    OBS,
    OUT,
    PARAM,
    RECORD,
    RECORD_SCALARS,
    REF,
    STATE,
    STATS,
    VIOLATIONS,
    Loop,
    record_slices,
)
from vbpsmc_gym.robot import SLIDE  # MuJoCo's joint type (INDEX.type)
from vbpsmc_gym.servos.kernels import tick as servo_tick

# Sizes of the layouts, as ints (numba's len() of a named tuple is not a constant).
N_STATS, N_PARAM, N_STATE, N_OUT = len(STATS), len(PARAM), len(STATE), len(OUT)
N_INDEX, N_CFG, N_LIMIT, N_RECORD = len(INDEX), len(CFG), len(LIMIT), len(RECORD)
N_REF = len(REF)
VIOLATION_COLUMNS = tuple(VIOLATIONS.values())
N_COUNTS = len(VIOLATIONS)


def record_fields(n: int, nj: int = 2, dims: int = 2) -> dict[str, slice | int]:
    """Columns of the substep record by ``info["substeps"]`` key (see :func:`record_slices`).

    A slice per field, an int for the fields of one number (:data:`RECORD_SCALARS`).
    """
    return {
        name: cols.start if name in RECORD_SCALARS else cols
        for name, cols in record_slices(n, nj, dims)[0].items()
    }


@njit(cache=True, inline="always")
def ee_jacobian(lp):  # pragma: no cover - compiled
    """The site's translational Jacobian (x-y rows, or x-y-z) in the joints, into ``lp.jac``.

    Column ``i`` is MuJoCo's ``mj_jac`` for joint ``i``: ``axis_i × (p_site − anchor_i)`` for a
    hinge, ``axis_i`` for a slide (``INDEX.type``: MuJoCo's joint type); computed here because
    one compiled call is cheaper than ``mj_jacSite`` from Python.
    """
    xpos, xanchor, xaxis, jac, site = lp.xpos, lp.xanchor, lp.xaxis, lp.jac, lp.site
    rows = jac.shape[0]
    for i in range(lp.index.shape[1]):
        jnt = lp.index[INDEX.joint, i]
        ax, ay, az = xaxis[jnt, 0], xaxis[jnt, 1], xaxis[jnt, 2]
        if lp.index[INDEX.type, i] == SLIDE:
            jac[0, i], jac[1, i] = ax, ay
            if rows == 3:
                jac[2, i] = az
            continue
        rx = xpos[site, 0] - xanchor[jnt, 0]
        ry = xpos[site, 1] - xanchor[jnt, 1]
        rz = xpos[site, 2] - xanchor[jnt, 2]
        jac[0, i] = ay * rz - az * ry
        jac[1, i] = az * rx - ax * rz
        if rows == 3:
            jac[2, i] = ax * ry - ay * rx


@njit(cache=True, inline="always")
def inverse_inertia(lp):  # pragma: no cover - compiled
    """The task-space inverse inertia ``Λ⁻¹ = J M⁻¹ Jᵀ`` at the current state, into ``lp.minv``.

    ``J``: the site's Jacobian in the servoed joints (``lp.jac``, from :func:`ee_jacobian`),
    zero in the other dofs; ``M⁻¹ Jᵀ`` by MuJoCo's ``mj_solveM``, which uses the factorised
    mass matrix of ``mj_step1`` (or ``mj_forward``) at this state.
    """
    jac, solve, index, minv = lp.jac, lp.solve, lp.index, lp.minv
    dims, nv = jac.shape[0], solve.shape[1]
    for a in range(2 * dims):
        for c in range(nv):
            solve[a, c] = 0.0
    for a in range(dims):
        for k in range(index.shape[1]):
            solve[a, index[INDEX.dof, k]] = jac[a, k]
    base = solve.ctypes.data  # rows 0..dims-1: Jᵀ's columns; dims..: M⁻¹ Jᵀ's
    call_solve_m(lp.fn_solve, lp.model, lp.data, base + dims * nv * 8, base, dims)
    for a in range(dims):
        for b in range(dims):
            total = 0.0
            for k in range(index.shape[1]):
                total += jac[a, k] * solve[dims + b, index[INDEX.dof, k]]
            minv[a, b] = total


@njit(cache=True, inline="always")
def observe(lp):  # pragma: no cover - compiled
    """Fill ``lp.obs`` (:data:`~vbpsmc_gym.layouts.OBS`), clipped into its bounds."""
    obs, qvel, jac = lp.obs, lp.qvel, lp.jac
    ee_jacobian(lp)
    obs[OBS.ee_pos] = lp.xpos[lp.site, 0]
    obs[OBS.ee_pos + 1] = lp.xpos[lp.site, 1]
    obs[OBS.ee_vel] = 0.0
    obs[OBS.ee_vel + 1] = 0.0
    for i in range(lp.index.shape[1]):
        qd = qvel[lp.index[INDEX.dof, i]]
        obs[OBS.ee_vel] += jac[0, i] * qd
        obs[OBS.ee_vel + 1] += jac[1, i] * qd
        q = lp.qpos[lp.index[INDEX.qpos, i]]
        obs[OBS.cos_q + i] = np.cos(q)
        obs[OBS.sin_q + i] = np.sin(q)
        obs[OBS.qvel + i] = qd
    for j in range(2):
        obs[OBS.goal + j] = lp.goal[j]
        obs[OBS.command + j] = lp.action[j]
    low, high = lp.obs_low, lp.obs_high
    for k in range(obs.shape[0]):
        obs[k] = min(max(obs[k], low[k]), high[k])


@njit(cache=True, inline="always")
def apply_action(lp):  # pragma: no cover - compiled
    """Clip the policy's action ``lp.act_in`` into [-1, 1] and map it onto the command.

    ``cmd = low + (action + 1) · half`` (``CFG.cmd_low``, ``CFG.cmd_half``). A non-finite
    action is not applied: ``action`` and ``cmd`` keep the last valid values and
    ``stats.invalid = 1``. ``stats.rate`` receives the squared change of the applied action
    (0 if not applied).
    """
    a_in, action, cmd, cfg, stats = lp.act_in, lp.action, lp.cmd, lp.cfg, lp.stats
    n = cmd.shape[0]
    valid = True
    for j in range(n):
        valid = valid and np.isfinite(a_in[j])
    rate = 0.0
    if valid:
        for j in range(n):
            a = min(max(a_in[j], -1.0), 1.0)
            d = a - action[j]
            rate += d * d
            action[j] = a
            cmd[j] = cfg[CFG.cmd_low, j] + (a + 1.0) * cfg[CFG.cmd_half, j]
    stats[STATS.rate] = rate
    stats[STATS.invalid] = 0.0 if valid else 1.0


@njit(cache=True, inline="always")
def tick(lp, i):  # pragma: no cover - compiled
    """Tick ``i`` of the step: one servo tick at the current (forward-computed) state.

    Measures ``p(k)`` into ``lp.p`` (the joint positions, or the site's position in the
    Jacobian's 2 or 3 rows), plus the tick's encoder noise (``lp.noise[i]`` per joint where
    ``lp.noisy``; in task space through the Jacobian, to first order: p + J δq); runs the
    servo law; writes the motors' controls (``τ = f``, or ``τ = Jᵀ f`` in task space; the
    control ``τ / gear`` within the control range, times the power); updates the step's
    statistics and, where ``lp.record``, the record's row ``i``.
    """
    n = lp.cmd.shape[0]
    nj = lp.index.shape[1]
    xpos, qpos, qvel, index, cfg, stats, jacp = (
        lp.xpos, lp.qpos, lp.qvel, lp.index, lp.cfg, lp.stats, lp.jac
    )  # fmt: skip
    p, st, out, rec, rc = lp.p, lp.state, lp.out, lp.rec, lp.rec_cols
    site = lp.site
    row = i if lp.record else -1
    dims = jacp.shape[0]
    ee_jacobian(lp)
    # True site velocity J q̇ (not the servo's backward difference).
    vx = 0.0
    vy = 0.0
    vz = 0.0
    for k in range(nj):
        qd = qvel[index[INDEX.dof, k]]
        vx += jacp[0, k] * qd
        vy += jacp[1, k] * qd
        if dims == 3:
            vz += jacp[2, k] * qd
    if lp.joint_space:
        for j in range(n):
            p[j] = qpos[index[INDEX.qpos, j]]
    else:
        for j in range(n):
            p[j] = xpos[site, j]
    if lp.noisy:
        for k in range(nj):
            dq = lp.noise[i, k]
            if lp.joint_space:
                p[k] += dq
            else:
                for j in range(n):
                    p[j] += jacp[j, k] * dq
    if lp.inertia:
        inverse_inertia(lp)
    servo_tick(lp.law, lp.law_fn, lp.axis, lp.params, st, lp.cmd, p, out, lp.ref[i], lp.minv)
    power = cfg[CFG.power, 0]
    for k in range(nj):
        if lp.joint_space:
            tau = out[OUT.f, k]
        else:
            tau = jacp[0, k] * out[OUT.f, 0]  # τ = Jᵀ f (statically equivalent)
            for j in range(1, n):
                tau += jacp[j, k] * out[OUT.f, j]
        # What the motor delivers: its control range (MuJoCo would clamp ctrl the same way)
        # times its gear, times the power available.
        gear = cfg[CFG.gear, k]
        if gear != 1.0:  # most motors have gear 1: no division there (the same bits)
            tau /= gear
        u = power * min(max(tau, cfg[CFG.ctrl_low, k]), cfg[CFG.ctrl_high, k])
        lp.ctrl[index[INDEX.actuator, k]] = u
        lp.ctrl_sq[k] += u * u
        if row >= 0:
            rec[row, rc[RECORD.torque] + k] = u if gear == 1.0 else u * gear
            rec[row, rc[RECORD.qvel] + k] = qvel[index[INDEX.dof, k]]
    speed = np.sqrt(vx * vx + vy * vy) if dims == 2 else np.sqrt(vx * vx + vy * vy + vz * vz)
    if speed > stats[STATS.speed_max]:
        stats[STATS.speed_max] = speed
    if speed > cfg[CFG.speed_thr, 0]:
        stats[STATS.n_speed] += 1.0
    sq = 0.0
    ratio = 0.0
    for j in range(n):
        sq += out[OUT.f, j] * out[OUT.f, j]
        if lp.axis:
            ratio = max(ratio, abs(out[OUT.f, j]) / cfg[CFG.force_bound, j])
    fnorm = np.sqrt(sq)
    if not lp.axis:
        ratio = fnorm / cfg[CFG.force_bound, 0]
    if fnorm > stats[STATS.force_max]:
        stats[STATS.force_max] = fnorm
    if ratio > stats[STATS.force_ratio_max]:
        stats[STATS.force_ratio_max] = ratio
    if ratio > 1.0 + 1e-9:  # 1e-9: the saturation's own rounding is not a violation
        stats[STATS.n_force] += 1.0
    for k in range(nj):
        q = qpos[index[INDEX.qpos, k]]
        if q < cfg[CFG.joint_low, k] or q > cfg[CFG.joint_high, k]:
            stats[STATS.n_limit] += 1.0
            break
    if row >= 0:
        rec[row, rc[RECORD.ee_pos]] = xpos[site, 0]
        rec[row, rc[RECORD.ee_pos] + 1] = xpos[site, 1]
        rec[row, rc[RECORD.ee_vel]] = vx
        rec[row, rc[RECORD.ee_vel] + 1] = vy
        if dims == 3:
            rec[row, rc[RECORD.ee_pos] + 2] = xpos[site, 2]
            rec[row, rc[RECORD.ee_vel] + 2] = vz
        for j in range(n):
            rec[row, rc[RECORD.command] + j] = lp.cmd[j]
            # proxy, eq. (14e)
            rec[row, rc[RECORD.proxy] + j] = p[j] + st[STATE.da, j] / lp.params[PARAM.T, j]
            rec[row, rc[RECORD.force] + j] = out[OUT.f, j]


@njit(cache=True, inline="always")
def after_step2(lp, i):  # pragma: no cover - compiled
    """After ``mj_step2`` of tick ``i``: the contact it resolved, the constraint switch.

    Reads MuJoCo's contact sensor at ``lp.sensor_adr`` (``found``, then the net force in the
    world frame; -1: no sensor, no contact counted); with ``lp.cons``, switches the constraint
    stage for the ``mj_step1`` that follows (:func:`switch_constraints`).
    """
    sensordata, adr, stats = lp.sensor, lp.sensor_adr, lp.stats
    found = sensordata[adr] if adr >= 0 else 0.0
    force = 0.0
    if found > 0:
        fx, fy, fz = sensordata[adr + 1], sensordata[adr + 2], sensordata[adr + 3]
        force = np.sqrt(fx * fx + fy * fy + fz * fz)
        stats[STATS.n_contact] += 1.0
        if force > stats[STATS.contact_max]:
            stats[STATS.contact_max] = force
    if lp.record:
        lp.rec[i, lp.rec_cols[RECORD.contact_force]] = force
    if lp.cons:
        switch_constraints(lp)


@njit(cache=True, inline="always")
def switch_constraints(lp):  # pragma: no cover - compiled
    """The constraint stage off (``lp.constraint_bit`` in ``lp.flags[0]``) where none is made.

    Called before each ``mj_step1``, which makes the constraints of the tick (``mj_step2``
    solves them): with collision detection off (``lp.contact_bit``: the obstacle parked) and
    every joint inside its limits, by MuJoCo's own test (``mj_instantiateLimit``: a limit
    is active when ``q - low < margin`` or ``high - q < margin``), there is none, and
    ``mj_step2`` with no constraint takes the unconstrained acceleration either way. Only for
    models whose constraints are these joints' limits and contacts (the env checks). Else, and
    after the step's ticks, the bit is the model's own (``lp.constraint_own``).
    """
    flags, limits = lp.flags, lp.limits
    free = (flags[0] & lp.contact_bit) != 0
    for k in range(limits.shape[1]):
        q = lp.qpos[lp.index[INDEX.qpos, k]]
        if q - limits[LIMIT.low, k] < limits[LIMIT.margin, k] or (
            limits[LIMIT.high, k] - q < limits[LIMIT.margin, k]
        ):
            free = False
    set_flag(flags, lp.constraint_bit, lp.constraint_bit if free else lp.constraint_own)


@njit(cache=True, inline="always")
def ticked(lp, i):  # pragma: no cover - compiled
    """After ``mj_step1`` of tick ``i``: count it; True (``stats.unstable = 1``) if diverged.

    MuJoCo's divergence warnings rose above ``lp.warnings0`` (their count at reset): it then
    reset mjData.
    """
    lp.stats[STATS.n_done] = i + 1
    total = 0
    for w in lp.warn_ids:
        total += lp.warn[w]
    if total > lp.warnings0:
        lp.stats[STATS.unstable] = 1.0
        return True
    return False


@njit(cache=True, inline="always")
def begin(lp):  # pragma: no cover - compiled
    """Before the ticks: the collision switch (:func:`switch_collisions`), the action.

    Collision detection is switched from where the obstacle is where ``lp.flags`` holds the
    model's flags (empty: not switched); the statistics and the summed squared controls are
    zeroed and the policy's action becomes the held command (:func:`apply_action`).
    """
    if lp.flags.shape[0]:
        switch_collisions(lp.flags, lp.contact_bit, lp.contact_own, lp.mocap, lp.home)
    lp.stats[:] = 0.0
    lp.ctrl_sq[:] = 0.0
    if lp.has_task:
        apply_action(lp)


@njit(cache=True, inline="always")
def end(lp):  # pragma: no cover - compiled
    """After the ticks: the model's own flags, the proxy, the observation, distance, counts.

    With ``lp.cons`` the constraint bit is the model's own again (``mj_forward`` between steps
    sees every constraint). Writes ``p_s(k) = p(k) + ∇a(k)/T`` (eq. 14e) into ``lp.proxy``,
    the observation of the new state into ``lp.obs``, the end effector's offset from the goal
    into ``stats.dx``, ``stats.dy`` and its length (:func:`hypot`) into ``stats.dist``, the
    violation counts as integers into ``lp.counts`` (the env's ``info["violations"]``:
    Python's ``int()`` of five floats cost more than reading them), and the reach task's
    terms (:func:`reach_terms`).
    """
    if lp.cons:
        set_flag(lp.flags, lp.constraint_bit, lp.constraint_own)
    st, prm, stats, obs = lp.state, lp.params, lp.stats, lp.obs
    for j in range(lp.proxy.shape[0]):
        lp.proxy[j] = st[STATE.p_prev, j] + st[STATE.da, j] / prm[PARAM.T, j]
    if lp.has_task:
        observe(lp)
        stats[STATS.dx] = obs[OBS.ee_pos] - lp.goal[0]
        stats[STATS.dy] = obs[OBS.ee_pos + 1] - lp.goal[1]
        stats[STATS.dist] = hypot(stats[STATS.dx], stats[STATS.dy])
    violated = False
    for j, k in enumerate(VIOLATION_COLUMNS):
        lp.counts[j] = np.int64(stats[k])
        violated = violated or lp.counts[j] > 0
    if lp.has_task:
        reach_terms(lp.cfg, stats, violated)
    else:
        stats[STATS.cost] = 1.0 if violated else 0.0


@njit(cache=True, inline="always")
def reach_terms(cfg, stats, violated):  # pragma: no cover - compiled
    """The reach task's reward, cost and success of the step, into ``stats``.

    ``reward_dist = -dist_weight · dist``, ``reward_rate = -rate_weight · |Δa|²`` (0 for an
    invalid action), ``reward`` their sum; ``cost = 1`` if any violation was counted;
    ``success = 1`` if ``dist < goal_tol``. The one place these are computed: the single env,
    the vector env and the SB3 adapter read them.
    """
    stats[STATS.reward_dist] = -cfg[CFG.dist_weight, 0] * stats[STATS.dist]
    stats[STATS.reward_rate] = -cfg[CFG.rate_weight, 0] * stats[STATS.rate]
    stats[STATS.reward] = stats[STATS.reward_dist] + stats[STATS.reward_rate]
    stats[STATS.cost] = 1.0 if violated else 0.0
    stats[STATS.success] = 1.0 if stats[STATS.dist] < cfg[CFG.goal_tol, 0] else 0.0


@njit(cache=True, _nrt=False)
def run_substeps(lp):  # pragma: no cover - compiled
    """One env step: :func:`begin`, ``lp.n_sub`` ticks with MuJoCo in between, :func:`end`.

    Stops early, with ``stats.unstable = 1``, as soon as MuJoCo reports a diverged state;
    ``stats.n_done`` holds the number of ticks run. ``begin`` is left out where it has run
    already (``lp.begun``: before a reference generator planned the ticks).
    """
    if not lp.begun:
        begin(lp)
    for i in range(lp.n_sub):
        tick(lp, i)
        call_model_data(lp.fn_step2, lp.model, lp.data)
        after_step2(lp, i)
        call_model_data(lp.fn_step1, lp.model, lp.data)
        if ticked(lp, i):
            break
    end(lp)


def _pointer_cast(element: types.Type, ir_element: ir.Type):
    """An intrinsic turning an int64 address into a typed pointer (for ``numba.carray``)."""

    @intrinsic
    def cast(typingctx, addr):  # pragma: no cover - compiled
        sig = types.CPointer(element)(types.int64)

        def codegen(context, builder, signature, args):
            return builder.inttoptr(args[0], ir_element.as_pointer())

        return sig, codegen

    return cast


_f64_ptr = _pointer_cast(types.float64, ir.DoubleType())
_i64_ptr = _pointer_cast(types.int64, ir.IntType(64))
_i32_ptr = _pointer_cast(types.int32, ir.IntType(32))


@njit(cache=True, inline="always")
def loop_of(c):  # pragma: no cover - compiled
    """The :data:`~vbpsmc_gym.layouts.Loop` of the context row ``c``: its arrays by address."""
    n, nj = c[CTX.n], c[CTX.nj]
    n_flags = 1 if c[CTX.flags] else 0  # no switch: an empty array (at address 0)
    return Loop(
        fn_step1=c[CTX.fn_step1],
        fn_step2=c[CTX.fn_step2],
        model=c[CTX.model],
        data=c[CTX.data],
        n_sub=c[CTX.n_sub],
        law=c[CTX.law],
        law_fn=c[CTX.law_fn],
        axis=c[CTX.axis] != 0,
        joint_space=c[CTX.joint_space] != 0,
        record=c[CTX.record] != 0,
        noisy=c[CTX.noisy] != 0,
        has_task=c[CTX.has_task] != 0,
        site=c[CTX.site],
        sensor_adr=c[CTX.sensor_adr],
        warnings0=c[CTX.warnings0],
        params=carray(_f64_ptr(c[CTX.params]), (N_PARAM, n)),
        state=carray(_f64_ptr(c[CTX.state]), (N_STATE, n)),
        out=carray(_f64_ptr(c[CTX.out]), (N_OUT, n)),
        cmd=carray(_f64_ptr(c[CTX.cmd]), n),
        p=carray(_f64_ptr(c[CTX.p]), n),
        xpos=carray(_f64_ptr(c[CTX.xpos]), (c[CTX.n_site], 3)),
        xanchor=carray(_f64_ptr(c[CTX.xanchor]), (c[CTX.n_jnt], 3)),
        xaxis=carray(_f64_ptr(c[CTX.xaxis]), (c[CTX.n_jnt], 3)),
        qpos=carray(_f64_ptr(c[CTX.qpos]), c[CTX.n_q]),
        qvel=carray(_f64_ptr(c[CTX.qvel]), c[CTX.n_v]),
        ctrl=carray(_f64_ptr(c[CTX.ctrl]), c[CTX.n_u]),
        index=carray(_i64_ptr(c[CTX.index]), (N_INDEX, nj)),
        cfg=carray(_f64_ptr(c[CTX.cfg]), (N_CFG, c[CTX.cfg_width])),
        stats=carray(_f64_ptr(c[CTX.stats]), N_STATS),
        jac=carray(_f64_ptr(c[CTX.jac]), (c[CTX.dims], nj)),
        rec=carray(_f64_ptr(c[CTX.rec]), (c[CTX.n_rec], c[CTX.n_col])),
        rec_cols=carray(_i64_ptr(c[CTX.rec_cols]), N_RECORD + 1),
        noise=carray(_f64_ptr(c[CTX.noise]), (c[CTX.n_sub], nj)),
        sensor=carray(_f64_ptr(c[CTX.sensor]), c[CTX.n_sens]),
        warn=carray(_i32_ptr(c[CTX.warn]), (c[CTX.n_warn], 2))[:, 0],
        warn_ids=carray(_i64_ptr(c[CTX.warn_ids]), c[CTX.n_warn_ids]),
        goal=carray(_f64_ptr(c[CTX.goal]), 2),
        action=carray(_f64_ptr(c[CTX.action]), n),
        act_in=carray(_f64_ptr(c[CTX.act_in]), n),
        obs_low=carray(_f64_ptr(c[CTX.obs_low]), c[CTX.n_obs]),
        obs_high=carray(_f64_ptr(c[CTX.obs_high]), c[CTX.n_obs]),
        obs=carray(_f64_ptr(c[CTX.obs]), c[CTX.n_obs]),
        proxy=carray(_f64_ptr(c[CTX.proxy]), n),
        counts=carray(_i64_ptr(c[CTX.counts]), N_COUNTS),
        flags=carray(_i32_ptr(c[CTX.flags]), n_flags),
        mocap=carray(_f64_ptr(c[CTX.mocap]), 3),
        home=carray(_f64_ptr(c[CTX.home]), 3),
        limits=carray(_f64_ptr(c[CTX.limits]), (N_LIMIT, nj)),
        ref=carray(_f64_ptr(c[CTX.ref]), (c[CTX.n_sub], N_REF, n)),
        ctrl_sq=carray(_f64_ptr(c[CTX.ctrl_sq]), nj),
        contact_bit=np.int32(c[CTX.contact_bit]),
        contact_own=np.int32(c[CTX.contact_own]),
        cons=c[CTX.cons] != 0,
        constraint_bit=np.int32(c[CTX.constraint_bit]),
        constraint_own=np.int32(c[CTX.constraint_own]),
        begun=c[CTX.begun] != 0,
        inertia=c[CTX.inertia] != 0,
        fn_solve=c[CTX.fn_solve],
        minv=carray(_f64_ptr(c[CTX.minv]), (n, n)),
        solve=carray(_f64_ptr(c[CTX.solve]), (2 * c[CTX.dims], c[CTX.n_v])),
    )


@njit(cache=True)
def run_row(c):  # pragma: no cover - compiled
    """:func:`run_substeps` on the loop of the context row ``c`` (one env step).

    Clears ``begun``: the next step begins anew.
    """
    run_substeps(loop_of(c))
    c[CTX.begun] = 0


def write_row(
    c: np.ndarray, held: dict[Any, Any], arrays: Mapping[str, np.ndarray], values: Mapping[str, Any]
) -> dict[Any, Any]:
    """Bind a context row: the addresses of ``arrays`` and the ``values``, by column name.

    Only arrays that are new since the last call (``held``: the row and each column's array)
    have their address fetched (``.ctypes`` is slow). The caller keeps every array alive
    as long as the row is used, and binds anew when one is replaced.

    Returns:
        The ``held`` dict for the next call.

    Raises:
        RuntimeError: For an array that is not C-contiguous float64 or int64 (the kernels
            read it by address).
    """
    if held.get(-1) is not c:  # a new row (a vector env's): every address anew
        held = {-1: c}
    for name, array in arrays.items():
        if held.get(name) is not array:
            if not (array.flags.c_contiguous and array.dtype in (np.float64, np.int64)):
                raise RuntimeError("internal: arrays passed by address must be C-contiguous")
            c[getattr(CTX, name)] = array.ctypes.data
            held[name] = array
    for name, value in values.items():
        c[getattr(CTX, name)] = value
    return held


def loop_columns(model: Any, data: Any, servo: Any) -> tuple[dict[str, Any], dict[str, Any]]:
    """The context row's columns that every user of the loop fills alike.

    MuJoCo's (its step functions, structs, arrays and their sizes) and the servo's (its
    arrays, law and norm), as :func:`write_row`'s ``arrays`` and ``values``.

    Raises:
        RuntimeError: For a MuJoCo whose ``mjData.warning`` has another layout.
    """
    warn = data.warning.number
    if warn.dtype != np.int32 or warn.strides != (8,):  # pragma: no cover - other MuJoCo
        raise RuntimeError("unexpected layout of mjData.warning")
    arrays = {
        "params": servo.params, "state": servo.state[0], "out": servo.out[0],
        "xpos": data.site_xpos, "xanchor": data.xanchor, "xaxis": data.xaxis,
        "qpos": data.qpos, "qvel": data.qvel, "ctrl": data.ctrl, "sensor": data.sensordata,
    }  # fmt: skip
    values = {
        "warn": warn.ctypes.data, "fn_step1": _mjcall.STEP1, "fn_step2": _mjcall.STEP2,
        "model": model._address, "data": data._address, "law": servo.law,
        "law_fn": servo.kernel_address, "axis": servo.axis_norm, "n_site": model.nsite,
        "n_jnt": model.njnt, "n_q": model.nq,
        "n_v": model.nv, "n_u": model.nu, "n_sens": model.nsensordata, "n_warn": len(warn),
    }  # fmt: skip
    return arrays, values


def python_loop(model: Any, data: Any, c: np.ndarray, n_substeps: int) -> None:
    """One step of the loop of the context row ``c``, with MuJoCo called through its bindings.

    The same kernels as :func:`run_row`, each on the same row (:func:`begin_row` ...), with
    ``mj_step2`` and ``mj_step1`` called from Python, so that MuJoCo's errors raise
    (``mujoco.FatalError``) instead of ending the process. Bit-identical to :func:`run_row`.
    """
    if not c[CTX.begun]:
        begin_row(c)
    c[CTX.begun] = 0
    for i in range(n_substeps):
        tick_row(c, i)
        mujoco.mj_step2(model, data)
        after_step2_row(c, i)
        mujoco.mj_step1(model, data)
        if ticked_row(c, i):
            break
    end_row(c)


# The Python loop's steps, each on the context row: the same kernels as run_row's, with
# MuJoCo's mj_step2 and mj_step1 called through the bindings in between. (Functions that
# make arrays, carray's included, need numba's reference counting: only run_substeps, which
# receives them, is compiled without it.)
@njit(cache=True)
def begin_row(c):  # pragma: no cover - compiled
    """:func:`begin` on the loop of the context row ``c``."""
    begin(loop_of(c))


@njit(cache=True)
def tick_row(c, i):  # pragma: no cover - compiled
    """:func:`tick` ``i`` on the loop of the context row ``c``."""
    tick(loop_of(c), i)


@njit(cache=True)
def after_step2_row(c, i):  # pragma: no cover - compiled
    """:func:`after_step2` of tick ``i`` on the loop of the context row ``c``."""
    after_step2(loop_of(c), i)


@njit(cache=True)
def ticked_row(c, i):  # pragma: no cover - compiled
    """:func:`ticked` ``i`` on the loop of the context row ``c``: whether MuJoCo diverged."""
    return ticked(loop_of(c), i)


@njit(cache=True)
def end_row(c):  # pragma: no cover - compiled
    """:func:`end` on the loop of the context row ``c``."""
    end(loop_of(c))


@njit(cache=True)
def observe_row(c):  # pragma: no cover - compiled
    """:func:`observe` on the loop of the context row ``c`` (into its ``obs``)."""
    observe(loop_of(c))


_T27 = 134217729.0  # 2**27 + 1: Veltkamp's constant, splits a double into two 26-bit halves


@njit(cache=True, inline="always")
def _add(csum: float, frac: float, v: float) -> tuple[float, float]:  # pragma: no cover
    """``csum + v``, with the rounding error of the sum carried into ``frac`` (Neumaier)."""
    total = csum + v
    return total, frac + ((csum - total) + v)


@njit(cache=True)
def hypot(x: float, y: float) -> float:  # pragma: no cover - compiled
    """``math.hypot(x, y)`` of CPython 3.10/3.11, operation for operation (bit-identical).

    Its ``vector_norm`` for two coordinates: scaling by a power of two, Veltkamp-Dekker
    squaring, compensated summation and a differential correction of the square root (see
    CPython's ``Modules/mathmodule.c``). numba's and numpy's ``hypot`` differ from it in the
    last bit for 0.6% of inputs. It equalled ``math.hypot`` of Python 3.11 on 24 million inputs
    (subnormals, infinities and NaNs included; the tests check 400,000). Every env, single or
    batched, takes its distance from here, so they agree with each other on any Python
    (CPython 3.12 squares with ``fma`` instead, which can differ in the last bit).
    """
    a, b = abs(x), abs(y)
    if math.isinf(a) or math.isinf(b):
        return math.inf
    if math.isnan(a) or math.isnan(b):
        return math.nan
    mx = max(a, b)
    if mx == 0.0:
        return mx
    max_e = math.frexp(mx)[1]
    csum, frac = 1.0, 0.0
    if max_e < -1023:  # 2**-max_e would overflow: divide by the largest instead
        for v in (a, b):
            v /= mx
            csum, frac = _add(csum, frac, v * v)
        return mx * math.sqrt(csum - 1.0 + frac)
    scale = math.ldexp(1.0, -max_e)
    for v in (a, b):
        v *= scale  # lossless
        t = v * _T27
        hi = t - (t - v)
        lo = v - hi
        # The square as hi*hi + 2*hi*lo + lo*lo, each term exact (lo*lo too small to round csum).
        csum, frac = _add(csum, frac, hi * hi)
        csum, frac = _add(csum, frac, 2.0 * hi * lo)
        frac += lo * lo
    h = math.sqrt(csum - 1.0 + frac)
    t = h * _T27  # subtract h*h, split the same way, for the correction
    hi = t - (t - h)
    lo = h - hi
    for v in (-hi * hi, -2.0 * hi * lo, -lo * lo):
        csum, frac = _add(csum, frac, v)
    v = csum - 1.0 + frac
    return (h + v / (2.0 * h)) / scale


@njit(cache=True, inline="always")
def set_flag(flags, bit, value):  # pragma: no cover - compiled
    """``bit`` of ``flags[0]`` (the model's ``opt.disableflags``) set to ``value`` (0 or bit)."""
    flags[0] = (flags[0] & ~bit) | value


@njit(cache=True, inline="always")
def switch_collisions(flags, bit, own, mocap, home):  # pragma: no cover - compiled
    """Collision detection off (``bit`` set in ``flags[0]``) while the obstacle is parked.

    Parked means at ``home``, where nothing can reach it; elsewhere the bit is the model's own
    (``own``). Decided from the obstacle's ``mocap_pos`` at every step, so a position written
    into ``data.mocap_pos`` directly counts as well as one from ``place_obstacle``. The
    contacts of the step's first tick come from the last ``mj_step1``, as without the switch.
    """
    parked = mocap[0] == home[0] and mocap[1] == home[1] and mocap[2] == home[2]
    set_flag(flags, bit, bit if parked else own)
