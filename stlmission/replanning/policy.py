r"""A replan that is not adopted below ζ without trying harder, and never silently.

:func:`stlmission.replanning.replan` returns its plan whatever its certified robustness
:math:`\rho`. :func:`assured_replan` accepts it only if :math:`\rho \ge \zeta` (the
mission's ``robustness_threshold``); otherwise it retries, in this order, with what
helps most often and costs least:

1. **more iterations**: ``max_iterations`` times :attr:`RetryPolicy.iteration_factor`,
   two more refinement rounds and twice the prune distance (more obstacle and
   separation terms from the first round);
2. **re-allocation**: the tours built afresh instead of keeping the old plan's order;
3. **relaxed windows**: every flight time of the remaining schedule multiplied by each
   factor of :attr:`RetryPolicy.stretches` in turn, which moves the task windows later
   within the slack before the deadline (skipped when it would end after it);
4. **one task dropped**: the remaining task of lowest weight (``weights`` in the
   mission, default 1; ties go to the task whose clause is worst in the best plan so
   far, then by name), named as impossible with the reason.

No retry is made when the first attempt's robustness is already what its start state
allows: the minimum, at the start, of the "always" clauses (workspace, obstacles,
separation), since every attempt starts from the same measured state (a drone that
braked to rest 3 cm from a new box cannot do better than 3 cm).

The first attempt that reaches ζ is adopted. If none does, the one with the highest
:math:`\rho` is adopted and a :class:`ReplanWarning` names the worst clause of that
plan and its shortfall :math:`\zeta - \rho_{clause}` in metres. Every attempt is
recorded (label, robustness, wall time) in the plan's ``replan`` section.
"""

from __future__ import annotations

import contextlib
import dataclasses
import time
from collections.abc import Callable, Collection, Iterator
from dataclasses import dataclass
from typing import Any

from stlmission.kernel.errors import StlMissionError
from stlmission.maths.dynamics import Grid
from stlmission.maths.stl import Always, robustness_signal
from stlmission.model.events import Event

# The records are part of plan.json's ``replan`` section, so they live with the Plan.
from stlmission.model.plan import Plan, ReplanAttempt, ReplanWarning
from stlmission.replanning.settings import ReplanSettings
from stlmission.replanning.solve import ReplanResult, replan
from stlmission.spec import build_spec, evaluate_clauses, plan_spec, plan_trace

Progress = Callable[[str], None]


@dataclass(frozen=True)
class RetryPolicy:
    """How hard :func:`assured_replan` tries before adopting a plan below ζ.

    Parameters
    ----------
    iteration_factor
        The retries' IPOPT iteration limit, as a multiple of the first attempt's.
    stretches
        Factors (> 1) on the remaining schedule's flight times, tried in order.
    drop_task
        Whether the last resort drops the lowest-weight remaining task.
    """

    iteration_factor: int = 3
    stretches: tuple[float, ...] = (1.15, 1.3)
    drop_task: bool = True

    def __post_init__(self) -> None:
        if self.iteration_factor < 1:
            raise ValueError("Expected iteration_factor >= 1.")
        if any(not s > 1.0 for s in self.stretches):
            raise ValueError("Expected every stretch > 1.")


@dataclass(frozen=True, eq=False)
class AssuredReplan:
    """The adopted replan (its ``section`` carries ``attempts`` and ``warning``)."""

    result: ReplanResult
    attempts: tuple[ReplanAttempt, ...]
    warning: ReplanWarning | None


def start_bound(result: ReplanResult, grid: Grid) -> float:
    """The least robustness, at the replan's start, of its "always" clauses (workspace,
    obstacles, separation): no plan from the same start state can exceed it."""
    plan = result.plan
    spec = build_spec(plan.scene, result.section.start_time_s, grid=grid)
    trace = plan_trace(plan)
    bound = float("inf")
    for c in spec.clauses:
        f = c.formula
        always = isinstance(f, Always) and f.interval.lo == 0.0
        if always and c.kind in ("workspace", "obstacles", "separation"):
            assert isinstance(f, Always)
            child = robustness_signal(f.child, trace, spec.environment)
            bound = min(bound, float(child[0]))
    return bound


def _warning(result: ReplanResult, limited_by_start: bool, grid: Grid) -> ReplanWarning:

    plan = result.plan
    t0 = result.section.start_time_s
    values = evaluate_clauses(plan_spec(plan, grid), plan_trace(plan))  # as certified
    worst = min(values, key=lambda v: v.robustness)
    return ReplanWarning(
        time_s=t0,
        robustness_m=plan.robustness,
        threshold_m=plan.threshold,
        clause=worst.clause.name,
        drone=worst.clause.drone,
        clause_robustness_m=worst.robustness,
        shortfall_m=plan.threshold - min(worst.robustness, plan.robustness),
        limited_by_start=limited_by_start,
    )


def _task_to_drop(result: ReplanResult, grid: Grid) -> str | None:
    """The remaining task of lowest weight; ties: worst clause, then name."""
    plan = result.plan
    tasks = list(result.section.remaining_tasks)
    if not tasks:
        return None
    values = evaluate_clauses(plan_spec(plan, grid), plan_trace(plan))  # as certified
    clause = {v.clause.name: v.robustness for v in values}
    weights = plan.scene.mission.weights
    return min(tasks, key=lambda t: (weights.get(t, 1.0), clause.get(t, 0.0), t))


#: Called with (event, settings, begun) as :func:`assured_replan` starts.
ReplanObserver = Callable[[Event, ReplanSettings | None, tuple[str, ...]], None]
_observers: list[ReplanObserver] = []


@contextlib.contextmanager
def observe_replans(observer: ReplanObserver) -> Iterator[None]:
    """Call ``observer(event, settings, begun)`` whenever :func:`assured_replan` starts
    inside the block, with its arguments as given: what a benchmark replays a
    simulation's replan from. An exception the observer raises reaches the caller of
    :func:`assured_replan` (a simulation stops there)."""
    _observers.append(observer)
    try:
        yield
    finally:
        _observers.remove(observer)


def assured_replan(
    plan: Plan,
    event: Event,
    settings: ReplanSettings | None = None,
    policy: RetryPolicy | None = None,
    progress: Progress | None = None,
    source: str = "<event>",
    begun: Collection[str] = (),
) -> AssuredReplan:
    """Replan, retrying below ζ, and warn if the adopted plan is still below (module docs).

    ``begun`` names the tasks in progress whose flown part satisfies them so far, at ζ
    (:func:`stlmission.replanning.replan`).

    Raises
    ------
    EventError, InfeasibleError
        As :func:`stlmission.replanning.replan`, from the first attempt only (a failed retry
        is recorded and the next one tried).
    """
    for observer in tuple(_observers):
        observer(event, settings, tuple(begun))
    settings = settings or ReplanSettings()
    policy = policy or RetryPolicy()
    threshold = plan.scene.mission.robustness_threshold
    grid = plan.scene.mission.solver.grid  # followed to the spec of every check below
    attempts: list[ReplanAttempt] = []
    results: list[ReplanResult] = []

    def attempt(label: str, using: ReplanSettings, first: bool = False, **options: Any) -> bool:
        began = time.perf_counter()
        try:
            result = replan(plan, event, using, progress, source, begun=begun, **options)
        except StlMissionError as exc:
            if first:
                raise
            attempts.append(ReplanAttempt(label, None, time.perf_counter() - began, str(exc)))
            return False
        wall = time.perf_counter() - began
        attempts.append(ReplanAttempt(label, result.plan.robustness, wall))
        results.append(result)
        if progress:
            progress(f"  replan attempt '{label}': robustness {result.plan.robustness:.4g}")
        return result.plan.robustness >= threshold

    more = dataclasses.replace(
        settings,
        max_iterations=settings.max_iterations * policy.iteration_factor,
        max_rounds=settings.max_rounds + 2,
        prune_fraction=2.0 * settings.prune_fraction,
    )
    # The retries re-plan every drone: the first attempt's local replan (the drones the
    # event does not touch kept on the old plan) may be what held it back.
    ladder: list[tuple[str, dict[str, Any]]] = [
        ("more iterations", {"local": False}),
        ("re-allocated", {"reallocate": True, "local": False}),
    ]
    ladder += [
        (f"windows relaxed x{s:g}", {"stretch": s, "local": False}) for s in policy.stretches
    ]
    reached = attempt("as set", settings, first=True)
    stuck = not reached and results[0].plan.robustness >= start_bound(results[0], grid) - 1e-6
    for label, options in ladder:
        if reached or stuck:
            break
        reached = attempt(label, more, **options)
    if not reached and not stuck and policy.drop_task:
        best = max(results, key=lambda r: r.plan.robustness)
        task = _task_to_drop(best, grid)
        if task is not None:
            weight = plan.scene.mission.weights.get(task, 1.0)
            reason = (
                f"dropped to reach the threshold: lowest-weight task (weight {weight:g}); "
                f"with it the best replan reached robustness {best.plan.robustness:.4g} m "
                f"< {threshold:g} m"
            )
            reached = attempt(f"without {task}", more, drop={task: reason}, local=False)
    chosen = results[-1] if reached else max(results, key=lambda r: r.plan.robustness)
    warning = None if reached else _warning(chosen, stuck, grid)
    section = dataclasses.replace(chosen.section, attempts=tuple(attempts), warning=warning)
    walls = {f"replan_attempt_{i}_s": a.wall_s for i, a in enumerate(attempts, start=1)}
    plan_out = dataclasses.replace(chosen.plan, timings={**chosen.plan.timings, **walls})
    chosen = dataclasses.replace(chosen, plan=plan_out, section=section)
    return AssuredReplan(chosen, tuple(attempts), warning)
