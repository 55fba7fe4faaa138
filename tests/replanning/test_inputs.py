"""Bad event and scenario files: one line on stderr naming the file and field, exit 2."""

from __future__ import annotations

from typing import Any

import pytest

from stlmission.kernel.errors import EventError
from stlmission.model.events import event_from_dict
from stlmission.simulation import ScenarioError, scenario_from_dict

EVENTS = {
    "time_s: [1]\n": "time_s: expected a number",
    "time_s: 10\nstates: {uav1: {position_m: [0, 0]}}\n": (
        "states.uav1.position_m: expected a list of 3"
    ),
    "time_s: 10\nhappened: [{type: explode, drone: uav1}]\n": "happened[0].type: expected one of",
    "time_s: 10\nwhen: 3\n": "(top level): unknown key 'when'",
    "time_s: 10\nstates: {uav1: {position_m: [0, 0, 1]}}\n": "no state for drone 'uav2'",
    "time_s: 10\nstates: {uav1: {position_m: [0, 0, 1]}, uav2: {position_m: [1, 0, 1]}}\n"
    "happened: [{type: lost, drone: uav9}]\n": "happened[0].drone: unknown drone 'uav9'",
    "time_s: 89.5\nstates: {uav1: {position_m: [0, 0, 1]}, uav2: {position_m: [1, 0, 1]}}\n": (
        "time_s: 89.5 s leaves less than one segment"
    ),
    "time_s: 10\nstates: {uav1: {position_m: [0, 0, 1]}, uav2: {position_m: [1, 0, 1]}}\n"
    "happened: [{type: obstacle, name: b, min_m: [-1, -1, 0], max_m: [1, 1, 2]}]\n": (
        "obstacle 'b' contains drone 'uav1'"
    ),
    "time_s: 10\nstates: {uav1: {position_m: [0, 0, 1]}}\n  - bad: [\n": "not valid YAML",
}

SCENARIOS = {
    "seed: 1\n": "name: required field is missing",
    "name: x\nwind: {gust_std_mps2: [0.1, -0.1, 0]}\n": (
        "wind.gust_std_mps2[1]: expected a number >= 0"
    ),
    "name: x\ntriggers: {delay: 2}\n": "triggers: unknown key 'delay' (did you mean 'delay_s'?)",
    "name: x\nstep_s: 0.3\n": "step_s: expected a divisor of sample_period_s",
    "name: x\nmission: other\n": "mission: written for mission 'other'",
    "name: x\nevents: [{time_s: 5, type: gust, duration_s: 0}]\n": "events[0].duration_s",
    "name: x\nevents: [{time_s: 5, type: lost, drone: uav1},"
    " {time_s: 6, type: lost, drone: uav1}]\n": ("events[1].drone: drone 'uav1' is already lost"),
}


@pytest.mark.parametrize(("text", "message"), list(EVENTS.items()))
def test_bad_event_file(mock_plan: Any, tmp_path: Any, cli: Any, text: str, message: str) -> None:
    _, _, path = mock_plan
    event = tmp_path / "event.yaml"
    event.write_text(text)
    run = cli("replan", str(path), "--event", str(event), "-o", str(tmp_path / "p.json"))
    assert run.returncode == 2, run.stderr
    lines = run.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"stlmission: error: {event}")
    assert message in lines[0]
    assert not (tmp_path / "p.json").exists()


@pytest.mark.parametrize(("text", "message"), list(SCENARIOS.items()))
def test_bad_scenario_file(
    mock_plan: Any, tmp_path: Any, cli: Any, text: str, message: str
) -> None:
    _, _, path = mock_plan
    scenario = tmp_path / "scenario.yaml"
    scenario.write_text(text)
    run = cli("simulate", str(path), "--events", str(scenario), "-o", str(tmp_path / "s.json"))
    assert run.returncode == 2, run.stderr
    lines = run.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"stlmission: error: {scenario}")
    assert message in lines[0]
    assert not (tmp_path / "s.json").exists()


def test_parsers_raise_input_errors() -> None:
    with pytest.raises(EventError, match=r"e.yaml: states: expected a mapping"):
        event_from_dict({"time_s": 1, "states": [1]}, "e.yaml")
    with pytest.raises(ScenarioError, match=r"s.yaml: tracking.damping_ratio"):
        scenario_from_dict({"name": "x", "tracking": {"damping_ratio": 0}}, "s.yaml")
