"""One rule per node type: the dispatch every semantics of a formula shares.

A semantics of STL formulas (exact robustness, smooth robustness, the bounds between
samples, the printer) subclasses one of the visitors below and writes its rule for each
node type; :meth:`visit` calls the rule of the node's type with the semantics' own
extra arguments ``P`` (none for the printer, the bound side ``lower`` for smooth
robustness, ...) and returns its result ``T``. Every rule is abstract, so a semantics
that lacks one cannot be instantiated: a new node type is added here and then in each
semantics, never forgotten by one of them.

- :class:`PredicateVisitor`: a rule per predicate kind (``compare`` ... ``aim``);
- :class:`OperatorVisitor`: a rule per operator and constant, and one rule,
  ``predicate``, for every predicate (for semantics that treat them alike);
- :class:`FormulaVisitor`: both, a rule per node type.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable
from typing import Any, Generic, ParamSpec, TypeVar

from stlmission.kernel.errors import SpecError
from stlmission.maths.stl import formula as f

P = ParamSpec("P")
T = TypeVar("T")

#: The rule (method name) of each predicate kind.
PREDICATE_RULES: dict[type[f.Formula], str] = {
    f.Compare: "compare",
    f.InBox: "in_box",
    f.OutBox: "out_box",
    f.Dist: "dist",
    f.Speed: "speed",
    f.Band: "band",
    f.Tube: "tube",
    f.Aim: "aim",
}
#: The rule (method name) of each operator and constant.
OPERATOR_RULES: dict[type[f.Formula], str] = {
    f.TrueF: "true",
    f.FalseF: "false",
    f.Not: "not_",
    f.And: "and_",
    f.Or: "or_",
    f.Implies: "implies",
    f.Always: "always",
    f.Eventually: "eventually",
    f.Until: "until",
    f.Next: "next_",
}


def _rule_name(node: type[f.Formula], table: dict[type[f.Formula], str]) -> str:
    # A subclass of a node type (none in the package) takes its base's rule.
    for cls in node.__mro__:
        name = table.get(cls)
        if name is not None:
            return name
    raise SpecError(f"no rule for formula node {node.__name__}")


def _operator_rule_name(node: type[f.Formula]) -> str:
    return "predicate" if issubclass(node, f.Predicate) else _rule_name(node, OPERATOR_RULES)


def _predicate_rule_name(node: type[f.Formula]) -> str:
    return _rule_name(node, PREDICATE_RULES)


Rules = dict[tuple[type, type], Callable[..., Any]]
# (visitor class, node class) -> the visitor class's rule function: found once per pair.
_FOUND_OPERATOR_RULES: Rules = {}
_FOUND_PREDICATE_RULES: Rules = {}


def _rule(
    rules: Rules, visitor: type, node: type[f.Formula], name: Callable[[type[f.Formula]], str]
) -> Callable[..., Any]:
    found = rules.get((visitor, node))
    if found is None:
        found = rules[(visitor, node)] = getattr(visitor, name(node))
    return found


class PredicateVisitor(ABC, Generic[P, T]):
    """A rule per predicate kind; :meth:`visit` applies the one of a predicate's kind."""

    def visit(self, node: f.Formula, *args: P.args, **kwargs: P.kwargs) -> T:
        """The rule of ``node``'s type applied to ``node`` and the extra arguments."""
        rule = _rule(_FOUND_PREDICATE_RULES, type(self), type(node), _predicate_rule_name)
        result: T = rule(self, node, *args, **kwargs)
        return result

    @abstractmethod
    def compare(self, node: f.Compare, *args: P.args, **kwargs: P.kwargs) -> T: ...

    @abstractmethod
    def in_box(self, node: f.InBox, *args: P.args, **kwargs: P.kwargs) -> T: ...

    @abstractmethod
    def out_box(self, node: f.OutBox, *args: P.args, **kwargs: P.kwargs) -> T: ...

    @abstractmethod
    def dist(self, node: f.Dist, *args: P.args, **kwargs: P.kwargs) -> T: ...

    @abstractmethod
    def speed(self, node: f.Speed, *args: P.args, **kwargs: P.kwargs) -> T: ...

    @abstractmethod
    def band(self, node: f.Band, *args: P.args, **kwargs: P.kwargs) -> T: ...

    @abstractmethod
    def tube(self, node: f.Tube, *args: P.args, **kwargs: P.kwargs) -> T: ...

    @abstractmethod
    def aim(self, node: f.Aim, *args: P.args, **kwargs: P.kwargs) -> T: ...


class OperatorVisitor(ABC, Generic[P, T]):
    """A rule per operator and constant, and :meth:`predicate` for every predicate."""

    def visit(self, node: f.Formula, *args: P.args, **kwargs: P.kwargs) -> T:
        """The rule of ``node``'s type applied to ``node`` (``predicate`` for a predicate)
        and the extra arguments."""
        rule = _rule(_FOUND_OPERATOR_RULES, type(self), type(node), _operator_rule_name)
        result: T = rule(self, node, *args, **kwargs)
        return result

    @abstractmethod
    def predicate(self, node: f.Predicate, *args: P.args, **kwargs: P.kwargs) -> T: ...

    @abstractmethod
    def true(self, node: f.TrueF, *args: P.args, **kwargs: P.kwargs) -> T: ...

    @abstractmethod
    def false(self, node: f.FalseF, *args: P.args, **kwargs: P.kwargs) -> T: ...

    @abstractmethod
    def not_(self, node: f.Not, *args: P.args, **kwargs: P.kwargs) -> T: ...

    @abstractmethod
    def and_(self, node: f.And, *args: P.args, **kwargs: P.kwargs) -> T: ...

    @abstractmethod
    def or_(self, node: f.Or, *args: P.args, **kwargs: P.kwargs) -> T: ...

    @abstractmethod
    def implies(self, node: f.Implies, *args: P.args, **kwargs: P.kwargs) -> T: ...

    @abstractmethod
    def always(self, node: f.Always, *args: P.args, **kwargs: P.kwargs) -> T: ...

    @abstractmethod
    def eventually(self, node: f.Eventually, *args: P.args, **kwargs: P.kwargs) -> T: ...

    @abstractmethod
    def until(self, node: f.Until, *args: P.args, **kwargs: P.kwargs) -> T: ...

    @abstractmethod
    def next_(self, node: f.Next, *args: P.args, **kwargs: P.kwargs) -> T: ...


class FormulaVisitor(OperatorVisitor[P, T], PredicateVisitor[P, T]):
    """A rule per node type: a predicate goes to the rule of its kind."""

    def predicate(self, node: f.Predicate, *args: P.args, **kwargs: P.kwargs) -> T:
        return PredicateVisitor.visit(self, node, *args, **kwargs)
