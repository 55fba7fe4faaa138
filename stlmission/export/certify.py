r"""The certificate of an export: what the consumer of the written files would fly, scored
by the plan's full specification.

:func:`certify_export` re-reads every written file, turns it into the trajectory its
consumer would fly (the consumer model of the format: polynomial evaluation, setpoint
interpolation, or the waypoint follower of :mod:`stlmission.export.follower`), samples
that on the plan's own sample grid and evaluates the exact robustness of the plan's
full formula, clause by clause, with :func:`stlmission.report.evaluate_clauses` (the
specification rebuilt from the plan's scene, the same code as ``stlmission report``
and ``stlmission fly``) at the plan's samples. For the formats whose consumer's
interpolation is a known piecewise polynomial (``poly``: the file's pieces; ``px4``,
``csv``: the Hermite model of the rows) every clause but the pointing ones is then
certified **between samples** (:mod:`stlmission.export.between`) and compared with the
plan's own certificate between samples; the waypoint missions' follower is a simulated
model, not an interpolation of the file, so ``qgc`` and ``wpml`` are compared with the
plan at the samples. Beside it: the largest distance between the consumer's trajectory
and the plan's at 100 Hz.

Verdict: ``satisfied`` is :math:`\rho \ge 0`, ``within_margin`` is :math:`\rho \ge \zeta`
(exit 0 only then, as every command). A broken export gets ``advice``: what would keep
the specification (a time-exact format; staggered starts or one drone at a time when
separation breaks).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from stlmission.certificate import certified_spec
from stlmission.export.between import MAX_SUBDIVISION, Pieces, aligned_period, piecewise_trace
from stlmission.kernel._types import FloatArray
from stlmission.kernel.artefacts.codec import JsonCodec, meta, omit_none
from stlmission.maths.dynamics import rate_times
from stlmission.maths.stl import Trace
from stlmission.maths.stl.continuous import continuous_clauses
from stlmission.model.aiming import gimbal_pitch
from stlmission.model.labels import ClauseKind
from stlmission.model.plan import Plan
from stlmission.model.verdict import verdict
from stlmission.report import evaluate_clauses
from stlmission.spec import MissionSpec, plan_trace

#: A consumer's trajectory of one drone: times (n,) -> positions, velocities (n, 3), in
#: the mission frame, and the yaw (n,) from the mission x axis when the file carries it
#: (None: the consumer turns the nose along its course, see :func:`course_yaw`).
Flown = Callable[[FloatArray], tuple[FloatArray, FloatArray, FloatArray | None]]

#: Below this horizontal speed (m/s) a course-following nose keeps its last direction.
COURSE_SPEED_MPS = 0.05

#: Rate of the deviation check between the consumer's trajectory and the plan's (Hz).
DEVIATION_RATE_HZ = 100.0

#: The consumer model of every format, as the report states it.
CONSUMERS = {
    "csv": "quintic Hermite interpolation of the rows' position, velocity and acceleration",
    "poly": "polynomial evaluation of the pieces (Crazyflie high-level commander)",
    "px4": "quintic Hermite interpolation of the setpoints' position, velocity and acceleration",
    "qgc": "waypoint follower: acceptance radius, per-leg speed, acceleration limits",
    "wpml": "waypoint follower: stops at holds, passes the others, per-leg speed, "
    "acceleration limits",
}


@dataclass(frozen=True)
class ClauseCertificate(JsonCodec):
    """One top-level clause: its robustness as planned and as the consumer flies it;
    ``satisfied``: exported >= 0, ``within_margin``: exported >= ζ (since export 1.1;
    before, ``satisfied`` meant that)."""

    name: str
    kind: str
    drone: str | None
    planned_robustness: float | None
    exported_robustness: float | None
    satisfied: bool
    worst_time_s: float
    within_margin: bool
    exported_sampled_robustness: float | None = field(
        default=None, metadata=meta(omit_if=omit_none)
    )


@dataclass(frozen=True)
class FileCertificate(JsonCodec):
    """One written file, read back: its drone and size, its frame and origin, and how
    far its consumer's trajectory strays from the plan's (at 100 Hz).

    ``completion_s`` is when the consumer finishes the file (plan clock; None: not before
    the plan's end), beside the plan's own end ``planned_end_s``. Waypoint missions also
    give their number of waypoints, the legs with a speed, the *late* legs (no speed
    flies them in their planned time), the smallest and largest acceptance radius, and
    whether the mission takes off and lands.
    """

    drone: str
    file: str
    count: int
    frame: str
    origin: str
    origin_in_mission_frame_m: tuple[float, float, float]
    heading_deg: float
    start_s: float
    planned_end_s: float
    completion_s: float | None
    max_deviation_m: float
    max_deviation_time_s: float
    waypoints: int | None = field(default=None, metadata=meta(omit_if=omit_none))
    legs_with_speed: int | None = field(default=None, metadata=meta(omit_if=omit_none))
    late_legs: int | None = field(default=None, metadata=meta(omit_if=omit_none))
    min_acceptance_radius_m: float | None = field(default=None, metadata=meta(omit_if=omit_none))
    max_acceptance_radius_m: float | None = field(default=None, metadata=meta(omit_if=omit_none))
    takeoff: bool | None = field(default=None, metadata=meta(omit_if=omit_none))
    lands: bool | None = field(default=None, metadata=meta(omit_if=omit_none))


@dataclass(frozen=True)
class ExportReport(JsonCodec):
    """The export-report artefact (schema ``export-1.json``)."""

    mission: str
    format: str
    consumer: str
    threshold: float
    planned_robustness: float | None
    exported_robustness: float | None
    satisfied: bool
    within_margin: bool
    synchronised_start: str
    yaw: str
    clauses: tuple[ClauseCertificate, ...]
    files: tuple[FileCertificate, ...]
    advice: str | None
    notes: tuple[str, ...]
    between_samples: bool = False

    def summary(self) -> str:
        rho = _text(self.exported_robustness)
        said = verdict(self.satisfied, self.within_margin)
        return (
            f"export {self.format} {said}: robustness {rho} as flown by the consumer model "
            f"(planned {_text(self.planned_robustness)}, ζ {self.threshold:g}); max deviation "
            f"from the plan {max(f.max_deviation_m for f in self.files):.3g} m"
        )

    def clause_lines(self) -> list[str]:
        """One line per clause: planned and exported robustness."""
        width = max(len(c.name) for c in self.clauses)
        lines = []
        for c in self.clauses:
            mark = "ok" if c.within_margin else "satisfied only" if c.satisfied else "FAIL"
            lines.append(
                f"  {c.name:<{width}}  planned {_text(c.planned_robustness):>10}  exported "
                f"{_text(c.exported_robustness):>10}  {mark}"
            )
        return lines


def _text(value: float | None) -> str:
    return "-inf" if value is None else f"{value:.4g}"


def _finite(value: float) -> float | None:
    return value if math.isfinite(value) else None


def plan_grid(plan: Plan) -> FloatArray:
    """The times of the plan's trace (the grid its formula is defined on)."""
    trace = plan_trace(plan)
    grid: FloatArray = trace.t0 + trace.dt * np.arange(trace.n_samples)
    return grid


def certify_export(
    plan: Plan,
    fmt: str,
    flown: dict[str, Flown],
    files: Sequence[dict[str, Any]],
    *,
    synchronised_start: str,
    yaw: str,
    notes: Sequence[str] = (),
    source: str = "plan",
    pieces: dict[str, Pieces] | None = None,
) -> ExportReport:
    """Score the consumer's trajectories ``flown`` (one per drone) by the plan's formula.

    ``files`` holds, per written file, the fields of :class:`FileCertificate` other than
    the deviation (computed here) and ``completion_s``. With ``pieces`` (the consumers'
    positions as polynomial pieces) every clause but the pointing ones is certified
    between samples (:mod:`stlmission.export.between`) and compared with the plan's own
    certificate between samples; a pointing clause is scored at the samples and capped at
    the plan's certificate between samples; without ``pieces``, every clause at the
    plan's samples.
    """
    planned_trace = plan_trace(plan)
    grid = plan_grid(plan)
    positions, velocities, headings = {}, {}, {}
    for d in plan.drones:
        p, v, nose = flown[d.name](grid)
        positions[d.name], velocities[d.name] = p, v
        if d.heading is not None:  # a camera: the aim clauses need yaw and gimbal pitch
            if nose is None:
                nose = course_yaw(v, float(d.heading.evaluate(grid[:1]).yaw[0]))
            span = (d.waypoints.start_time_s, d.waypoints.end_time_s)
            pitch = gimbal_pitch(plan.scene, plan.windows, d.name, p, grid, span)
            headings[d.name] = np.column_stack([nose, pitch])
    trace = Trace(
        dt=planned_trace.dt,
        positions=positions,
        velocities=velocities,
        t0=planned_trace.t0,
        headings=headings,
    )
    planned, _ = evaluate_clauses(plan, source)
    exported, _ = evaluate_clauses(plan, source, trace=trace)
    notes = list(notes)
    between = _between_samples(plan, source, pieces, grid) if pieces else None
    if pieces and between is None:
        notes.append(
            "certified at the plan's samples only: the files' pieces do not fall on a "
            f"grid of the sample period divided by at most {MAX_SUBDIVISION}"
        )
    certified: list[ClauseCertificate] = []
    for pc, ec in zip(planned.clauses, exported.clauses, strict=True):
        if between is None:
            # At the plan's samples: the consumer's trajectory is known there (as a
            # flight's is), so the plan's sampled robustness is what it is compared with.
            sampled = pc.sampled_robustness if pc.sampled_robustness is not None else pc.robustness
            certified.append(
                ClauseCertificate(
                    ec.name, str(ec.kind), ec.drone, sampled, ec.robustness, ec.satisfied,
                    ec.worst_time_s, bool(ec.within_margin),
                )
            )  # fmt: skip
            continue
        at_samples = -math.inf if ec.robustness is None else ec.robustness
        # A pointing clause has no bound between samples on the file (none carries the
        # gimbal's rates it needs): it is scored at the samples and never claimed above
        # the plan's certificate between samples, which holds for the same positions and
        # heading (the file's, to its rounding).
        planned_bound = -math.inf if pc.robustness is None else pc.robustness
        bound = between.get(ec.name, planned_bound)
        value = min(bound, at_samples)
        certified.append(
            ClauseCertificate(
                ec.name, str(ec.kind), ec.drone, pc.robustness, _finite(value),
                bool(value >= 0.0), ec.worst_time_s, bool(value >= plan.threshold),
                ec.robustness,
            )
        )  # fmt: skip
    clauses = tuple(certified)
    certificates = []
    for entry in files:
        wp = plan.drone(entry["drone"]).waypoints
        t = rate_times(wp.start_time_s, wp.end_time_s, DEVIATION_RATE_HZ, through_end=True)
        p, _, _ = flown[entry["drone"]](t)
        error = np.linalg.norm(p - wp.evaluate(t).p, axis=1)
        i = int(np.argmax(error))
        certificates.append(
            FileCertificate(
                **entry,
                max_deviation_m=float(error[i]),
                max_deviation_time_s=float(t[i]),
            )
        )
    rho = exported.robustness
    planned_rho = planned.sampled_robustness
    if between is not None:
        rho = min(
            -math.inf if c.exported_robustness is None else c.exported_robustness for c in clauses
        )
        planned_rho = planned.robustness
    advice = None if rho >= plan.threshold else _advice(fmt, clauses, plan.threshold)
    return ExportReport(
        mission=plan.scene.mission.name,
        format=fmt,
        consumer=CONSUMERS[fmt],
        threshold=plan.threshold,
        planned_robustness=_finite(planned_rho),
        exported_robustness=_finite(rho),
        satisfied=bool(rho >= 0.0),
        within_margin=bool(rho >= plan.threshold),
        synchronised_start=synchronised_start,
        yaw=yaw,
        clauses=clauses,
        files=tuple(certificates),
        advice=advice,
        notes=tuple(notes),
        between_samples=between is not None,
    )


def _between_samples(
    plan: Plan, source: str, pieces: dict[str, Pieces], grid: FloatArray
) -> dict[str, float] | None:
    """Each non-pointing clause's robustness bound between samples on the consumers'
    pieces (None: no aligned grid). Pointing clauses stay at the samples: their bound
    between samples needs the gimbal's rates, which no exported file carries."""
    t0, period = float(grid[0]), float(grid[1] - grid[0])
    fine = aligned_period(list(pieces.values()), t0, period)
    if fine is None:
        return None
    spec = certified_spec(plan, source)
    bounded = tuple(c for c in spec.clauses if c.kind is not ClauseKind.POINTING)
    if not bounded:
        return {}
    k = round(period / fine)
    trace = piecewise_trace(pieces, t0, fine, (len(grid) - 1) * k + 1)
    part = MissionSpec(bounded, spec.environment)
    value, per_clause = continuous_clauses(part.formula, trace, spec.environment)
    if len(per_clause) != len(bounded):
        per_clause = (value,)
    return {c.name: float(v) for c, v in zip(bounded, per_clause, strict=True)}


def course_yaw(velocities: FloatArray, initial_rad: float) -> FloatArray:
    """The yaw (rad, from the mission x axis, unwrapped) of a nose that follows the course
    (``atan2(v_y, v_x)``), keeping its last direction below :data:`COURSE_SPEED_MPS` and
    ``initial_rad`` until the first motion: the heading of a waypoint mission without yaw
    items (DJI ``followWayline``; PX4's default yaw towards the next waypoint)."""
    v = np.asarray(velocities, dtype=float)
    moving = np.hypot(v[:, 0], v[:, 1]) >= COURSE_SPEED_MPS
    course = np.arctan2(v[:, 1], v[:, 0])
    index = np.maximum.accumulate(np.where(moving, np.arange(len(v)), -1))
    yaw = np.where(index >= 0, course[np.maximum(index, 0)], initial_rad)
    return np.asarray(np.unwrap(yaw), dtype=float)


def _advice(fmt: str, clauses: Sequence[ClauseCertificate], threshold: float) -> str:
    failing = [c for c in clauses if not c.within_margin]
    failing.sort(
        key=lambda c: -math.inf if c.exported_robustness is None else c.exported_robustness
    )
    names = ", ".join(c.name for c in failing[:3])
    more = f" and {len(failing) - 3} more" if len(failing) > 3 else ""
    text = f"clauses below ζ = {threshold:g} as exported: {names}{more}. "
    if fmt in ("qgc", "wpml"):
        text += "A time-exact format (--format poly or px4) keeps the plan's timing"
        if any(c.kind == "separation" for c in failing):
            text += (
                "; in waypoint mode, separation between drones needs staggered starts or "
                "one drone at a time"
            )
        closer = "--acceptance-radius-m or --tolerance-m" if fmt == "qgc" else "--tolerance-m"
        return text + f"; a smaller {closer} keeps the path closer."
    return text + "A higher --rate-hz puts the rows on the plan's segment boundaries."
