"""Segmentation of a structure mesh into tower, blades, hub and nacelle.

:func:`segment_mesh` splits a mesh (in world coordinates) into parts and finds its tower
axis and rotor frame.

Segmentation of a mesh
----------------------
1. **Named parts.** When the file is a scene whose geometry (or node) names contain
   ``tower`` and ``blade`` (e.g. a GLB written by ``stlmission mesh``), the names decide:
   ``tower``, ``nacelle``, ``hub``, ``blade<digits>`` (several geometries with the same
   blade number form one blade); anything else is an obstacle part ``other_k``.
2. **Connected components** (through shared vertices, so parts touching at a vertex
   count as joined). The *tower* is a component that stands at the bottom of the
   mesh (its lowest point within 2 % of the structure height of the lowest point), is
   at least four base radii tall and stays within 1.5 base radii of the vertical line
   through its base centre. When no component is (one fused shell), the tower is
   traced up from the base as the faces within 1.15 base radii of the vertical base
   axis, up to the lowest horizontal section that leaves that column (the nacelle or
   the rotor).
3. **Blades and hub removal.** The rest is split into blades, candidates being
   components that are elongated (principal extent, by area-weighted PCA, at least 3
   times the second one, area at least 1 % of the largest piece) and long (at least
   half the longest candidate). The split is tried as is and with the faces whose
   centroid lies within R = (0.75 … 6)·base radius of the hub estimate (the centre of
   the minimum enclosing sphere of the rest) removed; the winner frees the most
   blades of the most equal lengths, ties going to the smallest R. Removed faces form
   the ``hub``; the leftover piece centred nearest the blades' common point is the
   hub if nothing was removed, and the other leftovers together are the ``nacelle``.

After segmentation the hub centre is the least-squares intersection of the blade
axes (each axis: through the blade's area centroid along its principal direction,
oriented away from the hub). The rotor axis is the horizontal direction from the tower
axis to the hub (the overhang); when the hub is over the tower axis, the normal of the
blades' plane, pointing away from the nacelle. A blade's span 0 (its root) is its
innermost point along its axis. Blades are numbered by azimuth from straight down, in
the sense of growing azimuth of :mod:`stlmission.geometry.turbine` (counter-clockwise
seen from upwind, whatever the rotor's ``rotation``), so blade 1 is the first at or
after "straight down"; this matches the parametric numbering when
``0 <= rotor_azimuth_deg < 360/B``, unless named parts carry numbers.

Parking the rotor: :func:`park_rotor` turns the segmented blades and hub rigidly about
the rotor axis (the line through the hub centre) so that blade 1 lies at a given
azimuth (a mesh mission's ``structure.mesh.rotor_azimuth_deg``, applied by
:func:`stlmission.geometry.structure.load_structure` right after segmentation).

Limits: the tower must be vertical and the lowest part of the mesh, blades must be
straight enough for a PCA axis, and there must be at least two of them (a one-blade
rotor has no hub to find); a blade made of several disconnected shells is not
reassembled. In the fused-shell path a blade hanging within 0.15 base radii of the
tower is taken for tower, and where hub faces are removed a blade's span starts at
its innermost remaining face (its root cap, if that cap is outside the sphere).
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from dataclasses import dataclass

import numpy as np
import trimesh

from stlmission.geometry.structure_model import (
    BladeGeometry,
    StructureModel,
    TowerGeometry,
    concatenate_meshes,
)
from stlmission.kernel.errors import GeometryError
from stlmission.model.scene import StructureSource

_Z = np.array([0.0, 0.0, 1.0])


def _axis(mesh: trimesh.Trimesh) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Area-weighted centroid, principal directions (rows, major first) and the extents
    of the vertices along them."""
    tri = mesh.triangles
    area = mesh.area_faces
    weight = area / area.sum() if area.sum() > 0 else np.full(len(area), 1 / len(area))
    # Second moments of each triangle (uniform density), so coarse and fine meshes agree.
    centroid = (weight[:, None] * tri.mean(axis=1)).sum(axis=0)
    rel = tri - centroid
    s = rel.sum(axis=1)
    second = np.einsum("t,ti,tj->ij", weight, s, s) + np.einsum("t,tki,tkj->ij", weight, rel, rel)
    vals, vecs = np.linalg.eigh(second / 12.0)
    order = np.argsort(vals)[::-1]
    dirs = vecs[:, order].T
    proj = (mesh.vertices - centroid) @ dirs.T
    extents = proj.max(axis=0) - proj.min(axis=0)
    return centroid, dirs, extents


def _base_band(mesh: trimesh.Trimesh, z_min: float, height: float) -> tuple[np.ndarray, float]:
    """Centre (x, y) and radius of the vertices in the bottom 2 % of ``height``."""
    v = mesh.vertices
    band = v[v[:, 2] <= z_min + 0.02 * height]
    centre = 0.5 * (band[:, :2].min(axis=0) + band[:, :2].max(axis=0))
    radius = float(np.linalg.norm(band[:, :2] - centre, axis=1).max())
    return centre, radius


def _is_tower_like(mesh: trimesh.Trimesh, z_min: float, total_height: float) -> bool:
    lo, hi = mesh.bounds
    height = hi[2] - lo[2]
    if lo[2] > z_min + 0.02 * total_height or height < 0.3 * total_height:
        return False
    centre, radius = _base_band(mesh, lo[2], height)
    if radius <= 0 or height < 4 * radius:
        return False
    spread = np.linalg.norm(mesh.vertices[:, :2] - centre, axis=1).max()
    return bool(spread <= 1.5 * radius + 1e-9 * height)


def _is_blade_like(extents: np.ndarray) -> bool:
    return bool(extents[0] >= 3 * max(extents[1], 1e-12))


def _submesh(mesh: trimesh.Trimesh, mask: np.ndarray) -> trimesh.Trimesh:
    part = trimesh.Trimesh(mesh.vertices, mesh.faces[mask], process=False)
    part.remove_unreferenced_vertices()
    return part


def _components(mesh: trimesh.Trimesh) -> list[trimesh.Trimesh]:
    """Connected components, joined through shared vertices (not only shared edges, so
    parts that touch at a vertex or a non-manifold seam count as connected)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    if len(mesh.faces) == 0:
        return []
    edges = mesh.edges_unique
    n = len(mesh.vertices)
    graph = coo_matrix((np.ones(len(edges)), (edges[:, 0], edges[:, 1])), shape=(n, n))
    _, labels = connected_components(graph, directed=False)
    face_labels = labels[mesh.faces[:, 0]]
    parts = [_submesh(mesh, face_labels == k) for k in np.unique(face_labels)]
    return sorted(parts, key=lambda m: (*np.round(m.bounds[0], 9), len(m.faces)))


def _trace_tower(mesh: trimesh.Trimesh, label: str) -> tuple[trimesh.Trimesh, trimesh.Trimesh]:
    """Split a fused mesh into the tower (the column above its base) and the rest."""
    from trimesh.intersections import mesh_plane

    lo, hi = mesh.bounds
    total = hi[2] - lo[2]
    centre, radius = _base_band(mesh, lo[2], total)
    if radius <= 0 or total < 4 * radius:
        raise GeometryError(
            f"structure.mesh.path: {label}: no tower-like part (expected a vertical column "
            "standing at the bottom of the mesh, at least four base radii tall)"
        )
    # Towers taper, so the column of the base radius (plus facets and flanges) holds the
    # tower and no blade hanging more than 0.15 base radii away from it.
    column = 1.15 * radius

    def leaves_column(z: float) -> bool:
        segments = mesh_plane(mesh, _Z, np.array([*centre, z]))
        if len(segments) == 0:
            return True
        r = np.linalg.norm(segments[:, :, :2] - centre, axis=2)
        inside = r <= column
        return bool(np.any(inside[:, 0] != inside[:, 1]) or not np.any(inside))

    levels = lo[2] + total * np.linspace(0.02, 0.98, 200)
    top = None
    for a, b in itertools.pairwise(levels):
        if leaves_column(b):
            for _ in range(30):
                mid = 0.5 * (a + b)
                a, b = (mid, b) if not leaves_column(mid) else (a, mid)
            top = a
            break
    if top is None or top - lo[2] < 4 * radius:
        raise GeometryError(
            f"structure.mesh.path: {label}: no tower-like part (no vertical column of "
            "constant or tapering section was found above the lowest point of the mesh)"
        )
    v = mesh.vertices[mesh.faces]
    r = np.linalg.norm(v[:, :, :2] - centre, axis=2)
    in_tower = np.all(r <= column, axis=1) & (v[:, :, 2].mean(axis=1) <= top)
    return _submesh(mesh, in_tower), _submesh(mesh, ~in_tower)


def _blade_candidates(components: list[trimesh.Trimesh]) -> list[int]:
    if not components:
        return []
    stats = [_axis(c)[2] for c in components]
    # Slivers and specks (stitching faces, labels) are not blades, however thin.
    big = 0.01 * max(c.area for c in components)
    elongated = [i for i, e in enumerate(stats) if components[i].area >= big and _is_blade_like(e)]
    if not elongated:
        return []
    longest = max(stats[i][0] for i in elongated)
    return [i for i in elongated if stats[i][0] >= 0.5 * longest]


def _split_rotor(
    rest: trimesh.Trimesh, scale: float, label: str
) -> tuple[dict[str, trimesh.Trimesh], bool]:
    """Split everything but the tower into blades and the rest; also return whether a
    hub sphere had to be cut out.

    Candidates: the plain connected components (no cut), then the mesh with the faces
    whose centroid lies within ``factor·scale`` of a hub estimate removed. The winner
    frees the most blades, of the most equal lengths (a rotor's blades are alike): too
    small a sphere leaves blades joined through the hub or the nacelle (parts that
    merely touch at a vertex are joined too), too large a one shortens them. Ties go to
    the smallest sphere. Faces are removed whole, without subdividing: in a fused mesh
    the hub faces around a blade root are small and a long blade face stays with its
    blade, keeping its true root.

    The first hub estimate is the centre of the minimum enclosing sphere of the rest.
    That sphere is often not unique (a rotor is nearly planar), so its centre moves
    with the algorithm's version and can sit off the rotor axis by a fraction of the
    hub radius, leaving hub faces on some blades only. The split is therefore redone
    about the least-squares intersection of the blades found (which depends on the
    blades, not on the sphere algorithm), and the redone split is kept when it frees
    at least as many blades.
    """
    from trimesh.nsphere import minimum_nsphere

    centre, _ = minimum_nsphere(rest.vertices)
    best = _best_cut(rest, np.asarray(centre, dtype=float), scale)
    if best is None:
        raise GeometryError(
            f"structure.mesh.path: {label}: found no blades (expected at least two long, "
            "thin parts radiating from a hub)"
        )
    axes = [_axis(best.pieces[i]) for i in best.blades]
    refined = _best_cut(rest, _hub_centre([a[0] for a in axes], [a[1][0] for a in axes]), scale)
    if refined is not None and len(refined.blades) >= len(best.blades):
        best = refined
    parts: dict[str, trimesh.Trimesh] = {}
    if best.cut.any():
        parts["hub"] = _submesh(rest, best.cut)
    others = [p for i, p in enumerate(best.pieces) if i not in best.blades]
    for k, other in enumerate(others):
        parts[f"rest_{k}"] = other
    for k, i in enumerate(best.blades):
        parts[f"blade_?{k}"] = best.pieces[i]
    return parts, bool(best.cut.any())


@dataclass(frozen=True)
class _Cut:
    """One candidate split of the rotor: the removed faces, the pieces left, the blades."""

    cut: np.ndarray
    pieces: list[trimesh.Trimesh]
    blades: list[int]


def _best_cut(rest: trimesh.Trimesh, centre: np.ndarray, scale: float) -> _Cut | None:
    """The best split of ``rest`` with hub spheres about ``centre`` (see :func:`_split_rotor`)."""
    dist = np.linalg.norm(rest.triangles_center - centre, axis=1)
    best: tuple[tuple[int, float], _Cut] | None = None
    for factor in (0.0, 0.75, 1.0, 1.5, 2.0, 3.0, 4.0, 6.0):
        cut = dist <= factor * scale if factor > 0 else np.zeros(len(dist), bool)
        pieces = _components(_submesh(rest, ~cut))
        blades = _blade_candidates(pieces)
        if len(blades) < 2:
            continue
        lengths = np.array([_axis(pieces[i])[2][0] for i in blades])
        score = (len(blades), float(lengths.std() / lengths.mean()))
        if (
            best is None
            or score[0] > best[0][0]
            or (score[0] == best[0][0] and score[1] < best[0][1] - 1e-3)
        ):
            best = (score, _Cut(cut, pieces, blades))
    return None if best is None else best[1]


def segment_mesh(
    whole: trimesh.Trimesh,
    named: dict[str, trimesh.Trimesh] | None,
    source: StructureSource,
    label: str = "<mesh>",
    rotation: str = "clockwise",
) -> StructureModel:
    """Split a structure mesh into parts and find its tower axis and rotor frame.

    ``named`` holds parts by name when the file had usable names (see the module
    docstring for the method). Raises :class:`GeometryError` when no tower or fewer
    than two blades are found.
    """
    if len(whole.faces) == 0:
        raise GeometryError(f"structure.mesh.path: {label}: the mesh holds no triangles")
    if named is not None:
        parts = dict(named)
        method = "named parts"
    else:
        parts, method = _segment_geometrically(whole, label)
    tower_mesh = parts.pop("tower")
    blade_keys = [k for k in parts if k.startswith("blade")]
    blade_meshes = [parts.pop(k) for k in blade_keys]
    numbers = [int(k[6:]) if k[6:].isdigit() else None for k in blade_keys]
    if len(blade_meshes) < 2 and method != "named parts":
        raise GeometryError(
            f"structure.mesh.path: {label}: found {len(blade_meshes)} blade(s), expected at "
            "least two long, thin parts radiating from a hub"
        )
    lo, hi = tower_mesh.bounds
    axis_xy, _ = _base_band(tower_mesh, lo[2], hi[2] - lo[2])
    tower = TowerGeometry(tower_mesh, axis_xy, float(lo[2]), float(hi[2]))
    axes = [_axis(m) for m in blade_meshes]
    hub = _hub_centre([a[0] for a in axes], [a[1][0] for a in axes])
    overhang = hub[:2] - axis_xy
    directions = []
    for centroid, dirs, _ in axes:
        b = dirs[0] if np.dot(centroid - hub, dirs[0]) >= 0 else -dirs[0]
        directions.append(b)
    rotor = _rotor_axis(overhang, directions, parts, hub, hi[2] - lo[2])
    blades = []
    for m, b in zip(blade_meshes, directions):
        t = (m.vertices - hub) @ b
        root = hub + float(t.min()) * b
        blades.append((m, root, b, float(t.max() - t.min())))

    def azimuth(b: np.ndarray) -> float:
        return (blade_azimuth_deg(b, rotor) + 0.5) % 360.0

    if all(n is not None for n in numbers) and len(set(numbers)) == len(numbers):
        order = sorted(range(len(blades)), key=lambda i: numbers[i] or 0)
    else:
        order = sorted(range(len(blades)), key=lambda i: azimuth(blades[i][2]))
    models = tuple(
        BladeGeometry(k + 1, blades[i][0], blades[i][1], blades[i][2], blades[i][3])
        for k, i in enumerate(order)
    )
    rest = sorted(k for k in parts if k.startswith("rest_"))
    if rest:
        # The hub is the leftover piece centred nearest the blades' common point; the
        # other leftovers sit on the tower top and are taken together as the nacelle.
        nearest = min(rest, key=lambda k: np.linalg.norm(parts[k].bounds.mean(axis=0) - hub))
        if "hub" not in parts:
            parts["hub"] = parts.pop(nearest)
            rest.remove(nearest)
        if rest and "nacelle" not in parts:
            parts["nacelle"] = concatenate_meshes([parts.pop(k) for k in rest])
    out_parts: dict[str, trimesh.Trimesh] = {"tower": tower_mesh}
    for key in ("nacelle", "hub"):
        if key in parts:
            out_parts[key] = parts.pop(key)
    for blade in models:
        out_parts[f"blade_{blade.number}"] = blade.mesh
    for k, key in enumerate(sorted(parts)):
        out_parts[f"other_{k + 1}"] = parts[key]
    volume = abs(float(whole.volume))
    return StructureModel(out_parts, tower, models, rotor, hub, source, method, volume, rotation)


def blade_azimuth_deg(direction: np.ndarray, rotor_axis: np.ndarray) -> float:
    """Azimuth (degrees, in (−180, 180]) of a blade direction in the rotor plane.

    Measured from straight down (−ẑ), growing right-handedly about ``rotor_axis`` (i.e.
    counter-clockwise seen from upwind), as ``rotor_azimuth_deg`` of
    :mod:`stlmission.geometry.turbine`: ``atan2(b·l, −b·ẑ)`` with ``l = ẑ × n``. A
    component of ``direction`` along the (horizontal) rotor axis (cone, pre-bend) does
    not count.
    """
    lateral = np.cross(_Z, rotor_axis)
    lateral = lateral / np.linalg.norm(lateral)
    return math.degrees(math.atan2(float(direction @ lateral), float(-direction @ _Z)))


def rotor_turn_matrix(model: StructureModel, azimuth_deg: float) -> np.ndarray:
    """The 4×4 rigid turn about the rotor axis that brings blade 1 to ``azimuth_deg``.

    The turn is by ``δ = azimuth_deg − azimuth(blade 1)`` (wrapped into [−180°, 180°),
    blade 1's azimuth being that of its segmented axis, :func:`blade_azimuth_deg`),
    right-handed about ``model.rotor_axis``, about the line through ``model.hub_centre``.
    """
    blade_1 = next(b for b in model.blades if b.number == 1)
    current = blade_azimuth_deg(blade_1.direction, model.rotor_axis)
    delta = (azimuth_deg - current + 180.0) % 360.0 - 180.0
    matrix: np.ndarray = trimesh.transformations.rotation_matrix(
        math.radians(delta), model.rotor_axis, model.hub_centre
    )
    return matrix


def park_rotor(model: StructureModel, azimuth_deg: float) -> StructureModel:
    """The model with its rotor parked so that blade 1 lies at ``azimuth_deg``.

    The blades and the hub are turned rigidly by :func:`rotor_turn_matrix`; the tower,
    the nacelle and any ``other_k`` part stay. Each blade keeps its number, and its root,
    direction and mesh turn with it. The hub centre and the rotor axis lie on the line
    turned about, so they do not move, and segmenting the turned parts again finds the
    same frame. A blade turned into the tower is not refused here: the targets' standoff
    and clearance checks measure on the turned mesh and say so.
    """
    matrix = rotor_turn_matrix(model, azimuth_deg)
    if np.array_equal(matrix, np.eye(4)):  # a turn by exactly 0
        return model
    rotation, shift = matrix[:3, :3], matrix[:3, 3]

    def turned(mesh: trimesh.Trimesh) -> trimesh.Trimesh:
        out = mesh.copy()
        out.apply_transform(matrix)
        return out

    blades = tuple(
        BladeGeometry(
            b.number, turned(b.mesh), rotation @ b.root + shift, rotation @ b.direction, b.length
        )
        for b in model.blades
    )
    by_part = {f"blade_{b.number}": b.mesh for b in blades}
    parts = {
        key: by_part.get(key, turned(mesh) if key == "hub" else mesh)
        for key, mesh in model.parts.items()
    }
    return dataclasses.replace(model, parts=parts, blades=blades)


def _segment_geometrically(
    whole: trimesh.Trimesh, label: str
) -> tuple[dict[str, trimesh.Trimesh], str]:
    lo, hi = whole.bounds
    total = float(hi[2] - lo[2])
    components = _components(whole)
    towers = [i for i, c in enumerate(components) if _is_tower_like(c, lo[2], total)]
    if towers:
        t = max(towers, key=lambda i: components[i].bounds[1, 2] - components[i].bounds[0, 2])
        tower = components[t]
        rest = [c for i, c in enumerate(components) if i != t]
        method = "connected components"
    else:
        tower, rest_mesh = _trace_tower(whole, label)
        rest = _components(rest_mesh)
        method = "traced tower"
    if not rest:
        raise GeometryError(
            f"structure.mesh.path: {label}: found only a tower (expected blades radiating "
            "from a hub as well)"
        )
    tower_radius = _base_band(tower, tower.bounds[0, 2], total)[1]
    rotor, cut = _split_rotor(concatenate_meshes(rest), tower_radius, label)
    return {"tower": tower, **rotor}, "hub removal" if cut else method


def _hub_centre(points: list[np.ndarray], directions: list[np.ndarray]) -> np.ndarray:
    """Least-squares intersection of the lines ``p_i + t·d_i``.

    Minimises Σ |(I − d_i d_iᵀ)(x − p_i)|²; a tiny pull towards the mean of the ``p_i``
    fixes the point along the line when all lines are parallel (a two-blade rotor).
    """
    if not points:
        raise GeometryError("structure.mesh.path: found no blades to locate the hub")
    mean = np.mean(points, axis=0)
    a = np.zeros((3, 3))
    rhs = np.zeros(3)
    for p, d in zip(points, directions):
        proj = np.eye(3) - np.outer(d, d)
        a += proj
        rhs += proj @ p
    reg = 1e-9 * max(np.trace(a), 1.0)
    return np.asarray(np.linalg.solve(a + reg * np.eye(3), rhs + reg * mean))


def _rotor_axis(
    overhang: np.ndarray,
    directions: list[np.ndarray],
    parts: dict[str, trimesh.Trimesh],
    hub: np.ndarray,
    height: float,
) -> np.ndarray:
    if np.linalg.norm(overhang) > 1e-4 * height:
        return np.array([*(overhang / np.linalg.norm(overhang)), 0.0])
    normal = np.array([1.0, 0.0, 0.0])
    if len(directions) >= 2:
        normal = np.linalg.svd(np.array(directions))[2][-1]
    normal = np.array([normal[0], normal[1], 0.0])
    if np.linalg.norm(normal) < 1e-9:
        normal = np.array([1.0, 0.0, 0.0])
    normal /= np.linalg.norm(normal)
    if "nacelle" in parts and np.dot(parts["nacelle"].centroid - hub, normal) > 0:
        normal = -normal
    return normal
