r"""Smooth robustness compiled to CasADi expressions, for gradient-based optimisation.

The exact min/max of the robustness semantics are replaced by smooth surrogates with
sharpness k > 0 (shifted by the hard min/max before ``exp`` so nothing overflows):

.. math::

    \operatorname{smin}_k(x) = -\tfrac1k \log \textstyle\sum_i e^{-k x_i}
        \in [\min x - \tfrac{\log n}{k}, \min x]

    \operatorname{smax}^{\text{lse}}_k(x) = \tfrac1k \log \textstyle\sum_i e^{k x_i}
        \in [\max x, \max x + \tfrac{\log n}{k}]

    \operatorname{smax}^{\text{mean}}_k(x) = \frac{\sum_i x_i e^{k x_i}}{\sum_i e^{k x_i}}
        \in [\max x - \tfrac{\log n}{k}, \max x]

Modes (:class:`Smoothing`):

``"sound"``
    Every surrogate under-approximates the exact operator it replaces (soft-min by
    ``smin``, soft-max by the softmax-weighted mean; under a negation the dual
    over-approximations are used, so the bound survives ``!`` and ``->``), norms are
    under/over-approximated consistently, hence smooth robustness ≤ exact robustness
    and **smooth > 0 implies that the specification holds**.
``"lse"``
    Log-sum-exp for both min and max: smoother, but the max over-approximates, so
    smooth > 0 proves nothing; always check the exact robustness.

The soft-min of n terms sits up to log(n)/k below the true min, which over a window of
thousands of samples is very conservative. With ``normalize=True`` an operator over n
terms uses ``k_eff = k · log2(n)`` (n ≥ 2), which caps the bias at log(2)/k whatever
the window length, i.e. the bias of a two-operand ``&``. The sharpness can also be set
per operator kind (``per_kind={"always": 50.0}``).

Norms use √(x·x + ε²) (≥ ‖x‖) or √(x·x + ε²) − ε (≤ ‖x‖), whichever keeps the bound
in the current direction; both have finite derivatives at 0. Weighted operators use the
factor γ of :mod:`stlmission.maths.stl.weights` written as c1·r − c2·|r| with the same
smooth |r|, again on the side that keeps the bound.

``casadi`` is imported only inside these functions.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from stlmission.kernel.errors import SpecError
from stlmission.maths.stl import formula as f
from stlmission.maths.stl.environment import Box, Environment, Path, Segment
from stlmission.maths.stl.visitor import FormulaVisitor
from stlmission.maths.stl.weights import normalized, time_weights

#: Operator kinds whose sharpness :class:`Smoothing` can override.
KINDS = ("and", "or", "always", "eventually", "until", "predicate")

FloatArray = NDArray[np.float64]
Expr = Any  # a casadi SX / MX / DM column vector; casadi ships no type stubs


@dataclass(frozen=True)
class Smoothing:
    """Settings of smooth robustness.

    Parameters
    ----------
    k : float
        Sharpness (> 0, in 1/robustness units); larger is closer to exact, stiffer.
    mode : {"sound", "lse"}
        See the module docstring.
    per_kind : mapping kind -> k
        Overrides of ``k`` for the kinds in :data:`KINDS` (``"predicate"`` is the inner
        min/max of ``in_box``, ``out_box`` and ``band``).
    normalize : bool
        Use ``k_eff = k · log2(n)`` for operators over n ≥ 2 terms.
    eps : float
        Regularisation (> 0) of norms and of |r| in weighted operators.
    """

    k: float = 10.0
    mode: Literal["sound", "lse"] = "sound"
    per_kind: Mapping[str, float] = field(default_factory=dict, hash=False)
    normalize: bool = False
    eps: float = 1e-6

    def __post_init__(self) -> None:
        if not (isinstance(self.k, int | float) and math.isfinite(self.k) and self.k > 0):
            raise ValueError("Expected k > 0.")
        if self.mode not in ("sound", "lse"):
            raise ValueError(f"Expected mode 'sound' or 'lse', got {self.mode!r}.")
        overrides = dict(self.per_kind)
        for kind, value in overrides.items():
            if kind not in KINDS:
                raise ValueError(f"Unknown operator kind {kind!r}; expected one of {KINDS}.")
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
                raise ValueError("Expected k > 0.")
        if not (math.isfinite(self.eps) and self.eps > 0):
            raise ValueError("Expected eps > 0.")
        object.__setattr__(self, "per_kind", MappingProxyType(overrides))

    def sharpness(self, kind: str, n_terms: int) -> float:
        """Return the k used by an operator of ``kind`` over ``n_terms`` terms."""
        k = float(self.per_kind.get(kind, self.k))
        if self.normalize and n_terms >= 2:
            k *= math.log2(n_terms)
        return k


@dataclass(frozen=True, eq=False)
class SymbolicTrace:
    """A trace whose samples are CasADi expressions (SX, MX or DM).

    Parameters
    ----------
    dt : float
        Sample period in seconds.
    positions : mapping drone -> (n, 3) expression
    velocities : mapping drone -> (n, 3) expression, optional
    """

    dt: float
    positions: Mapping[str, Expr]
    velocities: Mapping[str, Expr] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not (math.isfinite(self.dt) and self.dt > 0):
            raise SpecError(f"trace sample period must be > 0 and finite, got {self.dt}")
        if not self.positions:
            raise SpecError("trace has no drones")
        shapes = {tuple(v.shape) for v in self.positions.values()} | {
            tuple(v.shape) for v in self.velocities.values()
        }
        rows = {s[0] for s in shapes}
        if any(len(s) != 2 or s[1] != 3 for s in shapes) or len(rows) != 1 or 0 in rows:
            raise SpecError(f"symbolic trace arrays must all have the same shape (n, 3): {shapes}")

    @property
    def n_samples(self) -> int:
        """Number of samples n."""
        return int(next(iter(self.positions.values())).shape[0])


def _fold_constants(node: f.Formula) -> f.Formula:
    """Remove ``true``/``false`` where the result does not change; raise if one remains."""
    if isinstance(node, f.Not):
        child = _fold_constants(node.child)
        if isinstance(child, f.TrueF | f.FalseF):
            return f.FalseF() if isinstance(child, f.TrueF) else f.TrueF()
        return f.Not(child)
    if isinstance(node, f.And | f.Or):
        absorbing = f.FalseF if isinstance(node, f.And) else f.TrueF
        neutral = f.TrueF if isinstance(node, f.And) else f.FalseF
        folded_all = [_fold_constants(child) for child in node.operands]
        if any(isinstance(sub, absorbing) for sub in folded_all):
            return absorbing()
        kept = [sub for sub in folded_all if not isinstance(sub, neutral)]
        if not kept:
            return neutral()
        ctor = f.And if isinstance(node, f.And) else f.Or
        if node.weights is not None:
            # Neutral operands stay so the weights keep their normalisation; the
            # compiler skips them.
            return ctor(tuple(folded_all), node.weights)
        return kept[0] if len(kept) == 1 else ctor(tuple(kept))
    if isinstance(node, f.Always | f.Eventually | f.Next):
        child = _fold_constants(node.child)
        if isinstance(child, f.TrueF | f.FalseF):
            return child
        if isinstance(node, f.Next):
            return f.Next(child)
        return type(node)(node.interval, child, node.weights)
    if isinstance(node, f.Implies):
        left = _fold_constants(node.left)
        right = _fold_constants(node.right)
        if isinstance(left, f.FalseF) or isinstance(right, f.TrueF):
            return f.TrueF()
        if isinstance(left, f.TrueF):
            return right
        if isinstance(right, f.FalseF):
            return _fold_constants(f.Not(left))
        return f.Implies(left, right)
    if isinstance(node, f.Until):
        left = _fold_constants(node.left)
        right = _fold_constants(node.right)
        if isinstance(left, f.TrueF | f.FalseF) or isinstance(right, f.TrueF | f.FalseF):
            raise SpecError("smooth robustness does not support true/false operands of 'U'")
        return f.Until(node.interval, left, right)
    return node


def path_offset_expr(p: Expr, path: Path) -> Expr:
    """``p − P(σ(p))`` (:class:`~stlmission.maths.stl.environment.Path`) for the rows of a CasADi
    (n, 3) expression, as the clipped-ramp sum of the Path docstring: exact, and smooth
    except at the stations."""
    import casadi as ca

    n = p.shape[0]
    sigma = ca.mtimes(p - ca.repmat(ca.DM(path.origin).T, n, 1), ca.DM(path.direction))
    points = np.asarray(path.points)
    on_path = ca.repmat(ca.DM(points[0]).T, n, 1)
    for j in range(len(path.spans) - 1):
        s0, s1 = path.spans[j], path.spans[j + 1]
        w = ca.fmin(ca.fmax((sigma - s0) / (s1 - s0), 0.0), 1.0)
        on_path = on_path + ca.mtimes(w, ca.DM(points[j + 1] - points[j]).T)
    return p - on_path


#: Values per window segment in :func:`path_window_values`: start span, 1/length, step.
WINDOW_SEGMENT_VALUES = 5


def path_window_first(path: Path, sigma: float, count: int) -> int:
    """First segment of the ``count``-segment window of ``path`` centred on span ``sigma``.

    The window always holds ``min(count, segments)`` whole segments of the path.
    """
    segments = len(path.spans) - 1
    count = min(count, segments)
    j = int(np.clip(np.searchsorted(path.spans, sigma, side="right") - 1, 0, segments - 1))
    return int(np.clip(j - (count - 1) // 2, 0, segments - count))


def path_window_values(path: Path, first: int, count: int) -> tuple[FloatArray, float, float]:
    """Parameters of segments ``first .. first+count-1`` of ``path`` for
    :func:`path_window_offset_expr`, and the span interval where they are exact.

    Returns ``(values, lo, hi)``: ``values`` holds the window's base point
    :math:`P_{first}` then, per segment j, :math:`\\sigma_j`, :math:`1/(\\sigma_{j+1} -
    \\sigma_j)` and :math:`P_{j+1} - P_j`; ``[lo, hi]`` is the span interval
    :math:`[\\sigma_{first}, \\sigma_{first+count}]`, open (``-inf`` / ``inf``) at an end of
    the path, where the path is held at its end point.
    """
    spans = np.asarray(path.spans, dtype=float)
    points = np.asarray(path.points, dtype=float)
    last = first + count
    if first < 0 or count < 1 or last > len(spans) - 1:
        raise ValueError(f"window {first}..{last} is not inside the path's segments")
    rows = [points[first]]
    for j in range(first, last):
        rows.append(np.array([spans[j], 1.0 / (spans[j + 1] - spans[j])]))
        rows.append(points[j + 1] - points[j])
    lo = -np.inf if first == 0 else float(spans[first])
    hi = np.inf if last == len(spans) - 1 else float(spans[last])
    return np.concatenate(rows), lo, hi


def path_window_offset_expr(p: Expr, path: Path, values: Expr, count: int) -> tuple[Expr, Expr]:
    """``(p − P(σ(p)), σ(p))`` for the rows of an (n, 3) CasADi expression ``p``, each
    row with its own window of ``count`` path segments: row i of the (n,
    ``3 + WINDOW_SEGMENT_VALUES·count``) ``values`` (possibly symbolic) is given by
    :func:`path_window_values`.

    Exact — equal to :func:`path_offset_expr` — whenever σ(p) lies in the window's span
    interval: the ramps of the segments before the window are then 1 and those after it
    0, so the path's base point and the window's clipped ramps are the whole sum. The
    caller constrains σ(p) to that interval, so a row that satisfies the constraint
    satisfies the exact tube predicate. Only ``count`` ramps per row instead of one per
    path segment, and the window can move along the path by changing ``values`` alone.
    """
    import casadi as ca

    n = p.shape[0]
    sigma = ca.mtimes(p - ca.repmat(ca.DM(path.origin).T, n, 1), ca.DM(path.direction))
    on_path = values[:, 0:3]
    for j in range(count):
        at = 3 + WINDOW_SEGMENT_VALUES * j
        w = ca.fmin(ca.fmax((sigma - values[:, at]) * values[:, at + 1], 0.0), 1.0)
        on_path = on_path + ca.repmat(w, 1, 3) * values[:, at + 2 : at + 5]
    return p - on_path, sigma


class _Compiler(FormulaVisitor[[bool], Expr]):
    """The rule of each node: its smooth robustness, a lower (``lower``) or upper bound."""

    def __init__(self, trace: SymbolicTrace, env: Environment, smoothing: Smoothing) -> None:
        import casadi

        self.ca = casadi
        self.trace = trace
        self.env = env
        self.s = smoothing
        self.n = trace.n_samples
        self.horizons: dict[f.Formula, int] = {}
        self.cache: dict[tuple[f.Formula, bool], Expr] = {}

    # ------------------------------------------------------------------- soft operators

    def _hard(self, cols: list[Expr], fn: Callable[[Expr, Expr], Expr]) -> Expr:
        acc = cols[0]
        for col in cols[1:]:
            acc = fn(acc, col)
        return acc

    def soft_min(self, cols: list[Expr], k: float, lower: bool) -> Expr:
        """Row-wise smooth min of equal-length columns (≤ min if lower, else ≥ min)."""
        if len(cols) == 1:
            return cols[0]
        ca = self.ca
        shift = self._hard(cols, ca.fmin)
        if lower or self.s.mode == "lse":
            total = self._hard([ca.exp(-k * (c - shift)) for c in cols], lambda a, b: a + b)
            return shift - ca.log(total) / k
        weights = [ca.exp(-k * (c - shift)) for c in cols]
        num = self._hard([w * c for w, c in zip(weights, cols, strict=True)], lambda a, b: a + b)
        return num / self._hard(weights, lambda a, b: a + b)

    def soft_max(self, cols: list[Expr], k: float, lower: bool) -> Expr:
        """Row-wise smooth max (≤ max if lower, else ≥ max; LSE in "lse" mode)."""
        negated = self.soft_min([-c for c in cols], k, not lower)
        return -negated

    def norm(self, squared: Expr, lower: bool) -> Expr:
        eps = self.s.eps
        root = self.ca.sqrt(squared + eps * eps)
        return root - eps if lower else root

    def gamma(self, omega: float, r: Expr, lower: bool) -> Expr:
        """Smooth γ(ω, r) = c1·r − c2·|r| with |r| smoothed on the bound-keeping side."""
        c1 = 0.5 * (omega + 1.0 / omega)
        c2 = 0.5 * (omega - 1.0 / omega)
        if c2 == 0.0:
            return r
        # −c2·s ≤ −c2·|r| needs s ≥ |r| when c2 > 0 and s ≤ |r| when c2 < 0.
        return c1 * r - c2 * self.norm(r * r, lower=(c2 > 0) != lower)

    # ------------------------------------------------------------------------- compile

    def horizon(self, node: f.Formula) -> int:
        return f.horizon_samples(node, self.trace.dt, self.horizons)

    def compile(self, node: f.Formula, lower: bool) -> Expr:
        key = (node, lower)
        found = self.cache.get(key)
        if found is None:
            found = self.visit(node, lower)
            self.cache[key] = found
        return found

    def _states(self, drone: str, velocity: bool) -> Expr:
        table = self.trace.velocities if velocity else self.trace.positions
        if drone not in self.trace.positions:
            raise SpecError(f"trace has no drone '{drone}'")
        if drone not in table:
            raise SpecError(f"trace has no velocities for drone '{drone}'")
        return table[drone]

    def _linexpr(self, expr: f.LinExpr) -> Expr:
        total: Expr = self.ca.DM.ones(self.n, 1) * expr.const
        for coef, sig in expr.terms:
            states = self._states(sig.drone, sig.var.startswith("v"))
            total = total + coef * states[:, "xyz".index(sig.var[-1])]
        return total

    def _box(self, p: Expr, box: Box, lower: bool) -> Expr:
        cols = []
        for j in range(3):
            cols.append(p[:, j] - box.lo[j])
            cols.append(box.hi[j] - p[:, j])
        return self.soft_min(cols, self.s.sharpness("predicate", 6), lower)

    def _band(self, p: Expr, seg: Segment, node: f.Band, lower: bool) -> Expr:
        ca = self.ca
        a = ca.DM(seg.a).T
        axis = ca.DM(seg.b).T - a
        length2 = float(ca.sumsqr(axis))
        rel = p - ca.repmat(a, self.n, 1)
        if length2 > 0:
            s = ca.fmin(ca.fmax(ca.mtimes(rel, axis.T) / length2, 0.0), 1.0)
        else:
            s = ca.DM.zeros(self.n, 1)
        offset = rel - ca.mtimes(s, axis)
        squared = ca.sum2(offset * offset)
        radius = seg.ra + s * (seg.rb - seg.ra)
        # δ − lo wants δ from below, hi − δ wants δ from above (and the reverse when
        # an upper bound is requested).
        low_side = self.norm(squared, lower) - radius - node.lo
        high_side = node.hi - (self.norm(squared, not lower) - radius)
        return self.soft_min([low_side, high_side], self.s.sharpness("predicate", 2), lower)

    # ------------------------------------------------------------------ predicates

    def compare(self, node: f.Compare, lower: bool) -> Expr:
        lhs = self._linexpr(node.lhs)
        rhs = self._linexpr(node.rhs)
        return rhs - lhs if node.op in ("<=", "<") else lhs - rhs

    def in_box(self, node: f.InBox, lower: bool) -> Expr:
        return self._box(self._states(node.drone, False), self.env.box(node.box), lower)

    def out_box(self, node: f.OutBox, lower: bool) -> Expr:
        p = self._states(node.drone, False)
        return -self._box(p, self.env.box(node.box), not lower)

    def dist(self, node: f.Dist, lower: bool) -> Expr:
        gap = self._states(node.drone1, False) - self._states(node.drone2, False)
        squared = self.ca.sum2(gap * gap)
        if node.op in (">=", ">"):
            return self.norm(squared, lower) - node.bound
        return node.bound - self.norm(squared, not lower)

    def speed(self, node: f.Speed, lower: bool) -> Expr:
        v = self._states(node.drone, True)
        squared = self.ca.sum2(v * v)
        tau = node.time_constant_s
        if node.op in (">=", ">"):
            return tau * (self.norm(squared, lower) - node.bound)
        return tau * (node.bound - self.norm(squared, not lower))

    def band(self, node: f.Band, lower: bool) -> Expr:
        p = self._states(node.drone, False)
        return self._band(p, self.env.segment(node.segment), node, lower)

    def tube(self, node: f.Tube, lower: bool) -> Expr:
        offset = path_offset_expr(self._states(node.drone, False), self.env.path(node.path))
        return node.radius - self.norm(self.ca.sum2(offset * offset), not lower)

    def aim(self, node: f.Aim, lower: bool) -> Expr:
        raise SpecError(
            "aim predicates are not optimised over positions: the heading is planned "
            "after the positions (stlmission.camera.planning)"
        )

    # ------------------------------------------------------------------ operators

    def length(self, node: f.Formula) -> int:
        # Clamped at 0 as the exact evaluator does: a subformula whose horizon exceeds
        # the trace has an empty signal (it can only be an unused operand, e.g. the left
        # one of U[0, 0]; a negative length would make casadi's slices disagree).
        return max(0, self.n - self.horizon(node))

    def true(self, node: f.TrueF, lower: bool) -> Expr:
        raise SpecError("smooth robustness has no rule for 'true' (constants are folded first)")

    def false(self, node: f.FalseF, lower: bool) -> Expr:
        raise SpecError("smooth robustness has no rule for 'false' (constants are folded first)")

    def not_(self, node: f.Not, lower: bool) -> Expr:
        return -self.compile(node.child, not lower)

    def next_(self, node: f.Next, lower: bool) -> Expr:
        return self.compile(node.child, lower)[1 : 1 + self.length(node)]

    def implies(self, node: f.Implies, lower: bool) -> Expr:
        m = self.length(node)
        left = -self.compile(node.left, not lower)[:m]
        right = self.compile(node.right, lower)[:m]
        return self.soft_max([left, right], self.s.sharpness("or", 2), lower)

    def and_(self, node: f.And, lower: bool) -> Expr:
        return self._nary(node, lower)

    def or_(self, node: f.Or, lower: bool) -> Expr:
        return self._nary(node, lower)

    def always(self, node: f.Always, lower: bool) -> Expr:
        return self._temporal(node, lower)

    def eventually(self, node: f.Eventually, lower: bool) -> Expr:
        return self._temporal(node, lower)

    def until(self, node: f.Until, lower: bool) -> Expr:
        return self._until(node, self.length(node), lower)

    def _nary(self, node: f.And | f.Or, lower: bool) -> Expr:
        m = self.length(node)
        conj = isinstance(node, f.And)
        omegas = normalized(node.weights) if node.weights is not None else None
        cols = []
        for i, child in enumerate(node.operands):
            if isinstance(child, f.TrueF | f.FalseF):
                continue  # neutral (folding removed absorbing ones)
            col = self.compile(child, lower)[:m]
            if omegas is not None:
                omega = float(omegas[i])
                col = self.gamma(omega if conj else 1.0 / omega, col, lower)
            cols.append(col)
        kind = "and" if conj else "or"
        op = self.soft_min if conj else self.soft_max
        return op(cols, self.s.sharpness(kind, len(cols)), lower)

    def _temporal(self, node: f.Always | f.Eventually, lower: bool) -> Expr:
        m = self.length(node)
        conj = isinstance(node, f.Always)
        child = self.compile(node.child, lower)
        a_idx, b_idx = f.interval_samples(node.interval, self.trace.dt)
        length = b_idx - a_idx + 1
        cols = [child[a_idx + j : a_idx + j + m] for j in range(length)]
        if node.weights is not None:
            per_sample = time_weights(node.weights, length)
            cols = [
                self.gamma(float(w) if conj else 1.0 / float(w), c, lower)
                for w, c in zip(per_sample, cols, strict=True)
            ]
        kind = "always" if conj else "eventually"
        op = self.soft_min if conj else self.soft_max
        return op(cols, self.s.sharpness(kind, length), lower)

    def _until(self, node: f.Until, m: int, lower: bool) -> Expr:
        a_idx, b_idx = f.interval_samples(node.interval, self.trace.dt)
        right = self.compile(node.right, lower)
        # With b = 0 the left operand is never consulted (the horizon leaves it out too).
        left = self.compile(node.left, lower) if b_idx >= 1 else right
        k = self.s.sharpness("until", b_idx + 1)
        # Pairwise soft-mins bound the true running min from the right side at every
        # step, and for LSE they are exactly the n-ary soft-min (LSE is associative).
        candidates = []
        prefix: Expr | None = None
        for j in range(b_idx + 1):
            if j >= a_idx:
                psi = right[j : j + m]
                candidates.append(psi if prefix is None else self.soft_min([prefix, psi], k, lower))
            if j < b_idx:
                phi = left[j : j + m]
                prefix = phi if prefix is None else self.soft_min([prefix, phi], k, lower)
        return self.soft_max(candidates, k, lower)


def smooth_robustness_signal(
    formula: f.Formula,
    trace: SymbolicTrace,
    env: Environment | None = None,
    smoothing: Smoothing | None = None,
) -> Expr:
    """Return the smooth robustness of ``formula`` at samples 0..n−1−H as an (n−H, 1) expression.

    Raises
    ------
    SpecError
        If the horizon exceeds the trace, a region or drone is unknown, or a ``true`` /
        ``false`` constant cannot be folded away.
    """
    compiler = _Compiler(trace, env if env is not None else Environment(), smoothing or Smoothing())
    folded = _fold_constants(formula)
    if isinstance(folded, f.TrueF | f.FalseF):
        raise SpecError("formula is constant; smooth robustness needs a predicate")
    horizon = compiler.horizon(folded)
    if horizon > trace.n_samples - 1:
        raise SpecError(
            f"formula horizon {horizon * trace.dt:g} s exceeds the trace length "
            f"{(trace.n_samples - 1) * trace.dt:g} s"
        )
    return compiler.compile(folded, lower=True)


def smooth_robustness(
    formula: f.Formula,
    trace: SymbolicTrace,
    env: Environment | None = None,
    smoothing: Smoothing | None = None,
) -> Expr:
    """Return the smooth robustness of ``formula`` at the trace start (a 1×1 expression).

    In ``"sound"`` mode the value is ≤ the exact robustness of the same samples, so a
    positive value certifies the specification.
    """
    return smooth_robustness_signal(formula, trace, env, smoothing)[0]
