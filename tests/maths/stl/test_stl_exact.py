"""Exact robustness: golden hand-computed cases per operator, windows, horizons, errors."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from stlmission.kernel.errors import SpecError
from stlmission.maths.stl import (
    Environment,
    Interval,
    Trace,
    horizon_s,
    horizon_samples,
    interval_samples,
    parse,
    robustness,
    robustness_signal,
    robustness_signals,
    sliding_max,
    sliding_min,
)


def line_trace(xs: list[float], dt: float = 1.0, ys: list[float] | None = None) -> Trace:
    """A one-drone trace moving along x (and y), z = 0, velocity (1, 0, 0)."""
    n = len(xs)
    p = np.zeros((n, 3))
    p[:, 0] = xs
    if ys is not None:
        p[:, 1] = ys
    v = np.tile([3.0, 4.0, 0.0], (n, 1))
    return Trace(dt, {"d1": p}, {"d1": v})


def signal(text: str, trace: Trace, env: Environment | None = None) -> list[float]:
    return [float(v) for v in robustness_signal(parse(text), trace, env)]


X = [1.0, -2.0, 3.0, 0.5, 4.0]


def test_linear_predicates_follow_rtamt_signs() -> None:
    tr = line_trace(X, ys=[0.0, 1.0, 2.0, 3.0, 4.0])
    assert signal("x(d1) <= 1", tr) == [0.0, 3.0, -2.0, 0.5, -3.0]
    assert signal("x(d1) > 1", tr) == [0.0, -3.0, 2.0, -0.5, 3.0]
    assert signal("x(d1) - 2*y(d1) >= -1", tr) == [2.0, -3.0, 0.0, -4.5, -3.0]
    assert signal("vx(d1) + vy(d1) < 10", tr) == [3.0] * 5


def test_geometric_predicates() -> None:
    p = np.array([[0.5, 0.5, 0.5], [2.0, 0.5, 0.5], [0.9, 0.2, 0.5]])
    p2 = np.array([[3.5, 4.5, 0.5], [2.0, 0.5, 0.5], [0.9, 0.2, 1.5]])
    v = np.array([[3.0, 4.0, 0.0], [0.0, 0.0, 0.0], [1.0, 2.0, 2.0]])
    tr = Trace(0.1, {"d1": p, "d2": p2}, {"d1": v})
    env = Environment(boxes={"unit": ((0, 0, 0), (1, 1, 1))})
    np.testing.assert_allclose(signal("in_box(d1, unit)", tr, env), [0.5, -1.0, 0.1])
    np.testing.assert_allclose(signal("out_box(d1, [0,0,0], [1,1,1])", tr), [-0.5, 1.0, -0.1])
    np.testing.assert_allclose(signal("dist(d1, d2) >= 1", tr), [4.0, -1.0, 0.0])
    np.testing.assert_allclose(signal("dist(d1, d2) <= 1", tr), [-4.0, 1.0, 0.0])
    np.testing.assert_allclose(signal("speed(d1) <= 4", tr), [-1.0, 4.0, 1.0])
    np.testing.assert_allclose(signal("speed(d1) >= 4", tr), [1.0, -4.0, -1.0])


def test_band_distance_to_tapered_segment() -> None:
    # Axis along z from 0 to 10, radius 2 at the bottom and 1 at the top.
    env = Environment(segments={"blade": ((0, 0, 0), (0, 0, 10), 2.0, 1.0)})
    p = np.array(
        [
            [5.0, 0.0, 5.0],  # mid-span: s = 0.5, r = 1.5, distance 5 − 1.5 = 3.5
            [0.0, 4.0, -3.0],  # below the start: s = 0, ‖(0,4,−3)‖ − 2 = 3
            [0.0, 0.0, 10.0],  # on the axis at the end: 0 − 1 = −1
        ]
    )
    tr = Trace(1.0, {"d1": p})
    np.testing.assert_allclose(signal("band(d1, blade, 3, 4)", tr, env), [0.5, 0.0, -4.0])
    literal = "band(d1, seg([0,0,0], [0,0,10], 2, 1), 3, 4)"
    np.testing.assert_allclose(signal(literal, tr), [0.5, 0.0, -4.0])


def test_boolean_operators() -> None:
    tr = line_trace(X, ys=[0.0, 1.0, 2.0, 3.0, 4.0])
    assert signal("!(x(d1) <= 1)", tr) == [-0.0, -3.0, 2.0, -0.5, 3.0]
    assert signal("x(d1) >= 0 & y(d1) >= 2 & true", tr) == [-2.0, -2.0, 0.0, 0.5, 2.0]
    assert signal("x(d1) >= 0 | y(d1) >= 2 | false", tr) == [1.0, -1.0, 3.0, 1.0, 4.0]
    assert signal("x(d1) >= 0 -> y(d1) >= 2", tr) == [-1.0, 2.0, 0.0, 1.0, 2.0]


def test_temporal_operators() -> None:
    tr = line_trace(X)
    assert signal("G[0,2] x(d1) >= 0", tr) == [-2.0, -2.0, 0.5]
    assert signal("F[1,2] x(d1) >= 0", tr) == [3.0, 3.0, 4.0]
    assert signal("G[1,1] x(d1) >= 0", tr) == [-2.0, 3.0, 0.5, 4.0]
    assert signal("X x(d1) >= 0", tr) == [-2.0, 3.0, 0.5, 4.0]
    assert signal("F[0,1] G[0,1] x(d1) >= 0", tr) == [-2.0, 0.5, 0.5]


def test_until_uses_the_half_open_prefix() -> None:
    # ρ(φ U[a,b] ψ, t) = max_{t'∈t+[a,b]} min(ψ(t'), min_{t''∈[t,t')} φ(t''))
    phi = [1.0, 2.0, -1.0, 3.0, 0.5]
    psi = [-5.0, -1.0, 4.0, -2.0, 1.0]
    tr = line_trace(phi, ys=psi)
    got = signal("x(d1) >= 0 U[1,2] y(d1) >= 0", tr)
    # t=0: t'=1: min(ψ1=-1, φ0=1) = -1; t'=2: min(ψ2=4, φ0, φ1) = 1 -> 1
    # t=1: t'=2: min(4, φ1=2) = 2; t'=3: min(-2, ...) -> 2
    # t=2: t'=3: min(-2, φ2=-1) = -2; t'=4: min(1, φ2, φ3) = -1 -> -1
    assert got == [1.0, 2.0, -1.0]
    # [0, 0]: the prefix is empty, so the left operand does not matter.
    assert signal("x(d1) >= 100 U[0,0] y(d1) >= 0", tr) == psi


def test_seconds_map_to_samples_with_tolerance() -> None:
    assert interval_samples(Interval(0.1, 0.30000000000000004), 0.1) == (1, 3)
    assert interval_samples(Interval(0.3, 0.7), 0.1) == (3, 7)
    assert interval_samples(Interval(0.05, 0.25), 0.1) == (1, 2)
    with pytest.raises(SpecError, match="contains no sample"):
        interval_samples(Interval(0.05, 0.08), 0.1)
    tr = line_trace([float(i) for i in range(10)], dt=0.1)
    assert signal("G[0,0.3] x(d1) >= 0", tr) == [0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0]


def test_horizon() -> None:
    f = parse("G[0,10] F[0,2.5] in_box(d1, a) & (in_box(d1,a) U[1,2] X in_box(d1,b))")
    assert horizon_s(parse("G[0,10] F[0,2.5] in_box(d1, a)")) == 12.5
    assert horizon_samples(f, 0.5) == 25
    assert horizon_s(f, 0.5) == 12.5
    with pytest.raises(SpecError, match="needs the sample period"):
        horizon_s(parse("X in_box(d1, a)"))
    # until: ψ up to t + b, φ only up to t + b − 1
    assert horizon_samples(parse("G[0,3] in_box(d1,a) U[0,2] in_box(d1,b)"), 1.0) == 4
    assert horizon_samples(parse("G[0,3] in_box(d1,a) U[0,0] in_box(d1,b)"), 1.0) == 0


def test_horizon_longer_than_trace_is_an_error() -> None:
    tr = line_trace(X, dt=0.5)  # 2 s long
    assert robustness(parse("G[0,2] x(d1) >= -5"), tr) == 3.0
    with pytest.raises(SpecError, match=r"formula horizon 2.5 s exceeds the trace length 2 s"):
        robustness(parse("G[0,2.5] x(d1) >= -5"), tr)


def test_signals_of_every_subformula() -> None:
    tr = line_trace(X)
    f = parse("F[0,1] x(d1) >= 0 & x(d1) >= 0")
    signals = robustness_signals(f, tr)
    assert set(signals) == set(f.subformulas())
    assert list(signals[parse("x(d1) >= 0")]) == X
    assert list(signals[parse("F[0,1] x(d1) >= 0")]) == [1.0, 3.0, 3.0, 4.0]
    assert list(signals[f]) == [1.0, -2.0, 3.0, 0.5]
    assert not signals[f].flags.writeable


def test_evaluation_errors() -> None:
    tr = line_trace(X)
    with pytest.raises(SpecError, match="unknown box region 'target_9'"):
        robustness(parse("in_box(d1, target_9)"), tr)
    with pytest.raises(SpecError, match="unknown segment region 'blade'"):
        robustness(parse("band(d1, blade, 1, 2)"), tr)
    with pytest.raises(SpecError, match="trace has no drone 'd7'"):
        robustness(parse("x(d7) >= 0"), tr)
    no_velocity = Trace(1.0, {"d1": np.zeros((3, 3))})
    with pytest.raises(SpecError, match="no velocities for drone 'd1'"):
        robustness(parse("speed(d1) <= 1"), no_velocity)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"dt": 0.0, "positions": {"d1": np.zeros((3, 3))}}, "sample period"),
        ({"dt": 1.0, "positions": {"d1": np.zeros((3, 2))}}, "shape"),
        ({"dt": 1.0, "positions": {"d1": np.full((3, 3), np.nan)}}, "non-finite"),
        ({"dt": 1.0, "positions": {"a": np.zeros((3, 3)), "b": np.zeros((4, 3))}}, "different"),
        ({"dt": 1.0, "positions": {}}, "no drones"),
        ({"dt": 1.0, "positions": {"a": np.zeros((0, 3))}}, "no samples"),
        (
            {
                "dt": 1.0,
                "positions": {"a": np.zeros((3, 3))},
                "velocities": {"b": np.zeros((3, 3))},
            },
            "no positions",
        ),
    ],
)
def test_trace_validation(kwargs: dict[str, object], message: str) -> None:
    with pytest.raises(SpecError, match=message):
        Trace(**kwargs)  # type: ignore[arg-type]


@settings(max_examples=200, deadline=None)
@given(
    st.lists(st.floats(-1e6, 1e6), min_size=1, max_size=60),
    st.integers(0, 20),
    st.integers(0, 20),
)
def test_sliding_window_equals_naive_loop(values: list[float], lo: int, extra: int) -> None:
    x = np.array(values)
    hi = lo + extra
    expected_min = [min(values[t + lo : t + hi + 1]) for t in range(len(values) - hi)]
    expected_max = [max(values[t + lo : t + hi + 1]) for t in range(len(values) - hi)]
    assert list(sliding_min(x, lo, hi)) == expected_min
    assert list(sliding_max(x, lo, hi)) == expected_max


def test_sliding_window_on_a_long_random_array() -> None:
    rng = np.random.default_rng(7)
    x = rng.normal(size=1000)
    for lo, hi in [(0, 0), (0, 1), (3, 17), (0, 99), (5, 999)]:
        naive = np.array([x[t + lo : t + hi + 1].min() for t in range(len(x) - hi)])
        np.testing.assert_array_equal(sliding_min(x, lo, hi), naive)


def test_constants() -> None:
    tr = line_trace(X)
    assert robustness(parse("true"), tr) == math.inf
    assert robustness(parse("G[0,1] false"), tr) == -math.inf


def test_speed_time_constant_scales_the_margin_into_metres() -> None:
    p = np.zeros((2, 3))
    v = np.array([[3.0, 4.0, 0.0], [0.0, 1.0, 0.0]])
    tr = Trace(0.1, {"d1": p}, {"d1": v})
    np.testing.assert_allclose(signal("speed(d1, 2.5) <= 4", tr), [-2.5, 7.5])
    np.testing.assert_allclose(signal("speed(d1, 0.5) >= 4", tr), [0.5, -1.5])
    with pytest.raises(SpecError, match="time constant must be > 0"):
        parse("speed(d1, 0) <= 1")


def _bent_path() -> object:
    from stlmission.maths.stl import Path

    # Along +x from x = 0 to 10, bending up: z = 0, 1, 1.5 at x = 0, 5, 10; y = 2.
    return Path((0, 0, 0), (1, 0, 0), (0.0, 5.0, 10.0), ((0, 2, 0), (5, 2, 1), (10, 2, 1.5)))


def test_tube_is_the_offset_from_the_path_at_the_drones_span() -> None:
    env = Environment(paths={"edge": _bent_path()})  # type: ignore[dict-item]
    p = np.array(
        [
            [2.5, 2.0, 0.5],  # on the path (half way up the first piece)
            [7.5, 3.0, 1.25],  # 1 m off it in y
            [5.0, 2.0, 4.0],  # 3 m above the knee
            [-3.0, 2.0, 4.0],  # before the start: offset from P_0 = (−3, 0, 4)
            [12.0, 2.0, 1.5],  # beyond the end: offset (2, 0, 0)
        ]
    )
    tr = Trace(1.0, {"d1": p}, {"d1": np.zeros_like(p)})
    np.testing.assert_allclose(signal("tube(d1, edge, 1.5)", tr, env), [1.5, 0.5, -1.5, -3.5, -0.5])
    with pytest.raises(SpecError, match="unknown path region 'nope'"):
        robustness(parse("tube(d1, nope, 1)"), tr, env)


def test_path_checks_its_stations() -> None:
    from stlmission.maths.stl import Path

    with pytest.raises(SpecError, match="span coordinate"):
        Path((0, 0, 0), (1, 0, 0), (0.0, 1.0), ((0, 0, 0), (2, 0, 0)))
    with pytest.raises(SpecError, match="increase strictly"):
        Path((0, 0, 0), (1, 0, 0), (1.0, 1.0), ((1, 0, 0), (1, 0, 0)))
    with pytest.raises(SpecError, match="unit vector"):
        Path((0, 0, 0), (2, 0, 0), (0.0, 1.0), ((0, 0, 0), (1, 0, 0)))
