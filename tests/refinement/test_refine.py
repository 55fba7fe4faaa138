"""The refinement NLP on a tiny scene: satisfied, within limits, and honest when not."""

from __future__ import annotations

import numpy as np
import pytest

from stlmission.refinement import RefineSettings, refine
from stlmission.spec import build_spec, plan_trace
from tests.toy import toy_mission, toy_problem, toy_scene


@pytest.fixture(scope="module")
def toy_plan():  # type: ignore[no-untyped-def]
    return refine(toy_problem())


def test_toy_plan_satisfies_the_full_formula(toy_plan) -> None:  # type: ignore[no-untyped-def]
    assert toy_plan.passed, toy_plan.reason
    assert toy_plan.solver.success
    assert toy_plan.robustness >= toy_plan.threshold
    # Refinement improves on the (here deliberately bad) initial guess.
    assert toy_plan.robustness > toy_plan.initial_robustness
    # The epigraph variable is a certified lower bound of the exact robustness.
    assert toy_plan.smooth_robustness <= toy_plan.robustness + 1e-6


def test_toy_plan_respects_limits_on_dense_resampling(toy_plan) -> None:  # type: ignore[no-untyped-def]
    for drone in toy_plan.drones:
        dense = drone.waypoints.sample(0.005)
        assert np.all(
            np.abs(dense.v).max(axis=0) <= np.asarray(drone.limits.max_velocity_mps) * (1 + 1e-6)
        )
        assert np.all(
            np.abs(dense.a).max(axis=0)
            <= np.asarray(drone.limits.max_acceleration_mps2) * (1 + 1e-6)
        )
        assert drone.waypoints.dynamics_residual() < 1e-6


def test_toy_plan_keeps_separation_and_clearance_between_samples(toy_plan) -> None:  # type: ignore[no-untyped-def]
    a, b = (d.waypoints.sample(0.01).p for d in toy_plan.drones)
    assert np.linalg.norm(a - b, axis=1).min() >= 0.8
    tower_lo, tower_hi = np.array([-0.4, -0.4, 0.0]), np.array([0.4, 0.4, 4.0])
    for p in (a, b):
        inside = np.all((p > tower_lo) & (p < tower_hi), axis=1)
        assert not inside.any()


def test_formula_text_in_the_plan_re_evaluates_to_the_recorded_robustness(toy_plan) -> None:  # type: ignore[no-untyped-def]
    from stlmission.maths.stl import parse, robustness

    formula = parse(toy_plan.formula)
    value = robustness(formula, plan_trace(toy_plan), toy_plan.regions)
    assert value == pytest.approx(toy_plan.robustness, abs=1e-9)


def test_refinement_is_deterministic(toy_plan) -> None:  # type: ignore[no-untyped-def]
    again = refine(toy_problem())
    for x, y in zip(toy_plan.drones, again.drones):
        np.testing.assert_array_equal(x.waypoints.positions, y.waypoints.positions)


def test_unreachable_target_is_reported_not_hidden() -> None:
    # The targets' boxes (t1: y in [-0.35, 0.15], t2: y in [-0.15, 0.35]) lie wholly
    # inside the tower box (|y| <= 0.4): no plan can satisfy the spec. (At target_y = 0.2
    # t2's box pokes 0.05 m out of the tower, and the best plan, hovering 0.025 m outside
    # it, is certified at +0.025.)
    plan = refine(toy_problem(toy_scene(target_y=0.1)), RefineSettings(max_iterations=200))
    assert not plan.satisfied
    assert plan.robustness < 0
    assert plan.reason is not None
    # Both targets are inside the tower, and b must also leave the tower by its home
    # clause (from its return): the reason names the (round-off) lowest of the clauses
    # that tie at the optimum, and the exact value of each target clause is negative.
    assert any(name in plan.reason for name in ("t1", "t2", "obstacles_b", "home_b"))
    from stlmission.spec import evaluate_clauses, plan_spec, plan_trace

    values = {
        v.clause.name: v.robustness for v in evaluate_clauses(plan_spec(plan), plan_trace(plan))
    }
    assert values["t1"] < 0 and values["t2"] < 0


def test_extra_clause_is_optimised_and_checked() -> None:
    mission = toy_mission(extra_clauses=("G[12,15] (z(b) >= 1.6)",))
    plan = refine(toy_problem(toy_scene(mission)))
    assert plan.passed, plan.reason
    spec = build_spec(plan.scene)
    z = plan.drone("b").waypoints.evaluate(np.arange(12.0, 15.01, 0.5)).p[:, 2]
    assert z.min() >= 1.6
    assert "extra_1" in [c.name for c in spec.clauses]


def test_task_weights_buy_a_larger_margin_for_the_preferred_task() -> None:
    import dataclasses

    from stlmission.spec import evaluate_clauses

    mission = dataclasses.replace(toy_mission(), weights={"t1": 2.0})
    plan = refine(toy_problem(toy_scene(mission)))
    assert plan.passed, plan.reason
    spec = build_spec(plan.scene)
    values = {v.clause.name: v.robustness for v in evaluate_clauses(spec, plan_trace(plan))}
    mean_weight = sum(c.weight for c in spec.clauses) / len(spec.clauses)
    others = min(v for name, v in values.items() if name != "t1")
    # The preferred task keeps w̄ = 2/mean times the margin the optimiser could give all.
    assert values["t1"] >= (2.0 / mean_weight) * plan.smooth_robustness - 1e-6
    assert values["t1"] > others


def test_safety_terms_are_checked_between_samples() -> None:
    """Two drones that cross between two samples: the fine-grid check sees it."""
    from stlmission.maths.dynamics import Waypoints, velocities_from_positions
    from stlmission.refinement import _active_terms

    scene = toy_scene()
    t = np.arange(4.0)
    a = np.stack([t - 1.5, np.zeros(4), np.ones(4)], axis=1)  # x = -1.5 .. 1.5
    b = a * np.array([-1.0, 1.0, 1.0])  # the mirror image: they meet at x = 0, t = 1.5
    trajectories = {
        name: Waypoints(1.0, 0.0, p, velocities_from_positions(p, np.array([1.0, 0, 0]) * s, 1.0))
        for name, p, s in (("a", a, 1.0), ("b", b, -1.0))
    }
    coarse = {n: w.sample(1.0).p for n, w in trajectories.items()}
    separations = build_spec(scene).separations()
    _, at_samples = _active_terms(coarse, scene, separations, 0.0)
    assert not at_samples  # 1 m apart at t = 1 and 2: above Γ_dis = 0.8 at every sample
    fine = {n: w.sample(0.01).p for n, w in trajectories.items()}
    _, between = _active_terms(fine, scene, separations, 0.0)
    assert between and all(100 < i < 200 for _, _, i in between)
