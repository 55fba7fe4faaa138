"""``stlmission margin``: the statistical bound against a brute-force binomial, the flights
against single rotorpy flights, the artefact through the CLI, bad inputs."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import pytest

pytest.importorskip("rotorpy", reason="the fly extra is not installed: pip install '.[fly]'")

from stlmission.fly.batch import fly_plan_flights
from stlmission.fly.flight import FlightOptions, fly_plan
from stlmission.fly.margin import (
    WindEnvelope,
    failure_bound,
    largest_wind,
    measure_margin,
    parse_envelope,
)
from stlmission.fly.vehicle import builtin_vehicle
from stlmission.kernel.artefacts import make_document, make_provenance, write_document
from stlmission.kernel.errors import InfeasibleError, InputError
from tests.report.handmade import handmade_plan


def _binomial_cdf(n: int, k: int, p: float) -> float:
    return sum(math.comb(n, i) * p**i * (1.0 - p) ** (n - i) for i in range(k + 1))


def test_59_flights_without_failure_is_the_95_95_scenario_bound() -> None:
    eps = failure_bound(59, 0, 0.95)
    assert eps == pytest.approx(1.0 - 0.05 ** (1.0 / 59.0))
    assert eps < 0.05 < failure_bound(58, 0, 0.95)  # 59 is the smallest N for 95 %/95 %
    for n, k in ((59, 1), (100, 3), (20, 5)):
        bound = failure_bound(n, k, 0.95)
        # At the bound, k or fewer failures happen with probability 5 %: Clopper-Pearson.
        assert _binomial_cdf(n, k, bound) == pytest.approx(0.05, abs=1e-9)
    assert failure_bound(5, 5, 0.95) == 1.0
    with pytest.raises(ValueError, match="failures <= flights"):
        failure_bound(3, 4, 0.95)


def test_envelopes_are_parsed_and_validated() -> None:
    envelope = parse_envelope("dryden:8,1.5", "0,90")
    assert envelope == WindEnvelope(8.0, 1.5, (0.0, 90.0))
    assert envelope.wind(1).mean_mps == pytest.approx((0.0, 8.0, 0.0))
    assert parse_envelope("dryden:2,0.5,45", None).headings_deg == (45.0,)
    assert parse_envelope("none", None).wind(0).kind == "none"
    with pytest.raises(InputError, match="headings: expected degrees"):
        parse_envelope("dryden:2,0.5", "east")
    with pytest.raises(InputError, match="margin needs none or dryden"):
        parse_envelope("constant:1,0,0", None)
    with pytest.raises(ValueError, match="mean_mps >= 0"):
        WindEnvelope(-1.0, 0.0)


@pytest.mark.slow  # a minute or more of rotorpy flight: CI's slow suite
def test_margin_flights_are_single_rotorpy_flights_and_losses_their_worst() -> None:
    plan = handmade_plan()
    vehicle = builtin_vehicle("crazyflie")
    envelope = WindEnvelope(1.5, 0.4, (0.0, 90.0))
    result = measure_margin(plan, vehicle, envelope, 3, "dob")
    assert [(f.seed, f.heading_deg) for f in result.flights] == [(0, 0.0), (1, 90.0), (2, 0.0)]
    singles = [
        fly_plan(plan, vehicle, FlightOptions(wind=envelope.wind(i), seed=i)) for i in range(3)
    ]
    for flight, single in zip(result.flights, singles):
        assert flight.flown_robustness == pytest.approx(single.flown_robustness, abs=1e-9)
    for clause in result.clauses:
        flown = [next(c for c in s.clauses if c.name == clause.name).flown for s in singles]
        assert clause.worst_flown_robustness == pytest.approx(min(flown), abs=1e-9)
        assert clause.max_loss_m == pytest.approx(clause.planned_robustness - min(flown), abs=1e-9)
    assert result.passes == sum(s.satisfied for s in singles)
    assert result.worst_clause == min(result.clauses, key=lambda c: c.worst_flown_robustness).name
    # Shared by two processes (each flies its share in one batch), the study is the same to
    # the last bit: a flight's arithmetic does not depend on the flights batched with it.
    shared = measure_margin(plan, vehicle, envelope, 3, "dob", jobs=2)
    assert {**shared.to_dict(), "timings": None} == {**result.to_dict(), "timings": None}
    (alone,) = fly_plan_flights(plan, vehicle, [FlightOptions(wind=envelope.wind(1), seed=1)])
    assert alone.flown_robustness == result.flights[1].flown_robustness


def _write_plan(path: Path) -> Path:
    write_document(
        make_document("plan", handmade_plan().to_dict(), make_provenance("refine")), path
    )
    return path


def test_cli_margin_writes_a_valid_artefact(tmp_path: Path, cli) -> None:  # type: ignore[no-untyped-def]
    plan = _write_plan(tmp_path / "plan.json")
    out = tmp_path / "margin.json"
    run = cli(
        "margin", str(plan), "-o", str(out), "--wind", "dryden:1,0.3", "--headings", "0,90",
        "--flights", "2",
    )  # fmt: skip
    assert run.returncode == 0, run.stderr
    assert "heading 90°: 1 flights" in run.stderr
    data = json.loads(out.read_text())
    assert data["schema"] == "stlmission/margin" and data["passes"] == 2
    assert data["bound"]["method"] == "scenario (zero failures)"
    assert data["bound"]["failure_probability_at_most"] == pytest.approx(1 - 0.05**0.5)
    assert data["wind_envelope"] == {"mean_mps": 1.0, "gust_mps": 0.3, "headings_deg": [0.0, 90.0]}
    assert cli("validate", str(plan), str(out)).returncode == 0


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--flights", "0"], "--flights: expected an integer >= 1"),
        (["--confidence", "1.5"], "--confidence: expected a number in (0, 1)"),
        (["--controller", "pid"], "--controller: expected one of dob, se3"),
        (["--wind", "dryden:2,0.5", "--headings", "x"], "--headings: expected degrees"),
        (["--wind", "dryden:2,0.5", "--max-wind", "1"], "--max-wind: expected a speed above"),
        (["--max-wind", "4", "--wind-tolerance", "0"], "--wind-tolerance: expected a number > 0"),
    ],
)
def test_cli_margin_bad_inputs_exit_2_with_one_line(tmp_path: Path, cli, args, message) -> None:  # type: ignore[no-untyped-def]
    plan = _write_plan(tmp_path / "plan.json")
    run = cli("margin", str(plan), "-o", str(tmp_path / "m.json"), *args)
    assert run.returncode == 2
    assert message in run.stderr and len(run.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "m.json").exists()


def _drift_plant(seconds: float, refuse_above_mps: float = math.inf) -> Any:
    """Each drone flies its reference shifted downwind by ``seconds`` × the mean wind (a
    steady drift, as an uncontrolled drag bias); it refuses winds above a speed."""
    import numpy as np

    from stlmission.fly.flat import flat_outputs
    from stlmission.fly.flight import DroneFlight, _tracking, flight_result
    from stlmission.model.plan import fine_samples

    def fly_one(plan, vehicle, options):  # type: ignore[no-untyped-def]
        mean = np.asarray(options.wind.mean_mps, dtype=float)
        if np.linalg.norm(mean) > refuse_above_mps:
            raise InfeasibleError("drone uav1: needs more tilt in that wind")
        t = fine_samples(plan, options.rate_hz).t
        drones = []
        for d in plan.drones:
            ref = flat_outputs(d.waypoints, t)
            p = ref.p + seconds * mean
            error, tracking = _tracking(t, ref.p, p)
            q = np.tile([0.0, 0.0, 0.0, 1.0], (len(t), 1))
            drones.append(
                DroneFlight(d.name, "complete", t, p, ref.v, q, ref.p, error, tracking, 0.0)
            )
        return flight_result(plan, vehicle, options, tuple(drones), {})

    def fly(plan, vehicle, flights):  # type: ignore[no-untyped-def]
        return [fly_one(plan, vehicle, options) for options in flights]

    return fly


def test_largest_wind_brackets_the_speed_where_flights_start_failing() -> None:
    plan = handmade_plan()
    vehicle = builtin_vehicle("crazyflie")
    fly = _drift_plant(0.05)
    study = measure_margin(plan, vehicle, WindEnvelope(1.0, 0.0, (90.0,)), 2, fly=fly)
    assert study.passes == 2
    search = largest_wind(study, plan, vehicle, 40.0, 0.2, fly=fly)
    assert search.held_mps is not None and search.failed_mps is not None
    assert 0 < search.failed_mps - search.held_mps <= 0.2
    assert search.steps[0].mean_mps == 1.0 and search.steps[1].mean_mps == 40.0
    assert len(search.steps) <= math.ceil(math.log2(39.0 / 0.2)) + 2
    # Flown again at the bracket's ends, independently of the search's bookkeeping.
    for speed, held in ((search.held_mps, True), (search.failed_mps, False)):
        again = measure_margin(plan, vehicle, WindEnvelope(speed, 0.0, (90.0,)), 2, fly=fly)
        assert (again.passes == 2) is held
    # A drift of 0.05 s × W moves every position by 0.05 m per m/s of wind and no velocity:
    # the robustness (1-Lipschitz in position) falls by at most that, so no flight can
    # fail below ρ(still air) / 0.05 s.
    still = measure_margin(plan, vehicle, WindEnvelope(0.0, 0.0, (90.0,)), 1, fly=fly)
    assert search.failed_mps >= still.flights[0].flown_robustness / 0.05


def test_largest_wind_counts_a_refusal_as_not_held() -> None:
    plan = handmade_plan()
    vehicle = builtin_vehicle("crazyflie")
    fly = _drift_plant(0.0, refuse_above_mps=3.0)
    study = measure_margin(plan, vehicle, WindEnvelope(1.0, 0.0, (0.0,)), 1, fly=fly)
    search = largest_wind(study, plan, vehicle, 8.0, 0.5, fly=fly)
    assert search.held_mps is not None and search.failed_mps is not None
    assert search.held_mps <= 3.0 < search.failed_mps <= 3.5
    refused = [s for s in search.steps if s.refused]
    assert refused and all("more tilt" in (s.refused or "") for s in refused)
