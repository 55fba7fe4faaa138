"""``stlmission export`` through the installed CLI, as a user runs it."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from stlmission.kernel.artefacts import (
    load_document,
    make_document,
    make_provenance,
    write_document,
)
from tests.export.plans import mockup_plan


@pytest.fixture
def plan_file(tmp_path: Path) -> Path:
    path = tmp_path / "plan.json"
    write_document(make_document("plan", mockup_plan().to_dict(), make_provenance("refine")), path)
    return path


def test_timed_formats_are_certified(cli, mockup_planned: Any, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    plan_path, doc, _ = mockup_planned
    out = tmp_path / "a" / "csv"
    result = cli("export", str(plan_path), "--rate-hz", "10", "-o", str(out))
    assert result.returncode == 0, result.stderr
    assert result.stdout == ""
    assert "uav1.csv (901 rows)" in result.stderr
    assert "satisfied and within margin: robustness" in result.stderr
    assert "separation" in result.stderr  # one line per clause
    assert sorted(p.name for p in out.iterdir()) == [
        "export-report.json",
        "uav1.csv",
        "uav1.photos.csv",  # the mock-up has a camera: its photos beside each trajectory
        "uav2.csv",
        "uav2.photos.csv",
    ]
    data = np.loadtxt(out / "uav1.csv", delimiter=",", skiprows=1)
    assert data.shape == (901, 12)
    report = load_document(out / "export-report.json", "export")
    assert report.provenance["inputs"]["plan"] == doc.sha256
    for fmt, name in (("poly", "uav2.poly.csv"), ("px4", "uav2.px4.csv")):
        result = cli("export", str(plan_path), "-f", fmt, "-o", str(tmp_path / fmt))
        assert result.returncode == 0, result.stderr
        assert (tmp_path / fmt / name).is_file()


def test_a_broken_export_exits_4_with_its_report(cli, mockup_planned: Any, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    plan_path, _, _ = mockup_planned
    out = tmp_path / "sparse"
    result = cli("export", str(plan_path), "-f", "px4", "--rate-hz", "0.3", "-o", str(out))
    assert result.returncode == 4, result.stderr
    assert "does not keep its specification" in result.stderr
    assert load_document(out / "export-report.json", "export").data["satisfied"] is False


def test_qgc_says_what_it_keeps(cli, mockup_planned: Any, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    plan_path, _, plan = mockup_planned
    out = tmp_path / "qgc"
    args = ["--format", "qgc", "--origin", "47.3977419,8.545594,487.989", "--heading", "-15"]
    result = cli("export", str(plan_path), *args, "-o", str(out))
    report = load_document(out / "export-report.json", "export").data
    assert result.returncode == (0 if report["within_margin"] else 4), result.stderr
    for clause in plan.clauses:
        assert clause.name in result.stderr  # one line per clause
    if result.returncode == 4:
        assert "time-exact format" in result.stderr
    doc = json.loads((out / "uav2.plan").read_text())
    assert doc["fileType"] == "Plan" and doc["mission"]["items"][0]["command"] == 22
    assert sorted(p.name for p in out.iterdir()) == ["export-report.json", "uav1.plan", "uav2.plan"]


def test_reads_the_plan_from_stdin(cli, mockup_planned: Any, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    plan_path, _, _ = mockup_planned
    out = tmp_path / "ned"
    result = cli("export", "-", "--frame", "ned", "-o", str(out), stdin=plan_path.read_text())
    assert result.returncode == 0, result.stderr
    assert (out / "uav1.csv").read_text().splitlines()[0].endswith(",yaw,yaw_rate")


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--format", "kml"], "--format: expected one of csv, poly, px4, qgc, wpml, got 'kml'"),
        (["--frame", "nwu"], "--frame: expected one of enu, ned"),
        (["--relative-to", "hub"], "--relative-to: expected one of launch, mission"),
        (["--rate-hz", "0"], "--rate-hz: expected a number in (0, 1000]"),
        (["--rate-hz", "fast"], "--rate-hz: expected a number, got 'fast'"),
        (["--format", "qgc"], "--origin LAT,LON,ALT_M is required for --format qgc"),
        (["--format", "qgc", "--origin", "47,8"], "--origin: expected LAT,LON,ALT_M"),
        (["--format", "qgc", "--origin", "95,8,0"], "--origin: latitude 95 is outside"),
        (["--format", "qgc", "--origin", "1,2,3", "--firmware", "x"], "--firmware: expected"),
        (["--format", "qgc", "--origin", "1,2,3", "--acceptance-radius-m", "-1"], "number > 0"),
        (["--format", "qgc", "--origin", "1,2,3", "--start-utc", "noon"], "--start-utc: expected"),
    ],
)
def test_bad_options_exit_2_with_one_line_and_no_files(  # type: ignore[no-untyped-def]
    cli, plan_file: Path, tmp_path: Path, args: list[str], message: str
) -> None:
    out = tmp_path / "out"
    result = cli("export", str(plan_file), *args, "-o", str(out))
    assert result.returncode == 2
    assert result.stderr.count("\n") == 1, result.stderr
    assert result.stderr.startswith("stlmission: error: ")
    assert message in result.stderr
    assert not out.exists()


def test_a_bad_plan_is_refused(cli, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    bad = tmp_path / "plan.json"
    bad.write_text('{"schema": "stlmission/plan"}')
    result = cli("export", str(bad), "-o", str(tmp_path / "out"))
    assert result.returncode == 2
    assert result.stderr.count("\n") == 1
    assert not (tmp_path / "out").exists()
