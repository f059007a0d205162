"""Every array layout of the servos and the 1 kHz loop, declared once by name.

The compiled kernels pass small arrays instead of objects; what each row or column holds is
declared here, as one table per array, and every index is taken from these tables by name,
in Python and in the kernels alike (numba freezes a module-level named tuple into constants,
so a name costs no more than a literal). Like MJX's ``mjx.Data``, a layout is a record of
named fields; unlike it, the fields are offsets into one flat array, which is what numba's
one-argument step needs.

* :data:`PARAM`, :data:`STATE`, :data:`OUT`: the rows of a servo's ``params`` ``(10, n)``,
  ``state`` and ``out`` ``(m, 4, n)`` arrays (:mod:`vbpsmc_gym.servos.base`); :data:`REF`:
  those of a reference generator's state (``otg_pid``);
* :data:`STATS`: the per-step statistics that ``info`` is made of;
* :data:`CFG`: the rows of the loop's float configuration ``(len(CFG), width)``;
* :data:`INDEX`: the rows of the loop's MuJoCo indices ``(len(INDEX), nj)``;
* :data:`LIMIT`: the rows of the joints' limits ``(len(LIMIT), nj)``;
* :data:`RECORD`: the fields of the substep record (``info["substeps"]``), sized by the
  servo's and the robot's dimensions (:func:`record_offsets`);
* :data:`OBS`: the arm's observation;
* :data:`Loop`: what the compiled loop works on, by name; :data:`CTX`: the columns of the
  context row, the compiled step's one argument, from which the loop is built.
"""

from __future__ import annotations

from collections import namedtuple
from collections.abc import Sequence
from typing import Any


def rows(typename: str, names: Sequence[str]) -> Any:
    """A named tuple of ``typename`` whose field ``names[i]`` holds ``i``.

    The tuple's class also holds *values* in that order: ``type(layout)._make(array)``.
    """
    return namedtuple(typename, names)(*range(len(names)))


def offsets(fields: Sequence[tuple[str, int]]) -> tuple[dict[str, slice], int]:
    """The slice of each ``(name, size)`` field laid end to end, and the total size."""
    out, start = {}, 0
    for name, size in fields:
        if size < 0:
            raise ValueError(f"field {name!r} has a negative size {size}")
        out[name] = slice(start, start + size)
        start += size
    return out, start


# --------------------------------------------------------------------------------- servos
#: The compiled servo laws by name, and their ids (``Servo.law``). The registry
#: :data:`vbpsmc_gym.servos.SERVOS` has these names, in this order; the compiled dispatch
#: (:func:`vbpsmc_gym.servos.kernels.tick`) raises for any other id.
LAW = rows("Laws", ("pid", "psmc", "vbpsmc", "pid_sat", "slew_pid", "cascade", "otg_pid",
                   "vbpsmc_strict"))  # fmt: skip
#: The law id of a servo whose tick is a compiled function of its own (``Servo.kernel``, made
#: by :func:`vbpsmc_gym.servos.compiled_law`), which the loop calls through its address.
EXTERNAL_LAW = len(LAW)
#: Rows of a servo's parameter matrix: the paper's gains per coordinate (``inf``: no bound),
#: then ``vbpsmc_strict``'s speed barrier (its time constant, and the inertia model: a
#: standalone mass and the model's scale; other laws: ``inf``, unread).
PARAM = rows("ParamRows", ("K", "B", "L", "T", "F", "H", "V", "tau_v", "mass", "model_scale"))
#: Rows of a servo's state: ``a(k-1)``, ``∇a(k-1)``, ``p(k-1)``, ``p_d(k-1)``.
STATE = rows("StateRows", ("a", "da", "p_prev", "pd_prev"))
#: Rows of a servo's outputs at the last tick: ``f(k)``, ``u*(k)``, ``f*(k)``, ``u(k)``.
OUT = rows("OutRows", ("f", "u_star", "f_star", "u"))
#: Rows of a reference generator's state at a tick (``otg_pid``: Ruckig's): the reference
#: ``r(k)``, its velocity and its acceleration, which the law tracks (other laws: unused).
REF = rows("RefRows", ("r", "v", "acc"))

# ----------------------------------------------------------------------------- the loop
#: Statistics of one env step. ``rate`` and ``dist`` are the inputs of the rewards: the
#: squared change of the action and the end effector's distance from the goal (the hypot of
#: its offset ``dx``, ``dy``); ``n_done`` the ticks run, ``unstable`` 1 if MuJoCo diverged.
#: The reach task's terms follow, computed once for the single and the vector env alike:
#: ``reward_dist``, ``reward_rate`` and their sum ``reward``, ``cost`` (1 if any violation)
#: and ``success`` (1 if ``dist`` is below the goal tolerance).
STATS = rows(
    "Stats",
    ("speed_max", "force_max", "force_ratio_max", "n_speed", "n_force", "n_limit", "n_contact",
     "contact_max", "unstable", "n_done", "invalid", "rate", "dx", "dy", "dist", "reward_dist",
     "reward_rate", "reward", "cost", "success"),
)  # fmt: skip
#: ``info["violations"]``: its keys and the statistics they count (the step's cost is 1 if any).
VIOLATIONS = {"speed": STATS.n_speed, "force": STATS.n_force, "joint_limit": STATS.n_limit,
              "contact": STATS.n_contact, "invalid_action": STATS.invalid}  # fmt: skip

#: Rows of the float configuration, each ``width = max(n, nj)`` wide: the speed threshold
#: [m/s] and the power (column 0), the force bounds (``n``), the joints' ranges (``nj``), the
#: motors' control ranges and gears (``nj``: torque = gear · control) and the action map
#: ``command = low + (a + 1) · half`` (``n``); then the reach task's reward weights and goal
#: tolerance (column 0).
CFG = rows(
    "ConfigRows",
    ("speed_thr", "power", "force_bound", "joint_low", "joint_high", "ctrl_low", "ctrl_high",
     "gear", "cmd_low", "cmd_half", "dist_weight", "rate_weight", "goal_tol"),
)  # fmt: skip
#: Rows of the MuJoCo indices of the servoed joints (``nj`` columns): dof, qpos address,
#: actuator, joint id and joint type (MuJoCo's ``mjtJoint``: hinge or slide).
INDEX = rows("IndexRows", ("dof", "qpos", "actuator", "joint", "type"))
#: Rows of the joints' limits as MuJoCo tests them (``mj_instantiateLimit``): ``±inf``: none.
LIMIT = rows("LimitRows", ("low", "high", "margin"))

#: Fields of the substep record: a name and its size in ``n`` (servo coordinates), ``nj``
#: (servoed joints) and ``dims`` (the site's Jacobian rows, 2 or 3) as
#: ``(constant, per n, per nj, per dims)``.
RECORD_FIELDS: tuple[tuple[str, tuple[int, int, int, int]], ...] = (
    ("ee_pos", (0, 0, 0, 1)),
    ("ee_vel", (0, 0, 0, 1)),
    ("command", (0, 1, 0, 0)),
    ("proxy", (0, 1, 0, 0)),
    ("force", (0, 1, 0, 0)),
    ("torque", (0, 0, 1, 0)),
    ("contact_force", (1, 0, 0, 0)),
    ("qvel", (0, 0, 1, 0)),
)
#: Index of each record field in the record's offsets array (:func:`record_offsets`).
RECORD = rows("RecordFields", tuple(name for name, _ in RECORD_FIELDS))
#: The record's fields of one number per tick (``info["substeps"][key]`` of shape ``(k,)``).
RECORD_SCALARS = ("contact_force",)


def record_slices(n: int, nj: int, dims: int = 2) -> tuple[dict[str, slice], int]:
    """The substep record's column slice per field, and its width.

    For ``n`` servo coordinates, ``nj`` servoed joints and a site Jacobian of ``dims`` rows.
    """
    sizes = [(name, c + a * n + b * nj + d * dims) for name, (c, a, b, d) in RECORD_FIELDS]
    return offsets(sizes)


def record_offsets(n: int, nj: int, dims: int = 2) -> list[int]:
    """The first column of each record field (:data:`RECORD`'s order), then the width."""
    slices, width = record_slices(n, nj, dims)
    return [s.start for s in slices.values()] + [width]


#: The observation of the arm (``VBPSMCArm-v0``, two joints): each field's slice, and its size.
OBS_SLICES, N_OBS = offsets(
    [("ee_pos", 2), ("ee_vel", 2), ("goal", 2), ("command", 2), ("cos_q", 2), ("sin_q", 2),
     ("qvel", 2)]
)  # fmt: skip
#: The observation's first index of each field (for the kernels).
OBS = namedtuple("Observation", OBS_SLICES)(*(s.start for s in OBS_SLICES.values()))

#: What one env step's loop works on (:class:`Loop`): ``fn_step1``, ``fn_step2``: MuJoCo's C
#: functions; ``model``, ``data``: their structs; ``n_sub``: ticks per step; ``law`` (and
#: ``law_fn``, the address of an external law's kernel, :data:`EXTERNAL_LAW`; else 0), ``axis``,
#: ``joint_space``, ``record``, ``noisy``: switches; ``has_task``: whether the reach task's action
#: map, observation and terms run too (the arm; a bare shield: no); ``site``, ``sensor_adr``: the
#: end effector and the contact sensor (-1: none); ``warnings0``: MuJoCo's divergence warnings at
#: reset. Arrays (float64 unless said): the servo's ``params``/``state``/``out``; ``cmd``, ``p``:
#: the held command and the measurement; MuJoCo's ``xpos`` ... ``ctrl``; ``index`` (int64,
#: :data:`INDEX`), ``cfg`` (:data:`CFG`), ``stats`` (:data:`STATS`), ``jac`` (scratch), ``rec`` and
#: ``rec_cols`` (int64, :func:`record_offsets`), ``noise``, ``sensor``, ``warn`` (MuJoCo's int32
#: warning counters), ``warn_ids`` (int64), ``goal``, ``action``, ``act_in`` (the policy's raw
#: action), ``obs_low``/``obs_high``/``obs``, ``proxy``, ``counts`` (int64, :data:`VIOLATIONS`'
#: order), ``flags`` (the model's ``opt.disableflags``, int32, where the step switches collisions,
#: ``skip_parked_collisions``; else empty), ``mocap``/``home`` (the obstacle's ``mocap_pos`` and its
#: parked position), ``limits`` (:data:`LIMIT`), ``ref`` (a reference generator's ticks of the
#: step, ``(n_sub, len(REF), n)``, planned before them; other laws: unused), ``ctrl_sq`` (each
#: servoed motor's squared control summed over the step's ticks: a task's control cost). Then
#: MuJoCo's
#: disable bits and the model's own values of them (``contact_bit``/``contact_own``,
#: ``constraint_bit``/``constraint_own``, int32), ``cons``: whether the step switches the
#: constraint stage too, and ``begun``: whether the step's
#: :func:`~vbpsmc_gym.envs._kernels.begin` has run already (before the plan of ``ref``).
#: ``inertia``: whether the law reads the task-space inverse inertia at every tick
#: (``vbpsmc_strict``), which the tick computes into ``minv`` ``(n, n)`` with MuJoCo's
#: ``mj_solveM`` (``fn_solve``) on the scratch ``solve`` ``(2 dims, nv)``.
LOOP_FIELDS = (
    "fn_step1", "fn_step2", "model", "data", "n_sub", "law", "law_fn", "axis", "joint_space",
    "record", "noisy", "has_task", "site", "sensor_adr", "warnings0", "params", "state", "out",
    "cmd", "p", "xpos", "xanchor", "xaxis", "qpos", "qvel", "ctrl", "index", "cfg", "stats", "jac",
    "rec", "rec_cols", "noise", "sensor", "warn", "warn_ids", "goal", "action", "act_in",
    "obs_low", "obs_high", "obs", "proxy", "counts", "flags", "mocap", "home", "limits",
    "ref", "ctrl_sq", "contact_bit", "contact_own", "cons", "constraint_bit", "constraint_own",
    "begun", "inertia", "fn_solve", "minv", "solve",
)  # fmt: skip
#: The loop's arrays, scalars and switches by name, as the compiled kernels receive them.
Loop = namedtuple("Loop", LOOP_FIELDS)
#: The sizes of the loop's arrays that a context row carries besides the addresses.
SIZE_FIELDS = ("n", "nj", "dims", "n_site", "n_jnt", "n_q", "n_v", "n_u", "cfg_width", "n_rec",
               "n_col", "n_sens", "n_warn", "n_warn_ids", "n_obs")  # fmt: skip
#: Columns of a context row (int64), the compiled step's one argument: the :data:`Loop`'s
#: fields (each array by its address) and the arrays' sizes (:data:`SIZE_FIELDS`).
CTX = rows("Context", LOOP_FIELDS + SIZE_FIELDS)
