"""The parametric turbine: closed parts and the documented rotor/blade conventions."""

from __future__ import annotations

import math

import numpy as np
import pytest

from stlmission.geometry import rotor_frame, side_normal, turbine_parts
from stlmission.geometry.turbine import BLADE_SEGMENTS, blade_chord
from stlmission.model.mission import Turbine


@pytest.mark.parametrize("blades", [1, 2, 3, 4])
def test_parts_are_named_closed_and_outward(blades: int) -> None:
    parts = turbine_parts(Turbine(blade_count=blades, yaw_deg=17.0, rotor_azimuth_deg=33.0))
    assert list(parts) == ["tower", "nacelle", "hub"] + [f"blade_{i + 1}" for i in range(blades)]
    for name, mesh in parts.items():
        assert mesh.is_watertight, name
        assert mesh.volume > 0, name


def test_rotor_conventions() -> None:
    t = Turbine(yaw_deg=90.0, rotor_azimuth_deg=0.0, blade_count=4, position_m=(1.0, 2.0, 3.0))
    frame = rotor_frame(t)
    np.testing.assert_allclose(frame.axis, [0, 1, 0], atol=1e-12)  # heading 90° = +y
    np.testing.assert_allclose(frame.hub_centre, [1, 2 + t.overhang_m, 3 + t.hub_height_m])
    # Blade 1 down; azimuth grows right-handedly about n: blade 2 (90°) along l = ẑ × n.
    np.testing.assert_allclose(frame.blade_directions[0], [0, 0, -1], atol=1e-12)
    np.testing.assert_allclose(
        frame.blade_directions[1], np.cross([0, 0, 1], frame.axis), atol=1e-12
    )
    np.testing.assert_allclose(frame.blade_directions[2], [0, 0, 1], atol=1e-12)
    b = frame.blade_directions[0]
    np.testing.assert_allclose(side_normal(frame.axis, b, "pressure"), frame.axis, atol=1e-12)
    np.testing.assert_allclose(side_normal(frame.axis, b, "suction"), -frame.axis, atol=1e-12)
    # Clockwise seen from upwind (the default) the blade moves against growing azimuth.
    motion = -np.cross(frame.axis, b)
    np.testing.assert_allclose(side_normal(frame.axis, b, "leading"), motion)
    np.testing.assert_allclose(side_normal(frame.axis, b, "trailing"), -motion)
    ccw = "counterclockwise"
    np.testing.assert_allclose(side_normal(frame.axis, b, "leading", ccw), -motion)
    np.testing.assert_allclose(side_normal(frame.axis, b, "pressure", ccw), frame.axis, atol=1e-12)


def test_leading_edge_of_the_parked_rotor_facing_minus_x() -> None:
    """The mesh README's example: rotor facing −x (yaw 180°), blade 1 down, clockwise
    seen from upwind: blade 1's leading edge faces +y; blade 2 (at 120°, up and towards
    −y: at 2 o'clock seen from upwind) moves down and to the right (−y), towards 4."""
    t = Turbine(yaw_deg=180.0)
    frame = rotor_frame(t)
    b1, b2 = frame.blade_directions[:2]
    np.testing.assert_allclose(side_normal(frame.axis, b1, "leading"), [0, 1, 0], atol=1e-12)
    np.testing.assert_allclose(side_normal(frame.axis, b1, "pressure"), [-1, 0, 0], atol=1e-12)
    np.testing.assert_allclose(b2, [0, -np.sin(np.radians(120)), 0.5], atol=1e-12)
    lead2 = side_normal(frame.axis, b2, "leading")
    np.testing.assert_allclose(lead2, [0, -0.5, -np.sin(np.radians(120))], atol=1e-12)


def test_dimensions_of_the_nrel_turbine() -> None:
    t = Turbine()
    parts = turbine_parts(t)
    tower = parts["tower"]
    assert tower.bounds[0, 2] == pytest.approx(0.0)
    assert tower.bounds[1, 2] == pytest.approx(t.hub_height_m - t.nacelle_size_m[2] / 2)
    assert np.linalg.norm(tower.vertices[:, :2], axis=1).max() == pytest.approx(3.0)
    frame = rotor_frame(t)
    # The tip of blade 1 is hub_radius + blade_length below the hub centre.
    assert parts["blade_1"].bounds[0, 2] == pytest.approx(
        t.hub_height_m - t.hub_radius_m - t.blade_length_m
    )
    # The nacelle lies mostly behind the hub, above the tower axis.
    nacelle = parts["nacelle"]
    along = (nacelle.vertices - frame.hub_centre) @ frame.axis
    assert along.max() < 0 < -along.min()
    assert nacelle.bounds[0, 2] == pytest.approx(tower.bounds[1, 2])


@pytest.mark.parametrize("span", [0.0, 5.0, 12.5, 40.0, 61.5])
def test_blade_section_apexes_are_vertices(span: float) -> None:
    t = Turbine(yaw_deg=-30.0, rotor_azimuth_deg=50.0)
    frame = rotor_frame(t)
    blade = turbine_parts(t)["blade_2"]
    b = frame.blade_directions[1]
    root = frame.hub_centre + t.hub_radius_m * b
    chord = blade_chord(t, span)
    n = frame.axis
    c = np.cross(n, b)
    for side, extent in (("leading", chord / 2), ("pressure", t.blade_thickness_ratio * chord / 2)):
        apex = root + span * b + extent * side_normal(n, b, side)
        if span in (0.0, 12.5, 61.5):  # ring stations: the apex is a vertex
            assert np.linalg.norm(blade.vertices - apex, axis=1).min() < 1e-9
    assert BLADE_SEGMENTS % 4 == 0
    assert np.dot(c, n) == pytest.approx(0.0)


def test_planform_is_piecewise_linear() -> None:
    t = Turbine()
    assert blade_chord(t, 0.0) == pytest.approx(t.blade_root_chord_m)
    assert blade_chord(t, t.blade_max_chord_span_m) == pytest.approx(t.blade_max_chord_m)
    assert blade_chord(t, t.blade_length_m) == pytest.approx(t.blade_tip_chord_m)
    mid = 0.5 * (t.blade_max_chord_span_m + t.blade_length_m)
    assert blade_chord(t, mid) == pytest.approx(0.5 * (t.blade_max_chord_m + t.blade_tip_chord_m))
    assert math.isfinite(blade_chord(t, 3.0))
