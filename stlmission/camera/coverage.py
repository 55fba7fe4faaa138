r"""Image coverage measured on the structure: which surface each task's photos resolve.

For every task, the inspected surface is sampled by the triangles of the real structure
mesh, split until no edge is longer than :data:`SAMPLE_EDGE_FRACTION` of the task's
standoff (a parametric turbine's faces run the blade's length), each represented by its
centroid, normal and area:

* a **blade side**: the blade's faces whose centroid's span coordinate lies in the span
  window and whose normal is nearest to this side's outward normal among the four sides'
  (:func:`stlmission.geometry.turbine.side_normal`): the four sides partition the blade;
* a **pylon target**: the tower's faces within ``imaging.patch_radius_m`` of the target's
  surface point (``surface_m``) facing it.

A sample is *seen* by a photo (any photo of the flight, of any task) when, with the
camera at o and the view ray :math:`r = x - o` of range :math:`D = \lVert r\rVert`:

* it lies in the image: :math:`|r\cdot e_x| \le (r\cdot c)\tan(\mathrm{fov}_h/2)` and
  :math:`|r\cdot e_y| \le (r\cdot c)\tan(\mathrm{fov}_v/2)` (axis c, image axes
  :math:`e_x` horizontal, :math:`e_y = e_x \times c`);
* its incidence :math:`i = \angle(-r, n)` is at most ``max_incidence_deg``;
* its ground sampling distance :math:`D\,\beta / \cos i` (β the pixel's angle,
  :attr:`~stlmission.model.mission.Camera.pixel_angle_rad`) is at most ``max_gsd_mm``;
* no triangle of the whole structure mesh (every part, the inspected one included)
  crosses the segment from o to x short of x (Möller–Trumbore on the candidates that
  project into the photo, :func:`occluded`).

The *covered fraction* of a task is the area of its seen samples over its area; each
sample's *best GSD* is the smallest among the photos that see it. A photo's pose is
(position, yaw, gimbal pitch): the plan's (``plan.photos``), or the flown one
(:func:`flown_photos`).
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

from stlmission.camera.photos import footprint_short_side_m
from stlmission.kernel._types import FloatArray
from stlmission.kernel.artefacts.codec import JsonCodec, meta

BoolArray = npt.NDArray[np.bool_]
#: Spacing of the surface samples, as a fraction of the task's standoff.
SAMPLE_SPACING_FRACTION = 0.03
#: (target, triangle) pairs evaluated at once by the occlusion test (bounds its memory).
_CHUNK = 200_000
#: Image cells per side of the occlusion test's bins (:func:`occluded_in_view`).
_GRID = 64
#: A triangle over more cells than this is tested against every target of the photo.
_BIG_CELLS = 64
#: A triangle larger than this many times the median (centroid-to-vertex distance) is
#: a candidate occluder of every photo (:class:`Occluders`).
_LARGE_FACTOR = 4.0
#: A hit closer to the target than this fraction of the range is the target itself.
_SELF_HIT = 1e-6


@dataclass(frozen=True, eq=False)
class SurfaceSamples:
    """Sample points of a surface: centroids (n, 3), unit normals (n, 3), areas (n,)."""

    points: FloatArray
    normals: FloatArray
    areas: FloatArray

    @classmethod
    def of_faces(cls, mesh: Any, faces: Any, spacing_m: float) -> SurfaceSamples:
        """About one point per ``spacing_m``² of the ``faces`` of ``mesh``, uniformly by
        area (seeded: the same every time), each standing for an equal share of the
        area."""
        import trimesh

        sub = mesh.submesh([np.flatnonzero(faces)], append=True)
        if len(sub.faces) == 0:
            return cls(np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0))
        area = float(sub.area)
        count = max(1, math.ceil(area / spacing_m**2))
        points, index = trimesh.sample.sample_surface(sub, count, seed=0)
        return cls(np.asarray(points), sub.face_normals[index], np.full(count, area / count))

    def select(self, keep: Any) -> SurfaceSamples:
        return SurfaceSamples(self.points[keep], self.normals[keep], self.areas[keep])


@dataclass(frozen=True, eq=False)
class TaskCoverage(JsonCodec):
    """How much of one task's surface the photos resolve (module docstring).

    ``best_gsd_mm`` per sample (inf where unseen) and the samples are kept for figures,
    not written: report.json carries the summary.
    """

    task: str
    kind: str
    drone: str
    photos: int
    samples: int
    area_m2: float
    covered_fraction: float
    median_gsd_mm: float | None
    worst_gsd_mm: float | None
    required_gsd_mm: float
    required_fraction: float
    min_forward_overlap: float | None
    surface: SurfaceSamples = field(metadata=meta(skip=True), repr=False)
    best_gsd_mm: FloatArray = field(metadata=meta(skip=True), repr=False)

    #: Written after the fields, ignored on reading.
    __json_derived__ = ("passed",)

    @property
    def passed(self) -> bool:
        """At least ``min_coverage`` of the surface seen as required."""
        return self.covered_fraction >= self.required_fraction

    def row(self) -> str:
        overlap = "-" if self.min_forward_overlap is None else f"{self.min_forward_overlap:.2f}"
        gsd = "-" if self.median_gsd_mm is None else f"{self.median_gsd_mm:.2f}"
        return (
            f"{self.task:<18} {self.drone:<5} {100 * self.covered_fraction:6.1f} % of "
            f"{self.area_m2:8.2f} m²  median GSD {gsd} mm/px (≤ {self.required_gsd_mm:g})  "
            f"{self.photos:3d} photos  min overlap {overlap}"
        )


@dataclass(frozen=True, eq=False)
class Frames:
    """Camera frames of k photos: origins, optical axes and image axes, (k, 3) each."""

    origin: FloatArray
    axis: FloatArray
    right: FloatArray
    up: FloatArray

    @classmethod
    def of(cls, positions: FloatArray, yaw: FloatArray, pitch: FloatArray) -> Frames:
        """Frames from positions (k, 3), yaw and gimbal pitch (k,), no roll."""
        cp = np.cos(pitch)
        axis = np.column_stack([cp * np.cos(yaw), cp * np.sin(yaw), np.sin(pitch)])
        right = np.column_stack([np.sin(yaw), -np.cos(yaw), np.zeros_like(yaw)])
        return cls(np.asarray(positions, dtype=float), axis, right, np.cross(right, axis))


def occluded(origin: FloatArray, targets: FloatArray, triangles: FloatArray) -> BoolArray:
    """Whether a triangle (m, 3, 3) crosses the segment from ``origin`` (3,) to each
    target (n, 3) strictly before the target (Möller–Trumbore, either face)."""
    pairs = np.repeat(np.arange(len(targets)), len(triangles))
    tris = np.tile(np.arange(len(triangles)), len(targets))
    return _any_hit(origin, targets, triangles, pairs, tris)


def _any_hit(
    origin: FloatArray, targets: FloatArray, triangles: FloatArray, pairs: Any, tris: Any
) -> BoolArray:
    """Möller–Trumbore on (target, triangle) index pairs; per target, any hit before it."""
    out = np.zeros(len(targets), dtype=bool)
    for lo in range(0, len(pairs), _CHUNK):
        i, j = pairs[lo : lo + _CHUNK], tris[lo : lo + _CHUNK]
        a = triangles[j, 0]
        e1, e2 = triangles[j, 1] - a, triangles[j, 2] - a
        d = targets[i] - origin  # t = 1 at the target
        p = np.cross(d, e2)
        det = np.einsum("ij,ij->i", e1, p)
        ok = np.abs(det) > 1e-12
        inv = 1.0 / np.where(ok, det, 1.0)
        s = origin - a
        u = np.einsum("ij,ij->i", s, p) * inv
        q = np.cross(s, e1)
        v = np.einsum("ij,ij->i", d, q) * inv
        t = np.einsum("ij,ij->i", e2, q) * inv
        hit = ok & (u >= 0) & (v >= 0) & (u + v <= 1) & (t > 1e-9) & (t < 1 - _SELF_HIT)
        out[np.unique(i[hit])] = True
    return out


def occluded_in_view(
    frames: Frames, k: int, tan: Any, targets: FloatArray, triangles: FloatArray
) -> BoolArray:
    """:func:`occluded` for targets in photo k's image, testing each target only against
    the triangles whose projected bounding box covers its image cell.

    Exact: the segment from the camera centre to a target projects to the target's
    image point, so a triangle in front of the camera that crosses it covers that point.
    A triangle over more than :data:`_BIG_CELLS` cells, or reaching behind the camera's
    plane (it projects nowhere), is tested against every target.
    """
    if len(targets) == 0:
        return np.zeros(0, dtype=bool)
    grid = _GRID
    rel = triangles - frames.origin[k]
    depth = rel @ frames.axis[k]
    front = np.flatnonzero((depth > 1e-6).all(axis=1))
    rel, depth = rel[front], depth[front]
    xs = (rel @ frames.right[k]) / depth
    ys = (rel @ frames.up[k]) / depth

    def cell(x: FloatArray, half: float) -> Any:
        return np.clip(np.floor((x + half) / (2 * half) * grid), 0, grid - 1).astype(np.int64)

    cx0, cx1 = cell(xs.min(axis=1), tan[0]), cell(xs.max(axis=1), tan[0])
    cy0, cy1 = cell(ys.min(axis=1), tan[1]), cell(ys.max(axis=1), tan[1])
    w, h = cx1 - cx0 + 1, cy1 - cy0 + 1
    # A triangle over many cells (or reaching behind the camera's plane, where it
    # projects nowhere) is tested against every target instead.
    small = w * h <= _BIG_CELLS
    behind = np.setdiff1d(np.arange(len(triangles)), front[small])
    front, cx0, cy0, w, h = front[small], cx0[small], cy0[small], w[small], h[small]
    count = w * h
    tri = np.repeat(np.arange(len(front)), count)
    local = np.arange(tri.size) - np.repeat(np.cumsum(count) - count, count)
    cells = (cy0[tri] + local // w[tri]) * grid + cx0[tri] + local % w[tri]
    order = np.argsort(cells, kind="stable")
    cells, tri = cells[order], front[tri[order]]
    r = targets - frames.origin[k]
    tdepth = r @ frames.axis[k]
    target_cell = cell((r @ frames.up[k]) / tdepth, tan[1]) * grid + cell(
        (r @ frames.right[k]) / tdepth, tan[0]
    )
    first = np.searchsorted(cells, target_cell, side="left")
    n = np.searchsorted(cells, target_cell, side="right") - first
    pairs = np.repeat(np.arange(len(targets)), n)
    offsets = np.arange(pairs.size) - np.repeat(np.cumsum(n) - n, n)
    binned = tri[first[pairs] + offsets]
    pairs = np.concatenate([pairs, np.repeat(np.arange(len(targets)), len(behind))])
    binned = np.concatenate([binned, np.tile(behind, len(targets))])
    return _any_hit(frames.origin[k], targets, triangles, pairs, binned)


@dataclass(frozen=True, eq=False)
class Occluders:
    """The structure's triangles (m, 3, 3), indexed to find those near a camera fast: a
    k-d tree of the centroids of the small ones (centroid-to-vertex distance at most
    ``radius``), and the few large ones (a tower's long faces), always candidates."""

    triangles: FloatArray
    tree: Any
    small: Any
    large: Any
    radius: float

    @classmethod
    def of(cls, triangles: FloatArray) -> Occluders:
        from scipy.spatial import cKDTree

        tri = np.asarray(triangles, dtype=float).reshape(-1, 3, 3)
        centroids = tri.mean(axis=1)
        size = np.linalg.norm(tri - centroids[:, None], axis=2).max(axis=1)
        radius = _LARGE_FACTOR * float(np.median(size)) if len(tri) else 0.0
        small = np.flatnonzero(size <= radius)
        large = np.flatnonzero(size > radius)
        return cls(tri, cKDTree(centroids[small]), small, large, radius)

    def near(self, origin: FloatArray, reach: float) -> Any:
        """Indices of every triangle with a point within ``reach`` of ``origin`` (and
        some more): the small ones whose centroid is within ``reach`` + ``radius``, and
        every large one."""
        found = np.asarray(self.tree.query_ball_point(origin, reach + self.radius), dtype=int)
        return np.union1d(self.small[found], self.large)


def _candidates(frames: Frames, k: int, occluders: Occluders, reach: float, tan: Any) -> Any:
    """Indices of the triangles that may lie between photo k's camera and its image
    within ``reach`` metres: within ``reach`` of the camera (a segment from the camera to
    a target at most ``reach`` away stays within that ball), a vertex in front, nearer
    than ``reach``, and the projected box overlapping the image (or the triangle
    reaching behind the camera's plane)."""
    close = occluders.near(frames.origin[k], reach)
    triangles = occluders.triangles[close]
    rel = triangles - frames.origin[k]
    depth = rel @ frames.axis[k]
    ahead = (depth > 1e-6).any(axis=1) & (depth.min(axis=1) < reach)
    straddles = (depth <= 1e-6).any(axis=1)
    safe = np.maximum(depth, 1e-6)
    xs, ys = (rel @ frames.right[k]) / safe, (rel @ frames.up[k]) / safe
    inside = (
        (xs.max(axis=1) >= -tan[0])
        & (xs.min(axis=1) <= tan[0])
        & (ys.max(axis=1) >= -tan[1])
        & (ys.min(axis=1) <= tan[1])
    )
    return close[ahead & (inside | straddles)]


def _photo_gsd(
    surface: SurfaceSamples, frames: Frames, k: int, camera: Any, imaging: Any
) -> FloatArray:
    """GSD (mm/px) of every sample in photo k's image within the incidence and GSD
    limits, before occlusion (inf elsewhere)."""
    tan = camera.half_fov_tan
    r = surface.points - frames.origin[k]
    rng = np.linalg.norm(r, axis=1)
    depth = r @ frames.axis[k]
    cos_inc = -np.einsum("ij,ij->i", r, surface.normals) / np.maximum(rng, 1e-12)
    with np.errstate(divide="ignore", invalid="ignore"):
        gsd = rng * camera.pixel_angle_rad / cos_inc * 1e3
    ok = (
        (depth > 0)
        & (np.abs(r @ frames.right[k]) <= depth * tan[0])
        & (np.abs(r @ frames.up[k]) <= depth * tan[1])
        & (cos_inc >= np.cos(np.radians(imaging.max_incidence_deg)))
        & (gsd <= imaging.max_gsd_mm)
    )
    return np.where(ok, gsd, np.inf)


def best_gsd(
    surface: SurfaceSamples,
    frames: Frames,
    cameras: list[Any],
    imaging: Any,
    triangles: FloatArray | Occluders,
) -> FloatArray:
    """Best GSD (mm/px) of every sample over the photos that see it (inf: unseen);
    ``triangles``: the structure's (m, 3, 3), or their :class:`Occluders`.

    Each sample tries its photos from the best GSD down, and stops at the first that no
    triangle hides it from: one occlusion ray per sample when nothing is in the way.
    """
    n = len(surface.points)
    best = np.full(n, np.inf)
    if n == 0:
        return best
    occluders = triangles if isinstance(triangles, Occluders) else Occluders.of(triangles)
    low, high = surface.points.min(axis=0), surface.points.max(axis=0)
    near_box = np.linalg.norm(
        np.maximum(np.maximum(low - frames.origin, frames.origin - high), 0), axis=1
    )
    reach = np.array([imaging.max_gsd_mm * 1e-3 / c.pixel_angle_rad for c in cameras])
    photos = np.flatnonzero(near_box <= reach)  # photos that can resolve some sample
    if photos.size == 0:
        return best
    gsd = np.column_stack(
        [_photo_gsd(surface, frames, int(k), cameras[int(k)], imaging) for k in photos]
    )
    order = np.argsort(gsd, axis=1, kind="stable")
    pending = np.flatnonzero(np.isfinite(gsd.min(axis=1)))
    for rank in range(photos.size):
        if pending.size == 0:
            break
        column = order[pending, rank]
        value = gsd[pending, column]
        live = np.isfinite(value)
        pending, column, value = pending[live], column[live], value[live]
        seen = np.zeros(pending.size, dtype=bool)
        for j in np.unique(column):
            k = int(photos[j])
            mine = np.flatnonzero(column == j)
            tan = cameras[k].half_fov_tan
            targets = surface.points[pending[mine]]
            far = float(np.linalg.norm(targets - frames.origin[k], axis=1).max())
            near = occluders.triangles[_candidates(frames, k, occluders, far, tan)]
            seen[mine] = ~occluded_in_view(frames, k, tan, targets, near)
        best[pending[seen]] = value[seen]
        pending = pending[~seen]
    return best


def scan_surface(model: Any, scan: Any, spacing_m: float) -> SurfaceSamples:
    """The samples of one blade side (module docstring)."""
    from stlmission.geometry.turbine import side_normal

    blade = model.blades[scan.blade - 1]
    mesh = blade.mesh
    s0, s1 = scan.span_window()
    sides = ("leading", "trailing", "pressure", "suction")
    normals = np.array(
        [side_normal(model.rotor_axis, blade.direction, s, model.rotation) for s in sides]
    )
    nearest = np.argmax(mesh.face_normals @ normals.T, axis=1)
    # Faces across the window's ends are sampled whole, then their samples clipped.
    lo, hi = (mesh.triangles - blade.root) @ blade.direction, None
    hi = lo.max(axis=1)
    lo = lo.min(axis=1)
    keep = (hi >= s0) & (lo <= s1) & (nearest == sides.index(scan.side))
    surface = SurfaceSamples.of_faces(mesh, keep, spacing_m)
    along = (surface.points - blade.root) @ blade.direction
    return surface.select((along >= s0) & (along <= s1))


def pylon_surface(model: Any, task: Any, radius_m: float, spacing_m: float) -> SurfaceSamples:
    """The samples of a pylon target's patch (module docstring)."""
    from trimesh.triangles import closest_point

    mesh = model.tower.mesh
    centre = np.asarray(task.surface_m, dtype=float)
    outward = centre - np.array([*model.tower.axis_xy, centre[2]])
    outward /= np.linalg.norm(outward)
    nearest = closest_point(mesh.triangles, np.repeat(centre[None], len(mesh.faces), axis=0))
    reach = np.linalg.norm(nearest - centre, axis=1) <= radius_m
    surface = SurfaceSamples.of_faces(mesh, reach, spacing_m)
    near = np.linalg.norm(surface.points - centre, axis=1) <= radius_m
    return surface.select(near & (surface.normals @ outward > 0))


def forward_overlap(scan: Any, photos: list[Any], camera: Any) -> float | None:
    """The smallest overlap of successive photos of a sweep along the span: one minus
    their span advance over the footprint's shorter side at the closest range
    (:func:`stlmission.camera.photos.footprint_short_side_m`)."""
    if len(photos) < 2:
        return None
    path = scan.path()
    sigma = (np.array([p.position_m for p in photos]) - path.origin) @ np.array(path.direction)
    footprint = footprint_short_side_m(camera, scan.standoff_m - scan.tolerance_m)
    return float(1.0 - np.abs(np.diff(sigma)).max() / footprint)


def task_coverage(
    plan: Any, model: Any, photos: Iterable[Any], occluders: Occluders | None = None
) -> tuple[TaskCoverage, ...]:
    """The coverage of every task of ``plan`` by ``photos`` on the structure ``model``
    (:class:`~stlmission.geometry.structure_model.StructureModel`), in the scene's
    task order; ``occluders``: the model mesh's, indexed (built if not given)."""
    photos = tuple(photos)
    scene, mission = plan.scene, plan.scene.mission
    if not photos:
        return ()
    if occluders is None:
        occluders = Occluders.of(np.asarray(model.mesh.triangles))
    frames = Frames.of(
        np.array([p.position_m for p in photos]),
        np.array([p.yaw_rad for p in photos]),
        np.array([p.gimbal_pitch_rad for p in photos]),
    )
    cameras = [mission.camera_of(p.drone) for p in photos]
    windows = {w.task: w for w in plan.windows}
    out = []
    for task in (*scene.pylons, *scene.scans):
        w = windows.get(task.name)
        if w is None:
            continue
        imaging = mission.imaging_of(task.name)
        spacing = SAMPLE_SPACING_FRACTION * task.standoff_m
        is_scan = hasattr(task, "blade")
        if is_scan:
            surface = scan_surface(model, task, spacing)
        else:
            surface = pylon_surface(model, task, imaging.patch_radius_m, spacing)
        best = best_gsd(surface, frames, cameras, imaging, occluders)
        seen = np.isfinite(best)
        own = [p for p in photos if p.task == task.name]
        area = float(surface.areas.sum())
        overlap = forward_overlap(task, own, mission.camera_of(w.drone)) if is_scan else None
        out.append(
            TaskCoverage(
                task=task.name,
                kind="scan" if is_scan else "pylon",
                drone=w.drone,
                photos=len(own),
                samples=len(best),
                area_m2=area,
                covered_fraction=float(surface.areas[seen].sum() / area) if area > 0 else 0.0,
                median_gsd_mm=float(np.median(best[seen])) if seen.any() else None,
                worst_gsd_mm=float(best[seen].max()) if seen.any() else None,
                required_gsd_mm=imaging.max_gsd_mm,
                required_fraction=imaging.min_coverage,
                min_forward_overlap=overlap,
                surface=surface,
                best_gsd_mm=best,
            )
        )
    return tuple(out)


def plan_coverage(plan: Any, photos: Iterable[Any] | None = None) -> tuple[TaskCoverage, ...]:
    """:func:`task_coverage` of ``plan`` on its own structure (rebuilt, or the mesh file
    reloaded and checked against the scene's sha256), by ``photos`` (the plan's by
    default).

    Raises
    ------
    GeometryError
        The structure's mesh file is missing or changed.
    """
    from stlmission.geometry.structure import scene_structure

    chosen = plan.photos if photos is None else tuple(photos)
    if not chosen:
        return ()
    return task_coverage(plan, scene_structure(plan.scene), chosen)
