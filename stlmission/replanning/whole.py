"""The whole replan (steps 1-5 of :mod:`stlmission.replanning`): every drone re-allocated
and refined, with its pieces (initial guesses, the refine problem and settings) shared by
the local and shifted replans of :mod:`stlmission.replanning.solve`."""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from stlmission.allocation.guess import GuessInfeasible, bounded_trajectory, guess_bounds
from stlmission.allocation.schedule import Route
from stlmission.kernel.errors import UnsatisfiedError
from stlmission.maths.dynamics import Grid, Waypoints
from stlmission.model.events import DroneState, Event
from stlmission.model.labels import TaskWindow
from stlmission.model.mission import Drone, Mission
from stlmission.model.plan import Plan, ReplanRoute
from stlmission.model.scene import Scene
from stlmission.refinement import RefineProblem, RefineSettings, StartState, refine
from stlmission.refinement.safety import two_separations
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
from stlmission.replanning.settings import ReplanSettings
from stlmission.replanning.tail import (
    certified_plan,
    cut_scene,
    cut_segments,
    home_rest,
    joined,
    rest_times,
)

Progress = Callable[[str], None]

#: Factor applied to the flight times of the remaining schedule when the initial-guess
#: LP is infeasible, and how often (as in :mod:`stlmission.allocation`).
STRETCH = 1.15
MAX_STRETCHES = 3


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


@dataclass(frozen=True, eq=False)
class Remainder:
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
) -> Remainder:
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
    return Remainder(scene, allocation, routes, stretch, impossible)


def initial_guesses(
    rest: Remainder, event: Event, grid: Grid, cut: bool = False
) -> tuple[tuple[RemainingRoute, ...], float, dict[str, Waypoints]]:
    """Step 4: every flying drone's initial guess, stretching the schedule (times
    :data:`STRETCH`, at most :data:`MAX_STRETCHES` times) while the guess LP is
    infeasible; returns the routes used, their stretch factor and the guesses. With
    ``cut`` the guesses end when the last drone rests at home
    (:func:`stlmission.replanning.tail.cut_segments`), not at the horizon."""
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
            raise UnsatisfiedError(
                f"replan at t = {t0:g} s: no initial-guess trajectory fits the remaining "
                f"schedule even stretched x{stretch:.3g}: {failed} (not proven impossible)"
            )
        stretch *= STRETCH
        limit = mission.horizon_s - mission.home_hold_s - t0
        stretched = stretched_routes(rest.allocation, stretch)
        if any(r.route.return_s > limit + 1e-9 for r in stretched):
            raise UnsatisfiedError(
                f"replan at t = {t0:g} s: no initial-guess trajectory fits the remaining "
                f"schedule ({failed}) and stretching it would end after the deadline "
                "(not proven impossible)"
            )
        routes = stretched
    raise AssertionError("unreachable: the loop returns or raises")


def refine_problem(
    scene: Scene,
    event: Event,
    routes: tuple[RemainingRoute, ...],
    guesses: Mapping[str, Waypoints],
    tails: Mapping[str, Waypoints] | None = None,
) -> RefineProblem:
    """Step 5's problem: the routes' windows in mission time, the current states, the
    holds of delayed drones (at rest, so their reported velocity is ignored) and the
    parts of trajectories kept (``tails``)."""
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


def refine_settings(mission: Mission, settings: ReplanSettings) -> RefineSettings:
    """Step 5's settings: the replan's looser limits, the mission's smoothing."""
    return RefineSettings.from_mission(
        mission,
        max_iterations=settings.max_iterations,
        tolerance=settings.tolerance,
        max_rounds=settings.max_rounds,
        prune_distance_m=max(
            settings.prune_fraction * math.dist(mission.workspace.lo, mission.workspace.hi),
            two_separations(mission),
        ),
    )


def route_records(t0: float, routes: tuple[RemainingRoute, ...]) -> list[ReplanRoute]:
    """The ``allocation.routes`` of the ``replan`` section (mission times)."""
    return [
        ReplanRoute(r.drone, t0 + r.available_s, tuple(r.route.tasks), t0 + r.route.return_s)
        for r in routes
    ]


@dataclass(frozen=True, eq=False)
class Outcome:
    """A replanned remainder: the plan, the tasks that cannot be done, the routes of
    the ``replan`` section and the stretch factor of the schedule."""

    plan: Plan
    impossible: dict[str, str]
    routes: list[ReplanRoute]
    stretch: float
    resumed: tuple[str, ...] = ()
    #: How the routes were found (``allocation.method`` of the ``replan`` section).
    method: str = "pyvrp"


def whole_replan(
    plan: Plan,
    event: Event,
    settings: ReplanSettings,
    progress: Progress | None,
    options: dict[str, Any],
    grid: Grid,
    cache: RouteCache | None = None,
) -> tuple[Outcome, dict[str, float]]:
    """Steps 1-5 on the whole remaining problem: every drone re-allocated and refined,
    on ``grid``."""
    began = time.perf_counter()
    reallocate, stretch, drop = options["reallocate"], options["stretch"], options["drop"]
    rest = _remainder(plan, event, reallocate, stretch, drop, grid, cache)
    t_alloc = time.perf_counter()
    routes, stretch, guesses = initial_guesses(rest, event, grid, cut=True)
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
    problem = refine_problem(scene, event, routes, guesses, tails)
    new = refine(problem, refine_settings(mission, settings), progress)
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
    outcome = Outcome(new, rest.impossible, route_records(event.time_s, routes), stretch)
    return outcome, timings
