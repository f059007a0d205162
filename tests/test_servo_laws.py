"""Tests of the servo laws against Kikuuwe, "Velocity-Bounding Stiff Position Controller".

The reference below is a literal, plain-numpy transcription of the paper's computational
procedures, written from the paper only: VB-PSMC (28a)-(28e), PSMC (29a)-(29c) and PID (34),
with ``v(k) = ∇p(k)/T``, ``v_d(k) = ∇p_d(k)/T`` and ``∇a(k) = a(k) - a(k-1)``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from vbpsmc_gym.servos import (
    PAPER_GAINS,
    PID,
    PSMC,
    VBPSMC,
    PIDConfig,
    PSMCConfig,
    VBPSMCConfig,
    make_servo,
)

INF = math.inf
SETTINGS = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
LAWS = {"pid": PID, "psmc": PSMC, "vbpsmc": VBPSMC}
GAIN_NAMES = {"pid": "KBLT", "psmc": "KBLTFH", "vbpsmc": "KBLTFHV"}
RTOL = 1e-9


# ---------------------------------------------------------------------------------------------
# Literal reference of eqs. (3), (28), (29), (34)
# ---------------------------------------------------------------------------------------------


def ref_sat(x: np.ndarray, X: Any, axis: bool) -> np.ndarray:
    """``X sat(x / X)`` with the unit saturation of eq. (3); ``X = inf`` means no bound."""
    X = np.asarray(X, dtype=np.float64)
    if axis:  # n independent 1-D saturations: X_i sat(x_i / X_i) = clip(x_i, -X_i, X_i)
        return np.clip(x, -X, X)
    if np.isinf(X):
        return x.copy()
    z = x / X
    nz = np.linalg.norm(z, axis=-1, keepdims=True)
    unit = np.where(nz > 1.0, z / np.where(nz > 1.0, nz, 1.0), z)  # eq. (3)
    return X * unit


class Ref:
    """Literal numpy reference of one law for positions of shape ``(..., n)``."""

    def __init__(self, law: str, norm: str = "l2", **gains: Any) -> None:
        g = {**PAPER_GAINS, **gains}
        self.law = law
        self.axis = norm == "axis"
        self.K, self.B, self.L, self.T = (np.asarray(g[s], dtype=float) for s in "KBLT")
        self.F = np.asarray(g["F"] if law != "pid" else INF, dtype=float)
        self.H = np.asarray(g["H"], dtype=float)
        self.V = np.asarray(g["V"] if law == "vbpsmc" else INF, dtype=float)

    def reset(self, p: np.ndarray, p_d: np.ndarray | None = None) -> None:
        """Proxy at ``p``, ``a = ∇a = 0``, ``p(k-1) = p``, ``p_d(k-1) = p_d`` (or ``p``)."""
        p = np.array(p, dtype=float)
        self.a = np.zeros_like(p)
        self.da = np.zeros_like(p)
        self.p_prev = p.copy()
        self.pd_prev = p.copy() if p_d is None else np.array(p_d, dtype=float)

    def step(self, p_d: np.ndarray, p: np.ndarray) -> dict[str, np.ndarray]:
        """One tick; returns ``f, u_star, u, f_star, a, proxy`` and the ``f*`` term scale."""
        K, B, L, T, F, H, V = self.K, self.B, self.L, self.T, self.F, self.H, self.V
        p_d = np.asarray(p_d, dtype=float)
        p = np.asarray(p, dtype=float)
        a1, da1 = self.a, self.da  # a(k-1), ∇a(k-1)
        v = (p - self.p_prev) / T
        v_d = (p_d - self.pd_prev) / T
        M = L * T**2 + K * T + B
        if self.law == "pid":
            a = a1 + T * (p_d - p)  # (34a)
            a_terms = [a1, T * (p_d - p)]
            da = a - a1
            f = L * a + K * da / T + B * (da - da1) / T**2  # (34b)
            terms = [L * a, K * da / T, B * da / T**2, B * da1 / T**2]
            u_star = u = np.full_like(p, np.nan)
            f_star = f
            u_terms = [u_star]
        else:
            u_star = (p_d - p + H * v_d + T * v - da1 / T) / (H + T)  # (28a)
            u_terms = [x / (H + T) for x in (p_d - p, H * v_d, T * v, da1 / T)]
            if self.law == "vbpsmc":
                u = ref_sat(u_star, V, self.axis)  # (28b)
                f_star = L * a1 + (L * T + K) * da1 / T + M * (u - v)  # (28c)
                terms = [L * a1, (L * T + K) * da1 / T, M * u, M * v]
            else:
                u = u_star
                c1 = M / (H + T)
                c2 = ((K + L * T) * H - B) / (T * (H + T))
                f_star = c1 * (p_d - p + H * (v_d - v)) + L * a1 + c2 * da1  # (29a)
                terms = [c1 * (p_d - p), c1 * H * v_d, c1 * H * v, L * a1, c2 * da1]
            f = ref_sat(f_star, F, self.axis)  # (28d), (29b)
            a = ((K * T + B) * a1 + B * da1 + T**2 * f) / M  # (28e), (29c)
            a_terms = [(K * T + B) * a1 / M, B * da1 / M, T**2 * f / M]
            da = a - a1
        self.a, self.da, self.p_prev, self.pd_prev = a, da, p.copy(), p_d.copy()
        scale = np.max(np.abs(np.stack(np.broadcast_arrays(*terms, f))), axis=0)
        u_scale = np.max(np.abs(np.stack(np.broadcast_arrays(*u_terms))), axis=0)
        a_terms.append(T**2 * scale / M)  # rounding of f enters a(k) through T^2 f / M
        a_scale = np.max(np.abs(np.stack(np.broadcast_arrays(*a_terms))), axis=0)
        return {
            "f": f,
            "u_star": u_star,
            "u": u,
            "f_star": f_star,
            "a": a,
            "da": da,
            "proxy": p + da / T,  # (14e)
            "scale": scale,
            "u_scale": u_scale,
            "a_scale": a_scale,
            "p_scale": np.maximum(np.abs(p), np.abs(da / T)),
        }


def run_ref(ref: Ref, pds: np.ndarray, ps: np.ndarray, pd0: Any = None) -> dict[str, np.ndarray]:
    """Run the reference over a sequence (first axis = ticks) from ``reset(ps[0], pd0)``."""
    ref.reset(ps[0], pd0)
    outs = [ref.step(pd, p) for pd, p in zip(pds[1:], ps[1:], strict=True)]
    return {k: np.stack([o[k] for o in outs]) for k in outs[0]}


def run_pkg(servo: Any, pds: np.ndarray, ps: np.ndarray, pd0: Any = None) -> dict[str, np.ndarray]:
    """Run a package servo like :func:`run_ref`; records the public properties."""
    servo.reset(ps[0], pd0)
    rec: dict[str, list[np.ndarray]] = {k: [] for k in ("f", "u_star", "u", "f_star", "a", "proxy")}
    for pd, p in zip(pds[1:], ps[1:], strict=True):
        f = servo.step(pd, p)
        assert f.shape == p.shape
        np.testing.assert_array_equal(f, servo.force)
        rec["f"].append(f)
        rec["u_star"].append(servo.u_star)
        rec["u"].append(servo.u)
        rec["f_star"].append(servo.f_star)
        rec["a"].append(servo.integral)
        rec["proxy"].append(servo.proxy)
    return {k: np.stack(v) for k, v in rec.items()}


#: Added to every force tolerance: below float64's smallest normal number (2.2e-308) values
#: are subnormal and carry no relative precision, and hypothesis draws such inputs.
SUBNORMAL = float(np.finfo(np.float64).tiny)


def force_scale(ref_out: dict[str, np.ndarray]) -> float:
    """Force scale of a run: max of |f|, |f*| and the magnitudes of the summed terms of f*."""
    s = max(np.max(ref_out["scale"]), np.max(np.abs(ref_out["f"])))
    return float(s) if s > 0 else 1e-300


def assert_matches(pkg: dict[str, np.ndarray], ref: dict[str, np.ndarray], law: str) -> None:
    """Package outputs equal the reference within ``RTOL`` of the run's scales."""
    fs = force_scale(ref)
    atol_f = RTOL * fs + SUBNORMAL
    np.testing.assert_allclose(pkg["f"], ref["f"], rtol=0, atol=atol_f, err_msg="f(k)")
    if law == "pid":
        assert np.all(np.isnan(pkg["u_star"])) and np.all(np.isnan(pkg["u"]))
        np.testing.assert_allclose(pkg["f_star"], pkg["f"], rtol=0, atol=0, err_msg="f* = f")
    else:
        np.testing.assert_allclose(pkg["f_star"], ref["f_star"], rtol=0, atol=atol_f, err_msg="f*")
        us = max(float(np.max(ref["u_scale"])), 1e-300)  # largest term of (28a)
        for k in ("u_star", "u"):
            np.testing.assert_allclose(pkg[k], ref[k], rtol=RTOL, atol=RTOL * us, err_msg=k)
    sa = max(float(np.max(ref["a_scale"])), 1e-300)  # largest term of (28e) / (34a)
    np.testing.assert_allclose(pkg["a"], ref["a"], rtol=RTOL, atol=RTOL * sa, err_msg="a(k)")
    sp = max(float(np.max(ref["p_scale"])), 1e-300)  # |p| and |∇a/T| of (14e)
    np.testing.assert_allclose(pkg["proxy"], ref["proxy"], rtol=0, atol=RTOL * sp, err_msg="p_s")


# ---------------------------------------------------------------------------------------------
# Strategies
# ---------------------------------------------------------------------------------------------


def log_floats(lo: float, hi: float) -> st.SearchStrategy[float]:
    """Floats log-uniformly spread over ``[lo, hi]``."""
    return st.floats(math.log10(lo), math.log10(hi)).map(lambda e: 10.0**e)


@st.composite
def gains(draw: st.DrawFn, law: str) -> dict[str, float]:
    """The paper's gains or random positive ones (bounds sometimes inf)."""
    if draw(st.booleans()):
        g = dict(PAPER_GAINS)
    else:
        g = {
            "K": draw(log_floats(1e2, 1e5)),
            "B": draw(log_floats(1.0, 1e3)),
            "L": draw(log_floats(1e-1, 1e6)),
            "T": draw(log_floats(1e-4, 1e-2)),
            "F": draw(st.one_of(log_floats(1.0, 1e3), st.just(INF))),
            "H": draw(log_floats(1e-3, 1.0)),
            "V": draw(st.one_of(log_floats(1e-2, 10.0), st.just(INF))),
        }
    return {k: v for k, v in g.items() if k in GAIN_NAMES[law]}


SCALES = st.sampled_from([0.0, 1e-7, 1e-5, 1e-3, 1e-1, 1.0])


@st.composite
def sequences(
    draw: st.DrawFn,
    lead: tuple[int, ...] = (),
    n: int | None = None,
    max_scale: float = 1.0,
    max_ticks: int = 30,
) -> tuple[np.ndarray, np.ndarray]:
    """Random ``p_d(k), p(k)``, ``k = 0..N`` (row 0 = the reset position), shape ``(N+1, ..., n)``.

    Both are random walks of random step sizes; ``p_d`` also gets a step of random height, so
    errors range from 0 to huge and the saturations are both active and inactive.
    """
    n = draw(st.integers(1, 3)) if n is None else n
    ticks = draw(st.integers(1, max_ticks))
    shape = (ticks + 1, *lead, n)
    unit = st.floats(-1.0, 1.0)
    p0 = draw(hnp.arrays(np.float64, (*lead, n), elements=unit))
    dpd = draw(hnp.arrays(np.float64, shape, elements=unit))
    dp = draw(hnp.arrays(np.float64, shape, elements=unit))
    jump = draw(hnp.arrays(np.float64, (*lead, n), elements=unit))
    s_d, s_p, s_j = (min(draw(SCALES), max_scale) for _ in range(3))
    at = draw(st.integers(1, ticks))
    dpd[0] = dp[0] = 0.0
    pds = p0 + np.cumsum(s_d * dpd, axis=0)
    pds[at:] += s_j * jump
    ps = p0 + np.cumsum(s_p * dp, axis=0)
    return pds, ps


# ---------------------------------------------------------------------------------------------
# Each law equals the literal reference
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("law", list(LAWS))
@SETTINGS
@given(data=st.data())
def test_law_equals_reference(law: str, data: st.DataObject) -> None:
    """PID (34), PSMC (29) and VB-PSMC (28) equal the literal reference on random inputs."""
    g = data.draw(gains(law), label="gains")
    norm = data.draw(st.sampled_from(["l2", "axis"]), label="norm")
    pds, ps = data.draw(sequences(), label="p_d, p")
    give_pd0 = data.draw(st.booleans(), label="p_d at reset")
    pd0 = pds[0] + 0.01 if give_pd0 else None
    ref = run_ref(Ref(law, norm, **g), pds, ps, pd0)
    pkg = run_pkg(LAWS[law](norm=norm, **g), pds, ps, pd0)
    assert_matches(pkg, ref, law)


@pytest.mark.parametrize("law", ["psmc", "vbpsmc"])
def test_reference_run_with_active_and_inactive_saturation(law: str) -> None:
    """A run whose ticks are both saturated and unsaturated (checked on the reference)."""
    rng = np.random.default_rng(1)
    ticks = 400
    t = np.arange(ticks + 1) * PAPER_GAINS["T"]
    pds = np.stack([0.05 * np.sin(3 * t), 0.02 * np.cos(2 * t)], axis=1)
    pds[150:] += [0.3, -0.1]  # a step: large error, saturated force and velocity
    ps = pds + 1e-4 * rng.standard_normal(pds.shape)
    ps[200:260] += 0.05  # a sudden displacement of the object
    ref = run_ref(Ref(law), pds, ps)
    pkg = run_pkg(LAWS[law](), pds, ps)
    f_sat = np.linalg.norm(ref["f_star"], axis=-1) > PAPER_GAINS["F"]
    assert f_sat.any() and (~f_sat).any()
    if law == "vbpsmc":
        u_sat = np.linalg.norm(ref["u_star"], axis=-1) > PAPER_GAINS["V"]
        assert u_sat.any() and (~u_sat).any()
    assert_matches(pkg, ref, law)


@pytest.mark.parametrize("law", list(LAWS))
@SETTINGS
@given(data=st.data())
def test_batch_rows_are_independent_servos(law: str, data: st.DataObject) -> None:
    """Inputs ``(m, n)``: every row equals an independent servo run on that row alone."""
    g = data.draw(gains(law), label="gains")
    m = data.draw(st.integers(2, 4), label="m")
    pds, ps = data.draw(sequences(lead=(m,), max_ticks=15), label="p_d, p")
    batch = run_pkg(LAWS[law](**g), pds, ps)
    ref = run_ref(Ref(law, **g), pds, ps)
    for i in range(m):
        row = run_pkg(LAWS[law](**g), pds[:, i], ps[:, i])
        row_ref = {k: v[:, i] for k, v in ref.items()}
        assert_matches(row, row_ref, law)
        assert_matches({k: v[:, i] for k, v in batch.items()}, row_ref, law)
        np.testing.assert_allclose(
            batch["f"][:, i], row["f"], rtol=0, atol=1e-12 * force_scale(row_ref) + SUBNORMAL
        )


@pytest.mark.parametrize("law", list(LAWS))
def test_batch_shape_two_leading_axes(law: str) -> None:
    """Inputs ``(2, 3, n)`` keep their shape and each index is an independent servo."""
    rng = np.random.default_rng(7)
    pds = np.cumsum(0.02 * rng.standard_normal((20, 2, 3, 2)), axis=0)
    ps = np.cumsum(0.01 * rng.standard_normal((20, 2, 3, 2)), axis=0)
    out = run_pkg(LAWS[law](), pds, ps)
    assert out["f"].shape == (19, 2, 3, 2)
    assert_matches(out, run_ref(Ref(law), pds, ps), law)
    single = run_pkg(LAWS[law](), pds[:, 1, 2], ps[:, 1, 2])
    np.testing.assert_allclose(out["f"][:, 1, 2], single["f"], rtol=1e-12, atol=0)


# ---------------------------------------------------------------------------------------------
# The algebraic constraints (14) that the procedure must solve
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("law", ["psmc", "vbpsmc"])
@SETTINGS
@given(data=st.data())
def test_solution_satisfies_eq14(law: str, data: st.DataObject) -> None:
    """The package's ``f(k), a(k)`` satisfy the implicit constraints (14a)-(14e), A = 1/(T+H).

    (14b) ``f = F sgn(s_s)`` is checked through Corollary 1 as ``f = F sat((f + M s_s)/F)``
    with ``M = LT^2 + KT + B`` (any positive multiplier of ``s_s`` would do).
    """
    g = {**PAPER_GAINS, **data.draw(gains(law), label="gains")}
    if law == "psmc":
        g["V"] = INF
    K, B, L, T, F, H, V = (g[s] for s in "KBLTFHV")
    pds, ps = data.draw(sequences(n=2, max_scale=0.1), label="p_d, p")
    pkg = run_pkg(LAWS[law](**{k: g[k] for k in GAIN_NAMES[law]}), pds, ps)
    f, a = pkg["f"], pkg["a"]
    a_all = np.concatenate([np.zeros_like(a[:1]), a])  # a(0) = 0 at reset
    da_all = np.diff(a_all, axis=0, prepend=a_all[:1])  # ∇a(0) = 0
    da, d2a = da_all[1:], np.diff(da_all, axis=0)
    f14a = L * a + K * da / T + B * d2a / T**2  # (14a)
    scale = float(np.max(np.abs(np.stack([L * a, K * da / T, B * d2a / T**2, f]))))
    scale14 = scale + B / T**2 * 1e-3 * float(np.max(np.abs(a_all)))
    np.testing.assert_allclose(f, f14a, rtol=0, atol=1e-7 * scale14 + 1e-12, err_msg="(14a)")
    p_s = ps + da_all / T  # (14e)
    v_s = np.diff(p_s, axis=0) / T
    v = np.diff(ps, axis=0) / T
    v_d = np.diff(pds, axis=0) / T
    sigma = pds[1:] - p_s[1:] + H * (v_d - v_s)  # (14d)
    u_star = sigma / (T + H) + v_s  # (15) with A = 1/(T+H), eq. (18)
    u_scale = float(np.max(np.abs(np.stack([v, v_d, v_s, pds[1:] / H]))))
    np.testing.assert_allclose(
        pkg["u_star"], u_star, rtol=0, atol=1e-7 * u_scale + 1e-12, err_msg="(15), (19)"
    )
    s_s = ref_sat(u_star, V, False) - v_s  # (14c)
    M = L * T**2 + K * T + B
    f_rhs = ref_sat(f + M * s_s, F, False)  # (14b) through Corollary 1
    np.testing.assert_allclose(f, f_rhs, rtol=0, atol=1e-7 * (scale14 + M * u_scale) + 1e-12)


# ---------------------------------------------------------------------------------------------
# Relations between the laws (Section II-D)
# ---------------------------------------------------------------------------------------------


@st.composite
def small_signals(draw: st.DrawFn, n: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Slow commands tracked closely: ``||u*||`` and ``||f*||`` stay small."""
    n = draw(st.integers(1, 3)) if n is None else n
    ticks = draw(st.integers(1, 40))
    unit = st.floats(-1.0, 1.0)
    p0 = draw(hnp.arrays(np.float64, n, elements=unit))
    dpd = draw(hnp.arrays(np.float64, (ticks + 1, n), elements=unit))
    de = draw(hnp.arrays(np.float64, (ticks + 1, n), elements=unit))
    s_d = draw(st.sampled_from([0.0, 1e-7, 1e-6, 3e-6]))
    s_e = draw(st.sampled_from([0.0, 1e-8, 1e-7, 1e-6]))
    dpd[0] = de[0] = 0.0
    pds = p0 + np.cumsum(s_d * dpd, axis=0)
    ps = pds - np.cumsum(s_e * de, axis=0)
    return pds, ps


@SETTINGS
@given(data=st.data())
def test_vbpsmc_equals_psmc_below_velocity_bound(data: st.DataObject) -> None:
    """VB-PSMC (28) equals PSMC (29) while ``||u*(k)|| <= V`` at every tick (Sec. II-D)."""
    g = data.draw(gains("vbpsmc"), label="gains")
    g["V"] = data.draw(log_floats(0.05, 5.0), label="V")
    pds, ps = data.draw(small_signals(), label="p_d, p")
    ref = run_ref(Ref("vbpsmc", **g), pds, ps)
    assume(np.all(np.linalg.norm(ref["u_star"], axis=-1) <= g["V"]))
    vb = run_pkg(VBPSMC(**g), pds, ps)
    ps_ = run_pkg(PSMC(**{k: g[k] for k in "KBLTFH"}), pds, ps)
    tol = RTOL * force_scale(ref) + SUBNORMAL
    np.testing.assert_allclose(vb["f"], ps_["f"], rtol=0, atol=tol)
    np.testing.assert_allclose(vb["f_star"], ps_["f_star"], rtol=0, atol=tol)
    np.testing.assert_allclose(vb["u"], vb["u_star"], rtol=0, atol=0)
    sa = float(np.max(ref["a_scale"]))
    np.testing.assert_allclose(vb["a"], ps_["a"], rtol=RTOL, atol=RTOL * sa)


@pytest.mark.parametrize("norm", ["l2", "axis"])
@SETTINGS
@given(data=st.data())
def test_vbpsmc_with_infinite_v_is_psmc(norm: str, data: st.DataObject) -> None:
    """VB-PSMC with ``V = inf`` is PSMC on any input (Sec. III: V = inf means PSMC)."""
    g = data.draw(gains("psmc"), label="gains")
    pds, ps = data.draw(sequences(), label="p_d, p")
    vb = run_pkg(VBPSMC(V=INF, norm=norm, **g), pds, ps)
    ps_ = run_pkg(PSMC(norm=norm, **g), pds, ps)
    ref = run_ref(Ref("psmc", norm, **g), pds, ps)
    tol = RTOL * force_scale(ref) + SUBNORMAL
    for k in ("f", "f_star", "u_star", "u"):
        np.testing.assert_allclose(vb[k], ps_[k], rtol=1e-9, atol=tol, err_msg=k)


@SETTINGS
@given(data=st.data())
def test_psmc_infinite_f_tends_to_pid(data: st.DataObject) -> None:
    """PSMC with ``F = inf``: ``D(k) = ∇a(k) - T e(k)`` obeys ``D(k0) (H/(H+T))^(k-k0)`` (31-33)."""
    g = data.draw(gains("psmc"), label="gains")
    g["F"] = INF
    pds, ps = data.draw(sequences(max_ticks=40), label="p_d, p")
    pd0 = pds[0] + data.draw(hnp.arrays(np.float64, ps.shape[-1], elements=st.floats(-1, 1)))
    T, H = g["T"], g["H"]
    pkg = run_pkg(PSMC(**g), pds, ps, pd0)
    a_all = np.concatenate([np.zeros_like(ps[:1]), pkg["a"]])
    da = np.diff(a_all, axis=0)
    D0 = 0.0 - T * (pd0 - ps[0])  # ∇a(k0) = 0 after reset(p0, p_d0)
    D = da - T * (pds[1:] - ps[1:])
    k = np.arange(1, len(ps))[:, None]
    expected = D0 * (H / (H + T)) ** k
    scale = float(np.max(np.abs(np.concatenate([da, T * (pds - ps), D0[None]]))))
    np.testing.assert_allclose(D, expected, rtol=0, atol=1e-9 * scale)


def test_psmc_infinite_f_d_decays_to_zero() -> None:
    """``D(k) -> 0`` as ``k -> inf``: PSMC with ``F = inf`` becomes the PID recursion (34a)."""
    rng = np.random.default_rng(3)
    T, H = PAPER_GAINS["T"], PAPER_GAINS["H"]
    ticks = 4000  # (H/(H+T))^4000 = 2e-9
    pds = np.cumsum(1e-4 * rng.standard_normal((ticks + 1, 2)), axis=0)
    ps = np.cumsum(1e-4 * rng.standard_normal((ticks + 1, 2)), axis=0)
    pd0 = ps[0] + [0.1, -0.05]
    pkg = run_pkg(PSMC(F=INF), pds, ps, pd0)
    da = np.diff(np.concatenate([np.zeros((1, 2)), pkg["a"]]), axis=0)
    D = np.linalg.norm(da - T * (pds[1:] - ps[1:]), axis=-1)
    D0 = T * np.linalg.norm(pd0 - ps[0])
    r = H / (H + T)
    np.testing.assert_allclose(D, D0 * r ** np.arange(1, ticks + 1), rtol=1e-6, atol=1e-15)
    assert D[-1] < 1e-8 * D0


@SETTINGS
@given(data=st.data())
def test_psmc_infinite_f_equals_pid_from_reset(data: st.DataObject) -> None:
    """With ``reset(p)`` (so ``D = 0``), PSMC with ``F = inf`` gives the PID force every tick."""
    g = data.draw(gains("psmc"), label="gains")
    g["F"] = INF
    pds, ps = data.draw(sequences(), label="p_d, p")
    psmc = run_pkg(PSMC(**g), pds, ps)
    pid = run_pkg(PID(**{k: g[k] for k in "KBLT"}), pds, ps)
    ref = run_ref(Ref("pid", **g), pds, ps)
    tol = 1e-8 * max(force_scale(ref), force_scale(run_ref(Ref("psmc", **g), pds, ps)))
    np.testing.assert_allclose(psmc["f"], pid["f"], rtol=0, atol=tol + SUBNORMAL)
    sa = float(np.max(ref["a_scale"]))
    np.testing.assert_allclose(psmc["a"], pid["a"], rtol=1e-8, atol=1e-8 * sa)


@SETTINGS
@given(data=st.data())
def test_vbpsmc_equals_pid_below_both_bounds(data: st.DataObject) -> None:
    """VB-PSMC equals PID (34) while ``||u*|| <= V`` and ``||f*|| <= F`` (Sec. II-D)."""
    g = dict(PAPER_GAINS)
    g["H"] = data.draw(log_floats(0.01, 1.0), label="H")
    g["V"] = data.draw(log_floats(0.05, 2.0), label="V")
    pds, ps = data.draw(small_signals(), label="p_d, p")
    ref = run_ref(Ref("vbpsmc", **g), pds, ps)
    assume(np.all(np.linalg.norm(ref["u_star"], axis=-1) <= g["V"]))
    assume(np.all(np.linalg.norm(ref["f_star"], axis=-1) <= g["F"]))
    vb = run_pkg(VBPSMC(**g), pds, ps)
    pid = run_pkg(PID(**{k: g[k] for k in "KBLT"}), pds, ps)
    tol = 1e-8 * force_scale(ref) + SUBNORMAL
    np.testing.assert_allclose(vb["f"], pid["f"], rtol=0, atol=tol)


# ---------------------------------------------------------------------------------------------
# Force and velocity bounds
# ---------------------------------------------------------------------------------------------

HUGE = st.sampled_from([0.0, 1e-3, 1.0, 1e3, 1e6])


@pytest.mark.parametrize("law", ["psmc", "vbpsmc"])
@SETTINGS
@given(data=st.data())
def test_force_bound_l2(law: str, data: st.DataObject) -> None:
    """``||f(k)|| <= F`` at every tick (and ``||u(k)|| <= V``), even for huge errors."""
    g = data.draw(gains(law), label="gains")
    g["F"] = data.draw(log_floats(1e-2, 1e4), label="F")
    pds, ps = data.draw(sequences(), label="p_d, p")
    big = data.draw(HUGE, label="gain of the errors")
    pds = pds * (1.0 + big)
    out = run_pkg(LAWS[law](**g), pds, ps)
    assert np.all(np.linalg.norm(out["f"], axis=-1) <= g["F"] * (1 + 1e-12))
    if law == "vbpsmc":
        assert np.all(np.linalg.norm(out["u"], axis=-1) <= g["V"] * (1 + 1e-12))


@pytest.mark.parametrize("law", ["psmc", "vbpsmc"])
@SETTINGS
@given(data=st.data())
def test_force_bound_axis(law: str, data: st.DataObject) -> None:
    """With ``norm="axis"`` every coordinate obeys its own bound: ``|f_i| <= F_i``."""
    n = data.draw(st.integers(1, 3), label="n")
    F = data.draw(st.lists(log_floats(1e-2, 1e4), min_size=n, max_size=n), label="F")
    V = data.draw(st.lists(log_floats(1e-2, 10.0), min_size=n, max_size=n), label="V")
    g = {"F": tuple(F)}
    if law == "vbpsmc":
        g["V"] = tuple(V)
    pds, ps = data.draw(sequences(n=n), label="p_d, p")
    pds = pds * (1.0 + data.draw(HUGE, label="gain of the errors"))
    out = run_pkg(LAWS[law](norm="axis", **g), pds, ps)
    assert np.all(np.abs(out["f"]) <= np.asarray(F) * (1 + 1e-12))
    if law == "vbpsmc":
        assert np.all(np.abs(out["u"]) <= np.asarray(V) * (1 + 1e-12))


# ---------------------------------------------------------------------------------------------
# Ideal point mass: the point-to-point experiment of Sec. III, simulated
# ---------------------------------------------------------------------------------------------

MASS = 5.0
GOAL = np.array([0.2, 0.0])
START = np.array([-0.2, 0.0])


def simulate(servo: Any, seconds: float = 4.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Step from START to GOAL at t = 0 (from rest); semi-implicit Euler at ``T``.

    Returns:
        Times, positions and velocities, one row per tick (row 0 = the initial state).
    """
    T = PAPER_GAINS["T"]
    x, v = START.copy(), np.zeros(2)
    servo.reset(x)
    xs, vs = [x.copy()], [v.copy()]
    for _ in range(round(seconds / T)):
        f = servo.step(GOAL, x)
        v = v + T * f / MASS
        x = x + T * v
        xs.append(x.copy())
        vs.append(v.copy())
    return np.arange(len(xs)) * T, np.array(xs), np.array(vs)


@pytest.fixture(scope="module")
def point_mass_runs() -> dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """The three laws with the paper's gains (V = 0.4 m/s) on the point mass."""
    return {"pid": simulate(PID()), "psmc": simulate(PSMC()), "vbpsmc": simulate(VBPSMC())}


class RefServo:
    """The literal reference behind the package's ``reset``/``step`` interface."""

    def __init__(self, law: str) -> None:
        self.ref = Ref(law)

    def reset(self, p: np.ndarray) -> None:
        """Reset at ``p``."""
        self.ref.reset(p)

    def step(self, p_d: np.ndarray, p: np.ndarray) -> np.ndarray:
        """One tick; the force."""
        return self.ref.step(p_d, p)["f"]


@pytest.mark.parametrize("law", list(LAWS))
def test_point_mass_closed_loop_matches_reference(point_mass_runs: dict, law: str) -> None:
    """The closed-loop trajectory equals that of the literal reference law."""
    _, x, v = point_mass_runs[law]
    _, x_ref, v_ref = simulate(RefServo(law))
    np.testing.assert_allclose(x, x_ref, rtol=0, atol=1e-9)
    np.testing.assert_allclose(v, v_ref, rtol=0, atol=1e-7 * np.max(np.abs(v_ref)))


def test_point_mass_vbpsmc_cruises_at_v(point_mass_runs: dict) -> None:
    """VB-PSMC: speed constant at V in the middle of the motion, never far above V."""
    _, x, v = point_mass_runs["vbpsmc"]
    speed = np.linalg.norm(v, axis=-1)
    middle = (x[:, 0] > -0.1) & (x[:, 0] < 0.1)  # the middle half of the path
    assert middle.sum() > 100
    assert abs(np.median(speed[middle]) - PAPER_GAINS["V"]) <= 0.01 * PAPER_GAINS["V"]
    # The object lags the proxy while ||f|| = F (F/m = 16 m/s^2) and then catches up with a
    # transient velocity overshoot of the coupling: 0.47 m/s with the literal law (28).
    assert speed.max() <= 1.25 * PAPER_GAINS["V"]
    assert np.all(speed[x[:, 0] > 0.0] <= 1.01 * PAPER_GAINS["V"])  # settled after the transient


@pytest.mark.parametrize("law", ["psmc", "vbpsmc"])
def test_point_mass_no_overshoot(point_mass_runs: dict, law: str) -> None:
    """PSMC and VB-PSMC approach the goal without overshoot and settle there."""
    _, x, _ = point_mass_runs[law]
    assert np.max(x[:, 0] - GOAL[0]) <= 1e-4
    assert np.max(np.abs(x[:, 1])) <= 1e-9
    assert np.linalg.norm(x[-1] - GOAL) < 1e-4


def test_point_mass_psmc_speed_not_bounded(point_mass_runs: dict) -> None:
    """PSMC's peak speed exceeds V (its weakness that VB-PSMC fixes)."""
    _, _, v = point_mass_runs["psmc"]
    assert np.linalg.norm(v, axis=-1).max() > 1.5 * PAPER_GAINS["V"]


def test_point_mass_pid_overshoots(point_mass_runs: dict) -> None:
    """PID (same K, B, L) overshoots the goal by more than 1 cm."""
    _, x, _ = point_mass_runs["pid"]
    assert np.max(x[:, 0] - GOAL[0]) > 0.01


@pytest.mark.parametrize("law", ["psmc", "vbpsmc"])
def test_point_mass_final_approach_time_constant_is_h(point_mass_runs: dict, law: str) -> None:
    """The final approach is exponential with time constant H (sliding on sigma = 0, eq. 11b)."""
    t, x, _ = point_mass_runs[law]
    dist = np.linalg.norm(x - GOAL, axis=-1)
    sel = (dist < 0.03) & (dist > 3e-4)
    sel &= np.arange(len(t)) > np.argmax(dist < 0.03)  # the final approach only
    assert sel.sum() > 100
    slope, _ = np.polyfit(t[sel], np.log(dist[sel]), 1)
    tau = -1.0 / slope
    assert abs(tau - PAPER_GAINS["H"]) <= 0.1 * PAPER_GAINS["H"]


# ---------------------------------------------------------------------------------------------
# Configuration
# ---------------------------------------------------------------------------------------------

BAD = [
    ("K", 0.0),
    ("B", -1.0),
    ("L", math.nan),
    ("H", 0.0),
    ("T", 0.0),
    ("F", 0.0),
    ("V", -1.0),
    ("V", math.nan),
    ("K", INF),
    ("B", INF),
    ("L", INF),
    ("T", INF),
    ("H", INF),
    ("F", -INF),
    ("F", math.nan),
]


@pytest.mark.parametrize(
    ("law", "field", "value"),
    [(law, f, v) for law in LAWS for f, v in BAD if f in GAIN_NAMES[law]],
)
def test_bad_gain_raises_naming_field(law: str, field: str, value: float) -> None:
    """Non-positive, NaN (or, except F and V, infinite) gains raise, naming the parameter."""
    with pytest.raises(ValueError, match=rf"\b{field}\b"):
        LAWS[law](**{field: value})
    with pytest.raises(ValueError, match=rf"\b{field}\b"):
        make_servo(law, **{field: value})
    if law == "vbpsmc":
        with pytest.raises(ValueError, match=rf"\b{field}\b"):
            VBPSMCConfig(**{field: value})


@pytest.mark.parametrize("norm", ["l2", "axis"])
def test_inf_bounds_mean_no_bound(norm: str) -> None:
    """``F = inf`` and ``V = inf`` are accepted and mean no bound.

    On a sequence that saturates the paper's finite bounds (a 0.3 m command step, the arm
    lagging), a law with an infinite bound is the unbounded law: the literal reference without
    that saturation (``X sat(x/X) = x``), with ``f = f*`` (and ``u = u*``) bit for bit and a
    force beyond the finite ``F``.
    """
    assert PSMCConfig(F=INF).F == INF and VBPSMCConfig(V=INF).V == INF
    rng = np.random.default_rng(0)
    ticks = 300
    pds = np.zeros((ticks + 1, 2))
    pds[1:] = (0.3, -0.1)
    ps = np.cumsum(1e-4 * rng.standard_normal((ticks + 1, 2)), axis=0)
    finite = run_pkg(VBPSMC(norm=norm), pds, ps)  # F = 80 N, V = 0.4 m/s
    for k in ("f", "u"):
        assert not np.allclose(finite[k], finite[k + "_star"])  # both bounds saturate here
    F = PAPER_GAINS["F"]
    cases = [("psmc", {"F": INF}), ("vbpsmc", {"F": INF, "V": INF}), ("vbpsmc", {"F": INF}),
             ("vbpsmc", {"V": INF})]  # fmt: skip
    for law, bounds in cases:
        pkg = run_pkg(LAWS[law](norm=norm, **bounds), pds, ps)
        assert_matches(pkg, run_ref(Ref(law, norm, **bounds), pds, ps), law)
        if bounds.get("F") == INF:
            np.testing.assert_array_equal(pkg["f"], pkg["f_star"], err_msg=f"{law} {bounds}")
            assert np.max(np.abs(pkg["f"])) > 10 * F, (law, bounds)
        if bounds.get("V") == INF:
            np.testing.assert_array_equal(pkg["u"], pkg["u_star"], err_msg=f"{law} {bounds}")


@pytest.mark.parametrize("law", list(LAWS))
def test_defaults_are_paper_gains(law: str) -> None:
    """Defaults equal the paper's experiment (Sec. III) and behave like explicit gains."""
    assert PAPER_GAINS == {
        "K": 80000.0,
        "B": 600.0,
        "L": 100000.0,
        "T": 0.001,
        "F": 80.0,
        "H": 0.2,
        "V": 0.4,
    }
    rng = np.random.default_rng(0)
    pds = np.cumsum(0.01 * rng.standard_normal((30, 2)), axis=0)
    ps = np.cumsum(0.01 * rng.standard_normal((30, 2)), axis=0)
    explicit = {k: PAPER_GAINS[k] for k in GAIN_NAMES[law]}
    a = run_pkg(LAWS[law](), pds, ps)
    b = run_pkg(make_servo(law, **explicit), pds, ps)
    np.testing.assert_array_equal(a["f"], b["f"])
    assert_matches(a, run_ref(Ref(law), pds, ps), law)


def test_unknown_keyword_raises() -> None:
    """Unknown keywords (including gains another law has) raise ValueError."""
    for bad in ({"F": 80.0}, {"H": 0.2}, {"V": 0.4}, {"gain": 1.0}):
        with pytest.raises(ValueError, match=next(iter(bad))):
            PID(**bad)
    with pytest.raises(ValueError, match="V"):
        PSMC(V=0.4)
    with pytest.raises(ValueError, match="Kp"):
        VBPSMC(Kp=1.0)
    with pytest.raises(ValueError, match="V"):
        make_servo("psmc", V=0.4)


def test_make_servo_names() -> None:
    """``make_servo`` builds each law by name; an unknown name lists the valid ones."""
    assert type(make_servo("pid")) is PID
    assert type(make_servo("psmc", F=10.0)) is PSMC
    assert type(make_servo("vbpsmc", V=0.1)) is VBPSMC
    with pytest.raises(ValueError) as info:
        make_servo("smc")
    for name in ("pid", "psmc", "vbpsmc"):
        assert name in str(info.value)


def test_config_objects() -> None:
    """A config instance can be passed positionally; keywords override its fields."""
    rng = np.random.default_rng(5)
    pds = np.cumsum(0.05 * rng.standard_normal((40, 2)), axis=0)
    ps = np.zeros((40, 2))
    a = run_pkg(VBPSMC(VBPSMCConfig(F=20.0, V=0.1)), pds, ps)
    b = run_pkg(VBPSMC(F=20.0, V=0.1), pds, ps)
    c = run_pkg(VBPSMC(VBPSMCConfig(F=20.0), V=0.1), pds, ps)
    np.testing.assert_array_equal(a["f"], b["f"])
    np.testing.assert_array_equal(a["f"], c["f"])
    assert_matches(a, run_ref(Ref("vbpsmc", F=20.0, V=0.1), pds, ps), "vbpsmc")
    with pytest.raises(ValueError, match="K"):
        PIDConfig(K=-5.0)


@pytest.mark.parametrize(
    ("law", "field"), [(law, f) for law in LAWS for f in GAIN_NAMES[law] if f != "T"]
)
def test_vector_gains_rejected_with_l2(law: str, field: str) -> None:
    """With ``norm="l2"`` per-coordinate gains are rejected (eqs. 26-27 need scalars)."""
    value = (1.0, 2.0)
    with pytest.raises(ValueError, match=rf"\b{field}\b"):
        LAWS[law](**{field: value})


def test_vector_t_rejected() -> None:
    """The sampling interval is one scalar even with ``norm="axis"``."""
    with pytest.raises(ValueError, match=r"\bT\b"):
        PSMC(T=(0.001, 0.002), norm="axis")


def test_mismatched_vector_lengths_rejected() -> None:
    """Per-coordinate gains must agree in length, and with the positions' ``n``."""
    with pytest.raises(ValueError):
        PSMC(K=(1e4, 2e4), B=(100.0, 200.0, 300.0), norm="axis")
    with pytest.raises(ValueError):
        VBPSMC(F=(10.0, 20.0), V=(0.1, 0.2, 0.3), norm="axis")
    servo = PSMC(K=(1e4, 2e4, 3e4), norm="axis")
    with pytest.raises(ValueError):
        servo.reset(np.zeros(2))


@pytest.mark.parametrize("bad", [(1.0, 0.0), (1.0, math.nan), (1.0, -2.0)])
def test_bad_vector_entry_raises(bad: tuple[float, float]) -> None:
    """A bad entry of a per-coordinate gain raises, naming the parameter."""
    with pytest.raises(ValueError, match=r"\bH\b"):
        PSMC(H=bad, norm="axis")


AXIS_GAINS = {
    "K": (80000.0, 20000.0, 5000.0),
    "B": (600.0, 300.0, 50.0),
    "L": (1e5, 3e4, 10.0),
    "F": (80.0, 15.0, INF),
    "H": (0.2, 0.05, 0.7),
    "V": (0.4, INF, 0.05),
}


@pytest.mark.parametrize("law", list(LAWS))
@settings(max_examples=30, deadline=None)
@given(pdps=sequences(n=3, max_ticks=25))
def test_axis_vector_gains_are_independent_scalar_servos(
    law: str, pdps: tuple[np.ndarray, np.ndarray]
) -> None:
    """``norm="axis"`` with vector gains: coordinate i is the 1-D law with gains i."""
    pds, ps = pdps
    names = GAIN_NAMES[law].replace("T", "")
    vec = {k: AXIS_GAINS[k] for k in names}
    out = run_pkg(LAWS[law](norm="axis", **vec), pds, ps)
    assert_matches(out, run_ref(Ref(law, "axis", **vec), pds, ps), law)
    for i in range(3):
        gi = {k: v[i] for k, v in vec.items()}
        pd_i, p_i = pds[:, i : i + 1], ps[:, i : i + 1]
        ref_i = run_ref(Ref(law, **gi), pd_i, p_i)
        assert_matches({k: v[:, i : i + 1] for k, v in out.items()}, ref_i, law)
        assert_matches(run_pkg(LAWS[law](**gi), pd_i, p_i), ref_i, law)


def test_l2_and_axis_differ_when_saturated() -> None:
    """The norm matters once the bound is active: l2 bounds the vector, axis each coordinate."""
    servo_l2, servo_ax = PSMC(), PSMC(norm="axis")
    for s in (servo_l2, servo_ax):
        s.reset(np.zeros(2))
    f2 = servo_l2.step(np.array([0.5, 0.5]), np.zeros(2))
    fa = servo_ax.step(np.array([0.5, 0.5]), np.zeros(2))
    np.testing.assert_allclose(f2, [80 / math.sqrt(2)] * 2, rtol=1e-12)
    np.testing.assert_allclose(fa, [80.0, 80.0], rtol=1e-12)


# ---------------------------------------------------------------------------------------------
# Reset and input checking
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("law", list(LAWS))
def test_reset_state(law: str) -> None:
    """After ``reset(p)`` the proxy is at ``p`` and ``a = 0``; holding still gives zero force."""
    p = np.array([[0.1, -0.3], [2.0, 0.5], [0.0, 0.0]])
    servo = LAWS[law]()
    servo.reset(p)
    np.testing.assert_array_equal(servo.proxy, p)
    np.testing.assert_array_equal(servo.integral, np.zeros_like(p))
    f = servo.step(p, p)
    np.testing.assert_array_equal(f, np.zeros_like(p))
    np.testing.assert_allclose(servo.proxy, p, rtol=0, atol=0)


@pytest.mark.parametrize("law", list(LAWS))
def test_reset_clears_history(law: str) -> None:
    """A second ``reset`` forgets the earlier run: the servo behaves like a fresh one."""
    rng = np.random.default_rng(11)
    pds = np.cumsum(0.05 * rng.standard_normal((30, 2)), axis=0)
    ps = np.cumsum(0.05 * rng.standard_normal((30, 2)), axis=0)
    used = LAWS[law]()
    run_pkg(used, pds[::-1], ps[::-1])
    again = run_pkg(used, pds, ps)
    fresh = run_pkg(LAWS[law](), pds, ps)
    for k in again:
        np.testing.assert_array_equal(again[k], fresh[k], err_msg=k)


@pytest.mark.parametrize("law", ["psmc", "vbpsmc"])
def test_reset_command_sets_first_desired_velocity(law: str) -> None:
    """``reset(p, p_d0)`` makes ``v_d(1) = (p_d(1) - p_d0)/T``: u* shifts by H/(H+T) ∇/T (28a)."""
    T, H = PAPER_GAINS["T"], PAPER_GAINS["H"]
    p = np.array([0.1, 0.2])
    pd0 = np.array([0.1003, 0.1998])
    pd1 = np.array([0.1001, 0.2001])
    with_pd0, without = LAWS[law](F=INF), LAWS[law](F=INF)
    with_pd0.reset(p, pd0)
    without.reset(p)
    f_a = with_pd0.step(pd1, p)
    f_b = without.step(pd1, p)
    assert np.all(np.abs(f_a - f_b) > 1.0)
    du_star = H / (H + T) * (p - pd0) / T
    np.testing.assert_allclose(with_pd0.u_star - without.u_star, du_star, rtol=1e-9)
    M = PAPER_GAINS["L"] * T**2 + PAPER_GAINS["K"] * T + PAPER_GAINS["B"]
    np.testing.assert_allclose(f_a - f_b, M * du_star, rtol=1e-9)  # (28c)/(29a), below V
    for servo, pd_prev in ((with_pd0, pd0), (without, None)):
        ref = Ref(law, F=INF)
        ref.reset(p, pd_prev)
        np.testing.assert_allclose(servo.force, ref.step(pd1, p)["f"], rtol=1e-9)


def test_pid_ignores_reset_command() -> None:
    """PID (34) has no ``v_d`` term, so the command given at reset does not matter."""
    a, b = PID(), PID()
    a.reset(np.zeros(2), np.array([0.3, 0.1]))
    b.reset(np.zeros(2))
    np.testing.assert_array_equal(a.step(np.ones(2), np.zeros(2)), b.step(np.ones(2), np.zeros(2)))


@pytest.mark.parametrize("law", list(LAWS))
def test_step_without_reset_resets_at_p(law: str) -> None:
    """A never-reset servo is reset at ``p`` on its first step."""
    rng = np.random.default_rng(2)
    pds = np.cumsum(0.05 * rng.standard_normal((10, 2)), axis=0)
    ps = np.cumsum(0.05 * rng.standard_normal((10, 2)), axis=0)
    lazy = LAWS[law]()
    got = np.stack([lazy.step(pd, p) for pd, p in zip(pds, ps, strict=True)])
    ref = Ref(law)
    ref.reset(ps[0])
    want = np.stack([ref.step(pd, p)["f"] for pd, p in zip(pds, ps, strict=True)])
    np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-9 * np.max(np.abs(want)))


@pytest.mark.parametrize("law", list(LAWS))
@pytest.mark.parametrize("bad", [math.nan, INF, -INF])
def test_non_finite_input_raises(law: str, bad: float) -> None:
    """Non-finite ``p_d`` or ``p`` raise ValueError (in step and reset)."""
    servo = LAWS[law]()
    servo.reset(np.zeros(2))
    with pytest.raises(ValueError):
        servo.step(np.array([0.0, bad]), np.zeros(2))
    with pytest.raises(ValueError):
        servo.step(np.zeros(2), np.array([bad, 0.0]))
    with pytest.raises(ValueError):
        LAWS[law]().reset(np.array([bad, 0.0]))
    with pytest.raises(ValueError):
        LAWS[law]().reset(np.zeros(2), np.array([bad, 0.0]))


@pytest.mark.parametrize("law", list(LAWS))
@pytest.mark.parametrize(
    ("pd_shape", "p_shape"), [((3,), (2,)), ((2,), (3,)), ((1, 2), (2,)), ((2, 2), (2, 2))]
)
def test_wrong_shape_raises(law: str, pd_shape: Sequence[int], p_shape: Sequence[int]) -> None:
    """Inputs must have the shape given at reset."""
    servo = LAWS[law]()
    servo.reset(np.zeros(2))
    with pytest.raises(ValueError):
        servo.step(np.zeros(pd_shape), np.zeros(p_shape))


def test_scalar_position_rejected() -> None:
    """Positions need a last axis ``n``."""
    with pytest.raises(ValueError):
        PSMC().reset(np.float64(0.0))


def test_pid_example_from_docstring_analytic() -> None:
    """PID, one tick from rest with a 1 mm error: ``f = K e + B e/T + L T e``."""
    pid = PID()
    pid.reset(np.zeros(2))
    e = 1e-3
    f = pid.step(np.array([e, 0.0]), np.zeros(2))
    K, B, L, T = (PAPER_GAINS[s] for s in "KBLT")
    np.testing.assert_allclose(f, [K * e + B * e / T + L * T * e, 0.0], rtol=1e-12)
