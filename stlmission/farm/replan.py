"""Replanning the rest of a farm's day after a lost drone or a late sortie.

An event happens at a time of the day (``time: "HH:MM[:SS]"``):

* ``lost_drone: NAME``: the drone is gone. Its sortie in the air at that time is void
  (its tasks are flown again) and its later sorties are given to the other drones.
* ``late_sortie: NAME`` with ``delay_s``: the sortie, not yet started, cannot take off
  before the event time plus the delay (a crew or weather hold).

Every sortie that took off before the event is kept as it was (the lost drone's void
one aside). The sorties not yet flown are scheduled again by the rules of
:func:`stlmission.farm.sorties.schedule` on the remaining drones, none of them swapping
or taking off before the event. A sortie flown by the same drone as before keeps its
artefacts (its plan does not depend on when it flies); one given to another drone is
planned again. The farm's certificate is then made over the whole day.
"""

from __future__ import annotations

import dataclasses
import re
import shutil
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from stlmission._fields import Fields
from stlmission.errors import EventError
from stlmission.farm.mission import FarmMission
from stlmission.farm.planning import FarmPlan
from stlmission.farm.sorties import ScheduledSortie

_TIME = re.compile(r"^([01]?[0-9]|2[0-3]):([0-5][0-9])(?::([0-5][0-9]))?$")


@dataclass(frozen=True)
class FarmEvent:
    """What happened, and when (seconds since midnight)."""

    time_s: float
    lost_drone: str | None = None
    late_sortie: str | None = None
    delay_s: float = 0.0

    def __post_init__(self) -> None:
        if (self.lost_drone is None) == (self.late_sortie is None):
            raise ValueError("Expected exactly one of lost_drone or late_sortie.")
        if self.delay_s < 0:
            raise ValueError("Expected delay_s >= 0.")

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {"time_s": self.time_s}
        if self.lost_drone is not None:
            out["lost_drone"] = self.lost_drone
        else:
            out["late_sortie"] = self.late_sortie
            out["delay_s"] = self.delay_s
        return out

    def summary(self) -> str:
        from stlmission.farm.mission import clock

        what = (
            f"drone {self.lost_drone} lost"
            if self.lost_drone is not None
            else f"sortie {self.late_sortie} {self.delay_s:.0f} s late"
        )
        return f"{clock(self.time_s)}: {what}"


def load_farm_event(path: str, farm: FarmMission, sorties: tuple[str, ...]) -> FarmEvent:
    """Read a farm event YAML file, checked against the farm and its planned sorties.

    Raises
    ------
    EventError
        With ``file: field: what was expected``.
    """
    from stlmission._files import read_input_text
    from stlmission._yaml import load_yaml

    data = load_yaml(read_input_text(path), path, EventError)
    f = Fields(data, path, error=EventError)
    text = f.string("time")
    match = _TIME.match(text)
    if match is None:
        f.fail(f"expected a time of day HH:MM or HH:MM:SS, got {text!r}", "time")
    time_s = 3600.0 * int(match.group(1)) + 60.0 * int(match.group(2)) + int(match.group(3) or 0)
    lost = f.value("lost_drone", None)
    late = f.value("late_sortie", None)
    if (lost is None) == (late is None):
        f.fail("expected exactly one of lost_drone or late_sortie")
    drones = [d.name for d in farm.fleet]
    if lost is not None and lost not in drones:
        f.fail(f"no drone is named {lost!r} (fleet: {', '.join(drones)})", "lost_drone")
    if late is not None and late not in sorties:
        f.fail(f"no sortie is named {late!r} in the farm plan", "late_sortie")
    delay = f.number("delay_s", 0.0, minimum=0) if late is not None else 0.0
    if not farm.window.start_s <= time_s <= farm.window.end_s:
        f.fail("expected a time inside the farm's window", "time")
    f.finish()
    return FarmEvent(time_s, lost, late, delay)


def reuse_sorties(
    old_folder: Path, old: dict[str, dict[str, Any]], new: Any, folder: Path
) -> dict[str, dict[str, Any]]:
    """The sorties of ``new`` (a Schedule) flown by the same drone for the same time slot
    as in the old farm plan: their artefacts are copied into ``folder``; returns the old
    records by name."""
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
    say: Callable[[str], None] | None = None,
) -> tuple[FarmPlan, Any]:
    """The rest of the day of the farm plan ``after`` (a ``farm_plan.json``, its sortie
    artefacts beside it) after ``event``, written into ``folder`` (module docstring).

    Returns the new FarmPlan and the old farm plan's document (for the provenance).

    Raises
    ------
    ArtefactError
        The farm plan was made from another farm, or its sorties are not this farm's.
    InfeasibleError
        No drone left for a sortie, or the rest of the day no longer fits the window.
    """
    from stlmission.artefacts import canonical_sha256, load_document
    from stlmission.errors import ArtefactError
    from stlmission.farm.planning import SortieResult, allocate_farm, run_sorties, separate
    from stlmission.farm.sorties import reschedule, sortie_name
    from stlmission.pipeline import load_plan

    say = say or (lambda line: None)
    began = time.perf_counter()
    doc = load_document(after, "farm_plan")
    if doc.provenance["inputs"].get("farm") != canonical_sha256(farm.to_dict()):
        raise ArtefactError(f"{after}: $.provenance.inputs.farm: made from another farm")
    records = {r["name"]: r for r in doc.data["sorties"]}
    old = tuple(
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
    per_turbine, obstacles, _ = allocate_farm(farm, jobs=jobs, say=say)
    split = {sortie_name(t, k): t.tasks[k] for t in per_turbine for k in range(len(t.tasks))}
    for s in old:
        if split.get(s.name) != s.tasks:
            raise ArtefactError(f"{after}: $.sorties: sortie {s.name} is not this farm's")
    t = event.time_s
    lost = frozenset({event.lost_drone} if event.lost_drone is not None else ())
    booked = tuple(s for s in old if s.start_s < t and not (s.drone in lost and s.end_s > t))
    void = [s.name for s in old if s.drone in lost and s.start_s < t < s.end_s]
    kept = {s.name for s in booked}
    rest = tuple(
        s.name for s in sorted(old, key=lambda s: (s.start_s, s.name)) if s.name not in kept
    )
    if event.late_sortie is not None and event.late_sortie in kept:
        raise EventError(f"sortie {event.late_sortie} took off before {event.summary()}")
    late = {event.late_sortie: t + event.delay_s} if event.late_sortie is not None else {}
    day = reschedule(farm, per_turbine, booked, rest, opens_s=t, lost=lost, not_before=late)
    say(f"[farm] after {event.summary()}: {day.summary()}")
    reused = reuse_sorties(after.parent, records, day, folder)
    todo = tuple(s for s in day.sorties if s.name not in reused)
    planned = run_sorties(farm, todo, obstacles, folder, jobs=jobs, say=say)
    results = {r.sortie.name: r for r in planned}
    for s in day.sorties:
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
    plans = {n: load_plan(str(folder / r.folder / "plan.json"))[1] for n, r in results.items()}
    near = {n: r.neighbours for n, r in results.items()}
    opens = {name: t for name in rest}
    day, clauses, repairs = separate(
        farm, per_turbine, day, plans, near, obstacles, say, booked=booked, opens=opens
    )
    by_name = {s.name: s for s in day.sorties}
    ordered = sorted(
        results.values(), key=lambda r: (by_name[r.sortie.name].start_s, r.sortie.drone)
    )
    plan = FarmPlan(
        farm=farm,
        schedule=day,
        sorties=tuple(dataclasses.replace(r, sortie=by_name[r.sortie.name]) for r in ordered),
        clauses=clauses,
        repairs=repairs,
        replan={
            "event": event.to_dict(),
            "kept": sorted(kept),
            "void": void,
            "planned_again": sorted(s.name for s in todo),
            "reused": sorted(n for n in reused if n not in kept),
        },
        timings={"total_s": time.perf_counter() - began},
    )
    return plan, doc
