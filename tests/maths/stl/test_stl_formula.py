"""The formula tree: validation, structural equality, helpers."""

from __future__ import annotations

import pytest

from stlmission.kernel.errors import SpecError
from stlmission.maths.stl import (
    Always,
    And,
    Band,
    Box,
    Dist,
    Environment,
    FalseF,
    InBox,
    Interval,
    Not,
    Or,
    Segment,
    TrueF,
    conj,
    disj,
    parse,
)


def test_structural_equality_and_hashing() -> None:
    a = Always((0, 5), And((InBox("d1", "t"), Dist("d1", "d2", ">=", 2))))
    b = Always(Interval(0.0, 5.0), And([InBox("d1", "t"), Dist("d1", "d2", ">=", 2.0)]))
    assert a == b and hash(a) == hash(b)
    assert {a: 1}[b] == 1
    assert And((TrueF(), FalseF())) != Or((TrueF(), FalseF()))
    with pytest.raises(AttributeError):
        a.child = TrueF()  # type: ignore[misc]


@pytest.mark.parametrize(
    ("build", "message"),
    [
        (lambda: Interval(-1, 2), "must be >= 0"),
        (lambda: Interval(0, float("inf")), "finite"),
        (lambda: Interval(3, 2), "exceeds"),
        (lambda: And((TrueF(),)), "at least 2 operands"),
        (lambda: And((TrueF(), TrueF()), (1.0, 0.0)), "must be > 0"),
        (lambda: Always((0, 1), TrueF(), ()), "must not be empty"),
        (lambda: InBox("1d", "t"), "identifier"),
        (lambda: InBox("d1", "F"), "reserved word"),
        (lambda: Box((1, 0, 0), (0, 1, 1)), "exceeds"),
        (lambda: Segment((0, 0, 0), (1, 1, 1), -1, 0), "radii"),
        (lambda: Band("d1", "s", 2, 1), "exceeds"),
        (lambda: Dist("d1", "d2", "==", 1), "unknown comparison"),  # type: ignore[arg-type]
    ],
)
def test_validation(build: object, message: str) -> None:
    with pytest.raises(SpecError, match=message):
        build()  # type: ignore[operator]


def test_helpers() -> None:
    p, q = InBox("d1", "a"), InBox("d1", "b")
    assert conj(p) == p and disj(p) == p
    assert conj(p, q) == And((p, q)) and disj(p, q) == Or((p, q))
    assert conj() == TrueF() and disj() == FalseF()
    assert (p & q) == And((p, q)) and (p | q) == Or((p, q)) and ~p == Not(p)
    f = parse("G[0,1] (in_box(d1,a) & !in_box(d1,b))")
    assert [type(n).__name__ for n in f.subformulas()] == ["Always", "And", "InBox", "Not", "InBox"]


def test_environment_resolves_and_validates() -> None:
    env = Environment(
        boxes={"t": ((0, 0, 0), (1, 1, 1))}, segments={"s": ((0, 0, 0), (0, 0, 1), 1, 1)}
    )
    assert env.box("t") == Box((0, 0, 0), (1, 1, 1))
    assert env.segment("s").rb == 1.0
    literal = Box((0, 0, 0), (2, 2, 2))
    assert env.box(literal) is literal
    with pytest.raises(SpecError, match="unknown box region 'u'"):
        env.box("u")
    with pytest.raises(SpecError, match="3 coordinates"):
        Environment(boxes={"t": ((0, 0), (1, 1))})
