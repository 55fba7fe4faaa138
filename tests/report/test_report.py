"""Report numbers on a hand-made plan whose answers are known analytically."""

from __future__ import annotations

import math

import pytest

from stlmission.geometry.clearance import mesh_clearance
from stlmission.report import Report, box_signed_distance, make_report
from tests.report.handmade import PEAK_ACCEL, V, box_mesh, handmade_plan


@pytest.fixture(scope="module")
def report() -> Report:
    return make_report(handmade_plan(), mesh=box_mesh())


def test_peaks_match_the_primitive_analytically(report: Report) -> None:
    uav1 = report.checks.dynamics[0]
    assert uav1.drone == "uav1" and uav1.passed
    assert uav1.exact_peak_velocity_mps == pytest.approx((V, 0.0, 0.0), abs=1e-12)
    assert uav1.peak_velocity_mps[0] == pytest.approx(V, abs=1e-12)
    assert uav1.exact_peak_acceleration_mps2[0] == pytest.approx(PEAK_ACCEL, rel=1e-12)
    # The fine samples come close to, but never above, the analytic peak.
    assert uav1.peak_acceleration_mps2[0] <= PEAK_ACCEL
    assert uav1.peak_acceleration_mps2[0] == pytest.approx(PEAK_ACCEL, rel=1e-4)
    # At τ = 1 − 1/√3 of one of the four segments with |Δ| = 8/15·V·T (ties up to rounding).
    peak_time = uav1.peak_acceleration_time_s[0]
    assert int(peak_time) in (2, 7, 8, 13)
    assert peak_time % 1.0 == pytest.approx(1 - 1 / math.sqrt(3), abs=0.01)
    assert uav1.continuity_residual_mps == 0.0


def test_distances_are_the_known_closest_approaches(report: Report) -> None:
    sep = report.checks.separation
    assert sep.passed and sep.drones == ("uav1", "uav2")
    assert sep.min_m == pytest.approx(1.0, abs=1e-12)
    assert sep.time_s == pytest.approx(8.0, abs=1e-9)
    obstacles = report.checks.obstacles
    assert obstacles.min_m == pytest.approx(math.hypot(0.5, 1.0), abs=1e-12)
    assert obstacles.drones == ("uav2",) and obstacles.against == "box_1"
    structure = report.checks.structure
    assert structure is not None and structure.passed
    assert structure.min_m == pytest.approx(math.hypot(0.5, 1.0), abs=1e-9)
    assert report.checks.workspace.min_m == pytest.approx(2.0, abs=1e-12)  # z = 2 m above floor


def test_clause_robustness_and_verdict(report: Report) -> None:
    by_name = {c.name: c for c in report.clauses}
    assert set(by_name) == {
        "workspace_uav1",
        "workspace_uav2",
        "obstacles_uav1",
        "obstacles_uav2",
        "separation_uav1_uav2",
        "home_uav1",
        "home_uav2",
    }
    sep = by_name["separation_uav1_uav2"]
    assert sep.kind == "separation" and sep.robustness == pytest.approx(0.2, abs=1e-12)
    assert sep.worst_time_s == 8.0 and sep.drones == ("uav1", "uav2")
    assert by_name["obstacles_uav2"].robustness == pytest.approx(1.0)  # L∞: y gap of 1 m
    assert by_name["home_uav1"].robustness == pytest.approx(0.25)
    assert report.robustness == pytest.approx(0.2, abs=1e-12)
    assert report.passed and report.reason is None


def test_durations(report: Report) -> None:
    uav1 = report.durations.drones[0]
    # Back in the 0.25 m home box when x < -2.75 m on the cruise back: t = 12 + 0.4833/0.5.
    assert uav1.arrival_home_s == pytest.approx(12 + (2.75 - 2.2666667) / V, abs=0.011)
    assert uav1.distance_m == pytest.approx(5.0, abs=1e-9)
    assert uav1.task_time_s == 1.0 and uav1.tasks == 1
    assert uav1.idle_time_s >= 2.0
    total = uav1.task_time_s + uav1.transit_time_s + uav1.idle_time_s
    assert total == pytest.approx(uav1.duration_s, abs=0.02)
    assert report.durations.overall_s == uav1.duration_s
    assert [t.task for t in report.durations.tasks] == ["look_b", "look_a", "look_c"]


def test_violated_separation_names_the_clause_pair_and_time() -> None:
    bad = make_report(handmade_plan(offset_m=0.5), mesh=box_mesh())
    assert not bad.satisfied
    sep = next(c for c in bad.clauses if c.kind == "separation")
    assert not sep.satisfied and sep.robustness == pytest.approx(-0.3, abs=1e-12)
    assert sep.drones == ("uav1", "uav2") and sep.worst_time_s == 8.0
    assert bad.checks.separation.min_m == pytest.approx(0.5, abs=1e-12)
    assert not bad.checks.separation.passed
    assert bad.reason is not None
    assert bad.reason.startswith("clause separation_uav1_uav2 (separation, uav1, uav2)")
    assert "t = 8.00 s" in bad.reason


def test_acceleration_over_the_limit_fails_the_check() -> None:
    bad = make_report(handmade_plan(accel_limit_x=0.5), check_structure=False)
    assert bad.robustness == pytest.approx(0.2)  # the formula does not see limits
    assert not bad.satisfied and not bad.checks.dynamics[0].passed
    assert bad.reason is not None and bad.reason.startswith("acceleration uav1 |a_x| 0.7698")
    assert bad.checks.structure is None


def test_box_signed_distance_inside_and_outside() -> None:
    import numpy as np

    p = np.array([[0.5, 0.5, 0.5], [2.0, 0.5, 0.5], [2.0, 2.0, 0.5]])
    d = box_signed_distance(p, (0, 0, 0), (1, 1, 1))
    assert d == pytest.approx([-0.5, 1.0, math.sqrt(2.0)])


def test_mesh_clearance_is_exact_and_prunes() -> None:
    import numpy as np
    import trimesh

    mesh = trimesh.creation.icosphere(subdivisions=3, radius=1.0)
    rng = np.random.default_rng(1)
    points = rng.normal(size=(3000, 3))
    points *= (3.0 + rng.uniform(size=(3000, 1))) / np.linalg.norm(points, axis=1, keepdims=True)
    points[1234] = [0.0, 0.0, 1.5]
    value, index, queries = mesh_clearance(mesh, points)
    _, brute, _ = trimesh.proximity.closest_point(mesh, points)
    assert value == pytest.approx(float(brute.min()), abs=1e-12)
    assert index == 1234
    assert queries < 200


def test_mesh_clearance_on_tracks_is_exact_with_few_queries() -> None:
    """Two dense trajectories hugging a sphere: the exact queries bound their neighbours
    (1-Lipschitz), so the minimum is exact while most samples are never queried."""
    import numpy as np
    import trimesh

    mesh = trimesh.creation.icosphere(subdivisions=3, radius=1.0)
    t = np.linspace(0.0, 2 * np.pi, 4000)
    radius = 1.6 + 0.3 * np.cos(3 * t)
    tracks = [
        np.column_stack([radius * np.cos(t), radius * np.sin(t), 0.1 * np.sin(5 * t)]),
        np.column_stack([radius * np.cos(t), 0.2 + 0.0 * t, radius * np.sin(t)]),
    ]
    points = np.concatenate(tracks)
    _, brute, _ = trimesh.proximity.closest_point(mesh, points)
    value, index, queries = mesh_clearance(mesh, points, len(t))
    assert value == pytest.approx(float(brute.min()), abs=1e-12)
    assert brute[index] == pytest.approx(float(brute.min()), abs=1e-12)
    assert queries < len(points) // 4
    # Without the track length the bounds stay valid (only looser at the seam).
    assert mesh_clearance(mesh, points)[0] == pytest.approx(value, abs=1e-12)


def test_report_keeps_its_names_without_loading_trimesh() -> None:
    """The package re-exports what the module did; trimesh loads only with the mesh check."""
    import subprocess
    import sys

    code = (
        "import sys, stlmission.report as r\n"
        "assert 'trimesh' not in sys.modules\n"
        "from stlmission.model.plan import fine_samples\n"
        "from stlmission.geometry.clearance import mesh_clearance\n"
        "assert r.mesh_clearance is mesh_clearance and r.fine_samples is fine_samples\n"
        "assert all(hasattr(r, name) for name in r.__all__)\n"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
