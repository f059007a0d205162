"""Speed of the 1 kHz servo loop relative to raw MuJoCo physics.

``python -m vbpsmc_gym.bench`` times, in one run on the same model:

1. ``env.step`` of ``VBPSMCArm-v0`` (``n_substeps`` servo ticks) against raw
   ``mujoco.mj_step(model, data, nstep=n_substeps)``, for every servo and space: the env
   itself, the env reset by hand every 200 steps (as the time limit does), and the env made by
   ``gym.make`` (its wrappers, and the time limit's resets);
2. the same for 10, 20 and 50 substeps per step (``control_dt`` 0.01, 0.02, 0.05 s);
3. the native vector env of N = 1, 4, 16, 64 arms (time per arm and step) against MuJoCo's
   multithreaded ``mujoco.batch.Batch`` stepping the same N arms (``nstep=20``);
4. where a single env's step goes beyond the physics: the compiled step with MuJoCo's
   ``mj_step1``/``mj_step2`` swapped for an empty function (the servo and its bookkeeping), and
   ``env.step`` against the compiled step alone (the Python side);
5. the baselines (``pid_sat``, ``slew_pid``, ``cascade``, ``otg_pid``) in task space as in 1.,
   and what ``otg_pid``'s reference generator costs: its Python plan of a step's ticks
   (Ruckig), timed alone on a new command every step;
6. Gymnasium's Reacher-v5 and Pusher-v5 behind the servo (``VBPSMCReacher-v0``,
   ``VBPSMCPusher-v0``: :class:`~vbpsmc_gym.wrappers.ServoShield`, VB-PSMC) against raw
   ``mj_step(nstep=dt/0.001)`` of the same re-timed model, from the state the env reached;
7. VB-PSMC again without MuJoCo's profiling timers, and then also with
   ``skip_parked_collisions`` (as ``train/ppo.py`` runs it), its raw physics likewise (without
   collision detection, and without the constraint stage, which the env skips while no joint
   is at a limit: the bench's trajectories reach none): what the skipped stages save of the
   physics.

Raw physics is timed twice. The issue's baseline steps the arm from its ``home`` keyframe with
zero torque: the arm rests there, and MuJoCo's cost depends on the configuration (a resting
arm at ``home`` is 4-7% cheaper per step than the states an episode visits). The second
baseline, ``same trajectory``, replays the env's own trajectory in raw MuJoCo: the torques the
servo applied at every tick, recorded, then fed to ``mujoco.rollout`` from the same initial
state (the replay reproduces the env's states bit for bit, which the tests check). Its ratio
is what the servo and the environment add to the physics they run.

Timings are the best of ``--repeats`` rounds, each timing a block of ``--steps`` env steps,
then the same physics raw, in turn (so that both see the same machine conditions); ``--json``
writes every row.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np
from mujoco import rollout

from vbpsmc_gym import MAX_EPISODE_STEPS as EPISODE
from vbpsmc_gym import set_mujoco_timers  # (the import registers the env)
from vbpsmc_gym.envs import VBPSMCArmEnv
from vbpsmc_gym.envs.arm import SPACES
from vbpsmc_gym.servos import SERVOS

STATE = mujoco.mjtState.mjSTATE_FULLPHYSICS


def _actions(n_envs: int | None = None) -> np.ndarray:
    """50 random actions (per arm); the benchmark holds each for 25 env steps (0.5 s)."""
    shape = (50, 2) if n_envs is None else (50, n_envs, 2)
    return np.random.default_rng(0).uniform(-1, 1, shape).astype(np.float32)


def _schedule(steps: int, n_envs: int | None = None) -> np.ndarray:
    return _actions(n_envs)[(np.arange(steps) // 25) % 50]


def _env_runner(stepper: gym.Env, reset_every: int | None = None):
    """A callable stepping ``stepper`` ``n`` times on the action schedule, resetting when done.

    ``reset_every``: also reset after every this many steps (counted over the calls), as a
    time limit does.
    """
    actions = _actions()
    count = [0]

    def run(n: int) -> None:
        for i in range(n):
            _, _, term, trunc, _ = stepper.step(actions[(i // 25) % 50])
            count[0] += 1
            if term or trunc or (reset_every and count[0] % reset_every == 0):
                stepper.reset()

    return run


def record_trajectory(
    envs: list[VBPSMCArmEnv], steps: int, seed: int = 0, episode_steps: int | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Run ``envs`` (with ``record_substeps``) on the schedule; their initial states and torques.

    Args:
        envs: The envs, reset with ``seed + i`` first.
        steps: Env steps per env.
        seed: Seed of the first env.
        episode_steps: Reset every this many steps (a time limit), each episode a trajectory of
            its own from its reset state (``None``: one episode of ``steps``).

    Returns:
        Initial full-physics states ``(M, nstate)`` and the torque applied at every tick
        ``(M, L * n_substeps, nu)`` of the ``M`` episodes of ``L`` steps, ready for
        ``mujoco.rollout``.
    """
    length = steps if episode_steps is None else min(episode_steps, steps)
    actions = _schedule(steps, len(envs))
    states, controls = [], []
    for i, env in enumerate(envs):
        env.record_substeps = True
        env.reset(seed=seed + i)
        for start in range(0, steps - length + 1, length):
            state = np.zeros(mujoco.mj_stateSize(env.model, STATE))
            mujoco.mj_getState(env.model, env.data, state, STATE)
            torques = []
            for k in range(start, start + length):
                *_, info = env.step(actions[k, i])
                torques.append(info["substeps"]["torque"])
            states.append(state)
            controls.append(np.concatenate(torques))
            env.reset()  # the next episode (as the time limit's reset)
    return np.array(states), np.array(controls)


def replay(model: mujoco.MjModel, states: np.ndarray, controls: np.ndarray, threads: int = 1):
    """A callable replaying the recorded trajectories in raw MuJoCo (``mujoco.rollout``)."""
    datas = [mujoco.MjData(model) for _ in range(threads)]
    n, k = controls.shape[:2]
    out_state = np.zeros((n, k, states.shape[1]))
    out_sensor = np.zeros((n, k, model.nsensordata))

    def run() -> None:
        rollout.rollout(model, datas if threads > 1 else datas[0], states, controls,
                        state=out_state, sensordata=out_sensor)  # fmt: skip

    return run


def _ratio_cells(r: dict[str, float], raw_width: int = 9) -> str:
    """A row's ``env.step``, raw physics and same-trajectory times [µs] and their ratios."""
    return (f"{r['env_step_us']:7.1f}us {r['raw_mj_step_us']:{raw_width}.1f}us "
            f"{r['ratio']:6.2f} {r['raw_same_trajectory_us']:8.1f}us "
            f"{r['ratio_same_trajectory']:6.2f}")  # fmt: skip


def _interleaved(blocks: list, repeats: int) -> list[float]:
    """The best time of each block over ``repeats`` rounds that run every block in turn.

    Interleaving gives the env and its raw baseline the same machine conditions (on a shared
    virtual machine, noise comes in bursts); the best of the rounds filters the noise out.
    """
    best = [np.inf] * len(blocks)
    for _ in range(repeats):
        for k, block in enumerate(blocks):
            start = time.perf_counter()
            block()
            best[k] = min(best[k], time.perf_counter() - start)
    return best


def _row(t_env: float, t_raw: float, t_traj: float) -> dict[str, float]:
    return {"env_step_us": t_env * 1e6, "raw_mj_step_us": t_raw * 1e6, "ratio": t_env / t_raw,
            "raw_same_trajectory_us": t_traj * 1e6,
            "ratio_same_trajectory": t_env / t_traj}  # fmt: skip


def measure(
    servo: str,
    space: str,
    steps: int = 2000,
    repeats: int = 5,
    wrapped: bool = False,
    reset_every: int | None = None,
    control_dt: float = 0.02,
    skip_parked_collisions: bool = False,
) -> dict[str, float]:
    """Time one configuration; returns seconds per step and the ratios to raw physics.

    Raw physics is ``mj_step(nstep=n_substeps)`` from ``home`` and the replay of the env's
    own trajectory, both on the env's model (with collision detection and the constraint stage
    off, too, where ``skip_parked_collisions`` turns them off); ``wrapped`` times the env made
    by ``gym.make``, with its wrappers; ``reset_every`` resets the unwrapped env by hand after
    that many steps (the time limit's resets without the wrappers).
    """
    kwargs = {"servo": servo, "space": space, "control_dt": control_dt,
              "skip_parked_collisions": skip_parked_collisions}  # fmt: skip
    env = gym.make("VBPSMCArm-v0", **kwargs) if wrapped else None
    base = env.unwrapped if env is not None else VBPSMCArmEnv(**kwargs)
    stepper = env if env is not None else base
    stepper.reset(seed=0)
    run_env = _env_runner(stepper, reset_every)

    model = base.model
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, 0)
    nsub = base.n_substeps

    # The env turns the constraint stage back on after every step; raw physics skips it too.
    skipped = int(mujoco.mjtDisableBit.mjDSBL_CONSTRAINT) if skip_parked_collisions else 0

    def without_constraints(run):
        def timed(*args: int) -> None:
            flags = model.opt.disableflags
            model.opt.disableflags = flags | skipped
            try:
                run(*args)
            finally:
                model.opt.disableflags = flags

        return timed

    @without_constraints
    def run_raw(n: int) -> None:
        for _ in range(n):
            mujoco.mj_step(model, data, nstep=nsub)

    run_env(200)  # warm-up: numba kernels loaded, caches hot
    run_raw(200)
    # The env's trajectory replayed raw; through gym.make with the TimeLimit's resets, as the
    # wrapped env runs (each episode from its reset state).
    episode = env.spec.max_episode_steps if env is not None and env.spec is not None else None
    episode = reset_every or episode
    states, controls = record_trajectory([VBPSMCArmEnv(**kwargs)], steps, episode_steps=episode)
    blocks = [lambda: run_env(steps), lambda: run_raw(steps),
              without_constraints(replay(model, states, controls))]  # fmt: skip
    return _row(*(t / steps for t in _interleaved(blocks, repeats)))


def measure_substeps(nsub: int, steps: int, repeats: int) -> dict[str, float]:
    """VB-PSMC in task space with ``nsub`` ticks per env step, against ``mj_step(nstep=nsub)``."""
    return measure("vbpsmc", "task", steps, repeats, control_dt=nsub * 0.001)


def measure_vector(n_envs: int, steps: int, repeats: int) -> dict[str, float]:
    """The native vector env of ``n_envs`` arms against ``mujoco.batch.Batch`` (per arm)."""
    from mujoco import batch

    from vbpsmc_gym.envs.vector import VBPSMCArmVectorEnv

    venv = VBPSMCArmVectorEnv(n_envs)
    venv.reset(seed=0)
    actions = _actions(n_envs)

    def run_env(n: int) -> None:
        for i in range(n):
            venv.step(actions[(i // 25) % 50])

    model = venv.envs[0].model
    b = batch.Batch(model, nsim=n_envs)
    b.reset(keyframe=0)

    def run_raw(n: int) -> None:
        for _ in range(n):
            b.step(nstep=20)

    run_env(50)
    run_raw(50)
    # The same arms' trajectories (as single envs, without the time limit's resets) replayed
    # by mujoco.rollout on as many threads as the vector env uses.
    import numba

    arms = [VBPSMCArmEnv() for _ in range(n_envs)]
    states, controls = record_trajectory(arms, steps)
    threads = min(n_envs, numba.config.NUMBA_NUM_THREADS)
    blocks = [lambda: run_env(steps), lambda: run_raw(steps),
              replay(model, states, controls, threads)]  # fmt: skip
    t_env, t_raw, t_traj = (t / steps / n_envs for t in _interleaved(blocks, repeats))
    return {"env_step_us_per_arm": t_env * 1e6, "batch_step_us_per_arm": t_raw * 1e6,
            "ratio": t_env / t_raw, "raw_same_trajectory_us_per_arm": t_traj * 1e6,
            "ratio_same_trajectory": t_env / t_traj}  # fmt: skip


def measure_generator(steps: int, repeats: int, nsub: int = 20) -> dict[str, float]:
    """``otg_pid``'s plan of ``nsub`` ticks (Ruckig, in Python), a new command every step.

    Where the command changes Ruckig plans a trajectory (``calculate``); every tick samples it.
    """
    from vbpsmc_gym.layouts import REF

    servo = SERVOS["otg_pid"](V=0.25, A=1.25, J=62.5)
    servo.reset(np.zeros(2))
    commands = np.random.default_rng(0).uniform(-0.3, 0.3, (steps, 2))
    out = np.empty((nsub, len(REF), 2))

    def run(n: int) -> None:
        for i in range(n):
            servo.plan(commands[i % steps], out)

    run(50)
    (t,) = _interleaved([lambda: run(steps)], repeats)
    return {"plan_per_step_us": t / steps * 1e6, "plan_per_tick_us": t / steps / nsub * 1e6}


def _servo_shield(env_id: str, **kwargs: Any) -> Any:
    """The ``ServoShield`` of a registered shielded env, below ``gym.make``'s wrappers."""
    shielded = gym.make(env_id, **kwargs).env
    while not hasattr(shielded, "shield"):
        shielded = shielded.env
    return shielded


def measure_peer(env_id: str, steps: int, repeats: int) -> dict[str, float]:
    """A shielded Gymnasium env's ``step`` (the wrapper itself) against its raw physics.

    Raw physics twice, on the same re-timed model: ``mj_step(nstep=frame_skip)`` from the
    peer's initial state with zero controls, and the env's own trajectory replayed
    (``mujoco.rollout`` of the controls it applied, from the same reset state).
    """
    shielded = _servo_shield(env_id)
    actions = np.random.default_rng(0).uniform(-1, 1, (50, *shielded.action_space.shape))

    def run_env(n: int) -> None:
        for i in range(n):
            shielded.step(actions[(i // 25) % 50])

    shielded.reset(seed=0)
    run_env(200)
    base = shielded.unwrapped
    model, nsub = base.model, base.frame_skip
    recorder = _servo_shield(env_id, record_substeps=True)
    recorder.reset(seed=0)
    state = np.zeros(mujoco.mj_stateSize(model, STATE))
    mujoco.mj_getState(recorder.unwrapped.model, recorder.unwrapped.data, state, STATE)
    gear = model.actuator_gear[:, 0]
    controls = [recorder.step(actions[(i // 25) % 50])[4]["substeps"]["torque"] / gear
                for i in range(steps)]  # fmt: skip
    data = mujoco.MjData(model)
    mujoco.mj_setState(model, data, state, STATE)

    def run_raw(n: int) -> None:
        for _ in range(n):
            mujoco.mj_step(model, data, nstep=nsub)

    # The peer's own step, unshielded, on the same re-timed model: what its observation,
    # reward and Gymnasium's step cost without any servo.
    from vbpsmc_gym.servo_shield import TICK

    own = gym.make(_PEERS[env_id]).unwrapped
    own.model.opt.timestep, own.model.opt.integrator = TICK, model.opt.integrator
    own.frame_skip = nsub
    own.reset(seed=0)
    torques = np.clip(actions, -1, 1)

    def run_own(n: int) -> None:
        for i in range(n):
            own.step(torques[(i // 25) % 50])

    blocks = [lambda: run_env(steps), lambda: run_raw(steps),
              replay(model, state[None], np.concatenate(controls)[None]),
              lambda: run_own(steps)]  # fmt: skip
    t_env, t_raw, t_traj, t_own = (t / steps for t in _interleaved(blocks, repeats))
    return {**_row(t_env, t_raw, t_traj), "peer_step_us": t_own * 1e6,
            "peer_ratio": t_own / t_raw}  # fmt: skip


#: The Gymnasium env behind each shielded id.
_PEERS = {"VBPSMCReacher-v0": "Reacher-v5", "VBPSMCPusher-v0": "Pusher-v5"}


def measure_breakdown(servo: str, space: str, steps: int, repeats: int) -> dict[str, float]:
    """The parts of one env step beyond the physics, in seconds per step.

    ``compiled_step``: the env's compiled step (``_kernels.run_row``), physics included;
    ``servo_and_bookkeeping``: the same call with MuJoCo's two step functions replaced by an
    empty one (the servo law, torques, safety statistics, action and observation, 20 ticks);
    ``python``: ``env.step`` minus ``compiled_step`` (checks, rewards, the ``info`` dict).
    """
    from numba import cfunc, types

    from vbpsmc_gym.envs import _kernels as kern
    from vbpsmc_gym.layouts import CTX

    @cfunc(types.void(types.voidptr, types.voidptr))
    def no_physics(m, d):  # pragma: no cover - compiled
        pass

    # Three envs, one per block, so that the physics-less calls (after which the servo's state
    # no longer matches the arm's) do not disturb the others.
    envs = [VBPSMCArmEnv(servo=servo, space=space) for _ in range(3)]
    for env in envs:
        env.reset(seed=0)
    stepper, fused, empty = envs
    empty.shield._ctx[CTX.fn_step1] = empty.shield._ctx[CTX.fn_step2] = no_physics.address
    run_env = _env_runner(stepper)
    actions = _actions()

    def run_row(env: VBPSMCArmEnv, n: int) -> None:
        for i in range(n):
            env._act_in[:] = actions[(i // 25) % 50]
            kern.run_row(env.shield._ctx)  # the compiled step's one argument, see _kernels.run_row

    run_env(200)
    run_row(empty, 200)
    blocks = [lambda: run_env(steps), lambda: run_row(fused, steps), lambda: run_row(empty, steps)]
    t_env, t_row, t_empty = (t / steps for t in _interleaved(blocks, repeats))
    return {"env_step_us": t_env * 1e6, "compiled_step_us": t_row * 1e6,
            "servo_and_bookkeeping_us": t_empty * 1e6,
            "python_us": (t_env - t_row) * 1e6}  # fmt: skip


def main(argv: list[str] | None = None) -> None:
    """Print (and optionally save) the table of env-step / raw-physics ratios."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=2000, help="env steps per timing block")
    parser.add_argument("--repeats", type=int, default=7, help="timing rounds (best is kept)")
    parser.add_argument(
        "--servos", nargs="+", default=["vbpsmc", "psmc", "pid"], choices=list(SERVOS)
    )
    parser.add_argument(
        "--baselines", nargs="*", default=["pid_sat", "slew_pid", "cascade", "otg_pid"],
        choices=list(SERVOS), help="servos of table 5 (task space, the env itself)",
    )  # fmt: skip
    parser.add_argument(
        "--peers", nargs="*", default=["VBPSMCReacher-v0", "VBPSMCPusher-v0"],
        choices=["VBPSMCReacher-v0", "VBPSMCPusher-v0"], help="shielded Gymnasium envs (6.)",
    )  # fmt: skip
    parser.add_argument("--spaces", nargs="+", default=["task", "joint"], choices=list(SPACES))
    parser.add_argument("--substeps", nargs="+", type=int, default=[10, 20, 50])
    parser.add_argument("--num-envs", nargs="+", type=int, default=[1, 4, 16, 64])
    parser.add_argument("--json", type=Path, default=None, help="write the results here")
    args = parser.parse_args(argv)
    for name in ("steps", "repeats"):
        if getattr(args, name) < 1:
            parser.error(f"--{name} must be a positive integer")
    for name in ("substeps", "num_envs"):
        if min(getattr(args, name)) < 1:
            parser.error(f"--{name.replace('_', '-')} must be positive integers")

    rows = []
    print(f"{'servo':8} {'space':6} {'env':>5} {'env.step':>9} {'mj_step x20':>11} {'ratio':>6}"
          f" {'same traj.':>10} {'ratio':>6}")  # fmt: skip
    for space in args.spaces:
        for servo in args.servos:
            for label, wrapped, every in (("raw", False, None), ("reset", False, EPISODE),
                                          ("make", True, None)):  # fmt: skip
                r = measure(servo, space, args.steps, args.repeats, wrapped, every)
                rows.append({"table": "single", "servo": servo, "space": space, "env": label,
                             **r})  # fmt: skip
                print(f"{servo:8} {space:6} {label:>5} {_ratio_cells(r)}")
    print(
        f"raw = VBPSMCArmEnv.step; reset = the same, reset every {EPISODE} steps (as the time "
        "limit does); make = gym.make(...)\nwith Gymnasium's TimeLimit, OrderEnforcing and "
        "PassiveEnvChecker wrappers.\nmj_step x20: from the home keyframe; "
        "same traj.: mujoco.rollout replaying the env's own trajectory (its torques)."
    )
    print(f"\n{'substeps':>8} {'env.step':>9} {'mj_step xN':>10} {'ratio':>6} {'same traj.':>10}"
          f" {'ratio':>6}  (vbpsmc, task)")  # fmt: skip
    for nsub in args.substeps:
        r = measure_substeps(nsub, args.steps, args.repeats)
        rows.append({"table": "substeps", "substeps": nsub, **r})
        print(f"{nsub:8d} {_ratio_cells(r, raw_width=8)}")
    print(f"\n{'N arms':>6} {'vector env':>11} {'Batch x20':>10} {'ratio':>6} {'same traj.':>10}"
          f" {'ratio':>6}  (per arm and step)")  # fmt: skip
    for n_envs in args.num_envs:
        r = measure_vector(n_envs, max(20, args.steps // n_envs), args.repeats)
        rows.append({"table": "vector", "num_envs": n_envs, **r})
        print(f"{n_envs:6d} {r['env_step_us_per_arm']:9.1f}us "
              f"{r['batch_step_us_per_arm']:8.1f}us {r['ratio']:6.2f} "
              f"{r['raw_same_trajectory_us_per_arm']:8.1f}us "
              f"{r['ratio_same_trajectory']:6.2f}")  # fmt: skip
    print(
        "Batch x20: mujoco.batch.Batch from the home keyframe on all cores; same traj.: "
        "mujoco.rollout of the arms' trajectories on as many threads as the vector env."
    )
    if args.baselines:
        print(f"\n{'servo':8} {'env.step':>9} {'mj_step x20':>11} {'ratio':>6} {'same traj.':>10}"
              f" {'ratio':>6}  (the baselines, task space)")  # fmt: skip
    for servo in args.baselines:
        r = measure(servo, "task", args.steps, args.repeats)
        rows.append({"table": "baselines", "servo": servo, "space": "task", **r})
        print(f"{servo:8} {_ratio_cells(r)}")
    if "otg_pid" in args.baselines:
        r = measure_generator(args.steps, args.repeats)
        rows.append({"table": "generator", "servo": "otg_pid", **r})
        print(
            f"otg_pid's reference generator alone (Ruckig, in Python): "
            f"{r['plan_per_step_us']:.1f}us a step, {r['plan_per_tick_us']:.2f}us a tick"
        )
    if args.peers:
        print(f"\n{'env':18} {'env.step':>9} {'mj_step xN':>10} {'ratio':>6} {'same traj.':>10}"
              f" {'ratio':>6} {'peer.step':>9} {'ratio':>6}  (ServoShield, VB-PSMC, joint space;"
              " N = dt/0.001)")  # fmt: skip
    for env_id in args.peers:
        r = measure_peer(env_id, args.steps, args.repeats)
        rows.append({"table": "peers", "env_id": env_id, **r})
        print(f"{env_id:18} {_ratio_cells(r, raw_width=8)} {r['peer_step_us']:7.1f}us "
              f"{r['peer_ratio']:6.2f}")  # fmt: skip
    if args.peers:
        print("peer.step: the Gymnasium env's own step, unshielded, re-timed alike (its "
              "observation, reward and step without a servo); ratios to mj_step xN")  # fmt: skip
    print(f"\nWhere env.step goes beyond the physics:\n{'servo':8} {'space':6} {'env.step':>9} "
          f"{'compiled':>9} {'of which servo+bookkeeping':>26} {'Python':>7}")  # fmt: skip
    for space in args.spaces:
        # A servo with a reference generator plans in Python before the compiled call: its
        # share is table 5's.
        for servo in (s for s in args.servos if not SERVOS[s].generates_reference):
            r = measure_breakdown(servo, space, args.steps, args.repeats)
            rows.append({"table": "breakdown", "servo": servo, "space": space, **r})
            print(f"{servo:8} {space:6} {r['env_step_us']:7.1f}us {r['compiled_step_us']:7.1f}us "
                  f"{r['servo_and_bookkeeping_us']:24.1f}us {r['python_us']:5.1f}us")  # fmt: skip
    print(
        "compiled: the env's one compiled call per step (physics included); servo+bookkeeping:"
        " that call with mj_step1/mj_step2\nreplaced by an empty function; Python: env.step "
        "minus the compiled call."
    )
    # MuJoCo's profiling timers cost the same in the env and in raw physics; without them both
    # get faster by the same absolute amount (see vbpsmc_gym.set_mujoco_timers).
    print(f"\nWithout MuJoCo's profiling timers (vbpsmc_gym.set_mujoco_timers(False), raw "
          f"physics likewise):\n{'space':6} {'env.step':>9} {'mj_step x20':>11} {'ratio':>6} "
          f"{'same traj.':>10} {'ratio':>6}  (vbpsmc)")  # fmt: skip
    was_on = set_mujoco_timers(False)
    raw_full: dict[str, float] = {}  # raw mj_step with collision detection, by space
    try:
        for table, skip in (("no_timers", False), ("no_timers_skip_parked", True)):
            if skip:
                print(f"and with skip_parked_collisions=True (raw physics likewise without "
                      f"collision detection and constraint stage; saved: raw physics with them / "
                      f"without):\n"
                      f"{'space':6} {'env.step':>9} {'mj_step x20':>11} {'ratio':>6} "
                      f"{'same traj.':>10} {'ratio':>6} {'saved':>6}  (vbpsmc)")  # fmt: skip
            for space in args.spaces:
                r = measure("vbpsmc", space, args.steps, args.repeats,
                            skip_parked_collisions=skip)  # fmt: skip
                if skip:
                    r["physics_saved"] = 1.0 - r["raw_mj_step_us"] / raw_full[space]
                else:
                    raw_full[space] = r["raw_mj_step_us"]
                rows.append({"table": table, "servo": "vbpsmc", "space": space, **r})
                saved = f" {r['physics_saved']:6.1%}" if skip else ""
                print(f"{space:6} {_ratio_cells(r)}{saved}")
    finally:
        set_mujoco_timers(was_on)
    if args.json is not None:
        args.json.write_text(json.dumps(rows, indent=2))


if __name__ == "__main__":
    main()
