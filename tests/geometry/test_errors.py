"""Bad structures and impossible tasks: each gives its error class and a one-line message."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
import trimesh

from stlmission.geometry import extract_scene, write_structure_mesh
from stlmission.kernel.errors import GeometryError, InfeasibleError, MissionError
from stlmission.model.mission_parsing import mission_from_dict
from tests.geometry.support import as_mesh_mission, mission, modified, shipped


def _extract(data: dict[str, Any], folder: Path | str = ".") -> None:
    extract_scene(mission_from_dict(data, "<test>", str(folder)))


def _raises(
    cls: type[Exception], match: str, data: dict[str, Any], folder: Path | str = "."
) -> None:
    with pytest.raises(cls, match=match) as info:
        _extract(data, folder)
    assert "\n" not in str(info.value)


def test_missing_mesh_file(tmp_path: Path) -> None:
    data = as_mesh_mission(shipped("mockup_2uav"), "absent.stl")
    _raises(GeometryError, r"structure\.mesh\.path: absent\.stl: no such file", data, tmp_path)


def test_not_a_mesh(tmp_path: Path) -> None:
    (tmp_path / "junk.glb").write_bytes(b"\x00" * 64)
    (tmp_path / "junk.stl").write_text("hello, this is not a mesh")
    (tmp_path / "points.txt").write_text("1 2 3")
    data = as_mesh_mission(shipped("mockup_2uav"), "junk.glb")
    _raises(GeometryError, "not a readable GLB mesh", data, tmp_path)
    data = as_mesh_mission(shipped("mockup_2uav"), "junk.stl")
    _raises(GeometryError, "holds no triangles", data, tmp_path)
    data = as_mesh_mission(shipped("mockup_2uav"), "points.txt")
    _raises(GeometryError, "unknown mesh format", data, tmp_path)


def test_empty_mesh(tmp_path: Path) -> None:
    (tmp_path / "empty.stl").write_text("solid empty\nendsolid empty\n")
    data = as_mesh_mission(shipped("mockup_2uav"), "empty.stl")
    _raises(GeometryError, "holds no triangles", data, tmp_path)


@pytest.mark.parametrize(
    "shape",
    [
        trimesh.creation.icosphere(radius=2.0),
        trimesh.creation.box(extents=(10.0, 1.0, 1.0)),  # a lying beam: no vertical tower
    ],
)
def test_no_tower_like_part(shape: trimesh.Trimesh, tmp_path: Path) -> None:
    shape.export(tmp_path / "blob.stl")
    data = as_mesh_mission(shipped("mockup_2uav"), "blob.stl")
    _raises(GeometryError, "no tower-like part", data, tmp_path)


def test_tower_without_blades(tmp_path: Path) -> None:
    trimesh.creation.cylinder(radius=0.2, height=4.0).export(tmp_path / "pole.stl")
    data = as_mesh_mission(shipped("mockup_2uav"), "pole.stl", position_m=[0.0, 0.0, 2.0])
    _raises(GeometryError, "found only a tower", data, tmp_path)


def test_standoff_not_above_the_margin() -> None:
    data = modified("mockup_2uav", ["tasks", "pylon", "standoff_m"], 0.4)
    _raises(MissionError, r"tasks\.pylon\.standoff_m: expected more than", data)
    data = modified("mockup_2uav", ["tasks", "blades", "standoff_m"], 0.4)
    _raises(MissionError, r"tasks\.blades\.standoff_m: expected more than", data)


def test_target_box_inside_the_obstacles() -> None:
    # Diagonal to the axes, the tower's box sticks out √2 times further than the tower.
    data = modified("mockup_2uav", ["tasks", "pylon", "standoff_m"], 0.5)
    data["tasks"]["pylon"]["targets"] = [{"height_m": 1.2, "azimuth_deg": 135}]
    _raises(
        InfeasibleError,
        r"tasks\.pylon\.targets\[0\] \(pylon_1\): the target box .* meets obstacle tower_",
        data,
    )


def test_target_near_another_part() -> None:
    # On the rotor side at mid-height, blade 1 hangs between the tower and the target.
    data = modified(
        "nrel5mw_3uav", ["tasks", "pylon", "targets"], [{"height_m": 60.0, "azimuth_deg": 0}]
    )
    with pytest.raises(
        InfeasibleError,
        match=r"tasks\.pylon\.targets\[0\] \(pylon_1\): (the target box (reaches into|comes "
        r"within [0-9.]+ m of) the blade_1|the line of sight .* through the blade_1)",
    ):
        _extract(data)


def test_target_inside_a_blade_is_named_inside() -> None:
    # The tower is 2.5 m in radius at 40 m; blade 1 hangs 5 m in front of its axis, so a
    # target 2.5 m from the tower on the rotor side is inside the blade.
    data = modified("nrel5mw_3uav", ["tasks", "pylon", "standoff_m"], 2.5)
    data["tasks"]["pylon"]["targets"] = [{"height_m": 40.0, "azimuth_deg": 0}]
    _raises(
        InfeasibleError,
        r"tasks\.pylon\.targets\[0\] \(pylon_1\): the target box reaches into the blade_1",
        data,
    )


def test_target_nearer_a_blade_than_the_standoff_is_a_warning() -> None:
    """The standoff is to the tower: a target 10 m from the tower but 8.3 m from a
    blade, whose box keeps the 1 m margin and whose view of the tower is free, is kept
    with a warning naming the blade (tests/geometry/test_standoff_clearance.py checks
    such distances independently)."""
    data = modified("nrel5mw_3uav", ["tasks", "pylon", "standoff_m"], 10.0)
    data["tasks"]["pylon"]["targets"] = [{"height_m": 40.0, "azimuth_deg": 40}]
    data["tasks"]["blades"]["scans"] = data["tasks"]["blades"]["scans"][:1]
    scene = extract_scene(mission_from_dict(data, "<test>"))
    (warning,) = scene.warnings
    assert warning.startswith("tasks.pylon.targets[0] (pylon_1): the blade_1 is ")
    assert "nearer than its standoff 10 m to the tower" in warning
    assert scene.pylons[0].measured_standoff_m == pytest.approx(10.0, rel=1e-5)


def test_target_outside_the_workspace() -> None:
    data = modified("mockup_2uav", ["tasks", "pylon", "standoff_m"], 5.8)
    data["tasks"]["pylon"]["targets"] = [{"height_m": 1.2, "azimuth_deg": 180}]
    _raises(
        InfeasibleError,
        r"tasks\.pylon\.targets\[0\] \(pylon_1\): the target box .* not inside the workspace",
        data,
    )


def test_target_above_the_tower() -> None:
    data = modified(
        "mockup_2uav", ["tasks", "pylon", "targets"], [{"height_m": 4.5, "azimuth_deg": 180}]
    )
    _raises(
        MissionError,
        r"tasks\.pylon\.targets\[0\]\.height_m: 4\.5 m is not below the tower top",
        data,
    )


def test_scan_too_fast_for_its_dwell() -> None:
    data = modified("mockup_2uav", ["tasks", "blades", "dwell_s"], 1.0)
    _raises(
        MissionError,
        r"tasks\.blades\.dwell_s: scan blade1_pressure is 1\.5 m long"
        r".* 1\.5 m/s > max_scan_speed_mps = 0\.5",
        data,
    )


def test_scan_across_the_max_chord_station_follows_the_kink() -> None:
    """Straight scan lines could not cross the max-chord station; scan paths bend there."""
    from stlmission.geometry import load_structure

    data = modified("nrel5mw_3uav", ["tasks", "blades", "span_start_m"], 5.0)
    m = mission_from_dict(data, "<test>")
    scene = extract_scene(m)
    model = load_structure(m)
    for scan in scene.scans:
        blade = model.blades[scan.blade - 1].mesh
        points = np.array(scan.path_m)
        d = trimesh.proximity.ProximityQuery(blade).on_surface(points)[1]
        np.testing.assert_allclose(d, 8.0, rtol=1e-5)
        assert scan.tube_radius_m is not None and scan.tube_radius_m > 0.5
        # The straight line between the ends misses the kink by more than the tolerance.
        a, b = points[0], points[-1]
        t = (points - a) @ (b - a) / ((b - a) @ (b - a))
        off = np.linalg.norm(points - (a + np.outer(t, b - a)), axis=1)
        if scan.side != "pressure":
            assert off.max() > 0.1


def test_scan_to_the_root_passes_the_other_blades() -> None:
    """Down to the root, a leading/trailing path passes ~4.1 m from the next blade: it
    keeps the 1 m margin (a warning); with a 3.5 m margin its tube does not (refused)."""
    data = modified("nrel5mw_3uav", ["tasks", "blades", "span_start_m"], 0.0)
    scene = extract_scene(mission_from_dict(data, "<test>"))
    warned = [w for w in scene.warnings if w.startswith("tasks.blades.scans[1] (blade1_leading)")]
    assert len(warned) == 1 and "from the blade_3, nearer than its standoff 8 m" in warned[0]
    data["safety"]["obstacle_margin_m"] = 3.5
    _raises(
        InfeasibleError,
        r"scans\[\d\] \(blade1_\w+\): the scan tube .* comes within [0-9.]+ m of the blade_\d "
        r"at span [0-9.]+ m of blade_1, closer than safety\.obstacle_margin_m = 3\.5 m by "
        r"[0-9.]+ m",
        data,
    )


def test_suction_side_behind_a_blade_along_the_tower() -> None:
    data = modified("nrel5mw_3uav", ["tasks", "blades", "scans"], [{"blade": 1, "side": "suction"}])
    _raises(InfeasibleError, r"tasks\.blades\.scans\[0\] \(blade1_suction\)", data)


def test_blade_beyond_the_mesh_blade_count(tmp_path: Path) -> None:
    write_structure_mesh(mission("mockup_2uav"), tmp_path / "t.stl")
    data = as_mesh_mission(shipped("mockup_2uav"), "t.stl")
    data["tasks"]["blades"]["scans"].append({"blade": 4, "side": "leading"})
    _raises(
        MissionError,
        r"tasks\.blades\.scans\[3\]\.blade: blade 4 does not exist \(the structure has 3 blades\)",
        data,
        tmp_path,
    )


def test_span_beyond_the_mesh_blade(tmp_path: Path) -> None:
    write_structure_mesh(mission("mockup_2uav"), tmp_path / "t.stl")
    data = as_mesh_mission(shipped("mockup_2uav"), "t.stl")
    data["tasks"]["blades"]["span_end_m"] = 2.5
    _raises(
        MissionError,
        r"tasks\.blades\.span_end_m: 2\.5 m is beyond the tip of blade 1",
        data,
        tmp_path,
    )


def test_write_mesh_needs_a_known_suffix(tmp_path: Path) -> None:
    with pytest.raises(GeometryError, match="cannot tell the mesh format"):
        write_structure_mesh(mission("mockup_2uav"), tmp_path / "turbine.xyz")
    assert not list(tmp_path.iterdir())
