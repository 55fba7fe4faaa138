"""The windowed tube encoding of the refiner is exact where it is allowed, and re-using
one IPOPT solver across active-set rounds gives the plan a rebuilt solver gives (#16)."""

from __future__ import annotations

import numpy as np
import pytest

from stlmission.maths.stl.environment import Path
from stlmission.maths.stl.smooth import (
    WINDOW_SEGMENT_VALUES,
    path_offset_expr,
    path_window_first,
    path_window_offset_expr,
    path_window_values,
)

ca = pytest.importorskip("casadi")


def bent_path(stations: int = 12) -> Path:
    """A pre-bent blade-like polyline along a tilted span direction."""
    u = np.array([0.0, 0.6, 0.8])
    origin = np.array([1.0, -2.0, 30.0])
    spans = np.linspace(0.0, 55.0, stations) + np.r_[0.0, np.cumsum(np.full(stations - 1, 0.1))]
    bend = 0.002 * spans**2
    side = np.array([1.0, 0.0, 0.0])
    other = np.cross(u, side)
    points = [origin + s * u + b * side + 0.3 * np.sin(s / 9) * other for s, b in zip(spans, bend)]
    return Path(tuple(origin), tuple(u), tuple(float(s) for s in spans), tuple(map(tuple, points)))


def exact_offset(path: Path, points: np.ndarray) -> np.ndarray:
    f = ca.Function("f", [p := ca.SX.sym("p", points.shape[0], 3)], [path_offset_expr(p, path)])
    return np.asarray(f(points), dtype=float)


def window_offset(path: Path, point: np.ndarray, first: int, count: int):  # type: ignore[no-untyped-def]
    p = ca.SX.sym("p", 1, 3)
    v = ca.SX.sym("v", 1, 3 + WINDOW_SEGMENT_VALUES * count)
    offset, sigma = path_window_offset_expr(p, path, v, count)
    values, lo, hi = path_window_values(path, first, count)
    out = ca.Function("f", [p, v], [offset, sigma])(point.reshape(1, 3), values.reshape(1, -1))
    return np.asarray(out[0], dtype=float).ravel(), float(out[1]), lo, hi


@pytest.mark.parametrize("count", [1, 3, 7, 11])
def test_window_offset_equals_the_exact_offset_inside_its_span_interval(count: int) -> None:
    path = bent_path()
    rng = np.random.default_rng(count)
    u, o = np.asarray(path.direction), np.asarray(path.origin)
    checked = 0
    for _ in range(200):
        first = int(rng.integers(0, len(path.spans) - count))
        lo_span, hi_span = path.spans[first] - 3.0, path.spans[first + count] + 3.0
        point = o + rng.uniform(lo_span, hi_span) * u + rng.normal(scale=3.0, size=3)
        sigma = float((point - o) @ u)
        offset, s, lo, hi = window_offset(path, point, first, count)
        assert s == pytest.approx(sigma, abs=1e-9)
        if lo <= sigma <= hi:
            np.testing.assert_allclose(offset, exact_offset(path, point[None])[0], atol=1e-9)
            checked += 1
    assert checked > 50


def test_window_constraint_implies_the_exact_tube_predicate() -> None:
    """Any point that satisfies the window's rows (σ in its interval, ‖offset‖ <= ρ)
    satisfies the exact tube ‖p − P(σ(p))‖ <= ρ."""
    path = bent_path()
    rng = np.random.default_rng(7)
    u, o = np.asarray(path.direction), np.asarray(path.origin)
    radius, accepted = 1.0, 0
    for _ in range(400):
        point = o + rng.uniform(-5, 60) * u + rng.normal(scale=1.0, size=3)
        count = 5
        first = path_window_first(path, float((point - o) @ u) + rng.normal(scale=6.0), count)
        offset, sigma, lo, hi = window_offset(path, point, first, count)
        if lo <= sigma <= hi and np.linalg.norm(offset) <= radius:
            accepted += 1
            assert np.linalg.norm(exact_offset(path, point[None])[0]) <= radius + 1e-9
    assert accepted > 20


def test_window_first_centres_and_stays_inside_the_path() -> None:
    path = bent_path()
    segments = len(path.spans) - 1
    for sigma in (-100.0, path.spans[0], path.spans[5] + 0.1, path.spans[-1], 1e3):
        for count in (1, 4, 7, segments, segments + 3):
            first = path_window_first(path, sigma, count)
            assert 0 <= first <= segments - min(count, segments)
            _, lo, hi = path_window_values(path, first, min(count, segments))
            clipped = min(max(sigma, path.spans[0]), path.spans[-1])
            assert lo <= clipped <= hi
    with pytest.raises(ValueError, match="not inside"):
        path_window_values(path, segments - 1, 2)


def test_reused_solver_gives_the_plan_of_a_rebuilt_one(monkeypatch: pytest.MonkeyPatch) -> None:
    from stlmission.allocation import allocate
    from stlmission.geometry import extract_scene
    from stlmission.refinement import problem_from_allocation, refine
    from stlmission.refinement.nlp import _FixedNLP
    from tests.geometry.support import mission

    problem = problem_from_allocation(allocate(extract_scene(mission("mockup_2uav"))))
    builds: list[int] = []
    original = _FixedNLP.solve

    def counting(self: _FixedNLP):  # type: ignore[no-untyped-def]
        out = original(self)
        builds.append(self.builds)
        return out

    monkeypatch.setattr(_FixedNLP, "solve", counting)
    reused = refine(problem)
    rounds = len(builds)
    assert rounds >= 2 and builds[-1] < rounds  # at least one round re-used the solver

    def rebuild(self: _FixedNLP):  # type: ignore[no-untyped-def]
        self._solver = None
        return original(self)

    monkeypatch.setattr(_FixedNLP, "solve", rebuild)
    rebuilt = refine(problem)
    assert reused.passed and rebuilt.passed
    assert reused.robustness == pytest.approx(rebuilt.robustness, abs=1e-6)
    for a, b in zip(reused.drones, rebuilt.drones):
        np.testing.assert_allclose(a.waypoints.positions, b.waypoints.positions, atol=1e-5)
