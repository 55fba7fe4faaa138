"""Hand-built plans for the export tests: rest-to-rest legs, a pylon hold and a scan."""

from __future__ import annotations

import itertools

import numpy as np

from stlmission.maths.dynamics import Limits, Waypoints
from stlmission.maths.stl import Environment
from stlmission.model.labels import TaskWindow
from stlmission.model.mission_parsing import load_mission
from stlmission.model.plan import DronePlan, Plan, SolverStats
from stlmission.model.scene import Scene, StructureSource
from tests.conftest import MISSIONS

T = 1.0


def _leg(start: np.ndarray, end: np.ndarray, segments: int) -> tuple[np.ndarray, np.ndarray]:
    """A straight rest-to-rest leg obeying the primitive's dynamics exactly.

    With v_{k+1} - v_k = (15/8) Δ_k / T, the step is p_{k+1} - p_k = T (7 v_k + 8 v_{k+1}) / 15,
    so a velocity profile scaled to the leg length gives consistent positions.
    """
    shape = np.sin(np.pi * np.arange(segments + 1) / segments) ** 2
    steps = T * (7 * shape[:-1] + 8 * shape[1:]) / 15
    direction = end - start
    scale = 1.0 / steps.sum()
    v = np.outer(shape * scale, direction)
    p = start + np.concatenate([[0.0], np.cumsum(steps * scale)])[:, None] * direction
    return p, v


def _chain(points: list[tuple[np.ndarray, int]]) -> tuple[np.ndarray, np.ndarray]:
    """Legs through ``points`` (position, segments to get there; 0 segments = start)."""
    ps, vs = [points[0][0][None, :]], [np.zeros((1, 3))]
    for (a, _), (b, n) in itertools.pairwise(points):
        p, v = (
            _leg(a, b, n)
            if np.any(a != b)
            else (np.repeat(a[None], n + 1, 0), np.zeros((n + 1, 3)))
        )
        ps.append(p[1:])
        vs.append(v[1:])
    return np.concatenate(ps), np.concatenate(vs)


def mockup_plan() -> Plan:
    """uav1: home → pylon hold (3 s) → scan start → scan (4 s) → home; uav2: out and back."""
    mission = load_mission(MISSIONS / "mockup_2uav.yaml")
    scene = Scene(mission, StructureSource("parametric"), (), (), (), 1.0)
    home1 = np.array([-2.0, -4.0, 0.5])
    pylon = np.array([0.0, -1.4, 1.2])
    s0, s1 = np.array([-1.0, -1.0, 3.0]), np.array([-1.0, -1.0, 1.0])
    p1, v1 = _chain([(home1, 0), (pylon, 6), (pylon, 3), (s0, 5), (s1, 4), (home1, 7)])
    home2 = np.array([2.0, -4.0, 0.5])
    far = np.array([3.0, 2.0, 2.5])
    p2, v2 = _chain([(home2, 0), (far, 9), (home2, 9)])
    lim = Limits((1.0, 1.0, 0.8), (1.0, 1.0, 0.8))
    drones = (
        DronePlan("uav1", lim, Waypoints(T, 0.0, p1, v1)),
        DronePlan("uav2", lim, Waypoints(T, 0.0, p2, v2)),
    )
    windows = (
        TaskWindow("pylon_1", "pylon", "uav1", 6.0, 9.0),
        TaskWindow("scan_1", "scan", "uav1", 14.0, 18.0),
    )
    return Plan(
        scene=scene,
        mode="fixed",
        formula="G[0,1] in_ws(uav1)",
        regions=Environment(),
        windows=windows,
        drones=drones,
        sample_period_s=0.5,
        robustness=0.1,
        threshold=0.05,
        initial_robustness=0.0,
        smooth_robustness=None,
        solver=SolverStats("hand", "built", True, 0, None),
    )


def curved_plan() -> Plan:
    """One drone (not in the mission's fleet) flying a smooth arc with no task windows."""
    from stlmission.maths.dynamics import velocities_from_positions

    mission = load_mission(MISSIONS / "mockup_2uav.yaml")
    scene = Scene(mission, StructureSource("parametric"), (), (), (), 1.0)
    k = np.arange(31)
    angle = np.pi * k / 30
    p = np.stack([3.0 * np.cos(angle), 3.0 * np.sin(angle), 1.0 + 0.5 * np.sin(angle / 2)], axis=1)
    v = velocities_from_positions(p, np.zeros(3), T)
    lim = Limits((2.0, 2.0, 2.0), (2.0, 2.0, 2.0))
    base = mockup_plan()
    return Plan(
        scene=scene,
        mode=base.mode,
        formula=base.formula,
        regions=base.regions,
        windows=(),
        drones=(DronePlan("arc", lim, Waypoints(T, 2.0, p, v)),),
        sample_period_s=0.5,
        robustness=0.1,
        threshold=0.05,
        initial_robustness=0.0,
        smooth_robustness=None,
        solver=SolverStats("hand", "built", True, 0, None),
    )
