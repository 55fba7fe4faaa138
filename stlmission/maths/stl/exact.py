r"""Exact discrete-time (Donzé–Maler space) robustness, vectorised over whole traces.

Semantics (ρ(φ, t) at sample t; intervals mapped to sample offsets by
:func:`~stlmission.maths.stl.formula.interval_samples`), identical to rtamt's offline
discrete-time monitor wherever both are defined:

.. math::

    \rho(\neg\varphi, t) = -\rho(\varphi, t), \quad
    \rho(\wedge_i \varphi_i, t) = \min_i \rho(\varphi_i, t), \quad
    \rho(\vee_i \varphi_i, t) = \max_i \rho(\varphi_i, t)

    \rho(\varphi \to \psi, t) = \max(-\rho(\varphi, t), \rho(\psi, t)), \quad
    \rho(X\varphi, t) = \rho(\varphi, t + 1)

    \rho(G_{[a,b]}\varphi, t) = \min_{t' \in t+[a,b]} \rho(\varphi, t'), \quad
    \rho(F_{[a,b]}\varphi, t) = \max_{t' \in t+[a,b]} \rho(\varphi, t')

    \rho(\varphi U_{[a,b]} \psi, t) = \max_{t' \in t+[a,b]}
        \min\big(\rho(\psi, t'), \min_{t'' \in [t, t')} \rho(\varphi, t'')\big)

A formula with horizon H samples has a signal defined at samples 0..n−1−H only; rtamt
instead pads the missing future (windows truncated at the end of the trace, ``next``
= +inf), which we do not do: values that depend on samples beyond the trace are not
robustness values. Evaluating at the trace start a formula whose horizon exceeds the
trace is a :class:`~stlmission.kernel.errors.SpecError`.

Weighted operators follow :mod:`stlmission.maths.stl.weights`.
"""

from __future__ import annotations

import numpy as np

from stlmission.kernel._types import FloatArray
from stlmission.kernel.errors import SpecError
from stlmission.maths.stl import formula as f
from stlmission.maths.stl.environment import Box, Environment, Path, Segment
from stlmission.maths.stl.trace import Trace
from stlmission.maths.stl.visitor import FormulaVisitor
from stlmission.maths.stl.weights import gamma, normalized, time_groups, time_weights
from stlmission.maths.stl.windows import sliding_max, sliding_min

_AXES = {"x": 0, "y": 1, "z": 2, "vx": 0, "vy": 1, "vz": 2}


def box_robustness(p: FloatArray, box: Box) -> FloatArray:
    """ρ(in_box) = min over axes j of min(p_j − lo_j, hi_j − p_j), for p of shape (n, 3)."""
    lo = np.asarray(box.lo)
    hi = np.asarray(box.hi)
    result: FloatArray = np.minimum(p - lo, hi - p).min(axis=1)
    return result


def segment_distance(p: FloatArray, seg: Segment) -> FloatArray:
    """Distance ‖p − q(s)‖ − r(s) from points p (n, 3) to the surface of tapered ``seg``."""
    a = np.asarray(seg.a)
    axis = np.asarray(seg.b) - a
    length2 = float(axis @ axis)
    rel = p - a
    # A degenerate segment is a sphere around a: s = 0.
    s = np.clip(rel @ axis / length2, 0.0, 1.0) if length2 > 0 else np.zeros(p.shape[0])
    offset = rel - s[:, None] * axis
    result: FloatArray = np.sqrt(np.einsum("ij,ij->i", offset, offset)) - (
        seg.ra + s * (seg.rb - seg.ra)
    )
    return result


def path_offset(p: FloatArray, path: Path) -> FloatArray:
    """``p − P(σ(p))`` for points p (n, 3): the offset from ``path`` at each point's own
    span coordinate (clamped to the path's ends), by linear interpolation (np.interp)."""
    u = np.asarray(path.direction)
    sigma = (p - np.asarray(path.origin)) @ u
    spans = np.asarray(path.spans)
    points = np.asarray(path.points)
    on_path = np.column_stack([np.interp(sigma, spans, points[:, j]) for j in range(3)])
    result: FloatArray = p - on_path
    return result


def optical_axis(heading: FloatArray) -> FloatArray:
    """Unit optical axes (n, 3) from headings (n, 2) = (yaw ψ, gimbal pitch θ) in rad."""
    psi, theta = heading[:, 0], heading[:, 1]
    c = np.cos(theta)
    result: FloatArray = np.column_stack([c * np.cos(psi), c * np.sin(psi), np.sin(theta)])
    return result


def aim_miss(p: FloatArray, heading: FloatArray, path: Path) -> FloatArray:
    r"""The distance (m) from the aim point ``path(σ(p))`` to the optical-axis ray of each
    sample: :math:`\lVert w - \max(w\cdot c, 0)c\rVert`, :math:`w = a - p`
    (:class:`~stlmission.maths.stl.formula.Aim`)."""
    w = -path_offset(p, path)
    c = optical_axis(heading)
    along = np.maximum(np.einsum("ij,ij->i", w, c), 0.0)
    return _norm(w - along[:, None] * c)


def _norm(v: FloatArray) -> FloatArray:
    result: FloatArray = np.sqrt(np.einsum("ij,ij->i", v, v))
    return result


class _Evaluator(FormulaVisitor[[], FloatArray]):
    """The rule of each node: its robustness signal from its children's."""

    def __init__(self, trace: Trace, env: Environment) -> None:
        self.trace = trace
        self.env = env
        self.n = trace.n_samples
        self.signals: dict[f.Formula, FloatArray] = {}
        self.horizons: dict[f.Formula, int] = {}

    def horizon(self, node: f.Formula) -> int:
        return f.horizon_samples(node, self.trace.dt, self.horizons)

    def length(self, node: f.Formula) -> int:
        return max(0, self.n - self.horizon(node))

    def signal(self, node: f.Formula) -> FloatArray:
        found = self.signals.get(node)
        if found is None:
            found = self.visit(node)
            found.setflags(write=False)
            self.signals[node] = found
        return found

    def _linexpr(self, expr: f.LinExpr) -> FloatArray:
        total = np.full(self.n, expr.const, dtype=np.float64)
        for coef, sig in expr.terms:
            states = (
                self.trace.velocity(sig.drone)
                if sig.var.startswith("v")
                else self.trace.position(sig.drone)
            )
            total = total + coef * states[:, _AXES[sig.var]]
        return total

    # ------------------------------------------------------------------ predicates

    def compare(self, node: f.Compare) -> FloatArray:
        lhs = self._linexpr(node.lhs)
        rhs = self._linexpr(node.rhs)
        result: FloatArray = rhs - lhs if node.op in ("<=", "<") else lhs - rhs
        return result

    def in_box(self, node: f.InBox) -> FloatArray:
        return box_robustness(self.trace.position(node.drone), self.env.box(node.box))

    def out_box(self, node: f.OutBox) -> FloatArray:
        return -box_robustness(self.trace.position(node.drone), self.env.box(node.box))

    def dist(self, node: f.Dist) -> FloatArray:
        dist = _norm(self.trace.position(node.drone1) - self.trace.position(node.drone2))
        return dist - node.bound if node.op in (">=", ">") else node.bound - dist

    def speed(self, node: f.Speed) -> FloatArray:
        speed = _norm(self.trace.velocity(node.drone))
        margin = speed - node.bound if node.op in (">=", ">") else node.bound - speed
        return node.time_constant_s * margin

    def aim(self, node: f.Aim) -> FloatArray:
        return node.radius - aim_miss(
            self.trace.position(node.drone),
            self.trace.heading(node.drone),
            self.env.path(node.path),
        )

    def tube(self, node: f.Tube) -> FloatArray:
        offset = path_offset(self.trace.position(node.drone), self.env.path(node.path))
        return node.radius - _norm(offset)

    def band(self, node: f.Band) -> FloatArray:
        dist = segment_distance(self.trace.position(node.drone), self.env.segment(node.segment))
        return np.minimum(dist - node.lo, node.hi - dist)

    # ------------------------------------------------------------------ operators

    def true(self, node: f.TrueF) -> FloatArray:
        return np.full(self.length(node), np.inf)

    def false(self, node: f.FalseF) -> FloatArray:
        return np.full(self.length(node), -np.inf)

    def not_(self, node: f.Not) -> FloatArray:
        return -self.signal(node.child)

    def next_(self, node: f.Next) -> FloatArray:
        return self.signal(node.child)[1 : 1 + self.length(node)].copy()

    def implies(self, node: f.Implies) -> FloatArray:
        m = self.length(node)
        return np.maximum(-self.signal(node.left)[:m], self.signal(node.right)[:m])

    def and_(self, node: f.And) -> FloatArray:
        return self._nary(node, self.length(node))

    def or_(self, node: f.Or) -> FloatArray:
        return self._nary(node, self.length(node))

    def always(self, node: f.Always) -> FloatArray:
        return self._temporal(node, self.length(node))

    def eventually(self, node: f.Eventually) -> FloatArray:
        return self._temporal(node, self.length(node))

    def until(self, node: f.Until) -> FloatArray:
        return self._until(node, self.length(node))

    def _nary(self, node: f.And | f.Or, m: int) -> FloatArray:
        conj = isinstance(node, f.And)
        parts = [self.signal(c)[:m] for c in node.operands]
        if node.weights is not None:
            omegas = normalized(node.weights)
            parts = [
                gamma(float(w) if conj else 1.0 / float(w), part)
                for w, part in zip(omegas, parts, strict=True)
            ]
        stacked = np.stack(parts)
        result: FloatArray = stacked.min(axis=0) if conj else stacked.max(axis=0)
        return result

    def _temporal(self, node: f.Always | f.Eventually, m: int) -> FloatArray:
        conj = isinstance(node, f.Always)
        child = self.signal(node.child)
        a_idx, b_idx = f.interval_samples(node.interval, self.trace.dt)
        window = sliding_min if conj else sliding_max
        if node.weights is None:
            return window(child, a_idx, b_idx)[:m]
        length = b_idx - a_idx + 1
        per_sample = time_weights(node.weights, length)
        result = np.full(m, np.inf if conj else -np.inf)
        for _, first, last in time_groups(length, len(node.weights)):
            omega = float(per_sample[first])
            scaled = gamma(omega if conj else 1.0 / omega, child)
            part = window(scaled, a_idx + first, a_idx + last)[:m]
            result = np.minimum(result, part) if conj else np.maximum(result, part)
        return result

    def _until(self, node: f.Until, m: int) -> FloatArray:
        left = self.signal(node.left)
        right = self.signal(node.right)
        a_idx, b_idx = f.interval_samples(node.interval, self.trace.dt)
        # O(m · b) but vectorised over t: offset j adds ψ(t + j) against the running
        # min of φ over [t, t + j).
        best = np.full(m, -np.inf)
        prefix = np.full(m, np.inf)
        for j in range(b_idx + 1):
            if j >= a_idx:
                best = np.maximum(best, np.minimum(right[j : j + m], prefix))
            if j < b_idx:
                prefix = np.minimum(prefix, left[j : j + m])
        return best


def _check_horizon(formula: f.Formula, trace: Trace, evaluator: _Evaluator) -> None:
    horizon = evaluator.horizon(formula)
    if horizon > trace.n_samples - 1:
        raise SpecError(
            f"formula horizon {horizon * trace.dt:g} s exceeds the trace length "
            f"{trace.duration_s:g} s"
        )


def robustness_signals(
    formula: f.Formula, trace: Trace, env: Environment | None = None
) -> dict[f.Formula, FloatArray]:
    """Return the robustness signal of ``formula`` and of every subformula.

    The signal of a subformula with horizon H covers samples 0..n−1−H, i.e. the times
    ``trace.times(len(signal))``. Shared subformulas are evaluated once.

    Raises
    ------
    SpecError
        If the horizon of ``formula`` exceeds the trace, a region name is unknown, a
        drone is missing from the trace, or an interval holds no sample.
    """
    evaluator = _Evaluator(trace, env if env is not None else Environment())
    _check_horizon(formula, trace, evaluator)
    evaluator.signal(formula)
    return {node: evaluator.signals[node] for node in formula.subformulas()}


def predicate_signal(node: f.Predicate, trace: Trace, env: Environment | None = None) -> FloatArray:
    """The robustness of predicate ``node`` at every sample of ``trace``."""
    return _Evaluator(trace, env if env is not None else Environment()).signal(node)


def robustness_signal(
    formula: f.Formula, trace: Trace, env: Environment | None = None
) -> FloatArray:
    """Return ρ(formula, t) at samples 0..n−1−H (H the horizon of ``formula``)."""
    evaluator = _Evaluator(trace, env if env is not None else Environment())
    _check_horizon(formula, trace, evaluator)
    return evaluator.signal(formula)


def robustness(formula: f.Formula, trace: Trace, env: Environment | None = None) -> float:
    """Return the robustness of ``formula`` at the start of ``trace``."""
    return float(robustness_signal(formula, trace, env)[0])
