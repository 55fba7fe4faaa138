"""A real plan of the mock-up mission (planned once per session) for the certified exports."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from tests.conftest import MISSIONS


def plan_mission(name: str, folder: Path) -> tuple[Path, Any, Any]:
    """Plan a shipped mission into ``folder``: (plan.json path, its Document, the Plan)."""
    from stlmission.application.stages import load_plan_input, run_stages
    from stlmission.model.mission_parsing import load_mission

    run_stages(load_mission(MISSIONS / f"{name}.yaml"), folder, fly=False)
    path = folder / "plan.json"
    doc, plan = load_plan_input(str(path))
    return path, doc, plan


@pytest.fixture(scope="session")
def mockup_planned(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Any, Any]:
    return plan_mission("mockup_2uav", tmp_path_factory.mktemp("mockup_plan"))
