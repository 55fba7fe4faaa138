r"""Independent verification of a plan: ``stlmission report``.

:func:`make_report` re-checks a :class:`~stlmission.plan.Plan` without trusting the
optimiser. It does two things:

1. **Exact robustness** of the mission specification rebuilt from the plan's embedded
   scene (:func:`stlmission.certificate.certified_spec`, which calls
   :func:`stlmission.spec.build_spec` and refuses a plan whose ``formula``, ``regions``,
   limits, threshold or period differ from it: exit 2) and of each of its top-level
   clauses, on the plan's sample grid (``plan.sample_period_s``, the grid the formula
   semantics are defined on).

2. **Independent checks** on a fine re-sampling of every drone's motion primitive
   (``rate_hz``, default 100 Hz, from the waypoints with
   :meth:`~stlmission.dynamics.Waypoints.evaluate`, on a grid shared by all drones):
   per-axis peak ``|v|`` and ``|a|`` against the drone's limits (next to the exact
   analytic peaks of :mod:`stlmission.dynamics`), the waypoint dynamics residual,
   minimum pairwise separation against ``safety.separation_m``, minimum Euclidean
   signed distance to the (already inflated) obstacle boxes against 0, minimum distance
   to the real structure mesh against ``safety.obstacle_margin_m``, and the workspace
   margin (signed distance to the workspace boundary, negative outside) against 0.

Rules
-----
* A clause is ``satisfied`` when its robustness is at least the threshold ζ; the report
  is ``satisfied`` when the full formula's robustness is at least ζ **and** every
  check passed. Limits are met when a peak is at most ``limit·(1 + 1e-6) + 1e-9``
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
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from stlmission.dynamics import VELOCITY_GAIN, Samples

if TYPE_CHECKING:
    import trimesh

    from stlmission.plan import Plan
    from stlmission.spec import ClauseKind
    from stlmission.stl import Formula

FloatArray = NDArray[np.float64]
Vec3 = tuple[float, float, float]

#: Default fine re-sampling rate of the independent checks (Hz).
DEFAULT_RATE_HZ = 100.0
#: Relative and absolute tolerances of the velocity/acceleration limit checks.
LIMIT_RTOL = 1e-6
LIMIT_ATOL = 1e-9
#: Largest waypoint dynamics residual |v_{k+1} − v_k − (15/8)Δ_k/T| accepted (m/s).
CONTINUITY_TOL_MPS = 1e-6
#: Below this speed a drone outside its task windows counts as idle (m/s).
IDLE_SPEED_MPS = 0.05
REPORT_FORMATS = ("json", "text", "markdown")
#: Most fine drone-samples (duration × rate × drones) of the independent checks, and the
#: memory each takes at the peak (positions, velocities, accelerations, distances).
MAX_FINE_SAMPLES = 20_000_000
BYTES_PER_FINE_SAMPLE = 400


# --------------------------------------------------------------------------- results


@dataclass(frozen=True)
class ClauseResult:
    """Exact robustness of one top-level clause at the mission start.

    ``robustness`` is ``None`` only for a trivially true/false clause (±∞).
    """

    name: str
    kind: str
    drone: str | None
    drones: tuple[str, ...]
    robustness: float | None
    satisfied: bool
    worst_time_s: float

    def to_dict(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "kind": self.kind,
            "drone": self.drone,
            "drones": list(self.drones),
            "robustness": self.robustness,
            "satisfied": self.satisfied,
            "worst_time_s": self.worst_time_s,
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> ClauseResult:
        return cls(
            d["name"],
            d["kind"],
            d["drone"],
            tuple(d["drones"]),
            d["robustness"],
            d["satisfied"],
            d["worst_time_s"],
        )


@dataclass(frozen=True)
class DynamicsCheck:
    """Per-axis peak |v| and |a| of one drone against its limits.

    ``peak_*`` come from the fine samples (with the time of each peak), ``exact_peak_*``
    from the analytic peaks of the primitive; ``continuity_residual_mps`` is how far the
    stored waypoint velocities are from the primitive's linear dynamics.
    """

    drone: str
    passed: bool
    max_velocity_mps: Vec3
    peak_velocity_mps: Vec3
    peak_velocity_time_s: Vec3
    exact_peak_velocity_mps: Vec3
    max_acceleration_mps2: Vec3
    peak_acceleration_mps2: Vec3
    peak_acceleration_time_s: Vec3
    exact_peak_acceleration_mps2: Vec3
    continuity_residual_mps: float

    def to_dict(self) -> dict[str, Any]:
        return {
            "drone": self.drone,
            "passed": self.passed,
            "max_velocity_mps": list(self.max_velocity_mps),
            "peak_velocity_mps": list(self.peak_velocity_mps),
            "peak_velocity_time_s": list(self.peak_velocity_time_s),
            "exact_peak_velocity_mps": list(self.exact_peak_velocity_mps),
            "max_acceleration_mps2": list(self.max_acceleration_mps2),
            "peak_acceleration_mps2": list(self.peak_acceleration_mps2),
            "peak_acceleration_time_s": list(self.peak_acceleration_time_s),
            "exact_peak_acceleration_mps2": list(self.exact_peak_acceleration_mps2),
            "continuity_residual_mps": self.continuity_residual_mps,
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> DynamicsCheck:
        return cls(
            d["drone"],
            d["passed"],
            _vec(d["max_velocity_mps"]),
            _vec(d["peak_velocity_mps"]),
            _vec(d["peak_velocity_time_s"]),
            _vec(d["exact_peak_velocity_mps"]),
            _vec(d["max_acceleration_mps2"]),
            _vec(d["peak_acceleration_mps2"]),
            _vec(d["peak_acceleration_time_s"]),
            _vec(d["exact_peak_acceleration_mps2"]),
            d["continuity_residual_mps"],
        )


@dataclass(frozen=True)
class DistanceCheck:
    """A minimum distance over the fine samples against a required value.

    ``min_m`` (``None`` when there is nothing to measure, e.g. separation of a single
    drone) is attained at ``time_s`` by ``drones``, against ``against`` (an obstacle
    box name, ``"structure"`` or ``"workspace"``; ``None`` for separation).
    """

    name: str
    passed: bool
    min_m: float | None
    required_m: float
    time_s: float | None
    drones: tuple[str, ...]
    against: str | None

    def to_dict(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "passed": self.passed,
            "min_m": self.min_m,
            "required_m": self.required_m,
            "time_s": self.time_s,
            "drones": list(self.drones),
            "against": self.against,
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> DistanceCheck:
        return cls(
            d["name"],
            d["passed"],
            d["min_m"],
            d["required_m"],
            d["time_s"],
            tuple(d["drones"]),
            d["against"],
        )


@dataclass(frozen=True)
class Checks:
    """The independent checks on the fine re-sampling.

    ``structure`` is ``None`` when no structure mesh was available (see
    :attr:`Report.notes`); a missing check does not fail the report.
    """

    rate_hz: float
    samples: int
    dynamics: tuple[DynamicsCheck, ...]
    separation: DistanceCheck
    obstacles: DistanceCheck
    structure: DistanceCheck | None
    workspace: DistanceCheck

    @property
    def distances(self) -> tuple[DistanceCheck, ...]:
        found = (self.separation, self.obstacles, self.structure, self.workspace)
        return tuple(c for c in found if c is not None)

    @property
    def passed(self) -> bool:
        return all(c.passed for c in self.dynamics) and all(c.passed for c in self.distances)

    def to_dict(self) -> dict[str, Any]:
        return {
            "passed": self.passed,
            "rate_hz": self.rate_hz,
            "samples": self.samples,
            "dynamics": [c.to_dict() for c in self.dynamics],
            "separation": self.separation.to_dict(),
            "obstacles": self.obstacles.to_dict(),
            "structure": None if self.structure is None else self.structure.to_dict(),
            "workspace": self.workspace.to_dict(),
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Checks:
        return cls(
            d["rate_hz"],
            d["samples"],
            tuple(DynamicsCheck.from_dict(c) for c in d["dynamics"]),
            DistanceCheck.from_dict(d["separation"]),
            DistanceCheck.from_dict(d["obstacles"]),
            None if d["structure"] is None else DistanceCheck.from_dict(d["structure"]),
            DistanceCheck.from_dict(d["workspace"]),
        )


@dataclass(frozen=True)
class DroneDuration:
    """How long one drone flies and what it spends the time on (seconds, metres)."""

    drone: str
    start_s: float
    arrival_home_s: float | None
    duration_s: float | None
    distance_m: float
    tasks: int
    task_time_s: float
    transit_time_s: float
    idle_time_s: float

    def to_dict(self) -> dict[str, Any]:
        return {
            "drone": self.drone,
            "start_s": self.start_s,
            "arrival_home_s": self.arrival_home_s,
            "duration_s": self.duration_s,
            "distance_m": self.distance_m,
            "tasks": self.tasks,
            "task_time_s": self.task_time_s,
            "transit_time_s": self.transit_time_s,
            "idle_time_s": self.idle_time_s,
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> DroneDuration:
        return cls(
            d["drone"],
            d["start_s"],
            d["arrival_home_s"],
            d["duration_s"],
            d["distance_m"],
            d["tasks"],
            d["task_time_s"],
            d["transit_time_s"],
            d["idle_time_s"],
        )


@dataclass(frozen=True)
class TaskTime:
    """One planned task window."""

    task: str
    kind: str
    drone: str
    start_s: float
    end_s: float
    duration_s: float

    def to_dict(self) -> dict[str, Any]:
        return {
            "task": self.task,
            "kind": self.kind,
            "drone": self.drone,
            "start_s": self.start_s,
            "end_s": self.end_s,
            "duration_s": self.duration_s,
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> TaskTime:
        return cls(d["task"], d["kind"], d["drone"], d["start_s"], d["end_s"], d["duration_s"])


@dataclass(frozen=True)
class Durations:
    """Mission duration (``None`` if some drone never gets home to stay) and its parts."""

    horizon_s: float
    overall_s: float | None
    drones: tuple[DroneDuration, ...]
    tasks: tuple[TaskTime, ...]

    def to_dict(self) -> dict[str, Any]:
        return {
            "horizon_s": self.horizon_s,
            "overall_s": self.overall_s,
            "drones": [d.to_dict() for d in self.drones],
            "tasks": [t.to_dict() for t in self.tasks],
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Durations:
        return cls(
            d["horizon_s"],
            d["overall_s"],
            tuple(DroneDuration.from_dict(x) for x in d["drones"]),
            tuple(TaskTime.from_dict(x) for x in d["tasks"]),
        )


@dataclass(frozen=True)
class Report:
    """The verdict on a plan: exact robustness, independent checks and durations.

    ``plan_claim`` is what the plan itself claimed (its robustness, satisfied flag and
    reason), so a disagreement with the re-check is visible. ``timings`` are wall-clock
    seconds, excluded from comparisons (and the only non-deterministic field).
    """

    mission: str
    formula: str
    sample_period_s: float
    threshold: float
    robustness: float | None
    satisfied: bool
    reason: str | None
    clauses: tuple[ClauseResult, ...]
    checks: Checks
    durations: Durations
    solver: dict[str, Any]
    plan_claim: dict[str, Any]
    notes: tuple[str, ...] = ()
    timings: dict[str, float] = field(default_factory=dict, compare=False)

    def summary(self) -> str:
        """One line: the verdict, robustness and the main numbers."""
        rho = "n/a" if self.robustness is None else f"{self.robustness:.4g}"
        verdict = "satisfied" if self.satisfied else f"NOT satisfied ({self.reason})"
        sep = self.checks.separation.min_m
        sep_text = "" if sep is None else f", min separation {sep:.3g} m"
        overall = self.durations.overall_s
        dur = "never home" if overall is None else f"{overall:.4g} s"
        ok = sum(c.satisfied for c in self.clauses)
        checks = "passed" if self.checks.passed else "FAILED"
        # A check that could not run must not read as a pass.
        unchecked = (
            ""
            if self.checks.structure is not None
            else (" (structure clearance NOT checked: no mesh; see notes, or pass --mesh)")
        )
        return (
            f"report {verdict}: robustness {rho} (threshold {self.threshold:g}), "
            f"{ok}/{len(self.clauses)} clauses, checks {checks}{unchecked}"
            f"{sep_text}, mission duration {dur}"
        )

    def to_dict(self) -> dict[str, Any]:
        """The body of report.json (see the schema ``report-1.json``)."""
        return {
            "mission": self.mission,
            "formula": self.formula,
            "sample_period_s": self.sample_period_s,
            "robustness_threshold": self.threshold,
            "robustness": self.robustness,
            "satisfied": self.satisfied,
            "reason": self.reason,
            "clauses": [c.to_dict() for c in self.clauses],
            "checks": self.checks.to_dict(),
            "durations": self.durations.to_dict(),
            "solver": dict(self.solver),
            "plan": dict(self.plan_claim),
            "notes": list(self.notes),
            "timings": dict(self.timings),
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Report:
        """Rebuild a Report from report.json (envelope fields are ignored)."""
        return cls(
            mission=d["mission"],
            formula=d["formula"],
            sample_period_s=d["sample_period_s"],
            threshold=d["robustness_threshold"],
            robustness=d["robustness"],
            satisfied=d["satisfied"],
            reason=d["reason"],
            clauses=tuple(ClauseResult.from_dict(c) for c in d["clauses"]),
            checks=Checks.from_dict(d["checks"]),
            durations=Durations.from_dict(d["durations"]),
            solver=dict(d["solver"]),
            plan_claim=dict(d["plan"]),
            notes=tuple(d["notes"]),
            timings=dict(d.get("timings", {})),
        )


def _vec(values: Any) -> Vec3:
    x, y, z = (float(v) for v in values)
    return (x, y, z)


def _finite_or_none(value: float) -> float | None:
    return float(value) if math.isfinite(value) else None


# --------------------------------------------------------------------------- clauses


@dataclass(frozen=True)
class ClauseProfile:
    """A clause's robustness over time, for plots.

    ``values[i]`` is the robustness the clause's outermost temporal operator sees at
    ``times[i]``: the operand of a ``G`` (its minimum is the clause's robustness) or of
    an ``F`` (its maximum is), combined across ``&``/``|`` by min/max. NaN where the
    clause does not look.
    """

    name: str
    kind: str
    drone: str | None
    robustness: float
    times: FloatArray
    values: FloatArray


@dataclass(frozen=True)
class ClauseEvaluation:
    """Exact robustness of the plan's formula, clause by clause, with the signals."""

    robustness: float
    clauses: tuple[ClauseResult, ...]
    profiles: tuple[ClauseProfile, ...]


@dataclass(frozen=True)
class _Labelled:
    name: str
    kind: ClauseKind
    drone: str | None
    formula: Formula


def _label_clauses(plan: Plan, formula: Formula) -> tuple[list[_Labelled], list[str]]:
    """The plan formula's top-level operands, named after the plan's clause labels.

    A plan since schema 1.5 names its clauses beside its formula (``Plan.clauses``,
    checked against the rebuilt spec by the certificate), so labelling is a zip. Older
    plans carry none: their operands are matched to the clauses of the spec rebuilt
    from the scene with the float-tolerant :func:`_same`.
    """
    from stlmission.stl import And

    operands = formula.operands if isinstance(formula, And) else (formula,)
    if plan.clauses and len(plan.clauses) == len(operands):
        return [_Labelled(c.name, c.kind, c.drone, op) for c, op in zip(plan.clauses, operands)], []
    return _match_clauses(plan, operands)


def _match_clauses(plan: Plan, operands: tuple[Formula, ...]) -> tuple[list[_Labelled], list[str]]:
    """Labels of a plan without clause labels (before schema 1.5), matched by formula."""
    from stlmission.spec import ClauseKind

    notes: list[str] = []
    clauses: list[Any] = []
    try:
        from stlmission.spec import build_spec

        clauses = list(build_spec(plan.scene).clauses)
    except Exception as exc:  # labels are a convenience, never fatal
        notes.append(f"clause names unavailable: {type(exc).__name__}: {exc}")
    labelled = []
    unmatched = 0
    for i, op in enumerate(operands):
        # The spec's clause at the same position is almost always the one.
        order = ([clauses[i]] if i < len(clauses) else []) + clauses
        match = next((c for c in order if _same(c.formula, op)), None)
        if match is not None:
            name, kind, drone = match.name, match.kind, match.drone
        else:
            unmatched += 1
            drones = _drones_of(op)
            name, kind = f"clause_{i + 1}", ClauseKind.EXTRA
            drone = drones[0] if len(drones) == 1 else None
        labelled.append(_Labelled(name, kind, drone, op))
    if clauses and unmatched:
        notes.append(
            f"{unmatched} clause(s) of the plan's formula are not in the spec rebuilt from its "
            "scene; they are reported as 'extra'"
        )
    return labelled, notes


def _same(a: Any, b: Any) -> bool:
    """Structural equality of formula trees, floats compared to 1e-7 relative.

    The spec rebuilt from the scene stored in plan.json differs from the plan's own
    formula in the last digits (the artefact rounds floats), so clauses are matched
    with this tolerance rather than by exact equality.
    """
    if type(a) is not type(b):
        return False
    if isinstance(a, float):
        return math.isclose(a, b, rel_tol=1e-7, abs_tol=1e-9)
    if isinstance(a, tuple):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    if dataclasses.is_dataclass(a):
        return all(_same(getattr(a, f.name), getattr(b, f.name)) for f in dataclasses.fields(a))
    return bool(a == b)


def _drones_of(node: Formula) -> tuple[str, ...]:
    from stlmission.stl import Predicate

    names: dict[str, None] = {}
    for sub in node.subformulas():
        if isinstance(sub, Predicate):
            names.update(dict.fromkeys(sub.drones()))
    return tuple(names)


def _binding_path(
    node: Formula, index: int, signals: dict[Formula, FloatArray], dt: float
) -> tuple[int, tuple[str, ...]]:
    """Sample index of the worst point (see the module docstring) and its drones."""
    from stlmission.stl import (
        Always,
        And,
        Eventually,
        Next,
        Or,
        Predicate,
        interval_samples,
    )

    worst: int | None = None
    while True:
        if isinstance(node, And | Or):
            values = [signals[c][index] for c in node.operands]
            pick = int(np.argmin(values)) if isinstance(node, And) else int(np.argmax(values))
            node = node.operands[pick]
        elif isinstance(node, Always | Eventually):
            a_idx, b_idx = interval_samples(node.interval, dt)
            child = signals[node.child]
            window = child[index + a_idx : min(index + b_idx, len(child) - 1) + 1]
            offset = int(np.argmin(window)) if isinstance(node, Always) else int(np.argmax(window))
            index = index + a_idx + offset
            if worst is None:
                worst = index
            node = node.child
        elif isinstance(node, Next):
            index += 1
            node = node.child
        else:
            break
    drones = node.drones() if isinstance(node, Predicate) else _drones_of(node)
    return (index if worst is None else worst), drones


def _profile(node: Formula, signals: dict[Formula, FloatArray], n: int, dt: float) -> FloatArray:
    from stlmission.stl import Always, And, Eventually, Or, interval_samples

    out = np.full(n, np.nan)
    if isinstance(node, Always | Eventually):
        a_idx, b_idx = interval_samples(node.interval, dt)
        child = signals[node.child]
        hi = min(b_idx, len(child) - 1)
        out[a_idx : hi + 1] = child[a_idx : hi + 1]
        return out
    if isinstance(node, And | Or):
        parts = [_profile(c, signals, n, dt) for c in node.operands]
        combine = np.fmin if isinstance(node, And) else np.fmax
        result = parts[0]
        for part in parts[1:]:
            result = combine(result, part)
        return result
    signal = signals[node]
    out[: len(signal)] = signal
    return out


def evaluate_clauses(
    plan: Plan, source: str = "plan", trace: Any = None
) -> tuple[ClauseEvaluation, list[str]]:
    """Exact robustness of the plan's specification and of each of its top-level clauses.

    The specification is rebuilt from the plan's scene
    (:func:`stlmission.certificate.certified_spec`), never taken from the plan's
    editable ``formula``/``regions``, which must agree with it.

    On the plan's own trace, or on ``trace`` (an :class:`~stlmission.stl.Trace` of the
    same drones, e.g. a flown one on the plan's sample grid). Returns the evaluation and
    notes (e.g. clauses the spec does not know).

    Raises
    ------
    ArtefactError
        The plan's formula or regions differ from the rebuilt specification.
    SpecError
        The formula does not parse, names an unknown region, or its horizon exceeds
        the plan's trajectories.
    """
    from stlmission.certificate import certified_spec
    from stlmission.spec import plan_trace
    from stlmission.stl import robustness_signals

    spec = certified_spec(plan, source)
    formula = spec.formula
    env = spec.environment
    trace = plan_trace(plan) if trace is None else trace
    signals = robustness_signals(formula, trace, env)
    labelled, notes = _label_clauses(plan, formula)
    dt = trace.dt
    times = trace.times()
    results = []
    profiles = []
    for item in labelled:
        rho = float(signals[item.formula][0])
        index, drones = _binding_path(item.formula, 0, signals, dt)
        satisfied = rho >= plan.threshold
        results.append(
            ClauseResult(
                item.name,
                item.kind,
                item.drone,
                drones,
                _finite_or_none(rho),
                satisfied,
                float(times[index]),
            )
        )
        profiles.append(
            ClauseProfile(
                item.name,
                item.kind,
                item.drone,
                rho,
                times,
                _profile(item.formula, signals, trace.n_samples, dt),
            )
        )
    return (
        ClauseEvaluation(float(signals[formula][0]), tuple(results), tuple(profiles)),
        notes,
    )


def clause_profiles(plan: Plan) -> tuple[ClauseProfile, ...]:
    """Each clause's robustness over time (see :class:`ClauseProfile`)."""
    return evaluate_clauses(plan)[0].profiles


# --------------------------------------------------------------------------- fine samples


@dataclass(frozen=True)
class FineSamples:
    """Every drone's primitive re-sampled on one shared grid ``t`` at ``rate_hz``."""

    rate_hz: float
    t: FloatArray
    drones: dict[str, Samples]


def fine_samples(plan: Plan, rate_hz: float = DEFAULT_RATE_HZ) -> FineSamples:
    """Re-sample every drone from its waypoints, from the earliest start to the latest end.

    Outside its own span a drone holds its first/last waypoint (the primitive's
    evaluation clamps), which is where it waits before starting and stays after landing.
    """
    if not (math.isfinite(rate_hz) and rate_hz > 0):
        raise ValueError(f"Expected rate_hz > 0, got {rate_hz}.")
    start = min(d.waypoints.start_time_s for d in plan.drones)
    end = max(d.waypoints.end_time_s for d in plan.drones)
    samples = ((end - start) * rate_hz + 1) * len(plan.drones)
    if samples > MAX_FINE_SAMPLES:
        from stlmission.errors import InputError

        raise InputError(
            f"--rate-hz: {rate_hz:g} Hz over {end - start:g} s x {len(plan.drones)} drones is "
            f"{samples:,.0f} samples (about {samples * BYTES_PER_FINE_SAMPLE / 1e9:,.1f} GB), "
            f"more than the limit of {MAX_FINE_SAMPLES:,}"
        )
    count = max(1, math.ceil((end - start) * rate_hz - 1e-9))
    t = start + np.arange(count + 1) / rate_hz
    t[-1] = end  # the last sample is the end exactly, whatever the rate
    return FineSamples(rate_hz, t, {d.name: d.waypoints.evaluate(t) for d in plan.drones})


def _within(value: float, limit: float) -> bool:
    return value <= limit * (1.0 + LIMIT_RTOL) + LIMIT_ATOL


def _dynamics_checks(plan: Plan, fine: FineSamples) -> tuple[DynamicsCheck, ...]:
    checks = []
    for d in plan.drones:
        s = fine.drones[d.name]
        w = d.waypoints
        abs_v, abs_a = np.abs(s.v), np.abs(s.a)
        iv, ia = abs_v.argmax(axis=0), abs_a.argmax(axis=0)
        peak_v, peak_a = abs_v.max(axis=0), abs_a.max(axis=0)
        exact_v, exact_a = w.peak_abs_velocity(), w.peak_abs_acceleration()
        # Segment k is evaluated from v_k and Δ_k alone, so its end velocity is
        # v_k + (15/8)Δ_k/T whatever v_{k+1} says; include it in case they disagree.
        end_v = np.abs(w.velocities[:-1] + VELOCITY_GAIN * w.deltas / w.segment_time_s)
        worst_v = np.maximum(np.maximum(peak_v, exact_v), end_v.max(axis=0))
        worst_a = np.maximum(peak_a, exact_a)
        residual = w.dynamics_residual()
        vmax, amax = d.limits.max_velocity_mps, d.limits.max_acceleration_mps2
        passed = (
            all(_within(float(worst_v[j]), vmax[j]) for j in range(3))
            and all(_within(float(worst_a[j]), amax[j]) for j in range(3))
            and residual <= CONTINUITY_TOL_MPS
        )
        checks.append(
            DynamicsCheck(
                drone=d.name,
                passed=passed,
                max_velocity_mps=_vec(vmax),
                peak_velocity_mps=_vec(peak_v),
                peak_velocity_time_s=_vec(fine.t[iv]),
                exact_peak_velocity_mps=_vec(exact_v),
                max_acceleration_mps2=_vec(amax),
                peak_acceleration_mps2=_vec(peak_a),
                peak_acceleration_time_s=_vec(fine.t[ia]),
                exact_peak_acceleration_mps2=_vec(exact_a),
                continuity_residual_mps=residual,
            )
        )
    return tuple(checks)


def box_signed_distance(p: FloatArray, lo: Sequence[float], hi: Sequence[float]) -> FloatArray:
    """Euclidean signed distance from points ``p`` (n, 3) to a box: < 0 inside."""
    lo_a, hi_a = np.asarray(lo, dtype=float), np.asarray(hi, dtype=float)
    centre, half = 0.5 * (lo_a + hi_a), 0.5 * (hi_a - lo_a)
    q = np.abs(p - centre) - half
    outside = np.linalg.norm(np.maximum(q, 0.0), axis=1)
    inside = np.minimum(q.max(axis=1), 0.0)
    result: FloatArray = outside + inside
    return result


def _separation(plan: Plan, fine: FineSamples) -> DistanceCheck:
    required = plan.scene.mission.safety.separation_m
    best: tuple[float, int, tuple[str, ...]] | None = None
    names = [d.name for d in plan.drones]
    for i, a in enumerate(names):
        for b in names[i + 1 :]:
            dist = np.linalg.norm(fine.drones[a].p - fine.drones[b].p, axis=1)
            k = int(dist.argmin())
            if best is None or dist[k] < best[0]:
                best = (float(dist[k]), k, (a, b))
    if best is None:
        return DistanceCheck("separation", True, None, required, None, (), None)
    value, k, pair = best
    return DistanceCheck(
        "separation", _within(required, value), value, required, float(fine.t[k]), pair, None
    )


def _obstacles(plan: Plan, fine: FineSamples) -> DistanceCheck:
    best: tuple[float, int, str, str] | None = None
    for name, s in fine.drones.items():
        for o in plan.scene.obstacles:
            dist = box_signed_distance(s.p, o.lo, o.hi)
            k = int(dist.argmin())
            if best is None or dist[k] < best[0]:
                best = (float(dist[k]), k, name, o.name)
    if best is None:
        return DistanceCheck("obstacles", True, None, 0.0, None, (), None)
    value, k, drone, obstacle = best
    return DistanceCheck(
        "obstacles", value >= 0.0, value, 0.0, float(fine.t[k]), (drone,), obstacle
    )


def _workspace(plan: Plan, fine: FineSamples) -> DistanceCheck:
    ws = plan.scene.mission.workspace
    best: tuple[float, int, str] | None = None
    for name, s in fine.drones.items():
        margin = -box_signed_distance(s.p, ws.lo, ws.hi)
        k = int(margin.argmin())
        if best is None or margin[k] < best[0]:
            best = (float(margin[k]), k, name)
    assert best is not None  # a plan has at least one drone
    value, k, drone = best
    return DistanceCheck(
        "workspace", value >= 0.0, value, 0.0, float(fine.t[k]), (drone,), "workspace"
    )


# --------------------------------------------------------------------------- mesh clearance


def _leaf_boxes(mesh: trimesh.Trimesh, max_leaves: int = 256) -> tuple[FloatArray, FloatArray]:
    """Boxes of a median split of the faces: the mesh lies in their union."""
    triangles = np.asarray(mesh.triangles, dtype=float)
    centroids = triangles.mean(axis=1)
    leaf_size = max(16, math.ceil(len(triangles) / max_leaves))
    stack = [np.arange(len(triangles))]
    los, his = [], []
    while stack:
        idx = stack.pop()
        if len(idx) <= leaf_size:
            pts = triangles[idx].reshape(-1, 3)
            los.append(pts.min(axis=0))
            his.append(pts.max(axis=0))
            continue
        c = centroids[idx]
        axis = int(np.argmax(c.max(axis=0) - c.min(axis=0)))
        order = idx[np.argsort(c[:, axis], kind="stable")]
        half = len(order) // 2
        stack.extend((order[:half], order[half:]))
    return np.array(los), np.array(his)


def _lower_bounds(points: FloatArray, los: FloatArray, his: FloatArray) -> FloatArray:
    """Distance from each point to the nearest leaf box: a lower bound on mesh distance."""
    out = np.empty(len(points))
    chunk = max(1, 1_000_000 // max(1, len(los)))
    for start in range(0, len(points), chunk):
        p = points[start : start + chunk]
        total = np.zeros((len(p), len(los)))
        for j in range(3):  # per axis, to keep the temporaries two-dimensional
            col = p[:, j : j + 1]
            gap = np.maximum(np.maximum(los[:, j] - col, col - his[:, j]), 0.0)
            total += gap * gap
        out[start : start + chunk] = np.sqrt(total.min(axis=1))
    return out


def mesh_clearance(mesh: trimesh.Trimesh, points: FloatArray) -> tuple[float, int, int]:
    """Exact minimum distance from ``points`` (n, 3) to the surface of ``mesh``.

    Returns ``(distance, index of the closest point, number of mesh queries)``. Points
    are visited by increasing lower bound and the search stops once the next bound is
    no smaller than the best distance found, so the result is the true minimum over all
    points while :func:`trimesh.proximity.closest_point` runs on few of them.
    """
    import trimesh

    los, his = _leaf_boxes(mesh)
    # Box bounds on every 8th point only; the others inherit them through the
    # 1-Lipschitz property (lb(p) >= lb(q) - |p - q|) and get their own box bound only
    # when the inherited one cannot rule them out.
    stride = 8
    owner = np.arange(len(points)) // stride
    coarse = np.arange(0, len(points), stride)
    coarse_bounds = _lower_bounds(points[coarse], los, his)
    bounds = coarse_bounds[owner] - np.linalg.norm(points - points[coarse[owner]], axis=1)
    first = int(coarse[np.argmin(coarse_bounds)])
    _, dist0, _ = trimesh.proximity.closest_point(mesh, points[[first]])
    best, best_index = float(dist0[0]), first
    unsure = np.flatnonzero(bounds < best)
    bounds[unsure] = _lower_bounds(points[unsure], los, his)
    order = np.argsort(bounds, kind="stable")
    queries, pos, batch = 1, 0, 64
    while pos < len(order) and bounds[order[pos]] < best:
        chunk = order[pos : pos + batch]
        chunk = chunk[bounds[chunk] < best]
        _, dist, _ = trimesh.proximity.closest_point(mesh, points[chunk])
        queries += len(chunk)
        k = int(np.argmin(dist))
        if dist[k] < best:
            best, best_index = float(dist[k]), int(chunk[k])
        pos += batch
        batch = min(4096, batch * 2)
    return best, best_index, queries


def _structure(plan: Plan, fine: FineSamples, mesh: trimesh.Trimesh) -> DistanceCheck:
    required = plan.scene.mission.safety.obstacle_margin_m
    names = list(fine.drones)
    points = np.concatenate([fine.drones[n].p for n in names])
    value, index, _ = mesh_clearance(mesh, points)
    n = len(fine.t)
    drone, k = names[index // n], index % n
    return DistanceCheck(
        "structure",
        _within(required, value),
        value,
        required,
        float(fine.t[k]),
        (drone,),
        "structure",
    )


def structure_mesh_of(plan: Plan, mesh_path: str | Path | None = None) -> trimesh.Trimesh:
    """The real structure mesh of the plan's scene (or the file ``mesh_path``, in metres).

    Raises
    ------
    GeometryError
        The mesh cannot be rebuilt or loaded.
    """
    import trimesh

    from stlmission.errors import GeometryError

    if mesh_path is not None:
        import io

        from stlmission._files import read_input_bytes

        data = read_input_bytes(mesh_path)  # a regular file: a FIFO must not block
        kind = Path(mesh_path).suffix.lower().lstrip(".") or "stl"
        try:
            loaded = trimesh.load(io.BytesIO(data), file_type=kind, force="mesh")
        except Exception as exc:  # trimesh raises many kinds
            raise GeometryError(f"{mesh_path}: cannot load the mesh: {exc}") from None
        if not isinstance(loaded, trimesh.Trimesh) or len(loaded.faces) == 0:
            raise GeometryError(f"{mesh_path}: no triangles in the mesh")
        file_mesh: trimesh.Trimesh = loaded
        return file_mesh
    from stlmission.geometry import structure_mesh

    mesh: trimesh.Trimesh = structure_mesh(plan.scene)
    return mesh


# --------------------------------------------------------------------------- durations


def _durations(plan: Plan, fine: FineSamples) -> Durations:
    mission = plan.scene.mission
    half = mission.home_half_size_m
    step = np.diff(fine.t, append=fine.t[-1])  # sample i stands for [t_i, t_{i+1})
    per_drone = []
    for d in plan.drones:
        s = fine.drones[d.name]
        start = d.waypoints.start_time_s
        windows = [w for w in plan.windows if w.drone == d.name]
        task_time = float(sum(w.end_s - w.start_s for w in windows))
        try:
            home = np.asarray(mission.drone(d.name).home_m)
        except KeyError:
            home = None
        arrival: float | None = None
        if home is not None:
            inside = np.all(np.abs(s.p - home) <= half + 1e-9, axis=1)
            if inside[-1]:
                outside = np.flatnonzero(~inside)
                arrival = float(fine.t[outside[-1] + 1]) if len(outside) else float(fine.t[0])
        end = arrival if arrival is not None else float(fine.t[-1])
        active = (fine.t >= start) & (fine.t < end)
        in_task = np.zeros(len(fine.t), dtype=bool)
        for w in windows:
            in_task |= (fine.t >= w.start_s) & (fine.t < w.end_s)
        slow = np.linalg.norm(s.v, axis=1) < IDLE_SPEED_MPS
        idle = float(step[active & ~in_task & slow].sum())
        transit = float(step[active & ~in_task & ~slow].sum())
        distance = float(np.linalg.norm(np.diff(s.p, axis=0), axis=1).sum())
        per_drone.append(
            DroneDuration(
                drone=d.name,
                start_s=start,
                arrival_home_s=arrival,
                duration_s=None if arrival is None else arrival - start,
                distance_m=distance,
                tasks=len(windows),
                task_time_s=task_time,
                transit_time_s=transit,
                idle_time_s=idle,
            )
        )
    arrivals = [x.arrival_home_s for x in per_drone]
    overall = (
        None
        if any(a is None for a in arrivals)
        else max(a for a in arrivals if a is not None) - min(x.start_s for x in per_drone)
    )
    tasks = tuple(
        TaskTime(w.task, w.kind, w.drone, w.start_s, w.end_s, w.end_s - w.start_s)
        for w in sorted(plan.windows, key=lambda w: (w.start_s, w.drone, w.task))
    )
    return Durations(mission.horizon_s, overall, tuple(per_drone), tasks)


def mission_durations(plan: Plan, rate_hz: float = DEFAULT_RATE_HZ) -> Durations:
    """Durations of ``plan`` alone (see the module docstring for the rules)."""
    return _durations(plan, fine_samples(plan, rate_hz))


# --------------------------------------------------------------------------- report


def _reason(
    robustness: float, threshold: float, clauses: Sequence[ClauseResult], checks: Checks
) -> str | None:
    problems: list[str] = []
    failing = [c for c in clauses if not c.satisfied]
    failing.sort(key=lambda c: -math.inf if c.robustness is None else c.robustness)
    for c in failing:
        who = ", ".join(c.drones) or c.drone or "-"
        rho = "-inf" if c.robustness is None else f"{c.robustness:.4g}"
        problems.append(
            f"clause {c.name} ({c.kind}, {who}) robustness {rho} < {threshold:g} "
            f"at t = {c.worst_time_s:.2f} s"
        )
    if not problems and robustness < threshold:
        problems.append(f"robustness {robustness:.4g} < {threshold:g}")
    for dyn in checks.dynamics:
        if not dyn.passed:
            problems.append(_dynamics_reason(dyn))
    for dist in checks.distances:
        if not dist.passed and dist.min_m is not None:
            who = "–".join(dist.drones)
            against = f" to {dist.against}" if dist.against else ""
            problems.append(
                f"{dist.name} {who}{against} {dist.min_m:.4g} m < {dist.required_m:g} m "
                f"at t = {dist.time_s:.2f} s"
            )
    if not problems:
        return None
    more = f" (and {len(problems) - 1} more)" if len(problems) > 1 else ""
    return problems[0] + more


def _dynamics_reason(dyn: DynamicsCheck) -> str:
    axes = "xyz"
    for j in range(3):
        peak = max(dyn.peak_velocity_mps[j], dyn.exact_peak_velocity_mps[j])
        if not _within(peak, dyn.max_velocity_mps[j]):
            return (
                f"velocity {dyn.drone} |v_{axes[j]}| {peak:.4g} m/s > "
                f"{dyn.max_velocity_mps[j]:g} m/s at t = {dyn.peak_velocity_time_s[j]:.2f} s"
            )
    for j in range(3):
        peak = max(dyn.peak_acceleration_mps2[j], dyn.exact_peak_acceleration_mps2[j])
        if not _within(peak, dyn.max_acceleration_mps2[j]):
            return (
                f"acceleration {dyn.drone} |a_{axes[j]}| {peak:.4g} m/s² > "
                f"{dyn.max_acceleration_mps2[j]:g} m/s² at t = "
                f"{dyn.peak_acceleration_time_s[j]:.2f} s"
            )
    return (
        f"dynamics {dyn.drone}: waypoint velocities off the primitive's dynamics by "
        f"{dyn.continuity_residual_mps:.3g} m/s"
    )


def make_report(
    plan: Plan,
    *,
    rate_hz: float = DEFAULT_RATE_HZ,
    mesh: trimesh.Trimesh | None = None,
    mesh_path: str | Path | None = None,
    check_structure: bool = True,
    source: str = "plan",
) -> Report:
    """Re-check ``plan`` independently (see the module docstring for every rule).

    Parameters
    ----------
    plan : Plan
        The plan to verify.
    rate_hz : float
        Fine re-sampling rate of the independent checks.
    mesh : trimesh.Trimesh, optional
        The structure mesh in world coordinates (metres); by default it is rebuilt from
        the plan's scene, or loaded from ``mesh_path``.
    mesh_path : path, optional
        A mesh file (metres, world frame) to check clearance against.
    source : str
        The plan's file name, for error messages.
    check_structure : bool
        Measure the clearance to the structure mesh at all. When the mesh cannot be
        obtained (a mesh mission's file is not found) the report fails: a certificate
        without the clearance check would not be one.

    Raises
    ------
    SpecError
        The plan's formula cannot be evaluated on its trajectories.
    GeometryError
        ``mesh_path`` does not load, or the scene's mesh file is not found or changed.
    """
    clock = time.perf_counter
    t0 = clock()
    evaluation, notes = evaluate_clauses(plan, source)
    t1 = clock()
    fine = fine_samples(plan, rate_hz)
    dynamics = _dynamics_checks(plan, fine)
    separation = _separation(plan, fine)
    obstacles = _obstacles(plan, fine)
    workspace = _workspace(plan, fine)
    t2 = clock()
    structure: DistanceCheck | None = None
    if check_structure:
        if mesh is None:
            from stlmission.errors import GeometryError

            try:
                mesh = structure_mesh_of(plan, mesh_path)
            except GeometryError as exc:
                if mesh_path is not None:
                    raise
                # No certificate without the clearance check: say what is missing.
                raise GeometryError(
                    f"{exc}; the structure clearance cannot be checked without it: run from "
                    "the mission's folder or give the mesh with --mesh"
                ) from None
        if mesh is not None:
            structure = _structure(plan, fine, mesh)
    t3 = clock()
    checks = Checks(rate_hz, len(fine.t), dynamics, separation, obstacles, structure, workspace)
    durations = _durations(plan, fine)
    rho = evaluation.robustness
    satisfied = bool(rho >= plan.threshold and checks.passed)
    reason = None if satisfied else _reason(rho, plan.threshold, evaluation.clauses, checks)
    return Report(
        mission=plan.scene.mission.name,
        formula=plan.formula,
        sample_period_s=plan.sample_period_s,
        threshold=plan.threshold,
        robustness=_finite_or_none(rho),
        satisfied=satisfied,
        reason=reason,
        clauses=evaluation.clauses,
        checks=checks,
        durations=durations,
        solver=plan.solver.to_dict(),
        plan_claim={
            "robustness": plan.robustness,
            "satisfied": plan.satisfied,
            "reason": plan.reason,
            "mode": plan.mode,
        },
        notes=tuple(notes),
        timings={
            "robustness_s": t1 - t0,
            "checks_s": t2 - t1,
            "structure_s": t3 - t2,
            "total_s": clock() - t0,
        },
    )


# --------------------------------------------------------------------------- text output


def _fmt(value: float | None, digits: int = 4) -> str:
    return "—" if value is None else f"{value:.{digits}g}"


def _mark(ok: bool) -> str:
    return "✓" if ok else "✗"


def _tables(report: Report) -> Iterator[tuple[str, list[str], list[list[str]]]]:
    yield (
        "Clauses",
        ["clause", "kind", "drone", "robustness (m)", "worst t (s)", "ok"],
        [
            [
                c.name,
                c.kind,
                ", ".join(c.drones) or (c.drone or "—"),
                _fmt(c.robustness),
                f"{c.worst_time_s:.2f}",
                _mark(c.satisfied),
            ]
            for c in report.clauses
        ],
    )
    rows = []
    for d in report.checks.dynamics:
        vmax = max(
            max(p, e) / lim
            for p, e, lim in zip(d.peak_velocity_mps, d.exact_peak_velocity_mps, d.max_velocity_mps)
        )
        amax = max(
            max(p, e) / lim
            for p, e, lim in zip(
                d.peak_acceleration_mps2, d.exact_peak_acceleration_mps2, d.max_acceleration_mps2
            )
        )
        peaks_v = "/".join(f"{v:.3g}" for v in d.exact_peak_velocity_mps)
        limits_v = "/".join(f"{v:g}" for v in d.max_velocity_mps)
        peaks_a = "/".join(f"{v:.3g}" for v in d.exact_peak_acceleration_mps2)
        limits_a = "/".join(f"{v:g}" for v in d.max_acceleration_mps2)
        rows.append(
            [
                f"velocity {d.drone} (x/y/z)",
                f"{peaks_v} m/s",
                f"≤ {limits_v}",
                f"{100 * vmax:.0f}% of limit",
                _mark(vmax <= 1 + LIMIT_RTOL),
            ]
        )
        rows.append(
            [
                f"acceleration {d.drone} (x/y/z)",
                f"{peaks_a} m/s²",
                f"≤ {limits_a}",
                f"{100 * amax:.0f}% of limit",
                _mark(amax <= 1 + LIMIT_RTOL),
            ]
        )
    for c in report.checks.distances:
        who = "–".join(c.drones)
        where = "" if c.time_s is None else f"{who} at {c.time_s:.2f} s"
        if c.against and c.against not in ("structure", "workspace"):
            where += f" ({c.against})"
        label = {
            "obstacles": "obstacle box clearance",
            "structure": "structure clearance",
            "workspace": "workspace margin",
            "separation": "separation",
        }[c.name]
        value = "—" if c.min_m is None else f"{c.min_m:.4g} m"
        rows.append([label, value, f"≥ {c.required_m:g} m", where, _mark(c.passed)])
    yield (
        f"Checks (re-sampled at {report.checks.rate_hz:g} Hz)",
        ["check", "value", "limit", "where", "ok"],
        rows,
    )
    dur = report.durations
    yield (
        "Durations",
        [
            "drone",
            "home at (s)",
            "duration (s)",
            "distance (m)",
            "tasks",
            "task (s)",
            "transit (s)",
            "idle (s)",
        ],
        [
            [
                d.drone,
                _fmt(d.arrival_home_s),
                _fmt(d.duration_s),
                f"{d.distance_m:.4g}",
                str(d.tasks),
                f"{d.task_time_s:.4g}",
                f"{d.transit_time_s:.4g}",
                f"{d.idle_time_s:.4g}",
            ]
            for d in dur.drones
        ],
    )


def _headline(report: Report) -> list[str]:
    verdict = "SATISFIED" if report.satisfied else "NOT SATISFIED"
    claim = report.plan_claim.get("robustness")
    solver = report.solver
    lines = [
        f"Mission {report.mission}: {verdict}",
        f"Robustness {_fmt(report.robustness)} m (threshold ζ = {report.threshold:g}; the plan "
        f"claimed {_fmt(claim)}); solver {solver.get('name')} {solver.get('status')} after "
        f"{solver.get('iterations')} iterations",
        f"Mission duration {_fmt(report.durations.overall_s)} s of the horizon "
        f"{report.durations.horizon_s:g} s",
    ]
    if report.reason:
        lines.append(f"Reason: {report.reason}")
    lines.extend(f"Note: {n}" for n in report.notes)
    return lines


def format_text(report: Report) -> str:
    """A plain-text summary with aligned tables."""
    out = _headline(report)
    for title, header, rows in _tables(report):
        widths = [max(len(r[i]) for r in [header, *rows]) for i in range(len(header))]
        out += ["", title]
        for row in [header, *rows]:
            out.append("  " + "  ".join(cell.ljust(w) for cell, w in zip(row, widths)).rstrip())
    return "\n".join(out) + "\n"


def format_markdown(report: Report) -> str:
    """A Markdown summary (pipe tables) to paste into a review."""
    head = _headline(report)
    out = [f"## {head[0]}", "", *(f"- {line}" for line in head[1:])]
    for title, header, rows in _tables(report):
        out += [
            "",
            f"### {title}",
            "",
            "| " + " | ".join(header) + " |",
            "|" + "|".join("---" for _ in header) + "|",
        ]
        out += ["| " + " | ".join(cell.replace("|", "\\|") for cell in row) + " |" for row in rows]
    return "\n".join(out) + "\n"


def render(report: Report, fmt: str) -> str:
    """The report as ``text`` or ``markdown``."""
    if fmt == "text":
        return format_text(report)
    if fmt == "markdown":
        return format_markdown(report)
    raise ValueError(f"Expected text or markdown, got {fmt!r}.")
