r"""Robustness between samples: a certificate of the continuous trajectory.

The discrete semantics of :mod:`stlmission.maths.stl.exact` looks at the samples only. Here the
same formula is read in **continuous time** (Donzé–Maler): a predicate's value at every
instant of the piecewise-polynomial trajectory, ``G``/``F``/``U`` bounds
:math:`[a, b]` read as real intervals of seconds (so ``G[a,b]`` is an infimum and
``F[a,b]`` a supremum over :math:`t + [a, b]`), ``X`` a shift by one sample period. The
value :math:`\rho_c` is that continuous robustness at the trace start; what is computed,
:func:`continuous_robustness`, is a **lower bound** :math:`\rho_c^- \le \rho_c`, equal to
it (to round-off) for every formula built from predicates by ``&`` and ``G`` (the
allocation-fixed mission spec that refine optimises and report certifies), and sound
for every other formula.

Signals are kept as bounds on two kinds of sets: at each sample :math:`t_i` a lower and
upper bound of :math:`\rho(\varphi, t_i)`, and on each closed cell
:math:`[t_i, t_{i+1}]` bounds of its infimum and supremum there.

Predicates (per cell, from the cell's polynomials :class:`PiecewiseTrace`):

* linear comparisons, boxes (workspace, obstacles, tasks, home), span coordinates: the
  exact extremum from the roots of the derivative of each coordinate polynomial; the
  infimum of a box's ``in_box`` is :math:`\min_j (h_j - \max|q_j|)`, exact per axis. The
  supremum (which ``out_box`` needs: :math:`\rho = -\mathrm{in\_box}`) is a max-min of
  six faces: exact at the candidates ends, stationary points, sign changes and face
  crossings :math:`|q_j| - |q_l| = h_j - h_l`; its cheaper per-axis bound
  :math:`\min_j (h_j - \min|q_j|)` is used where it already shows the value cannot
  matter (see ``exact_below``);
* ``dist`` and ``speed``: the roots of the derivative of the squared norm (degree 9 and
  7), exact;
* ``tube``: exact; the cell is cut where the span coordinate crosses a path station
  (there the path is linear in the span coordinate, the offset a polynomial) and the
  squared offset's stationary points are added;
* ``band``: a sound Lipschitz bound, :math:`\min(\rho(t_i), \rho(t_{i+1})) - c\,S\,
  \Delta t / 2` with :math:`S` the cell's exact peak speed and :math:`c =
  \sqrt{1 + ((r_b - r_a)/L)^2}` the Lipschitz constant of the tapered-segment distance;
* ``aim``: a sound Lipschitz bound. The miss :math:`e = d(w, c)`, the distance of
  :math:`w = A(\sigma(p)) - p` to the ray :math:`\{\lambda c, \lambda \ge 0\}`, is
  1-Lipschitz in w and :math:`\lVert w\rVert`-Lipschitz in the unit axis c, so on a cell
  :math:`|\dot e| \le K = g S + W (\Omega_\psi + \Omega_\theta)`, with
  :math:`g = \sqrt{1 + \max_j \lVert D_j - u\rVert^2}` (w is g-Lipschitz in p, D_j the
  path's slopes, :attr:`~stlmission.maths.stl.environment.Path.offset_lipschitz`), S the
  cell's exact peak speed, :math:`W = \max(\lVert
  w_i\rVert, \lVert w_{i+1}\rVert) + g S \Delta t/2` and :math:`\Omega_\psi,
  \Omega_\theta` the trace's bounds of :math:`|\dot\psi|, |\dot\theta|` on the cell
  (:attr:`PiecewiseTrace.heading_rates`; :math:`\lVert\dot c\rVert^2 =
  \dot\theta^2 + \cos^2\theta\,\dot\psi^2`). Then
  :math:`\rho \ge (\rho(t_i) + \rho(t_{i+1}))/2 - K \Delta t / 2` on the cell.

Operators combine bounds soundly: ``¬`` swaps and negates them, ``&``/``|`` take
minima/maxima (weights are increasing maps, applied to each bound), and for ``G[a,b]``
at :math:`t_i` the infimum is bounded by the cells overlapping :math:`t_i + [a, b]`; on a
cell by those overlapping :math:`[t_i + a, t_{i+1} + b]`. ``F`` is bounded below by the
samples and whole cells inside the window (whatever the instant in the cell), ``U`` by
its sample witnesses. With grid-aligned bounds (every bound the mission spec writes) a
``G`` of predicates is the minimum over whole cells, hence exact; an ``F`` is at least
its sampled value. Time-weighted ``G``/``F`` use the weight least favourable to the
result, applied to the whole window.

``exact_below`` (θ): the exact face-crossing supremum of ``in_box`` is computed only on
cells whose cheap bound could give ``out_box`` a value below θ. The operators are
min/max compositions, so the result equals the fully exact one wherever it is below θ
(clipping every leaf at θ commutes with min and max) and is a sound lower bound above
it. By default θ is the formula's sampled robustness (plus 1e-6): for a ``G``/``&``
formula the continuous value is at most the sampled one, hence exact.

Only the cells and samples the formula looks at (from the trace start) are evaluated.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType

import numpy as np
from numpy.typing import NDArray

from stlmission.kernel._types import FloatArray
from stlmission.kernel.errors import SpecError
from stlmission.maths.stl import formula as f
from stlmission.maths.stl.environment import Environment
from stlmission.maths.stl.exact import path_offset, predicate_signal, robustness
from stlmission.maths.stl.polynomials import (
    norm_range,
    poly_der,
    poly_norm2,
    positions_at,
    unit_range,
    unit_roots,
)
from stlmission.maths.stl.trace import Trace
from stlmission.maths.stl.visitor import OperatorVisitor, PredicateVisitor
from stlmission.maths.stl.weights import gamma, normalized, time_weights
from stlmission.maths.stl.windows import sliding_max, sliding_min

_TOL = 1e-9  # as interval_samples: bounds that are multiples of dt map exactly
_AXES = {"x": 0, "y": 1, "z": 2, "vx": 0, "vy": 1, "vz": 2}


@dataclass(frozen=True, eq=False)
class PiecewiseTrace:
    """A trace known between its samples.

    Parameters
    ----------
    samples : Trace
        The samples (n per drone, ``dt`` apart).
    positions : mapping drone name -> array (n − 1, 3, D + 1)
        Per cell :math:`[t_i, t_{i+1}]` the position polynomial in
        :math:`u = (t - t_i)/dt \\in [0, 1]`, ascending coefficients; its value at u = 0
        and 1 should be the samples'. Velocities are its time derivative.
    heading_rates : mapping drone name -> array (n − 1, 2), optional
        Per cell, bounds of the camera's :math:`|\\dot\\psi|` and :math:`|\\dot\\theta|`
        (rad/s; ``inf`` where none is known) for drones whose samples have headings:
        what ``aim`` is bounded with between samples.
    """

    samples: Trace
    positions: Mapping[str, FloatArray]
    heading_rates: Mapping[str, FloatArray] = field(default_factory=dict)

    def __post_init__(self) -> None:
        n = self.samples.n_samples
        rates = {}
        for name, value in dict(self.heading_rates).items():
            r = np.array(value, dtype=np.float64)
            if r.shape != (n - 1, 2) or not (r >= 0).all():  # NaN fails too; inf is a bound
                raise SpecError(
                    f"heading rate bounds of drone '{name}' must be >= 0 of shape ({n - 1}, 2)"
                )
            r.setflags(write=False)
            rates[name] = r
        object.__setattr__(self, "heading_rates", MappingProxyType(rates))
        coefficients = {}
        for name in self.samples.positions:
            try:
                c = np.array(self.positions[name], dtype=np.float64)
            except KeyError:
                raise SpecError(f"piecewise trace has no polynomials for drone '{name}'") from None
            if c.ndim != 3 or c.shape[:2] != (n - 1, 3) or c.shape[2] < 1:
                raise SpecError(
                    f"polynomials of drone '{name}' must have shape ({n - 1}, 3, D + 1), "
                    f"got {c.shape}"
                )
            if not np.isfinite(c).all():
                raise SpecError(f"polynomials of drone '{name}' contain non-finite values")
            c.setflags(write=False)
            coefficients[name] = c
        object.__setattr__(self, "positions", MappingProxyType(coefficients))

    @property
    def dt(self) -> float:
        return self.samples.dt

    @property
    def n_samples(self) -> int:
        return self.samples.n_samples

    def position(self, drone: str) -> FloatArray:
        """The (n − 1, 3, D + 1) position polynomials of ``drone``."""
        try:
            return self.positions[drone]
        except KeyError:
            raise SpecError(f"trace has no drone '{drone}'") from None

    def velocity(self, drone: str) -> FloatArray:
        """The (n − 1, 3, D) velocity polynomials (d/dt = (1/dt) d/du)."""
        result: FloatArray = poly_der(self.position(drone)) / self.dt
        return result


@dataclass
class _Bounds:
    """Bounds of a signal: at samples (``pl ≤ ρ(t_i) ≤ pu``) and on closed cells
    (``cl ≤ inf``, ``sup ≤ cu`` over ``[t_i, t_{i+1}]``)."""

    pl: FloatArray
    pu: FloatArray
    cl: FloatArray
    cu: FloatArray


def _ceil(x: float) -> int:
    return math.ceil(x - _TOL)


def _floor(x: float) -> int:
    return math.floor(x + _TOL)


Range = tuple[int, int]


@dataclass(frozen=True)
class _Window:
    """Index ranges (offsets from i, inclusive; empty when lo > hi) of ``t + [a, b]``.

    At sample i: ``points`` inside, cells ``over``lapping, cells wholly ``inside``. For
    t anywhere on cell i: cells overlapping some window (``cell_over``), samples and
    cells inside every window (``cell_points``, ``cell_inside``), and the cells the
    window start ``t + a`` runs through (``cell_start``).
    """

    points: Range
    over: Range
    inside: Range
    cell_over: Range
    cell_points: Range
    cell_inside: Range
    cell_start: Range

    @classmethod
    def of(cls, lo_s: float, hi_s: float, dt: float) -> _Window:
        a, b = lo_s / dt, hi_s / dt
        ca, fa, cb, fb = _ceil(a), _floor(a), _ceil(b), _floor(b)
        return cls(
            points=(ca, fb),
            over=(fa, cb - 1),
            inside=(ca, fb - 1),
            cell_over=(fa, cb),
            cell_points=(ca + 1, fb),
            cell_inside=(ca + 1, fb - 1),
            cell_start=(fa, ca),
        )


def _span(r: Range) -> bool:
    return r[0] <= r[1]


def _count(*uses: tuple[int, Range]) -> int:
    """How many outputs the windows ``uses`` (array length, range) allow."""
    counts = [n - r[1] for n, r in uses if _span(r)]
    return max(0, min(counts)) if counts else 0


def _win(x: FloatArray, r: Range, count: int, conj: bool, empty: float) -> FloatArray:
    """``y[i] = min`` (``conj``) or ``max`` of ``x[i + r0 .. i + r1]``; ``empty`` when the
    range is empty (the value that leaves the enclosing bound unchanged)."""
    if not _span(r):
        return np.full(count, empty)
    window = sliding_min if conj else sliding_max
    result: FloatArray = window(x, r[0], r[1])[:count]
    return result


def _dilate(mask: np.ndarray, r: Range, length: int) -> np.ndarray:
    """``out[j]`` = any ``mask[i]`` with ``j − i`` in the range ``r``."""
    out = np.zeros(max(0, length), dtype=bool)
    if not _span(r) or length <= 0 or not mask.any():
        return out
    csum = np.concatenate([[0], np.cumsum(mask)])
    j = np.arange(length)
    hi = np.clip(j - r[0] + 1, 0, len(mask))
    lo = np.clip(j - r[1], 0, len(mask))
    result: np.ndarray = csum[hi] - csum[lo] > 0
    return result


BoolArray = NDArray[np.bool_]
IntArray = NDArray[np.intp]


class _Needs(OperatorVisitor[[BoolArray, BoolArray, bool], None]):
    """What a formula looks at from the trace start: per subformula, the samples and cells
    (boolean masks over the n samples and n − 1 cells) and which bound, its lower one or,
    under an odd number of negations, its upper one. Each operator's rule passes a need
    on to its children."""

    def __init__(self, n: int, dt: float) -> None:
        self.n = n
        self.dt = dt
        self.points: dict[f.Formula, BoolArray] = {}
        self.cells: dict[f.Formula, BoolArray] = {}
        self.lower: set[f.Formula] = set()
        self.upper: set[f.Formula] = set()

    def mark(
        self, node: f.Formula, points: BoolArray, cells: BoolArray, lower: bool = True
    ) -> None:
        """Record that ``node`` is needed at ``points``/``cells`` for its lower bound
        (``lower``) or its upper bound, and pass the need on to its children."""
        n, c = self.n, self.n - 1
        points = np.pad(points[:n], (0, n - len(points[:n])))
        cells = np.pad(cells[:c], (0, c - len(cells[:c])))
        if node in self.points:
            self.points[node] = self.points[node] | points
            self.cells[node] = self.cells[node] | cells
        else:
            self.points[node], self.cells[node] = points, cells
        (self.lower if lower else self.upper).add(node)
        self.visit(node, points, cells, lower)

    def predicate(
        self, node: f.Predicate, points: BoolArray, cells: BoolArray, lower: bool
    ) -> None:
        return None

    def true(self, node: f.TrueF, points: BoolArray, cells: BoolArray, lower: bool) -> None:
        return None

    def false(self, node: f.FalseF, points: BoolArray, cells: BoolArray, lower: bool) -> None:
        return None

    def not_(self, node: f.Not, points: BoolArray, cells: BoolArray, lower: bool) -> None:
        self.mark(node.child, points, cells, not lower)

    def implies(self, node: f.Implies, points: BoolArray, cells: BoolArray, lower: bool) -> None:
        self.mark(node.left, points, cells, not lower)
        self.mark(node.right, points, cells, lower)

    def and_(self, node: f.And, points: BoolArray, cells: BoolArray, lower: bool) -> None:
        for child in node.operands:
            self.mark(child, points, cells, lower)

    def or_(self, node: f.Or, points: BoolArray, cells: BoolArray, lower: bool) -> None:
        for child in node.operands:
            self.mark(child, points, cells, lower)

    def next_(self, node: f.Next, points: BoolArray, cells: BoolArray, lower: bool) -> None:
        n, c = self.n, self.n - 1
        self.mark(node.child, _dilate(points, (1, 1), n), _dilate(cells, (1, 1), c), lower)

    def always(self, node: f.Always, points: BoolArray, cells: BoolArray, lower: bool) -> None:
        self._window(node, points, cells, lower)

    def eventually(
        self, node: f.Eventually, points: BoolArray, cells: BoolArray, lower: bool
    ) -> None:
        self._window(node, points, cells, lower)

    def _window(
        self, node: f.Always | f.Eventually, points: BoolArray, cells: BoolArray, lower: bool
    ) -> None:
        n, c = self.n, self.n - 1
        w = _Window.of(node.interval.lo, node.interval.hi, self.dt)
        child_p = _dilate(points, w.points, n) | _dilate(cells, w.cell_points, n)
        child_c = _dilate(points, w.over, c) | _dilate(cells, w.cell_over, c)
        self.mark(node.child, child_p, child_c, lower)

    def until(self, node: f.Until, points: BoolArray, cells: BoolArray, lower: bool) -> None:
        n, c = self.n, self.n - 1
        w = _Window.of(node.interval.lo, node.interval.hi, self.dt)
        self.mark(
            node.right,
            _dilate(points, w.points, n) | _dilate(cells, w.cell_points, n),
            _dilate(points, w.over, c) | _dilate(cells, w.cell_over, c),
            lower,
        )
        before = (0, w.points[1] - 1)
        cell_before = (0, w.cell_points[1] - 1)
        self.mark(
            node.left,
            _dilate(points, before, n),
            _dilate(points, before, c) | _dilate(cells, cell_before, c),
            lower,
        )


class _CellBounds(PredicateVisitor[[IntArray], tuple[FloatArray, FloatArray]]):
    """The rule of each predicate: bounds of its infimum and its supremum on each of
    the given cells (indices)."""

    def __init__(
        self,
        trace: PiecewiseTrace,
        env: Environment,
        needs: _Needs,
        exact_below: float,
        ranges: dict[str, tuple[FloatArray, FloatArray]],
    ) -> None:
        self.trace = trace
        self.env = env
        self.needs = needs
        self.theta = exact_below
        self.dt = trace.dt
        #: Per drone, the exact range of each coordinate on each cell (shared).
        self.ranges = ranges

    def compare(self, node: f.Compare, cells: IntArray) -> tuple[FloatArray, FloatArray]:
        poly = self._linear(node.rhs, cells) - self._linear(node.lhs, cells)
        lo, hi = unit_range(poly)
        return (lo, hi) if node.op in ("<=", "<") else (-hi, -lo)

    def in_box(self, node: f.InBox, cells: IntArray) -> tuple[FloatArray, FloatArray]:
        # in_box's supremum is what a negated in_box's lower bound needs.
        return self._box(node.drone, node.box, cells, node in self.needs.upper)

    def out_box(self, node: f.OutBox, cells: IntArray) -> tuple[FloatArray, FloatArray]:
        # ρ(out_box) = −ρ(in_box): its lower bound needs in_box's supremum.
        lo, hi = self._box(node.drone, node.box, cells, node in self.needs.lower)
        return -hi, -lo

    def dist(self, node: f.Dist, cells: IntArray) -> tuple[FloatArray, FloatArray]:
        gap = self.trace.position(node.drone1)[cells] - self.trace.position(node.drone2)[cells]
        lo, hi = norm_range(gap)
        if node.op in (">=", ">"):
            return lo - node.bound, hi - node.bound
        return node.bound - hi, node.bound - lo

    def speed(self, node: f.Speed, cells: IntArray) -> tuple[FloatArray, FloatArray]:
        lo, hi = norm_range(self.trace.velocity(node.drone)[cells])
        tau = node.time_constant_s
        if node.op in (">=", ">"):
            return tau * (lo - node.bound), tau * (hi - node.bound)
        return tau * (node.bound - hi), tau * (node.bound - lo)

    def _linear(self, expr: f.LinExpr, cells: IntArray) -> FloatArray:
        """The polynomial of a linear expression on ``cells``, (k, D + 1)."""
        degree = max(c.shape[-1] for c in self.trace.positions.values())
        total = np.zeros((cells.size, degree))
        total[:, 0] = expr.const
        for coef, sig in expr.terms:
            polys = (
                self.trace.velocity(sig.drone)
                if sig.var.startswith("v")
                else self.trace.position(sig.drone)
            )
            axis = polys[cells, _AXES[sig.var], :]
            total[:, : axis.shape[-1]] += coef * axis
        return total

    def _coordinate_range(self, drone: str) -> tuple[FloatArray, FloatArray]:
        found = self.ranges.get(drone)
        if found is None:
            found = unit_range(self.trace.position(drone))  # (n − 1, 3) each
            self.ranges[drone] = found
        return found

    def _box(
        self, drone: str, region: object, cells: IntArray, sup_needed: bool
    ) -> tuple[FloatArray, FloatArray]:
        """Bounds of in_box on ``cells``: the infimum exact per axis; the supremum, if
        needed, exact (face crossings) where it may give out_box a value below θ."""
        box = self.env.box(region)  # type: ignore[arg-type]
        lo_b, hi_b = np.asarray(box.lo), np.asarray(box.hi)
        centre, half = 0.5 * (lo_b + hi_b), 0.5 * (hi_b - lo_b)
        m, M = (r[cells] for r in self._coordinate_range(drone))
        farthest = np.maximum(np.abs(M - centre), np.abs(m - centre))
        nearest = np.maximum(0.0, np.maximum(m - centre, centre - M))
        inf_value = (half - farthest).min(axis=1)
        sup_bound = (half - nearest).min(axis=1)
        refine = np.flatnonzero(-sup_bound < self.theta) if sup_needed else np.zeros(0, int)
        if refine.size:
            polys = self.trace.position(drone)[cells[refine]]
            sup_bound[refine] = _box_sup(polys, centre, half)
        return inf_value, sup_bound

    def tube(self, node: f.Tube, cells: IntArray) -> tuple[FloatArray, FloatArray]:
        path = self.env.path(node.path)
        polys = self.trace.position(node.drone)[cells]  # (k, 3, D+1)
        u_dir = np.asarray(path.direction)
        origin = np.asarray(path.origin)
        spans = np.asarray(path.spans)
        pts = np.asarray(path.points)
        sigma = np.einsum("j,kjd->kd", u_dir, polys)
        sigma[:, 0] -= u_dir @ origin
        s_lo, s_hi = unit_range(sigma)
        cand: list[FloatArray] = [np.zeros((cells.size, 1)), np.ones((cells.size, 1))]
        # Pieces: segment k covers spans[k]..spans[k+1]; -1 and len-1 are the clamped ends.
        piece_lo = np.searchsorted(spans, s_lo, side="right") - 1
        piece_hi = np.searchsorted(spans, s_hi, side="right") - 1
        which, seg = _expand(piece_lo, piece_hi - piece_lo + 1)
        # Offset on a piece: p − P_k − (σ − s_k)·D_k (D = 0 on the clamped ends).
        last = len(spans) - 1
        anchor_idx = np.clip(seg, 0, last)
        inner = (seg >= 0) & (seg < last)
        slope = np.zeros((seg.size, 3))
        nxt = np.clip(seg + 1, 0, last)
        slope[inner] = (pts[nxt[inner]] - pts[anchor_idx[inner]]) / (
            spans[nxt[inner]] - spans[anchor_idx[inner]]
        )[:, None]
        offset = polys[which].copy()
        offset[:, :, 0] -= pts[anchor_idx]
        shifted = sigma[which].copy()
        shifted[:, 0] -= np.where(inner, spans[anchor_idx], 0.0)
        offset -= slope[:, :, None] * shifted[:, None, :]
        stationary = unit_roots(poly_der(poly_norm2(offset)))
        # Where σ crosses a station inside the cell's σ range.
        first = np.searchsorted(spans, s_lo, side="left")
        owner, station = _expand(first, np.searchsorted(spans, s_hi, side="right") - first)
        crossing = sigma[owner].copy()
        crossing[:, 0] -= spans[station]
        cand += [
            _scatter(which, stationary, cells.size),
            _scatter(owner, unit_roots(crossing), cells.size),
        ]
        u = np.concatenate(cand, axis=1)
        p = positions_at(polys, u)
        flat = p.reshape(-1, 3)
        dist = np.linalg.norm(path_offset(flat, path), axis=1).reshape(u.shape)
        dist = np.where(np.isnan(u), np.nan, dist)
        return node.radius - np.nanmax(dist, axis=1), node.radius - np.nanmin(dist, axis=1)

    def band(self, node: f.Band, cells: IntArray) -> tuple[FloatArray, FloatArray]:
        seg = self.env.segment(node.segment)
        points = predicate_signal(node, self.trace.samples, self.env)
        axis = np.asarray(seg.b) - np.asarray(seg.a)
        length = float(np.linalg.norm(axis))
        taper = abs(seg.rb - seg.ra) / length if length > 0 else 0.0
        lipschitz = math.sqrt(1.0 + taper * taper)
        _, peak = norm_range(self.trace.velocity(node.drone)[cells])
        reach = lipschitz * peak * self.dt / 2.0
        ends_lo = np.minimum(points[cells], points[cells + 1])
        ends_hi = np.maximum(points[cells], points[cells + 1])
        return ends_lo - reach, ends_hi + reach

    def aim(self, node: f.Aim, cells: IntArray) -> tuple[FloatArray, FloatArray]:
        rates = self.trace.heading_rates.get(node.drone)
        if rates is None:
            raise SpecError(
                f"cannot bound aim({node.drone}, ...) between samples: the trace has no "
                "heading rates for it"
            )
        path = self.env.path(node.path)
        points = predicate_signal(node, self.trace.samples, self.env)
        reach_w = np.linalg.norm(path_offset(self.trace.samples.position(node.drone), path), axis=1)
        _, speed = norm_range(self.trace.velocity(node.drone)[cells])
        g = path.offset_lipschitz
        far = np.maximum(reach_w[cells], reach_w[cells + 1]) + g * speed * self.dt / 2.0
        omega = rates[cells, 0] + rates[cells, 1]
        # w ≡ 0 on a cell (far = 0) misses by 0 whatever the axis does.
        lipschitz = g * speed + np.where(far > 0, far * omega, 0.0)
        mid = 0.5 * (points[cells] + points[cells + 1])
        reach = lipschitz * self.dt / 2.0
        return mid - reach, mid + reach


class _Evaluator(OperatorVisitor[[], _Bounds]):
    """The rule of each node: the bounds of its signal from its children's (a predicate's
    at the samples exact, between them from :class:`_CellBounds` on the needed cells)."""

    def __init__(
        self, trace: PiecewiseTrace, env: Environment, needs: _Needs, cell_bounds: _CellBounds
    ) -> None:
        self.trace = trace
        self.env = env
        self.needs = needs
        self.cell_bounds = cell_bounds
        self.n = trace.n_samples
        self.dt = trace.dt
        self.bounds: dict[f.Formula, _Bounds] = {}

    def signal(self, node: f.Formula) -> _Bounds:
        found = self.bounds.get(node)
        if found is None:
            found = self.visit(node)
            self.bounds[node] = found
        return found

    def predicate(self, node: f.Predicate) -> _Bounds:
        points = predicate_signal(node, self.trace.samples, self.env)
        cells = np.flatnonzero(self.needs.cells.get(node, np.zeros(0, dtype=bool)))
        cl = np.full(self.n - 1, -np.inf)
        cu = np.full(self.n - 1, np.inf)
        if cells.size:
            lo, hi = self.cell_bounds.visit(node, cells)
            # The samples are the cells' ends: the bounds include them.
            cl[cells] = np.minimum(lo, np.minimum(points[cells], points[cells + 1]))
            cu[cells] = np.maximum(hi, np.maximum(points[cells], points[cells + 1]))
        return _Bounds(points, points, cl, cu)

    def true(self, node: f.TrueF) -> _Bounds:
        return self._constant(np.inf)

    def false(self, node: f.FalseF) -> _Bounds:
        return self._constant(-np.inf)

    def _constant(self, value: float) -> _Bounds:
        p, c = np.full(self.n, value), np.full(self.n - 1, value)
        return _Bounds(p, p, c, c)

    def not_(self, node: f.Not) -> _Bounds:
        b = self.signal(node.child)
        return _Bounds(-b.pu, -b.pl, -b.cu, -b.cl)

    def implies(self, node: f.Implies) -> _Bounds:
        left, right = self.signal(node.left), self.signal(node.right)
        return _combine([_Bounds(-left.pu, -left.pl, -left.cu, -left.cl), right], False)

    def and_(self, node: f.And) -> _Bounds:
        return self._nary(node)

    def or_(self, node: f.Or) -> _Bounds:
        return self._nary(node)

    def _nary(self, node: f.And | f.Or) -> _Bounds:
        conj = isinstance(node, f.And)
        parts = [self.signal(c) for c in node.operands]
        if node.weights is not None:
            omegas = normalized(node.weights)
            factors = [float(w) if conj else 1.0 / float(w) for w in omegas]
            parts = [_scaled(b, factor) for factor, b in zip(factors, parts, strict=True)]
        return _combine(parts, conj)

    def next_(self, node: f.Next) -> _Bounds:
        b = self.signal(node.child)
        return _Bounds(b.pl[1:], b.pu[1:], b.cl[1:], b.cu[1:])

    def always(self, node: f.Always) -> _Bounds:
        return self._temporal(node)

    def eventually(self, node: f.Eventually) -> _Bounds:
        return self._temporal(node)

    def _temporal(self, node: f.Always | f.Eventually) -> _Bounds:
        conj = isinstance(node, f.Always)
        child = self.signal(node.child)
        if node.weights is not None:
            a_idx, b_idx = f.interval_samples(node.interval, self.dt)
            omegas = time_weights(node.weights, b_idx - a_idx + 1)
            # The least favourable weight on the whole window (see the module docstring).
            low = float(omegas.max()) if conj else 1.0 / float(omegas.min())
            high = float(omegas.min()) if conj else 1.0 / float(omegas.max())
            child = _Bounds(
                gamma(low, child.pl), gamma(high, child.pu), gamma(low, child.cl),
                gamma(high, child.cu),
            )  # fmt: skip
        w = _Window.of(node.interval.lo, node.interval.hi, self.dt)
        P, C = len(child.pl), len(child.cl)
        mp = _count((P, w.points), (C, w.over))
        mc = _count((C, w.cell_over), (P, w.cell_points))

        def at_points(x: FloatArray, r: Range, lowest: bool, empty: float) -> FloatArray:
            return _win(x, r, mp, lowest, empty)

        def on_cells(x: FloatArray, r: Range, lowest: bool, empty: float) -> FloatArray:
            return _win(x, r, mc, lowest, empty)

        inf = np.inf
        if conj:
            pl = np.minimum(
                at_points(child.pl, w.points, True, inf), at_points(child.cl, w.over, True, inf)
            )
            pu = np.minimum.reduce(
                [
                    at_points(child.pu, w.points, True, inf),
                    at_points(child.cu, w.inside, True, inf),
                    at_points(child.cu, w.over, False, inf),
                ]
            )
            cl = on_cells(child.cl, w.cell_over, True, inf)
            cu = np.minimum.reduce(
                [
                    on_cells(child.pu, w.cell_points, True, inf),
                    on_cells(child.cu, w.cell_inside, True, inf),
                    on_cells(child.cu, w.cell_start, False, inf),
                ]
            )
        else:
            pl = np.maximum.reduce(
                [
                    at_points(child.pl, w.points, False, -inf),
                    at_points(child.cl, w.inside, False, -inf),
                    at_points(child.cl, w.over, True, -inf),
                ]
            )
            pu = np.maximum(
                at_points(child.pu, w.points, False, -inf),
                at_points(child.cu, w.over, False, -inf),
            )
            cl = np.maximum.reduce(
                [
                    on_cells(child.pl, w.cell_points, False, -inf),
                    on_cells(child.cl, w.cell_inside, False, -inf),
                    on_cells(child.cl, w.cell_start, True, -inf),
                ]
            )
            cu = on_cells(child.cu, w.cell_over, False, -inf)
        return _Bounds(pl, pu, cl, cu)

    def until(self, node: f.Until) -> _Bounds:
        left, right = self.signal(node.left), self.signal(node.right)
        w = _Window.of(node.interval.lo, node.interval.hi, self.dt)
        hi_p, hi_c = w.points[1], w.cell_points[1]
        mp = _count(
            (len(right.pl), w.points), (len(right.cl), w.over),
            (len(left.pl), (0, hi_p - 1)), (len(left.cl), (0, hi_p - 1)),
        )  # fmt: skip
        mc = _count(
            (len(right.pl), w.cell_points), (len(right.cl), w.cell_over),
            (len(left.cl), (0, hi_c - 1)),
        )  # fmt: skip
        # Witnesses t' at samples only: min(ψ(t'), inf of φ on [t, t')) is below the
        # supremum over every t' of the window.
        pl = np.full(mp, -np.inf)
        prefix = np.full(mp, np.inf)
        for j in range(max(hi_p, 0) + 1):
            if j >= w.points[0]:
                pl = np.maximum(pl, np.minimum(right.pl[j : j + mp], prefix))
            if j < hi_p:
                prefix = np.minimum(prefix, np.minimum(left.pl[j : j + mp], left.cl[j : j + mp]))
        cl = np.full(mc, -np.inf)
        prefix = np.full(mc, np.inf)
        for j in range(max(hi_c, 0) + 1):
            if j >= w.cell_points[0]:
                cl = np.maximum(cl, np.minimum(right.pl[j : j + mc], prefix))
            if j < hi_c:
                prefix = np.minimum(prefix, left.cl[j : j + mc])
        inf = np.inf
        pu = np.maximum(
            _win(right.pu, w.points, mp, False, -inf), _win(right.cu, w.over, mp, False, -inf)
        )
        cu = _win(right.cu, w.cell_over, mc, False, -inf)
        return _Bounds(pl, pu, cl, cu)


def _scaled(b: _Bounds, omega: float) -> _Bounds:
    """The weighted bounds: γ(ω, ·) is increasing, so it maps bounds to bounds."""
    return _Bounds(gamma(omega, b.pl), gamma(omega, b.pu), gamma(omega, b.cl), gamma(omega, b.cu))


def _combine(parts: list[_Bounds], conj: bool) -> _Bounds:
    P = min(len(b.pl) for b in parts)
    C = min(len(b.cl) for b in parts)
    reduce = np.minimum if conj else np.maximum

    def fold(attr: str, count: int) -> FloatArray:
        out: FloatArray = getattr(parts[0], attr)[:count]
        for b in parts[1:]:
            out = reduce(out, getattr(b, attr)[:count])
        return out

    return _Bounds(fold("pl", P), fold("pu", P), fold("cl", C), fold("cu", C))


def _expand(first: np.ndarray, counts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Row i repeated ``counts[i]`` times, with the indices first[i], first[i] + 1, ..."""
    owner = np.repeat(np.arange(len(first)), counts)
    index = np.arange(owner.size) - np.repeat(np.cumsum(counts) - counts, counts)
    return owner, index + first[owner]


def _scatter(owner: np.ndarray, values: FloatArray, rows: int) -> FloatArray:
    """The rows of ``values`` (k, w) gathered by ``owner`` (k,) into ``rows`` rows,
    NaN-padded: shape (rows, max count · w)."""
    counts = np.bincount(owner, minlength=rows)
    width = int(counts.max(initial=0)) * values.shape[1]
    out = np.full((rows, width), np.nan)
    if owner.size:
        order = np.argsort(owner, kind="stable")
        rank = np.arange(owner.size) - np.repeat(np.cumsum(counts) - counts, counts)
        cols = rank[:, None] * values.shape[1] + np.arange(values.shape[1])
        out[owner[order][:, None], cols] = values[order]
    return out


def _box_sup(polys: FloatArray, centre: FloatArray, half: FloatArray) -> FloatArray:
    r"""Exact :math:`\sup_u \min_j (h_j - |q_j(u)|)`, :math:`q = p - c`, on each cell.

    The function is piecewise one of the :math:`h_j \mp q_j`: its maximum is at a cell
    end, a stationary point of some :math:`q_j`, a zero of some :math:`q_j` (a kink of
    :math:`|q_j|`), or where two pieces meet, :math:`|q_j| - |q_l| = h_j - h_l`."""
    q = polys.copy()
    q[:, :, 0] -= centre
    cand = [np.zeros((len(q), 1)), np.ones((len(q), 1))]
    cand += [unit_roots(poly_der(q[:, j, :])) for j in range(3)]
    cand += [unit_roots(q[:, j, :]) for j in range(3)]
    for j, k in ((0, 1), (0, 2), (1, 2)):
        d = half[j] - half[k]
        for sign in (1.0, -1.0):
            combo = q[:, j, :] - sign * q[:, k, :]
            for shift in (d, -d):
                shifted = combo.copy()
                shifted[:, 0] -= shift
                cand.append(unit_roots(shifted))
    u = np.concatenate(cand, axis=1)
    p = positions_at(q, u)  # q(u), already centred
    values = (half - np.abs(p)).min(axis=2)
    values = np.where(np.isnan(u), np.nan, values)
    result: FloatArray = np.nanmax(values, axis=1)
    return result


def _has_weights(formula: f.Formula) -> bool:
    return any(getattr(node, "weights", None) is not None for node in formula.subformulas())


def _evaluate(
    formula: f.Formula,
    trace: PiecewiseTrace,
    env: Environment,
    exact_below: float | None,
    ranges: dict[str, tuple[FloatArray, FloatArray]],
) -> float:
    if exact_below is None:
        # Weights rescale values on the way up, so θ would not carry down: all exact.
        sampled = np.inf if _has_weights(formula) else robustness(formula, trace.samples, env)
        exact_below = sampled + 1e-6 * max(1.0, abs(sampled)) if math.isfinite(sampled) else np.inf
    needs = _Needs(trace.n_samples, trace.dt)
    first = np.zeros(trace.n_samples, dtype=bool)
    first[0] = True
    needs.mark(formula, first, np.zeros(max(0, trace.n_samples - 1), dtype=bool))
    cell_bounds = _CellBounds(trace, env, needs, float(exact_below), ranges)
    result = _Evaluator(trace, env, needs, cell_bounds).signal(formula)
    if len(result.pl) == 0:
        raise SpecError(f"formula horizon exceeds the trace length {trace.samples.duration_s:g} s")
    return float(result.pl[0])


def continuous_clauses(
    formula: f.Formula,
    trace: PiecewiseTrace,
    env: Environment | None = None,
    exact_below: float | None = None,
) -> tuple[float, tuple[float, ...]]:
    """The certified lower bound :math:`\\rho_c^-` of the continuous-time robustness of
    ``formula`` at the start of ``trace``, and the same for each operand of a top-level
    ``&`` (the mission's clauses; a single operand otherwise).

    Each operand gets its own θ (``exact_below``; default: its sampled robustness plus
    1e-6), and the root combines them as ``&`` does (with its weights).

    Raises
    ------
    SpecError
        The formula's horizon exceeds the trace, a region or drone is unknown.
    """
    env = env if env is not None else Environment()
    operands = formula.operands if isinstance(formula, f.And) else (formula,)
    ranges: dict[str, tuple[FloatArray, FloatArray]] = {}
    values = tuple(_evaluate(op, trace, env, exact_below, ranges) for op in operands)
    if not isinstance(formula, f.And):
        return values[0], values
    array = np.asarray(values)
    if formula.weights is not None:
        omegas = normalized(formula.weights)
        array = np.asarray([gamma(float(w), np.asarray([v]))[0] for w, v in zip(omegas, values)])
    return float(array.min()), values


def continuous_robustness(
    formula: f.Formula,
    trace: PiecewiseTrace,
    env: Environment | None = None,
    exact_below: float | None = None,
) -> float:
    """The certified lower bound :math:`\\rho_c^-` of the continuous-time robustness of
    ``formula`` at the start of ``trace`` (see the module docstring)."""
    return continuous_clauses(formula, trace, env, exact_below)[0]
