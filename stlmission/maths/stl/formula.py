"""The immutable STL formula tree.

Every node is a frozen dataclass: hashable, compared structurally, safe to share and to
use as a dictionary key (the exact evaluator returns the signal of every subformula keyed
by the subformula itself). ``str(formula)`` prints canonical text that
:func:`stlmission.maths.stl.parse` reads back to an equal tree.

Time intervals are in seconds. They are mapped to sample offsets by
:func:`interval_samples` (see there for the rounding rule).

Predicates and their (space) robustness, for a drone with position p and velocity v:

===========================  =========================================================
predicate                    robustness ρ
===========================  =========================================================
``lhs <= rhs``, ``lhs < rhs``  rhs − lhs  (linear in the signals; as rtamt)
``lhs >= rhs``, ``lhs > rhs``  lhs − rhs
``in_box(d, B)``             min_j min(p_j − lo_j, hi_j − p_j)
``out_box(d, B)``            −ρ(in_box) = max_j max(lo_j − p_j, p_j − hi_j)
``dist(d1, d2) >= r``        ‖p1 − p2‖ − r  (``<=``: r − ‖p1 − p2‖)
``speed(d) <= v``            v − ‖v_d‖      (``>=``: ‖v_d‖ − v)
``speed(d, τ) <= v``         τ·(v − ‖v_d‖): a speed margin in metres, τ in seconds
``band(d, S, lo, hi)``       min(δ − lo, hi − δ), δ the distance to the surface of S
                             (see :class:`~stlmission.maths.stl.environment.Segment`)
``tube(d, P, r)``            r − ‖p − P(σ(p))‖, the offset from the path P at the
                             drone's own span coordinate σ
                             (see :class:`~stlmission.maths.stl.environment.Path`)
``aim(d, A, r)``             r − e, e the aim point's distance to the optical axis
                             (metres; needs the trace's headings, see :class:`Aim`)
===========================  =========================================================
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from typing import Literal

from stlmission.kernel.errors import SpecError
from stlmission.maths.stl.environment import Box, Segment

#: Words of the text syntax that cannot name a drone or a region.
RESERVED_WORDS = frozenset({"G", "F", "X", "U", "true", "false"})
#: Signal names usable in linear predicates: position (m) and velocity (m/s) components.
SIGNAL_VARS = ("x", "y", "z", "vx", "vy", "vz")
#: Comparison operators of predicates.
COMPARISONS = ("<=", "<", ">=", ">")

Comparison = Literal["<=", "<", ">=", ">"]
SignalVar = Literal["x", "y", "z", "vx", "vy", "vz"]

_IDENT = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")
# Relative tolerance of the seconds -> samples rounding, so that 0.3 s at dt = 0.1 s
# (0.30000000000000004 / 0.1 = 2.9999999999999996) still means 3 samples.
_SAMPLE_TOL = 1e-9


def _check_name(name: str, what: str) -> str:
    if not isinstance(name, str) or not _IDENT.match(name):
        raise SpecError(f"{what} must be an identifier, got {name!r}")
    if name in RESERVED_WORDS:
        raise SpecError(f"{what} cannot be the reserved word '{name}'")
    return name


def _check_number(value: float, what: str) -> float:
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise SpecError(f"{what} must be a number, got {value!r}") from None
    if not math.isfinite(number):
        raise SpecError(f"{what} must be finite, got {number}")
    return number


def _check_weights(weights: Iterable[float] | None, what: str) -> tuple[float, ...] | None:
    if weights is None:
        return None
    values = tuple(_check_number(w, what) for w in weights)
    if not values:
        raise SpecError(f"{what} must not be empty")
    if any(w <= 0 for w in values):
        raise SpecError(f"{what} must be > 0, got {values}")
    return values


class Formula:
    """Base class of every node of an STL formula."""

    __slots__ = ()

    def children(self) -> tuple[Formula, ...]:
        """Return the direct subformulas (empty for predicates and constants)."""
        return ()

    def subformulas(self) -> Iterator[Formula]:
        """Yield this formula and every subformula, parents before children."""
        stack: list[Formula] = [self]
        while stack:
            node = stack.pop()
            yield node
            stack.extend(reversed(node.children()))

    def to_text(self) -> str:
        """Return the canonical text of this formula (parses back to an equal tree)."""
        # The printer walks this module's node types: imported here, the one allowed circle.
        from stlmission.maths.stl.printer import to_text

        return to_text(self)

    def __str__(self) -> str:
        return self.to_text()

    def __and__(self, other: Formula) -> And:
        return And((self, other))

    def __or__(self, other: Formula) -> Or:
        return Or((self, other))

    def __invert__(self) -> Not:
        return Not(self)


@dataclass(frozen=True)
class Interval:
    """A closed time interval ``[lo, hi]`` in seconds, ``0 <= lo <= hi < inf``."""

    lo: float
    hi: float

    def __post_init__(self) -> None:
        lo = _check_number(self.lo, "interval start")
        hi = _check_number(self.hi, "interval end")
        if lo < 0:
            raise SpecError(f"interval start must be >= 0, got {lo}")
        if lo > hi:
            raise SpecError(f"interval start {lo} exceeds its end {hi}")
        object.__setattr__(self, "lo", lo)
        object.__setattr__(self, "hi", hi)


def _interval(value: Interval | tuple[float, float]) -> Interval:
    if isinstance(value, Interval):
        return value
    lo, hi = value
    return Interval(lo, hi)


# --------------------------------------------------------------------------- predicates


@dataclass(frozen=True)
class Signal:
    """One scalar signal of a drone: a position (m) or velocity (m/s) component."""

    drone: str
    var: SignalVar

    def __post_init__(self) -> None:
        _check_name(self.drone, "drone name")
        if self.var not in SIGNAL_VARS:
            raise SpecError(f"unknown signal '{self.var}', expected one of {SIGNAL_VARS}")


@dataclass(frozen=True)
class LinExpr:
    """A linear expression ``Σ c_i · s_i + const`` of signals ``s_i``."""

    terms: tuple[tuple[float, Signal], ...] = ()
    const: float = 0.0

    def __post_init__(self) -> None:
        terms = tuple((_check_number(c, "coefficient"), s) for c, s in self.terms)
        for _, sig in terms:
            if not isinstance(sig, Signal):
                raise SpecError(f"linear term must be a Signal, got {sig!r}")
        object.__setattr__(self, "terms", terms)
        object.__setattr__(self, "const", _check_number(self.const, "constant"))


def _linexpr(value: LinExpr | Signal | float) -> LinExpr:
    if isinstance(value, LinExpr):
        return value
    if isinstance(value, Signal):
        return LinExpr(((1.0, value),))
    return LinExpr((), value)


def _check_op(op: str) -> None:
    if op not in COMPARISONS:
        raise SpecError(f"unknown comparison '{op}', expected one of {COMPARISONS}")


class Predicate(Formula):
    """Base class of atomic formulas over drone signals."""

    __slots__ = ()

    def drones(self) -> tuple[str, ...]:
        """Return the drones this predicate reads."""
        raise NotImplementedError


@dataclass(frozen=True)
class Compare(Predicate):
    """Linear comparison ``lhs op rhs``; ρ = rhs − lhs for ``<=``/``<``, else lhs − rhs."""

    lhs: LinExpr
    op: Comparison
    rhs: LinExpr

    def __post_init__(self) -> None:
        _check_op(self.op)
        object.__setattr__(self, "lhs", _linexpr(self.lhs))
        object.__setattr__(self, "rhs", _linexpr(self.rhs))

    def drones(self) -> tuple[str, ...]:
        names = [s.drone for _, s in self.lhs.terms + self.rhs.terms]
        return tuple(dict.fromkeys(names))


@dataclass(frozen=True)
class _BoxPredicate(Predicate):
    """A drone and a box (a literal or the name of a region)."""

    drone: str
    box: str | Box

    def __post_init__(self) -> None:
        _check_name(self.drone, "drone name")
        if not isinstance(self.box, Box):
            _check_name(self.box, "box name")

    def drones(self) -> tuple[str, ...]:
        return (self.drone,)


@dataclass(frozen=True)
class InBox(_BoxPredicate):
    """``in_box(d, B)``: ρ = min over axes j of min(p_j − lo_j, hi_j − p_j)."""


@dataclass(frozen=True)
class OutBox(_BoxPredicate):
    """``out_box(d, B)``: ρ = −ρ(in_box(d, B))."""


@dataclass(frozen=True)
class Dist(Predicate):
    """``dist(d1, d2) >= r`` (ρ = ‖p1 − p2‖ − r) or ``<= r`` (ρ = r − ‖p1 − p2‖)."""

    drone1: str
    drone2: str
    op: Comparison
    bound: float

    def __post_init__(self) -> None:
        _check_name(self.drone1, "drone name")
        _check_name(self.drone2, "drone name")
        _check_op(self.op)
        object.__setattr__(self, "bound", _check_number(self.bound, "distance bound"))

    def drones(self) -> tuple[str, ...]:
        return (self.drone1, self.drone2)


@dataclass(frozen=True)
class Speed(Predicate):
    """``speed(d) <= v`` (ρ = v − ‖v_d‖) or ``>= v`` (ρ = ‖v_d‖ − v).

    With a time constant τ (``speed(d, τ) <= v``) the robustness is τ times that: the
    margin in metres that a speed margin buys over τ seconds, so that it can be compared
    with distance margins (the mission's scan-speed clause uses τ = the segment time).
    """

    drone: str
    op: Comparison
    bound: float
    time_constant_s: float = 1.0

    def __post_init__(self) -> None:
        _check_name(self.drone, "drone name")
        _check_op(self.op)
        object.__setattr__(self, "bound", _check_number(self.bound, "speed bound"))
        tau = _check_number(self.time_constant_s, "speed time constant")
        if tau <= 0:
            raise SpecError(f"speed time constant must be > 0, got {tau}")
        object.__setattr__(self, "time_constant_s", tau)

    def drones(self) -> tuple[str, ...]:
        return (self.drone,)


@dataclass(frozen=True)
class Band(Predicate):
    """``band(d, S, lo, hi)``: the distance δ to the surface of S lies in [lo, hi].

    ρ = min(δ − lo, hi − δ).
    """

    drone: str
    segment: str | Segment
    lo: float
    hi: float

    def __post_init__(self) -> None:
        _check_name(self.drone, "drone name")
        if not isinstance(self.segment, Segment):
            _check_name(self.segment, "segment name")
        lo = _check_number(self.lo, "band lower bound")
        hi = _check_number(self.hi, "band upper bound")
        if lo > hi:
            raise SpecError(f"band lower bound {lo} exceeds its upper bound {hi}")
        object.__setattr__(self, "lo", lo)
        object.__setattr__(self, "hi", hi)

    def drones(self) -> tuple[str, ...]:
        return (self.drone,)


@dataclass(frozen=True)
class _PathPredicate(Predicate):
    """A drone, a named path and a radius > 0."""

    drone: str
    path: str
    radius: float

    def __post_init__(self) -> None:
        _check_name(self.drone, "drone name")
        _check_name(self.path, "path name")
        what = f"{type(self).__name__.lower()} radius"
        radius = _check_number(self.radius, what)
        if radius <= 0:
            raise SpecError(f"{what} must be > 0, got {radius}")
        object.__setattr__(self, "radius", radius)

    def drones(self) -> tuple[str, ...]:
        return (self.drone,)


@dataclass(frozen=True)
class Tube(_PathPredicate):
    """``tube(d, P, r)``: the drone is within ``r`` of the path P at its span station.

    ρ = r − ‖p − P(σ(p))‖ (:class:`~stlmission.maths.stl.environment.Path`); P is named.
    """


@dataclass(frozen=True)
class Aim(_PathPredicate):
    r"""``aim(d, A, r)``: the camera of drone d looks within ``r`` metres of the aim point.

    With the aim point :math:`a = A(\sigma(p))` of the named path A at the drone's span
    coordinate (as for ``tube``), :math:`w = a - p` and the optical axis
    :math:`c = (\cos\theta\cos\psi, \cos\theta\sin\psi, \sin\theta)` from the
    trace's yaw ψ and gimbal pitch θ, the miss e is a's distance to the ray
    :math:`p + \lambda c, \lambda \ge 0`: :math:`e = \lVert w - \max(w\cdot c, 0)\,c\rVert`.
    """


# ---------------------------------------------------------------------------- operators


@dataclass(frozen=True)
class TrueF(Formula):
    """The constant ``true`` (ρ = +inf)."""


@dataclass(frozen=True)
class FalseF(Formula):
    """The constant ``false`` (ρ = −inf)."""


@dataclass(frozen=True)
class Not(Formula):
    """Negation: ρ(¬φ) = −ρ(φ)."""

    child: Formula

    def children(self) -> tuple[Formula, ...]:
        return (self.child,)


def _operands(children: Iterable[Formula], what: str) -> tuple[Formula, ...]:
    items = tuple(children)
    if len(items) < 2:
        raise SpecError(f"{what} needs at least 2 operands, got {len(items)}")
    for item in items:
        if not isinstance(item, Formula):
            raise SpecError(f"{what} operand must be a Formula, got {item!r}")
    return items


@dataclass(frozen=True)
class And(Formula):
    """n-ary conjunction: ρ = min_i ρ_i; with weights see :mod:`stlmission.maths.stl.weights`."""

    operands: tuple[Formula, ...]
    weights: tuple[float, ...] | None = None

    def __post_init__(self) -> None:
        items = _operands(self.operands, "'&'")
        weights = _check_weights(self.weights, "'&' weights")
        if weights is not None and len(weights) != len(items):
            raise SpecError(f"'&' has {len(items)} operands but {len(weights)} weights")
        object.__setattr__(self, "operands", items)
        object.__setattr__(self, "weights", weights)

    def children(self) -> tuple[Formula, ...]:
        return self.operands


@dataclass(frozen=True)
class Or(Formula):
    """n-ary disjunction: ρ = max_i ρ_i; with weights see :mod:`stlmission.maths.stl.weights`."""

    operands: tuple[Formula, ...]
    weights: tuple[float, ...] | None = None

    def __post_init__(self) -> None:
        items = _operands(self.operands, "'|'")
        weights = _check_weights(self.weights, "'|' weights")
        if weights is not None and len(weights) != len(items):
            raise SpecError(f"'|' has {len(items)} operands but {len(weights)} weights")
        object.__setattr__(self, "operands", items)
        object.__setattr__(self, "weights", weights)

    def children(self) -> tuple[Formula, ...]:
        return self.operands


@dataclass(frozen=True)
class Implies(Formula):
    """Implication: ρ(φ → ψ) = max(−ρ(φ), ρ(ψ))."""

    left: Formula
    right: Formula

    def children(self) -> tuple[Formula, ...]:
        return (self.left, self.right)


@dataclass(frozen=True)
class Always(Formula):
    """``G[a,b] φ``: ρ(t) = min over t' ∈ t + [a, b] of ρφ(t').

    ``weights`` (optional, positive) split the window's samples into ``len(weights)``
    consecutive groups of (almost) equal size, one weight each (see
    :mod:`stlmission.maths.stl.weights`).
    """

    interval: Interval
    child: Formula
    weights: tuple[float, ...] | None = field(default=None)

    def __post_init__(self) -> None:
        object.__setattr__(self, "interval", _interval(self.interval))
        object.__setattr__(self, "weights", _check_weights(self.weights, "'G' weights"))

    def children(self) -> tuple[Formula, ...]:
        return (self.child,)


@dataclass(frozen=True)
class Eventually(Formula):
    """``F[a,b] φ``: ρ(t) = max over t' ∈ t + [a, b] of ρφ(t'); weights as :class:`Always`."""

    interval: Interval
    child: Formula
    weights: tuple[float, ...] | None = field(default=None)

    def __post_init__(self) -> None:
        object.__setattr__(self, "interval", _interval(self.interval))
        object.__setattr__(self, "weights", _check_weights(self.weights, "'F' weights"))

    def children(self) -> tuple[Formula, ...]:
        return (self.child,)


@dataclass(frozen=True)
class Until(Formula):
    """``φ U[a,b] ψ`` with rtamt's discrete-time semantics.

    ρ(t) = max over t' ∈ t + [a, b] of min(ρψ(t'), min over t'' ∈ [t, t') of ρφ(t'')).

    The left operand must hold on the half-open [t, t') (an empty min is +inf), which is
    what rtamt's offline discrete-time monitor computes.
    """

    interval: Interval
    left: Formula
    right: Formula

    def __post_init__(self) -> None:
        object.__setattr__(self, "interval", _interval(self.interval))

    def children(self) -> tuple[Formula, ...]:
        return (self.left, self.right)


@dataclass(frozen=True)
class Next(Formula):
    """``X φ``: the robustness of φ at the next sample."""

    child: Formula

    def children(self) -> tuple[Formula, ...]:
        return (self.child,)


def conj(*operands: Formula) -> Formula:
    """Return the conjunction of ``operands`` (the operand itself if there is one)."""
    if not operands:
        return TrueF()
    return operands[0] if len(operands) == 1 else And(operands)


def disj(*operands: Formula) -> Formula:
    """Return the disjunction of ``operands`` (the operand itself if there is one)."""
    if not operands:
        return FalseF()
    return operands[0] if len(operands) == 1 else Or(operands)


# ------------------------------------------------------------------------------ horizon


def interval_samples(interval: Interval, dt: float) -> tuple[int, int]:
    """Map an interval in seconds to the sample offsets it covers.

    The rule is ``a_idx = ceil(a/dt − 1e-9)`` and ``b_idx = floor(b/dt + 1e-9)``: the
    offsets whose times lie in [a, b], up to a 1e-9 relative slack so that bounds that
    are multiples of ``dt`` (the only ones rtamt accepts) map exactly despite float
    rounding.

    Raises
    ------
    SpecError
        If no sample offset lies in the interval (e.g. ``[0.05, 0.08]`` at dt = 0.1 s).
    """
    a_idx = math.ceil(interval.lo / dt - _SAMPLE_TOL)
    b_idx = math.floor(interval.hi / dt + _SAMPLE_TOL)
    if a_idx > b_idx:
        raise SpecError(
            f"interval [{interval.lo}, {interval.hi}] s contains no sample at dt = {dt} s"
        )
    return a_idx, b_idx


def horizon_samples(formula: Formula, dt: float, _cache: dict[Formula, int] | None = None) -> int:
    """Return how many samples past t the robustness of ``formula`` at t looks ahead.

    Predicates look 0 ahead; ``G``/``F`` add their ``b_idx``; ``X`` adds 1; ``φ U[a,b] ψ``
    needs ψ up to t + b and φ up to t + b − 1. A signal is defined at the times t of a
    trace with ``t + horizon <= last sample``.
    """
    cache: dict[Formula, int] = {} if _cache is None else _cache
    return _horizon(formula, dt, cache)


def _horizon(node: Formula, dt: float, cache: dict[Formula, int]) -> int:
    found = cache.get(node)
    if found is not None:
        return found
    if isinstance(node, Always | Eventually):
        value = interval_samples(node.interval, dt)[1] + _horizon(node.child, dt, cache)
    elif isinstance(node, Until):
        b_idx = interval_samples(node.interval, dt)[1]
        value = b_idx + _horizon(node.right, dt, cache)
        if b_idx >= 1:
            value = max(value, b_idx - 1 + _horizon(node.left, dt, cache))
    elif isinstance(node, Next):
        value = 1 + _horizon(node.child, dt, cache)
    else:
        value = max((_horizon(c, dt, cache) for c in node.children()), default=0)
    cache[node] = value
    return value


def horizon_s(formula: Formula, dt: float | None = None) -> float:
    """Return the look-ahead of ``formula`` in seconds.

    Without ``dt`` this is the continuous-time horizon (the largest sum of interval ends
    along a path of the tree); ``X`` has no duration without a sampling period, so a
    formula using it needs ``dt``. With ``dt`` it is ``horizon_samples(formula, dt) · dt``.
    """
    if dt is not None:
        return horizon_samples(formula, dt) * dt
    return _horizon_continuous(formula)


def _horizon_continuous(node: Formula) -> float:
    if isinstance(node, Next):
        raise SpecError("the horizon of a formula using X (next) needs the sample period dt")
    below = max((_horizon_continuous(c) for c in node.children()), default=0.0)
    if isinstance(node, Always | Eventually | Until):
        return node.interval.hi + below
    return below
