"""One formula, three readers: on every shipped mission's plan, the exact evaluator of the
spec, the report's per-clause values and the NLP's sample rows agree clause by clause.

The plan is made by the pipeline and read back from its plan.json, as ``stlmission
report`` reads it. The mock-up runs in the default suite; the other shipped missions
are marked slow (``pytest -m slow tests/test_spec_agreement.py``).
"""

from __future__ import annotations

import json
from typing import Any

import numpy as np
import pytest

from stlmission.model.labels import ClauseKind
from stlmission.model.plan import Plan
from stlmission.spec import evaluate_clauses, plan_spec, plan_trace

from .conftest import MISSIONS

SLOW = ("mockup_2uav_mesh", "mockup_2uav_preferences", "nrel5mw_3uav")
VERY_SLOW = ("nrel5mw_6uav_large", "iea15_mesh_4uav")  # minutes each


@pytest.fixture(
    scope="module",
    params=[
        "mockup_2uav",
        *(pytest.param(name, marks=pytest.mark.slow) for name in SLOW + VERY_SLOW),
    ],
)
def shipped_plan(request: pytest.FixtureRequest) -> Plan:
    """The plan of a shipped mission, as read back from its plan.json document."""
    from stlmission.application.stages import allocate_stage, refine_stage, targets_stage
    from stlmission.kernel.artefacts.documents import parse_document
    from stlmission.kernel.artefacts.io import dumps
    from stlmission.model.mission_parsing import load_mission

    scene, targets = targets_stage(load_mission(MISSIONS / f"{request.param}.yaml"))
    allocation, allocation_doc = allocate_stage(scene, targets)
    _, plan_doc = refine_stage(allocation, allocation_doc)
    doc = parse_document(json.loads(dumps(plan_doc.data)), f"{request.param} plan.json")
    return Plan.from_dict(doc.data)


def test_report_clauses_equal_the_exact_evaluator(
    shipped_plan: Plan, monkeypatch: pytest.MonkeyPatch
) -> None:
    from stlmission.report import make_report

    # A camera plan's coverage reloads its mesh file, named relative to the mission's folder.
    monkeypatch.chdir(MISSIONS)
    plan = shipped_plan
    exact = evaluate_clauses(plan_spec(plan), plan_trace(plan))
    report = make_report(plan, check_structure=False)
    assert [c.name for c in report.clauses] == [v.clause.name for v in exact]
    assert [c.kind for c in report.clauses] == [v.clause.kind for v in exact]
    assert [c.name for c in plan.clauses] == [v.clause.name for v in exact]
    for c, v in zip(report.clauses, exact):
        assert c.robustness is not None and c.sampled_robustness is not None
        assert c.sampled_robustness == pytest.approx(v.robustness, abs=1e-12), c.name
        # Between samples a clause can only be lower (every fixed clause is a G of &).
        assert c.robustness <= c.sampled_robustness + 1e-12, c.name
        assert c.within_margin == (c.robustness >= plan.threshold)
        assert c.satisfied == (c.robustness >= 0)
    # plan.robustness was computed before plan.json rounded the waypoints to 11 digits.
    assert report.robustness == pytest.approx(plan.robustness, rel=1e-7, abs=1e-9)
    assert report.sampled_robustness == pytest.approx(plan.sampled_robustness, rel=1e-7)
    # The plan is certified on the allocation-fixed spec: every home clause starts at
    # the drone's scheduled return (or T_N - home_hold_s), never later.
    mission = plan.scene.mission
    for v in exact:
        if v.clause.kind is ClauseKind.HOME:
            assert v.clause.from_s is not None
            assert v.clause.from_s <= mission.horizon_s - mission.home_hold_s + 1e-9


def _nlp_trace(plan: Plan) -> tuple[Any, float]:
    """The trace of the NLP's sample rows ``S = Ap P + Av V``, ``W = Bp P + Bv V`` (refine's
    own sampling matrices) at the plan's waypoints, and their largest gap to the exact
    evaluator's samples."""
    from stlmission.maths.dynamics import Grid, sampling_matrices
    from stlmission.maths.stl import Trace

    solver = plan.scene.mission.solver
    first = plan.drones[0].waypoints
    grid = Grid(solver.segment_time_s, solver.samples_per_segment)
    ap, av, bp, bv = sampling_matrices(grid, first.segments)
    positions, velocities = {}, {}
    gap = 0.0
    for d in plan.drones:
        w = d.waypoints
        positions[d.name] = ap @ w.positions + av @ w.velocities
        velocities[d.name] = bp @ w.positions + bv @ w.velocities
        exact = w.sample(plan.sample_period_s)
        gap = max(gap, float(np.max(np.abs(positions[d.name] - exact.p))))
        gap = max(gap, float(np.max(np.abs(velocities[d.name] - exact.v))))
    trace = Trace(plan.sample_period_s, positions, velocities, t0=first.start_time_s)
    return trace, gap


def test_nlp_rows_agree_with_the_exact_evaluator(shipped_plan: Plan) -> None:
    """Where refine encodes a predicate exactly (boxes, span bounds, the tube), its rows
    are the predicate's robustness on ``S``; so evaluating every clause on the NLP's
    rows must give the exact evaluator's value at the solution, to 1e-9. A camera plan's
    pointing clauses have no NLP rows (the heading is planned after the positions)."""
    from stlmission.spec import MissionSpec

    plan = shipped_plan
    full = plan_spec(plan)
    spec = MissionSpec(
        tuple(c for c in full.clauses if c.kind is not ClauseKind.POINTING), full.environment
    )
    assert len(spec.clauses) < len(full.clauses) or not plan.scene.mission.has_camera
    trace, gap = _nlp_trace(plan)
    assert gap <= 1e-9
    on_rows = evaluate_clauses(spec, trace)
    exact = evaluate_clauses(spec, plan_trace(plan))
    for r, v in zip(on_rows, exact):
        assert r.robustness == pytest.approx(v.robustness, abs=1e-9), v.clause.name
