"""Text syntax: parsing, canonical printing and located errors."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from stl_strategies import any_formulas

from stlmission.kernel.errors import SpecError
from stlmission.maths.stl import (
    Always,
    And,
    Band,
    Box,
    Compare,
    Dist,
    Eventually,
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
    TrueF,
    Until,
    parse,
)

P = InBox("d1", "a")
Q = InBox("d1", "b")
R = InBox("d1", "c")


def test_design_examples_parse_to_the_expected_trees() -> None:
    assert parse("G[0,300](in_ws(d1) & !in_box(d1, tower))") == Always(
        Interval(0, 300), And((InBox("d1", "workspace"), Not(InBox("d1", "tower"))))
    )
    assert parse("F[0,280] (G[0,3] in_box(d2, target_4))") == Eventually(
        (0, 280), Always((0, 3), InBox("d2", "target_4"))
    )


def test_predicates() -> None:
    x, y = Signal("d1", "x"), Signal("d1", "y")
    assert parse("x(d1) - 2*y(d1) <= 3.5") == Compare(
        LinExpr(((1.0, x), (-2.0, y))), "<=", LinExpr((), 3.5)
    )
    assert parse("z(uav2) >= 20") == Compare(
        LinExpr(((1.0, Signal("uav2", "z")),)), ">=", LinExpr((), 20.0)
    )
    assert parse("-x(d1) + 1 - 0.5 > y(d1)*3 - 2") == Compare(
        LinExpr(((-1.0, x),), 0.5), ">", LinExpr(((3.0, y),), -2.0)
    )
    assert parse("in_box(d1, [0,0,0], [1,2,3])") == InBox("d1", Box((0, 0, 0), (1, 2, 3)))
    assert parse("out_box(d1, tower)") == OutBox("d1", "tower")
    assert parse("dist(d1, d2) >= 3") == Dist("d1", "d2", ">=", 3.0)
    assert parse("speed(d1) <= 1.5") == Speed("d1", "<=", 1.5)
    assert parse("band(d2, blade1_le_axis, 7.5, 8.5)") == Band("d2", "blade1_le_axis", 7.5, 8.5)
    assert parse("band(d2, seg([0,0,0], [0,0,-61.5], 2, 0.7), 7.5, 8.5)") == Band(
        "d2", Segment((0, 0, 0), (0, 0, -61.5), 2, 0.7), 7.5, 8.5
    )


def test_precedence_and_associativity() -> None:
    # unary > U > & > | > ->, and -> is right-associative.
    assert parse("!in_box(d1, a) & in_box(d1, b)") == And((Not(P), Q))
    assert parse("in_box(d1,a) | in_box(d1,b) & in_box(d1,c)") == Or((P, And((Q, R))))
    assert parse("in_box(d1,a) -> in_box(d1,b) -> in_box(d1,c)") == Implies(P, Implies(Q, R))
    assert parse("in_box(d1,a) & in_box(d1,b) -> in_box(d1,c)") == Implies(And((P, Q)), R)
    assert parse("in_box(d1,a) U[0,1] in_box(d1,b) & in_box(d1,c)") == And((Until((0, 1), P, Q), R))
    assert parse("G[0,1] in_box(d1,a) U[0,2] in_box(d1,b)") == Until((0, 2), Always((0, 1), P), Q)
    assert parse("X X in_box(d1,a)") == Next(Next(P))
    # chains are n-ary, parentheses keep nesting
    assert parse("in_box(d1,a) & in_box(d1,b) & in_box(d1,c)") == And((P, Q, R))
    assert parse("(in_box(d1,a) & in_box(d1,b)) & in_box(d1,c)") == And((And((P, Q)), R))


def test_weights_and_comments() -> None:
    assert parse("&{2, 1, 1}(in_box(d1,a), in_box(d1,b), in_box(d1,c))") == And(
        (P, Q, R), (2.0, 1.0, 1.0)
    )
    assert parse("|{1,3}(in_box(d1,a), true)") == Or((P, TrueF()), (1.0, 3.0))
    assert parse("G[0, 10]{1, 3} in_box(d1, a)  # comment\n") == Always((0, 10), P, (1.0, 3.0))


def test_printing_examples() -> None:
    text = "G[0, 300] (in_box(d1, workspace) & !in_box(d1, tower))"
    assert str(parse(text)) == text
    assert str(parse("x(d1)-2*y(d1)<=3.5")) == "x(d1) - 2*y(d1) <= 3.5"
    assert (
        str(parse("&{2,1}(in_box(d1,a), in_box(d1,b))")) == "&{2, 1}(in_box(d1, a), in_box(d1, b))"
    )
    assert str(parse("G[0.1,0.30000000000000004] in_box(d1,a)")) == (
        "G[0.1, 0.30000000000000004] in_box(d1, a)"
    )


@settings(max_examples=300, deadline=None)
@given(any_formulas(depth=4))
def test_print_parse_round_trip(formula: object) -> None:
    text = str(formula)
    assert parse(text) == formula
    assert hash(parse(text)) == hash(formula)


@pytest.mark.parametrize(
    ("text", "message", "column"),
    [
        ("G[0,10 (in_box(d1, t))", "expected ']' after interval", 8),
        ("G[0,10] (in_box(d1, t)", "expected ')' to close '('", 23),
        ("G (in_box(d1, t))", "expected '[' after 'G'", 3),
        ("in_box(d1, t) &", "expected a formula, found end of formula", 16),
        ("foo(d1) <= 3", "unknown predicate or signal 'foo'", 1),
        ("x(d1) <= 3 y(d1) <= 1", "unexpected 'y' after a complete formula", 12),
        ("G[5,1] in_box(d1, t)", "interval start 5.0 exceeds its end 1.0", 2),
        ("G[0,1]{1,-2} in_box(d1, t)", "weights must be > 0", 7),
        ("&{1,2,3}(in_box(d1,a), in_box(d1,b))", "2 operands but 3 weights", 1),
        ("in_box(d1, [0,0], [1,1,1])", "expected ',' between the coordinates", 16),
        ("in_box(d1, [2,0,0], [1,1,1])", "box lower corner", 12),
        ("x(d1) <= 1e999", "out of range", 10),
        ("x(d1) <= 3 $", "unexpected character '$'", 12),
        ("", "empty formula", 1),
        ("dist(d1) >= 2", "expected ',' between the two drones", 8),
        ("x(G) >= 1", "reserved word 'G'", 1),
    ],
)
def test_errors_are_located(text: str, message: str, column: int) -> None:
    with pytest.raises(SpecError) as info:
        parse(text)
    first = str(info.value).splitlines()[0]
    assert first.startswith(f"formula:1:{column}: ")
    assert message in first
    lines = str(info.value).splitlines()
    assert lines[1] == "  " + text
    assert lines[2] == "  " + " " * (column - 1) + "^"


def test_error_on_a_later_line_names_its_line_and_source() -> None:
    with pytest.raises(SpecError) as info:
        parse("G[0, 10] (in_box(d1, a)\n  & in_box(d1, b]", source="mission.yaml:clause 3")
    lines = str(info.value).splitlines()
    assert lines[0].startswith("mission.yaml:clause 3:2:17: expected ')'")
    assert lines[1] == "    & in_box(d1, b]"
    assert lines[2] == "  " + " " * 16 + "^"


def test_deep_nesting_is_an_error_not_a_crash() -> None:
    with pytest.raises(SpecError, match="nested too deeply"):
        parse("!" * 100000 + "in_box(d1, a)")


def test_tube_and_speed_time_constant_round_trip() -> None:
    from stlmission.maths.stl import Tube

    assert parse("tube(d1, edge_path, 0.75)") == Tube("d1", "edge_path", 0.75)
    assert parse("speed(d1, 2) <= 1.5") == Speed("d1", "<=", 1.5, 2.0)
    for text in ("G[0, 4] (tube(d1, p, 1) & speed(d1, 2) <= 1.5)", "speed(d1) >= 0.5"):
        assert parse(text).to_text() == text
