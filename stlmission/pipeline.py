"""The pipeline stages as functions: compute a stage's result and its artefact.

Both the single-stage commands (``targets``, ``allocate``, ``refine``, ``report``) and
``run`` go through these functions, so a ``run`` writes byte for byte the artefacts the
chain of single commands would write (a test checks it). Each function returns the
artefact document, validated and re-parsed as a reader will see it, and the typed result
*read back from that document*: the next stage must see the rounded floats a separate
command would read from disk, or ties in the MILP could break differently.

:func:`run_stages` is the whole of ``stlmission run``; :func:`load_plan` and
:func:`load_scene` read the inputs the commands take.
"""

from __future__ import annotations

import dataclasses
import hashlib
from importlib import metadata
from pathlib import Path
from typing import TYPE_CHECKING

from stlmission.artefacts import Document, make_provenance, validated_document
from stlmission.progress import finished, status

if TYPE_CHECKING:
    from stlmission.allocation import Allocation
    from stlmission.mission import Mission
    from stlmission.plan import Plan
    from stlmission.refinement import Progress, RefineSettings
    from stlmission.report import Report
    from stlmission.scene import Obstacle, Scene


def _version(package: str) -> str:
    """The installed version of ``package`` (read from its metadata, without importing it)."""
    try:
        return metadata.version(package)
    except metadata.PackageNotFoundError:
        return "not installed"


def targets_stage(
    mission: Mission, extra_obstacles: tuple[Obstacle, ...] = ()
) -> tuple[Scene, Document]:
    """Extract the scene of ``mission`` (``stlmission targets``).

    ``extra_obstacles`` are added to the structure's (a farm sortie's neighbouring
    turbines): the specification then keeps the drone clear of them too.
    """
    from stlmission.geometry import extract_scene
    from stlmission.scene import Scene

    scene = extract_scene(mission)
    if extra_obstacles:
        scene = dataclasses.replace(scene, obstacles=scene.obstacles + extra_obstacles)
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
        "cvxpy": _version("cvxpy"),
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
    from stlmission.refinement import RefineSettings, problem_from_allocation, refine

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


# --------------------------------------------------------------------------- loading


def load_scene(path: str) -> Scene:
    """A scene from a mission YAML (extracting its targets) or from any later artefact.

    Raises
    ------
    ArtefactError
        The artefact holds no scene (or is not a valid artefact).
    """
    from stlmission.artefacts import load_document
    from stlmission.scene import Scene

    if path != "-" and Path(path).suffix.lower() in (".yaml", ".yml"):
        from stlmission.geometry import extract_scene
        from stlmission.mission import load_mission

        return extract_scene(load_mission(path))
    doc = load_document(path)
    body = doc.data if doc.kind == "targets" else doc.data.get("scene")
    if body is None:
        from stlmission.errors import ArtefactError

        raise ArtefactError(f"{path}: a {doc.kind} artefact holds no scene")
    return Scene.from_dict(body, path)


def load_plan(path: str) -> tuple[Document, Plan]:
    """The plan artefact at ``path`` (``-``: stdin) and its typed Plan.

    A mesh mission's plan gets the folder where its mesh file is found
    (:func:`with_mesh_folder`).

    Raises
    ------
    ArtefactError
        Not a valid plan artefact.
    """
    from stlmission.artefacts import load_document
    from stlmission.errors import ArtefactError
    from stlmission.plan import Plan

    doc = load_document(path, "plan")
    try:
        plan = Plan.from_dict(doc.data, path)
    except (KeyError, ValueError) as exc:
        raise ArtefactError(f"{path}: not a usable plan: {exc}") from None
    return doc, with_mesh_folder(plan, path)


def with_mesh_folder(plan: Plan, path: str) -> Plan:
    """The plan with its mesh mission's folder set: where the mesh file (recorded by its
    sha256) is found, trying the current folder, the plan's folder and the one above."""
    from stlmission.mission import MeshStructure

    if not isinstance(plan.scene.mission.structure, MeshStructure):
        return plan
    from stlmission.geometry.mesh_file import locate_mesh_folder

    here = Path(path).resolve().parent if path != "-" else Path.cwd()
    folder = locate_mesh_folder(plan.scene, [".", str(here), str(here.parent)])
    if folder is None:
        return plan
    mission = dataclasses.replace(plan.scene.mission, base_dir=folder)
    return dataclasses.replace(plan, scene=dataclasses.replace(plan.scene, mission=mission))


def save_document(document: Document, path: str | Path) -> None:
    """Write a validated artefact atomically (``-``: stdout): the text it was made from,
    or its data encoded again for a document read from a file."""
    from stlmission.artefacts.io import dumps, write_text_atomic

    write_text_atomic(document.text if document.text is not None else dumps(document.data), path)


# --------------------------------------------------------------------------- run


@dataclasses.dataclass(frozen=True)
class RunResult:
    """What ``stlmission run`` made: the plan, its report and each stage's wall time and
    CPU time of this process (s)."""

    plan: Plan
    report: Report
    stage_times_s: dict[str, float]
    stage_cpu_s: dict[str, float] = dataclasses.field(default_factory=dict)


def run_stages(
    mission: Mission,
    folder: Path,
    *,
    exact: bool = False,
    figures: Path | None = None,
    time_limit_s: float | None = None,
    progress: Progress | None = None,
) -> RunResult:
    """Every stage of ``stlmission run`` on ``mission``, writing targets.json,
    allocation.json, plan.json and report.json into the existing ``folder``, and the
    figures into ``figures`` (created; ``None``: no figures).

    ``progress`` receives each stage's timing and summary lines and the refine progress.
    The caller decides what an unsatisfied report means (the CLI exits 4).
    """
    import time

    say = progress if progress is not None else (lambda line: None)
    times: dict[str, float] = {}
    cpu: dict[str, float] = {}
    began_cpu = [time.process_time()]

    def stage(name: str, started: float) -> None:
        finished(progress, name)
        times[name] = time.perf_counter() - started
        now = time.process_time()
        cpu[name], began_cpu[0] = now - began_cpu[0], now
        say(f"[{name}] done in {times[name]:.1f} s")

    started = time.perf_counter()
    status(progress, "targets", "extracting obstacles, pylon targets and blade scans")
    scene, targets_doc = targets_stage(mission)
    save_document(targets_doc, folder / "targets.json")
    stage("targets", started)
    say(f"  {scene.summary()}")
    for warning in scene.warnings:
        say(f"  warning: {warning}")
    started = time.perf_counter()
    status(progress, "allocate", "allocating the tasks to the drones")
    alloc, alloc_doc = allocate_stage(scene, targets_doc, exact=exact)
    save_document(alloc_doc, folder / "allocation.json")
    stage("allocate", started)
    say(f"  {alloc.summary()}")
    started = time.perf_counter()
    settings = None
    if time_limit_s is not None:
        from stlmission.refinement import RefineSettings

        solver = mission.solver
        settings = RefineSettings(
            max_iterations=solver.max_iterations,
            smoothing=solver.smoothing,
            time_limit_s=time_limit_s,
        )
    plan, plan_doc = refine_stage(alloc, alloc_doc, settings, progress=progress)
    save_document(plan_doc, folder / "plan.json")
    stage("refine", started)
    started = time.perf_counter()
    status(progress, "report", "re-checking the plan on the fine samples")
    result, report_doc = report_stage(plan, plan_doc)
    save_document(report_doc, folder / "report.json")
    stage("report", started)
    if figures is not None:
        from stlmission._files import prepare_output_folder
        from stlmission.plots import make_figures

        started = time.perf_counter()
        began_cpu[0] = time.process_time()
        status(progress, "plot", f"drawing the figures into {figures}")
        make_figures(plan, prepare_output_folder(figures))
        stage("plot", started)
    say(f"{plan.summary()}")
    say(result.summary())
    say(f"artefacts in {folder}/ (total {sum(times.values()):.1f} s)")
    return RunResult(plan, result, times, cpu)
