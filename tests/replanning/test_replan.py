"""Replanning from a state: lost drone, delay, new obstacle, impossible remainder."""

from __future__ import annotations

import itertools
import json
from typing import Any

import numpy as np
import pytest

from stlmission.application.stages import replan_stage
from stlmission.kernel.artefacts import SCHEMA_VERSIONS
from stlmission.model.events import DelayedDrone, Event, LostDrone, NewObstacle, NewPylon
from stlmission.replanning import blocked_tasks, replan
from tests.replanning.support import done_by, states_at


def _inside(points: Any, lo: Any, hi: Any) -> Any:
    return np.all((points > np.asarray(lo)) & (points < np.asarray(hi)), axis=1)


def test_lost_drone_tasks_are_taken_over(mock_plan: Any) -> None:
    doc, plan, _ = mock_plan
    lost = plan.drones[1].name
    orphans = {w.task for w in plan.windows if w.drone == lost and w.start_s >= 14.0}
    assert orphans
    event = Event(14.0, states_at(plan, 14.0, (lost,)), done_by(plan, 14.0), (LostDrone(lost),))
    result, new_doc = replan_stage(doc, plan, event)
    new = result.plan
    assert [d.name for d in new.drones] == [plan.drones[0].name]
    assert orphans <= {w.task for w in new.windows}
    assert all(w.start_s >= 14.0 for w in new.windows)
    assert result.passed and new.robustness >= new.threshold
    # The continued plan is a valid plan (replan section since 1.1) linked to its parent
    # and to the event.
    assert new_doc.schema_version == SCHEMA_VERSIONS["plan"]
    assert new_doc.provenance["inputs"]["plan"] == doc.sha256
    assert len(new_doc.provenance["inputs"]["event"]) == 64
    assert new_doc.data["replan"]["lost_drones"] == [lost]
    start = new.drones[0].waypoints
    assert start.start_time_s == 14.0
    assert np.allclose(start.positions[0], states_at(plan, 14.0)[plan.drones[0].name].position_m)


def test_delay_is_compensated_within_limits(mock_plan: Any) -> None:
    _, plan, _ = mock_plan
    held = plan.drones[0].name
    event = Event(10.0, states_at(plan, 10.0), done_by(plan, 10.0), (DelayedDrone(held, 15.0),))
    result = replan(plan, event)
    new = result.plan
    assert result.passed, result.summary()
    remaining = set(plan.scene.task_names) - set(done_by(plan, 10.0))
    assert {w.task for w in new.windows} == remaining
    # Held where it was, at rest, until the delay is over; no task of it before then.
    wp = new.drone(held).waypoints
    hold = wp.evaluate(np.arange(10.0, 25.0, 0.25))
    assert np.allclose(hold.p, hold.p[0], atol=1e-6)
    assert all(w.start_s >= 25.0 for w in new.windows if w.drone == held)
    for d in new.drones:
        assert np.all(
            d.waypoints.peak_abs_velocity() <= np.asarray(d.limits.max_velocity_mps) + 1e-6
        )
        assert np.all(
            d.waypoints.peak_abs_acceleration() <= np.asarray(d.limits.max_acceleration_mps2) + 1e-6
        )


def test_new_obstacle_is_avoided(mock_plan: Any) -> None:
    _, plan, _ = mock_plan
    # A 0.3 m cube where a drone is planned to be during one of its transits after 15 s
    # (between two task windows; its middle, else later): the first such cube that
    # leaves every task possible and holds no drone at the event time.
    states = states_at(plan, 14.0)
    candidates = []
    for drone in plan.drones:
        own = sorted((w for w in plan.windows if w.drone == drone.name), key=lambda w: w.start_s)
        for (a, b), fraction in itertools.product(
            ((a.end_s, b.start_s) for a, b in itertools.pairwise(own)), (0.5, 0.75)
        ):
            if a < 15.0 or b - a < 2.0:
                continue
            centre = drone.waypoints.evaluate(np.array([a + fraction * (b - a)])).p[0]
            box = NewObstacle("reel", tuple(centre - 0.15), tuple(centre + 0.15))
            event = Event(14.0, states, done_by(plan, 14.0), (box,))
            now = np.array([state.position_m for state in states.values()])
            if not blocked_tasks(plan.scene, event) and not _inside(now, box.lo, box.hi).any():
                candidates.append((drone, box, event))
    assert candidates, "no transit after 15 s clear of every task and drone"
    drone, box, event = candidates[0]
    flown = drone.waypoints.sample(0.05).p
    assert _inside(flown, box.lo, box.hi).any(), "the old plan must cross the box"
    result = replan(plan, event)
    assert result.passed, result.summary()
    assert "reel" in {o.name for o in result.plan.scene.obstacles}
    assert "out_box(uav1, reel)" in result.plan.formula
    for d in result.plan.drones:
        assert not _inside(d.waypoints.sample(0.05).p, box.lo, box.hi).any()


def test_added_task_is_planned(mock_plan: Any) -> None:
    _, plan, _ = mock_plan
    task = NewPylon("extra", (-2.0, 2.0, 2.0), 0.25, 3.0)
    event = Event(20.0, states_at(plan, 20.0), done_by(plan, 20.0), (task,))
    result = replan(plan, event)
    assert result.passed, result.summary()
    assert "extra" in {w.task for w in result.plan.windows}


def test_impossible_remainder_is_reported(mock_plan: Any, tmp_path: Any, cli: Any) -> None:
    _, plan, path = mock_plan
    # At t = 70 s with nothing done and only uav2 left, not everything fits before
    # the deadline (90 s, home for the last hold).
    states = states_at(plan, 70.0, ("uav1",))
    event = Event(70.0, states, (), (LostDrone("uav1"),))
    result = replan(plan, event)
    assert result.impossible and not result.passed
    kept = set(result.plan.scene.task_names)
    assert kept.isdisjoint(result.impossible) and kept | set(result.impossible) == set(
        plan.scene.task_names
    )
    assert result.plan.robustness >= 0.0  # the best plan for the rest is still a plan
    text = (
        "time_s: 70\nstates:\n  uav2: {position_m: %s}\nhappened:\n  - {type: lost, drone: uav1}\n"
    )
    event_file = tmp_path / "e.yaml"
    event_file.write_text(text % json.dumps(list(states["uav2"].position_m)))
    out = tmp_path / "p2.json"
    run = cli("replan", str(path), "--events", str(event_file), "-o", str(out))
    assert run.returncode == 4, run.stderr
    last = run.stderr.strip().splitlines()[-1]
    assert last.startswith("stlmission: error: the remaining mission cannot be satisfied")
    assert all(name in last for name in result.impossible)
    written = json.loads(out.read_text())
    assert written["satisfied"] is False
    assert {t["task"] for t in written["replan"]["impossible_tasks"]} == set(result.impossible)
    assert cli("validate", str(out)).returncode == 0


def test_shared_allocator_balances_from_seeds() -> None:
    from stlmission.allocation.heuristic import RoutingProblem, solve_routing

    # Two identical drones, four tasks of 10 s each at zero distance: two each, also
    # when the old plan's order gave one drone a task already.
    w = np.full((2, 5, 5), 10.0)
    w[:, :, 0] = 0.0
    problem = RoutingProblem(w, np.arange(4), np.full(5, -1), np.full(2, np.inf), 1.0)
    tours = solve_routing(problem, start=[(1,), ()]).tours
    assert sorted(len(t) for t in tours) == [2, 2]
    assert sorted(k for t in tours for k in t) == [1, 2, 3, 4]


@pytest.mark.parametrize("time_s", [0.0, 14.0])
def test_remaining_spec_shifts_to_the_deadline(mock_plan: Any, time_s: float) -> None:
    from stlmission.spec import build_spec

    _, plan, _ = mock_plan
    spec = build_spec(plan.scene, time_s)
    horizon = plan.scene.mission.horizon_s - time_s
    ws = spec.clause(f"workspace_{plan.drones[0].name}").formula
    assert ws.interval.hi == pytest.approx(horizon)  # type: ignore[attr-defined]
    home = spec.clause(f"home_{plan.drones[0].name}").formula
    hold = plan.scene.mission.home_hold_s
    assert home.interval.lo == pytest.approx(horizon - hold)  # type: ignore[attr-defined]
