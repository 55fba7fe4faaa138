"""Sorties: the battery of every sortie, cross-checked by brute force on a tiny farm; the
schedule's rules; the lower bound."""

from __future__ import annotations

import dataclasses
import itertools
import math
from pathlib import Path

import numpy as np
import pytest

from stlmission.farm.certificate import schedule_clauses
from stlmission.farm.sorties import _list_schedule, schedule, sortie_name, turbine_sorties
from stlmission.model.farm_parsing import load_farm

TINY = Path(__file__).with_name("tiny_farm.yaml")


@pytest.fixture(scope="module")
def tiny():  # type: ignore[no-untyped-def]
    farm = load_farm(TINY)
    per = tuple(turbine_sorties(farm, t)[0] for t in farm.turbines)
    return farm, per


def _routing(farm, turbine):  # type: ignore[no-untyped-def]
    from stlmission.allocation.graph import build_task_graph
    from stlmission.allocation.problem import routing_problem
    from stlmission.geometry import extract_scene

    mission = farm.site_mission(turbine)
    scene = extract_scene(mission)
    return scene, routing_problem(
        scene, build_task_graph(scene, mission.solver.grid), grid=mission.solver.grid
    )


def _best_tour(w: np.ndarray, nodes: list[list[int]]) -> float:
    """Brute force: the cheapest tour from the station over one node of each task."""
    best = math.inf
    for order in itertools.permutations(range(len(nodes))):
        for choice in itertools.product(*(nodes[t] for t in order)):
            seq = [0, *choice, 0]
            best = min(best, sum(w[a, b] for a, b in itertools.pairwise(seq)))
    return best


def _partitions(items: list[int]):  # type: ignore[no-untyped-def]
    if not items:
        yield []
        return
    first, rest = items[0], items[1:]
    for part in _partitions(rest):
        for i in range(len(part)):
            yield [*part[:i], [first, *part[i]], *part[i + 1 :]]
        yield [[first], *part]


def test_sorties_keep_the_battery_and_match_brute_force(tiny) -> None:  # type: ignore[no-untyped-def]
    farm, per = tiny
    for turbine, split in zip(farm.turbines, per):
        scene, problem = _routing(farm, turbine)
        hold = scene.mission.home_hold_s
        usable = min(d.battery.usable_s for d in farm.fleet)
        swap = farm.stations[0].swap_s
        slowest = problem.weights.max(axis=0)
        nodes = problem.task_nodes()
        names = scene.task_names
        # Every sortie's brute-force best tour fits the battery with its hold, and so does
        # its time slot, for every drone.
        for tasks, slots in zip(split.tasks, split.durations_s):
            chosen = [nodes[names.index(t)] for t in tasks]
            assert _best_tour(slowest, chosen) + hold <= usable + 1e-9
            assert all(slot <= usable + 1e-9 for slot in slots)
        assert sorted(t for tasks in split.tasks for t in tasks) == sorted(names)
        # Brute force over every split of the tasks: the least flying time plus swaps
        # among the splits whose sorties each fit the battery.
        best = math.inf
        for part in _partitions(list(range(len(nodes)))):
            tours = [_best_tour(slowest, [nodes[t] for t in group]) for group in part]
            if all(t + hold <= usable + 1e-9 for t in tours):
                best = min(best, sum(tours) + swap * len(tours))
        found = sum(
            _best_tour(slowest, [nodes[names.index(t)] for t in tasks]) + swap
            for tasks in split.tasks
        )
        assert found == pytest.approx(best)
        assert len(split.tasks) >= split.min_sorties
        assert split.work_bound_s <= best - swap * len(split.tasks) + hold * len(split.tasks) + 1e-9


def test_schedule_rules_hold_and_bound_is_below(tiny) -> None:  # type: ignore[no-untyped-def]
    farm, per = tiny
    day = schedule(farm, per)
    assert day.lower_bound_s <= day.schedule_bound_s + 1e-9 <= day.makespan_s + 1e-9
    assert all(c.holds for c in schedule_clauses(farm, list(day.sorties)))
    # Independent re-check of the rules from the sorties' times.
    station = farm.stations[0]
    for drone in farm.fleet:
        own = sorted((s for s in day.sorties if s.drone == drone.name), key=lambda s: s.start_s)
        assert own[0].swap_start_s is None
        for prev, nxt in itertools.pairwise(own):
            assert nxt.swap_start_s is not None
            assert prev.end_s <= nxt.swap_start_s
            assert nxt.swap_start_s + station.swap_s <= nxt.start_s
    swaps = [
        (s.swap_start_s, s.swap_start_s + station.swap_s) for s in day.sorties if s.swap_start_s
    ]
    for t in np.arange(farm.window.start_s, farm.window.end_s, 0.5):
        assert sum(a <= t < b for a, b in swaps) <= station.capacity
    for a, b in itertools.combinations(day.sorties, 2):
        if a.turbine == b.turbine:
            assert a.end_s <= b.start_s or b.end_s <= a.start_s


def test_a_day_too_short_is_infeasible(tiny) -> None:  # type: ignore[no-untyped-def]
    import dataclasses

    from stlmission.kernel.errors import InfeasibleError
    from stlmission.model.farm import DayWindow

    farm, per = tiny
    short = dataclasses.replace(
        farm, window=DayWindow(farm.window.start_s, farm.window.start_s + 60)
    )
    with pytest.raises(InfeasibleError, match="after the window's end"):
        schedule(short, per)


def test_a_task_beyond_one_battery_is_infeasible() -> None:
    import dataclasses

    from stlmission.kernel.errors import InfeasibleError

    farm = load_farm(TINY)
    weak = tuple(
        dataclasses.replace(d, battery=dataclasses.replace(d.battery, endurance_s=30.0))
        for d in farm.fleet
    )
    with pytest.raises(InfeasibleError, match="there and back from station van"):
        turbine_sorties(dataclasses.replace(farm, fleet=weak), farm.turbines[0])


def test_rest_of_the_day_after_a_lost_drone_and_a_late_sortie(tiny) -> None:  # type: ignore[no-untyped-def]
    from stlmission.farm.sorties import reschedule

    farm, per = tiny
    day = schedule(farm, per)
    first = min(day.sorties, key=lambda s: (s.start_s, s.name))
    t = first.start_s + 10.0
    booked = tuple(s for s in day.sorties if s.start_s < t and s.drone != "d2")
    rest = tuple(s.name for s in day.sorties if s not in booked)
    late = next(s.name for s in day.sorties if s.start_s >= t)
    again = reschedule(
        farm, per, booked, rest, opens_s=t, lost=frozenset({"d2"}), not_before={late: t + 30.0}
    )
    by_name = {s.name: s for s in again.sorties}
    assert {s.name for s in again.sorties} == {s.name for s in day.sorties}
    for s in booked:
        assert by_name[s.name] == s  # what flew stays as it flew
    for name in rest:
        s = by_name[name]
        assert s.drone != "d2" and s.start_s >= t
        assert s.swap_start_s is None or s.swap_start_s >= t
    assert by_name[late].start_s >= t + 30.0
    assert all(c.holds for c in schedule_clauses(farm, list(again.sorties)))


def test_no_drone_left_is_infeasible(tiny) -> None:  # type: ignore[no-untyped-def]
    from stlmission.farm.sorties import reschedule
    from stlmission.kernel.errors import InfeasibleError

    farm, per = tiny
    day = schedule(farm, per)
    names = tuple(s.name for s in day.sorties)
    with pytest.raises(InfeasibleError, match="no drone of its station is left"):
        reschedule(farm, per, (), names, opens_s=farm.window.start_s, lost=frozenset({"d1", "d2"}))


def test_sorties_are_the_same_for_the_same_seed(tiny) -> None:  # type: ignore[no-untyped-def]
    farm, per = tiny
    again = tuple(turbine_sorties(farm, t, farm.solver.seed)[0] for t in farm.turbines)
    assert again == per
    assert schedule(farm, again) == schedule(farm, per)
    other = tuple(turbine_sorties(farm, t, farm.solver.seed + 1)[0] for t in farm.turbines)
    for split in other:  # another seed: another search, the same rules
        assert all(
            slot <= farm.fleet[0].battery.usable_s for row in split.durations_s for slot in row
        )


def test_the_battery_clause_fails_for_a_slot_beyond_the_usable_battery(tiny) -> None:  # type: ignore[no-untyped-def]
    farm, per = tiny
    day = schedule(farm, per)
    first = day.sorties[0]
    usable = next(d for d in farm.fleet if d.name == first.drone).battery.usable_s
    longer = dataclasses.replace(first, duration_s=usable + 3.0)
    clauses = schedule_clauses(farm, [longer, *day.sorties[1:]])
    battery = next(c for c in clauses if c.name == f"battery({first.name})")
    assert battery.margin == pytest.approx(-3.0) and not battery.holds


def test_the_schedule_bound_is_below_every_schedule_of_the_sorties(tiny) -> None:  # type: ignore[no-untyped-def]
    # Brute force over every order and every drone for each sortie, each timed at its
    # earliest under the same rules: none beats the bound, and the list schedule is one.
    farm, per = tiny
    day = schedule(farm, per)
    jobs = [(t, k) for t in per for k in range(len(t.tasks))]
    best = math.inf
    for order in itertools.permutations(jobs):
        for drones in itertools.product(*(t.drones for t, _ in order)):
            fixed = {sortie_name(t, k): d for (t, k), d in zip(order, drones)}
            sorties = _list_schedule(farm, list(order), {}, fixed)
            best = min(best, max(s.end_s for s in sorties) - farm.window.start_s)
    assert day.schedule_bound_s <= best + 1e-9 <= day.makespan_s + 1e-9
    slots = sorted(min(row) for t in per for row in t.durations_s)
    q = math.ceil(len(slots) / len(farm.fleet))
    assert day.schedule_bound_s >= sum(slots[:q]) + farm.stations[0].swap_s * (q - 1)
