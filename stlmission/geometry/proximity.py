"""Distance from points to a mesh surface: trimesh's answer, with far fewer candidate faces.

:func:`trimesh.proximity.closest_point` tries, for each point, every face whose bounding
box meets the cube around the point of half-size the distance to the nearest vertex. At a
scan's 15 m standoff that cube holds most of a blade: ~2,300 faces per point on the IEA
15-MW mesh, of which ~100 can be the closest. :func:`surface_distance` first measures the
faces around the nearest vertex, which bounds the distance by ``U`` (at most the vertex
distance), then tries only the faces whose bounding box is within ``U`` (plus a margin) of
the point: every face trimesh's answer can come from, in the order trimesh lists them.
Each tried face's closest point is trimesh's own (:func:`trimesh.triangles.closest_point`)
and the choice among the two best is trimesh's rule, so the distances are trimesh's; a
test compares them bit for bit, and the shipped missions' targets are unchanged.
"""

from __future__ import annotations

import weakref
from typing import TYPE_CHECKING, Any

import numpy as np

from stlmission.kernel._types import FloatArray

if TYPE_CHECKING:
    import trimesh

#: Absolute slack (m) on the distance bound, far above its round-off and trimesh's merge
#: tolerance (1e-8 on squared distances).
_SLACK = 1e-6

#: Per mesh (by identity; meshes are not changed once built): a weak reference and the
#: vertex KD-tree, vertex index map and face bounding boxes.
_CACHE: dict[int, tuple[weakref.ref[Any], dict[str, Any]]] = {}


def _mesh_data(mesh: trimesh.Trimesh) -> dict[str, Any]:
    entry = _CACHE.get(id(mesh))
    if entry is not None and entry[0]() is mesh:
        return entry[1]
    from scipy.spatial import cKDTree

    for gone in [k for k, (ref, _) in _CACHE.items() if ref() is None]:
        del _CACHE[gone]
    referenced = np.flatnonzero(mesh.referenced_vertices)
    triangles = mesh.triangles.view(np.ndarray)
    data = {
        "kdtree": cKDTree(mesh.vertices[referenced]),
        "referenced": referenced,
        "vertex_faces": _vertex_faces(np.asarray(mesh.faces), len(mesh.vertices)),
        "triangles": triangles,
        "lo": triangles.min(axis=1),
        "hi": triangles.max(axis=1),
    }
    _CACHE[id(mesh)] = (weakref.ref(mesh), data)
    return data


def _vertex_faces(faces: np.ndarray, vertices: int) -> np.ndarray:
    """The faces around each vertex, (vertices, most faces at one vertex), ``-1`` padded
    (trimesh's ``vertex_faces`` holds the same sets, and takes ~10x longer)."""
    corner_vertex = faces.ravel()
    order = np.argsort(corner_vertex, kind="stable")
    degree = np.bincount(corner_vertex, minlength=vertices)
    out = np.full((vertices, max(1, int(degree.max(initial=0)))), -1, dtype=np.int64)
    start = np.concatenate([[0], np.cumsum(degree)[:-1]])
    sorted_vertex = corner_vertex[order]
    slot = np.arange(len(order)) - start[sorted_vertex]
    out[sorted_vertex, slot] = order // 3
    return out


def _squared_distances(
    triangles: FloatArray, faces: np.ndarray, points: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Closest points on ``triangles[faces]`` to ``points`` (pairwise) and the squared
    distances, as trimesh computes them."""
    from trimesh.triangles import closest_point as corresponding
    from trimesh.util import diagonal_dot

    close = corresponding(triangles[faces], points)
    vector = points - close
    return close, diagonal_dot(vector, vector)


def surface_distance(mesh: trimesh.Trimesh, points: FloatArray) -> FloatArray:
    """``trimesh.proximity.closest_point(mesh, points)[1]``: the distance from each of
    ``points`` (n, 3) to the surface of ``mesh``."""
    from trimesh.constants import tol

    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if len(points) == 0:
        return np.zeros(0)
    data = _mesh_data(mesh)
    triangles = data["triangles"]
    vertex_distance, nearest = data["kdtree"].query(points)
    # U: the distance to the faces around the nearest vertex (which lies on them).
    around = data["vertex_faces"][data["referenced"][nearest]]  # (n, k), -1 padded
    rows, cols = np.nonzero(around >= 0)
    _, d2 = _squared_distances(triangles, around[rows, cols], points[rows])
    bound = np.full(len(points), np.inf)
    np.minimum.at(bound, rows, d2)
    bound = np.minimum(np.sqrt(bound), vertex_distance + tol.merge) + _SLACK
    # The faces whose box is within U, in trimesh's order (a smaller box of the same
    # r-tree query: the same traversal, fewer hits).
    ids, counts = mesh.triangles_tree.intersection_v(
        points - bound[:, None], points + bound[:, None]
    )
    ids = np.asarray(ids, dtype=np.int64)
    owner = np.repeat(np.arange(len(points)), np.asarray(counts, dtype=np.int64))
    gap = np.maximum(
        np.maximum(data["lo"][ids] - points[owner], points[owner] - data["hi"][ids]), 0.0
    )
    keep = (gap * gap).sum(axis=1) <= bound[owner] ** 2
    ids, owner = ids[keep], owner[keep]
    return _trimesh_choice(mesh, triangles, points, ids, owner)


def _trimesh_choice(
    mesh: trimesh.Trimesh,
    triangles: FloatArray,
    points: FloatArray,
    candidates: np.ndarray,
    owner: np.ndarray,
) -> FloatArray:
    """The distance trimesh's ``closest_point`` picks among each point's candidate faces
    (``candidates[owner == i]`` for point i, in order): the nearest, or of the two
    nearest when they are within its merge tolerance, the one whose normal faces the
    point best."""
    from trimesh.constants import tol

    num = np.bincount(owner, minlength=len(points))
    query_point = points[owner]
    query_close, query_distance = _squared_distances(triangles, candidates, query_point)
    query_vector = query_point - query_close
    group = np.cumsum(num)[:-1]
    idxs = np.array(
        [
            qd.argsort()[:2] if len(qd) > 1 else [0, 0]
            for qd in np.array_split(query_distance, group)
        ],
        dtype=np.int32,
    )
    idxs[1:] += group.reshape(-1, 1)
    two_dists = query_distance[idxs]
    two_candidates = candidates[idxs]
    result = two_dists[:, 0].copy()
    mask = (np.ptp(two_dists, axis=1) < tol.merge) & np.all(np.abs(two_dists) > tol.merge, axis=1)
    normals = mesh.face_normals[two_candidates[mask]]
    vectors = query_vector[idxs[mask]] / two_dists[mask].reshape(-1, 2, 1) ** 0.5
    choice = (normals * vectors).sum(axis=2).argmax(axis=1)
    result[mask] = two_dists[mask, choice]
    result **= 0.5
    out: FloatArray = result
    return out
