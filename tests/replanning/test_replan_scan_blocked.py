"""A new obstacle on a scan line makes that scan impossible: it is named, not hidden."""

from __future__ import annotations

from stlmission.geometry import extract_scene
from stlmission.model.events import DroneState, Event, NewObstacle
from stlmission.model.mission_parsing import load_mission
from stlmission.replanning import blocked_tasks
from tests.conftest import MISSIONS


def test_obstacle_on_a_scan_line_blocks_that_scan_only() -> None:
    scene = extract_scene(load_mission(MISSIONS / "mockup_2uav.yaml"))
    scan = scene.scans[0]
    mid = [(a + b) / 2 for a, b in zip(scan.start_m, scan.end_m)]
    crate = NewObstacle(
        "crate",
        (mid[0] - 0.05, mid[1] - 0.05, mid[2] - 0.05),
        (mid[0] + 0.05, mid[1] + 0.05, mid[2] + 0.05),
    )
    event = Event(10.0, {d.name: DroneState(d.home_m) for d in scene.mission.fleet}, (), (crate,))
    blocked = blocked_tasks(scene, event)
    assert list(blocked) == [scan.name]
    assert "scan line passes through the new obstacle crate" in blocked[scan.name]
