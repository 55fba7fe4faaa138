"""A plan that holds at its samples but not between them is refused (exit 4).

The hand-made plan of :mod:`tests.report.handmade` on a 1 s sample grid (the samples
are the waypoints) with a user clause ``G[0,20] z(uav1) <= 2.06`` and uav1 starting with
a vertical velocity of 0.25 m/s: every waypoint is at z = 2 m (sampled robustness
0.06 m >= ζ = 0.05 m), but between waypoints the primitive rises up to ≈ 0.29·v·T ≈
0.072 m above them, 1.2 cm above the ceiling. The 100 Hz checks do not look at user
clauses; only the certificate between samples sees it.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from stlmission.kernel.artefacts import make_document, make_provenance, write_document
from stlmission.maths.dynamics import Waypoints, velocities_from_positions
from stlmission.maths.stl import robustness
from stlmission.maths.stl.continuous import continuous_clauses
from stlmission.model.plan import DronePlan, Plan
from stlmission.model.scene import Scene
from stlmission.report import make_report
from stlmission.spec import MissionSpec, build_spec, certify, piecewise_trace_of, trace_of
from tests.report.handmade import handmade_plan

CEILING_M = 2.06


def _bouncing_plan() -> Plan:
    base = handmade_plan()
    mission = base.scene.mission
    mission = dataclasses.replace(
        mission,
        solver=dataclasses.replace(mission.solver, sample_period_s=1.0),
        extra_clauses=(f"G[0,20] (z(uav1) <= {CEILING_M})",),
    )
    scene: Scene = dataclasses.replace(base.scene, mission=mission)
    w = base.drone("uav1").waypoints
    velocities = velocities_from_positions(w.positions, np.array([0.0, 0.0, 0.25]), 1.0)
    bouncing = Waypoints(1.0, 0.0, w.positions, velocities)
    drones = tuple(
        dataclasses.replace(d, waypoints=bouncing) if d.name == "uav1" else d for d in base.drones
    )
    spec = build_spec(scene)
    return dataclasses.replace(
        base,
        scene=scene,
        formula=spec.formula.to_text(),
        regions=spec.environment,
        drones=drones,
        sample_period_s=1.0,
    )


def test_library_report_sees_the_dip_between_samples() -> None:
    plan = _bouncing_plan()
    report = make_report(plan, check_structure=False)
    clause = next(c for c in report.clauses if c.name == "extra_1")
    assert clause.sampled_robustness == pytest.approx(CEILING_M - 2.0, abs=1e-9)
    assert clause.sampled_robustness >= plan.threshold
    assert clause.robustness is not None and clause.robustness < 0
    # An independent dense evaluation (1 kHz) of the same clause: below it, and close.
    dense = trace_of({d.name: d.waypoints for d in plan.drones}, 1e-3)
    formula = build_spec(plan.scene).clause("extra_1").formula
    reference = robustness(formula, dense)
    assert clause.robustness <= reference + 1e-12
    assert reference - clause.robustness < 1e-5
    assert not report.satisfied
    assert report.reason is not None and report.reason.startswith("clause extra_1")
    assert "between samples" in report.reason
    assert report.checks.passed  # the 100 Hz checks alone would have passed it


def test_cli_refuses_it_with_exit_4(cli, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    plan = _bouncing_plan()
    path = tmp_path / "plan.json"
    write_document(make_document("plan", plan.to_dict(), make_provenance("refine")), path)
    out = tmp_path / "report.json"
    result = cli("report", str(path), "-o", str(out))
    assert result.returncode == 4, result.stderr
    data = json.loads(out.read_text())
    assert data["satisfied"] is False and data["within_margin"] is False
    assert data["sampled_robustness"] >= data["robustness_threshold"]
    assert data["robustness"] < 0
    assert "extra_1" in data["reason"] and "between samples" in data["reason"]
    assert "extra_1" in result.stderr


def test_plan_round_trips_its_sampled_robustness() -> None:
    plan = dataclasses.replace(_bouncing_plan(), sampled_robustness=0.06)
    again = Plan.from_dict(json.loads(json.dumps(plan.to_dict(), default=_json)))
    assert again.sampled_robustness == pytest.approx(0.06)
    assert isinstance(again.drones[0], DronePlan)


def _json(value: object) -> object:
    if isinstance(value, np.ndarray):
        return value.tolist()
    raise TypeError(type(value))


def test_a_weighted_certificate_keeps_the_weights_of_the_conjunction() -> None:
    """With a task weight the root is a weighted ``&``: the certificate combines the clause
    bounds with the same weights as the sampled semantics (it read 0.0778, the plain
    minimum, for the shipped preferences mission whose weighted robustness is 0.0762)."""
    base = handmade_plan()
    spec = build_spec(base.scene)
    heavier = {"separation_uav1_uav2": 2.0, "home_uav1": 0.5}
    clauses = tuple(dataclasses.replace(c, weight=heavier.get(c.name, 1.0)) for c in spec.clauses)
    spec = MissionSpec(clauses, spec.environment)
    assert spec.formula.weights is not None
    trajectories = {d.name: d.waypoints for d in base.drones}
    found = certify(spec, trajectories, base.sample_period_s)
    # Every clause is a G of predicates here: between samples is never above the samples.
    assert all(c.continuous <= c.sampled + 1e-12 for c in found.clauses)
    assert found.continuous <= found.sampled + 1e-12
    trace = piecewise_trace_of(trajectories, base.sample_period_s)
    root, _ = continuous_clauses(spec.formula, trace, spec.environment)
    assert found.continuous == pytest.approx(root, abs=1e-12)
    plain = min(c.continuous for c in found.clauses)
    assert found.continuous != pytest.approx(plain, abs=1e-6)  # the weights change it here
