"""A farm planned in separate steps, for a workflow manager that runs each as a job
(``workflow/rules/farm.smk``: a Slurm cluster, or many processes on one machine).

The steps are the three parts of :func:`~stlmission.application.farm.plan_farm`, with a
file between them, so ``stlmission farm`` and the steps make the same bytes:

1. :func:`schedule_document`: level 1 on every turbine and the day's schedule
   (:func:`~stlmission.application.farm.allocate_farm`), written as a ``farm_schedule``
   artefact with each sortie's neighbouring turbines. The sorties exist only now: how
   many a turbine needs comes out of its PyVRP split, and a sortie's mission depends on
   the drone the schedule gives it (its pad, its limits) and its slot, so a workflow
   learns them from this file.
2. :func:`plan_sortie`: one sortie of the schedule, planned and certified as
   ``stlmission farm`` plans it, into ``sorties/<name>/``.
3. :func:`assemble_farm`: the farm plan of the schedule once every sortie is planned
   (:func:`~stlmission.application.farm.certify_farm`: the farm's clauses, the
   separation repairs), from the sortie artefacts on disk.

The obstacle boxes of the turbines are extracted again from the farm where they are
needed (a sortie's neighbours in step 2, every turbine in step 3), not read from the
schedule: an artefact's floats are rounded to 11 digits, and the farm's clauses are then
computed from the same boxes as in ``stlmission farm``, to the bit.

``stlmission validate FARM.yaml farm_plan.json`` then re-checks the result
(:func:`~stlmission.application.farm.check_farm_plan`).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from stlmission.application.farm import (
    allocate_farm,
    certify_farm,
    plan_sortie_job,
    scheduled_sorties,
    sortie_job,
    sortie_result,
    sortie_verdict,
    turbine_obstacles,
)
from stlmission.farm.certificate import Say
from stlmission.farm.results import FarmPlan, SortieResult
from stlmission.farm.scenes import neighbours
from stlmission.farm.sorties import Schedule, TurbineSorties
from stlmission.kernel.artefacts import (
    Document,
    canonical_sha256,
    load_document,
    make_provenance,
    validated_document,
)
from stlmission.kernel.errors import ArtefactError, InputError
from stlmission.model.farm import FarmMission
from stlmission.report import Report

#: The schedule's file name in the output folder of the steps.
SCHEDULE_FILE = "farm_schedule.json"


@dataclass(frozen=True)
class FarmSchedule:
    """Level 1 and the day's schedule, as :func:`schedule_document` wrote them."""

    per_turbine: tuple[TurbineSorties, ...]
    day: Schedule
    #: Each sortie's neighbouring turbines (whose boxes are in its scene).
    neighbours: dict[str, tuple[str, ...]]

    def __post_init__(self) -> None:
        if {s.name for s in self.day.sorties} != set(self.neighbours):
            raise ValueError("Expected the neighbours of every sortie.")


def schedule_document(farm: FarmMission, *, jobs: int = 1, say: Say | None = None) -> Document:
    """Step 1: the ``farm_schedule`` artefact of ``farm`` (level 1 in ``jobs`` processes)."""
    per_turbine, obstacles, day = allocate_farm(farm, jobs=jobs, say=say)
    body = {
        "allocation": {
            "order": day.order,
            "makespan_s": day.makespan_s,
            "flying_s": day.flying_s,
            "lower_bound_s": day.lower_bound_s,
            "schedule_bound_s": day.schedule_bound_s,
        },
        "turbines": [dataclasses.asdict(t) for t in per_turbine],
        "sorties": [
            {**dataclasses.asdict(s), "neighbours": list(neighbours(farm, s, obstacles))}
            for s in day.sorties
        ],
    }
    provenance = make_provenance("farm", {"farm": farm.to_dict()}, seed=farm.solver.seed)
    return validated_document("farm_schedule", body, provenance)


def read_schedule(path: str | Path, farm: FarmMission) -> FarmSchedule:
    """The schedule at ``path``, made from ``farm``.

    Raises
    ------
    ArtefactError
        Not a valid ``farm_schedule``, or made from another farm.
    """
    doc = load_document(path, "farm_schedule")
    if doc.provenance["inputs"].get("farm") != canonical_sha256(farm.to_dict()):
        raise ArtefactError(f"{path}: $.provenance.inputs.farm: made from another farm")
    per_turbine = []
    for t in doc.data["turbines"]:
        per_turbine.append(
            TurbineSorties(
                turbine=t["turbine"],
                station=t["station"],
                drones=tuple(t["drones"]),
                tasks=tuple(tuple(names) for names in t["tasks"]),
                durations_s=tuple(tuple(row) for row in t["durations_s"]),
                tour_s=tuple(tuple(row) for row in t["tour_s"]),
                work_bound_s=t["work_bound_s"],
                min_sorties=t["min_sorties"],
                longest_task_s=t["longest_task_s"],
            )
        )
    if [t.name for t in farm.turbines] != [t.turbine for t in per_turbine]:
        raise ArtefactError(f"{path}: $.turbines: not the turbines of farm {farm.name}")
    a = doc.data["allocation"]
    day = Schedule(
        sorties=scheduled_sorties(doc),
        makespan_s=a["makespan_s"],
        flying_s=a["flying_s"],
        lower_bound_s=a["lower_bound_s"],
        schedule_bound_s=a["schedule_bound_s"],
        order=a["order"],
    )
    near = {r["name"]: tuple(r["neighbours"]) for r in doc.data["sorties"]}
    return FarmSchedule(tuple(per_turbine), day, near)


def plan_sortie(farm: FarmMission, folder: Path, name: str) -> SortieResult:
    """Step 2: plan and certify sortie ``name`` of ``folder``'s schedule into
    ``folder/sorties/<name>/`` (its four artefacts, as ``stlmission farm`` writes them).

    Raises
    ------
    InputError
        No such sortie in the schedule (the message lists a few).
    """
    schedule = read_schedule(folder / SCHEDULE_FILE, farm)
    sortie = next((s for s in schedule.day.sorties if s.name == name), None)
    if sortie is None:
        names = [s.name for s in schedule.day.sorties]
        shown = ", ".join(names[:5]) + (", ..." if len(names) > 5 else "")
        raise InputError(f"--sortie {name}: not a sortie of {folder / SCHEDULE_FILE} ({shown})")
    near = schedule.neighbours[name]
    job = sortie_job(farm, sortie, near, turbine_obstacles(farm, near), folder)
    return sortie_result(sortie, near, plan_sortie_job(job))


def assemble_farm(
    farm: FarmMission, folder: Path, *, jobs: int = 1, say: Say | None = None
) -> FarmPlan:
    """Step 3: the farm plan of ``folder``'s schedule from the sortie artefacts in
    ``folder/sorties/`` (each sortie's verdict read from its report); the turbines'
    boxes extracted in ``jobs`` processes.

    Raises
    ------
    ArtefactError
        A sortie's plan or report missing or invalid, a report not made from its plan,
        or a sortie's neighbours not the schedule's.
    """
    schedule = read_schedule(folder / SCHEDULE_FILE, farm)
    obstacles = turbine_obstacles(farm, jobs=jobs)
    results = []
    for s in schedule.day.sorties:
        sub = folder / "sorties" / s.name
        plan_doc = load_document(sub / "plan.json", "plan")
        report_doc = load_document(sub / "report.json", "report")
        if report_doc.provenance["inputs"].get("plan") != plan_doc.sha256:
            raise ArtefactError(f"{sub / 'report.json'}: not made from {sub / 'plan.json'}")
        report = Report.from_dict(report_doc.data, str(sub / "report.json"))
        near = neighbours(farm, s, obstacles)
        if near != schedule.neighbours[s.name]:
            raise ArtefactError(
                f"{folder / SCHEDULE_FILE}: sortie {s.name}: neighbours "
                f"{list(schedule.neighbours[s.name])}, the farm's are {list(near)}"
            )
        results.append(sortie_result(s, near, sortie_verdict(plan_doc, report_doc, report)))
    return certify_farm(
        farm,
        schedule.per_turbine,
        obstacles,
        schedule.day,
        tuple(results),
        folder,
        say,
    )


def sortie_names(path: str | Path) -> list[str]:
    """The sorties of a ``farm_schedule`` file, in its order."""
    data: dict[str, Any] = load_document(path, "farm_schedule").data
    return [s["name"] for s in data["sorties"]]
