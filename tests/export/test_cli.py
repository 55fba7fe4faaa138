"""``stlmission export`` through the installed CLI, as a user runs it."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from stlmission.kernel.artefacts import make_document, make_provenance, write_document
from tests.export.plans import mockup_plan


@pytest.fixture
def plan_file(tmp_path: Path) -> Path:
    path = tmp_path / "plan.json"
    write_document(make_document("plan", mockup_plan().to_dict(), make_provenance("refine")), path)
    return path


def test_csv_and_qgc(cli, plan_file: Path, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    out = tmp_path / "a" / "csv"
    result = cli("export", str(plan_file), "--format", "csv", "--rate-hz", "10", "-o", str(out))
    assert result.returncode == 0, result.stderr
    assert result.stdout == ""
    assert "uav1.csv (251 rows)" in result.stderr
    assert sorted(p.name for p in out.iterdir()) == ["uav1.csv", "uav2.csv"]
    data = np.loadtxt(out / "uav1.csv", delimiter=",", skiprows=2)
    assert data.shape == (251, 10)

    out = tmp_path / "qgc"
    args = ["--format", "qgc", "--origin", "47.3977419,8.545594,487.989", "--heading", "-15"]
    result = cli("export", str(plan_file), *args, "-o", str(out))
    assert result.returncode == 0, result.stderr
    doc = json.loads((out / "uav2.plan").read_text())
    assert doc["fileType"] == "Plan" and doc["mission"]["items"][0]["command"] == 22
    assert sorted(p.name for p in out.iterdir()) == ["uav1.plan", "uav2.plan"]  # no temp files


def test_reads_the_plan_from_stdin(cli, plan_file: Path, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    out = tmp_path / "ned"
    result = cli("export", "-", "--frame", "ned", "-o", str(out), stdin=plan_file.read_text())
    assert result.returncode == 0, result.stderr
    assert "frame=NED" in (out / "uav1.csv").read_text().splitlines()[0]


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--format", "kml"], "--format: expected one of csv, qgc, got 'kml'"),
        (["--frame", "nwu"], "--frame: expected one of enu, ned"),
        (["--rate-hz", "0"], "--rate-hz: expected a number in (0, 1000]"),
        (["--rate-hz", "fast"], "--rate-hz: expected a number, got 'fast'"),
        (["--format", "qgc"], "--origin LAT,LON,ALT_M is required for --format qgc"),
        (["--format", "qgc", "--origin", "47,8"], "--origin: expected LAT,LON,ALT_M"),
        (["--format", "qgc", "--origin", "95,8,0"], "--origin: latitude 95 is outside"),
        (["--format", "qgc", "--origin", "1,2,3", "--firmware", "x"], "--firmware: expected"),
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
