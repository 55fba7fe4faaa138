"""The pipeline stages as functions: compute a stage's result and its artefact.

Both the single-stage commands (``targets``, ``allocate``, ``refine``, ``report``) and
``run`` go through these functions, so a ``run`` writes byte for byte the artefacts the
chain of single commands would write (a test checks it). Each function returns the
artefact document, validated and re-parsed as a reader will see it, and the typed result
*read back from that document*: the next stage must see the rounded floats a separate
command would read from disk, or ties in the MILP could break differently.
"""

from __future__ import annotations

import dataclasses
import hashlib
from importlib import metadata
from typing import TYPE_CHECKING

from stlmission.artefacts import Document, make_provenance, validated_document

if TYPE_CHECKING:
    from stlmission.allocation import Allocation
    from stlmission.mission import Mission
    from stlmission.plan import Plan
    from stlmission.refine import Progress, RefineSettings
    from stlmission.report import Report
    from stlmission.scene import Scene


def targets_stage(mission: Mission) -> tuple[Scene, Document]:
    """Extract the scene of ``mission`` (``stlmission targets``)."""
    from stlmission.geometry import extract_scene
    from stlmission.scene import Scene

    scene = extract_scene(mission)
    provenance = make_provenance(
        "targets", {"mission": mission.to_dict()}, solvers={"trimesh": metadata.version("trimesh")}
    )
    doc = validated_document("targets", scene.to_dict(), provenance)
    read = Scene.from_dict(doc.data, "targets")
    # The mesh path of a mesh structure is resolved against the mission file's folder.
    mission_read = dataclasses.replace(read.mission, base_dir=mission.base_dir)
    return dataclasses.replace(read, mission=mission_read), doc


def allocate_stage(
    scene: Scene,
    targets: Document,
    *,
    objective: str | None = None,
    exact: bool = False,
    time_limit_s: float | None = None,
) -> tuple[Allocation, Document]:
    """Allocate the scene's tasks (``stlmission allocate``)."""
    import cvxpy

    from stlmission.allocation import Allocation, allocate

    alloc = allocate(
        scene,
        objective=objective,  # type: ignore[arg-type]
        exact=exact,
        time_limit_s=time_limit_s,
    )
    solver = scene.mission.solver
    options = {
        "objective": alloc.objective,
        "exact": exact,
        "time_limit_s": time_limit_s
        if time_limit_s is not None
        else solver.allocation_time_limit_s,
    }
    # The package version, not Highs().version(): making a Highs object prints a banner.
    versions = {
        "highs": metadata.version("highspy"),
        "cvxpy": cvxpy.__version__,
        "pyvrp": metadata.version("pyvrp"),
    }
    provenance = make_provenance(
        "allocate", {"targets": targets}, options=options, solvers=versions
    )
    doc = validated_document("allocation", alloc.to_dict(), provenance)
    read = Allocation.from_dict(doc.data, "allocation")
    return dataclasses.replace(read, scene=scene, timings=alloc.timings), doc


def refine_stage(
    allocation: Allocation,
    allocation_doc: Document,
    settings: RefineSettings | None = None,
    progress: Progress | None = None,
) -> tuple[Plan, Document]:
    """Optimise and certify the trajectories (``stlmission refine``)."""
    from stlmission.plan import Plan
    from stlmission.refine import RefineSettings, problem_from_allocation, refine

    mission = allocation.scene.mission
    settings = settings or RefineSettings(
        max_iterations=mission.solver.max_iterations, smoothing=mission.solver.smoothing
    )
    plan = refine(problem_from_allocation(allocation), settings, progress)
    provenance = make_provenance(
        "refine",
        {"allocation": allocation_doc},
        options=dataclasses.asdict(settings),
        solvers={
            "casadi": metadata.version("casadi"),
            "ipopt": "bundled with casadi",
            "linear_solver": "mumps",
        },
    )
    doc = validated_document("plan", plan.to_dict(), provenance)
    read = Plan.from_dict(doc.data, "plan")
    return dataclasses.replace(read, scene=allocation.scene, timings=plan.timings), doc


def report_stage(
    plan: Plan,
    plan_doc: Document,
    *,
    rate_hz: float = 100.0,
    mesh_path: str | None = None,
    source: str = "plan",
) -> tuple[Report, Document]:
    """Certify a plan independently (``stlmission report``); ``source`` names its file."""
    from stlmission._files import read_input_bytes
    from stlmission.report import make_report

    result = make_report(plan, rate_hz=rate_hz, mesh_path=mesh_path, source=source)
    provenance = make_provenance("report", {"plan": plan_doc}, options={"rate_hz": rate_hz})
    if mesh_path is not None:
        provenance["inputs"]["mesh"] = hashlib.sha256(read_input_bytes(mesh_path)).hexdigest()
    return result, validated_document("report", result.to_dict(), provenance)
