"""Extracted targets measured on the real mesh, for the parametric turbine and the
same turbine read back from an STL file (no part names: the segmentation path)."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
import trimesh

from stlmission.geometry import extract_scene, load_structure, structure_mesh
from stlmission.geometry.obstacles import protrusion_factor, slab_boxes
from stlmission.model.mission import MeshStructure, Mission
from stlmission.model.scene import Scene
from tests.geometry.support import mission

NAMES = ["mockup_2uav", "nrel5mw_3uav", "two_blade", "four_blade"]
_CACHE: dict[tuple[str, str], tuple[Mission, Scene, trimesh.Trimesh]] = {}


def _case(name: str, kind: str, folder: Path) -> tuple[Mission, Scene, trimesh.Trimesh]:
    key = (name, kind)
    if key not in _CACHE:
        m = mission(name)
        if kind == "stl":
            from stlmission.geometry import write_structure_mesh

            write_structure_mesh(m, folder / f"{name}.stl")
            m = dataclasses.replace(
                m,
                structure=MeshStructure(path=f"{name}.stl", rotation=m.structure.rotation),
                base_dir=str(folder),
            )
        scene = extract_scene(m)
        _CACHE[key] = (m, scene, structure_mesh(m))
    return _CACHE[key]


@pytest.fixture(scope="module")
def folder(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("meshes")


CASES = [(n, k) for n in NAMES for k in ("parametric", "stl")]


def _scale(m: Mission) -> float:
    """Tolerance of a distance: 1e-5 of the workspace diagonal. STL stores float32
    coordinates (about 6e-8 relative); area sums, PCA and the proximity queries amplify
    that round-off by far less than the factor of about 100 this leaves."""
    lo, hi = np.array(m.workspace.lo), np.array(m.workspace.hi)
    return 1e-5 * float(np.linalg.norm(hi - lo))


def _box_distance(points: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    gap = np.maximum(np.maximum(lo[None] - points[:, None], points[:, None] - hi[None]), 0)
    return np.asarray(np.linalg.norm(gap, axis=2))


@pytest.mark.parametrize(("name", "kind"), CASES)
def test_pylon_targets_are_at_the_standoff(name: str, kind: str, folder: Path) -> None:
    m, scene, mesh = _case(name, kind, folder)
    assert m.pylon is not None
    assert len(scene.pylons) == len(m.pylon.targets)
    centres = np.array([t.centre_m for t in scene.pylons])
    distance = trimesh.proximity.ProximityQuery(mesh).on_surface(centres)[1]
    np.testing.assert_allclose(distance, m.pylon.standoff_m, atol=_scale(m))
    for t, d in zip(scene.pylons, distance):
        assert t.measured_standoff_m == pytest.approx(d, abs=_scale(m))
        np.testing.assert_allclose(np.subtract(t.hi, t.lo), 2 * m.pylon.half_size_m)
        # At the requested height above the tower base (the base is at position z).
        target = next(p for p in m.pylon.targets if p.name == t.name)
        assert t.centre_m[2] == pytest.approx(mesh.bounds[0, 2] + target.height_m, abs=_scale(m))


def _azimuth_ok(m: Mission, scene: Scene) -> None:
    structure = m.structure
    yaw = math.radians(getattr(structure, "yaw_deg", 0.0))
    axis_xy = np.array(getattr(structure, "position_m", (0.0, 0.0, 0.0))[:2])
    assert m.pylon is not None
    for t, target in zip(scene.pylons, m.pylon.targets):
        v = np.array(t.centre_m[:2]) - axis_xy
        angle = math.degrees(math.atan2(v[1], v[0]) - yaw - math.radians(target.azimuth_deg))
        assert (angle + 180) % 360 - 180 == pytest.approx(0.0, abs=1e-6)


@pytest.mark.parametrize("name", NAMES)
def test_pylon_azimuth_is_from_the_rotor_heading(name: str, folder: Path) -> None:
    m, scene, _ = _case(name, "parametric", folder)
    _azimuth_ok(m, scene)


@pytest.mark.parametrize(("name", "kind"), CASES)
def test_scan_lines_are_at_the_standoff_along_the_blade(name: str, kind: str, folder: Path) -> None:
    m, scene, mesh = _case(name, kind, folder)
    assert m.blades is not None
    assert [s.name for s in scene.scans] == [s.name for s in m.blades.scans]
    query = trimesh.proximity.ProximityQuery(mesh)
    for s in scene.scans:
        ends = np.array([s.start_m, s.end_m])
        points = np.vstack([ends, ends.mean(axis=0)])
        distance = query.on_surface(points)[1]
        assert np.all(np.abs(distance - s.standoff_m) <= s.tolerance_m), (s.name, distance)
        # On the scanned blade alone, within 1 % (the taper tilts the surface a little).
        blade = load_structure(m).parts[f"blade_{s.blade}"]
        own = trimesh.proximity.ProximityQuery(blade).on_surface(points)[1]
        np.testing.assert_allclose(own, s.standoff_m, rtol=0.01)
        assert s.measured_standoff_m == pytest.approx(distance[2], abs=_scale(m))
        line = np.subtract(s.end_m, s.start_m)
        axis = np.subtract(s.axis_end_m, s.axis_start_m)
        cos = np.dot(line, axis) / np.linalg.norm(line) / np.linalg.norm(axis)
        assert math.degrees(math.acos(min(1.0, cos))) < 3.0
        # The region box holds the scan line with the tolerance around it.
        assert np.all(np.array(s.lo) <= ends.min(axis=0) - s.tolerance_m + 1e-9)
        assert np.all(np.array(s.hi) >= ends.max(axis=0) + s.tolerance_m - 1e-9)
        assert np.linalg.norm(line) / s.dwell_s <= s.max_scan_speed_mps
        normal = np.array(s.side_normal)
        assert np.linalg.norm(normal) == pytest.approx(1.0)
        assert abs(np.dot(normal, axis)) < 1e-6 * np.linalg.norm(axis)


@pytest.mark.parametrize(("name", "kind"), CASES)
def test_tasks_clear_every_obstacle(name: str, kind: str, folder: Path) -> None:
    m, scene, _ = _case(name, kind, folder)
    lo = np.array([o.lo for o in scene.obstacles])
    hi = np.array([o.hi for o in scene.obstacles])
    for t in scene.pylons:
        tlo, thi = np.array(t.lo), np.array(t.hi)
        assert not np.any(np.all((tlo < hi) & (lo < thi), axis=1)), t.name
        assert m.workspace.contains(t.lo) and m.workspace.contains(t.hi)
    for s in scene.scans:
        w = np.linspace(0, 1, 2001)[:, None]
        points = (1 - w) * np.array(s.start_m) + w * np.array(s.end_m)
        step = math.dist(s.start_m, s.end_m) / 2000
        assert _box_distance(points, lo, hi).min() >= s.tolerance_m - step, s.name
        assert m.workspace.contains(s.lo) and m.workspace.contains(s.hi)


@pytest.mark.parametrize(("name", "kind"), CASES)
def test_obstacles_cover_the_structure(name: str, kind: str, folder: Path) -> None:
    m, scene, mesh = _case(name, kind, folder)
    lo = np.array([o.lo for o in scene.obstacles])
    hi = np.array([o.hi for o in scene.obstacles])
    margin = m.safety.obstacle_margin_m
    # Every vertex, and points sampled on every face, lie inside the boxes shrunk back
    # by the margin: the boxes over-approximate the mesh itself, not just its vertices.
    samples = np.vstack([mesh.vertices, trimesh.sample.sample_surface(mesh, 20000, seed=1)[0]])
    inside = np.all(
        (samples[:, None] >= lo[None] + margin - 1e-6)
        & (samples[:, None] <= hi[None] - margin + 1e-6),
        axis=2,
    )
    assert inside.any(axis=1).all()
    volume = sum(float(np.prod(h - lo_)) for lo_, h in zip(lo, hi))
    assert scene.obstacle_volume_ratio == pytest.approx(volume / abs(mesh.volume), rel=1e-6)
    assert scene.obstacle_volume_ratio > 1
    assert 8 <= len(scene.obstacles) <= 45


@pytest.mark.parametrize("name", NAMES)
def test_mesh_file_gives_the_parametric_answer(name: str, folder: Path) -> None:
    _, ref, _ = _case(name, "parametric", folder)
    m, scene, _ = _case(name, "stl", folder)
    assert scene.structure.kind == "mesh"
    assert scene.structure.path == f"{name}.stl"
    tol = 10 * _scale(m)
    for a, b in zip(scene.pylons, ref.pylons):
        np.testing.assert_allclose(a.centre_m, b.centre_m, atol=tol)
    for a, b in zip(scene.scans, ref.scans):
        assert (a.blade, a.side) == (b.blade, b.side)
        for field in ("start_m", "end_m", "axis_start_m", "axis_end_m", "side_normal"):
            np.testing.assert_allclose(getattr(a, field), getattr(b, field), atol=tol)
    # Parts that touch at a vertex (the mock-up's blade 1 and hub) are split by a hub
    # cut instead, which shapes the hub/nacelle boxes slightly differently.
    assert abs(len(scene.obstacles) - len(ref.obstacles)) <= 4
    assert scene.obstacle_volume_ratio == pytest.approx(ref.obstacle_volume_ratio, rel=0.1)


def test_shipped_missions_counts(folder: Path) -> None:
    _, nrel, _ = _case("nrel5mw_3uav", "parametric", folder)
    _, mock, _ = _case("mockup_2uav", "parametric", folder)
    assert (len(nrel.pylons), len(nrel.scans)) == (4, 9)
    assert (len(mock.pylons), len(mock.scans)) == (3, 3)
    assert 20 <= len(nrel.obstacles) <= 40
    assert nrel.structure.kind == "parametric"


def test_slab_boxes_are_exact_and_the_protrusion_factor() -> None:
    box = trimesh.creation.box(extents=(2.0, 2.0, 10.0))
    boxes = slab_boxes(box, np.array([0.0, 0.0, 1.0]), 5)
    assert len(boxes) == 5
    for k, (lo, hi) in enumerate(boxes):
        np.testing.assert_allclose(lo, [-1, -1, -5 + 2 * k], atol=1e-12)
        np.testing.assert_allclose(hi, [1, 1, -3 + 2 * k], atol=1e-12)
    assert protrusion_factor(np.array([0.0, 0.0, 1.0])) == 0.0
    d = np.array([math.cos(math.radians(30)), 0.0, math.sin(math.radians(30))])
    assert protrusion_factor(d) == pytest.approx(math.sin(math.radians(60)) / 2)


def test_structure_mesh_checks_the_file_hash(folder: Path) -> None:
    from stlmission.kernel.errors import GeometryError

    _, scene, _ = _case("mockup_2uav", "stl", folder)
    assert len(structure_mesh(scene, base_dir=str(folder)).faces) > 0
    changed = folder / "changed.stl"
    changed.write_bytes((folder / "mockup_2uav.stl").read_bytes() + b"\0")
    moved = dataclasses.replace(
        scene,
        mission=dataclasses.replace(scene.mission, structure=MeshStructure(path="changed.stl")),
    )
    with pytest.raises(GeometryError, match="changed since the targets"):
        structure_mesh(moved, base_dir=str(folder))
