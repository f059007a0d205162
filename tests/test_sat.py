"""Property tests of ``sat`` against Section II-A of the paper (eqs. 1-9).

``sat(x, X)`` is the scaled saturation ``X sat(x / X)`` with the unit saturation of eq. (3),
taken over the last axis; ``norm="axis"`` saturates each coordinate on its own (clip).
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from vbpsmc_gym.servos import sat

SETTINGS = settings(max_examples=80, deadline=None)

# Coordinates spanning tiny, unit-scale and huge magnitudes so both branches of (3) are hit.
coord = st.one_of(
    st.floats(-1.5, 1.5, allow_nan=False, allow_infinity=False),
    st.floats(-1e6, 1e6, allow_nan=False, allow_infinity=False),
    st.floats(-1e-6, 1e-6, allow_nan=False, allow_infinity=False),
)
dims = st.integers(1, 4)
positive = st.floats(1e-3, 1e3, allow_nan=False, allow_infinity=False)


@st.composite
def vectors(draw: st.DrawFn, n: int | None = None) -> np.ndarray:
    """A vector of ``n`` (or 1..4) coordinates."""
    n = draw(dims) if n is None else n
    return draw(hnp.arrays(np.float64, n, elements=coord))


@st.composite
def unit_vectors(draw: st.DrawFn, n: int) -> np.ndarray:
    """A unit vector in R^n."""
    v = draw(hnp.arrays(np.float64, n, elements=st.floats(-1, 1)))
    assume(np.linalg.norm(v) > 1e-3)
    return v / np.linalg.norm(v)


def sgn_holds(y: np.ndarray, x: np.ndarray, X: float = 1.0, Y: float = 1.0) -> bool:
    """Whether ``y = X sgn(Y (x - y))`` in the set-valued sense of eqs. (1), (2), up to rounding.

    ``y = X z / ||z||`` (``z = Y (x - y)``) is checked in the multiplied-out form
    ``||z|| y = X z`` with ``||y|| = X``, which stays well conditioned when ``z`` is tiny.
    """
    z = Y * (x - y)
    nz = np.linalg.norm(z)
    if nz == 0.0:
        return bool(np.linalg.norm(y) <= X * (1 + 1e-12))
    on_sphere = abs(np.linalg.norm(y) - X) <= 1e-12 * X
    atol = 1e-13 * X * Y * max(float(np.linalg.norm(x)), X)
    return bool(on_sphere and np.allclose(nz * y, X * z, rtol=0, atol=atol))


def test_eq3_examples() -> None:
    """The two branches of eq. (3) on analytic examples."""
    np.testing.assert_array_equal(sat(np.array([0.3, -0.4])), [0.3, -0.4])
    np.testing.assert_allclose(sat(np.array([3.0, -4.0])), [0.6, -0.8], rtol=1e-15)
    np.testing.assert_allclose(sat(np.array([3.0, 4.0]), 10.0), [3.0, 4.0], rtol=1e-15)
    np.testing.assert_allclose(sat(np.array([30.0, 40.0]), 10.0), [6.0, 8.0], rtol=1e-15)
    np.testing.assert_array_equal(sat(np.zeros(3)), np.zeros(3))


@SETTINGS
@given(vectors())
def test_theorem1_sat_solves_sgn_equation(x: np.ndarray) -> None:
    """Theorem 1, (<=): ``y = sat(x)`` satisfies ``y = sgn(x - y)`` (eqs. 2, 5)."""
    y = sat(x)
    assert y.shape == x.shape
    assert np.all(np.isfinite(y))
    nx = np.linalg.norm(x)
    if nx <= 1.0:
        np.testing.assert_array_equal(y, x)  # second branch of (5): y = x, ||y|| <= 1
    else:
        assert sgn_holds(y, x)  # first branch of (5): y = (x - y)/||x - y||, x != y
        np.testing.assert_allclose(y, x / nx, rtol=1e-14, atol=1e-15)


@SETTINGS
@given(dims.flatmap(lambda n: st.tuples(unit_vectors(n), st.floats(0.0, 1.0))))
def test_theorem1_converse_inside(yr: tuple[np.ndarray, float]) -> None:
    """Theorem 1, (=>), second branch: ``x = y`` with ``||y|| <= 1`` forces ``sat(x) = y``."""
    u, r = yr
    y = r * u
    assert sgn_holds(y, y)  # y = sgn(o) holds for any ||y|| <= 1
    np.testing.assert_array_equal(sat(y.copy()), y)


@SETTINGS
@given(
    dims.flatmap(lambda n: st.tuples(unit_vectors(n), st.floats(1e-9, 1e6))),
)
def test_theorem1_converse_outside(yr: tuple[np.ndarray, float]) -> None:
    """Theorem 1, (=>), first branch: unit ``y`` with ``x - y = r y``, ``r > 0``, is ``sat(x)``."""
    y, r = yr
    x = (1.0 + r) * y  # then x - y = r y, so y = (x - y)/||x - y||
    assert sgn_holds(y, x)
    np.testing.assert_allclose(sat(x), y, rtol=0, atol=1e-14)


@SETTINGS
@given(
    dims.flatmap(lambda n: st.tuples(vectors(n), unit_vectors(n))),
)
def test_theorem1_uniqueness_outside(xy: tuple[np.ndarray, np.ndarray]) -> None:
    """For ``||x|| > 1`` the only unit ``y`` positively parallel to ``x - y`` is ``sat(x)``."""
    x, y = xy
    assume(np.linalg.norm(x) > 1.0 + 1e-6)
    s = sat(x)
    assert sgn_holds(s, x)
    if np.linalg.norm(y - x / np.linalg.norm(x)) > 1e-6:
        assert not sgn_holds(y, x)
        assert np.linalg.norm(sat(x) - y) > 1e-7


@SETTINGS
@given(vectors(), positive, positive)
def test_corollary1(x: np.ndarray, X: float, Y: float) -> None:
    """Corollary 1 (eq. 8): ``y = X sat(x/X)`` solves ``y = X sgn(Y (x - y))``."""
    y = sat(x, X)
    np.testing.assert_allclose(y, X * sat(x / X), rtol=1e-13, atol=1e-300)
    if np.linalg.norm(x) <= X:
        np.testing.assert_allclose(y, x, rtol=1e-15, atol=0)
        assert np.linalg.norm(y) <= X * (1 + 1e-15)
    else:
        assert sgn_holds(y, x, X, Y)


@SETTINGS
@given(
    dims.flatmap(lambda n: st.tuples(unit_vectors(n), st.floats(1e-9, 1e6))),
    positive,
    positive,
    st.booleans(),
)
def test_corollary1_converse(
    yr: tuple[np.ndarray, float], X: float, Y: float, inside: bool
) -> None:
    """Corollary 1, (=>): every solution of ``y = X sgn(Y (x - y))`` equals ``X sat(x/X)``."""
    u, r = yr
    if inside:
        y = X * min(r, 1.0) * u
        x = y.copy()
    else:
        y = X * u
        x = y + r * y
    assert sgn_holds(y, x, X, Y)
    np.testing.assert_allclose(sat(x, X), y, rtol=1e-13, atol=1e-14 * X)


@SETTINGS
@given(
    hnp.arrays(
        np.float64,
        hnp.array_shapes(min_dims=1, max_dims=3, max_side=4),
        elements=st.floats(-1e300, 1e300),
    ),
    st.sampled_from(["l2", "axis"]),
)
def test_inf_bound_is_identity(x: np.ndarray, norm: str) -> None:
    """``X = inf`` means no bound: ``x`` is returned unchanged, never ``inf * 0 = nan``."""
    y = sat(x, np.inf, norm=norm)
    assert y.shape == x.shape
    np.testing.assert_array_equal(y, x)


@SETTINGS
@given(
    dims.flatmap(
        lambda n: st.tuples(
            hnp.arrays(np.float64, (3, n), elements=coord),
            hnp.arrays(np.float64, n, elements=st.one_of(positive, st.just(np.inf))),
        )
    )
)
def test_axis_norm_is_clip(xb: tuple[np.ndarray, np.ndarray]) -> None:
    """``norm="axis"`` is the per-coordinate clip with a per-coordinate bound."""
    x, b = xb
    np.testing.assert_array_equal(sat(x, b, norm="axis"), np.clip(x, -b, b))
    np.testing.assert_array_equal(sat(x, 1.0, norm="axis"), np.clip(x, -1.0, 1.0))


@SETTINGS
@given(hnp.arrays(np.float64, (5, 1), elements=coord), positive)
def test_one_dimensional_l2_is_clip(x: np.ndarray, X: float) -> None:
    """For ``n = 1`` the sat of eq. (3) is the scalar saturation (clip)."""
    np.testing.assert_allclose(sat(x, X), np.clip(x, -X, X), rtol=1e-15, atol=0)


@SETTINGS
@given(
    hnp.arrays(
        np.float64,
        hnp.array_shapes(min_dims=1, max_dims=4, max_side=3),
        elements=coord,
    ),
    positive,
    st.sampled_from(["l2", "axis"]),
)
def test_shapes_and_rows_independent(x: np.ndarray, X: float, norm: str) -> None:
    """Shape ``(..., n)`` is preserved; every leading index is saturated on its own."""
    y = sat(x, X, norm=norm)
    assert y.shape == x.shape
    flat_x = x.reshape(-1, x.shape[-1])
    flat_y = y.reshape(-1, x.shape[-1])
    for row_x, row_y in zip(flat_x, flat_y, strict=True):
        np.testing.assert_array_equal(sat(row_x, X, norm=norm), row_y)


def test_input_not_modified() -> None:
    """``sat`` does not write into its argument."""
    x = np.array([[3.0, 4.0], [0.1, 0.2]])
    before = x.copy()
    sat(x)
    sat(x, 2.0, norm="axis")
    np.testing.assert_array_equal(x, before)


@pytest.mark.parametrize("bound", [0.0, -1.0, np.nan, -np.inf])
@pytest.mark.parametrize("norm", ["l2", "axis"])
def test_bad_bound_raises(bound: float, norm: str) -> None:
    """Non-positive or NaN bounds raise ValueError."""
    with pytest.raises(ValueError, match="bound"):
        sat(np.ones(2), bound, norm=norm)


def test_bad_vector_bound_raises() -> None:
    """A bad entry in a per-coordinate bound raises; l2 needs a single scalar bound."""
    with pytest.raises(ValueError, match="bound"):
        sat(np.ones(2), np.array([1.0, 0.0]), norm="axis")
    with pytest.raises(ValueError, match="bound"):
        sat(np.ones(2), np.array([1.0, 2.0]), norm="l2")


@pytest.mark.parametrize("norm", ["l1", "L2", "", None, "inf"])
def test_bad_norm_raises(norm: object) -> None:
    """Unknown norms raise ValueError."""
    with pytest.raises(ValueError, match="norm"):
        sat(np.ones(2), 1.0, norm=norm)  # type: ignore[arg-type]
