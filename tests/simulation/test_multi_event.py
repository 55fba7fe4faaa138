"""Issue 21: every event answered at once, merged while a replan is computed, braking
during the latency, and no replan adopted below ζ without a warning."""

from __future__ import annotations

import dataclasses
import json
import math
from typing import Any

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from stlmission.kernel.artefacts.documents import SCHEMA_VERSIONS
from stlmission.maths.braking import BrakeReference, box_clearance
from stlmission.simulation import SimulationResult, load_scenario, simulate
from tests.conftest import SCENARIOS
from tests.replanning.support import done_by, states_at

CORPUS = SCENARIOS / "mockup_2uav" / "multi_event"


def _check_corpus_run(result: SimulationResult, zeta: float) -> None:
    """Satisfied (or the impossible tasks named), and nothing below ζ adopted silently."""
    adopted = [r for r in result.replans if r.error is None and not r.superseded]
    told = [w.message for w in result.warnings if w.kind == "below_threshold"]
    for r in adopted:
        assert r.robustness_after is not None
        assert r.robustness_after >= zeta or r.warning is not None, r
        if r.warning is not None:
            # It names the clause and the shortfall, and the operator was told.
            assert r.warning.clause in r.warning.message and r.warning.shortfall_m > 0
            assert any(r.warning.message in m for m in told)
    assert result.satisfied, result.summary()
    named = set(result.excluded_tasks)
    assert named == {t for r in adopted for t in r.impossible_tasks}


# --------------------------------------------------------------------- braking


@settings(max_examples=60, deadline=None)
@given(
    v=st.lists(st.floats(-1.5, 1.5), min_size=3, max_size=3),
    a=st.lists(st.floats(0.2, 2.0), min_size=3, max_size=3),
    full=st.booleans(),
)
# A subnormal speed once made -v / stop lose the acceleration's value (found by hypothesis).
@example(v=[0.0, 0.0, 5e-324], a=[1.0, 1.0, 0.5], full=False)
def test_braking_stays_within_the_limits_and_stops(
    v: list[float], a: list[float], full: bool
) -> None:
    from stlmission.maths.dynamics import VELOCITY_STEP_FACTOR

    amax, v0 = np.asarray(a), np.asarray(v)
    make = BrakeReference.full_limit if full else BrakeReference.from_state
    brake = make(3.0, np.array([1.0, 2.0, 3.0]), v0, amax)
    times = 3.0 + np.linspace(0.0, brake.stop_s + 1.0, 400)
    P, V, A = brake.at(times)
    assert np.all(np.abs(A) <= (1.0 if full else VELOCITY_STEP_FACTOR) * amax + 1e-9)
    # Velocity integrates the acceleration and position the velocity (trapezoid rule,
    # exact but for the one step where an axis stops).
    dt = np.diff(times)[:, None]
    kink = float(np.max(np.abs(A))) * float(dt.max()) ** 2
    assert np.allclose(np.diff(V, axis=0), 0.5 * (A[1:] + A[:-1]) * dt, atol=kink / dt.max())
    assert np.allclose(np.diff(P, axis=0), 0.5 * (V[1:] + V[:-1]) * dt, atol=1e-12 + kink)
    # It ends at rest where the module docs say, and stays there.
    p_end, v_end, a_end = brake.at(np.array([3.0 + brake.stop_s + 0.5]))
    assert np.allclose(v_end, 0.0) and np.allclose(a_end, 0.0)
    assert np.allclose(p_end[0], brake.rest_position)
    # Never back past the start on any axis; the full limit stops every axis on its
    # shortest distance v^2 / 2 a_max, which no response within the limits can beat.
    assert np.all((P - P[0]) * v0 >= -1e-12)
    travel = np.abs(brake.rest_position - P[0])
    shortest = v0**2 / (2 * amax)
    assert np.all(travel >= shortest - 1e-12)
    if full:
        assert np.allclose(travel, shortest)
    else:
        assert np.allclose(np.cross(P[-1] - P[0], v0), 0.0, atol=1e-9)


def _brake_case(box_lo_x: float) -> Any:
    """A drone at the origin at 1 m/s along x (a_max 1 m/s^2), flying on for 1 s at that
    speed, a box from ``box_lo_x`` on: the choice of :func:`choose_braking`."""
    from stlmission.maths.braking import choose_braking

    h = 0.05
    v = np.array([1.0, 0.0, 0.0])
    stretch = np.outer(h * np.arange(1, 21), v)
    box = (np.array([box_lo_x, -1.0, -1.0]), np.array([box_lo_x + 1.0, 1.0, 1.0]))
    return choose_braking(0.0, np.zeros(3), v, np.ones(3), stretch, v, [box], 0.05, h)


def test_braking_is_the_gentlest_response_that_keeps_zeta_else_the_best() -> None:
    from stlmission.maths.dynamics import VELOCITY_STEP_FACTOR as c

    straight, full = 1.0 / (2 * c), 0.5  # stopping distances (m)
    # Far enough to fly on the 1 m and still stop at 0.65 a_max with 0.05 m to spare.
    assert _brake_case(1.0 + straight + 0.06) is None
    # Flying on and stopping would enter the box: braking now at 0.65 a_max keeps ζ.
    brake, flying, kept = _brake_case(1.0 + straight - 0.1)
    assert brake.mode == "straight" and flying < 0.05 <= kept
    assert kept == pytest.approx(1.0 + straight - 0.1 - straight, abs=1e-9)
    # Closer than the gentle stop: the full limit, which still keeps ζ.
    brake, flying, kept = _brake_case(full + 0.1)
    assert brake.mode == "full limit" and kept == pytest.approx(0.1, abs=1e-9)
    # Closer than any stop within the limits: the best possible, below ζ.
    brake, flying, kept = _brake_case(full + 0.02)
    assert brake.mode == "full limit" and flying < kept == pytest.approx(0.02, abs=1e-9)


def test_box_clearance_is_the_stl_outbox_robustness() -> None:
    from stlmission.maths.stl import Box, Environment, OutBox, Trace, robustness

    rng = np.random.default_rng(4)
    lo, hi = np.array([-0.5, 0.0, 1.0]), np.array([0.5, 0.4, 2.0])
    env = Environment(boxes={"b": Box(tuple(lo), tuple(hi))}, segments={})
    for _ in range(20):
        P = rng.uniform(-1.5, 2.5, size=(7, 3))
        trace = Trace(0.5, {"d": P}, {"d": np.zeros_like(P)}, 0.0)
        from stlmission.maths.stl import Always, Interval

        expected = float(robustness(Always(Interval(0.0, 3.0), OutBox("d", "b")), trace, env))
        assert box_clearance(P, lo, hi) == pytest.approx(expected, abs=1e-12)


# ---------------------------------------------------------------- retry policy


def test_replan_below_threshold_is_retried_then_adopted_with_a_warning(mock_plan: Any) -> None:
    from stlmission.model.events import NewObstacle
    from stlmission.replanning.policy import RetryPolicy, assured_replan
    from stlmission.spec import build_spec, evaluate_clauses, plan_trace

    _, plan, _ = mock_plan
    # ζ = 0.5 m is out of reach on the mock-up (its best plan has 0.167 m).
    mission = dataclasses.replace(plan.scene.mission, robustness_threshold=0.5)
    strict = dataclasses.replace(plan, scene=dataclasses.replace(plan.scene, mission=mission))
    box = NewObstacle("crate", (-1.6, -2.6, 1.0), (-1.3, -2.3, 1.4))
    from stlmission.model.events import Event

    event = Event(10.0, states_at(plan, 10.0), done_by(plan, 10.0), (box,))
    policy = RetryPolicy(iteration_factor=1, stretches=(1.15,))
    assured = assured_replan(strict, event, policy=policy)
    labels = [a.label for a in assured.attempts]
    assert labels[:4] == ["as set", "more iterations", "re-allocated", "windows relaxed x1.15"]
    assert labels[-1].startswith("without ") and len(labels) == 5
    warning = assured.warning
    assert warning is not None
    new = assured.result.plan
    # The best attempt is adopted, and the warning names its worst clause exactly.
    assert new.robustness == max(a.robustness for a in assured.attempts if a.robustness)
    values = evaluate_clauses(build_spec(new.scene, 10.0), plan_trace(new))
    worst = min(values, key=lambda v: v.robustness)
    assert warning.clause == worst.clause.name
    assert warning.clause_robustness_m == pytest.approx(worst.robustness)
    assert warning.shortfall_m == pytest.approx(0.5 - min(worst.robustness, new.robustness))
    assert warning.shortfall_m > 0 and warning.clause in warning.message
    section = assured.result.section
    assert section.warning == warning
    assert section.attempts is not None
    assert [a.label for a in section.attempts] == labels
    written = assured.result.body()["replan"]
    assert written["warning"]["message"] == warning.message
    assert [a["label"] for a in written["attempts"]] == labels
    assert "replan_attempt_5_s" in new.timings


# ------------------------------------------------------------------ simulation


def test_issue_two_obstacles_two_seconds_apart_are_both_answered_at_once(
    mock_plan: Any,
) -> None:
    _, plan, _ = mock_plan
    scenario = load_scenario(CORPUS / "two_obstacles.yaml")
    assert scenario.triggers.min_interval_s == 4.0
    result = simulate(plan, scenario)
    # Each obstacle triggers its own replan at once, although 2 s < min_interval_s (the
    # monitor may ask for later ones on its own, when the predicted robustness dips
    # below ζ: the second replan resumes a pylon visit in progress and keeps its drone).
    obstacle = [(t.time_s, t.reason, t.acted) for t in result.triggers if t.reason == "obstacle"]
    assert obstacle == [(6.0, "obstacle", True), (8.0, "obstacle", True)]
    assert all(t.reason == "robustness" for t in result.triggers[2:])
    answered = [(r.trigger_time_s, r.start_time_s) for r in result.replans]
    assert answered[:2] == [(6.0, 7.0), (8.0, 9.0)]
    _check_corpus_run(result, plan.threshold)
    # Acceptance: the flown trace keeps ζ, and no obstacle margin is touched.
    assert result.final_robustness >= plan.threshold, result.summary()
    assert min(v for n, v in result.final_clauses if n.startswith("new_obstacle")) >= 0.0


def _latency_start(t: float, latency: float, segment: float) -> float:
    return segment * math.ceil((t + latency) / segment - 1e-9)


def _braked_clearance(brake: BrakeReference, lo: Any, hi: Any) -> float:
    times = brake.start_s + np.arange(0.0, brake.stop_s + 0.05, 0.05)
    return box_clearance(brake.at(times)[0], lo, hi)


def test_event_during_a_replan_is_merged_and_the_stretch_is_braked(mock_plan: Any) -> None:
    _, plan, _ = mock_plan
    scenario = load_scenario(CORPUS / "obstacle_then_loss.yaml")
    result = simulate(plan, scenario)
    (t_box, box_event), (t_loss, _) = [(e.time_s, e.what) for e in scenario.events]
    latency, segment = scenario.triggers.latency_s, plan.scene.mission.solver.segment_time_s
    assert latency is not None
    t_r = _latency_start(t_box, latency, segment)
    first, second = result.replans[:2]
    # The box is put on uav1's path less than the latency ahead: flying on until the
    # replan starts enters it, so uav1 brakes from the trigger instead, and that keeps
    # more clearance than flying on (the reference, which it tracks within millimetres).
    box = next(e.what for e in result.events if getattr(e.what, "name", "") == "box1")
    lo, hi = np.asarray(box.lo), np.asarray(box.hi)
    assert t_box < box_event.at_time_s < t_r
    ref = plan.drone("uav1").waypoints.evaluate(np.arange(t_box, t_r + 1e-9, 0.05)).p
    flying = box_clearance(ref, lo, hi)
    assert flying < 0.0
    brake = first.braking["uav1"]
    assert brake.start_s == t_box and _braked_clearance(brake, lo, hi) > flying
    told = [w for w in result.warnings if w.kind == "braking" and w.drone == "uav1"]
    assert len(told) == 1 and told[0].time_s == t_box
    kept = _braked_clearance(brake, lo, hi)
    assert ("NO braking" in told[0].message) == (kept < plan.threshold)
    # The loss arrives while that replan is being computed: one replan answers both,
    # its latency counted from the loss, from the braking state.
    assert t_box < t_loss < t_r
    assert first.superseded and not second.superseded
    t_r2 = _latency_start(t_loss, latency, segment)
    assert (second.trigger_time_s, second.start_time_s) == (t_loss, t_r2)
    assert second.reasons == ("obstacle", "lost") and second.lost_drones == ("uav2",)
    assert second.plan is not None
    start = second.plan.drone("uav1").waypoints.evaluate(np.array([t_r2]))
    p_brake, v_brake, _ = brake.at(np.array([t_r2]))
    assert np.allclose(start.p[0], p_brake[0], atol=0.02)
    assert np.allclose(start.v[0], v_brake[0], atol=0.02)
    _check_corpus_run(result, plan.threshold)
    # Braking kept the margin, so the flown trace never enters it.
    if kept >= plan.threshold:
        assert dict(result.final_clauses)["new_obstacle_box1_uav1"] >= 0.0


def test_cli_prints_the_braking_warning_when_it_happens(
    mock_plan: Any, tmp_path: Any, cli: Any
) -> None:
    from stlmission.maths.braking import choose_braking

    _, plan, path = mock_plan
    out = tmp_path / "sim.json"
    scenario_path = CORPUS / "obstacle_ahead.yaml"
    scenario = load_scenario(scenario_path)
    ((t_box, ahead),) = [(e.time_s, e.what) for e in scenario.events]
    latency, segment = scenario.triggers.latency_s, plan.scene.mission.solver.segment_time_s
    assert latency is not None
    t_r = _latency_start(t_box, latency, segment)
    # What the plan under test implies: the box centred on uav1's reference at
    # ``at_time_s``; flying on (the reference) until t_r and stopping there enters its
    # margin, so uav1 must brake, and braking keeps more clearance.
    wp = plan.drone("uav1").waypoints
    h = ahead.half_size_m
    centre = wp.evaluate(np.array([ahead.at_time_s])).p[0]
    now = wp.evaluate(np.array([t_box]))
    times = t_box + scenario.step_s * np.arange(1, round((t_r - t_box) / scenario.step_s) + 1)
    stretch = wp.evaluate(times)
    amax = np.asarray(plan.drone("uav1").limits.max_acceleration_mps2)
    expected = choose_braking(
        t_box, now.p[0], now.v[0], amax, stretch.p, stretch.v[-1],
        [(centre - h, centre + h)], plan.threshold, scenario.step_s,
    )  # fmt: skip
    assert expected is not None

    run = cli("simulate", str(path), "--events", str(scenario_path), "-o", str(out))
    data = json.loads(out.read_text())
    # Exit 0 exactly when the flown trace is within margin; braking kept ζ, so it is.
    assert run.returncode == (0 if data["final"]["within_margin"] else 4), run.stderr
    if expected[2] >= plan.threshold:
        assert run.returncode == 0, run.stderr
    lines = run.stderr.strip().splitlines()
    braking = [i for i, line in enumerate(lines) if "uav1 brakes" in line]
    summary = [i for i, line in enumerate(lines) if line.startswith("simulation ")]
    assert braking and summary and braking[0] < summary[0]
    assert data["schema_version"] == SCHEMA_VERSIONS["simulation"]
    assert data["warnings"][0]["kind"] == "braking"
    record = data["replans"][0]["braking"][0]
    assert record["drone"] == "uav1" and record["from_s"] == t_box
    # It brakes as the reference predicts (the drone tracks it within millimetres).
    assert np.allclose(record["rest_position_m"], expected[0].rest_position, atol=0.02)
    for replan in data["replans"]:
        if replan["robustness_after"] is not None and not replan["superseded"]:
            assert replan["robustness_after"] >= plan.threshold or replan["warning"]
    assert cli("validate", str(out)).returncode == 0


def test_braking_warning_says_when_no_response_keeps_the_margin(
    mock_plan: Any, tmp_path: Any
) -> None:
    _, plan, _ = mock_plan
    # The box 0.45 s ahead of uav1: closer than it can stop at 0.65 a_max.
    text = (
        (CORPUS / "obstacle_ahead.yaml").read_text().replace("at_time_s: 11.5", "at_time_s: 10.45")
    )
    (tmp_path / "close.yaml").write_text(text)
    result = simulate(plan, load_scenario(tmp_path / "close.yaml"))
    box = next(e.what for e in result.events if getattr(e.what, "name", "") == "box1")
    lo, hi = np.asarray(box.lo), np.asarray(box.hi)
    told = [w for w in result.warnings if w.kind == "braking"]
    braked = {n: b for r in result.replans for n, b in r.braking.items()}
    assert braked and [w.drone for w in told] == list(braked)
    for w in told:
        brake = braked[w.drone or ""]
        kept = _braked_clearance(brake, lo, hi)
        # No response can beat the full limit's stop on any axis: if even that misses
        # ζ, the operator is told by how much.
        assert ("NO braking" in w.message) == (kept < plan.threshold), w.message
        if kept < plan.threshold:
            assert brake.mode == "full limit"
            assert f"{plan.threshold - kept:.3g} m short" in w.message
    failed = [r for r in result.replans if r.error is not None]
    assert len(failed) == len([w for w in result.warnings if w.kind == "replan_failed"])


@pytest.mark.slow
@pytest.mark.parametrize("path", sorted(CORPUS.glob("*.yaml")), ids=lambda p: p.stem)
def test_multi_event_corpus(mock_plan: Any, path: Any) -> None:
    _, plan, _ = mock_plan
    _check_corpus_run(simulate(plan, load_scenario(path)), plan.threshold)
