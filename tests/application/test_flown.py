"""``run`` with a flight section: plan → fly → tighten by the measured loss → re-plan.

The fast tests fly a cheap plant (a first-order lag follower, numpy) on the mock-up with
slow scans (``examples/flight/mockup_slow_scans.yaml``), where the first plan misses ζ
in flight and the tightened one keeps it; the slow ones fly rotorpy through the CLI.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

pytest.importorskip("rotorpy", reason="the fly extra is not installed: pip install '.[fly]'")

from stlmission.application.flown import TIGHTENED, FlownPlan, fly_and_tighten
from stlmission.application.stages import allocate_stage, refine_stage, targets_stage
from stlmission.fly.flat import flat_outputs
from stlmission.fly.flight import DroneFlight, FlightOptions, FlightResult, _tracking, flight_result
from stlmission.fly.margin import measure_margin
from stlmission.fly.vehicle import Vehicle, builtin_vehicle
from stlmission.model.labels import ClauseKind
from stlmission.model.mission import Mission
from stlmission.model.mission_parsing import load_mission
from stlmission.model.plan import Plan, fine_samples
from stlmission.refinement import RefineSettings
from tests.conftest import ROOT

SLOW_SCANS = ROOT / "examples" / "flight" / "mockup_slow_scans.yaml"


def lag_plant(tau_s: float) -> Any:
    """Every drone follows its reference through a first-order lag of ``tau_s``: it
    lags by about v·τ, so it loses most where the plan moves fastest."""

    def fly(plan: Plan, vehicle: Vehicle, flights: list[FlightOptions]) -> list[FlightResult]:
        t = fine_samples(plan, flights[0].rate_hz).t
        gain = float(t[1] - t[0]) / tau_s
        drones = []
        for drone in plan.drones:
            ref = flat_outputs(drone.waypoints, t)
            p = np.empty_like(ref.p)
            p[0] = ref.p[0]
            for i in range(len(t) - 1):
                p[i + 1] = p[i] + gain * (ref.p[i] - p[i])
            error, tracking = _tracking(t, ref.p, p)
            q = np.tile([0.0, 0.0, 0.0, 1.0], (len(t), 1))
            v = np.gradient(p, t, axis=0)
            drones.append(
                DroneFlight(drone.name, "complete", t, p, v, q, ref.p, error, tracking, 0.0)
            )
        return [flight_result(plan, vehicle, options, tuple(drones), {}) for options in flights]

    return fly


def _loop(mission: Mission, tau_s: float) -> FlownPlan:
    scene, targets = targets_stage(mission)
    allocation, allocation_doc = allocate_stage(scene, targets)
    return fly_and_tighten(
        mission,
        lambda s: refine_stage(allocation, allocation_doc, s),
        RefineSettings.from_mission(mission),
        vehicle=builtin_vehicle("crazyflie"),
        fly=lag_plant(tau_s),
    )


@pytest.fixture(scope="module")
def mission() -> Mission:
    # ζ between what the first plan keeps in this plant (0.069) and the tightened one (0.090).
    return dataclasses.replace(load_mission(SLOW_SCANS), robustness_threshold=0.085)


def test_the_first_plan_misses_and_the_tightened_one_keeps_zeta(mission: Mission) -> None:
    flown = _loop(mission, 0.1)
    first, second = flown.check.rounds[:2]
    zeta = mission.robustness_threshold
    assert first.within_margin == 0 and first.flown_lower_bound < zeta
    assert first.clause_margins_m == {}
    assert flown.check.kept and len(flown.check.rounds) == 2
    assert second.flown_lower_bound >= zeta
    # Round 2 was planned with δ_c = the loss round 1 measured, on the tightened kinds only.
    assert second.clause_margins_m
    assert all(delta > 0 for delta in second.clause_margins_m.values())
    kinds = {c.name: ClauseKind(c.kind) for c in flown.check.clauses}
    assert all(kinds[name] in TIGHTENED for name in second.clause_margins_m)
    # The reported plan is round 2's, certified within ζ; flown again (independently of
    # the loop's bookkeeping) it keeps ζ.
    assert flown.plan.robustness >= zeta and flown.plan.satisfied
    again = measure_margin(
        flown.plan, builtin_vehicle("crazyflie"), flown.margin.envelope, 1, fly=lag_plant(0.1)
    )
    assert min(f.flown_robustness for f in again.flights) == pytest.approx(second.flown_lower_bound)
    assert flown.document.data["provenance"]["options"]["clause_margins_m"] == [
        [k, v] for k, v in sorted(second.clause_margins_m.items())
    ]


def test_without_the_loop_the_plan_misses(mission: Mission) -> None:
    one = dataclasses.replace(mission, flight=dataclasses.replace(mission.flight, max_rounds=1))
    flown = _loop(one, 0.1)
    assert not flown.check.kept and len(flown.check.rounds) == 1
    assert "best of 1 plans keeps ρ ≥ ζ 0.085 in 0/1 flights" in (flown.check.reason or "")


def test_when_tightening_cannot_keep_zeta_it_says_so_with_numbers(mission: Mission) -> None:
    flown = _loop(mission, 0.3)
    check = flown.check
    assert not check.kept
    assert check.flown_lower_bound < mission.robustness_threshold
    assert check.reason is not None
    worst = next(c for c in check.clauses if c.name == check.worst_clause)
    assert f"worst clause {worst.name}" in check.reason
    assert f"loss up to {worst.max_loss_m:.3g} m" in check.reason
    # The plan reported is the round whose flights kept the most.
    assert check.flown_lower_bound == max(r.flown_lower_bound for r in check.rounds)


@pytest.mark.slow
def test_run_with_a_flight_section_on_rotorpy(tmp_path: Path, cli) -> None:  # type: ignore[no-untyped-def]
    """rotorpy, Crazyflie, Dryden 2 m/s + 0.5 m/s towards +y: round 1 keeps 0.0988 < ζ 0.1,
    round 2 (scans tightened) 0.103; exit 0; the same report twice."""
    reports = []
    for name in ("a", "b"):
        result = cli("run", str(SLOW_SCANS), "-o", str(tmp_path / name), "--no-plots")
        assert result.returncode == 0, result.stderr
        reports.append(json.loads((tmp_path / name / "report.json").read_text()))
    flight = reports[0]["flight"]
    assert flight["kept"] and len(flight["rounds"]) == 2
    assert flight["rounds"][0]["within_margin"] == 0
    assert flight["rounds"][1]["flown_lower_bound"] >= 0.1
    assert reports[0]["flight"] == reports[1]["flight"]


def test_run_refuses_a_vehicle_that_cannot_fly_the_plan(tmp_path: Path, cli) -> None:  # type: ignore[no-untyped-def]
    text = SLOW_SCANS.read_text().replace(
        "max_acceleration_mps2: [1.0, 1.0, 0.8]", "max_acceleration_mps2: [6.0, 6.0, 0.8]"
    )
    path = tmp_path / "m.yaml"
    path.write_text(text)
    result = cli("run", str(path), "-o", str(tmp_path / "out"), "--no-plots")
    assert result.returncode == 3, result.stderr
    assert "the crazyflie allows 20°" in result.stderr
    assert not (tmp_path / "out" / "report.json").exists()


@pytest.mark.slow
def test_the_shipped_mockup_keeps_its_flight_certificate(tmp_path: Path, cli) -> None:  # type: ignore[no-untyped-def]
    """missions/mockup_2uav.yaml's flight section (Crazyflie, Dryden 2 + 0.5 m/s towards
    +x and +y, 59 flights): the first plan keeps ζ in every flight, so ``run`` reports it
    after one round, and it is the plan ``run --no-fly`` makes."""
    mission = ROOT / "missions" / "mockup_2uav.yaml"
    flown = cli("run", str(mission), "-o", str(tmp_path / "flown"), "--no-plots")
    assert flown.returncode == 0, flown.stderr
    report = json.loads((tmp_path / "flown" / "report.json").read_text())
    flight = report["flight"]
    assert flight["kept"] and flight["vehicle"] == "crazyflie" and flight["flights"] == 59
    assert flight["passes"] == flight["within_margin"] == 59 and len(flight["rounds"]) == 1
    assert flight["flown_lower_bound"] >= report["robustness_threshold"]
    planned = cli("run", str(mission), "-o", str(tmp_path / "planned"), "--no-plots", "--no-fly")
    assert planned.returncode == 0, planned.stderr
    for name in ("plan.json", "allocation.json"):
        a, b = (json.loads((tmp_path / o / name).read_text()) for o in ("flown", "planned"))
        a.pop("timings", None), b.pop("timings", None)
        assert a == b, name
