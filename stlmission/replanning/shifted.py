r"""A shifted replan: the old plan, later by one common delay, with only its start new.

When an event only perturbs the drones' states (a gust: every drone's task in progress
is spoiled, so no drone can be kept as the local replan keeps it) the old plan's order
is usually still good; only its start is late. :func:`shifted_replan` then

1. keeps every drone's remaining tasks in their old order and direction, and shifts
   every remaining window and return by one delay :math:`\Delta` (on the segment grid):
   the least that lets every drone reach its first remaining task from its measured
   state (the schedule's timing of that leg,
   :meth:`stlmission.replanning.remaining.RemainingRouting.route`). One delay for all
   keeps the drones' relative timing, hence their old separation, from the *join*
   on;
2. after its first remaining window (done again in full, in its delayed window) each
   drone *joins* its old trajectory delayed by :math:`\Delta`,
   :math:`p(t) = p_{old}(t - \Delta)`, to the end; that part is a trajectory of the
   motion primitives with the old plan's margins on the later tasks;
3. refines only the part before the joins: an NLP over :math:`[t_0, t_{cut}]`, the
   latest join, with the first windows, each drone's waypoints fixed to its delayed old
   trajectory from its join on (:attr:`stlmission.refinement.RefineProblem.tails`),
   and the home clause replaced by "at the join point at :math:`t_{cut}`" (the scene
   of the NLP puts each drone's home there, with a hold of one instant: its waypoint is
   fixed there, so the clause holds with the home box's half size);
4. certifies the plan of all drones (the NLP's part, then the delayed old trajectory)
   on the exact robustness of the full remaining formula with all shifted windows and
   returns fixed into it (:func:`stlmission.replanning.tail.certified_plan`).

It applies when nothing but the states changed: no lost or held drone, no new obstacle
or task, and every flying drone has a remaining task; the delayed returns must stay
before :math:`T_N - T_{hold}`. The caller (:func:`stlmission.replanning.solve.replan`)
adopts the plan if it reaches ζ and re-plans the whole problem otherwise.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any, Literal

import numpy as np

from stlmission.allocation.guess import GuessInfeasible, bounded_trajectory, guess_bounds
from stlmission.allocation.schedule import Route, Visit, ceil_to_grid
from stlmission.maths.dynamics import Grid, Waypoints
from stlmission.model.events import Event, vec3
from stlmission.model.labels import ClauseKind, TaskWindow
from stlmission.model.plan import Plan
from stlmission.model.scene import Scene
from stlmission.refinement import RefineProblem, StartState
from stlmission.replanning.remaining import RemainingRouting, RouteCache
from stlmission.replanning.tail import certified_plan, cut_scene, joined
from stlmission.replanning.warm import restricted_scene

#: The NLP scene's home hold: one instant, so the "home" clause is the join sample only.
JOIN_HOLD_S = 1e-6


@dataclasses.dataclass(frozen=True, eq=False)
class ShiftedReplan:
    """A shifted replan: the certified plan, the delay, and per drone its tasks and
    (delayed) return, mission times."""

    plan: Plan
    delay_s: float
    tasks: dict[str, tuple[str, ...]]
    returns: dict[str, float]


def applies(plan: Plan, event: Event, scene: Scene) -> bool:
    """Whether only the states changed (module docs): no drone lost or held, nothing
    added, the remaining tasks those of the old windows, each flying drone with one."""
    if event.lost or event.delays or event.obstacles or event.pylons:
        return False
    flying = {d.name for d in scene.mission.fleet}
    mine = {w.task for w in plan.windows if w.drone in flying}
    has = {w.drone for w in plan.windows if w.task in set(scene.task_names)}
    home = ClauseKind.HOME
    returns = {c.drone for c in plan.clauses if c.kind is home and c.from_s is not None}
    return mine >= set(scene.task_names) and has == flying and flying <= returns


def delayed(old: Waypoints, delay_s: float, start_s: float, end_s: float) -> Waypoints:
    """``old`` delayed by ``delay_s`` (a multiple of its segment time), from ``start_s``
    to ``end_s`` on its grid: waypoint at :math:`t` = old waypoint at :math:`t - \\Delta`."""
    T = old.segment_time_s
    a = round((start_s - delay_s - old.start_time_s) / T)
    b = round((end_s - delay_s - old.start_time_s) / T)
    return Waypoints(T, start_s, old.positions[a : b + 1].copy(), old.velocities[a : b + 1].copy())


def _first_starts(
    scene: Scene, event: Event, grid: Grid, firsts: dict[str, TaskWindow], cache: RouteCache | None
) -> dict[str, float] | None:
    """Per drone, the earliest start of its first remaining task from its measured state
    (mission time), as the remaining schedule times it; ``None`` if the task graph has no
    node for one of them."""
    rem = RemainingRouting(scene, event, event.time_s, grid, cache)
    graph = rem.graph(set(rem.tasks))
    out = {}
    for d, drone in enumerate(rem.fleet):
        w = firsts[drone.name]
        k = next(
            (
                i
                for i, n in enumerate(graph.nodes, start=1)
                if n.task == w.task and n.reversed == w.reversed
            ),
            None,
        )
        if k is None:
            return None
        route = rem.route(graph, d, (k,), 1.0)
        out[drone.name] = event.time_s + route.visits[0].start_s
    return out


def shifted_replan(
    plan: Plan,
    event: Event,
    scene: Scene,
    grid: Grid,
    refine_part: Callable[[Any], Plan],
    cache: RouteCache | None = None,
) -> ShiftedReplan | None:
    """The shifted replan of ``plan`` from ``event`` over the remaining ``scene`` (module
    docs); ``None`` when it does not apply or the delayed returns are too late.

    ``refine_part(problem)`` refines a :class:`~stlmission.refinement.RefineProblem`
    (the part before the joins) and returns its plan.
    """
    if not applies(plan, event, scene):
        return None
    mission, t0, T = scene.mission, event.time_s, grid.segment_time_s
    tasks = set(scene.task_names)
    fleet = [d.name for d in mission.fleet]
    windows = {
        n: sorted(
            (w for w in plan.windows if w.drone == n and w.task in tasks), key=lambda w: w.start_s
        )
        for n in fleet
    }
    firsts = {n: ws[0] for n, ws in windows.items()}
    starts = _first_starts(scene, event, grid, firsts, cache)
    if starts is None:
        return None
    delay = ceil_to_grid(max(0.0, *(starts[n] - firsts[n].start_s for n in fleet)), T)
    old_returns = {
        c.drone: float(c.from_s)
        for c in plan.clauses
        if c.kind is ClauseKind.HOME and c.drone is not None and c.from_s is not None
    }
    returns = {n: old_returns[n] + delay for n in fleet}
    if max(returns.values()) > mission.horizon_s - mission.home_hold_s + 1e-9:
        return None
    shifted = {
        n: tuple(
            dataclasses.replace(w, start_s=w.start_s + delay, end_s=w.end_s + delay) for w in ws
        )
        for n, ws in windows.items()
    }
    joins = {n: ws[0].end_s for n, ws in shifted.items()}
    cut = max(joins.values())
    if cut > mission.horizon_s - T - 1e-9:
        return None
    old = {d.name: d.waypoints for d in plan.drones}
    offsets = [(t0 - old[n].start_time_s) / T for n in fleet]
    if any(abs(old[n].segment_time_s - T) > 1e-12 for n in fleet) or any(
        abs(k - round(k)) > 1e-9 for k in offsets
    ):
        return None  # not on the replan's grid: the delayed waypoints would not be its
    tails = {n: delayed(old[n], delay, joins[n], mission.horizon_s) for n in fleet}
    problem = _part_problem(scene, event, grid, shifted, tails, cut)
    if problem is None:
        return None
    part = refine_part(problem)
    trajectories = {d.name: joined(d.waypoints, tails[d.name]) for d in part.drones}
    every = tuple(w for n in fleet for w in shifted[n])
    certified = certified_plan(part, scene, every, returns, trajectories, t0, grid)
    return ShiftedReplan(
        certified,
        delay,
        {n: tuple(w.task for w in shifted[n]) for n in fleet},
        returns,
    )


def _part_problem(
    scene: Scene,
    event: Event,
    grid: Grid,
    shifted: dict[str, tuple[TaskWindow, ...]],
    tails: dict[str, Waypoints],
    cut: float,
) -> Any:
    """The NLP of the part before the joins (module docs, step 3), or ``None`` if no
    initial guess fits it."""
    mission, t0 = scene.mission, event.time_s
    fleet = [d.name for d in mission.fleet]
    ends = {n: tails[n].evaluate(np.asarray([cut])).p[0] for n in fleet}
    part = cut_scene(restricted_scene(scene, fleet, {ws[0].task for ws in shifted.values()}), cut)
    part = dataclasses.replace(
        part,
        mission=dataclasses.replace(
            part.mission,
            home_hold_s=JOIN_HOLD_S,
            fleet=tuple(
                dataclasses.replace(d, home_m=vec3(tuple(float(x) for x in ends[d.name])))
                for d in mission.fleet
            ),
        ),
    )
    guesses = {}
    for n in fleet:
        try:
            guesses[n] = _part_guess(scene, event, grid, n, shifted[n][0], tails[n], cut)
        except GuessInfeasible:
            return None
    return RefineProblem(
        scene=part,
        windows=tuple(shifted[n][0] for n in fleet),
        guesses=guesses,
        home_from_s=dict.fromkeys(fleet, cut),
        start_time_s=t0,
        start={
            n: StartState(event.states[n].position_m, event.states[n].velocity_mps) for n in fleet
        },
        tails={n: tails[n] for n in fleet},
    )


def _part_guess(
    scene: Scene,
    event: Event,
    grid: Grid,
    name: str,
    first: TaskWindow,
    tail: Waypoints,
    cut: float,
) -> Waypoints:
    """A drone's initial guess on ``[t0, cut]``: the allocation's LP up to its join,
    ending on its tail there, then the tail."""
    t0, T = event.time_s, grid.segment_time_s
    drone = scene.mission.drone(name)
    end = first.end_s
    # One segment more, left out: the LP's boxes hold the drone at home from there.
    head_scene = cut_scene(scene, end - t0 + T)
    kind: Literal["pylon", "scan"] = "pylon" if first.kind == "pylon" else "scan"
    visit = Visit(
        first.task, kind, first.reversed, first.start_s - t0, first.start_s - t0, end - t0
    )
    route = Route(name, (visit,), (), end - t0 + T, 0.0)
    P_lo, P_hi, V_lo, V_hi = (b[:-1] for b in guess_bounds(head_scene, drone, route, grid))
    state = event.states[name]
    p0, v0 = np.asarray(state.position_m, float), np.asarray(state.velocity_mps, float)
    P_lo[0] = P_hi[0] = p0
    V_lo[0] = V_hi[0] = v0
    # Ending on the tail may not fit the LP's tightened boxes and limits: then it ends
    # where they let it (refine joins the tail, whose waypoints are fixed).
    head = None
    for pin in (2, 1, 0):
        p_lo, p_hi, v_lo, v_hi = (b.copy() for b in (P_lo, P_hi, V_lo, V_hi))
        if pin:
            p_lo[-1] = p_hi[-1] = tail.positions[0]
        if pin == 2:
            v_lo[-1] = v_hi[-1] = tail.velocities[0]
        try:
            head = bounded_trajectory(drone, T, t0, (p_lo, p_hi, v_lo, v_hi), v0)
            break
        except GuessInfeasible:
            if not pin:
                raise
    assert head is not None
    # The LP derives its velocities; end exactly on the tail for the join.
    head = Waypoints(
        T,
        t0,
        np.vstack([head.positions[:-1], tail.positions[:1]]),
        np.vstack([head.velocities[:-1], tail.velocities[:1]]),
    )
    whole = joined(head, tail)
    n = round((cut - t0) / T)
    return Waypoints(T, t0, whole.positions[: n + 1], whole.velocities[: n + 1])
