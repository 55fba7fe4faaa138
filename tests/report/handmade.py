"""A hand-made two-drone plan whose report numbers are known analytically.

uav1 flies out along y = -3 m, z = 2 m from x = -3 m to x = -0.5 m and back, with
segments of T = 1 s: one accelerating segment (v 0 -> V, Δ = 8/15·V·T), cruise at
V = 0.5 m/s (Δ = 0), one braking segment, a turn-around at rest at t = 8 s, and the
mirror image back. So peak |v_x| = V exactly and peak |a_x| = (5/√3)·(8/15)·V/T.
The scene has no tasks (the mission keeps its own, so that it reloads).
uav2 hovers at its home (-0.5, -2 - offset, 2): the closest approach is at the
turn-around, t = 8 s, at distance 1 - offset. One obstacle box
[-2, -1] × [-1, 0] × [0, 3] is closest to uav2: sqrt(0.5² + 1²) m.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from stlmission.maths.dynamics import Limits, Waypoints, velocities_from_positions
from stlmission.model.labels import TaskWindow
from stlmission.model.mission_parsing import load_mission
from stlmission.model.plan import DronePlan, Plan, SolverStats
from stlmission.model.scene import Obstacle, Scene, StructureSource
from tests.conftest import MISSIONS

V = 0.5
T = 1.0
PEAK_ACCEL = 5.0 / math.sqrt(3.0) * (8.0 / 15.0) * V / T
BOX_LO = (-2.0, -1.0, 0.0)
BOX_HI = (-1.0, 0.0, 3.0)


def _uav1_x() -> list[float]:
    x = [-3.0, -3.0, -3.0]
    x.append(x[-1] + 8.0 / 15.0 * V * T)  # accelerate
    x += [x[-1] + V * T * (i + 1) for i in range(4)]  # cruise
    x.append(x[-1] + 7.0 / 15.0 * V * T)  # brake: at rest at x = -0.5, t = 8 s
    x.append(x[-1] - 8.0 / 15.0 * V * T)
    x += [x[-1] - V * T * (i + 1) for i in range(4)]
    x.append(x[-1] - 7.0 / 15.0 * V * T)
    x += [-3.0] * (21 - len(x))
    return x


def handmade_plan(
    offset_m: float = 0.0,
    accel_limit_x: float = 1.0,
    horizon_s: float = 20.0,
) -> Plan:
    """The plan of the module docstring; ``offset_m`` moves uav2 towards uav1's path."""
    from stlmission.spec import build_spec

    base = load_mission(MISSIONS / "mockup_2uav.yaml")
    uav1_home = (-3.0, -3.0, 2.0)
    uav2_home = (-0.5, -2.0 - offset_m, 2.0)
    accel = base.fleet[0].max_acceleration_mps2
    fleet = (
        # The mission's limit itself: report refuses a plan whose limits differ from it.
        dataclasses.replace(
            base.fleet[0], home_m=uav1_home, max_acceleration_mps2=(accel_limit_x, *accel[1:])
        ),
        dataclasses.replace(base.fleet[1], home_m=uav2_home),
    )
    mission = dataclasses.replace(base, horizon_s=horizon_s, fleet=fleet, home_hold_s=5.0)
    scene = Scene(
        mission,
        StructureSource("parametric"),
        (Obstacle("box_1", "tower", BOX_LO, BOX_HI),),
        (),
        (),
        1.0,
    )
    x = np.array(_uav1_x())
    p1 = np.column_stack([x, np.full_like(x, -3.0), np.full_like(x, 2.0)])
    v1 = velocities_from_positions(p1, np.zeros(3), T)
    p2 = np.tile(np.array(uav2_home), (21, 1))
    w1 = Waypoints(T, 0.0, p1, v1)
    w2 = Waypoints(T, 0.0, p2, np.zeros_like(p2))
    spec = build_spec(scene)
    lim1 = fleet[0]
    drones = (
        DronePlan(
            "uav1",
            Limits(
                lim1.max_velocity_mps,
                (accel_limit_x, lim1.max_acceleration_mps2[1], lim1.max_acceleration_mps2[2]),
            ),
            w1,
        ),
        DronePlan("uav2", Limits(fleet[1].max_velocity_mps, fleet[1].max_acceleration_mps2), w2),
    )
    windows = (
        TaskWindow("look_a", "pylon", "uav1", 7.5, 8.5),
        TaskWindow("look_b", "scan", "uav2", 3.0, 6.0),
        TaskWindow("look_c", "pylon", "uav2", 10.0, 12.0),
    )
    return Plan(
        scene=scene,
        mode="fixed",
        formula=spec.formula.to_text(),
        regions=spec.environment,
        windows=windows,
        drones=drones,
        sample_period_s=0.5,
        robustness=0.2,
        threshold=mission.robustness_threshold,
        initial_robustness=0.0,
        smooth_robustness=None,
        solver=SolverStats("handmade", "Solve_Succeeded", True, 0, None),
    )


def box_mesh():  # type: ignore[no-untyped-def]
    """The obstacle box as a trimesh mesh (the 'real structure' of the hand-made scene)."""
    import trimesh

    lo, hi = np.array(BOX_LO), np.array(BOX_HI)
    mesh = trimesh.creation.box(extents=hi - lo)
    mesh.apply_translation(0.5 * (lo + hi))
    return mesh
