"""The mission's ``flight`` section: read field by field, one-line errors, schema defaults."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest
import yaml

from stlmission.kernel.errors import MissionError
from stlmission.kernel.schemas import input_schema
from stlmission.model.mission import FlightSettings
from stlmission.model.mission_parsing import load_mission, mission_from_dict
from tests.conftest import MISSIONS


def _mission(flight: Any) -> dict[str, Any]:
    data = yaml.safe_load((MISSIONS / "mockup_2uav.yaml").read_text())
    data["flight"] = flight
    return data


def test_a_full_section_is_read_and_round_trips() -> None:
    section = {
        "vehicle": "crazyflie",
        "controller": "se3",
        "wind": {"mean_mps": 2.0, "gust_mps": 0.5, "headings_deg": [0, 90]},
        "flights": 12,
        "confidence": 0.9,
        "max_rounds": 4,
        "rate_hz": 50,
    }
    mission = mission_from_dict(_mission(section), "m")
    assert mission.flight == FlightSettings(
        "crazyflie", "se3", 2.0, 0.5, (0.0, 90.0), 12, 0.9, 4, 50.0
    )
    assert mission_from_dict(mission.to_dict(), "again") == mission


def test_without_a_section_the_normalised_mission_has_no_flight_key() -> None:
    mission = load_mission(MISSIONS / "mockup_2uav_mesh.yaml")  # shipped without one
    assert mission.flight is None
    assert "flight" not in mission.to_dict()


@pytest.mark.parametrize(
    ("name", "vehicle"), [("mockup_2uav", "crazyflie"), ("nrel5mw_3uav", "inspection")]
)
def test_shipped_missions_carry_a_flight_section_for_their_vehicle(name: str, vehicle: str) -> None:
    flight = load_mission(MISSIONS / f"{name}.yaml").flight
    assert flight is not None and flight.vehicle == vehicle
    assert flight.flights == 59 and flight.confidence == 0.95  # a 95 %/95 % statement
    assert flight.wind_headings_deg == (0.0, 90.0)  # along and across the rotor axis


def test_schema_defaults_are_the_readers_defaults() -> None:
    schema = input_schema("mission")["properties"]["flight"]
    stated = {k: v["default"] for k, v in schema["properties"].items() if "default" in v}
    wind = {k: v["default"] for k, v in schema["properties"]["wind"]["properties"].items()}
    minimal = mission_from_dict(_mission({"vehicle": "inspection"}), "m").flight
    full = mission_from_dict(_mission({"vehicle": "inspection", **stated, "wind": wind}), "m")
    assert full.flight == minimal
    assert minimal is not None
    assert minimal.to_dict() == {"vehicle": "inspection", **stated, "wind": wind}


@pytest.mark.parametrize(
    ("section", "expected"),
    [
        ({}, "flight.vehicle: required field is missing"),
        ({"vehicle": "jumbo"}, "flight.vehicle: Expected one of crazyflie, hummingbird"),
        (
            {"vehicle": "crazyflie", "controller": "pid"},
            "flight.controller: expected one of dob, se3",
        ),
        ({"vehicle": "crazyflie", "flights": 0}, "flight.flights: expected an integer >= 1"),
        ({"vehicle": "crazyflie", "flights": 2.5}, "flight.flights: expected an integer"),
        (
            {"vehicle": "crazyflie", "confidence": 1.0},
            "flight.confidence: Expected 0 < confidence < 1",
        ),
        ({"vehicle": "crazyflie", "confidence": 0}, "flight.confidence: expected a number > 0"),
        ({"vehicle": "crazyflie", "max_rounds": 0}, "flight.max_rounds: expected an integer >= 1"),
        ({"vehicle": "crazyflie", "rate_hz": -1}, "flight.rate_hz: expected a number > 0"),
        (
            {"vehicle": "crazyflie", "wind": {"mean_mps": -2}},
            "flight.wind.mean_mps: expected a number >= 0",
        ),
        ({"vehicle": "crazyflie", "wind": {"gust": 1}}, "flight.wind: unknown key 'gust'"),
        (
            {"vehicle": "crazyflie", "wind": {"headings_deg": []}},
            "flight.wind.headings_deg: expected a non-empty list",
        ),
        (
            {"vehicle": "crazyflie", "wind": {"headings_deg": [0, "x"]}},
            "flight.wind.headings_deg[1]: expected a number",
        ),
        (
            {"vehicle": "crazyflie", "flihgts": 3},
            "flight: unknown key 'flihgts' (did you mean 'flights'?)",
        ),
        ("crazyflie", "flight: expected a mapping"),
    ],
)
def test_a_bad_field_gives_one_line_naming_its_path(section: Any, expected: str) -> None:
    with pytest.raises(MissionError) as info:
        mission_from_dict(_mission(section), "m.yaml")
    message = str(info.value)
    assert message.startswith("m.yaml: ")
    assert expected in message
    assert "\n" not in message


def test_a_bad_section_through_the_cli_exits_2(tmp_path: Path, cli) -> None:  # type: ignore[no-untyped-def]
    path = tmp_path / "m.yaml"
    path.write_text(yaml.safe_dump(_mission({"vehicle": "crazyflie", "flights": -1})))
    result = cli("validate", str(path))
    assert result.returncode == 2
    assert "flight.flights: expected an integer >= 1" in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1


def test_the_dataclass_validates_itself() -> None:
    with pytest.raises(ValueError, match=r"Expected wind_gust_mps >= 0\."):
        FlightSettings("crazyflie", wind_gust_mps=-1.0)
    with pytest.raises(ValueError, match=r"parameter \.yaml file"):
        FlightSettings("cf.json")
    assert FlightSettings("params/cf.yaml").vehicle == "params/cf.yaml"
