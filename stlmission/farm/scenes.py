"""A sortie as an ordinary mission: its turbine, its share of the tasks, its drone at
its pad, and the obstacles of its way there and back.

A sortie is a one-drone mission of its turbine, from its drone's pad and back within
its time slot, whose obstacles also hold every other turbine near its way (within
:data:`CORRIDOR_M` plus that turbine's reach of the straight line from the pad) and
the pads of the other drones (:func:`pad_boxes`: a drone stands there between
sorties). Turbines left out of a sortie's scene are checked by the farm's certificate
(``clear`` clauses).
"""

from __future__ import annotations

import dataclasses
import math

from stlmission.farm.sorties import ScheduledSortie
from stlmission.model.farm import FarmMission, Tasks
from stlmission.model.mission import Mission
from stlmission.model.scene import Obstacle

#: Another turbine is put into a sortie's scene when its tower is within this distance
#: (plus its rotor's reach) of the straight line from the pad to the sortie's turbine.
CORRIDOR_M = 100.0


def sortie_tasks(tasks: Tasks, names: tuple[str, ...]) -> Tasks:
    """The share of ``tasks`` named in ``names`` (a sortie's tasks)."""
    pylon = blades = None
    if tasks.pylon is not None:
        targets = tuple(t for t in tasks.pylon.targets if t.name in names)
        pylon = dataclasses.replace(tasks.pylon, targets=targets) if targets else None
    if tasks.blades is not None:
        scans = tuple(s for s in tasks.blades.scans if s.name in names)
        blades = dataclasses.replace(tasks.blades, scans=scans) if scans else None
    return Tasks(tasks.home_half_size_m, tasks.home_hold_s, pylon, blades)


def sortie_mission(farm: FarmMission, sortie: ScheduledSortie) -> Mission:
    """The one-drone mission of ``sortie``: its turbine, its tasks, its drone at its pad,
    horizon = its time slot (on the segment grid)."""
    turbine = farm.turbine(sortie.turbine)
    drone = next(d for d in farm.fleet if d.name == sortie.drone)
    tasks = sortie_tasks(farm.tasks_of(turbine), sortie.tasks)
    return farm.site_mission(
        turbine,
        (drone,),
        horizon_s=sortie.duration_s,
        tasks=tasks,
        name=f"{farm.name}_{sortie.name}",
    )


def _segment_distance(p: tuple[float, ...], a: tuple[float, ...], b: tuple[float, ...]) -> float:
    """Horizontal distance from ``p`` to the segment ``a``-``b``."""
    ax, ay, bx, by, px, py = a[0], a[1], b[0], b[1], p[0], p[1]
    dx, dy = bx - ax, by - ay
    length2 = dx * dx + dy * dy
    u = 0.0 if length2 == 0 else max(0.0, min(1.0, ((px - ax) * dx + (py - ay) * dy) / length2))
    return math.hypot(px - ax - u * dx, py - ay - u * dy)


def reach_m(obstacles: tuple[Obstacle, ...], position: tuple[float, ...]) -> float:
    """How far a turbine's obstacle boxes reach horizontally from its tower."""
    reach = 0.0
    for box in obstacles:
        for x in (box.lo[0], box.hi[0]):
            for y in (box.lo[1], box.hi[1]):
                reach = max(reach, math.hypot(x - position[0], y - position[1]))
    return reach


def neighbours(
    farm: FarmMission, sortie: ScheduledSortie, obstacles: dict[str, tuple[Obstacle, ...]]
) -> tuple[str, ...]:
    """The other turbines near the sortie's way between its pad and its turbine."""
    drone = next(d for d in farm.fleet if d.name == sortie.drone)
    pad = farm.pad_of(drone)
    target = farm.turbine(sortie.turbine).position_m
    out = []
    for t in farm.turbines:
        if t.name == sortie.turbine:
            continue
        reach = reach_m(obstacles[t.name], t.position_m)
        if _segment_distance(t.position_m, pad, target) < reach + CORRIDOR_M:
            out.append(t.name)
    return tuple(out)


def prefixed(name: str, boxes: tuple[Obstacle, ...]) -> tuple[Obstacle, ...]:
    return tuple(dataclasses.replace(b, name=f"{name}_{b.name}") for b in boxes)


def pad_boxes(farm: FarmMission, drone: str) -> tuple[Obstacle, ...]:
    """Keep-out boxes over the other drones' pads (where they stand between sorties):
    ``separation_m`` around the pad horizontally, from the ground to that above it."""
    gamma = farm.safety.separation_m
    out = []
    for other in farm.fleet:
        if other.name == drone:
            continue
        x, y, z = farm.pad_of(other)
        lo = (x - gamma, y - gamma, farm.workspace.lo[2])
        out.append(Obstacle(f"pad_{other.name}", "pad", lo, (x + gamma, y + gamma, z + gamma)))
    return tuple(out)
