r"""Event-triggered replanning: continue a plan from the drones' current states.

An *event* says what is known at mission time :math:`t_0`: every flying drone's
position and velocity, which tasks are already done, and what happened (a drone is
lost, a drone is delayed, an obstacle box appeared, a pylon task was added).
:func:`replan` then solves the *remaining* problem over :math:`[t_0, T_N]`:

1. **Remaining scene.** The plan's scene with the lost drones removed from the fleet,
   the done tasks removed, the new obstacle boxes and tasks added, and no user clauses
   (they are written in mission time; the simulation checks them on the flown trace).
2. **Re-allocation** from the current states. Per flying drone :math:`d` the task graph
   of :mod:`stlmission.allocation.graph` is built on the points *start* :math:`s_d`
   (its current position), the task end points and *home* :math:`h_d`; the allocator
   of ``stlmission allocate`` (:func:`stlmission.allocation.heuristic.solve_routing`,
   makespan objective, started from the old plan's remaining order) runs on the
   schedule's grid-rounded times of the weights

   .. math::

       w_{0j|d} = a_d + \tau_d(s_d \to \mathrm{entry}_j) + W_j, \qquad
       w_{i0|d} = \tau_d(\mathrm{exit}_i \to h_d), \qquad
       w_{ij|d} \text{ as in the graph,}

   where :math:`a_d` is the time the drone is still held (a delay) plus the time to
   brake from its current velocity, :math:`\max_j |v_{0,j}| / (0.65\,a_{max,j})`.
   The tours are timed on the segment grid from :math:`t_0` (windows start at
   :math:`t_0 + kT`) exactly as :mod:`stlmission.allocation.schedule` does from 0.
3. **What cannot be done.** Every drone must be home by :math:`T_N - T_{hold}` (the
   home clause holds it there for the last :math:`T_{hold}` seconds). A task that no
   drone can reach, do and get home from in time is dropped first; then, while a tour
   is late, the task of the latest drone whose removal saves it the most time is
   dropped and the allocator re-run. Dropped tasks are reported as impossible; the plan is
   built for the rest (and marked not satisfied).
4. **Initial guess**: the allocation's LP (:func:`stlmission.allocation.guess.guess_bounds`)
   on the shifted time axis :math:`t - t_0`, with waypoint 0 fixed to the current state
   and, for a delayed drone, every waypoint until the end of its delay fixed at its
   position at rest.
5. **Refinement** (:func:`stlmission.refine.refine`) of the remaining-horizon problem
   (``start_time_s`` = :math:`t_0`, the spec of :func:`stlmission.spec.build_spec`
   with ``start_time_s``), with looser settings than a full solve
   (:class:`ReplanSettings`): the remaining horizon is shorter and a replan must be
   fast.

A delayed drone is held where it is, at rest, for ``duration_s`` from :math:`t_0`; its
reported velocity is ignored.

Event file (YAML; every field checked, unknown keys are errors)::

    format_version: "1.0"        # optional
    time_s: 40.0                 # t0, mission time in seconds
    states:                      # every drone still flying
      uav1: {position_m: [x, y, z], velocity_mps: [vx, vy, vz]}   # velocity optional (0)
    done_tasks: [pylon_1]        # optional
    happened:                    # optional list
      - {type: lost, drone: uav2}
      - {type: delay, drone: uav1, duration_s: 10.0}
      - {type: obstacle, name: crane, min_m: [..], max_m: [..]}
      - {type: pylon_task, name: pylon_extra, centre_m: [..], half_size_m: 0.25, dwell_s: 3.0}
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from stlmission._fields import Fields
from stlmission.allocation.schedule import ceil_to_grid, timed_leg
from stlmission.errors import InfeasibleError, InputError

if TYPE_CHECKING:
    from stlmission.allocation.graph import TaskGraph
    from stlmission.allocation.heuristic import RoutingProblem
    from stlmission.allocation.schedule import Route
    from stlmission.dynamics import Waypoints
    from stlmission.mission import Drone
    from stlmission.plan import Plan, TaskWindow
    from stlmission.scene import Obstacle, PylonTask, Scene

FloatArray = NDArray[np.float64]
Vec3 = tuple[float, float, float]
Progress = Callable[[str], None]

EVENT_FORMAT_VERSION = "1.0"
HAPPENING_TYPES = ("lost", "delay", "obstacle", "pylon_task")
#: Factor applied to the flight times of the remaining schedule when the initial-guess
#: LP is infeasible, and how often (as in :mod:`stlmission.allocation`).
STRETCH = 1.15
MAX_STRETCHES = 3


class EventError(InputError):
    """An event or scenario file is malformed, or does not fit the plan."""


# --------------------------------------------------------------------------- events


@dataclass(frozen=True)
class DroneState:
    """A drone's measured state."""

    position_m: Vec3
    velocity_mps: Vec3 = (0.0, 0.0, 0.0)

    def to_dict(self) -> dict[str, Any]:
        return {"position_m": list(self.position_m), "velocity_mps": list(self.velocity_mps)}


@dataclass(frozen=True)
class LostDrone:
    """The drone is gone (crashed, landed, link lost): it does nothing more."""

    drone: str

    def to_dict(self) -> dict[str, Any]:
        return {"type": "lost", "drone": self.drone}


@dataclass(frozen=True)
class DelayedDrone:
    """The drone must hover where it is for ``duration_s`` more seconds."""

    drone: str
    duration_s: float

    def to_dict(self) -> dict[str, Any]:
        return {"type": "delay", "drone": self.drone, "duration_s": self.duration_s}


@dataclass(frozen=True)
class NewObstacle:
    """An axis-aligned box to avoid from now on (already inflated by any margin)."""

    name: str
    lo: Vec3
    hi: Vec3

    def to_dict(self) -> dict[str, Any]:
        return {
            "type": "obstacle",
            "name": self.name,
            "min_m": list(self.lo),
            "max_m": list(self.hi),
        }


@dataclass(frozen=True)
class NewPylon:
    """A new pylon-like task: stay ``dwell_s`` in the cube of half-size ``half_size_m``."""

    name: str
    centre_m: Vec3
    half_size_m: float
    dwell_s: float

    def to_dict(self) -> dict[str, Any]:
        return {
            "type": "pylon_task",
            "name": self.name,
            "centre_m": list(self.centre_m),
            "half_size_m": self.half_size_m,
            "dwell_s": self.dwell_s,
        }

    def lo(self) -> Vec3:
        c, h = self.centre_m, self.half_size_m
        return (c[0] - h, c[1] - h, c[2] - h)

    def hi(self) -> Vec3:
        c, h = self.centre_m, self.half_size_m
        return (c[0] + h, c[1] + h, c[2] + h)


Happening = LostDrone | DelayedDrone | NewObstacle | NewPylon


@dataclass(frozen=True)
class Event:
    """What is known at ``time_s``: see the module docs for the file layout."""

    time_s: float
    states: Mapping[str, DroneState]
    done_tasks: tuple[str, ...] = ()
    happened: tuple[Happening, ...] = ()

    @property
    def lost(self) -> tuple[str, ...]:
        return tuple(h.drone for h in self.happened if isinstance(h, LostDrone))

    @property
    def delays(self) -> dict[str, float]:
        out: dict[str, float] = {}
        for h in self.happened:
            if isinstance(h, DelayedDrone):
                out[h.drone] = max(out.get(h.drone, 0.0), h.duration_s)
        return out

    @property
    def obstacles(self) -> tuple[NewObstacle, ...]:
        return tuple(h for h in self.happened if isinstance(h, NewObstacle))

    @property
    def pylons(self) -> tuple[NewPylon, ...]:
        return tuple(h for h in self.happened if isinstance(h, NewPylon))

    def to_dict(self) -> dict[str, Any]:
        """The normalised event (its canonical hash is recorded in the provenance)."""
        return {
            "format_version": EVENT_FORMAT_VERSION,
            "time_s": self.time_s,
            "states": {name: s.to_dict() for name, s in sorted(self.states.items())},
            "done_tasks": list(self.done_tasks),
            "happened": [h.to_dict() for h in self.happened],
        }


def parse_happening(f: Fields, types: tuple[str, ...] = HAPPENING_TYPES) -> Happening:
    """One ``happened``/``events`` item (the caller reads any other keys, then finishes)."""
    kind = f.string("type", choices=types)
    if kind == "lost":
        return LostDrone(f.string("drone"))
    if kind == "delay":
        return DelayedDrone(f.string("drone"), f.number("duration_s", exclusive_minimum=0.0))
    if kind == "obstacle":
        lo, hi = _vec3(f.vector("min_m")), _vec3(f.vector("max_m"))
        if not all(a < b for a, b in zip(lo, hi)):
            f.fail(f"expected min_m < max_m on every axis, got {list(lo)} and {list(hi)}")
        return NewObstacle(f.string("name"), lo, hi)
    return NewPylon(
        f.string("name"),
        _vec3(f.vector("centre_m")),
        f.number("half_size_m", exclusive_minimum=0.0),
        f.number("dwell_s", exclusive_minimum=0.0),
    )


def _vec3(values: tuple[float, ...]) -> Vec3:
    return (float(values[0]), float(values[1]), float(values[2]))


def read_yaml(path: str | Path, error: type[InputError] = EventError) -> Any:
    """The YAML file ``path``, read and parsed within the limits of :mod:`stlmission._yaml`."""
    from stlmission._files import read_input_text
    from stlmission._yaml import load_yaml

    try:
        text = read_input_text(path)
    except error:
        raise
    except InputError as exc:  # keep the event class (exit 2); I/O failures stay exit 5
        raise error(str(exc)) from None
    return load_yaml(text, str(path), error, invalid="not valid YAML")


def check_format_version(f: Fields) -> None:
    if f.has("format_version"):
        version = f.string("format_version")
        if version.split(".")[0] != EVENT_FORMAT_VERSION.split(".")[0]:
            f.fail(
                f"unsupported version {version!r} (reads {EVENT_FORMAT_VERSION})", "format_version"
            )


def event_from_dict(data: Any, source: str) -> Event:
    """Parse an event mapping (from YAML) with path-aware errors."""
    f = Fields(data, source, error=EventError)
    check_format_version(f)
    t0 = f.number("time_s", minimum=0.0)
    states: dict[str, DroneState] = {}
    sub = f.sub("states", {})
    for name in sub.data:
        if not isinstance(name, str):
            sub.fail(f"expected drone names as keys, got {name!r}")
        s = sub.sub(name)
        states[name] = DroneState(
            _vec3(s.vector("position_m")), _vec3(s.vector("velocity_mps", [0.0, 0.0, 0.0]))
        )
        s.finish()
    sub.finish()
    done = f.strings("done_tasks", [])
    happened = []
    for item in f.items("happened", []):
        happened.append(parse_happening(item))
        item.finish()
    f.finish()
    return Event(t0, states, tuple(done), tuple(happened))


def load_event(path: str | Path) -> Event:
    """Read and parse an event YAML file (see the module docs)."""
    return event_from_dict(read_yaml(path), str(path))


def check_event(plan: Plan, event: Event, source: str = "<event>") -> None:
    """Check that ``event`` fits ``plan``; raise :class:`EventError` naming the field."""

    def fail(where: str, message: str) -> None:
        raise EventError(f"{source}: {where}: {message}")

    scene = plan.scene
    mission = scene.mission
    fleet = [d.name for d in plan.drones]
    start = min(d.waypoints.start_time_s for d in plan.drones)
    T = mission.solver.segment_time_s
    if event.time_s < start - 1e-9:
        fail("time_s", f"{event.time_s:g} s is before the plan's start {start:g} s")
    if event.time_s > mission.horizon_s - T + 1e-9:
        fail(
            "time_s",
            f"{event.time_s:g} s leaves less than one segment ({T:g} s) before the deadline "
            f"horizon_s = {mission.horizon_s:g} s",
        )
    known = ", ".join(fleet)
    for i, h in enumerate(event.happened):
        if isinstance(h, LostDrone | DelayedDrone) and h.drone not in fleet:
            fail(f"happened[{i}].drone", f"unknown drone {h.drone!r} (plan drones: {known})")
    lost = set(event.lost)
    for name in event.states:
        if name not in fleet:
            fail(f"states.{name}", f"unknown drone {name!r} (plan drones: {known})")
    for name in fleet:
        if name not in lost and name not in event.states:
            fail("states", f"no state for drone {name!r}, which is not lost")
    for name in event.delays:
        if name in lost:
            fail("happened", f"drone {name!r} is both lost and delayed")
    tasks = scene.task_names
    for i, name in enumerate(event.done_tasks):
        if name not in tasks:
            fail(f"done_tasks[{i}]", f"unknown or already finished task {name!r}")
    regions = {o.name for o in scene.obstacles} | set(tasks) | set(fleet)
    ws = mission.workspace
    for i, h in enumerate(event.happened):
        if isinstance(h, NewObstacle | NewPylon):
            if h.name in regions:
                fail(f"happened[{i}].name", f"name {h.name!r} is already used")
            regions.add(h.name)
        if isinstance(h, NewObstacle):
            for name, s in event.states.items():
                if name not in lost and _inside(s.position_m, h.lo, h.hi):
                    fail(f"happened[{i}]", f"obstacle {h.name!r} contains drone {name!r}")
            for d in mission.fleet:
                if d.name not in lost and _inside(d.home_m, h.lo, h.hi):
                    fail(f"happened[{i}]", f"obstacle {h.name!r} contains the home of {d.name!r}")
        if isinstance(h, NewPylon):
            if not (ws.contains(h.lo()) and ws.contains(h.hi())):
                fail(f"happened[{i}]", f"task {h.name!r} is not inside the workspace")
            if h.dwell_s >= mission.horizon_s:
                fail(f"happened[{i}].dwell_s", "expected a dwell shorter than the horizon")


def _inside(p: Any, lo: Any, hi: Any, margin: float = 0.0) -> bool:
    return all(a + margin < x < b - margin for x, a, b in zip(p, lo, hi))


# ---------------------------------------------------------------------- the problem


@dataclass(frozen=True)
class ReplanSettings:
    """Settings of a replan.

    Parameters
    ----------
    max_iterations
        IPOPT iteration limit per refinement round.
    tolerance
        IPOPT's convergence tolerance (looser than a full solve: speed matters).
    max_rounds
        Refinement rounds that add back pruned obstacle/separation terms.
    prune_fraction
        Obstacle and separation terms farther than this fraction of the workspace
        diagonal (at least two separations) from the initial guess are left out of the
        first round (a full solve keeps a tenth): the NLP is smaller and builds faster,
        and terms that turn out active are added back in the next round.
    """

    max_iterations: int = 300
    tolerance: float = 1e-4
    max_rounds: int = 2
    prune_fraction: float = 0.04

    def __post_init__(self) -> None:
        if self.max_iterations < 1:
            raise ValueError("Expected max_iterations >= 1.")
        if not self.tolerance > 0:
            raise ValueError("Expected tolerance > 0.")
        if self.max_rounds < 1:
            raise ValueError("Expected max_rounds >= 1.")
        if not self.prune_fraction > 0:
            raise ValueError("Expected prune_fraction > 0.")


@dataclass(frozen=True)
class RemainingRoute:
    """A flying drone's re-allocated tour, times relative to the replan start."""

    drone: str
    route: Route
    available_s: float


@dataclass(frozen=True, eq=False)
class ReplanResult:
    """The continued plan and what the replan found out.

    ``impossible`` maps each task that cannot be done any more to why; ``info`` is the
    ``replan`` section of the plan artefact.
    """

    plan: Plan
    impossible: Mapping[str, str]
    info: dict[str, Any]
    timings: dict[str, float] = field(default_factory=dict)

    @property
    def satisfied(self) -> bool:
        return self.plan.satisfied and not self.impossible

    def summary(self) -> str:
        lost = self.info["lost_drones"]
        text = (
            f"replan from t = {self.info['start_time_s']:g} s: "
            f"{len(self.info['remaining_tasks'])} tasks left for "
            f"{len(self.plan.drones)} drones"
            + (f" ({', '.join(lost)} lost)" if lost else "")
            + f"; {self.plan.summary()}"
        )
        if self.impossible:
            text += "; cannot be done: " + "; ".join(
                f"{k} ({v})" for k, v in self.impossible.items()
            )
        return text

    def body(self) -> dict[str, Any]:
        """The plan artefact's body with its ``replan`` section."""
        out = self.plan.to_dict()
        out["replan"] = self.info
        return out


def remaining_scene(scene: Scene, event: Event, drop: tuple[str, ...] = ()) -> Scene:
    """The scene of the remaining problem (see the module docs, step 1)."""
    from stlmission.scene import Obstacle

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
    from stlmission.scene import PylonTask

    centre = np.asarray(p.centre_m)
    # The task's "standoff" is its clearance to the nearest obstacle box.
    gaps = [
        float(np.linalg.norm(np.maximum(np.maximum(np.asarray(o.lo) - centre, centre - o.hi), 0)))
        for o in obstacles
    ]
    clearance = min(gaps, default=1.0)
    return PylonTask(p.name, p.centre_m, p.lo(), p.hi(), p.dwell_s, max(clearance, 1e-6), clearance)


class _Remaining:
    """Routes and weights of the remaining problem, built once; tasks can be dropped."""

    def __init__(self, scene: Scene, event: Event, t0: float) -> None:
        from stlmission.allocation.graph import plan_routes, task_points
        from stlmission.dynamics import VELOCITY_STEP_FACTOR

        self.scene = scene
        mission = scene.mission
        self.T = mission.solver.segment_time_s
        self.fleet = mission.fleet
        D = len(self.fleet)
        lo = np.asarray([o.lo for o in scene.obstacles], dtype=float).reshape(-1, 3)
        hi = np.asarray([o.hi for o in scene.obstacles], dtype=float).reshape(-1, 3)
        delays = event.delays
        starts, self.available = [], []
        for d in self.fleet:
            state = event.states[d.name]
            starts.append(_outside(np.asarray(state.position_m, dtype=float), lo, hi, mission))
            amax = np.asarray(d.max_acceleration_mps2)
            held = delays.get(d.name, 0.0)
            # A held drone is at rest; a moving one first has to brake.
            brake = (
                0.0
                if held
                else float(np.max(np.abs(state.velocity_mps) / (VELOCITY_STEP_FACTOR * amax)))
            )
            self.available.append(held + brake)
        found = task_points(scene, len(starts))
        points: list[Any] = list(starts) + list(found.points)
        names = [f"current position of {d.name}" for d in self.fleet] + list(found.names)
        self.home_points = list(range(len(points), len(points) + D))
        points.extend(d.home_m for d in self.fleet)
        names.extend(f"home of {d.name}" for d in self.fleet)
        self.points = np.asarray(points, dtype=float)
        self.routes = plan_routes(
            self.points,
            lo,
            hi,
            np.asarray(mission.workspace.lo),
            np.asarray(mission.workspace.hi),
            mission.safety.obstacle_margin_m,
            names,
        )
        self.nodes = found.nodes
        self.tasks = found.tasks
        self.node_task = np.asarray(found.node_task, dtype=np.int64)

    def graph(self, keep: set[str]) -> TaskGraph:
        """The task graph over the kept tasks (depot = current position)."""
        from stlmission.allocation.graph import graph_from_routes, scene_fleet_limits

        nodes = tuple(n for n in self.nodes if n.task in keep)
        tasks = tuple(t for t in self.tasks if t in keep)
        node_task = np.asarray([tasks.index(n.task) for n in nodes], dtype=np.int64)
        return graph_from_routes(
            scene_fleet_limits(self.scene), self.points, nodes, tasks, node_task, self.routes
        )

    def problem(self, graph: TaskGraph, limit_s: float, stretch: float = 1.0) -> RoutingProblem:
        """The routing problem on the schedule's times of :meth:`route`: depot = the
        current position on the way out (after the hold or braking time), the home on
        the way back; staying idle still means flying home."""
        from stlmission.allocation.heuristic import RoutingProblem, grid_weights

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
            np.full(len(self.fleet), limit_s),
            self.T,
        )

    def route(self, graph: TaskGraph, d: int, tour: tuple[int, ...], stretch: float) -> Route:
        """Time drone ``d``'s tour from the replan start (relative seconds)."""
        from stlmission.allocation.schedule import Route, Visit

        drone = self.fleet[d]
        vmax = np.asarray(drone.max_velocity_mps)
        amax = np.asarray(drone.max_acceleration_mps2)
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
    remaining: _Remaining


def allocate_remaining(
    scene: Scene,
    event: Event,
    previous: tuple[TaskWindow, ...] = (),
) -> RemainingAllocation:
    """Re-allocate the remaining tasks (module docs, steps 2 and 3).

    ``previous`` are the old plan's windows: each drone's remaining tasks in their old
    order (and direction) seed its tour.
    """
    from stlmission.allocation.heuristic import solve_routing

    mission = scene.mission
    t0 = event.time_s
    deadline = mission.horizon_s - mission.home_hold_s
    limit = deadline - t0
    rem = _Remaining(scene, event, t0)
    impossible: dict[str, str] = {}
    keep = set(rem.tasks)
    D = len(rem.fleet)
    # Tasks that no drone can do on its own and still be home in time.
    graph = rem.graph(keep)
    problem = rem.problem(graph, limit)
    w = problem.weights
    need: dict[str, float] = {}
    for k, node in enumerate(graph.nodes, start=1):
        alone = min(float(w[d, 0, k] + w[d, k, 0]) for d in range(D))
        need[node.task] = min(need.get(node.task, math.inf), alone)
    for task, alone in need.items():
        if alone > limit + 1e-9:
            keep.discard(task)
            impossible[task] = (
                f"no drone can do it and be home by {deadline:g} s (needs {alone:.1f} s "
                f"from t = {t0:g} s, {limit:.1f} s left)"
            )
    while True:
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
        late = [d for d in range(D) if routes[d].return_s > limit + 1e-9]
        if not late:
            break
        d = max(late, key=lambda i: (routes[i].return_s, -i))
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
            f"would be home at {t0 + routes[d].return_s:.1f} s, after {deadline:g} s)"
        )
    out = tuple(RemainingRoute(rem.fleet[d].name, routes[d], rem.available[d]) for d in range(D))
    return RemainingAllocation(out, impossible, tuple(tours), graph, rem)


def _guess(
    scene: Scene,
    drone: Drone,
    route: Route,
    start_state: DroneState,
    hold_s: float,
    t0: float,
    segments: int,
) -> Waypoints:
    """The initial-guess LP of :mod:`stlmission.allocation.guess` from the current state."""
    from stlmission.allocation.guess import bounded_trajectory, guess_bounds

    T = scene.mission.solver.segment_time_s
    shifted = dataclasses.replace(
        scene, mission=dataclasses.replace(scene.mission, horizon_s=segments * T)
    )
    P_lo, P_hi, V_lo, V_hi = guess_bounds(shifted, drone, route)
    p0 = np.asarray(start_state.position_m, dtype=float)
    v0 = np.zeros(3) if hold_s > 0 else np.asarray(start_state.velocity_mps, dtype=float)
    held = [k for k in range(segments + 1) if k * T <= hold_s + 1e-9]
    for k in held:
        P_lo[k] = P_hi[k] = p0
        V_lo[k] = V_hi[k] = 0.0
    P_lo[0] = P_hi[0] = p0
    V_lo[0] = V_hi[0] = v0
    return bounded_trajectory(drone, T, t0, (P_lo, P_hi, V_lo, V_hi), v0)


def _blocked_tasks(scene: Scene, event: Event) -> dict[str, str]:
    """Tasks a new obstacle makes impossible: a pylon target's centre inside it, or a
    scan line passing through it (a box merely grazing the tolerance tube around the
    line may leave the scan feasible with a smaller margin; the optimiser decides)."""
    from stlmission.allocation.graph import segments_hit_boxes

    out: dict[str, str] = {}
    done = set(event.done_tasks)
    targets = [(p.name, p.centre_m) for p in scene.pylons]
    targets += [(p.name, p.centre_m) for p in event.pylons]
    for o in event.obstacles:
        for name, centre in targets:
            if name not in done and name not in out and _inside(centre, o.lo, o.hi):
                out[name] = f"its target is inside the new obstacle {o.name}"
        for scan in scene.scans:
            if scan.name in done or scan.name in out:
                continue
            a, b = np.asarray([scan.start_m]), np.asarray([scan.end_m])
            if segments_hit_boxes(a, b, np.asarray([o.lo]), np.asarray([o.hi]))[0]:
                out[scan.name] = f"its scan line passes through the new obstacle {o.name}"
    return out


def _within_limits(plan: Plan, event: Event) -> Event:
    """The event with every start velocity clipped to the drone's limits.

    The motion primitives cannot represent a faster start (a gust may blow a drone
    beyond its speed limit); the tracking loop absorbs the difference.
    """
    states = {}
    for name, state in event.states.items():
        vmax = np.asarray(plan.drone(name).limits.max_velocity_mps) * (1 - 1e-6)
        v = np.clip(np.asarray(state.velocity_mps, dtype=float), -vmax, vmax)
        states[name] = DroneState(state.position_m, _vec3(tuple(v)))
    return dataclasses.replace(event, states=states)


def _stretched(allocation: RemainingAllocation, stretch: float) -> tuple[RemainingRoute, ...]:
    """The re-allocated tours re-timed with every flight time multiplied by ``stretch``."""
    return tuple(
        RemainingRoute(
            r.drone,
            allocation.remaining.route(allocation.graph, d, allocation.tours[d], stretch),
            r.available_s,
        )
        for d, r in enumerate(allocation.routes)
    )


def replan(
    plan: Plan,
    event: Event,
    settings: ReplanSettings | None = None,
    progress: Progress | None = None,
    source: str = "<event>",
    *,
    reallocate: bool = False,
    stretch: float = 1.0,
    drop: Mapping[str, str] | None = None,
) -> ReplanResult:
    """Continue ``plan`` from ``event`` (see the module docs).

    Parameters
    ----------
    reallocate
        Build the tours afresh instead of seeding them with the old plan's order.
    stretch
        Factor (>= 1) on the remaining schedule's flight times: the task windows move
        later within the slack before the deadline (ignored if it would end after it).
    drop
        Tasks to leave out on purpose, each with the reason to report.

    Returns
    -------
    ReplanResult
        Always a plan when at least one drone flies; ``impossible`` names the tasks
        left out and why.

    Raises
    ------
    EventError
        The event does not fit the plan (unknown drone or task, time out of range...).
    InfeasibleError
        Every drone is lost, or no initial guess exists even with the schedule stretched.
    """
    from stlmission.allocation.guess import GuessInfeasible
    from stlmission.plan import TaskWindow
    from stlmission.refine import RefineProblem, RefineSettings, StartState, refine

    settings = settings or ReplanSettings()
    check_event(plan, event, source)
    began = time.perf_counter()
    recorded = event
    event = _within_limits(plan, event)
    t0 = event.time_s
    blocked = {**_blocked_tasks(plan.scene, event), **(drop or {})}
    scene = remaining_scene(plan.scene, event, tuple(blocked))
    mission = scene.mission
    T = mission.solver.segment_time_s
    segments = max(1, math.ceil((mission.horizon_s - t0) / T - 1e-9))
    allocation = allocate_remaining(scene, event, () if reallocate else plan.windows)
    routes = allocation.routes
    if stretch > 1.0:
        relaxed = _stretched(allocation, stretch)
        limit = mission.horizon_s - mission.home_hold_s - t0
        if all(r.route.return_s <= limit + 1e-9 for r in relaxed):
            routes = relaxed
        else:
            stretch = 1.0
    impossible = dict(sorted({**blocked, **allocation.impossible}.items()))
    t_alloc = time.perf_counter()
    if impossible:
        scene = remaining_scene(plan.scene, event, tuple(impossible))
    delays = event.delays
    for attempt in range(MAX_STRETCHES + 1):
        try:
            guesses = {
                r.drone: _guess(
                    scene,
                    mission.drone(r.drone),
                    r.route,
                    event.states[r.drone],
                    delays.get(r.drone, 0.0),
                    t0,
                    segments,
                )
                for r in routes
            }
            break
        except GuessInfeasible as exc:
            failed = exc
        if attempt == MAX_STRETCHES:
            raise InfeasibleError(
                f"replan at t = {t0:g} s: no initial-guess trajectory fits the remaining "
                f"schedule even stretched x{stretch:.3g}: {failed}"
            )
        stretch *= STRETCH
        limit = mission.horizon_s - mission.home_hold_s - t0
        stretched = _stretched(allocation, stretch)
        if any(r.route.return_s > limit + 1e-9 for r in stretched):
            raise InfeasibleError(
                f"replan at t = {t0:g} s: no initial-guess trajectory fits the remaining "
                f"schedule ({failed}) and stretching it would end after the deadline"
            )
        routes = stretched
    t_guess = time.perf_counter()
    windows = tuple(
        TaskWindow(v.task, v.kind, r.drone, t0 + v.start_s, t0 + v.end_s, v.reversed)
        for r in routes
        for v in r.route.visits
    )
    start = {
        r.drone: StartState(
            event.states[r.drone].position_m,
            (0.0, 0.0, 0.0) if r.drone in delays else event.states[r.drone].velocity_mps,
        )
        for r in routes
    }
    problem = RefineProblem(
        scene=scene,
        windows=windows,
        guesses=guesses,
        home_from_s={r.drone: t0 + r.route.return_s for r in routes},
        start_time_s=t0,
        start=start,
        hold_until_s={name: t0 + d for name, d in delays.items()},
    )
    refine_settings = RefineSettings(
        max_iterations=settings.max_iterations,
        smoothing=mission.solver.smoothing,
        tolerance=settings.tolerance,
        max_rounds=settings.max_rounds,
        prune_distance_m=max(
            settings.prune_fraction * math.dist(mission.workspace.lo, mission.workspace.hi),
            2.0 * mission.safety.separation_m,
        ),
    )
    new = refine(problem, refine_settings, progress)
    if impossible:
        new = dataclasses.replace(
            new,
            satisfied=False,
            reason=(
                f"{len(impossible)} task(s) cannot be done in the time left: "
                + ", ".join(sorted(impossible))
                + (f"; {new.reason}" if new.reason else "")
            ),
        )
    done = time.perf_counter()
    info = {
        "start_time_s": t0,
        "event": recorded.to_dict(),
        "done_tasks": sorted(event.done_tasks),
        "lost_drones": sorted(event.lost),
        "remaining_tasks": sorted(scene.task_names),
        "impossible_tasks": [
            {"task": name, "reason": reason} for name, reason in sorted(impossible.items())
        ],
        "stretch_factor": stretch,
        "allocation": {
            "method": "pyvrp",
            "routes": [
                {
                    "drone": r.drone,
                    "available_s": t0 + r.available_s,
                    "tasks": list(r.route.tasks),
                    "return_s": t0 + r.route.return_s,
                }
                for r in routes
            ],
        },
    }
    timings = {
        "allocate_s": t_alloc - began,
        "guess_s": t_guess - t_alloc,
        "refine_s": done - t_guess,
        "total_s": done - began,
    }
    new = dataclasses.replace(new, timings={**new.timings, "replan_total_s": done - began})
    return ReplanResult(new, dict(sorted(impossible.items())), info, timings)


def _artefact(kind: str, body: dict[str, Any], provenance: dict[str, Any]) -> Any:
    """Validate a new artefact exactly as it will be written (floats rounded)."""
    import json

    from stlmission.artefacts import make_document, parse_document
    from stlmission.artefacts.io import dumps

    text = dumps(make_document(kind, body, provenance))
    return parse_document(json.loads(text), f"{kind} (being written)")


def solver_versions() -> dict[str, str]:
    """Versions of the solvers a replan uses, for the provenance."""
    from importlib import metadata

    import casadi

    return {
        "casadi": str(getattr(casadi, "__version__", "unknown")),
        "ipopt": "casadi-bundled",
        "linear_solver": "mumps",
        "highs": metadata.version("highspy"),
    }


def replan_stage(
    plan_doc: Any,
    plan: Plan,
    event: Event,
    settings: ReplanSettings | None = None,
    progress: Progress | None = None,
    source: str = "<event>",
) -> tuple[ReplanResult, Any]:
    """Replan, retrying below ζ (:func:`stlmission.replan_policy.assured_replan`), and
    build the new ``plan`` artefact (``stlmission replan``).

    Its provenance records the parent plan's hash (input ``plan``) and the canonical
    hash of the normalised event (input ``event``, :meth:`Event.to_dict`).
    """
    from stlmission.artefacts import make_provenance
    from stlmission.replan_policy import assured_replan

    settings = settings or ReplanSettings()
    result = assured_replan(plan, event, settings, progress=progress, source=source).result
    provenance = make_provenance(
        "replan",
        {"plan": plan_doc, "event": event.to_dict()},
        options=dataclasses.asdict(settings),
        solvers=solver_versions(),
    )
    return result, _artefact("plan", result.body(), provenance)
