"""Analytic properties of the minimum-jerk primitive, checked numerically."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from stlmission.maths.dynamics import (
    ACCEL_DELTA_FACTOR,
    VELOCITY_GAIN,
    Grid,
    Limits,
    Waypoints,
    delta_rows,
    leg_time_s,
    period_times,
    rate_times,
    rest_to_rest_time_s,
    sampling_matrices,
    shape_coefficients,
    velocities_from_positions,
)

finite = st.floats(-10, 10, allow_nan=False)


def random_trajectory(rng: np.random.Generator, segments: int = 6, T: float = 1.0) -> Waypoints:
    p = np.cumsum(rng.normal(size=(segments + 1, 3)), axis=0)
    v = velocities_from_positions(p, rng.normal(size=3), T)
    return Waypoints(T, 0.0, p, v)


def test_shape_functions_meet_the_boundary_conditions() -> None:
    s, ds, dds = shape_coefficients(np.array([0.0, 1.0]))
    assert s.tolist() == [0.0, 1.0]
    assert ds.tolist() == [0.0, 1.875]
    assert dds.tolist() == [0.0, 0.0]


@given(
    arrays(float, 3, elements=finite),
    arrays(float, 3, elements=finite),
    arrays(float, 3, elements=finite),
)
def test_one_segment_has_zero_end_accelerations_and_linear_velocity_update(
    p0: np.ndarray, p1: np.ndarray, v0: np.ndarray
) -> None:
    T = 0.7
    v = velocities_from_positions(np.stack([p0, p1]), v0, T)
    w = Waypoints(T, 2.0, np.stack([p0, p1]), v)
    ends = w.evaluate(np.array([2.0, 2.0 + T]))
    np.testing.assert_allclose(ends.p, [p0, p1], atol=1e-9)
    np.testing.assert_allclose(ends.v, v, atol=1e-9)
    np.testing.assert_allclose(ends.a, 0.0, atol=1e-9)


@settings(max_examples=30)
@given(st.integers(0, 10_000))
def test_peaks_are_exact_and_velocity_is_monotone_in_each_segment(seed: int) -> None:
    w = random_trajectory(np.random.default_rng(seed))
    dense = w.sample(1e-4)
    # The analytic peak |a| = (5/sqrt 3)|Δ|/T² is attained inside a segment.
    np.testing.assert_allclose(np.abs(dense.a).max(axis=0), w.peak_abs_acceleration(), rtol=1e-5)
    np.testing.assert_allclose(np.abs(dense.v).max(axis=0), w.peak_abs_velocity(), rtol=1e-9)
    per_segment = round(w.segment_time_s / 1e-4)
    for k in range(w.segments):
        dv = np.diff(dense.v[k * per_segment : (k + 1) * per_segment + 1], axis=0)
        assert np.all((dv >= -1e-12).all(axis=0) | (dv <= 1e-12).all(axis=0))


def test_peak_acceleration_constant() -> None:
    # |a| peaks at tau = 1 - 1/sqrt(3) with value (5/sqrt 3)|Δ|/T².
    tau = 1 - 1 / math.sqrt(3)
    _, _, dds = shape_coefficients(np.array([tau]))
    assert dds[0] == pytest.approx(1 / ACCEL_DELTA_FACTOR)


@pytest.mark.parametrize(
    ("segments", "T", "per_segment", "start"),
    [(5, 1.5, 4, 0.0), (7, 0.8, 1, 3.2), (4, 2.0, 10, 12.5), (3, 1.0, 40, 0.0)],
)
def test_sampling_matrices_reproduce_the_primitive(
    segments: int, T: float, per_segment: int, start: float
) -> None:
    """The one definition of the sampled primitive agrees with ``Waypoints.evaluate`` at
    the grid's times to 1e-12, positions and velocities, from any start time."""
    rng = np.random.default_rng(segments * per_segment)
    w = random_trajectory(rng, segments=segments, T=T)
    w = Waypoints(T, start, w.positions, w.velocities)
    grid = Grid(T, per_segment)
    ap, av, bp, bv = sampling_matrices(grid, segments)
    assert ap.shape == (segments * per_segment + 1, segments + 1)
    exact = w.evaluate(grid.times(start, segments))
    scale = max(1.0, float(np.max(np.abs(w.positions))))
    np.testing.assert_allclose(
        ap @ w.positions + av @ w.velocities, exact.p, rtol=0, atol=1e-12 * scale
    )
    np.testing.assert_allclose(
        bp @ w.positions + bv @ w.velocities, exact.v, rtol=0, atol=1e-12 * scale
    )


def test_delta_rows_are_the_waypoint_dynamics() -> None:
    """``Dp @ P + Dv @ V`` is ``Waypoints.deltas``, and with it the velocity rows hold on
    a consistent trajectory (the rows the guess LP is written with)."""
    w = random_trajectory(np.random.default_rng(11), segments=6, T=1.25)
    dp, dv = delta_rows(6, 1.25)
    assert dp.shape == dv.shape == (6, 7)
    delta = dp @ w.positions + dv @ w.velocities
    np.testing.assert_allclose(delta, w.deltas, rtol=0, atol=1e-12)
    np.testing.assert_allclose(
        w.velocities[1:], w.velocities[:-1] + VELOCITY_GAIN / 1.25 * delta, rtol=0, atol=1e-12
    )


def test_refine_uses_the_dynamics_sampling_matrices() -> None:
    """Refine re-exports the primitive's one definition rather than a copy of its own."""
    import importlib

    refine = importlib.import_module("stlmission.refinement")
    model = importlib.import_module("stlmission.refinement.model")

    assert refine.sampling_matrices is sampling_matrices
    assert not hasattr(model, "sampling_matrices")


def test_flight_time_estimates() -> None:
    limits = Limits((2.0, 2.0, 1.0), (1.0, 1.0, 1.0))
    # Along z the tighter limit applies.
    assert leg_time_s(np.zeros(3), np.array([0, 0, 10.0]), limits) > leg_time_s(
        np.zeros(3), np.array([10.0, 0, 0]), limits
    )
    assert rest_to_rest_time_s(0.0, 1.0, 1.0) == 0.0
    assert rest_to_rest_time_s(8.0, 1.0, 100.0) == pytest.approx(15.0)


def test_waypoints_validate_themselves() -> None:
    with pytest.raises(ValueError, match=r"Expected segment_time_s > 0\."):
        Waypoints(0.0, 0.0, np.zeros((2, 3)), np.zeros((2, 3)))
    with pytest.raises(ValueError, match="shape"):
        Waypoints(1.0, 0.0, np.zeros((2, 3)), np.zeros((3, 3)))
    with pytest.raises(ValueError, match="finite"):
        Waypoints(1.0, 0.0, np.full((2, 3), np.nan), np.zeros((2, 3)))


def test_grid_validates_itself() -> None:
    for bad in (0.0, -1.0, math.inf, math.nan):
        with pytest.raises(ValueError, match=r"^Expected segment_time_s > 0"):
            Grid(bad, 4)
    for count in (0, -2):
        with pytest.raises(ValueError, match=r"^Expected per_segment >= 1"):
            Grid(1.0, count)
    for wrong in (2.0, True, "4"):
        with pytest.raises(ValueError, match=r"^Expected an integer per_segment"):
            Grid(1.0, wrong)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"^Expected segment_time_s = 1 s to be a multiple"):
        Grid.of_period(1.0, 0.3)
    with pytest.raises(ValueError, match=r"^Expected period_s > 0"):
        Grid.of_period(1.0, 0.0)


def test_grid_of_a_period_has_its_samples_per_segment() -> None:
    grid = Grid.of_period(1.5, 0.25)
    assert grid == Grid(1.5, 6)
    assert grid.period_s == 0.25 and grid.rate_hz == 4.0
    times = grid.times(2.0, 3)
    assert times.shape == (3 * 6 + 1,)
    assert times[0] == 2.0 and times[-1] == 2.0 + 3 * 1.5
    np.testing.assert_allclose(np.diff(times), 0.25, rtol=0, atol=1e-12)


def test_grid_between_spans_any_part_of_the_grid() -> None:
    steps = Grid(1.5, 30)  # the simulation's step grid of a 1.5 s / 0.5 s plan grid
    times = steps.between(0.05 * 7, 0.05 * 1800)  # from a step that starts no segment
    assert times.shape == (1800 - 7 + 1,)
    assert times[0] == 0.05 * 7 and times[-1] == pytest.approx(90.0, abs=1e-12)
    np.testing.assert_allclose(np.diff(times), 0.05, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(steps.between(3.0, 6.0), steps.times(3.0, 2))


def test_limits_of_a_mission_drone() -> None:
    from stlmission.model.mission import Drone

    drone = Drone("a", (0.0, 0.0, 1.0), (2.0, 2.0, 1.0), (1.0, 1.0, 0.5))
    limits = drone.limits
    assert limits == Limits((2.0, 2.0, 1.0), (1.0, 1.0, 0.5))
    np.testing.assert_array_equal(limits.velocity, [2.0, 2.0, 1.0])
    np.testing.assert_array_equal(limits.acceleration, [1.0, 1.0, 0.5])
    assert limits.velocity.dtype == float


def test_waypoints_sample_on_the_grid_of_their_period() -> None:
    w = random_trajectory(np.random.default_rng(3), segments=5, T=0.8)
    grid = Grid(0.8, 4)
    samples = w.sample(grid.period_s)
    np.testing.assert_array_equal(samples.t, grid.times(w.start_time_s, w.segments))
    np.testing.assert_array_equal(samples.p, w.evaluate(samples.t).p)
    np.testing.assert_array_equal(samples.t, period_times(0.0, w.end_time_s, grid.period_s))


@given(
    start=st.floats(-100, 100, allow_nan=False),
    span=st.floats(0, 500, allow_nan=False),
    rate=st.floats(0.5, 1000, allow_nan=False),
)
@settings(max_examples=200, deadline=None)
def test_rate_times_through_the_end_or_on_the_rate_grid(
    start: float, span: float, rate: float
) -> None:
    end = start + span
    covering = rate_times(start, end, rate, through_end=True)
    assert covering.size >= 2 and covering[0] == start and covering[-1] == end
    assert np.all(np.diff(covering[:-1]) > 0)
    # Every step but the last is one period; the last is at most one.
    assert np.all(np.diff(covering) <= 1 / rate * (1 + 1e-9) + 1e-9)
    on_grid = rate_times(start, end, rate, through_end=False)
    assert on_grid[0] == start
    np.testing.assert_array_equal(on_grid, start + np.arange(on_grid.size) / rate)
    assert on_grid[-1] <= end + 1e-9 / rate + 1e-9 * abs(end)
    assert on_grid[-1] + 1 / rate > end + 1e-9 / rate
