"""The shipped IEA 15-MW mesh mission (issue #18), checked on the mesh independently of
the planner: scan paths at the standoff on their side, the leading edge on the blunt
nose, blade 1's suction side blocked by the tower as the file parks the rotor and free
once the mission parks it in a "Y"; and (slow) the whole mission planned and every sweep
measured at 100 Hz."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
import trimesh

from stlmission.geometry import extract_scene, load_structure
from stlmission.geometry.turbine import side_normal
from stlmission.model.mission import BladeScan, Mission
from stlmission.model.mission_parsing import load_mission

MISSION = Path(__file__).resolve().parents[2] / "missions" / "iea15_mesh_4uav.yaml"


def _with_scans(*scans: BladeScan) -> Mission:
    m = load_mission(MISSION)
    assert m.blades is not None and m.pylon is not None
    blades = dataclasses.replace(m.blades, scans=scans)
    return dataclasses.replace(m, blades=blades, pylon=None)


def test_scan_paths_sit_at_the_standoff_on_their_side_of_the_real_blade() -> None:
    m = _with_scans(BladeScan("b2_leading", 2, "leading"), BladeScan("b2_pressure", 2, "pressure"))
    scene = extract_scene(m)
    model = load_structure(m)
    blade = model.blades[1]
    query = trimesh.proximity.ProximityQuery(blade.mesh)
    for scan in scene.scans:
        assert scan.tube_radius_m is not None
        spans, points = np.array(scan.path_spans_m), np.array(scan.path_m)
        # Dense along the path (10 points per piece), not only at the stations.
        w = np.linspace(0, 1, 11)[:-1]
        dense = points[:-1, None] * (1 - w[None, :, None]) + points[1:, None] * w[None, :, None]
        dense = np.vstack([dense.reshape(-1, 3), points[-1:]])
        q, d, _ = query.on_surface(dense)
        # The tube around the path stays in the band 15 ± 2 m, to 1 cm: the deviation
        # behind the tube radius is measured at the quarter points, here at tenths.
        excess = float(np.max(np.abs(d - 15.0) + scan.tube_radius_m - 2.0))
        assert excess <= 0.01, (scan.name, excess)
        v = side_normal(model.rotor_axis, blade.direction, scan.side, "clockwise")
        away = (dense - q) / d[:, None]
        assert np.all(away @ v > np.cos(np.radians(45)))
        assert spans[0] <= 40.0 - 2.0 + 1e-9 and spans[-1] >= 110.0 + 2.0 - 1e-9
    # The leading path faces the blunt nose: at mid span, the section is much thicker
    # near the chord end nearest the path than near the other end (the sharp edge).
    from trimesh.intersections import mesh_plane

    lead = scene.scans[0]
    s = 75.0
    origin = blade.root + s * blade.direction
    pts = mesh_plane(blade.mesh, blade.direction, origin).reshape(-1, 3)
    path = np.array(lead.path_m)
    p = np.array([np.interp(s, lead.path_spans_m, path[:, j]) for j in range(3)])
    nearest = pts[np.argmin(np.linalg.norm(pts - p, axis=1))]
    farthest = pts[np.argmax(np.linalg.norm(pts - nearest, axis=1))]  # the other chord end
    chord = farthest - nearest
    t = (pts - nearest) @ chord / (chord @ chord)
    across = np.cross(blade.direction, chord / np.linalg.norm(chord))
    width_near = np.ptp(pts[(t > 0.02) & (t < 0.08)] @ across)
    width_far = np.ptp(pts[(t > 0.92) & (t < 0.98)] @ across)
    assert width_near > 2 * width_far


def test_blade1_suction_faces_the_tower_as_the_file_parks_the_rotor() -> None:
    from stlmission.kernel.errors import InfeasibleError
    from stlmission.model.mission import MeshStructure

    m = _with_scans(BladeScan("b1s", 1, "suction"))
    assert isinstance(m.structure, MeshStructure) and m.structure.rotor_azimuth_deg == 60.0
    as_filed = dataclasses.replace(m.structure, rotor_azimuth_deg=None)
    with pytest.raises(InfeasibleError, match=r"b1s"):
        extract_scene(dataclasses.replace(m, structure=as_filed))


def test_the_shipped_park_frees_blade1_suction_from_the_tower() -> None:
    m = _with_scans(BladeScan("b1s", 1, "suction"))
    scene = extract_scene(m)
    model = load_structure(m)
    (scan,) = scene.scans
    path = np.array(scan.path_m)
    _, d_tower, _ = trimesh.proximity.ProximityQuery(model.parts["tower"]).on_surface(path)
    _, d_blade, _ = trimesh.proximity.ProximityQuery(model.parts["blade_1"]).on_surface(path)
    assert float(d_tower.min()) > 30.0  # the blade at 60° is well clear of the tower
    assert np.all(np.abs(d_blade - 15.0) <= 2.0)


@pytest.mark.slow
def test_the_whole_iea_mission_sweeps_every_side() -> None:
    from stlmission.allocation import allocate
    from stlmission.geometry.coverage import scan_coverage
    from stlmission.refinement import problem_from_allocation, refine

    m = load_mission(MISSION)
    plan = refine(problem_from_allocation(allocate(extract_scene(m))))
    assert plan.passed, plan.reason
    rows = scan_coverage(plan, load_structure(m))
    assert len(rows) == 12  # all four sides of the three blades (the rotor parked)
    for row in rows:
        assert row.passed, row.row()
        assert row.covered_fraction == 1.0
        assert row.min_distance_m >= 13.0 and row.max_distance_m <= 17.0
