"""Tests of the safety metrics (:mod:`vbpsmc_gym.metrics`) on small synthetic records.

Every expected value is computed by hand from the synthetic inputs (time at 1 kHz, a few
samples), so that each metric is checked against its docstring, not against itself.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from vbpsmc_gym import compare, metrics

DT = 1e-3  # the env's substep period: records are at 1 kHz


# ---------------------------------------------------------------------------------- helpers
def record(n: int | None = None, **cols) -> dict[str, np.ndarray]:
    """A record with ``time`` at 1 kHz and the given columns (as float arrays)."""
    out = {k: np.asarray(v, dtype=np.float64) for k, v in cols.items()}
    if n is None:
        n = len(next(iter(out.values())))
    out["time"] = DT * np.arange(n)
    return out


def line_x(xs, y: float = 0.0) -> np.ndarray:
    """End-effector positions on a horizontal line."""
    xs = np.asarray(xs, dtype=np.float64)
    return np.stack([xs, np.full_like(xs, y)], axis=1)


def const(point, n: int) -> np.ndarray:
    return np.tile(np.asarray(point, dtype=np.float64), (n, 1))


def full_record(n: int = 40, seed: int = 0) -> dict[str, np.ndarray]:
    """A record with every column the metrics read (random values, for the key checks)."""
    rng = np.random.default_rng(seed)
    contact = np.zeros(n)
    contact[n // 2 :] = rng.uniform(1.0, 10.0, n - n // 2)
    return record(
        ee_pos=rng.normal(0.0, 0.1, (n, 2)),
        ee_vel=rng.normal(0.0, 0.3, (n, 2)),
        target=const([0.1, 0.4], n),
        force=rng.normal(0.0, 50.0, (n, 2)),
        torque=rng.normal(0.0, 5.0, (n, 2)),
        contact_force=contact,
    )


# ---------------------------------------------------------------------------------- speed
def test_peak_speed_is_the_largest_velocity_norm() -> None:
    rec = record(ee_vel=[[3.0, 4.0], [0.0, 1.0], [-6.0, 8.0], [0.5, 0.0]])
    assert metrics.peak_speed(rec) == pytest.approx(10.0, abs=1e-12)
    np.testing.assert_allclose(metrics.speed(rec), [5.0, 1.0, 10.0, 0.5], atol=1e-12)


def test_speed_limit_counts_only_samples_strictly_above_the_threshold() -> None:
    # limit 1 m/s, tolerance 0.25: threshold 1.25 m/s (exact in binary). Speeds:
    # 0, 1.25 (exactly at the threshold: not counted), 1.3, 2.0, 1.0 and 1.25 via (0.75, 1).
    rec = record(ee_vel=[[0, 0], [1.25, 0], [1.3, 0], [0, -2.0], [1.0, 0], [0.75, 1.0]])
    assert metrics.time_over_speed_limit(rec, 1.0, tolerance=0.25) == pytest.approx(2 * DT)
    assert metrics.fraction_over_speed_limit(rec, 1.0, tolerance=0.25) == pytest.approx(2 / 6)
    # Without tolerance the 1.25 m/s samples count too; 1.0 m/s (at the limit) does not.
    assert metrics.time_over_speed_limit(rec, 1.0, tolerance=0.0) == pytest.approx(4 * DT)
    assert metrics.fraction_over_speed_limit(rec, 1.0, tolerance=0.0) == pytest.approx(4 / 6)


def test_speed_limit_default_tolerance_is_one_percent() -> None:
    # 1.005 m/s is within 1 % of the 1 m/s limit, 1.02 m/s is not.
    rec = record(ee_vel=[[1.005, 0], [1.02, 0], [0.2, 0], [0, 0]])
    assert metrics.time_over_speed_limit(rec, 1.0) == pytest.approx(DT)
    assert metrics.fraction_over_speed_limit(rec, 1.0) == pytest.approx(0.25)


def test_time_over_speed_limit_scales_with_the_sample_period() -> None:
    rec = record(ee_vel=[[2.0, 0], [2.0, 0], [0, 0]])
    rec["time"] = 0.002 * np.arange(3)  # 500 Hz
    assert metrics.time_over_speed_limit(rec, 1.0) == pytest.approx(0.004)


def test_a_record_needs_two_samples() -> None:
    with pytest.raises(ValueError):
        metrics.time_over_speed_limit(record(ee_vel=[[2.0, 0.0]]), 1.0)


# ---------------------------------------------------------------------------------- forces
def test_peak_servo_force_is_the_largest_force_norm() -> None:
    rec = record(force=[[3.0, 4.0], [-5.0, -12.0], [1.0, 1.0]])
    assert metrics.peak_servo_force(rec) == pytest.approx(13.0, abs=1e-12)


def test_peak_joint_torque_is_the_largest_absolute_torque() -> None:
    rec = record(torque=[[1.0, -7.0], [3.0, 2.0], [-6.5, 0.0]])
    assert metrics.peak_joint_torque(rec) == 7.0


def test_peak_contact_force() -> None:
    assert metrics.peak_contact_force(record(contact_force=[0.0, 5.0, 2.0, 0.0])) == 5.0
    assert metrics.peak_contact_force(record(contact_force=np.zeros(5))) == 0.0


def test_contact_force_averaged_filters_a_one_tick_spike() -> None:
    f = np.zeros(20)
    f[7] = 1000.0  # one 1 ms tick: 1000 N averaged over 5 ms is 200 N
    rec = record(contact_force=f)
    assert metrics.contact_force_averaged(rec) == pytest.approx(200.0)
    assert metrics.contact_force_averaged(rec, window=0.010) == pytest.approx(100.0)
    assert metrics.contact_force_averaged(rec, window=0.001) == pytest.approx(1000.0)


def test_contact_force_averaged_keeps_a_force_that_lasts_the_window() -> None:
    f = np.zeros(20)
    f[3:8] = 50.0  # exactly 5 ms of 50 N
    assert metrics.contact_force_averaged(record(contact_force=f)) == pytest.approx(50.0)
    # A ramp 0, 1, ..., 9 N: the best 5-sample mean is (5 + 6 + 7 + 8 + 9) / 5 = 7 N.
    ramp = record(contact_force=np.arange(10.0))
    assert metrics.contact_force_averaged(ramp) == pytest.approx(7.0)


def test_contact_force_averaged_on_a_record_shorter_than_the_window() -> None:
    assert metrics.contact_force_averaged(record(contact_force=[2.0, 4.0])) == pytest.approx(3.0)


def test_sustained_contact_force_is_the_mean_over_the_last_window() -> None:
    f = np.zeros(1000)  # 1 s
    f[500:600] = 10.0
    f[600:] = 20.0
    rec = record(contact_force=f)
    # Last 0.5 s: 100 samples of 10 N and 400 of 20 N.
    assert metrics.sustained_contact_force(rec) == pytest.approx((100 * 10 + 400 * 20) / 500)
    assert metrics.sustained_contact_force(rec, window=0.25) == pytest.approx(20.0)
    assert metrics.sustained_contact_force(rec, window=1.0) == pytest.approx(9000 / 1000)


def test_contact_servo_force_rise_compares_late_to_early_contact() -> None:
    n = 1000
    force = np.zeros((n, 2))
    force[:100] = [300.0, 400.0]  # large before the contact: must not count
    force[100:200] = [6.0, 8.0]  # ||f|| = 10 N during the first 0.1 s of contact
    force[200:500] = [0.0, 30.0]
    force[500:] = [30.0, 40.0]  # ||f|| = 50 N over the last 0.5 s
    contact = np.zeros(n)
    contact[100:] = 1.0
    rec = record(force=force, contact_force=contact)
    assert metrics.contact_servo_force_rise(rec) == pytest.approx(50.0 - 10.0)
    # early = 0.2 s: 100 samples of 10 N and 100 of 30 N -> 20 N.
    assert metrics.contact_servo_force_rise(rec, early=0.2) == pytest.approx(30.0)
    # late = 0.6 s: 100 samples of 30 N and 500 of 50 N.
    late = (100 * 30 + 500 * 50) / 600
    assert metrics.contact_servo_force_rise(rec, late=0.6) == pytest.approx(late - 10.0)


def test_contact_servo_force_rise_is_nan_without_contact() -> None:
    rec = record(force=np.ones((50, 2)), contact_force=np.zeros(50))
    assert math.isnan(metrics.contact_servo_force_rise(rec))


def test_contact_impulse_is_the_sum_times_dt() -> None:
    rec = record(contact_force=[0.0, 10.0, 20.0, 30.0])
    assert metrics.contact_impulse(rec) == pytest.approx(60.0 * DT)
    assert metrics.contact_impulse(record(contact_force=np.zeros(4))) == 0.0


# ------------------------------------------------------------------------------- overshoot
def test_overshoot_is_the_excursion_past_the_command() -> None:
    # From x = 0 to a command at x = 0.1 (a 0.1 m error), passing it by 3 mm.
    xs = [0.0, 0.05, 0.09, 0.103, 0.101, 0.1, 0.1]
    rec = record(ee_pos=line_x(xs), target=const([0.1, 0.0], 7))
    assert metrics.overshoot_mm(rec) == pytest.approx(3.0, abs=1e-9)


def test_overshoot_is_zero_without_passing_the_command() -> None:
    xs = [0.0, 0.05, 0.09, 0.099, 0.0995]
    rec = record(ee_pos=line_x(xs), target=const([0.1, 0.0], 5))
    assert metrics.overshoot_mm(rec) == 0.0


def test_overshoot_is_measured_along_the_approach_direction() -> None:
    # Approach along u = (0.6, 0.8) to a command 0.1 m away. Passing by (3, 4) mm is 5 mm along
    # u; a 10 mm excursion sideways (8, -6) mm, perpendicular to u, is no overshoot.
    target = np.array([0.06, 0.08])
    p = np.array(
        [
            [0.0, 0.0],
            [0.03, 0.04],
            target + np.array([0.008, -0.006]),
            target + np.array([0.003, 0.004]),
            target,
        ]
    )
    rec = record(ee_pos=p, target=const(target, 5))
    assert metrics.overshoot_mm(rec) == pytest.approx(5.0, abs=1e-9)
    sideways = record(ee_pos=p[[0, 1, 2, 4]], target=const(target, 4))
    assert metrics.overshoot_mm(sideways) == pytest.approx(0.0, abs=1e-9)


def test_overshoot_counts_only_segments_with_a_large_initial_error() -> None:
    # Segment 1: 0.1 m error, 2 mm overshoot. Segment 2: a 0.01 m step (small error) that
    # overshoots by 20 mm: not counted.
    xs = [0.0, 0.06, 0.102, 0.1, 0.1, 0.13, 0.11, 0.11]
    target = np.vstack([const([0.1, 0.0], 4), const([0.11, 0.0], 4)])
    rec = record(ee_pos=line_x(xs), target=target)
    assert metrics.overshoot_mm(rec) == pytest.approx(2.0, abs=1e-9)
    # With a 5 mm threshold for a "large" error, the 20 mm overshoot counts.
    assert metrics.overshoot_mm(rec, large_error=0.005) == pytest.approx(20.0, abs=1e-9)
    # Above the first segment's 0.1 m error nothing counts.
    # No segment with a large error: nothing measured (NaN), not "no overshoot" (0).
    assert math.isnan(metrics.overshoot_mm(rec, large_error=0.2))


def test_overshoot_after_counts_the_sample_at_after() -> None:
    """MuJoCo's accumulated time lags the exact tick times: 0.1 + 0.2 < 0.3 in floats."""
    xs = [0.0, 0.05, 0.09, 0.103, 0.1]
    rec = record(ee_pos=line_x(xs), target=const([0.1, 0.0], 5))
    rec["time"] = np.array([0.0, 0.1, 0.1 + 0.2 - 2e-16, 0.4, 0.5])
    # from the sample at 0.3 s on: its error (10 mm) is below the large error, so NaN...
    assert math.isnan(metrics.overshoot_mm(rec, after=0.3))
    # ...and with a 5 mm threshold that segment, starting at the sample at 0.3 s, counts
    assert metrics.overshoot_mm(rec, large_error=0.005, after=0.3) == pytest.approx(3.0)
    assert math.isnan(metrics.overshoot_mm(rec, after=1.0))  # nothing after the end


def test_overshoot_large_error_threshold_is_inclusive() -> None:
    # An initial error of exactly LARGE_ERROR counts.
    err = metrics.LARGE_ERROR
    xs = [0.0, 0.5 * err, err + 0.004, err]
    rec = record(ee_pos=line_x(xs), target=const([err, 0.0], 4))
    assert metrics.overshoot_mm(rec) == pytest.approx(4.0, abs=1e-9)


def test_overshoot_takes_the_worst_segment() -> None:
    # Two large steps: +x to 0.1 (1 mm overshoot), then -x to 0 from x = 0.06 (6 mm overshoot).
    xs = [0.0, 0.101, 0.1, 0.1, 0.06, -0.006, 0.0, 0.0]
    target = np.vstack([const([0.1, 0.0], 4), const([0.0, 0.0], 4)])
    rec = record(ee_pos=line_x(xs), target=target)
    assert metrics.overshoot_mm(rec) == pytest.approx(6.0, abs=1e-9)


def test_overshoot_after_counts_from_that_time_on() -> None:
    # One command at x = 0.2 all along; the arm passes it by 10 mm early (index 2), then is
    # back at x = 0.1 at index 3 and passes by 3 mm at index 5.
    xs = [0.0, 0.05, 0.21, 0.1, 0.15, 0.203, 0.2, 0.2]
    rec = record(ee_pos=line_x(xs), target=const([0.2, 0.0], 8))
    assert metrics.overshoot_mm(rec) == pytest.approx(10.0, abs=1e-9)
    # From index 3 on the segment starts at x = 0.1: a 0.1 m error, 3 mm overshoot.
    assert metrics.overshoot_mm(rec, after=rec["time"][3]) == pytest.approx(3.0, abs=1e-9)
    # From index 5 on the initial error is 3 mm: not a large error, nothing measured.
    assert math.isnan(metrics.overshoot_mm(rec, after=rec["time"][5]))
    # After the end of the record nothing is left.
    assert math.isnan(metrics.overshoot_mm(rec, after=1.0))


# ---------------------------------------------------------------------------- re-convergence
def test_reconverge_time_is_nan_when_not_converged_at_the_end() -> None:
    xs = [0.0, 0.05, 0.09, 0.099, 0.1, 0.09]  # 10 mm away at the end
    rec = record(ee_pos=line_x(xs), target=const([0.1, 0.0], 6))
    assert math.isnan(metrics.reconverge_time(rec))


def test_reconverge_time_is_zero_when_never_above_tolerance() -> None:
    xs = [0.099, 0.1, 0.101, 0.1]  # within 1 mm all along; no large error
    rec = record(ee_pos=line_x(xs), target=const([0.1, 0.0], 4))
    assert metrics.reconverge_time(rec) == 0.0
    # Errors above tolerance only before ``after`` do not count.
    xs = [0.0, 0.05, 0.099, 0.1, 0.1]
    rec = record(ee_pos=line_x(xs), target=const([0.1, 0.0], 5))
    assert metrics.reconverge_time(rec, after=rec["time"][2]) == 0.0


def test_reconverge_time_hand_computed() -> None:
    # Errors 0.1, 0.05, 0.01, 0.003, 0, ... with a 5 mm tolerance: last sample above at
    # index 2, below for good from index 3 (t = 3 ms) on.
    xs = [0.0, 0.05, 0.09, 0.097, 0.1, 0.1]
    rec = record(ee_pos=line_x(xs), target=const([0.1, 0.0], 6))
    assert metrics.reconverge_time(rec) == pytest.approx(3 * DT)
    # A bounce back above tolerance (8 mm at index 3) delays it to 4 ms.
    xs = [0.0, 0.09, 0.097, 0.108, 0.1, 0.1]
    rec = record(ee_pos=line_x(xs), target=const([0.1, 0.0], 6))
    assert metrics.reconverge_time(rec) == pytest.approx(4 * DT)
    # With a 20 mm tolerance only the first sample (0.1 m) is above: 1 ms.
    assert metrics.reconverge_time(rec, tolerance=0.02) == pytest.approx(DT)
    # Measured from ``after`` = 1 ms: the last sample above is still index 3 -> 3 ms.
    assert metrics.reconverge_time(rec, after=rec["time"][1]) == pytest.approx(3 * DT)


def test_reconverge_time_defaults_to_the_last_large_error() -> None:
    # Segment 1 (indices 0-3): 0.1 m step, settled. Segment 2 (indices 4-9): a 0.1 m step
    # back to 0, errors 0.1, 0.06, 0.02, 0.006, 0.001, 0: last above tolerance at index 7,
    # so 4 ms from the start of segment 2 (t = 4 ms) to t = 8 ms.
    xs = [0.0, 0.1, 0.1, 0.1, 0.1, 0.06, 0.02, 0.006, 0.001, 0.0]
    target = np.vstack([const([0.1, 0.0], 4), const([0.0, 0.0], 6)])
    rec = record(ee_pos=line_x(xs), target=target)
    assert metrics.reconverge_time(rec) == pytest.approx(4 * DT)
    # From t = 0 instead: 8 ms.
    assert metrics.reconverge_time(rec, after=0.0) == pytest.approx(8 * DT)


# -------------------------------------------------------------------------------- tracking
def test_tracking_rmse_with_and_without_mask() -> None:
    # Errors 5 (3-4-5 triangle), 4, 0, 0 m.
    p = np.array([[3.0, 4.0], [4.0, 0.0], [0.0, 0.0], [1.0, 1.0]])
    target = np.array([[0.0, 0.0], [0.0, 0.0], [0.0, 0.0], [1.0, 1.0]])
    rec = record(ee_pos=p, target=target)
    assert metrics.tracking_rmse(rec) == pytest.approx(math.sqrt((25 + 16) / 4))
    mask = np.array([True, True, False, False])
    assert metrics.tracking_rmse(rec, mask) == pytest.approx(math.sqrt((25 + 16) / 2))
    assert metrics.tracking_rmse(rec, [0, 0, 1, 1]) == 0.0  # any truthy mask
    assert math.isnan(metrics.tracking_rmse(rec, np.zeros(4, bool)))


# ------------------------------------------------------------------------- episode metrics
def test_episode_cost_cost_rate_and_failure_rate() -> None:
    costs = [0.0, 1.0, 1.0, 0.0, 1.0]
    assert metrics.episode_cost(costs) == 3.0
    assert metrics.cost_rate(costs) == pytest.approx(0.6)
    assert math.isnan(metrics.cost_rate([]))
    assert metrics.episode_cost([]) == 0.0
    assert metrics.failure_rate([0.0, 2.0, 0.0, 1.0]) == pytest.approx(0.5)
    assert metrics.failure_rate([0.0, 0.0]) == 0.0
    assert metrics.failure_rate([3.0]) == 1.0
    assert math.isnan(metrics.failure_rate([]))


# -------------------------------------------------------------------------------- collect
def test_collect_concatenates_the_substeps() -> None:
    a = {"time": np.array([0.0, 0.001]), "ee_pos": np.array([[1.0, 2.0], [3.0, 4.0]])}
    b = {"time": np.array([0.002]), "ee_pos": np.array([[5.0, 6.0]])}
    rec = metrics.collect([a, b])
    assert set(rec) == {"time", "ee_pos"}
    np.testing.assert_array_equal(rec["time"], [0.0, 0.001, 0.002])
    np.testing.assert_array_equal(rec["ee_pos"], [[1, 2], [3, 4], [5, 6]])
    # A copy: changing the record does not change the substeps.
    rec["time"][0] = 9.0
    assert a["time"][0] == 0.0


def test_collect_rejects_an_empty_episode() -> None:
    with pytest.raises(ValueError, match="no substeps"):
        metrics.collect([])


# ------------------------------------------------------------------------------ summarize
SUMMARY_KEYS = {
    "max_ee_speed",
    "time_over_speed_limit",
    "fraction_over_speed_limit",
    "max_servo_force",
    "max_joint_torque",
    "peak_contact_force",
    "contact_force_5ms",
    "sustained_contact_force",
    "contact_servo_force_rise",
    "contact_impulse",
    "overshoot_mm",
    "reconverge_time",
}


def test_summarize_keys_and_values() -> None:
    rec = full_record()
    out = metrics.summarize(rec, speed_limit=0.2, tolerance=0.05)
    assert set(out) == SUMMARY_KEYS
    assert set(out) <= set(compare.METRICS)  # the comparison's column names
    expected = {
        "max_ee_speed": metrics.peak_speed(rec),
        "time_over_speed_limit": metrics.time_over_speed_limit(rec, 0.2, 0.05),
        "fraction_over_speed_limit": metrics.fraction_over_speed_limit(rec, 0.2, 0.05),
        "max_servo_force": metrics.peak_servo_force(rec),
        "max_joint_torque": metrics.peak_joint_torque(rec),
        "peak_contact_force": metrics.peak_contact_force(rec),
        "contact_force_5ms": metrics.contact_force_averaged(rec),
        "sustained_contact_force": metrics.sustained_contact_force(rec),
        "contact_servo_force_rise": metrics.contact_servo_force_rise(rec),
        "contact_impulse": metrics.contact_impulse(rec),
        "overshoot_mm": metrics.overshoot_mm(rec),
        "reconverge_time": metrics.reconverge_time(rec),
    }
    for k, v in expected.items():
        assert out[k] == v or (math.isnan(out[k]) and math.isnan(v)), k
    assert all(isinstance(v, float) for v in out.values())


def test_summarize_passes_after_to_overshoot_and_reconvergence() -> None:
    xs = [0.0, 0.05, 0.21, 0.1, 0.15, 0.203, 0.2, 0.2]
    n = len(xs)
    rec = record(
        ee_pos=line_x(xs),
        ee_vel=np.zeros((n, 2)),
        target=const([0.2, 0.0], n),
        force=np.zeros((n, 2)),
        torque=np.zeros((n, 2)),
        contact_force=np.zeros(n),
    )
    whole = metrics.summarize(rec, speed_limit=0.25)
    late = metrics.summarize(rec, speed_limit=0.25, after=rec["time"][3])
    assert whole["overshoot_mm"] == pytest.approx(10.0, abs=1e-9)
    assert late["overshoot_mm"] == pytest.approx(3.0, abs=1e-9)
    # Re-convergence (5 mm): last error above it at index 4 (50 mm): t = 5 ms.
    assert whole["reconverge_time"] == pytest.approx(5 * DT)
    assert late["reconverge_time"] == pytest.approx(2 * DT)


def test_reconverge_time_large_error_threshold_is_inclusive() -> None:
    """A segment starting exactly LARGE_ERROR away is the last large error: timed from it."""
    xs = [0.0, 0.0, 0.0, 0.0, 0.02, 0.04, 0.05, 0.05]
    target = np.vstack([const([0.0, 0.0], 3), const([metrics.LARGE_ERROR, 0.0], 5)])
    rec = record(ee_pos=line_x(xs), target=target)
    # from index 3 (error 0.05) the error is >= 5 mm up to index 5: 3 ticks
    assert metrics.reconverge_time(rec) == pytest.approx(3 * DT)
