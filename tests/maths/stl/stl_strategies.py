"""Hypothesis strategies shared by the STL tests."""

from __future__ import annotations

import numpy as np
from hypothesis import strategies as st

from stlmission.maths.stl import (
    Always,
    And,
    Band,
    Box,
    Compare,
    Dist,
    Eventually,
    FalseF,
    Formula,
    Implies,
    InBox,
    Interval,
    LinExpr,
    Next,
    Not,
    Or,
    OutBox,
    Segment,
    Signal,
    Speed,
    Trace,
    TrueF,
    Until,
)

names = st.sampled_from(["d1", "d2", "uav_3", "target_4", "blade1_le_axis", "Gx", "x"])
finite = st.floats(allow_nan=False, allow_infinity=False, width=64)
small = st.floats(min_value=-1e6, max_value=1e6, allow_nan=False)
positive_weights = st.floats(min_value=1e-3, max_value=1e3, allow_nan=False)
comparisons = st.sampled_from(["<=", "<", ">=", ">"])


@st.composite
def intervals(draw: st.DrawFn) -> Interval:
    a = draw(st.floats(min_value=0, max_value=1e6, allow_nan=False))
    b = draw(st.floats(min_value=0, max_value=1e6, allow_nan=False))
    return Interval(min(a, b), max(a, b))


@st.composite
def vec3(draw: st.DrawFn) -> tuple[float, float, float]:
    return (draw(small), draw(small), draw(small))


@st.composite
def boxes(draw: st.DrawFn) -> Box:
    p, q = draw(vec3()), draw(vec3())
    return Box(
        (min(p[0], q[0]), min(p[1], q[1]), min(p[2], q[2])),
        (max(p[0], q[0]), max(p[1], q[1]), max(p[2], q[2])),
    )


@st.composite
def segments(draw: st.DrawFn) -> Segment:
    radius = st.floats(min_value=0, max_value=1e3, allow_nan=False)
    return Segment(draw(vec3()), draw(vec3()), draw(radius), draw(radius))


@st.composite
def linexprs(draw: st.DrawFn) -> LinExpr:
    signals = st.builds(Signal, names, st.sampled_from(["x", "y", "z", "vx", "vy", "vz"]))
    terms = draw(st.lists(st.tuples(finite, signals), max_size=3))
    return LinExpr(tuple(terms), draw(finite))


@st.composite
def any_predicates(draw: st.DrawFn) -> Formula:
    kind = draw(st.integers(0, 6))
    if kind == 0:
        return Compare(draw(linexprs()), draw(comparisons), draw(linexprs()))
    if kind == 1:
        return InBox(draw(names), draw(st.one_of(names, boxes())))
    if kind == 2:
        return OutBox(draw(names), draw(st.one_of(names, boxes())))
    if kind == 3:
        return Dist(draw(names), draw(names), draw(comparisons), draw(finite))
    if kind == 4:
        return Speed(draw(names), draw(comparisons), draw(finite))
    if kind == 5:
        lo, hi = sorted((draw(small), draw(small)))
        return Band(draw(names), draw(st.one_of(names, segments())), lo, hi)
    return draw(st.sampled_from([TrueF(), FalseF()]))


def any_formulas(depth: int = 4) -> st.SearchStrategy[Formula]:
    """Every construct of the language, including weights and literals (for printing)."""
    if depth == 0:
        return any_predicates()
    sub = any_formulas(depth - 1)

    @st.composite
    def build(draw: st.DrawFn) -> Formula:
        kind = draw(st.integers(0, 9))
        if kind == 0:
            return draw(any_predicates())
        if kind == 1:
            return Not(draw(sub))
        if kind in (2, 3):
            items = tuple(draw(st.lists(sub, min_size=2, max_size=3)))
            weights = draw(
                st.none() | st.lists(positive_weights, min_size=len(items), max_size=len(items))
            )
            ctor = And if kind == 2 else Or
            return ctor(items, None if weights is None else tuple(weights))
        if kind == 4:
            return Implies(draw(sub), draw(sub))
        if kind in (5, 6):
            weights = draw(st.none() | st.lists(positive_weights, min_size=1, max_size=3))
            ctor2 = Always if kind == 5 else Eventually
            return ctor2(draw(intervals()), draw(sub), None if weights is None else tuple(weights))
        if kind == 7:
            return Until(draw(intervals()), draw(sub), draw(sub))
        if kind == 8:
            return Next(draw(sub))
        return draw(any_predicates())

    return build()


# ---------------------------------------------------------------- evaluable formulas

#: rtamt variable name -> (drone, signal var) of our language.
RTAMT_VARS = {"x1": ("d1", "x"), "y1": ("d1", "y"), "x2": ("d2", "x")}
DT = 0.5


@st.composite
def eval_predicates(draw: st.DrawFn) -> Compare:
    var = draw(st.sampled_from(sorted(RTAMT_VARS)))
    drone, sig = RTAMT_VARS[var]
    const = draw(st.integers(-8, 8)) * 0.25
    if draw(st.booleans()):
        other = draw(st.sampled_from(sorted(RTAMT_VARS)))
        d2, s2 = RTAMT_VARS[other]
        lhs = LinExpr(((1.0, Signal(drone, sig)), (-2.0, Signal(d2, s2))))
    else:
        lhs = LinExpr(((1.0, Signal(drone, sig)),))
    return Compare(lhs, draw(comparisons), LinExpr((), const))


@st.composite
def sample_intervals(draw: st.DrawFn) -> Interval:
    a = draw(st.integers(0, 3))
    b = draw(st.integers(a, a + 3))
    return Interval(a * DT, b * DT)


def eval_formulas(depth: int = 4, weighted: bool = False) -> st.SearchStrategy[Formula]:
    """Formulas over the rtamt-shared operators, intervals multiples of :data:`DT`."""
    if depth == 0:
        return eval_predicates()
    sub = eval_formulas(depth - 1, weighted)

    @st.composite
    def build(draw: st.DrawFn) -> Formula:
        kind = draw(st.integers(0, 8))
        if kind == 0:
            return draw(eval_predicates())
        if kind == 1:
            return Not(draw(sub))
        if kind in (2, 3):
            items = tuple(draw(st.lists(sub, min_size=2, max_size=3)))
            weights = None
            if weighted and draw(st.booleans()):
                weights = tuple(
                    draw(st.lists(positive_weights, min_size=len(items), max_size=len(items)))
                )
            return (And if kind == 2 else Or)(items, weights)
        if kind == 4:
            return Implies(draw(sub), draw(sub))
        if kind in (5, 6):
            weights = None
            if weighted and draw(st.booleans()):
                weights = tuple(draw(st.lists(positive_weights, min_size=1, max_size=3)))
            return (Always if kind == 5 else Eventually)(
                draw(sample_intervals()), draw(sub), weights
            )
        if kind == 7:
            return Until(draw(sample_intervals()), draw(sub), draw(sub))
        return Next(draw(sub))

    return build()


@st.composite
def eval_traces(draw: st.DrawFn, min_size: int = 8, max_size: int = 24) -> Trace:
    n = draw(st.integers(min_size, max_size))
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    # Quarter-metre grid values make ties (equal robustness) common, a classic source
    # of off-by-one disagreements.
    p1 = np.round(rng.uniform(-2, 2, size=(n, 3)) * 4) / 4
    p2 = np.round(rng.uniform(-2, 2, size=(n, 3)) * 4) / 4
    return Trace(DT, {"d1": p1, "d2": p2})
