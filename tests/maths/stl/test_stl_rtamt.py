"""Cross-check of exact robustness against rtamt's discrete-time offline monitor.

rtamt var ``x1`` is our ``x(d1)``, ``y1`` is ``y(d1)``, ``x2`` is ``x(d2)``. rtamt pads
the future beyond the trace (truncated windows, ``next`` = +inf at the end); we compare
at every sample where our signal is defined, where both must agree to 1e-9.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from stl_strategies import DT, RTAMT_VARS, eval_formulas, eval_traces

from stlmission.maths.stl import (
    Always,
    And,
    Compare,
    Eventually,
    Formula,
    Implies,
    Next,
    Not,
    Or,
    Trace,
    Until,
    horizon_samples,
    parse,
    robustness_signal,
)
from stlmission.maths.stl.printer import fmt_number

rtamt = pytest.importorskip(
    "rtamt",
    reason="rtamt (the reference STL monitor) is not installed; it does not install on "
    "Python 3.13, so the cross-check against it runs on 3.11-3.12 only",
)

_OUR_TO_RTAMT = {v: k for k, v in RTAMT_VARS.items()}


def _bound(seconds: float) -> str:
    return fmt_number(seconds)


def to_rtamt(node: Formula) -> str:
    """Fully parenthesised rtamt text of ``node``."""
    if isinstance(node, Compare):

        def side(expr: object) -> str:
            parts = [f"{c!r}*{_OUR_TO_RTAMT[(s.drone, s.var)]}" for c, s in expr.terms]  # type: ignore[attr-defined]
            parts.append(repr(expr.const))  # type: ignore[attr-defined]
            return " + ".join(parts)

        return f"(({side(node.lhs)}) {node.op} ({side(node.rhs)}))"
    if isinstance(node, Not):
        return f"(not {to_rtamt(node.child)})"
    if isinstance(node, And | Or):
        word = " and " if isinstance(node, And) else " or "
        text = to_rtamt(node.operands[0])
        for child in node.operands[1:]:
            text = f"({text}{word}{to_rtamt(child)})"
        return text
    if isinstance(node, Implies):
        return f"({to_rtamt(node.left)} implies {to_rtamt(node.right)})"
    if isinstance(node, Always | Eventually):
        word = "always" if isinstance(node, Always) else "eventually"
        iv = node.interval
        return f"({word}[{_bound(iv.lo)}:{_bound(iv.hi)}] {to_rtamt(node.child)})"
    if isinstance(node, Until):
        iv = node.interval
        return (
            f"({to_rtamt(node.left)} until[{_bound(iv.lo)}:{_bound(iv.hi)}] {to_rtamt(node.right)})"
        )
    if isinstance(node, Next):
        return f"(next {to_rtamt(node.child)})"
    raise AssertionError(node)


def rtamt_signal(node: Formula, trace: Trace) -> np.ndarray:
    spec = rtamt.StlDiscreteTimeSpecification()
    for var in RTAMT_VARS:
        spec.declare_var(var, "float")
    spec.set_sampling_period(int(DT * 1000), "ms", 0.1)
    spec.spec = to_rtamt(node)
    spec.parse()
    n = trace.n_samples
    data: dict[str, list[float]] = {"time": [i * DT for i in range(n)]}
    for var, (drone, sig) in RTAMT_VARS.items():
        data[var] = [float(v) for v in trace.position(drone)[:, "xyz".index(sig)]]
    return np.array([value for _, value in spec.evaluate(data)])


def assert_matches_rtamt(formula: Formula, trace: Trace) -> int:
    ours = robustness_signal(formula, trace)
    theirs = rtamt_signal(formula, trace)[: len(ours)]
    compared = 0
    for t, (a, b) in enumerate(zip(ours, theirs, strict=True)):
        if math.isfinite(a) and math.isfinite(b):
            assert abs(a - b) <= 1e-9, f"t={t}: ours {a} rtamt {b} for {formula}"
            compared += 1
        else:
            assert a == b, f"t={t}: ours {a} rtamt {b} for {formula}"
    return compared


@settings(max_examples=400, deadline=None)
@given(eval_formulas(depth=4), eval_traces(min_size=14, max_size=24))
def test_random_formulas_match_rtamt(formula: Formula, trace: Trace) -> None:
    if horizon_samples(formula, DT) > trace.n_samples - 1:
        return  # rejected by design (we refuse, rtamt pads); covered in test_stl_exact
    assert_matches_rtamt(formula, trace)


@pytest.mark.parametrize(
    "text",
    [
        "x(d1) >= 0.5 U[0.5,1.5] y(d1) >= 0",
        "!(x(d1) >= 0) U[0,2] (y(d1) <= 0.25 | x(d2) > 1)",
        "G[0,1] F[0.5,1] X (x(d1) - 2*x(d2) <= 0.5)",
        "(x(d1) >= 0 -> F[0,1.5] y(d1) >= 0) & G[1,1] x(d2) < 0",
    ],
)
def test_hand_picked_formulas_match_rtamt(text: str) -> None:
    rng = np.random.default_rng(3)
    trace = Trace(DT, {"d1": rng.normal(size=(30, 3)), "d2": rng.normal(size=(30, 3))})
    assert assert_matches_rtamt(parse(text), trace) > 20
