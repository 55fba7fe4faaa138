r"""``run`` with a mission ``flight`` section: plan, fly, tighten by the measured loss, re-plan.

Round :math:`k` refines the allocation with per-clause margins :math:`\delta_c^{(k)}`
(:attr:`~stlmission.refinement.RefineSettings.clause_margins_m`): the NLP maximises
:math:`r` subject to :math:`\rho_c \ge r + \delta_c`, and the plan is certified as
always (exact robustness, threshold ζ). The plan is then flown ``flights`` times in
the mission's wind envelope (:func:`stlmission.fly.margin.measure_margin`, seeds
:math:`0 \dots N-1`, so every round and every run flies the same gusts). Clause
:math:`c` loses :math:`\ell_c = \max_i (\rho_c^{plan} - \rho_c^{flown,i})` in flight.
When every flight keeps :math:`\rho \ge \zeta` the loop stops; otherwise the next
margins are

.. math::

    \delta_c^{(k+1)} = \max\bigl(\delta_c^{(k)}, \ell_c^{(k)}\bigr) \quad (\ell_c > 0),

i.e. clause :math:`c` is planned at :math:`\zeta_c = \zeta + \ell_c`, and the NLP's
:math:`r` becomes the robustness the flown plan is predicted to keep (planned minus
measured loss, clause by clause). Only task, home, endurance and user clauses are
tightened: the safety clauses (workspace, obstacles, separation) are certified
between samples, and their flown values are rarely below the planned ones. The loop
ends after ``max_rounds`` plans, or earlier when a round tightens nothing new; the
reported plan is the round whose flights' lowest robustness is highest.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from pathlib import Path

from stlmission.fly.batch import fly_plan_flights
from stlmission.fly.flight import DIVERGED_M
from stlmission.fly.margin import FlyFlights, MarginResult, WindEnvelope, measure_margin
from stlmission.fly.vehicle import Vehicle, load_vehicle
from stlmission.kernel.artefacts import Document
from stlmission.model.labels import ClauseKind
from stlmission.model.mission import FlightSettings, Mission
from stlmission.model.plan import Plan
from stlmission.refinement import Progress, RefineSettings
from stlmission.report import FlightCheck, FlightClause, FlightRound

#: Clause kinds whose margin a re-plan raises (their rows in the NLP carry δ_c).
TIGHTENED = frozenset(
    {ClauseKind.PYLON, ClauseKind.SCAN, ClauseKind.HOME, ClauseKind.ENDURANCE, ClauseKind.EXTRA}
)


def envelope_of(flight: FlightSettings) -> WindEnvelope:
    """The section's wind as the envelope :func:`measure_margin` flies."""
    return WindEnvelope(flight.wind_mean_mps, flight.wind_gust_mps, flight.wind_headings_deg)


def vehicle_of(mission: Mission) -> Vehicle:
    """The section's vehicle; a parameter file is relative to the mission's folder."""
    assert mission.flight is not None
    name = mission.flight.vehicle
    if name.lower().endswith((".yaml", ".yml")) and not Path(name).is_absolute():
        name = str(Path(mission.base_dir) / name)
    return load_vehicle(name)


def lower_bound(margin: MarginResult) -> float:
    """The lowest flown robustness over the flights (a diverged drone is counted by
    :attr:`MarginResult.within_margin_count`, not here)."""
    return min(f.flown_robustness for f in margin.flights)


def _score(margin: MarginResult) -> tuple[int, float]:
    """Which round's plan is reported: most flights within margin, then the bound."""
    return margin.within_margin_count, lower_bound(margin)


def tightened(margins: dict[str, float], margin: MarginResult) -> dict[str, float]:
    """The next round's margins δ_c (module docstring)."""
    out = dict(margins)
    for c in margin.clauses:
        if ClauseKind(c.kind) in TIGHTENED and c.max_loss_m > out.get(c.name, 0.0) + 1e-6:
            out[c.name] = round(c.max_loss_m, 6)
    return out


@dataclasses.dataclass(frozen=True)
class FlownPlan:
    """The loop's outcome: the reported plan, its document, its flights and the section."""

    plan: Plan
    document: Document
    margin: MarginResult
    check: FlightCheck


def _round(k: int, margins: dict[str, float], margin: MarginResult) -> FlightRound:
    return FlightRound(
        k,
        margin.planned_robustness,
        lower_bound(margin),
        margin.passes,
        margin.within_margin_count,
        margin.worst_clause or "",
        dict(sorted(margins.items())),
    )


def _check(
    flight: FlightSettings,
    best: tuple[dict[str, float], MarginResult],
    rounds: list[FlightRound],
    threshold: float,
) -> FlightCheck:
    margins, margin = best
    bound = lower_bound(margin)
    kept = margin.within_margin_count == len(margin.flights)
    worst = min(margin.clauses, key=lambda c: c.worst_flown_robustness)
    reason = None
    lost = sum(f.max_tracking_error_m > DIVERGED_M for f in margin.flights)
    if lost:
        reason = (
            f"in flight a drone diverged in {lost}/{len(margin.flights)} flights (tracking "
            f"error > {DIVERGED_M:g} m): {margin.vehicle.name} with {margin.controller} "
            f"does not fly this plan at {flight.rate_hz:g} Hz"
        )
    elif not kept:
        limit = "" if worst.kind in TIGHTENED else f" (a {worst.kind} clause, not tightened)"
        reason = (
            f"in flight the best of {len(rounds)} plans keeps ρ ≥ ζ {threshold:g} in "
            f"{margin.within_margin_count}/{len(margin.flights)} flights: lowest flown "
            f"robustness {bound:.4g}, worst clause {worst.name}{limit}: planned "
            f"{worst.planned_robustness:.4g}, flown {worst.worst_flown_robustness:.4g}, loss "
            f"up to {worst.max_loss_m:.3g} m; it would need {threshold + worst.max_loss_m:.4g} "
            "planned"
        )
    clauses = tuple(
        FlightClause(
            c.name,
            c.kind,
            c.planned_robustness,
            c.worst_flown_robustness,
            c.max_loss_m,
            margins.get(c.name, 0.0),
        )
        for c in margin.clauses
    )
    return FlightCheck(
        vehicle=margin.vehicle.name,
        controller=margin.controller,
        wind=margin.envelope.text(),
        flights=len(margin.flights),
        confidence=flight.confidence,
        threshold=threshold,
        passes=margin.passes,
        within_margin=margin.within_margin_count,
        flown_lower_bound=bound,
        worst_clause=worst.name,
        max_tracking_error_m=margin.max_tracking_error_m,
        failure_probability_at_most=margin.bound.failure_probability_at_most,
        statement=margin.bound.statement,
        kept=kept,
        reason=reason,
        clauses=clauses,
        rounds=tuple(rounds),
    )


def fly_and_tighten(
    mission: Mission,
    refine: Callable[[RefineSettings], tuple[Plan, Document]],
    settings: RefineSettings,
    progress: Progress | None = None,
    vehicle: Vehicle | None = None,
    fly: FlyFlights = fly_plan_flights,
) -> FlownPlan:
    """Plan (``refine(settings)``: the plan and its artefact), fly (``fly``, as in
    :func:`~stlmission.fly.margin.measure_margin`) and re-plan with the measured losses
    (module docstring).

    Raises
    ------
    InfeasibleError
        The vehicle cannot fly a plan (thrust or tilt).
    """
    flight = mission.flight
    if flight is None:
        raise ValueError("Expected a mission with a flight section.")
    say = progress if progress is not None else (lambda line: None)
    vehicle = vehicle or vehicle_of(mission)
    envelope = envelope_of(flight)
    margins: dict[str, float] = {}
    rounds: list[FlightRound] = []
    best: tuple[dict[str, float], MarginResult, Plan, Document] | None = None
    for k in range(1, flight.max_rounds + 1):
        plan_settings = dataclasses.replace(
            settings, clause_margins_m=tuple(sorted(margins.items()))
        )
        plan, plan_doc = refine(plan_settings)
        margin = measure_margin(
            plan,
            vehicle,
            envelope,
            flight.flights,
            flight.controller,
            flight.confidence,
            flight.rate_hz,
            fly=fly,
        )
        rounds.append(_round(k, margins, margin))
        say(
            f"[flight] round {k}: planned {margin.planned_robustness:.4g}, flown lower bound "
            f"{rounds[-1].flown_lower_bound:.4g} over {flight.flights} flights "
            f"({margin.within_margin_count} keep ρ ≥ ζ {mission.robustness_threshold:g}), "
            f"worst clause {margin.worst_clause}"
        )
        if best is None or _score(margin) > _score(best[1]):
            best = (margins, margin, plan, plan_doc)
        if margin.within_margin_count == len(margin.flights):
            break
        lost = [f for f in margin.flights if f.max_tracking_error_m > DIVERGED_M]
        if lost:  # its "loss" is no tracking loss: tightening by it means nothing
            say(
                f"[flight] a drone diverged in flight {lost[0].flight} (tracking error "
                f"{lost[0].max_tracking_error_m:.3g} m): not tightening"
            )
            break
        following = tightened(margins, margin)
        if following == margins:
            say("[flight] no clause to tighten further")
            break
        margins = following
    assert best is not None
    check = _check(flight, (best[0], best[1]), rounds, mission.robustness_threshold)
    return FlownPlan(best[2], best[3], best[1], check)
