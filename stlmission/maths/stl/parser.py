"""Text syntax of STL formulas: a hand-written tokenizer and recursive-descent parser.

Grammar (tightest binding first: unary ``! G F X`` > ``U`` > ``&`` > ``|`` > ``->``;
``->`` is right-associative, ``U`` left-associative, ``&``/``|`` chains are n-ary)::

    formula    := or ( '->' formula )?
    or         := and ( '|' and )*
    and        := until ( '&' until )*
    until      := unary ( 'U' interval unary )*
    unary      := '!' unary | 'X' unary
                | ('G' | 'F') interval weights? unary
                | primary
    primary    := '(' formula ')' | 'true' | 'false'
                | '&' weights '(' formula ( ',' formula )+ ')'      weighted and
                | '|' weights '(' formula ( ',' formula )+ ')'      weighted or
                | predicate
    interval   := '[' number ',' number ']'                         seconds, 0 <= a <= b
    weights    := '{' number ( ',' number )* '}'                    each > 0

    predicate  := linexpr cmp linexpr                 e.g. x(d1) - 2*y(d1) <= 3.5
                | 'dist' '(' drone ',' drone ')' cmp number
                | 'speed' '(' drone [',' number] ')' cmp number   (number: τ, seconds)
                | 'in_box' '(' drone ',' box ')' | 'out_box' '(' drone ',' box ')'
                | 'in_ws' '(' drone ')'               = in_box(drone, workspace)
                | 'band' '(' drone ',' segment ',' number ',' number ')'
                | 'tube' '(' drone ',' NAME ',' number ')'          a named path, radius
                | 'aim' '(' drone ',' NAME ',' number ')'           camera aim, radius
    cmp        := '<=' | '<' | '>=' | '>'
    linexpr    := sign? term ( ('+' | '-') term )*
    term       := number ( '*' signal )? | signal ( '*' number )?
    signal     := ('x' | 'y' | 'z' | 'vx' | 'vy' | 'vz') '(' drone ')'
    box        := NAME | vec ',' vec                  lower corner, upper corner
    segment    := NAME | 'seg' '(' vec ',' vec ',' number ',' number ')'   a, b, ra, rb
    vec        := '[' number ',' number ',' number ']'

Weights: ``&{2, 1, 1}(φ1, φ2, φ3)`` gives the operands weights 2, 1, 1;
``G[0, 10]{1, 3} φ`` splits the window's samples into two halves weighted 1 and 3.
Drone and region names are identifiers other than ``G F X U true false``. ``#`` starts
a comment to the end of the line. Errors are :class:`~stlmission.kernel.errors.SpecError` with
``source:line:column``, the offending line and a caret under the column.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable
from dataclasses import dataclass
from typing import NoReturn, TypeVar

from stlmission.kernel.errors import SpecError
from stlmission.maths.stl.environment import Box, Segment
from stlmission.maths.stl.formula import (
    SIGNAL_VARS,
    Aim,
    Always,
    And,
    Band,
    Compare,
    Comparison,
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
    Signal,
    Speed,
    TrueF,
    Tube,
    Until,
)

T = TypeVar("T")

_TOKEN = re.compile(
    r"""
    (?P<ws>[ \t\r\n]+|\#[^\n]*)
  | (?P<number>(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?)
  | (?P<ident>[A-Za-z_][A-Za-z0-9_]*)
  | (?P<op>->|<=|>=|[()\[\]{},&|!<>+\-*])
    """,
    re.VERBOSE,
)
_CMP = ("<=", "<", ">=", ">")
_BOX_PREDICATES = ("in_box", "out_box")


@dataclass(frozen=True)
class _Token:
    kind: str  # "number", "ident", "op" or "end"
    text: str
    pos: int


#: Deepest nesting of operators and parentheses in one formula.
MAX_FORMULA_DEPTH = 100
#: Most tokens in one formula (names, numbers, operators).
MAX_FORMULA_TOKENS = 1_000_000
#: Largest magnitude of a number in a user's clause (metres, seconds, m/s: 1e9 is no
#: place; ``z(d) - 1e308 >= 1e308`` would overflow the robustness).
MAX_CLAUSE_NUMBER = 1e9


class _Parser:
    def __init__(self, text: str, source: str, max_magnitude: float = math.inf) -> None:
        self.text = text
        self.source = source
        self.max_magnitude = max_magnitude
        self.tokens = self._tokenize()
        self.i = 0
        self.depth = 0

    # ------------------------------------------------------------------ infrastructure

    def _location(self, pos: int) -> tuple[int, int, str]:
        line_start = self.text.rfind("\n", 0, pos) + 1
        line_end = self.text.find("\n", pos)
        if line_end < 0:
            line_end = len(self.text)
        line = self.text.count("\n", 0, pos) + 1
        return line, pos - line_start + 1, self.text[line_start:line_end]

    def error(self, message: str, pos: int) -> NoReturn:
        line, col, text = self._location(pos)
        raise SpecError(f"{self.source}:{line}:{col}: {message}\n  {text}\n  {' ' * (col - 1)}^")

    def _tokenize(self) -> list[_Token]:
        tokens: list[_Token] = []
        pos = 0
        while pos < len(self.text):
            match = _TOKEN.match(self.text, pos)
            if match is None:
                self.error(f"unexpected character {self.text[pos]!r}", pos)
            kind = match.lastgroup
            assert kind is not None
            if kind != "ws":
                tokens.append(_Token(kind, match.group(), pos))
                if len(tokens) > MAX_FORMULA_TOKENS:
                    self.error(f"formula longer than {MAX_FORMULA_TOKENS:,} tokens", pos)
            pos = match.end()
        tokens.append(_Token("end", "", len(self.text)))
        return tokens

    @property
    def tok(self) -> _Token:
        return self.tokens[self.i]

    def peek(self, offset: int = 1) -> _Token:
        return self.tokens[min(self.i + offset, len(self.tokens) - 1)]

    def at(self, text: str) -> bool:
        return self.tok.kind in ("op", "ident") and self.tok.text == text

    def advance(self) -> _Token:
        token = self.tok
        if token.kind != "end":
            self.i += 1
        return token

    def describe(self, token: _Token) -> str:
        return "end of formula" if token.kind == "end" else repr(token.text)

    def expect(self, text: str, context: str) -> _Token:
        if not self.at(text):
            self.error(
                f"expected '{text}' {context}, found {self.describe(self.tok)}", self.tok.pos
            )
        return self.advance()

    def build(self, pos: int, ctor: Callable[[], T]) -> T:
        """Construct a node, re-raising its validation error at source position ``pos``."""
        try:
            return ctor()
        except SpecError as exc:
            self.error(str(exc), pos)

    # ------------------------------------------------------------------------- numbers

    def number(self, what: str) -> float:
        start = self.tok.pos
        sign = 1.0
        while self.at("-") or self.at("+"):
            if self.advance().text == "-":
                sign = -sign
        if self.tok.kind != "number":
            self.error(f"expected {what}, found {self.describe(self.tok)}", self.tok.pos)
        value = sign * float(self.advance().text)
        if not (math.isfinite(value) and abs(value) <= self.max_magnitude):
            self.error(f"{what} is out of range (|x| <= {self.max_magnitude:g})", start)
        return value

    def name(self, what: str) -> str:
        token = self.tok
        if token.kind != "ident":
            self.error(f"expected {what}, found {self.describe(token)}", token.pos)
        self.advance()
        return token.text

    def interval(self, op: str) -> Interval:
        start = self.tok.pos
        self.expect("[", f"after '{op}' (a time interval [a, b] in seconds)")
        lo = self.number("interval start")
        self.expect(",", "between the interval bounds")
        hi = self.number("interval end")
        self.expect("]", "after interval")
        return self.build(start, lambda: Interval(lo, hi))

    def weights(self) -> tuple[float, ...]:
        start = self.tok.pos
        self.expect("{", "to open the weights")
        values = [self.number("weight")]
        while self.at(","):
            self.advance()
            values.append(self.number("weight"))
        self.expect("}", "after the weights")
        for value in values:
            if value <= 0:
                self.error(f"weights must be > 0, got {value}", start)
        return tuple(values)

    def vec(self, what: str) -> tuple[float, float, float]:
        self.expect("[", f"to open {what}")
        x = self.number("a coordinate")
        self.expect(",", f"between the coordinates of {what}")
        y = self.number("a coordinate")
        self.expect(",", f"between the coordinates of {what}")
        z = self.number("a coordinate")
        self.expect("]", f"after the 3 coordinates of {what}")
        return (x, y, z)

    # ------------------------------------------------------------------------ formulas

    def parse(self) -> Formula:
        if self.tok.kind == "end":
            self.error("empty formula", 0)
        try:
            result = self.formula()
        except RecursionError:
            self.error("formula is nested too deeply", 0)
        if self.tok.kind != "end":
            self.error(
                f"unexpected {self.describe(self.tok)} after a complete formula", self.tok.pos
            )
        return result

    def formula(self) -> Formula:
        left = self.disjunction()
        if self.at("->"):
            self.advance()
            return Implies(left, self.formula())
        return left

    def disjunction(self) -> Formula:
        items = [self.conjunction()]
        while self.at("|"):
            self.advance()
            items.append(self.conjunction())
        return items[0] if len(items) == 1 else Or(tuple(items))

    def conjunction(self) -> Formula:
        items = [self.until()]
        while self.at("&"):
            self.advance()
            items.append(self.until())
        return items[0] if len(items) == 1 else And(tuple(items))

    def until(self) -> Formula:
        left = self.unary()
        while self.at("U"):
            self.advance()
            interval = self.interval("U")
            left = Until(interval, left, self.unary())
        return left

    def unary(self) -> Formula:
        self.depth += 1
        try:
            if self.depth > MAX_FORMULA_DEPTH:
                self.error(
                    f"formula is nested too deeply (more than {MAX_FORMULA_DEPTH} levels)",
                    self.tok.pos,
                )
            return self._unary()
        finally:
            self.depth -= 1

    def _unary(self) -> Formula:
        token = self.tok
        if self.at("!"):
            self.advance()
            return Not(self.unary())
        if self.at("X"):
            self.advance()
            return Next(self.unary())
        if self.at("G") or self.at("F"):
            self.advance()
            interval = self.interval(token.text)
            weights = self.weights() if self.at("{") else None
            child = self.unary()
            ctor = Always if token.text == "G" else Eventually
            return self.build(token.pos, lambda: ctor(interval, child, weights))
        return self.primary()

    def primary(self) -> Formula:
        token = self.tok
        if self.at("("):
            self.advance()
            inner = self.formula()
            self.expect(")", "to close '('")
            return inner
        if self.at("true"):
            self.advance()
            return TrueF()
        if self.at("false"):
            self.advance()
            return FalseF()
        if (self.at("&") or self.at("|")) and self.peek().text == "{":
            return self.weighted()
        if token.kind == "ident" and self.peek().text == "(":
            if token.text in _BOX_PREDICATES:
                return self.box_predicate()
            if token.text == "in_ws":
                self.advance()
                self.expect("(", "after 'in_ws'")
                drone = self.name("a drone name")
                self.expect(")", "after the drone name")
                return self.build(token.pos, lambda: InBox(drone, "workspace"))
            if token.text == "band":
                return self.band()
            if token.text in ("tube", "aim"):
                return self.tube()
            if token.text in ("dist", "speed"):
                return self.norm_predicate()
        if token.kind in ("number", "ident") or self.at("-") or self.at("+"):
            return self.comparison()
        self.error(f"expected a formula, found {self.describe(token)}", token.pos)

    def weighted(self) -> Formula:
        token = self.advance()
        weights = self.weights()
        self.expect("(", f"to open the operands of weighted '{token.text}'")
        items = [self.formula()]
        while self.at(","):
            self.advance()
            items.append(self.formula())
        self.expect(")", f"to close the operands of weighted '{token.text}'")
        ctor = And if token.text == "&" else Or
        return self.build(token.pos, lambda: ctor(tuple(items), weights))

    def box_predicate(self) -> Formula:
        token = self.advance()
        self.expect("(", f"after '{token.text}'")
        drone = self.name("a drone name")
        self.expect(",", "after the drone name")
        box: str | Box
        if self.at("["):
            start = self.tok.pos
            lo = self.vec("the lower corner")
            self.expect(",", "between the box corners")
            hi = self.vec("the upper corner")
            box = self.build(start, lambda: Box(lo, hi))
        else:
            box = self.name("a box name or '[' of a box literal")
        self.expect(")", f"to close '{token.text}('")
        ctor = InBox if token.text == "in_box" else OutBox
        return self.build(token.pos, lambda: ctor(drone, box))

    def tube(self) -> Formula:
        """``tube(d, P, r)`` or ``aim(d, P, r)``: a drone, a named path, a radius."""
        token = self.advance()
        what = token.text
        self.expect("(", f"after '{what}'")
        drone = self.name("a drone name")
        self.expect(",", "after the drone name")
        path = self.name("a path name")
        self.expect(",", "after the path name")
        radius = self.number(f"the {what} radius")
        self.expect(")", f"to close '{what}('")
        ctor = Tube if what == "tube" else Aim
        return self.build(token.pos, lambda: ctor(drone, path, radius))

    def band(self) -> Formula:
        token = self.advance()
        self.expect("(", "after 'band'")
        drone = self.name("a drone name")
        self.expect(",", "after the drone name")
        segment: str | Segment
        if self.at("seg") and self.peek().text == "(":
            start = self.advance().pos
            self.expect("(", "after 'seg'")
            a = self.vec("the segment start")
            self.expect(",", "after the segment start")
            b = self.vec("the segment end")
            self.expect(",", "after the segment end")
            ra = self.number("the start radius")
            self.expect(",", "after the start radius")
            rb = self.number("the end radius")
            self.expect(")", "to close 'seg('")
            segment = self.build(start, lambda: Segment(a, b, ra, rb))
        else:
            segment = self.name("a segment name or 'seg(...)'")
        self.expect(",", "after the segment")
        lo = self.number("the band lower bound")
        self.expect(",", "after the band lower bound")
        hi = self.number("the band upper bound")
        self.expect(")", "to close 'band('")
        return self.build(token.pos, lambda: Band(drone, segment, lo, hi))

    def comparison_op(self) -> Comparison:
        token = self.tok
        if token.kind == "op" and token.text in _CMP:
            self.advance()
            op: Comparison = token.text  # type: ignore[assignment]
            return op
        self.error(f"expected a comparison (<=, <, >=, >), found {self.describe(token)}", token.pos)

    def norm_predicate(self) -> Formula:
        token = self.advance()
        self.expect("(", f"after '{token.text}'")
        first = self.name("a drone name")
        second = ""
        tau = 1.0
        if token.text == "dist":
            self.expect(",", "between the two drones of 'dist'")
            second = self.name("a drone name")
        elif self.at(","):
            self.advance()
            tau = self.number("the time constant of 'speed' (seconds)")
        self.expect(")", f"to close '{token.text}('")
        op = self.comparison_op()
        bound = self.number("a numeric bound")
        if token.text == "dist":
            return self.build(token.pos, lambda: Dist(first, second, op, bound))
        return self.build(token.pos, lambda: Speed(first, op, bound, tau))

    def comparison(self) -> Formula:
        start = self.tok.pos
        lhs = self.linexpr()
        op = self.comparison_op()
        rhs = self.linexpr()
        return self.build(start, lambda: Compare(lhs, op, rhs))

    def linexpr(self) -> LinExpr:
        terms: list[tuple[float, Signal]] = []
        const = 0.0
        sign = 1.0
        while True:
            while self.at("-") or self.at("+"):
                if self.advance().text == "-":
                    sign = -sign
            coef, signal = self.term()
            if signal is None:
                const += sign * coef
            else:
                terms.append((sign * coef, signal))
            if not (self.at("+") or self.at("-")):
                break
            sign = 1.0
        return self.build(self.tok.pos, lambda: LinExpr(tuple(terms), const))

    def term(self) -> tuple[float, Signal | None]:
        token = self.tok
        if token.kind == "number":
            coef = float(self.advance().text)
            if not (math.isfinite(coef) and abs(coef) <= self.max_magnitude):
                self.error(f"number is out of range (|x| <= {self.max_magnitude:g})", token.pos)
            if self.at("*"):
                self.advance()
                return coef, self.signal()
            return coef, None
        if token.kind == "ident":
            signal = self.signal()
            if self.at("*"):
                self.advance()
                number_token = self.tok
                if number_token.kind != "number":
                    self.error(
                        f"expected a number after '*', found {self.describe(number_token)}",
                        number_token.pos,
                    )
                coef = float(self.advance().text)
                if not math.isfinite(coef):
                    self.error("number is out of range", number_token.pos)
                return coef, signal
            return 1.0, signal
        self.error(f"expected a number or a signal, found {self.describe(token)}", token.pos)

    def signal(self) -> Signal:
        token = self.tok
        if token.kind != "ident" or token.text not in SIGNAL_VARS:
            if token.kind == "ident":
                self.error(
                    f"unknown predicate or signal '{token.text}' (signals: "
                    f"{', '.join(SIGNAL_VARS)}; predicates: in_box, out_box, in_ws, dist, "
                    "speed, band, tube, aim)",
                    token.pos,
                )
            self.error(f"expected a signal, found {self.describe(token)}", token.pos)
        self.advance()
        self.expect("(", f"after signal '{token.text}'")
        drone = self.name("a drone name")
        self.expect(")", "after the drone name")
        var = token.text
        return self.build(token.pos, lambda: Signal(drone, var))  # type: ignore[arg-type]


def parse(text: str, source: str = "formula", max_magnitude: float = math.inf) -> Formula:
    """Parse STL formula ``text`` into a :class:`~stlmission.maths.stl.formula.Formula`.

    Formulas nested deeper than :data:`MAX_FORMULA_DEPTH` or longer than
    :data:`MAX_FORMULA_TOKENS` tokens are refused.

    Parameters
    ----------
    text : str
        The formula, in the syntax described in this module's docstring.
    source : str
        Name used in error locations (e.g. ``"mission.yaml:extra_clauses[2]"``).
    max_magnitude : float
        Largest ``|x|`` of a number (mission clauses use :data:`MAX_CLAUSE_NUMBER`).

    Raises
    ------
    SpecError
        With ``source:line:column: message``, the offending line and a caret.
    """
    return _Parser(text, source, max_magnitude).parse()
