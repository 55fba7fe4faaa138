r"""The allocation MILP (the seed paper's formulation (4), extended), on cost matrices.

``stlmission allocate --exact`` runs it in exact mode on the schedule's grid-rounded
times, warm-started from the default allocator's tours
(:mod:`~stlmission.allocation.heuristic`); every solve starts from known tours (given,
or a makespan-aware insertion), so a time or node limit returns them or better, never
"no solution". Default mode (subtour repair) is kept for benchmarks.

Per drone :math:`d \in \mathcal D` the local nodes are :math:`0` (its depot
:math:`o_d`) and the task nodes :math:`1..n` (a pylon target is one node, a blade scan
two, one per direction; :math:`\mathcal N(t)` are the nodes of task :math:`t`). The arcs
:math:`\mathcal A` are all ordered pairs :math:`(i, j)`, :math:`i \ne j`, except between
the two directions of one scan, plus the self-loop :math:`(0, 0)` meaning "the drone
stays home". With binaries :math:`z_{ij|d}` and weights :math:`w_{ij|d}` (flight time
plus the window of :math:`j`, see :mod:`stlmission.allocation.graph`):

.. math::

    \min\; & \textstyle \sum_{d}\sum_{(i,j)\in\mathcal A} w_{ij|d} z_{ij|d}
        && \text{(objective "total")} \\
    \text{or}\;\min\; & M + \varepsilon \textstyle\sum_{d,(i,j)} w_{ij|d} z_{ij|d},
        \quad M \ge \textstyle\sum_{(i,j)} w_{ij|d} z_{ij|d}\;\forall d
        && \text{(objective "makespan")} \\
    \text{s.t.}\;
    & \textstyle\sum_i z_{ij|d} = \sum_k z_{jk|d} && \forall d, j \ge 1
        \;\text{(flow conservation)} \\
    & \textstyle\sum_d \sum_{j\in\mathcal N(t)} \sum_i z_{ij|d} = 1 && \forall t
        \;\text{(coverage: exactly once, either direction of a scan)} \\
    & \textstyle\sum_{j\in\mathcal N(t)} \sum_i z_{ij|d} \le 1 && \forall d, t
        \;\text{(a drone does a task at most once)} \\
    & \textstyle\sum_j z_{0j|d} = 1,\; \sum_i z_{i0|d} = 1 && \forall d
        \;\text{(leave and return to the own depot once)} \\
    & \textstyle\sum_{(i,j)} w_{ij|d} z_{ij|d} \le E_d && \forall d
        \;\text{(optional endurance)} \\
    & \textstyle\sum_{(i,j)} w_{ij|d} z_{ij|d} \le T_N && \forall d
        \;\text{(deadline; objective "total" only, where it makes the fleet share)}

with :math:`\varepsilon = 10^{-3}/|\mathcal D|`, so the total breaks ties between
allocations of (nearly) equal makespan without trading makespan for it. The
"at most once" rows are not in the seed's model: with weights that obey the triangle
inequality and positive windows, a second visit never pays, so they cut nothing useful
and tighten the LP relaxation; they also give every node at most one successor, which
makes subtours easy to read off.

Subtours. Nothing above forbids a cycle that avoids the depot. *Default mode* (the
seed's) keeps the model as is and repairs the solution: each subtour of drone :math:`d`
is opened at one of its arcs (and, when it contains scans, possibly traversed backwards
with every scan's direction flipped) and inserted between two consecutive stops of
:math:`d`'s depot tour, choosing the opening, orientation and position of least added
time (cheapest insertion); subtours are inserted in order of their smallest node.
The model's optimum is a lower bound of the true one (the model is a relaxation), so
the reported bound stays valid and the gap measures the repair's cost.
*Exact mode* adds lazy subtour-elimination cuts: after each solve, for every subtour
over the task set :math:`S` and every drone,

.. math::

    \textstyle\sum_{i, j \in \mathcal N(S)} z_{ij|d} \le |S| - 1,

valid because a drone does each task at most once, so the nodes of :math:`S` it uses
form paths, never a cycle. The generalised (GSEC) form

.. math::

    \textstyle\sum_{i \notin \mathcal N(S),\, j \in \mathcal N(S)} z_{ij|d}
    \;\ge\; \sum_{j\in\mathcal N(t)} \sum_i z_{ij|d}
    \qquad \forall t \in S

("a drone doing a task of :math:`S` enters :math:`S` from outside") is what is actually
added: since a drone visits only a subset of the tasks, it is much stronger than the
:math:`|S|-1` form (measured: 13 tasks x 3 drones proven in ~1 s instead of not within
40 s). Exact mode also adds it up front for :math:`S` = all tasks, which reads
:math:`\sum_{j \ge 1} z_{0j|d} \ge` (in-degree of any task): a drone doing anything
leaves its depot for a task, the commonest subtour pattern being an idle drone whose
tasks form a cycle away from home. Rounds are first solved at a loose gap
(``LOOSE_GAP``) and, once a round has no subtour, at the tight ``MIP_REL_GAP`` until a
tight round has none either. The repaired solution of the previous round satisfies
every cut and is passed to HiGHS as a starting incumbent. The loop stops when a solve
has no subtour, which proves the model's optimum (within the MIP gap), or at the time
limit, returning the best repaired solution and the last dual bound.

Both modes finish with a relocation local search (:func:`improve_tours`: move one
task, either direction, to its best place in any tour while the objective drops),
except when exact mode has proven its solution optimal.

Makespan in default mode is stopped at ``DEFAULT_MAKESPAN_GAP`` or after
``DEFAULT_MAKESPAN_NODES`` branch-and-bound nodes, a deterministic work limit: the
makespan LP bound is weak and HiGHS can spend minutes on the last percent of a model
whose solution is repaired anyway.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from itertools import pairwise
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from stlmission._types import FloatArray
from stlmission.allocation.quiet import silenced_solver_stdout

IntArray = NDArray[np.int64]
Objective = Literal["makespan", "total"]
Backend = Literal["highspy", "cvxpy"]
#: Relative MIP gap at which HiGHS stops (its default is 1e-4).
MIP_REL_GAP = 1e-6
#: Gap of the first lazy-cut rounds of exact mode.
LOOSE_GAP = 2e-2
#: Gap of default mode under the makespan objective. Makespan MILPs have weak LP bounds
#: and HiGHS can spend minutes closing the last percent; default mode's model is a
#: relaxation whose solution is repaired anyway, so proving it to 1e-6 buys nothing.
#: Stopping on a gap (not a time limit) also keeps the result deterministic.
DEFAULT_MAKESPAN_GAP = 3e-2
#: Branch-and-bound node limit of default mode under makespan: a deterministic work
#: limit (unlike a time limit), after which the incumbent is repaired and improved.
#: The root node alone does as well on our missions: NREL 5-MW, 3 drones, makespan
#: 216 s in 3.0 s against 215 s in 6.7 s with 200 nodes; 6 drones x 41 tasks, 202 s
#: in 15 s against 202 s after the 30 s time limit (which is not deterministic).
DEFAULT_MAKESPAN_NODES = 1


@dataclass(frozen=True)
class MilpOutcome:
    """Tours and solver statistics.

    ``tours[d]`` lists drone ``d``'s local task nodes (1..n) in visiting order, after
    any repair. ``objective_value`` is the objective of those tours; ``model_objective``
    the last solve's objective (a lower bound in default mode); ``bound`` HiGHS' dual
    bound; ``gap`` = (objective_value - bound) / max(|objective_value|, 1e-9).
    """

    tours: tuple[tuple[int, ...], ...]
    status: str
    proven_optimal: bool
    objective_value: float
    model_objective: float
    bound: float
    gap: float
    subtours_repaired: int
    relocations: int
    cuts_added: int
    solves: int
    wall_s: float


@dataclass(frozen=True, eq=False)
class _Model:
    tails: IntArray
    heads: IntArray
    costs: FloatArray  # (D, A)
    c: FloatArray
    matrix: Any  # scipy.sparse.csr_matrix
    row_lo: FloatArray
    row_hi: FloatArray
    col_hi: FloatArray
    integer: NDArray[np.bool_]
    n_arc_vars: int


def arcs(n: int, twins: IntArray) -> tuple[IntArray, IntArray]:
    """Tails and heads of the arc set over local nodes 0..n (see module docs)."""
    grid_i, grid_j = np.meshgrid(np.arange(n + 1), np.arange(n + 1), indexing="ij")
    i, j = grid_i.ravel(), grid_j.ravel()
    keep = (i != j) & (twins[i] != j)
    keep |= (i == 0) & (j == 0)
    return i[keep].astype(np.int64), j[keep].astype(np.int64)


def tour_cost(weights: FloatArray, tour: Sequence[int]) -> float:
    """Time of the closed tour depot → tour → depot under ``weights`` (n+1, n+1)."""
    seq = [0, *tour, 0]
    return float(sum(weights[a, b] for a, b in pairwise(seq)))


def objective_of(
    weights: FloatArray, tours: Sequence[Sequence[int]], objective: Objective
) -> float:
    """The model's objective value for the given tours (see module docs)."""
    costs = [tour_cost(weights[d], t) for d, t in enumerate(tours)]
    if objective == "total":
        return float(sum(costs))
    return float(max(costs) + _eps(len(costs)) * sum(costs))


def _eps(drones: int) -> float:
    return 1e-3 / drones


def _build(
    weights: FloatArray,
    node_task: IntArray,
    n_tasks: int,
    twins: IntArray,
    objective: Objective,
    endurance: list[float | None],
    deadline: float | None,
    depot_gsec: bool,
) -> _Model:
    from scipy.sparse import coo_matrix

    drones, size, _ = weights.shape
    n = size - 1
    tails, heads = arcs(n, twins)
    n_arcs = len(tails)
    costs = weights[:, tails, heads]
    makespan = objective == "makespan"
    n_vars = drones * n_arcs + (1 if makespan else 0)
    rows: list[IntArray] = []
    cols: list[IntArray] = []
    vals: list[FloatArray] = []
    lo: list[float] = []
    hi: list[float] = []
    task_of_head = np.where(heads > 0, node_task[np.maximum(heads - 1, 0)], -1)
    arc_idx = np.arange(n_arcs)
    row = 0

    def add(r: IntArray, c: IntArray, v: FloatArray) -> None:
        rows.append(r)
        cols.append(c)
        vals.append(v)

    for d in range(drones):
        base = d * n_arcs
        # Flow conservation at task nodes: +1 entering, -1 leaving (self-loop only at 0).
        enter = heads > 0
        leave = tails > 0
        add(row + heads[enter] - 1, base + arc_idx[enter], np.ones(int(enter.sum())))
        add(row + tails[leave] - 1, base + arc_idx[leave], -np.ones(int(leave.sum())))
        lo += [0.0] * n
        hi += [0.0] * n
        row += n
        out0 = tails == 0
        add(np.full(int(out0.sum()), row), base + arc_idx[out0], np.ones(int(out0.sum())))
        in0 = heads == 0
        add(np.full(int(in0.sum()), row + 1), base + arc_idx[in0], np.ones(int(in0.sum())))
        lo += [1.0, 1.0]
        hi += [1.0, 1.0]
        row += 2
        # At most once per drone and task.
        mask = task_of_head >= 0
        add(row + task_of_head[mask], base + arc_idx[mask], np.ones(int(mask.sum())))
        lo += [-math.inf] * n_tasks
        hi += [1.0] * n_tasks
        row += n_tasks
    # Coverage.
    mask = task_of_head >= 0
    for d in range(drones):
        add(row + task_of_head[mask], d * n_arcs + arc_idx[mask], np.ones(int(mask.sum())))
    # Exactly once ("= 1", not the seed's ">= 1"): with ">= 1" a solution stopped early
    # can give a task to two drones, and relocation then puts the copies side by side.
    lo += [1.0] * n_tasks
    hi += [1.0] * n_tasks
    row += n_tasks
    for d in range(drones):
        tour = costs[d]
        limit = endurance[d]
        if objective == "total" and deadline is not None:
            limit = deadline if limit is None else min(limit, deadline)
        if makespan:
            add(np.full(n_arcs, row), d * n_arcs + arc_idx, tour)
            add(np.array([row]), np.array([n_vars - 1]), np.array([-1.0]))
            lo.append(-math.inf)
            hi.append(0.0)
            row += 1
        if limit is not None:
            add(np.full(n_arcs, row), d * n_arcs + arc_idx, tour)
            lo.append(-math.inf)
            hi.append(float(limit))
            row += 1
    if depot_gsec:
        # GSEC with S = all tasks: a drone doing any task leaves its depot for a task,
        # sum_{j>=1} z_0j|d >= sum_{j in N(t)} sum_i z_ij|d, which forbids the commonest
        # subtour pattern (an idle drone whose tasks form a cycle away from home).
        leave_home = (tails == 0) & (heads > 0)
        for d in range(drones):
            for t in range(n_tasks):
                coef = leave_home.astype(float) - (task_of_head == t)
                used = np.flatnonzero(coef != 0)
                add(np.full(len(used), row), d * n_arcs + arc_idx[used], coef[used])
                lo.append(0.0)
                hi.append(math.inf)
                row += 1
    matrix = coo_matrix(
        (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(row, n_vars)
    ).tocsr()
    c = costs.ravel().copy()
    if makespan:
        c = np.concatenate([_eps(drones) * c, [1.0]])
    col_hi = np.ones(n_vars)
    integer = np.ones(n_vars, dtype=bool)
    if makespan:
        col_hi[-1] = math.inf
        integer[-1] = False
    return _Model(
        tails, heads, costs, c, matrix, np.array(lo), np.array(hi), col_hi, integer, drones * n_arcs
    )


# ----------------------------------------------------------------------------- backends


class _Solver:
    """One MILP kept across lazy-cut rounds."""

    def __init__(self, model: _Model, backend: Backend) -> None:
        self.model = model
        self.backend = backend
        self.cut_rows: list[tuple[IntArray, FloatArray, float]] = []
        self.highs: Any = None
        self.node_limit = 2**31 - 1

    def add_cut(self, cols: IntArray, vals: FloatArray, lower: float) -> None:
        """Add the row ``vals @ x[cols] >= lower``."""
        self.cut_rows.append((cols, vals, lower))
        if self.highs is not None:
            import highspy

            self.highs.addRow(lower, highspy.kHighsInf, len(cols), cols.astype(np.int32), vals)

    def solve(
        self, time_limit_s: float, start: FloatArray | None, gap: float
    ) -> tuple[str, FloatArray | None, float, float]:
        """Return (status, x, objective, dual bound)."""
        if self.backend == "cvxpy":
            return self._solve_cvxpy(time_limit_s, start, gap)
        return self._solve_highspy(time_limit_s, start, gap)

    def _solve_highspy(
        self, time_limit_s: float, start: FloatArray | None, gap: float
    ) -> tuple[str, FloatArray | None, float, float]:
        import highspy

        m = self.model
        if self.highs is None:
            with silenced_solver_stdout():
                h = highspy.Highs()
            h.setOptionValue("output_flag", False)
            h.setOptionValue("random_seed", 0)
            lp = highspy.HighsLp()
            csc = m.matrix.tocsc()
            lp.num_col_ = csc.shape[1]
            lp.num_row_ = csc.shape[0]
            lp.col_cost_ = m.c
            lp.col_lower_ = np.zeros(len(m.c))
            lp.col_upper_ = np.where(np.isfinite(m.col_hi), m.col_hi, highspy.kHighsInf)
            lp.row_lower_ = np.where(np.isfinite(m.row_lo), m.row_lo, -highspy.kHighsInf)
            lp.row_upper_ = np.where(np.isfinite(m.row_hi), m.row_hi, highspy.kHighsInf)
            lp.a_matrix_.format_ = highspy.MatrixFormat.kColwise
            lp.a_matrix_.start_ = csc.indptr.astype(np.int32)
            lp.a_matrix_.index_ = csc.indices.astype(np.int32)
            lp.a_matrix_.value_ = csc.data
            lp.integrality_ = [
                highspy.HighsVarType.kInteger if flag else highspy.HighsVarType.kContinuous
                for flag in m.integer
            ]
            h.passModel(lp)
            for cols, vals, lower in self.cut_rows:
                h.addRow(lower, highspy.kHighsInf, len(cols), cols.astype(np.int32), vals)
            self.highs = h
        h = self.highs
        h.setOptionValue("time_limit", max(float(time_limit_s), 0.01))
        h.setOptionValue("mip_rel_gap", gap)
        h.setOptionValue("mip_max_nodes", self.node_limit)
        if start is not None:
            sol = highspy.HighsSolution()
            sol.col_value = list(start)
            sol.value_valid = True
            h.setSolution(sol)
        with silenced_solver_stdout():
            h.run()
        status = h.modelStatusToString(h.getModelStatus())
        info = h.getInfo()
        solution = h.getSolution()
        has_x = info.primal_solution_status >= 2 or status == "Optimal"
        x = np.asarray(solution.col_value, dtype=float) if has_x else None
        bound = float(info.mip_dual_bound)
        return _status_name(status), x, float(info.objective_function_value), bound

    def _solve_cvxpy(
        self, time_limit_s: float, start: FloatArray | None, gap: float
    ) -> tuple[str, FloatArray | None, float, float]:
        import cvxpy as cp
        from scipy.sparse import csr_matrix, vstack

        m = self.model
        A = m.matrix
        lo, hi = m.row_lo, m.row_hi
        if self.cut_rows:
            extra = csr_matrix(
                (
                    np.concatenate([v for _, v, _ in self.cut_rows]),
                    (
                        np.concatenate(
                            [np.full(len(c), k) for k, (c, _, _) in enumerate(self.cut_rows)]
                        ),
                        np.concatenate([c for c, _, _ in self.cut_rows]),
                    ),
                ),
                shape=(len(self.cut_rows), A.shape[1]),
            )
            A = vstack([A, extra]).tocsr()
            lo = np.concatenate([lo, [r for _, _, r in self.cut_rows]])
            hi = np.concatenate([hi, np.inf * np.ones(len(self.cut_rows))])
        nz = m.n_arc_vars
        z = cp.Variable(nz, boolean=True)
        parts = [z]
        extra_var = None
        if len(m.c) > nz:
            extra_var = cp.Variable(len(m.c) - nz, nonneg=True)
            parts.append(extra_var)
        x = cp.hstack(parts) if len(parts) > 1 else z
        eq = np.isfinite(lo) & np.isfinite(hi) & (lo == hi)
        up = np.isfinite(hi) & ~eq
        down = np.isfinite(lo) & ~eq
        cons = []
        if eq.any():
            cons.append(A[eq] @ x == lo[eq])
        if up.any():
            cons.append(A[up] @ x <= hi[up])
        if down.any():
            cons.append(A[down] @ x >= lo[down])
        prob = cp.Problem(cp.Minimize(m.c @ x), cons)
        with silenced_solver_stdout():
            prob.solve(
                solver=cp.HIGHS,
                time_limit=max(float(time_limit_s), 0.01),
                mip_rel_gap=gap,
                mip_max_nodes=self.node_limit,
                random_seed=0,
            )
        stats = prob.solver_stats.extra_stats
        status = {
            "optimal": "optimal",
            "infeasible": "infeasible",
            "user_limit": "time_limit",
            "optimal_inaccurate": "time_limit",
        }.get(prob.status, prob.status)
        if z.value is None:
            return status, None, math.nan, -math.inf
        values = [np.asarray(z.value, dtype=float)]
        if extra_var is not None:
            values.append(np.atleast_1d(np.asarray(extra_var.value, dtype=float)))
        bound = float(getattr(stats, "mip_dual_bound", prob.value))
        return status, np.concatenate(values), float(prob.value), bound


def _status_name(highs_status: str) -> str:
    return {
        "Optimal": "optimal",
        "Infeasible": "infeasible",
        "Time limit reached": "time_limit",
        "Solution limit reached": "node_limit",
        "Primal infeasible or unbounded": "infeasible",
    }.get(highs_status, highs_status.lower().replace(" ", "_"))


# ----------------------------------------------------------------------------- tours


def _successors(model: _Model, x: FloatArray, d: int, n: int) -> dict[int, int]:
    n_arcs = len(model.tails)
    used = np.flatnonzero(x[d * n_arcs : (d + 1) * n_arcs] > 0.5)
    return {int(model.tails[a]): int(model.heads[a]) for a in used}


def split_cycles(succ: dict[int, int]) -> tuple[list[int], list[list[int]]]:
    """The depot tour (task nodes in order) and the subtours of one drone's solution."""
    tour: list[int] = []
    node = succ.get(0, 0)
    seen = {0}
    while node != 0 and node not in seen:
        tour.append(node)
        seen.add(node)
        node = succ.get(node, 0)
    subtours = []
    for start in sorted(succ):
        if start in seen:
            continue
        cycle = []
        node = start
        while node not in seen:
            cycle.append(node)
            seen.add(node)
            node = succ[node]
        subtours.append(cycle)
    return tour, subtours


def insert_subtour(
    weights: FloatArray, tour: list[int], cycle: list[int], twins: IntArray
) -> list[int]:
    """Cheapest insertion of ``cycle`` (opened at its best arc, either orientation) into
    the depot ``tour`` of one drone; returns the new tour."""
    seq = [0, *tour, 0]
    best: tuple[float, int, list[int]] | None = None
    for k in range(len(cycle)):
        path = cycle[k:] + cycle[:k]
        # Reversed: pylons visited backwards and every scan's direction flipped.
        backward = [int(twins[c]) if twins[c] >= 0 else c for c in reversed(path)]
        options = [path, backward]
        for p in options:
            inner = sum(weights[a, b] for a, b in pairwise(p))
            for pos in range(len(seq) - 1):
                a, b = seq[pos], seq[pos + 1]
                delta = weights[a, p[0]] + inner + weights[p[-1], b] - weights[a, b]
                if best is None or delta < best[0] - 1e-12:
                    best = (float(delta), pos, p)
    assert best is not None
    _, pos, p = best
    new = [*seq[: pos + 1], *p, *seq[pos + 1 :]]
    return new[1:-1]


def _repair(
    model: _Model, x: FloatArray, weights: FloatArray, twins: IntArray
) -> tuple[list[list[int]], list[list[list[int]]], int]:
    drones, size, _ = weights.shape
    tours, subs, count = [], [], 0
    for d in range(drones):
        tour, cycles = split_cycles(_successors(model, x, d, size - 1))
        subs.append(cycles)
        for cycle in cycles:
            tour = insert_subtour(weights[d], tour, cycle, twins)
            count += 1
        tours.append(tour)
    return tours, subs, count


def improve_tours(
    weights: FloatArray,
    tours: list[list[int]],
    twins: IntArray,
    objective: Objective,
    max_passes: int = 50,
) -> tuple[list[list[int]], int]:
    """Relocation local search: move one task (either direction) to its best position in
    any drone's tour while that lowers the objective. Returns (tours, moves made).

    Deterministic: tasks are tried in tour order, the first strict improvement is taken.
    """
    tours = [list(t) for t in tours]
    drones = len(tours)
    eps = _eps(drones)
    costs = [tour_cost(weights[d], t) for d, t in enumerate(tours)]

    def value(cs: list[float]) -> float:
        return sum(cs) if objective == "total" else max(cs) + eps * sum(cs)

    moves = 0
    for _ in range(max_passes):
        improved = False
        for src in range(drones):
            k = 0
            while k < len(tours[src]):
                seq = [0, *tours[src], 0]
                a, x, b = seq[k], seq[k + 1], seq[k + 2]
                gain = weights[src, a, x] + weights[src, x, b] - weights[src, a, b]
                current = value(costs)
                best: tuple[float, int, int, int] | None = None
                for dst in range(drones):
                    rest = tours[dst] if dst != src else tours[src][:k] + tours[src][k + 1 :]
                    s2 = np.array([0, *rest, 0])
                    base = costs[dst] - (gain if dst == src else 0.0)
                    for node in (x, int(twins[x])) if twins[x] >= 0 else (x,):
                        delta = weights[dst, s2[:-1], node] + weights[dst, node, s2[1:]]
                        delta = delta - weights[dst, s2[:-1], s2[1:]]
                        pos = int(np.argmin(delta))
                        trial = list(costs)
                        trial[src] = costs[src] - gain
                        trial[dst] = base + float(delta[pos])
                        v = value(trial)
                        if v < current - 1e-9 * max(1.0, abs(current)) and (
                            best is None or v < best[0]
                        ):
                            best = (v, dst, pos, node)
                if best is None:
                    k += 1
                    continue
                _, dst, pos, node = best
                del tours[src][k]
                costs[src] -= gain
                tours[dst].insert(pos, node)
                costs[dst] = tour_cost(weights[dst], tours[dst])
                costs[src] = tour_cost(weights[src], tours[src])
                moves += 1
                improved = True
        if not improved:
            break
    return tours, moves


def _encode(
    model: _Model, tours: list[list[int]], weights: FloatArray, objective: Objective
) -> FloatArray:
    """The solution vector of ``tours`` (a feasible incumbent for HiGHS)."""
    n_arcs = len(model.tails)
    index = {(int(a), int(b)): k for k, (a, b) in enumerate(zip(model.tails, model.heads))}
    x = np.zeros(len(model.c))
    for d, tour in enumerate(tours):
        seq = [0, *tour, 0]
        for a, b in pairwise(seq):
            x[d * n_arcs + index[(a, b)]] = 1.0
    if objective == "makespan":
        x[-1] = max(tour_cost(weights[d], t) for d, t in enumerate(tours))
    return x


def _known_tours(
    weights: FloatArray,
    node_task: IntArray,
    twins: IntArray,
    start_tours: Sequence[Sequence[int]] | None,
) -> list[list[int]]:
    from stlmission.allocation.heuristic import RoutingProblem, insertion_start

    if start_tours is not None:
        return [list(t) for t in start_tours]
    drones = weights.shape[0]
    problem = RoutingProblem(weights, node_task, twins, np.full(drones, math.inf), 1.0)
    return insertion_start(problem)


def solve_allocation(
    weights: FloatArray,
    node_task: IntArray,
    twins: IntArray,
    *,
    objective: Objective = "makespan",
    exact: bool = False,
    time_limit_s: float = 30.0,
    endurance_s: list[float | None] | None = None,
    deadline_s: float | None = None,
    backend: Backend = "highspy",
    improve: bool = True,
    start_tours: Sequence[Sequence[int]] | None = None,
) -> MilpOutcome:
    """Solve the allocation MILP on the weights ``(D, n+1, n+1)`` (see module docs).

    Parameters
    ----------
    weights
        :math:`w_{ij|d}` over local nodes (0 = drone ``d``'s depot).
    node_task
        (n,) task index of each task node 1..n.
    twins
        (n+1,) local index of the other direction of a scan node, -1 otherwise.
    objective, exact, time_limit_s
        See :func:`stlmission.allocation.allocate`. The time limit covers all rounds.
    endurance_s
        Per-drone tour-time limit, or None.
    deadline_s
        Tour-time limit of every drone under ``objective="total"`` (ignored for makespan,
        where it is implied by the schedule check).
    backend
        ``"highspy"`` builds the sparse model once and adds cuts in place; ``"cvxpy"``
        builds the same model through cvxpy (re-built every round).
    start_tours
        A known solution (every task once), passed to HiGHS as its first incumbent and
        returned when the solver finds nothing better within its limits. Without it, the
        makespan-aware insertion of :func:`~stlmission.allocation.heuristic.
        insertion_start` is used, so a time or node limit never means "no solution".

    Raises
    ------
    InfeasibleError
        HiGHS proved the model infeasible (endurance or deadline limits too tight).
    """
    from stlmission.errors import InfeasibleError

    began = time.perf_counter()
    weights = np.asarray(weights, dtype=float)
    drones = weights.shape[0]
    node_task = np.asarray(node_task, dtype=np.int64)
    twins = np.asarray(twins, dtype=np.int64)
    n_tasks = int(node_task.max()) + 1 if len(node_task) else 0
    endurance: list[float | None] = (
        list(endurance_s) if endurance_s is not None else [None] * drones
    )
    model = _build(weights, node_task, n_tasks, twins, objective, endurance, deadline_s, exact)
    solver = _Solver(model, backend)
    if objective == "makespan" and not exact:
        solver.node_limit = DEFAULT_MAKESPAN_NODES
    known = _known_tours(weights, node_task, twins, start_tours)
    start: FloatArray | None = _encode(model, known, weights, objective)
    cuts = solves = repaired_total = relocations = 0
    best_tours: list[list[int]] | None = known
    best_value = objective_of(weights, known, objective)
    status, model_obj, bound = "unknown", math.nan, -math.inf
    proven = False
    n_arcs = len(model.tails)
    task_nodes = [np.flatnonzero(node_task == t) + 1 for t in range(n_tasks)]
    # Exact mode: cut rounds at a loose gap are much cheaper; once a round has no
    # subtour, tighten the gap and continue until a tight round has none either.
    gap_now = MIP_REL_GAP if objective == "total" else DEFAULT_MAKESPAN_GAP
    if exact:
        gap_now = LOOSE_GAP
    while True:
        remaining = time_limit_s - (time.perf_counter() - began)
        status, x, model_obj, round_bound = solver.solve(remaining, start, gap_now)
        solves += 1
        # Every round's model relaxes the final one: its dual bound stays valid.
        if math.isfinite(round_bound):
            bound = max(bound, round_bound)
        if x is None:
            if status == "infeasible":
                raise InfeasibleError(
                    "no allocation satisfies the limits: a drone's tour would exceed its "
                    "endurance_s" + (" or the deadline horizon_s" if deadline_s else "")
                )
            # A limit hit before HiGHS found anything: the known tours stand.
            status = "time_limit" if status == "optimal" else status
            break
        tours, subs, repaired = _repair(model, x, weights, twins)
        if improve and not (exact and status == "optimal" and not any(subs)):
            tours, moved = improve_tours(weights, tours, twins, objective)
            relocations += moved
        value = objective_of(weights, tours, objective)
        if value < best_value - 1e-9:
            best_value, best_tours = value, tours
        n_sub = sum(len(s) for s in subs)
        if not exact:
            repaired_total = repaired
            proven = status == "optimal" and n_sub == 0
            break
        if n_sub == 0 and gap_now > MIP_REL_GAP:
            gap_now = MIP_REL_GAP
            start = _encode(model, tours, weights, objective)
            continue
        if n_sub == 0:
            proven = status == "optimal"
            best_value, best_tours = value, tours
            break
        if time.perf_counter() - began >= time_limit_s:
            repaired_total = repaired
            status = "time_limit"
            break
        seen_sets: set[frozenset[int]] = set()
        for cycles in subs:
            for cycle in cycles:
                task_set = frozenset(int(node_task[c - 1]) for c in cycle)
                if task_set in seen_sets:
                    continue
                seen_sets.add(task_set)
                local = np.concatenate([task_nodes[t] for t in sorted(task_set)])
                into = ~np.isin(model.tails, local) & np.isin(model.heads, local)
                for t in sorted(task_set):
                    # GSEC: entering task t needs an arc into S from outside:
                    # sum_{i not in S, j in S} z_ij|d - sum_{j in N(t)} sum_i z_ij|d >= 0.
                    coef = into.astype(float) - np.isin(model.heads, task_nodes[t])
                    arcs_used = np.flatnonzero(coef != 0)
                    for d in range(drones):
                        solver.add_cut(d * n_arcs + arcs_used, coef[arcs_used], 0.0)
                        cuts += 1
        # The best repaired tours satisfy every cut: a warm start for the next round.
        assert best_tours is not None
        start = _encode(model, best_tours, weights, objective)
    assert best_tours is not None
    if proven:
        bound = min(bound, best_value) if math.isfinite(bound) else best_value
    gap = (
        max(0.0, (best_value - bound) / max(abs(best_value), 1e-9))
        if math.isfinite(bound)
        else math.inf
    )
    return MilpOutcome(
        tours=tuple(tuple(t) for t in best_tours),
        status=status,
        proven_optimal=proven,
        objective_value=best_value,
        model_objective=model_obj,
        bound=bound,
        gap=gap,
        subtours_repaired=repaired_total,
        relocations=relocations,
        cuts_added=cuts,
        solves=solves,
        wall_s=time.perf_counter() - began,
    )
