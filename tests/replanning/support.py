"""Helpers of the replanning and simulation tests: drones on their reference, tasks done."""

from __future__ import annotations

from typing import Any

import numpy as np

from stlmission.model.events import DroneState


def states_at(plan: Any, t: float, lost: tuple[str, ...] = ()) -> dict[str, Any]:
    """Every flying drone exactly on its reference at ``t``."""
    out = {}
    for d in plan.drones:
        if d.name in lost:
            continue
        s = d.waypoints.evaluate(np.array([t]))
        out[d.name] = DroneState(tuple(s.p[0]), tuple(s.v[0]))
    return out


def done_by(plan: Any, t: float) -> tuple[str, ...]:
    return tuple(sorted(w.task for w in plan.windows if w.end_s <= t))
