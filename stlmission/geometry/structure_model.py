"""The analysed structure: its parts, tower axis, blade axes and rotor frame.

The dataclasses that :func:`stlmission.geometry.structure.load_structure` returns, for a
parametric turbine and for a segmented mesh alike.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh

from stlmission.kernel.errors import GeometryError
from stlmission.model.scene import StructureSource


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
        return concatenate_meshes(list(self.parts.values()))


def concatenate_meshes(meshes: list[trimesh.Trimesh]) -> trimesh.Trimesh:
    """The meshes in one (vertices not merged)."""
    out = trimesh.util.concatenate(meshes)
    if not isinstance(out, trimesh.Trimesh):  # pragma: no cover - only for empty input
        raise GeometryError("structure: no triangles to join")
    return out
