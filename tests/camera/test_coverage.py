"""Coverage on the structure against an independent brute-force computation."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from stlmission.camera.coverage import Frames, Occluders, SurfaceSamples, best_gsd, occluded
from stlmission.model.camera import Camera, Imaging

CAMERA = Camera((400, 300), 8.0, (-90.0, 90.0), 0.5, 30.0, 30.0, sensor_size_mm=(6.4, 4.8))
IMAGING = Imaging(
    max_gsd_mm=12.0, forward_overlap=0.7, max_incidence_deg=60.0, pointing_tolerance_m=0.5
)


def _scene() -> tuple[trimesh.Trimesh, SurfaceSamples]:
    """A wall (the inspected surface, facing -y), a pillar in front of part of it and a
    slab above; samples on the wall's face."""
    wall = trimesh.creation.box((6.0, 0.2, 3.0))
    wall.apply_translation((0.0, 0.1, 1.5))
    pillar = trimesh.creation.box((0.4, 0.4, 3.0))
    pillar.apply_translation((0.3, -1.5, 1.5))
    slab = trimesh.creation.box((2.0, 1.0, 0.1))
    slab.apply_translation((-2.0, -1.0, 3.2))
    mesh = trimesh.util.concatenate([wall, pillar, slab])
    rng = np.random.default_rng(3)
    x = rng.uniform(-3.0, 3.0, 400)
    z = rng.uniform(0.0, 3.0, 400)
    points = np.column_stack([x, np.zeros_like(x), z])
    normals = np.tile([0.0, -1.0, 0.0], (len(x), 1))
    return mesh, SurfaceSamples(points, normals, np.full(len(x), 18.0 / len(x)))


def _photos() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    positions = np.array([[-1.5, -4.0, 1.5], [0.8, -3.5, 1.0], [2.5, -5.0, 2.5], [0.0, -2.0, 3.6]])
    yaw = np.array([np.pi / 2, np.pi / 2 + 0.2, np.pi / 2 - 0.3, np.pi / 2])
    pitch = np.array([0.0, 0.1, -0.2, -0.6])
    return positions, yaw, pitch


def _segment_hits(o: np.ndarray, x: np.ndarray, triangles: np.ndarray) -> bool:
    """Does the segment o → x cross any triangle (m, 3, 3) before x? Solved as the
    linear systems o + t (x − o) = a + u (b − a) + v (c − a), independently of
    Möller–Trumbore."""
    a, b, c = triangles[:, 0], triangles[:, 1], triangles[:, 2]
    m = np.stack([np.broadcast_to(x - o, a.shape), a - b, a - c], axis=2)
    ok = np.abs(np.linalg.det(m)) >= 1e-12
    t, u, v = np.linalg.solve(m[ok], (a - o)[ok][:, :, None])[:, :, 0].T
    return bool(np.any((u >= 0) & (v >= 0) & (u + v <= 1) & (t > 1e-9) & (t < 1 - 1e-6)))


def _brute(mesh: trimesh.Trimesh, samples: SurfaceSamples) -> np.ndarray:
    positions, yaw, pitch = _photos()
    pixel = 6.4e-3 / 400 / 8e-3  # pixel pitch over focal length (rad)
    tx, ty = 3.2 / 8.0, 2.4 / 8.0
    best = np.full(len(samples.points), np.inf)
    for o, psi, theta in zip(positions, yaw, pitch):
        # The camera frame by rotations: z-yaw of (pitched x axis), image x to the right.
        rz = np.array([[np.cos(psi), -np.sin(psi), 0], [np.sin(psi), np.cos(psi), 0], [0, 0, 1]])
        ry = np.array(
            [[np.cos(theta), 0, -np.sin(theta)], [0, 1, 0], [np.sin(theta), 0, np.cos(theta)]]
        )
        forward, left, up = (rz @ ry).T
        for i, (x, n) in enumerate(zip(samples.points, samples.normals)):
            r = x - o
            depth = r @ forward
            if depth <= 0 or abs(r @ left) > depth * tx or abs(r @ up) > depth * ty:
                continue
            incidence = np.degrees(np.arccos(np.clip(-(r @ n) / np.linalg.norm(r), -1, 1)))
            if incidence > 60.0:
                continue
            gsd = np.linalg.norm(r) * pixel / np.cos(np.radians(incidence)) * 1e3
            if gsd > 12.0 or gsd >= best[i]:
                continue
            if _segment_hits(o, x, np.asarray(mesh.triangles)):
                continue
            best[i] = gsd
    return best


@pytest.mark.parametrize("max_edge", [None, 0.6])
def test_best_gsd_equals_a_brute_force_computation(max_edge: float | None) -> None:
    """On the boxes' own faces, and on the boxes split into small triangles (then the
    occluders are found through the k-d tree of :class:`Occluders`)."""
    mesh, samples = _scene()
    if max_edge is not None:
        vertices, faces = trimesh.remesh.subdivide_to_size(mesh.vertices, mesh.faces, max_edge)
        mesh = trimesh.Trimesh(vertices, faces, process=False)
        assert len(Occluders.of(np.asarray(mesh.triangles)).small) > 0.9 * len(mesh.faces)
    positions, yaw, pitch = _photos()
    frames = Frames.of(positions, yaw, pitch)
    ours = best_gsd(samples, frames, [CAMERA] * len(positions), IMAGING, np.asarray(mesh.triangles))
    theirs = _brute(mesh, samples)
    seen = np.isfinite(theirs)
    assert 0.2 < seen.mean() < 0.95  # the occluders and the limits all bite
    assert np.array_equal(np.isfinite(ours), seen)
    assert np.allclose(ours[seen], theirs[seen], rtol=1e-9)


def test_occlusion_agrees_with_trimesh_ray_casting() -> None:
    mesh, samples = _scene()
    origin = np.array([0.8, -3.5, 1.0])
    ours = occluded(origin, samples.points, np.asarray(mesh.triangles))
    d = samples.points - origin
    locations, index_ray, _ = mesh.ray.intersects_location(
        np.repeat(origin[None], len(d), axis=0), d / np.linalg.norm(d, axis=1)[:, None]
    )
    reach = np.linalg.norm(d, axis=1)
    hit_before = np.zeros(len(d), dtype=bool)
    for loc, i in zip(locations, index_ray):
        if np.linalg.norm(loc - origin) < reach[i] * (1 - 1e-6):
            hit_before[i] = True
    assert ours.any() and not ours.all()
    assert np.array_equal(ours, hit_before)


@pytest.mark.parametrize("spacing", [0.2, 0.5])
def test_surface_samples_cover_the_faces_by_area(spacing: float) -> None:
    box = trimesh.creation.box((2.0, 1.0, 1.0))
    faces = box.face_normals[:, 2] > 0.5  # the top (2 m²)
    samples = SurfaceSamples.of_faces(box, faces, spacing)
    assert samples.areas.sum() == pytest.approx(2.0)
    assert len(samples.points) == int(np.ceil(2.0 / spacing**2))
    assert np.allclose(samples.points[:, 2], 0.5) and np.allclose(samples.normals, [0, 0, 1])
