"""Tours from a MILP solution: reading them, repairing subtours, improving by relocation.

See :mod:`stlmission.allocation.milp` for the repair (cheapest insertion of each subtour
into its drone's depot tour) and the relocation local search.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from itertools import pairwise

import numpy as np

from stlmission.allocation.heuristic import RoutingProblem, insertion_start
from stlmission.allocation.milp_model import (
    FloatArray,
    IntArray,
    MilpModel,
    Objective,
    tie_break_weight,
    tour_cost,
)


def _successors(model: MilpModel, x: FloatArray, d: int, n: int) -> dict[int, int]:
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


def repair_tours(
    model: MilpModel, x: FloatArray, weights: FloatArray, twins: IntArray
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
    eps = tie_break_weight(drones)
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


def known_tours(
    weights: FloatArray,
    node_task: IntArray,
    twins: IntArray,
    start_tours: Sequence[Sequence[int]] | None,
) -> list[list[int]]:

    if start_tours is not None:
        return [list(t) for t in start_tours]
    drones = weights.shape[0]
    problem = RoutingProblem(weights, node_task, twins, np.full(drones, math.inf), 1.0)
    return insertion_start(problem)
