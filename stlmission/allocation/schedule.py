r"""From tours to timed routes: task windows on the segment grid.

For drone :math:`d` with tour :math:`(j_1, \dots, j_m)`, starting home at :math:`t=0`,

.. math::

    a_k &= e_{k-1} + \sigma\, \tau_d(\text{exit}_{j_{k-1}} \to \text{entry}_{j_k})
        && \text{(arrive; } e_0 = 0\text{)} \\
    s_k &= T \lceil a_k / T \rceil,\quad e_k = s_k + W_{j_k}
        && \text{(window start and end)} \\
    r &= T \lceil (e_m + \sigma\,\tau_d(\text{exit}_{j_m} \to \text{home})) / T \rceil
        && \text{(return)}

(:math:`\tau_d` includes the scans' velocity ramps)
with :math:`T` the segment time, :math:`W_j` the node's window (dwell rounded up to the
grid, :mod:`stlmission.allocation.graph`) and :math:`\sigma \ge 1` the stretch factor the
initial-guess LP may ask for. Windows start on the grid because the optimiser's waypoints
are on it; the drone waits (hovers) until the window opens. Each leg's via-points get the
time at which the rest-to-rest flight estimate reaches them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from stlmission.allocation.graph import TaskGraph, TaskKind, polyline_times, route_polyline
from stlmission.kernel._types import Vec3
from stlmission.kernel.artefacts.codec import JsonCodec
from stlmission.kernel.errors import InfeasibleError
from stlmission.maths.dynamics import Grid
from stlmission.model.scene import Scene


def ceil_to_grid(t: float, step: float) -> float:
    """Smallest multiple of ``step`` >= ``t`` (with a 1e-9 tolerance against round-off)."""
    return step * math.ceil(t / step - 1e-9)


@dataclass(frozen=True)
class Visit(JsonCodec):
    """One task done by a drone: arrival, window start and end (seconds)."""

    task: str
    kind: TaskKind
    reversed: bool
    arrive_s: float
    start_s: float
    end_s: float


@dataclass(frozen=True)
class Leg(JsonCodec):
    """A transit: leaves at ``depart_s``, arrives at ``arrive_s`` after ``flight_s`` of
    flight, through the via-points ``via_m`` reached at ``via_s``."""

    depart_s: float
    arrive_s: float
    flight_s: float
    via_m: tuple[Vec3, ...]
    via_s: tuple[float, ...]


@dataclass(frozen=True)
class Route(JsonCodec):
    """A drone's timed tour. ``legs[k]`` leads to ``visits[k]``; the last leg goes home.

    ``flight_time_s`` is the time spent in transit (sum of the legs' flight times);
    ``return_s`` the time the drone is back home (on the grid).
    """

    drone: str
    visits: tuple[Visit, ...]
    legs: tuple[Leg, ...]
    return_s: float
    flight_time_s: float

    @property
    def tasks(self) -> tuple[str, ...]:
        return tuple(v.task for v in self.visits)


def timed_leg(
    graph: TaskGraph,
    a: int,
    b: int,
    depart: float,
    vmax: Any,
    amax: Any,
    stretch: float,
    ramp_out: float,
    ramp_in: float,
    drone: int | None = None,
) -> Leg:
    poly = route_polyline(graph, a, b, drone)
    times = polyline_times(poly, vmax, amax) + ramp_out
    times[-1] += ramp_in
    times = stretch * times
    via = tuple((float(p[0]), float(p[1]), float(p[2])) for p in poly[1:-1])
    return Leg(
        depart,
        depart + float(times[-1]),
        float(times[-1]),
        via,
        tuple(depart + float(t) for t in times[1:-1]),
    )


def build_routes(
    scene: Scene,
    graph: TaskGraph,
    tours: tuple[tuple[int, ...], ...],
    grid: Grid,
    stretch: float = 1.0,
) -> tuple[Route, ...]:
    """Timed routes of every drone for the MILP's ``tours`` (see module docs), windows
    and returns on the segments of ``grid``."""
    step = grid.segment_time_s
    routes = []
    for d, drone in enumerate(scene.mission.fleet):
        limits = drone.limits
        vmax, amax = limits.velocity, limits.acceleration
        t = 0.0
        prev = 0
        visits, legs = [], []
        for local in tours[d]:
            node = graph.nodes[local - 1]
            leg = timed_leg(
                graph,
                graph.exit_point(prev, d),
                node.entry,
                t,
                vmax,
                amax,
                stretch,
                float(graph.ramps[d, prev]),
                float(graph.ramps[d, local]),
                d,
            )
            start = ceil_to_grid(leg.arrive_s, step)
            end = start + node.window_s
            visits.append(Visit(node.task, node.kind, node.reversed, leg.arrive_s, start, end))
            legs.append(leg)
            t, prev = end, local
        if tours[d]:
            leg = timed_leg(
                graph,
                graph.exit_point(prev, d),
                d,
                t,
                vmax,
                amax,
                stretch,
                float(graph.ramps[d, prev]),
                0.0,
                d,
            )
            legs.append(leg)
            back = ceil_to_grid(leg.arrive_s, step)
        else:
            legs.append(Leg(0.0, 0.0, 0.0, (), ()))
            back = 0.0
        flight = float(sum(leg.flight_s for leg in legs))
        routes.append(Route(drone.name, tuple(visits), tuple(legs), back, flight))
    return tuple(routes)


def check_deadlines(scene: Scene, routes: tuple[Route, ...]) -> None:
    """Raise InfeasibleError naming the first drone back after the horizon or its
    endurance, and by how much."""
    horizon = scene.mission.horizon_s
    for route, drone in zip(routes, scene.mission.fleet):
        if route.return_s > horizon + 1e-9:
            late = route.return_s - horizon
            raise InfeasibleError(
                f"{route.drone} would return at {route.return_s:.1f} s, {late:.1f} s after "
                f"the deadline horizon_s = {horizon:g} s; its tour ({_tour_text(route)}) does "
                "not fit: lengthen horizon_s, add drones or use faster ones"
            )
        if drone.endurance_s is not None and route.return_s > drone.endurance_s + 1e-9:
            late = route.return_s - drone.endurance_s
            raise InfeasibleError(
                f"{route.drone} would return at {route.return_s:.1f} s, {late:.1f} s beyond "
                f"its endurance_s = {drone.endurance_s:g} s; its tour ({_tour_text(route)}) "
                "does not fit: add drones or allow more endurance"
            )


def _tour_text(route: Route) -> str:
    names = list(route.tasks)
    shown = ", ".join(names[:6]) + (f", ... {len(names) - 6} more" if len(names) > 6 else "")
    return f"{len(names)} tasks: {shown}"
