"""A replan: settings, the steps of :func:`replan`, its result and its artefact."""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Collection, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from stlmission.maths.dynamics import Grid
from stlmission.model.events import DroneState, Event, check_event, vec3
from stlmission.model.plan import ImpossibleTask, Plan, ReplanAllocation, ReplanRoute, ReplanSection
from stlmission.model.scene import Scene
from stlmission.refinement import RefineProblem, StartState, refine
from stlmission.replanning.remaining import (
    RemainingAllocation,
    RouteCache,
    blocked_tasks,
    remaining_scene,
)
from stlmission.replanning.settings import ReplanSettings
from stlmission.replanning.shifted import shifted_replan
from stlmission.replanning.warm import Joined, Kept, home_time, local_replan
from stlmission.replanning.whole import (
    Outcome,
    Remainder,
    initial_guesses,
    refine_problem,
    refine_settings,
    route_records,
    whole_replan,
)

Progress = Callable[[str], None]


@dataclass(frozen=True, eq=False)
class ReplanResult:
    """The continued plan and what the replan found out.

    ``impossible`` maps each task that cannot be done any more to why; ``section`` is
    the ``replan`` section of the plan artefact (``plan.replan`` is not set: :meth:`body`
    adds it); ``path`` says which plan was adopted: ``"local"`` (only the drones the
    event touches re-planned, the others kept), ``"shifted"`` (the old plan delayed, only
    its start refined: :mod:`stlmission.replanning.shifted`) or ``"whole"`` (every drone
    re-planned);
    ``resumed`` the tasks in progress it asked only for their rest.
    """

    plan: Plan
    impossible: Mapping[str, str]
    section: ReplanSection
    timings: dict[str, float] = field(default_factory=dict)
    path: str = "whole"
    resumed: tuple[str, ...] = ()

    @property
    def satisfied(self) -> bool:
        """The new plan is satisfied (robustness >= 0) and every task is still possible."""
        return self.plan.satisfied and not self.impossible

    @property
    def within_margin(self) -> bool:
        """The new plan is within margin (robustness >= ζ), every task still possible."""
        return self.plan.within_margin and not self.impossible

    @property
    def passed(self) -> bool:
        """The new plan passed and every task is still possible: exit 0."""
        return self.plan.passed and not self.impossible

    def summary(self) -> str:
        lost = self.section.lost_drones
        text = (
            f"replan from t = {self.section.start_time_s:g} s: "
            f"{len(self.section.remaining_tasks)} tasks left for "
            f"{len(self.plan.drones)} drones"
            + (f" ({', '.join(lost)} lost)" if lost else "")
            + f"; {self.plan.summary()}"
        )
        if self.impossible:
            text += "; cannot be done: " + "; ".join(
                f"{k} ({v})" for k, v in self.impossible.items()
            )
        return text

    def body(self) -> dict[str, Any]:
        """The plan artefact's body with its ``replan`` section."""
        out: dict[str, Any] = dataclasses.replace(self.plan, replan=self.section).to_dict()
        return out


def _within_limits(plan: Plan, event: Event) -> Event:
    """The event with every start velocity clipped to the drone's limits.

    The motion primitives cannot represent a faster start (a gust may blow a drone
    beyond its speed limit); the tracking loop absorbs the difference.
    """
    states = {}
    for name, state in event.states.items():
        vmax = plan.drone(name).limits.velocity * (1 - 1e-6)
        v = np.clip(np.asarray(state.velocity_mps, dtype=float), -vmax, vmax)
        states[name] = DroneState(state.position_m, vec3(tuple(v)))
    return dataclasses.replace(event, states=states)


def _result(
    recorded: Event,
    event: Event,
    outcome: Outcome,
    timings: dict[str, float],
    path: str,
) -> ReplanResult:
    """The replan's result: the plan (not satisfied if a task is impossible), its
    ``replan`` section and the wall times."""
    new, impossible = outcome.plan, outcome.impossible
    if impossible:
        new = dataclasses.replace(
            new,
            reason=(
                f"{len(impossible)} task(s) cannot be done in the time left: "
                + ", ".join(sorted(impossible))
                + (f"; {new.reason}" if new.reason else "")
            ),
        )
    section = ReplanSection(
        start_time_s=event.time_s,
        event=recorded.to_dict(),
        done_tasks=tuple(sorted(event.done_tasks)),
        lost_drones=tuple(sorted(event.lost)),
        remaining_tasks=tuple(sorted(outcome.plan.scene.task_names)),
        impossible_tasks=tuple(
            ImpossibleTask(name, reason) for name, reason in sorted(impossible.items())
        ),
        stretch_factor=outcome.stretch,
        allocation=ReplanAllocation(outcome.method, tuple(outcome.routes)),
    )
    new = dataclasses.replace(new, timings={**new.timings, "replan_total_s": timings["total_s"]})
    return ReplanResult(
        new, dict(sorted(impossible.items())), section, timings, path, outcome.resumed
    )


def _local(
    plan: Plan,
    event: Event,
    settings: ReplanSettings,
    progress: Progress | None,
    grid: Grid,
    begun: Collection[str] = (),
    cache: RouteCache | None = None,
) -> Outcome | None:
    """Re-plan only the drones the event touches (:mod:`stlmission.replanning.warm`),
    resuming the ``begun`` tasks in progress; ``None`` if their tasks do not fit among
    them or a task is blocked."""
    if blocked_tasks(plan.scene, event):
        return None
    scene = remaining_scene(plan.scene, event)
    t0 = event.time_s

    def refine_one(
        scene: Scene, sub: Scene, allocation: RemainingAllocation, joined: Joined, kept: Kept
    ) -> Any:

        rest = Remainder(sub, allocation, allocation.routes, 1.0, {})
        routes, _, guesses = initial_guesses(rest, event, grid)
        problem = refine_problem(sub, event, routes, guesses)
        home = sub.mission.drone
        order = [d.name for d in scene.mission.fleet]
        windows = (
            *problem.windows,
            *(w for ws in joined.windows.values() for w in ws),
            *(w for ws in kept.windows.values() for w in ws),
        )
        problem = dataclasses.replace(
            problem,
            scene=scene,
            windows=tuple(sorted(windows, key=lambda w: (order.index(w.drone), w.start_s))),
            guesses={**problem.guesses, **joined.guesses},
            home_from_s={
                **problem.home_from_s,
                **{n: home_time(g, home(n).home_m) for n, g in joined.guesses.items()},
                **kept.returns,
            },
            start={
                **problem.start,
                **{
                    n: StartState(event.states[n].position_m, event.states[n].velocity_mps)
                    for n in joined.guesses
                },
            },
            fixed=kept.trajectories,
        )
        refined = refine(problem, refine_settings(scene.mission, settings), progress)
        return refined, {**guesses, **joined.guesses}

    local = local_replan(plan, event, scene, grid, refine_one, progress, begun, cache)
    if local is None:
        return None

    moved = local.allocation.routes if local.allocation else ()
    records = route_records(t0, moved)
    for name in local.fixed:
        w = local.plan.drone(name).waypoints
        records.append(
            ReplanRoute(
                name,
                t0,
                tuple(x.task for x in local.windows[name]),
                home_time(w, scene.mission.drone(name).home_m),
            )
        )
    order = [d.name for d in scene.mission.fleet]
    records.sort(key=lambda r: order.index(r.drone))
    return Outcome(local.plan, {}, records, 1.0, local.resumed)


def _shifted(
    plan: Plan,
    event: Event,
    settings: ReplanSettings,
    progress: Progress | None,
    grid: Grid,
    cache: RouteCache | None = None,
) -> Outcome | None:
    """The old plan delayed, only its start refined
    (:func:`stlmission.replanning.shifted.shifted_replan`); ``None`` if it does not
    apply."""
    scene = remaining_scene(plan.scene, event)

    def refine_part(problem: RefineProblem) -> Plan:
        return refine(problem, refine_settings(scene.mission, settings), progress)

    found = shifted_replan(plan, event, scene, grid, refine_part, cache)
    if found is None:
        return None
    if progress:
        progress(f"replan: old plan delayed {found.delay_s:g} s at {found.plan.robustness:.4g}")
    t0 = event.time_s
    records = [
        ReplanRoute(d.name, t0, found.tasks[d.name], found.returns[d.name])
        for d in scene.mission.fleet
    ]
    return Outcome(found.plan, {}, records, 1.0, method="old order, delayed")


def replan(
    plan: Plan,
    event: Event,
    settings: ReplanSettings | None = None,
    progress: Progress | None = None,
    source: str = "<event>",
    *,
    reallocate: bool = False,
    stretch: float = 1.0,
    drop: Mapping[str, str] | None = None,
    local: bool = True,
    begun: Collection[str] = (),
) -> ReplanResult:
    """Continue ``plan`` from ``event`` (see :mod:`stlmission.replanning`).

    Parameters
    ----------
    reallocate
        Build the tours afresh instead of seeding them with the old plan's order.
    stretch
        Factor (>= 1) on the remaining schedule's flight times: the task windows move
        later within the slack before the deadline (ignored if it would end after it).
    drop
        Tasks to leave out on purpose, each with the reason to report.
    local
        First re-plan only the drones the event touches, the others fixed on the old
        plan (:mod:`stlmission.replanning.warm`), and adopt that plan if it reaches ζ;
        else, when the event only perturbed the states, the old plan delayed with only
        its start refined (:mod:`stlmission.replanning.shifted`), adopted if it reaches
        ζ; only when no option above is given.
    begun
        Tasks in progress at the event time whose flown part satisfies them so far
        with robustness at least ζ (the caller measured it, e.g. the simulation on the
        flown trace). A local replan
        keeps a drone doing such a task on its old plan and asks only for the rest of
        the task (:func:`stlmission.replanning.warm.remainder_task`); otherwise, and in
        the whole replan, a task in progress is done again in full.

    Returns
    -------
    ReplanResult
        Always a plan when at least one drone flies; ``impossible`` names the tasks
        left out and why.

    Raises
    ------
    EventError
        The event does not fit the plan (unknown drone or task, time out of range...).
    InfeasibleError
        Every drone is lost, or no initial guess exists even with the schedule stretched.
    """
    settings = settings or ReplanSettings()
    # The sample grid, followed from the mission to every use below.
    grid = plan.scene.mission.solver.grid
    check_event(plan, event, source, grid=grid)
    began = time.perf_counter()
    recorded = event
    event = _within_limits(plan, event)
    # The routes of the whole remaining problem, planned once for every re-allocation.
    cache = RouteCache(remaining_scene(plan.scene, event), event)
    options = {"reallocate": reallocate, "stretch": stretch, "drop": drop}
    tried: Outcome | None = None
    moved: Outcome | None = None
    if local and not reallocate and stretch == 1.0 and not drop:
        tried = _local(plan, event, settings, progress, grid, begun, cache)
        if tried is not None and tried.plan.passed:
            total = time.perf_counter() - began
            return _result(recorded, event, tried, {"local_s": total, "total_s": total}, "local")
        if progress and tried is not None:
            progress(f"replan: local plan at {tried.plan.robustness:.4g}; re-planning all")
        t_shifted = time.perf_counter()
        moved = _shifted(plan, event, settings, progress, grid, cache)
        if moved is not None and moved.plan.passed:
            total = time.perf_counter() - began
            timings = {"local_s": t_shifted - began, "shifted_s": total - (t_shifted - began)}
            return _result(recorded, event, moved, {**timings, "total_s": total}, "shifted")
        if progress and moved is not None:
            progress(f"replan: delayed plan at {moved.plan.robustness:.4g}; re-planning all")
    t_whole = time.perf_counter()
    tries = {"local_s": t_whole - began}
    if moved is not None:
        tries = {"local_s": t_shifted - began, "shifted_s": t_whole - t_shifted}
    outcome, timings = whole_replan(plan, event, settings, progress, options, grid, cache)
    path = "whole"
    for other, name in ((tried, "local"), (moved, "shifted")):
        if other is not None and other.plan.robustness > outcome.plan.robustness:
            outcome, path = other, name
    done = time.perf_counter()
    timings = {**tries, **timings, "total_s": done - began}
    if tried is None and not local:
        del timings["local_s"]
    return _result(recorded, event, outcome, timings, path)
