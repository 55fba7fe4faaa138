"""The pipeline stages as functions: compute a stage's result and its artefact.

Both the single-stage commands (``targets``, ``allocate``, ``refine``, ``report``) and
``run`` go through these functions, so a ``run`` writes byte for byte the artefacts the
chain of single commands would write (a test checks it). Each function returns the
artefact document, validated and re-parsed as a reader will see it, and the typed result
*read back from that document*: the next stage must see the rounded floats a separate
command would read from disk, or ties in the MILP could break differently.

:func:`run_stages` is the whole of ``stlmission run``; :func:`load_scene` and
:func:`load_plan_input` read the inputs the commands take. Provenance names each solver
as :func:`solver_versions` does.
"""

from __future__ import annotations

import dataclasses
import hashlib
from importlib import metadata
from pathlib import Path
from typing import Any

from stlmission.allocation import Allocation, allocate
from stlmission.application.api import plan_of, refine
from stlmission.application.flown import envelope_of, fly_and_tighten
from stlmission.fly.flight import FlightOptions, FlightResult, fly_plan
from stlmission.fly.vehicle import Vehicle
from stlmission.geometry import extract_scene
from stlmission.kernel._files import prepare_output_folder, read_input_bytes
from stlmission.kernel.artefacts import Document, load_document, make_provenance, validated_document
from stlmission.kernel.artefacts.io import dumps, write_text_atomic
from stlmission.kernel.errors import ArtefactError, InfeasibleError, InputError, naming_file
from stlmission.kernel.progress import finished, status
from stlmission.model.events import Event
from stlmission.model.mission import FlightSettings, Mission
from stlmission.model.mission_parsing import load_mission
from stlmission.model.plan import Plan
from stlmission.model.scene import Obstacle, Scene
from stlmission.plots import make_figures
from stlmission.refinement import Progress, RefineSettings
from stlmission.replanning import ReplanResult, ReplanSettings
from stlmission.replanning.policy import assured_replan
from stlmission.report import FlightCheck, Report, make_report
from stlmission.simulation import Scenario, SimulationResult, simulate
from stlmission.simulation.plant import RotorpyOptions

#: The package whose installed version a provenance ``solvers`` entry records.
_SOLVER_PACKAGES = {
    "casadi": "casadi",
    "cvxpy": "cvxpy",
    "highs": "highspy",  # the package, not Highs().version(): a Highs object prints a banner
    "numpy": "numpy",
    "pyvrp": "pyvrp",
    "rotorpy": "rotorpy",
    "trimesh": "trimesh",
}
#: Solvers that come inside another package: where they come from.
_BUNDLED_SOLVERS = {"ipopt": "bundled with casadi", "linear_solver": "mumps"}


def solver_versions(*names: str) -> dict[str, str]:
    """The provenance ``solvers`` entries of ``names``: the installed version of each
    solver's package (read from its metadata, without importing it; ``not installed``
    when absent), or where a bundled solver comes from. The one vocabulary of every stage."""
    out = {}
    for name in names:
        if name in _BUNDLED_SOLVERS:
            out[name] = _BUNDLED_SOLVERS[name]
            continue
        try:
            out[name] = metadata.version(_SOLVER_PACKAGES[name])
        except metadata.PackageNotFoundError:
            out[name] = "not installed"
    return out


#: The solvers a refine and a replan use.
REFINE_SOLVERS = ("casadi", "ipopt", "linear_solver")
REPLAN_SOLVERS = (*REFINE_SOLVERS, "highs")


def targets_stage(
    mission: Mission, extra_obstacles: tuple[Obstacle, ...] = ()
) -> tuple[Scene, Document]:
    """Extract the scene of ``mission`` (``stlmission targets``).

    ``extra_obstacles`` are added to the structure's (a farm sortie's neighbouring
    turbines and the other drones' pads): the specification then keeps the drone clear
    of them too.
    """
    try:
        scene = extract_scene(mission)
    except (InfeasibleError, InputError) as exc:
        raise naming_file(exc, mission.source) from None
    if extra_obstacles:
        scene = dataclasses.replace(scene, obstacles=scene.obstacles + extra_obstacles)
    provenance = make_provenance(
        "targets", {"mission": mission.to_dict()}, solvers=solver_versions("trimesh")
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
    provenance = make_provenance(
        "allocate",
        {"targets": targets},
        options=options,
        solvers=solver_versions("highs", "cvxpy", "pyvrp"),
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
    settings = settings or RefineSettings.from_mission(allocation.scene.mission)
    plan = refine(allocation, settings, progress)
    options = dataclasses.asdict(settings)
    if not settings.clause_margins_m:  # a plan without flight margins keeps its provenance
        del options["clause_margins_m"]
    provenance = make_provenance(
        "refine",
        {"allocation": allocation_doc},
        options=options,
        solvers=solver_versions(*REFINE_SOLVERS),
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
    flight: FlightCheck | None = None,
    notes: tuple[str, ...] = (),
) -> tuple[Report, Document]:
    """Certify a plan independently (``stlmission report``); ``source`` names its file;
    ``flight`` is the flight section ``run`` measured (:mod:`.flown`); ``notes`` are
    added to the report's."""
    result = make_report(plan, rate_hz=rate_hz, mesh_path=mesh_path, source=source)
    if flight is not None:  # flown from the plan's mission, seeded: the plan's hash pins it
        result = dataclasses.replace(result, flight=flight)
    if notes:
        result = dataclasses.replace(result, notes=result.notes + notes)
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
    if path != "-" and Path(path).suffix.lower() in (".yaml", ".yml"):
        return extract_scene(load_mission(path))
    doc = load_document(path)
    body = doc.data if doc.kind == "targets" else doc.data.get("scene")
    if body is None:
        raise ArtefactError(f"{path}: a {doc.kind} artefact holds no scene")
    return Scene.from_dict(body, path)


def load_plan_input(path: str) -> tuple[Document, Plan]:
    """The plan artefact a command reads from ``path`` (``-``: stdin): its document, whose
    hash the next artefact's provenance records, and its typed plan
    (:func:`~stlmission.application.api.plan_of`)."""
    document = load_document(path, "plan")
    return document, plan_of(document, path)


def save_document(document: Document, path: str | Path) -> None:
    """Write a validated artefact atomically (``-``: stdout): the text it was made from,
    or its data encoded again for a document read from a file."""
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
    fly: bool = True,
) -> RunResult:
    """Every stage of ``stlmission run`` on ``mission``, writing targets.json,
    allocation.json, plan.json and report.json into the existing ``folder``, and the
    figures into ``figures`` (created; ``None``: no figures).

    A mission with a ``flight`` section is flown and re-planned (:mod:`.flown`) unless
    ``fly`` is false: then it is planned as without one, and the report's notes say that
    its flight section was not flown.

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
    settings = RefineSettings.from_mission(mission, time_limit_s=time_limit_s)
    flown = None
    notes: tuple[str, ...] = ()
    if mission.flight is not None and not fly:
        notes = (not_flown(mission.flight),)
        say(f"[flight] {notes[0]}")
    if mission.flight is None or not fly:
        plan, plan_doc = refine_stage(alloc, alloc_doc, settings, progress=progress)
    else:
        flown = fly_and_tighten(
            mission,
            lambda s: refine_stage(alloc, alloc_doc, s, progress=progress),
            settings,
            progress,
        )
        plan, plan_doc = flown.plan, flown.document
    save_document(plan_doc, folder / "plan.json")
    stage("refine", started)
    started = time.perf_counter()
    status(progress, "report", "re-checking the plan on the fine samples")
    result, report_doc = report_stage(
        plan, plan_doc, flight=None if flown is None else flown.check, notes=notes
    )
    save_document(report_doc, folder / "report.json")
    stage("report", started)
    if figures is not None:
        started = time.perf_counter()
        began_cpu[0] = time.process_time()
        status(progress, "plot", f"drawing the figures into {figures}")
        make_figures(plan, prepare_output_folder(figures))
        stage("plot", started)
    say(f"{plan.summary()}")
    say(result.summary())
    if result.flight is not None:
        say(result.flight.summary())
    say(f"artefacts in {folder}/ (total {sum(times.values()):.1f} s)")
    return RunResult(plan, result, times, cpu)


def not_flown(flight: FlightSettings) -> str:
    """The report's note for a flight section ``run --no-fly`` skipped."""
    return (
        f"not flown (run --no-fly): the mission's flight section ({flight.flights} flights of "
        f"{flight.vehicle} with {flight.controller}, {envelope_of(flight).text()}) was "
        "skipped; the plan is certified, not flown"
    )


def replan_stage(
    plan_doc: Any,
    plan: Plan,
    event: Event,
    settings: ReplanSettings | None = None,
    progress: Progress | None = None,
    source: str = "<event>",
) -> tuple[ReplanResult, Any]:
    """Replan, retrying below ζ (:func:`stlmission.replanning.policy.assured_replan`), and
    build the new ``plan`` artefact (``stlmission replan``).

    Its provenance records the parent plan's hash (input ``plan``) and the canonical
    hash of the normalised event (input ``event``, :meth:`Event.to_dict`).
    """
    settings = settings or ReplanSettings()
    result = assured_replan(plan, event, settings, progress=progress, source=source).result
    provenance = make_provenance(
        "replan",
        {"plan": plan_doc, "event": event.to_dict()},
        options=dataclasses.asdict(settings),
        solvers=solver_versions(*REPLAN_SOLVERS),
    )
    return result, validated_document("plan", result.body(), provenance)


def fly_stage(
    plan_doc: Any,
    plan: Plan,
    vehicle: Vehicle,
    options: FlightOptions,
    progress: Any = None,
) -> tuple[FlightResult, Any]:
    """Fly and build the ``flight`` artefact (``stlmission fly``)."""
    result = fly_plan(plan, vehicle, options, progress)
    provenance = make_provenance(
        "fly",
        {"plan": plan_doc},
        options={
            "vehicle": vehicle.name,
            "wind": options.wind.text(),
            "rate_hz": options.rate_hz,
            "integrator": options.integrator,
            "controller": options.controller,
        },
        solvers=solver_versions("rotorpy", "numpy"),
        seed=options.seed,
    )
    return result, validated_document("flight", result.to_dict(), provenance)


def simulate_stage(
    plan_doc: Any,
    plan: Plan,
    scenario: Scenario,
    *,
    seed: int | None = None,
    replanning: bool = True,
    progress: Progress | None = None,
    source: str = "<scenario>",
    warn: Progress | None = None,
    plant: RotorpyOptions | None = None,
) -> tuple[SimulationResult, Any]:
    """Simulate and build the ``simulation`` artefact (``stlmission simulate``)."""
    result = simulate(
        plan,
        scenario,
        seed=seed,
        replanning=replanning,
        progress=progress,
        source=source,
        warn=warn,
        plant=plant,
    )
    options: dict[str, Any] = {"replanning": replanning}
    solvers = solver_versions("numpy", *(REPLAN_SOLVERS if result.replans else ()))
    if plant is not None:
        options["plant"] = "rotorpy"
        options["vehicle"] = plant.vehicle.name
        options["wind"] = plant.wind.text()
        options["rate_hz"] = plant.rate_hz
        solvers |= solver_versions("rotorpy")
    provenance = make_provenance(
        "simulate",
        {"plan": plan_doc, "scenario": scenario.to_dict()},
        options=options,
        solvers=solvers,
        seed=result.seed,
    )
    return result, validated_document("simulation", result.to_dict(), provenance)
