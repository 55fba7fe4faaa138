"""Mesh structures: named parts (GLB), connected components, one fused shell, pose."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import trimesh

from stlmission.geometry import extract_scene, load_structure, turbine_parts, write_structure_mesh
from stlmission.model.mission import Mission, Turbine
from stlmission.model.mission_parsing import mission_from_dict
from tests.geometry.support import as_mesh_mission, fused_turbine, mission, shipped, two_blade


def _compare(a, b, atol: float) -> None:  # type: ignore[no-untyped-def]
    for x, y in zip(a.pylons, b.pylons):
        np.testing.assert_allclose(x.centre_m, y.centre_m, atol=atol)
    for x, y in zip(a.scans, b.scans):
        np.testing.assert_allclose(x.start_m, y.start_m, atol=atol)
        np.testing.assert_allclose(x.end_m, y.end_m, atol=atol)


@pytest.mark.parametrize("name", ["nrel5mw_3uav", "mockup_2uav"])
def test_glb_keeps_part_names(name: str, tmp_path: Path) -> None:
    m = mission(name)
    write_structure_mesh(m, tmp_path / "t.glb")
    data = as_mesh_mission(shipped(name), "t.glb")
    mesh_mission = mission_from_dict(data, "<test>", str(tmp_path))
    model = load_structure(mesh_mission)
    assert model.method == "named parts"
    assert list(model.parts) == ["tower", "nacelle", "hub", "blade_1", "blade_2", "blade_3"]
    _compare(extract_scene(mesh_mission), extract_scene(m), 1e-5)


@pytest.mark.parametrize("name", ["nrel5mw_3uav", "mockup_2uav"])
def test_one_fused_shell_is_split_at_the_hub(name: str, tmp_path: Path) -> None:
    m = mission(name)
    assert isinstance(m.structure, Turbine)
    fused = fused_turbine(turbine_parts(m.structure))
    fused.export(tmp_path / "fused.ply")
    data = as_mesh_mission(shipped(name), "fused.ply")
    mesh_mission = mission_from_dict(data, "<test>", str(tmp_path))
    model = load_structure(mesh_mission)
    assert model.method == "hub removal"
    assert len(model.blades) == 3
    np.testing.assert_allclose(
        model.hub_centre, _hub(m.structure), atol=1e-6 * m.structure.hub_height_m
    )
    _compare(extract_scene(mesh_mission), extract_scene(m), _attachment_tolerance(m, model.parts))


def _attachment_tolerance(m: Mission, segmented: dict[str, trimesh.Trimesh]) -> float:
    """How far a fused-shell segmentation may move a scan line, from the geometry.

    Hub removal takes out whole faces, so a blade may keep a hub or bridge sliver at its
    root (it touches the blade through shared vertices). Such a fragment moves the
    blade's root (its innermost vertex, span 0) inwards by the fragment's reach along
    the axis, measured as the segmented blade's length minus the true blade's, and
    shifts the area-weighted centroid and axis by at most (a / A) times the blade's
    length, a being the fragment's area and A the blade's. Plus float32 round-off of the
    PLY file. (trimesh's minimum enclosing sphere changed between 5.2.0 and 5.2.5; the
    hub cut no longer depends on it, but any mesh library can attach such a sliver.)
    """
    blade = turbine_parts(m.structure)["blade_1"]
    length = _length(blade)
    pieces = [p for name, p in segmented.items() if name.startswith("blade")]
    reach = max(abs(_length(p) - length) for p in pieces)
    area = max(abs(float(p.area) - float(blade.area)) for p in pieces)
    return reach + area / float(blade.area) * length + 1e-6 * m.structure.hub_height_m


def _length(blade: trimesh.Trimesh) -> float:
    """The blade's extent along its principal axis."""
    centred = blade.vertices - blade.vertices.mean(axis=0)
    _, vecs = np.linalg.eigh(np.cov(centred.T))
    return float(np.ptp(centred @ vecs[:, -1]))


def _hub(t: Turbine) -> np.ndarray:
    yaw = math.radians(t.yaw_deg)
    return np.array(t.position_m) + np.array(
        [t.overhang_m * math.cos(yaw), t.overhang_m * math.sin(yaw), t.hub_height_m]
    )


def test_mesh_pose_scale_yaw_then_translation(tmp_path: Path) -> None:
    """A turbine drawn in millimetres at the origin facing +x, placed by the mission."""
    data = two_blade()
    t = dict(data["structure"]["turbine"])
    placed = mission_from_dict(data, "<test>")
    local = dict(t, position_m=[0.0, 0.0, 0.0], yaw_deg=0.0)
    parts = turbine_parts(
        Turbine(**{k: tuple(v) if isinstance(v, list) else v for k, v in local.items()})
    )
    mesh = trimesh.util.concatenate(list(parts.values()))
    mesh.apply_scale(1000.0)
    mesh.export(tmp_path / "mm.stl")
    pose = {"scale_m_per_unit": 0.001, "yaw_deg": t["yaw_deg"], "position_m": t["position_m"]}
    mesh_mission = mission_from_dict(
        as_mesh_mission(data, "mm.stl", **pose), "<test>", str(tmp_path)
    )
    model = load_structure(mesh_mission)
    assert model.method == "connected components"
    assert [b.number for b in model.blades] == [1, 2]
    _compare(extract_scene(mesh_mission), extract_scene(placed), 1e-4)


def test_numbering_follows_the_azimuth(tmp_path: Path) -> None:
    m = mission("four_blade")
    write_structure_mesh(m, tmp_path / "four.stl")
    data = as_mesh_mission(
        __import__("tests.geometry.support", fromlist=["four_blade"]).four_blade(), "four.stl"
    )
    model = load_structure(mission_from_dict(data, "<test>", str(tmp_path)))
    ref = load_structure(m)
    for a, b in zip(model.blades, ref.blades):
        np.testing.assert_allclose(a.direction, b.direction, atol=1e-6)
        assert a.length == pytest.approx(b.length, rel=1e-6)
