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

from stlmission.kernel._version import __version__

#: Public name -> the module that defines it.
_EXPORTS: dict[str, str] = {
    # stages
    "load_mission": "stlmission.model.mission_parsing",
    "extract_scene": "stlmission.geometry",
    "allocate": "stlmission.allocation",
    "refine": "stlmission.application.api",
    "make_report": "stlmission.report",
    "load_event": "stlmission.model.events",
    "replan": "stlmission.replanning",
    "load_scenario": "stlmission.simulation",
    "simulate": "stlmission.simulation",
    "builtin_vehicle": "stlmission.fly.vehicle",
    "fly_plan": "stlmission.fly.flight",
    "export_plan": "stlmission.export",
    "load_plan": "stlmission.application.api",
    # settings and results
    "Mission": "stlmission.model.mission",
    "Scene": "stlmission.model.scene",
    "Allocation": "stlmission.allocation",
    "RefineSettings": "stlmission.refinement",
    "Plan": "stlmission.model.plan",
    "Report": "stlmission.report",
    "Event": "stlmission.model.events",
    "ReplanResult": "stlmission.replanning",
    "Scenario": "stlmission.simulation",
    "SimulationResult": "stlmission.simulation",
    "FlightResult": "stlmission.fly.flight",
    "ExportResult": "stlmission.export",
    # errors
    "StlMissionError": "stlmission.kernel.errors",
    "InputError": "stlmission.kernel.errors",
    "MissionError": "stlmission.kernel.errors",
    "ArtefactError": "stlmission.kernel.errors",
    "SpecError": "stlmission.kernel.errors",
    "GeometryError": "stlmission.kernel.errors",
    "EventError": "stlmission.kernel.errors",
    "ScenarioError": "stlmission.kernel.errors",
    "InfeasibleError": "stlmission.kernel.errors",
    "UnsatisfiedError": "stlmission.kernel.errors",
    "EnvironmentFailure": "stlmission.kernel.errors",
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
    from stlmission.application.api import load_plan, refine
    from stlmission.export import ExportResult, export_plan
    from stlmission.fly.flight import FlightResult, fly_plan
    from stlmission.fly.vehicle import builtin_vehicle
    from stlmission.geometry import extract_scene
    from stlmission.kernel.errors import (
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
    from stlmission.model.events import Event, load_event
    from stlmission.model.mission import Mission
    from stlmission.model.mission_parsing import load_mission
    from stlmission.model.plan import Plan
    from stlmission.model.scene import Scene
    from stlmission.refinement import RefineSettings
    from stlmission.replanning import ReplanResult, replan
    from stlmission.report import Report, make_report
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
