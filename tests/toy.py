"""A tiny hand-made scene (a 4 m mock-up with one tower box) for fast optimiser tests."""

from __future__ import annotations

import numpy as np

from stlmission.maths.dynamics import Waypoints
from stlmission.model.labels import TaskWindow
from stlmission.model.mission import (
    Box,
    Drone,
    Mission,
    PylonTarget,
    PylonTasks,
    Safety,
    SolverSettings,
    Turbine,
)
from stlmission.model.scene import Obstacle, PylonTask, Scene, StructureSource
from stlmission.refinement import RefineProblem

HORIZON_S = 30.0


def toy_mission(extra_clauses: tuple[str, ...] = (), horizon_s: float = HORIZON_S) -> Mission:
    return Mission(
        name="toy",
        horizon_s=horizon_s,
        robustness_threshold=0.05,
        workspace=Box((-5.0, -5.0, 0.0), (5.0, 5.0, 5.0)),
        fleet=(
            Drone("a", (-3.0, -3.0, 0.5), (1.0, 1.0, 1.0), (1.0, 1.0, 1.0)),
            Drone("b", (3.0, -3.0, 0.5), (0.8, 0.8, 0.8), (0.8, 0.8, 0.8)),
        ),
        structure=Turbine(
            hub_height_m=4, blade_length_m=2, hub_radius_m=0.15, blade_max_chord_span_m=0.4
        ),
        home_half_size_m=0.25,
        home_hold_s=3.0,
        pylon=PylonTasks(
            1.0, 3.0, 0.25, (PylonTarget("t1", 1.5, 0.0), PylonTarget("t2", 1.5, 90.0))
        ),
        blades=None,
        safety=Safety(0.8, 0.2),
        solver=SolverSettings(segment_time_s=1.0, sample_period_s=0.5),
        extra_clauses=extra_clauses,
    )


def toy_scene(mission: Mission | None = None, target_y: float = 1.4) -> Scene:
    mission = mission or toy_mission()
    tower = Obstacle("tower", "tower", (-0.4, -0.4, 0.0), (0.4, 0.4, 4.0))
    pylons = (
        PylonTask(
            "t1",
            (0.0, -target_y, 1.5),
            (-0.25, -target_y - 0.25, 1.25),
            (0.25, -target_y + 0.25, 1.75),
            3.0,
            1.0,
            1.0,
        ),
        PylonTask(
            "t2",
            (0.0, target_y, 1.5),
            (-0.25, target_y - 0.25, 1.25),
            (0.25, target_y + 0.25, 1.75),
            3.0,
            1.0,
            1.0,
        ),
    )
    return Scene(mission, StructureSource("parametric"), (tower,), pylons, (), 2.0)


def resting(position: tuple[float, float, float], segments: int) -> Waypoints:
    p = np.tile(np.asarray(position, dtype=float), (segments + 1, 1))
    return Waypoints(1.0, 0.0, p, np.zeros_like(p))


def toy_problem(scene: Scene | None = None) -> RefineProblem:
    """Drone a inspects t1 during [8, 11] s, drone b t2 during [12, 15] s; a naive guess."""
    scene = scene or toy_scene()
    n = round(scene.mission.horizon_s)
    windows = (
        TaskWindow("t1", "pylon", "a", 8.0, 11.0),
        TaskWindow("t2", "pylon", "b", 12.0, 15.0),
    )
    guesses = {d.name: resting(d.home_m, n) for d in scene.mission.fleet}
    return RefineProblem(scene, windows, guesses, {"a": 22.0, "b": 24.0})
