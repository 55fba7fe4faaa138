"""The mission formula: printed, parsed back, evaluated; bad user clauses are located."""

from __future__ import annotations

import dataclasses
import json
from typing import Any

import numpy as np
import pytest

from stlmission.geometry import extract_scene
from stlmission.kernel.errors import SpecError
from stlmission.maths.dynamics import Limits, Waypoints, velocities_from_positions
from stlmission.maths.stl import Always, InBox, Interval, parse, robustness
from stlmission.model.labels import ClauseKind, TaskWindow
from stlmission.model.mission_parsing import load_mission
from stlmission.model.plan import DronePlan, Plan, SolverStats
from stlmission.model.scene import Scene
from stlmission.spec import (
    MissionSpec,
    build_spec,
    evaluate_clauses,
    fixed_spec,
    plan_spec,
    trace_of,
)

from .conftest import MISSIONS, run_cli
from .toy import resting, toy_mission, toy_problem, toy_scene


@pytest.mark.parametrize("name", ["mockup_2uav", "nrel5mw_3uav", "mockup_2uav_preferences"])
def test_mission_formula_prints_and_parses_back_equal(name: str) -> None:
    scene = extract_scene(load_mission(MISSIONS / f"{name}.yaml"))
    spec = build_spec(scene)
    assert parse(str(spec.formula)) == spec.formula
    kinds = {c.kind for c in spec.clauses}
    assert {"workspace", "obstacles", "separation", "pylon", "scan", "home"} <= kinds
    drones = [d.name for d in scene.mission.fleet]
    assert (
        len([c for c in spec.clauses if c.kind == "separation"])
        == len(drones) * (len(drones) - 1) // 2
    )
    gap = scene.mission.safety.separation_m
    pairs = {frozenset((d, e)) for i, d in enumerate(drones) for e in drones[i + 1 :]}
    assert spec.separations() == dict.fromkeys(pairs, gap)


def test_a_separation_clause_of_another_form_is_refused() -> None:
    from stlmission.maths.stl import Eventually

    spec = build_spec(extract_scene(load_mission(MISSIONS / "mockup_2uav.yaml")))
    clauses = tuple(
        dataclasses.replace(c, formula=Eventually(c.formula.interval, c.formula.child))
        if c.kind == "separation"
        else c
        for c in spec.clauses
    )
    with pytest.raises(SpecError, match="clause separation_uav1_uav2: expected G dist"):
        dataclasses.replace(spec, clauses=clauses).separations()


def test_mission_formula_evaluates_on_a_synthetic_trace() -> None:
    scene = extract_scene(load_mission(MISSIONS / "mockup_2uav.yaml"))
    spec = build_spec(scene)
    n = round(scene.mission.horizon_s)
    stay_home = {d.name: resting(d.home_m, n) for d in scene.mission.fleet}
    value = robustness(spec.formula, trace_of(stay_home, 0.5), spec.environment)
    # Staying home keeps every safety and home clause but misses every task.
    assert value < 0
    by_clause = {
        c.name: robustness(c.formula, trace_of(stay_home, 0.5), spec.environment)
        for c in spec.clauses
    }
    assert by_clause["home_uav1"] == pytest.approx(scene.mission.home_half_size_m)
    assert by_clause["pylon_1"] < 0


def test_weights_make_a_weighted_top_level_conjunction() -> None:
    mission = dataclasses.replace(toy_mission(), weights={"t1": 3.0})
    formula = build_spec(toy_scene(mission)).formula
    assert formula.weights is not None  # type: ignore[attr-defined]
    assert 3.0 in formula.weights  # type: ignore[attr-defined]
    assert "&{" in str(formula)


def test_bad_extra_clause_is_a_located_error() -> None:
    mission = toy_mission(extra_clauses=("G[0,10 (z(a) >= 1)",))
    with pytest.raises(SpecError, match=r"extra_clauses\[0\]:1:"):
        build_spec(toy_scene(mission))
    mission = toy_mission(extra_clauses=("G[0,10] (z(zeppelin) >= 1)",))
    with pytest.raises(SpecError, match="unknown drone 'zeppelin'"):
        build_spec(toy_scene(mission))


def test_spec_command_text_clauses_and_json() -> None:
    mission = str(MISSIONS / "mockup_2uav.yaml")
    text = run_cli("spec", mission)
    assert text.returncode == 0, text.stderr
    assert text.stdout.startswith("G[0, 90] in_box(uav1, workspace)")
    clauses = run_cli("spec", mission, "--clauses")
    names = [line.split(":")[0] for line in clauses.stdout.splitlines()]
    assert "separation_uav1_uav2" in names and "blade1_pressure" in names
    tree = json.loads(run_cli("spec", mission, "--format", "json").stdout)
    assert tree["clauses"][0]["formula"]["op"] == "Always"
    assert "workspace" in tree["regions"]["boxes"]
    assert np.isfinite(tree["regions"]["boxes"]["workspace"]["max_m"]).all()


# --------------------------------------------------------------- the allocation fixed in


def _fixed_toy() -> tuple[Any, Any, Any]:
    scene = toy_scene()
    problem = toy_problem(scene)
    return scene, problem, fixed_spec(scene, problem.windows, problem.home_from_s)


def test_fixed_spec_collapses_tasks_to_their_window_and_drone() -> None:
    scene, _, spec = _fixed_toy()
    mission_spec = build_spec(scene)
    assert [c.name for c in spec.clauses] == [c.name for c in mission_spec.clauses]
    t1 = spec.clause("t1")
    assert t1.kind is ClauseKind.PYLON and t1.drone == "a"
    assert t1.formula == Always(Interval(8.0, 11.0), InBox("a", "t1"))
    assert spec.clause("t2").drone == "b"
    # Untouched: the safety clauses.
    assert spec.clause("workspace_a") == mission_spec.clause("workspace_a")
    assert parse(str(spec.formula)) == spec.formula


def test_fixed_home_clause_holds_from_the_scheduled_return() -> None:
    scene, problem, spec = _fixed_toy()
    home_a = spec.clause("home_a")
    assert home_a.kind is ClauseKind.HOME and home_a.from_s == 22.0
    assert home_a.formula == Always(Interval(22.0, 30.0), InBox("a", "home_a"))
    # A return after T_N - home_hold falls back to the mission's own final window.
    late = fixed_spec(scene, problem.windows, {"a": 29.5})
    assert late.clause("home_a").formula == build_spec(scene).clause("home_a").formula
    assert late.clause("home_b").from_s is None  # no return given: the mission's clause
    # From a replanning start t0 the interval is relative to t0.
    replanned = fixed_spec(scene, (), {"a": 22.0}, start_time_s=5.0)
    assert replanned.clause("home_a").formula.interval == Interval(17.0, 25.0)  # type: ignore[attr-defined]


def test_every_fixed_clause_implies_the_mission_clause() -> None:
    """ρ(fixed clause) <= ρ(mission clause) on any trace: the fixed spec is stricter."""
    scene, _, spec = _fixed_toy()
    mission_spec = build_spec(scene)
    rng = np.random.default_rng(7)
    n = round(scene.mission.horizon_s)
    homes = {d.name: np.asarray(d.home_m) for d in scene.mission.fleet}
    targets = [np.asarray(t.centre_m) for t in scene.pylons]
    for _ in range(20):
        trajectories = {}
        for name, home in homes.items():
            # Wander between home and the targets, so that clauses take both signs.
            anchors = [home, *rng.permutation(targets), home]
            knots = np.linspace(0, n, len(anchors))
            p = np.column_stack(
                [np.interp(np.arange(n + 1), knots, [a[j] for a in anchors]) for j in range(3)]
            )
            p += rng.normal(scale=0.3, size=p.shape)
            trajectories[name] = Waypoints(1.0, 0.0, p, np.zeros_like(p))
        trace = trace_of(trajectories, scene.mission.solver.sample_period_s)
        fixed = {v.clause.name: v.robustness for v in evaluate_clauses(spec, trace)}
        loose = {v.clause.name: v.robustness for v in evaluate_clauses(mission_spec, trace)}
        for name, value in fixed.items():
            assert value <= loose[name] + 1e-12, name


@pytest.mark.parametrize(
    ("window", "message"),
    [
        (TaskWindow("t9", "pylon", "a", 8.0, 11.0), "'t9': not a task"),
        (TaskWindow("t1", "pylon", "zeppelin", 8.0, 11.0), "unknown drone 'zeppelin'"),
        (TaskWindow("t1", "scan", "a", 8.0, 11.0), "kind 'scan', the task is a pylon"),
        (TaskWindow("t1", "pylon", "a", 28.0, 31.0), r"starts at 28 s, outside \[0, 27\] s"),
    ],
)
def test_bad_windows_are_spec_errors(window: TaskWindow, message: str) -> None:
    with pytest.raises(SpecError, match=message):
        fixed_spec(toy_scene(), (window,), {})


def test_two_windows_for_one_task_are_a_spec_error() -> None:
    w = TaskWindow("t1", "pylon", "a", 8.0, 11.0)
    with pytest.raises(SpecError, match="two windows"):
        fixed_spec(toy_scene(), (w, w), {})


def _no_task_scene() -> Scene:
    """The toy scene without tasks: only safety and home clauses."""
    return dataclasses.replace(toy_scene(), pylons=())


def _excursion_plan(spec: MissionSpec, clauses: bool) -> Plan:
    """Drone a rests home, flies 1 m out during [10, 20] s and back; b rests home."""
    scene = _no_task_scene()
    n = round(scene.mission.horizon_s)
    home_a = np.asarray(scene.mission.drone("a").home_m)
    x = np.zeros(n + 1)
    x[10:21] = 0.5 * (1.0 - np.cos(np.linspace(0.0, 2.0 * np.pi, 11)))  # 0 -> 1 m -> 0
    p = home_a + np.column_stack([x, np.zeros_like(x), np.zeros_like(x)])
    a = Waypoints(1.0, 0.0, p, velocities_from_positions(p, np.zeros(3), 1.0))
    drones = []
    for d in scene.mission.fleet:
        w = a if d.name == "a" else resting(d.home_m, n)
        drones.append(DronePlan(d.name, Limits(d.max_velocity_mps, d.max_acceleration_mps2), w))
    return Plan(
        scene=scene,
        mode="fixed",
        formula=spec.formula.to_text(),
        regions=spec.regions_dict(),
        windows=(),
        drones=tuple(drones),
        sample_period_s=scene.mission.solver.sample_period_s,
        robustness=0.0,
        threshold=scene.mission.robustness_threshold,
        initial_robustness=0.0,
        smooth_robustness=None,
        solver=SolverStats("handmade", "Solve_Succeeded", True, 0, None),
        clauses=spec.labels() if clauses else (),
    )


def test_a_drone_that_leaves_home_after_its_return_is_unsatisfied() -> None:
    from stlmission.report import make_report

    scene = _no_task_scene()
    # Back at 5 s on the schedule; it leaves again at 10 s and is back by 20 s < 27 s.
    fixed = fixed_spec(scene, (), {"a": 5.0, "b": 0.0})
    report = make_report(_excursion_plan(fixed, clauses=True), check_structure=False)
    assert not report.passed
    assert report.reason is not None and "home_a" in report.reason
    home = next(c for c in report.clauses if c.name == "home_a")
    assert home.kind is ClauseKind.HOME and home.drone == "a"
    # 1 m out of a ±0.25 m box at the samples; between them the certificate is a lower
    # bound, below the sampled value by at most the trajectory's overshoot (sub-millimetre).
    assert home.sampled_robustness == pytest.approx(0.25 - 1.0)
    assert home.robustness is not None
    assert home.sampled_robustness - 1e-3 <= home.robustness <= home.sampled_robustness
    assert 10.0 < home.worst_time_s < 20.0
    # The mission's own home clause (the final home_hold_s only) does not see it.
    loose = make_report(_excursion_plan(build_spec(scene), clauses=False), check_structure=False)
    assert loose.passed, loose.reason
    loose_home = next(c for c in loose.clauses if c.name == "home_a").robustness
    assert loose_home is not None and loose_home > 0


def test_plan_clause_labels_round_trip_and_are_certified() -> None:
    from stlmission.certificate import certified_spec
    from stlmission.kernel.artefacts.documents import make_document, make_provenance, parse_document
    from stlmission.kernel.artefacts.io import dumps
    from stlmission.kernel.errors import ArtefactError

    fixed = fixed_spec(_no_task_scene(), (), {"a": 5.0})
    plan = _excursion_plan(fixed, clauses=True)
    provenance = make_provenance("test")
    data = json.loads(dumps(make_document("plan", plan.to_dict(), provenance)))
    doc = parse_document(data, "plan.json")
    assert doc.data["clauses"][-2] == {
        "name": "home_a",
        "kind": "home",
        "drone": "a",
        "from_s": 5.0,
    }
    back = Plan.from_dict(doc.data)
    assert back.clauses == plan.clauses
    assert plan_spec(back).clause("home_a").from_s == 5.0
    assert certified_spec(back).formula == fixed.formula
    # An edited label is refused (exit 2), like an edited formula.
    labels = list(plan.clauses)
    labels[-2] = dataclasses.replace(labels[-2], drone="b")
    with pytest.raises(ArtefactError, match=r"\$\.clauses: names, kinds or drones differ"):
        certified_spec(dataclasses.replace(plan, clauses=tuple(labels)))


def test_a_plan_before_clause_labels_is_read_and_certified_on_the_mission_spec() -> None:
    from stlmission.certificate import certified_spec
    from stlmission.kernel.artefacts.documents import make_document, make_provenance, parse_document
    from stlmission.kernel.artefacts.io import dumps
    from stlmission.report import make_report

    scene = _no_task_scene()
    old = _excursion_plan(build_spec(scene), clauses=False)
    data = json.loads(dumps(make_document("plan", old.to_dict(), make_provenance("test"))))
    del data["clauses"]
    data["schema_version"] = "1.4"
    back = Plan.from_dict(parse_document(data, "old plan.json").data)
    assert back.clauses == ()
    assert certified_spec(back).formula == build_spec(scene).formula
    labels = [c.name for c in make_report(back, check_structure=False).clauses]
    assert labels == [c.name for c in build_spec(scene).clauses]  # matched by formula
