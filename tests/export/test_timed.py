"""Time-exact exports (Crazyflie polynomials, PX4 setpoints, CSV) read back by parsers
written here from the published formats, not by the writer's code, against the plan."""

from __future__ import annotations

import csv
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from stlmission.export import REPORT_NAME, export_plan, launch_point
from stlmission.kernel.artefacts import load_document
from tests.export.conftest import plan_mission

RATE = 100.0


def crazyswarm_read(path: Path) -> list[dict[str, Any]]:
    """uav_trajectory CSV: Duration, then x^0..x^7, y^0..y^7, z^0..z^7, yaw^0..yaw^7."""
    with path.open(newline="") as fh:
        rows = list(csv.DictReader(fh))
    return [
        {
            "duration": float(r["Duration"]),
            **{a: [float(r[f"{a}^{j}"]) for j in range(8)] for a in ("x", "y", "z", "yaw")},
        }
        for r in rows
    ]


def crazyswarm_eval(pieces: list[dict[str, Any]], t: float) -> np.ndarray:
    """Position at time ``t`` from the trajectory start, Horner per axis."""
    start = 0.0
    for k, piece in enumerate(pieces):
        if t <= start + piece["duration"] or k == len(pieces) - 1:
            local = t - start
            return np.array([np.polyval(piece[a][::-1], local) for a in ("x", "y", "z")])
        start += piece["duration"]
    raise AssertionError("no piece")


def px4_read(path: Path) -> dict[str, np.ndarray]:
    """TrajectorySetpoint rows: timestamp (us), position[i], velocity[i], ... (NED)."""
    with path.open(newline="") as fh:
        rows = list(csv.DictReader(fh))
    t = np.array([int(r["timestamp"]) for r in rows]) * 1e-6
    field = {
        name: np.array([[float(r[f"{name}[{i}]"]) for i in range(3)] for r in rows])
        for name in ("position", "velocity", "acceleration", "jerk")
    }
    return {"t": t, **field, "yaw": np.array([float(r["yaw"]) for r in rows])}


def _fine(wp: Any) -> np.ndarray:
    n = math.floor((wp.end_time_s - wp.start_time_s) * RATE + 1e-9)
    return wp.start_time_s + np.arange(n + 1) / RATE


def check_reproduction(plan: Any, folder: Path) -> dict[str, float]:
    """Largest position error of the poly and px4 files against the plan at 100 Hz."""
    worst = {"poly": 0.0, "px4": 0.0}
    export_plan(plan, "poly", folder / "poly")
    export_plan(plan, "px4", folder / "px4", rate_hz=RATE)
    for d in plan.drones:
        wp = d.waypoints
        t = _fine(wp)
        exact = wp.evaluate(t).p
        home = launch_point(plan, d.name)
        pieces = crazyswarm_read(folder / "poly" / f"{d.name}.poly.csv")
        p = np.array([crazyswarm_eval(pieces, x - wp.start_time_s) for x in t]) + home
        worst["poly"] = max(worst["poly"], float(np.max(np.linalg.norm(p - exact, axis=1))))
        rows = px4_read(folder / "px4" / f"{d.name}.px4.csv")
        np.testing.assert_allclose(rows["t"], t, atol=1e-9)  # one row per 100 Hz tick
        ned = rows["position"]
        enu = np.stack([ned[:, 1], ned[:, 0], -ned[:, 2]], axis=1) + home
        worst["px4"] = max(worst["px4"], float(np.max(np.linalg.norm(enu - exact, axis=1))))
        v = rows["velocity"]
        np.testing.assert_allclose(v[:, [1, 0]], wp.evaluate(t).v[:, :2], atol=1e-6)
        np.testing.assert_allclose(-v[:, 2], wp.evaluate(t).v[:, 2], atol=1e-6)
    return worst


def test_mockup_poly_and_px4_reproduce_the_plan(mockup_planned: Any, tmp_path: Path) -> None:
    _, _, plan = mockup_planned
    worst = check_reproduction(plan, tmp_path)
    assert worst["poly"] <= 1e-9
    assert worst["px4"] <= 1e-6


@pytest.mark.slow
@pytest.mark.parametrize(
    "mission",
    [
        "mockup_2uav",
        "mockup_2uav_mesh",
        "mockup_2uav_preferences",
        "nrel5mw_3uav",
        "nrel5mw_6uav_large",
        "iea15_mesh_4uav",
    ],
)
def test_every_shipped_mission_reproduces(mission: str, tmp_path: Path) -> None:
    _, _, plan = plan_mission(mission, tmp_path)
    worst = check_reproduction(plan, tmp_path)
    assert worst["poly"] <= 1e-6 and worst["px4"] <= 1e-6, worst


def test_csv_is_read_by_pandas_defaults_about_the_launch_point(
    mockup_planned: Any, tmp_path: Path
) -> None:
    pandas = pytest.importorskip("pandas")
    _, _, plan = mockup_planned
    export_plan(plan, "csv", tmp_path, rate_hz=10.0)
    frame = pandas.read_csv(tmp_path / "uav1.csv")
    assert list(frame.columns) == [
        "t", "x", "y", "z", "vx", "vy", "vz", "ax", "ay", "az", "yaw", "yaw_rate",
    ]  # fmt: skip
    wp = plan.drone("uav1").waypoints
    exact = wp.evaluate(frame["t"].to_numpy())
    home = np.array([-2.0, -4.0, 0.0])  # mockup_2uav.yaml: uav1 home (-2, -4), floor z = 0
    got = frame[["x", "y", "z"]].to_numpy() + home
    np.testing.assert_allclose(got, exact.p, atol=1e-6)
    # The mock-up has a camera: the yaw columns are its planned heading (ENU, from +x).
    from stlmission.camera.heading import heading_at

    heading = heading_at(plan, "uav1", frame["t"].to_numpy())
    np.testing.assert_allclose(frame["yaw"], heading.yaw, atol=1e-6)
    np.testing.assert_allclose(frame["yaw_rate"], heading.rate, atol=1e-6)
    assert np.ptp(heading.yaw) > 0.1  # it does turn
    # The mission frame on request: the tower base is the origin again.
    export_plan(plan, "csv", tmp_path / "mission", rate_hz=10.0, relative_to="mission")
    again = pandas.read_csv(tmp_path / "mission" / "uav1.csv")
    np.testing.assert_allclose(again[["x", "y", "z"]].to_numpy(), exact.p, atol=1e-6)


def test_report_certifies_the_time_exact_files(mockup_planned: Any, tmp_path: Path) -> None:
    _, doc, plan = mockup_planned
    result = export_plan(plan, "px4", tmp_path, rate_hz=50.0, plan_document=doc)
    report = load_document(tmp_path / REPORT_NAME, "export")
    data = report.data
    assert data["format"] == "px4" and data["within_margin"] is True
    # Certified between samples: between two rows 0.02 s apart the interpolant's velocity
    # differs from the plan's by the rows' rounding over the row period (5e-8 m / 0.02 s,
    # a few times), which the scan-speed clauses (time constant 1 s) see: 1e-5 m.
    assert data["between_samples"] is True
    # ... every clause but the camera's pointing ones, which the export scores at the
    # plan's samples (0.0796 for blade 3) and caps at the plan's certificate between
    # samples (0.0730): the export never claims more than the plan.
    positional = [c for c in data["clauses"] if c["kind"] != "pointing"]
    assert positional and len(positional) < len(data["clauses"])
    for clause in data["clauses"]:
        if clause["kind"] == "pointing":
            assert clause["exported_robustness"] <= clause["planned_robustness"]
            assert clause["exported_robustness"] <= clause["exported_sampled_robustness"]
    assert any(
        c["exported_sampled_robustness"] > c["planned_robustness"] + 1e-3
        for c in data["clauses"]
        if c["kind"] == "pointing"
    )
    lowest = min(c["exported_robustness"] for c in data["clauses"])
    assert data["exported_robustness"] == pytest.approx(lowest, abs=1e-12)
    assert data["exported_robustness"] >= data["planned_robustness"] - 2e-5
    assert report.provenance["inputs"]["plan"] == doc.sha256
    assert [c["name"] for c in data["clauses"]] == [c.name for c in plan.clauses]
    for clause in data["clauses"]:
        assert clause["exported_robustness"] == pytest.approx(
            clause["planned_robustness"], abs=2e-5
        )
    assert {f["file"] for f in data["files"]} == {"uav1.px4.csv", "uav2.px4.csv"}
    assert all(f["frame"] == "ned" and f["origin"] == "launch" for f in data["files"])
    assert data["yaw"].startswith("planned: the camera mission's heading")
    assert result.report is not None and result.report.within_margin


def test_sparse_setpoints_are_measured_and_refused(mockup_planned: Any, tmp_path: Path) -> None:
    _, _, plan = mockup_planned
    # 3 Hz rows are off the 1 s segment grid, but the primitive is C2 at its boundaries,
    # so the interpolation stays within a micrometre; rows 3.3 s apart cut corners.
    close = export_plan(plan, "px4", tmp_path / "3hz", rate_hz=3.0).report
    assert close is not None and close.within_margin
    assert max(f.max_deviation_m for f in close.files) < 1e-5
    sparse = export_plan(plan, "px4", tmp_path / "sparse", rate_hz=0.3).report
    assert sparse is not None and not sparse.satisfied
    assert max(f.max_deviation_m for f in sparse.files) > 0.05
    assert sparse.advice is not None and "--rate-hz" in sparse.advice
