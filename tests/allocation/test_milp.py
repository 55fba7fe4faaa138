"""The allocation MILP against brute-force enumeration on tiny instances."""

from __future__ import annotations

import numpy as np
import pytest

from stlmission.allocation.graph import TaskGraph, TaskNode, graph_from_routes
from stlmission.allocation.milp import solve_allocation
from stlmission.allocation.milp_model import objective_of
from stlmission.allocation.milp_tours import split_cycles
from stlmission.maths.dynamics import Limits
from tests.allocation.bruteforce import brute_force

LIMITS = [Limits((2.0, 2.0, 1.0), (1.0, 1.0, 1.0)), Limits((1.0, 1.0, 0.5), (0.5, 0.5, 0.5))]


def random_graph(seed: int, drones: int = 2, max_tasks: int = 6) -> TaskGraph:
    rng = np.random.default_rng(seed)
    n_pylons = int(rng.integers(1, 4))
    n_scans = int(rng.integers(0, min(3, max_tasks - n_pylons) + 1))
    points = list(rng.uniform(-10, 10, (drones, 3)))
    nodes, tasks, node_task = [], [], []
    for i in range(n_pylons):
        points.append(rng.uniform(-10, 10, 3))
        k = len(points) - 1
        nodes.append(TaskNode(f"p{i}", "pylon", False, k, k, float(rng.integers(1, 5))))
        node_task.append(len(tasks))
        tasks.append(f"p{i}")
    for i in range(n_scans):
        points += [rng.uniform(-10, 10, 3), rng.uniform(-10, 10, 3)]
        s, e = len(points) - 2, len(points) - 1
        w = float(rng.integers(3, 8))
        nodes += [
            TaskNode(f"s{i}", "scan", False, s, e, w),
            TaskNode(f"s{i}", "scan", True, e, s, w),
        ]
        node_task += [len(tasks)] * 2
        tasks.append(f"s{i}")
    pts = np.array(points)
    straight = tuple(tuple(np.zeros((0, 3)) for _ in pts) for _ in pts)
    return graph_from_routes(
        LIMITS[:drones], pts, tuple(nodes), tuple(tasks), np.array(node_task), straight
    )


@pytest.mark.parametrize("objective", ["total", "makespan"])
@pytest.mark.parametrize("seed", range(5))
def test_exact_matches_brute_force_and_default_is_bounded(seed: int, objective: str) -> None:
    g = random_graph(seed)
    optimum = brute_force(g.weights, g.node_task, g.twins(), objective)
    exact = solve_allocation(g.weights, g.node_task, g.twins(), objective=objective, exact=True)
    assert exact.proven_optimal
    assert exact.objective_value == pytest.approx(optimum, rel=1e-6)
    default = solve_allocation(g.weights, g.node_task, g.twins(), objective=objective)
    assert default.objective_value >= optimum - 1e-6
    assert default.bound <= optimum + 1e-6
    assert default.bound <= default.objective_value + 1e-9
    # Objective values are those of the returned tours.
    for out in (exact, default):
        assert out.objective_value == pytest.approx(objective_of(g.weights, out.tours, objective))


@pytest.mark.parametrize("objective", ["total", "makespan"])
def test_cvxpy_backend_agrees(objective: str) -> None:
    g = random_graph(7)
    optimum = brute_force(g.weights, g.node_task, g.twins(), objective)
    out = solve_allocation(
        g.weights, g.node_task, g.twins(), objective=objective, exact=True, backend="cvxpy"
    )
    assert out.objective_value == pytest.approx(optimum, rel=1e-6)


def test_single_drone_brute_force() -> None:
    g = random_graph(3, drones=1)
    optimum = brute_force(g.weights, g.node_task, g.twins(), "total")
    out = solve_allocation(g.weights, g.node_task, g.twins(), objective="total", exact=True)
    assert out.objective_value == pytest.approx(optimum, rel=1e-6)


def test_every_task_covered_once_per_tour() -> None:
    for seed in range(5):
        g = random_graph(seed)
        out = solve_allocation(g.weights, g.node_task, g.twins(), objective="makespan")
        covered = [int(g.node_task[k - 1]) for tour in out.tours for k in tour]
        assert sorted(set(covered)) == list(range(len(g.tasks)))


def test_split_cycles() -> None:
    tour, subs = split_cycles({0: 3, 3: 1, 1: 0, 2: 4, 4: 2})
    assert tour == [3, 1]
    assert subs == [[2, 4]]
    tour, subs = split_cycles({0: 0, 5: 6, 6: 5})
    assert tour == [] and subs == [[5, 6]]


def test_endurance_too_short_is_infeasible() -> None:
    from stlmission.kernel.errors import InfeasibleError

    g = random_graph(1)
    with pytest.raises(InfeasibleError, match="endurance"):
        solve_allocation(
            g.weights, g.node_task, g.twins(), objective="total", endurance_s=[1.0, 1.0]
        )


def test_endurance_shifts_work() -> None:
    g = random_graph(2)
    free = solve_allocation(g.weights, g.node_task, g.twins(), objective="total", exact=True)
    costs = [objective_of(g.weights[d : d + 1], (t,), "total") for d, t in enumerate(free.tours)]
    busiest = int(np.argmax(costs))
    limit: list[float | None] = [None, None]
    limit[busiest] = 0.8 * costs[busiest]
    capped = solve_allocation(
        g.weights, g.node_task, g.twins(), objective="total", exact=True, endurance_s=limit
    )
    new = objective_of(g.weights[busiest : busiest + 1], (capped.tours[busiest],), "total")
    assert new <= 0.8 * costs[busiest] + 1e-6
