"""Smooth robustness on traces shorter than an unused operand's horizon (issue #17).

The exact evaluator clamps a subformula's signal length at 0; the smooth compiler used
not to, and built U's left operand even for ``U[0, 0]``, so casadi raised "Dimension
mismatch for fmin" instead of returning a value.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from stl_strategies import DT, eval_formulas

from stlmission.maths.stl import Smoothing, SymbolicTrace, Trace, horizon_samples, parse, robustness
from stlmission.maths.stl import smooth_robustness as smooth

ca = pytest.importorskip("casadi")


def _numeric(trace: Trace) -> SymbolicTrace:
    return SymbolicTrace(trace.dt, {d: ca.DM(p) for d, p in trace.positions.items()})


def test_until_with_a_long_unused_left_operand() -> None:
    x = np.array([1.0, 2.5, 0.5, 3.0, 1.0])
    p = np.zeros((5, 3))
    p[:, 0] = x
    trace = Trace(1.0, {"d1": p})
    formula = parse("(G[0, 7] x(d1) >= 0) U[0, 0] x(d1) >= 2")
    assert robustness(formula, trace) == pytest.approx(-1.0)
    value = float(smooth(formula, _numeric(trace), None, Smoothing(k=1e4)))
    assert value == pytest.approx(-1.0, abs=1e-3)
    assert value <= -1.0 + 1e-12


@settings(max_examples=80, deadline=None)
@given(eval_formulas(depth=3), st.integers(0, 2**16), st.integers(2, 6))
def test_smooth_is_below_and_close_to_exact_on_short_traces(
    formula: object, seed: int, n: int
) -> None:
    rng = np.random.default_rng(seed)
    trace = Trace(DT, {"d1": rng.uniform(-2, 2, (n, 3)), "d2": rng.uniform(-2, 2, (n, 3))})
    if horizon_samples(formula, DT) > n - 1:  # type: ignore[arg-type]
        return
    exact = robustness(formula, trace)  # type: ignore[arg-type]
    value = float(smooth(formula, _numeric(trace), None, Smoothing(k=1e5)))  # type: ignore[arg-type]
    assert value <= exact + 1e-9
    assert value == pytest.approx(exact, abs=5e-3)
