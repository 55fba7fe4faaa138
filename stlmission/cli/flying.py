"""Commands that fly a plan: replan after an event, simulate in closed loop, fly on rotorpy."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated, Literal

import typer

from stlmission.cli.base import (
    InputPath,
    JsonOption,
    OutputPath,
    _Options,
    _save,
    app,
    display,
    emit_json,
    guarded,
    log,
    verdict_summary,
    want_json,
)

VehicleOption = Annotated[
    str,
    typer.Option("--vehicle", help="crazyflie, hummingbird, inspection, or a parameter YAML file."),
]
ControllerOption = Annotated[
    Literal["dob", "se3"],
    typer.Option(
        "--controller",
        help="dob (drag feed-forward, disturbance observer, jerk feed-forward) or se3 "
        "(rotorpy's stock SE(3), for comparison).",
    ),
]

# -- command: replan / simulate


@app.command()
@guarded
def replan(
    plan: InputPath,
    event: Annotated[
        str,
        typer.Option(
            "--events",
            "--event",
            help="Event YAML file (docs/event-reference.md); --event is the old spelling.",
        ),
    ],
    output: OutputPath,
) -> None:
    """Continue a plan after an event: lost drone, obstacle, delay.

    The unfinished tasks are re-allocated among the drones still flying, from their
    current states, and the time left is re-optimised.

    Exit 0 when the new plan is within margin (robustness >= ζ); 4 (plan still written)
    when some tasks cannot be done any more or it is not, naming the clause.
    Example: stlmission replan plan.json --events e.yaml -o plan2.json
    """
    from stlmission.application.stages import load_plan_input, replan_stage
    from stlmission.kernel.errors import UnsatisfiedError
    from stlmission.model.events import load_event

    doc, loaded = load_plan_input(plan)
    parsed = load_event(event)
    with display(lines_level=2) as progress:
        result, new_doc = replan_stage(doc, loaded, parsed, progress=progress, source=event)
    _save(new_doc, output)
    log(result.summary())
    if result.section.warning:
        log(result.section.warning.message)
    if result.impossible:
        raise UnsatisfiedError(
            "the remaining mission cannot be satisfied: cannot be done: "
            + "; ".join(f"{k} ({v})" for k, v in result.impossible.items())
            + f"; plan for the rest written to {output}"
        )
    if not result.plan.passed:
        raise UnsatisfiedError(result.plan.failure())


@app.command()
@guarded
def simulate(
    plan: InputPath,
    output: OutputPath,
    events: Annotated[
        str | None, typer.Option("--events", help="Scenario YAML: disturbances, events, triggers.")
    ] = None,
    seed: Annotated[
        int | None, typer.Option("--seed", help="Seed of the wind gusts (default: scenario's).")
    ] = None,
    no_replan: Annotated[
        bool, typer.Option("--no-replan", help="Record triggers but never replan (baseline).")
    ] = False,
    plant: Annotated[
        Literal["point-mass", "rotorpy"],
        typer.Option("--plant", help="point-mass: PD loop; rotorpy: quadrotor, --controller."),
    ] = "point-mass",
    vehicle: Annotated[
        str | None,
        typer.Option("--vehicle", help="rotorpy plant: crazyflie, hummingbird, inspection, YAML."),
    ] = None,
    wind: Annotated[
        str | None,
        typer.Option("--wind", help="rotorpy plant's air: none, constant:VX,VY,VZ, dryden:M,I."),
    ] = None,
    rate_hz: Annotated[
        float | None, typer.Option("--rate-hz", help="rotorpy plant's control rate (100 Hz).")
    ] = None,
    controller: Annotated[
        Literal["dob", "se3"] | None,
        typer.Option("--controller", help="rotorpy plant's flight controller: dob (default), se3."),
    ] = None,
    plots: Annotated[
        str | None,
        typer.Option(
            "--plots",
            metavar="DIR",
            help="Folder for figures: flown vs planned, events and replans, robustness.",
        ),
    ] = None,
    as_json: JsonOption = False,
) -> None:
    """Fly a plan in closed loop, with disturbances and replanning.

    The plan is flown on a disturbed model, its robustness monitored online, and it is
    replanned on triggers. --plant rotorpy flies rotorpy's quadrotor (extra fly). Exit 0
    when the flown trace is within margin (robustness >= ζ), 4 when not, naming the clause
    (satisfied but not within margin, or not satisfied; artefact still written), 3 when
    the vehicle cannot fly the plan.
    Example: stlmission simulate plan.json --events scenarios/x.yaml -o sim.json
    """
    from stlmission.application.stages import load_plan_input, simulate_stage
    from stlmission.kernel.errors import InputError, UnsatisfiedError
    from stlmission.simulation import Scenario, load_scenario
    from stlmission.simulation.plant import plant_options

    want_json("simulate", as_json, output)
    if seed is not None and seed < 0:
        raise InputError(f"--seed: expected an integer >= 0, got {seed}")
    chosen = plant_options(plant, vehicle, wind, rate_hz, controller)
    doc, loaded = load_plan_input(plan)
    scenario = load_scenario(events) if events is not None else Scenario(name="nominal")
    with display(lines_level=2) as progress:
        result, sim_doc = simulate_stage(
            doc,
            loaded,
            scenario,
            seed=seed,
            replanning=not no_replan,
            progress=progress,
            source=events or "<scenario>",
            warn=progress.say if progress is not None else log,
            plant=chosen,
        )
    _save(sim_doc, output)
    log(result.summary())
    if plots is not None:
        from stlmission.simulation.plots import make_simulation_figures

        for path in make_simulation_figures(result, Path(plots)):
            log(f"wrote {path}")
    if as_json:
        summary = verdict_summary(
            "simulate",
            passed=result.within_margin,
            satisfied=result.satisfied,
            within_margin=result.within_margin,
            robustness=result.final_robustness,
            threshold=result.threshold,
            reason=result.failure(),
            artefacts={"simulation": output} | ({"figures": plots} if plots else {}),
        )
        emit_json(summary | {"replans": len(result.replans)})
        _Options.json_command = None
    if not result.within_margin:
        raise UnsatisfiedError(f"{result.failure()}; see {output}")


# -- command: fly (the plan on a rotorpy multirotor model)


@app.command()
@guarded
def fly(
    plan: InputPath,
    output: OutputPath,
    vehicle: VehicleOption = "crazyflie",
    wind: Annotated[
        str,
        typer.Option(
            "--wind", help="none, constant:VX,VY,VZ or dryden:MEAN,INTENSITY[,HEADING_DEG] (m/s)."
        ),
    ] = "none",
    seed: Annotated[int, typer.Option("--seed", help="Seed of the wind gusts.")] = 0,
    rate_hz: Annotated[
        float, typer.Option("--rate-hz", help="Control, simulation and sample rate (Hz).")
    ] = 100.0,
    integrator: Annotated[
        Literal["rk4", "rk45"],
        typer.Option("--integrator", help="rk4: fixed step; rk45: rotorpy's own step."),
    ] = "rk4",
    controller: ControllerOption = "dob",
    plots: Annotated[
        str | None,
        typer.Option(
            "--plots",
            metavar="DIR",
            help="Folder for figures: planned vs flown, error, robustness.",
        ),
    ] = None,
    as_json: JsonOption = False,
) -> None:
    """Fly a plan on rotorpy's quadrotor model, in wind.

    Every drone flies under a flight controller (--controller dob: drag feed-forward,
    disturbance observer, jerk feed-forward; se3: rotorpy's stock SE(3); docs/flight.md);
    the exact robustness of the plan's formula is evaluated on the flown trajectory.
    Needs rotorpy, the fly extra, which the set-up command installs (alone:
    pip install -c constraints.txt '.[fly]').

    Exit 0 when the flight is within margin (flown robustness >= ζ); 4 when not, naming
    the clause (satisfied but not within margin, or not satisfied; artefact still
    written); 3 when a drone's limits need more thrust or tilt than the vehicle has.
    Example: stlmission fly plan.json --wind dryden:2,0.5 --seed 1 -o flight.json
    """
    from stlmission.application.stages import load_plan_input
    from stlmission.fly import require_rotorpy
    from stlmission.kernel.errors import InputError, UnsatisfiedError

    want_json("fly", as_json, output)
    require_rotorpy()
    from stlmission.application.stages import fly_stage
    from stlmission.fly.flight import FlightOptions
    from stlmission.fly.vehicle import load_vehicle
    from stlmission.fly.wind import parse_wind

    if seed < 0:
        raise InputError(f"--seed: expected an integer >= 0, got {seed}")
    if not 10.0 <= rate_hz <= 2000.0:
        raise InputError(f"--rate-hz: expected a rate in [10, 2000] Hz, got {rate_hz:g}")
    options = FlightOptions(rate_hz, parse_wind(wind), seed, integrator, controller)
    chosen = load_vehicle(vehicle)
    doc, loaded = load_plan_input(plan)
    with display(lines_level=2) as progress:
        result, flight_doc = fly_stage(doc, loaded, chosen, options, progress)
    _save(flight_doc, output)
    log(result.summary())
    if plots is not None:
        from stlmission.fly.plots import make_flight_figures

        for path in make_flight_figures(loaded, result, Path(plots)):
            log(f"wrote {path}")
    if as_json:
        artefacts = {"flight": output} | ({"figures": plots} if plots is not None else {})
        emit_json(
            verdict_summary(
                "fly",
                passed=result.within_margin,
                satisfied=result.satisfied,
                within_margin=result.within_margin,
                robustness=result.flown_robustness,
                threshold=result.threshold,
                reason=result.failure(),
                artefacts=artefacts,
            )
            | {"planned_robustness": result.planned_robustness}
        )
        _Options.json_command = None
    if not result.within_margin:
        raise UnsatisfiedError(f"{result.failure()}; see {output}")


# -- command: margin (the robustness a plan keeps over many seeded flights)


@app.command()
@guarded
def margin(
    plan: InputPath,
    output: OutputPath,
    vehicle: VehicleOption = "crazyflie",
    controller: ControllerOption = "dob",
    wind: Annotated[
        str,
        typer.Option("--wind", help="none or dryden:MEAN,INTENSITY[,HEADING_DEG] (m/s)."),
    ] = "none",
    headings: Annotated[
        str | None,
        typer.Option("--headings", help="Headings the mean wind blows towards, deg, e.g. 0,90."),
    ] = None,
    flights: Annotated[int, typer.Option("--flights", help="Seeded flights (59: 95 %/95 %).")] = 59,
    confidence: Annotated[
        float, typer.Option("--confidence", help="Confidence of the statement (0-1).")
    ] = 0.95,
    max_wind: Annotated[
        float | None,
        typer.Option(
            "--max-wind",
            help="Also bisect the largest mean wind (m/s, up to this) in which every "
            "flight keeps ρ >= 0: the same gusts, headings and seeds; one study per step.",
        ),
    ] = None,
    wind_tolerance: Annotated[
        float, typer.Option("--wind-tolerance", help="Bisection stops within this (m/s).")
    ] = 0.25,
    jobs: Annotated[
        int,
        typer.Option("--jobs", "-j", help="Processes sharing the flights (same results)."),
    ] = 1,
    as_json: JsonOption = False,
) -> None:
    """Measure the margin a plan keeps in N seeded flights in wind.

    The plan is flown N seeded times in a wind envelope, batched; per clause the
    robustness they lose (planned minus flown) is recorded; with no failure in N = 59
    flights a 95 %/95 % scenario bound (docs/flight.md).
    Needs the fly extra. Exit 3 when the vehicle cannot fly the plan, 4 when a flight
    is not satisfied (robustness < 0; artefact still written): the margin ζ is what the
    flights measure, so eating into it is not a failure here.
    Example: stlmission margin plan.json --vehicle inspection --wind dryden:8,1.5
    --headings 0,90 -o margin.json
    """
    from stlmission.application.stages import load_plan_input
    from stlmission.fly import require_rotorpy
    from stlmission.kernel.errors import InputError, UnsatisfiedError

    want_json("margin", as_json, output)
    require_rotorpy()
    from stlmission.fly.margin import margin_stage, parse_envelope
    from stlmission.fly.vehicle import load_vehicle

    if flights < 1:
        raise InputError(f"--flights: expected an integer >= 1, got {flights}")
    if not 0.0 < confidence < 1.0:
        raise InputError(f"--confidence: expected a number in (0, 1), got {confidence:g}")
    envelope = parse_envelope(wind, headings)
    if max_wind is not None and not (math.isfinite(max_wind) and max_wind > envelope.mean_mps):
        raise InputError(
            f"--max-wind: expected a speed above the --wind mean {envelope.mean_mps:g} m/s, "
            f"got {max_wind:g}"
        )
    if not (math.isfinite(wind_tolerance) and wind_tolerance > 0):
        raise InputError(f"--wind-tolerance: expected a number > 0, got {wind_tolerance:g}")
    if jobs < 1:
        raise InputError(f"--jobs: expected an integer >= 1, got {jobs}")
    chosen = load_vehicle(vehicle)
    doc, loaded = load_plan_input(plan)
    with display(lines_level=1) as progress:
        result, margin_doc = margin_stage(
            doc,
            loaded,
            chosen,
            envelope,
            flights,
            controller,
            confidence,
            progress=progress,
            max_wind_mps=max_wind,
            wind_tolerance_mps=wind_tolerance,
            jobs=jobs,
        )
    _save(margin_doc, output)
    log(result.summary())
    failed = len(result.flights) - result.passes
    reason = f"{failed} of {len(result.flights)} flights are NOT satisfied (robustness < 0)"
    if as_json:
        emit_json(
            verdict_summary(
                "margin",
                passed=failed == 0,
                satisfied=failed == 0,
                within_margin=min(f.flown_robustness for f in result.flights) >= result.threshold,
                robustness=min(f.flown_robustness for f in result.flights),
                threshold=result.threshold,
                reason=None if failed == 0 else reason,
                artefacts={"margin": output},
            )
            | {"passes": result.passes, "flights": len(result.flights)}
        )
        _Options.json_command = None
    if failed:
        raise UnsatisfiedError(f"{reason} (worst clause {result.worst_clause}); see {output}")
