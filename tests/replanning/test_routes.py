"""The replan's route cache: the whole remaining problem's routes planned once, read by
every re-allocation of the replan."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from stlmission.allocation.graph import segments_hit_boxes
from stlmission.model.events import Event
from stlmission.replanning import allocate_remaining, remaining_scene
from stlmission.replanning.remaining import RouteCache
from stlmission.replanning.warm import restricted_scene
from tests.replanning.support import done_by, states_at


def test_routes_are_planned_once_and_sub_problems_read_them(
    mock_plan: Any, monkeypatch: pytest.MonkeyPatch
) -> None:
    import stlmission.allocation.graph as graph

    _, plan, _ = mock_plan
    t = 10.0
    event = Event(t, states_at(plan, t), done_by(plan, t))
    scene = remaining_scene(plan.scene, event)
    grid = plan.scene.mission.solver.grid
    alone = allocate_remaining(scene, event, grid, plan.windows)
    calls: list[int] = []
    real = graph.plan_routes

    def counted(*args: Any, **kwargs: Any) -> Any:
        calls.append(1)
        return real(*args, **kwargs)

    monkeypatch.setattr(graph, "plan_routes", counted)
    cache = RouteCache(scene, event)
    first = plan.drones[0].name
    mine = {w.task for w in plan.windows if w.drone == first and w.task in scene.task_names}
    sub = restricted_scene(scene, (first,), mine)
    part = allocate_remaining(sub, event, grid, plan.windows, cache)
    whole = allocate_remaining(scene, event, grid, plan.windows, cache)
    assert len(calls) == 1
    # The whole problem's routes are the ones it would plan itself: same allocation.
    assert whole.tours == alone.tours and whole.impossible == alone.impossible
    # A sub-problem's routes (read from the whole's) avoid every obstacle.
    lo = np.asarray([o.lo for o in scene.obstacles], dtype=float).reshape(-1, 3)
    hi = np.asarray([o.hi for o in scene.obstacles], dtype=float).reshape(-1, 3)
    points = part.remaining.points
    for a in range(len(points)):
        for b in range(len(points)):
            poly = np.vstack([points[a], part.remaining.routes[a][b], points[b]])
            assert not segments_hit_boxes(poly[:-1], poly[1:], lo, hi).any()
