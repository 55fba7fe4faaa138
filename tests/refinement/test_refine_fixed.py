"""Refine around fixed drones (RefineProblem.fixed): separation to trajectories that are
not optimised, inside the NLP and in the certificate."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from stlmission.maths.dynamics import Waypoints, velocities_from_positions
from stlmission.model.labels import ClauseKind, TaskWindow
from stlmission.refinement import RefineProblem, refine
from tests.toy import resting, toy_mission, toy_scene

#: Where drone a's straight flight to t1 passes: drone b's home, where b rests.
CROSSING = (-1.5, -2.2, 1.0)


def _scene():  # type: ignore[no-untyped-def]
    mission = toy_mission()
    a, b = mission.fleet
    mission = dataclasses.replace(mission, fleet=(a, dataclasses.replace(b, home_m=CROSSING)))
    scene = toy_scene(mission)
    return dataclasses.replace(scene, pylons=scene.pylons[:1])


def _straight(n: int) -> Waypoints:
    """Drone a home -> t1 (on a straight line) by 8 s, there until 11 s, home by 19 s."""
    home, target = np.array((-3.0, -3.0, 0.5)), np.array((0.0, -1.4, 1.5))
    t = np.arange(n + 1, dtype=float)
    out = np.clip(t / 8.0, 0, 1)
    back = np.clip((t - 11.0) / 8.0, 0, 1)
    s = np.where(t <= 11.0, out, 1.0 - back)[:, None]
    p = home + s * (target - home)
    return Waypoints(1.0, 0.0, p, velocities_from_positions(p, np.zeros(3), 1.0))


def _min_gap(plan, other: np.ndarray) -> float:  # type: ignore[no-untyped-def]
    p = plan.drone("a").waypoints.evaluate(np.linspace(0.0, 30.0, 3001)).p
    return float(np.min(np.linalg.norm(p - other, axis=1)))


def test_optimised_drone_keeps_away_from_a_fixed_one() -> None:
    scene = _scene()
    n = round(scene.mission.horizon_s)
    windows = (TaskWindow("t1", "pylon", "a", 8.0, 11.0),)
    guess = {"a": _straight(n)}
    fixed = {"b": resting(CROSSING, n)}
    gamma = scene.mission.safety.separation_m

    alone = dataclasses.replace(
        scene, mission=dataclasses.replace(scene.mission, fleet=scene.mission.fleet[:1])
    )
    blind = refine(RefineProblem(alone, windows, guess, {"a": 22.0}))
    assert _min_gap(blind, np.asarray(CROSSING)) < gamma  # it would collide

    plan = refine(RefineProblem(scene, windows, guess, {"a": 22.0, "b": 0.0}, fixed=fixed))
    assert plan.passed, plan.reason
    assert _min_gap(plan, np.asarray(CROSSING)) >= gamma + scene.mission.robustness_threshold
    # The fixed drone is in the plan unchanged, and the certificate covers it.
    np.testing.assert_array_equal(plan.drone("b").waypoints.positions, fixed["b"].positions)
    kinds = {(c.kind, c.drone) for c in plan.clauses}
    assert any(kind is ClauseKind.SEPARATION for kind, _ in kinds)
    assert (ClauseKind.HOME, "b") in kinds


def test_fixed_drone_cannot_also_be_optimised() -> None:
    scene = _scene()
    n = round(scene.mission.horizon_s)
    with pytest.raises(ValueError, match="not both"):
        RefineProblem(scene, (), {"a": _straight(n)}, {}, fixed={"a": resting(CROSSING, n)})
