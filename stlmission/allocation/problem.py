"""From a scene's task graph to the routing problem every allocator solves, and what is
provably impossible in it.

The routing problem's weights are the schedule's own times (flight rounded up to the
segment grid, stretch applied, windows added: :func:`~stlmission.allocation.heuristic.
grid_weights`), and each drone's limit is the smaller of its ``endurance_s`` and the
mission's ``horizon_s``. So construction, local search, the MILP and the stretch all see
exactly the return times :func:`~stlmission.allocation.schedule.build_routes` computes.

Proven infeasible (exit 3) is only what no allocation can fix: a task that no drone can
do on its own and be home within its limit, or a lower bound of the makespan beyond the
horizon. Anything else the allocator fails to fit is a *shortfall*: the best tours are
kept and :func:`shortfall_text` names the drones and by how much.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from stlmission.allocation.graph import TaskGraph
from stlmission.allocation.heuristic import RoutingProblem, grid_weights, lower_bound
from stlmission.kernel.errors import InfeasibleError
from stlmission.maths.dynamics import Grid
from stlmission.model.scene import Scene


def drone_limits(scene: Scene) -> np.ndarray:
    """Each drone's tour-time limit: min(endurance_s, horizon_s)."""
    horizon = scene.mission.horizon_s
    return np.asarray(
        [
            min(horizon, d.endurance_s) if d.endurance_s is not None else horizon
            for d in scene.mission.fleet
        ],
        dtype=float,
    )


def routing_problem(
    scene: Scene, graph: TaskGraph, stretch: float = 1.0, *, grid: Grid
) -> RoutingProblem:
    """The routing problem of ``scene`` on its schedule's times, rounded to the segments
    of ``grid`` (the grid the graph's windows were built on)."""
    return graph_problem(graph, grid.segment_time_s, drone_limits(scene), stretch)


def graph_problem(
    graph: TaskGraph, step_s: float, limits_s: np.ndarray, stretch: float = 1.0
) -> RoutingProblem:
    """The routing problem of a task graph on a ``step_s`` grid, with per-drone limits
    (also for graphs built without a scene: benchmarks, tests)."""
    windows = np.concatenate([[0.0], [node.window_s for node in graph.nodes]])
    return RoutingProblem(
        grid_weights(graph.flight, windows, step_s, stretch),
        np.asarray(graph.node_task, dtype=np.int64),
        graph.twins(),
        np.asarray(limits_s, dtype=float),
        step_s,
    )


def check_possible(scene: Scene, graph: TaskGraph, problem: RoutingProblem) -> None:
    """Raise InfeasibleError when the mission is provably infeasible (module docs)."""
    fleet = scene.mission.fleet
    w = problem.weights
    alone = w[:, 0, 1:] + w[:, 1:, 0]  # (D, n): each drone alone, there and back
    for t, nodes in enumerate(problem.task_nodes()):
        cols = [k - 1 for k in nodes]
        fits = alone[:, cols].min(axis=1) <= problem.limit_s + 1e-9
        if not fits.any():
            d = int(np.argmin(alone[:, cols].min(axis=1) - problem.limit_s))
            need = float(alone[d, cols].min())
            raise InfeasibleError(
                f"task {graph.tasks[t]} cannot be done: no drone can fly there, do it and "
                f"be home within its limit (best: {fleet[d].name}, {need:.1f} s needed, "
                f"{_limit_text(scene, d)}); lengthen horizon_s, allow more endurance_s or "
                "use faster drones"
            )
    bound = lower_bound(problem)
    horizon = scene.mission.horizon_s
    if bound > horizon + 1e-9:
        raise InfeasibleError(
            f"the fleet cannot do every task by horizon_s = {horizon:g} s: any allocation "
            f"takes at least {bound:.1f} s (lower bound); lengthen horizon_s or add drones"
        )


def _limit_text(scene: Scene, d: int) -> str:
    drone = scene.mission.fleet[d]
    horizon = scene.mission.horizon_s
    if drone.endurance_s is not None and drone.endurance_s < horizon:
        return f"endurance_s = {drone.endurance_s:g} s"
    return f"horizon_s = {horizon:g} s"


def shortfall_text(
    scene: Scene, problem: RoutingProblem, tours: Sequence[Sequence[int]]
) -> str | None:
    """'uav2 would be home at 226 s, 6 s beyond its endurance_s = 220 s; ...' or None."""
    costs = problem.costs(tours)
    parts = []
    for d, (cost, limit) in enumerate(zip(costs, problem.limit_s)):
        if cost > limit + 1e-9:
            parts.append(
                f"{scene.mission.fleet[d].name} would be home at {cost:.1f} s, "
                f"{cost - limit:.1f} s beyond its {_limit_text(scene, d)}"
            )
    return "; ".join(parts) or None


def makespan_bound_from_milp(bound: float, drones: int) -> float:
    r"""A makespan lower bound from a dual bound :math:`B` of the MILP's makespan objective
    :math:`M + \varepsilon \sum_d c_d` (:math:`\varepsilon = 10^{-3}/|\mathcal D|`):
    :math:`\sum_d c_d \le |\mathcal D| M` gives :math:`M \ge B / (1 + 10^{-3})`."""
    if not math.isfinite(bound):
        return -math.inf
    del drones  # epsilon * |D| = 1e-3 whatever the fleet size
    return bound / (1.0 + 1e-3)
