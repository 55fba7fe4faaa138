"""The structure of a mission as analysed parts: tower, blades, hub, nacelle.

:func:`load_structure` gives a :class:`StructureModel` for either kind of structure:

* a parametric :class:`~stlmission.mission.Turbine`: the parts of
  :mod:`stlmission.geometry.turbine`, with the exact rotor frame;
* a :class:`~stlmission.mission.MeshStructure`: the file (STL, OBJ, PLY, GLB/GLTF) is
  loaded with trimesh, its vertices scaled by ``scale_m_per_unit``, rotated by
  ``yaw_deg`` about +z, then moved by ``position_m``; then it is split into parts.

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

Leading edge. A mesh's ``rotation`` (clockwise seen from upwind by default) is checked
against the blades' geometry: the blunt nose of every blade found
(:mod:`stlmission.geometry.edges`) must face the way the blade moves in that rotation,
otherwise loading fails naming the blade. Blades with symmetric sections pass.

Limits: the tower must be vertical and the lowest part of the mesh, blades must be
straight enough for a PCA axis, and there must be at least two of them (a one-blade
rotor has no hub to find); a blade made of several disconnected shells is not
reassembled. In the fused-shell path a blade hanging within 0.15 base radii of the
tower is taken for tower, and where hub faces are removed a blade's span starts at
its innermost remaining face (its root cap, if that cap is outside the sphere).
"""

from __future__ import annotations

import hashlib
import itertools
import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import trimesh

from stlmission.errors import GeometryError
from stlmission.mission import MeshStructure, Mission, Turbine
from stlmission.scene import Scene, StructureSource

_Z = np.array([0.0, 0.0, 1.0])
MESH_SUFFIXES = (".stl", ".obj", ".ply", ".glb", ".gltf", ".off")


@dataclass(frozen=True, eq=False)
class TowerGeometry:
    """The tower part and its vertical axis (through ``axis_xy``) from ``base_z`` to
    ``top_z``."""

    mesh: trimesh.Trimesh
    axis_xy: np.ndarray
    base_z: float
    top_z: float


@dataclass(frozen=True, eq=False)
class BladeGeometry:
    """One blade: its mesh, its axis from ``root`` along unit ``direction``, and the span
    of its tip ``length`` (distance from the root along the axis)."""

    number: int
    mesh: trimesh.Trimesh
    root: np.ndarray
    direction: np.ndarray
    length: float


@dataclass(frozen=True, eq=False)
class StructureModel:
    """A structure split into parts, with its tower axis and rotor frame.

    ``parts`` maps part names (``tower``, ``nacelle``, ``hub``, ``blade_i``, ``other_k``)
    to meshes in world coordinates; ``method`` says how the parts were found.
    """

    parts: dict[str, trimesh.Trimesh]
    tower: TowerGeometry
    blades: tuple[BladeGeometry, ...]
    rotor_axis: np.ndarray
    hub_centre: np.ndarray
    source: StructureSource
    method: str
    #: Volume enclosed by the structure mesh (m³): the sum of the closed shells' volumes,
    #: so overlapping parts are counted twice where they overlap.
    volume: float
    #: The rotor's sense of rotation seen from upwind (decides the leading edge).
    rotation: str = "clockwise"

    @property
    def mesh(self) -> trimesh.Trimesh:
        """All parts in one mesh (not merged: parts may overlap)."""
        return _concatenate(list(self.parts.values()))


def _concatenate(meshes: list[trimesh.Trimesh]) -> trimesh.Trimesh:
    """The meshes in one (vertices not merged)."""
    out = trimesh.util.concatenate(meshes)
    if not isinstance(out, trimesh.Trimesh):  # pragma: no cover - only for empty input
        raise GeometryError("structure: no triangles to join")
    return out


# --------------------------------------------------------------------------- loading


def load_structure(mission: Mission) -> StructureModel:
    """The analysed structure of ``mission`` (parametric or mesh file).

    Raises
    ------
    GeometryError
        The mesh file is missing, unreadable or empty, or no tower/blades are found.
    """
    structure = mission.structure
    if isinstance(structure, Turbine):
        return _parametric_model(structure)
    path = resolve_mesh_path(structure, mission.base_dir)
    data = _read_bytes(path, structure.path)
    named, whole = _load_mesh(path, structure, data)
    source = StructureSource("mesh", structure.path, hashlib.sha256(data).hexdigest())
    model = segment_mesh(whole, named, source, label=structure.path, rotation=structure.rotation)
    from stlmission.geometry.edges import check_leading_edges

    check_leading_edges(model.blades, model.rotor_axis, structure.rotation, structure.path)
    return model


def resolve_mesh_path(structure: MeshStructure, base_dir: str) -> Path:
    """The mesh file's path, a relative one resolved against the mission's folder."""
    path = Path(structure.path).expanduser()
    return path if path.is_absolute() else Path(base_dir) / path


#: Most triangles accepted in a structure mesh (the shipped meshes have < 100,000).
MAX_MESH_FACES = 2_000_000


def _read_bytes(path: Path, written: str) -> bytes:
    from stlmission._files import read_input_bytes
    from stlmission.errors import EnvironmentFailure, InputError

    try:
        return read_input_bytes(path)
    except EnvironmentFailure:
        raise
    except InputError as exc:
        if not path.exists():
            raise GeometryError(
                f"structure.mesh.path: {written}: no such file (looked for {path})"
            ) from None
        raise GeometryError(f"structure.mesh.path: {written}: {exc}") from None


def locate_mesh_folder(scene: Scene, candidates: list[str]) -> str | None:
    """The first folder of ``candidates`` against which the scene's mesh file is found
    with the sha256 recorded at extraction (None if none, or not a mesh structure).

    Artefacts record no paths (they would make the bytes depend on where they were made),
    so a later stage looks for the mesh where it usually is; the hash makes a wrong file
    impossible to pick up.
    """
    structure = scene.mission.structure
    if not isinstance(structure, MeshStructure) or scene.structure.sha256 is None:
        return None
    for folder in candidates:
        path = resolve_mesh_path(structure, folder)
        try:
            if path.is_file() and hashlib.sha256(path.read_bytes()).hexdigest() == (
                scene.structure.sha256
            ):
                return folder
        except OSError:
            continue
    return None


def mesh_transform(structure: MeshStructure) -> np.ndarray:
    """The 4×4 matrix ``T(position) · Rz(yaw) · S(scale)`` applied to the file's vertices."""
    yaw = math.radians(structure.yaw_deg)
    matrix = np.eye(4)
    c, s = math.cos(yaw), math.sin(yaw)
    matrix[:3, :3] = structure.scale_m_per_unit * np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    matrix[:3, 3] = structure.position_m
    return matrix


def _load_mesh(
    path: Path, structure: MeshStructure, data: bytes
) -> tuple[dict[str, trimesh.Trimesh] | None, trimesh.Trimesh]:
    """The file's meshes in world coordinates: by name (if named) and all together."""
    import io

    where = f"structure.mesh.path: {structure.path}"
    suffix = path.suffix.lower()
    if suffix not in MESH_SUFFIXES:
        raise GeometryError(
            f"{where}: unknown mesh format {suffix or '(no suffix)'!r}; "
            f"expected one of {', '.join(MESH_SUFFIXES)}"
        )
    try:
        # process=False: processing silently drops faces with NaN/inf vertices.
        loaded = trimesh.load(io.BytesIO(data), file_type=suffix[1:], process=False)
    except Exception as exc:  # trimesh raises many types for corrupt files.
        detail = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        if isinstance(exc, ImportError):  # an ASCII fallback wanting an optional module
            detail = "truncated or corrupt file"
        raise GeometryError(
            f"{where}: not a readable {suffix[1:].upper()} mesh ({detail})"
        ) from None
    _check_raw_meshes(loaded, where)
    transform = mesh_transform(structure)
    meshes: list[tuple[str, trimesh.Trimesh]] = []
    if isinstance(loaded, trimesh.Scene):
        for node in sorted(loaded.graph.nodes_geometry):
            node_transform, geom_name = loaded.graph[node]
            geom = loaded.geometry[geom_name]
            if isinstance(geom, trimesh.Trimesh) and len(geom.faces):
                mesh = geom.copy()
                mesh.apply_transform(node_transform)
                meshes.append((f"{node} {geom_name}", mesh))
    elif isinstance(loaded, trimesh.Trimesh) and len(loaded.faces):
        meshes.append(("", loaded.copy()))
    for _, mesh in meshes:
        mesh.process()  # what process=True would have done, once the vertices are checked
    if not meshes:
        raise GeometryError(f"{where}: the file holds no triangles (empty or not a surface mesh)")
    for _, mesh in meshes:
        mesh.apply_transform(transform)
    whole = _concatenate([m for _, m in meshes])
    whole.merge_vertices()
    if not np.all(np.isfinite(whole.vertices)):
        raise GeometryError(f"{where}: the mesh has non-finite vertex coordinates")
    named = _named_parts(meshes)
    return named, whole


def _check_raw_meshes(loaded: Any, where: str) -> None:
    """Refuse non-finite vertex coordinates and too many faces, before any processing."""
    parts = list(loaded.geometry.values()) if isinstance(loaded, trimesh.Scene) else [loaded]
    faces = 0
    for part in parts:
        vertices = getattr(part, "vertices", None)
        if vertices is not None and len(vertices) and not np.all(np.isfinite(vertices)):
            bad = int(np.flatnonzero(~np.all(np.isfinite(vertices), axis=1))[0])
            raise GeometryError(
                f"{where}: vertex {bad} has a non-finite coordinate (NaN or infinity)"
            )
        faces += len(getattr(part, "faces", ()))
    if faces > MAX_MESH_FACES:
        raise GeometryError(
            f"{where}: {faces:,} triangles, more than the limit of {MAX_MESH_FACES:,}"
        )


def _named_parts(meshes: list[tuple[str, trimesh.Trimesh]]) -> dict[str, trimesh.Trimesh] | None:
    """Group the scene's meshes by part name, or None when the names do not say."""
    groups: dict[str, list[trimesh.Trimesh]] = {}
    others = 0
    for label, mesh in meshes:
        low = label.lower()
        blade = re.search(r"blade\D*?(\d+)", low)
        if blade:
            key = f"blade_{int(blade.group(1))}"
        elif "blade" in low:
            key = f"blade_?{len(groups)}"
        elif "tower" in low:
            key = "tower"
        elif "nacelle" in low:
            key = "nacelle"
        elif "hub" in low:
            key = "hub"
        else:
            others += 1
            key = f"other_{others}"
        groups.setdefault(key, []).append(mesh)
    if "tower" not in groups or not any(k.startswith("blade") for k in groups):
        return None
    return {k: _concatenate(v) for k, v in groups.items()}


# --------------------------------------------------------------------------- parametric


def _parametric_model(turbine: Turbine) -> StructureModel:
    from stlmission.geometry.turbine import rotor_frame, turbine_parts

    parts = turbine_parts(turbine)
    frame = rotor_frame(turbine)
    base = np.asarray(turbine.position_m, float)
    tower = TowerGeometry(
        parts["tower"], base[:2].copy(), float(base[2]), float(parts["tower"].bounds[1, 2])
    )
    blades = tuple(
        BladeGeometry(
            i + 1,
            parts[f"blade_{i + 1}"],
            frame.hub_centre + turbine.hub_radius_m * b,
            b,
            turbine.blade_length_m,
        )
        for i, b in enumerate(frame.blade_directions)
    )
    return StructureModel(
        parts,
        tower,
        blades,
        frame.axis,
        frame.hub_centre,
        StructureSource("parametric"),
        "parametric",
        float(sum(p.volume for p in parts.values())),
        turbine.rotation,
    )


def structure_mesh(source: Scene | Mission, base_dir: str | None = None) -> trimesh.Trimesh:
    """The structure mesh of a Scene (from ``targets.json``) or a Mission, in world
    coordinates, for clearance measurements of trajectories.

    For a mesh structure the file is reloaded (its relative path resolved against
    ``base_dir``, by default the mission's folder, which is ``.`` for a mission read
    back from an artefact) and, for a Scene, its sha256 must match the one recorded.

    Raises
    ------
    GeometryError
        The mesh file is missing, unreadable, or not the file the Scene was made from.
    """
    mission = source.mission if isinstance(source, Scene) else source
    structure = mission.structure
    if isinstance(structure, Turbine):
        from stlmission.geometry.turbine import turbine_parts

        return _concatenate(list(turbine_parts(structure).values()))
    path = resolve_mesh_path(structure, base_dir if base_dir is not None else mission.base_dir)
    data = _read_bytes(path, structure.path)
    if isinstance(source, Scene) and source.structure.sha256 is not None:
        digest = hashlib.sha256(data).hexdigest()
        if digest != source.structure.sha256:
            raise GeometryError(
                f"structure.mesh.path: {structure.path}: the file changed since the targets "
                f"were extracted (sha256 {digest[:12]}... != {source.structure.sha256[:12]}...)"
            )
    return _load_mesh(path, structure, data)[1]


def write_structure_mesh(mission: Mission, path: str | Path) -> StructureModel:
    """Write the mission's structure, split into named parts, to ``path``.

    The format follows the suffix (``.glb``, ``.gltf``, ``.obj``, ``.ply``, ``.stl``);
    GLB/GLTF keep one named node per part, STL and PLY hold one anonymous mesh. The
    file is written atomically.
    """

    target = Path(path)
    suffix = target.suffix.lower()
    if suffix not in (".glb", ".gltf", ".obj", ".ply", ".stl"):
        raise GeometryError(
            f"{path}: cannot tell the mesh format from the suffix; "
            "expected .glb, .gltf, .obj, .ply or .stl"
        )
    folder = target.parent if str(target.parent) else Path(".")
    if not folder.is_dir():
        raise GeometryError(f"{path}: the folder {folder} does not exist")
    model = load_structure(mission)
    data: Any
    if suffix in (".glb", ".gltf", ".obj"):
        scene = trimesh.Scene()
        for name, mesh in model.parts.items():
            scene.add_geometry(mesh, geom_name=name, node_name=name)
        data = scene.export(file_type=suffix[1:])
    else:
        data = model.mesh.export(file_type=suffix[1:])
    if isinstance(data, dict):  # a .gltf export also returns side files
        raise GeometryError(f"{path}: write .glb rather than .gltf (one self-contained file)")
    raw = data.encode("utf-8") if isinstance(data, str) else bytes(data)
    from stlmission._files import write_output

    write_output(raw, target)  # atomic by rename; a device or FIFO is written into
    return model


# --------------------------------------------------------------------------- segmentation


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
    lateral = np.cross(_Z, rotor)

    def azimuth(b: np.ndarray) -> float:
        theta = math.degrees(math.atan2(float(b @ lateral), float(-b @ _Z)))
        return (theta + 0.5) % 360.0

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
            parts["nacelle"] = _concatenate([parts.pop(k) for k in rest])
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
    rotor, cut = _split_rotor(_concatenate(rest), tower_radius, label)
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
