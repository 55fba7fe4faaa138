"""surface_distance gives trimesh's closest_point distances bit for bit, from fewer faces;
the section cache of the scan stations gives the fresh cut."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from stlmission.geometry.proximity import _vertex_faces, surface_distance


def _bits(a: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(a, dtype=float).view(np.uint64)


def _meshes() -> list[trimesh.Trimesh]:
    blade = trimesh.creation.cylinder(radius=2.0, height=60.0, sections=48)
    blade.apply_scale([1.0, 0.35, 1.0])  # a flattened, blade-like section
    twisted = trimesh.creation.capsule(height=30.0, radius=3.0, count=[24, 24])
    twisted.apply_transform(trimesh.transformations.rotation_matrix(0.4, [1, 1, 0]))
    box = trimesh.creation.box(extents=[4.0, 2.0, 9.0])  # flat faces: many exact ties
    return [blade, twisted, box, trimesh.util.concatenate([blade, box])]


@pytest.mark.parametrize("which", range(4))
def test_surface_distance_is_trimeshs_bit_for_bit(which: int) -> None:
    mesh = _meshes()[which]
    rng = np.random.default_rng(which)
    centre = mesh.bounds.mean(axis=0)
    scale = float(np.linalg.norm(mesh.extents))
    points = np.concatenate(
        [
            centre + rng.normal(0.0, scale, (300, 3)),  # around it, near and far
            mesh.vertices + rng.normal(0.0, 1e-3, mesh.vertices.shape),  # next to vertices
            mesh.vertices[:5],  # on vertices
            mesh.vertices * 1.5 - 0.5 * centre,  # off vertices: the faces around tie
            centre + np.array([[15.0, 0.0, 0.0], [0.0, 15.0, 0.0]]),  # at a standoff
        ]
    )
    expected = trimesh.proximity.closest_point(mesh, points)[1]
    np.testing.assert_array_equal(_bits(surface_distance(mesh, points)), _bits(expected))
    assert surface_distance(mesh, np.zeros((0, 3))).shape == (0,)


def test_vertex_faces_hold_trimeshs_sets() -> None:
    mesh = _meshes()[3]
    mine = _vertex_faces(np.asarray(mesh.faces), len(mesh.vertices))
    theirs = np.asarray(mesh.vertex_faces)
    for v in range(len(mesh.vertices)):
        assert set(mine[v][mine[v] >= 0]) == set(theirs[v][theirs[v] >= 0])


def test_section_cache_gives_the_fresh_cut() -> None:
    from trimesh.intersections import mesh_plane

    from stlmission.geometry.scans import _section

    mesh = _meshes()[0]
    direction = np.array([0.0, 0.0, 1.0])
    origin = np.array([0.0, 0.0, 3.0])
    first = _section(mesh, direction, origin)
    assert _section(mesh, direction, origin) is first  # cut once
    np.testing.assert_array_equal(first, mesh_plane(mesh, direction, origin))
    shifted = origin + np.array([0.0, 0.0, 1.0])
    other = _section(mesh, direction, shifted)
    np.testing.assert_array_equal(other, mesh_plane(mesh, direction, shifted))
    copy = mesh.copy()  # another mesh: its own entry, never another mesh's sections
    copy.apply_translation([0.0, 0.0, 5.0])
    np.testing.assert_array_equal(
        _section(copy, direction, origin), mesh_plane(copy, direction, origin)
    )
