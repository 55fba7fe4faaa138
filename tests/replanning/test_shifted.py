"""The delayed (shifted) replan and the whole replan's home tail."""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
import pytest

from stlmission.model.events import Event, LostDrone
from stlmission.replanning import remaining_scene, replan
from stlmission.replanning.shifted import applies, delayed
from stlmission.replanning.tail import home_rest, joined, rest_times
from tests.replanning.support import done_by, states_at


def _busy_event(plan: Any) -> Event:
    """An event at a time when every drone has a task in progress, none measured as
    satisfied so far (so no drone can be kept: every one is touched)."""
    T = plan.scene.mission.solver.segment_time_s
    for t in np.arange(T, plan.scene.mission.horizon_s / 2, T):
        if all(
            any(w.drone == d.name and w.start_s < t < w.end_s for w in plan.windows)
            for d in plan.drones
        ):
            return Event(float(t), states_at(plan, float(t)), done_by(plan, float(t)))
    pytest.skip("no time at which every drone has a task in progress")


def _certified(plan: Any) -> float:
    from stlmission.maths.stl import robustness
    from stlmission.spec import plan_spec, plan_trace

    spec = plan_spec(plan)
    assert spec.formula.to_text() == plan.formula
    return float(robustness(spec.formula, plan_trace(plan), spec.environment))


def test_every_drone_busy_delays_the_old_plan(mock_plan: Any) -> None:
    _, plan, _ = mock_plan
    event = _busy_event(plan)
    t0 = event.time_s
    result = replan(plan, event)
    new = result.plan
    assert result.path == "shifted" and result.passed, result.summary()
    assert set(result.timings) == {"local_s", "shifted_s", "total_s"}
    assert result.section.allocation.method == "old order, delayed"
    # Certified on the full remaining formula with every window and return fixed.
    assert new.sampled_robustness == pytest.approx(_certified(new), abs=1e-12)
    assert new.robustness <= new.sampled_robustness + 1e-12  # between samples
    assert new.robustness >= plan.scene.mission.robustness_threshold
    left = set(remaining_scene(plan.scene, event).task_names)
    old = sorted((w for w in plan.windows if w.task in left), key=lambda w: w.start_s)
    delay = {w.task: w.start_s for w in new.windows}
    shift = {delay[w.task] - w.start_s for w in old}
    assert len(shift) == 1
    d = shift.pop()
    assert d > 0 and d == round(d)
    for w in old:  # same drone, order and direction, every window delayed by d
        x = next(x for x in new.windows if x.task == w.task)
        assert (x.drone, x.reversed, x.end_s) == (w.drone, w.reversed, w.end_s + d)
    for name in (x.name for x in plan.drones):
        mine = [w for w in old if w.drone == name]
        route = next(r for r in result.section.allocation.routes if r.drone == name)
        assert route.tasks == tuple(w.task for w in mine)
        # After its first window the drone flies its old trajectory, d later, exactly.
        join = mine[0].end_s + d
        ours = new.drone(name).waypoints
        k = round((join - ours.start_time_s) / ours.segment_time_s)
        theirs = delayed(plan.drone(name).waypoints, d, join, plan.scene.mission.horizon_s)
        assert np.array_equal(ours.positions[k:], theirs.positions)
        assert np.array_equal(ours.velocities[k:], theirs.velocities)
        assert ours.start_time_s == t0 and ours.end_time_s == plan.scene.mission.horizon_s
        assert ours.dynamics_residual() < 1e-6
    again = replan(plan, event)
    for a, b in zip(again.plan.drones, new.drones, strict=True):
        assert np.array_equal(a.waypoints.positions, b.waypoints.positions)


def test_no_delayed_plan_when_the_allocation_changes(mock_plan: Any) -> None:
    _, plan, _ = mock_plan
    event = _busy_event(plan)
    result = replan(plan, event, reallocate=True)
    assert result.path == "whole" and "shifted_s" not in result.timings
    lost = plan.drones[0].name
    states = {n: s for n, s in event.states.items() if n != lost}
    gone = Event(event.time_s, states, event.done_tasks, (LostDrone(lost),))
    assert not applies(plan, gone, remaining_scene(plan.scene, gone))
    result = replan(plan, gone)
    assert result.path != "shifted" and result.section.allocation.method == "pyvrp"


def test_whole_replan_rests_exactly_at_home_from_return_plus_hold(mock_plan: Any) -> None:
    _, plan, _ = mock_plan
    event = _busy_event(plan)
    result = replan(plan, event, local=False)
    assert result.path == "whole" and result.passed, result.summary()
    new, mission = result.plan, plan.scene.mission
    assert new.sampled_robustness == pytest.approx(_certified(new), abs=1e-12)
    assert new.robustness <= new.sampled_robustness + 1e-12  # between samples
    routes = {r.drone: r for r in result.section.allocation.routes}
    for d in new.drones:
        w = d.waypoints
        assert w.end_time_s == mission.horizon_s
        rest = routes[d.name].return_s + mission.home_hold_s
        k = int(np.ceil((rest - w.start_time_s) / w.segment_time_s - 1e-9))
        assert k < w.segments  # a tail is fixed on the mock-up
        assert np.array_equal(
            w.positions[k:], np.tile(mission.drone(d.name).home_m, (w.segments + 1 - k, 1))
        )
        assert not np.any(w.velocities[k:])


def test_rest_times_are_the_returns_plus_the_hold(mock_plan: Any) -> None:
    from stlmission.allocation.schedule import Route
    from stlmission.replanning.remaining import RemainingRoute

    _, plan, _ = mock_plan
    mission = plan.scene.mission
    routes = [RemainingRoute("uav1", Route("uav1", (), (), 12.0, 0.0), 0.0)]
    assert rest_times(mission, 10.0, routes) == {"uav1": 22.0 + mission.home_hold_s}


def test_joined_checks_that_the_trajectory_ends_on_its_tail(mock_plan: Any) -> None:
    _, plan, _ = mock_plan
    old = plan.drones[0].waypoints
    head = dataclasses.replace(
        old, positions=old.positions[:11].copy(), velocities=old.velocities[:11].copy()
    )
    tail = delayed(old, 0.0, head.end_time_s - old.segment_time_s, old.end_time_s)
    whole = joined(head, tail)
    assert np.array_equal(whole.positions, old.positions)
    moved = dataclasses.replace(tail, positions=tail.positions + 0.1)
    with pytest.raises(ValueError, match="end on its tail"):
        joined(head, moved)
    home = home_rest((0.0, 0.0, 1.0), 5.0, 7.5, 1.0)
    assert home.segments == 3 and not np.any(home.velocities)


def test_refine_problem_checks_its_tails(mock_plan: Any) -> None:
    from stlmission.refinement import RefineProblem

    _, plan, _ = mock_plan
    guesses = {d.name: d.waypoints for d in plan.drones}
    name, w = plan.drones[0].name, plan.drones[0].waypoints
    base = dict(scene=plan.scene, windows=plan.windows, guesses=guesses, home_from_s={})
    early = home_rest((0.0, 0.0, 1.0), w.start_time_s, w.end_time_s, w.segment_time_s)
    with pytest.raises(ValueError, match="after the guesses' start"):
        RefineProblem(**base, tails={name: early})
    off = home_rest((0.0, 0.0, 1.0), w.start_time_s + 2.5, w.end_time_s, w.segment_time_s)
    with pytest.raises(ValueError, match="on the guesses' grid"):
        RefineProblem(**base, tails={name: off})
