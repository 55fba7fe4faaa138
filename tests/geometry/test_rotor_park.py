"""Parking a mesh turbine's rotor (``structure.mesh.rotor_azimuth_deg``, issue #18): the
field's parsing, and the turned real IEA 15-MW mesh checked against an independent
rotation of the file's raw vertices."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
import trimesh
import yaml
from scipy.spatial import cKDTree

from stlmission.geometry import load_structure, structure_mesh
from stlmission.geometry.segmentation import blade_azimuth_deg, park_rotor
from stlmission.kernel.errors import GeometryError, MissionError
from stlmission.model.mission import MeshStructure, Mission, RotationSense
from stlmission.model.mission_parsing import load_mission, mission_from_dict

ROOT = Path(__file__).resolve().parents[2]
MISSION = ROOT / "missions" / "iea15_mesh_4uav.yaml"
GLB = ROOT / "missions" / "meshes" / "iea15_turbine.glb"
#: The file's frame (missions/meshes/README.md): rotor axis −x (towards upwind), hub
#: centre (−10, 0, 150), no tilt, no cone; blade 1 points straight down.
AXIS = np.array([-1.0, 0.0, 0.0])
HUB = np.array([-10.0, 0.0, 150.0])


def _parked(azimuth: float | None, rotation: RotationSense = "clockwise") -> Mission:
    m = load_mission(MISSION)
    assert isinstance(m.structure, MeshStructure)
    structure = dataclasses.replace(m.structure, rotor_azimuth_deg=azimuth, rotation=rotation)
    return dataclasses.replace(m, structure=structure)


def _raw_part(name: str) -> np.ndarray:
    """The vertices of one named part of the GLB, read with trimesh alone."""
    scene = trimesh.load(GLB, force="scene")
    assert isinstance(scene, trimesh.Scene)
    out = []
    for node in scene.graph.nodes_geometry:
        transform, geom = scene.graph[node]
        if name in (node, geom):
            out.append(trimesh.transform_points(scene.geometry[geom].vertices, transform))
    assert out, name
    return np.vstack(out)


def _rodrigues(points: np.ndarray, axis: np.ndarray, centre: np.ndarray, deg: float) -> np.ndarray:
    """``points`` turned right-handedly by ``deg`` about the line ``centre + t·axis``."""
    k = axis / np.linalg.norm(axis)
    a = math.radians(deg)
    v = points - centre
    return centre + (
        v * math.cos(a) + np.cross(k, v) * math.sin(a) + np.outer(v @ k, k) * (1 - math.cos(a))
    )


def _tip_azimuth(vertices: np.ndarray) -> float:
    """Azimuth (from straight down, counter-clockwise seen from upwind) of the vertex
    farthest from the hub in the rotor plane."""
    rel = vertices - HUB
    rel = rel - np.outer(rel @ AXIS, AXIS)
    tip = rel[np.argmax(np.linalg.norm(rel, axis=1))]
    lateral = np.cross([0.0, 0.0, 1.0], AXIS)
    return math.degrees(math.atan2(float(tip @ lateral), float(-tip[2])))


# ------------------------------------------------------------------------ the field


def _load_with(tmp_path: Path, value: object) -> Mission:
    data = yaml.safe_load(MISSION.read_text())
    data["structure"]["mesh"]["rotor_azimuth_deg"] = value
    path = tmp_path / "m.yaml"
    path.write_text(yaml.safe_dump(data))
    return load_mission(path)


@pytest.mark.parametrize("value", [60, -60.5, 420.0, 0])
def test_rotor_azimuth_is_read_and_round_trips(tmp_path: Path, value: float) -> None:
    m = _load_with(tmp_path, value)
    assert isinstance(m.structure, MeshStructure)
    assert m.structure.rotor_azimuth_deg == float(value)
    again = mission_from_dict(m.to_dict(), "round trip")
    assert again == m and again.to_dict()["structure"]["mesh"]["rotor_azimuth_deg"] == value


def test_an_unset_rotor_azimuth_keeps_the_file_pose_and_is_not_written(tmp_path: Path) -> None:
    data = yaml.safe_load(MISSION.read_text())
    del data["structure"]["mesh"]["rotor_azimuth_deg"]
    m = mission_from_dict(data, "<no azimuth>", str(MISSION.parent))
    assert isinstance(m.structure, MeshStructure) and m.structure.rotor_azimuth_deg is None
    assert "rotor_azimuth_deg" not in m.to_dict()["structure"]["mesh"]
    explicit = _load_with(tmp_path, None).structure  # an explicit null: the same
    assert isinstance(explicit, MeshStructure) and explicit.rotor_azimuth_deg is None


@pytest.mark.parametrize(
    ("value", "expected"),
    [
        (float("nan"), "expected a finite number, got nan"),
        (float("inf"), "expected a finite number, got inf"),
        ("sixty", "expected a number, got the string 'sixty'"),
        (True, "expected a number, got the boolean true"),
        ([60, 0], "expected a number, got a list of 2 items"),
    ],
)
def test_bad_rotor_azimuth_is_a_one_line_error_naming_file_and_field(
    tmp_path: Path, value: object, expected: str
) -> None:
    with pytest.raises(MissionError) as info:
        _load_with(tmp_path, value)
    message = str(info.value)
    assert message == f"{tmp_path / 'm.yaml'}: structure.mesh.rotor_azimuth_deg: {expected}"


def test_the_dataclass_refuses_a_non_finite_azimuth() -> None:
    with pytest.raises(ValueError, match=r"Expected finite rotor_azimuth_deg\."):
        MeshStructure("x.glb", rotor_azimuth_deg=math.inf)


# ------------------------------------------------------------------------ the geometry


def test_the_parked_blades_are_the_files_blades_turned_about_the_rotor_axis() -> None:
    unparked = load_structure(_parked(None))
    model = load_structure(_parked(60.0))
    before = blade_azimuth_deg(unparked.blades[0].direction, unparked.rotor_axis)
    assert abs(before) < 0.5  # blade 1 points (nearly) straight down in the file
    # Independently of the planner: the raw file's vertices, turned with numpy about the
    # rotor axis of the file's README by the same angle, are the parked blade 1 and hub.
    for part in ("blade_1", "blade_2", "blade_3", "hub"):
        expected = _rodrigues(_raw_part(part), AXIS, HUB, 60.0 - before)
        gap, _ = cKDTree(expected).query(model.parts[part].vertices)
        # 10 µm over 117 m: the segmented axis is −x to 1.4e-8 rad, not exactly.
        assert float(gap.max()) < 1e-5, part
    for part in ("tower", "nacelle"):
        assert np.array_equal(model.parts[part].vertices, unparked.parts[part].vertices)
    # Blade 1's tip is where the angle says (its tip vertex, not the segmented axis).
    tips = [_tip_azimuth(model.parts[f"blade_{k}"].vertices) for k in (1, 2, 3)]
    assert tips[0] == pytest.approx(60.0, abs=0.5)
    assert tips[1] == pytest.approx(180.0, abs=0.5) or tips[1] == pytest.approx(-180.0, abs=0.5)
    assert tips[2] == pytest.approx(-60.0, abs=0.5)
    # Its segmented axis exactly; the frame does not move; the blades keep their numbers.
    angles = [blade_azimuth_deg(b.direction, model.rotor_axis) for b in model.blades]
    assert angles[0] == pytest.approx(60.0, abs=1e-9)
    assert [b.number for b in model.blades] == [1, 2, 3]
    assert np.allclose(model.hub_centre, unparked.hub_centre)
    assert np.allclose(model.rotor_axis, unparked.rotor_axis)
    assert model.parts["blade_1"] is model.blades[0].mesh


def test_parking_at_the_files_own_azimuth_is_the_identity() -> None:
    unparked = load_structure(_parked(None))
    here = blade_azimuth_deg(unparked.blades[0].direction, unparked.rotor_axis)
    assert park_rotor(unparked, here) is unparked  # a turn by exactly 0
    again = load_structure(_parked(here + 360.0))
    for name, mesh in unparked.parts.items():
        assert np.allclose(again.parts[name].vertices, mesh.vertices, atol=1e-9), name


def test_every_consumer_mesh_is_the_parked_one() -> None:
    mission = _parked(60.0)
    model = load_structure(mission)
    mesh = structure_mesh(mission)  # clearance, report, plots
    assert np.allclose(mesh.bounds, model.mesh.bounds)
    assert mesh.bounds[1, 2] > 265.0  # blade 2 stands up: its tip near 150 + 121 m
    assert structure_mesh(_parked(None)).bounds[1, 2] < 215.0


def test_the_leading_edge_check_sees_the_parked_blades() -> None:
    with pytest.raises(GeometryError, match=r"blunt nose .* of blade 1"):
        load_structure(_parked(60.0, rotation="counterclockwise"))


def test_the_targets_artefact_records_the_park_and_a_later_stage_parks_again(
    tmp_path: Path,
) -> None:
    from stlmission.application.stages import load_scene, save_document, targets_stage
    from stlmission.model.mission import BladeScan

    m = _parked(60.0)
    assert m.blades is not None
    m = dataclasses.replace(
        m, pylon=None, blades=dataclasses.replace(m.blades, scans=(BladeScan("s", 1, "suction"),))
    )
    _, doc = targets_stage(m)
    save_document(doc, tmp_path / "targets.json")
    scene = load_scene(str(tmp_path / "targets.json"))
    assert isinstance(scene.mission.structure, MeshStructure)
    assert scene.mission.structure.rotor_azimuth_deg == 60.0
    assert scene.structure.sha256 is not None  # the file's bytes, unchanged by the park
    # The mesh a later stage (report, plots) measures on, from the artefact alone.
    mesh = structure_mesh(scene, base_dir=str(MISSION.parent))
    assert np.allclose(mesh.bounds, load_structure(m).mesh.bounds)
