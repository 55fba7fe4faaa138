"""The local replan: only the drones an event touches are re-planned, the rest is kept."""

from __future__ import annotations

import json
from typing import Any

import numpy as np
import pytest

from stlmission.model.events import DelayedDrone, DroneState, Event
from stlmission.replanning import remaining_scene, replan
from stlmission.replanning.warm import continued, home_time, touched_by
from tests.replanning.support import done_by, states_at


def _idle_drone_event(plan: Any) -> tuple[Event, str, str]:
    """A delay of one drone at a time when the other has no task in progress."""
    names = [d.name for d in plan.drones]
    T = plan.scene.mission.solver.segment_time_s
    for t in np.arange(4.0, plan.scene.mission.horizon_s / 2, T):
        for held, other in ((names[0], names[1]), (names[1], names[0])):
            busy = [w for w in plan.windows if w.drone == other and w.start_s < t < w.end_s]
            later = [w for w in plan.windows if w.drone == other and w.start_s >= t]
            if not busy and later:
                event = Event(
                    float(t),
                    states_at(plan, float(t)),
                    done_by(plan, float(t)),
                    (DelayedDrone(held, 4.0),),
                )
                return event, held, other
    pytest.skip("no time at which one drone is between tasks")


def test_continued_trajectory_is_the_old_one_from_its_reference_state(mock_plan: Any) -> None:
    _, plan, _ = mock_plan
    old = plan.drones[0].waypoints
    t0 = 12.0
    s = old.evaluate(np.array([t0]))
    state = DroneState(tuple(s.p[0]), tuple(s.v[0]))
    segments = round((old.end_time_s - t0) / old.segment_time_s)
    new = continued(old, state, t0, segments)
    k = round((t0 - old.start_time_s) / old.segment_time_s)
    assert new.start_time_s == t0 and new.end_time_s == pytest.approx(old.end_time_s)
    assert np.allclose(new.positions, old.positions[k:], atol=1e-9)
    assert np.allclose(new.velocities, old.velocities[k:], atol=1e-6)
    # A different start velocity still gives a trajectory of the primitives.
    pushed = DroneState(state.position_m, (0.2, -0.1, 0.0))
    assert continued(old, pushed, t0, segments).dynamics_residual() < 1e-9


def test_home_time_is_when_the_drone_rests_at_home(mock_plan: Any) -> None:
    _, plan, _ = mock_plan
    d = plan.drones[0]
    home = plan.scene.mission.drone(d.name).home_m
    t = home_time(d.waypoints, home)
    assert d.waypoints.start_time_s < t <= d.waypoints.end_time_s
    rest = d.waypoints.evaluate(np.arange(t, d.waypoints.end_time_s, 0.5))
    assert np.allclose(rest.p, home, atol=1e-6)


def _certified(plan: Any, t0: float) -> float:
    """The exact robustness of the remaining formula ``plan`` is certified on: the
    allocation and returns fixed into it (its clause labels)."""
    from stlmission.maths.stl import robustness
    from stlmission.spec import plan_spec, plan_trace

    assert plan.clauses, "a replanned plan records its clause labels"
    spec = plan_spec(plan)
    assert spec.formula.to_text() == plan.formula
    return float(robustness(spec.formula, plan_trace(plan), spec.environment))


def test_an_event_that_touches_nothing_keeps_the_plan(mock_plan: Any) -> None:
    _, plan, _ = mock_plan
    T = plan.scene.mission.solver.segment_time_s
    t = next(
        float(t)
        for t in np.arange(T, plan.scene.mission.horizon_s / 2, T)
        if not any(w.start_s < t < w.end_s for w in plan.windows)
        and any(w.start_s > t for w in plan.windows)
    )
    result = replan(plan, Event(t, states_at(plan, t), done_by(plan, t)))
    new = result.plan
    assert set(result.timings) == {"local_s", "total_s"}  # no NLP, no re-allocation
    assert new.solver.name == "none" and result.passed
    times = np.arange(t, plan.scene.mission.horizon_s, 0.1)
    for d in plan.drones:
        kept = new.drone(d.name).waypoints.evaluate(times).p
        assert np.allclose(kept, d.waypoints.evaluate(times).p, atol=1e-9)
    assert {(w.task, w.drone, w.start_s) for w in new.windows} == {
        (w.task, w.drone, w.start_s) for w in plan.windows if w.start_s > t
    }
    assert new.sampled_robustness == pytest.approx(_certified(new, t), abs=1e-12)
    assert new.robustness <= new.sampled_robustness + 1e-12  # between samples
    routes = result.section.allocation.routes
    assert [r.drone for r in routes] == [d.name for d in plan.drones]


def test_delay_touches_only_the_held_drone(mock_plan: Any) -> None:
    _, plan, _ = mock_plan
    event, held, other = _idle_drone_event(plan)
    mission = plan.scene.mission
    grid = mission.solver.grid
    found = touched_by(plan, event, remaining_scene(plan.scene, event), grid)
    assert found.touched == (held,) and found.why[held] == "held" and not found.orphans
    result = replan(plan, event)
    new = result.plan
    assert result.passed, result.summary()
    # Adopted locally or not (on the mock-up the drones are close, so the separation to
    # the kept drone may ask for the whole re-plan), the certificate is the exact
    # robustness of the full remaining formula.
    assert new.sampled_robustness == pytest.approx(_certified(new, event.time_s), abs=1e-12)
    assert new.robustness <= new.sampled_robustness + 1e-12  # between samples
    if "refine_s" not in result.timings:
        kept = new.drone(other).waypoints
        t = np.arange(event.time_s, mission.horizon_s, 0.1)
        assert np.allclose(kept.evaluate(t).p, plan.drone(other).waypoints.evaluate(t).p)
    hold = new.drone(held).waypoints.evaluate(np.arange(event.time_s, event.time_s + 4.0, 0.25))
    assert np.allclose(hold.p, hold.p[0], atol=1e-6)


def test_local_off_re_plans_every_drone(mock_plan: Any) -> None:
    _, plan, _ = mock_plan
    event, _, other = _idle_drone_event(plan)
    result = replan(plan, event, local=False)
    assert result.passed, result.summary()
    assert set(result.timings) == {"allocate_s", "guess_s", "refine_s", "total_s"}
    kept = result.plan.drone(other).waypoints
    t = np.arange(event.time_s, plan.scene.mission.horizon_s, 0.1)
    assert not np.allclose(kept.evaluate(t).p, plan.drone(other).waypoints.evaluate(t).p)


def test_local_replan_records_its_clauses_for_report(
    mock_plan: Any, tmp_path: Any, cli: Any
) -> None:
    """A locally re-planned plan carries the fixed spec's clause labels (each drone's
    home clause from its return), and ``stlmission report`` names them."""
    from stlmission.model.labels import ClauseKind

    _, plan, path = mock_plan
    held, t = plan.drones[0].name, 12.0  # between tasks, both drones: adopted locally
    event = Event(t, states_at(plan, t), done_by(plan, t), (DelayedDrone(held, 2.0),))
    result = replan(plan, event)
    assert "refine_s" not in result.timings, result.summary()
    homes = {c.drone: c.from_s for c in result.plan.clauses if c.kind is ClauseKind.HOME}
    assert set(homes) == {d.name for d in plan.drones}
    assert all(f is not None and event.time_s <= f for f in homes.values())
    event_file = tmp_path / "e.yaml"
    event_file.write_text(json.dumps(event.to_dict()))  # JSON is YAML
    out = tmp_path / "p2.json"
    run = cli("replan", str(path), "--events", str(event_file), "-o", str(out))
    assert run.returncode == 0, run.stderr
    assert json.loads(out.read_text())["clauses"]
    report = cli("report", str(out), "--format", "text", "-o", "-")
    assert report.returncode == 0, report.stderr
    assert f"home_{held}" in report.stdout
