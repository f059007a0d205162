"""Shared machinery of the three servo laws: validated configuration and batched state.

Every servo keeps its state in three small arrays so that the same compiled kernels serve one
environment (``batch_shape == ()``) and a batch of them (``batch_shape == (N,)``):

* ``params`` ``(10, n)``: ``K, B, L, T, F, H, V`` and ``vbpsmc_strict``'s three, per
  coordinate (``inf`` where a law has no such bound), rows :data:`~vbpsmc_gym.layouts.PARAM`;
* ``state`` ``(m, 4, n)``: ``a(k-1)``, ``∇a(k-1)``, ``p(k-1)``, ``p_d(k-1)``, rows
  :data:`~vbpsmc_gym.layouts.STATE`;
* ``out`` ``(m, 4, n)``: the last tick's ``f(k)``, ``u*(k)``, ``f*(k)``, ``u(k)``, rows
  :data:`~vbpsmc_gym.layouts.OUT`.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from vbpsmc_gym.layouts import EXTERNAL_LAW, OUT, PARAM, REF, STATE
from vbpsmc_gym.servos.sat import NORMS

Gain = float | tuple[float, ...]

# Paper, Section III: K = 80000 N/m, B = 600 N s/m, L = 100000 N/(m s), F = 80 N, H = 0.2 s,
# T = 1 ms, and V = 0.4 m/s for the first point-to-point trial.
PAPER_GAINS: dict[str, float] = {
    "K": 80000.0,
    "B": 600.0,
    "L": 100000.0,
    "T": 0.001,
    "F": 80.0,
    "H": 0.2,
    "V": 0.4,
}


def _as_gain(name: str, value: Any, allow_inf: bool) -> Gain:
    arr = np.asarray(value, dtype=np.float64)
    if arr.ndim > 1 or (arr.ndim == 1 and arr.size == 0):
        raise ValueError(f"{name} must be a scalar or a 1-D sequence, got shape {arr.shape}")
    bad = np.isnan(arr) | (arr <= 0) | (np.isinf(arr) & (not allow_inf))
    if np.any(bad):
        kind = "positive (inf allowed: no bound)" if allow_inf else "positive and finite"
        raise ValueError(f"{name} must be {kind}, got {value!r}")
    return float(arr) if arr.ndim == 0 else tuple(float(v) for v in arr)


@dataclass(frozen=True)
class PIDConfig:
    """Gains of the PID law (34), in the paper's symbols and units (task space shown).

    Attributes:
        K: Proportional gain [N/m] (joint space: N m/rad).
        B: Derivative gain [N s/m] (N m s/rad).
        L: Integral gain [N/(m s)] (N m/(rad s)).
        T: Sampling interval [s]; must equal the simulation timestep in an environment.
        norm: ``"l2"`` (the paper: bounds on Euclidean norms, gains must be scalars) or
            ``"axis"`` (n independent one-dimensional laws; gains may be per-coordinate).
    """

    K: Gain = PAPER_GAINS["K"]
    B: Gain = PAPER_GAINS["B"]
    L: Gain = PAPER_GAINS["L"]
    T: float = PAPER_GAINS["T"]
    norm: str = "l2"

    _bounds: ClassVar[tuple[str, ...]] = ()  # fields where inf means "no bound"

    def __post_init__(self) -> None:
        if self.norm not in NORMS:
            raise ValueError(f"norm must be one of {NORMS}, got {self.norm!r}")
        sizes = set()
        for f in dataclasses.fields(self):
            if f.name == "norm":
                continue
            value = _as_gain(f.name, getattr(self, f.name), allow_inf=f.name in self._bounds)
            if f.name == "T" and not isinstance(value, float):
                raise ValueError(f"T must be a scalar, got {getattr(self, f.name)!r}")
            if isinstance(value, tuple):
                if self.norm == "l2" and len(set(value)) > 1:
                    raise ValueError(
                        f"{f.name}: with norm='l2' the gains must be scalars (the law's "
                        "derivation, eqs. (26)-(27), needs one scalar per gain); use "
                        "norm='axis' for per-coordinate gains"
                    )
                sizes.add(len(value))
            object.__setattr__(self, f.name, value)
        if len(sizes) > 1:
            raise ValueError(f"per-coordinate gains have different lengths {sorted(sizes)}")

    def replace(self, **changes: Any) -> PIDConfig:
        """A copy with some parameters changed (``dataclasses.replace``, validated anew)."""
        return dataclasses.replace(self, **changes)

    @property
    def n(self) -> int | None:
        """Number of coordinates fixed by per-coordinate gains, or ``None`` if all are scalars."""
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if isinstance(value, tuple):
                return len(value)
        return None

    @classmethod
    def param_names(cls) -> tuple[str, ...]:
        """Names accepted as keywords (and as ``servo_params`` keys in the environment)."""
        return tuple(f.name for f in dataclasses.fields(cls))

    def matrix(self, n: int) -> np.ndarray:
        """The ``(10, n)`` parameter matrix used by the kernels (rows ``PARAM``)."""
        if self.n is not None and self.n != n:
            raise ValueError(f"the gains are given for {self.n} coordinates, positions have {n}")
        prm = np.full((len(PARAM), n), np.inf)
        for name, row in PARAM._asdict().items():
            if hasattr(self, name):
                prm[row] = getattr(self, name)
        return prm


@dataclass(frozen=True)
class PSMCConfig(PIDConfig):
    """Gains of PSMC (29): PID gains plus the force bound and the recovery time constant.

    Attributes:
        F: Magnitude limit on the force [N] (joint space: N m); ``inf`` = no bound.
        H: Time constant of the overdamped recovery from large errors [s].
    """

    F: Gain = PAPER_GAINS["F"]
    H: Gain = PAPER_GAINS["H"]

    _bounds: ClassVar[tuple[str, ...]] = ("F",)


@dataclass(frozen=True)
class VBPSMCConfig(PSMCConfig):
    """Gains of VB-PSMC (28): PSMC gains plus the velocity bound.

    Attributes:
        V: Magnitude limit on the velocity [m/s] (joint space: rad/s); ``inf`` = no bound
            (the law is then PSMC).
    """

    V: Gain = PAPER_GAINS["V"]

    _bounds: ClassVar[tuple[str, ...]] = ("F", "V")


@dataclass(frozen=True)
class VBPSMCStrictConfig(VBPSMCConfig):
    """Gains of ``vbpsmc_strict``: VB-PSMC's plus the speed barrier's (task space, l2).

    Attributes:
        tau_v: Time constant of the speed barrier [s], at least ``T``: how fast the robot's
            speed may approach ``V`` (the default: what held the arm's speed within ``V``).
            The bound holds while ``model_scale · T`` is below ``tau_v`` (docs).
        mass: Isotropic inertia [kg] of the servo alone (``Servo.step``); in an env the
            shield supplies the model's task-space inertia at every tick instead.
        model_scale: Error of the inertia model, ``M̂ = model_scale · M`` [-] (1: the model).
    """

    tau_v: Gain = 0.004
    mass: Gain = 1.0
    model_scale: Gain = 1.0

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.norm != "l2":
            raise ValueError(
                "vbpsmc_strict bounds the Euclidean speed (norm='l2'); per-coordinate bounds "
                f"would couple through the inertia, got norm={self.norm!r}"
            )
        if np.any(np.asarray(self.tau_v) < self.T):
            raise ValueError(
                f"tau_v must be at least T = {self.T} s (the barrier acts once a tick: a "
                f"shorter time constant overshoots it), got {self.tau_v!r}"
            )


@dataclass(frozen=True)
class PIDSatConfig(PIDConfig):
    """Gains of the saturated PID baseline: PID gains plus the force bound.

    Attributes:
        F: Magnitude limit on the force [N] (joint space: N m); ``inf`` = no bound.
    """

    F: Gain = PAPER_GAINS["F"]

    _bounds: ClassVar[tuple[str, ...]] = ("F",)


@dataclass(frozen=True)
class SlewPIDConfig(PIDSatConfig):
    """Gains of the slew-limited PID and the cascade baselines: force and velocity bounds.

    Attributes:
        V: Magnitude limit on the reference's velocity [m/s] (joint space: rad/s); ``inf`` =
            no bound.
    """

    V: Gain = PAPER_GAINS["V"]

    _bounds: ClassVar[tuple[str, ...]] = ("F", "V")


def otg_limits(V: Gain, H: float = PAPER_GAINS["H"]) -> dict[str, Gain]:
    """The trajectory generator's default limits (``otg_pid``) for the velocity bound ``V``.

    Not from the paper: the acceleration ``A = V/H`` with which VB-PSMC's own approach starts
    to slow down (its proxy speed ``||e||/H`` below ``V``), and a jerk ``J = 10 A/H`` that builds
    it up in ``H/10``; ``H`` the paper's 0.2 s. Per coordinate where ``V`` is.
    """
    v = np.asarray(V, dtype=np.float64)
    a = v / H
    j = 10.0 * a / H
    as_gain = (lambda x: float(x)) if v.ndim == 0 else (lambda x: tuple(x.tolist()))
    return {"A": as_gain(a), "J": as_gain(j)}


@dataclass(frozen=True)
class OTGPIDConfig(SlewPIDConfig):
    """Gains of the trajectory-generator PID baseline: the slew PID's plus Ruckig's limits.

    ``V`` is the reference's velocity bound here, finite (Ruckig needs every limit).

    Attributes:
        A: Magnitude limit on the reference's acceleration [m/s²] (joint space: rad/s²);
            ``None`` (default): ``V/H`` (:func:`otg_limits`), following ``V``.
        J: Magnitude limit on the reference's jerk [m/s³] (joint space: rad/s³); ``None``
            (default): ``10 V/H²`` (:func:`otg_limits`), following ``V``.
    """

    A: Gain | None = None
    J: Gain | None = None

    _bounds: ClassVar[tuple[str, ...]] = ("F",)

    def __post_init__(self) -> None:
        derived = [name for name in ("A", "J") if getattr(self, name) is None]
        if derived:
            try:
                limits = otg_limits(self.V)
            except (TypeError, ValueError):  # a malformed V: its own check below says so
                limits = {"A": self.V, "J": self.V}
            for name in derived:
                object.__setattr__(self, name, limits[name])
        # Which limits follow V (a copy with another V derives them anew).
        object.__setattr__(self, "_derived", tuple(derived))
        super().__post_init__()

    def replace(self, **changes: Any) -> OTGPIDConfig:
        """A copy with some parameters changed; ``A`` and ``J`` follow a new ``V`` unless given."""
        for name in self._derived:
            changes.setdefault(name, None)
        return dataclasses.replace(self, **changes)


# A law without a reference generator: the reference the kernels are passed (and never read),
# by shape.
_NO_REFERENCE: dict[tuple[int, int, int], np.ndarray] = {}
# A law that reads no inertia: the inverse inertia the kernels are passed (and never read).
_NO_INERTIA: dict[tuple[int, int, int], np.ndarray] = {}


class Servo:
    """Base class of the servo laws: a small stateful object like simple-pid's ``PID``.

    Subclasses set ``Config`` (a frozen dataclass validating the gains) and ``law`` (the
    kernel's law id). Positions are arrays of shape ``(..., n)``; norms are taken over the
    last axis and every leading index is an independent servo.

    Args:
        config: A config instance; keywords override its fields.
        **params: Gains by the paper's symbols (``K``, ``B``, ``L``, ``T``, ...) and ``norm``.

    Raises:
        ValueError: Naming the parameter, for a non-positive, NaN or malformed gain.
    """

    Config: ClassVar[type[PIDConfig]] = PIDConfig
    #: The compiled kernel's law id (:data:`~vbpsmc_gym.layouts.LAW`); -1: none, and
    #: ``step`` raises. A class with a ``kernel`` has the external law id.
    law: ClassVar[int] = -1
    #: A law of one's own: its compiled tick (:func:`~vbpsmc_gym.servos.compiled_law`).
    kernel: ClassVar[Any] = None
    name: ClassVar[str] = ""
    #: Whether the law has a proxy velocity ``u*``, ``u`` (PID: NaN).
    proxy_velocity: ClassVar[bool] = True
    #: Whether a reference generator runs in Python before each tick (``otg_pid``): a loop
    #: then asks its :meth:`plan` for the ticks of a step before running them.
    generates_reference: ClassVar[bool] = False

    def __init_subclass__(cls, **kwargs: Any) -> None:
        """A class defining a ``kernel`` runs it: its law id is the external one."""
        super().__init_subclass__(**kwargs)
        if cls.__dict__.get("kernel") is not None:
            from vbpsmc_gym.servos.kernels import is_law_kernel

            if not is_law_kernel(cls.kernel):
                raise TypeError(
                    f"{cls.__name__}.kernel must be made by vbpsmc_gym.servos.compiled_law, "
                    f"got {cls.kernel!r}"
                )
            cls.law = EXTERNAL_LAW

    @property
    def kernel_address(self) -> int:
        """The address of the law's own kernel (:attr:`kernel`), or 0 for a built-in law.

        Also 0 for a kernel not made by :func:`~vbpsmc_gym.servos.compiled_law` (one set on an
        instance): the dispatch then refuses the law instead of calling an unknown signature.
        """
        from vbpsmc_gym.servos.kernels import is_law_kernel

        return int(self.kernel.address) if is_law_kernel(self.kernel) else 0

    def __init__(self, config: PIDConfig | None = None, /, **params: Any) -> None:
        if config is None:
            unknown = set(params) - set(self.Config.param_names())
            if unknown:
                raise ValueError(
                    f"unknown parameter(s) {sorted(unknown)} for {type(self).__name__}; "
                    f"valid: {list(self.Config.param_names())}"
                )
            config = self.Config(**params)
        elif params:
            config = config.replace(**params)
        if not isinstance(config, self.Config):
            raise TypeError(f"{type(self).__name__} needs a {self.Config.__name__}")
        self.config = config
        self._matrices: dict[int, np.ndarray] = {}  # config.matrix(n) by n
        self.params: np.ndarray | None = None
        self.state: np.ndarray | None = None
        self.out: np.ndarray | None = None
        self.batch_shape: tuple[int, ...] | None = None

    def __repr__(self) -> str:
        fields = ", ".join(f"{k}={v!r}" for k, v in dataclasses.asdict(self.config).items())
        return f"{type(self).__name__}({fields})"

    def replace(self, **changes: Any) -> Servo:
        """A new, un-reset servo of the same law with some parameters changed."""
        return type(self)(self.config.replace(**changes))

    @property
    def axis_norm(self) -> bool:
        """Whether bounds act per coordinate (``norm="axis"``)."""
        return self.config.norm == "axis"

    def reset(self, p: np.ndarray, p_d: np.ndarray | None = None) -> None:
        """Start holding still at ``p``.

        The proxy starts at ``p``, ``a = ∇a = 0``, the previous measured position is ``p`` and
        the previous command is ``p_d`` if given, else ``p``.

        Args:
            p: Measured position, shape ``(..., n)``.
            p_d: Previous command, same shape (default ``p``).
        """
        p = np.array(p, dtype=np.float64)
        if p.ndim == 0:
            raise ValueError("p must have shape (..., n)")
        if not np.all(np.isfinite(p)):
            raise ValueError("p must be finite")
        n = p.shape[-1]
        if n not in self._matrices:  # the config is frozen: its matrix never changes
            self._matrices[n] = self.config.matrix(n)
        params = self._matrices[n]
        self.batch_shape = p.shape[:-1]
        m = int(np.prod(self.batch_shape, dtype=np.int64))
        if self.state is not None and self.state.shape == (m, 4, n):
            # The same arrays, reset in place: whoever holds them by address (an env's compiled
            # step) stays valid, and a reset allocates nothing.
            self.params[...] = params
            self.state[...] = 0.0
            self.out[...] = 0.0
        else:
            self.params = params.copy()
            self.state = np.zeros((m, len(STATE), n))
            self.out = np.zeros((m, len(OUT), n))
        self.state[:, STATE.p_prev] = p.reshape(m, n)
        if p_d is None:
            self.state[:, STATE.pd_prev] = self.state[:, STATE.p_prev]
        else:
            self.state[:, STATE.pd_prev] = self._check(p_d, "p_d")
        # PID has no proxy velocity (its tick writes NaN there); the others start at rest.
        self.out[:, OUT.u_star] = self.out[:, OUT.u] = 0.0 if self.proxy_velocity else np.nan

    def _check(self, x: np.ndarray, name: str) -> np.ndarray:
        assert self.state is not None and self.batch_shape is not None
        x = np.asarray(x, dtype=np.float64)
        expected = (*self.batch_shape, self.state.shape[2])
        if x.shape != expected:
            raise ValueError(f"{name} must have shape {expected}, got {x.shape}")
        if not np.all(np.isfinite(x)):
            raise ValueError(f"{name} must be finite, got {x!r}")
        return np.ascontiguousarray(x.reshape(self.state.shape[0], self.state.shape[2]))

    def step(self, p_d: np.ndarray, p: np.ndarray) -> np.ndarray:
        """One tick of the law: the force for command ``p_d`` at measured position ``p``.

        ``v(k)`` and ``v_d(k)`` are the backward differences of ``p`` and ``p_d`` over ``T``.
        A servo that was never reset is reset at ``p`` first (holding still there).

        Args:
            p_d: Desired position ``p_d(k)``, shape ``(..., n)``.
            p: Measured position ``p(k)``, same shape.

        Returns:
            The force ``f(k)``, same shape. The state advances to ``k``.

        Raises:
            ValueError: For a shape mismatch or non-finite input.
        """
        if self.state is None:
            self.reset(p)
        from vbpsmc_gym.servos.kernels import step_rows

        pd2, p2 = self._check(p_d, "p_d"), self._check(p, "p")
        ref = self._advance_reference(pd2)
        minv = self._inertia_input(*pd2.shape)
        step_rows(self.law, self.kernel_address, self.axis_norm, self.params, self.state, pd2,
                  p2, self.out, ref, minv)  # fmt: skip
        return self._view(self.out[:, OUT.f])

    def _advance_reference(self, pd: np.ndarray) -> np.ndarray:
        """Every row's reference for this tick from its generator (none: zeros, unread)."""
        shape = (pd.shape[0], len(REF), pd.shape[1])
        if shape not in _NO_REFERENCE:
            _NO_REFERENCE[shape] = np.zeros(shape)
        return _NO_REFERENCE[shape]

    #: Whether the law reads the task-space inverse inertia at every tick (the shield then
    #: computes it from the model; :meth:`_inertia_input` stands in for it alone).
    needs_inertia: ClassVar[bool] = False

    def _inertia_input(self, rows: int, n: int) -> np.ndarray:
        """Every row's inverse inertia for :meth:`step` (none here: zeros, unread)."""
        shape = (rows, n, n)
        if shape not in _NO_INERTIA:
            _NO_INERTIA[shape] = np.zeros(shape)
        return _NO_INERTIA[shape]

    def plan(self, p_d: np.ndarray, out: np.ndarray) -> None:
        """A reference generator's next ticks (see :attr:`generates_reference`); none here.

        Raises:
            TypeError: This law has no reference generator.
        """
        raise TypeError(f"{type(self).__name__} has no reference generator to plan")

    def _view(self, rows: np.ndarray) -> np.ndarray:
        if self.state is None:
            raise RuntimeError("call reset(p) or step(p_d, p) first")
        return rows.reshape((*self.batch_shape, rows.shape[-1])).copy()

    @property
    def proxy(self) -> np.ndarray:
        """Proxy position ``p_s(k) = p(k) + ∇a(k)/T`` (eq. 14e)."""
        assert self.params is not None and self.state is not None
        state = self.state
        return self._view(state[:, STATE.p_prev] + state[:, STATE.da] / self.params[PARAM.T])

    @property
    def force(self) -> np.ndarray:
        """The last tick's force ``f(k)``."""
        return self._view(self.out[:, OUT.f]) if self.out is not None else self._view(None)

    @property
    def u_star(self) -> np.ndarray:
        """The last tick's unbounded proxy velocity ``u*(k)`` (eq. 28a); NaN for PID."""
        return self._view(self.out[:, OUT.u_star]) if self.out is not None else self._view(None)

    @property
    def u(self) -> np.ndarray:
        """The last tick's bounded proxy velocity ``u(k) = V sat(u*/V)`` (eq. 28b); NaN for PID."""
        return self._view(self.out[:, OUT.u]) if self.out is not None else self._view(None)

    @property
    def f_star(self) -> np.ndarray:
        """The last tick's unbounded force ``f*(k)`` (eqs. 28c, 29a); equal to ``f`` for PID."""
        return self._view(self.out[:, OUT.f_star]) if self.out is not None else self._view(None)

    @property
    def integral(self) -> np.ndarray:
        """The integral state ``a(k)`` (eq. 14a)."""
        return self._view(self.state[:, STATE.a]) if self.state is not None else self._view(None)


class TracksCommand(Servo):
    """A law whose ``proxy`` is the command it tracks (``p + ∇a/T = p_d``), also after a reset.

    ``reset(p, p_d)`` starts at ``p`` with the previous command ``p_d`` (default ``p``):
    ``∇a = T (p_d - p)``, so that ``e(k-1) = p_d - p`` (the baselines ``PIDSat``, ``Cascade``).
    """

    def reset(self, p: np.ndarray, p_d: np.ndarray | None = None) -> None:
        """Start at ``p``, the previous command ``p_d`` (default ``p``): ``∇a = T (p_d - p)``."""
        super().reset(p, p_d)
        st = self.state
        st[:, STATE.da] = self.params[PARAM.T] * (st[:, STATE.pd_prev] - st[:, STATE.p_prev])
