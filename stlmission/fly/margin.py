r"""The margin a plan keeps in flight, measured: ``stlmission margin``.

A plan is flown :math:`N` times on one vehicle and controller in a wind envelope —
Dryden gusts of intensity :math:`\sigma` on a mean wind of speed :math:`W` blowing
towards each of the envelope's headings in turn (flight :math:`i` has seed :math:`i`
and heading :math:`h_{i \bmod H}`) — all flights batched
(:func:`stlmission.fly.batch.fly_plan_flights`). For every top-level clause :math:`c` of
the plan's formula, each flight's loss is its planned minus flown exact robustness,
:math:`\ell_{c,i} = \rho_c^{plan} - \rho_c^{flown,i}` (metres); the artefact records the
largest, the mean and the worst flight per clause, which is what tightening a clause by
its measured loss uses.

The statement
-------------
Flights are independent draws from the envelope (the seed draws the gusts, the heading
is cycled). With :math:`k` of :math:`N` flights failing (flown robustness < 0 or a
diverged drone), the one-sided Clopper–Pearson bound gives, with confidence
:math:`1 - \beta`, a failure probability of at most :math:`\varepsilon` with
:math:`\Pr[\mathrm{Bin}(N, \varepsilon) \le k] = \beta`; for :math:`k = 0` that is
:math:`\varepsilon = 1 - \beta^{1/N}` (the scenario bound: :math:`N = 59`, :math:`\beta
= 0.05` gives :math:`\varepsilon = 0.0495`, a 95 %/95 % statement). It holds for that
vehicle model, controller and envelope only, not for winds outside it.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from stlmission.fly.batch import fly_plan_flights
from stlmission.fly.flight import ClauseFlight, FlightOptions, FlightResult
from stlmission.fly.vehicle import Vehicle
from stlmission.fly.wind import WindSpec, parse_wind
from stlmission.kernel.artefacts import make_provenance, validated_document
from stlmission.kernel.artefacts.codec import JsonCodec, JsonWritten, meta, omit_none
from stlmission.kernel.errors import InfeasibleError, InputError
from stlmission.model.plan import Plan

#: Flies flights, each with its own options (wind, seed): ``fly(plan, vehicle, flights)``.
FlyFlights = Callable[[Plan, Vehicle, list[FlightOptions]], list[FlightResult]]


@dataclass(frozen=True)
class WindEnvelope(JsonCodec):
    """Mean wind speed (m/s), Dryden gust intensity σ (m/s) and the headings (deg from
    +x towards +y) the mean wind blows towards; flights cycle over the headings."""

    mean_mps: float
    gust_mps: float
    headings_deg: tuple[float, ...] = (0.0,)

    def __post_init__(self) -> None:
        if not (math.isfinite(self.mean_mps) and self.mean_mps >= 0):
            raise ValueError("Expected mean_mps >= 0.")
        if not (math.isfinite(self.gust_mps) and self.gust_mps >= 0):
            raise ValueError("Expected gust_mps >= 0.")
        if not self.headings_deg or not all(math.isfinite(h) for h in self.headings_deg):
            raise ValueError("Expected at least one finite heading.")

    def wind(self, flight: int) -> WindSpec:
        """The wind of flight ``flight`` (its heading is cycled)."""
        heading = math.radians(self.headings_deg[flight % len(self.headings_deg)])
        if self.mean_mps == 0 and self.gust_mps == 0:
            return WindSpec("none")
        mean = (self.mean_mps * math.cos(heading), self.mean_mps * math.sin(heading), 0.0)
        return WindSpec("dryden", mean, self.gust_mps)

    def text(self) -> str:
        headings = ",".join(f"{h:g}" for h in self.headings_deg)
        return (
            f"Dryden mean {self.mean_mps:g} m/s, gusts σ {self.gust_mps:g} m/s, towards {headings}°"
        )


def parse_envelope(wind: str, headings: str | None) -> WindEnvelope:
    """``--wind`` (``none`` or ``dryden:MEAN,INTENSITY[,HEADING_DEG]``) and ``--headings``
    (degrees, comma-separated; default the wind's own heading) as an envelope.

    Raises
    ------
    InputError
        Bad ``--wind`` text, a constant wind, headings that are not finite numbers.
    """
    spec = parse_wind(wind)
    if spec.kind == "constant":
        raise InputError("wind: margin needs none or dryden:MEAN,INTENSITY[,HEADING_DEG]")
    values: tuple[float, ...] = (math.degrees(math.atan2(spec.mean_mps[1], spec.mean_mps[0])),)
    if headings is not None:
        try:
            values = tuple(float(h) for h in headings.split(","))
        except ValueError:
            raise InputError(
                f"headings: expected degrees separated by commas, got {headings!r}"
            ) from None
        if not all(math.isfinite(h) for h in values):
            raise InputError(f"headings: expected finite degrees, got {headings!r}")
    return WindEnvelope(spec.mean_speed_mps, spec.intensity_mps, values)


def failure_bound(flights: int, failures: int, confidence: float) -> float:
    """Upper bound on the failure probability at ``confidence`` (module docstring)."""
    if not 0 <= failures <= flights or flights < 1:
        raise ValueError("Expected 0 <= failures <= flights and flights >= 1.")
    if not 0.0 < confidence < 1.0:
        raise ValueError("Expected 0 < confidence < 1.")
    if failures == flights:
        return 1.0
    if failures == 0:
        return 1.0 - (1.0 - confidence) ** (1.0 / flights)
    from scipy.stats import beta

    return float(beta.ppf(confidence, failures + 1, flights - failures))


@dataclass(frozen=True)
class ClauseMargin(JsonCodec):
    """One clause over all flights: planned robustness, the worst flown one and the loss."""

    name: str
    kind: str
    drone: str | None
    planned_robustness: float
    worst_flown_robustness: float
    max_loss_m: float
    mean_loss_m: float
    worst_flight: int
    failures: int


@dataclass(frozen=True)
class FlightSummary(JsonCodec):
    """One flight of the study."""

    flight: int
    seed: int
    heading_deg: float
    flown_robustness: float
    satisfied: bool
    within_margin: bool
    max_tracking_error_m: float
    rms_tracking_error_m: float


@dataclass(frozen=True)
class Bound(JsonCodec):
    """The statistical statement of the study (module docstring)."""

    method: str
    confidence: float
    failure_probability_at_most: float
    statement: str


@dataclass(frozen=True)
class WindStep(JsonCodec):
    """One mean wind speed of the search: how many flights kept ρ >= 0, or why the
    vehicle refused the plan in that wind (``refused``)."""

    mean_mps: float
    passes: int
    flights: int
    lowest_flown_robustness: float | None
    refused: str | None = None

    @property
    def held(self) -> bool:
        return self.refused is None and self.passes == self.flights


@dataclass(frozen=True)
class WindSearch(JsonCodec):
    """The largest mean wind the plan holds in (:func:`largest_wind`): every flight of
    ``held_mps`` kept ρ >= 0 and some flight of ``failed_mps`` did not (``None``: the
    search's upper bound held); the same gusts, headings and seeds at every speed."""

    held_mps: float | None
    failed_mps: float | None
    upper_mps: float
    tolerance_mps: float
    steps: tuple[WindStep, ...]

    def text(self) -> str:
        if self.held_mps is None:
            return f"the plan does not hold even in a mean wind of {self.steps[0].mean_mps:g} m/s"
        if self.failed_mps is None:
            return f"the plan holds up to the search's bound, {self.upper_mps:g} m/s mean wind"
        return (
            f"largest mean wind held: {self.held_mps:.3g} m/s (fails at {self.failed_mps:.3g}, "
            f"{len(self.steps)} studies)"
        )


@dataclass(frozen=True, eq=False)
class MarginResult(JsonWritten):
    """The body of ``margin.json`` (written by the artefact codec)."""

    mission: str
    vehicle: Vehicle
    controller: str
    envelope: WindEnvelope = field(metadata=meta(key="wind_envelope"))
    rate_hz: float
    threshold: float = field(metadata=meta(key="robustness_threshold"))
    planned_robustness: float
    flights: tuple[FlightSummary, ...]
    clauses: tuple[ClauseMargin, ...]
    bound: Bound
    timings: dict[str, float] = field(default_factory=dict)
    wind_search: WindSearch | None = field(default=None, metadata=meta(omit_if=omit_none))

    __json_derived__ = ("passes", "within_margin_count", "worst_clause", "max_tracking_error_m")

    @property
    def passes(self) -> int:
        """Flights whose flown trajectory satisfies the specification (ρ ≥ 0)."""
        return sum(f.satisfied for f in self.flights)

    @property
    def within_margin_count(self) -> int:
        """Flights that keep ρ ≥ ζ."""
        return sum(f.within_margin for f in self.flights)

    @property
    def worst_clause(self) -> str | None:
        """The clause whose worst flown robustness is lowest."""
        if not self.clauses:
            return None
        return min(self.clauses, key=lambda c: c.worst_flown_robustness).name

    @property
    def max_tracking_error_m(self) -> float:
        return max(f.max_tracking_error_m for f in self.flights)

    def summary(self) -> str:
        worst = min(self.clauses, key=lambda c: c.worst_flown_robustness)
        return (
            f"margin of {self.mission} on {self.vehicle.name} ({self.controller}), "
            f"{self.envelope.text()}: {self.passes}/{len(self.flights)} flights keep ρ ≥ 0, "
            f"{self.within_margin_count} keep ρ ≥ ζ {self.threshold:g}; worst clause "
            f"{worst.name} (flown {worst.worst_flown_robustness:.4g}, loss up to "
            f"{worst.max_loss_m:.3g} m); max tracking error {self.max_tracking_error_m:.3g} m; "
            f"{self.bound.statement}"
            + ("" if self.wind_search is None else f"; {self.wind_search.text()}")
        )


def _statement(flights: int, failures: int, confidence: float, bound: float, env: str) -> str:
    return (
        f"{flights - failures}/{flights} flights satisfied the spec: with {100 * confidence:g} % "
        f"confidence a flight in this envelope ({env}) fails with probability at most "
        f"{100 * bound:.3g} %"
    )


@dataclass(frozen=True)
class _Scored:
    """What the study keeps of one flight (not its states): its summary, the flown
    robustness of each clause and the planned one."""

    summary: FlightSummary
    clauses: tuple[ClauseFlight, ...]
    planned_robustness: float


def _fly_scored(
    plan: Plan | dict[str, Any],
    vehicle: Vehicle,
    flights: list[FlightOptions],
    fly: FlyFlights,
    headings: tuple[float, ...],
) -> list[_Scored]:
    if isinstance(plan, dict):  # in a worker: the plan travels as its document body
        plan = Plan.from_dict(plan, "margin worker")
    out = []
    for options, r in zip(flights, fly(plan, vehicle, flights)):
        summary = FlightSummary(
            options.seed,
            options.seed,
            headings[options.seed % len(headings)],
            float(r.flown_robustness),
            r.satisfied,
            r.within_margin,
            r.max_tracking_error_m,
            max(d.tracking.rms_m for d in r.drones),
        )
        out.append(_Scored(summary, r.clauses, float(r.planned_robustness)))
    return out


def _fly_all(
    plan: Plan,
    vehicle: Vehicle,
    flights: list[FlightOptions],
    fly: FlyFlights,
    headings: tuple[float, ...],
    jobs: int,
) -> list[_Scored]:
    """Every flight, in ``jobs`` processes (1: here), each process flying one
    contiguous share in one batch. A flight's numbers do not depend on the batch it is
    flown in (:class:`~stlmission.fly.control.ColumnMap`), so neither do the results on
    ``jobs``."""
    jobs = max(1, min(jobs, len(flights)))
    if jobs == 1:
        return _fly_scored(plan, vehicle, flights, fly, headings)
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    bounds = np.linspace(0, len(flights), jobs + 1).round().astype(int)
    shares = [flights[a:b] for a, b in itertools.pairwise(bounds)]
    # spawn: a fresh interpreter per worker, never a fork of this process's state.
    context = multiprocessing.get_context("spawn")
    body = plan.to_dict()
    with ProcessPoolExecutor(max_workers=jobs, mp_context=context) as pool:
        futures = [
            pool.submit(_fly_scored, body, vehicle, share, fly, headings) for share in shares
        ]
        return [scored for future in futures for scored in future.result()]


def measure_margin(
    plan: Plan,
    vehicle: Vehicle,
    envelope: WindEnvelope,
    flights: int,
    controller: str = "dob",
    confidence: float = 0.95,
    rate_hz: float = 100.0,
    progress: Any = None,
    fly: FlyFlights = fly_plan_flights,
    jobs: int = 1,
) -> MarginResult:
    """Fly ``flights`` seeded flights of ``plan`` in ``envelope`` (module docstring).

    ``fly(plan, vehicle, flights)`` flies a list of flights
    (:func:`~stlmission.fly.batch.fly_plan_flights`, rotorpy's model, all in one batch;
    a test may pass a cheaper plant); ``jobs`` processes share the flights (``fly``
    must then be picklable), with the same results as one.

    Raises
    ------
    InfeasibleError
        A drone's limits or plan need more thrust or tilt than the vehicle delivers.
    """
    if flights < 1:
        raise ValueError("Expected flights >= 1.")
    if jobs < 1:
        raise ValueError("Expected jobs >= 1.")
    started = time.perf_counter()
    H = len(envelope.headings_deg)
    options = [
        FlightOptions(rate_hz=rate_hz, wind=envelope.wind(i), seed=i, controller=controller)
        for i in range(flights)
    ]
    results = _fly_all(plan, vehicle, options, fly, envelope.headings_deg, jobs)
    if progress is not None:
        elapsed = time.perf_counter() - started
        for j, heading in enumerate(envelope.headings_deg):
            mine = [r.summary for r in results[j::H]]
            if mine:
                progress(
                    f"  heading {heading:g}°: {len(mine)} flights, "
                    f"{sum(f.satisfied for f in mine)} keep ρ ≥ 0, min ρ "
                    f"{min(f.flown_robustness for f in mine):.4g}"
                )
        progress(f"  {flights} flights in {elapsed:.1f} s ({jobs} process{'es' * (jobs > 1)})")
    summaries = tuple(r.summary for r in results)
    clauses = []
    first = results[0]
    for c, clause in enumerate(first.clauses):
        if clause.planned is None or not math.isfinite(clause.planned):
            continue
        values = np.array(
            [r.clauses[c].flown if r.clauses[c].flown is not None else math.inf for r in results]
        )
        loss = clause.planned - values
        worst = int(np.argmin(values))
        clauses.append(
            ClauseMargin(
                clause.name,
                clause.kind,
                clause.drone,
                float(clause.planned),
                float(values[worst]),
                float(np.max(loss)),
                float(np.mean(loss[np.isfinite(loss)])) if np.isfinite(loss).any() else 0.0,
                summaries[worst].flight,
                int(np.sum(values < 0)),
            )
        )
    failures = sum(not s.satisfied for s in summaries)
    epsilon = failure_bound(flights, failures, confidence)
    method = "scenario (zero failures)" if failures == 0 else "Clopper-Pearson one-sided"
    bound = Bound(
        method,
        confidence,
        epsilon,
        _statement(flights, failures, confidence, epsilon, envelope.text()),
    )
    return MarginResult(
        mission=plan.scene.mission.name,
        vehicle=vehicle,
        controller=controller,
        envelope=envelope,
        rate_hz=rate_hz,
        threshold=plan.threshold,
        planned_robustness=first.planned_robustness,
        flights=summaries,
        clauses=tuple(clauses),
        bound=bound,
        timings={"total_s": time.perf_counter() - started},
    )


def _step(result: MarginResult) -> WindStep:
    lowest = min(f.flown_robustness for f in result.flights)
    return WindStep(result.envelope.mean_mps, result.passes, len(result.flights), lowest)


def largest_wind(
    study: MarginResult,
    plan: Plan,
    vehicle: Vehicle,
    upper_mps: float,
    tolerance_mps: float = 0.25,
    progress: Any = None,
    fly: FlyFlights = fly_plan_flights,
    jobs: int = 1,
) -> WindSearch:
    r"""Bisect the mean wind speed for the largest one in which all flights keep ρ >= 0.

    ``study`` (a :func:`measure_margin` result) gives the gusts, headings, flights,
    controller and rate, and the first step at its own mean speed :math:`W_0`. Held
    means every flight satisfies the specification; a vehicle that cannot fly the plan
    in that mean wind (:func:`~stlmission.fly.flight.check_vehicle`) does not hold.
    The bracket :math:`[W_{held}, W_{failed}]` starts at :math:`[W_0, U]` or
    :math:`[0, W_0]` and is halved until it is narrower than ``tolerance_mps``:
    :math:`\lceil \log_2(U / \text{tol}) \rceil + 1` studies at most. It assumes that
    what fails in a wind fails in a stronger one (robustness falls with the mean wind,
    as the tables of docs/flight.md measure); the steps are recorded so a reader can see
    it did.
    """
    if not (math.isfinite(upper_mps) and upper_mps > study.envelope.mean_mps):
        raise ValueError("Expected upper_mps > the study's mean wind.")
    if not tolerance_mps > 0:
        raise ValueError("Expected tolerance_mps > 0.")
    steps = [_step(study)]

    def holds(mean: float) -> bool:
        envelope = dataclasses.replace(study.envelope, mean_mps=mean)
        try:
            result = measure_margin(
                plan,
                vehicle,
                envelope,
                len(study.flights),
                study.controller,
                study.bound.confidence,
                study.rate_hz,
                fly=fly,
                jobs=jobs,
            )
            steps.append(_step(result))
        except InfeasibleError as exc:
            steps.append(WindStep(mean, 0, len(study.flights), None, str(exc)))
        if progress is not None:
            last = steps[-1]
            verdict = "holds" if last.held else "fails"
            progress(f"  wind {mean:.3g} m/s: {verdict} ({last.passes}/{last.flights} keep ρ ≥ 0)")
        return steps[-1].held

    held: float | None
    failed: float | None
    if steps[0].held:
        held, failed = study.envelope.mean_mps, upper_mps
        if holds(upper_mps):
            held, failed = upper_mps, None
    else:
        held, failed = 0.0, study.envelope.mean_mps
        if held == failed or not holds(0.0):
            held = None
    while held is not None and failed is not None and failed - held > tolerance_mps:
        middle = 0.5 * (held + failed)
        if holds(middle):
            held = middle
        else:
            failed = middle
    return WindSearch(held, failed, upper_mps, tolerance_mps, tuple(steps))


def margin_stage(
    plan_doc: Any,
    plan: Plan,
    vehicle: Vehicle,
    envelope: WindEnvelope,
    flights: int,
    controller: str,
    confidence: float,
    progress: Any = None,
    max_wind_mps: float | None = None,
    wind_tolerance_mps: float = 0.25,
    jobs: int = 1,
) -> tuple[MarginResult, Any]:
    """Measure and build the ``margin`` artefact (``stlmission margin``); with
    ``max_wind_mps``, also the largest mean wind held (:func:`largest_wind`); in
    ``jobs`` processes (the artefact does not depend on it)."""
    from importlib import metadata

    result = measure_margin(
        plan, vehicle, envelope, flights, controller, confidence, progress=progress, jobs=jobs
    )
    if max_wind_mps is not None:
        search = largest_wind(
            result, plan, vehicle, max_wind_mps, wind_tolerance_mps, progress, jobs=jobs
        )
        result = dataclasses.replace(result, wind_search=search)
    provenance = make_provenance(
        "margin",
        {"plan": plan_doc},
        options={
            "vehicle": vehicle.name,
            "controller": controller,
            "wind": envelope.text(),
            "flights": flights,
            "confidence": confidence,
        }
        | (
            {}
            if max_wind_mps is None
            else {"max_wind_mps": max_wind_mps, "wind_tolerance_mps": wind_tolerance_mps}
        ),
        solvers={"rotorpy": metadata.version("rotorpy"), "numpy": np.__version__},
        seed=0,
    )
    return result, validated_document("margin", result.to_dict(), provenance)
