"""A camera plan exported: the time-exact files carry the planned yaw into the certificate
(its aim clauses equal the plan's), WPML carries the heading per waypoint."""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import numpy as np
import pytest

from stlmission.export import GeodeticOrigin, QgcOptions, export_plan
from stlmission.export.certify import course_yaw
from stlmission.export.geodesy import plan_coordinates_to_local
from stlmission.export.mission_items import WaypointOptions, drone_mission
from stlmission.export.wpml import WPML_NS, compass_deg, compass_to_yaw
from stlmission.model.labels import ClauseKind
from stlmission.model.plan import Plan
from tests.export.test_wpml import _check_structure, _read

ORIGIN = GeodeticOrigin(47.3977419, 8.545594, 487.989)


@pytest.mark.parametrize(("fmt", "frame"), [("poly", "enu"), ("px4", "enu"), ("csv", "ned")])
def test_time_exact_exports_keep_the_pointing(
    plan: Plan, tmp_path: Path, fmt: str, frame: str
) -> None:
    report = export_plan(plan, fmt, tmp_path, frame=frame, heading_deg=25.0).report
    assert report is not None
    pointing = [c for c in report.clauses if c.kind == str(ClauseKind.POINTING)]
    assert pointing
    # csv rows have 6 decimals: between rows the velocity is off by ~1e-6 m / 0.05 s
    tol = 1e-4 if fmt == "csv" else 1e-5
    for c in report.clauses:
        assert c.exported_robustness == pytest.approx(c.planned_robustness, abs=tol), c.name
    assert report.within_margin


def test_wpml_carries_the_planned_heading(plan: Plan, tmp_path: Path) -> None:
    result = export_plan(plan, "wpml", tmp_path, origin=ORIGIN, heading_deg=25.0)
    for f in result.files:
        roots = _read(f.path)
        _check_structure(roots["template"], "template")  # as the reference requires
        _check_structure(roots["waylines"], "waylines")
        waylines = ET.fromstring(zipfile.ZipFile(f.path).read("wpmz/waylines.wpml"))
        modes = [e.text for e in waylines.iter(f"{{{WPML_NS}}}waypointHeadingMode")]
        assert set(modes) == {"smoothTransition"}
        angles = [int(e.text or "x") for e in waylines.iter(f"{{{WPML_NS}}}waypointHeadingAngle")]
        assert len(angles) == f.count and all(-180 <= a <= 180 for a in angles)
    report = result.report
    assert report is not None and "smoothTransition" in report.yaw
    pointing = [c for c in report.clauses if c.kind == str(ClauseKind.POINTING)]
    # The heading at the waypoints, turned evenly between them, keeps every aim clause
    # of the mock-up (measured 0.07-0.14 m against 0.08-0.15 m planned).
    assert pointing and all(c.satisfied for c in pointing)


def test_compass_angles() -> None:
    # mission x axis 25 degrees from east towards north: yaw 0 points 65 degrees east of north
    assert compass_deg(np.array([0.0]), 25.0)[0] == pytest.approx(65.0)
    assert compass_deg(np.array([np.pi / 2 - np.radians(25.0)]), 25.0)[0] == pytest.approx(0.0)
    assert compass_deg(np.array([np.pi - np.radians(25.0)]), 25.0)[0] == pytest.approx(-90.0)
    yaw = np.linspace(-7.0, 7.0, 29)
    back = compass_to_yaw(compass_deg(yaw, 25.0), 25.0)
    assert np.allclose(np.angle(np.exp(1j * (back - yaw))), 0.0, atol=1e-12)


def test_course_yaw_holds_its_last_direction() -> None:
    v = np.array([[0.0, 0.0, 1.0], [1.0, 1.0, 0.0], [0.0, 0.0, 0.0], [-1.0, 0.0, 0.0]])
    yaw = course_yaw(v, 0.3)
    assert yaw[0] == pytest.approx(0.3)  # not moving yet (vertical only)
    assert yaw[1] == pytest.approx(np.pi / 4) and yaw[2] == pytest.approx(np.pi / 4)
    assert yaw[3] == pytest.approx(np.pi)  # unwrapped, continuous


def _actions(mark: ET.Element, func: str) -> list[ET.Element]:
    """The parameters of ``mark``'s actions of kind ``func``."""
    w = f"{{{WPML_NS}}}"
    out = []
    for a in mark.iter(f"{w}action"):
        params = a.find(f"{w}actionActuatorFuncParam")
        if a.findtext(f"{w}actionActuatorFunc") == func:
            assert params is not None
            out.append(params)
    return out


def test_wpml_carries_the_gimbal_pitch_and_photos(plan: Plan, tmp_path: Path) -> None:
    """Read back independently: each waypoint's gimbalRotate is the plan's pitch at the
    waypoint's time (from plan.json's samples), every photo is a takePhoto at a waypoint
    within half the leg it falls on of the photo's planned position."""
    result = export_plan(plan, "wpml", tmp_path, origin=ORIGIN, heading_deg=25.0)
    w = f"{{{WPML_NS}}}"
    worst_photo, worst_pitch = 0.0, 0.0
    for f, d in zip(result.files, plan.drones, strict=True):
        mission = drone_mission(plan, d.name, WaypointOptions(radius_in_file=False))
        launch = mission.launch_m
        waylines = ET.fromstring(zipfile.ZipFile(f.path).read("wpmz/waylines.wpml"))
        marks = list(waylines.iter("{http://www.opengis.net/kml/2.2}Placemark"))
        lonlat = [
            [float(x) for x in (m.findtext(".//{*}coordinates") or "").split(",")] for m in marks
        ]
        heights = [float(m.findtext(f"{w}executeHeight") or "nan") for m in marks]
        lon, lat = np.array(lonlat).T
        local = plan_coordinates_to_local(lat, lon, heights, ORIGIN, 25.0, float(launch[2]))
        positions = local.reshape(-1, 3)
        times = np.array([m.waypoint.time_s for m in mission.waypoints])
        planned = np.array([m.position_m for m in mission.waypoints])
        assert np.abs(positions - planned).max() < 1e-3  # the file's waypoint i is mission's i
        samples = d.samples_dict(0.01, plan)
        pitch = np.degrees(np.interp(times, samples["t"], samples["gimbal_pitch_rad"]))
        rotations = [_actions(m, "gimbalRotate") for m in marks]
        assert all(len(r) == 1 for r in rotations)
        for r, expected in zip(rotations, pitch, strict=True):
            assert r[0].findtext(f"{w}gimbalRotateMode") == "absoluteAngle"
            assert r[0].findtext(f"{w}gimbalPitchRotateEnable") == "1"
            written = float(r[0].findtext(f"{w}gimbalPitchRotateAngle") or "nan")
            worst_pitch = max(worst_pitch, abs(written - expected))
        at = [i for i, m in enumerate(marks) for _ in _actions(m, "takePhoto")]
        photos = [ph for ph in plan.photos if ph.drone == d.name]
        assert photos and len(at) == len(photos)
        for i, ph in zip(at, photos, strict=True):
            k = int(np.clip(np.searchsorted(times, ph.time_s, side="right") - 1, 0, len(at)))
            leg = float(np.linalg.norm(positions[min(k + 1, len(marks) - 1)] - positions[k]))
            error = float(np.linalg.norm(positions[i] - np.asarray(ph.position_m)))
            assert error <= 0.5 * leg + 1e-3, (ph, i)
            worst_photo = max(worst_photo, error)
    assert worst_pitch <= 0.1
    print(f"worst gimbal pitch error {worst_pitch:.4f} deg, photo position {worst_photo:.3f} m")


def test_qgc_carries_the_gimbal_pitch_and_photos(plan: Plan, tmp_path: Path) -> None:
    """Read back independently: after each NAV_WAYPOINT a DO_GIMBAL_MANAGER_PITCHYAW at the
    plan's pitch there (horizon-locked), and one IMAGE_START_CAPTURE per plan photo, numbered
    1..n, at a waypoint within half the leg it falls on of the photo's planned position."""
    result = export_plan(plan, "qgc", tmp_path, origin=ORIGIN, heading_deg=25.0)
    for f, d in zip(result.files, plan.drones, strict=True):
        mission = drone_mission(plan, d.name, QgcOptions().waypoints)
        items = json.loads(Path(f.path).read_text())["mission"]["items"]
        commands = [item["command"] for item in items]
        waypoints = [k for k, c in enumerate(commands) if c == 16]
        assert len(waypoints) == len(mission.waypoints)
        times = np.array([m.waypoint.time_s for m in mission.waypoints])
        samples = d.samples_dict(0.01, plan)
        pitch = np.degrees(np.interp(times, samples["t"], samples["gimbal_pitch_rad"]))
        for k, expected in zip(waypoints, pitch, strict=True):
            gimbal = items[k + 1]
            assert gimbal["command"] == 1000 and gimbal["params"][4] == 8  # PITCH_LOCK
            assert gimbal["params"][1] is None  # yaw: not set (NaN)
            assert abs(gimbal["params"][0] - expected) <= 0.1
        p = np.array([[items[k]["params"][i] for i in (4, 5, 6)] for k in waypoints])
        local = plan_coordinates_to_local(
            p[:, 0], p[:, 1], p[:, 2], ORIGIN, 25.0, float(mission.launch_m[2])
        ).reshape(-1, 3)
        at = [
            max(i for i, w in enumerate(waypoints) if w < k)
            for k, c in enumerate(commands)
            if c == 2000
        ]
        shots = [items[k]["params"][3] for k, c in enumerate(commands) if c == 2000]
        photos = [ph for ph in plan.photos if ph.drone == d.name]
        assert photos and shots == list(range(1, len(photos) + 1))
        for i, ph in zip(at, photos, strict=True):
            j = int(np.clip(np.searchsorted(times, ph.time_s, side="right") - 1, 0, len(at)))
            leg = float(np.linalg.norm(local[min(j + 1, len(local) - 1)] - local[j]))
            assert float(np.linalg.norm(local[i] - np.asarray(ph.position_m))) <= 0.5 * leg + 1e-3


def test_csv_photo_files_read_back_against_plan_json(plan: Plan, tmp_path: Path) -> None:
    import pandas as pd

    from stlmission.kernel.artefacts.io import dumps

    heading = 25.0
    result = export_plan(plan, "csv", tmp_path, frame="ned", heading_deg=heading)
    photos = json.loads(dumps(plan.to_dict()))["photos"]
    assert photos and {f.drone for f in result.photos} == {d.name for d in plan.drones}
    seen = []
    for f in result.photos:
        table = pd.read_csv(f.path)
        assert list(table.columns) == ["photo", "t", "x", "y", "z", "yaw", "gimbal_pitch", "task"]
        assert f.count == len(table) and f.path.name == f"{f.drone}.photos.csv"
        rows = pd.read_csv(tmp_path / f"{f.drone}.csv")  # the drone's trajectory file
        for r in table.itertuples():
            ph = photos[r.photo]
            seen.append(r.photo)
            assert (ph["drone"], ph["task"]) == (f.drone, r.task)
            assert r.t == pytest.approx(ph["time_s"], abs=1e-6)
            assert r.gimbal_pitch == pytest.approx(ph["gimbal_pitch_rad"], abs=1e-6)
            # NED yaw from north towards east: pi/2 - (yaw + heading), wrapped
            want = np.pi / 2 - ph["yaw_rad"] - np.radians(heading)
            assert np.angle(np.exp(1j * (r.yaw - want))) == pytest.approx(0.0, abs=1e-6)
            # the same frame and origin as the trajectory file: its rows around the photo
            for axis in "xyz":
                here = np.interp(r.t, rows["t"], rows[axis])
                assert getattr(r, axis) == pytest.approx(here, abs=2e-3), (r.photo, axis)
    assert sorted(seen) == list(range(len(photos)))  # every photo once
    report = json.loads((tmp_path / "export-report.json").read_text())
    assert any(".photos.csv" in note for note in report["notes"])
