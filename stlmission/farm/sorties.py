r"""Sorties of a farm: which drone flies which turbine's tasks, when, on which battery.

Two levels (``docs/decisions/farm_sorties.md`` says why not PyVRP's multi-trip model):

1. **Sorties per turbine** (:func:`turbine_sorties`). The turbine's site mission with
   its station's drones at their pads gives the task graph of a mission
   (:func:`~stlmission.allocation.graph.build_task_graph`, routes around the turbine's
   obstacle boxes). Its routing problem on the slowest drone's times
   :math:`\bar R_{ij} = \max_d R_{ij|d}` is copied once per possible sortie, the
   battery swap :math:`s` added to every leg out of the station and to the limit
   (:math:`E - r + s`, the usable battery), and PyVRP minimises the total: flying time
   plus one swap per sortie. Each non-empty tour is a sortie any of the station's drones
   can fly within its usable battery.
2. **The day's schedule** (:func:`schedule`). A list schedule: sorties in decreasing
   order of length, each given to the drone that would finish it first, after a swap
   at its station (one crew per ``capacity``; a drone's first sortie needs none) and
   when no other sortie is at its turbine (one sortie per turbine airspace at a time).
   Several orders are tried; the least (makespan, flying time) is kept.

Lower bound of the makespan, valid for any allocation: each turbine's tasks need at
least :math:`W_t = \sum_j \min_i \bar R^{\min}_{ij} + \min_j R_{j0}` of flight (every
task entered once, one return), so at least :math:`k_t = \lceil W_t / (E-r) \rceil`
sorties; the fleet's work bound :math:`(\sum_t W_t + s\max(0, \sum_t k_t - |D|))/|D|`,
the crews' bound :math:`s \max(0, \sum_t k_t - |D|) / c` and the longest single task's
there-and-back. ``schedule_bound_s`` bounds any schedule of the sorties chosen: the
same bound on their slots, the busiest drone's and each turbine's airspace
(:func:`_chosen_bound`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from stlmission.allocation.graph import build_task_graph
from stlmission.allocation.heuristic import HeuristicSettings, RoutingProblem, solve_routing
from stlmission.allocation.problem import routing_problem
from stlmission.geometry import extract_scene
from stlmission.kernel.errors import InfeasibleError
from stlmission.model.farm import FarmDrone, FarmMission, FarmTurbine, clock
from stlmission.model.scene import Obstacle


@dataclass(frozen=True)
class TurbineSorties:
    """Level 1 of one turbine: its tasks split into sorties.

    ``durations_s[k][d]`` is sortie ``k``'s time slot when flown by the station's drone
    ``d`` (take-off to the end of the landing hold, on the segment grid, with the
    farm's ``sortie_slack``); ``work_bound_s`` the least flight any split needs (with
    the landing holds of ``min_sorties``), ``longest_task_s`` the longest of the tasks'
    least sorties.
    """

    turbine: str
    station: str
    drones: tuple[str, ...]
    tasks: tuple[tuple[str, ...], ...]
    durations_s: tuple[tuple[float, ...], ...]
    tour_s: tuple[tuple[float, ...], ...]
    work_bound_s: float
    min_sorties: int
    longest_task_s: float

    def __post_init__(self) -> None:
        if len(self.tasks) != len(self.durations_s):
            raise ValueError("Expected one duration row per sortie.")
        if self.min_sorties < 1:
            raise ValueError("Expected min_sorties >= 1.")


@dataclass(frozen=True)
class ScheduledSortie:
    """One sortie of the day: times are seconds since midnight."""

    name: str
    drone: str
    turbine: str
    station: str
    tasks: tuple[str, ...]
    start_s: float
    duration_s: float
    tour_s: float
    swap_start_s: float | None

    def __post_init__(self) -> None:
        if self.duration_s <= 0:
            raise ValueError("Expected duration_s > 0.")
        if not self.tasks:
            raise ValueError("Expected at least one task.")

    @property
    def end_s(self) -> float:
        return self.start_s + self.duration_s

    def summary(self) -> str:
        return (
            f"{self.name}: {self.drone} at {self.turbine} {clock(self.start_s)}-"
            f"{clock(self.end_s)} ({self.duration_s:.0f} s, {len(self.tasks)} tasks)"
        )


@dataclass(frozen=True)
class Schedule:
    """The day's sorties and how good the schedule is."""

    sorties: tuple[ScheduledSortie, ...]
    makespan_s: float
    flying_s: float
    lower_bound_s: float
    schedule_bound_s: float
    order: str

    @property
    def gap(self) -> float:
        return max(0.0, (self.makespan_s - self.lower_bound_s) / self.makespan_s)

    def summary(self) -> str:
        drones = len({s.drone for s in self.sorties})
        return (
            f"{len(self.sorties)} sorties by {drones} drones, makespan {self.makespan_s:.0f} s "
            f"(lower bound {self.lower_bound_s:.0f} s, gap {100 * self.gap:.1f} %), "
            f"flying {self.flying_s:.0f} s"
        )


def station_of(farm: FarmMission, turbine: FarmTurbine) -> str:
    """The station with the pad nearest the turbine's tower (ties: first station)."""
    best = min(
        farm.stations,
        key=lambda s: min(math.dist(p[:2], turbine.position_m[:2]) for p in s.pads_m),
    )
    return best.name


def turbine_sorties(
    farm: FarmMission, turbine: FarmTurbine, seed: int = 0
) -> tuple[TurbineSorties, tuple[Obstacle, ...]]:
    """Split ``turbine``'s tasks into sorties of its station's drones (level 1); also
    the turbine's obstacle boxes (for the scenes of sorties that pass near it).

    Raises
    ------
    InfeasibleError
        A task that no drone of the station can fly there and back on one battery.
    """
    station = farm.station(station_of(farm, turbine))
    drones = tuple(d for d in farm.fleet if d.station == station.name)
    if not drones:
        raise InfeasibleError(
            f"turbine {turbine.name}: its nearest station {station.name} has no drones"
        )
    mission = farm.site_mission(turbine, drones)
    grid = mission.solver.grid
    scene = extract_scene(mission)
    graph = build_task_graph(scene, grid)
    per_drone = routing_problem(scene, graph, grid=grid)
    hold = mission.home_hold_s
    usable = min(d.battery.usable_s for d in drones) - hold
    slowest = per_drone.weights.max(axis=0)
    names = scene.task_names
    there_back = slowest[0, 1:] + slowest[1:, 0]
    for nodes in per_drone.task_nodes():
        if min(there_back[k - 1] for k in nodes) > usable + 1e-9:
            task = names[int(per_drone.node_task[nodes[0] - 1])]
            raise InfeasibleError(
                f"turbine {turbine.name}: task {task} takes at least "
                f"{min(there_back[k - 1] for k in nodes):.0f} s there and back from station "
                f"{station.name}, more than the usable battery minus the landing hold "
                f"({usable:.0f} s)"
            )
    swap = station.swap_s
    count = len(names)  # never more sorties than tasks
    weights = np.repeat(slowest[None], count, axis=0)
    weights[:, 0, 1:] += swap
    problem = RoutingProblem(
        weights,
        per_drone.node_task,
        per_drone.twins,
        np.full(count, usable + swap),
        per_drone.step_s,
    )
    found = solve_routing(problem, objective="total", settings=HeuristicSettings(seed=seed))
    if not found.feasible:
        raise InfeasibleError(
            f"turbine {turbine.name}: no split of its tasks into sorties within the usable "
            f"battery was found"
        )
    tours = [t for t in found.tours if t]
    step = per_drone.step_s
    tasks, durations, tour_times = [], [], []
    for tour in tours:
        tasks.append(tuple(names[int(per_drone.node_task[k - 1])] for k in tour))
        row, tour_row = [], []
        for d, drone in enumerate(drones):
            flight = per_drone.tour_cost(d, tour)
            slot = step * math.ceil((farm.sortie_slack * flight + hold) / step - 1e-9)
            row.append(min(slot, step * math.floor(drone.battery.usable_s / step + 1e-9)))
            tour_row.append(flight)
        durations.append(tuple(row))
        tour_times.append(tuple(tour_row))
    work = _work_bound(per_drone.weights, per_drone)
    least = max(1, math.ceil(work / usable - 1e-9))
    return TurbineSorties(
        turbine=turbine.name,
        station=station.name,
        drones=tuple(d.name for d in drones),
        tasks=tuple(tasks),
        durations_s=tuple(durations),
        tour_s=tuple(tour_times),
        work_bound_s=work + hold * least,
        min_sorties=least,
        longest_task_s=_longest_task(per_drone.weights.min(axis=0), per_drone) + hold,
    ), scene.obstacles


def _work_bound(weights: np.ndarray, problem: RoutingProblem) -> float:
    """Least total flight over any split: every task entered once (cheapest entry over
    drones, predecessors and directions), one return to the station."""
    w = np.where(np.isfinite(weights), weights, np.inf).min(axis=0)
    n = w.shape[0] - 1
    enter = w.copy()
    enter[np.arange(n + 1), np.arange(n + 1)] = np.inf
    for k in range(1, n + 1):
        twin = int(problem.twins[k])
        if twin >= 0:
            enter[twin, k] = np.inf
    cheapest = enter[:, 1:].min(axis=0)
    total = sum(float(min(cheapest[k - 1] for k in nodes)) for nodes in problem.task_nodes())
    return total + float(w[1:, 0].min())


def _longest_task(fastest: np.ndarray, problem: RoutingProblem) -> float:
    """The longest of the tasks' cheapest there-and-back flights (on the fastest
    drone's times): some sortie lasts at least that."""
    there_back = fastest[0, 1:] + fastest[1:, 0]
    return float(max(min(there_back[k - 1] for k in nodes) for nodes in problem.task_nodes()))


# --------------------------------------------------------------------------- level 2


def _earliest(start: float, length: float, busy: list[tuple[float, float]], capacity: int) -> float:
    """Earliest time >= ``start`` at which ``[t, t + length)`` overlaps fewer than
    ``capacity`` of the ``busy`` intervals at every instant (the occupancy of a window
    peaks at its start or where a busy interval begins)."""
    for t in sorted({start, *(b for _, b in busy if b > start)}):
        points = [t, *(a for a, _ in busy if t < a < t + length)]
        if all(sum(1 for a, b in busy if a <= p < b) < capacity for p in points):
            return t
    raise AssertionError("the end of the last busy interval is always free")


def schedule(
    farm: FarmMission,
    per_turbine: tuple[TurbineSorties, ...],
    *,
    not_before: dict[str, float] | None = None,
) -> Schedule:
    """The day's schedule of every turbine's sorties (level 2).

    ``not_before`` holds the earliest start of some sorties (by name): the separation
    repair (:func:`stlmission.farm.certificate.separate`) delays a sortie whose flight
    comes too close to another's.

    Raises
    ------
    InfeasibleError
        The sorties do not fit in the day's window.
    """
    jobs = [(t, k) for t in per_turbine for k in range(len(t.tasks))]
    orders = {
        "longest first": sorted(
            jobs, key=lambda j: (-max(j[0].durations_s[j[1]]), sortie_name(*j))
        ),
        "farthest first": sorted(jobs, key=lambda j: (-min(j[0].tour_s[j[1]]), sortie_name(*j))),
        "file order": jobs,
    }
    best: tuple[tuple[float, float], str, list[ScheduledSortie]] | None = None
    for label, order in orders.items():
        sorties = _list_schedule(farm, order, not_before or {})
        end = max(s.end_s for s in sorties)
        key = (end, sum(s.duration_s for s in sorties))
        if best is None or key < best[0]:
            best = (key, label, sorties)
    assert best is not None
    return _finish(farm, per_turbine, best[2], best[1])


def _finish(
    farm: FarmMission,
    per_turbine: tuple[TurbineSorties, ...],
    sorties: list[ScheduledSortie],
    label: str,
) -> Schedule:
    sorties = sorted(sorties, key=lambda s: (s.start_s, s.drone))
    end = max(s.end_s for s in sorties)
    flying = sum(s.duration_s for s in sorties)
    makespan = end - farm.window.start_s
    if end > farm.window.end_s + 1e-9:
        raise InfeasibleError(
            f"the day's sorties end at {clock(end)}, after the window's end "
            f"{clock(farm.window.end_s)} ({makespan:.0f} s of work for a window of "
            f"{farm.window.length_s:.0f} s): add drones, stations or crews, or lengthen it"
        )
    return Schedule(
        sorties=tuple(sorties),
        makespan_s=makespan,
        flying_s=flying,
        lower_bound_s=min(makespan, lower_bound(farm, per_turbine)),
        schedule_bound_s=min(makespan, _chosen_bound(farm, per_turbine)),
        order=label,
    )


def sortie_name(turbine: TurbineSorties, k: int) -> str:
    """The name of the turbine's sortie ``k`` (from 0): ``<turbine>_s<k+1>``."""
    return f"{turbine.turbine}_s{k + 1}"


def retime(
    farm: FarmMission,
    per_turbine: tuple[TurbineSorties, ...],
    current: Schedule,
    not_before: dict[str, float],
    *,
    booked: tuple[ScheduledSortie, ...] = (),
    opens: dict[str, float] | None = None,
) -> Schedule:
    """``current`` with the same drones and order, each sortie at its earliest start
    under the same rules and ``not_before`` (the plans do not change: a sortie's
    trajectory is relative to its start); ``booked`` sorties stay as they are."""
    by_name = {sortie_name(t, k): (t, k) for t in per_turbine for k in range(len(t.tasks))}
    fixed_names = {s.name for s in booked}
    order = [by_name[s.name] for s in current.sorties if s.name not in fixed_names]
    fixed = {s.name: s.drone for s in current.sorties}
    sorties = _list_schedule(farm, order, not_before, fixed, booked=booked, opens=opens)
    return _finish(farm, per_turbine, sorties, current.order)


def reschedule(
    farm: FarmMission,
    per_turbine: tuple[TurbineSorties, ...],
    booked: tuple[ScheduledSortie, ...],
    rest: tuple[str, ...],
    *,
    opens_s: float,
    lost: frozenset[str] = frozenset(),
    not_before: dict[str, float] | None = None,
) -> Schedule:
    """The rest of a day: the sorties named in ``rest`` scheduled after the ``booked``
    ones (kept as they are), in the order given, by the rules of :func:`schedule`, on the
    drones not ``lost``, none swapping or taking off before ``opens_s``.

    Raises
    ------
    InfeasibleError
        No drone is left for a sortie, or the day no longer fits its window.
    """
    by_name = {sortie_name(t, k): (t, k) for t in per_turbine for k in range(len(t.tasks))}
    for name in rest:
        if all(d in lost for d in by_name[name][0].drones):
            raise InfeasibleError(f"no drone of its station is left for sortie {name}")
    order = [by_name[name] for name in rest]
    opens = {name: opens_s for name in rest}
    sorties = _list_schedule(farm, order, not_before or {}, booked=booked, opens=opens, lost=lost)
    return _finish(farm, per_turbine, sorties, "replanned")


def _list_schedule(
    farm: FarmMission,
    order: list[tuple[TurbineSorties, int]],
    not_before: dict[str, float],
    fixed: dict[str, str] | None = None,
    *,
    booked: tuple[ScheduledSortie, ...] = (),
    opens: dict[str, float] | None = None,
    lost: frozenset[str] = frozenset(),
) -> list[ScheduledSortie]:
    """Give out the sorties of ``order`` one by one (module docstring). ``booked``
    sorties are taken as they are first; a sortie named in ``opens`` neither swaps nor
    takes off before its time; ``lost`` drones take none."""
    landed: dict[str, float | None] = {d.name: None for d in farm.fleet}
    crews: dict[str, list[tuple[float, float]]] = {s.name: [] for s in farm.stations}
    airspace: dict[str, list[tuple[float, float]]] = {}
    for s in sorted(booked, key=lambda s: s.start_s):
        if s.swap_start_s is not None:
            crews[s.station].append(
                (s.swap_start_s, s.swap_start_s + farm.station(s.station).swap_s)
            )
        airspace.setdefault(s.turbine, []).append((s.start_s, s.end_s))
        landed[s.drone] = max(landed[s.drone] or -math.inf, s.end_s)
    opens = opens or {}
    out: list[ScheduledSortie] = list(booked)
    drones: dict[str, FarmDrone] = {d.name: d for d in farm.fleet}
    for t, k in order:
        name = sortie_name(t, k)
        station = farm.station(t.station)
        best: tuple[float, int, float, float | None] | None = None
        for d, drone_name in enumerate(t.drones):
            if (fixed is not None and fixed[name] != drone_name) or drone_name in lost:
                continue
            length = t.durations_s[k][d]
            opening = opens.get(name, -math.inf)
            earliest = max(farm.window.start_s, not_before.get(name, -math.inf), opening)
            swap_at: float | None = None
            last = landed[drone_name]
            if last is not None:
                swap_at = _earliest(
                    max(last, opening), station.swap_s, crews[station.name], station.capacity
                )
                earliest = max(earliest, swap_at + station.swap_s)
            start = _earliest(earliest, length, airspace.get(t.turbine, []), 1)
            key = (start + length, d, start, swap_at)
            if best is None or key[:2] < best[:2]:
                best = key
        assert best is not None
        end, d, start, swap_at = best
        drone = drones[t.drones[d]]
        if swap_at is not None:
            crews[station.name].append((swap_at, swap_at + station.swap_s))
        airspace.setdefault(t.turbine, []).append((start, end))
        landed[drone.name] = end
        out.append(
            ScheduledSortie(
                name=name,
                drone=drone.name,
                turbine=t.turbine,
                station=t.station,
                tasks=t.tasks[k],
                start_s=start,
                duration_s=end - start,
                tour_s=t.tour_s[k][d],
                swap_start_s=swap_at,
            )
        )
    return out


def _bound(farm: FarmMission, work: float, sorties: int, longest: float) -> float:
    drones = len(farm.fleet)
    swaps = max(0, sorties - drones)
    swap = min(s.swap_s for s in farm.stations)
    crews = sum(s.capacity for s in farm.stations)
    return max((work + swap * swaps) / drones, swap * swaps / crews, longest)


def lower_bound(farm: FarmMission, per_turbine: tuple[TurbineSorties, ...]) -> float:
    """A lower bound of the makespan over every split and schedule (module docstring)."""
    work = sum(t.work_bound_s for t in per_turbine)
    sorties = sum(t.min_sorties for t in per_turbine)
    longest = max(t.longest_task_s for t in per_turbine)
    step = farm.solver.segment_time_s
    return step * math.ceil(_bound(farm, work, sorties, longest) / step - 1e-6)


def _chosen_bound(farm: FarmMission, per_turbine: tuple[TurbineSorties, ...]) -> float:
    """The same bound for the sorties chosen (their shortest slots over the drones), and
    two that only fixed sorties allow: some drone flies at least :math:`q = \\lceil S/|D|
    \rceil` of the :math:`S` sorties, so at least the :math:`q` shortest slots and the
    :math:`q - 1` swaps between them; a turbine's sorties never overlap, so at least
    the sum of each turbine's slots."""
    slots = [min(row) for t in per_turbine for row in t.durations_s]
    q = math.ceil(len(slots) / len(farm.fleet))
    swap = min(s.swap_s for s in farm.stations)
    busiest = sum(sorted(slots)[:q]) + swap * (q - 1)
    airspace = max(sum(min(row) for row in t.durations_s) for t in per_turbine)
    return max(_bound(farm, sum(slots), len(slots), max(slots)), busiest, airspace)
