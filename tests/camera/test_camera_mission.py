"""The camera in the mission: shipped cameras, derived numbers, bad input named by field."""

from __future__ import annotations

import copy
import math
from pathlib import Path
from typing import Any

import pytest
import yaml

from stlmission.kernel.errors import MissionError
from stlmission.model.camera import Camera
from stlmission.model.mission_parsing import load_mission, mission_from_dict

from .conftest import CAMERA_MISSIONS, MISSIONS


def _mockup() -> dict[str, Any]:
    data: dict[str, Any] = yaml.safe_load((MISSIONS / "mockup_2uav.yaml").read_text())
    return data


@pytest.mark.parametrize("path", CAMERA_MISSIONS, ids=lambda p: p.stem)
def test_every_camera_mission_plans_its_camera(path: Path) -> None:
    mission = load_mission(path)
    assert mission.has_camera
    for task in mission.task_names:
        assert mission.imaging_of(task) is not None


def test_full_frame_camera_numbers() -> None:
    camera = load_mission(MISSIONS / "nrel5mw_3uav.yaml").camera
    assert camera is not None
    assert camera.resolution_px[0] * camera.resolution_px[1] == pytest.approx(45e6, rel=0.01)
    # 35.9 mm / 8192 px = 4.38 µm pixels; at 8 m with a 35 mm lens: 1.0 mm per pixel.
    assert 8.0 * camera.pixel_angle_rad * 1e3 == pytest.approx(1.0, rel=0.01)


def test_field_of_view_gives_the_sensor_size() -> None:
    camera = Camera((324, 324), 1.0, (0.0, 0.0), 0.1, 90.0, 90.0, field_of_view_deg=(60.0, 60.0))
    width = 2 * math.tan(math.radians(30.0))
    assert camera.sensor_mm == pytest.approx((width, width))
    assert camera.half_fov_tan == pytest.approx((width / 2, width / 2))


def _edit(path: list[Any], value: Any) -> dict[str, Any]:
    data = copy.deepcopy(_mockup())
    node = data
    for key in path[:-1]:
        node = node[key]
    if value is _DELETE:
        del node[path[-1]]
    else:
        node[path[-1]] = value
    return data


_DELETE = object()

BAD = [
    (["camera", "focal_length_mm"], -1.0, "camera.focal_length_mm: expected a number > 0"),
    (["camera", "resolution_px"], [324.5, 324], "camera.resolution_px: expected whole pixel"),
    (["camera", "sensor_size_mm"], [6.0, 4.0], "camera.sensor_size_mm: Expected exactly one"),
    (["camera", "gimbal_pitch_range_deg"], [10.0, -10.0], "camera.gimbal_pitch_range_deg"),
    (["camera", "field_of_view_deg"], [190.0, 60.0], "camera.field_of_view_deg: Expected"),
    (["camera", "lens"], "wide", "camera: unknown key 'lens'"),
    (["camera", "max_yaw_rate_degps"], _DELETE, "camera.max_yaw_rate_degps: required"),
    (["tasks", "blades", "imaging", "forward_overlap"], 1.0, "imaging.forward_overlap"),
    (["tasks", "blades", "imaging", "max_incidence_deg"], 90.0, "imaging.max_incidence_deg"),
    (["tasks", "pylon", "imaging"], _DELETE, "tasks.pylon.imaging: required field is missing"),
    (["camera"], _DELETE, "tasks.pylon.imaging: expected a camera on the fleet"),
]


@pytest.mark.parametrize(("path", "value", "message"), BAD, ids=[".".join(b[0]) for b in BAD])
def test_bad_camera_fields_name_their_path(path: list[Any], value: Any, message: str) -> None:
    with pytest.raises(MissionError) as info:
        mission_from_dict(_edit(path, value), "m.yaml")
    text = str(info.value)
    assert text.startswith("m.yaml: ")
    assert message in text
    assert "\n" not in text


def test_a_drone_without_a_camera_in_a_camera_fleet_is_refused() -> None:
    data = _edit(["camera"], _DELETE)
    data["fleet"][0]["camera"] = _mockup()["camera"]
    with pytest.raises(MissionError, match=r"fleet\[1\]\.camera: expected a camera"):
        mission_from_dict(data, "m.yaml")


def test_a_drone_may_have_its_own_camera() -> None:
    data = _mockup()
    own = dict(data["camera"], focal_length_mm=2.0)
    data["fleet"][1]["camera"] = own
    mission = mission_from_dict(data, "m.yaml")
    assert mission.camera_of("uav2") != mission.camera_of("uav1")
    assert mission_from_dict(mission.to_dict(), "again") == mission


def test_bad_camera_through_the_cli_exits_2(tmp_path: Path, cli) -> None:  # type: ignore[no-untyped-def]
    path = tmp_path / "m.yaml"
    path.write_text(yaml.safe_dump(_edit(["camera", "min_trigger_interval_s"], 0)))
    result = cli("validate", str(path))
    assert result.returncode == 2
    assert "camera.min_trigger_interval_s: expected a number > 0" in result.stderr
    assert "Traceback" not in result.stderr


@pytest.mark.parametrize("path", CAMERA_MISSIONS, ids=lambda p: p.stem)
def test_camera_missions_are_valid_against_the_mission_schema(path: Path) -> None:
    import jsonschema

    from stlmission.kernel.schemas import input_schema

    data = yaml.safe_load(path.read_text())
    jsonschema.Draft202012Validator(input_schema("mission")).validate(data)
