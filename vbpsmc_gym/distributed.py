"""Where a sweep's tasks run: this machine's process pool, or a Ray cluster.

A sweep here is a list of independent tasks (the comparison's batches of paired episodes,
``train/sweep.py``'s training runs), each a call of a module-level function on picklable
arguments. :func:`run_tasks` runs them on a :class:`Backend` and yields each
:class:`Outcome` as it completes; the callers put the results in the order of the tasks, so
the outputs do not depend on the backend or on which task finished first.

* ``local``: a ``spawn`` process pool of ``workers // num_cpus`` processes, or this process
  alone for one worker.
* ``ray``: one Ray task per task, with ``num_cpus`` reserved for it, so that a cluster packs
  them by the cores they use. Without an address, Ray starts a local instance of
  ``workers`` CPUs for the sweep and stops it after; with one (``host:port`` of a running
  head, or ``auto``), it joins that cluster and leaves it running. Ray's token
  authentication stays as the cluster has it (on by default since Ray 2.61): a client finds
  the token where Ray looks for it (``RAY_AUTH_TOKEN``, the file ``RAY_AUTH_TOKEN_PATH``,
  ``~/.ray/auth_token``); ``docs/distributed.md`` says how the nodes share it.

Ray is an optional dependency (``pip install vbpsmc-gym[ray]``), imported only when the
``ray`` backend runs: importing :mod:`vbpsmc_gym` never imports it.

Example:
    >>> from vbpsmc_gym.distributed import Backend, run_tasks
    >>> outcomes = run_tasks(abs, [(-1,), (2,)], Backend("local", workers=1))
    >>> sorted((o.index, o.result) for o in outcomes)
    [(0, 1), (1, 2)]
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import importlib.util
import multiprocessing as mp
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
import warnings
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

#: The backends :func:`run_tasks` knows.
BACKENDS = ("local", "ray")


@dataclass(frozen=True)
class Backend:
    """Where tasks run.

    Attributes:
        name: ``local`` or ``ray`` (:data:`BACKENDS`).
        workers: CPUs of this machine for the tasks: of the local pool, or of the local Ray
            instance started when ``ray_address`` is None (a cluster has its own).
        ray_address: a running Ray cluster to join (``host:port`` of its head, or ``auto``);
            None: start a local instance (``ray`` only).
    """

    name: str = "local"
    workers: int = 1
    ray_address: str | None = None

    def __post_init__(self) -> None:
        if self.name not in BACKENDS:
            raise ValueError(f"unknown backend {self.name!r}: one of {BACKENDS}")
        _check_count("workers", self.workers)
        if self.ray_address is not None and self.name != "ray":
            raise ValueError("ray_address is for the ray backend")


def _check_count(name: str, value: Any) -> None:
    """A ``ValueError`` unless ``value`` is a positive integer (``True`` is not one)."""
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise ValueError(f"{name} must be a positive integer, got {value!r}")


@dataclass(frozen=True)
class Outcome:
    """A finished task: its index in the list of tasks, its result or the error it raised."""

    index: int
    result: Any = None
    error: BaseException | None = None


@contextlib.contextmanager
def pinned_threads(num_cpus: int, torch_too: bool = False) -> Iterator[None]:
    """Limit this process's numba (and torch) threads to a task's ``num_cpus``, then restore.

    A task then uses the cores it reserved, and its result does not depend on how many cores
    its machine has (torch's reductions split their work by thread count). ``torch_too``:
    for tasks that use torch (importing it costs a process more than a second, so the others
    leave it alone).
    """
    import numba

    numba_threads = numba.get_num_threads()
    numba.set_num_threads(max(1, min(num_cpus, numba.config.NUMBA_NUM_THREADS)))
    torch = None
    if torch_too:
        import torch

        torch_threads = torch.get_num_threads()
        torch.set_num_threads(num_cpus)
    try:
        yield
    finally:
        numba.set_num_threads(numba_threads)
        if torch is not None:
            torch.set_num_threads(torch_threads)


def _call(fn: Callable[..., Any], args: tuple[Any, ...], num_cpus: int, torch_too: bool) -> Any:
    """One task, its threads pinned (in this process, a pool process or a Ray worker).

    A task that exits (argparse's errors do) fails like one that raises: the pool process or
    Ray worker lives on, and Ray does not retry it as a crashed worker.
    """
    with pinned_threads(num_cpus, torch_too):
        try:
            return fn(*args)
        except SystemExit as exit_:
            raise RuntimeError(f"the task exited with status {exit_.code}") from None


def load_script(path: str | Path) -> Any:
    """The Python file ``path`` as a module ``vbpsmc_train_{stem}``, loaded once per process.

    As ``train/`` loads its scripts (``ppo_lagrangian.py``'s ``Args`` subclasses
    ``ppo.py``'s, which must then be one class).
    """
    name = f"vbpsmc_train_{Path(path).stem}"
    if name not in sys.modules:
        spec = importlib.util.spec_from_file_location(name, path)
        if spec is None or spec.loader is None:
            raise ImportError(f"cannot load {path}")
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module
        spec.loader.exec_module(module)
    return sys.modules[name]


def call_script(path: str, function: str, *args: Any) -> Any:
    """``function(*args)`` of the Python file ``path`` (:func:`load_script`).

    The task of a script outside the package (``train/sweep.py``): a pool process or Ray
    worker imports this function by name and loads the script itself, whether the driver ran
    the script or imported it. The arguments must then be plain data (no classes of the
    script).
    """
    return getattr(load_script(path), function)(*args)


def run_tasks(
    fn: Callable[..., Any],
    tasks: Sequence[tuple[Any, ...]],
    backend: Backend,
    num_cpus: int = 1,
    fresh_process: bool = False,
    capture_errors: bool = False,
    uses_torch: bool = False,
) -> Iterator[Outcome]:
    """``fn(*task)`` for every task on ``backend``, yielding each outcome as it completes.

    Args:
        fn: a module-level function (a pool process or Ray worker imports it by name).
        tasks: the argument tuples, one per task.
        backend: where to run them.
        num_cpus: cores each task uses (its threads are pinned to it) and reserves on Ray.
        fresh_process: one process per task (long tasks, e.g. training runs, that should
            not share a process's state); else processes take one task after another.
        capture_errors: yield a task's exception in its outcome and go on with the others;
            else the first error is raised (after the pool stops).
        uses_torch: the tasks use torch: its threads are pinned too.

    Yields:
        One :class:`Outcome` per task, in the order they finish.
    """
    _check_count("num_cpus", num_cpus)
    batch = _Batch(fn, tuple(tasks), num_cpus, fresh_process, uses_torch)
    runner = (_ray_tasks if backend.name == "ray" else _local_tasks)(batch, backend)
    try:  # closed on every exit (an error, an interrupt, a caller that stops): no task starts
        for outcome in runner:
            if outcome.error is not None and not capture_errors:
                raise outcome.error
            yield outcome
    finally:
        runner.close()


@dataclass(frozen=True)
class _Batch:
    """The tasks of one :func:`run_tasks` call and how each runs."""

    fn: Callable[..., Any]
    tasks: tuple[tuple[Any, ...], ...]
    num_cpus: int
    fresh_process: bool
    uses_torch: bool

    def calls(self) -> Iterator[tuple[int, tuple[Any, ...]]]:
        """Each task's index and the arguments of :func:`_call` for it."""
        for i, args in enumerate(self.tasks):
            yield i, (self.fn, args, self.num_cpus, self.uses_torch)


def _local_tasks(batch: _Batch, backend: Backend) -> Iterator[Outcome]:
    processes = min(len(batch.tasks), max(1, backend.workers // batch.num_cpus))
    if processes <= 1:  # this process (no pool: a traceback to the point, a debugger works)
        for i, call in batch.calls():
            try:
                yield Outcome(i, _call(*call))
            except Exception as err:  # handed to the caller
                yield Outcome(i, error=err)
        return
    # spawn: safe with torch (SB3 policies) and independent of what the parent imported.
    # A fresh process per task is a pool of one per task: a worker killed (out of memory,
    # say) then fails its own task only, and this works on every Python (no
    # max_tasks_per_child before 3.11).
    spawn = mp.get_context("spawn")
    shared = None if batch.fresh_process else cf.ProcessPoolExecutor(processes, spawn)
    calls = batch.calls()
    running: dict[cf.Future, tuple[int, cf.ProcessPoolExecutor]] = {}

    def submit() -> None:  # the next task, if any: at most `processes` run or wait at once
        for i, call in calls:
            pool = shared or cf.ProcessPoolExecutor(1, spawn)
            running[pool.submit(_call, *call)] = (i, pool)
            return

    try:
        for _ in range(processes):
            submit()
        while running:
            done, _ = cf.wait(running, return_when=cf.FIRST_COMPLETED)
            for fut in done:
                i, pool = running.pop(fut)
                if pool is not shared:
                    pool.shutdown()
                err = fut.exception()
                yield Outcome(i, None if err else fut.result(), err)
                submit()  # (after the caller has it: one that stops on an error starts none)
    finally:  # an interrupt or an error: stop the workers, start nothing more
        for pool in {*(pool for _, pool in running.values()), *([shared] if shared else [])}:
            _stop(pool)


def _stop(pool: cf.ProcessPoolExecutor) -> None:
    """Shut ``pool`` down now: its queued tasks cancelled, its running ones ended."""
    processes = list(getattr(pool, "_processes", {}).values())  # (no public handle on them)
    pool.shutdown(wait=False, cancel_futures=True)
    for process in processes:
        process.terminate()
    for process in processes:
        process.join(timeout=10)


def _ray_tasks(batch: _Batch, backend: Backend) -> Iterator[Outcome]:
    try:
        import ray
    except ImportError as err:
        raise RuntimeError("the ray backend needs Ray: pip install 'vbpsmc-gym[ray]'") from err
    started = not ray.is_initialized()
    if started:
        # The workers inherit this process's environment (MUJOCO_GL, numba's cache folder).
        init: dict[str, Any] = {"include_dashboard": False, "configure_logging": False,
                                "runtime_env": {"env_vars": _worker_env()}}  # fmt: skip
        if backend.ray_address is not None:
            init["address"] = backend.ray_address
        elif batch.num_cpus > backend.workers:
            raise ValueError(
                f"a task needs {batch.num_cpus} CPUs, more than the local instance's "
                f"{backend.workers} (workers): it would wait forever"
            )
        else:  # a new instance, even beside a running cluster, reached at 127.0.0.1 only
            init.update(address="local", num_cpus=backend.workers, _node_ip_address="127.0.0.1")
        ray.init(**init)
    else:
        warnings.warn(
            "Ray is initialised in this process already: its cluster runs the tasks "
            f"(ray_address={backend.ray_address!r} and workers={backend.workers} are not used)",
            stacklevel=3,
        )
    try:
        _check_feasible(ray, batch.num_cpus)
        calls = 1 if batch.fresh_process else 0  # (0: a worker takes any number of tasks)
        remote = ray.remote(num_cpus=batch.num_cpus, max_calls=calls)(_call)
        pending = {remote.remote(*call): i for i, call in batch.calls()}
        try:
            while pending:
                done, _ = ray.wait(list(pending), num_returns=1)
                i = pending.pop(done[0])
                try:
                    yield Outcome(i, ray.get(done[0]))
                except ray.exceptions.RayTaskError as err:
                    yield Outcome(i, error=_cause(err))
                except ray.exceptions.RayError as err:  # a worker or node lost
                    yield Outcome(i, error=err)
        finally:  # an interrupted or failed sweep: nothing left running on the cluster
            for ref in pending:
                ray.cancel(ref, force=True)
    finally:
        if started:
            ray.shutdown()


def _cause(err: Any) -> BaseException:
    """The task's own exception inside Ray's wrapper (its type and message, for the report)."""
    cause = getattr(err, "cause", None)
    return cause if isinstance(cause, BaseException) else err


def _check_feasible(ray: Any, num_cpus: int) -> None:
    """A warning when no node of the cluster has ``num_cpus`` CPUs (the tasks would wait)."""
    largest = max((n["Resources"].get("CPU", 0) for n in ray.nodes() if n["Alive"]), default=0)
    if largest < num_cpus:
        warnings.warn(
            f"no node of the Ray cluster has the {num_cpus} CPUs a task needs (the largest: "
            f"{largest:g}): its tasks wait until the autoscaler adds one",
            stacklevel=4,
        )


def _worker_env() -> dict[str, str]:
    """The environment variables a Ray worker takes from the driver."""
    names = ("MUJOCO_GL", "NUMBA_CACHE_DIR", "PYTHONHASHSEED")
    return {k: os.environ[k] for k in names if k in os.environ}


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@contextlib.contextmanager
def local_ray_head(num_cpus: int, startup_s: float = 120.0) -> Iterator[str]:
    """A Ray head on this machine, for tests and measurements; yields its address.

    ``ray start --head --block`` advertising 127.0.0.1, on free ports of its own (a Ray of
    the user's keeps its defaults), in a process group of its own that is stopped on exit
    (SIGTERM, then SIGKILL for what is left), with its session folder removed. Token
    authentication is as the environment says (on by default): the head and its clients
    read the same ``RAY_AUTH_TOKEN_PATH``. Ray's own servers listen on every interface of
    the machine; 127.0.0.1 is the address they are reached at.

    Args:
        num_cpus: the CPUs the head offers to tasks.
        startup_s: how long to wait for it to start before raising ``RuntimeError``.
    """
    temp = Path(tempfile.mkdtemp(prefix="ray-", dir="/tmp"))  # short: Ray's socket paths
    port = _free_port()
    ports = {"--port": port}
    for flag in ("--ray-client-server-port", "--dashboard-agent-listen-port", "--dashboard-port"):
        ports[flag] = _free_port()
    argv = [str(Path(sys.executable).parent / "ray"), "start", "--head", "--block",
            "--node-ip-address", "127.0.0.1", "--num-cpus", str(num_cpus),
            "--include-dashboard", "false", "--disable-usage-stats", "--temp-dir", str(temp),
            *(f"{flag}={value}" for flag, value in ports.items())]  # fmt: skip
    log_path = temp / "head.log"
    with log_path.open("w") as log:
        head = subprocess.Popen(argv, stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
    try:
        deadline = time.monotonic() + startup_s
        while "Ray runtime started" not in log_path.read_text():
            if head.poll() is not None or time.monotonic() > deadline:
                raise RuntimeError(f"the Ray head did not start:\n{log_path.read_text()}")
            time.sleep(0.5)
        yield f"127.0.0.1:{port}"
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(head.pid, signal.SIGTERM)
        with contextlib.suppress(subprocess.TimeoutExpired):
            head.wait(timeout=5)
        time.sleep(1)  # (its children's exit)
        with contextlib.suppress(ProcessLookupError):
            os.killpg(head.pid, signal.SIGKILL)
        head.wait()
        shutil.rmtree(temp, ignore_errors=True)
