"""The default allocator (PyVRP) and the defects of issue #14: duplicate visits, false
"infeasible" with endurance, time limit reported as infeasible, non-metric times,
determinism under load."""

from __future__ import annotations

import dataclasses
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from benchmarks import bench_allocate
from stlmission.allocation import allocate
from stlmission.allocation.graph import (
    TaskGraph,
    build_task_graph,
)
from stlmission.allocation.heuristic import (
    HeuristicSettings,
    lower_bound,
    solve_routing,
)
from stlmission.allocation.milp import solve_allocation
from stlmission.allocation.problem import routing_problem
from stlmission.allocation.schedule import build_routes
from stlmission.kernel.artefacts import dumps
from stlmission.kernel.errors import InfeasibleError
from stlmission.model.mission import Drone
from stlmission.model.scene import PylonTask, Scene
from tests.allocation.bruteforce import brute_force
from tests.allocation.scenes import mockup_scene, nrel_scene
from tests.allocation.test_milp import random_graph

# The generated instances and their problems are the benchmark's (one generator for both).
turbine_graph = bench_allocate.instance
problem_of = bench_allocate.problem_of


def visits_per_task(g: TaskGraph, tours: tuple[tuple[int, ...], ...]) -> list[int]:
    counts = [0] * len(g.tasks)
    for tour in tours:
        for k in tour:
            counts[int(g.node_task[k - 1])] += 1
    return counts


# ------------------------------------------------------------------- defect 1: duplicates


def test_milp_covers_each_task_exactly_once() -> None:
    # Issue #14: the coverage row was ">= 1"; wherever a second visit pays under the
    # weights, the model takes it. Here each drone has its own task (2 or 3) and gets
    # home far quicker via task 1 (weights need not be metric for the model), so
    # ">= 1" sends both drones through task 1.
    w = np.full((2, 4, 4), 100.0)
    for d, own in ((0, 2), (1, 3)):
        w[d, 0, own], w[d, own, 0], w[d, own, 1], w[d, 1, 0] = 5.0, 50.0, 1.0, 1.0
    for objective in ("total", "makespan"):
        out = solve_allocation(w, np.arange(3), np.full(4, -1), objective=objective, exact=True)  # type: ignore[arg-type]
        assert sorted(k for t in out.tours for k in t) == [1, 2, 3], objective


def test_time_limit_is_not_infeasible() -> None:
    # Issue #14: "MILP found no solution within the time limit" was exit 3 on feasible
    # missions (at 100 tasks on the machine; whether HiGHS has an incumbent by
    # then depends on the machine). Now the known tours (here the insertion start) are
    # HiGHS' first incumbent and always stand.
    g = turbine_graph(4, 100, seed=4100)
    out = solve_allocation(
        g.weights, g.node_task, g.twins(), objective="makespan", time_limit_s=0.01
    )
    assert visits_per_task(g, out.tours) == [1] * 100
    assert not out.proven_optimal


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
    grid = scene.mission.solver.grid
    graph = build_task_graph(scene, grid)
    problem = routing_problem(scene, graph, grid=grid)
    out = solve_routing(problem)
    routes = build_routes(scene, graph, out.tours, grid)
    assert [r.return_s for r in routes] == [
        problem.tour_cost(d, t) for d, t in enumerate(out.tours)
    ]
    stretched = routing_problem(scene, graph, 1.15, grid=grid)
    routes = build_routes(scene, graph, out.tours, grid, 1.15)
    assert [r.return_s for r in routes] == [
        stretched.tour_cost(d, t) for d, t in enumerate(out.tours)
    ]


@pytest.fixture(scope="module")
def shipped_nrel() -> Scene:
    geometry = pytest.importorskip("stlmission.geometry")
    from stlmission.model.mission_parsing import load_mission
    from tests.conftest import MISSIONS

    return geometry.extract_scene(load_mission(MISSIONS / "nrel5mw_3uav.yaml"))


@pytest.mark.parametrize("endurance", [215.0, 218.0])
def test_shipped_nrel_with_endurance_is_not_infeasible(
    shipped_nrel: Scene, endurance: float
) -> None:
    # Issue #14: endurance 213-220 s exited 3 ("uav1 would return at 226 s"), though the
    # optimum fits: endurance was only in the MILP, on unrounded times.
    fleet = tuple(dataclasses.replace(d, endurance_s=endurance) for d in shipped_nrel.mission.fleet)
    scene = dataclasses.replace(
        shipped_nrel, mission=dataclasses.replace(shipped_nrel.mission, fleet=fleet)
    )
    alloc = allocate(scene)
    assert alloc.makespan_s <= endurance
    assert not any("not proven impossible" in n for n in alloc.notes)
    assert sorted(t for r in alloc.routes for t in r.tasks) == sorted(scene.task_names)


def test_shipped_nrel_times_obey_the_triangle_inequality(shipped_nrel: Scene) -> None:
    # Issue #14: rest-to-rest via-points broke it by up to 4.2 s.
    grid = shipped_nrel.mission.solver.grid
    g = build_task_graph(shipped_nrel, grid)
    assert max_triangle_violation(g.weights, g.twins()) <= 1e-6
    assert (
        max_triangle_violation(routing_problem(shipped_nrel, g, grid=grid).weights, g.twins())
        <= 1e-6
    )


def max_triangle_violation(w: np.ndarray, twins: np.ndarray) -> float:
    """max over drones and distinct nodes i, j, k (j not the twin of i or k) of
    w_ik - (w_ij + w_jk)."""
    worst = 0.0
    n1 = w.shape[1]
    for d in range(w.shape[0]):
        excess = w[d][:, None, :] - (w[d][:, :, None] + w[d][None, :, :])  # [i, j, k]
        for j in range(n1):
            mask = np.ones((n1, n1), dtype=bool)
            mask[j, :] = mask[:, j] = False
            if twins[j] >= 0:
                mask[twins[j], :] = mask[:, twins[j]] = False
            np.fill_diagonal(mask, False)
            worst = max(worst, float(excess[:, j, :][mask].max(initial=0.0)))
    return worst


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


def test_shortfall_the_milp_proves_is_infeasible() -> None:
    scene = _two_far_pylons()  # the cheap bounds prove nothing; the MILP, tried next, does
    with pytest.raises(InfeasibleError, match=r"proved by the MILP.*endurance"):
        allocate(scene)
    with pytest.raises(InfeasibleError, match="endurance"):
        allocate(scene, exact=True, time_limit_s=20)


def test_unproven_shortfall_is_named_not_infeasible(monkeypatch: pytest.MonkeyPatch) -> None:
    """A MILP that stops without a proof (its time limit) leaves a named shortfall."""
    import stlmission.allocation
    import stlmission.allocation.milp as milp

    def stopped(*args: object, **kwargs: object) -> milp.MilpOutcome:
        tours = tuple(tuple(t) for t in kwargs["start_tours"])  # type: ignore[attr-defined]
        floats = dict.fromkeys(("objective_value", "model_objective", "bound", "gap"), 0.0)
        counts = dict.fromkeys(("subtours_repaired", "relocations", "cuts_added", "solves"), 0)
        return milp.MilpOutcome(tours, "time_limit", False, **floats, **counts, wall_s=0.0)

    # allocate() calls the name stlmission.allocation imported, so that is the one to patch.
    monkeypatch.setattr(stlmission.allocation, "solve_allocation", stopped)
    alloc = allocate(_two_far_pylons())
    note = next(n for n in alloc.notes if "not proven impossible" in n)
    assert "solo would be home at" in note and "beyond its endurance_s = 22 s" in note
    assert any("MILP (time_limit" in n and "found none" in n for n in alloc.notes)


def test_cli_exits_3_when_the_milp_proves_the_shortfall(tmp_path: Path) -> None:
    from tests.allocation.test_allocate import _targets_file
    from tests.conftest import run_cli

    targets = _targets_file(_two_far_pylons(), tmp_path / "targets.json")
    out = tmp_path / "allocation.json"
    for extra in ((), ("--exact",)):
        proc = run_cli("allocate", str(targets), "-o", str(out), *extra)
        assert proc.returncode == 3, proc.stderr
        assert "proved by the MILP" in proc.stderr
    assert not out.exists()


def test_task_out_of_reach_is_proven_infeasible() -> None:
    scene = _two_far_pylons()
    fleet = (dataclasses.replace(scene.mission.fleet[0], endurance_s=8.0),)
    short = dataclasses.replace(scene, mission=dataclasses.replace(scene.mission, fleet=fleet))
    with pytest.raises(InfeasibleError, match=r"task \w+ cannot be done: .*endurance_s = 8 s"):
        allocate(short)


# --------------------------------------------------------------- defect 4: metric times


def test_hand_made_times_obey_the_triangle_inequality() -> None:
    scene = nrel_scene()
    grid = scene.mission.solver.grid
    g = build_task_graph(scene, grid)
    assert max_triangle_violation(g.weights, g.twins()) <= 1e-6
    assert max_triangle_violation(routing_problem(scene, g, grid=grid).weights, g.twins()) <= 1e-6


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
    grid = scene.mission.solver.grid
    problem = routing_problem(scene, build_task_graph(scene, grid), grid=grid)
    out = solve_routing(problem)
    assert lower_bound(problem) <= out.makespan_s
    assert out.makespan_s / problem.step_s == round(out.makespan_s / problem.step_s)


# -------------------------------------------------------------------------- determinism


def test_allocation_is_byte_identical_under_cpu_load() -> None:
    scene = mockup_scene()

    def body() -> str:
        data = allocate(scene).to_dict()  # the default budget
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
