"""CSV export: the rows are the plan's primitives, at the rate, in the stated frame."""

from __future__ import annotations

import csv
import io
import math
from pathlib import Path

import numpy as np
import pytest

from stlmission import __version__
from stlmission.export import CSV_COLUMNS, export_plan, format_csv, sample_trajectory
from stlmission.kernel.errors import InputError
from tests.export.plans import curved_plan, mockup_plan


def _read(path: Path) -> np.ndarray:
    return np.loadtxt(path, delimiter=",", skiprows=2)


@pytest.mark.parametrize("rate", [20.0, 7.0, 1.0, 100.0])
def test_rows_are_the_primitives_at_the_rate(tmp_path: Path, rate: float) -> None:
    plan = curved_plan()
    result = export_plan(plan, "csv", tmp_path / "out", rate_hz=rate)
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
    export_plan(plan, "csv", tmp_path / "enu")
    export_plan(plan, "csv", tmp_path / "ned", frame="ned")
    for name in ("uav1", "uav2"):
        enu, ned = _read(tmp_path / "enu" / f"{name}.csv"), _read(tmp_path / "ned" / f"{name}.csv")
        np.testing.assert_array_equal(ned[:, 0], enu[:, 0])
        for base in (1, 4, 7):  # p, v, a
            np.testing.assert_array_equal(ned[:, base], enu[:, base + 1])
            np.testing.assert_array_equal(ned[:, base + 1], enu[:, base])
            np.testing.assert_array_equal(ned[:, base + 2], -enu[:, base + 2])
    comment = (tmp_path / "ned" / "uav1.csv").read_text().splitlines()[0]
    assert "frame=NED (x north; y east; z down" in comment


def test_header_and_common_readers(tmp_path: Path) -> None:
    export_plan(mockup_plan(), "csv", tmp_path)
    text = (tmp_path / "uav1.csv").read_text()
    lines = text.splitlines()
    assert lines[0].startswith(f"# stlmission {__version__} plan export; drone=uav1; ")
    assert "frame=ENU (x east; y north; z up)" in lines[0]
    assert lines[1] == "t,x,y,z,vx,vy,vz,ax,ay,az"
    # numpy: comment lines skipped, header by name.
    named = np.genfromtxt(tmp_path / "uav1.csv", delimiter=",", skip_header=1, names=True)
    assert named.dtype.names == CSV_COLUMNS
    # csv module: the comment line stays a single field; DictReader after skipping it.
    rows = list(csv.reader(io.StringIO(text)))
    assert len(rows[0]) == 1 and rows[1] == list(CSV_COLUMNS)
    records = list(csv.DictReader(line for line in io.StringIO(text) if not line.startswith("#")))
    assert float(records[-1]["t"]) == pytest.approx(25.0)
    assert all(len(r) == 10 for r in rows[1:])
    # Fixed decimals and no negative zero, so the bytes are deterministic.
    assert all(cell.split(".")[1].__len__() == 6 for cell in rows[2])
    assert "-0.000000" not in text
    export_plan(mockup_plan(), "csv", tmp_path / "again")
    assert (tmp_path / "again" / "uav1.csv").read_text() == text


def test_heading_rotates_into_east_north_up() -> None:
    plan = mockup_plan()
    plain = sample_trajectory(plan.drones[0], 10.0)
    turned = sample_trajectory(plan.drones[0], 10.0, heading_deg=90.0)
    np.testing.assert_allclose(turned.p[:, 0], -plain.p[:, 1], atol=1e-12)
    np.testing.assert_allclose(turned.p[:, 1], plain.p[:, 0], atol=1e-12)
    np.testing.assert_allclose(turned.v[:, 2], plain.v[:, 2], atol=1e-12)
    assert "rotated 90 deg from east towards north" in format_csv(turned).splitlines()[0]


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"rate_hz": 0.0}, "--rate-hz"),
        ({"rate_hz": float("nan")}, "--rate-hz"),
        ({"frame": "nwu"}, "--frame"),
        ({"heading_deg": float("inf")}, "--heading"),
    ],
)
def test_bad_options_write_nothing(tmp_path: Path, kwargs: dict, match: str) -> None:  # type: ignore[type-arg]
    with pytest.raises(InputError, match=match):
        export_plan(mockup_plan(), "csv", tmp_path / "out", **kwargs)
    assert not (tmp_path / "out").exists()
