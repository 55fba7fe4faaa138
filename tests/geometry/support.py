"""Missions for the geometry tests: the shipped ones and turbines unlike them."""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any

import numpy as np
import trimesh
import yaml

from stlmission.model.mission import Mission
from stlmission.model.mission_parsing import mission_from_dict

ROOT = Path(__file__).resolve().parents[2]
MISSIONS = ROOT / "missions"


def shipped(name: str) -> dict[str, Any]:
    data: dict[str, Any] = yaml.safe_load((MISSIONS / f"{name}.yaml").read_text())
    return data


def _variant(
    turbine: dict[str, Any],
    pylon_azimuths: list[float],
    scans: list[tuple[int, str]],
    *,
    standoff: float,
    half: float,
    tolerance: float,
    margin: float,
    span: tuple[float, float],
    dwell: float,
) -> dict[str, Any]:
    hub = turbine["hub_height_m"]
    extent = 1.5 * (turbine["blade_length_m"] + standoff) + 10
    px, py, _ = turbine.get("position_m", [0.0, 0.0, 0.0])
    return {
        "format_version": "1.0",
        "name": "variant",
        "horizon_s": 600,
        "robustness_threshold": 0.1,
        "workspace": {
            "min_m": [px - extent, py - extent, 0.0],
            "max_m": [px + extent, py + extent, hub + extent],
        },
        "fleet": [
            {
                "name": "d1",
                "home_m": [px - extent + 2, py - extent + 2, 1.0],
                "max_velocity_mps": [3.0, 3.0, 2.0],
                "max_acceleration_mps2": [2.0, 2.0, 1.0],
            }
        ],
        "structure": {"turbine": turbine},
        "tasks": {
            "home_half_size_m": 0.5,
            "pylon": {
                "standoff_m": standoff,
                "dwell_s": 5.0,
                "half_size_m": half,
                "targets": [
                    {"height_m": h, "azimuth_deg": a}
                    for h, a in zip(
                        np.linspace(0.2, 0.6, len(pylon_azimuths)) * hub, pylon_azimuths
                    )
                ],
            },
            "blades": {
                "standoff_m": standoff,
                "tolerance_m": tolerance,
                "dwell_s": dwell,
                "max_scan_speed_mps": 1.5,
                "span_start_m": span[0],
                "span_end_m": span[1],
                "scans": [{"blade": b, "side": s} for b, s in scans],
            },
        },
        "safety": {"separation_m": 2.0, "obstacle_margin_m": margin},
    }


def two_blade() -> dict[str, Any]:
    """A small two-blade turbine, yawed 30°, rotor turned 20° from the "blade down"."""
    turbine = {
        "position_m": [3.0, -2.0, 0.5],
        "yaw_deg": 30.0,
        "hub_height_m": 30.0,
        "tower_base_radius_m": 1.2,
        "tower_top_radius_m": 0.8,
        "nacelle_size_m": [5.0, 2.0, 2.0],
        "overhang_m": 2.5,
        "hub_radius_m": 0.8,
        "blade_count": 2,
        "blade_length_m": 20.0,
        "blade_root_chord_m": 1.2,
        "blade_max_chord_m": 1.6,
        "blade_max_chord_span_m": 4.0,
        "blade_tip_chord_m": 0.5,
        "blade_thickness_ratio": 0.25,
        "rotor_azimuth_deg": 20.0,
        # The scans were laid out for a rotor turning this way (the edges swap otherwise).
        "rotation": "counterclockwise",
    }
    scans = [(1, "pressure"), (1, "leading"), (2, "pressure"), (2, "trailing"), (2, "leading")]
    return _variant(
        turbine,
        [180, 300, 250, 135],
        scans,
        standoff=5.0,
        half=0.5,
        tolerance=0.5,
        margin=0.5,
        span=(4.0, 19.0),
        dwell=15.0,
    )


def four_blade() -> dict[str, Any]:
    """A four-blade turbine, yawed −135°, rotor turned 10°."""
    turbine = {
        "position_m": [-10.0, 5.0, 0.0],
        "yaw_deg": -135.0,
        "hub_height_m": 60.0,
        "tower_base_radius_m": 2.2,
        "tower_top_radius_m": 1.5,
        "nacelle_size_m": [9.0, 3.0, 3.5],
        "overhang_m": 4.0,
        "hub_radius_m": 1.2,
        "blade_count": 4,
        "blade_length_m": 40.0,
        "blade_root_chord_m": 2.5,
        "blade_max_chord_m": 3.2,
        "blade_max_chord_span_m": 8.0,
        "blade_tip_chord_m": 1.0,
        "blade_thickness_ratio": 0.3,
        "rotor_azimuth_deg": 10.0,
        "rotation": "counterclockwise",
    }
    # Blade 1 hangs 10° off the tower: its trailing-side scan (turning counterclockwise)
    # would sweep in front of it.
    scans = [(1, "pressure"), (1, "leading")]
    scans += [(b, s) for b in (2, 3, 4) for s in ("pressure", "leading", "trailing")]
    return _variant(
        turbine,
        [180, 280, 240, 150, 210],
        scans,
        standoff=7.0,
        half=0.8,
        tolerance=0.8,
        margin=0.8,
        span=(8.0, 38.0),
        dwell=30.0,
    )


VARIANTS = {"two_blade": two_blade, "four_blade": four_blade}


def mission(name: str, base_dir: str = ".") -> Mission:
    """A shipped mission (``mockup_2uav``, ``nrel5mw_3uav``) or a variant by name."""
    data = VARIANTS[name]() if name in VARIANTS else shipped(name)
    return mission_from_dict(data, f"<{name}>", base_dir)


def modified(name: str, path: list[Any], value: Any) -> dict[str, Any]:
    """The mission's dict with the field at ``path`` replaced."""
    data = copy.deepcopy(VARIANTS[name]() if name in VARIANTS else shipped(name))
    node = data
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = value
    return data


def as_mesh_mission(data: dict[str, Any], mesh_path: str, **pose: Any) -> dict[str, Any]:
    """The mission with its structure replaced by a mesh file."""
    out = copy.deepcopy(data)
    rotation = data["structure"].get("turbine", {}).get("rotation")
    if rotation is not None:
        pose = {"rotation": rotation, **pose}
    out["structure"] = {"mesh": {"path": mesh_path, **pose}}
    return out


def fused_turbine(parts: dict[str, trimesh.Trimesh]) -> trimesh.Trimesh:
    """The parts as ONE connected mesh: each blade, the nacelle and the tower are joined
    to their neighbour by two sliver triangles sharing vertices of both (what a
    mesh exported from CAD as a single shell looks like to connectivity)."""
    verts, faces, offsets = [], [], {}
    count = 0
    for name, part in parts.items():
        offsets[name] = count
        verts.append(part.vertices)
        faces.append(part.faces + count)
        count += len(part.vertices)
    all_verts = np.vstack(verts)

    def nearest(name: str, point: np.ndarray) -> int:
        local = int(np.argmin(np.linalg.norm(parts[name].vertices - point, axis=1)))
        return offsets[name] + local

    bridges = []

    def bridge(a: str, b: str) -> None:
        ia = nearest(a, parts[b].centroid)
        ja = offsets[a] + parts[a].vertex_neighbors[ia - offsets[a]][0]
        ib = nearest(b, all_verts[ia])
        jb = offsets[b] + parts[b].vertex_neighbors[ib - offsets[b]][0]
        bridges.extend([[ia, ja, ib], [ib, jb, ia]])

    bridge("tower", "nacelle")
    bridge("hub", "nacelle")
    for name in parts:
        if name.startswith("blade"):
            bridge(name, "hub")
    return trimesh.Trimesh(all_verts, np.vstack([*faces, np.array(bridges)]), process=True)
