"""A replan: settings, the steps of :func:`replan`, its result and its artefact."""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable, Collection, Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from stlmission.errors import InfeasibleError
from stlmission.events import DroneState, Event, check_event, vec3
from stlmission.replanning.remaining import (
    RemainingAllocation,
    RemainingRoute,
    RouteCache,
    allocate_remaining,
    blocked_tasks,
    remaining_scene,
    remaining_segments,
    stretched_routes,
)
from stlmission.replanning.shifted import shifted_replan
from stlmission.replanning.tail import (
    certified_plan,
    cut_scene,
    cut_segments,
    home_rest,
    joined,
    rest_times,
)
from stlmission.replanning.warm import Joined, Kept, home_time, local_replan

if TYPE_CHECKING:
    from stlmission.allocation.schedule import Route
    from stlmission.dynamics import Grid, Waypoints
    from stlmission.mission import Drone, Mission
    from stlmission.plan import Plan, ReplanRoute, ReplanSection
    from stlmission.refinement import RefineProblem, RefineSettings
    from stlmission.scene import Scene

Progress = Callable[[str], None]

#: Factor applied to the flight times of the remaining schedule when the initial-guess
#: LP is infeasible, and how often (as in :mod:`stlmission.allocation`).
STRETCH = 1.15
MAX_STRETCHES = 3


@dataclass(frozen=True)
class ReplanSettings:
    """Settings of a replan.

    Parameters
    ----------
    max_iterations
        IPOPT iteration limit per refinement round.
    tolerance
        IPOPT's convergence tolerance (looser than a full solve: speed matters).
    max_rounds
        Refinement rounds that add back pruned obstacle/separation terms. One by
        default: on the NREL scenarios a second round (re-selected obstacle faces)
        changed the certified robustness by less than 1e-4 m and cost a third of the
        replan; the exact certificate decides, and a replan below ζ is retried with
        two more rounds (:mod:`stlmission.replan_policy`).
    prune_fraction
        Obstacle and separation terms farther than this fraction of the workspace
        diagonal (at least two separations) from the initial guess are left out of the
        first round (a full solve keeps a tenth): the NLP is smaller and builds faster,
        and terms that turn out active are added back in the next round.
    """

    max_iterations: int = 300
    tolerance: float = 1e-4
    max_rounds: int = 1
    prune_fraction: float = 0.04

    def __post_init__(self) -> None:
        if self.max_iterations < 1:
            raise ValueError("Expected max_iterations >= 1.")
        if not self.tolerance > 0:
            raise ValueError("Expected tolerance > 0.")
        if self.max_rounds < 1:
            raise ValueError("Expected max_rounds >= 1.")
        if not self.prune_fraction > 0:
            raise ValueError("Expected prune_fraction > 0.")


@dataclass(frozen=True, eq=False)
class ReplanResult:
    """The continued plan and what the replan found out.

    ``impossible`` maps each task that cannot be done any more to why; ``section`` is
    the ``replan`` section of the plan artefact (``plan.replan`` is not set: :meth:`body`
    adds it); ``path`` says which plan was adopted: ``"local"`` (only the drones the
    event touches re-planned, the others kept) or ``"whole"`` (every drone re-planned);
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
        return self.plan.satisfied and not self.impossible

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


def _guess(
    scene: Scene,
    drone: Drone,
    route: Route,
    start_state: DroneState,
    hold_s: float,
    t0: float,
    segments: int,
    grid: Grid,
) -> Waypoints:
    """The initial-guess LP of :mod:`stlmission.allocation.guess` from the current state,
    on ``grid``."""
    from stlmission.allocation.guess import bounded_trajectory, guess_bounds

    T = grid.segment_time_s
    shifted = dataclasses.replace(
        scene, mission=dataclasses.replace(scene.mission, horizon_s=segments * T)
    )
    P_lo, P_hi, V_lo, V_hi = guess_bounds(shifted, drone, route, grid)
    p0 = np.asarray(start_state.position_m, dtype=float)
    v0 = np.zeros(3) if hold_s > 0 else np.asarray(start_state.velocity_mps, dtype=float)
    held = [k for k in range(segments + 1) if k * T <= hold_s + 1e-9]
    for k in held:
        P_lo[k] = P_hi[k] = p0
        V_lo[k] = V_hi[k] = 0.0
    P_lo[0] = P_hi[0] = p0
    V_lo[0] = V_hi[0] = v0
    return bounded_trajectory(drone, T, t0, (P_lo, P_hi, V_lo, V_hi), v0)


def _within_limits(plan: Plan, event: Event) -> Event:
    """The event with every start velocity clipped to the drone's limits.

    The motion primitives cannot represent a faster start (a gust may blow a drone
    beyond its speed limit); the tracking loop absorbs the difference.
    """
    states = {}
    for name, state in event.states.items():
        vmax = np.asarray(plan.drone(name).limits.max_velocity_mps) * (1 - 1e-6)
        v = np.clip(np.asarray(state.velocity_mps, dtype=float), -vmax, vmax)
        states[name] = DroneState(state.position_m, vec3(tuple(v)))
    return dataclasses.replace(event, states=states)


@dataclass(frozen=True, eq=False)
class _Remainder:
    """What is left to plan (steps 1-3): the scene without the impossible tasks, the
    re-allocation, its (possibly stretched) routes and the tasks that cannot be done."""

    scene: Scene
    allocation: RemainingAllocation
    routes: tuple[RemainingRoute, ...]
    stretch: float
    impossible: dict[str, str]


def _remainder(
    plan: Plan,
    event: Event,
    reallocate: bool,
    stretch: float,
    drop: Mapping[str, str] | None,
    grid: Grid,
    cache: RouteCache | None = None,
) -> _Remainder:
    """Steps 1-3: the remaining scene and its re-allocation, stretched if asked and if
    the stretched tours still end before the deadline (else ``stretch`` falls to 1)."""
    blocked = {**blocked_tasks(plan.scene, event), **(drop or {})}
    scene = remaining_scene(plan.scene, event, tuple(blocked))
    mission = scene.mission
    previous = () if reallocate else plan.windows
    allocation = allocate_remaining(scene, event, grid, previous, cache)
    routes = allocation.routes
    if stretch > 1.0:
        relaxed = stretched_routes(allocation, stretch)
        limit = mission.horizon_s - mission.home_hold_s - event.time_s
        if all(r.route.return_s <= limit + 1e-9 for r in relaxed):
            routes = relaxed
        else:
            stretch = 1.0
    impossible = dict(sorted({**blocked, **allocation.impossible}.items()))
    if impossible:
        scene = remaining_scene(plan.scene, event, tuple(impossible))
    return _Remainder(scene, allocation, routes, stretch, impossible)


def _initial_guesses(
    rest: _Remainder, event: Event, grid: Grid, cut: bool = False
) -> tuple[tuple[RemainingRoute, ...], float, dict[str, Waypoints]]:
    """Step 4: every flying drone's initial guess, stretching the schedule (times
    :data:`STRETCH`, at most :data:`MAX_STRETCHES` times) while the guess LP is
    infeasible; returns the routes used, their stretch factor and the guesses. With
    ``cut`` the guesses end when the last drone rests at home
    (:func:`stlmission.replanning.tail.cut_segments`), not at the horizon."""
    from stlmission.allocation.guess import GuessInfeasible

    scene, mission, t0 = rest.scene, rest.scene.mission, event.time_s
    routes, stretch = rest.routes, rest.stretch
    delays = event.delays
    for attempt in range(MAX_STRETCHES + 1):
        segments = (
            cut_segments(mission, t0, rest_times(mission, t0, routes), grid)
            if cut
            else remaining_segments(mission.horizon_s, t0, grid)
        )
        try:
            guesses = {
                r.drone: _guess(
                    scene,
                    mission.drone(r.drone),
                    r.route,
                    event.states[r.drone],
                    delays.get(r.drone, 0.0),
                    t0,
                    segments,
                    grid,
                )
                for r in routes
            }
            return routes, stretch, guesses
        except GuessInfeasible as exc:
            failed = exc
        if attempt == MAX_STRETCHES:
            raise InfeasibleError(
                f"replan at t = {t0:g} s: no initial-guess trajectory fits the remaining "
                f"schedule even stretched x{stretch:.3g}: {failed}"
            )
        stretch *= STRETCH
        limit = mission.horizon_s - mission.home_hold_s - t0
        stretched = stretched_routes(rest.allocation, stretch)
        if any(r.route.return_s > limit + 1e-9 for r in stretched):
            raise InfeasibleError(
                f"replan at t = {t0:g} s: no initial-guess trajectory fits the remaining "
                f"schedule ({failed}) and stretching it would end after the deadline"
            )
        routes = stretched
    raise AssertionError("unreachable: the loop returns or raises")


def _refine_problem(
    scene: Scene,
    event: Event,
    routes: tuple[RemainingRoute, ...],
    guesses: Mapping[str, Waypoints],
    tails: Mapping[str, Waypoints] | None = None,
) -> RefineProblem:
    """Step 5's problem: the routes' windows in mission time, the current states, the
    holds of delayed drones (at rest, so their reported velocity is ignored) and the
    parts of trajectories kept (``tails``)."""
    from stlmission.plan import TaskWindow
    from stlmission.refinement import RefineProblem, StartState

    t0, delays = event.time_s, event.delays
    windows = tuple(
        TaskWindow(v.task, v.kind, r.drone, t0 + v.start_s, t0 + v.end_s, v.reversed)
        for r in routes
        for v in r.route.visits
    )
    start = {
        r.drone: StartState(
            event.states[r.drone].position_m,
            (0.0, 0.0, 0.0) if r.drone in delays else event.states[r.drone].velocity_mps,
        )
        for r in routes
    }
    return RefineProblem(
        scene=scene,
        windows=windows,
        guesses=guesses,
        home_from_s={r.drone: t0 + r.route.return_s for r in routes},
        start_time_s=t0,
        start=start,
        hold_until_s={name: t0 + d for name, d in delays.items()},
        tails=dict(tails or {}),
    )


def _refine_settings(mission: Mission, settings: ReplanSettings) -> RefineSettings:
    """Step 5's settings: the replan's looser limits, the mission's smoothing."""
    from stlmission.refinement import RefineSettings

    return RefineSettings(
        max_iterations=settings.max_iterations,
        smoothing=mission.solver.smoothing,
        tolerance=settings.tolerance,
        max_rounds=settings.max_rounds,
        prune_distance_m=max(
            settings.prune_fraction * math.dist(mission.workspace.lo, mission.workspace.hi),
            2.0 * mission.safety.separation_m,
        ),
    )


def _route_records(t0: float, routes: tuple[RemainingRoute, ...]) -> list[ReplanRoute]:
    """The ``allocation.routes`` of the ``replan`` section (mission times)."""
    from stlmission.plan import ReplanRoute

    return [
        ReplanRoute(r.drone, t0 + r.available_s, tuple(r.route.tasks), t0 + r.route.return_s)
        for r in routes
    ]


def _result(
    recorded: Event,
    event: Event,
    outcome: _Outcome,
    timings: dict[str, float],
    path: str,
) -> ReplanResult:
    """The replan's result: the plan (not satisfied if a task is impossible), its
    ``replan`` section and the wall times."""
    from stlmission.plan import ImpossibleTask, ReplanAllocation, ReplanSection

    new, impossible = outcome.plan, outcome.impossible
    if impossible:
        new = dataclasses.replace(
            new,
            satisfied=False,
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
        allocation=ReplanAllocation("pyvrp", tuple(outcome.routes)),
    )
    new = dataclasses.replace(new, timings={**new.timings, "replan_total_s": timings["total_s"]})
    return ReplanResult(
        new, dict(sorted(impossible.items())), section, timings, path, outcome.resumed
    )


@dataclass(frozen=True, eq=False)
class _Outcome:
    """A replanned remainder: the plan, the tasks that cannot be done, the routes of
    the ``replan`` section and the stretch factor of the schedule."""

    plan: Plan
    impossible: dict[str, str]
    routes: list[ReplanRoute]
    stretch: float
    resumed: tuple[str, ...] = ()


def _whole(
    plan: Plan,
    event: Event,
    settings: ReplanSettings,
    progress: Progress | None,
    options: dict[str, Any],
    grid: Grid,
    cache: RouteCache | None = None,
) -> tuple[_Outcome, dict[str, float]]:
    """Steps 1-5 on the whole remaining problem: every drone re-allocated and refined,
    on ``grid``."""
    from stlmission.refinement import refine

    began = time.perf_counter()
    reallocate, stretch, drop = options["reallocate"], options["stretch"], options["drop"]
    rest = _remainder(plan, event, reallocate, stretch, drop, grid, cache)
    t_alloc = time.perf_counter()
    routes, stretch, guesses = _initial_guesses(rest, event, grid, cut=True)
    t_guess = time.perf_counter()
    # The NLP ends when the last drone rests at home; the plan is continued at home.
    mission, t0 = rest.scene.mission, event.time_s
    end = t0 + next(iter(guesses.values())).segments * grid.segment_time_s
    cut = end < mission.horizon_s - 1e-9
    scene = cut_scene(rest.scene, end) if cut else rest.scene
    T, horizon = grid.segment_time_s, mission.horizon_s
    tails = {
        name: home_rest(mission.drone(name).home_m, start, horizon, T)
        for name, rest_s in rest_times(mission, t0, routes).items()
        if t0 + T <= (start := t0 + T * math.ceil((rest_s - t0) / T - 1e-9)) < horizon - 1e-9
    }
    problem = _refine_problem(scene, event, routes, guesses, tails)
    new = refine(problem, _refine_settings(mission, settings), progress)
    if cut:
        drones = {d.name: joined(d.waypoints, tails[d.name]) for d in new.drones}
        new = certified_plan(
            new, rest.scene, problem.windows, problem.home_from_s, drones, t0, grid
        )
    done = time.perf_counter()
    timings = {
        "allocate_s": t_alloc - began,
        "guess_s": t_guess - t_alloc,
        "refine_s": done - t_guess,
    }
    outcome = _Outcome(new, rest.impossible, _route_records(event.time_s, routes), stretch)
    return outcome, timings


def _local(
    plan: Plan,
    event: Event,
    settings: ReplanSettings,
    progress: Progress | None,
    grid: Grid,
    begun: Collection[str] = (),
    cache: RouteCache | None = None,
) -> _Outcome | None:
    """Re-plan only the drones the event touches (:mod:`stlmission.replanning.warm`),
    resuming the ``begun`` tasks in progress; ``None`` if their tasks do not fit among
    them or a task is blocked."""
    from stlmission.refinement import refine

    if blocked_tasks(plan.scene, event):
        return None
    scene = remaining_scene(plan.scene, event)
    t0 = event.time_s

    def refine_one(
        scene: Scene, sub: Scene, allocation: RemainingAllocation, joined: Joined, kept: Kept
    ) -> Any:
        from stlmission.refinement import StartState

        rest = _Remainder(sub, allocation, allocation.routes, 1.0, {})
        routes, _, guesses = _initial_guesses(rest, event, grid)
        problem = _refine_problem(sub, event, routes, guesses)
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
        refined = refine(problem, _refine_settings(scene.mission, settings), progress)
        return refined, {**guesses, **joined.guesses}

    local = local_replan(plan, event, scene, grid, refine_one, progress, begun, cache)
    if local is None:
        return None
    from stlmission.plan import ReplanRoute

    moved = local.allocation.routes if local.allocation else ()
    records = _route_records(t0, moved)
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
    return _Outcome(local.plan, {}, records, 1.0, local.resumed)


def _shifted(
    plan: Plan,
    event: Event,
    settings: ReplanSettings,
    progress: Progress | None,
    grid: Grid,
    cache: RouteCache | None = None,
) -> _Outcome | None:
    """The old plan delayed, only its start refined
    (:func:`stlmission.replanning.shifted.shifted_replan`); ``None`` if it does not
    apply."""
    from stlmission.plan import ReplanRoute
    from stlmission.refinement import refine

    scene = remaining_scene(plan.scene, event)

    def refine_part(problem: RefineProblem) -> Plan:
        return refine(problem, _refine_settings(scene.mission, settings), progress)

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
    return _Outcome(found.plan, {}, records, 1.0)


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
        plan (:mod:`stlmission.replanning.warm`), and adopt that plan if it reaches ζ; only
        when no option above is given.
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
    tried: _Outcome | None = None
    if local and not reallocate and stretch == 1.0 and not drop:
        tried = _local(plan, event, settings, progress, grid, begun, cache)
        threshold = plan.scene.mission.robustness_threshold
        if tried is not None and tried.plan.satisfied and tried.plan.robustness >= threshold:
            total = time.perf_counter() - began
            return _result(recorded, event, tried, {"local_s": total, "total_s": total}, "local")
        if progress and tried is not None:
            progress(f"replan: local plan at {tried.plan.robustness:.4g}; re-planning all")
        t_shifted = time.perf_counter()
        if tried is None or tried.plan.robustness < threshold:
            moved = _shifted(plan, event, settings, progress, grid, cache)
            if moved is not None and moved.plan.satisfied:
                total = time.perf_counter() - began
                timings = {"local_s": t_shifted - began, "shifted_s": total - (t_shifted - began)}
                return _result(recorded, event, moved, {**timings, "total_s": total}, "shifted")
    t_local = time.perf_counter()
    outcome, timings = _whole(plan, event, settings, progress, options, grid, cache)
    path = "whole"
    if tried is not None and tried.plan.robustness > outcome.plan.robustness:
        outcome, path = tried, "local"
    done = time.perf_counter()
    timings = {"local_s": t_local - began, **timings, "total_s": done - began}
    if tried is None and not local:
        del timings["local_s"]
    return _result(recorded, event, outcome, timings, path)


def solver_versions() -> dict[str, str]:
    """Versions of the solvers a replan uses, for the provenance."""
    from importlib import metadata

    import casadi

    return {
        "casadi": str(getattr(casadi, "__version__", "unknown")),
        "ipopt": "casadi-bundled",
        "linear_solver": "mumps",
        "highs": metadata.version("highspy"),
    }


def replan_stage(
    plan_doc: Any,
    plan: Plan,
    event: Event,
    settings: ReplanSettings | None = None,
    progress: Progress | None = None,
    source: str = "<event>",
) -> tuple[ReplanResult, Any]:
    """Replan, retrying below ζ (:func:`stlmission.replan_policy.assured_replan`), and
    build the new ``plan`` artefact (``stlmission replan``).

    Its provenance records the parent plan's hash (input ``plan``) and the canonical
    hash of the normalised event (input ``event``, :meth:`Event.to_dict`).
    """
    from stlmission.artefacts import make_provenance, validated_document
    from stlmission.replan_policy import assured_replan

    settings = settings or ReplanSettings()
    result = assured_replan(plan, event, settings, progress=progress, source=source).result
    provenance = make_provenance(
        "replan",
        {"plan": plan_doc, "event": event.to_dict()},
        options=dataclasses.asdict(settings),
        solvers=solver_versions(),
    )
    return result, validated_document("plan", result.body(), provenance)
