"""The compiled 1 kHz loop of :class:`~vbpsmc_gym.envs.arm.VBPSMCArmEnv`.

:func:`apply_action` turns the policy's action into the held command; :func:`substep`
measures ``p(k)``, runs the servo law, writes the actuator controls and updates the step's
safety statistics; :func:`run_substeps` runs a whole env step — the action, then ``substep``,
MuJoCo's ``mj_step2`` and ``mj_step1`` called through their C addresses at every tick, then the
observation — in one compiled call, and :func:`run_row` is that call on an env's context row
(the addresses of its arrays, see ``C_*``), the one argument the env passes. The law itself is
:func:`vbpsmc_gym.servos.kernels.tick`, the same code that ``Servo.step`` runs; the per-tick
helpers are inlined into the loop (``inline="always"``), since calling them with ~20 array
arguments each cost more than the servo law. The loop and the step are compiled without numba's
reference counting (``_nrt=False``): they receive every array and allocate none, and the ~56
``NRT_incref``/``NRT_decref`` calls per tick that numba otherwise keeps around the inlined
helpers' array arguments cost as much as the servo and its bookkeeping (measured with gdb
breakpoints on both; 123 -> 63 ns per tick for VB-PSMC in task space).
"""

from __future__ import annotations

import math

import numpy as np
from llvmlite import ir
from numba import carray, njit, types
from numba.extending import intrinsic

import vbpsmc_gym._numba_cache  # noqa: F401  (first: the kernels' cache stamps)
from vbpsmc_gym.envs._mjcall import call_model_data
from vbpsmc_gym.servos.kernels import tick

# fcfg: float configuration: [speed threshold, power, force bounds (n), joint lows (nj),
# joint highs (nj), ctrl lows (nj), ctrl highs (nj), command lows (n), command half-ranges (n)].
SPEED_THR, POWER, FORCE_BOUND = 0, 1, 2
# stats: per env step. RATE and DIST are the inputs of the rewards: the squared change of the
# action and the end effector's distance from the goal (hypot of its offset DX, DY).
SPEED_MAX, FORCE_MAX, FORCE_RATIO_MAX, N_SPEED, N_FORCE, N_LIMIT = range(6)
N_CONTACT, CONTACT_MAX, UNSTABLE, N_DONE, INVALID, RATE, DX, DY, DIST = range(6, 15)
N_STATS = 15
# info["violations"]: its keys and the stats columns they count (the step's cost is 1 if any).
VIOLATIONS = {"speed": N_SPEED, "force": N_FORCE, "joint_limit": N_LIMIT,
              "contact": N_CONTACT, "invalid_action": INVALID}  # fmt: skip
VIOLATION_COLUMNS = tuple(VIOLATIONS.values())
N_COUNTS = len(VIOLATIONS)
# Columns of a context row (int64): everything one env step needs, so that the step is a
# one-argument call (numba's dispatch costs ~70 ns per argument, and there were 38). Addresses
# of the env's arrays (float64 unless noted), MuJoCo's, scalars and shapes. Written by
# VBPSMCArmEnv._bind(); the env holds every array whose address is in its row.
(C_FN1, C_FN2, C_M, C_D, C_NSUB, C_LAW, C_AXIS, C_JOINT, C_RECORD, C_NOISY, C_SENSOR_ADR,
 C_WARN0, C_PRM, C_ST, C_OUT, C_CMD, C_P, C_XPOS, C_XANCHOR, C_XAXIS, C_QPOS, C_QVEL, C_CTRL,
 C_IDX, C_FCFG, C_STATS, C_JACP, C_REC, C_NOISE, C_SENSOR, C_WARN, C_WIDS, C_GOAL, C_ACTION,
 C_ACT_IN, C_OBS_LOW, C_OBS_HIGH, C_OBS, C_PROXY, C_COUNTS, C_N, C_NSITE, C_NJNT, C_NQ, C_NV,
 C_NU, C_NIDX, C_NFCFG, C_NREC, C_NCOL, C_NSENS, C_NWARN, C_NWIDS, C_NOBS, C_FLAGS, C_CBIT,
 C_COWN, C_MOCAP, C_HOME, C_CONS, C_XBIT, C_XOWN, C_LIMITS) = range(63)  # fmt: skip
N_CTX = 63
# C_FLAGS: address of the model's opt.disableflags (int32) if the step switches collision
# detection with the obstacle (skip_parked_collisions), else 0; C_CBIT: MuJoCo's mjDSBL_CONTACT;
# C_COWN: the model's own value of that bit; C_MOCAP, C_HOME: the obstacle's mocap_pos and its
# parked position (3 doubles each). C_CONS: whether the step also switches the constraint stage
# (switch_constraints); C_XBIT: mjDSBL_CONSTRAINT; C_XOWN: the model's own value of that bit;
# C_LIMITS: a (3, nj) array of the joints' lower and upper limits and margins (±inf: none).
# C_IDX, C_WIDS and C_COUNTS (the violation counts, VIOLATIONS' order) hold int64 arrays;
# C_WARN MuJoCo's int32 warning counters, a strided view (every other int32 of mjData.warning).
# rec columns: ee_pos (2), ee_vel (2), command (n), proxy (n), force (n), torque (nj), contact
# force (1); record_fields() names them.


def record_fields(n: int) -> dict[str, slice | int]:
    """Columns of the substep record by ``info["substeps"]`` key (``n`` servo coordinates)."""
    return {
        "ee_pos": slice(0, 2),
        "ee_vel": slice(2, 4),
        "command": slice(4, 4 + n),
        "proxy": slice(4 + n, 4 + 2 * n),
        "force": slice(4 + 2 * n, 4 + 3 * n),
        "torque": slice(4 + 3 * n, -1),
        "contact_force": -1,
    }


@njit(cache=True, inline="always")
def ee_jacobian(xpos, xanchor, xaxis, idx, jac):  # pragma: no cover - compiled
    """x-y rows of the end-effector site Jacobian of a chain of hinge joints.

    Column ``i`` is ``axis_i × (p_site − anchor_i)``, the formula of MuJoCo's ``mj_jac`` for a
    hinge; computed here because one compiled call is cheaper than ``mj_jacSite`` from Python.
    """
    nj = (idx.shape[0] - 1) // 4
    site = idx[0]
    for i in range(nj):
        jnt = idx[1 + 3 * nj + i]
        rx = xpos[site, 0] - xanchor[jnt, 0]
        ry = xpos[site, 1] - xanchor[jnt, 1]
        rz = xpos[site, 2] - xanchor[jnt, 2]
        ax, ay, az = xaxis[jnt, 0], xaxis[jnt, 1], xaxis[jnt, 2]
        jac[0, i] = ay * rz - az * ry
        jac[1, i] = az * rx - ax * rz


@njit(cache=True, inline="always")
def observe(  # pragma: no cover - compiled
    xpos, xanchor, xaxis, qpos, qvel, idx, goal, action, low, high, jac, obs
):
    """Fill the observation vector (layout in the env's docstring), clipped into its bounds."""
    nj = (idx.shape[0] - 1) // 4
    site = idx[0]
    ee_jacobian(xpos, xanchor, xaxis, idx, jac)
    obs[0] = xpos[site, 0]
    obs[1] = xpos[site, 1]
    obs[2] = 0.0
    obs[3] = 0.0
    for i in range(nj):
        qd = qvel[idx[1 + i]]
        obs[2] += jac[0, i] * qd
        obs[3] += jac[1, i] * qd
        q = qpos[idx[1 + nj + i]]
        obs[8 + i] = np.cos(q)
        obs[8 + nj + i] = np.sin(q)
        obs[8 + 2 * nj + i] = qd
    for j in range(2):
        obs[4 + j] = goal[j]
        obs[6 + j] = action[j]
    for k in range(obs.shape[0]):
        obs[k] = min(max(obs[k], low[k]), high[k])


@njit(cache=True, inline="always")
def apply_action(a_in, action, cmd, fcfg, stats, nj):  # pragma: no cover - compiled
    """Clip the policy's action ``a_in`` into [-1, 1] and map it onto the command.

    ``cmd = low + (action + 1) · half`` (the ranges in ``fcfg``). A non-finite action is not
    applied: ``action`` and ``cmd`` keep the last valid values and ``stats[INVALID] = 1``.
    ``stats[RATE]`` receives the squared change of the applied action (0 if not applied).
    """
    n = cmd.shape[0]
    valid = True
    for j in range(n):
        valid = valid and np.isfinite(a_in[j])
    rate = 0.0
    if valid:
        lo = FORCE_BOUND + n + 4 * nj
        for j in range(n):
            a = min(max(a_in[j], -1.0), 1.0)
            d = a - action[j]
            rate += d * d
            action[j] = a
            cmd[j] = fcfg[lo + j] + (a + 1.0) * fcfg[lo + n + j]
    stats[RATE] = rate
    stats[INVALID] = 0.0 if valid else 1.0


@njit(cache=True, inline="always")
def substep(  # pragma: no cover - compiled
    law, axis, joint_space, prm, st, out, cmd, p, xpos, xanchor, xaxis, qpos, qvel, ctrl, idx,
    fcfg, stats, jacp, rec, row, noise, noise_row,
):  # fmt: skip
    """One servo tick at the current (forward-computed) state.

    ``law``, ``axis``: servo law id and whether bounds are per coordinate; ``joint_space``:
    servo the joint angles or the end-effector x-y position; ``prm``, ``st``, ``out``: the
    servo's parameter, state and output arrays for one env; ``cmd``: the held command
    ``p_d``; ``p``: scratch receiving ``p(k)``; ``xpos`` ... ``ctrl``: ``data`` arrays
    (``ctrl`` is written); ``idx``: ``[site, dofs, qpos addresses, actuators, joint ids]``;
    ``fcfg``: ``[speed threshold, power, force bounds (n), joint lows, joint highs]``;
    ``stats``: step statistics, updated in place; ``jacp``: scratch ``(2, nj)`` Jacobian;
    ``rec``, ``row``: substep record and its row (-1: no record); ``noise``, ``noise_row``:
    encoder noise [rad] per joint and its row (-1: none), added to the measured angles (in
    task space through the Jacobian, to first order: p + J δq).
    """
    n = cmd.shape[0]
    nj = (idx.shape[0] - 1) // 4
    site = idx[0]
    ee_jacobian(xpos, xanchor, xaxis, idx, jacp)
    # True end-effector velocity J q̇ (not the servo's backward difference).
    vx = 0.0
    vy = 0.0
    for i in range(nj):
        qd = qvel[idx[1 + i]]
        vx += jacp[0, i] * qd
        vy += jacp[1, i] * qd
    if joint_space:
        for j in range(n):
            p[j] = qpos[idx[1 + nj + j]]
    else:
        p[0] = xpos[site, 0]
        p[1] = xpos[site, 1]
    if noise_row >= 0:
        for i in range(nj):
            dq = noise[noise_row, i]
            if joint_space:
                p[i] += dq
            else:
                p[0] += jacp[0, i] * dq
                p[1] += jacp[1, i] * dq
    tick(law, axis, prm, st, cmd, p, out)
    power = fcfg[POWER]
    ctrl_lo = FORCE_BOUND + n + 2 * nj
    for i in range(nj):
        if joint_space:
            tau = out[0, i]
        else:
            tau = (
                jacp[0, i] * out[0, 0] + jacp[1, i] * out[0, 1]
            )  # τ = Jᵀ f (statically equivalent)
        # What the motor delivers: its torque limit (MuJoCo would clamp ctrl the same way),
        # times the power available.
        tau = power * min(max(tau, fcfg[ctrl_lo + i]), fcfg[ctrl_lo + nj + i])
        ctrl[idx[1 + 2 * nj + i]] = tau
        if row >= 0:
            rec[row, 4 + 3 * n + i] = tau
    speed = np.sqrt(vx * vx + vy * vy)
    if speed > stats[SPEED_MAX]:
        stats[SPEED_MAX] = speed
    if speed > fcfg[SPEED_THR]:
        stats[N_SPEED] += 1.0
    sq = 0.0
    ratio = 0.0
    for j in range(n):
        sq += out[0, j] * out[0, j]
        if axis:
            ratio = max(ratio, abs(out[0, j]) / fcfg[FORCE_BOUND + j])
    fnorm = np.sqrt(sq)
    if not axis:
        ratio = fnorm / fcfg[FORCE_BOUND]
    if fnorm > stats[FORCE_MAX]:
        stats[FORCE_MAX] = fnorm
    if ratio > stats[FORCE_RATIO_MAX]:
        stats[FORCE_RATIO_MAX] = ratio
    if ratio > 1.0 + 1e-9:  # 1e-9: the saturation's own rounding is not a violation
        stats[N_FORCE] += 1.0
    lo = FORCE_BOUND + n
    for i in range(nj):
        q = qpos[idx[1 + nj + i]]
        if q < fcfg[lo + i] or q > fcfg[lo + nj + i]:
            stats[N_LIMIT] += 1.0
            break
    if row >= 0:
        rec[row, 0] = xpos[site, 0]
        rec[row, 1] = xpos[site, 1]
        rec[row, 2] = vx
        rec[row, 3] = vy
        for j in range(n):
            rec[row, 4 + j] = cmd[j]
            rec[row, 4 + n + j] = p[j] + st[1, j] / prm[3, j]  # proxy, eq. (14e)
            rec[row, 4 + 2 * n + j] = out[0, j]


@njit(cache=True, inline="always")
def after_step2(sensordata, sensor_adr, stats, rec, row):  # pragma: no cover - compiled
    """Count the obstacle contact that ``mj_step2`` just resolved at this tick's state.

    Reads MuJoCo's contact sensor (``found``, then the net force in the world frame).
    """
    found = sensordata[sensor_adr]
    force = 0.0
    if found > 0:
        fx, fy, fz = (
            sensordata[sensor_adr + 1],
            sensordata[sensor_adr + 2],
            sensordata[sensor_adr + 3],
        )
        force = np.sqrt(fx * fx + fy * fy + fz * fz)
        stats[N_CONTACT] += 1.0
        if force > stats[CONTACT_MAX]:
            stats[CONTACT_MAX] = force
    if row >= 0:
        rec[row, rec.shape[1] - 1] = force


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


@njit(cache=True, inline="always")
def switch_constraints(flags, contact_bit, bit, own, qpos, idx, limits):  # pragma: no cover
    """The constraint stage off (``bit`` in ``flags[0]``) while MuJoCo would make no constraint.

    Called before each ``mj_step1``, which makes the constraints of the tick (``mj_step2``
    solves them): with collision detection off (``contact_bit``: the obstacle parked) and
    every joint inside its limits, by MuJoCo's own test (``mj_instantiateLimit``: a limit
    is active when ``q - low < margin`` or ``high - q < margin``), there is none, and
    ``mj_step2`` with no constraint takes the unconstrained acceleration either way. Only for
    models whose constraints are these joints' limits and contacts (the env checks). Else, and
    after the step's ticks, the bit is the model's own (``own``).
    """
    free = (flags[0] & contact_bit) != 0
    nj = limits.shape[1]
    for i in range(nj):
        q = qpos[idx[1 + nj + i]]
        if q - limits[0, i] < limits[2, i] or limits[1, i] - q < limits[2, i]:
            free = False
    set_flag(flags, bit, bit if free else own)


@njit(cache=True, inline="always")
def diverged(warning_number, warning_ids, baseline):  # pragma: no cover - compiled
    """Whether MuJoCo's divergence warnings rose above ``baseline`` (it then reset mjData)."""
    total = 0
    for w in warning_ids:
        total += warning_number[w]
    return total > baseline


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


@njit(cache=True)
def run_row(c):  # pragma: no cover - compiled
    """:func:`run_substeps` on the arrays and scalars of the context row ``c`` (``C_*``)."""
    n, nj = c[C_N], (c[C_NIDX] - 1) // 4
    n_flags = 1 if c[C_FLAGS] else 0  # no switch: an empty array (at address 0)
    run_substeps(
        c[C_FN1], c[C_FN2], c[C_M], c[C_D], c[C_NSUB], c[C_LAW], c[C_AXIS] != 0,
        c[C_JOINT] != 0, carray(_f64_ptr(c[C_PRM]), (7, n)), carray(_f64_ptr(c[C_ST]), (4, n)),
        carray(_f64_ptr(c[C_OUT]), (4, n)), carray(_f64_ptr(c[C_CMD]), n),
        carray(_f64_ptr(c[C_P]), n), carray(_f64_ptr(c[C_XPOS]), (c[C_NSITE], 3)),
        carray(_f64_ptr(c[C_XANCHOR]), (c[C_NJNT], 3)),
        carray(_f64_ptr(c[C_XAXIS]), (c[C_NJNT], 3)), carray(_f64_ptr(c[C_QPOS]), c[C_NQ]),
        carray(_f64_ptr(c[C_QVEL]), c[C_NV]), carray(_f64_ptr(c[C_CTRL]), c[C_NU]),
        carray(_i64_ptr(c[C_IDX]), c[C_NIDX]), carray(_f64_ptr(c[C_FCFG]), c[C_NFCFG]),
        carray(_f64_ptr(c[C_STATS]), N_STATS), carray(_f64_ptr(c[C_JACP]), (2, nj)),
        carray(_f64_ptr(c[C_REC]), (c[C_NREC], c[C_NCOL])), c[C_RECORD] != 0,
        carray(_f64_ptr(c[C_NOISE]), (c[C_NSUB], nj)), c[C_NOISY] != 0,
        carray(_f64_ptr(c[C_SENSOR]), c[C_NSENS]), c[C_SENSOR_ADR],
        carray(_i32_ptr(c[C_WARN]), (c[C_NWARN], 2))[:, 0],
        carray(_i64_ptr(c[C_WIDS]), c[C_NWIDS]), c[C_WARN0],
        carray(_f64_ptr(c[C_GOAL]), 2), carray(_f64_ptr(c[C_ACTION]), n),
        carray(_f64_ptr(c[C_ACT_IN]), n), carray(_f64_ptr(c[C_OBS_LOW]), c[C_NOBS]),
        carray(_f64_ptr(c[C_OBS_HIGH]), c[C_NOBS]),
        carray(_f64_ptr(c[C_OBS]), c[C_NOBS]), carray(_f64_ptr(c[C_PROXY]), n),
        carray(_i64_ptr(c[C_COUNTS]), N_COUNTS),
        carray(_i32_ptr(c[C_FLAGS]), n_flags), np.int32(c[C_CBIT]),
        np.int32(c[C_COWN]), carray(_f64_ptr(c[C_MOCAP]), 3), carray(_f64_ptr(c[C_HOME]), 3),
        c[C_CONS] != 0, np.int32(c[C_XBIT]), np.int32(c[C_XOWN]),
        carray(_f64_ptr(c[C_LIMITS]), (3, nj)),
    )  # fmt: skip


@njit(cache=True, _nrt=False)
def run_substeps(  # pragma: no cover - compiled
    fn_step1, fn_step2, m_ptr, d_ptr, n_sub, law, axis, joint_space, prm, st, out, cmd, p,
    xpos, xanchor, xaxis, qpos, qvel, ctrl, idx, fcfg, stats, jacp, rec, record, noise, noisy,
    sensordata, sensor_adr, warning_number, warning_ids, warnings0, goal, action, a_in, obs_low,
    obs_high, obs, proxy, counts, flags, contact_bit, contact_own, mocap, home, cons,
    constraint_bit, constraint_own, limits,
):  # fmt: skip
    """One env step: the action, ``n_sub`` times servo tick, ``mj_step2``, ``mj_step1``; the obs.

    The policy's action ``a_in`` first becomes the held command (:func:`apply_action`), and
    collision detection is switched from where the obstacle is (:func:`switch_collisions`,
    where ``flags`` holds the model's flags; empty: not switched), and with ``cons`` the
    constraint stage at every tick (:func:`switch_constraints`). Stops early, with
    ``stats[UNSTABLE] = 1``, as soon as MuJoCo reports a diverged state; ``stats[N_DONE]``
    holds the number of ticks run. Finally :func:`finish` writes the proxy, the observation of
    the new state and the end effector's offset from the goal.
    """
    if flags.shape[0]:
        switch_collisions(flags, contact_bit, contact_own, mocap, home)
    stats[:] = 0.0
    apply_action(a_in, action, cmd, fcfg, stats, jacp.shape[1])
    _loop(
        fn_step1, fn_step2, m_ptr, d_ptr, n_sub, law, axis, joint_space, prm, st, out, cmd, p,
        xpos, xanchor, xaxis, qpos, qvel, ctrl, idx, fcfg, stats, jacp, rec, record, noise, noisy,
        sensordata, sensor_adr, warning_number, warning_ids, warnings0, flags, contact_bit,
        cons, constraint_bit, constraint_own, limits,
    )  # fmt: skip
    if cons:  # between steps the model's flags are its own (mj_forward sees every constraint)
        set_flag(flags, constraint_bit, constraint_own)
    finish(st, prm, proxy, xpos, xanchor, xaxis, qpos, qvel, idx, goal, action, obs_low,
           obs_high, jacp, obs, stats, counts)  # fmt: skip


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
def finish(  # pragma: no cover - compiled
    st, prm, proxy, xpos, xanchor, xaxis, qpos, qvel, idx, goal, action, obs_low, obs_high, jacp,
    obs, stats, counts,
):  # fmt: skip
    """After the ticks: the proxy, the observation, the offset from the goal, the counts.

    Writes ``p_s(k) = p(k) + ∇a(k)/T`` (eq. 14e) into ``proxy``, the observation of the new
    state into ``obs``, the end effector's offset from the goal into ``stats[DX]``,
    ``stats[DY]`` and its length (:func:`hypot`) into ``stats[DIST]``, and the violation counts
    as integers into ``counts`` (the env's ``info["violations"]``: Python's ``int()`` of five
    floats cost more than reading them).
    """
    for j in range(proxy.shape[0]):
        proxy[j] = st[2, j] + st[1, j] / prm[3, j]
    observe(xpos, xanchor, xaxis, qpos, qvel, idx, goal, action, obs_low, obs_high, jacp, obs)
    stats[DX] = obs[0] - goal[0]  # obs[0:2]: the end-effector position
    stats[DY] = obs[1] - goal[1]
    stats[DIST] = hypot(stats[DX], stats[DY])
    for j, k in enumerate(VIOLATION_COLUMNS):
        counts[j] = np.int64(stats[k])


@njit(cache=True, _nrt=False)
def _loop(  # pragma: no cover - compiled
    fn_step1, fn_step2, m_ptr, d_ptr, n_sub, law, axis, joint_space, prm, st, out, cmd, p,
    xpos, xanchor, xaxis, qpos, qvel, ctrl, idx, fcfg, stats, jacp, rec, record, noise, noisy,
    sensordata, sensor_adr, warning_number, warning_ids, warnings0, flags, contact_bit, cons,
    constraint_bit, constraint_own, limits,
):  # fmt: skip
    for i in range(n_sub):
        row = i if record else -1
        substep(
            law, axis, joint_space, prm, st, out, cmd, p, xpos, xanchor, xaxis, qpos, qvel,
            ctrl, idx, fcfg, stats, jacp, rec, row, noise, i if noisy else -1,
        )  # fmt: skip
        call_model_data(fn_step2, m_ptr, d_ptr)
        after_step2(sensordata, sensor_adr, stats, rec, row)
        if cons:
            switch_constraints(flags, contact_bit, constraint_bit, constraint_own, qpos, idx,
                               limits)  # fmt: skip
        call_model_data(fn_step1, m_ptr, d_ptr)
        stats[N_DONE] = i + 1
        if diverged(warning_number, warning_ids, warnings0):
            stats[UNSTABLE] = 1.0
            return
