"""QGroundControl .plan export: QGC's documented structure, decimation, geodetic round trip."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import jsonschema
import numpy as np
import pytest

from stlmission.export import (
    REPORT_NAME,
    GeodeticOrigin,
    QgcOptions,
    decimate,
    drone_mission,
    export_plan,
    follow,
    plan_coordinates_to_local,
)
from stlmission.export.follower import MissionPoint
from stlmission.kernel.artefacts import load_document
from stlmission.kernel.errors import InputError
from tests.export.plans import curved_plan, mockup_plan

ORIGIN = GeodeticOrigin(47.3977419, 8.545594, 487.989)

_NUMBER = {"type": "number"}
_POSITIONAL = {16, 21, 22}
_LATLON = {"type": "array", "items": _NUMBER, "minItems": 2, "maxItems": 2}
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
            "properties": {
                "version": {"const": 2},
                "circles": {"type": "array"},
                "polygons": {
                    "type": "array",
                    "items": {
                        "type": "object",
                        "required": ["inclusion", "polygon", "version"],
                        "properties": {
                            "inclusion": {"type": "boolean"},
                            "polygon": {"type": "array", "minItems": 3, "items": _LATLON},
                            "version": {"const": 1},
                        },
                        "additionalProperties": False,
                    },
                },
            },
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
    result = export_plan(plan, "qgc", tmp_path, origin=ORIGIN, certify=False, **kwargs)
    return {f.drone: json.loads(f.path.read_text()) for f in result.files}


def _waypoint_items(doc: dict[str, Any]) -> list[dict[str, Any]]:
    return [i for i in doc["mission"]["items"] if i["command"] == 16]


def _local(doc: dict[str, Any], items: list[dict[str, Any]], heading: float = 0.0) -> np.ndarray:
    lat, lon, alt = (np.array([i["params"][k] for i in items]) for k in (4, 5, 6))
    return plan_coordinates_to_local(lat, lon, alt, ORIGIN, heading, 0.0)


def test_files_follow_the_documented_structure(tmp_path: Path) -> None:
    docs = _export(tmp_path)
    assert sorted(docs) == ["uav1", "uav2"]
    for doc in docs.values():
        jsonschema.validate(doc, QGC_PLAN_SCHEMA)
        items = doc["mission"]["items"]
        assert [i["doJumpId"] for i in items] == list(range(1, len(items) + 1))
        assert items[0]["command"] == 22  # takeoff first: the plan starts at home
        for item in items:
            if item["command"] in _POSITIONAL:
                assert item["frame"] == 3
                assert item["params"][3] is None  # yaw not planned: QGC's null, not NaN
                assert item["Altitude"] == item["params"][6]
            else:
                assert item["command"] == 178 and item["frame"] == 2
        # A speed before every waypoint after the first: every leg has its own.
        commands = [i["command"] for i in items]
        first = commands.index(16)
        assert all(
            commands[k - 1] == 178 for k in range(first + 1, len(commands)) if commands[k] == 16
        )
        assert commands[-1] == 21  # both mock-up drones end at home and land there
        fence = doc["geoFence"]["polygons"]
        assert fence[0]["inclusion"] is True
    assert "NaN" not in (tmp_path / "uav1.plan").read_text()


def test_home_is_the_launch_point_and_nothing_is_below_it(tmp_path: Path) -> None:
    plan = mockup_plan()
    docs = _export(tmp_path, plan)
    for drone in plan.scene.mission.fleet:
        doc = docs[drone.name]
        home = doc["mission"]["plannedHomePosition"]
        back = plan_coordinates_to_local(home[0], home[1], 0.0, ORIGIN, 0.0, 0.0)
        np.testing.assert_allclose(back[:2], drone.home_m[:2], atol=1e-4)
        assert home[2] == pytest.approx(ORIGIN.alt_m + 0.0)  # the workspace floor
        alts = [i["params"][6] for i in _waypoint_items(doc)]
        assert min(alts) >= 0.0
        takeoff = doc["mission"]["items"][0]["params"]
        assert takeoff[6] == pytest.approx(max(1.0, 0.5))  # at least --takeoff-alt-m


def test_waypoints_round_trip_to_the_chosen_points(tmp_path: Path) -> None:
    plan = mockup_plan()
    for heading in (0.0, 30.0):
        docs = _export(tmp_path / str(heading), plan, heading_deg=heading)
        for drone in plan.drones:
            mission = drone_mission(plan, drone.name)
            back = _local(docs[drone.name], _waypoint_items(docs[drone.name]), heading)
            expected = np.array([w.position_m for w in mission.waypoints])
            np.testing.assert_allclose(back, expected, atol=2e-4)  # 1e-10 deg, 0.1 mm


def test_pylon_hold_and_scan_end_points(tmp_path: Path) -> None:
    plan = mockup_plan()
    doc = _export(tmp_path, plan)["uav1"]
    holds = [i["params"][0] for i in _waypoint_items(doc)]
    assert holds[1] == 3.0  # the pylon window's duration, held at the box
    points = decimate(plan, "uav1")
    scan = [w for w in points if any(r.endswith(":scan_1") for r in w.roles)]
    np.testing.assert_allclose(scan[0].position_m, [-1.0, -1.0, 3.0], atol=1e-9)
    np.testing.assert_allclose(scan[1].position_m, [-1.0, -1.0, 1.0], atol=1e-9)


def test_decimation_stays_within_the_tolerance_of_the_path() -> None:
    plan = curved_plan()
    wp = plan.drones[0].waypoints
    for tol in (0.02, 0.1, 0.5):
        points = decimate(plan, "arc", tol)
        poly = np.array([w.position_m for w in points])
        dense = wp.evaluate(np.linspace(wp.start_time_s, wp.end_time_s, 3001)).p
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
    assert all(i["command"] != 21 for i in items) and items[-1]["command"] == 16


def test_follower_on_a_straight_leg_is_a_trapezoid() -> None:
    from stlmission.maths.dynamics import Limits

    limits = Limits((2.0, 2.0, 2.0), (1.0, 1.0, 1.0))
    points = [MissionPoint(np.array([10.0, 0, 0]), 1.0, 0.0, 0.01)]
    path = follow(points, np.zeros(3), np.zeros(3), 0.0, 20.0, limits)
    # 0 -> 1 m/s at 1 m/s^2 (0.5 m), cruise, brake at 0.7 m/s^2 (0.714 m) until 0.01 m
    # short, where the braking curve's speed is sqrt(2 * 0.7 * 0.01): by hand.
    expected = 1.0 + (10.0 - 0.5 - 1 / 1.4) / 1.0 + (1 - (2 * 0.7 * 0.01) ** 0.5) / 0.7
    assert path.reached_s[0] == pytest.approx(expected, abs=0.05)
    assert np.max(np.abs(np.diff(path.v[:, 0]) / 0.01)) <= 1.0 + 1e-9


def test_acceptance_radius_from_the_regions(mockup_planned: Any) -> None:
    _, _, plan = mockup_planned
    for drone in plan.drones:
        mission = drone_mission(plan, drone.name)
        for w in mission.waypoints:
            assert w.acceptance_radius_m > 0
            if w.region != "transit":
                assert w.acceptance_radius_m <= w.margin_m
        assert {w.region.split(":")[0] for w in mission.waypoints} >= {"home", "pylon", "scan"}
    with pytest.raises(InputError, match=r"--acceptance-radius-m: 0\.3 m is larger than the"):
        drone_mission(plan, "uav1", QgcOptions(acceptance_radius_m=0.3).waypoints)


def test_a_radius_larger_than_a_region_writes_nothing(mockup_planned: Any, tmp_path: Path) -> None:
    _, _, plan = mockup_planned
    with pytest.raises(InputError, match="larger than the"):
        export_plan(
            plan, "qgc", tmp_path / "out", origin=ORIGIN, qgc=QgcOptions(acceptance_radius_m=0.3)
        )
    assert not (tmp_path / "out").exists()


def test_the_follower_keeps_the_planned_times(mockup_planned: Any) -> None:
    _, _, plan = mockup_planned
    for drone in plan.drones:
        mission = drone_mission(plan, drone.name)
        points = [
            MissionPoint(w.position_m, w.speed_mps, w.hold_s, w.acceptance_radius_m)
            for w in mission.waypoints
        ]
        path = follow(
            points, mission.start_m, mission.start_velocity_mps, mission.start_s,
            mission.end_s, drone.limits, lands=mission.lands,
        )  # fmt: skip
        planned = np.array([w.waypoint.time_s for w in mission.waypoints])
        # Every waypoint but the last (home, reached early and held) within a quarter second.
        assert np.max(np.abs(path.reached_s[:-1] - planned[:-1])) < 0.25


def test_certificate_of_the_mockup_mission(mockup_planned: Any, tmp_path: Path) -> None:
    _, doc, plan = mockup_planned
    result = export_plan(plan, "qgc", tmp_path, origin=ORIGIN, plan_document=doc)
    report = load_document(tmp_path / REPORT_NAME, "export").data
    assert report["format"] == "qgc"
    assert [c["name"] for c in report["clauses"]] == [c.name for c in plan.clauses]
    files = {f["drone"]: f for f in report["files"]}
    for drone in plan.scene.mission.fleet:
        f = files[drone.name]
        np.testing.assert_allclose(f["origin_in_mission_frame_m"][:2], drone.home_m[:2], atol=1e-4)
        assert f["legs_with_speed"] == f["waypoints"] - 1 and f["min_acceptance_radius_m"] > 0
        assert f["takeoff"] and f["lands"]
    assert result.report is not None
    if not result.report.within_margin:
        assert "time-exact format" in (result.report.advice or "")


def test_a_replanned_plan_keeps_the_launch_point(mockup_planned: Any, tmp_path: Path) -> None:
    from stlmission.application.stages import replan_stage
    from stlmission.model.events import Event, LostDrone

    _, doc, plan = mockup_planned
    t0 = 14.0
    s = plan.drone("uav1").waypoints.evaluate(np.array([t0]))
    from stlmission.model.events import DroneState

    states = {"uav1": DroneState(tuple(s.p[0]), tuple(s.v[0]))}
    done = tuple(sorted(w.task for w in plan.windows if w.end_s <= t0))
    result, _ = replan_stage(doc, plan, Event(t0, states, done, (LostDrone("uav2"),)))
    replanned = result.plan
    docs = _export(tmp_path, replanned)
    home = docs["uav1"]["mission"]["plannedHomePosition"]
    back = plan_coordinates_to_local(home[0], home[1], 0.0, ORIGIN, 0.0, 0.0)
    np.testing.assert_allclose(back[:2], [-2.0, -4.0], atol=1e-4)  # uav1's home, not t0's
    assert home[2] == pytest.approx(ORIGIN.alt_m)
    items = docs["uav1"]["mission"]["items"]
    assert items[0]["command"] == 16  # already flying: no take-off
    first = _local(docs["uav1"], [items[0]])[0]
    np.testing.assert_allclose(first, s.p[0], atol=2e-4)  # its altitude is z above the ground


def test_synchronised_start(tmp_path: Path) -> None:
    doc = _export(tmp_path, mockup_plan(), qgc=QgcOptions(start_utc="14:05:30"))["uav1"]
    items = doc["mission"]["items"]
    assert items[1]["command"] == 93 and items[1]["params"][:4] == [-1, 14, 5, 30]


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"firmware": "betaflight"}, "--firmware"),
        ({"tolerance_m": 0.0}, "--tolerance-m"),
        ({"takeoff_alt_m": -1.0}, "--takeoff-alt-m"),
        ({"acceptance_radius_m": float("nan")}, "--acceptance-radius-m"),
        ({"acceptance_radius_m": 0.0}, "--acceptance-radius-m"),
        ({"home_z_m": float("inf")}, "--home-z-m"),
        ({"start_utc": "25:00:00"}, "--start-utc"),
    ],
)
def test_bad_qgc_options(kwargs: dict[str, Any], match: str) -> None:
    with pytest.raises(InputError, match=match):
        QgcOptions(**kwargs)


def test_missing_origin_writes_nothing(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="--origin LAT,LON,ALT_M is required"):
        export_plan(mockup_plan(), "qgc", tmp_path / "out")
    assert not (tmp_path / "out").exists()
