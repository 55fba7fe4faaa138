"""Hand-made scenes for the allocation tests (no dependency on stlmission.geometry).

The geometry is a coarse stand-in for the real extraction: one obstacle box per tower,
nacelle and blade (inflated by the margin), pylon targets at the standoff from the tower
axis' radius, scan lines parallel to each blade offset by the standoff on the scanned side.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np

from stlmission.model.mission import Mission, Turbine
from stlmission.model.mission_parsing import load_mission
from stlmission.model.scene import BladeScanTask, Obstacle, PylonTask, Scene, StructureSource

SLICES = 10
MISSIONS = Path(__file__).resolve().parents[2] / "missions"


def _t(v: np.ndarray) -> tuple[float, float, float]:
    return (float(v[0]), float(v[1]), float(v[2]))


def turbine_scene(mission: Mission) -> Scene:
    t = mission.structure
    assert isinstance(t, Turbine)
    m = mission.safety.obstacle_margin_m
    base = np.asarray(t.position_m, dtype=float)
    yaw = math.radians(t.yaw_deg)
    heading = np.array([math.cos(yaw), math.sin(yaw), 0.0])
    lateral = np.array([-math.sin(yaw), math.cos(yaw), 0.0])
    up = np.array([0.0, 0.0, 1.0])
    r = t.tower_base_radius_m
    obstacles = [
        Obstacle(
            "tower",
            "tower",
            _t(base - np.array([r + m, r + m, 0])),
            _t(base + np.array([r + m, r + m, t.hub_height_m + m])),
        )
    ]
    hub = base + up * t.hub_height_m + heading * t.overhang_m
    nac = np.asarray(t.nacelle_size_m) / 2 + m
    centre = base + up * t.hub_height_m
    nac_half = np.abs(heading) * nac[0] + np.abs(lateral) * nac[1] + up * nac[2]
    obstacles.append(Obstacle("nacelle", "nacelle", _t(centre - nac_half), _t(centre + nac_half)))
    blades = []
    for b in range(t.blade_count):
        ang = math.radians(t.rotor_azimuth_deg + 360.0 * b / t.blade_count)
        axis = -math.cos(ang) * up + math.sin(ang) * lateral
        root = hub + axis * t.hub_radius_m
        tip = root + axis * t.blade_length_m
        pad = t.blade_max_chord_m / 2 + m
        # Slices, as the real extraction does, so slanted blades get tight boxes.
        cuts = np.linspace(0.0, 1.0, SLICES + 1)
        for k in range(SLICES):
            a = root + (tip - root) * cuts[k]
            e = root + (tip - root) * cuts[k + 1]
            lo = np.minimum(a, e) - pad
            hi = np.maximum(a, e) + pad
            obstacles.append(Obstacle(f"blade_{b + 1}_{k}", f"blade_{b + 1}", _t(lo), _t(hi)))
        blades.append((root, axis, pad))
    pylons = []
    if mission.pylon:
        p = mission.pylon
        for tgt in p.targets:
            az = yaw + math.radians(tgt.azimuth_deg)
            d = np.array([math.cos(az), math.sin(az), 0.0])
            c = base + up * tgt.height_m + d * (r + m + p.standoff_m)
            h = p.half_size_m
            pylons.append(
                PylonTask(
                    tgt.name, _t(c), _t(c - h), _t(c + h), p.dwell_s, p.standoff_m, p.standoff_m
                )
            )
    scans = []
    if mission.blades:
        bt = mission.blades
        for s in bt.scans:
            root, axis, pad = blades[s.blade - 1]
            normal = {
                "pressure": heading,
                "suction": -heading,
                "leading": np.cross(axis, heading),
                "trailing": -np.cross(axis, heading),
            }[s.side]
            off = normal * (pad + bt.standoff_m)
            a = root + axis * bt.span_start_m + off
            e = root + axis * bt.span_end_m + off
            lo = np.minimum(a, e) - bt.tolerance_m
            hi = np.maximum(a, e) + bt.tolerance_m
            scans.append(
                BladeScanTask(
                    s.name,
                    s.blade,
                    s.side,
                    _t(a),
                    _t(e),
                    _t(root),
                    _t(root + axis * t.blade_length_m),
                    pad,
                    pad / 2,
                    _t(normal),
                    _t(lo),
                    _t(hi),
                    bt.dwell_s,
                    bt.standoff_m,
                    bt.tolerance_m,
                    bt.max_scan_speed_mps,
                    bt.standoff_m,
                )
            )
    return Scene(
        mission, StructureSource("parametric"), tuple(obstacles), tuple(pylons), tuple(scans), 2.0
    )


def mockup_scene(**changes: object) -> Scene:
    mission = load_mission(MISSIONS / "mockup_2uav.yaml")
    if changes:
        mission = dataclasses.replace(mission, **changes)  # type: ignore[arg-type]
    return turbine_scene(mission)


def nrel_scene(**changes: object) -> Scene:
    mission = load_mission(MISSIONS / "nrel5mw_3uav.yaml")
    if changes:
        mission = dataclasses.replace(mission, **changes)  # type: ignore[arg-type]
    return turbine_scene(mission)
