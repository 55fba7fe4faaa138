"""Planning a farm's day: sorties, then each sortie planned and certified as a mission is.

:func:`plan_farm` allocates the sorties (:mod:`stlmission.farm.sorties`), then runs every
sortie through the stages of ``stlmission run`` (targets, allocate, refine, report;
:mod:`stlmission.application.stages`) in a process pool: a sortie is an ordinary
one-drone mission (:mod:`stlmission.farm.scenes`) whose drone's ``endurance_s`` is its
usable battery, so its own certificate holds the endurance clause
(:mod:`stlmission.model.endurance`). Its artefacts go to ``sorties/<name>/``. The farm's
certificate (:mod:`stlmission.farm.certificate`) then adds what no single sortie can
see; a sortie that comes closer than the separation to another is started after it ends
and the farm re-checked. :func:`replan_farm` plans the rest of a day after an event,
:func:`check_farm_plan` re-derives a written farm plan's certificate.
"""

from __future__ import annotations

import dataclasses
import math
import multiprocessing
import os
import shutil
import time
from collections.abc import Callable, Iterator
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path
from typing import Any

from stlmission.application.api import load_plan
from stlmission.application.stages import (
    allocate_stage,
    refine_stage,
    report_stage,
    save_document,
    targets_stage,
)
from stlmission.farm.certificate import FarmClause, Say, farm_clauses, separate, track_of
from stlmission.farm.figures import farm_figures
from stlmission.farm.replan import rest_of_day
from stlmission.farm.results import FarmPlan, SortieResult, farm_plan_body
from stlmission.farm.scenes import neighbours, pad_boxes, prefixed, sortie_mission
from stlmission.farm.sorties import (
    Schedule,
    ScheduledSortie,
    TurbineSorties,
    schedule,
    sortie_name,
    turbine_sorties,
)
from stlmission.geometry import extract_scene
from stlmission.kernel.artefacts import (
    Document,
    canonical_sha256,
    load_document,
    make_provenance,
    validated_document,
)
from stlmission.kernel.errors import ArtefactError
from stlmission.model.farm import FarmEvent, FarmMission
from stlmission.model.farm_parsing import parse_farm
from stlmission.model.plan import Plan
from stlmission.model.scene import Obstacle
from stlmission.report import Report


def plan_sortie_job(job: dict[str, Any]) -> dict[str, Any]:
    """Worker: plan and certify one sortie (a job of :func:`sortie_work`), write its
    artefacts, return its summary."""
    began = time.perf_counter()
    farm = parse_farm(job["farm"], "farm", job["base_dir"])
    sortie = ScheduledSortie(**job["sortie"])
    mission = sortie_mission(farm, sortie)
    extra = tuple(Obstacle.from_dict(o, "farm") for o in job["obstacles"])
    folder = Path(job["folder"])
    folder.mkdir(parents=True, exist_ok=True)
    scene, targets_doc = targets_stage(mission, extra)
    save_document(targets_doc, folder / "targets.json")
    alloc, alloc_doc = allocate_stage(scene, targets_doc)
    save_document(alloc_doc, folder / "allocation.json")
    plan, plan_doc = refine_stage(alloc, alloc_doc)
    save_document(plan_doc, folder / "plan.json")
    report, report_doc = report_stage(plan, plan_doc)
    save_document(report_doc, folder / "report.json")
    return {
        "name": sortie.name,
        **sortie_verdict(plan_doc, report_doc, report),
        "summary": report.summary(),
        "wall_s": time.perf_counter() - began,
        "pid": os.getpid(),
    }


def sortie_verdict(plan_doc: Document, report_doc: Document, report: Report) -> dict[str, Any]:
    """What the farm plan records of a planned sortie: its artefacts' hashes and its
    certificate's verdict (satisfied: ρ >= 0 and every independent check passed)."""
    satisfied = bool(report.satisfied and report.checks.passed)
    return {
        "plan_sha256": plan_doc.sha256,
        "report_sha256": report_doc.sha256,
        "robustness_m": report.robustness,
        "satisfied": satisfied,
        "within_margin": bool(
            satisfied and report.robustness is not None and report.robustness >= report.threshold
        ),
    }


def _map(function: Callable[[Any], Any], items: list[Any], jobs: int) -> Iterator[Any]:
    """``function`` over ``items`` in ``jobs`` processes (1: here), yielding results as
    they finish. Each result names its item, so the order cannot change what is made."""
    if jobs <= 1 or len(items) <= 1:
        yield from map(function, items)
        return
    # spawn: a fresh interpreter per worker, never a fork of this process's solver state.
    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=min(jobs, len(items)), mp_context=context) as pool:
        for future in as_completed([pool.submit(function, item) for item in items]):
            yield future.result()


def run_sorties(
    farm: FarmMission,
    sorties: tuple[ScheduledSortie, ...],
    obstacles: dict[str, tuple[Obstacle, ...]],
    folder: Path,
    *,
    jobs: int = 1,
    say: Say | None = None,
) -> tuple[SortieResult, ...]:
    """Plan every sortie (``jobs`` processes; 1: in this process), in sortie order.

    The sorties are independent NLPs, and each is deterministic, so the results do not
    depend on ``jobs`` or on the order in which the processes finish.
    """
    say = say or (lambda line: None)
    work, near = sortie_work(farm, sorties, obstacles, folder)
    done: dict[str, dict[str, Any]] = {}

    def finished(out: dict[str, Any]) -> None:
        done[out["name"]] = out
        verdict = (
            "within margin"
            if out["within_margin"]
            else ("satisfied" if out["satisfied"] else "NOT satisfied")
        )
        rho = out["robustness_m"]
        say(
            f"[farm] sortie {out['name']} {verdict}, robustness "
            f"{'n/a' if rho is None else f'{rho:.4g}'} m ({out['wall_s']:.1f} s) "
            f"[{len(done)}/{len(work)}]"
        )

    for out in _map(plan_sortie_job, work, jobs):
        finished(out)
    return tuple(sortie_result(s, near[s.name], done[s.name]) for s in sorties)


def sortie_work(
    farm: FarmMission,
    sorties: tuple[ScheduledSortie, ...],
    obstacles: dict[str, tuple[Obstacle, ...]],
    folder: Path,
) -> tuple[list[dict[str, Any]], dict[str, tuple[str, ...]]]:
    """The job of each sortie for :func:`plan_sortie_job` (the farm travels as its dict; the
    scene gets the boxes of the turbines near its way and of the other drones' pads) and
    each sortie's neighbouring turbines."""
    farm_dict = farm.to_dict()
    near = {s.name: neighbours(farm, s, obstacles) for s in sorties}
    work = [sortie_job(farm, s, near[s.name], obstacles, folder, farm_dict) for s in sorties]
    return work, near


def sortie_job(
    farm: FarmMission,
    sortie: ScheduledSortie,
    near: tuple[str, ...],
    obstacles: dict[str, tuple[Obstacle, ...]],
    folder: Path,
    farm_dict: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """The job of one sortie whose neighbouring turbines are ``near`` (``obstacles``
    holds at least theirs)."""
    boxes = [o for n in near for o in prefixed(n, obstacles[n])]
    return {
        "farm": farm.to_dict() if farm_dict is None else farm_dict,
        "base_dir": farm.base_dir,
        "sortie": dataclasses.asdict(sortie),
        "obstacles": [o.to_dict() for o in (*boxes, *pad_boxes(farm, sortie.drone))],
        "folder": str(folder / "sorties" / sortie.name),
    }


def sortie_result(
    sortie: ScheduledSortie, near: tuple[str, ...], verdict: dict[str, Any]
) -> SortieResult:
    """The planned sortie from its :func:`sortie_verdict` (and wall time, if measured)."""
    return SortieResult(
        sortie=sortie,
        folder=f"sorties/{sortie.name}",
        neighbours=near,
        plan_sha256=verdict["plan_sha256"],
        report_sha256=verdict["report_sha256"],
        robustness_m=verdict["robustness_m"],
        satisfied=verdict["satisfied"],
        within_margin=verdict["within_margin"],
        wall_s=verdict.get("wall_s", 0.0),
    )


def allocate_farm(
    farm: FarmMission, *, jobs: int = 1, say: Say | None = None
) -> tuple[tuple[TurbineSorties, ...], dict[str, tuple[Obstacle, ...]], Schedule]:
    """Level 1 on every turbine, then the day's schedule (:mod:`stlmission.farm.sorties`)."""
    say = say or (lambda line: None)
    items = [(farm.to_dict(), farm.base_dir, t.name) for t in farm.turbines]
    found = {}
    for name, split, boxes in _map(_split, items, jobs):
        found[name] = (split, boxes)
        say(f"[farm] turbine {name}: {len(split.tasks)} sorties [{len(found)}/{len(items)}]")
    per_turbine = tuple(found[t.name][0] for t in farm.turbines)
    obstacles = {t.name: found[t.name][1] for t in farm.turbines}
    day = schedule(farm, per_turbine)
    say(f"[farm] {day.summary()} ({day.order})")
    return per_turbine, obstacles, day


def _split(
    item: tuple[dict[str, Any], str, str],
) -> tuple[str, TurbineSorties, tuple[Obstacle, ...]]:
    """Worker: level 1 of one turbine (the farm travels as its dict)."""
    data, base_dir, name = item
    farm = parse_farm(data, "farm", base_dir)
    split, boxes = turbine_sorties(farm, farm.turbine(name), farm.solver.seed)
    return name, split, boxes


def plan_farm(
    farm: FarmMission, folder: Path, *, jobs: int = 1, say: Say | None = None
) -> FarmPlan:
    """Allocate, plan every sortie (``jobs`` processes) and certify the farm.

    Writes ``sorties/<name>/{targets,allocation,plan,report}.json`` into ``folder``; the
    caller writes the farm plan (:func:`farm_plan_document`).
    """
    say = say or (lambda line: None)
    began = time.perf_counter()
    per_turbine, obstacles, day = allocate_farm(farm, jobs=jobs, say=say)
    t_alloc = time.perf_counter()
    results = run_sorties(farm, day.sorties, obstacles, folder, jobs=jobs, say=say)
    t_plan = time.perf_counter()
    plan = certify_farm(farm, per_turbine, obstacles, day, results, folder, say)
    timings = {
        "allocate_s": t_alloc - began,
        "sorties_s": t_plan - t_alloc,
        "certify_s": time.perf_counter() - t_plan,
        "total_s": time.perf_counter() - began,
    }
    return dataclasses.replace(plan, timings=timings)


def certify_farm(
    farm: FarmMission,
    per_turbine: tuple[TurbineSorties, ...],
    obstacles: dict[str, tuple[Obstacle, ...]],
    day: Schedule,
    results: tuple[SortieResult, ...],
    folder: Path,
    say: Say | None = None,
) -> FarmPlan:
    """The farm plan of ``day`` once its sorties are planned (``results``, their plans in
    ``folder``): the farm's clauses, a sortie that comes too close to another started
    after it (:func:`~stlmission.farm.certificate.separate`), sorties in start order."""
    plans = {r.sortie.name: load_plan(folder / r.folder / "plan.json") for r in results}
    near = {r.sortie.name: r.neighbours for r in results}
    day, clauses, repairs = separate(farm, per_turbine, day, plans, near, obstacles, say)
    by_name = {s.name: s for s in day.sorties}
    results = tuple(dataclasses.replace(r, sortie=by_name[r.sortie.name]) for r in results)
    results = tuple(sorted(results, key=lambda r: (r.sortie.start_s, r.sortie.drone)))
    return FarmPlan(farm=farm, schedule=day, sorties=results, clauses=clauses, repairs=repairs)


def farm_plan_document(plan: FarmPlan, after: Document | None = None) -> Document:
    """The validated ``farm_plan`` artefact; its provenance records the farm's hash and
    every sortie plan's and report's (and the farm plan replanned, ``after``)."""
    inputs: dict[str, Any] = {"farm": plan.farm.to_dict()}
    if after is not None:
        inputs["farm_plan"] = after
    provenance = make_provenance("farm", inputs, seed=plan.farm.solver.seed)
    for r in plan.sorties:
        provenance["inputs"][f"plan:{r.sortie.name}"] = r.plan_sha256
        provenance["inputs"][f"report:{r.sortie.name}"] = r.report_sha256
    return validated_document("farm_plan", farm_plan_body(plan), provenance)


def draw_farm_figures(plan: FarmPlan, folder: Path) -> list[Path]:
    """The Gantt chart and map of ``plan`` into ``folder/figures`` (its sortie plans are
    read from ``folder``, where :func:`plan_farm` wrote them)."""
    figures = folder / "figures"
    figures.mkdir(exist_ok=True)
    plans = {r.sortie.name: load_plan(folder / r.folder / "plan.json") for r in plan.sorties}
    return farm_figures(plan, plans, figures)


# --------------------------------------------------------------------------- reading back


def scheduled_sorties(doc: Document) -> tuple[ScheduledSortie, ...]:
    """The sorties of a farm plan document as scheduled."""
    return tuple(
        ScheduledSortie(
            r["name"],
            r["drone"],
            r["turbine"],
            r["station"],
            tuple(r["tasks"]),
            r["start_s"],
            r["duration_s"],
            r["tour_s"],
            r["swap_start_s"],
        )
        for r in doc.data["sorties"]
    )


def turbine_obstacles(
    farm: FarmMission, names: tuple[str, ...] | None = None, *, jobs: int = 1
) -> dict[str, tuple[Obstacle, ...]]:
    """The obstacle boxes of the turbines ``names`` (default: every one), extracted from
    their site missions in ``jobs`` processes."""
    names = tuple(t.name for t in farm.turbines) if names is None else names
    items = [(farm.to_dict(), farm.base_dir, name) for name in names]
    found = dict(_map(_obstacles_of, items, jobs))
    return {name: found[name] for name in names}


def _obstacles_of(item: tuple[dict[str, Any], str, str]) -> tuple[str, tuple[Obstacle, ...]]:
    """Worker: one turbine's obstacle boxes (the farm travels as its dict)."""
    data, base_dir, name = item
    farm = parse_farm(data, "farm", base_dir)
    return name, extract_scene(farm.site_mission(farm.turbine(name))).obstacles


def check_farm_plan(path: str | Path, farm: FarmMission | None = None) -> tuple[FarmClause, ...]:
    """Re-derive the certificate of the farm plan at ``path`` and check it is the one
    written (§12: never trust the text a file carries).

    From the farm (``farm``, else the one the file embeds): every sortie's plan and report
    (relative to the file's folder) are the artefacts whose hashes it records, each
    report was made from its plan, each plan is the mission of its sortie (its turbine,
    tasks, drone, pad, usable battery as endurance and time slot), and the farm's clauses
    recomputed from the plans' trajectories and the schedule are the ones recorded.

    Returns
    -------
    The re-derived farm clauses.

    Raises
    ------
    ArtefactError
        A missing, invalid or different sortie artefact; a sortie whose plan is not its
        mission; a clause whose recomputed verdict or margin differs from the file's.
    """
    doc = load_document(path, "farm_plan")
    folder = Path(path).resolve().parent
    embedded = parse_farm(doc.data["farm"], f"{path}: $.farm", str(folder))
    if canonical_sha256(embedded.to_dict()) != doc.provenance["inputs"].get("farm"):
        raise ArtefactError(f"{path}: $.farm: not the farm its provenance records (edited)")
    if farm is None:
        farm = embedded
    elif canonical_sha256(farm.to_dict()) != doc.provenance["inputs"].get("farm"):
        raise ArtefactError(f"{path}: $.provenance.inputs.farm: made from another farm")
    sorties = scheduled_sorties(doc)
    plans: dict[str, Plan] = {}
    for i, (record, sortie) in enumerate(zip(doc.data["sorties"], sorties, strict=True)):
        where = f"{path}: $.sorties[{i}]"
        plan_doc = load_document(folder / record["plan"], "plan")
        report = load_document(folder / record["report"], "report")
        for role, found in (("plan", plan_doc), ("report", report)):
            if found.sha256 != record[f"{role}_sha256"]:
                raise ArtefactError(
                    f"{where}.{role}_sha256: {record[role]} is another {role} than the one "
                    f"planned (hash {found.sha256[:12]}... != "
                    f"{record[role + '_sha256'][:12]}...)"
                )
        if report.provenance["inputs"].get("plan") != plan_doc.sha256:
            raise ArtefactError(f"{where}.report: not made from its plan")
        if report.data["robustness"] != record["robustness_m"]:
            raise ArtefactError(
                f"{where}.robustness_m: {record['robustness_m']} but its report says "
                f"{report.data['robustness']}"
            )
        plans[sortie.name] = load_plan(folder / record["plan"])
    obstacles = turbine_obstacles(farm)
    near = {s.name: neighbours(farm, s, obstacles) for s in sorties}
    clauses = farm_clauses(farm, [track_of(s, plans[s.name]) for s in sorties], near, obstacles)
    written = {c["name"]: c for c in doc.data["certificate"]["clauses"]}
    differ: list[tuple[bool, str]] = []
    for clause in clauses:
        old = written.pop(clause.name, None)
        now = f"{clause.margin:.4g} {clause.unit} ({'holds' if clause.holds else 'fails'})"
        if old is None:
            differ.append((clause.holds, f"{clause.name} re-derived {now}, not in the file"))
        elif old["holds"] != clause.holds or not math.isclose(
            old["margin"], clause.margin, rel_tol=1e-6, abs_tol=1e-6
        ):
            said = f"{old['margin']:.4g} ({'holds' if old['holds'] else 'fails'})"
            differ.append((clause.holds, f"{clause.name} re-derived {now}, the file says {said}"))
    differ += [(True, f"{name} in the file, not re-derived") for name in sorted(written)]
    if differ:
        # The clauses that fail first: they say what the edit broke.
        shown = [text for _, text in sorted(differ, key=lambda d: d[0])]
        more = f" (and {len(differ) - 5} more)" if len(differ) > 5 else ""
        raise ArtefactError(
            f"{path}: $.certificate.clauses: {'; '.join(shown[:5])}{more}: the schedule or "
            "the plans are not the ones certified"
        )
    for i, sortie in enumerate(sorties):
        mission = sortie_mission(farm, sortie)
        planned = plans[sortie.name].scene.mission
        if canonical_sha256(planned.to_dict()) != canonical_sha256(mission.to_dict()):
            raise ArtefactError(
                f"{path}: $.sorties[{i}]: {doc.data['sorties'][i]['plan']} is not the mission "
                f"of sortie {sortie.name} (drone {sortie.drone}, turbine {sortie.turbine}, "
                f"{len(sortie.tasks)} tasks, slot {sortie.duration_s:g} s)"
            )
    return clauses


# --------------------------------------------------------------------------- replanning


def _reuse_sorties(
    old_folder: Path, old: dict[str, dict[str, Any]], new: Schedule, folder: Path
) -> dict[str, dict[str, Any]]:
    """The sorties of ``new`` flown by the same drone for the same time slot as in the
    old farm plan: their artefacts are copied into ``folder``; returns the old records
    by name (a plan does not depend on when it flies)."""
    kept = {}
    for s in new.sorties:
        before = old.get(s.name)
        if before is None or before["drone"] != s.drone or before["duration_s"] != s.duration_s:
            continue
        source = old_folder / Path(before["plan"]).parent
        shutil.copytree(source, folder / "sorties" / s.name, dirs_exist_ok=True)
        kept[s.name] = before
    return kept


def replan_farm(
    farm: FarmMission,
    after: Path,
    event: FarmEvent,
    folder: Path,
    *,
    jobs: int = 1,
    say: Say | None = None,
) -> tuple[FarmPlan, Document]:
    """The rest of the day of the farm plan ``after`` (a ``farm_plan.json``, its sortie
    artefacts beside it) after ``event`` (:mod:`stlmission.farm.replan`), written into
    ``folder``. Returns the new FarmPlan and the old farm plan's document.

    Raises
    ------
    ArtefactError
        The farm plan was made from another farm, or its sorties are not this farm's.
    EventError
        The late sortie had taken off before the event.
    InfeasibleError
        No drone left for a sortie, or the rest of the day no longer fits the window.
    """
    say = say or (lambda line: None)
    began = time.perf_counter()
    doc = load_document(after, "farm_plan")
    if doc.provenance["inputs"].get("farm") != canonical_sha256(farm.to_dict()):
        raise ArtefactError(f"{after}: $.provenance.inputs.farm: made from another farm")
    records = {r["name"]: r for r in doc.data["sorties"]}
    old = scheduled_sorties(doc)
    per_turbine, obstacles, _ = allocate_farm(farm, jobs=jobs, say=say)
    split = {sortie_name(t, k): t.tasks[k] for t in per_turbine for k in range(len(t.tasks))}
    for s in old:
        if split.get(s.name) != s.tasks:
            raise ArtefactError(f"{after}: $.sorties: sortie {s.name} is not this farm's")
    rest = rest_of_day(farm, per_turbine, old, event)
    say(f"[farm] after {event.summary()}: {rest.summary()}")
    reused = _reuse_sorties(after.parent, records, rest.schedule, folder)
    todo = tuple(s for s in rest.schedule.sorties if s.name not in reused)
    planned = run_sorties(farm, todo, obstacles, folder, jobs=jobs, say=say)
    results = {r.sortie.name: r for r in planned}
    for s in rest.schedule.sorties:
        if s.name in reused:
            r = reused[s.name]
            results[s.name] = SortieResult(
                sortie=s,
                folder=str(Path(r["plan"]).parent),
                neighbours=tuple(r["neighbours"]),
                plan_sha256=r["plan_sha256"],
                report_sha256=r["report_sha256"],
                robustness_m=r["robustness_m"],
                satisfied=r["satisfied"],
                within_margin=r["within_margin"],
            )
    plans = {n: load_plan(folder / r.folder / "plan.json") for n, r in results.items()}
    near = {n: r.neighbours for n, r in results.items()}
    opens = {name: rest.opens_s for name in rest.rest}
    day, clauses, repairs = separate(
        farm,
        per_turbine,
        rest.schedule,
        plans,
        near,
        obstacles,
        say,
        booked=rest.booked,
        opens=opens,
    )
    by_name = {s.name: s for s in day.sorties}
    ordered = sorted(
        results.values(), key=lambda r: (by_name[r.sortie.name].start_s, r.sortie.drone)
    )
    kept = {s.name for s in rest.booked}
    plan = FarmPlan(
        farm=farm,
        schedule=day,
        sorties=tuple(dataclasses.replace(r, sortie=by_name[r.sortie.name]) for r in ordered),
        clauses=clauses,
        repairs=repairs,
        replan={
            "event": event.to_dict(),
            "kept": sorted(kept),
            "void": list(rest.void),
            "planned_again": sorted(s.name for s in todo),
            "reused": sorted(n for n in reused if n not in kept),
        },
        timings={"total_s": time.perf_counter() - began},
    )
    return plan, doc
