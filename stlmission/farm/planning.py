"""Planning a farm: sorties, then each sortie planned and certified as a mission is.

:func:`plan_farm` allocates the sorties (:mod:`stlmission.farm.sorties`), then runs every
sortie through the stages of ``stlmission run`` (targets, allocate, refine, report;
:mod:`stlmission.pipeline`) in a process pool: a sortie is an ordinary one-drone
mission of its turbine, from its drone's pad and back within its time slot, whose
obstacles also hold every other turbine near its way there and back and the pads of
the other drones (:func:`pad_boxes`: a drone stands there between sorties). Its artefacts go
to ``sorties/<name>/``. The farm's certificate (:mod:`stlmission.farm.certificate`)
then adds what no single sortie can see: separation between sorties in the air at the
same time and from drones parked on their pads, clearance of the turbines a sortie's
scene left out, and the schedule's own clauses. A sortie that comes closer than the
separation to another is started after it ends and the farm re-checked.
"""

from __future__ import annotations

import dataclasses
import math
import os
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from stlmission.farm.mission import FarmMission, Tasks
from stlmission.farm.parsing import farm_from_dict
from stlmission.farm.sorties import Schedule, ScheduledSortie, TurbineSorties
from stlmission.mission import Mission

#: Another turbine is put into a sortie's scene when its tower is within this distance
#: (plus its rotor's reach) of the straight line from the pad to the sortie's turbine.
CORRIDOR_M = 100.0
#: Most separation repairs (a sortie moved after another) before giving up.
MAX_REPAIRS = 50

Say = Callable[[str], None]


def sortie_tasks(tasks: Tasks, names: tuple[str, ...]) -> Tasks:
    """The share of ``tasks`` named in ``names`` (a sortie's tasks)."""
    pylon = blades = None
    if tasks.pylon is not None:
        targets = tuple(t for t in tasks.pylon.targets if t.name in names)
        pylon = dataclasses.replace(tasks.pylon, targets=targets) if targets else None
    if tasks.blades is not None:
        scans = tuple(s for s in tasks.blades.scans if s.name in names)
        blades = dataclasses.replace(tasks.blades, scans=scans) if scans else None
    return Tasks(tasks.home_half_size_m, tasks.home_hold_s, pylon, blades)


def sortie_mission(farm: FarmMission, sortie: ScheduledSortie) -> Mission:
    """The one-drone mission of ``sortie``: its turbine, its tasks, its drone at its pad,
    horizon = its time slot (on the segment grid)."""
    turbine = farm.turbine(sortie.turbine)
    drone = next(d for d in farm.fleet if d.name == sortie.drone)
    tasks = sortie_tasks(farm.tasks_of(turbine), sortie.tasks)
    return farm.site_mission(
        turbine,
        (drone,),
        horizon_s=sortie.duration_s,
        tasks=tasks,
        name=f"{farm.name}_{sortie.name}",
    )


def _segment_distance(p: tuple[float, ...], a: tuple[float, ...], b: tuple[float, ...]) -> float:
    """Horizontal distance from ``p`` to the segment ``a``-``b``."""
    ax, ay, bx, by, px, py = a[0], a[1], b[0], b[1], p[0], p[1]
    dx, dy = bx - ax, by - ay
    length2 = dx * dx + dy * dy
    u = 0.0 if length2 == 0 else max(0.0, min(1.0, ((px - ax) * dx + (py - ay) * dy) / length2))
    return math.hypot(px - ax - u * dx, py - ay - u * dy)


def reach_m(obstacles: tuple[Any, ...], position: tuple[float, ...]) -> float:
    """How far a turbine's obstacle boxes reach horizontally from its tower."""
    reach = 0.0
    for box in obstacles:
        for x in (box.lo[0], box.hi[0]):
            for y in (box.lo[1], box.hi[1]):
                reach = max(reach, math.hypot(x - position[0], y - position[1]))
    return reach


def neighbours(
    farm: FarmMission, sortie: ScheduledSortie, obstacles: dict[str, tuple[Any, ...]]
) -> tuple[str, ...]:
    """The other turbines near the sortie's way between its pad and its turbine."""
    drone = next(d for d in farm.fleet if d.name == sortie.drone)
    pad = farm.pad_of(drone)
    target = farm.turbine(sortie.turbine).position_m
    out = []
    for t in farm.turbines:
        if t.name == sortie.turbine:
            continue
        reach = reach_m(obstacles[t.name], t.position_m)
        if _segment_distance(t.position_m, pad, target) < reach + CORRIDOR_M:
            out.append(t.name)
    return tuple(out)


def _prefixed(name: str, boxes: tuple[Any, ...]) -> tuple[Any, ...]:
    return tuple(dataclasses.replace(b, name=f"{name}_{b.name}") for b in boxes)


def pad_boxes(farm: FarmMission, drone: str) -> tuple[Any, ...]:
    """Keep-out boxes over the other drones' pads (where they stand between sorties):
    ``separation_m`` around the pad horizontally, from the ground to that above it."""
    from stlmission.scene import Obstacle

    gamma = farm.safety.separation_m
    out = []
    for other in farm.fleet:
        if other.name == drone:
            continue
        x, y, z = farm.pad_of(other)
        lo = (x - gamma, y - gamma, farm.workspace.lo[2])
        out.append(Obstacle(f"pad_{other.name}", "pad", lo, (x + gamma, y + gamma, z + gamma)))
    return tuple(out)


def _plan_one(job: dict[str, Any]) -> dict[str, Any]:
    """Worker: plan and certify one sortie, write its artefacts, return its summary."""
    from stlmission.pipeline import (
        allocate_stage,
        refine_stage,
        report_stage,
        save_document,
        targets_stage,
    )
    from stlmission.scene import Obstacle

    began = time.perf_counter()
    farm = farm_from_dict(job["farm"], "farm", job["base_dir"])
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
        "plan_sha256": plan_doc.sha256,
        "report_sha256": report_doc.sha256,
        "robustness_m": report.robustness,
        "satisfied": bool(report.satisfied and report.checks.passed),
        "within_margin": bool(
            report.satisfied
            and report.checks.passed
            and report.robustness is not None
            and report.robustness >= report.threshold
        ),
        "summary": report.summary(),
        "wall_s": time.perf_counter() - began,
        "pid": os.getpid(),
    }


def _map(function: Callable[[Any], Any], items: list[Any], jobs: int) -> Any:
    """``function`` over ``items`` in ``jobs`` processes (1: here), yielding results as
    they finish. Each result names its item, so the order cannot change what is made."""
    if jobs <= 1 or len(items) <= 1:
        yield from map(function, items)
        return
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor, as_completed

    # spawn: a fresh interpreter per worker, never a fork of this process's solver state.
    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=min(jobs, len(items)), mp_context=context) as pool:
        for future in as_completed([pool.submit(function, item) for item in items]):
            yield future.result()


@dataclasses.dataclass(frozen=True)
class SortieResult:
    """A planned sortie: its place in the day and its certificate (the sortie's own
    report, re-derived from its mission and scene)."""

    sortie: ScheduledSortie
    folder: str
    neighbours: tuple[str, ...]
    plan_sha256: str
    report_sha256: str
    robustness_m: float | None
    satisfied: bool
    within_margin: bool
    wall_s: float = dataclasses.field(default=0.0, compare=False)


def run_sorties(
    farm: FarmMission,
    sorties: tuple[ScheduledSortie, ...],
    obstacles: dict[str, tuple[Any, ...]],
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
    farm_dict = farm.to_dict()
    work = []
    near: dict[str, tuple[str, ...]] = {}
    for s in sorties:
        near[s.name] = neighbours(farm, s, obstacles)
        boxes = [o for n in near[s.name] for o in _prefixed(n, obstacles[n])]
        extra = [o.to_dict() for o in (*boxes, *pad_boxes(farm, s.drone))]
        work.append(
            {
                "farm": farm_dict,
                "base_dir": farm.base_dir,
                "sortie": dataclasses.asdict(s),
                "obstacles": extra,
                "folder": str(folder / "sorties" / s.name),
            }
        )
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

    for out in _map(_plan_one, work, jobs):
        finished(out)
    return tuple(
        SortieResult(
            sortie=s,
            folder=f"sorties/{s.name}",
            neighbours=near[s.name],
            plan_sha256=done[s.name]["plan_sha256"],
            report_sha256=done[s.name]["report_sha256"],
            robustness_m=done[s.name]["robustness_m"],
            satisfied=done[s.name]["satisfied"],
            within_margin=done[s.name]["within_margin"],
            wall_s=done[s.name]["wall_s"],
        )
        for s in sorties
    )


@dataclasses.dataclass(frozen=True)
class FarmPlan:
    """The planned day: the schedule, every sortie's certificate and the farm's clauses."""

    farm: FarmMission
    schedule: Schedule
    sorties: tuple[SortieResult, ...]
    clauses: tuple[Any, ...]
    repairs: tuple[str, ...]
    #: For a replanned day: the event, the sorties kept, void, planned again and reused.
    replan: dict[str, Any] | None = None
    timings: dict[str, float] = dataclasses.field(default_factory=dict, compare=False)

    @property
    def satisfied(self) -> bool:
        return all(s.satisfied for s in self.sorties) and all(c.holds for c in self.clauses)

    @property
    def within_margin(self) -> bool:
        return self.satisfied and all(s.within_margin for s in self.sorties)

    @property
    def robustness_m(self) -> float | None:
        """The least robustness over the sorties and the farm's metric clauses."""
        values = [s.robustness_m for s in self.sorties]
        if any(v is None for v in values):
            return None
        metric = [c.margin for c in self.clauses if c.unit == "m"]
        return min([v for v in values if v is not None] + metric)

    def summary(self) -> str:
        verdict = (
            "within margin"
            if self.within_margin
            else ("satisfied" if self.satisfied else "NOT satisfied")
        )
        rho = self.robustness_m
        failing = [c.name for c in self.clauses if not c.holds]
        failing += [s.sortie.name for s in self.sorties if not s.satisfied]
        tail = f"; failing: {', '.join(failing[:5])}" if failing else ""
        return (
            f"farm {self.farm.name} {verdict}: {self.schedule.summary()}; robustness "
            f"{'n/a' if rho is None else f'{rho:.4g}'} m over {len(self.sorties)} sortie "
            f"certificates and {len(self.clauses)} farm clauses{tail}"
        )


def allocate_farm(
    farm: FarmMission, *, jobs: int = 1, say: Say | None = None
) -> tuple[tuple[TurbineSorties, ...], dict[str, tuple[Any, ...]], Schedule]:
    """Level 1 on every turbine, then the day's schedule (:mod:`stlmission.farm.sorties`)."""
    from stlmission.farm.sorties import schedule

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


def _split(item: tuple[dict[str, Any], str, str]) -> tuple[str, TurbineSorties, tuple[Any, ...]]:
    """Worker: level 1 of one turbine (the farm travels as its dict)."""
    from stlmission.farm.sorties import turbine_sorties

    data, base_dir, name = item
    farm = farm_from_dict(data, "farm", base_dir)
    split, boxes = turbine_sorties(farm, farm.turbine(name), farm.solver.seed)
    return name, split, boxes


def separate(
    farm: FarmMission,
    per_turbine: tuple[TurbineSorties, ...],
    day: Schedule,
    plans: dict[str, Any],
    near: dict[str, tuple[str, ...]],
    obstacles: dict[str, tuple[Any, ...]],
    say: Say | None = None,
    *,
    booked: tuple[ScheduledSortie, ...] = (),
    opens: dict[str, float] | None = None,
) -> tuple[Schedule, tuple[Any, ...], tuple[str, ...]]:
    """The farm's clauses of ``day`` with its sorties' ``plans``; while two sorties in the
    air come closer than the separation, the later one starts when the earlier ends (the
    drones and order kept, :func:`~stlmission.farm.sorties.retime`), up to
    :data:`MAX_REPAIRS` times. ``booked`` sorties (flown before a replan) never move.
    Returns the day, its clauses and the repairs made."""
    from stlmission.farm.certificate import farm_clauses, track_of
    from stlmission.farm.sorties import retime

    say = say or (lambda line: None)
    repairs: list[str] = []
    not_before: dict[str, float] = {}
    while True:
        tracks = [track_of(s, plans[s.name]) for s in day.sorties]
        clauses = farm_clauses(farm, tracks, near, obstacles)
        starts = {s.name: s for s in day.sorties}
        fixed = {s.name for s in booked}
        broken = []
        for c in clauses:
            if c.kind == "separation" and not c.holds:
                pair = [starts[n.strip()] for n in c.name[len("separation(") : -1].split(",")]
                if not all(p.name in fixed for p in pair):
                    broken.append((c, pair))
        if not broken or len(repairs) >= MAX_REPAIRS:
            return day, clauses, tuple(repairs)
        first, pair = broken[0]
        early, late = sorted(pair, key=lambda s: (s.name not in fixed, s.start_s, s.name))
        not_before[late.name] = early.end_s
        repairs.append(f"{late.name} starts after {early.name} ends ({first.margin:.2f} m)")
        say(f"[farm] separation repair: {repairs[-1]}")
        day = retime(farm, per_turbine, day, not_before, booked=booked, opens=opens)


def plan_farm(
    farm: FarmMission, folder: Path, *, jobs: int = 1, say: Say | None = None
) -> FarmPlan:
    """Allocate, plan every sortie (``jobs`` processes) and certify the farm.

    Writes ``sorties/<name>/{targets,allocation,plan,report}.json`` into ``folder``; the
    caller writes the farm plan (:func:`farm_plan_document`).
    """
    from stlmission.pipeline import load_plan

    say = say or (lambda line: None)
    began = time.perf_counter()
    per_turbine, obstacles, day = allocate_farm(farm, jobs=jobs, say=say)
    t_alloc = time.perf_counter()
    results = run_sorties(farm, day.sorties, obstacles, folder, jobs=jobs, say=say)
    t_plan = time.perf_counter()
    plans = {r.sortie.name: load_plan(str(folder / r.folder / "plan.json"))[1] for r in results}
    near = {r.sortie.name: r.neighbours for r in results}
    day, clauses, repairs = separate(farm, per_turbine, day, plans, near, obstacles, say)
    by_name = {s.name: s for s in day.sorties}
    results = tuple(dataclasses.replace(r, sortie=by_name[r.sortie.name]) for r in results)
    results = tuple(sorted(results, key=lambda r: (r.sortie.start_s, r.sortie.drone)))
    return FarmPlan(
        farm=farm,
        schedule=day,
        sorties=results,
        clauses=clauses,
        repairs=repairs,
        timings={
            "allocate_s": t_alloc - began,
            "sorties_s": t_plan - t_alloc,
            "certify_s": time.perf_counter() - t_plan,
            "total_s": time.perf_counter() - began,
        },
    )


def farm_plan_body(plan: FarmPlan) -> dict[str, Any]:
    """The body of ``farm_plan.json`` (no wall-clock times: the same farm and seed give
    the same bytes)."""
    day = plan.schedule
    turbines = []
    for t in plan.farm.turbines:
        own = [r for r in plan.sorties if r.sortie.turbine == t.name]
        values = [r.robustness_m for r in own if r.robustness_m is not None]
        turbines.append(
            {
                "name": t.name,
                "sorties": [r.sortie.name for r in own],
                "tasks": sum(len(r.sortie.tasks) for r in own),
                "start_s": min(r.sortie.start_s for r in own),
                "end_s": max(r.sortie.end_s for r in own),
                "robustness_m": min(values) if len(values) == len(own) else None,
                "satisfied": all(r.satisfied for r in own),
            }
        )
    body: dict[str, Any] = {
        "farm": plan.farm.to_dict(),
        "allocation": {
            "method": "two-level: pyvrp sorties per turbine, list schedule of the day",
            "order": day.order,
            "seed": plan.farm.solver.seed,
            "makespan_s": day.makespan_s,
            "flying_s": day.flying_s,
            "lower_bound_s": day.lower_bound_s,
            "schedule_bound_s": day.schedule_bound_s,
            "gap": day.gap,
            "repairs": list(plan.repairs),
        },
        "sorties": [
            {
                "name": r.sortie.name,
                "drone": r.sortie.drone,
                "turbine": r.sortie.turbine,
                "station": r.sortie.station,
                "tasks": list(r.sortie.tasks),
                "start_s": r.sortie.start_s,
                "duration_s": r.sortie.duration_s,
                "end_s": r.sortie.end_s,
                "tour_s": r.sortie.tour_s,
                "swap_start_s": r.sortie.swap_start_s,
                "neighbours": list(r.neighbours),
                "plan": f"{r.folder}/plan.json",
                "plan_sha256": r.plan_sha256,
                "report": f"{r.folder}/report.json",
                "report_sha256": r.report_sha256,
                "robustness_m": r.robustness_m,
                "satisfied": r.satisfied,
                "within_margin": r.within_margin,
            }
            for r in plan.sorties
        ],
        "turbines": turbines,
        "certificate": {
            "satisfied": plan.satisfied,
            "within_margin": plan.within_margin,
            "robustness_m": plan.robustness_m,
            "clauses": [c.to_dict() for c in plan.clauses],
        },
    }
    if plan.replan is not None:
        body["replan"] = plan.replan
    return body


def farm_plan_document(plan: FarmPlan, after: Any = None) -> Any:
    """The validated ``farm_plan`` artefact; its provenance records the farm's hash and
    every sortie plan's and report's (and the farm plan replanned, ``after``)."""
    from stlmission.artefacts import make_provenance, validated_document

    inputs: dict[str, Any] = {"farm": plan.farm.to_dict()}
    if after is not None:
        inputs["farm_plan"] = after
    provenance = make_provenance("farm", inputs, seed=plan.farm.solver.seed)
    for r in plan.sorties:
        provenance["inputs"][f"plan:{r.sortie.name}"] = r.plan_sha256
        provenance["inputs"][f"report:{r.sortie.name}"] = r.report_sha256
    return validated_document("farm_plan", farm_plan_body(plan), provenance)
