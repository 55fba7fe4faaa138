"""Canonical text of a formula: what :func:`stlmission.maths.stl.parse` reads back to an equal tree.

Numbers print with ``repr`` (shortest text that round-trips a float exactly); integral
values print without a fractional part. Parentheses are added only where precedence
needs them, and nested ``U`` and n-ary chains are always parenthesised so that the tree
shape is preserved.
"""

from __future__ import annotations

from stlmission.kernel.errors import SpecError
from stlmission.maths.stl.environment import Box, Segment
from stlmission.maths.stl.formula import (
    Aim,
    Always,
    And,
    Band,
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
    Speed,
    TrueF,
    Tube,
    Until,
)

# Binding strength of each construct; a child binding no tighter than its parent's
# operand slot requires gets parentheses.
_IMPLIES, _OR, _AND, _UNTIL, _UNARY, _ATOM = range(1, 7)


def fmt_number(value: float) -> str:
    """Return text for ``value`` that parses back to exactly the same float."""
    if value.is_integer() and abs(value) < 1e16:
        return str(int(value))
    return repr(value)


def _vec(values: tuple[float, float, float]) -> str:
    return "[" + ", ".join(fmt_number(v) for v in values) + "]"


def _interval(interval: Interval) -> str:
    return f"[{fmt_number(interval.lo)}, {fmt_number(interval.hi)}]"


def _weights(weights: tuple[float, ...]) -> str:
    return "{" + ", ".join(fmt_number(w) for w in weights) + "}"


def _linexpr(expr: LinExpr) -> str:
    parts: list[str] = []
    for coef, sig in expr.terms:
        atom = f"{sig.var}({sig.drone})"
        magnitude = abs(coef)
        body = atom if magnitude == 1.0 else f"{fmt_number(magnitude)}*{atom}"
        negative = coef < 0 or (coef == 0 and str(coef).startswith("-"))
        if not parts:
            parts.append(f"-{body}" if negative else body)
        else:
            parts.append(f"- {body}" if negative else f"+ {body}")
    if expr.const != 0.0 or not parts:
        if not parts:
            parts.append(fmt_number(expr.const))
        elif expr.const < 0:
            parts.append(f"- {fmt_number(-expr.const)}")
        else:
            parts.append(f"+ {fmt_number(expr.const)}")
    return " ".join(parts)


def _box(box: str | Box) -> str:
    return box if isinstance(box, str) else f"{_vec(box.lo)}, {_vec(box.hi)}"


def _segment(seg: str | Segment) -> str:
    if isinstance(seg, str):
        return seg
    return f"seg({_vec(seg.a)}, {_vec(seg.b)}, {fmt_number(seg.ra)}, {fmt_number(seg.rb)})"


def _precedence(node: Formula) -> int:
    if isinstance(node, Implies):
        return _IMPLIES
    if isinstance(node, Or) and node.weights is None:
        return _OR
    if isinstance(node, And) and node.weights is None:
        return _AND
    if isinstance(node, Until):
        return _UNTIL
    if isinstance(node, Not | Always | Eventually | Next):
        return _UNARY
    return _ATOM


def _wrap(node: Formula, needs_more_than: int) -> str:
    text = to_text(node)
    return f"({text})" if _precedence(node) <= needs_more_than else text


def to_text(node: Formula) -> str:
    """Return the canonical text of ``node``."""
    if isinstance(node, TrueF):
        return "true"
    if isinstance(node, FalseF):
        return "false"
    if isinstance(node, Compare):
        return f"{_linexpr(node.lhs)} {node.op} {_linexpr(node.rhs)}"
    if isinstance(node, InBox):
        return f"in_box({node.drone}, {_box(node.box)})"
    if isinstance(node, OutBox):
        return f"out_box({node.drone}, {_box(node.box)})"
    if isinstance(node, Dist):
        return f"dist({node.drone1}, {node.drone2}) {node.op} {fmt_number(node.bound)}"
    if isinstance(node, Speed):
        tau = "" if node.time_constant_s == 1.0 else f", {fmt_number(node.time_constant_s)}"
        return f"speed({node.drone}{tau}) {node.op} {fmt_number(node.bound)}"
    if isinstance(node, Aim):
        return f"aim({node.drone}, {node.path}, {fmt_number(node.radius)})"
    if isinstance(node, Tube):
        return f"tube({node.drone}, {node.path}, {fmt_number(node.radius)})"
    if isinstance(node, Band):
        return (
            f"band({node.drone}, {_segment(node.segment)}, "
            f"{fmt_number(node.lo)}, {fmt_number(node.hi)})"
        )
    if isinstance(node, Not):
        return "!" + _wrap(node.child, _UNARY - 1)
    if isinstance(node, Next):
        return "X " + _wrap(node.child, _UNARY - 1)
    if isinstance(node, Always | Eventually):
        op = "G" if isinstance(node, Always) else "F"
        weights = "" if node.weights is None else _weights(node.weights)
        return f"{op}{_interval(node.interval)}{weights} " + _wrap(node.child, _UNARY - 1)
    if isinstance(node, And | Or):
        symbol = "&" if isinstance(node, And) else "|"
        if node.weights is not None:
            inner = ", ".join(to_text(c) for c in node.operands)
            return f"{symbol}{_weights(node.weights)}({inner})"
        level = _AND if isinstance(node, And) else _OR
        return f" {symbol} ".join(_wrap(c, level) for c in node.operands)
    if isinstance(node, Until):
        return f"{_wrap(node.left, _UNTIL)} U{_interval(node.interval)} {_wrap(node.right, _UNTIL)}"
    if isinstance(node, Implies):
        return f"{_wrap(node.left, _IMPLIES)} -> {_wrap(node.right, _IMPLIES - 1)}"
    raise SpecError(f"cannot print formula node {type(node).__name__}")
