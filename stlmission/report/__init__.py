r"""Independent verification of a plan: ``stlmission report``.

:func:`make_report` re-checks a :class:`~stlmission.model.plan.Plan` without trusting the
optimiser. It does two things:

1. **Exact robustness** of the mission specification rebuilt from the plan's embedded
   scene (:func:`stlmission.certificate.certified_spec`, which calls
   :func:`stlmission.spec.build_spec` and refuses a plan whose ``formula``, ``regions``,
   limits, threshold or period differ from it: exit 2) and of each of its top-level
   clauses, on the plan's sample grid (``plan.sample_period_s``, the grid the formula
   semantics are defined on).

2. **Independent checks** on a fine re-sampling of every drone's motion primitive
   (``rate_hz``, default 100 Hz, from the waypoints with
   :meth:`~stlmission.maths.dynamics.Waypoints.evaluate`, on a grid shared by all drones):
   per-axis peak ``|v|`` and ``|a|`` against the drone's limits (next to the exact
   analytic peaks of :mod:`stlmission.maths.dynamics`), the waypoint dynamics residual,
   minimum pairwise separation against ``safety.separation_m``, minimum Euclidean
   signed distance to the (already inflated) obstacle boxes against 0, minimum distance
   to the real structure mesh against ``safety.obstacle_margin_m``, and the workspace
   margin (signed distance to the workspace boundary, negative outside) against 0.

Rules
-----
* A clause is ``satisfied`` when its robustness is at least 0 and ``within_margin``
  when it is at least the threshold ζ; the report is ``satisfied`` when the full
  formula's robustness is at least 0 and every check passed, ``within_margin`` when it
  is at least ζ **and** every check passed (:mod:`stlmission.model.verdict`; ``report``
  exits 0 only within margin). Limits are met when a peak is at most ``limit·(1 + 1e-6) + 1e-9``
  (:data:`LIMIT_RTOL`, :data:`LIMIT_ATOL`): the optimiser meets its bounds to solver
  tolerance, not to the last bit.
* ``worst_time_s`` of a clause follows the *binding path* from the clause's root: at an
  ``&`` the operand with the smallest robustness, at an ``|`` the largest, at ``X`` the
  next sample. The first ``G`` on the path picks the sample of its window where its
  operand is smallest (the worst point), the first ``F`` the sample where its operand is
  largest (the best witness); ``worst_time_s`` is the time of that sample (the clause's
  start time if the path meets no temporal operator before a predicate, ``!``, ``->``
  or ``U``). The path then continues down to a predicate, whose drones are the clause's
  ``drones`` (e.g. the drone that came closest to doing a task, or a colliding pair).
* The structure clearance is the unsigned distance to the mesh surface: a trajectory
  entering the structure crosses the surface, where the fine samples see a distance
  below ``v_max / (2·rate_hz)``. The minimum is exact over the fine samples: per-sample
  lower bounds from the boxes of a bounding-volume split of the mesh prune the samples
  that cannot hold the minimum, and :func:`trimesh.proximity.closest_point` is queried
  only for the rest.
* Durations: a drone's arrival home is the first fine sample from which it stays in
  its home box (the mission's ``home_half_size_m`` around ``home_m``) until the end;
  ``duration_s`` is arrival minus start. Task time is the total length of the drone's
  task windows; idle time is the time before arrival, outside task windows, at a speed
  below :data:`IDLE_SPEED_MPS` (hovering and waiting); transit time is the rest.

Layout
------
:mod:`~stlmission.report.results` (the result classes), :mod:`~stlmission.report.clauses`
(clause labelling and exact evaluation), :mod:`~stlmission.report.checks` (the checks on
the fine re-sampling, :func:`stlmission.model.plan.fine_samples`; the mesh clearance is
:func:`stlmission.geometry.clearance.mesh_clearance`), :mod:`~stlmission.report.durations`,
:mod:`~stlmission.report.verify` (:func:`make_report`) and
:mod:`~stlmission.report.render` (text and Markdown).
"""

from __future__ import annotations

from typing import Any

from stlmission.maths.dynamics import DEFAULT_RATE_HZ
from stlmission.model.plan import BYTES_PER_FINE_SAMPLE, MAX_FINE_SAMPLES, FineSamples, fine_samples
from stlmission.report.checks import (
    CONTINUITY_TOL_MPS,
    LIMIT_ATOL,
    LIMIT_RTOL,
    box_signed_distance,
    structure_mesh_of,
)
from stlmission.report.clauses import (
    ClauseEvaluation,
    ClauseProfile,
    clause_profiles,
    evaluate_clauses,
)
from stlmission.report.durations import IDLE_SPEED_MPS, mission_durations
from stlmission.report.render import REPORT_FORMATS, format_markdown, format_text, render
from stlmission.report.results import (
    Checks,
    ClauseResult,
    DistanceCheck,
    DroneDuration,
    Durations,
    DynamicsCheck,
    FlightCheck,
    FlightClause,
    FlightRound,
    Report,
    TaskTime,
)
from stlmission.report.verify import endurance_checks, make_report

__all__ = [
    "BYTES_PER_FINE_SAMPLE",
    "CONTINUITY_TOL_MPS",
    "DEFAULT_RATE_HZ",
    "IDLE_SPEED_MPS",
    "LIMIT_ATOL",
    "LIMIT_RTOL",
    "MAX_FINE_SAMPLES",
    "REPORT_FORMATS",
    "Checks",
    "ClauseEvaluation",
    "ClauseProfile",
    "ClauseResult",
    "DistanceCheck",
    "DroneDuration",
    "Durations",
    "DynamicsCheck",
    "FineSamples",
    "FlightCheck",
    "FlightClause",
    "FlightRound",
    "Report",
    "TaskTime",
    "box_signed_distance",
    "clause_profiles",
    "endurance_checks",
    "evaluate_clauses",
    "fine_samples",
    "format_markdown",
    "format_text",
    "make_report",
    "mesh_clearance",
    "mission_durations",
    "render",
    "structure_mesh_of",
]


def __getattr__(name: str) -> Any:
    """``mesh_clearance`` lives in :mod:`stlmission.geometry.clearance`; importing that
    package loads trimesh, so it is re-exported here only when asked for."""
    if name == "mesh_clearance":
        from stlmission.geometry.clearance import mesh_clearance

        return mesh_clearance
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
