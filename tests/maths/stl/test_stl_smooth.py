"""Smooth robustness compiled to CasADi: bounds, convergence, soundness, settings."""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from stl_strategies import DT, eval_formulas

from stlmission.kernel.errors import SpecError
from stlmission.maths.stl import (
    Environment,
    Formula,
    Smoothing,
    SymbolicTrace,
    Trace,
    horizon_samples,
    parse,
    robustness,
    smooth_robustness,
    smooth_robustness_signal,
)

ca = pytest.importorskip("casadi")

ENV = Environment(
    boxes={"ws": ((-3, -3, -3), (3, 3, 3)), "tower": ((-0.5, -0.5, -3), (0.5, 0.5, 1))},
    segments={"blade": ((0, 0, 1), (0, 2, 1), 0.3, 0.1)},
)
MISSION = parse(
    "G[0, 2] (in_box(d1, ws) & out_box(d1, tower) & dist(d1, d2) >= 0.3 & speed(d1) <= 5)"
    " & F[0, 1.5] G[0, 0.5] band(d1, blade, 0.2, 1.5)"
    " & (x(d1) >= -2 U[0, 1] in_box(d2, [-3,-3,-3],[3,3,3]))"
    " & !(X in_box(d2, tower)) & (z(d1) > 5 -> F[0,1] in_box(d1, ws))"
)


def random_trace(seed: int, n: int = 30) -> Trace:
    rng = np.random.default_rng(seed)
    return Trace(
        0.1,
        {"d1": rng.uniform(-2, 2, (n, 3)), "d2": rng.uniform(-2, 2, (n, 3))},
        {"d1": rng.uniform(-2, 2, (n, 3)), "d2": rng.uniform(-2, 2, (n, 3))},
    )


def numeric(trace: Trace) -> SymbolicTrace:
    """The same samples as CasADi DM constants (evaluates the expression graph directly)."""
    return SymbolicTrace(
        trace.dt,
        {d: ca.DM(p) for d, p in trace.positions.items()},
        {d: ca.DM(v) for d, v in trace.velocities.items()},
    )


def smooth_value(formula: Formula, trace: Trace, **kwargs: object) -> float:
    return float(smooth_robustness(formula, numeric(trace), ENV, Smoothing(**kwargs)))  # type: ignore[arg-type]


def test_symbolic_function_matches_exact_for_large_k() -> None:
    trace = random_trace(1)
    X1 = ca.SX.sym("p1", trace.n_samples, 3)
    V1 = ca.SX.sym("v1", trace.n_samples, 3)
    sym = SymbolicTrace(
        trace.dt,
        {"d1": X1, "d2": ca.DM(trace.position("d2"))},
        {"d1": V1, "d2": ca.DM(trace.velocity("d2"))},
    )
    expr = smooth_robustness(MISSION, sym, ENV, Smoothing(k=1e5))
    fn = ca.Function("rho", [X1, V1], [expr, ca.gradient(expr, X1)])
    value, grad = fn(trace.position("d1"), trace.velocity("d1"))
    exact = robustness(MISSION, trace, ENV)
    assert float(value) <= exact + 1e-12
    assert float(value) == pytest.approx(exact, abs=1e-3)
    assert np.isfinite(np.array(grad)).all()


@pytest.mark.parametrize("seed", range(4))
def test_sound_mode_is_below_exact_and_converges(seed: int) -> None:
    trace = random_trace(seed)
    exact = robustness(MISSION, trace, ENV)
    gaps = []
    for k in (1.0, 10.0, 100.0, 1e3, 1e4):
        value = smooth_value(MISSION, trace, k=k)
        assert value <= exact + 1e-12
        gaps.append(exact - value)
    assert gaps[-1] < 2e-3
    assert gaps[-1] < gaps[0]


def test_lse_mode_over_approximates_max_and_converges() -> None:
    trace = random_trace(5)
    f = parse("F[0, 2] in_box(d1, ws)")
    exact = robustness(f, trace, ENV)
    assert smooth_value(f, trace, k=5.0, mode="lse") > exact
    assert smooth_value(f, trace, k=5.0, mode="sound") < exact
    assert smooth_value(f, trace, k=1e4, mode="lse") == pytest.approx(exact, abs=1e-3)


def test_normalisation_reduces_the_bias_of_long_windows() -> None:
    trace = random_trace(6, n=400)
    f = parse("G[0, 39.9] dist(d1, d2) >= 0")
    exact = robustness(f, trace, ENV)
    plain = smooth_value(f, trace, k=20.0)
    normalised = smooth_value(f, trace, k=20.0, normalize=True)
    assert plain < normalised <= exact + 1e-12
    # the bias bound log(n)/k for n = 400 samples
    assert exact - plain <= math.log(400) / 20.0 + 1e-9
    assert exact - normalised <= math.log(2) / 20.0 + 1e-9


def test_per_kind_sharpness_overrides() -> None:
    trace = random_trace(7)
    f = parse("G[0, 2] in_box(d1, ws)")
    base = smooth_value(f, trace, k=5.0)
    sharper = smooth_value(f, trace, k=5.0, per_kind={"always": 500.0, "predicate": 500.0})
    assert base < sharper <= robustness(f, trace, ENV) + 1e-12
    assert Smoothing(per_kind={"and": 3.0}).sharpness("and", 8) == 3.0
    assert Smoothing(k=2.0, normalize=True).sharpness("or", 8) == pytest.approx(6.0)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"k": 0.0}, "Expected k > 0."),
        ({"k": -1.0}, "Expected k > 0."),
        ({"k": math.inf}, "Expected k > 0."),
        ({"per_kind": {"always": 0.0}}, "Expected k > 0."),
        ({"per_kind": {"sometimes": 1.0}}, "Unknown operator kind"),
        ({"mode": "fast"}, "Expected mode"),
        ({"eps": 0.0}, "Expected eps > 0."),
    ],
)
def test_smoothing_validation(kwargs: dict[str, object], message: str) -> None:
    with pytest.raises(ValueError, match=message):
        Smoothing(**kwargs)  # type: ignore[arg-type]


def _sound_implies_exact(formula: Formula, seed: int, k: float) -> None:
    rng = np.random.default_rng(seed)
    n = 16
    p1 = np.round(rng.uniform(-2, 2, (n, 3)) * 4) / 4
    p2 = np.round(rng.uniform(-2, 2, (n, 3)) * 4) / 4
    trace = Trace(DT, {"d1": p1, "d2": p2})
    if horizon_samples(formula, DT) > n - 1:
        return
    exact = robustness(formula, trace)
    value = float(smooth_robustness(formula, numeric(trace), None, Smoothing(k=k)))
    assert value <= exact + 1e-9
    if value > 0:
        assert exact > 0


@settings(max_examples=60, deadline=None)
@given(eval_formulas(depth=3), st.integers(0, 2**16), st.sampled_from([0.5, 3.0, 30.0]))
def test_sound_smooth_positive_implies_exact_positive(
    formula: Formula, seed: int, k: float
) -> None:
    _sound_implies_exact(formula, seed, k)


@settings(max_examples=60, deadline=None)
@given(
    eval_formulas(depth=3, weighted=True), st.integers(0, 2**16), st.sampled_from([0.5, 3.0, 30.0])
)
def test_weighted_sound_smooth_keeps_the_bound(formula: Formula, seed: int, k: float) -> None:
    # exact weighted robustness has the sign of the classic one, so smooth > 0 certifies
    _sound_implies_exact(formula, seed, k)


def test_weighted_smooth_converges_to_weighted_exact() -> None:
    f = parse("G[0, 1]{1, 3} &{2, 1}(in_box(d1, ws), dist(d1, d2) >= 0.5)")
    trace = random_trace(8)
    exact = robustness(f, trace, ENV)
    assert smooth_value(f, trace, k=1e5) == pytest.approx(exact, abs=1e-3)
    assert smooth_value(f, trace, k=1e5) <= exact + 1e-12


def test_signal_and_errors() -> None:
    trace = random_trace(9, n=10)
    sig = smooth_robustness_signal(parse("G[0, 0.5] in_box(d1, ws)"), numeric(trace), ENV)
    assert sig.shape == (5, 1)
    with pytest.raises(SpecError, match="exceeds the trace length"):
        smooth_robustness(parse("G[0, 5] in_box(d1, ws)"), numeric(trace), ENV)
    with pytest.raises(SpecError, match="unknown box region 'nope'"):
        smooth_robustness(parse("in_box(d1, nope)"), numeric(trace), ENV)
    with pytest.raises(SpecError, match="constant"):
        smooth_robustness(parse("true | in_box(d1, ws)"), numeric(trace), ENV)
    with pytest.raises(SpecError, match="shape"):
        SymbolicTrace(0.1, {"d1": ca.DM.zeros(4, 2)})
    # constants next to predicates fold away
    f = parse("(true & in_box(d1, ws)) | false")
    assert smooth_value(f, trace, k=1e5) == pytest.approx(robustness(f, trace, ENV), abs=1e-3)


def test_import_does_not_load_casadi() -> None:
    code = "import sys, stlmission.maths.stl; assert 'casadi' not in sys.modules"
    subprocess.run([sys.executable, "-c", code], check=True)


def test_tube_compiles_to_the_exact_value() -> None:
    """The CasADi path offset (clipped ramps) and the exact one (np.interp) agree."""
    from stlmission.maths.stl import Path
    from stlmission.maths.stl import robustness_signal as stl_signal

    path = Path(
        (0, 0, 0), (0, 1, 0), (-1.0, 0.5, 2.5), ((0.3, -1, 1), (0.1, 0.5, 1.4), (0, 2.5, 1))
    )
    env = Environment(paths={"p": path})
    formula = parse("tube(d1, p, 1.2)")
    for seed in range(3):
        trace = random_trace(seed)
        exact = stl_signal(formula, trace, env)
        smooth = np.asarray(
            smooth_robustness_signal(formula, numeric(trace), env, Smoothing(mode="sound"))
        ).ravel()
        assert np.all(smooth <= exact + 1e-12)
        np.testing.assert_allclose(smooth, exact, atol=Smoothing().eps + 1e-12)
