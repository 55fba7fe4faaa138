"""Closed-loop simulation: nominal tracking, replanning saves, determinism."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from stlmission.kernel.artefacts import make_document, make_provenance, write_document
from stlmission.simulation import Scenario, Wind, load_scenario, scenario_from_dict, simulate
from tests.conftest import SCENARIOS
from tests.report.handmade import handmade_plan


def _strip_timings(data: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in data.items() if k != "timings"}


def test_nominal_flight_keeps_the_plan_robustness(mock_plan: Any) -> None:
    _, plan, _ = mock_plan
    from stlmission.maths.stl import robustness
    from stlmission.spec import build_spec, trace_of

    result = simulate(plan, Scenario(name="calm"))
    assert not result.triggers and not result.replans
    # Feed-forward of the primitives' acceleration: only integration error is left. The
    # simulation has no yaw: it scores the mission's clauses without the camera's
    # pointing, here evaluated on the plan's own samples.
    spec = build_spec(plan.scene, 0.0)
    planned = {d.name: d.waypoints for d in plan.drones}
    positional = robustness(spec.formula, trace_of(planned, plan.sample_period_s), spec.environment)
    assert positional >= plan.robustness
    assert result.final_robustness == pytest.approx(positional, abs=2e-3)
    for d in plan.drones:
        reference = d.waypoints.evaluate(result.times).p
        assert np.max(np.abs(result.positions[d.name] - reference)) < 2e-3


def test_gusts_are_seeded_and_deterministic(mock_plan: Any) -> None:
    from stlmission.application.stages import simulate_stage

    doc, plan, _ = mock_plan
    scenario = Scenario(name="windy", wind=Wind(gust_std_mps2=(0.1, 0.1, 0.05)))
    _, first = simulate_stage(doc, plan, scenario, seed=3)
    _, again = simulate_stage(doc, plan, scenario, seed=3)
    _, other = simulate_stage(doc, plan, scenario, seed=4)
    assert _strip_timings(first.data) == _strip_timings(again.data)
    assert first.data["drones"] != other.data["drones"]
    assert first.provenance["seed"] == 3


@pytest.mark.parametrize("name", ["lost_drone", "delayed_drone"])
def test_replanning_saves_the_mission(mock_plan: Any, name: str) -> None:
    _, plan, _ = mock_plan
    scenario = load_scenario(SCENARIOS / "mockup_2uav" / f"{name}.yaml")
    saved = simulate(plan, scenario)
    baseline = simulate(plan, scenario, replanning=False)
    assert saved.satisfied and saved.final_robustness >= 0.0, saved.summary()
    assert [r for r in saved.replans if r.error is None]
    assert not baseline.satisfied, baseline.summary()
    assert baseline.triggers and not baseline.replans
    from stlmission.simulation.plots import paths_figure, timeline_figure

    gids = {a.get_gid() for a in timeline_figure(saved).findobj() if a.get_gid()}
    assert {"monitor", "replan", "event", "trigger", "deadline"} <= gids
    gids = {a.get_gid() for a in paths_figure(saved).findobj() if a.get_gid()}
    assert {f"flown:{d}" for d in saved.positions} <= gids
    assert {f"lost:{d}" for d in saved.lost_at} <= gids
    # The same wind in both runs until the event: the traces agree before it.
    event = scenario.events[0].time_s
    before = saved.times <= event
    for drone in saved.positions:
        assert np.allclose(saved.positions[drone][before], baseline.positions[drone][before])


def test_simulate_cli_is_deterministic_and_fails_without_replanning(
    mock_plan: Any, tmp_path: Any, cli: Any
) -> None:
    _, _, path = mock_plan
    scenario = SCENARIOS / "mockup_2uav" / "new_obstacle.yaml"
    outputs = []
    for i in range(2):
        out = tmp_path / f"sim{i}.json"
        run = cli("simulate", str(path), "--events", str(scenario), "--seed", "5", "-o", str(out))
        assert run.returncode == 0, run.stderr
        outputs.append(json.loads(out.read_text()))
    figures = tmp_path / "figs"
    args = ["--events", str(scenario), "--seed", "5", "--plots", str(figures), "--json"]
    run = cli("simulate", str(path), *args, "-o", str(tmp_path / "sim.json"))
    assert run.returncode == 0, run.stderr
    summary = json.loads(run.stdout)
    assert summary["verdict"] == "pass" and summary["replans"] == len(outputs[0]["replans"])
    assert summary["artefacts"] == {
        "simulation": str(tmp_path / "sim.json"),
        "figures": str(figures),
    }
    assert sorted(p.name for p in figures.iterdir()) == [
        "simulation_paths.png",
        "simulation_timeline.png",
    ]
    assert _strip_timings(outputs[0]) == _strip_timings(outputs[1])
    assert outputs[0]["final"]["satisfied"] and outputs[0]["replans"]
    assert "replan_1_s" in outputs[0]["timings"]
    base = tmp_path / "base.json"
    run = cli("simulate", str(path), "--events", str(scenario), "--no-replan", "-o", str(base))
    assert run.returncode == 4
    last = run.stderr.strip().splitlines()[-1]
    assert last.startswith("stlmission: error: the flown trace is NOT satisfied: robustness")
    assert "worst clause" in last
    assert json.loads(base.read_text())["final"]["satisfied"] is False
    assert cli("validate", str(base)).returncode == 0


def test_simulate_below_the_margin_exits_4_satisfied_but_not_within(tmp_path: Path, cli) -> None:  # type: ignore[no-untyped-def]
    """0 <= flown ρ < ζ: "satisfied but not within margin", exit 4, in text and sim.json."""
    plan = tmp_path / "plan.json"
    doc = make_document("plan", handmade_plan(offset_m=0.17).to_dict(), make_provenance("refine"))
    write_document(doc, plan)  # its separation is 0.03 m < ζ 0.05 from the start
    out = tmp_path / "sim.json"
    run = cli("simulate", str(plan), "--no-replan", "-o", str(out), "--json")
    assert run.returncode == 4, run.stderr
    final = json.loads(out.read_text())["final"]
    assert 0 <= final["robustness"] < final["robustness_threshold"] == 0.05
    assert final["satisfied"] is True and final["within_margin"] is False
    summary = json.loads(run.stdout)
    assert summary["satisfied"] is True and summary["within_margin"] is False
    assert "flown trace satisfied but not within margin" in run.stderr
    last = run.stderr.strip().splitlines()[-1]
    assert last.startswith("stlmission: error: the flown trace is satisfied but not within margin")
    assert "< ζ 0.05; worst clause separation_uav1_uav2" in last


@pytest.mark.slow
@pytest.mark.parametrize("name", ["gusty_wind"])
def test_gusty_wind_mockup(mock_plan: Any, name: str) -> None:
    _, plan, _ = mock_plan
    scenario = load_scenario(SCENARIOS / "mockup_2uav" / f"{name}.yaml")
    assert simulate(plan, scenario).within_margin
    assert not simulate(plan, scenario, replanning=False).satisfied


@pytest.mark.slow  # a minute or more of rotorpy flight: CI's slow suite
def test_rotorpy_plant_on_a_shipped_scenario_replans_from_the_flown_state(mock_plan: Any) -> None:
    """The lost-drone scenario on the Crazyflie, with no latency: the replan starts at the
    trigger, from exactly the state the quadrotor flew to."""
    _, plan, _ = mock_plan
    raw = load_scenario(SCENARIOS / "mockup_2uav" / "lost_drone.yaml").to_dict()
    raw["triggers"]["latency_s"] = 0.0
    scenario = scenario_from_dict(raw, "lost_drone, no latency")
    pytest.importorskip("rotorpy", reason="the fly extra is not installed: pip install '.[fly]'")
    from stlmission.simulation.plant import plant_options

    result = simulate(plan, scenario, plant=plant_options("rotorpy", "crazyflie", None, None))
    adopted = [r for r in result.replans if r.error is None]
    assert adopted, result.summary()
    replan = adopted[0]
    assert replan.reason == "lost" and replan.lost_drones == ("uav2",)
    assert replan.start_time_s == pytest.approx(replan.trigger_time_s)
    assert result.positions["uav2"][result.times > replan.start_time_s + 1e-9].min() > 1e3
    i = int(np.argmin(np.abs(result.times - replan.start_time_s)))
    assert replan.plan is not None
    for d in replan.plan.drones:
        start = d.waypoints.evaluate(np.array([replan.start_time_s]))
        assert np.allclose(start.p[0], result.positions[d.name][i], atol=1e-9)
        assert np.allclose(start.v[0], result.velocities[d.name][i], atol=1e-9)
    # The quadrotor does not fly the point mass's trace.
    point = simulate(plan, scenario)
    name = plan.drones[0].name
    assert not np.allclose(point.positions[name], result.positions[name], atol=1e-4)
