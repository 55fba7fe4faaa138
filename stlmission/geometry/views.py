"""Standoff is not clearance: the parts near a task other than the inspected one.

The standoff of a pylon target or a blade scan is the imaging distance to the part it
inspects (the tower, or the scanned blade), and is measured to that part only. Every
other part must

* keep ``safety.obstacle_margin_m`` from everywhere the drone may be during the task
  (the target box, or the tube of radius ``tolerance_m`` around the scan path), else the
  task is refused (:class:`~stlmission.kernel.errors.InfeasibleError`) naming the part, the
  distance and the shortfall;
* leave the line of sight free: the segment from the target centre (each scan path
  station) to the nearest point of the inspected surface must not cross another part,
  else the task is refused (a view through another part images that part, not the
  inspected one: a plan of it would be useless, so it is not a warning).

A part nearer than the standoff that keeps both is a warning (:attr:`Clearances.warnings`),
stored in the scene and printed by ``targets``: neither refused nor silently ignored.

Distances are measured on the part meshes (:func:`~stlmission.geometry.proximity.
surface_distance`) at sample points of the drone's region: every point of the region
lies within ``slack`` of a sample, so the smallest sampled distance less ``slack`` is a
lower bound of the region's distance to the part (a surface distance is 1-Lipschitz);
near the margin the samples are refined (a target box down to 33³ points).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np

from stlmission.geometry.proximity import surface_distance
from stlmission.geometry.structure_model import StructureModel
from stlmission.kernel._types import FloatArray


@dataclass(frozen=True)
class PartDistance:
    """The nearest approach of a task's region to one part: ``lower_m`` is a sound lower
    bound of the distance, ``sampled_m`` the smallest distance at the samples (an upper
    bound), ``point`` the sample where it is attained."""

    part: str
    lower_m: float
    sampled_m: float
    point: tuple[float, float, float]


def _inside(mesh: object, points: FloatArray) -> np.ndarray:
    import trimesh

    assert isinstance(mesh, trimesh.Trimesh)
    if not mesh.is_watertight:
        return np.zeros(len(points), dtype=bool)
    result: np.ndarray = mesh.contains(points)
    return result


def nearest_other_part(
    model: StructureModel, points: FloatArray, slack: float, exclude: str
) -> PartDistance | None:
    """The part other than ``exclude`` nearest to the region sampled by ``points``
    (every region point within ``slack`` of one); ``None`` for a one-part structure. A
    sample inside a closed part gives a distance of 0."""
    best: PartDistance | None = None
    for name, mesh in model.parts.items():
        if name == exclude:
            continue
        d = surface_distance(mesh, points)
        d = np.where(_inside(mesh, points), 0.0, d)
        k = int(np.argmin(d))
        found = PartDistance(name, float(d[k]) - slack, float(d[k]), _vec(points[k]))
        if best is None or found.lower_m < best.lower_m:
            best = found
    return best


def box_samples(lo: FloatArray, hi: FloatArray, per_axis: int) -> tuple[FloatArray, float]:
    """A ``per_axis``³ grid filling the box, and how far a box point can be from it."""
    axes = [np.linspace(a, b, per_axis) for a, b in zip(lo, hi)]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    step = (np.asarray(hi) - np.asarray(lo)) / (per_axis - 1)
    return grid, 0.5 * float(np.linalg.norm(step))


def box_clearance(
    model: StructureModel, lo: FloatArray, hi: FloatArray, exclude: str, margin: float
) -> PartDistance | None:
    """:func:`nearest_other_part` of the box ``lo``–``hi``, refined (5³ up to 33³
    samples) while the bound is below ``margin`` but the samples are not."""
    found = None
    for per_axis in (5, 9, 17, 33):
        points, slack = box_samples(lo, hi, per_axis)
        found = nearest_other_part(model, points, slack, exclude)
        if found is None or found.lower_m >= margin or found.sampled_m < margin:
            break
    return found


def path_samples(points: FloatArray, spacing: float) -> tuple[FloatArray, float]:
    """Points along the polyline ``points`` at most ``spacing`` apart, and how far a
    polyline point can be from them."""
    out = [points[:1]]
    gap = 0.0
    for a, b in itertools.pairwise(points):
        length = float(np.linalg.norm(b - a))
        count = max(1, math.ceil(length / spacing))
        w = np.linspace(0.0, 1.0, count + 1)[1:, None]
        out.append(a + w * (b - a))
        gap = max(gap, length / count)
    return np.concatenate(out), 0.5 * gap


def blocked_view(
    model: StructureModel, origins: FloatArray, targets: FloatArray, exclude: str
) -> tuple[str, int, float] | None:
    """The first part other than ``exclude`` crossed by a segment ``origins[i]`` →
    ``targets[i]``: (part, i, distance from the origin), or ``None`` if every view is
    free."""
    origins = np.asarray(origins, dtype=float)
    rays = np.asarray(targets, dtype=float) - origins
    lengths = np.linalg.norm(rays, axis=1)
    directions = rays / np.maximum(lengths, 1e-12)[:, None]
    first: tuple[str, int, float] | None = None
    for name, mesh in model.parts.items():
        if name == exclude:
            continue
        hits, index, _ = mesh.ray.intersects_location(origins, directions, multiple_hits=False)
        for hit, i in zip(hits, index):
            along = float(np.linalg.norm(hit - origins[i]))
            if along < lengths[i] - 1e-6 and (first is None or (i, along) < first[1:]):
                first = (name, int(i), along)
    return first


def _vec(p: FloatArray) -> tuple[float, float, float]:
    return (float(p[0]), float(p[1]), float(p[2]))
