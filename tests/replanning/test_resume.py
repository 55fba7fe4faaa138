"""Resuming a task in progress: the rest of a dwell or sweep, and the local replan it allows."""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
import pytest

from stlmission.maths.stl import Trace, robustness
from stlmission.model.events import DelayedDrone, DroneState, Event
from stlmission.model.labels import TaskWindow
from stlmission.model.plan import Plan
from stlmission.model.scene import BladeScanTask
from stlmission.replanning import replan
from stlmission.replanning.warm import continued, remainder_task
from stlmission.spec import build_environment, fixed_spec, trace_of
from tests.replanning.support import done_by, states_at


def _mid_window(plan: Any, kind: str) -> tuple[TaskWindow, float]:
    """A window of ``kind`` and a grid time at least one segment inside it."""
    T = plan.scene.mission.solver.segment_time_s
    for w in sorted(plan.windows, key=lambda w: w.start_s):
        if w.kind != kind:
            continue
        for t in np.arange(w.start_s + T, w.end_s - T + 1e-9, T):
            return w, float(t)
    pytest.skip(f"no {kind} window two segments long")


def _task(scene: Any, name: str) -> Any:
    return next(t for t in (*scene.pylons, *scene.scans) if t.name == name)


def _state(plan: Any, drone: str, t: float) -> DroneState:
    s = plan.drone(drone).waypoints.evaluate(np.array([t]))
    return DroneState(tuple(s.p[0]), tuple(s.v[0]))


def _rest_clause(plan: Any, w: TaskWindow, t0: float) -> tuple[Any, Any]:
    """The remainder task's clause in the remaining fixed spec from ``t0`` (window cut to
    ``[t0, end]``), with its environment."""
    rest = remainder_task(_task(plan.scene, w.task), w, _state(plan, w.drone, t0), t0)
    scene = dataclasses.replace(
        plan.scene,
        pylons=tuple(rest if p.name == w.task else p for p in plan.scene.pylons),
        scans=tuple(rest if s.name == w.task else s for s in plan.scene.scans),
    )
    spec = fixed_spec(scene, [dataclasses.replace(w, start_s=t0)], {}, t0)
    return spec.clause(w.task), spec.environment


def _from(plan: Any, drone: str, t0: float) -> Any:
    old = plan.drone(drone).waypoints
    segments = round((old.end_time_s - t0) / old.segment_time_s)
    return continued(old, _state(plan, drone, t0), t0, segments)


def test_rest_of_a_sweep_asks_only_for_the_rest(mock_plan: Any) -> None:
    _, plan, _ = mock_plan
    w, t0 = _mid_window(plan, "scan")
    dt = plan.sample_period_s
    clause, env = _rest_clause(plan, w, t0)
    rest = trace_of({w.drone: _from(plan, w.drone, t0)}, dt)
    # The plan's own sweep from t0 completes the rest of the sweep ...
    assert float(robustness(clause.formula, rest, env)) >= plan.threshold
    # ... which the whole task asked again from t0 would not accept (the drone is past
    # the span window's start), so the rest is a different, weaker clause ...
    whole = fixed_spec(plan.scene, [dataclasses.replace(w, start_s=t0)], {}, t0)
    assert float(robustness(whole.clause(w.task).formula, rest, whole.environment)) < 0
    # ... and stopping where it is does not complete it.
    old = _from(plan, w.drone, t0)
    n = round((w.end_s - t0) / dt) + 1
    p0 = np.repeat(old.evaluate(np.array([t0])).p, n, axis=0)
    stopped = Trace(dt, {w.drone: p0}, {w.drone: np.zeros_like(p0)}, t0)
    assert float(robustness(clause.formula, stopped, env)) < 0
    # The rest starts at the measured span coordinate plus the tolerance.
    scan = _task(plan.scene, w.task)
    assert isinstance(scan, BladeScanTask)
    cut = remainder_task(scan, w, _state(plan, w.drone, t0), t0)
    assert isinstance(cut, BladeScanTask)
    assert cut.dwell_s == pytest.approx(w.end_s - t0)
    assert cut.path_m == scan.path_m and cut.span_window() != scan.span_window()


def test_flown_part_and_rest_together_satisfy_the_task(mock_plan: Any) -> None:
    """A pylon visit: the flown part up to t0, then hovering at rest where the drone is
    (a rest different from the plan's) satisfies the rest and, joined, the whole task."""
    _, plan, _ = mock_plan
    w, t0 = _mid_window(plan, "pylon")
    dt = plan.sample_period_s
    clause, env = _rest_clause(plan, w, t0)
    n = round((w.end_s - t0) / dt) + 1
    here = plan.drone(w.drone).waypoints.evaluate(np.array([t0])).p
    hover = np.repeat(here, n, axis=0)
    rest = Trace(dt, {w.drone: hover}, {w.drone: np.zeros_like(hover)}, t0)
    assert float(robustness(clause.formula, rest, env)) >= 0
    flown = plan.drone(w.drone).waypoints.evaluate(np.arange(w.start_s, t0 - 1e-9, dt))
    joined_p = np.concatenate([flown.p, hover])
    joined = Trace(dt, {w.drone: joined_p}, {w.drone: np.zeros_like(joined_p)}, w.start_s)
    task = fixed_spec(plan.scene, [w], {}, w.start_s).clause(w.task)
    assert float(robustness(task.formula, joined, build_environment(plan.scene))) >= 0
    # Leaving the box before the window ends breaks the rest.
    away = hover.copy()
    away[n // 2 :] += 10.0
    left = Trace(dt, {w.drone: away}, {w.drone: np.zeros_like(away)}, t0)
    assert float(robustness(clause.formula, left, env)) < 0


def _delay_while_busy(plan: Any) -> tuple[Event, TaskWindow]:
    """A delay of one drone while the other is one segment or more into a task."""
    names = [d.name for d in plan.drones]
    T = plan.scene.mission.solver.segment_time_s
    for w in sorted(plan.windows, key=lambda w: w.start_s):
        for t in np.arange(w.start_s + T, w.end_s - T + 1e-9, T):
            other = next(n for n in names if n != w.drone)
            held = (DelayedDrone(other, 3.0),)
            return Event(float(t), states_at(plan, float(t)), done_by(plan, float(t)), held), w
    pytest.skip("no window two segments long")


def test_local_replan_resumes_and_keeps_the_busy_drone_bit_identical(mock_plan: Any) -> None:
    _, plan, _ = mock_plan
    event, w = _delay_while_busy(plan)
    t0 = event.time_s
    result = replan(plan, event, begun=(w.task,))
    if result.path != "local":
        pytest.skip(f"the local replan did not reach ζ on the mock-up: {result.summary()}")
    assert result.resumed == (w.task,)
    new = result.plan
    kept = new.drone(w.drone).waypoints
    expected = _from(plan, w.drone, t0)
    assert np.array_equal(kept.positions, expected.positions)
    assert np.array_equal(kept.velocities, expected.velocities)
    resumed = next(x for x in new.windows if x.task == w.task)
    assert (resumed.drone, resumed.start_s, resumed.end_s) == (w.drone, t0, w.end_s)
    # The certificate is the exact robustness of the full remaining fixed formula, and
    # the artefact carries what rebuilds it (the rest of the task is in its scene).
    from stlmission.spec import plan_spec, plan_trace

    again = Plan.from_dict(new.to_dict(), "plan")
    spec = plan_spec(again)
    assert spec.formula.to_text() == new.formula
    exact = float(robustness(spec.formula, plan_trace(again), spec.environment))
    assert new.sampled_robustness == pytest.approx(exact, abs=1e-12) and exact >= plan.threshold
    assert plan.threshold <= new.robustness <= exact + 1e-12  # certified between samples
    # Not measured as begun, the task is done again in full: its drone is re-planned.
    full = replan(plan, event)
    assert w.task not in full.resumed
    assert not np.array_equal(full.plan.drone(w.drone).waypoints.positions, expected.positions)
