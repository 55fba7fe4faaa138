"""The visitor every semantics dispatches through: a rule per node type, none forgotten."""

from __future__ import annotations

import inspect
from dataclasses import dataclass

import pytest

from stlmission.kernel.errors import SpecError
from stlmission.maths.stl import formula as formula_module
from stlmission.maths.stl import parse
from stlmission.maths.stl.formula import Formula, InBox, Not, Predicate
from stlmission.maths.stl.visitor import (
    OPERATOR_RULES,
    PREDICATE_RULES,
    FormulaVisitor,
    OperatorVisitor,
    PredicateVisitor,
)


def _node_types() -> set[type]:
    return {
        cls
        for _, cls in inspect.getmembers(formula_module, inspect.isclass)
        if issubclass(cls, Formula)
        and cls not in (Formula, Predicate)
        and not cls.__name__.startswith("_")
    }


def test_every_node_type_has_exactly_one_rule() -> None:
    assert set(PREDICATE_RULES) | set(OPERATOR_RULES) == _node_types()
    assert not set(PREDICATE_RULES) & set(OPERATOR_RULES)
    assert all(issubclass(cls, Predicate) for cls in PREDICATE_RULES)
    assert not any(issubclass(cls, Predicate) for cls in OPERATOR_RULES)


def test_every_rule_is_abstract_in_its_visitor() -> None:
    assert PredicateVisitor.__abstractmethods__ == frozenset(PREDICATE_RULES.values())
    assert OperatorVisitor.__abstractmethods__ == frozenset(OPERATOR_RULES.values()) | {"predicate"}
    assert FormulaVisitor.__abstractmethods__ == frozenset(PREDICATE_RULES.values()) | frozenset(
        OPERATOR_RULES.values()
    )


class _Depth(OperatorVisitor[[int], int]):
    """The deepest nesting below a node, counted from ``depth``."""

    def predicate(self, node: Predicate, depth: int) -> int:
        return depth

    def _below(self, node: Formula, depth: int) -> int:
        return max((self.visit(c, depth + 1) for c in node.children()), default=depth)

    true = false = predicate
    not_ = and_ = or_ = implies = always = eventually = until = next_ = _below


def test_visit_passes_the_extra_arguments_and_dispatches_predicates_to_one_rule() -> None:
    formula = parse("G[0, 1] (in_box(a, B) & !(speed(a) <= 2 U[0, 1] F[0, 1] X true))")
    assert _Depth().visit(formula, 0) == 6
    assert _Depth().visit(formula, 10) == 16


def test_a_semantics_missing_a_rule_cannot_be_instantiated() -> None:
    class Partial(OperatorVisitor[[], int]):
        def predicate(self, node: Predicate) -> int:
            return 0

    with pytest.raises(TypeError, match="abstract"):
        Partial()  # type: ignore[abstract]


def test_a_subclass_of_a_node_type_takes_its_rule_and_an_unknown_node_is_refused() -> None:
    @dataclass(frozen=True)
    class Inside(InBox):
        pass

    @dataclass(frozen=True)
    class Strange(Formula):
        pass

    depth = _Depth()
    assert depth.visit(Not(Inside("a", "B")), 0) == 1
    with pytest.raises(SpecError, match="no rule for formula node Strange"):
        depth.visit(Strange(), 0)
