"""QGroundControl .plan export: QGC's documented structure, decimation, geodetic round trip."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import jsonschema
import numpy as np
import pytest

from stlmission.export import (
    GeodeticOrigin,
    QgcOptions,
    decimate,
    export_plan,
    plan_coordinates_to_local,
    qgc_plan,
)
from stlmission.kernel.errors import InputError
from tests.export.plans import curved_plan, mockup_plan

ORIGIN = GeodeticOrigin(47.3977419, 8.545594, 487.989)

_NUMBER = {"type": "number"}
_POSITIONAL = {16, 21, 22}
#: The Plan File Format of QGroundControl's developer guide, as a JSON Schema: the
#: required keys of the file, the mission object and a SimpleItem, with their types.
QGC_PLAN_SCHEMA: dict[str, Any] = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    "type": "object",
    "required": ["fileType", "version", "groundStation", "mission", "geoFence", "rallyPoints"],
    "properties": {
        "fileType": {"const": "Plan"},
        "version": {"const": 1},
        "groundStation": {"const": "QGroundControl"},
        "mission": {
            "type": "object",
            "required": [
                "version", "firmwareType", "vehicleType", "cruiseSpeed", "hoverSpeed",
                "items", "plannedHomePosition",
            ],
            "properties": {
                "version": {"const": 2},
                "firmwareType": {"enum": [0, 3, 12]},
                "vehicleType": {"type": "integer"},
                "globalPlanAltitudeMode": {"type": "integer"},
                "cruiseSpeed": {"type": "number", "exclusiveMinimum": 0},
                "hoverSpeed": {"type": "number", "exclusiveMinimum": 0},
                "plannedHomePosition": {
                    "type": "array", "items": _NUMBER, "minItems": 3, "maxItems": 3,
                },
                "items": {
                    "type": "array",
                    "minItems": 1,
                    "items": {
                        "type": "object",
                        "required": ["type", "autoContinue", "command", "doJumpId", "frame",
                                     "params"],
                        "properties": {
                            "type": {"const": "SimpleItem"},
                            "autoContinue": {"type": "boolean"},
                            "command": {"type": "integer"},
                            "doJumpId": {"type": "integer", "minimum": 1},
                            "frame": {"type": "integer"},
                            "params": {
                                "type": "array",
                                "minItems": 7,
                                "maxItems": 7,
                                "items": {"type": ["number", "null"]},
                            },
                            "AMSLAltAboveTerrain": {"type": ["number", "null"]},
                            "Altitude": _NUMBER,
                            "AltitudeMode": {"type": "integer"},
                        },
                        "additionalProperties": False,
                    },
                },
            },
        },
        "geoFence": {
            "type": "object",
            "required": ["version", "circles", "polygons"],
            "properties": {"version": {"const": 2}, "circles": {"type": "array"},
                           "polygons": {"type": "array"}},
        },
        "rallyPoints": {
            "type": "object",
            "required": ["version", "points"],
            "properties": {"version": {"const": 2}, "points": {"type": "array"}},
        },
    },
}  # fmt: skip


def _export(tmp_path: Path, plan: Any = None, **kwargs: Any) -> dict[str, dict[str, Any]]:
    plan = plan or mockup_plan()
    result = export_plan(plan, "qgc", tmp_path, origin=ORIGIN, **kwargs)
    return {f.drone: json.loads(f.path.read_text()) for f in result.files}


def _waypoint_items(doc: dict[str, Any]) -> list[dict[str, Any]]:
    return [i for i in doc["mission"]["items"] if i["command"] == 16]


def test_files_follow_the_documented_structure(tmp_path: Path) -> None:
    docs = _export(tmp_path)
    assert sorted(docs) == ["uav1", "uav2"]
    for doc in docs.values():
        jsonschema.validate(doc, QGC_PLAN_SCHEMA)
        items = doc["mission"]["items"]
        assert [i["doJumpId"] for i in items] == list(range(1, len(items) + 1))
        assert items[0]["command"] == 22  # takeoff first
        for item in items:
            if item["command"] in _POSITIONAL:
                assert item["frame"] == 3
                assert item["params"][3] is None  # yaw not planned: QGC's null, not NaN
                assert item["Altitude"] == item["params"][6]
            else:
                assert item["command"] == 178 and item["frame"] == 2
    # Both mock-up drones end at home, so both land there.
    assert docs["uav1"]["mission"]["items"][-1]["command"] == 21
    text = (tmp_path / "uav1.plan").read_text()
    assert "NaN" not in text


def test_pylon_hold_scan_end_points_and_scan_speed(tmp_path: Path) -> None:
    plan = mockup_plan()
    doc = _export(tmp_path, plan)["uav1"]
    items = doc["mission"]["items"]
    holds = [i["params"][0] for i in _waypoint_items(doc)]
    assert holds.count(3.0) == 1 and sum(holds) == 3.0  # the pylon window's duration
    points = decimate(plan, "uav1")
    scan = [w for w in points if any(r.endswith(":scan_1") for r in w.roles)]
    np.testing.assert_allclose(scan[0].position_m, [-1.0, -1.0, 3.0], atol=1e-9)
    np.testing.assert_allclose(scan[1].position_m, [-1.0, -1.0, 1.0], atol=1e-9)
    speeds = [i["params"][1] for i in items if i["command"] == 178]
    assert speeds == [0.5, doc["mission"]["hoverSpeed"]]  # 2 m in 4 s, then back
    peak = np.max(
        np.linalg.norm(plan.drones[0].waypoints.evaluate(np.linspace(0, 25, 2001)).v, axis=1)
    )
    assert peak <= doc["mission"]["hoverSpeed"] <= peak + 0.011


@pytest.mark.parametrize("heading", [0.0, 30.0])
def test_waypoints_round_trip_to_the_chosen_points(tmp_path: Path, heading: float) -> None:
    plan = mockup_plan()
    docs = _export(tmp_path, plan, heading_deg=heading)
    for drone in plan.drones:
        doc = docs[drone.name]
        chosen = decimate(plan, drone.name)
        z_home = drone.waypoints.positions[0][2]
        positional = [i for i in doc["mission"]["items"] if i["command"] in (16, 21)]
        lat, lon, alt = (np.array([i["params"][k] for i in positional]) for k in (4, 5, 6))
        back = plan_coordinates_to_local(lat, lon, alt, ORIGIN, heading, z_home)
        # Takeoff replaces the start; a landing keeps the end's horizontal position only.
        expected = np.array([w.position_m for w in chosen[1:]])
        flown = len(expected) - (positional[-1]["command"] == 21)
        # The file rounds to 1e-10 degree and 0.1 mm: well inside a millimetre.
        np.testing.assert_allclose(back[:flown], expected[:flown], atol=2e-4)
        np.testing.assert_allclose(back[-1, :2], expected[-1, :2], atol=2e-4)
        home = doc["mission"]["plannedHomePosition"]
        takeoff = doc["mission"]["items"][0]["params"]
        assert home[:2] == takeoff[4:6]
        assert home[2] == pytest.approx(ORIGIN.alt_m + z_home)


def test_decimation_stays_within_the_tolerance_of_the_path() -> None:
    plan = curved_plan()
    wp = plan.drones[0].waypoints
    for tol in (0.02, 0.1, 0.5):
        points = decimate(plan, "arc", tol)
        poly = np.array([w.position_m for w in points])
        dense = wp.evaluate(np.linspace(wp.start_time_s, wp.end_time_s, 3001)).p
        # distance of every dense sample to the polyline
        a, b = poly[:-1], poly[1:]
        ab = b - a
        s = np.clip(np.einsum("nkj,kj->nk", dense[:, None] - a, ab) / np.sum(ab * ab, 1), 0, 1)
        d = np.linalg.norm(dense[:, None] - (a + s[..., None] * ab), axis=2).min(axis=1)
        assert d.max() <= tol * 1.05  # 20 samples per segment resolve the path
        assert points[0].roles == ("start",) and points[-1].roles == ("end",)
    assert len(decimate(plan, "arc", 0.02)) > len(decimate(plan, "arc", 0.5)) >= 3


def test_no_landing_away_from_home(tmp_path: Path) -> None:
    doc = _export(tmp_path, curved_plan())["arc"]  # the arc ends 6 m from its start
    items = doc["mission"]["items"]
    assert items[-1]["command"] == 16
    assert all(i["command"] != 21 for i in items)


def test_options(tmp_path: Path) -> None:
    plan = mockup_plan()
    options = QgcOptions(
        takeoff_alt_m=2.5, firmware="ardupilot", home_z_m=0.0, acceptance_radius_m=0.2
    )
    doc = qgc_plan(plan, "uav1", ORIGIN, options=options)
    assert doc["mission"]["firmwareType"] == 3
    items = doc["mission"]["items"]
    assert items[0]["params"][6] == 2.5
    first = _waypoint_items(doc)[0]
    assert first["params"][1] == 0.2
    assert first["params"][6] == pytest.approx(1.2)  # pylon z above the ground-level home


def test_missing_origin_writes_nothing(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="--origin LAT,LON,ALT_M is required"):
        export_plan(mockup_plan(), "qgc", tmp_path / "out")
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"firmware": "betaflight"}, "--firmware"),
        ({"tolerance_m": 0.0}, "--tolerance-m"),
        ({"takeoff_alt_m": -1.0}, "--takeoff-alt-m"),
        ({"acceptance_radius_m": float("nan")}, "--acceptance-radius-m"),
        ({"home_z_m": float("inf")}, "--home-z-m"),
    ],
)
def test_bad_qgc_options(kwargs: dict[str, Any], match: str) -> None:
    with pytest.raises(InputError, match=match):
        QgcOptions(**kwargs)
