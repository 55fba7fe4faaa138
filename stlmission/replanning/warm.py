r"""A local replan: the old plan continued for every drone the event leaves valid.

Before the whole remaining problem is re-allocated and refined, :func:`local_replan`
tries to change only what the event touches:

1. Every flying drone's **continued** trajectory (:func:`continued`): the waypoints of
   the old plan at :math:`t_0 + kT`, waypoint 0 at the measured state and the
   velocities re-derived from the dynamics (a deviation of the start velocity decays
   by a factor 7/8 per segment), so it is a valid trajectory of the motion primitives.
2. A drone is **touched** if it is held (a delay), if one of its remaining windows is
   in progress at :math:`t_0` and not *resumable* (below), or if its continued
   trajectory leaves its speed or acceleration limits or meets one of its own clauses
   (workspace, obstacles including the new ones, home) with less than the threshold
   :math:`\zeta`. The tasks of no flying drone (a lost drone's, new ones) are
   **orphans**: they go to the touched drones, or else to one more drone (one not
   resuming a task), tried in the order in which the drones finish their old tasks.

   A task in progress is **resumed** when the caller measured that its flown part
   satisfies it so far with robustness at least ζ (``begun``): an untouched drone's
   window is cut to :math:`[t_0, t^{end}]` and the remaining scene asks only for the
   rest of the task (:func:`remainder_task`: the dwell left in the pylon box; the rest
   of the sweep from the measured span coordinate, ending where and when the window
   does), so the flown part and the rest together satisfy the task's clause. A touched
   drone, or one not measured, does the whole task again.
3. The touched drones' tasks and the orphans are re-allocated among the touched drones
   only (:func:`stlmission.replanning.remaining.allocate_remaining`) and refined from a
   fresh initial guess (one NLP with only these drones); every other drone is **kept**
   on its continued trajectory, with its old windows and return, as a fixed trajectory
   of that NLP (:attr:`stlmission.refinement.RefineProblem.fixed`): the NLP's separation
   terms keep the re-planned drones away from it. A kept drone the re-planned ones
   still come too close to (one no re-planned trajectory can avoid) joins the NLP once.
4. The plan of all drones is certified by the exact robustness of the remaining formula
   with the allocation fixed into it (:func:`stlmission.spec.fixed_spec`: the new and
   old windows, each drone's return home), separation to the kept drones included, and
   records its clause labels. The caller (:func:`stlmission.replanning.solve.replan`)
   adopts it if it reaches :math:`\zeta`, and otherwise solves the whole remaining
   problem as before.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Collection, Mapping
from typing import Any, TypeVar

import numpy as np

from stlmission.kernel.errors import InfeasibleError, UnsatisfiedError
from stlmission.maths.dynamics import Grid, Waypoints, velocities_from_positions
from stlmission.model.events import DroneState, Event
from stlmission.model.labels import TaskWindow
from stlmission.model.mission import Drone
from stlmission.model.plan import DronePlan, Plan, SolverStats
from stlmission.model.scene import BladeScanTask, PylonTask, Scene
from stlmission.replanning.remaining import (
    RemainingAllocation,
    RouteCache,
    allocate_remaining,
    remaining_segments,
)
from stlmission.replanning.tail import certificate
from stlmission.spec import build_spec, evaluate_clauses, trace_of

#: Tolerance of "the same time" between windows and the event time (s).
TIME_TOLERANCE_S = 1e-6
#: How many drones are tried, one at a time, to take the orphan tasks.
MAX_TAKERS = 2


def continued(old: Waypoints, state: DroneState, t0: float, segments: int) -> Waypoints:
    r"""The old trajectory ``old`` from ``t0`` on ``segments`` segments, from ``state``.

    Waypoint :math:`k \ge 1` is the old trajectory's position at :math:`t_0 + kT` (its
    own waypoint when :math:`t_0` is on its grid); waypoint 0 is the measured position
    and velocity, and the later velocities follow from the dynamics.
    """
    T = old.segment_time_s
    times = t0 + T * np.arange(segments + 1, dtype=float)
    positions = old.evaluate(times).p.copy()
    positions[0] = np.asarray(state.position_m, dtype=float)
    v0 = np.asarray(state.velocity_mps, dtype=float)
    return Waypoints(T, t0, positions, velocities_from_positions(positions, v0, T))


def within_limits(waypoints: Waypoints, drone: Drone) -> bool:
    """Whether ``waypoints`` keeps the drone's speed and acceleration limits (exactly)."""
    vmax, amax = drone.limits.velocity, drone.limits.acceleration
    return bool(
        np.all(waypoints.peak_abs_velocity() <= vmax * (1 + 1e-9))
        and np.all(waypoints.peak_abs_acceleration() <= amax * (1 + 1e-9))
    )


def restricted_scene(scene: Scene, drones: Collection[str], tasks: Collection[str]) -> Scene:
    """``scene`` with only ``drones`` flying and only ``tasks`` to do."""
    mission = scene.mission
    fleet = tuple(d for d in mission.fleet if d.name in drones)
    return dataclasses.replace(
        scene,
        mission=dataclasses.replace(mission, fleet=fleet),
        pylons=tuple(p for p in scene.pylons if p.name in tasks),
        scans=tuple(s for s in scene.scans if s.name in tasks),
    )


def _own_clause_minimum(
    scene: Scene, t0: float, trajectories: Mapping[str, Waypoints], grid: Grid
) -> dict[str, float]:
    """Per drone, the least robustness of its own clauses (not separation, not tasks)."""
    if not trajectories:
        return {}
    spec = build_spec(restricted_scene(scene, trajectories, ()), t0, grid=grid)
    own = tuple(c for c in spec.clauses if c.drone in trajectories and c.kind != "separation")
    trace = trace_of(dict(trajectories), grid.period_s)
    worst = dict.fromkeys(trajectories, np.inf)
    for value in evaluate_clauses(dataclasses.replace(spec, clauses=own), trace):
        name = value.clause.drone
        assert name is not None
        worst[name] = min(worst[name], value.robustness)
    return worst


@dataclasses.dataclass(frozen=True)
class Touched:
    """What the event touches (module docs, step 2)."""

    continued: Mapping[str, Waypoints]
    windows: Mapping[str, tuple[TaskWindow, ...]]
    touched: tuple[str, ...]
    orphans: tuple[str, ...]
    why: Mapping[str, str]
    #: Task → its old window, in progress at t0, that its untouched drone resumes.
    resumed: Mapping[str, TaskWindow] = dataclasses.field(default_factory=dict)
    #: Every drone's old windows, those in progress uncut.
    full: Mapping[str, tuple[TaskWindow, ...]] = dataclasses.field(default_factory=dict)

    def moving(self, drones: Collection[str]) -> Touched:
        """As seen when ``drones`` are re-planned: they do their tasks in progress again
        in full (a re-allocated drone's rest of a task could not stay pinned to its
        window)."""
        windows = {n: self.full[n] if n in drones else ws for n, ws in self.windows.items()}
        resumed = {t: w for t, w in self.resumed.items() if w.drone not in drones}
        return dataclasses.replace(self, windows=windows, resumed=resumed)


def resumable(scene: Scene, window: TaskWindow, t0: float, begun: Collection[str]) -> bool:
    """Whether ``window``, in progress at ``t0``, can be resumed from there: its flown part
    satisfies its task so far (``begun``, as the caller measured it), it ends after
    ``t0``, and its task is a pylon visit or a scan with a path (whose span window the
    plan artefact carries)."""
    if window.task not in begun or window.end_s <= t0 + TIME_TOLERANCE_S:
        return False
    task = _tasks(scene).get(window.task)
    if isinstance(task, BladeScanTask):
        return bool(task.path_m) and task.span_start_m is not None
    return task is not None


_Task = TypeVar("_Task", "PylonTask", "BladeScanTask")


def _tasks(scene: Scene) -> dict[str, PylonTask | BladeScanTask]:
    """The scene's tasks by name."""
    out: dict[str, PylonTask | BladeScanTask] = {p.name: p for p in scene.pylons}
    return out | {s.name: s for s in scene.scans}


def remainder_task(
    task: PylonTask | BladeScanTask, window: TaskWindow, state: DroneState, t0: float
) -> PylonTask | BladeScanTask:
    r"""The rest from ``t0`` of ``task``, in progress in ``window`` (started before
    ``t0``) and satisfied on its flown part so far, as a task of the same name.

    A pylon visit keeps its box for the dwell left, :math:`t^{end} - t_0`. A scan keeps
    its path, tube, speed limit and end condition (the span end reached at the window's
    end) for the dwell left, and starts where the drone is: its span window begins at
    the measured span coordinate :math:`\sigma(p_0)` plus the tolerance (a forward
    sweep; minus it, reversed), clipped to the window, so the start condition holds at
    :math:`t_0` with that margin. Done by the same drone in ``[t0, t^{end}]``, the rest
    and the flown part together satisfy the task's clause on its window: the □ parts
    join, the start condition held at the window's start, the end condition is the
    rest's.
    """
    left = window.end_s - t0
    if not isinstance(task, BladeScanTask):
        return dataclasses.replace(task, dwell_s=left)
    path = task.path()
    s0, s1 = task.span_window()
    at = float(np.dot(np.asarray(state.position_m) - np.asarray(path.origin), path.direction))
    if window.reversed:
        return dataclasses.replace(
            task, dwell_s=left, span_end_m=min(s1, max(s0, at - task.tolerance_m))
        )
    return dataclasses.replace(
        task, dwell_s=left, span_start_m=max(s0, min(s1, at + task.tolerance_m))
    )


def resumed_scene(scene: Scene, found: Touched, event: Event) -> Scene:
    """``scene`` with every task an untouched drone resumes (:attr:`Touched.resumed`)
    replaced by its :func:`remainder_task`."""
    t0 = event.time_s
    tasks = _tasks(scene)
    rest = {
        task: remainder_task(tasks[task], w, event.states[w.drone], t0)
        for task, w in found.resumed.items()
    }
    if not rest:
        return scene
    pylons = tuple(_same_kind(rest.get(p.name, p), p) for p in scene.pylons)
    scans = tuple(_same_kind(rest.get(s.name, s), s) for s in scene.scans)
    return dataclasses.replace(scene, pylons=pylons, scans=scans)


def _same_kind(new: Any, old: _Task) -> _Task:
    """``new``, a task of the same class as ``old``."""
    assert type(new) is type(old)
    out: _Task = new
    return out


def touched_by(
    plan: Plan, event: Event, scene: Scene, grid: Grid, begun: Collection[str] = ()
) -> Touched:
    """The continued trajectories (on ``grid``), old windows, touched drones and orphan
    tasks.

    A window in progress at :math:`t_0` that is :func:`resumable` (``begun``: the tasks
    whose flown part satisfies them so far) does not touch its drone: its window is
    cut to ``[t0, end]`` and the task is resumed (:func:`resumed_scene`). If the drone
    is touched anyway, it does the whole task again.
    """
    t0 = event.time_s
    segments = remaining_segments(scene.mission.horizon_s, t0, grid)
    tasks = set(scene.task_names)
    flying = [d.name for d in scene.mission.fleet]
    why: dict[str, str] = {name: "held" for name in flying if name in event.delays}
    windows: dict[str, tuple[TaskWindow, ...]] = {}
    full: dict[str, tuple[TaskWindow, ...]] = {}
    resumed: dict[str, TaskWindow] = {}
    for name in flying:
        mine = sorted(
            (w for w in plan.windows if w.drone == name and w.task in tasks),
            key=lambda w: w.start_s,
        )
        windows[name] = full[name] = tuple(mine)
        early = [w for w in mine if w.start_s < t0 - TIME_TOLERANCE_S]
        if not early or name in why:
            continue
        if all(resumable(scene, w, t0, begun) for w in early):
            resumed.update({w.task: w for w in early})
            windows[name] = tuple(
                dataclasses.replace(w, start_s=t0) if w in early else w for w in mine
            )
        else:
            why[name] = "a task in progress"
    trajectories = {
        name: continued(plan.drone(name).waypoints, event.states[name], t0, segments)
        for name in flying
        if name not in why
    }
    for name, w in trajectories.items():
        if not within_limits(w, scene.mission.drone(name)):
            why[name] = "its old trajectory leaves its limits from this state"
    zeta = scene.mission.robustness_threshold
    candidates = {n: w for n, w in trajectories.items() if n not in why}
    for name, value in _own_clause_minimum(scene, t0, candidates, grid).items():
        if value < zeta:
            why[name] = f"its old trajectory meets its own clauses at {value:.3g} < {zeta:g}"
    planned = {w.task for ws in windows.values() for w in ws}
    orphans = tuple(sorted(tasks - planned))
    touched = tuple(n for n in flying if n in why)
    for name in touched:  # a re-planned drone does its tasks in progress again in full
        windows[name] = full[name]
    resumed = {task: w for task, w in resumed.items() if w.drone not in why}
    return Touched(trajectories, windows, touched, orphans, why, resumed, full)


def _takers(found: Touched) -> list[tuple[str, ...]]:
    """The sets of drones to re-plan, in the order to try (module docs, step 2)."""
    untouched = [n for n in found.windows if n not in found.touched]
    if not untouched:
        return []  # every drone is touched: nothing is local
    if not found.orphans:
        return [found.touched] if found.touched else [()]
    ends = {n: max((w.end_s for w in found.windows[n]), default=0.0) for n in untouched}
    order = sorted(untouched, key=lambda n: (ends[n], n))[:MAX_TAKERS]
    sets = [found.touched] if found.touched else []
    sets += [tuple(n for n in found.windows if n in found.touched or n == extra) for extra in order]
    return [s for s in sets if len(s) < len(found.windows)]


@dataclasses.dataclass(frozen=True, eq=False)
class LocalReplan:
    """A local replan: the plan, the re-allocation of the re-planned drones (``None``
    if every drone kept its old plan) and which drones were fixed, with why the others
    were not."""

    plan: Plan
    allocation: RemainingAllocation | None
    windows: Mapping[str, tuple[TaskWindow, ...]]
    fixed: tuple[str, ...]
    why: Mapping[str, str]
    #: The tasks in progress asked only for their rest (:func:`remainder_task`).
    resumed: tuple[str, ...] = ()


def separation_conflicts(
    scene: Scene,
    t0: float,
    trajectories: Mapping[str, Waypoints],
    fixed: Collection[str],
    grid: Grid,
) -> set[str]:
    """The ``fixed`` drones that come closer than separation + ζ to a drone that is not."""
    spec = build_spec(scene, t0, grid=grid)
    pairs = []
    for c in spec.clauses:
        if c.kind != "separation":
            continue
        names: set[str] = set()
        for node in c.formula.subformulas():
            of = getattr(node, "drones", None)
            if callable(of):
                names |= set(of())
        if len(names & set(fixed)) == 1:
            pairs.append((c, names & set(fixed)))
    if not pairs:
        return set()
    trace = trace_of(dict(trajectories), grid.period_s)
    spec = dataclasses.replace(spec, clauses=tuple(c for c, _ in pairs))
    zeta = scene.mission.robustness_threshold
    out: set[str] = set()
    for value, (_, names) in zip(evaluate_clauses(spec, trace), pairs):
        if value.robustness < zeta:
            out |= names
    return out


@dataclasses.dataclass(frozen=True)
class Joined:
    """Drones refined with their old windows, from their continued trajectories: the
    kept drones that came too close to a re-planned one."""

    windows: Mapping[str, tuple[TaskWindow, ...]]
    guesses: Mapping[str, Waypoints]


@dataclasses.dataclass(frozen=True)
class Kept:
    """The drones kept on their continued trajectories, with their old windows and the
    time from which each rests at home: fixed in the NLP
    (:attr:`stlmission.refinement.RefineProblem.fixed`), which keeps the re-planned drones
    separated from them."""

    windows: Mapping[str, tuple[TaskWindow, ...]]
    trajectories: Mapping[str, Waypoints]
    returns: Mapping[str, float]


def local_replan(
    plan: Plan,
    event: Event,
    scene: Scene,
    grid: Grid,
    refine_one: Any,
    progress: Any = None,
    begun: Collection[str] = (),
    routes: RouteCache | None = None,
) -> LocalReplan | None:
    """Re-plan only the drones the event touches (module docs); ``None`` if their
    tasks cannot be re-allocated among them (then the caller solves the whole).

    ``refine_one(scene, sub_scene, allocation, joined, kept)`` refines the re-allocated
    drones of ``sub_scene`` together with the :class:`Joined` ones, the :class:`Kept`
    ones fixed, and returns ``(plan, initial guesses)``: the plan of every drone of
    ``scene`` (``scene`` with the resumed tasks, :func:`resumed_scene`), certified on
    its whole remaining formula, or raises
    :class:`~stlmission.kernel.errors.InfeasibleError`. The NLP keeps the re-planned drones
    away from the kept ones; a kept drone still closer than separation + ζ to a
    re-planned one (one it cannot avoid: e.g. it passes a held drone during the hold,
    whose waypoints are fixed, or crosses a re-planned task's box in its window) joins
    them, once.
    """
    mission = scene.mission
    t0 = event.time_s
    every = touched_by(plan, event, scene, grid, begun)
    base = scene
    zeta = mission.robustness_threshold

    def attempt(moving: tuple[str, ...], allocation: Any, joined: set[str]) -> Any:
        """The combined plan with ``moving`` re-allocated, ``joined`` refined on their
        old windows and the rest kept; ``None`` if refine finds no initial guess."""
        fixed = tuple(n for n in found.windows if n not in moving and n not in joined)
        kept = Kept(
            {n: found.windows[n] for n in fixed},
            {n: found.continued[n] for n in fixed},
            {n: home_time(found.continued[n], mission.drone(n).home_m) for n in fixed},
        )
        if not moving:
            combined = kept_plan(scene, t0, kept, grid)
        else:
            part = Joined(
                {n: found.windows[n] for n in joined}, {n: found.continued[n] for n in joined}
            )
            tasks = set(found.orphans) | {
                w.task for n in (*moving, *joined) for w in found.windows[n]
            }
            sub = restricted_scene(scene, (*moving, *joined), tasks)
            try:
                combined, _ = refine_one(scene, sub, allocation, part, kept)
            except (InfeasibleError, UnsatisfiedError):  # no guess: not this way
                return None
        windows = {n: tuple(w for w in combined.windows if w.drone == n) for n in found.windows}
        trajectories = {d.name: d.waypoints for d in combined.drones}
        return combined, windows, fixed, trajectories

    for moving in _takers(every):
        found = every.moving(moving)
        scene = resumed_scene(base, found, event)
        allocation = None
        if moving:
            tasks = set(found.orphans) | {w.task for n in moving for w in found.windows[n]}
            sub = restricted_scene(scene, moving, tasks)
            allocation = allocate_remaining(sub, event, grid, plan.windows, routes, True)
            if allocation.impossible:
                continue
        joined: set[str] = set()
        tried = attempt(moving, allocation, joined)
        if tried is None:
            continue
        if tried[0].robustness < zeta and moving:
            joined = separation_conflicts(scene, t0, tried[3], tried[2], grid)
            if joined:
                tried = attempt(moving, allocation, joined) or tried
        combined, windows, fixed, _ = tried
        if progress:
            again = ", ".join((*moving, *sorted(joined))) or "no drone"
            progress(f"replan: re-planning {again}; kept {', '.join(fixed) or 'none'}")
        return LocalReplan(
            combined, allocation, windows, fixed, found.why, tuple(sorted(found.resumed))
        )
    return None


def kept_plan(scene: Scene, t0: float, kept: Kept, grid: Grid) -> Plan:
    """The plan of every drone kept on its continued trajectory, certified by the exact
    robustness of the remaining formula of ``scene`` from ``t0`` with the old windows
    and returns fixed into it (:func:`stlmission.spec.fixed_spec`)."""
    mission = scene.mission
    dt = grid.period_s
    zeta = mission.robustness_threshold
    windows = tuple(w for d in mission.fleet for w in kept.windows[d.name])
    spec, found, reason = certificate(scene, windows, kept.returns, t0, grid, kept.trajectories)
    drones = tuple(DronePlan(d.name, d.limits, kept.trajectories[d.name]) for d in mission.fleet)
    return Plan(
        scene=scene,
        mode="fixed",
        formula=spec.formula.to_text(),
        regions=spec.environment,
        windows=windows,
        drones=drones,
        sample_period_s=dt,
        robustness=found.continuous,
        sampled_robustness=found.sampled,
        threshold=zeta,
        initial_robustness=found.continuous,
        smooth_robustness=None,
        solver=SolverStats("none", "old plan kept", True, 0, None),
        reason=reason,
        timings={},
        clauses=spec.labels(),
    )


def home_time(waypoints: Waypoints, home: tuple[float, float, float]) -> float:
    """The first waypoint time from which ``waypoints`` rests at ``home`` to the end
    (its end time if it never does)."""
    at_home = np.all(np.abs(waypoints.positions - np.asarray(home)) < 1e-6, axis=1) & np.all(
        np.abs(waypoints.velocities) < 1e-6, axis=1
    )
    away = np.flatnonzero(~at_home)
    if not len(away):
        return waypoints.start_time_s
    if int(away[-1]) == waypoints.segments:
        return waypoints.end_time_s
    return waypoints.start_time_s + (int(away[-1]) + 1) * waypoints.segment_time_s
