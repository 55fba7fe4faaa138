"""The structure of a mission as analysed parts: tower, blades, hub, nacelle.

:func:`load_structure` gives a :class:`StructureModel` for either kind of structure:

* a parametric :class:`~stlmission.model.mission.Turbine`: the parts of
  :mod:`stlmission.geometry.turbine`, with the exact rotor frame;
* a :class:`~stlmission.model.mission.MeshStructure`: the file (STL, OBJ, PLY, GLB/GLTF) is
  loaded with trimesh, its vertices scaled by ``scale_m_per_unit``, rotated by
  ``yaw_deg`` about +z, then moved by ``position_m``; then it is split into parts, and
  its rotor is parked at ``rotor_azimuth_deg`` if given (blades and hub turned about the
  rotor axis, see :func:`stlmission.geometry.segmentation.park_rotor`).

A mesh is read by :mod:`stlmission.geometry.mesh_file` and split into parts by
:mod:`stlmission.geometry.segmentation` (see there for the method and its limits); the
result is the :mod:`stlmission.geometry.structure_model` dataclasses.

Leading edge. A mesh's ``rotation`` (clockwise seen from upwind by default) is checked
against the blades' geometry: the blunt nose of every blade found
(:mod:`stlmission.geometry.edges`) must face the way the blade moves in that rotation,
otherwise loading fails naming the blade. Blades with symmetric sections pass.
"""

from __future__ import annotations

import hashlib
from pathlib import Path
from typing import Any

import numpy as np
import trimesh

from stlmission.geometry.edges import check_leading_edges
from stlmission.geometry.mesh_file import (
    load_mesh,
    read_mesh_bytes,
    resolve_mesh_path,
)
from stlmission.geometry.segmentation import park_rotor, segment_mesh
from stlmission.geometry.structure_model import (
    BladeGeometry,
    StructureModel,
    TowerGeometry,
    concatenate_meshes,
)
from stlmission.geometry.turbine import rotor_frame, turbine_parts
from stlmission.kernel._files import write_output
from stlmission.kernel.errors import GeometryError
from stlmission.model.mission import MeshStructure, Mission, Turbine
from stlmission.model.scene import Scene, StructureSource

#: Public names (mesh files are read in :mod:`~stlmission.geometry.mesh_file`, split in
#: :mod:`~stlmission.geometry.segmentation`; the model is
#: :mod:`~stlmission.geometry.structure_model`).
__all__ = [
    "load_structure",
    "structure_mesh",
    "write_structure_mesh",
]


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
    model = _mesh_model(structure, path, read_mesh_bytes(path, structure.path))

    check_leading_edges(model.blades, model.rotor_axis, structure.rotation, structure.path)
    return model


def _mesh_model(structure: MeshStructure, path: Path, data: bytes) -> StructureModel:
    """The one place where a mesh file becomes the analysed structure: read and placed
    in world coordinates (:func:`load_mesh`), segmented, then its rotor parked at
    ``rotor_azimuth_deg`` when the mission asks (:func:`park_rotor`).

    Extraction, clearance, scan paths, the leading-edge check, the report and the plots
    all get the structure from here (or, for an unparked rotor, from :func:`load_mesh`
    alone), so none sees the file's rotor pose when a park is asked for.
    """
    named, whole = load_mesh(path, structure, data)
    source = StructureSource("mesh", structure.path, hashlib.sha256(data).hexdigest())
    model = segment_mesh(whole, named, source, label=structure.path, rotation=structure.rotation)
    if structure.rotor_azimuth_deg is not None:
        model = park_rotor(model, structure.rotor_azimuth_deg)
    return model


def _parametric_model(turbine: Turbine) -> StructureModel:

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
    A rotor parked by ``rotor_azimuth_deg`` is parked here too (the mesh is that of
    :func:`load_structure`, all parts concatenated).

    Raises
    ------
    GeometryError
        The mesh file is missing, unreadable, or not the file the Scene was made from.
    """
    mission = source.mission if isinstance(source, Scene) else source
    structure = mission.structure
    if isinstance(structure, Turbine):
        return concatenate_meshes(list(turbine_parts(structure).values()))
    path, data = _checked_file(source, base_dir)
    if structure.rotor_azimuth_deg is not None:
        return _mesh_model(structure, path, data).mesh  # the parked rotor
    return load_mesh(path, structure, data)[1]


def scene_structure(scene: Scene, base_dir: str | None = None) -> StructureModel:
    """The analysed structure of a Scene's mission (:func:`load_structure`), its mesh file
    (if any) checked against the Scene's sha256 as in :func:`structure_mesh`.

    Raises
    ------
    GeometryError
        As :func:`structure_mesh`, or no tower/blades are found.
    """
    structure = scene.mission.structure
    if isinstance(structure, Turbine):
        return _parametric_model(structure)
    path, data = _checked_file(scene, base_dir)
    return _mesh_model(structure, path, data)


def _checked_file(source: Scene | Mission, base_dir: str | None) -> tuple[Path, bytes]:
    """A mesh mission's file and its bytes, checked against a Scene's sha256."""
    mission = source.mission if isinstance(source, Scene) else source
    structure = mission.structure
    assert isinstance(structure, MeshStructure)
    path = resolve_mesh_path(structure, base_dir if base_dir is not None else mission.base_dir)
    data = read_mesh_bytes(path, structure.path)
    if isinstance(source, Scene) and source.structure.sha256 is not None:
        digest = hashlib.sha256(data).hexdigest()
        if digest != source.structure.sha256:
            raise GeometryError(
                f"structure.mesh.path: {structure.path}: the file changed since the targets "
                f"were extracted (sha256 {digest[:12]}... != {source.structure.sha256[:12]}...)"
            )
    return path, data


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

    write_output(raw, target)  # atomic by rename; a device or FIFO is written into
    return model
