r"""Task allocation (``stlmission allocate``): which drone does which task, in which order
and when, and an initial-guess trajectory per drone for the refinement NLP.

Pipeline of :func:`allocate`:

1. :mod:`~stlmission.allocation.graph` — task graph (a depot per drone, one node per
   pylon target, two per blade scan), collision-free routes around the obstacle boxes
   and per-drone edge weights :math:`w_{ij|d}` = flight time + the task's window.
2. :mod:`~stlmission.allocation.problem` — the routing problem on the schedule's own
   grid-rounded times, each drone limited by min(endurance, horizon); what is provably
   infeasible (exit 3) is decided there, from bounds, never from a solver giving up.
3. :mod:`~stlmission.allocation.heuristic` — the default allocator: PyVRP's iterated
   local search with a fixed seed and iteration budgets, min–max makespan by a descent
   on the common duration limit. Deterministic on any machine.
4. :mod:`~stlmission.allocation.milp` — ``--exact`` only: the seed paper's MILP (4)
   with lazy subtour cuts, warm-started from the heuristic's tours, for a proof of
   optimality (small instances) or a lower bound (the gap reported in allocation.json).
5. :mod:`~stlmission.allocation.schedule` — task windows on the segment grid.
6. :mod:`~stlmission.allocation.guess` — an LP per drone: waypoints over the whole
   horizon under the exact motion-primitive limits, inside the task regions during
   their windows. If an LP is infeasible, the flight times are stretched by
   ``STRETCH`` and the schedule rebuilt, up to ``MAX_STRETCHES`` times; when the
   stretched tours no longer fit a drone's limit, they are re-allocated on the
   stretched times first.
7. :mod:`~stlmission.allocation.result` — the frozen :class:`Allocation` and the
   layout of ``allocation.json``.

Work sharing: minimising the total flight time alone gives every task to the fastest
drone (nothing in the model rewards parallelism). The default objective is therefore
``makespan`` (the latest return), which balances the fleet; under ``total`` each
drone's limit (horizon :math:`T_N`, endurance) is then the only reason to share.
"""

from __future__ import annotations

import math
import time

from stlmission.allocation.graph import TaskGraph, build_task_graph
from stlmission.allocation.guess import GuessInfeasible, solve_guess
from stlmission.allocation.heuristic import (
    HeuristicSettings,
    RoutingProblem,
    lower_bound,
    solve_routing,
)
from stlmission.allocation.milp import solve_allocation
from stlmission.allocation.milp_model import Objective, objective_of
from stlmission.allocation.milp_solver import Backend
from stlmission.allocation.problem import (
    check_possible,
    makespan_bound_from_milp,
    routing_problem,
    shortfall_text,
)
from stlmission.allocation.result import Allocation, InitialGuess, MilpStats
from stlmission.allocation.schedule import Leg, Route, Visit, build_routes
from stlmission.kernel.errors import UnsatisfiedError
from stlmission.maths.dynamics import Grid
from stlmission.model.scene import Scene

#: Factor applied to the flight-time estimates when an initial-guess LP is infeasible.
STRETCH = 1.15
MAX_STRETCHES = 4

__all__ = [
    "MAX_STRETCHES",
    "STRETCH",
    "Allocation",
    "InitialGuess",
    "Leg",
    "MilpStats",
    "Route",
    "Visit",
    "allocate",
    "check_feasible",
    "fit_limits",
]


def check_feasible(scene: Scene) -> None:
    """What allocation can prove impossible before it searches (``validate`` runs it).

    Each task must be doable by some drone alone (there, the dwell, back home within
    its limit), and the makespan's lower bound must be within ``horizon_s``.

    Raises
    ------
    InfeasibleError
        The first task no drone can do, or the lower bound beyond the horizon.
    """
    grid = scene.mission.solver.grid
    graph = build_task_graph(scene, grid)
    check_possible(scene, graph, routing_problem(scene, graph, grid=grid))


def allocate(
    scene: Scene,
    *,
    objective: Objective | None = None,
    exact: bool = False,
    time_limit_s: float | None = None,
    backend: Backend = "highspy",
    settings: HeuristicSettings | None = None,
) -> Allocation:
    """Allocate the scene's tasks to its fleet and build initial-guess trajectories.

    Parameters
    ----------
    scene
        The extracted inspection problem (``targets.json``).
    objective
        ``"makespan"`` (latest return; shares work) or ``"total"`` (sum of tour times,
        the limits as constraints). Default: ``scene.mission.solver.allocation_objective``.
    exact
        After the heuristic, the MILP with lazy subtour cuts, warm-started from its
        tours: proves optimality when it finishes, else reports its bound.
    time_limit_s
        Wall-clock limit of the MILP (``--exact`` only; the default allocator has an
        iteration budget). Default: ``scene.mission.solver.allocation_time_limit_s``.
    backend
        MILP backend: ``"highspy"`` (default) or ``"cvxpy"`` (also solved by HiGHS).
    settings
        Budget of the default allocator (seed, iterations).

    Returns
    -------
    Allocation
        When the best tours found exceed a drone's limit although that is not proven
        necessary, they are returned all the same, with the shortfall named in
        ``notes`` (which drone, by how much).

    Raises
    ------
    InfeasibleError
        Provably infeasible: a task no drone can do and be home within its limit, a
        lower bound beyond the horizon, an unreachable target, the MILP's proof.
    UnsatisfiedError
        No initial guess exists even with the schedule stretched (not a proof: the
        message names the time the tours need and the lower bound).
    """
    began = time.perf_counter()
    mission = scene.mission
    objective = objective or mission.solver.allocation_objective
    limit = time_limit_s if time_limit_s is not None else mission.solver.allocation_time_limit_s
    grid = mission.solver.grid  # the one grid of allocation, passed down from here
    graph = build_task_graph(scene, grid)
    problem = routing_problem(scene, graph, grid=grid)
    check_possible(scene, graph, problem)
    t_graph = time.perf_counter()
    found = solve_routing(problem, objective=objective, settings=settings)
    tours = found.tours
    notes: list[str] = []
    bound = lower_bound(problem)
    stats = _heuristic_stats(problem, tours, objective, bound, found.runs, backend)
    if exact:
        stats, tours = _exact(problem, tours, objective, limit, backend, notes)
    elif any(problem.shortfall(tours)):
        tours = fit_limits(problem, tours, objective, limit, backend, notes)
    t_milp = time.perf_counter()
    routes, guesses, stretch, tours = _guesses(scene, grid, graph, problem, tours, objective, notes)
    short = shortfall_text(scene, routing_problem(scene, graph, stretch, grid=grid), tours)
    if short:
        notes.append(
            "no allocation found within every drone's limit (not proven impossible): " + short
        )
    t_guess = time.perf_counter()
    value = _value(problem, tours, objective)
    lower = max(stats.bound if stats.bound is not None else -math.inf, bound)
    # Every tour time is a multiple of the grid step, so is the objective: round up.
    lower = min(problem.step_s * math.ceil(lower / problem.step_s - 1e-6), value)
    return Allocation(
        scene=scene,
        objective=objective,
        mode="exact" if exact else "default",
        milp=stats,
        routes=routes,
        initial_guess=guesses,
        stretch_factor=stretch,
        notes=tuple(notes),
        timings={
            "graph_s": t_graph - began,
            "milp_s": t_milp - t_graph,
            "guess_s": t_guess - t_milp,
            "total_s": t_guess - began,
        },
        lower_bound_s=lower,
        gap=max(0.0, (value - lower) / value) if value > 0 else 0.0,
        allocator={
            "method": "pyvrp+milp" if exact else "pyvrp",
            "seed": (settings or _default_settings()).seed,
            "runs": found.runs,
            "iterations": found.iterations,
        },
    )


def _default_settings() -> HeuristicSettings:

    return HeuristicSettings()


def _value(problem: RoutingProblem, tours: tuple[tuple[int, ...], ...], objective: str) -> float:
    costs = problem.costs(tours)
    return float(sum(costs)) if objective == "total" else float(max(costs, default=0.0))


def _heuristic_stats(
    problem: RoutingProblem,
    tours: tuple[tuple[int, ...], ...],
    objective: str,
    bound: float,
    runs: int,
    backend: str,
) -> MilpStats:
    """The ``milp`` section in default mode: no MILP is solved; status "heuristic"."""
    value = objective_of(problem.weights, tours, objective)  # type: ignore[arg-type]
    return MilpStats(
        status="heuristic",
        proven_optimal=False,
        objective_value=value,
        model_objective=value,
        bound=bound,
        gap=max(0.0, (value - bound) / value) if value > 0 else 0.0,
        subtours_repaired=0,
        relocations=0,
        cuts_added=0,
        solves=max(runs, 1),
        backend=backend,
    )


def _exact(
    problem: RoutingProblem,
    tours: tuple[tuple[int, ...], ...],
    objective: str,
    limit: float,
    backend: Backend,
    notes: list[str],
) -> tuple[MilpStats, tuple[tuple[int, ...], ...]]:
    """The MILP with lazy cuts on the schedule's times, warm-started from ``tours``
    (HiGHS starts from them, so a time limit returns them or better, never nothing)."""
    limits = [float(x) if math.isfinite(x) else None for x in problem.limit_s]
    outcome = solve_allocation(
        problem.weights,
        problem.node_task,
        problem.twins,
        objective=objective,  # type: ignore[arg-type]
        exact=True,
        time_limit_s=limit,
        endurance_s=limits,
        backend=backend,
        start_tours=tours,
    )
    if not outcome.proven_optimal:
        notes.append(
            f"MILP not proven optimal within {limit:g} s (status {outcome.status}); "
            "the best tours found are kept and its bound reported"
        )
    bound = outcome.bound
    if objective == "makespan":
        bound = makespan_bound_from_milp(bound, problem.drones)
    step = problem.step_s
    # Tour times are multiples of the grid step, so the bound rounds up to it.
    bound = step * math.ceil(bound / step - 1e-6) if math.isfinite(bound) else bound
    stats = MilpStats(
        status=outcome.status,
        proven_optimal=outcome.proven_optimal,
        objective_value=outcome.objective_value,
        model_objective=outcome.model_objective,
        bound=bound if _finite(bound) else None,
        gap=outcome.gap if _finite(outcome.gap) else None,
        subtours_repaired=outcome.subtours_repaired,
        relocations=outcome.relocations,
        cuts_added=outcome.cuts_added,
        solves=outcome.solves,
        backend=backend,
    )
    return stats, _fitter(problem, tours, outcome.tours, objective)


def _fitter(
    problem: RoutingProblem,
    tours: tuple[tuple[int, ...], ...],
    candidate: tuple[tuple[int, ...], ...],
    objective: str,
) -> tuple[tuple[int, ...], ...]:
    """``candidate`` if it is further within the drones' limits than ``tours`` (less
    total excess), or as far and of a lower objective; else ``tours``. (A MILP stopped
    by its time limit can return repaired tours beyond a limit.)"""
    old, new = sum(problem.shortfall(tours)), sum(problem.shortfall(candidate))
    if new < old - 1e-9:
        return candidate
    better = _value(problem, candidate, objective) < _value(problem, tours, objective) - 1e-9
    return candidate if new <= old + 1e-9 and better else tours


def fit_limits(
    problem: RoutingProblem,
    tours: tuple[tuple[int, ...], ...],
    objective: str,
    limit: float,
    backend: Backend,
    notes: list[str],
) -> tuple[tuple[int, ...], ...]:
    """Default mode, when the heuristic's ``tours`` exceed a drone's limit: the MILP with
    lazy cuts (every limit a row) within ``limit`` seconds, warm-started from them; the
    tours furthest within the limits (:func:`_fitter`), with a note in ``notes``.

    Raises
    ------
    InfeasibleError
        HiGHS proved that no allocation fits every limit.
    """
    outcome = solve_allocation(
        problem.weights,
        problem.node_task,
        problem.twins,
        objective=objective,  # type: ignore[arg-type]
        exact=True,
        time_limit_s=limit,
        endurance_s=[float(x) if math.isfinite(x) else None for x in problem.limit_s],
        backend=backend,
        start_tours=tours,
    )
    found = _fitter(problem, tours, outcome.tours, objective)
    fits = not any(problem.shortfall(found))
    notes.append(
        f"the heuristic's tours exceeded a drone's limit; the MILP ({outcome.status}, "
        f"{outcome.wall_s:.1f} s of {limit:g} s) "
        + ("found tours within every limit" if fits else "found none within every limit")
    )
    return found


def _guesses(
    scene: Scene,
    grid: Grid,
    graph: TaskGraph,
    problem: RoutingProblem,
    tours: tuple[tuple[int, ...], ...],
    objective: str,
    notes: list[str],
) -> tuple[tuple[Route, ...], tuple[InitialGuess, ...], float, tuple[tuple[int, ...], ...]]:
    """Initial guesses, stretching the schedule (and re-allocating on the stretched
    times when the tours no longer fit a drone's limit) while an LP is infeasible."""
    mission = scene.mission
    stretch = 1.0
    routes = build_routes(scene, graph, tours, grid)
    for attempt in range(MAX_STRETCHES + 1):
        try:
            guesses = tuple(
                InitialGuess(drone.name, solve_guess(scene, drone, route, grid))
                for drone, route in zip(mission.fleet, routes)
            )
            return routes, guesses, stretch, tours
        except GuessInfeasible as exc:
            failed = exc
        if attempt == MAX_STRETCHES:
            break
        stretched = routing_problem(scene, graph, stretch * STRETCH, grid=grid)
        # Re-allocate when stretching breaks a limit the unstretched tours met.
        breaks = shortfall_text(scene, problem, tours) is None and (
            shortfall_text(scene, stretched, tours) is not None
        )
        if breaks:
            again = solve_routing(stretched, objective=objective, start=tours)
            if shortfall_text(scene, stretched, again.tours) is not None:
                raise UnsatisfiedError(
                    f"no initial-guess trajectory fits the schedule ({failed}) and "
                    f"stretched x{stretch * STRETCH:.3g} the tours no longer fit: "
                    f"{shortfall_text(scene, stretched, again.tours)} "
                    f"({_unproven(problem)})"
                )
            tours = again.tours
            notes.append(f"tours re-allocated on the times stretched x{stretch * STRETCH:.3g}")
        notes.append(f"initial-guess LP infeasible at stretch x{stretch:.3g} ({failed}); retried")
        stretch *= STRETCH
        routes = build_routes(scene, graph, tours, grid, stretch)
    need = max(problem.costs(tours), default=0.0)
    raise UnsatisfiedError(
        f"no initial-guess trajectory fits the schedule even stretched x{stretch:.3g} "
        f"({failed}): the best tours found need {need:.0f} s unstretched, horizon_s = "
        f"{mission.horizon_s:g} s ({_unproven(problem)}); lengthen horizon_s beyond "
        f"{need:.0f} s or add drones"
    )


def _unproven(problem: RoutingProblem) -> str:

    return (
        "not proven impossible: only the initial guess failed; any allocation takes at "
        f"least {lower_bound(problem):.0f} s"
    )


def _finite(value: float) -> bool:
    return math.isfinite(value)
