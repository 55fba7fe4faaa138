"""Standoff is not clearance (issue 30): the four missions refused before, and refusals.

The standoff is measured to the inspected part only; every other part keeps
``obstacle_margin_m`` and the view (a warning when nearer than the standoff). Each
mission of ``tests/data/clearance`` was refused by the old rule (the standoff against
every part); here it gives its scene with a warning, checked independently on the mesh
(:mod:`tests.geometry.independent`), and its plan (slow tests) keeps the margin from
every part and the view of the inspected one at 10 Hz.
"""

from __future__ import annotations

import itertools
import re
from pathlib import Path

import numpy as np
import pytest
import yaml

from stlmission.geometry import extract_scene
from stlmission.kernel.errors import InfeasibleError
from stlmission.model.mission import Mission
from stlmission.model.mission_parsing import load_mission, mission_from_dict
from tests.conftest import DATA, MISSIONS
from tests.geometry import independent
from tests.geometry.support import modified

CLEARANCE = DATA / "clearance"


def _mission(name: str) -> Mission:
    return load_mission(CLEARANCE / f"{name}.yaml")


def test_crowded_mockup_target_near_a_blade_is_a_warning() -> None:
    mission = _mission("mockup_crowded_target")
    scene = extract_scene(mission)
    assert len(scene.warnings) == 1 and "blade_1" in scene.warnings[0]
    meshes = independent.parts(mission)
    target = scene.pylons[0]
    centre = np.array(target.centre_m)[None, :]
    assert independent.distance(meshes["tower"], centre)[0] == pytest.approx(0.9, rel=1e-5)
    near_blade = independent.distance(meshes["blade_1"], centre)[0]
    assert 0.85 < near_blade < 0.9  # nearer than the standoff: the old rule refused it
    points = independent.box_points(np.array(target.lo), np.array(target.hi))
    slack = 0.5 * np.linalg.norm(np.subtract(target.hi, target.lo)) / 10
    assert independent.distance(meshes["blade_1"], points).min() - slack >= 0.2
    assert independent.view_blocked(meshes, "tower", centre[0]) is None


@pytest.mark.parametrize(
    ("name", "margin"), [("nrel5mw_rotor40_leading", 1.0), ("iea15_parked20_leading", 2.0)]
)
def test_leading_edge_path_near_the_tower_is_a_warning(name: str, margin: float) -> None:
    mission = _mission(name)
    scene = extract_scene(mission)
    assert mission.blades is not None
    standoff, tol = mission.blades.standoff_m, mission.blades.tolerance_m
    warned = [w for w in scene.warnings if "blade1_leading" in w]
    assert len(warned) == 1 and "tower" in warned[0]
    meshes = independent.parts(mission)
    scan = next(s for s in scene.scans if s.name == "blade1_leading")
    path = np.array(scan.path_m)
    w = np.linspace(0, 1, 20)[:, None]
    dense = np.concatenate([a + w * (b - a) for a, b in itertools.pairwise(path)])
    to_blade = independent.distance(meshes["blade_1"], path)
    assert np.allclose(to_blade, standoff, rtol=1e-4)
    to_tower = independent.distance(meshes["tower"], dense).min()
    assert to_tower < standoff - tol  # the old rule refused it
    assert to_tower - tol >= margin  # the tube keeps the margin
    assert independent.view_blocked(meshes, "blade_1", path[len(path) // 2]) is None


def test_a_target_box_inside_the_margin_is_refused_with_part_and_shortfall() -> None:
    data = modified("mockup_2uav", ["tasks", "pylon", "standoff_m"], 0.9)
    data["tasks"]["pylon"]["targets"] = [{"height_m": 2.1, "azimuth_deg": 25}]
    data["safety"]["obstacle_margin_m"] = 0.45  # the box comes ~0.39 m from blade 1
    mission = mission_from_dict(data, "<test>")
    with pytest.raises(InfeasibleError) as info:
        extract_scene(mission)
    message = str(info.value)
    assert "pylon_1" in message and "blade_1" in message
    assert "closer than safety.obstacle_margin_m = 0.45 m by" in message
    # Independently: some point of the target box is within the margin of blade 1.
    meshes = independent.parts(mission)
    lo_hi = _refused_box(mission)
    points = independent.box_points(*lo_hi)
    assert independent.distance(meshes["blade_1"], points).min() < 0.45


def _refused_box(mission: Mission) -> tuple[np.ndarray, np.ndarray]:
    """The target box of the refused mission, placed by trimesh alone: 0.9 m from the
    tower on the target's ray (the tower is a cone: bisect the radius)."""
    from stlmission.geometry import load_structure

    model = load_structure(mission)
    assert mission.pylon is not None
    target = mission.pylon.targets[0]
    heading = np.arctan2(model.rotor_axis[1], model.rotor_axis[0])
    angle = heading + np.radians(target.azimuth_deg)
    u = np.array([np.cos(angle), np.sin(angle), 0.0])
    on_axis = np.array([*model.tower.axis_xy, model.tower.base_z + target.height_m])
    lo, hi = 0.0, 5.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        d = independent.distance(model.tower.mesh, (on_axis + mid * u)[None, :])[0]
        lo, hi = (mid, hi) if d < 0.9 else (lo, mid)
    centre = on_axis + lo * u
    half = mission.pylon.half_size_m
    return centre - half, centre + half


def test_a_view_through_a_blade_is_refused() -> None:
    # On the rotor side at 40 m, blade 1 hangs between the tower and a target 10 m out.
    data = modified("nrel5mw_3uav", ["tasks", "pylon", "standoff_m"], 10.0)
    data["tasks"]["pylon"]["targets"] = [{"height_m": 40.0, "azimuth_deg": 0}]
    data["tasks"]["blades"]["scans"] = data["tasks"]["blades"]["scans"][:1]
    mission = mission_from_dict(data, "<test>")
    with pytest.raises(InfeasibleError, match=r"line of sight .* passes through the blade_1"):
        extract_scene(mission)
    meshes = independent.parts(mission)
    from stlmission.geometry import load_structure

    tower = load_structure(mission).tower
    centre = np.array([*tower.axis_xy, tower.base_z + 40.0])
    # The target would be ~10 m from the tower surface towards the rotor (-y here).
    centre = centre + np.array([0.0, -12.5, 0.0])
    assert independent.view_blocked(meshes, "tower", centre) == "blade_1"


def test_a_scan_tube_inside_the_margin_is_refused_naming_the_tower() -> None:
    mission = _mission("nrel5mw_rotor40_leading")
    data = mission.to_dict()
    data["safety"]["obstacle_margin_m"] = 2.5
    with pytest.raises(
        InfeasibleError,
        match=r"blade1_leading\): the scan tube .* comes within [0-9.]+ m of the tower at span "
        r"[0-9.]+ m of blade_1, closer than safety\.obstacle_margin_m = 2\.5 m by [0-9.]+ m",
    ):
        extract_scene(mission_from_dict(data, "<test>"))


def test_the_cli_refusal_names_the_file_the_part_and_the_span(tmp_path: Path, cli) -> None:  # type: ignore[no-untyped-def]
    mission = _mission("nrel5mw_rotor40_leading")
    data = mission.to_dict()
    data["safety"]["obstacle_margin_m"] = 2.5
    path = tmp_path / "crowded.yaml"
    path.write_text(yaml.safe_dump(data))
    run = cli("targets", str(path), "-o", str(tmp_path / "targets.json"))
    assert run.returncode == 3 and not (tmp_path / "targets.json").exists()
    (line,) = run.stderr.strip().splitlines()
    assert line.startswith(f"stlmission: error: {path}: tasks.blades.scans[")
    match = re.search(r"of the tower at span ([0-9.]+) m of blade_1", line)
    assert match is not None, line
    # The station is along the blade (the path's approach may start before span_start_m).
    assert 0.0 < float(match.group(1)) < mission.structure.blade_length_m
    # validate refuses the mission the same way, with the same exit code and words.
    checked = cli("validate", str(path), str(MISSIONS / "mockup_2uav.yaml"))
    assert checked.returncode == 3
    assert checked.stderr.strip().splitlines()[-1] == line


# ------------------------------------------------------------------ whole plans (slow)


def _plan_and_check(name: str, folder: object) -> None:
    from stlmission.application.stages import allocate_stage, refine_stage, targets_stage
    from stlmission.report import make_report

    mission = _mission(name)
    scene, targets = targets_stage(mission)
    allocation, allocation_doc = allocate_stage(scene, targets)
    plan, _ = refine_stage(allocation, allocation_doc)
    report = make_report(plan)
    assert plan.passed and report.passed, report.reason
    check = independent.check_plan(plan, independent.parts(mission))
    margin = mission.safety.obstacle_margin_m
    for part, nearest in check.nearest.items():
        assert nearest >= margin - 1e-6, (part, nearest)
    for task, blocking in check.blocked.items():
        assert not blocking, (task, blocking)
    if mission.blades is not None:
        b = mission.blades
        for s in scene.scans:
            lo, hi = check.standoff[s.name]
            assert b.standoff_m - b.tolerance_m <= lo and hi <= b.standoff_m + b.tolerance_m


@pytest.mark.slow
@pytest.mark.parametrize(
    "name",
    [
        "mockup_crowded_target",
        "nrel5mw_rotor40_leading",
        "iea15_parked20_leading",
        "iea15_mesh_yawed_pylon",
    ],
)
def test_the_four_missions_plan_and_pass_the_independent_check(name: str, tmp_path: object) -> None:
    _plan_and_check(name, tmp_path)
