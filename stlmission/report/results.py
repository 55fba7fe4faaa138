"""The report's result classes: clause results, independent checks, durations, the report.

Plain frozen dataclasses, written and read by :mod:`stlmission.kernel.artefacts.codec`: their
fields are the layout of report.json (``tests/test_codec.py`` checks them against the
JSON Schema ``report-1.json``). The rules that fill them are in :mod:`stlmission.report`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from stlmission.camera.coverage import TaskCoverage
from stlmission.kernel.artefacts.codec import JsonCodec, meta, omit_none
from stlmission.model.endurance import Airborne
from stlmission.model.verdict import verdict

Vec3 = tuple[float, float, float]


@dataclass(frozen=True)
class ClauseResult(JsonCodec):
    """Exact robustness of one top-level clause at the mission start.

    ``robustness`` is the certified one, between samples too; ``sampled_robustness`` the
    one at the samples (``None`` in reports before schema 1.2). Either is ``None`` only
    for a trivially true/false clause (±∞). ``satisfied``: ``robustness >= 0``;
    ``within_margin``: ``robustness >= ζ`` (``None`` in reports before 1.3, whose
    ``satisfied`` meant that). ``worst_time_s`` is the worst sample.
    """

    name: str
    kind: str
    drone: str | None
    drones: tuple[str, ...]
    robustness: float | None
    satisfied: bool
    worst_time_s: float
    sampled_robustness: float | None = None
    within_margin: bool | None = None


@dataclass(frozen=True)
class DynamicsCheck(JsonCodec):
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


@dataclass(frozen=True)
class DistanceCheck(JsonCodec):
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


@dataclass(frozen=True)
class Checks(JsonCodec):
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
    #: Each drone with an ``endurance_s``: its airborne time on the fine samples.
    endurance: tuple[Airborne, ...] = ()

    #: Written beside the fields, ignored on reading.
    __json_derived__ = ("passed",)

    @property
    def distances(self) -> tuple[DistanceCheck, ...]:
        found = (self.separation, self.obstacles, self.structure, self.workspace)
        return tuple(c for c in found if c is not None)

    @property
    def passed(self) -> bool:
        return (
            all(c.passed for c in self.dynamics)
            and all(c.passed for c in self.distances)
            and all(a.passed for a in self.endurance)
        )


@dataclass(frozen=True)
class DroneDuration(JsonCodec):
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


@dataclass(frozen=True)
class TaskTime(JsonCodec):
    """One planned task window."""

    task: str
    kind: str
    drone: str
    start_s: float
    end_s: float
    duration_s: float


@dataclass(frozen=True)
class Durations(JsonCodec):
    """Mission duration (``None`` if some drone never gets home to stay) and its parts."""

    horizon_s: float
    overall_s: float | None
    drones: tuple[DroneDuration, ...]
    tasks: tuple[TaskTime, ...]


def _empty(value: Any, owner: Any) -> bool:
    return not value


@dataclass(frozen=True)
class FlightClause(JsonCodec):
    """One clause of the flown plan: planned robustness, the worst of the flights, the
    largest loss (planned − flown) and the extra margin δ the plan was refined with."""

    name: str
    kind: str
    planned_robustness: float
    worst_flown_robustness: float
    max_loss_m: float
    margin_m: float


@dataclass(frozen=True)
class FlightRound(JsonCodec):
    """One plan → fly round: the plan's certified robustness, what its flights kept and
    the per-clause margins δ_c it was refined with."""

    round: int
    planned_robustness: float
    flown_lower_bound: float
    passes: int
    within_margin: int
    worst_clause: str
    clause_margins_m: dict[str, float]


@dataclass(frozen=True)
class FlightCheck(JsonCodec):
    """The report's flight section (``run`` with a mission ``flight`` section).

    ``flown_lower_bound`` is the lowest flown robustness of the ``flights`` flights of
    the plan reported; ``kept`` says every flight kept ρ >= ζ; ``statement`` is the
    scenario / Clopper–Pearson bound on a flight failing (ρ < 0) in that envelope
    (:mod:`stlmission.fly.margin`). ``rounds`` are every plan flown, the reported plan
    the one with the highest lower bound.
    """

    vehicle: str
    controller: str
    wind: str
    flights: int
    confidence: float
    threshold: float
    passes: int
    within_margin: int
    flown_lower_bound: float
    worst_clause: str
    max_tracking_error_m: float
    failure_probability_at_most: float
    statement: str
    kept: bool
    reason: str | None
    clauses: tuple[FlightClause, ...]
    rounds: tuple[FlightRound, ...]

    def summary(self) -> str:
        verdict = "keeps" if self.kept else "does NOT keep"
        rounds = len(self.rounds)
        return (
            f"flight on {self.vehicle} ({self.controller}), {self.wind}: the plan {verdict} "
            f"ζ {self.threshold:g} in flight: {self.within_margin}/{self.flights} flights "
            f"keep ρ ≥ ζ, {self.passes} keep ρ ≥ 0, flown lower bound "
            f"{self.flown_lower_bound:.4g} (worst clause {self.worst_clause}) after {rounds} "
            f"round{'s' if rounds > 1 else ''}; {self.statement}"
        )


@dataclass(frozen=True)
class Report(JsonCodec):
    """The verdict on a plan: exact robustness, independent checks and durations.

    ``robustness`` is certified on the continuous trajectory (between samples),
    ``sampled_robustness`` at the samples (``None`` before schema 1.2); the verdict is
    judged on ``robustness``: ``satisfied`` is ``robustness >= 0`` and every independent
    check passed, ``within_margin`` ``robustness >= ζ`` and every check passed (``None``
    in reports before 1.3, whose ``satisfied`` meant that); exit 0 only within margin.

    ``plan_claim`` is what the plan itself claimed (its robustness, satisfied flag and
    reason), so a disagreement with the re-check is visible. ``timings`` are wall-clock
    seconds, excluded from comparisons (and the only non-deterministic field).
    """

    mission: str
    formula: str
    sample_period_s: float
    threshold: float = field(metadata=meta(key="robustness_threshold"))
    robustness: float | None
    satisfied: bool
    reason: str | None
    clauses: tuple[ClauseResult, ...]
    checks: Checks
    durations: Durations
    solver: dict[str, Any]
    plan_claim: dict[str, Any] = field(metadata=meta(key="plan"))
    notes: tuple[str, ...] = ()
    timings: dict[str, float] = field(default_factory=dict, compare=False)
    #: Per task, the surface its photos resolve (:mod:`stlmission.camera.coverage`).
    coverage: tuple[TaskCoverage, ...] = field(default=(), metadata=meta(omit_if=_empty))
    sampled_robustness: float | None = None
    within_margin: bool | None = None
    flight: FlightCheck | None = field(default=None, metadata=meta(omit_if=omit_none))

    @property
    def passed(self) -> bool:
        """Within margin: ``report`` and ``run`` exit 0."""
        return bool(self.within_margin)

    def verdict(self) -> str:
        """'satisfied and within margin', 'satisfied but not within margin' or 'NOT
        satisfied' (:mod:`stlmission.model.verdict`)."""
        return verdict(self.satisfied, self.passed)

    def failure(self) -> str:
        """Why the report did not pass, in one line starting with its verdict."""
        return f"the plan is {self.verdict()}: {self.reason}"

    def summary(self) -> str:
        """One line: the verdict, robustness and the main numbers."""
        rho = "n/a" if self.robustness is None else f"{self.robustness:.4g}"
        if self.sampled_robustness is not None:
            rho += f" between samples, {self.sampled_robustness:.4g} at the samples"
        said = self.verdict() + ("" if self.reason is None else f" ({self.reason})")
        sep = self.checks.separation.min_m
        sep_text = "" if sep is None else f", min separation {sep:.3g} m"
        overall = self.durations.overall_s
        dur = "never home" if overall is None else f"{overall:.4g} s"
        ok = sum(bool(c.within_margin) for c in self.clauses)
        checks = "passed" if self.checks.passed else "FAILED"
        # A check that could not run must not read as a pass.
        unchecked = (
            ""
            if self.checks.structure is not None
            else (" (structure clearance NOT checked: no mesh; see notes, or pass --mesh)")
        )
        return (
            f"report {said}: robustness {rho} (ζ {self.threshold:g}), "
            f"{ok}/{len(self.clauses)} clauses within margin, checks {checks}{unchecked}"
            f"{sep_text}, mission duration {dur}"
        )


def _vec(values: Any) -> Vec3:
    x, y, z = (float(v) for v in values)
    return (x, y, z)


def _finite_or_none(value: float) -> float | None:
    return float(value) if math.isfinite(value) else None
