"""The plan: every drone's trajectory, the formula it was optimised for, and its robustness.

``plan.json`` is read by external tools, so these names are stable (documented in the
README): top-level ``robustness`` (exact robustness of the full mission formula),
``satisfied`` (robustness >= 0) and ``within_margin`` (robustness >= ζ, since 1.7; before,
``satisfied`` meant that), ``formula`` (text, parseable by :mod:`stlmission.maths.stl`),
``regions`` (the named boxes and segments the formula refers to), and per drone
``drones[i].name``, ``drones[i].limits``, ``drones[i].waypoints.segment_time_s``,
``drones[i].waypoints.start_time_s``, ``drones[i].waypoints.positions`` ((N+1)×3, m) and
``drones[i].waypoints.velocities`` ((N+1)×3, m/s), from which anyone can rebuild the
trajectory with the primitive of :mod:`stlmission.maths.dynamics`. ``drones[i].samples``
holds the same trajectory sampled every ``sample_period_s`` (t, p, v, a) for tools that
do not want to implement the primitive; it is derived, and ignored on reading. A plan
made by ``stlmission replan`` also has a ``replan`` section (:class:`ReplanSection`).

Every class here is written and read by :mod:`stlmission.kernel.artefacts.codec`, so its
fields *are* the layout (``tests/test_codec.py`` checks them against the JSON Schema).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from stlmission.kernel._types import FloatArray
from stlmission.kernel.artefacts.codec import JsonCodec, decode, encode, meta, omit_none
from stlmission.kernel.errors import InputError
from stlmission.maths.dynamics import (
    DEFAULT_RATE_HZ,
    Heading,
    Limits,
    Samples,
    Waypoints,
    rate_times,
)
from stlmission.maths.stl.environment import Environment
from stlmission.model.aiming import gimbal_pitch
from stlmission.model.camera import Photo
from stlmission.model.labels import ClauseLabel, TaskWindow
from stlmission.model.scene import Scene
from stlmission.model.verdict import compared, is_satisfied, is_within_margin, verdict


@dataclass(frozen=True)
class DronePlan(JsonCodec):
    """One drone's limits and trajectory.

    In plan.json it also carries ``samples`` (:meth:`samples_dict`), derived from the
    waypoints and the plan's sample period, and ignored on reading.
    """

    name: str
    limits: Limits
    waypoints: Waypoints
    #: The planned yaw of a camera mission (:mod:`stlmission.camera.heading`).
    heading: Heading | None = field(default=None, metadata=meta(omit_if=omit_none))

    def samples_dict(self, sample_period_s: float, plan: Plan | None = None) -> dict[str, Any]:
        """The trajectory sampled every ``sample_period_s``: ``{period_s, t, p, v, a}``,
        with ``yaw_rad`` and ``gimbal_pitch_rad`` for a drone with a heading (the
        gimbal pitch from ``plan``'s geometry, :func:`stlmission.model.aiming.gimbal_pitch`)."""
        samples = self.waypoints.sample(sample_period_s)
        out: dict[str, Any] = {
            "period_s": sample_period_s,
            "t": samples.t,
            "p": samples.p,
            "v": samples.v,
            "a": samples.a,
        }
        if self.heading is not None and plan is not None:
            w = self.waypoints
            out["yaw_rad"] = self.heading.evaluate(samples.t).yaw
            out["gimbal_pitch_rad"] = gimbal_pitch(
                plan.scene,
                plan.windows,
                self.name,
                samples.p,
                samples.t,
                (w.start_time_s, w.end_time_s),
            )
        return out


def _encode_drones(drones: tuple[DronePlan, ...], plan: Plan) -> list[dict[str, Any]]:
    return [{**d.to_dict(), "samples": d.samples_dict(plan.sample_period_s, plan)} for d in drones]


@dataclass(frozen=True)
class SolverStats(JsonCodec):
    """What the trajectory optimiser reported."""

    name: str
    status: str
    success: bool
    iterations: int
    objective: float | None


# ---------------------------------------------------------------- the replan section


@dataclass(frozen=True)
class ReplanAttempt(JsonCodec):
    """One try of :func:`stlmission.replanning.policy.assured_replan`: ``robustness`` is
    ``None`` if it failed. ``wall_s`` goes under the artefact's ``timings``, not here."""

    label: str
    robustness: float | None
    wall_s: float = field(default=0.0, compare=False, metadata=meta(skip=True))
    error: str | None = None


@dataclass(frozen=True)
class ReplanWarning(JsonCodec):
    """The adopted replan is below ζ: its worst clause and the shortfall in metres."""

    time_s: float
    robustness_m: float
    threshold_m: float
    clause: str
    drone: str | None
    clause_robustness_m: float
    shortfall_m: float
    limited_by_start: bool = False

    #: Written after the fields, ignored on reading.
    __json_derived__ = ("message",)

    @property
    def message(self) -> str:
        """The operator's one-line warning."""
        who = f" ({self.drone})" if self.drone else ""
        why = "; set by the start state, no retry can help" if self.limited_by_start else ""
        return (
            f"WARNING: the replan from t = {self.time_s:g} s is adopted below the threshold: "
            f"robustness {self.robustness_m:.4g} m < {self.threshold_m:g} m, worst clause "
            f"{self.clause}{who} at {self.clause_robustness_m:.4g} m, "
            f"{self.shortfall_m:.4g} m short{why}"
        )


@dataclass(frozen=True)
class ImpossibleTask(JsonCodec):
    """A task a replan cannot do any more, and why."""

    task: str
    reason: str


@dataclass(frozen=True)
class ReplanRoute(JsonCodec):
    """A drone's re-allocated tour: free from ``available_s``, home at ``return_s``
    (absolute times)."""

    drone: str
    available_s: float
    tasks: tuple[str, ...]
    return_s: float


@dataclass(frozen=True)
class ReplanAllocation(JsonCodec):
    """How the remaining tasks were re-allocated."""

    method: str
    routes: tuple[ReplanRoute, ...]


def _no_attempts(value: Any, section: ReplanSection) -> bool:
    return section.attempts is None


@dataclass(frozen=True)
class ReplanSection(JsonCodec):
    """The ``replan`` section of a plan made by ``stlmission replan``: the plan continues
    its parent (provenance input ``plan``) from ``start_time_s`` after ``event`` (the
    normalised event, as hashed in the provenance input ``event``).

    ``attempts`` and ``warning`` are written by the retry policy
    (:mod:`stlmission.replanning.policy`) and absent from a plain replan.
    """

    start_time_s: float
    event: dict[str, Any]
    done_tasks: tuple[str, ...]
    lost_drones: tuple[str, ...]
    remaining_tasks: tuple[str, ...]
    impossible_tasks: tuple[ImpossibleTask, ...]
    stretch_factor: float
    allocation: ReplanAllocation
    attempts: tuple[ReplanAttempt, ...] | None = field(
        default=None, metadata=meta(omit_if=omit_none)
    )
    warning: ReplanWarning | None = field(default=None, metadata=meta(omit_if=_no_attempts))


# ------------------------------------------------------------------------- the plan


def _no_photos(value: Any, plan: Plan) -> bool:
    return not value


@dataclass(frozen=True)
class Plan(JsonCodec):
    """A refined multi-drone plan and its certificate.

    ``robustness`` is the certified robustness of the full mission formula, ``formula``,
    on the continuous trajectory (between samples too: the lower bound of
    :mod:`stlmission.maths.stl.continuous`, exact for the fixed spec);
    ``sampled_robustness`` is its exact discrete-time robustness on the samples every
    ``sample_period_s`` (``None`` in plans before schema 1.6, whose ``robustness`` is
    that). ``satisfied`` is ``robustness >= 0``, ``within_margin`` ``robustness >=
    threshold`` (:mod:`stlmission.model.verdict`); ``reason`` is ``None`` only when the
    plan :attr:`passed`: within margin, the solver converged and no time limit ran out.
    ``initial_robustness`` is the same measure for the allocation's initial guess.
    ``regions`` are the named regions the formula refers to; ``replan`` is set in a
    plan made by ``replan``;
    ``photos`` are a camera mission's photo triggers and poses.

    ``clauses`` names the formula's top-level operands in order (name, kind, drone and,
    for a home clause, the time from which the drone stays home; see
    :func:`stlmission.spec.fixed_spec`). Plans before schema 1.5 have none: their
    formula is the mission spec of :func:`stlmission.spec.build_spec`.
    """

    scene: Scene
    mode: str
    formula: str
    regions: Environment
    windows: tuple[TaskWindow, ...]
    drones: tuple[DronePlan, ...] = field(metadata=meta(encode=_encode_drones))
    sample_period_s: float
    robustness: float
    threshold: float = field(metadata=meta(key="robustness_threshold"))
    initial_robustness: float
    smooth_robustness: float | None
    solver: SolverStats
    reason: str | None = None
    timings: dict[str, float] = field(default_factory=dict, compare=False)
    clauses: tuple[ClauseLabel, ...] = ()
    replan: ReplanSection | None = field(default=None, metadata=meta(omit_if=omit_none))
    #: Every photo of a camera mission (:mod:`stlmission.camera.photos`).
    photos: tuple[Photo, ...] = field(default=(), metadata=meta(omit_if=_no_photos))
    sampled_robustness: float | None = field(default=None, metadata=meta(omit_if=omit_none))

    #: Written beside the fields, ignored on reading (a plan before 1.7 stored
    #: ``satisfied`` meaning within margin and a converged solver: its ``reason`` is
    #: ``None`` exactly then, so :attr:`passed` reads it right).
    __json_derived__ = ("satisfied", "within_margin")

    @property
    def _complete(self) -> bool:
        """No task left out as impossible by a replan (such a plan cannot satisfy the
        mission, whatever its formula for the rest)."""
        return self.replan is None or not self.replan.impossible_tasks

    @property
    def satisfied(self) -> bool:
        """The plan meets its formula (``robustness >= 0``) and leaves no task out."""
        return is_satisfied(self.robustness) and self._complete

    @property
    def within_margin(self) -> bool:
        """The plan meets it with the margin ζ (``robustness >= threshold``) and leaves no
        task out."""
        return is_within_margin(self.robustness, self.threshold) and self._complete

    @property
    def passed(self) -> bool:
        """Within margin and nothing else failed (``reason is None``): exit 0."""
        return self.within_margin and self.reason is None

    def verdict(self) -> str:
        """'satisfied and within margin', 'satisfied but not within margin' or 'NOT
        satisfied' (:mod:`stlmission.model.verdict`)."""
        return verdict(self.satisfied, self.within_margin)

    def failure(self) -> str:
        """Why the plan did not pass, in one line starting with its verdict."""
        because = self.reason or compared(self.robustness, self.threshold)
        return f"the plan is {self.verdict()}: {because}"

    def __post_init__(self) -> None:
        # Callers that build the regions as JSON (``Spec.regions_dict()``) are accepted.
        if not isinstance(self.regions, Environment):
            regions = decode(Environment, self.regions, "$.regions", source="<plan>")
            object.__setattr__(self, "regions", regions)

    def drone(self, name: str) -> DronePlan:
        for d in self.drones:
            if d.name == name:
                return d
        raise KeyError(name)

    def summary(self) -> str:
        verdict = self.verdict() + ("" if self.reason is None else f" ({self.reason})")
        sampled = (
            ""
            if self.sampled_robustness is None
            else f", {self.sampled_robustness:.4g} at the samples"
        )
        return (
            f"plan {verdict}: robustness {self.robustness:.4g} between samples{sampled} "
            f"(ζ {self.threshold:g}, "
            f"initial guess {self.initial_robustness:.4g}); {self.solver.name} "
            f"{self.solver.status} after {self.solver.iterations} iterations"
        )

    def regions_dict(self) -> dict[str, Any]:
        """``regions`` as written in plan.json."""
        out: dict[str, Any] = encode(self.regions)
        return out


#: Most fine drone-samples (duration × rate × drones) of the independent checks, and the
#: memory each takes at the peak (positions, velocities, accelerations, distances).
MAX_FINE_SAMPLES = 20_000_000


BYTES_PER_FINE_SAMPLE = 400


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
        raise InputError(
            f"rate_hz: {rate_hz:g} Hz over {end - start:g} s x {len(plan.drones)} drones is "
            f"{samples:,.0f} samples (about {samples * BYTES_PER_FINE_SAMPLE / 1e9:,.1f} GB), "
            f"more than the limit of {MAX_FINE_SAMPLES:,}"
        )
    t = rate_times(start, end, rate_hz, through_end=True)
    return FineSamples(rate_hz, t, {d.name: d.waypoints.evaluate(t) for d in plan.drones})
