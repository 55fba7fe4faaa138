r"""Closed-loop execution of a plan on a disturbed model, with online monitoring and
event-triggered replanning (``stlmission simulate``).

Each drone tracks its plan's references under a wind-like disturbance, on the point-mass
plant (a saturated PD law with feed-forward) or rotorpy's quadrotor
(:mod:`stlmission.simulation.plant`). A monitor predicts the plan's
robustness from the flown samples and the predicted tracking error; scripted events and
the prediction trigger replans (:class:`Triggers`, :class:`Replanner`), owned by one
runner (:class:`ClosedLoop`). The verdict is the exact robustness of the *flown* trace
for the original formula, adjusted for lost drones, new obstacles and added tasks.

The model's equations, the triggers' rules and the final formula are written out in
``docs/replanning.md`` ("The closed-loop model, exactly"); the scenario file's fields
in ``docs/scenario-reference.md``.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np

from stlmission.kernel._types import FloatArray
from stlmission.kernel.errors import ScenarioError
from stlmission.model.endurance import fleet_airborne
from stlmission.model.plan import Plan
from stlmission.simulation.closed_loop import ClosedLoop
from stlmission.simulation.plant import RotorpyOptions
from stlmission.simulation.results import (
    FINAL_DESCRIPTION,
    ReplanRecord,
    SimulationResult,
    SimulationWarning,
    TriggerRecord,
)
from stlmission.simulation.scenario import (
    Gust,
    ObstacleOnPath,
    Scenario,
    ScriptedEvent,
    Tracking,
    Triggers,
    Wind,
    check_scenario,
    load_scenario,
    scenario_from_dict,
)
from stlmission.simulation.state import LOST_OFFSET_M

Progress = Callable[[str], None]


__all__ = [
    "FINAL_DESCRIPTION",
    "LOST_OFFSET_M",
    "Gust",
    "ObstacleOnPath",
    "ReplanRecord",
    "Scenario",
    "ScenarioError",
    "ScriptedEvent",
    "SimulationResult",
    "SimulationWarning",
    "Tracking",
    "TriggerRecord",
    "Triggers",
    "Wind",
    "check_scenario",
    "load_scenario",
    "scenario_from_dict",
    "simulate",
]


def simulate(
    plan: Plan,
    scenario: Scenario,
    *,
    seed: int | None = None,
    replanning: bool = True,
    progress: Progress | None = None,
    source: str = "<scenario>",
    warn: Progress | None = None,
    plant: RotorpyOptions | None = None,
) -> SimulationResult:
    """Fly ``plan`` through ``scenario`` (see the module docs).

    Parameters
    ----------
    plan
        The plan to execute (a replanned plan starts at its own start time).
    scenario
        Disturbances, scripted events and trigger settings.
    seed
        Seed of the gusts' random generator (default: the scenario's).
    replanning
        ``False`` records triggers but never replans (the baseline to compare with).
    progress
        Called with a line per event, trigger and replan.
    warn
        Called at once with each warning (a replan adopted below ζ, a drone braking
        during a replan's latency, a failed replan, a drone out of control), also kept
        in the result.
    plant
        ``None``: the point mass; else fly rotorpy's quadrotors
        (:mod:`stlmission.simulation.plant`).

    Raises
    ------
    ScenarioError
        The scenario does not fit the plan.
    InfeasibleError
        The rotorpy vehicle cannot deliver what a drone's limits or plan need.
    """
    began = time.perf_counter()
    step = check_scenario(plan, scenario, source)
    seed = scenario.seed if seed is None else seed
    grid = plan.scene.mission.solver.grid  # the plans' grid, passed down from here
    loop = ClosedLoop(plan, scenario, seed, replanning, step, progress, warn, plant, grid=grid)
    loop.run()
    total, clauses = loop.monitor.final()
    state, replans = loop.state, loop.replanner.replans
    P, V = state.flown()
    times: FloatArray = state.t_start + state.dt * np.arange(P.shape[0], dtype=float)
    timings = {"total_s": time.perf_counter() - began}
    for i, r in enumerate(replans, start=1):
        timings[f"replan_{i}_s"] = r.wall_s
        for j, a in enumerate(r.attempts, start=1):
            timings[f"replan_{i}_attempt_{j}_s"] = a.wall_s
    return SimulationResult(
        mission=plan.scene.mission.name,
        scenario=scenario,
        seed=seed,
        replanning=replanning,
        step_s=state.h,
        sample_period_s=state.dt,
        times=times,
        positions={n: P[:, i] for i, n in enumerate(state.names)},
        velocities={n: V[:, i] for i, n in enumerate(state.names)},
        lost_at=dict(state.lost_at),
        events=tuple(state.fired),
        triggers=tuple(loop.replanner.triggers),
        replans=tuple(replans),
        final_robustness=total,
        final_clauses=clauses,
        excluded_tasks=tuple(sorted(state.impossible)),
        timings=timings,
        threshold=plan.threshold,
        endurance=fleet_airborne(
            plan.scene.mission,
            times,
            {n: P[:, i] for i, n in enumerate(state.names) if n not in state.lost_at},
        ),
        warnings=tuple(state.warnings),
        plant=state.plant.to_dict(),
        monitored=tuple(loop.triggers.monitored),
        first_plan=plan,
    )
