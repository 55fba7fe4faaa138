"""Exact minimum distance from many points to a mesh surface, pruned by a bounding-volume
split of the mesh (the structure clearance of :mod:`stlmission.report`).

Uses trimesh, imported inside :func:`mesh_clearance`.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from stlmission.kernel._types import FloatArray

if TYPE_CHECKING:
    import trimesh


def _leaf_boxes(mesh: trimesh.Trimesh, max_leaves: int = 256) -> tuple[FloatArray, FloatArray]:
    """Boxes of a median split of the faces: the mesh lies in their union."""
    triangles = np.asarray(mesh.triangles, dtype=float)
    centroids = triangles.mean(axis=1)
    leaf_size = max(16, math.ceil(len(triangles) / max_leaves))
    stack = [np.arange(len(triangles))]
    los, his = [], []
    while stack:
        idx = stack.pop()
        if len(idx) <= leaf_size:
            pts = triangles[idx].reshape(-1, 3)
            los.append(pts.min(axis=0))
            his.append(pts.max(axis=0))
            continue
        c = centroids[idx]
        axis = int(np.argmax(c.max(axis=0) - c.min(axis=0)))
        order = idx[np.argsort(c[:, axis], kind="stable")]
        half = len(order) // 2
        stack.extend((order[:half], order[half:]))
    return np.array(los), np.array(his)


def _lower_bounds(points: FloatArray, los: FloatArray, his: FloatArray) -> FloatArray:
    """Distance from each point to the nearest leaf box: a lower bound on mesh distance.

    Points go in chunks whose (chunk, leaves) work arrays stay in the CPU cache, and each
    operation writes into them in place: the same operations on the same numbers as the
    plain broadcast, so the same bits, about 4x faster.
    """
    out = np.empty(len(points))
    leaves = max(1, len(los))
    chunk = max(1, 32_768 // leaves)
    lo_axes = [np.ascontiguousarray(los[:, j]) for j in range(3)]
    hi_axes = [np.ascontiguousarray(his[:, j]) for j in range(3)]
    work = np.empty((chunk, len(los)))
    other = np.empty((chunk, len(los)))
    total = np.empty((chunk, len(los)))
    for start in range(0, len(points), chunk):
        p = points[start : start + chunk]
        m = len(p)
        gap, below, tot = work[:m], other[:m], total[:m]
        tot.fill(0.0)
        for j in range(3):  # per axis, to keep the temporaries two-dimensional
            col = p[:, j : j + 1]
            np.subtract(lo_axes[j], col, out=gap)
            np.subtract(col, hi_axes[j], out=below)
            np.maximum(gap, below, out=gap)
            np.maximum(gap, 0.0, out=gap)
            np.multiply(gap, gap, out=gap)
            tot += gap
        np.sqrt(tot.min(axis=1), out=out[start : start + m])
    return out


def mesh_clearance(
    mesh: trimesh.Trimesh, points: FloatArray, track_length: int | None = None
) -> tuple[float, int, int]:
    """Exact minimum distance from ``points`` (n, 3) to the surface of ``mesh``.

    Returns ``(distance, index of the closest point, number of mesh queries)``. Points
    are visited by increasing lower bound and the search stops once the next bound is
    no smaller than the best distance found, so the result is the true minimum over all
    points while :func:`trimesh.proximity.closest_point` runs on few of them.

    Lower bounds come from the leaf boxes of the mesh and, since the distance is
    1-Lipschitz, from each exact query: ``d(p) >= d(q) - |p - q|`` for the neighbours of
    a queried point ``q`` in sample order. ``track_length`` (when the points are several
    trajectories of that many samples, concatenated) keeps neighbours within one
    trajectory; the bounds hold anyway, this only keeps them tight.
    """
    import trimesh

    los, his = _leaf_boxes(mesh)
    n = len(points)
    track = track_length if track_length is not None and track_length > 0 else max(n, 1)
    # Box bounds on every 8th point only; the others inherit them through the
    # 1-Lipschitz property (lb(p) >= lb(q) - |p - q|) and get their own box bound only
    # when the inherited one cannot rule them out.
    stride = 8
    owner = np.arange(n) // stride
    coarse = np.arange(0, n, stride)
    coarse_bounds = _lower_bounds(points[coarse], los, his)
    bounds = coarse_bounds[owner] - np.linalg.norm(points - points[coarse[owner]], axis=1)
    # A first best distance from the points of least coarse bound (ties broken by index),
    # so that few points need their own box bound.
    first = coarse[np.argsort(coarse_bounds, kind="stable")[:32]]
    _, dist0, _ = trimesh.proximity.closest_point(mesh, points[first])
    dist0 = np.asarray(dist0, dtype=float)
    k0 = int(np.argmin(dist0))
    best, best_index = float(dist0[k0]), int(first[k0])
    unsure = np.flatnonzero(bounds < best)
    bounds[unsure] = _lower_bounds(points[unsure], los, his)
    done = np.zeros(n, dtype=bool)
    done[first] = True
    bounds[first] = dist0
    queries, spacing = len(first), 128
    while True:
        open_ = np.flatnonzero((bounds < best) & ~done)
        if not len(open_):
            break
        # Query a spread subset (and the lowest bound); their exact distances then
        # bound their neighbours, which the next round re-examines.
        pick = np.union1d(open_[::spacing], open_[[int(np.argmin(bounds[open_]))]])
        _, dist, _ = trimesh.proximity.closest_point(mesh, points[pick])
        dist = np.asarray(dist, dtype=float)
        queries += len(pick)
        done[pick] = True
        bounds[pick] = dist
        k = int(np.argmin(dist))
        if dist[k] < best:
            best, best_index = float(dist[k]), int(pick[k])
        _spread_bounds(points, bounds, pick, dist, track, spacing)
        spacing = max(1, spacing // 2)
    return best, best_index, queries


def _spread_bounds(
    points: FloatArray,
    bounds: FloatArray,
    pick: np.ndarray,
    dist: FloatArray,
    track: int,
    reach: int,
) -> None:
    """Raise ``bounds`` of the samples within ``reach`` of each queried ``pick`` (same
    track of ``track`` samples) to ``dist - |p - q|`` where that is larger."""
    for offset in range(-reach, reach + 1):
        if offset == 0:
            continue
        other = pick + offset
        keep = (other >= 0) & (other < len(points)) & (other // track == pick // track)
        q, o = pick[keep], other[keep]
        lower = dist[keep] - np.linalg.norm(points[o] - points[q], axis=1)
        np.maximum.at(bounds, o, lower)
