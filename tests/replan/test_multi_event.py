"""Issue 21: every event answered at once, merged while a replan is computed, braking
during the latency, and no replan adopted below ζ without a warning."""

from __future__ import annotations

import dataclasses
import json
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from stlmission.artefacts.documents import SCHEMA_VERSIONS
from stlmission.braking import BrakeReference, box_clearance
from stlmission.simulate import SimulationResult, load_scenario, simulate

from .conftest import SCENARIOS, done_by, states_at

CORPUS = SCENARIOS / "mockup_2uav" / "multi_event"


def _check_corpus_run(result: SimulationResult, zeta: float) -> None:
    """Satisfied (or the impossible tasks named), and nothing below ζ adopted silently."""
    adopted = [r for r in result.replans if r.error is None and not r.superseded]
    for r in adopted:
        assert r.robustness_after is not None
        assert r.robustness_after >= zeta or r.warning is not None, r
    assert result.satisfied, result.summary()
    named = set(result.excluded_tasks)
    assert named == {t for r in adopted for t in r.impossible_tasks}


# --------------------------------------------------------------------- braking


@settings(max_examples=60, deadline=None)
@given(
    v=st.lists(st.floats(-1.5, 1.5), min_size=3, max_size=3),
    a=st.lists(st.floats(0.2, 2.0), min_size=3, max_size=3),
)
def test_braking_stays_within_the_limits_and_stops(v: list[float], a: list[float]) -> None:
    from stlmission.dynamics import VELOCITY_STEP_FACTOR

    amax = np.asarray(a)
    brake = BrakeReference.from_state(3.0, np.array([1.0, 2.0, 3.0]), np.asarray(v), amax)
    times = 3.0 + np.linspace(0.0, brake.stop_s + 1.0, 400)
    P, V, A = brake.at(times)
    assert np.all(np.abs(A) <= VELOCITY_STEP_FACTOR * amax + 1e-9)
    # Velocity integrates the acceleration and position the velocity (trapezoid rule,
    # exact but for the one step where braking ends).
    dt = np.diff(times)[:, None]
    kink = float(np.max(np.abs(A))) * float(dt.max()) ** 2
    assert np.allclose(np.diff(V, axis=0), 0.5 * (A[1:] + A[:-1]) * dt, atol=kink / dt.max())
    assert np.allclose(np.diff(P, axis=0), 0.5 * (V[1:] + V[:-1]) * dt, atol=1e-12 + kink)
    # It ends at rest where the module docs say, and stays there.
    p_end, v_end, a_end = brake.at(np.array([3.0 + brake.stop_s + 0.5]))
    assert np.allclose(v_end, 0.0) and np.allclose(a_end, 0.0)
    assert np.allclose(p_end[0], brake.rest_position)
    # Straight along the initial velocity: never back past the start.
    assert np.all(((P - P[0]) @ np.asarray(v)) >= -1e-12)


def test_box_clearance_is_the_stl_outbox_robustness() -> None:
    from stlmission.stl import Box, Environment, OutBox, Trace, robustness

    rng = np.random.default_rng(4)
    lo, hi = np.array([-0.5, 0.0, 1.0]), np.array([0.5, 0.4, 2.0])
    env = Environment(boxes={"b": Box(tuple(lo), tuple(hi))}, segments={})
    for _ in range(20):
        P = rng.uniform(-1.5, 2.5, size=(7, 3))
        trace = Trace(0.5, {"d": P}, {"d": np.zeros_like(P)}, 0.0)
        from stlmission.stl import Always, Interval

        expected = float(robustness(Always(Interval(0.0, 3.0), OutBox("d", "b")), trace, env))
        assert box_clearance(P, lo, hi) == pytest.approx(expected, abs=1e-12)


# ---------------------------------------------------------------- retry policy


def test_replan_below_threshold_is_retried_then_adopted_with_a_warning(mock_plan: Any) -> None:
    from stlmission.replan import NewObstacle
    from stlmission.replan_policy import RetryPolicy, assured_replan
    from stlmission.spec import build_spec, evaluate_clauses, plan_trace

    _, plan, _ = mock_plan
    # ζ = 0.5 m is out of reach on the mock-up (its best plan has 0.167 m).
    mission = dataclasses.replace(plan.scene.mission, robustness_threshold=0.5)
    strict = dataclasses.replace(plan, scene=dataclasses.replace(plan.scene, mission=mission))
    box = NewObstacle("crate", (-1.6, -2.6, 1.0), (-1.3, -2.3, 1.4))
    from stlmission.replan import Event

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
    info = assured.result.info
    assert info["warning"]["shortfall_m"] == warning.shortfall_m
    assert [a["label"] for a in info["attempts"]] == labels
    assert "replan_attempt_5_s" in new.timings


# ------------------------------------------------------------------ simulation


def test_issue_two_obstacles_two_seconds_apart_are_both_answered_at_once(
    mock_plan: Any,
) -> None:
    _, plan, _ = mock_plan
    scenario = load_scenario(CORPUS / "two_obstacles.yaml")
    assert scenario.triggers.min_interval_s == 4.0
    result = simulate(plan, scenario)
    # Each obstacle triggers its own replan at once, although 2 s < min_interval_s.
    assert [(t.time_s, t.reason, t.acted) for t in result.triggers] == [
        (6.0, "obstacle", True),
        (8.0, "obstacle", True),
    ]
    assert [(r.trigger_time_s, r.start_time_s) for r in result.replans] == [(6.0, 7.0), (8.0, 9.0)]
    _check_corpus_run(result, plan.threshold)
    # Acceptance: the flown trace keeps ζ, and no obstacle margin is touched.
    assert result.final_robustness >= plan.threshold, result.summary()
    assert min(v for n, v in result.final_clauses if n.startswith("new_obstacle")) >= 0.0


def test_event_during_a_replan_is_merged_and_the_stretch_is_braked(mock_plan: Any) -> None:
    _, plan, _ = mock_plan
    scenario = load_scenario(CORPUS / "obstacle_then_loss.yaml")
    result = simulate(plan, scenario)
    first, second = result.replans[:2]
    # Flying the old plan until the replan starts (11 s) would enter the box, 0.8 s
    # ahead of uav1: it brakes from 10 s instead.
    box = next(e.what for e in result.events if getattr(e.what, "name", "") == "box1")
    lo, hi = np.asarray(box.lo), np.asarray(box.hi)
    ref = plan.drone("uav1").waypoints.evaluate(np.arange(10.0, 11.0, 0.05)).p
    assert box_clearance(ref, lo, hi) < 0.0
    brake = first.braking["uav1"]
    assert brake.start_s == 10.0 and box_clearance(brake.at(np.arange(10, 12, 0.05))[0], lo, hi) > 0
    # The loss at 10.5 s arrives while that replan is being computed (until 11 s): one
    # replan answers both, its latency counted from the loss, from the braking state.
    assert first.superseded and not second.superseded
    assert (second.trigger_time_s, second.start_time_s) == (10.5, 12.0)
    assert second.reasons == ("obstacle", "lost") and second.lost_drones == ("uav2",)
    assert second.plan is not None
    start = second.plan.drone("uav1").waypoints.evaluate(np.array([12.0]))
    assert np.allclose(start.p[0], brake.rest_position, atol=0.02)
    assert np.allclose(start.v[0], 0.0, atol=0.02)
    # At rest 3 cm from the box, no replan can reach ζ: adopted, with a warning each,
    # and no pointless retries.
    kinds = [w.kind for w in result.warnings]
    assert kinds[:3] == ["braking", "below_threshold", "below_threshold"]
    for r in (first, second):
        assert r.warning is not None and r.warning.limited_by_start
        assert r.warning.clause == "obstacles_uav1" and len(r.attempts) == 1
        assert r.warning.shortfall_m == pytest.approx(plan.threshold - r.robustness_after)
    _check_corpus_run(result, plan.threshold)
    assert result.final_robustness > 0.0


def test_cli_prints_the_braking_warning_when_it_happens(
    mock_plan: Any, tmp_path: Any, cli: Any
) -> None:
    _, _, path = mock_plan
    out = tmp_path / "sim.json"
    scenario = CORPUS / "obstacle_ahead.yaml"
    run = cli("simulate", str(path), "--events", str(scenario), "-o", str(out))
    assert run.returncode == 0, run.stderr
    lines = run.stderr.strip().splitlines()
    braking = [i for i, line in enumerate(lines) if "uav1 brakes" in line]
    summary = [i for i, line in enumerate(lines) if line.startswith("simulation ")]
    assert braking and summary and braking[0] < summary[0]
    data = json.loads(out.read_text())
    assert data["schema_version"] == SCHEMA_VERSIONS["simulation"]
    assert data["warnings"][0]["kind"] == "braking"
    assert data["replans"][0]["braking"][0]["drone"] == "uav1"
    assert cli("validate", str(out)).returncode == 0


@pytest.mark.slow
@pytest.mark.parametrize("path", sorted(CORPUS.glob("*.yaml")), ids=lambda p: p.stem)
def test_multi_event_corpus(mock_plan: Any, path: Any) -> None:
    _, plan, _ = mock_plan
    _check_corpus_run(simulate(plan, load_scenario(path)), plan.threshold)
