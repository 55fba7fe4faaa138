"""Canonical text of a formula: what :func:`stlmission.maths.stl.parse` reads back to an equal tree.

Numbers print with ``repr`` (shortest text that round-trips a float exactly); integral
values print without a fractional part. Parentheses are added only where precedence
needs them, and nested ``U`` and n-ary chains are always parenthesised so that the tree
shape is preserved.
"""

from __future__ import annotations

from stlmission.maths.stl import formula as f
from stlmission.maths.stl.environment import Box, Segment
from stlmission.maths.stl.visitor import FormulaVisitor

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


def _interval(interval: f.Interval) -> str:
    return f"[{fmt_number(interval.lo)}, {fmt_number(interval.hi)}]"


def _weights(weights: tuple[float, ...]) -> str:
    return "{" + ", ".join(fmt_number(w) for w in weights) + "}"


def _linexpr(expr: f.LinExpr) -> str:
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


class _Printer(FormulaVisitor[[], tuple[str, int]]):
    """The rule of each node: its text and its binding strength."""

    def wrap(self, node: f.Formula, needs_more_than: int) -> str:
        """The text of ``node``, in parentheses unless it binds tighter than
        ``needs_more_than``."""
        text, level = self.visit(node)
        return f"({text})" if level <= needs_more_than else text

    def compare(self, node: f.Compare) -> tuple[str, int]:
        return f"{_linexpr(node.lhs)} {node.op} {_linexpr(node.rhs)}", _ATOM

    def in_box(self, node: f.InBox) -> tuple[str, int]:
        return f"in_box({node.drone}, {_box(node.box)})", _ATOM

    def out_box(self, node: f.OutBox) -> tuple[str, int]:
        return f"out_box({node.drone}, {_box(node.box)})", _ATOM

    def dist(self, node: f.Dist) -> tuple[str, int]:
        return f"dist({node.drone1}, {node.drone2}) {node.op} {fmt_number(node.bound)}", _ATOM

    def speed(self, node: f.Speed) -> tuple[str, int]:
        tau = "" if node.time_constant_s == 1.0 else f", {fmt_number(node.time_constant_s)}"
        return f"speed({node.drone}{tau}) {node.op} {fmt_number(node.bound)}", _ATOM

    def aim(self, node: f.Aim) -> tuple[str, int]:
        return f"aim({node.drone}, {node.path}, {fmt_number(node.radius)})", _ATOM

    def tube(self, node: f.Tube) -> tuple[str, int]:
        return f"tube({node.drone}, {node.path}, {fmt_number(node.radius)})", _ATOM

    def band(self, node: f.Band) -> tuple[str, int]:
        bounds = f"{fmt_number(node.lo)}, {fmt_number(node.hi)}"
        return f"band({node.drone}, {_segment(node.segment)}, {bounds})", _ATOM

    def true(self, node: f.TrueF) -> tuple[str, int]:
        return "true", _ATOM

    def false(self, node: f.FalseF) -> tuple[str, int]:
        return "false", _ATOM

    def not_(self, node: f.Not) -> tuple[str, int]:
        return "!" + self.wrap(node.child, _UNARY - 1), _UNARY

    def next_(self, node: f.Next) -> tuple[str, int]:
        return "X " + self.wrap(node.child, _UNARY - 1), _UNARY

    def always(self, node: f.Always) -> tuple[str, int]:
        return self._temporal("G", node), _UNARY

    def eventually(self, node: f.Eventually) -> tuple[str, int]:
        return self._temporal("F", node), _UNARY

    def _temporal(self, op: str, node: f.Always | f.Eventually) -> str:
        weights = "" if node.weights is None else _weights(node.weights)
        return f"{op}{_interval(node.interval)}{weights} " + self.wrap(node.child, _UNARY - 1)

    def and_(self, node: f.And) -> tuple[str, int]:
        return self._nary("&", _AND, node)

    def or_(self, node: f.Or) -> tuple[str, int]:
        return self._nary("|", _OR, node)

    def _nary(self, symbol: str, level: int, node: f.And | f.Or) -> tuple[str, int]:
        if node.weights is not None:
            # A weighted chain prints as a call, &{w}(a, b): an atom.
            inner = ", ".join(self.visit(c)[0] for c in node.operands)
            return f"{symbol}{_weights(node.weights)}({inner})", _ATOM
        return f" {symbol} ".join(self.wrap(c, level) for c in node.operands), level

    def until(self, node: f.Until) -> tuple[str, int]:
        left, right = self.wrap(node.left, _UNTIL), self.wrap(node.right, _UNTIL)
        return f"{left} U{_interval(node.interval)} {right}", _UNTIL

    def implies(self, node: f.Implies) -> tuple[str, int]:
        left, right = self.wrap(node.left, _IMPLIES), self.wrap(node.right, _IMPLIES - 1)
        return f"{left} -> {right}", _IMPLIES


_PRINTER = _Printer()


def to_text(node: f.Formula) -> str:
    """Return the canonical text of ``node``."""
    return _PRINTER.visit(node)[0]
