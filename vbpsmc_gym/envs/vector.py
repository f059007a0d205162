"""A native vector environment: N arms stepped in lockstep by one compiled, multithreaded call.

``gym.make_vec("VBPSMCArm-v0", num_envs=N, vectorization_mode="vector_entry_point")`` returns
:class:`VBPSMCArmVectorEnv`. It holds N :class:`~vbpsmc_gym.envs.arm.VBPSMCArmEnv` (their
models, data, servos and random generators) but steps all of them in one numba call that runs
each arm's compiled step (``_kernels.run_row`` on the arm's row of a table of context rows) on
numba's threads (each its block of arms, then helping with the others') and then, in the same
call, computes rewards, terminations and the batched ``info``'s entries as numpy blocks instead
of N Python dicts. Per env it behaves exactly as the single env under Gymnasium's
``SyncVectorEnv``: same observations, rewards, infos and autoreset (``NEXT_STEP``), bit for
bit.

The abnormal events of :mod:`vbpsmc_gym.faults` work here too (``faults=``): each arm gets
its own wrapper chain, whose ``before_step``/``after_step`` hooks run around the batched step.

With ``record_substeps=True``, ``info["substeps"]`` holds, per key, what ``SyncVectorEnv``
batches: an array of shape ``(num_envs, n_substeps, ...)`` (zeros and a ``False`` mask for
arms reset instead of stepped). An arm whose simulation diverged records only the ticks it
ran, as the single env: if every stepping arm ran the same ``k`` ticks the arrays are
``(num_envs, k, ...)``; if they differ (where ``SyncVectorEnv`` cannot batch the rows), each
key is an object array of shape ``(num_envs,)`` holding each arm's own array (``None`` for
the arms not stepped). Either way ``info["substeps"][key][i]`` of a stepped arm ``i`` is
its single env's ``info["substeps"][key]``, bit for bit.

When to use it: many arms in one process (RL with a large batch, parameter sweeps). Use
``SubprocVecEnv``/``AsyncVectorEnv`` instead for a viewer window (``render_mode="human"``),
other wrappers around the single envs, or more cores than one process uses well.
"""

from __future__ import annotations

import operator
import warnings
from collections.abc import Sequence
from typing import Any, NamedTuple

import gymnasium as gym
import numba
import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space
from numba import njit, prange, types
from numba.core import cgutils
from numba.extending import intrinsic

import vbpsmc_gym._numba_cache  # noqa: F401  (first: the kernels' cache stamps)
from vbpsmc_gym.envs import _kernels as kern
from vbpsmc_gym.envs.arm import _VECTOR_ONLY, PythonLoopWarning, VBPSMCArmEnv, _as_action
from vbpsmc_gym.layouts import CTX, OBS, STATS, VIOLATIONS, rows


@intrinsic
def _claim(typingctx, claimed, index):  # pragma: no cover - compiled
    """Set ``claimed[index]`` to 1 in one atomic operation; True if it was 0 before."""
    sig = types.boolean(claimed, types.intp)

    def codegen(context, builder, signature, args):
        ty = signature.args[0]
        arr = context.make_array(ty)(context, builder, args[0])
        ptr = cgutils.get_item_pointer(context, builder, ty, arr, [args[1]])
        old = builder.atomic_rmw("xchg", ptr, context.get_constant(types.int64, 1), "seq_cst")
        return builder.icmp_unsigned("==", old, context.get_constant(types.int64, 0))

    return sig, codegen


@njit(cache=True, parallel=True)
def run_batch_parallel(active, table, threads):  # pragma: no cover - compiled
    """Step every active env with the single env's compiled step, on ``threads`` threads.

    Thread ``t`` steps its own share of the arms (a contiguous block, the same at every step,
    so an arm's data stays in that core's caches), then helps with the others' blocks from
    their far ends. Every arm is claimed once, by an atomic flag: an owner stops at the first
    arm of its block that a helper took, a helper at the first arm already taken. So a thread
    that starts late (a worker that idled between steps) or arms that cost more (contacts)
    do not hold the others up. Inside PPO this beat both fixed halves (numba's ``prange`` over
    the arms) and every arm to whichever thread is free (no cache affinity); in a tight loop
    all three cost the same (``docs/speed.md``, *The vector environment's threads*).
    Which thread steps an arm changes nothing in its numbers.
    """
    n = table.shape[0]
    claimed = np.zeros(n, np.int64)
    for t in prange(threads):
        e, end = t * n // threads, (t + 1) * n // threads
        while e < end and _claim(claimed, e):  # its own block, from the front
            if active[e]:
                kern.run_row(table[e])
            e += 1
        for k in range(1, threads):  # the others' blocks, each from its end
            c = (t + k) % threads
            e, first = (c + 1) * n // threads - 1, c * n // threads
            while e >= first and _claim(claimed, e):
                if active[e]:
                    kern.run_row(table[e])
                e -= 1


# One loop over the arms without threads, for a single arm or a one-thread pool (waking the
# thread pool would cost more than it saves, and nothing needs claiming).
@njit(cache=True)
def run_batch_serial(active, table):  # pragma: no cover - compiled
    """Step every active env, one after the other."""
    for e in range(table.shape[0]):
        if active[e]:
            kern.run_row(table[e])


#: The float entries of the batched ``info``, in the rows of :func:`_finish`'s ``fl`` block.
FLOAT_INFO = ("ee_speed_max", "force_max", "force_ratio_max", "contact_force_max", "distance",
              "reward_dist", "reward_action_rate", "cost")  # fmt: skip
#: The bool entries, in the rows of its ``flags`` block.
FLAG_INFO = ("invalid_action", "sim_unstable", "is_success")
#: The vector entries, in the rows of its ``vec`` block (each ``(n, 2)``).
VEC_INFO = ("ee_pos", "command", "proxy", "goal")
# The blocks' rows by name (the info's keys).
_FL = rows("FloatInfo", FLOAT_INFO)
_FLAG = rows("FlagInfo", FLAG_INFO)
_VEC = rows("VecInfo", VEC_INFO)
#: The rows of the vector env's ``_pairs``: every arm's command, proxy and goal.
_PAIR = rows("Pairs", ("command", "proxy", "goal"))
_INVALID_ROW = tuple(VIOLATIONS).index("invalid_action")


@njit(cache=True)
def _finish(  # pragma: no cover - compiled
    stepping, stats, counts, elapsed, max_steps, obs, pairs, rewards, terminated, truncated, fl,
    ints, flags, vec,
):  # fmt: skip
    """Rewards, terminations and the batched ``info`` of a step, from the arms' statistics.

    The reward, cost and success are each arm's own (its compiled step's
    ``_kernels.reach_terms``, as in the single env); this gathers them and counts the steps.

    ``stats`` holds every arm's step statistics (``_kernels``' columns), ``counts`` its
    violation counts (``_kernels.VIOLATIONS``' order). Fills ``rewards``, ``terminated``,
    ``truncated`` and the info's entries, blocks with a row per entry: ``fl``
    (:data:`FLOAT_INFO`), ``ints`` (the violation counts, ``_kernels.VIOLATIONS``), ``flags``
    (:data:`FLAG_INFO`) and ``vec`` (end-effector position, command, proxy and goal, each
    ``(n, 2)``). Arms not stepping (reset instead) get zeros everywhere, as in
    ``SyncVectorEnv``; ``elapsed`` advances for the others. The caller allocates the outputs
    (fresh every step: the infos hand out their rows); numba returning seven arrays would box
    each of them at every call.
    """
    n = stepping.shape[0]
    for e in range(n):
        rewards[e] = 0.0
        terminated[e] = truncated[e] = False
        for j in range(fl.shape[0]):
            fl[j, e] = 0.0
        for j in range(ints.shape[0]):
            ints[j, e] = 0
        for j in range(flags.shape[0]):
            flags[j, e] = False
        for r in range(vec.shape[0]):
            vec[r, e, 0] = vec[r, e, 1] = 0.0
        if not stepping[e]:
            continue
        rewards[e] = stats[e, STATS.reward]
        terminated[e] = stats[e, STATS.unstable] > 0
        elapsed[e] += 1
        truncated[e] = elapsed[e] >= max_steps
        for j in range(counts.shape[1]):
            ints[j, e] = counts[e, j]
        fl[_FL.ee_speed_max, e] = stats[e, STATS.speed_max]
        fl[_FL.force_max, e] = stats[e, STATS.force_max]
        fl[_FL.force_ratio_max, e] = stats[e, STATS.force_ratio_max]
        fl[_FL.contact_force_max, e] = stats[e, STATS.contact_max]
        fl[_FL.distance, e] = stats[e, STATS.dist]
        fl[_FL.reward_dist, e] = stats[e, STATS.reward_dist]
        fl[_FL.reward_action_rate, e] = stats[e, STATS.reward_rate]
        fl[_FL.cost, e] = stats[e, STATS.cost]
        flags[_FLAG.invalid_action, e] = ints[_INVALID_ROW, e] > 0
        flags[_FLAG.sim_unstable, e] = terminated[e]
        flags[_FLAG.is_success, e] = stats[e, STATS.success] != 0.0
        for j in range(2):
            vec[_VEC.ee_pos, e, j] = obs[e, OBS.ee_pos + j]
            vec[_VEC.command, e, j] = pairs[_PAIR.command, e, j]
            vec[_VEC.proxy, e, j] = pairs[_PAIR.proxy, e, j]
            vec[_VEC.goal, e, j] = pairs[_PAIR.goal, e, j]


# The whole compiled part of a vector step, one call: every arm's physics and servo, then the
# rewards and info blocks.
@njit(cache=True)
def step_batch(  # pragma: no cover - compiled
    active, table, threads, stats, counts, elapsed, max_steps, obs, pairs, rewards, terminated,
    truncated, fl, ints, flags, vec,
):  # fmt: skip
    """One vector step: the arms, then :func:`_finish` (its arguments after ``threads``).

    :func:`run_batch_parallel` for ``threads`` > 1, else :func:`run_batch_serial`.
    """
    if threads > 1:
        run_batch_parallel(active, table, threads)
    else:
        run_batch_serial(active, table)
    _finish(active, stats, counts, elapsed, max_steps, obs, pairs, rewards, terminated, truncated,
            fl, ints, flags, vec)  # fmt: skip


class _Advance(NamedTuple):
    """One step of every arm before any ``info`` is built (rows: arms)."""

    obs: np.ndarray
    rewards: np.ndarray
    terminated: np.ndarray
    truncated: np.ndarray
    stepping: np.ndarray  # False: the arm was reset instead (NEXT_STEP autoreset)
    fl: np.ndarray  # the info's float entries (FLOAT_INFO rows), 0 where not stepping
    ints: np.ndarray  # the violation counts (_kernels.VIOLATIONS rows)
    flags: np.ndarray  # the info's bool entries (FLAG_INFO rows)
    vec: np.ndarray  # the info's vector entries (VEC_INFO rows): (len(VEC_INFO), n, 2)
    faults: dict[str, np.ndarray]  # per event: whether it was active (the wrappers' flags)
    reset_infos: dict[int, dict[str, Any]]
    t0: np.ndarray | None  # the arms' times before the step, where substeps are recorded


_NEEDS_RESET = operator.attrgetter("_needs_reset")
_SENSOR_NOISE = operator.attrgetter("_sensor_noise")
_GENERATES_REFERENCE = operator.attrgetter("servo.generates_reference")


def _events_of(env: gym.Env) -> list[Any]:
    """The event wrappers around an arm, outermost first.

    Raises:
        TypeError: For a wrapper that is not an :class:`~vbpsmc_gym.faults.Event`, or an
            event that overrides ``step``: the vector env runs only an event's
            ``before_step`` and ``after_step`` around its batched step, so its own ``step``
            would be skipped.
    """
    from vbpsmc_gym.faults import Event

    events = []
    while isinstance(env, gym.Wrapper):
        if not isinstance(env, Event):  # pragma: no cover - apply_faults adds only events
            raise TypeError(f"not an event wrapper: {type(env).__name__}")
        if type(env).step is not Event.step:
            raise TypeError(
                f"event {type(env).__name__} ({env.name!r}) overrides step(), which the native "
                "vector env cannot run (it calls before_step/after_step around its batched "
                "step); move its work into those hooks, or use SyncVectorEnv of single envs"
            )
        events.append(env)
        env = env.env
    return events


class VBPSMCArmVectorEnv(VectorEnv):
    """``num_envs`` VBPSMCArm envs stepped in lockstep by one compiled, multithreaded call.

    Args:
        num_envs: Number of arms.
        max_episode_steps: Time limit per episode (the registered 200 by default).
        autoreset_mode: Gymnasium's ``NEXT_STEP`` (default) or ``SAME_STEP``.
        faults: Abnormal events for every arm, as for :func:`vbpsmc_gym.faults.apply_faults`
            (a preset name or a list of events; ``None``: none). Each arm gets its own wrapper
            chain, whose hooks run around the batched step; ``info["faults"]`` batches their
            flags. The same as ``SyncVectorEnv`` of ``apply_faults(gym.make(...), faults)``.
        **env_kwargs: Keywords of :class:`~vbpsmc_gym.envs.arm.VBPSMCArmEnv` (every arm gets
            the same). ``render_mode="rgb_array"``: :meth:`render` returns one frame per arm,
            as ``SyncVectorEnv``; ``"human"`` is refused (a window per arm: use
            ``SyncVectorEnv``). So is (``ValueError``) a ``model_file`` that the single env
            would step in Python (its ``python_loop_reason``: an arena smaller than MuJoCo's
            own sizing).

    Example:
        >>> import gymnasium as gym, vbpsmc_gym
        >>> envs = gym.make_vec("VBPSMCArm-v0", num_envs=4, vectorization_mode="vector_entry_point")
        >>> obs, info = envs.reset(seed=0)
        >>> obs.shape
        (4, 14)
        >>> obs, reward, terminated, truncated, info = envs.step(envs.action_space.sample())
        >>> info["cost"].shape
        (4,)
    """

    def __init__(
        self,
        num_envs: int = 1,
        max_episode_steps: int | None = None,
        autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
        faults: str | Sequence[Any] | None = None,
        **env_kwargs: Any,
    ) -> None:
        from vbpsmc_gym import MAX_EPISODE_STEPS
        from vbpsmc_gym.faults import apply_faults

        if int(num_envs) != num_envs or num_envs < 1:
            raise ValueError(f"num_envs must be a positive integer, got {num_envs!r}")
        render_mode = env_kwargs.get("render_mode")
        if render_mode not in (None, "rgb_array"):
            raise ValueError(
                f"render_mode must be None or 'rgb_array' in the vector env, got {render_mode!r}"
                " (for 'human', a window per arm, use SyncVectorEnv)"
            )
        mode = AutoresetMode(autoreset_mode)
        if mode == AutoresetMode.DISABLED:
            raise ValueError("autoreset_mode must be NEXT_STEP or SAME_STEP")
        self.num_envs = int(num_envs)
        # The arms step in compiled code only: an arm the single env would step in Python
        # (PythonLoopWarning) is refused, the first one before any other is made, and one whose
        # model is replaced later when it is re-bound (_decide_loop).
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", PythonLoopWarning)
            first = VBPSMCArmEnv(**env_kwargs)
        if first.python_loop_reason is not None:
            first.close()
        first.shield.require_compiled(_VECTOR_ONLY)  # raises the ValueError naming the reason
        self.envs = [first] + [VBPSMCArmEnv(**env_kwargs) for _ in range(self.num_envs - 1)]
        for env in self.envs[1:]:
            env.shield.require_compiled(_VECTOR_ONLY)
        # Each arm's event wrappers, outermost first (their hooks run in that order before
        # the step and in reverse after it, as nested wrappers' steps would).
        self.faults = faults
        self._chains: list[gym.Env] = [
            env if faults is None else apply_faults(env, faults) for env in self.envs
        ]
        self._events = [_events_of(chain) for chain in self._chains]
        e0 = self.envs[0]
        self.max_episode_steps = int(max_episode_steps or MAX_EPISODE_STEPS)
        self.metadata = {**e0.metadata, "autoreset_mode": mode}
        self.render_mode = render_mode
        self.single_observation_space = e0.observation_space
        self.single_action_space = e0.action_space
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.dt = e0.dt
        self._elapsed = np.zeros(self.num_envs, dtype=np.int64)
        self._autoreset = np.zeros(self.num_envs, dtype=bool)
        self._noise = np.zeros((self.num_envs, e0.n_substeps, 2))
        # The arms' per-step arrays and context rows become rows of batched arrays, so that the
        # vector env reads and writes them without gathering (the single env updates them in
        # place), and one compiled call steps every arm from its row of the table.
        n = self.num_envs
        self._stats = np.zeros((n, len(STATS)))
        self._counts = np.zeros((n, len(VIOLATIONS)), dtype=np.int64)
        self._obs = np.zeros((n, e0._obs.shape[0]))
        self._pairs = np.zeros((len(_PAIR), n, 2))  # every arm's command, proxy and goal
        self._cmd, self._proxy, self._goal = (self._pairs[r] for r in _PAIR)
        self._act = np.zeros((n, 2))
        self._act_in = np.zeros((n, 2))
        self._table = np.zeros((n, len(CTX)), dtype=np.int64)
        for i, env in enumerate(self.envs):
            env.use_buffers(
                context=self._table[i], stats=self._stats[i], counts=self._counts[i],
                obs=self._obs[i], command=self._cmd[i], proxy=self._proxy[i],
                goal=self._goal[i], action=self._act[i], act_in=self._act_in[i],
                noise=self._noise[i],
            )  # fmt: skip
        # Up to one loop over the arms per thread of numba's pool (numba.set_num_threads may
        # lower the threads at run time: a thread then runs several loops, the first takes all);
        # 1: the serial loop.
        self._threads = min(n, numba.config.NUMBA_NUM_THREADS)
        # Each arm re-binds its context row if its servo, arrays or data were replaced.
        self._bind_checks = [env.shield._bind_if_stale for env in self.envs]
        self._shields = [env.shield for env in self.envs]

    def __getstate__(self) -> dict[str, Any]:
        """Not picklable: the arms' arrays are rows of the vector env's (copies would split)."""
        raise TypeError(
            "VBPSMCArmVectorEnv cannot be pickled or copied (its arms share batched arrays); "
            "make a new one with gym.make_vec, or copy the single envs"
        )

    # ------------------------------------------------------------------------------ helpers
    def _check_uniform(self) -> None:
        s0 = self.envs[0].servo
        for env in self.envs[1:]:
            if (
                (env.servo.law, env.servo.axis_norm) != (s0.law, s0.axis_norm)
                or not np.array_equal(env.servo.params, s0.params)
                or env.servo.config != s0.config  # otg_pid's A and J are not in params
            ):
                raise ValueError("all arms of the vector env must use the same servo")

    def _reset_env(self, i: int, seed: int | None, options: dict | None) -> tuple:
        obs, info = self._chains[i].reset(seed=seed, options=options)
        self._elapsed[i] = 0
        return obs, info

    # ---------------------------------------------------------------------------------- API
    def reset(
        self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset all arms; ``seed`` is an int (arm ``i`` gets ``seed + i``) or one per arm."""
        if seed is None or isinstance(seed, int):
            seeds = [None if seed is None else seed + i for i in range(self.num_envs)]
        else:
            seeds = list(seed)
            if len(seeds) != self.num_envs:
                raise ValueError(f"expected {self.num_envs} seeds, got {len(seeds)}")
        obs, arm_infos = self._reset_arms(seeds, [options] * self.num_envs)
        return obs, self._merge_infos({}, dict(enumerate(arm_infos)))

    def _merge_infos(
        self, infos: dict[str, Any], arm_infos: dict[int, dict[str, Any]]
    ) -> dict[str, Any]:
        """``infos`` with the single arms' ``arm_infos[i]`` batched in (Gymnasium's masks)."""
        for i, info in arm_infos.items():
            infos = self._add_info(infos, info, i)
        return infos

    def _reset_arms(
        self, seeds: Sequence[int | None], options: Sequence[dict[str, Any] | None]
    ) -> tuple[np.ndarray, list[dict[str, Any]]]:
        """Reset every arm, arm ``i`` with ``seeds[i]`` and ``options[i]``; obs, their infos.

        Per-arm options are what SB3's ``VecEnv.set_options`` gives (the SB3 adapter).
        """
        if len(options) != self.num_envs:
            raise ValueError(f"expected {self.num_envs} options, got {len(options)}")
        obs = np.zeros(self.observation_space.shape)
        infos = []
        for i, (s, opts) in enumerate(zip(seeds, options, strict=True)):
            obs[i], info = self._reset_env(i, s, opts)
            infos.append(info)
        self._autoreset[:] = False
        self._check_uniform()
        return obs, infos

    def _advance(self, actions: np.ndarray) -> _Advance:
        """Reset the arms due for a NEXT_STEP autoreset, step the others; no ``info`` yet."""
        actions = np.asarray(actions)
        if actions.dtype.kind not in "fiu":  # as the single env: complex, bool, ... refused
            actions = _as_action(actions)
        if actions.shape != (self.num_envs, 2):
            raise ValueError(f"actions must have shape ({self.num_envs}, 2), got {actions.shape}")
        envs = self.envs
        shields = self._shields
        for shield in shields:  # each arm's check_timestep(), inlined as in its step()
            if shield._opt.timestep != shield._tick:
                shield.check_timestep()
        stepping = ~self._autoreset
        reset_infos: dict[int, dict[str, Any]] = {}
        # np.count_nonzero: ndarray.any() goes through Python's reduction machinery, slower.
        if np.count_nonzero(self._autoreset):
            for i in np.flatnonzero(self._autoreset):
                _, reset_infos[i] = self._reset_env(int(i), None, None)  # obs: its row of _obs
        if any(map(_NEEDS_RESET, shields)):  # an env that diverged and was not reset
            raise RuntimeError("call reset() before step()")

        # The compiled step clips, maps and checks every arm's action, as the single env's
        # (other dtypes become float64 here, as np.asarray(actions, np.float64) converts them).
        self._act_in[:] = actions
        events = self._events
        if events[0]:
            for i in np.flatnonzero(stepping):
                action = self._act_in[i].copy()
                for event in events[i]:
                    action = event.before_step(action)
                self._act_in[i] = action
        e0 = envs[0]
        if any(map(_SENSOR_NOISE, shields)):  # the encoders' noise of this step (0: none)
            for env, s in zip(envs, stepping.tolist(), strict=True):
                if s and env.shield._sensor_noise > 0:
                    env._draw_noise()  # into its row of self._noise
        for bind_if_stale in self._bind_checks:
            bind_if_stale()
        if any(map(_GENERATES_REFERENCE, shields)):  # the reference generators run in Python
            planning = [shields[i] for i in np.flatnonzero(stepping)
                        if shields[i].servo.generates_reference]  # fmt: skip
            try:
                for shield in planning:
                    shield.plan()
            except BaseException:  # the arms planned so far have begun: all need a reset
                for shield in planning:
                    shield._stopped()
                raise
        t0 = np.array([env.data.time for env in envs]) if e0.record_substeps else None
        # Every arm's physics and servo, its rewards and info entries: one compiled call. For the
        # arms reset instead every entry is 0 (and masked out of the info, as in SyncVectorEnv).
        n = self.num_envs
        rewards, terminated, truncated = np.empty(n), np.empty(n, np.bool_), np.empty(n, np.bool_)
        fl = np.empty((len(FLOAT_INFO), n))
        ints = np.empty((len(VIOLATIONS), n), np.int64)
        flags = np.empty((len(FLAG_INFO), n), np.bool_)
        vec = np.empty((len(VEC_INFO), n, 2))
        step_batch(
            stepping, self._table, self._threads, self._stats, self._counts, self._elapsed,
            self.max_episode_steps, self._obs, self._pairs, rewards, terminated, truncated, fl,
            ints, flags, vec,
        )  # fmt: skip
        if np.count_nonzero(terminated):  # diverged: the arm must be reset
            for i in np.flatnonzero(terminated):
                shields[i]._needs_reset = True
        faults: dict[str, np.ndarray] = {}
        if events[0]:
            faults = {event.name: np.zeros(self.num_envs, np.bool_) for event in events[0]}
            for i in np.flatnonzero(stepping):
                arm = self._arm_info(fl, ints, flags, vec, int(i))  # the single env's info
                for event in reversed(events[i]):
                    faults[event.name][i] = event.after_step(arm)
        obs = self._obs.copy()
        return _Advance(obs, rewards, terminated, truncated, stepping, fl, ints, flags, vec, faults,
                        reset_infos, t0)  # fmt: skip

    @staticmethod
    def _arm_info(
        fl: np.ndarray, ints: np.ndarray, flags: np.ndarray, vec: np.ndarray, i: int
    ) -> dict[str, Any]:
        """Arm ``i``'s step info from the step's blocks, as the events' ``after_step`` gets it.

        The single env's ``info``, its keys and values, but ``substeps`` and ``faults`` (which
        an event nested inside another sees in the single env).
        """
        info: dict[str, Any] = {key: vec[row, i].copy() for key, row in _VEC._asdict().items()}
        info.update({key: float(fl[row, i]) for key, row in _FL._asdict().items()})
        info["violations"] = {key: int(ints[j, i]) for j, key in enumerate(VIOLATIONS)}
        info.update({key: bool(flags[row, i]) for key, row in _FLAG._asdict().items()})
        return info

    def _reset_done(
        self, done: np.ndarray, obs: np.ndarray
    ) -> tuple[np.ndarray, dict[int, dict[str, Any]]]:
        """Reset the arms in ``done`` now (SAME_STEP): their final observations, reset infos.

        The reset infos are per arm (``{i: info}``): the SB3 adapter keeps them as they are.
        """
        final_obs = np.full(self.num_envs, None, dtype=object)
        infos: dict[int, dict[str, Any]] = {}
        for i in np.flatnonzero(done):
            final_obs[i] = obs[i].copy()
            obs[i], infos[int(i)] = self._reset_env(int(i), None, None)
        return final_obs, infos

    def step(
        self, actions: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """Step every arm; arms whose episode ended last step are reset instead (NEXT_STEP)."""
        r = self._advance(actions)
        e0, mask = self.envs[0], r.stepping
        # Gymnasium's "_key" entries: which arms have the key. One read-only array serves them
        # all (a copy per key cost more than the rest of the info), unless the infos of arms
        # reset in this step are merged in below: Gymnasium's _add_info sets masks per key.
        shared = mask.copy()
        shared.flags.writeable = False

        def with_masks(entries: dict[str, Any]) -> dict[str, Any]:
            keys = [f"_{k}" for k in entries]
            if r.reset_infos:
                entries.update({k: mask.copy() for k in keys})
            else:
                entries.update(dict.fromkeys(keys, shared))
            return entries

        # The entries are rows of the step's own blocks (see _finish).
        vec = r.vec
        infos: dict[str, Any] = {
            **dict(zip(VEC_INFO, vec, strict=True)),
            **dict(zip(FLOAT_INFO, r.fl, strict=True)),
            "violations": with_masks(dict(zip(VIOLATIONS, r.ints, strict=True))),
            **dict(zip(FLAG_INFO, r.flags, strict=True)),
        }
        if r.faults:
            infos["faults"] = with_masks(r.faults)
        if e0.record_substeps:
            infos["substeps"] = with_masks(self._substeps(r.t0, mask, r.terminated))
        infos = with_masks(infos)
        if not np.count_nonzero(mask):  # every arm reset: only the reset infos, as SyncVectorEnv
            infos = {}
        infos = self._merge_infos(infos, r.reset_infos)

        obs, done = r.obs, r.terminated | r.truncated
        if self.metadata["autoreset_mode"] == AutoresetMode.SAME_STEP and np.count_nonzero(done):
            # Gymnasium's SAME_STEP: the final observation and info of the ended episodes go
            # to info["final_obs"] / info["final_info"], the reset ones take their place.
            final_obs, arm_infos = self._reset_done(done, obs)
            reset_infos = self._merge_infos({}, arm_infos)
            infos = {**reset_infos, "final_obs": final_obs, "_final_obs": done.copy(),
                     "final_info": infos, "_final_info": done.copy()}  # fmt: skip
        elif self.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP:
            self._autoreset = done
        return obs, r.rewards, r.terminated, r.truncated, infos

    def _substeps(
        self, t0: np.ndarray | None, mask: np.ndarray, diverged: np.ndarray
    ) -> dict[str, Any]:
        """``info["substeps"]``: the stepped arms' records, the ticks each ran (see the module).

        An arm that diverged (``diverged``: terminated, only by divergence) ran fewer ticks
        than ``n_substeps`` (``_kernels.N_DONE``); the rest of its record is the last step's.
        """
        e0 = self.envs[0]
        rec = np.array([shield._rec for shield in self._shields])
        rec[~mask] = 0.0
        dt, k = e0.model.opt.timestep, e0.n_substeps
        fields = kern.record_fields(2)
        if np.count_nonzero(diverged):
            ticks = self._stats[:, STATS.n_done].astype(np.int64)
            ran = np.unique(ticks[mask])
            if len(ran) > 1:  # rows of different lengths: one object array per key
                sub: dict[str, Any] = {key: np.full(self.num_envs, None, dtype=object)
                                       for key in ("time", *fields)}  # fmt: skip
                for i in np.flatnonzero(mask):
                    n = ticks[i]
                    sub["time"][i] = t0[i] + dt * np.arange(n)  # as the single env's
                    for key, cols in fields.items():
                        sub[key][i] = rec[i, :n, cols].copy()
                return sub
            k = int(ran[0])
        time = t0[:, None] + dt * np.arange(k)
        time[~mask] = 0.0
        sub = {"time": time}
        for key, cols in fields.items():
            sub[key] = np.ascontiguousarray(rec[:, :k, cols])
        return sub

    def render(self) -> tuple[np.ndarray | None, ...]:
        """One frame per arm of its current state (``render_mode="rgb_array"``).

        As ``SyncVectorEnv``: without a render mode every arm warns and gives ``None``.
        """
        return tuple(env.render() for env in self.envs)

    def close_extras(self, **kwargs: Any) -> None:
        """Close the arms."""
        for env in self.envs:
            env.close()


__all__ = ["VBPSMCArmVectorEnv"]
