"""The camera mock-up's plan, planned once for every camera test."""

from __future__ import annotations

import pytest

from stlmission.model.mission_parsing import load_mission
from stlmission.model.plan import Plan

from ..conftest import DATA

MISSIONS = DATA / "camera"  # the shipped missions with the camera of docs/camera.md


@pytest.fixture(scope="session")
def plan() -> Plan:
    import stlmission

    scene = stlmission.extract_scene(load_mission(MISSIONS / "mockup_2uav.yaml"))
    return stlmission.refine(stlmission.allocate(scene))
