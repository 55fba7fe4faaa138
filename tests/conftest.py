"""Shared fixtures: paths to the shipped missions and a runner for the installed CLI."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
from hypothesis import settings

# Property tests check values, not speed: on a shared 2-core machine an example can take
# far longer than hypothesis's 200 ms default without anything being wrong. In CI the
# examples are derandomised, so main goes red only for a reason that reproduces; local
# runs keep exploring new examples.
settings.register_profile("ci", deadline=None, derandomize=True, print_blob=True)
settings.register_profile("dev", deadline=None, print_blob=True)
settings.load_profile("ci" if os.environ.get("CI") else "dev")

ROOT = Path(__file__).resolve().parent.parent
MISSIONS = ROOT / "missions"
DATA = Path(__file__).resolve().parent / "data"
SCENARIOS = ROOT / "scenarios"


def _cli_command() -> list[str]:
    """The installed ``stlmission`` entry point next to this interpreter."""
    script = Path(sys.executable).parent / "stlmission"
    if script.exists():
        return [str(script)]
    found = shutil.which("stlmission")
    if found is None:  # pragma: no cover - the package is always installed for tests
        raise RuntimeError("the stlmission entry point is not installed")
    return [found]


def run_cli(
    *args: str, stdin: str | None = None, cwd: Path | None = None
) -> subprocess.CompletedProcess[str]:
    """Run the installed CLI as a user would, capturing text output."""
    env = dict(os.environ, MPLBACKEND="Agg")
    return subprocess.run(
        [*_cli_command(), *args],
        input=stdin,
        capture_output=True,
        text=True,
        cwd=cwd,
        env=env,
        timeout=900,
        check=False,
    )


def without_camera(mission: dict[str, Any]) -> dict[str, Any]:
    """A mission's YAML data without its camera, imaging and flight sections: the shipped
    mission as it plans positions only (for tests of what the camera does not touch)."""
    data = {k: v for k, v in mission.items() if k not in ("camera", "flight")}
    tasks = data["tasks"] = dict(data["tasks"])
    for kind in ("pylon", "blades"):
        if kind in tasks:
            tasks[kind] = {k: v for k, v in tasks[kind].items() if k != "imaging"}
    data["fleet"] = [{k: v for k, v in d.items() if k != "camera"} for d in data["fleet"]]
    return data


@pytest.fixture
def cli():  # type: ignore[no-untyped-def]
    return run_cli


@pytest.fixture
def mockup_mission() -> Path:
    return MISSIONS / "mockup_2uav.yaml"


@pytest.fixture
def nrel_mission() -> Path:
    return MISSIONS / "nrel5mw_3uav.yaml"


@pytest.fixture(scope="session")
def mock_plan(tmp_path_factory: pytest.TempPathFactory) -> tuple[Any, Any, Path]:
    """(Document, Plan, path of plan.json) of the shipped mock-up mission."""
    from stlmission.application.stages import allocate_stage, refine_stage, targets_stage
    from stlmission.kernel.artefacts.io import dumps, write_text_atomic
    from stlmission.model.mission_parsing import load_mission

    scene, targets = targets_stage(load_mission(MISSIONS / "mockup_2uav.yaml"))
    allocation, allocation_doc = allocate_stage(scene, targets)
    plan, plan_doc = refine_stage(allocation, allocation_doc)
    assert plan.passed
    path = tmp_path_factory.mktemp("mock") / "plan.json"
    write_text_atomic(dumps(plan_doc.data), path)
    return plan_doc, plan, path
