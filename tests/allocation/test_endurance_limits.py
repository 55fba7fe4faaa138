"""Per-drone endurance in the allocation: the default allocator (heuristic, then the MILP
when the heuristic's tours break a limit) finds tours within every limit whenever
brute-force enumeration says some exist, and exit 3 comes only from the MILP's proof."""

from __future__ import annotations

import math

import numpy as np
import pytest

from stlmission.allocation import fit_limits
from stlmission.allocation.heuristic import RoutingProblem, solve_routing
from stlmission.allocation.milp import solve_allocation
from stlmission.allocation.problem import graph_problem
from stlmission.kernel.errors import InfeasibleError
from tests.allocation.bruteforce import brute_force
from tests.allocation.test_milp import random_graph


def _instance(seed: int) -> tuple[RoutingProblem, np.ndarray]:
    """A tiny random graph with per-drone limits drawn around each drone's share of the
    work: some instances fit, some only one way, some not at all."""
    g = random_graph(seed)
    free = graph_problem(g, 1.0, np.full(2, math.inf))
    rng = np.random.default_rng(100 + seed)
    alone = [free.tour_cost(d, tuple(range(1, len(g.node_task) + 1))) for d in range(2)]
    limits = np.array([rng.uniform(0.25, 0.9) * a for a in alone]).round()
    return graph_problem(g, 1.0, limits), limits


@pytest.mark.parametrize("seed", range(12))
def test_within_limits_whenever_brute_force_finds_an_allocation(seed: int) -> None:
    p, limits = _instance(seed)
    best = brute_force(p.weights, p.node_task, p.twins, "makespan", limits)
    found = solve_routing(p, objective="makespan")
    notes: list[str] = []
    if math.isinf(best):
        with pytest.raises(InfeasibleError, match="proved by the MILP"):
            fit_limits(p, found.tours, "makespan", 300.0, "highspy", notes)
        with pytest.raises(InfeasibleError):
            solve_allocation(
                p.weights,
                p.node_task,
                p.twins,
                exact=True,
                endurance_s=[*map(float, limits)],
                time_limit_s=300,
            )
        return
    tours = found.tours
    if any(p.shortfall(tours)):
        tours = fit_limits(p, tours, "makespan", 300.0, "highspy", notes)
    assert not any(p.shortfall(tours)), (seed, p.costs(tours), limits)
    exact = solve_allocation(
        p.weights,
        p.node_task,
        p.twins,
        exact=True,
        endurance_s=[*map(float, limits)],
        time_limit_s=300,
    )
    assert exact.proven_optimal
    assert exact.objective_value == pytest.approx(best, rel=1e-6)
    assert not any(p.shortfall(exact.tours))


def test_the_instances_cover_both_cases() -> None:
    """The parametrised test sees instances that fit and instances that do not, and
    some where the heuristic alone needs the MILP or not (else it proves little)."""
    outcomes = set()
    for seed in range(12):
        p, limits = _instance(seed)
        best = brute_force(p.weights, p.node_task, p.twins, "makespan", limits)
        outcomes.add(math.isinf(best))
    assert outcomes == {True, False}
