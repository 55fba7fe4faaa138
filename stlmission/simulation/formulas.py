"""The formulas the simulation adds for what happened: new obstacles and tasks."""

from __future__ import annotations

from collections.abc import Callable

from stlmission.maths.stl import (
    Always,
    Box,
    Environment,
    Eventually,
    Formula,
    InBox,
    Interval,
    Or,
    OutBox,
)
from stlmission.model.events import (
    NewObstacle,
    NewPylon,
)
from stlmission.model.labels import ClauseKind
from stlmission.model.scene import Scene
from stlmission.spec import Clause, build_environment

Progress = Callable[[str], None]


def drones_of(formula: Formula) -> tuple[str, ...]:
    """The drones ``formula`` names, in order of first appearance."""
    names: list[str] = []
    for node in formula.subformulas():
        of = getattr(node, "drones", None)
        if callable(of):
            names += [n for n in of() if n not in names]
    return tuple(names)


def pylon_visit(p: NewPylon, drones: list[str]) -> Formula:
    """Some drone of ``drones`` dwells ``dwell_s`` in the new pylon's box."""
    visits = tuple(Always(Interval(0.0, p.dwell_s), InBox(d, p.name)) for d in drones)
    return visits[0] if len(visits) == 1 else Or(visits)


def new_region_clauses(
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
            visit = Eventually(Interval(lo, hi), pylon_visit(p, drones))
            out.append(Clause(p.name, ClauseKind.PYLON, None, visit))
    return out


def environment_with(
    scene: Scene, obstacles: list[tuple[NewObstacle, float]], pylons: list[tuple[NewPylon, float]]
) -> Environment:
    """The scene's regions plus the obstacles and pylon boxes that appeared since."""
    env = build_environment(scene)
    boxes = dict(env.boxes)
    for o, _ in obstacles:
        boxes[o.name] = Box(o.lo, o.hi)
    for p, _ in pylons:
        boxes[p.name] = Box(p.lo(), p.hi())
    return Environment(boxes=boxes, segments=dict(env.segments), paths=dict(env.paths))
