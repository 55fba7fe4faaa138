r"""The remaining problem of a replan: its scene, and its re-allocation.

Steps 1-3 of :mod:`stlmission.replanning`: the scene without the done, dropped and lost
parts and with what the event added (:func:`remaining_scene`), the tasks a new obstacle
makes impossible (:func:`blocked_tasks`), and the re-allocation of the rest among the
drones still flying from their current states (:func:`allocate_remaining`), timed on
the segment grid from the replan start. The collision-free routes among the points of
the whole remaining problem are planned once per replan (:class:`RouteCache`) and read by
each of its re-allocations (the local attempts' sub-problems, then the whole).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from stlmission.allocation.graph import (
    TaskGraph,
    graph_from_routes,
    obstacle_boxes,
    scene_fleet_limits,
    scene_routes,
    segments_hit_boxes,
    task_points,
)
from stlmission.allocation.heuristic import RoutingProblem, grid_weights, solve_routing
from stlmission.allocation.schedule import Route, Visit, ceil_to_grid, timed_leg
from stlmission.kernel.errors import InfeasibleError
from stlmission.maths.dynamics import VELOCITY_STEP_FACTOR, Grid
from stlmission.model.events import Event, NewPylon, strictly_inside
from stlmission.model.labels import TaskWindow
from stlmission.model.scene import Obstacle, PylonTask, Scene

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class RemainingRoute:
    """A flying drone's re-allocated tour, times relative to the replan start."""

    drone: str
    route: Route
    available_s: float


def remaining_scene(scene: Scene, event: Event, drop: tuple[str, ...] = ()) -> Scene:
    """The scene of the remaining problem (see the module docs, step 1)."""
    mission = scene.mission
    lost = set(event.lost)
    gone = set(event.done_tasks) | set(drop)
    fleet = tuple(d for d in mission.fleet if d.name not in lost)
    if not fleet:
        raise InfeasibleError("every drone is lost: nothing can be replanned")
    mission = dataclasses.replace(mission, fleet=fleet, extra_clauses=())
    obstacles = scene.obstacles + tuple(
        Obstacle(o.name, "event", o.lo, o.hi) for o in event.obstacles
    )
    pylons = tuple(p for p in scene.pylons if p.name not in gone)
    pylons += tuple(_pylon_task(p, obstacles) for p in event.pylons if p.name not in gone)
    scans = tuple(s for s in scene.scans if s.name not in gone)
    return dataclasses.replace(
        scene, mission=mission, obstacles=obstacles, pylons=pylons, scans=scans
    )


def _pylon_task(p: NewPylon, obstacles: tuple[Obstacle, ...]) -> PylonTask:

    centre = np.asarray(p.centre_m)
    # The task's "standoff" is its clearance to the nearest obstacle box.
    gaps = [
        float(np.linalg.norm(np.maximum(np.maximum(np.asarray(o.lo) - centre, centre - o.hi), 0)))
        for o in obstacles
    ]
    clearance = min(gaps, default=1.0)
    return PylonTask(p.name, p.centre_m, p.lo(), p.hi(), p.dwell_s, max(clearance, 1e-6), clearance)


def remaining_segments(horizon_s: float, t0: float, grid: Grid) -> int:
    """Segments of the remaining horizon ``[t0, horizon_s]`` on ``grid`` (at least one)."""
    return max(1, math.ceil((horizon_s - t0) / grid.segment_time_s - 1e-9))


def routing_points(scene: Scene, event: Event) -> tuple[FloatArray, list[str]]:
    """The points of the remaining routing problem of ``scene``: each flying drone's
    current position (moved out of any obstacle box), the task end points, the homes."""
    fleet = scene.mission.fleet
    lo, hi = obstacle_boxes(scene)
    points: list[Any] = [
        _outside(np.asarray(event.states[d.name].position_m, dtype=float), lo, hi, scene.mission)
        for d in fleet
    ]
    found = task_points(scene, len(points))
    names = [f"current position of {d.name}" for d in fleet] + list(found.names)
    points += list(found.points) + [d.home_m for d in fleet]
    names += [f"home of {d.name}" for d in fleet]
    return np.asarray(points, dtype=float), names


def _plan_routes(scene: Scene, points: FloatArray, names: list[str]) -> Any:

    return scene_routes(scene, points, names)


class RouteCache:
    """Collision-free routes among the points of the whole remaining problem of one
    replan (:func:`routing_points` of its scene), planned once, on first use, and read
    by every re-allocation of that replan: the local attempts' sub-problems and the
    whole one (their points are among these; their obstacles are the same).

    A route read from here may pass by points that a sub-problem does not have (they
    are nodes of the visibility graph): it is collision-free all the same. A request
    with other obstacles or a point not planned here is planned on its own.
    """

    def __init__(self, scene: Scene, event: Event) -> None:
        self.scene = scene
        self.points, self.names = routing_points(scene, event)
        self._index = {tuple(p): i for i, p in reversed(list(enumerate(self.points.tolist())))}
        self._routes: Any = None
        self._failed = False

    def routes(self, scene: Scene, points: FloatArray, names: list[str]) -> Any:
        """``plan_routes`` of ``points`` among ``scene``'s obstacles (see the class docs)."""
        mine, theirs = self.scene.mission, scene.mission
        same = (
            scene.obstacles == self.scene.obstacles
            and theirs.workspace == mine.workspace
            and theirs.safety.obstacle_margin_m == mine.safety.obstacle_margin_m
        )
        at = [self._index.get(tuple(p)) for p in points.tolist()]
        if not same or self._failed or any(i is None for i in at):
            return _plan_routes(scene, points, names)
        if self._routes is None:
            try:
                self._routes = _plan_routes(self.scene, self.points, self.names)
            except InfeasibleError:  # e.g. a task point inside a new box: plan each alone
                self._failed = True
                return _plan_routes(scene, points, names)
        return tuple(tuple(self._routes[a][b] for b in at) for a in at)


class RemainingRouting:
    """Routes and weights of the remaining problem, built once; tasks can be dropped.
    Tours are timed on ``grid``'s segments from ``t0``; routes come from ``cache`` when
    given (:class:`RouteCache`)."""

    def __init__(
        self, scene: Scene, event: Event, t0: float, grid: Grid, cache: RouteCache | None = None
    ) -> None:

        self.scene = scene
        mission = scene.mission
        self.T = grid.segment_time_s
        self.fleet = mission.fleet
        D = len(self.fleet)
        delays = event.delays
        self.available = []
        for d in self.fleet:
            state = event.states[d.name]
            amax = d.limits.acceleration
            held = delays.get(d.name, 0.0)
            # A held drone is at rest; a moving one first has to brake.
            brake = (
                0.0
                if held
                else float(np.max(np.abs(state.velocity_mps) / (VELOCITY_STEP_FACTOR * amax)))
            )
            self.available.append(held + brake)
        found = task_points(scene, D)
        self.points, names = routing_points(scene, event)
        self.home_points = list(range(len(self.points) - D, len(self.points)))
        self.routes = (
            cache.routes(scene, self.points, names)
            if cache is not None
            else _plan_routes(scene, self.points, names)
        )
        self.nodes = found.nodes
        self.tasks = found.tasks
        self.node_task = np.asarray(found.node_task, dtype=np.int64)

    def graph(self, keep: set[str]) -> TaskGraph:
        """The task graph over the kept tasks (depot = current position)."""
        nodes = tuple(n for n in self.nodes if n.task in keep)
        tasks = tuple(t for t in self.tasks if t in keep)
        node_task = np.asarray([tasks.index(n.task) for n in nodes], dtype=np.int64)
        return graph_from_routes(
            scene_fleet_limits(self.scene), self.points, nodes, tasks, node_task, self.routes
        )

    def problem(
        self, graph: TaskGraph, limit_s: float | FloatArray, stretch: float = 1.0
    ) -> RoutingProblem:
        """The routing problem on the schedule's times of :meth:`route`: depot = the
        current position on the way out (after the hold or braking time), the home on
        the way back; staying idle still means flying home."""
        flight = graph.flight.copy()
        for d in range(len(self.fleet)):
            h = self.home_points[d]
            for k, node in enumerate(graph.nodes, start=1):
                flight[d, k, 0] = graph.point_times[d, node.exit, h] + graph.ramps[d, k]
            flight[d, 0, 0] = graph.point_times[d, d, h]
        windows = np.concatenate([[0.0], [node.window_s for node in graph.nodes]])
        return RoutingProblem(
            grid_weights(flight, windows, self.T, stretch, self.available),
            np.asarray(graph.node_task, dtype=np.int64),
            graph.twins(),
            np.broadcast_to(np.asarray(limit_s, dtype=float), (len(self.fleet),)).copy(),
            self.T,
        )

    def route(self, graph: TaskGraph, d: int, tour: tuple[int, ...], stretch: float) -> Route:
        """Time drone ``d``'s tour from the replan start (relative seconds)."""
        drone = self.fleet[d]
        vmax, amax = drone.limits.velocity, drone.limits.acceleration
        t, exit_point, prev = self.available[d], d, 0
        visits, legs = [], []
        for local in tour:
            node = graph.nodes[local - 1]
            leg = timed_leg(
                graph,
                exit_point,
                node.entry,
                t,
                vmax,
                amax,
                stretch,
                float(graph.ramps[d, prev]),
                float(graph.ramps[d, local]),
                d,
            )
            start = ceil_to_grid(leg.arrive_s, self.T)
            visits.append(
                Visit(
                    node.task, node.kind, node.reversed, leg.arrive_s, start, start + node.window_s
                )
            )
            legs.append(leg)
            t, exit_point, prev = start + node.window_s, node.exit, local
        leg = timed_leg(
            graph,
            exit_point,
            self.home_points[d],
            t,
            vmax,
            amax,
            stretch,
            float(graph.ramps[d, prev]),
            0.0,
            d,
        )
        legs.append(leg)
        flight = float(sum(x.flight_s for x in legs))
        return Route(
            drone.name, tuple(visits), tuple(legs), ceil_to_grid(leg.arrive_s, self.T), flight
        )


def _outside(p: FloatArray, lo: FloatArray, hi: FloatArray, mission: Any) -> FloatArray:
    """``p``, moved just out of any obstacle box it is in (for routing only)."""
    delta = 0.2 * mission.safety.obstacle_margin_m + 1e-6
    for _ in range(4):
        if not len(lo):
            break
        inside = np.flatnonzero(((p > lo) & (p < hi)).all(axis=1))
        if not len(inside):
            break
        q = inside[0]
        gaps = np.concatenate([p - lo[q], hi[q] - p])
        j = int(np.argmin(gaps))
        p = p.copy()
        p[j % 3] = lo[q][j % 3] - delta if j < 3 else hi[q][j % 3] + delta
    return p


@dataclass(frozen=True, eq=False)
class RemainingAllocation:
    """The re-allocation: routes (times relative to the replan start), the tasks that
    cannot be done and why, and what is needed to re-time the tours."""

    routes: tuple[RemainingRoute, ...]
    impossible: dict[str, str]
    tours: tuple[tuple[int, ...], ...]
    graph: TaskGraph
    remaining: RemainingRouting


def allocate_remaining(
    scene: Scene,
    event: Event,
    grid: Grid,
    previous: tuple[TaskWindow, ...] = (),
    cache: RouteCache | None = None,
    complete: bool = False,
) -> RemainingAllocation:
    """Re-allocate the remaining tasks (module docs, steps 2 and 3), timed on ``grid``.

    ``previous`` are the old plan's windows: each drone's remaining tasks in their old
    order (and direction) seed its tour; ``cache`` holds the replan's routes. With
    ``complete`` (a local attempt, which is of use only if every task fits) the
    allocation stops at the first task it would drop, naming it in ``impossible``.
    """
    mission = scene.mission
    t0 = event.time_s
    rem = RemainingRouting(scene, event, t0, grid, cache)
    # Home by the final hold, and by its endurance (from the mission start) if sooner.
    deadlines = np.asarray(
        [
            min(mission.horizon_s - mission.home_hold_s, math.inf if e is None else e)
            for e in (d.endurance_s for d in rem.fleet)
        ]
    )
    limit = deadlines - t0
    impossible: dict[str, str] = {}
    keep = set(rem.tasks)
    D = len(rem.fleet)
    # Tasks that no drone can do on its own and still be home in time.
    graph = rem.graph(keep)
    problem = rem.problem(graph, limit)
    w = problem.weights
    # Per task: the least excess over a drone's limit of doing it alone, and that drone.
    need: dict[str, tuple[float, int]] = {}
    for k, node in enumerate(graph.nodes, start=1):
        for d in range(D):
            alone = float(w[d, 0, k] + w[d, k, 0])
            old = need.get(node.task)
            if old is None or alone - limit[d] < old[0] - limit[old[1]]:
                need[node.task] = (alone, d)
    for task, (alone, d) in need.items():
        if alone > limit[d] + 1e-9:
            keep.discard(task)
            impossible[task] = (
                f"no drone can do it and be home by its deadline (best: {rem.fleet[d].name}, "
                f"home by {deadlines[d]:g} s, needs {alone:.1f} s from t = {t0:g} s, "
                f"{limit[d]:.1f} s left)"
            )
            if complete:
                break
    tours: tuple[tuple[int, ...], ...] = ()
    routes: list[Route] = []
    while not (complete and impossible):
        graph = rem.graph(keep)
        problem = rem.problem(graph, limit)
        nodes_of: dict[str, tuple[int, ...]] = {}
        for k, node in enumerate(graph.nodes, start=1):
            nodes_of[node.task] = (*nodes_of.get(node.task, ()), k)
        seeds = []
        for drone in rem.fleet:
            seed = []
            for window in sorted(previous, key=lambda x: x.start_s):
                if window.drone != drone.name or window.task not in nodes_of:
                    continue
                for k in nodes_of[window.task]:
                    if graph.nodes[k - 1].reversed == window.reversed:
                        seed.append(k)
            seeds.append(tuple(seed))
        # The allocator of `stlmission allocate`, from the old plan's remaining order.
        tours = solve_routing(problem, start=seeds).tours
        routes = [rem.route(graph, d, tours[d], 1.0) for d in range(D)]
        late = [d for d in range(D) if routes[d].return_s > limit[d] + 1e-9]
        if not late:
            break
        d = max(late, key=lambda i: (routes[i].return_s - limit[i], -i))
        # Drop the task whose removal brings this drone home earliest.
        best_task, best_return = "", math.inf
        for k in range(len(tours[d])):
            shorter = tours[d][:k] + tours[d][k + 1 :]
            back = problem.tour_cost(d, shorter)
            if back < best_return:
                best_task, best_return = graph.nodes[tours[d][k] - 1].task, back
        keep.discard(best_task)
        impossible[best_task] = (
            f"the drones still flying cannot fit it in the time left ({rem.fleet[d].name} "
            f"would be home at {t0 + routes[d].return_s:.1f} s, after {deadlines[d]:g} s)"
        )
        if complete:
            break
    out = tuple(
        RemainingRoute(rem.fleet[d].name, r, rem.available[d]) for d, r in enumerate(routes)
    )
    return RemainingAllocation(out, impossible, tuple(tours), graph, rem)


def blocked_tasks(scene: Scene, event: Event) -> dict[str, str]:
    """Tasks a new obstacle makes impossible: a pylon target's centre inside it, or a
    scan line passing through it (a box merely grazing the tolerance tube around the
    line may leave the scan feasible with a smaller margin; the optimiser decides)."""
    out: dict[str, str] = {}
    done = set(event.done_tasks)
    targets = [(p.name, p.centre_m) for p in scene.pylons]
    targets += [(p.name, p.centre_m) for p in event.pylons]
    for o in event.obstacles:
        for name, centre in targets:
            if name not in done and name not in out and strictly_inside(centre, o.lo, o.hi):
                out[name] = f"its target is inside the new obstacle {o.name}"
        for scan in scene.scans:
            if scan.name in done or scan.name in out:
                continue
            a, b = np.asarray([scan.start_m]), np.asarray([scan.end_m])
            if segments_hit_boxes(a, b, np.asarray([o.lo]), np.asarray([o.hi]))[0]:
                out[scan.name] = f"its scan line passes through the new obstacle {o.name}"
    return out


def stretched_routes(allocation: RemainingAllocation, stretch: float) -> tuple[RemainingRoute, ...]:
    """The re-allocated tours re-timed with every flight time multiplied by ``stretch``."""
    return tuple(
        RemainingRoute(
            r.drone,
            allocation.remaining.route(allocation.graph, d, allocation.tours[d], stretch),
            r.available_s,
        )
        for d, r in enumerate(allocation.routes)
    )
