"""The formulas the simulation adds for what happened: new obstacles and tasks."""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

from stlmission.events import (
    NewObstacle,
    NewPylon,
)

if TYPE_CHECKING:
    from stlmission.scene import Scene
    from stlmission.spec import Clause
    from stlmission.stl import Environment, Formula

Progress = Callable[[str], None]


def _drones_of(formula: Formula) -> tuple[str, ...]:
    names: list[str] = []
    for node in formula.subformulas():
        of = getattr(node, "drones", None)
        if callable(of):
            names += [n for n in of() if n not in names]
    return tuple(names)


def _pylon_visit(p: NewPylon, drones: list[str]) -> Formula:
    from stlmission.stl import Always, InBox, Interval, Or

    visits = tuple(Always(Interval(0.0, p.dwell_s), InBox(d, p.name)) for d in drones)
    return visits[0] if len(visits) == 1 else Or(visits)


def _new_region_clauses(
    scene: Scene,
    obstacles: list[tuple[NewObstacle, float]],
    pylons: list[tuple[NewPylon, float]],
    t0: float,
    ends: dict[str, float],
    drones: list[str],
    impossible: dict[str, str],
) -> list[Clause]:
    """Clauses for obstacles and tasks that appeared at known times (module docs), with
    the kinds of the spec's clauses (obstacles per drone, pylon tasks for any drone)."""
    from stlmission.spec import Clause, ClauseKind
    from stlmission.stl import Always, Eventually, Interval, OutBox

    horizon = scene.mission.horizon_s
    out: list[Clause] = []
    for o, appeared in obstacles:
        for d in drones:
            lo, hi = max(appeared, t0) - t0, ends[d] - t0
            if hi >= lo:
                avoid = Always(Interval(lo, hi), OutBox(d, o.name))
                out.append(Clause(f"new_obstacle_{o.name}_{d}", ClauseKind.OBSTACLES, d, avoid))
    for p, added in pylons:
        if p.name in impossible:
            continue
        lo, hi = max(added, t0) - t0, horizon - p.dwell_s - t0
        if hi >= lo:
            visit = Eventually(Interval(lo, hi), _pylon_visit(p, drones))
            out.append(Clause(p.name, ClauseKind.PYLON, None, visit))
    return out


def _environment(
    scene: Scene, obstacles: list[tuple[NewObstacle, float]], pylons: list[tuple[NewPylon, float]]
) -> Environment:
    from stlmission.spec import build_environment
    from stlmission.stl import Box, Environment

    env = build_environment(scene)
    boxes = dict(env.boxes)
    for o, _ in obstacles:
        boxes[o.name] = Box(o.lo, o.hi)
    for p, _ in pylons:
        boxes[p.name] = Box(p.lo(), p.hi())
    return Environment(boxes=boxes, segments=dict(env.segments), paths=dict(env.paths))
