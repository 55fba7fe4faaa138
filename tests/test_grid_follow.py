"""The mission's grid followed to every use: a mock-up with ``segment_time_s = 1.5`` (not
the default 1 s) and ``sample_period_s = 0.5`` plans end to end, and the schedule, the
spec, the plan, the certificate, the event check and the simulation all work on it.

Every time below is asserted on the 1.5 s grid *and* some of them off the 1 s grid, so a
consumer that fell back to a default or a hard-coded 1 s would fail.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

from stlmission.maths.dynamics import Grid, Limits

from .conftest import without_camera

ROOT = Path(__file__).resolve().parents[1]
T = 1.5
PERIOD = 0.5


def _on(t: float, step: float) -> bool:
    return abs(t / step - round(t / step)) < 1e-9


@pytest.fixture(scope="module")
def planned(tmp_path_factory: pytest.TempPathFactory) -> tuple[Any, Any]:
    """(Allocation, Plan) of the mock-up re-timed to 1.5 s segments."""
    from stlmission.application.stages import allocate_stage, refine_stage, targets_stage
    from stlmission.model.mission_parsing import load_mission

    # Positions only: at 1.5 s segments the camera's pointing of blade 2 keeps 0.013 < ζ.
    data = without_camera(yaml.safe_load((ROOT / "missions" / "mockup_2uav.yaml").read_text()))
    assert data["solver"]["segment_time_s"] == 1.0
    data["solver"]["segment_time_s"] = T
    path = tmp_path_factory.mktemp("grid") / "mockup_t15.yaml"
    path.write_text(yaml.safe_dump(data))
    scene, targets = targets_stage(load_mission(path))
    assert scene.mission.solver.grid == Grid(T, 3)
    allocation, allocation_doc = allocate_stage(scene, targets)
    plan, _ = refine_stage(allocation, allocation_doc)
    assert plan.passed, plan.summary()
    return allocation, plan


def test_schedule_and_guesses_are_on_the_mission_grid(planned: tuple[Any, Any]) -> None:
    allocation, _ = planned
    times = [r.return_s for r in allocation.routes]
    times += [t for r in allocation.routes for v in r.visits for t in (v.start_s, v.end_s)]
    assert all(_on(t, T) for t in times), times
    assert not all(_on(t, 1.0) for t in times)  # not the default grid by accident
    # Scan windows: the 4 s dwell rounded up to the 1.5 s segments.
    scans = [v for r in allocation.routes for v in r.visits if v.kind == "scan"]
    assert scans and all(v.end_s - v.start_s == pytest.approx(4.5) for v in scans)
    assert all(g.waypoints.segment_time_s == T for g in allocation.initial_guess)


def test_plan_and_spec_are_on_the_mission_grid(planned: tuple[Any, Any]) -> None:
    from stlmission.maths.stl import Speed
    from stlmission.spec import plan_spec

    _, plan = planned
    assert plan.sample_period_s == PERIOD
    assert all(d.waypoints.segment_time_s == T for d in plan.drones)
    assert all(_on(w.start_s, T) for w in plan.windows)
    speeds = [
        node
        for c in plan_spec(plan).clauses
        for node in c.formula.subformulas()
        if isinstance(node, Speed)
    ]
    assert speeds and {s.time_constant_s for s in speeds} == {T}
    # The grid argument is what the spec uses (not a second read of the mission).
    other = plan_spec(plan, Grid(3.0, 6))
    assert {
        n.time_constant_s
        for c in other.clauses
        for n in c.formula.subformulas()
        if isinstance(n, Speed)
    } == {3.0}


def test_certificate_checks_the_grid_and_limits(planned: tuple[Any, Any]) -> None:
    from stlmission.certificate import certified_spec
    from stlmission.kernel.errors import ArtefactError

    _, plan = planned
    certified_spec(plan)
    first = plan.drones[0]
    retimed = dataclasses.replace(
        first, waypoints=dataclasses.replace(first.waypoints, segment_time_s=1.0)
    )
    edited = dataclasses.replace(plan, drones=(retimed, *plan.drones[1:]))
    with pytest.raises(ArtefactError, match=r"drones\[0\]\.waypoints\.segment_time_s: 1 s instead"):
        certified_spec(edited)
    with pytest.raises(ArtefactError, match=r"sample_period_s: 1 s instead of 0\.5 s"):
        certified_spec(dataclasses.replace(plan, sample_period_s=1.0))
    faster = dataclasses.replace(first, limits=Limits((9.0, 9.0, 9.0), (1.0, 1.0, 0.8)))
    with pytest.raises(ArtefactError, match=r"drones\[0\]\.limits: Limits\("):
        certified_spec(dataclasses.replace(plan, drones=(faster, *plan.drones[1:])))


def test_event_check_uses_the_segment_time(planned: tuple[Any, Any]) -> None:
    from stlmission.kernel.errors import EventError
    from stlmission.model.events import DroneState, Event, check_event

    _, plan = planned
    horizon = plan.scene.mission.horizon_s
    states = {d.name: DroneState(d.waypoints.positions[-1], (0.0, 0.0, 0.0)) for d in plan.drones}
    check_event(plan, Event(horizon - T, states))
    with pytest.raises(EventError, match=r"less than one segment \(1\.5 s\)"):
        check_event(plan, Event(horizon - 1.2, states))  # fine on a 1 s grid
    with pytest.raises(EventError, match=r"one segment \(3 s\)"):
        check_event(plan, Event(horizon - T, states), grid=Grid(3.0, 6))


def test_simulation_steps_on_the_plan_grid(planned: tuple[Any, Any]) -> None:
    from stlmission.simulation import Scenario, load_scenario, simulate
    from stlmission.simulation.closed_loop import ClosedLoop

    _, plan = planned
    grid = plan.scene.mission.solver.grid
    loop = ClosedLoop(plan, Scenario(name="calm"), 0, True, 0.05, None, grid=grid)
    state = loop.state
    assert state.steps == Grid(T, 30) and state.h == T / 30
    assert state.T == T and state.dt == PERIOD and state.m == 10
    # defaults: one and two segments
    assert loop.replanner.latency == T and loop.triggers.monitor_every == 2 * 30

    calm = simulate(plan, Scenario(name="calm"))
    assert calm.within_margin and calm.sample_period_s == PERIOD
    assert np.allclose(np.diff(calm.times), PERIOD)

    # uav2 lost at 15.2 s, latency 1 s: the new plan starts at the next segment boundary
    # after 16.2 s, 16.5 s (on a 1 s grid it would be 17 s).
    scenario = load_scenario(ROOT / "scenarios" / "mockup_2uav" / "lost_drone.yaml")
    event = dataclasses.replace(scenario.events[0], time_s=15.2)
    lost = simulate(plan, dataclasses.replace(scenario, events=(event,)))
    starts = [r.start_time_s for r in lost.replans if r.plan is not None]
    assert starts and starts[0] == pytest.approx(16.5) and all(_on(t, T) for t in starts)
    for r in lost.replans:
        if r.plan is not None:
            assert all(d.waypoints.segment_time_s == T for d in r.plan.drones)
