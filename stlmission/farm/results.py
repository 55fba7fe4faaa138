"""A planned farm day: the schedule, every sortie's certificate and the farm's clauses,
and the body of its ``farm_plan`` artefact."""

from __future__ import annotations

import dataclasses
from typing import Any

from stlmission.farm.certificate import FarmClause
from stlmission.farm.sorties import Schedule, ScheduledSortie
from stlmission.model.farm import FarmMission, clock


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


@dataclasses.dataclass(frozen=True)
class FarmPlan:
    """The planned day: the schedule, every sortie's certificate and the farm's clauses."""

    farm: FarmMission
    schedule: Schedule
    sorties: tuple[SortieResult, ...]
    clauses: tuple[FarmClause, ...]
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

    def table(self) -> list[str]:
        """The report per turbine and per sortie, as lines."""
        lines = ["sortie       drone  turbine  start     end       slot   robustness  verdict"]
        for r in self.sorties:
            s = r.sortie
            rho = "n/a" if r.robustness_m is None else f"{r.robustness_m:.4f}"
            verdict = (
                "within margin"
                if r.within_margin
                else ("satisfied" if r.satisfied else "NOT satisfied")
            )
            lines.append(
                f"{s.name:12} {s.drone:6} {s.turbine:8} {clock(s.start_s)}  {clock(s.end_s)}  "
                f"{s.duration_s:5.0f}  {rho:>10}  {verdict}"
            )
        lines.append("turbine  sorties  start     end       robustness")
        for t in self.farm.turbines:
            own = [r for r in self.sorties if r.sortie.turbine == t.name]
            values = [r.robustness_m for r in own if r.robustness_m is not None]
            rho = f"{min(values):.4f}" if len(values) == len(own) else "n/a"
            lines.append(
                f"{t.name:8} {len(own):7}  {clock(min(r.sortie.start_s for r in own))}  "
                f"{clock(max(r.sortie.end_s for r in own))}  {rho:>10}"
            )
        return lines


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
