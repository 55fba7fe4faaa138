"""The allocation MILP's rows and columns, and the objective of given tours.

:func:`build_model` writes the model of :mod:`stlmission.allocation.milp` (flow
conservation, coverage, at most once, depots, endurance, deadline, makespan, and in
exact mode the depot GSEC) as one sparse matrix over the arc binaries ``z_ij|d`` (drone
by drone) and, under makespan, the column ``M``; :func:`subtour_cuts` gives the lazy
GSEC rows of subtours found in a solution; :func:`encode_tours` writes tours as a
solution vector.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from itertools import pairwise
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
Objective = Literal["makespan", "total"]


@dataclass(frozen=True, eq=False)
class MilpModel:
    """The MILP: arc tails/heads, per-drone arc costs ``(D, A)``, the objective ``c``,
    the sparse rows with their bounds, the column bounds and integrality."""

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
    return float(max(costs) + tie_break_weight(len(costs)) * sum(costs))


def tie_break_weight(drones: int) -> float:
    """Weight of the total in the makespan objective (ties between equal makespans)."""
    return 1e-3 / drones


def build_model(
    weights: FloatArray,
    node_task: IntArray,
    n_tasks: int,
    twins: IntArray,
    objective: Objective,
    endurance: list[float | None],
    deadline: float | None,
    depot_gsec: bool,
) -> MilpModel:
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
        c = np.concatenate([tie_break_weight(drones) * c, [1.0]])
    col_hi = np.ones(n_vars)
    integer = np.ones(n_vars, dtype=bool)
    if makespan:
        col_hi[-1] = math.inf
        integer[-1] = False
    return MilpModel(
        tails, heads, costs, c, matrix, np.array(lo), np.array(hi), col_hi, integer, drones * n_arcs
    )


def encode_tours(
    model: MilpModel, tours: list[list[int]], weights: FloatArray, objective: Objective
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


def subtour_cuts(
    model: MilpModel,
    subtours: list[list[list[int]]],
    node_task: IntArray,
    task_nodes: list[IntArray],
) -> list[tuple[IntArray, FloatArray]]:
    """The GSEC rows ``coef @ z_d[arcs] >= 0`` of the subtours found (one list of cycles
    per drone), over one drone's arc block.

    Each task set ``S`` is taken once, in the order the subtours come; it gives one row
    per task ``t`` of ``S``: entering ``t`` needs an arc into ``S`` from outside.
    """
    rows: list[tuple[IntArray, FloatArray]] = []
    seen_sets: set[frozenset[int]] = set()
    for cycles in subtours:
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
                rows.append((arcs_used, coef[arcs_used]))
    return rows
