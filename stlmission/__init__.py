"""stlmission: cooperative multi-drone inspection planning from STL specifications.

The library API, one function per pipeline stage (each the code the command of the same
name runs)::

    mission = stlmission.load_mission("missions/mockup_2uav.yaml")
    scene = stlmission.extract_scene(mission)      # stlmission targets
    allocation = stlmission.allocate(scene)        # stlmission allocate
    plan = stlmission.refine(allocation)           # stlmission refine
    report = stlmission.make_report(plan)          # stlmission report

then ``replan(plan, load_event(...))``, ``simulate(plan, load_scenario(...))``,
``fly_plan(plan, builtin_vehicle("crazyflie"))`` and ``export_plan(plan, "csv", folder)``.
Errors are :class:`StlMissionError` subclasses (the command line maps each to its exit
code). Every name is imported on first use, so ``import stlmission`` stays instant and
pulls in none of casadi, cvxpy, trimesh or matplotlib.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

__version__ = "0.1.0"

#: Public name -> the module that defines it.
_EXPORTS: dict[str, str] = {
    # stages
    "load_mission": "stlmission.mission",
    "extract_scene": "stlmission.geometry",
    "allocate": "stlmission.allocation",
    "refine": "stlmission.api",
    "make_report": "stlmission.report",
    "load_event": "stlmission.events",
    "replan": "stlmission.replanning",
    "load_scenario": "stlmission.simulation",
    "simulate": "stlmission.simulation",
    "builtin_vehicle": "stlmission.fly.vehicle",
    "fly_plan": "stlmission.fly.flight",
    "export_plan": "stlmission.export",
    "load_plan": "stlmission.api",
    # settings and results
    "Mission": "stlmission.mission",
    "Scene": "stlmission.scene",
    "Allocation": "stlmission.allocation",
    "RefineSettings": "stlmission.refinement",
    "Plan": "stlmission.plan",
    "Report": "stlmission.report",
    "Event": "stlmission.events",
    "ReplanResult": "stlmission.replanning",
    "Scenario": "stlmission.simulation",
    "SimulationResult": "stlmission.simulation",
    "FlightResult": "stlmission.fly.flight",
    "ExportResult": "stlmission.export",
    # errors
    "StlMissionError": "stlmission.errors",
    "InputError": "stlmission.errors",
    "MissionError": "stlmission.errors",
    "ArtefactError": "stlmission.errors",
    "SpecError": "stlmission.errors",
    "GeometryError": "stlmission.errors",
    "EventError": "stlmission.errors",
    "ScenarioError": "stlmission.errors",
    "InfeasibleError": "stlmission.errors",
    "UnsatisfiedError": "stlmission.errors",
    "EnvironmentFailure": "stlmission.errors",
}

__all__ = [
    "Allocation",
    "ArtefactError",
    "EnvironmentFailure",
    "Event",
    "EventError",
    "ExportResult",
    "FlightResult",
    "GeometryError",
    "InfeasibleError",
    "InputError",
    "Mission",
    "MissionError",
    "Plan",
    "RefineSettings",
    "ReplanResult",
    "Report",
    "Scenario",
    "ScenarioError",
    "Scene",
    "SimulationResult",
    "SpecError",
    "StlMissionError",
    "UnsatisfiedError",
    "__version__",
    "allocate",
    "builtin_vehicle",
    "export_plan",
    "extract_scene",
    "fly_plan",
    "load_event",
    "load_mission",
    "load_plan",
    "load_scenario",
    "make_report",
    "refine",
    "replan",
    "simulate",
]

if TYPE_CHECKING:
    from stlmission.allocation import Allocation, allocate
    from stlmission.api import load_plan, refine
    from stlmission.errors import (
        ArtefactError,
        EnvironmentFailure,
        EventError,
        GeometryError,
        InfeasibleError,
        InputError,
        MissionError,
        ScenarioError,
        SpecError,
        StlMissionError,
        UnsatisfiedError,
    )
    from stlmission.events import Event, load_event
    from stlmission.export import ExportResult, export_plan
    from stlmission.fly.flight import FlightResult, fly_plan
    from stlmission.fly.vehicle import builtin_vehicle
    from stlmission.geometry import extract_scene
    from stlmission.mission import Mission, load_mission
    from stlmission.plan import Plan
    from stlmission.refinement import RefineSettings
    from stlmission.replanning import ReplanResult, replan
    from stlmission.report import Report, make_report
    from stlmission.scene import Scene
    from stlmission.simulation import (
        Scenario,
        SimulationResult,
        load_scenario,
        simulate,
    )


def __getattr__(name: str) -> Any:
    """Import a public name's module on first use (PEP 562)."""
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'stlmission' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
