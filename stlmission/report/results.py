"""The report's result classes: clause results, independent checks, durations, the report.

Plain frozen dataclasses with their artefact layout (``to_dict``/``from_dict``); the
rules that fill them are in :mod:`stlmission.report`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

Vec3 = tuple[float, float, float]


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
