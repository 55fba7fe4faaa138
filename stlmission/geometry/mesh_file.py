"""Structure mesh files: path, reading, world transform, named parts.

A :class:`~stlmission.model.mission.MeshStructure` file (STL, OBJ, PLY, GLB/GLTF, OFF) is read
with trimesh (``process=False`` until its vertices are checked finite), its vertices
scaled by ``scale_m_per_unit``, rotated by ``yaw_deg`` about +z, then moved by
``position_m`` (:func:`mesh_transform`). A scene file's geometries are also grouped by
part name when the names say which part is which (see
:mod:`stlmission.geometry.segmentation`).
"""

from __future__ import annotations

import hashlib
import math
import re
from pathlib import Path
from typing import Any

import numpy as np
import trimesh

from stlmission.geometry.structure_model import concatenate_meshes
from stlmission.kernel._files import read_input_bytes
from stlmission.kernel.errors import EnvironmentFailure, GeometryError, InputError
from stlmission.model.mission import MeshStructure
from stlmission.model.scene import Scene

MESH_SUFFIXES = (".stl", ".obj", ".ply", ".glb", ".gltf", ".off")


def resolve_mesh_path(structure: MeshStructure, base_dir: str) -> Path:
    """The mesh file's path, a relative one resolved against the mission's folder."""
    path = Path(structure.path).expanduser()
    return path if path.is_absolute() else Path(base_dir) / path


#: Most triangles accepted in a structure mesh (the shipped meshes have < 100,000).
MAX_MESH_FACES = 2_000_000


def read_mesh_bytes(path: Path, written: str) -> bytes:
    """The bytes of the mesh file at ``path`` (``written``: the path as the mission gave
    it, for messages); a missing or unreadable file is a :class:`GeometryError`."""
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


def load_mesh(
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
    whole = concatenate_meshes([m for _, m in meshes])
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
    return {k: concatenate_meshes(v) for k, v in groups.items()}
