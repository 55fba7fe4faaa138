"""CSV export: the rows are the plan's primitives, at the rate, in the stated frame."""

from __future__ import annotations

import csv
import io
import math
from pathlib import Path

import numpy as np
import pytest

from stlmission.export import CSV_COLUMNS, ExportFrame, export_plan, sample_trajectory
from stlmission.kernel.errors import InputError
from tests.export.plans import curved_plan, mockup_plan

MISSION = ExportFrame("mission")


def _read(path: Path) -> np.ndarray:
    return np.loadtxt(path, delimiter=",", skiprows=1)


@pytest.mark.parametrize("rate", [20.0, 7.0, 1.0, 100.0])
def test_rows_are_the_primitives_at_the_rate(tmp_path: Path, rate: float) -> None:
    plan = curved_plan()
    result = export_plan(
        plan, "csv", tmp_path / "out", rate_hz=rate, relative_to="mission", certify=False
    )
    (file,) = result.files
    data = _read(file.path)
    wp = plan.drones[0].waypoints
    duration = wp.end_time_s - wp.start_time_s
    assert data.shape == (math.floor(duration * rate + 1e-9) + 1, len(CSV_COLUMNS))
    assert file.count == data.shape[0]
    np.testing.assert_allclose(np.diff(data[:, 0]), 1.0 / rate, atol=2e-6)
    assert data[0, 0] == wp.start_time_s
    exact = wp.evaluate(data[:, 0])
    np.testing.assert_allclose(data[:, 1:4], exact.p, atol=1e-6)
    np.testing.assert_allclose(data[:, 4:7], exact.v, atol=1e-6)
    np.testing.assert_allclose(data[:, 7:10], exact.a, atol=1e-6)


def test_ned_is_the_enu_rows_swapped_and_negated(tmp_path: Path) -> None:
    plan = mockup_plan()
    export_plan(plan, "csv", tmp_path / "enu", certify=False)
    export_plan(plan, "csv", tmp_path / "ned", frame="ned", certify=False)
    for name in ("uav1", "uav2"):
        enu, ned = _read(tmp_path / "enu" / f"{name}.csv"), _read(tmp_path / "ned" / f"{name}.csv")
        np.testing.assert_array_equal(ned[:, 0], enu[:, 0])
        for base in (1, 4, 7):  # p, v, a
            np.testing.assert_array_equal(ned[:, base], enu[:, base + 1])
            np.testing.assert_array_equal(ned[:, base + 1], enu[:, base])
            np.testing.assert_array_equal(ned[:, base + 2], -enu[:, base + 2])
        # Yaw 0 in the mission frame (x east here) faces east: pi/2 from north in NED.
        np.testing.assert_allclose(ned[:, 10], math.pi / 2, atol=1e-6)


def test_header_and_common_readers(tmp_path: Path) -> None:
    export_plan(mockup_plan(), "csv", tmp_path, certify=False)
    text = (tmp_path / "uav1.csv").read_text()
    lines = text.splitlines()
    assert lines[0] == "t,x,y,z,vx,vy,vz,ax,ay,az,yaw,yaw_rate"
    named = np.genfromtxt(tmp_path / "uav1.csv", delimiter=",", names=True)
    assert named.dtype.names == CSV_COLUMNS
    records = list(csv.DictReader(io.StringIO(text)))
    assert float(records[-1]["t"]) == pytest.approx(25.0)
    rows = list(csv.reader(io.StringIO(text)))
    assert all(len(r) == len(CSV_COLUMNS) for r in rows)
    # Fixed decimals and no negative zero, so the bytes are deterministic.
    assert all(cell.split(".")[1].__len__() == 6 for cell in rows[1])
    assert "-0.000000" not in text
    export_plan(mockup_plan(), "csv", tmp_path / "again", certify=False)
    assert (tmp_path / "again" / "uav1.csv").read_text() == text


def test_heading_rotates_into_east_north_up() -> None:
    plan = mockup_plan()
    plain = sample_trajectory(plan, "uav1", 10.0, frame=MISSION)
    turned = sample_trajectory(plan, "uav1", 10.0, frame=ExportFrame("mission", 90.0))
    np.testing.assert_allclose(turned.p[:, 0], -plain.p[:, 1], atol=1e-12)
    np.testing.assert_allclose(turned.p[:, 1], plain.p[:, 0], atol=1e-12)
    np.testing.assert_allclose(turned.v[:, 2], plain.v[:, 2], atol=1e-12)
    np.testing.assert_allclose(turned.yaw, math.pi / 2, atol=1e-12)


def test_launch_origin_is_below_home_even_when_the_plan_starts_elsewhere() -> None:
    plan = curved_plan()  # its drone is not in the fleet: it launches below its start
    table = sample_trajectory(plan, "arc", 10.0)
    start = plan.drones[0].waypoints.positions[0]
    np.testing.assert_allclose(table.p[0], [0.0, 0.0, start[2]], atol=1e-12)
    plan = mockup_plan()
    uav2 = sample_trajectory(plan, "uav2", 10.0, frame=ExportFrame(ground_z_m=0.3))
    np.testing.assert_allclose(uav2.p[0], [0.0, 0.0, 0.5 - 0.3], atol=1e-12)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"rate_hz": 0.0}, "--rate-hz"),
        ({"rate_hz": float("nan")}, "--rate-hz"),
        ({"frame": "nwu"}, "--frame"),
        ({"heading_deg": float("inf")}, "--heading"),
        ({"relative_to": "tower"}, "--relative-to: expected one of launch, mission"),
        ({"ground_z_m": float("nan")}, "--home-z-m"),
    ],
)
def test_bad_options_write_nothing(tmp_path: Path, kwargs: dict, match: str) -> None:  # type: ignore[type-arg]
    with pytest.raises(InputError, match=match):
        export_plan(mockup_plan(), "csv", tmp_path / "out", **kwargs)
    assert not (tmp_path / "out").exists()
