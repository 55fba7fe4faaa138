"""DJI WPML export: the .kmz checked element by element against DJI's published WPML
reference (Cloud API "DJI WPML": template.kml, waylines.wpml, common elements), read
back by a parser of this test, and certified like the other formats."""

from __future__ import annotations

import io
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import stlmission.export.writer as writer
from stlmission.cli import invoke
from stlmission.export import (
    GeodeticOrigin,
    WaypointOptions,
    drone_mission,
    enu_to_geodetic,
    export_plan,
    follow,
    geodetic_to_enu,
    local_to_enu,
)
from stlmission.export.follower import MissionPoint
from stlmission.export.mission_items import CALIBRATION_TOL_S
from stlmission.kernel.artefacts import load_document
from stlmission.kernel.errors import InputError
from tests.export.plans import mockup_plan

ORIGIN = GeodeticOrigin(47.3977419, 8.545594, 487.989)
ORIGIN_TEXT = "47.3977419,8.545594,487.989"
KML = "http://www.opengis.net/kml/2.2"
WPML = "http://www.dji.com/wpmz/1.0.2"

#: Every value list of the reference's enumerations this export can write (elements,
#: as the reference's tables give them).
ENUMS: dict[str, set[str]] = {
    "flyToWaylineMode": {"safely", "pointToPoint"},
    "finishAction": {"goHome", "noAction", "autoLand", "gotoFirstWaypoint"},
    "exitOnRCLost": {"goContinue", "executeLostAction"},
    "executeRCLostAction": {"goBack", "landing", "hover"},
    "executeHeightMode": {"WGS84", "relativeToStartPoint", "realTimeFollowSurface"},
    "templateType": {"waypoint", "mapping2d", "mapping3d", "mappingStrip"},
    "coordinateMode": {"WGS84"},
    "heightMode": {"EGM96", "relativeToStartPoint", "aboveGroundLevel", "realTimeFollowSurface"},
    "gimbalPitchMode": {"manual", "usePointSetting"},
    "waypointHeadingMode": {"followWayline", "manually", "fixed", "smoothTransition", "towardPOI"},
    "waypointHeadingPathMode": {"clockwise", "counterClockwise", "followBadArc"},
    "waypointTurnMode": {
        "coordinateTurn",
        "toPointAndStopWithDiscontinuityCurvature",
        "toPointAndStopWithContinuityCurvature",
        "toPointAndPassWithContinuityCurvature",
    },
    "globalWaypointTurnMode": {
        "coordinateTurn",
        "toPointAndStopWithDiscontinuityCurvature",
        "toPointAndStopWithContinuityCurvature",
        "toPointAndPassWithContinuityCurvature",
    },
    "actionGroupMode": {"sequence"},
    "actionTriggerType": {
        "reachPoint", "betweenAdjacentPoints", "multipleTiming", "multipleDistance",
    },
    "actionActuatorFunc": {
        "takePhoto", "startRecord", "stopRecord", "focus", "zoom", "customDirName",
        "gimbalRotate", "rotateYaw", "hover", "gimbalEvenlyRotate", "accurateShoot",
        "orientedShoot",
    },
    "droneEnumValue": {"89", "60", "67", "77", "91"},
    "payloadEnumValue": {"42", "43", "52", "53", "61", "66", "67", "68", "65534"},
    "payloadPositionIndex": {"0", "1", "2"},
    "useGlobalHeight": {"0", "1"},
    "useGlobalSpeed": {"0", "1"},
    "useGlobalHeadingParam": {"0", "1"},
    "useGlobalTurnParam": {"0", "1"},
    # gimbalRotate and takePhoto parameters (common elements, action parameters)
    "gimbalHeadingYawBase": {"north"},
    "gimbalRotateMode": {"absoluteAngle"},
    "gimbalPitchRotateEnable": {"0", "1"},
    "gimbalRollRotateEnable": {"0", "1"},
    "gimbalYawRotateEnable": {"0", "1"},
    "gimbalRotateTimeEnable": {"0", "1"},
    "useGlobalPayloadLensIndex": {"0", "1"},
}  # fmt: skip

#: The required children the reference lists, per parent, for a waypoint template with
#: ``gimbalPitchMode`` manual and heading ``followWayline`` (the turn's conditional
#: elements are checked in ``_check_turn``).
CONFIG = [
    "flyToWaylineMode", "finishAction", "exitOnRCLost", "takeOffSecurityHeight",
    "globalTransitionalSpeed", "droneInfo", "payloadInfo",
]  # fmt: skip
REQUIRED: dict[str, dict[str, list[str]]] = {
    "template": {
        "missionConfig": CONFIG,
        "droneInfo": ["droneEnumValue"],
        "payloadInfo": ["payloadEnumValue", "payloadPositionIndex"],
        "Folder": [
            "templateType", "templateId", "autoFlightSpeed", "waylineCoordinateSysParam",
            "gimbalPitchMode", "globalWaypointHeadingParam", "globalWaypointTurnMode",
            "globalUseStraightLine", "globalHeight",
        ],
        "waylineCoordinateSysParam": ["coordinateMode", "heightMode"],
        "globalWaypointHeadingParam": ["waypointHeadingMode", "waypointHeadingPathMode"],
        "Placemark": [
            "index", "useGlobalHeight", "ellipsoidHeight", "height", "useGlobalSpeed",
            "waypointSpeed", "useGlobalHeadingParam", "waypointHeadingParam",
            "useGlobalTurnParam", "waypointTurnParam",
        ],
        "waypointHeadingParam": ["waypointHeadingMode", "waypointHeadingPathMode"],
        "waypointTurnParam": ["waypointTurnMode"],
    },
    "waylines": {
        "missionConfig": [*CONFIG, "globalRTHHeight"],
        "droneInfo": ["droneEnumValue"],
        "payloadInfo": ["payloadEnumValue", "payloadPositionIndex"],
        "Folder": ["templateId", "executeHeightMode", "waylineId", "autoFlightSpeed"],
        "Placemark": [
            "index", "executeHeight", "waypointSpeed", "waypointHeadingParam",
            "waypointTurnParam",
        ],
        "waypointHeadingParam": ["waypointHeadingMode", "waypointHeadingPathMode"],
        "waypointTurnParam": ["waypointTurnMode"],
    },
}  # fmt: skip
ACTION_GROUP = [
    "actionGroupId", "actionGroupStartIndex", "actionGroupEndIndex", "actionGroupMode",
    "actionTrigger", "action",
]  # fmt: skip
#: The required parameters of each action this export writes (common elements,
#: ``actionActuatorFuncParam`` per ``actionActuatorFunc``).
ACTION_PARAMS: dict[str, list[str]] = {
    "hover": ["hoverTime"],
    "takePhoto": ["payloadPositionIndex", "fileSuffix", "useGlobalPayloadLensIndex"],
    "gimbalRotate": [
        "payloadPositionIndex", "gimbalHeadingYawBase", "gimbalRotateMode",
        "gimbalPitchRotateEnable", "gimbalPitchRotateAngle", "gimbalRollRotateEnable",
        "gimbalRollRotateAngle", "gimbalYawRotateEnable", "gimbalYawRotateAngle",
        "gimbalRotateTimeEnable", "gimbalRotateTime",
    ],
}  # fmt: skip
#: Every wpml element name of the reference that this export may write.
KNOWN = {
    name
    for table in REQUIRED.values()
    for parent, children in table.items()
    for name in (parent, *children)
} | set(ACTION_GROUP) | {
    "actionGroup", "actionTriggerType", "actionId", "actionActuatorFunc",
    "waypointTurnDampingDist", "useStraightLine", "waypointHeadingAngle",
    "actionActuatorFuncParam",
    "hoverTime",
} | {name for params in ACTION_PARAMS.values() for name in params}  # fmt: skip


def _w(tag: str) -> str:
    return f"{{{WPML}}}{tag}"


def _read(kmz: Path) -> dict[str, ET.Element]:
    with zipfile.ZipFile(kmz) as archive:
        assert sorted(archive.namelist()) == ["wpmz/template.kml", "wpmz/waylines.wpml"]
        for info in archive.infolist():
            assert info.date_time == (1980, 1, 1, 0, 0, 0)  # no wall clock
        texts = {n: archive.read(n).decode("utf-8") for n in archive.namelist()}
    out = {}
    for name, text in texts.items():
        assert text.startswith('<?xml version="1.0" encoding="UTF-8"?>')
        assert f'xmlns="{KML}"' in text and f'xmlns:wpml="{WPML}"' in text
        root = ET.fromstring(text)  # well-formed
        assert root.tag == f"{{{KML}}}kml"
        out["template" if name.endswith(".kml") else "waylines"] = root
    return out


def _check_children(element: ET.Element, required: list[str], where: str) -> None:
    names = [c.tag.split("}")[1] for c in element if c.tag.startswith(f"{{{WPML}}}")]
    missing = [r for r in required if r not in names]
    assert not missing, f"{where}: missing {missing}"


def _check_structure(root: ET.Element, kind: str) -> list[ET.Element]:
    table = REQUIRED[kind]
    doc = root.find(f"{{{KML}}}Document")
    assert doc is not None
    config = doc.find(_w("missionConfig"))
    folder = doc.find(f"{{{KML}}}Folder")
    assert config is not None and folder is not None
    _check_children(config, table["missionConfig"], f"{kind} missionConfig")
    _check_children(folder, table["Folder"], f"{kind} Folder")
    for param in root.iter(_w("waypointHeadingParam")):  # the angle iff smoothTransition
        planned = param.findtext(_w("waypointHeadingMode")) == "smoothTransition"
        assert (param.find(_w("waypointHeadingAngle")) is not None) == planned
    for action in root.iter(_w("action")):
        func = action.findtext(_w("actionActuatorFunc")) or ""
        params = action.find(_w("actionActuatorFuncParam"))
        assert func in ACTION_PARAMS and params is not None, func
        _check_children(params, ACTION_PARAMS[func], f"{kind} {func}")
    for element in root.iter():
        ns, _, tag = element.tag[1:].partition("}")
        if ns == WPML:
            assert tag in KNOWN, f"{kind}: wpml:{tag} is not in the reference's list used here"
            if tag in table and tag not in ("missionConfig", "Folder", "Placemark"):
                _check_children(element, table[tag], f"{kind} {tag}")
            if tag in ENUMS:
                assert element.text in ENUMS[tag], f"{kind}: wpml:{tag} = {element.text!r}"
        else:
            assert ns == KML, element.tag
    height = float(config.findtext(_w("takeOffSecurityHeight")) or "nan")
    assert 2.0 <= height <= 1500.0
    assert 0.0 <= float(config.findtext(_w("globalTransitionalSpeed")) or "nan") <= 15.0
    assert float(folder.findtext(_w("autoFlightSpeed")) or "nan") > 0.0
    marks = folder.findall(f"{{{KML}}}Placemark")
    assert [int(m.findtext(_w("index")) or -1) for m in marks] == list(range(len(marks)))
    group_ids = []
    for i, m in enumerate(marks):
        _check_children(m, table["Placemark"], f"{kind} Placemark {i}")
        _check_turn(m, first_or_last=i in (0, len(marks) - 1))
        lon, lat = (
            float(x) for x in (m.findtext(f"{{{KML}}}Point/{{{KML}}}coordinates") or "").split(",")
        )
        assert -180.0 <= lon <= 180.0 and -90.0 <= lat <= 90.0
        assert float(m.findtext(_w("waypointSpeed")) or "nan") > 0.0
        for group in m.findall(_w("actionGroup")):
            _check_children(group, ACTION_GROUP, f"{kind} actionGroup")
            assert group.findtext(_w("actionGroupStartIndex")) == str(i)
            assert group.findtext(_w("actionGroupEndIndex")) == str(i)
            assert all(float(h.text or 0) > 0 for h in group.iter(_w("hoverTime")))
            group_ids.append(group.findtext(_w("actionGroupId")))
    assert group_ids == [str(k) for k in range(len(group_ids))]  # unique, from 0
    return marks


def _check_turn(mark: ET.Element, *, first_or_last: bool) -> None:
    """The reference's conditional elements: ``useStraightLine`` is required with a
    continuity-curvature turn, ``waypointTurnDampingDist`` (in (0, leg]) with
    ``coordinateTurn`` or a pass with ``useStraightLine`` 1. Here: stops at the ends
    and holds, passes along straight lines elsewhere."""
    mode = mark.findtext(f"{_w('waypointTurnParam')}/{_w('waypointTurnMode')}")
    damping = mark.findtext(f"{_w('waypointTurnParam')}/{_w('waypointTurnDampingDist')}")
    holds = mark.find(f".//{_w('hoverTime')}") is not None
    if first_or_last or holds:
        assert mode == "toPointAndStopWithDiscontinuityCurvature" and damping is None
    else:
        assert mode == "toPointAndPassWithContinuityCurvature"
        assert mark.findtext(_w("useStraightLine")) == "1"
        assert damping is not None and 0.0 < float(damping) <= 0.05  # half the tolerance


def test_files_follow_the_reference(tmp_path: Path) -> None:
    plan = mockup_plan()
    result = export_plan(plan, "wpml", tmp_path, origin=ORIGIN, certify=False)
    assert [f.path.name for f in result.files] == ["uav1.kmz", "uav2.kmz"]
    for f in result.files:
        roots = _read(f.path)
        template = _check_structure(roots["template"], "template")
        waylines = _check_structure(roots["waylines"], "waylines")
        assert len(template) == len(waylines) == f.count
        for a, b in zip(template, waylines, strict=True):  # the same waypoints
            point = f"{{{KML}}}Point/{{{KML}}}coordinates"
            assert a.findtext(point) == b.findtext(point)
            assert a.findtext(_w("height")) == b.findtext(_w("executeHeight"))
            assert a.findtext(_w("waypointSpeed")) == b.findtext(_w("waypointSpeed"))
        # no camera: hover is the only action (the file as before the camera actions)
        funcs = {e.text for e in roots["waylines"].iter(_w("actionActuatorFunc"))}
        assert funcs <= {"hover"}
        # uav1 holds at the pylon: one hover action group
        if f.drone == "uav1":
            assert len(roots["waylines"].findall(f".//{_w('actionGroup')}")) >= 1


def test_waypoints_speeds_and_holds_round_trip(tmp_path: Path) -> None:
    plan = mockup_plan()
    result = export_plan(plan, "wpml", tmp_path, origin=ORIGIN, heading_deg=20.0, certify=False)
    for f in result.files:
        mission = drone_mission(plan, f.drone, WaypointOptions(radius_in_file=False))
        marks = _read(f.path)["waylines"].findall(f".//{{{KML}}}Placemark")
        template = _read(f.path)["template"].findall(f".//{{{KML}}}Placemark")
        assert len(marks) == len(mission.waypoints)
        launch = mission.launch_m
        for i, (m, t, w) in enumerate(zip(marks, template, mission.waypoints, strict=True)):
            lon, lat = (float(x) for x in (m.findtext(f".//{{{KML}}}coordinates") or "").split(","))
            height = float(m.findtext(_w("executeHeight")) or "nan")
            # horizontal position: back to the mission frame at the ellipsoidal height
            ellipsoid = float(t.findtext(_w("ellipsoidHeight")) or "nan")
            enu = geodetic_to_enu(lat, lon, ellipsoid, ORIGIN)
            expected = local_to_enu(w.position_m, 20.0)
            assert np.allclose(enu[:2], expected[:2], atol=2e-5)
            assert enu[2] == pytest.approx(expected[2], abs=1e-4)  # 4 decimals written
            assert height == pytest.approx(w.position_m[2] - launch[2], abs=1e-4)
            _, _, h = enu_to_geodetic(expected, ORIGIN)
            assert ellipsoid == pytest.approx(float(h), abs=1e-4)
            # waypointSpeed is the speed to the next waypoint: mission leg i + 1
            speed = float(m.findtext(_w("waypointSpeed")) or "nan")
            nxt = mission.waypoints[min(i + 1, len(mission.waypoints) - 1)]
            assert speed == pytest.approx(max(nxt.speed_mps, 1e-3), abs=6e-4)
            hover = m.findtext(f".//{_w('hoverTime')}")
            assert (hover is not None) == (w.hold_s > 0)
            if hover is not None:
                assert float(hover) == pytest.approx(w.hold_s, abs=1e-3)


def test_same_plan_same_bytes(tmp_path: Path) -> None:
    plan = mockup_plan()
    a = export_plan(plan, "wpml", tmp_path / "a", origin=ORIGIN, certify=False)
    b = export_plan(plan, "wpml", tmp_path / "b", origin=ORIGIN, certify=False)
    for fa, fb in zip(a.files, b.files, strict=True):
        assert fa.path.read_bytes() == fb.path.read_bytes()
        text = zipfile.ZipFile(fa.path).read("wpmz/template.kml").decode()
        assert "createTime" not in text and "updateTime" not in text


def test_the_speeds_keep_the_planned_times(mockup_planned: Any) -> None:
    """The leg speeds make the follower reach every waypoint on time (legs that no speed
    within the limits makes in time are counted as late), stopping at the holds."""
    _, _, plan = mockup_planned
    for d in plan.drones:
        mission = drone_mission(plan, d.name, WaypointOptions(radius_in_file=False))
        points = [
            MissionPoint(w.position_m, w.speed_mps, w.hold_s, w.acceptance_radius_m)
            for w in mission.waypoints
        ]
        path = follow(
            points, mission.start_m, mission.start_velocity_mps, mission.start_s, mission.end_s,
            d.limits, lands=mission.lands, land_z_m=float(mission.launch_m[2]),
        )  # fmt: skip
        on_time = [
            abs(path.reached_s[i] - w.waypoint.time_s) <= CALIBRATION_TOL_S + 0.02
            for i, w in enumerate(mission.waypoints)
            if i > 0 and not w.leg_late and not mission.waypoints[i - 1].leg_late
        ]
        assert on_time and all(on_time)
        for i, w in enumerate(mission.waypoints):  # at rest where it holds
            if i > 0 and w.hold_s > 0:
                k = int(np.searchsorted(path.t, path.reached_s[i] + 0.5 * w.hold_s))
                assert np.linalg.norm(path.v[k]) < 0.05


def test_certificate_of_the_mockup_mission(mockup_planned: Any, tmp_path: Path) -> None:
    _, doc, plan = mockup_planned
    result = export_plan(plan, "wpml", tmp_path, origin=ORIGIN, plan_document=doc)
    report = result.report
    assert report is not None and report.format == "wpml"
    assert "stops at holds" in report.consumer
    assert [c.name for c in report.clauses] == [c.name for c in plan.clauses]
    for f in report.files:
        assert f.frame == "wgs84" and f.origin == "launch"
        assert f.legs_with_speed == f.waypoints - 1
        assert f.min_acceptance_radius_m is None  # WPML has none
        assert f.takeoff and f.lands
    saved = load_document(tmp_path / "export-report.json", "export")
    assert saved.data["format"] == "wpml" and saved.data["schema_version"] == "1.1"
    assert "camera heading" in report.yaw  # the mock-up has a camera: its nose is planned
    assert not report.within_margin or report.exported_robustness is not None


def test_an_edited_export_that_breaks_separation_exits_4(
    mockup_planned: Any, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The second drone's file is edited (between building and reading) so that every
    waypoint is 0.3 m above the first drone's start, where that drone returns at the
    end: the certificate reads what was written, so separation breaks."""
    plan_path, _, _ = mockup_planned
    real = writer.pack_kmz
    first: list[ET.Element] = []

    def edited(template: str, waylines: str) -> bytes:
        if not first:
            first.append(ET.fromstring(waylines))
            return real(template, waylines)
        start = first[0].find(f".//{{{KML}}}Placemark")
        assert start is not None
        root = ET.fromstring(waylines)
        for mark in root.iter(f"{{{KML}}}Placemark"):
            point = mark.find(f".//{{{KML}}}coordinates")
            height = mark.find(_w("executeHeight"))
            assert point is not None and height is not None
            point.text = start.findtext(f".//{{{KML}}}coordinates")
            height.text = str(float(start.findtext(_w("executeHeight")) or 0) + 0.3)
        return real(template, ET.tostring(root, encoding="unicode"))

    monkeypatch.setattr(writer, "pack_kmz", edited)
    out = tmp_path / "edited"
    code = invoke(["export", str(plan_path), "-f", "wpml", "--origin", ORIGIN_TEXT, "-o", str(out)])
    assert code == 4
    report = load_document(out / "export-report.json", "export").data
    separation = [c for c in report["clauses"] if c["kind"] == "separation"]
    assert separation and not separation[0]["satisfied"]
    assert separation[0]["exported_robustness"] < 0.0
    assert report["satisfied"] is False
    assert "one drone at a time" in report["advice"]


def test_the_reader_refuses_what_it_cannot_fly(mockup_planned: Any, tmp_path: Path) -> None:
    from stlmission.export import read_wpml

    _, _, plan = mockup_planned
    launch = np.zeros(3)
    with pytest.raises(InputError, match=r"expected a WPML \.kmz"):
        read_wpml(b"not a zip", "x.kmz", ORIGIN, 0.0, launch)
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w") as archive:
        archive.writestr("wpmz/template.kml", "<kml/>")
        archive.writestr("wpmz/waylines.wpml", "<kml><Document>")
    with pytest.raises(InputError, match="not well-formed XML"):
        read_wpml(buffer.getvalue(), "x.kmz", ORIGIN, 0.0, launch)
    result = export_plan(plan, "wpml", tmp_path, origin=ORIGIN, certify=False)
    data = result.files[0].path.read_bytes()
    with zipfile.ZipFile(io.BytesIO(data)) as archive:
        waylines = archive.read("wpmz/waylines.wpml").decode()
        template = archive.read("wpmz/template.kml").decode()
    other = writer.pack_kmz(template, waylines.replace("relativeToStartPoint", "WGS84"))
    with pytest.raises(InputError, match="executeHeightMode: expected relativeToStartPoint"):
        read_wpml(other, "x.kmz", ORIGIN, 0.0, launch)
    other = writer.pack_kmz(
        template, waylines.replace(">toPointAndPassWithContinuityCurvature<", ">coordinateTurn<")
    )
    with pytest.raises(InputError, match="waypointTurnMode: the certificate flies"):
        read_wpml(other, "x.kmz", ORIGIN, 0.0, launch)


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["-f", "wpml"], "--origin LAT,LON,ALT_M is required for --format wpml"),
        (["-f", "wpml", "--origin", ORIGIN_TEXT, "--acceptance-radius-m", "0.1"],
         "--acceptance-radius-m: WPML has no acceptance radius"),
        (["-f", "wpml", "--origin", ORIGIN_TEXT, "--start-utc", "12:00:00"],
         "--start-utc: WPML has no time-of-day wait"),
        (["-f", "wpml", "--origin", ORIGIN_TEXT, "--dji-drone", "m2"], "--dji-drone"),
        (["-f", "wpml", "--origin", ORIGIN_TEXT, "--dji-payload", "p1"], "--dji-payload"),
        (["-f", "wpml", "--origin", ORIGIN_TEXT, "--tolerance-m", "0"], "--tolerance-m"),
    ],
)  # fmt: skip
def test_bad_wpml_options_exit_2_with_one_line(
    cli, tmp_path: Path, args: list[str], message: str
) -> None:  # type: ignore[no-untyped-def]
    from stlmission.kernel.artefacts import make_document, make_provenance, write_document

    plan_file = tmp_path / "plan.json"
    write_document(
        make_document("plan", mockup_plan().to_dict(), make_provenance("refine")), plan_file
    )
    out = tmp_path / "out"
    result = cli("export", str(plan_file), *args, "-o", str(out))
    assert result.returncode == 2, result.stderr
    assert result.stderr.count("\n") == 1, result.stderr
    assert message in result.stderr
    assert not out.exists()
