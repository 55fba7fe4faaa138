r"""Trajectory refinement: maximise STL robustness over motion primitives (seed problem (3)).

Decision variables are every drone's waypoints :math:`p_k, v_k` every ``segment_time_s``
(:mod:`stlmission.maths.dynamics`); the robustness is evaluated on samples every
``sample_period_s`` that are *linear* in the waypoints, so every predicate is a cheap
expression of the variables.

Fixed-allocation mode (the default)
-----------------------------------
The allocation fixes which drone does which task and when, so the ◇ and ∨ of the
mission formula collapse to known drones and windows and the formula becomes a
conjunction of □ clauses, i.e. a *minimum* over (clause, sample) terms. Instead of
smoothing that minimum (whose log-sum-exp bias grows with log(n)/k over thousands of
samples), we maximise it exactly in epigraph form:

.. math::

    \max_{p, v, r} \; r - \mu R(p, v) \quad \text{s.t.} \quad
        r \le \rho_i(p, v) \;\; \forall \text{ terms } i, \quad
        \text{dynamics and limits (linear, exact)},

where :math:`R` is a small acceleration-effort regulariser that makes the optimum
unique. Every term is exact: the only maxima left are ``out_box`` (outside across one of
six faces), where each (sample, obstacle) term keeps the face its reference sample is
furthest out on — a linear constraint implying the exact one, as fixing the binaries of
a big-M MILP would — and user clauses, which are unfolded through their ∧ and □ and use
the *sound* smooth under-approximation of :mod:`stlmission.maths.stl.smooth` only for what
remains (∨, ◇, ¬, U). Hence the optimum's :math:`r` is a lower bound of the exact
robustness of the fixed formula, itself a lower bound of the full formula's (◇/∨ only
take maxima). The threshold ζ is not a constraint: the NLP stays feasible, and a plan
below ζ is still produced and reported as such.

Obstacle and separation terms far from the initial guess (separation terms beyond two
separations) are left out of the NLP (pruning; every workspace wall is kept, see
:class:`.nlp._FixedNLP`), then checked exactly on the solution's fine grid; terms that
turned out active are added, obstacle faces and tube windows are re-selected from the
solution, and the NLP is re-solved, warm-started from the previous primal-dual
solution, while terms are missing (the
solution violates them) or, as long as r still rises, a changed face or window held the
solution back. Only a face whose row was tight counts
(:func:`.safety._tight_face_changes`): re-selecting the faces of inactive rows leaves
the solution a KKT point of the new NLP (``docs/decisions/refine-nlp-build.md``). Faces
and windows are parameters of the NLP, so the IPOPT solver is built again only when terms
are added (and then differentiates the new rows only, see :meth:`.nlp._FixedNLP._build`).

Module layout: :mod:`.problem` (settings and problem), :mod:`.model` (SX layer, sampling
matrices), :mod:`.nlp` (transcription and clauses), :mod:`.primitive` (the waypoint
dynamics rows and the effort), :mod:`.tubes` (scan tube rows), :mod:`.safety` (pruned
safety terms), :mod:`.groups` (the append-only row groups, each differentiated once, and
the solver's derivative functions over them), :mod:`.ipopt` (solver options, derivative
functions and callback); this module drives the rounds and certifies the result.
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from stlmission.camera.photos import plan_photos
from stlmission.camera.planning import plan_headings
from stlmission.kernel.progress import finished
from stlmission.maths.dynamics import Waypoints, rate_times, sampling_matrices
from stlmission.model.endurance import airborne
from stlmission.model.labels import ClauseKind, TaskWindow
from stlmission.model.plan import DronePlan, Plan, SolverStats
from stlmission.refinement.nlp import _FixedNLP
from stlmission.refinement.problem import Progress, RefineProblem, RefineSettings, StartState
from stlmission.refinement.safety import (
    _active_terms,
    _tight_face_changes,
    _widen,
    default_prune_distance,
    separation_prune_distance,
)
from stlmission.spec import ClauseCertificate, certify, fixed_spec, with_pointing

__all__ = [
    "Progress",
    "RefineProblem",
    "RefineSettings",
    "StartState",
    "default_prune_distance",
    "problem_from_allocation",
    "refine",
    "sampling_matrices",
    "with_overruns",
]


def refine(
    problem: RefineProblem,
    settings: RefineSettings | None = None,
    progress: Progress | None = None,
) -> Plan:
    """Optimise the trajectories of ``problem`` and certify them on the full formula.

    Returns a :class:`~stlmission.model.plan.Plan` whether or not it passes; its
    ``satisfied``/``within_margin`` flags and ``reason`` say how it fares.
    """
    settings = settings or RefineSettings.from_mission(problem.scene.mission)
    started = time.perf_counter()
    scene = problem.scene
    mission = scene.mission
    spec = fixed_spec(scene, problem.windows, problem.home_from_s, problem.start_time_s)
    dt = mission.solver.grid.period_s
    guesses = dict(problem.guesses)
    fixed = dict(problem.fixed)
    initial = certify(spec, {**guesses, **fixed}, dt).continuous
    built = time.perf_counter()
    nlp = _FixedNLP(problem, settings, progress, spec)
    prune = settings.prune_distance_m or default_prune_distance(scene)
    coarse = nlp.sample_positions({**guesses, **fixed})
    obstacle, separation = _active_terms(
        coarse,
        scene,
        nlp.separations,
        prune,
        nlp.fine_ratio,
        fixed,
        separation_prune_distance(scene, prune),
    )
    nlp.select_faces(obstacle, nlp.fine_positions(guesses))
    nlp.add_separation_terms(separation)
    build_s = time.perf_counter() - built
    current, r_value = guesses, min(initial, 0.0)
    solver_stats: SolverStats | None = None
    total_iterations = 0
    previous_r = -np.inf
    if settings.time_limit_s is not None:
        nlp.deadline = started + settings.time_limit_s
    for round_index in range(settings.max_rounds):
        if round_index > 0 and nlp.out_of_time():
            break
        nlp.set_initial(current, r_value)
        if progress:
            progress(
                f"refine round {round_index + 1}: {len(nlp.obstacle_faces)} obstacle, "
                f"{len(nlp.separation_terms)} separation and {len(nlp.workspace_terms)} "
                "workspace terms"
            )
        current, solver_stats, r_value = nlp.solve()
        total_iterations += solver_stats.iterations
        # The whole fine grid: what the NLP left out, and what dips between samples.
        fine = nlp.fine_positions({**current, **fixed})
        samples = {name: fine[name][:: nlp.fine_ratio] for name in current}
        missing_obstacle, missing_separation = _missing_terms(nlp, fine, fixed, r_value)
        before = dict(nlp.obstacle_faces)
        nlp.select_faces(nlp.obstacle_terms | missing_obstacle, fine)
        # Only a changed face or window that held the solution back can raise r: the
        # solution stays a KKT point of the NLP when the changed rows are all inactive.
        tight = _tight_face_changes(before, nlp.obstacle_faces, fine, scene, r_value)
        tight += nlp.recentre_tubes(samples)
        # Another round only if terms were missing, or new faces may still raise r.
        stalled = r_value <= previous_r + 1e-6
        if not missing_obstacle and not missing_separation and (not tight or stalled):
            break
        previous_r = r_value
        nlp.add_separation_terms(missing_separation)
    finished(progress, "refine")
    assert solver_stats is not None
    solver_stats = SolverStats(
        solver_stats.name,
        solver_stats.status,
        solver_stats.success,
        total_iterations,
        solver_stats.objective,
    )
    current = {**current, **fixed}
    spec, headings, photos, timings = _camera(problem, spec, current, {"build_s": build_s})
    certificate = certify(spec, current, dt, headings, scene, problem.windows)
    robustness = certificate.continuous
    reason = certificate.shortfall(mission.robustness_threshold)
    reason = with_overruns(reason, scene, certificate.clauses, current)
    timed_out = nlp.out_of_time()
    passed = solver_stats.success and reason is None and not timed_out
    if timed_out:
        reason = f"the time limit of {settings.time_limit_s:g} s ran out; this is the " + (
            f"solver's iterate at that time ({solver_stats.status})"
        )
    elif not solver_stats.success:
        reason = f"IPOPT did not converge ({solver_stats.status})" + (
            f"; {reason}" if reason else ""
        )
    drones = tuple(
        DronePlan(d.name, d.limits, current[d.name], headings.get(d.name))
        for d in mission.fleet
        if d.name in current
    )
    return Plan(
        scene=scene,
        mode="fixed",
        formula=spec.formula.to_text(),
        regions=spec.environment,
        windows=problem.windows,
        drones=drones,
        sample_period_s=dt,
        robustness=robustness,
        sampled_robustness=certificate.sampled,
        threshold=mission.robustness_threshold,
        initial_robustness=initial,
        smooth_robustness=r_value,
        solver=solver_stats,
        reason=None if passed else reason,
        timings={**timings, "total_s": time.perf_counter() - started},
        clauses=spec.labels(),
        photos=photos,
    )


def _missing_terms(
    nlp: _FixedNLP,
    fine: Mapping[str, np.ndarray],
    fixed: Mapping[str, Waypoints],
    r_value: float,
) -> tuple[set[Any], set[Any]]:
    """Obstacle and separation terms the NLP lacks that the solution (its ``fine`` grid)
    brings below r, widened to their neighbours (the solution moves between rounds).

    Between samples a term may dip a little below r; only the ones that dip by more
    than a tenth of the margin count, so rounds do not chase round-off.
    """
    scene = nlp.problem.scene
    below = r_value - max(1e-6, 0.1 * abs(r_value))
    obstacle, separation = _active_terms(fine, scene, nlp.separations, below, 1, fixed)
    n_fine, width = len(nlp.fine_times), nlp.fine_ratio
    return (
        _widen(obstacle - nlp.obstacle_terms, n_fine, width),
        _widen(separation - nlp.separation_terms, n_fine, width),
    )


def _camera(
    problem: RefineProblem, spec: Any, current: Mapping[str, Waypoints], timings: dict[str, float]
) -> tuple[Any, dict[str, Any], tuple[Any, ...], dict[str, float]]:
    """The spec with its pointing clauses, the headings and the photos of a camera
    mission's first plan (else ``spec`` unchanged and none), and ``timings`` with the
    time it took. The yaw enters no position constraint: it is planned after them
    (:mod:`stlmission.camera.planning`)."""
    scene = problem.scene
    if not (scene.mission.has_camera and _is_first_plan(problem)):
        return spec, {}, (), timings
    started = time.perf_counter()
    headings = plan_headings(scene, problem.windows, current, scene.mission.solver.grid)
    photos = plan_photos(scene, problem.windows, current, headings)
    spec = with_pointing(spec, scene, problem.windows, problem.start_time_s)
    return spec, headings, photos, {**timings, "heading_s": time.perf_counter() - started}


def _is_first_plan(problem: RefineProblem) -> bool:
    """A plan from the mission's start with every drone free: the camera is planned with
    it (a replan continues its parent's positions, not its heading)."""
    return (
        problem.start_time_s == 0
        and not problem.fixed
        and not problem.start
        and not problem.tails
        and not problem.hold_until_s
    )


def problem_from_allocation(allocation: Any) -> RefineProblem:
    """The refinement problem seeded by an :class:`~stlmission.allocation.Allocation`."""
    windows = tuple(
        TaskWindow(v.task, v.kind, route.drone, v.start_s, v.end_s, v.reversed)
        for route in allocation.routes
        for v in route.visits
    )
    return RefineProblem(
        scene=allocation.scene,
        windows=windows,
        guesses={g.drone: g.waypoints for g in allocation.initial_guess},
        home_from_s={r.drone: r.return_s for r in allocation.routes},
    )


def with_overruns(
    reason: str | None,
    scene: Any,
    values: Sequence[ClauseCertificate],
    trajectories: Mapping[str, Any],
) -> str | None:
    """``reason`` with each broken endurance's measured overrun appended (refine's and
    replan's certificates)."""
    overruns = _endurance_overruns(scene, values, trajectories) if reason else []
    return "; ".join([reason, *overruns]) if reason and overruns else reason


def _endurance_overruns(
    scene: Any, values: Sequence[ClauseCertificate], trajectories: Mapping[str, Any]
) -> list[str]:
    """For each violated endurance clause among ``values`` (certified robustness < 0),
    the drone's airborne time and overrun measured on its trajectory at 100 Hz."""
    m = scene.mission
    out = []
    for v in values:
        name = v.clause.drone
        if v.clause.kind is ClauseKind.ENDURANCE and v.continuous < 0 and name in trajectories:
            assert name is not None
            drone, w = m.drone(name), trajectories[name]
            assert drone.endurance_s is not None
            t = rate_times(w.start_time_s, w.end_time_s, 100.0, through_end=True)
            home = np.asarray(drone.home_m, dtype=float)
            lo, hi = home - m.home_half_size_m, home + m.home_half_size_m
            found = airborne(name, t, w.evaluate(t).p, tuple(lo), tuple(hi), drone.endurance_s)
            out.append(found.text())
    return out
