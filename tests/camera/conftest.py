"""The camera mock-up's plan, planned once for every camera test."""

from __future__ import annotations

import pytest

from stlmission.model.mission_parsing import load_mission
from stlmission.model.plan import Plan

from ..conftest import MISSIONS

#: The shipped missions that carry a camera (docs/camera.md).
CAMERA_MISSIONS = tuple(
    MISSIONS / f"{name}.yaml" for name in ("mockup_2uav", "nrel5mw_3uav", "iea15_mesh_4uav")
)


@pytest.fixture(scope="session")
def plan() -> Plan:
    import stlmission

    scene = stlmission.extract_scene(load_mission(MISSIONS / "mockup_2uav.yaml"))
    return stlmission.refine(stlmission.allocate(scene))
