r"""The task graph: nodes, collision-free routes and per-drone edge weights.

Nodes
-----
Per drone :math:`d` the graph has its depot :math:`o_d` (the drone's home) and every
task node: one per pylon target (entry = exit = the target centre) and *two* per blade
scan, one per sweep direction (forward: enter at ``start_m``, leave at ``end_m``;
reversed: the other way round). Covering a scan means entering either of its nodes.

Each task node has a *window* :math:`W_j`, the time the drone spends on it, rounded up to
the segment grid :math:`T` because the optimiser only places waypoints on that grid:

.. math::

    W_j = T \lceil \max(\text{dwell}_j,\; L_j / v^{scan}_{max}) / T \rceil

(:math:`L_j` the scan length; for pylons the second term is 0). The depot's window is 0.

Edge weights
------------
:math:`w_{ij|d} = \tau_d(\text{exit}_i \to \text{entry}_j) + W_j`, where
:math:`\tau_d` is drone :math:`d`'s flight time along the collision-free route between the
two points. A route is the straight segment when it crosses no obstacle box, otherwise a
shortest path in a 3-D visibility graph (below). Its time is the sum of
:func:`stlmission.maths.dynamics.leg_time_s` over its straight pieces, i.e. rest-to-rest at
every via-point, along each piece's direction with the per-axis limits turned into
directional ones. This is deliberately conservative at bends: the initial-guess LP must
then be able to follow the schedule with the exact limits, and a realistic estimate of a
smooth corner would need the turn geometry for little gain. ``leg_time_s`` itself uses
the *waypoint-level* acceleration (:data:`~stlmission.maths.dynamics.VELOCITY_STEP_FACTOR`
times :math:`a_{max}`), so it is an achievable duration for the primitives, not the
optimistic lower bound ``rest_to_rest_time_s``.

Metric times. Rest-to-rest timing at via-points breaks the triangle inequality (up to
4 s on a turbine): flying to another task's point, stopping there and going on can be
quicker than the direct route with its bends. So :math:`\tau_d` is then replaced by the
*shortest path over the points* (Floyd–Warshall per drone on the route times), and that
drone's route becomes the chain of routes through the intermediate points (each a
via-point at rest, so the schedule's timing of the polyline is exactly the shortest-path
time, and every piece is collision-free). The resulting :math:`\tau_d` obey the
triangle inequality; the task weights then too, up to a scan's sweep being timed as a
window rather than a rest-to-rest flight.

Routing around the structure
----------------------------
Obstacle boxes are already inflated by the mission's obstacle margin. A segment
collides when it meets the *open* interior of a box (vectorised slab test, so segments
that only graze a face are free). The visibility graph's nodes are the corners of every
box inflated a little further, by :math:`\delta` = 10 % of the obstacle margin, plus
points spaced along the boxes' edges (shortest paths among polyhedra in 3-D bend on
edges, not only at vertices; sampled edges make the graph a good approximation), minus
the nodes that fall inside a box or outside the workspace. Its edges are the node pairs
whose segment is collision-free, weighted by length. Dijkstra gives the shortest route,
which is then shortcut greedily (jump to the farthest collision-free node), leaving
only the via-points where the route really bends. Because every node sits
:math:`\delta` outside the boxes, routes clear the obstacles by construction.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from itertools import pairwise
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from stlmission.kernel._types import FloatArray
from stlmission.kernel.errors import InfeasibleError
from stlmission.maths.dynamics import VELOCITY_STEP_FACTOR, Grid, Limits
from stlmission.model.scene import Scene

TaskKind = Literal["pylon", "scan"]

#: Extra inflation of the obstacle boxes for the visibility-graph nodes, as a fraction
#: of the mission's obstacle margin.
ROUTE_INFLATION = 0.1
#: Target spacing of the nodes sampled along box edges, as a fraction of the workspace
#: diagonal, and the most pieces an edge is cut into.
EDGE_SPACING = 0.05
MAX_EDGE_PIECES = 6


@dataclass(frozen=True)
class TaskNode:
    """One directed visit: enter at ``entry`` (point index), leave at ``exit``."""

    task: str
    kind: TaskKind
    reversed: bool
    entry: int
    exit: int
    window_s: float


@dataclass(frozen=True, eq=False)
class TaskGraph:
    """Everything the MILP and the scheduler need about the scene.

    Attributes
    ----------
    points
        (P, 3) route end points: the drones' homes first (point ``d`` is drone ``d``'s
        home), then pylon centres, then each scan's start and end.
    nodes
        The task nodes, in the order of the MILP's local node indices 1..n (index 0 is
        each drone's own depot).
    tasks
        Task names; ``node_task[k]`` is the index in ``tasks`` of node ``k``.
    routes
        ``routes[a][b]`` is the (m, 3) array of via-points from point ``a`` to ``b``
        (empty for a straight leg).
    point_times
        (D, P, P) flight time of drone ``d`` from point ``a`` to ``b`` along its route
        (shortest paths over the points: a metric).
    shortcuts
        Per drone, ``{(a, b): via-points}`` where its route from ``a`` to ``b`` is a chain
        through other points (the metric closure), overriding ``routes[a][b]``.
    weights
        (D, n+1, n+1) edge weights :math:`w_{ij|d}` over the local nodes (0 = depot);
        ``weights[d, 0, 0] = 0`` is the "stay home" self-loop.
    flight
        (D, n+1, n+1) the flight-time part of ``weights`` (route time plus ramps).
    ramps
        (D, n+1) time drone ``d`` needs to reach a scan's sweep velocity from rest
        (and back), added to the flight into and out of the scan; 0 for pylons/depot.
    """

    points: FloatArray
    nodes: tuple[TaskNode, ...]
    tasks: tuple[str, ...]
    node_task: NDArray[np.int64]
    routes: tuple[tuple[FloatArray, ...], ...]
    point_times: FloatArray
    weights: FloatArray
    flight: FloatArray
    ramps: FloatArray
    shortcuts: tuple[dict[tuple[int, int], FloatArray], ...] = ()

    @property
    def drones(self) -> int:
        return int(self.weights.shape[0])

    def entry_point(self, local: int, drone: int) -> int:
        """Point index where the drone enters local node ``local`` (0 = its depot)."""
        return drone if local == 0 else self.nodes[local - 1].entry

    def exit_point(self, local: int, drone: int) -> int:
        return drone if local == 0 else self.nodes[local - 1].exit

    def twins(self) -> NDArray[np.int64]:
        """``twins()[k]`` = local index of the other direction of node ``k`` (or -1)."""
        out = np.full(len(self.nodes) + 1, -1, dtype=np.int64)
        first: dict[str, int] = {}
        for k, node in enumerate(self.nodes, start=1):
            if node.kind == "scan":
                if node.task in first:
                    out[k], out[first[node.task]] = first[node.task], k
                else:
                    first[node.task] = k
        return out


# ----------------------------------------------------------------------------- geometry


def segments_hit_boxes(
    a: FloatArray, b: FloatArray, lo: FloatArray, hi: FloatArray, tol: float = 1e-9
) -> NDArray[np.bool_]:
    """Whether each segment ``a[i] → b[i]`` meets the open interior of any box.

    Slab test, vectorised over the (segment, box) pairs whose bounding boxes overlap:
    the segment's parameter interval inside every axis slab is intersected; the segment
    hits the box when the intersection of that interval with [0, 1] has positive length.
    Returns (m,) bools.
    """
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    lo = np.asarray(lo, dtype=float)
    hi = np.asarray(hi, dtype=float)
    # Only pairs whose bounding boxes overlap (with a margin far above rounding) can
    # meet; the slab test below runs on those pairs, with the same arithmetic per pair.
    near = np.all(
        (np.minimum(a, b)[:, None, :] < hi[None, :, :] + 1e-6)
        & (np.maximum(a, b)[:, None, :] > lo[None, :, :] - 1e-6),
        axis=2,
    )
    seg, box = np.nonzero(near)
    a_ = a[seg]
    d = b[seg] - a_
    lo_, hi_ = lo[box], hi[box]
    small = np.abs(d) < 1e-12
    with np.errstate(divide="ignore", invalid="ignore"):
        t1 = (lo_ - a_) / np.where(small, 1.0, d)
        t2 = (hi_ - a_) / np.where(small, 1.0, d)
    inside = (a_ > lo_ + tol) & (a_ < hi_ - tol)
    tmin = np.where(small, np.where(inside, -np.inf, np.inf), np.minimum(t1, t2))
    tmax = np.where(small, np.where(inside, np.inf, -np.inf), np.maximum(t1, t2))
    enter = np.maximum(tmin.max(axis=1), 0.0)
    leave = np.minimum(tmax.min(axis=1), 1.0)
    length = np.linalg.norm(d, axis=1)
    # The overlap must be longer than a tolerance in metres, so grazing a corner or
    # running along a face does not count.
    hit = (leave - enter) * np.maximum(length, 1e-12) > tol * 10
    out = np.zeros(len(a), dtype=bool)
    out[seg[hit]] = True
    return out


def _hits_chunked(
    a: FloatArray, b: FloatArray, lo: FloatArray, hi: FloatArray
) -> NDArray[np.bool_]:
    # Bounded memory: the (m, q, 3) temporaries of the slab test.
    if len(lo) == 0:
        return np.zeros(len(a), dtype=bool)
    step = max(1, 2_000_000 // (3 * len(lo)))
    out = np.empty(len(a), dtype=bool)
    for s in range(0, len(a), step):
        out[s : s + step] = segments_hit_boxes(a[s : s + step], b[s : s + step], lo, hi)
    return out


def _box_nodes(lo: FloatArray, hi: FloatArray, spacing: float) -> FloatArray:
    """Corners and edge samples of every box."""
    out = []
    for blo, bhi in zip(lo, hi):
        corners = np.array(
            [
                [(blo, bhi)[i][0], (blo, bhi)[j][1], (blo, bhi)[k][2]]
                for i in (0, 1)
                for j in (0, 1)
                for k in (0, 1)
            ]
        )
        out.append(corners)
        for axis in range(3):
            length = bhi[axis] - blo[axis]
            pieces = min(MAX_EDGE_PIECES, math.ceil(length / spacing)) if spacing > 0 else 1
            if pieces <= 1:
                continue
            fractions = np.arange(1, pieces) / pieces
            base = corners[corners[:, axis] == blo[axis]]
            for corner in base:
                samples = np.repeat(corner[None, :], len(fractions), axis=0)
                samples[:, axis] = blo[axis] + fractions * length
                out.append(samples)
    return np.concatenate(out) if out else np.zeros((0, 3))


def plan_routes(
    points: FloatArray,
    obstacle_lo: FloatArray,
    obstacle_hi: FloatArray,
    workspace_lo: FloatArray,
    workspace_hi: FloatArray,
    margin_m: float,
    names: list[str] | None = None,
) -> tuple[tuple[FloatArray, ...], ...]:
    """Collision-free routes between every pair of ``points``.

    Returns ``routes[a][b]``, the (m, 3) via-points from point ``a`` to ``b`` (straight
    leg: m = 0). ``routes[b][a]`` is the same route reversed.

    Raises
    ------
    InfeasibleError
        A point lies inside an obstacle, or no collision-free route exists.
    """
    points = np.asarray(points, dtype=float)
    lo = np.asarray(obstacle_lo, dtype=float).reshape(-1, 3)
    hi = np.asarray(obstacle_hi, dtype=float).reshape(-1, 3)
    label = names or [f"point {i}" for i in range(len(points))]
    n = len(points)
    empty = np.zeros((0, 3))
    if len(lo):
        inside = ((points[:, None, :] > lo + 1e-9) & (points[:, None, :] < hi - 1e-9)).all(2)
        if inside.any():
            i, q = np.argwhere(inside)[0]
            raise InfeasibleError(
                f"{label[i]} at {np.round(points[i], 3).tolist()} lies inside obstacle box "
                f"{q} (min {np.round(lo[q], 3).tolist()}, max {np.round(hi[q], 3).tolist()})"
            )
    ia, ib = np.triu_indices(n, k=1)
    blocked = _hits_chunked(points[ia], points[ib], lo, hi)
    routes: list[list[FloatArray]] = [[empty] * n for _ in range(n)]
    if not blocked.any():
        return tuple(tuple(r) for r in routes)

    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import shortest_path

    delta = ROUTE_INFLATION * margin_m
    spacing = EDGE_SPACING * float(np.linalg.norm(workspace_hi - workspace_lo))
    extra = _box_nodes(lo - delta, hi + delta, spacing)
    keep = ((extra >= workspace_lo) & (extra <= workspace_hi)).all(axis=1)
    in_box = (extra[:, None, :] > lo + 1e-9) & (extra[:, None, :] < hi - 1e-9)
    keep &= ~np.any(np.all(in_box, axis=2), axis=1)
    extra = np.unique(np.round(extra[keep], 9), axis=0)
    nodes = np.concatenate([points, extra])
    m = len(nodes)
    ga, gb = np.triu_indices(m, k=1)
    free = ~_hits_chunked(nodes[ga], nodes[gb], lo, hi)
    ga, gb = ga[free], gb[free]
    length = np.linalg.norm(nodes[ga] - nodes[gb], axis=1)
    graph = coo_matrix((length, (ga, gb)), shape=(m, m)).tocsr()
    dist, pred = shortest_path(
        graph, directed=False, indices=np.arange(n), return_predecessors=True
    )
    free_pairs = set(zip(ga.tolist(), gb.tolist()))

    def visible(u: int, v: int) -> bool:
        return (min(u, v), max(u, v)) in free_pairs

    for a, b in zip(ia[blocked], ib[blocked]):
        if not np.isfinite(dist[a, b]):
            raise InfeasibleError(
                f"no collision-free route from {label[a]} to {label[b]} around the obstacles"
            )
        chain = [int(b)]
        while chain[-1] != a:
            chain.append(int(pred[a, chain[-1]]))
        chain.reverse()
        # Greedy shortcut: from each kept node jump to the farthest visible one.
        kept = [chain[0]]
        i = 0
        while i < len(chain) - 1:
            j = len(chain) - 1
            while j > i + 1 and not visible(chain[i], chain[j]):
                j -= 1
            kept.append(chain[j])
            i = j
        via = nodes[kept[1:-1]]
        routes[a][b] = via
        routes[b][a] = via[::-1].copy()
    return tuple(tuple(r) for r in routes)


# ----------------------------------------------------------------------------- timing


def leg_times(deltas: FloatArray, max_velocity: FloatArray, max_accel: FloatArray) -> FloatArray:
    """Vectorised :func:`stlmission.maths.dynamics.leg_time_s` over (m, 3) displacements."""
    deltas = np.asarray(deltas, dtype=float).reshape(-1, 3)
    dist = np.linalg.norm(deltas, axis=1)
    u = np.abs(deltas) / np.where(dist > 0, dist, 1.0)[:, None]
    with np.errstate(divide="ignore"):
        v = np.min(np.where(u > 1e-12, np.asarray(max_velocity) / np.maximum(u, 1e-300), np.inf), 1)
        a = np.min(np.where(u > 1e-12, np.asarray(max_accel) / np.maximum(u, 1e-300), np.inf), 1)
    v = np.where(np.isfinite(v), v, 1.0)
    a = VELOCITY_STEP_FACTOR * np.where(np.isfinite(a), a, 1.0)
    cruise = dist >= v * v / a
    t = np.where(cruise, dist / v + v / a, 2.0 * np.sqrt(dist / a))
    return np.where(dist > 0, t, 0.0)


def route_polyline(graph: TaskGraph, a: int, b: int, drone: int | None = None) -> FloatArray:
    """Drone ``drone``'s route from point ``a`` to ``b`` as a polyline including both ends
    (without a drone: the shortest geometric route, before the metric closure)."""
    via = graph.routes[a][b]
    if drone is not None and drone < len(graph.shortcuts):
        via = graph.shortcuts[drone].get((a, b), via)
    return np.vstack([graph.points[a], via, graph.points[b]])


def metric_closure(
    point_times: FloatArray, points: FloatArray, routes: tuple[tuple[FloatArray, ...], ...]
) -> tuple[FloatArray, tuple[dict[tuple[int, int], FloatArray], ...]]:
    """Shortest paths over the points per drone, and the chained routes that realise
    them where they beat the direct route (see the module docs, "Metric times")."""
    from scipy.sparse.csgraph import floyd_warshall

    out = point_times.copy()
    shortcuts: list[dict[tuple[int, int], FloatArray]] = []
    for d in range(point_times.shape[0]):
        dist, pred = floyd_warshall(point_times[d], directed=True, return_predecessors=True)
        better = dist < point_times[d] - 1e-9
        chains: dict[tuple[int, int], FloatArray] = {}
        for a, b in zip(*np.nonzero(better)):
            path = [int(b)]
            while path[-1] != a:
                path.append(int(pred[a, path[-1]]))
            path.reverse()
            pieces = []
            for u, v in pairwise(path):
                pieces.append(routes[u][v])
                if v != b:
                    pieces.append(points[v][None, :])
            chains[(int(a), int(b))] = np.vstack(pieces)
        out[d] = np.where(better, dist, point_times[d])
        shortcuts.append(chains)
    return out, tuple(shortcuts)


def polyline_times(poly: FloatArray, max_velocity: FloatArray, max_accel: FloatArray) -> FloatArray:
    """Cumulative flight time at each vertex of ``poly`` (rest-to-rest at each vertex)."""
    legs = leg_times(np.diff(poly, axis=0), max_velocity, max_accel)
    return np.concatenate([[0.0], np.cumsum(legs)])


# ----------------------------------------------------------------------------- building


def _window(dwell_s: float, length_m: float, max_speed: float, step: float) -> float:
    need = max(dwell_s, length_m / max_speed if max_speed > 0 else 0.0)
    return step * math.ceil(need / step - 1e-9)


@dataclass(frozen=True)
class TaskPoints:
    """The scene's tasks as graph nodes over a list of points (after ``first`` depots).

    A pylon target is one node at its centre; a blade scan two, one per direction, between
    its two end points. Shared by allocation (depots at the homes) and replanning (depots
    at the drones' current positions).
    """

    points: tuple[tuple[float, float, float], ...]
    names: tuple[str, ...]
    nodes: tuple[TaskNode, ...]
    tasks: tuple[str, ...]
    node_task: tuple[int, ...]


def task_points(scene: Scene, first: int, grid: Grid | None = None) -> TaskPoints:
    """Nodes for every task of ``scene``; point indices start at ``first``; windows
    rounded up to ``grid.segment_time_s`` (``None``: the mission's
    :attr:`~stlmission.model.mission.SolverSettings.grid`, for callers that hold no grid).
    """
    step = (grid if grid is not None else scene.mission.solver.grid).segment_time_s
    points: list[tuple[float, float, float]] = []
    names: list[str] = []
    nodes: list[TaskNode] = []
    tasks: list[str] = []
    node_task: list[int] = []
    for pylon in scene.pylons:
        points.append(pylon.centre_m)
        names.append(f"pylon target {pylon.name}")
        k = first + len(points) - 1
        nodes.append(TaskNode(pylon.name, "pylon", False, k, k, _window(pylon.dwell_s, 0, 0, step)))
        node_task.append(len(tasks))
        tasks.append(pylon.name)
    for scan in scene.scans:
        points.extend([scan.start_m, scan.end_m])
        names.extend([f"start of scan {scan.name}", f"end of scan {scan.name}"])
        s, e = first + len(points) - 2, first + len(points) - 1
        length = math.dist(scan.start_m, scan.end_m)
        window = _window(scan.dwell_s, length, scan.max_scan_speed_mps, step)
        nodes.append(TaskNode(scan.name, "scan", False, s, e, window))
        nodes.append(TaskNode(scan.name, "scan", True, e, s, window))
        node_task.extend([len(tasks), len(tasks)])
        tasks.append(scan.name)
    return TaskPoints(tuple(points), tuple(names), tuple(nodes), tuple(tasks), tuple(node_task))


def obstacle_boxes(scene: Scene) -> tuple[FloatArray, FloatArray]:
    """The (k, 3) lower and upper corners of the scene's obstacle boxes."""
    lo = np.asarray([o.lo for o in scene.obstacles], dtype=float).reshape(-1, 3)
    hi = np.asarray([o.hi for o in scene.obstacles], dtype=float).reshape(-1, 3)
    return lo, hi


def scene_routes(
    scene: Scene, points: FloatArray, names: list[str]
) -> tuple[tuple[FloatArray, ...], ...]:
    """:func:`plan_routes` between ``points`` around the scene's obstacles, inside its
    mission's workspace, at its obstacle margin (the routes of the task graph and of a
    replan's remaining problem)."""
    mission = scene.mission
    lo, hi = obstacle_boxes(scene)
    return plan_routes(
        points,
        lo,
        hi,
        np.asarray(mission.workspace.lo),
        np.asarray(mission.workspace.hi),
        mission.safety.obstacle_margin_m,
        names,
    )


def build_task_graph(scene: Scene, grid: Grid) -> TaskGraph:
    """The task graph of ``scene`` with every drone's edge weights (see module docs),
    its windows on the segments of ``grid``."""
    fleet = scene.mission.fleet
    found = task_points(scene, len(fleet), grid)
    points = [d.home_m for d in fleet] + list(found.points)
    names = [f"home of {d.name}" for d in fleet] + list(found.names)
    nodes, tasks, node_task = found.nodes, found.tasks, found.node_task
    pts = np.asarray(points, dtype=float)
    routes = scene_routes(scene, pts, names)
    return graph_from_routes(
        scene_fleet_limits(scene),
        pts,
        tuple(nodes),
        tuple(tasks),
        np.asarray(node_task, dtype=np.int64),
        routes,
    )


def scene_fleet_limits(scene: Scene) -> list[Limits]:
    """The fleet's limits, in the fleet's order (:attr:`~stlmission.model.mission.Drone.limits`)."""
    return [d.limits for d in scene.mission.fleet]


def graph_from_routes(
    limits: Sequence[Limits],
    points: FloatArray,
    nodes: tuple[TaskNode, ...],
    tasks: tuple[str, ...],
    node_task: NDArray[np.int64],
    routes: tuple[tuple[FloatArray, ...], ...],
) -> TaskGraph:
    """Assemble the weights from routes and the fleet's limits."""
    n_points = len(points)
    n_drones = len(limits)
    pieces_a, pieces_b, owner = [], [], []
    for a in range(n_points):
        for b in range(n_points):
            if a == b:
                continue
            poly = np.vstack([points[a], routes[a][b], points[b]])
            pieces_a.append(poly[:-1])
            pieces_b.append(poly[1:])
            owner.append(np.full(len(poly) - 1, a * n_points + b))
    point_times = np.zeros((n_drones, n_points, n_points))
    if pieces_a:
        seg = np.concatenate(pieces_b) - np.concatenate(pieces_a)
        idx = np.concatenate(owner)
        for d, lim in enumerate(limits):
            times = leg_times(seg, lim.velocity, lim.acceleration)
            t = np.bincount(idx, weights=times, minlength=n_points**2)
            point_times[d] = t.reshape(n_points, n_points)
    point_times, shortcuts = metric_closure(point_times, np.asarray(points, float), routes)
    n = len(nodes)
    flight = np.zeros((n_drones, n + 1, n + 1))
    window = np.concatenate([[0.0], [node.window_s for node in nodes]])
    for d in range(n_drones):
        exits = np.array([d] + [node.exit for node in nodes])
        entries = np.array([d] + [node.entry for node in nodes])
        flight[d] = point_times[d][np.ix_(exits, entries)]
    # A scan is entered and left at its sweep velocity, not at rest: allow the time to
    # reach it with the waypoint-level acceleration on each side, else the initial-guess
    # LP cannot follow a schedule built from rest-to-rest legs.
    ramps = np.zeros((n_drones, n + 1))
    for k, node in enumerate(nodes, start=1):
        if node.kind == "scan" and node.window_s > 0:
            sweep = np.abs(points[node.exit] - points[node.entry]) / node.window_s
            for d, lim in enumerate(limits):
                ramps[d, k] = float(np.max(sweep / (VELOCITY_STEP_FACTOR * lim.acceleration)))
    flight = flight + ramps[:, :, None] + ramps[:, None, :]
    weights = flight + window[None, None, :]
    weights[:, 0, 0] = 0.0
    return TaskGraph(
        points, nodes, tasks, node_task, routes, point_times, weights, flight, ramps, shortcuts
    )
