"""Photo triggers: intervals, forward overlap, and the scan speed the camera allows."""

from __future__ import annotations

import copy
import json
from typing import Any

import numpy as np
import pytest
import yaml

from stlmission.camera.photos import footprint_short_side_m, trigger_spacing_m
from stlmission.kernel.artefacts import dumps
from stlmission.kernel.errors import MissionError
from stlmission.model.mission_parsing import mission_from_dict
from stlmission.model.plan import Plan

from .conftest import MISSIONS


def test_every_task_is_photographed_within_its_window(plan: Plan) -> None:
    windows = {w.task: w for w in plan.windows}
    dwell = {t.name: t.dwell_s for t in (*plan.scene.pylons, *plan.scene.scans)}
    assert {p.task for p in plan.photos} == set(plan.scene.task_names)
    for photo in plan.photos:
        w = windows[photo.task]
        assert photo.drone == w.drone
        assert w.start_s - 1e-9 <= photo.time_s <= w.start_s + dwell[photo.task] + 1e-9
        drone = plan.drone(photo.drone)
        assert np.allclose(
            drone.waypoints.evaluate(np.array([photo.time_s])).p[0], photo.position_m
        )
        assert drone.heading is not None
        yaw = drone.heading.evaluate(np.array([photo.time_s])).yaw[0]
        assert photo.yaw_rad == pytest.approx(yaw, abs=1e-12)


def test_no_two_photos_are_closer_than_the_trigger_interval(plan: Plan) -> None:
    for drone in plan.drones:
        camera = plan.scene.mission.camera_of(drone.name)
        assert camera is not None
        times = sorted(p.time_s for p in plan.photos if p.drone == drone.name)
        assert np.diff(times).min() >= camera.min_trigger_interval_s - 1e-9


def test_successive_scan_photos_meet_the_forward_overlap(plan: Plan) -> None:
    """The footprint's shorter side at the closest range the tube allows, against the
    span advance between successive photos, measured from the photo positions."""
    mission = plan.scene.mission
    assert mission.blades is not None and mission.blades.imaging is not None
    required = mission.blades.imaging.forward_overlap
    for scan in plan.scene.scans:
        photos = [p for p in plan.photos if p.task == scan.name]
        camera = mission.camera_of(photos[0].drone)
        footprint = footprint_short_side_m(camera, scan.standoff_m - scan.tolerance_m)
        u = np.array(scan.span_direction)
        sigma = np.array([p.position_m for p in photos]) @ u
        advance = np.abs(np.diff(sigma))
        assert len(photos) >= 3
        assert (1 - advance / footprint).min() >= required - 1e-6
        # The sweep from one end of the window to the other is photographed throughout.
        s0, s1 = scan.span_window()
        origin = np.array(scan.span_origin_m) @ u
        assert sigma.min() - origin <= s0 + 1e-6 and sigma.max() - origin >= s1 - 1e-6
        assert trigger_spacing_m(camera, mission.blades.imaging, scan) == pytest.approx(
            (1 - required) * footprint
        )


def test_photos_round_trip_through_plan_json(plan: Plan) -> None:
    data = json.loads(dumps(plan.to_dict()))
    assert len(data["photos"]) == len(plan.photos)
    again = Plan.from_dict(data)
    assert again.photos[0].task == plan.photos[0].task
    assert again.photos[-1].time_s == pytest.approx(plan.photos[-1].time_s)


def _mockup(**camera: Any) -> dict[str, Any]:
    data: dict[str, Any] = yaml.safe_load((MISSIONS / "mockup_2uav.yaml").read_text())
    data = copy.deepcopy(data)
    data["camera"].update(camera)
    return data


def test_a_scan_too_fast_for_the_overlap_is_refused_with_the_numbers() -> None:
    import stlmission

    # 0.75 m closest range, 0.866 m footprint, 30 % of it in 2 s: 0.13 m/s < 0.375 m/s.
    mission = mission_from_dict(_mockup(min_trigger_interval_s=2.0), "m.yaml")
    with pytest.raises(MissionError) as info:
        stlmission.extract_scene(mission)
    text = str(info.value)
    assert text.startswith("tasks.blades.dwell_s: scan blade1_pressure")
    assert "0.13 m/s, the fastest speed at which the camera meets forward_overlap = 0.7" in text
    assert "expected dwell_s >= 11.5" in text


def test_the_scan_speed_bound_is_tightened_to_the_overlap_speed() -> None:
    import stlmission

    # 0.3 * 0.866 m in 0.6 s = 0.433 m/s: below max_scan_speed_mps = 0.5, above the sweep's.
    scene = stlmission.extract_scene(mission_from_dict(_mockup(min_trigger_interval_s=0.6), "m"))
    expected = 0.3 * 2 * 0.75 * np.tan(np.radians(30.0)) / 0.6
    assert all(s.max_scan_speed_mps == pytest.approx(expected) for s in scene.scans)


def test_report_measures_every_task_and_the_figure_shows_every_side(plan: Plan) -> None:
    from stlmission.camera.figures import coverage_figure
    from stlmission.report import make_report
    from stlmission.report.render import format_text

    report = make_report(plan)
    assert [c.task for c in report.coverage] == list(plan.scene.task_names)
    assert all(c.passed for c in report.coverage) and report.passed
    data = json.loads(dumps(report.to_dict()))
    assert data["coverage"][0]["passed"] is True
    assert "Coverage (photos on the structure mesh)" in format_text(report)
    fig = coverage_figure(plan, report.coverage)
    assert len(fig.axes) == len(plan.scene.scans) + 1  # a panel per side and the colour bar
