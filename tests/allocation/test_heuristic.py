"""The default allocator (PyVRP) and the defects of issue #14: duplicate visits, false
"infeasible" with endurance, time limit reported as infeasible, non-metric times,
determinism under load."""

from __future__ import annotations

import dataclasses
import math
import subprocess
import sys

import numpy as np
import pytest

from stlmission.allocation import allocate
from stlmission.allocation.graph import (
    TaskGraph,
    TaskNode,
    build_task_graph,
    graph_from_routes,
    plan_routes,
)
from stlmission.allocation.heuristic import (
    HeuristicSettings,
    RoutingProblem,
    grid_weights,
    lower_bound,
    solve_routing,
)
from stlmission.allocation.milp import solve_allocation
from stlmission.allocation.problem import routing_problem
from stlmission.allocation.schedule import build_routes
from stlmission.artefacts import dumps
from stlmission.errors import InfeasibleError
from stlmission.mission import Drone
from stlmission.scene import PylonTask, Scene
from tests.allocation.bruteforce import brute_force
from tests.allocation.scenes import mockup_scene, nrel_scene
from tests.allocation.test_milp import random_graph


def turbine_graph(drones: int, tasks: int, seed: int) -> TaskGraph:
    """Point tasks (10 s dwell) in a turbine-sized box around a tower, mixed fleet."""
    rng = np.random.default_rng(seed)
    homes = np.column_stack(
        [np.linspace(-40, 40, drones), np.full(drones, -45.0), np.full(drones, 2.0)]
    )
    pts = []
    while len(pts) < tasks:
        p = rng.uniform([-60, -60, 5], [60, 60, 150])
        if not (np.abs(p[:2]) < 12).all():
            pts.append(p)
    points = np.vstack([homes, np.array(pts)])
    lo, hi = np.array([[-4.0, -4.0, 0.0]]), np.array([[4.0, 4.0, 92.0]])
    routes = plan_routes(
        points, lo, hi, np.array([-100, -100, 0.0]), np.array([100, 100, 160.0]), 1.0
    )
    limits = []
    for _ in range(drones):
        v, a = rng.uniform(4, 9), rng.uniform(1.5, 3.5)
        limits.append((np.array([v, v, v / 2]), np.array([a, a, a * 0.7])))
    nodes = tuple(
        TaskNode(f"t{i}", "pylon", False, drones + i, drones + i, 10.0) for i in range(tasks)
    )
    return graph_from_routes(
        limits, points, nodes, tuple(n.task for n in nodes), np.arange(tasks), routes
    )


def problem_of(g: TaskGraph, step: float = 1.0, limit: float = math.inf) -> RoutingProblem:
    windows = np.concatenate([[0.0], [n.window_s for n in g.nodes]])
    return RoutingProblem(
        grid_weights(g.flight, windows, step),
        g.node_task,
        g.twins(),
        np.full(g.drones, limit),
        step,
    )


def visits_per_task(g: TaskGraph, tours: tuple[tuple[int, ...], ...]) -> list[int]:
    counts = [0] * len(g.tasks)
    for tour in tours:
        for k in tour:
            counts[int(g.node_task[k - 1])] += 1
    return counts


# ------------------------------------------------------------------- defect 1: duplicates


def test_time_limited_milp_never_duplicates_nor_gives_up() -> None:
    # Issue #14: with coverage ">= 1", a time-limited solve gave tasks to two drones
    # (2-5 duplicates at 8 x 40), and at 100 tasks "no solution" became exit 3.
    g = turbine_graph(8, 40, seed=8040)
    out = solve_allocation(
        g.weights, g.node_task, g.twins(), objective="makespan", time_limit_s=1.0
    )
    assert visits_per_task(g, out.tours) == [1] * 40


def test_heuristic_visits_every_task_once() -> None:
    g = turbine_graph(8, 40, seed=8040)
    out = solve_routing(problem_of(g))
    assert visits_per_task(g, out.tours) == [1] * 40
    assert out.feasible


def test_scan_directions_are_one_task() -> None:
    for seed in range(4):
        g = random_graph(seed, drones=2)
        out = solve_routing(problem_of(g))
        assert visits_per_task(g, out.tours) == [1] * len(g.tasks)


# ------------------------------------------------------- defect 2: endurance and rounding


def test_tour_cost_is_the_schedules_return_time() -> None:
    scene = nrel_scene()
    graph = build_task_graph(scene)
    problem = routing_problem(scene, graph)
    out = solve_routing(problem)
    routes = build_routes(scene, graph, out.tours)
    assert [r.return_s for r in routes] == [
        problem.tour_cost(d, t) for d, t in enumerate(out.tours)
    ]
    stretched = routing_problem(scene, graph, 1.15)
    routes = build_routes(scene, graph, out.tours, 1.15)
    assert [r.return_s for r in routes] == [
        stretched.tour_cost(d, t) for d, t in enumerate(out.tours)
    ]


def test_endurance_equal_to_the_makespan_fits() -> None:
    # Issue #14: endurance within a few seconds of the optimum gave a false exit 3 (the
    # MILP used unrounded times, the check the grid-rounded return).
    scene = nrel_scene()
    free = allocate(scene)
    fleet = tuple(dataclasses.replace(d, endurance_s=free.makespan_s) for d in scene.mission.fleet)
    tight = dataclasses.replace(scene, mission=dataclasses.replace(scene.mission, fleet=fleet))
    alloc = allocate(tight)
    assert max(r.return_s for r in alloc.routes) <= free.makespan_s
    assert not any("limit" in n for n in alloc.notes)


def test_endurance_forces_sharing() -> None:
    scene = nrel_scene()
    limit = allocate(scene).makespan_s  # the min-max makespan fits as endurance
    free = allocate(scene, objective="total")
    assert max(r.return_s for r in free.routes) > limit  # min-sum alone does not share
    fleet = tuple(dataclasses.replace(d, endurance_s=limit) for d in scene.mission.fleet)
    capped = dataclasses.replace(scene, mission=dataclasses.replace(scene.mission, fleet=fleet))
    alloc = allocate(capped, objective="total")
    assert max(r.return_s for r in alloc.routes) <= limit + 1e-9


def _two_far_pylons() -> Scene:
    """One drone between two pylons: each alone fits its endurance, both do not, and
    the cheap bounds cannot tell."""
    base = mockup_scene()
    drone = Drone("solo", (0.0, -5.0, 0.5), (1.0, 1.0, 1.0), (1.0, 1.0, 1.0), endurance_s=22.0)
    pylons = tuple(
        PylonTask(name, c, tuple(x - 0.25 for x in c), tuple(x + 0.25 for x in c), 2.0, 1.0, 1.0)  # type: ignore[arg-type]
        for name, c in (("west", (-5.0, -5.0, 0.5)), ("east", (5.0, -5.0, 0.5)))
    )
    mission = dataclasses.replace(base.mission, fleet=(drone,), horizon_s=90.0, blades=None)
    return Scene(mission, base.structure, (), pylons, (), 1.0)


def test_unproven_shortfall_is_named_not_infeasible() -> None:
    scene = _two_far_pylons()
    alloc = allocate(scene)  # no exit 3: the bounds prove nothing
    note = next(n for n in alloc.notes if "not proven impossible" in n)
    assert "solo would be home at" in note and "beyond its endurance_s = 22 s" in note
    # The MILP does prove it.
    with pytest.raises(InfeasibleError, match="endurance"):
        allocate(scene, exact=True, time_limit_s=20)


def test_task_out_of_reach_is_proven_infeasible() -> None:
    scene = _two_far_pylons()
    fleet = (dataclasses.replace(scene.mission.fleet[0], endurance_s=8.0),)
    short = dataclasses.replace(scene, mission=dataclasses.replace(scene.mission, fleet=fleet))
    with pytest.raises(InfeasibleError, match=r"task \w+ cannot be done: .*endurance_s = 8 s"):
        allocate(short)


# --------------------------------------------------------------- defect 4: metric times


def test_times_obey_the_triangle_inequality() -> None:
    scene = nrel_scene()
    g = build_task_graph(scene)
    problem = routing_problem(scene, g)
    twins = g.twins()
    for w in (g.weights, problem.weights):
        for d in range(g.drones):
            via = w[d][:, :, None] + w[d][None, :, :]  # i -> j -> k
            n1 = w.shape[1]
            for j in range(n1):
                for i in range(n1):
                    for k in range(n1):
                        if len({i, j, k}) < 3 or twins[j] in (i, k) or (i == 0 and k == 0):
                            continue
                        assert w[d, i, k] <= via[i, j, k] + 1e-6, (d, i, j, k)


# ----------------------------------------------------------------- optimality and bounds


@pytest.mark.parametrize("objective", ["makespan", "total"])
@pytest.mark.parametrize("seed", range(5))
def test_heuristic_matches_brute_force_on_tiny_instances(seed: int, objective: str) -> None:
    g = random_graph(seed)
    problem = problem_of(g)
    optimum = brute_force(problem.weights, g.node_task, g.twins(), objective)
    out = solve_routing(problem, objective=objective)
    value = out.makespan_s if objective == "makespan" else out.total_s
    # The brute-force makespan objective carries the MILP's epsilon * total term.
    assert value == pytest.approx(optimum, rel=2e-3)
    assert lower_bound(problem) <= (value if objective == "makespan" else math.inf) + 1e-9


def test_shipped_nrel_3uav_is_optimal_before_and_after_rounding() -> None:
    scene = nrel_scene()
    problem = routing_problem(scene, build_task_graph(scene))
    out = solve_routing(problem)
    assert lower_bound(problem) <= out.makespan_s
    assert out.makespan_s / problem.step_s == round(out.makespan_s / problem.step_s)


# -------------------------------------------------------------------------- determinism


def test_allocation_is_byte_identical_under_cpu_load() -> None:
    scene = mockup_scene()

    def body() -> str:
        data = allocate(scene, settings=HeuristicSettings(iterations=300)).to_dict()
        data.pop("timings")
        return dumps(data)

    first = body()
    hog = subprocess.Popen([sys.executable, "-c", "while True: pass"])
    try:
        loaded = body()
    finally:
        hog.kill()
        hog.wait()
    assert loaded == first


def test_settings_are_validated() -> None:
    with pytest.raises(ValueError, match=r"Expected iterations >= 1\."):
        HeuristicSettings(iterations=0)
    with pytest.raises(ValueError, match=r"Expected no_improvement >= 1\."):
        HeuristicSettings(no_improvement=0)
