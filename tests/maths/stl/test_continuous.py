"""Robustness between samples (stlmission.maths.stl.continuous) against brute force.

The reference is an independent dense evaluation: the discrete robustness of the same
formula on the trajectory sampled every 0.2 ms (``Waypoints.evaluate``), and for the
polynomial helpers a 20 001-point grid. For ``G``/``&`` formulas the continuous value
is an infimum over every instant, so it must be at most the dense one, and close to it
(the dense grid misses at most speed × spacing of a kink); for the other operators it
must be a lower bound up to the same slack.
"""

from __future__ import annotations

import numpy as np
import pytest

from stlmission.kernel.errors import SpecError
from stlmission.maths.dynamics import Waypoints, velocities_from_positions
from stlmission.maths.stl import (
    Aim,
    Always,
    Box,
    Environment,
    Interval,
    Path,
    Segment,
    Trace,
    parse,
    robustness,
)
from stlmission.maths.stl.continuous import (
    PiecewiseTrace,
    continuous_clauses,
    continuous_robustness,
)
from stlmission.maths.stl.polynomials import poly_eval, unit_range, unit_roots
from stlmission.spec import piecewise_trace_of, trace_of

DENSE_S = 5e-4
SEGMENT_S = 1.0


def _random_waypoints(rng: np.random.Generator, segments: int, scale: float) -> Waypoints:
    positions = np.cumsum(rng.normal(0.0, scale, (segments + 1, 3)), axis=0)
    velocities = velocities_from_positions(positions, rng.normal(0.0, scale, 3), SEGMENT_S)
    return Waypoints(SEGMENT_S, 0.0, positions, velocities)


def _env() -> Environment:
    spans = (-2.0, -0.5, 0.7, 1.5, 3.0)
    points = tuple((0.3 * np.sin(s), s, 0.2 * s) for s in spans)
    return Environment(
        boxes={
            "room": Box((-3.0, -3.0, -3.0), (3.0, 3.0, 3.0)),
            "block": Box((-0.5, -0.4, -0.6), (0.6, 0.5, 0.4)),
            "thin": Box((-2.0, -0.1, -0.2), (2.0, 0.1, 0.2)),
        },
        segments={"rod": Segment((-1.0, 0.0, 0.0), (1.0, 0.5, 0.2), 0.3, 0.1)},
        paths={"line": Path((0.0, 0.0, 0.0), (0.0, 1.0, 0.0), spans, points)},
    )


G_FORMULAS = [
    "G[0,6] in_box(a, room)",
    "G[0,6] out_box(a, block)",
    "G[1,5] out_box(a, thin) & out_box(b, block)",
    "G[0,6] dist(a, b) >= 0.5",
    "G[0,6] dist(a, b) <= 4",
    "G[0,6] speed(a) <= 2",
    "G[0,6] speed(b, 1.5) >= 0.1",
    "G[0,6] (x(a) - 0.5*y(b) + vz(a) <= 1.2)",
    "G[0,6] tube(a, line, 1.5)",
    "G[2,4] (tube(b, line, 2) & in_box(a, room))",
]


@pytest.fixture(scope="module", params=range(4))
def traces(request: pytest.FixtureRequest):  # type: ignore[no-untyped-def]
    rng = np.random.default_rng(1000 + request.param)
    scale = 0.3 + 0.2 * request.param
    waypoints = {"a": _random_waypoints(rng, 8, scale), "b": _random_waypoints(rng, 8, scale)}
    period = (0.5, 1.0)[request.param % 2]
    return piecewise_trace_of(waypoints, period), trace_of(waypoints, DENSE_S), waypoints


def _slack(waypoints: dict[str, Waypoints]) -> float:
    """What a DENSE_S grid can miss of an infimum: the largest speed times the spacing."""
    top = max(float(np.abs(w.velocities).max()) for w in waypoints.values())
    return 3.0 * top * DENSE_S * 2.0


@pytest.mark.parametrize("text", G_FORMULAS)
def test_always_is_the_infimum_between_samples(traces, text: str) -> None:  # type: ignore[no-untyped-def]
    piecewise, dense, waypoints = traces
    formula = parse(text)
    env = _env()
    value = continuous_robustness(formula, piecewise, env)
    reference = robustness(formula, dense, env)
    sampled = robustness(formula, piecewise.samples, env)
    assert value <= reference + 1e-9
    assert reference - value <= _slack(waypoints)
    assert value <= sampled + 1e-12
    # Refining every cell (no θ pruning) gives the same value.
    assert continuous_robustness(formula, piecewise, env, exact_below=np.inf) == pytest.approx(
        value, abs=1e-12
    )


OTHER_FORMULAS = [
    "F[0,6] in_box(a, block)",
    "F[0.3,2.7] dist(a, b) <= 1",
    "G[0,3] F[0,2] out_box(a, block)",
    "F[0,4] G[0,1.5] in_box(b, room)",
    "!(G[0,6] in_box(a, block))",
    "in_box(a, room) U[0,4] out_box(b, thin)",
    "G[0,5] (in_box(a, block) -> speed(a) <= 1.5)",
    "G[0,6] band(a, rod, 0.2, 3)",
    "G[0.25,5.75] (out_box(a, block) | dist(a, b) >= 1)",
    "G[0,6]{1, 3} out_box(a, thin)",
    "F[0,6]{2, 1} in_box(a, block)",
]


@pytest.mark.parametrize("text", OTHER_FORMULAS)
def test_every_operator_is_a_lower_bound(traces, text: str) -> None:  # type: ignore[no-untyped-def]
    piecewise, dense, waypoints = traces
    formula = parse(text)
    env = _env()
    value = continuous_robustness(formula, piecewise, env)
    assert value <= robustness(formula, dense, env) + _slack(waypoints) + 1e-9


def test_next_is_one_sample_period_later(traces) -> None:  # type: ignore[no-untyped-def]
    piecewise, _, _ = traces
    env = _env()
    dt = piecewise.dt
    for child in ("out_box(a, block)", "G[0,2] dist(a, b) >= 0.5"):
        shifted = continuous_robustness(parse(f"X ({child})"), piecewise, env)
        delayed = continuous_robustness(parse(f"G[{dt:g},{dt:g}] ({child})"), piecewise, env)
        assert shifted == pytest.approx(delayed, abs=1e-12)


def test_at_rest_continuous_equals_sampled() -> None:
    p = np.tile([0.2, 0.1, 0.0], (7, 1))
    w = {"a": Waypoints(1.0, 0.0, p, np.zeros_like(p)), "b": Waypoints(1.0, 0.0, p + 2, 0 * p)}
    piecewise = piecewise_trace_of(w, 0.5)
    env = _env()
    for text in G_FORMULAS[:6]:
        formula = parse(text)
        assert continuous_robustness(formula, piecewise, env) == pytest.approx(
            robustness(formula, piecewise.samples, env), abs=1e-12
        )


def test_clauses_are_the_operands_of_the_top_and() -> None:
    rng = np.random.default_rng(7)
    w = {"a": _random_waypoints(rng, 6, 0.5), "b": _random_waypoints(rng, 6, 0.5)}
    piecewise = piecewise_trace_of(w, 1.0)
    env = _env()
    operands = [parse(t) for t in G_FORMULAS[:4]]
    root, clauses = continuous_clauses(
        parse(" & ".join(f"({t})" for t in G_FORMULAS[:4])), piecewise, env
    )
    assert clauses == pytest.approx([continuous_robustness(f, piecewise, env) for f in operands])
    assert root == pytest.approx(min(clauses))


def test_horizon_beyond_the_trace_is_refused() -> None:
    from stlmission.kernel.errors import SpecError

    p = np.zeros((3, 3))
    piecewise = piecewise_trace_of({"a": Waypoints(1.0, 0.0, p, p)}, 1.0)
    with pytest.raises(SpecError, match="horizon"):
        continuous_robustness(parse("G[0,3] in_box(a, room)"), piecewise, _env())


def test_cell_polynomials_are_the_primitive() -> None:
    rng = np.random.default_rng(3)
    w = _random_waypoints(rng, 5, 1.0)
    polys = w.cell_polynomials(4)
    u = np.linspace(0.0, 1.0, 11)
    for cell in range(polys.shape[0]):
        times = (cell + u) * 0.25
        expected = w.evaluate(times).p
        got = poly_eval(polys[cell], u[None, :]).T
        np.testing.assert_allclose(got, expected, atol=1e-12)


# ------------------------------------------------------------------ polynomial helpers


def test_unit_range_matches_brute_force_on_random_quintics() -> None:
    rng = np.random.default_rng(11)
    coeffs = rng.normal(0.0, 1.0, (300, 6)) * rng.choice([1e-3, 1.0, 1e3], (300, 1))
    coeffs[:20, 5] = 0.0  # lower degrees too
    coeffs[20:30, 3:] = 0.0
    lo, hi = unit_range(coeffs)
    grid = np.linspace(0.0, 1.0, 20_001)
    values = poly_eval(coeffs, grid[None, :])
    scale = np.abs(values).max(axis=1) + 1e-300
    assert np.all(lo <= values.min(axis=1) + 1e-12 * scale)
    assert np.all(hi >= values.max(axis=1) - 1e-12 * scale)
    # Exact, not only sound: the grid's extremum is within ~ its spacing squared.
    assert np.all(values.min(axis=1) - lo <= 1e-7 * scale)
    assert np.all(hi - values.max(axis=1) <= 1e-7 * scale)


def test_unit_roots_finds_known_roots() -> None:
    # (u - 0.2)(u - 0.5)^2 (u - 0.9)(u + 3): four roots in [0, 1] counting the double.
    coeffs = np.polynomial.polynomial.polyfromroots([0.2, 0.5, 0.5, 0.9, -3.0])
    roots = unit_roots(coeffs[None, :])[0]
    found = np.sort(roots[~np.isnan(roots)])
    for r in (0.2, 0.5, 0.9):
        assert np.min(np.abs(found - r)) < 1e-6
    assert np.all((found >= 0) & (found <= 1))
    assert np.all(np.isnan(unit_roots(np.zeros((2, 6)))))


def _swinging_camera(rates: bool) -> tuple[PiecewiseTrace, Environment, float, float]:
    """A drone flying along x at v past a wall line at y = d, its camera swinging about
    the wall's normal, ψ = π/2 + A sin(π t / Δt): level with the wall at every sample,
    off by A between them. The miss is d·|sin(A sin(π t / Δt))| (w = (0, d, 0))."""
    v, d, amplitude, dt = 0.8, 3.0, 0.1, 0.5
    t = dt * np.arange(5)
    p = np.column_stack([v * t, np.zeros_like(t), np.zeros_like(t)])
    heading = np.column_stack([np.pi / 2 + amplitude * np.sin(np.pi * t / dt), np.zeros_like(t)])
    samples = Trace(dt=dt, positions={"d": p}, headings={"d": heading})
    cells = np.stack([p[:-1], np.tile([v * dt, 0.0, 0.0], (4, 1))], axis=2)  # p_i + (v dt) u
    peak_rate = amplitude * np.pi / dt
    bounds = {"d": np.tile([peak_rate, 0.0], (4, 1))} if rates else {}
    path = Path((0.0, 0.0, 0.0), (1.0, 0.0, 0.0), (-10.0, 10.0), ((-10.0, d, 0.0), (10.0, d, 0.0)))
    return (
        PiecewiseTrace(samples, {"d": cells}, bounds),
        Environment(paths={"A": path}),
        d,
        amplitude,
    )


def test_aim_is_bounded_between_samples_by_its_lipschitz_constant() -> None:
    """The samples see no miss; between them the camera swings by A: the bound must
    see it, within K Δt/2 (K = v + (d + v Δt/2) A π/Δt)."""
    trace, env, d, amplitude = _swinging_camera(rates=True)
    formula = Always(Interval(0.0, 2.0), Aim("d", "A", 1.0))
    exact = 1.0 - d * np.sin(amplitude)
    assert robustness(formula, trace.samples, env) == pytest.approx(1.0, abs=1e-12)
    bound = continuous_robustness(formula, trace, env)
    assert bound <= exact + 1e-12
    lipschitz = 0.8 + (d + 0.8 * 0.25) * amplitude * np.pi / 0.5
    assert bound >= 1.0 - lipschitz * 0.25 - 1e-12


def test_aim_without_heading_rates_is_refused_between_samples() -> None:
    trace, env, _, _ = _swinging_camera(rates=False)
    with pytest.raises(SpecError, match="heading rates"):
        continuous_robustness(Always(Interval(0.0, 2.0), Aim("d", "A", 1.0)), trace, env)
    with pytest.raises(SpecError, match="shape"):
        PiecewiseTrace(trace.samples, trace.positions, {"d": np.zeros((3, 2))})
