"""Brute-force optimum of tiny allocation instances (test oracle)."""

from __future__ import annotations

import itertools
import math
from itertools import pairwise

import numpy as np

from stlmission.allocation.milp_model import objective_of


def brute_force(
    weights: np.ndarray,
    node_task: np.ndarray,
    twins: np.ndarray,
    objective: str,
    limits: np.ndarray | None = None,
) -> float:
    """Minimum objective over every assignment of tasks to drones, order and direction
    (with ``limits``: over those where each drone's tour time is within its limit; inf
    when there is none)."""
    drones = weights.shape[0]
    n_tasks = int(node_task.max()) + 1
    options = [list(np.flatnonzero(node_task == t) + 1) for t in range(n_tasks)]
    best_tour: dict[tuple[int, frozenset[int]], float] = {}

    def cheapest(d: int, tasks: frozenset[int]) -> float:
        key = (d, tasks)
        if key in best_tour:
            return best_tour[key]
        best = math.inf
        for order in itertools.permutations(sorted(tasks)):
            for nodes in itertools.product(*(options[t] for t in order)):
                seq = [0, *nodes, 0]
                best = min(best, sum(weights[d, a, b] for a, b in pairwise(seq)))
        best_tour[key] = best
        return best

    best = math.inf
    for assign in itertools.product(range(drones), repeat=n_tasks):
        costs = [
            cheapest(d, frozenset(t for t in range(n_tasks) if assign[t] == d))
            for d in range(drones)
        ]
        if limits is not None and any(c > lim + 1e-9 for c, lim in zip(costs, limits)):
            continue
        value = sum(costs) if objective == "total" else max(costs) + 1e-3 / drones * sum(costs)
        best = min(best, value)
    return best


__all__ = ["brute_force", "objective_of"]
