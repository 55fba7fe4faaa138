"""A camera plan exported: the time-exact files carry the planned yaw into the certificate
(its aim clauses equal the plan's), WPML carries the heading per waypoint."""

from __future__ import annotations

import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import numpy as np
import pytest

from stlmission.export import GeodeticOrigin, export_plan
from stlmission.export.certify import course_yaw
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
