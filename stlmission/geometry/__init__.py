"""Geometry: the parametric turbine, mesh loading and segmentation, target extraction.

Uses trimesh; the CLI imports this package only inside the commands that need it.
"""

from stlmission.geometry.extract import extract_from_model, extract_scene, scan_axis_angles_deg
from stlmission.geometry.segmentation import segment_mesh
from stlmission.geometry.structure import load_structure, structure_mesh, write_structure_mesh
from stlmission.geometry.structure_model import BladeGeometry, StructureModel, TowerGeometry
from stlmission.geometry.turbine import rotor_frame, side_normal, turbine_parts, turbine_scene

__all__ = [
    "BladeGeometry",
    "StructureModel",
    "TowerGeometry",
    "extract_from_model",
    "extract_scene",
    "load_structure",
    "rotor_frame",
    "scan_axis_angles_deg",
    "segment_mesh",
    "side_normal",
    "structure_mesh",
    "turbine_parts",
    "turbine_scene",
    "write_structure_mesh",
]
