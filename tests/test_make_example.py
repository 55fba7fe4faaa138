"""The Make-driven study of examples/make: file targets chain the CLI stages, and
touching a mission re-runs only that mission's chain."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import time
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from .conftest import MISSIONS, ROOT

MAKE = shutil.which("make")
pytestmark = pytest.mark.skipif(MAKE is None, reason="make is not installed")
NAMES = ("mockup_2uav", "mockup_2uav_preferences")


def make(folder: Path, *args: str) -> subprocess.CompletedProcess[str]:
    assert MAKE is not None
    cli = Path(sys.executable).parent / "stlmission"
    env = dict(os.environ, MPLBACKEND="Agg")
    return subprocess.run(
        [MAKE, "-C", str(folder), f"STLMISSION={cli}", "MISSION_DIR=missions", *args],
        capture_output=True,
        text=True,
        env=env,
        timeout=1800,
        check=False,
    )


def test_make_study_chains_the_stages_and_reruns_only_what_changed(tmp_path: Path) -> None:
    shutil.copy(ROOT / "examples" / "make" / "Makefile", tmp_path)
    (tmp_path / "missions").mkdir()
    for name in NAMES:
        shutil.copy(MISSIONS / f"{name}.yaml", tmp_path / "missions")
    built = make(tmp_path, "check")
    assert built.returncode == 0, built.stdout + built.stderr
    out = tmp_path / "out"
    for name in NAMES:
        for artefact in ("targets.json", "allocation.json", "plan.json", "report.json"):
            assert (out / name / artefact).is_file()
        trajectories = {p.name for p in (out / name / "csv").glob("*.csv")}
        trajectories -= {p.name for p in (out / name / "csv").glob("*.photos.csv")}
        assert sorted(trajectories) == ["uav1.csv", "uav2.csv"]  # (+ the camera's photos)
        suite = ET.parse(out / name / "report.xml").getroot().find("testsuite")
        assert suite is not None and suite.get("failures") == "0"
    assert (out / "verdicts.txt").read_text().split() == [NAMES[0], "pass", NAMES[1], "pass"]
    cases = list(ET.parse(out / "validate.xml").getroot().iter("testcase"))
    assert len(cases) == 5 * len(NAMES)

    assert make(tmp_path, "-q").returncode == 0, "nothing is out of date after a build"
    mission = tmp_path / "missions" / f"{NAMES[1]}.yaml"
    later = time.time() + 10
    os.utime(mission, (later, later))
    dry = make(tmp_path, "-n")
    assert dry.returncode == 0, dry.stderr
    commands = [line for line in dry.stdout.splitlines() if "stlmission" in line]
    assert commands, dry.stdout
    stages = ("targets", "allocate", "refine", "report", "export")
    for stage in stages:
        assert any(f" {stage} " in c and f"out/{NAMES[1]}/" in c for c in commands), stage
    assert not any(f"out/{NAMES[0]}/" in c for c in commands), commands
