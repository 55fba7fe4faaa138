"""Fixtures of the replanning tests: the mock-up plan, built once per session."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
SCENARIOS = ROOT / "scenarios"


@pytest.fixture(scope="session")
def mock_plan(tmp_path_factory: pytest.TempPathFactory) -> tuple[Any, Any, Path]:
    """(Document, Plan, path of plan.json) of the shipped mock-up mission."""
    from stlmission.application.stages import allocate_stage, refine_stage, targets_stage
    from stlmission.kernel.artefacts.io import dumps, write_text_atomic
    from stlmission.model.mission_parsing import load_mission

    scene, targets = targets_stage(load_mission(ROOT / "missions" / "mockup_2uav.yaml"))
    allocation, allocation_doc = allocate_stage(scene, targets)
    plan, plan_doc = refine_stage(allocation, allocation_doc)
    assert plan.satisfied
    path = tmp_path_factory.mktemp("mock") / "plan.json"
    write_text_atomic(dumps(plan_doc.data), path)
    return plan_doc, plan, path


def states_at(plan: Any, t: float, lost: tuple[str, ...] = ()) -> dict[str, Any]:
    """Every flying drone exactly on its reference at ``t``."""
    from stlmission.model.events import DroneState

    out = {}
    for d in plan.drones:
        if d.name in lost:
            continue
        s = d.waypoints.evaluate(np.array([t]))
        out[d.name] = DroneState(tuple(s.p[0]), tuple(s.v[0]))
    return out


def done_by(plan: Any, t: float) -> tuple[str, ...]:
    return tuple(sorted(w.task for w in plan.windows if w.end_s <= t))
