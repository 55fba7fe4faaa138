"""The farm file: every field checked, one-line errors with the field path."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest
import yaml

from stlmission.kernel.errors import MissionError
from stlmission.model.farm_parsing import load_farm, parse_farm
from tests.conftest import MISSIONS

TINY = Path(__file__).with_name("tiny_farm.yaml")


def _data() -> dict[str, Any]:
    data: dict[str, Any] = yaml.safe_load(TINY.read_text())
    return data


def test_shipped_farm_loads_and_round_trips() -> None:
    farm = load_farm(MISSIONS / "farms" / "nrel5mw_farm10.yaml")
    assert len(farm.turbines) == 10
    assert {d.battery.usable_s for d in farm.fleet} == {1380.0}
    assert parse_farm(farm.to_dict(), "again") == farm
    # Each turbine's site mission is an ordinary mission of that turbine.
    site = farm.site_mission(farm.turbines[3])
    assert site.structure == farm.turbines[3].structure
    assert [d.home_m for d in site.fleet] == list(farm.stations[0].pads_m)


def _set(data: dict[str, Any], path: str, value: Any) -> None:
    keys = path.split(".")
    node: Any = data
    for key in keys[:-1]:
        node = node[int(key)] if key.isdigit() else node[key]
    last = keys[-1]
    if value is _DELETE:
        del node[last]
    elif last.isdigit():
        node[int(last)] = value
    else:
        node[last] = value


_DELETE = object()

BAD = [
    ("window.start", "8 am", "window.start: expected a time of day HH:MM"),
    ("window.end", "08:30", "end: Expected 00:00 <= start < end <= 24:00"),
    ("stations.0.swap_s", -1, "stations[0].swap_s: expected a number >= 0"),
    ("stations.0.capacity", 0, "stations[0].capacity: expected an integer >= 1"),
    ("stations.0.pads_m", [], "stations[0].pads_m: expected a non-empty list"),
    ("stations.0.pads_m", [[90.0, 50.0]], "stations[0].pads_m[0]: expected a list of 3 numbers"),
    ("stations.0.pads_m", [[90.0, 50.0, 1.0]], "stations[0].pads_m: 2 drones (d1, d2) but 1 pads"),
    (
        "stations.0.pads_m",
        [[90.0, 50.0, 1.0], [91.0, 50.0, 1.0]],
        "stations[0].pads_m[1]: 1 m from another pad along x and y, expected more than",
    ),
    ("stations.0.pads_m", [[90.0, 50.0, 1.0], [500.0, 50.0, 1.0]], "pads_m[1]: pad [500.0"),
    ("fleet.1.station", "truck", "fleet[1].station: no station is named 'truck'"),
    ("fleet.0.battery.reserve_s", 80.0, "fleet[0].battery.reserve_s: Expected 0 <= reserve_s"),
    ("fleet.0.battery.endurance_s", 0, "fleet[0].battery.endurance_s: expected a number > 0"),
    ("fleet.0.battery", _DELETE, "fleet[0].battery: required field is missing"),
    ("fleet.0.name", "d2", "fleet[1].name: duplicate name 'd2'"),
    ("turbines.1.name", "ta", "turbines[1].name: duplicate name 'ta'"),
    ("turbines.0.colour", "red", "turbines[0]: unknown key 'colour'"),
    ("turbines.0.structure.turbine.yaw_deg", "west", "turbines[0].structure.turbine.yaw_deg"),
    (
        "turbines.0.structure.turbine.position_m",
        [900.0, 0.0, 0.0],
        "turbines[0].structure: position",
    ),
    ("tasks", _DELETE, "turbines[0]: no tasks of its own and no farm tasks template"),
    ("tasks.pylon.dwell_s", 4.2, "tasks.pylon.dwell_s: 4.2 s is not a multiple"),
    ("turbines", [], "turbines: Expected at least one entry"),
    ("sortie_slack", 0.5, "sortie_slack: expected a number >= 1"),
    ("format_version", "2.0", "format_version: farm format 2.0 is not supported"),
]


@pytest.mark.parametrize(("path", "value", "message"), BAD, ids=[b[2][:40] for b in BAD])
def test_bad_farm_names_file_and_field(path: str, value: Any, message: str) -> None:
    data = _data()
    _set(data, path, value)
    with pytest.raises(MissionError) as caught:
        parse_farm(data, "farm.yaml")
    text = str(caught.value)
    assert text.startswith("farm.yaml: ")
    assert message in text
    assert "\n" not in text


def test_turbine_own_tasks_are_checked_against_its_blades() -> None:
    data = _data()
    data["turbines"][1]["tasks"] = {
        "home_half_size_m": 1.0,
        "blades": {
            "standoff_m": 4.0,
            "tolerance_m": 1.0,
            "dwell_s": 10.0,
            "max_scan_speed_mps": 1.5,
            "span_start_m": 4.0,
            "span_end_m": 18.0,
            "scans": [{"blade": 4, "side": "leading"}],
        },
    }
    with pytest.raises(MissionError, match=r"turbines\[1\]\.tasks\.blades\.scans\[0\]\.blade"):
        parse_farm(data, "farm.yaml")


def test_bad_farm_exit_code_through_the_cli(cli: Any, tmp_path: Path) -> None:
    data = _data()
    data["fleet"][0]["battery"]["reserve_s"] = 100.0
    bad = tmp_path / "bad_farm.yaml"
    bad.write_text(yaml.safe_dump(data))
    for command in (["validate", str(bad)], ["farm", str(bad), "-o", str(tmp_path / "out")]):
        done = cli(*command)
        assert done.returncode == 2, done.stderr
        assert done.stderr.strip().count("\n") == 0
        assert "fleet[0].battery.reserve_s" in done.stderr
        assert "Traceback" not in done.stderr
    assert not (tmp_path / "out" / "farm_plan.json").exists()


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ('time: "9h"\nlost_drone: d1\n', "event.yaml: time: expected a time of day"),
        ('time: "09:10"\nlost_drone: d9\n', "event.yaml: lost_drone: no drone is named 'd9'"),
        ('time: "09:10"\nlate_sortie: ta_s9\n', "late_sortie: no sortie is named 'ta_s9'"),
        (
            'time: "09:10"\n',
            "event.yaml: (top level): expected exactly one of 'lost_drone' or 'late_sortie'",
        ),
        (
            'time: "09:10"\nlost_dron: d1\n',
            "event.yaml: (top level): unknown key 'lost_dron' (did you mean 'lost_drone'?)",
        ),
        ('time: "07:10"\nlost_drone: d1\n', "event.yaml: time: expected a time inside"),
        ('time: "09:10"\nlate_sortie: ta_s1\ndelay_s: -5\n', "delay_s: expected a number >= 0"),
        (
            'time: "09:10"\nlost_drone: d1\nwhy: wind\n',
            "event.yaml: (top level): unknown key 'why'",
        ),
    ],
)
def test_bad_farm_event_names_its_field(text: str, message: str, tmp_path: Path) -> None:
    from stlmission.kernel.errors import EventError
    from stlmission.model.farm_parsing import load_farm_event

    path = tmp_path / "event.yaml"
    path.write_text(text)
    with pytest.raises(EventError) as caught:
        load_farm_event(str(path), load_farm(TINY), ("ta_s1", "tb_s1"))
    assert str(caught.value).startswith(str(path).replace("event.yaml", ""))
    assert message.split(": ", 1)[1] in str(caught.value)
