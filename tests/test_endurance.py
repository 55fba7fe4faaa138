"""Endurance is a clause: in the spec, certified, measured per drone, exit 4 when broken.

The independent check here is plain box membership on the dense (1 kHz) trajectory,
written apart from :mod:`stlmission.model.endurance`.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
import yaml

import stlmission
from stlmission.application.stages import refine_stage, save_document
from stlmission.kernel.artefacts.documents import make_provenance, validated_document
from stlmission.maths.stl import Always, InBox, Interval
from stlmission.model.endurance import Airborne, airborne, endurance_formula
from stlmission.model.labels import ClauseKind
from stlmission.spec import build_spec, evaluate_clauses, plan_spec, plan_trace
from tests.conftest import run_cli

ROOT = Path(__file__).resolve().parents[1]


def _dense_airborne(plan: stlmission.Plan, name: str) -> tuple[float, float]:
    """(first time out of the home box, time back in it for good; inf if not home at
    the end) at 1 kHz."""
    mission = plan.scene.mission
    d = plan.drone(name).waypoints
    t = np.arange(d.start_time_s, d.end_time_s + 1e-9, 1e-3)
    p = d.evaluate(t).p
    home = np.asarray(mission.drone(name).home_m)
    out = np.abs(p - home).max(axis=1) > mission.home_half_size_m
    idx = np.flatnonzero(out)
    home = float(t[idx[-1] + 1]) if idx[-1] + 1 < len(t) else np.inf
    return float(t[idx[0]]), home


def test_the_clause_is_home_for_good_from_the_deadline() -> None:
    f = endurance_formula("d", "home_d", 150.0, horizon_s=300.0)
    assert f == Always(Interval(150.0, 300.0), InBox("d", "home_d"))
    # A replan at t0 = 100 s: 50 s left; at 200 s: already due, home from now on.
    later = endurance_formula("d", "home_d", 150.0, horizon_s=300.0, start_time_s=100.0)
    assert later == Always(Interval(50.0, 200.0), InBox("d", "home_d"))
    due = endurance_formula("d", "home_d", 150.0, horizon_s=300.0, start_time_s=200.0)
    assert due == Always(Interval(0.0, 100.0), InBox("d", "home_d"))
    long = endurance_formula("d", "home_d", 900.0, horizon_s=300.0)
    assert long == Always(Interval(300.0, 300.0), InBox("d", "home_d"))
    with pytest.raises(ValueError, match="endurance_s > 0"):
        endurance_formula("d", "h", 0.0, horizon_s=10.0)
    with pytest.raises(ValueError, match="horizon_s >= start_time_s"):
        endurance_formula("d", "h", 5.0, horizon_s=10.0, start_time_s=11.0)


def test_airborne_measurement_on_hand_made_samples() -> None:
    t = np.arange(11.0)
    x = np.array([0, 0, 2, 3, 3, 0, 2, 0, 0, 0, 0], dtype=float)  # out 2-4, back, out 6
    p = np.stack([x, 0 * x, 0 * x], axis=1)
    a = airborne("d", t, p, (-1, -1, -1), (1, 1, 1), 6.0)
    assert (a.left_s, a.home_s, a.airborne_s, a.overrun_s) == (2.0, 7.0, 5.0, 1.0)
    assert not a.passed and "1.0 s beyond its endurance_s = 6 s" in a.text()
    ok = airborne("d", t, p, (-1, -1, -1), (1, 1, 1), 7.0)
    assert ok.passed and "within" in ok.text()
    away = airborne("d", t, p + np.array([0.0, 5.0, 0.0]), (-1, -1, -1), (1, 1, 1), 7.0)
    assert away.home_s is None and not away.passed and "not back home" in away.text()
    stays = airborne("d", t, 0 * p, (-1, -1, -1), (1, 1, 1), 7.0)
    assert stays.left_s is None and stays.passed
    with pytest.raises(ValueError):
        Airborne("d", 0.0, 0.0, None, None, None, None)


def _mission(tmp_path: Path, endurance: dict[str, float]) -> Path:
    data = yaml.safe_load((ROOT / "missions" / "mockup_2uav.yaml").read_text())
    for d in data["fleet"]:
        if d["name"] in endurance:
            d["endurance_s"] = endurance[d["name"]]
    path = tmp_path / "mission.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def test_every_drone_with_an_endurance_has_a_clause(tmp_path: Path) -> None:
    mission = stlmission.load_mission(_mission(tmp_path, {"uav1": 30.0}))
    spec = build_spec(stlmission.extract_scene(mission))
    found = [c for c in spec.clauses if c.kind is ClauseKind.ENDURANCE]
    assert [(c.name, c.drone, c.from_s) for c in found] == [("endurance_uav1", "uav1", 30.0)]
    proc = run_cli("spec", str(tmp_path / "mission.yaml"), "--clauses")
    assert "endurance_uav1: G[30, " in proc.stdout


@pytest.fixture(scope="module")
def broken(tmp_path_factory: pytest.TempPathFactory) -> tuple[stlmission.Plan, Path]:
    """The mock-up planned with an endurance that the allocation's windows break: the
    allocation is made without it, then uav1's endurance is cut to 20 s (the allocator
    would refuse it; refine must not certify it)."""
    tmp = tmp_path_factory.mktemp("broken")
    mission = stlmission.load_mission(ROOT / "missions" / "mockup_2uav.yaml")
    allocation = stlmission.allocate(stlmission.extract_scene(mission))
    fleet = tuple(
        dataclasses.replace(d, endurance_s=20.0) if d.name == "uav1" else d for d in mission.fleet
    )
    scene = dataclasses.replace(allocation.scene, mission=dataclasses.replace(mission, fleet=fleet))
    allocation = dataclasses.replace(allocation, scene=scene)
    body = allocation.to_dict()
    provenance = make_provenance("allocate", {"scene": body["scene"]})
    plan, doc = refine_stage(allocation, validated_document("allocation", body, provenance))
    path = tmp / "plan.json"
    save_document(doc, path)
    return plan, path


def test_a_broken_endurance_is_never_satisfied(broken: tuple[stlmission.Plan, Path]) -> None:
    plan, path = broken
    assert not plan.satisfied and plan.reason is not None
    assert "uav1" in plan.reason and "endurance_s = 20 s" in plan.reason
    left, home = _dense_airborne(plan, "uav1")
    assert home > 20.0  # the independent check agrees that the limit is broken
    proc = run_cli("report", str(path), "-o", str(path.parent / "report.json"))
    assert proc.returncode == 4, proc.stderr
    assert "endurance_uav1" in proc.stderr and "endurance_s = 20 s" in proc.stderr
    report = json.loads((path.parent / "report.json").read_text())
    (check,) = report["checks"]["endurance"]
    assert check["drone"] == "uav1" and not check["passed"]
    assert check["left_s"] == pytest.approx(left, abs=0.011)
    if np.isfinite(home):
        assert check["home_s"] == pytest.approx(home, abs=0.011)
        assert check["overrun_s"] == pytest.approx(home - 20.0, abs=0.011)
    else:
        assert check["home_s"] is None and check["overrun_s"] is None


def test_validate_and_simulate_recheck_the_endurance(
    broken: tuple[stlmission.Plan, Path], tmp_path: Path
) -> None:
    """A plan that breaks uav1's endurance fails ``validate`` and its flown trace fails
    ``simulate``, both exit 4 naming the drone and the overrun (#30)."""
    plan, path = broken
    _, home = _dense_airborne(plan, "uav1")
    checked = run_cli("validate", str(path))
    assert checked.returncode == 4, checked.stderr
    last = checked.stderr.strip().splitlines()[-1]
    assert last.startswith(f"stlmission: error: {path}: endurance: uav1 ")
    if np.isfinite(home):
        overrun = f"{home - 20.0:.1f} s beyond its endurance_s = 20 s"
        assert overrun in last or f"{home - 20.0 + 0.1:.1f} s beyond" in last, last
    sim = tmp_path / "sim.json"
    run = run_cli("simulate", str(path), "--no-replan", "-o", str(sim))
    assert run.returncode == 4, run.stderr
    final = json.loads(sim.read_text())["final"]
    (flown,) = final["endurance"]
    assert flown["drone"] == "uav1" and not flown["passed"]
    assert not final["satisfied"] and not final["within_margin"]
    last = run.stderr.strip().splitlines()[-1]
    assert "the flown trace is NOT satisfied" in last
    assert "; uav1 " in last and "endurance_s = 20 s" in last  # airborne or never home
    assert run_cli("validate", str(sim)).returncode == 0


def test_endurance_robustness_matches_an_independent_computation(
    broken: tuple[stlmission.Plan, Path],
) -> None:
    """ρ(endurance) = least depth inside the home box over the samples from E on."""
    plan, _ = broken
    values = {
        v.clause.name: v.robustness for v in evaluate_clauses(plan_spec(plan), plan_trace(plan))
    }
    mission = plan.scene.mission
    d = plan.drone("uav1").waypoints
    t = np.arange(20.0, mission.horizon_s + 1e-9, plan.sample_period_s)
    p = d.evaluate(t).p
    depth = mission.home_half_size_m - np.abs(p - np.asarray(mission.drone("uav1").home_m))
    assert values["endurance_uav1"] == pytest.approx(float(depth.min()), abs=1e-9)
    assert values["endurance_uav1"] < 0


def test_binding_endurance_is_planned_within_every_limit(tmp_path: Path) -> None:
    """The issue's case: NREL 5-MW, four drones with endurance 150/200/260/300 s. The
    makespan allocator used to send e1 home at 180 s and the plan was "satisfied"."""
    data = yaml.safe_load((ROOT / "missions" / "nrel5mw_3uav.yaml").read_text())
    speeds = [([8, 8, 4], [3, 3, 2]), ([6, 6, 3], [2.5, 2.5, 1.5]), ([5, 5, 3], [2, 2, 1.5])]
    speeds.append(speeds[1])
    homes = [[-30, -40, 2], [-10, -45, 2], [10, -45, 2], [30, -40, 2]]
    data["fleet"] = [
        {
            "name": f"e{i + 1}",
            "home_m": h,
            "max_velocity_mps": v,
            "max_acceleration_mps2": a,
            "endurance_s": e,
        }
        for i, (h, (v, a), e) in enumerate(zip(homes, speeds, (150, 200, 260, 300)))
    ]
    path = tmp_path / "bind.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    scene = stlmission.extract_scene(stlmission.load_mission(path))
    allocation = stlmission.allocate(scene)
    limits = {d.name: d.endurance_s for d in scene.mission.fleet}
    assert all(r.return_s <= limits[r.drone] for r in allocation.routes)
    plan = stlmission.refine(allocation)
    for name, limit in limits.items():
        _, home = _dense_airborne(plan, name)
        assert home <= limit or not plan.satisfied, (name, home, limit)
    # Every drone is home in time; on main's continuous certificate the plan is at 0.1986
    # between samples against ζ 0.2 (a pylon clause, 0.3347 at the samples): satisfied
    # (every clause, endurance included, >= 0) whether or not within margin.
    assert plan.satisfied and "endurance" not in (plan.reason or ""), plan.reason
