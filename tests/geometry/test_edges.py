"""The leading edge of a meshed blade is found geometrically and checked against the
declared rotation (issue #18)."""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np
import pytest

from stlmission.geometry import load_structure
from stlmission.geometry.edges import nose_votes
from stlmission.geometry.turbine import side_normal
from stlmission.kernel.errors import GeometryError
from stlmission.model.mission import MeshStructure, Turbine
from tests.geometry.support import mission

IEA_MESH = Path(__file__).resolve().parents[2] / "missions" / "meshes" / "iea15_turbine.glb"


def _iea(rotation: str) -> object:
    import dataclasses

    m = mission("mockup_2uav")
    return dataclasses.replace(m, structure=MeshStructure(str(IEA_MESH), rotation=rotation))


def test_iea_blade_noses_lead_clockwise() -> None:
    model = load_structure(_iea("clockwise"))  # type: ignore[arg-type]
    assert model.rotation == "clockwise"
    for blade in model.blades:
        votes = nose_votes(blade, model.rotor_axis)
        assert votes.away_from_c == 7 and votes.towards_c == 0
    # The mesh README: the down-pointing blade 1 leads towards +y.
    b1 = model.blades[0]
    lead = side_normal(model.rotor_axis, b1.direction, "leading", model.rotation)
    np.testing.assert_allclose(lead, [0, 1, 0], atol=0.03)


def test_iea_mesh_declared_counterclockwise_is_an_error() -> None:
    with pytest.raises(
        GeometryError,
        match=r"structure\.mesh\.rotation: .*declared "
        r"counterclockwise.*blunt nose \(leading edge\) of blade 1",
    ):
        load_structure(_iea("counterclockwise"))  # type: ignore[arg-type]


def test_the_nose_is_the_blunt_end_whatever_the_blade_direction() -> None:
    """Independent of the mesh: the nose of every IEA section is the end of the chord
    nearest the section's thickest point (an airfoil's maximum thickness is at about
    30 % chord from the nose)."""
    from trimesh.intersections import mesh_plane

    model = load_structure(_iea("clockwise"))  # type: ignore[arg-type]
    blade = model.blades[1]
    b = blade.direction
    lead = side_normal(model.rotor_axis, b, "leading", "clockwise")
    for frac in (0.4, 0.6, 0.8):
        origin = blade.root + frac * blade.length * b
        pts = mesh_plane(blade.mesh, b, origin).reshape(-1, 3) - origin
        t = pts @ lead
        across = pts @ model.rotor_axis
        # Thickest station of the chord: the t bin with the largest spread across.
        bins = np.linspace(t.min(), t.max(), 21)
        spread = [
            np.ptp(across[(t >= lo) & (t <= hi)]) if np.any((t >= lo) & (t <= hi)) else 0.0
            for lo, hi in itertools.pairwise(bins)
        ]
        thickest = 0.5 * (bins[int(np.argmax(spread))] + bins[int(np.argmax(spread)) + 1])
        assert thickest > 0.5 * (t.min() + t.max())  # nearer the +lead end


def test_symmetric_sections_do_not_vote() -> None:
    model = load_structure(mission("nrel5mw_3uav"))
    for blade in model.blades:
        votes = nose_votes(blade, model.rotor_axis)
        assert votes.nose_sign == 0.0 and votes.undecided == 7


def test_rotation_is_validated() -> None:
    with pytest.raises(ValueError, match="rotation"):
        Turbine(rotation="sideways")  # type: ignore[arg-type]
