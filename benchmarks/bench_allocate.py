"""Benchmark of the default allocator against plain PyVRP and the lower bound (not a test).

Every instance is the allocator's own routing problem (per-drone grid-rounded schedule
times with windows and scan ramps, own depots, both scan directions, limits): the
shipped NREL 5-MW missions (geometry extraction) and generated D x n instances (point
tasks with a 10 s dwell in a turbine-sized box around a tower, mixed fleet), each also
with an endurance variant (every drone's endurance = 1.03 x our makespan without it,
so a solution is known to exist). Columns:

* ours: :func:`stlmission.allocation.heuristic.solve_routing` with its default budget
  (deterministic), the makespan in seconds on the schedule's times (and the same tours'
  makespan before grid rounding), its wall and CPU time (medians of ``--repeats`` runs;
  the task graph is built once beforehand);
* peer: plain PyVRP with default parameters given ``--peer-seconds`` of *CPU* time
  (set-up included; CPU, not wall, so that a loaded machine does not starve it):
  min-max by bisection on a common shift-duration limit between 0 and its min-sum
  makespan, 8 runs warm-started from the best feasible one;
* lb: the combinatorial lower bound (``--exact`` adds the MILP's);
* dup: tasks visited more than once; fit: every drone within its limit.

    python -m benchmarks.bench_allocate            # shipped missions + 4x40 .. 10x100
    python -m benchmarks.bench_allocate --quick    # 3x13, 4x40, 8x40 only
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import statistics
import time

import numpy as np

from benchmarks.harness import MISSIONS, repeat, timed
from stlmission.allocation.graph import TaskGraph, TaskNode, graph_from_routes, plan_routes
from stlmission.allocation.heuristic import (
    RoutingProblem,
    _data,
    _to_ms,
    _tours_of,
    lower_bound,
    solve_routing,
)
from stlmission.allocation.milp import MilpOutcome, solve_allocation
from stlmission.allocation.milp_model import Objective
from stlmission.allocation.milp_solver import Backend
from stlmission.allocation.problem import graph_problem
from stlmission.maths.dynamics import Limits

WS_LO = np.array([-100.0, -100.0, 0.0])
WS_HI = np.array([100.0, 100.0, 160.0])
TOWER_LO = np.array([-4.0, -4.0, 0.0])
TOWER_HI = np.array([4.0, 4.0, 92.0])
ENDURANCE_FACTOR = 1.03


def instance(drones: int, tasks: int, seed: int) -> TaskGraph:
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
    routes = plan_routes(points, TOWER_LO[None], TOWER_HI[None], WS_LO, WS_HI, margin_m=1.0)
    limits = []
    for _ in range(drones):
        v = rng.uniform(4, 9)
        a = rng.uniform(1.5, 3.5)
        limits.append(Limits((v, v, v / 2), (a, a, a * 0.7)))
    nodes = tuple(
        TaskNode(f"t{i}", "pylon", False, drones + i, drones + i, 10.0) for i in range(tasks)
    )
    return graph_from_routes(
        limits, points, nodes, tuple(n.task for n in nodes), np.arange(tasks), routes
    )


def problem_of(graph: TaskGraph, step: float = 1.0, limit: float = math.inf) -> RoutingProblem:
    """The generated instance's routing problem, every drone with the same limit."""
    return graph_problem(graph, step, np.full(graph.drones, limit))


def shipped(name: str) -> tuple[TaskGraph, float, float]:
    from stlmission import geometry
    from stlmission.allocation.graph import build_task_graph
    from stlmission.model.mission_parsing import load_mission

    scene = geometry.extract_scene(load_mission(MISSIONS / name))
    mission = scene.mission
    grid = mission.solver.grid
    return build_task_graph(scene, grid), grid.segment_time_s, mission.horizon_s


class CpuTime:
    """PyVRP stopping criterion: this process's CPU time since creation."""

    def __init__(self, seconds: float) -> None:
        self.until = time.process_time() + seconds

    def __call__(self, best_cost: float) -> bool:
        return time.process_time() >= self.until


def pyvrp_peer(problem: RoutingProblem, seconds: float, runs: int = 8) -> float:
    """Plain PyVRP's makespan (see the module docs); inf when it finds nothing feasible."""
    from pyvrp import Route, Solution, solve

    drones = problem.drones
    each = seconds / runs

    def data(cap: float) -> object:
        return _data(problem, [_to_ms(min(cap, float(lim))) for lim in problem.limit_s])

    first = data(math.inf)
    result = solve(first, CpuTime(each), seed=0, display=False, collect_stats=False)
    if not result.is_feasible():
        return math.inf
    best = _tours_of(result.best, drones)
    high, low = max(problem.costs(best)), 0.0
    for _ in range(runs - 1):
        cap = problem.step_s * math.floor((low + high) / 2 / problem.step_s)
        d = data(cap)
        init = Solution(d, [Route(d, [k - 1 for k in t], v) for v, t in enumerate(best) if t])
        result = solve(
            d, CpuTime(each), seed=0, display=False, collect_stats=False, initial_solution=init
        )
        tours = _tours_of(result.best, drones)
        value = max(problem.costs(tours))
        if result.is_feasible() and value <= cap + 1e-9:
            best, high = tours, value
        else:
            low = cap
    return high


def duplicates(problem: RoutingProblem, tours: tuple[tuple[int, ...], ...]) -> int:
    counts = np.bincount(
        [int(problem.node_task[k - 1]) for t in tours for k in t], minlength=problem.n_tasks
    )
    return int((counts > 1).sum() + (counts == 0).sum())


def unrounded(graph: TaskGraph, tours: tuple[tuple[int, ...], ...]) -> float:
    from stlmission.allocation.milp_model import tour_cost

    return max(tour_cost(graph.weights[d], t) for d, t in enumerate(tours))


def milp_run(
    graph: TaskGraph,
    objective: Objective,
    exact: bool,
    limit: float,
    repeats: int,
    backend: Backend,
) -> tuple[float, MilpOutcome]:
    """The allocation MILP alone on ``graph``: median wall time of ``repeats`` solves and
    the last outcome (``benchmarks.bench``'s milp section)."""

    def solve() -> MilpOutcome:
        return solve_allocation(
            graph.weights,
            graph.node_task,
            graph.twins(),
            objective=objective,
            exact=exact,
            time_limit_s=limit,
            backend=backend,
        )

    out, wall = timed(solve, repeats)
    return wall, out


def row(name: str, graph: TaskGraph, problem: RoutingProblem, args: argparse.Namespace) -> float:
    runs = repeat(lambda: solve_routing(problem), args.repeats)
    out = runs[-1].value
    walls, cpus = [r.wall_s for r in runs], [r.cpu_s for r in runs]
    peer = pyvrp_peer(problem, args.peer_seconds)
    bound = lower_bound(problem)
    if args.exact:
        limits = [float(x) if math.isfinite(x) else None for x in problem.limit_s]
        milp = solve_allocation(
            problem.weights,
            problem.node_task,
            problem.twins,
            exact=True,
            time_limit_s=args.exact,
            endurance_s=limits,
            start_tours=out.tours,
        )
        bound = max(bound, milp.bound / (1 + 1e-3))
    bound = problem.step_s * math.ceil(bound / problem.step_s - 1e-6)
    ratio = out.makespan_s / peer if math.isfinite(peer) else math.nan
    gap = (out.makespan_s - bound) / out.makespan_s
    limit = float(problem.limit_s.min())
    print(
        f"{name:>22} {limit if math.isfinite(limit) else '-':>7} {out.makespan_s:8.1f} "
        f"{unrounded(graph, out.tours):9.1f} {statistics.median(walls):7.2f} "
        f"{statistics.median(cpus):6.2f} {peer:8.1f} "
        f"{ratio:7.3f} {bound:7.1f} {100 * gap:6.1f}% {duplicates(problem, out.tours):>4} "
        f"{'yes' if out.feasible else 'NO':>4}",
        flush=True,
    )
    return out.makespan_s


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="3x13, 4x40 and 8x40 only")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--peer-seconds", type=float, default=2.0)
    parser.add_argument("--exact", type=float, default=0.0, help="MILP bound, seconds")
    args = parser.parse_args()
    cases: list[tuple[str, TaskGraph, float, float]] = []
    for mission in ["nrel5mw_3uav.yaml"] + ([] if args.quick else ["nrel5mw_6uav_large.yaml"]):
        graph, step, horizon = shipped(mission)
        cases.append(
            (
                f"{mission.removesuffix('.yaml')} {graph.drones}x{len(graph.tasks)}",
                graph,
                step,
                horizon,
            )
        )
    sizes = [(4, 40), (8, 40)] + ([] if args.quick else [(4, 100), (10, 100)])
    for drones, tasks in sizes:
        cases.append(
            (f"{drones}x{tasks}", instance(drones, tasks, drones * 1000 + tasks), 1.0, math.inf)
        )
    header = (
        f"{'instance':>22} {'endur.':>7} {'ours':>8} {'unround.':>9} {'wall_s':>7} {'cpu_s':>6} "
        f"{'peer':>8} {'o/peer':>7} {'lb':>7} {'gap':>7} {'dup':>4} {'fit':>4}"
    )
    print(header)
    print("-" * len(header))
    for name, graph, step, horizon in cases:
        free = row(name, graph, problem_of(graph, step, horizon), args)
        endurance = step * math.ceil(ENDURANCE_FACTOR * free / step)
        row(
            name, graph, dataclasses.replace(problem_of(graph, step, min(horizon, endurance))), args
        )


if __name__ == "__main__":
    main()
