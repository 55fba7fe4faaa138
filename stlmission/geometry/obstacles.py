"""Obstacles: axis-aligned boxes that over-approximate the structure's parts.

Each part is covered by axis-aligned boxes fitted to slabs of the part: the tower in
slabs along z, each blade in slabs along its axis (an inclined blade gets a staircase),
the nacelle, hub and any other part by one box each. The box of a slab ``a <= t <= b``
(``t`` the coordinate along the slicing direction) is the exact bounding box of the
part's surface inside the slab: the vertices in the slab and the points where edges
cross its two planes. The interior of a closed part in the slab is enclosed by that
surface, so the boxes over-approximate the part (checked on every vertex), and are then
inflated by ``safety.obstacle_margin_m``.

Slab count. For a slab of length ℓ along a unit axis d, the box corners stick out from
the axis line by up to ℓ·f(d) beyond the part's own section, where

    f(d) = ½·sqrt(1 − m²),   m = min(1, |1 − 2d_x²|, |1 − 2d_y²|, |1 − 2d_z²|)

(0 for an axis-aligned part, 0.43 for a blade 30° off horizontal). The initial slab
length is ``min(part length, 8·mean radius, p/f(d))`` with ``p`` half the smallest
clearance a task allows (``standoff − half_size − margin`` for pylon targets,
``standoff − tolerance − margin`` for scans), at most 24 slabs; a part whose boxes
still conflict with a task is re-sliced twice as finely, up to 64 slabs, before the
conflict is reported. ``obstacle_volume_ratio`` is the sum of the (inflated) box
volumes over the structure volume; overlapping boxes are summed, not merged.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import trimesh

from stlmission.geometry._common import _box_text, _vec
from stlmission.geometry.structure_model import StructureModel
from stlmission.kernel.errors import InfeasibleError
from stlmission.model.mission import Mission
from stlmission.model.scene import BladeScanTask, Obstacle, PylonTask

INITIAL_MAX_SLABS = 24
MAX_SLABS = 64


@dataclass(frozen=True, eq=False)
class _Slicing:
    part: str
    mesh: trimesh.Trimesh
    direction: np.ndarray | None


def protrusion_factor(direction: np.ndarray) -> float:
    """f(d): how far, per unit slab length, a slab's box sticks out from the axis line."""
    d2 = np.asarray(direction, float) ** 2 / float(np.dot(direction, direction))
    m = min(1.0, *(abs(1 - 2 * float(x)) for x in d2))
    return 0.5 * math.sqrt(max(0.0, 1 - m * m))


def slab_boxes(
    mesh: trimesh.Trimesh, direction: np.ndarray | None, count: int
) -> list[tuple[np.ndarray, np.ndarray]]:
    """Exact bounding boxes of the surface of ``mesh`` in ``count`` equal slabs along
    ``direction`` (one box of the whole mesh when ``direction`` is None)."""
    verts = mesh.vertices
    if direction is None or count <= 1:
        return [(verts.min(axis=0), verts.max(axis=0))]
    t = verts @ direction
    t0, t1 = float(t.min()), float(t.max())
    planes = np.linspace(t0, t1, count + 1)
    lo = np.full((count, 3), np.inf)
    hi = np.full((count, 3), -np.inf)
    slab = np.clip(((t - t0) / (t1 - t0) * count).astype(int), 0, count - 1)
    np.minimum.at(lo, slab, verts)
    np.maximum.at(hi, slab, verts)
    edges = mesh.edges_unique
    ta, tb = t[edges[:, 0]], t[edges[:, 1]]
    va, vb = verts[edges[:, 0]], verts[edges[:, 1]]
    for j in range(1, count):
        tj = planes[j]
        mask = ((ta - tj) * (tb - tj) <= 0) & (ta != tb)
        if not np.any(mask):
            continue
        w = (tj - ta[mask]) / (tb[mask] - ta[mask])
        pts = va[mask] + w[:, None] * (vb[mask] - va[mask])
        for k in (j - 1, j):
            lo[k] = np.minimum(lo[k], pts.min(axis=0))
            hi[k] = np.maximum(hi[k], pts.max(axis=0))
    return [(lo[k], hi[k]) for k in range(count) if np.all(lo[k] <= hi[k])]


def _initial_count(mesh: trimesh.Trimesh, direction: np.ndarray, budget: float) -> int:
    t = mesh.vertices @ direction
    length = float(t.max() - t.min())
    if length <= 0:
        return 1
    mean_radius = float(mesh.area) / (2 * math.pi * length)
    ell = min(length, 8 * mean_radius) if mean_radius > 0 else length
    f = protrusion_factor(direction)
    if f > 1e-9:
        ell = min(ell, budget / f)
    return int(min(INITIAL_MAX_SLABS, max(1, math.ceil(length / ell - 1e-9))))


def _segment_box_distance(
    p0: np.ndarray, p1: np.ndarray, lo: np.ndarray, hi: np.ndarray
) -> np.ndarray:
    """Distance from each segment ``p0[i]``–``p1[i]`` (rows, shape (S, 3)) to each box
    (rows of ``lo``/``hi``): an (S, B) array.

    The distance to a convex set along a segment is convex in the segment parameter, so
    a ternary search per segment and box (vectorised over both) finds the minimum.
    """
    start = p0[:, None, :]
    step = (p1 - p0)[:, None, :]

    def dist(t: np.ndarray) -> np.ndarray:
        p = start + t[..., None] * step
        gap = np.maximum(np.maximum(lo - p, p - hi), 0.0)
        return np.asarray(np.linalg.norm(gap, axis=-1))

    a = np.zeros((len(p0), len(lo)))
    b = np.ones((len(p0), len(lo)))
    for _ in range(80):
        m1, m2 = a + (b - a) / 3, b - (b - a) / 3
        left = dist(m1) <= dist(m2)
        b = np.where(left, m2, b)
        a = np.where(left, a, m1)
    return np.minimum(dist(0.5 * (a + b)), np.minimum(dist(a * 0), dist(a * 0 + 1)))


def fit_obstacles(
    mission: Mission,
    model: StructureModel,
    pylons: tuple[PylonTask, ...],
    scans: tuple[BladeScanTask, ...],
    budget: float,
) -> tuple[Obstacle, ...]:
    """The inflated obstacle boxes of every part, sliced until no task region meets one.

    ``budget`` is half the smallest clearance a task allows (it sets the first slab
    length, see the module docstring). Raises :class:`InfeasibleError` with the first
    conflict that finer slabs cannot remove.
    """
    margin = mission.safety.obstacle_margin_m
    slicings: list[_Slicing] = []
    blade_dirs = {f"blade_{b.number}": b.direction for b in model.blades}
    for name, mesh in model.parts.items():
        direction = np.array([0.0, 0.0, 1.0]) if name == "tower" else blade_dirs.get(name)
        slicings.append(_Slicing(name, mesh, direction))
    counts = {
        s.part: 1 if s.direction is None else _initial_count(s.mesh, s.direction, budget)
        for s in slicings
    }
    while True:
        boxes: list[tuple[str, str, np.ndarray, np.ndarray]] = []
        for s in slicings:
            fitted = slab_boxes(s.mesh, s.direction, counts[s.part])
            _check_cover(s, fitted)
            for k, (lo, hi) in enumerate(fitted):
                boxes.append((f"{s.part}_{k + 1}", s.part, lo - margin, hi + margin))
        conflicts = _conflicts(mission, pylons, scans, boxes)
        refinable = {boxes[j][1] for _, j, _ in conflicts if counts[boxes[j][1]] < MAX_SLABS} & {
            s.part for s in slicings if s.direction is not None
        }
        if not conflicts:
            break
        if not refinable:
            raise InfeasibleError(conflicts[0][2])
        for part in refinable:
            counts[part] = min(MAX_SLABS, 2 * counts[part])
    return tuple(Obstacle(n, p, _vec(lo), _vec(hi)) for n, p, lo, hi in boxes)


def _check_cover(slicing: _Slicing, boxes: list[tuple[np.ndarray, np.ndarray]]) -> None:
    """Every vertex of the part must lie in one of its (un-inflated) boxes."""
    verts = slicing.mesh.vertices
    lo = np.array([b[0] for b in boxes])
    hi = np.array([b[1] for b in boxes])
    scale = 1e-9 * max(1.0, float(np.abs(verts).max()))
    inside = np.all(
        (verts[:, None, :] >= lo[None] - scale) & (verts[:, None, :] <= hi[None] + scale), axis=2
    )
    if not np.all(inside.any(axis=1)):
        raise RuntimeError(f"obstacle boxes of {slicing.part} do not cover its mesh")


def _conflicts(
    mission: Mission,
    pylons: tuple[PylonTask, ...],
    scans: tuple[BladeScanTask, ...],
    boxes: list[tuple[str, str, np.ndarray, np.ndarray]],
) -> list[tuple[str, int, str]]:
    """(task, box index, message) for each task region that meets an obstacle box."""
    if not boxes:
        return []
    lo = np.array([b[2] for b in boxes])
    hi = np.array([b[3] for b in boxes])
    margin = mission.safety.obstacle_margin_m
    found = []
    for i, t in enumerate(pylons):
        tlo, thi = np.array(t.lo), np.array(t.hi)
        hit = np.all((tlo < hi) & (lo < thi), axis=1)
        for j in np.flatnonzero(hit):
            found.append(
                (
                    t.name,
                    int(j),
                    f"tasks.pylon.targets[{i}] ({t.name}): the target box "
                    f"{_box_text(t.lo, t.hi)} meets obstacle {boxes[j][0]} (the {boxes[j][1]} "
                    f"inflated by safety.obstacle_margin_m = {margin:g} m); increase "
                    "tasks.pylon.standoff_m or move the target",
                )
            )
    paths = [np.array(s.path_m) if s.path_m else np.array([s.start_m, s.end_m]) for s in scans]
    # Every scan's segments in one vectorised search; each scan's rows are then reduced.
    ends = np.cumsum([len(points) - 1 for points in paths])
    dists = (
        _segment_box_distance(
            np.concatenate([points[:-1] for points in paths]),
            np.concatenate([points[1:] for points in paths]),
            lo,
            hi,
        )
        if paths
        else np.zeros((0, len(lo)))
    )
    for i, s in enumerate(scans):
        d = np.min(dists[ends[i] - (len(paths[i]) - 1) : ends[i]], axis=0)
        for j in np.flatnonzero(d < s.tube_radius()):
            found.append(
                (
                    s.name,
                    int(j),
                    f"tasks.blades.scans[{i}] ({s.name}): the scan path passes {d[j]:.3g} m from "
                    f"obstacle {boxes[j][0]} (the {boxes[j][1]} inflated by "
                    f"safety.obstacle_margin_m = {margin:g} m), closer than its tube radius "
                    f"{s.tube_radius():.3g} m (tasks.blades.tolerance_m = {s.tolerance_m:g} "
                    "less the path's deviation)",
                )
            )
    return found
