"""Flying on rotorpy: hover and straight legs with known behaviour, integrator
cross-check, determinism under a seed, the flown robustness, and the CLI end to end.

Skipped (with the reason) when the fly extra (rotorpy) is not installed.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("rotorpy", reason="the fly extra is not installed: pip install '.[fly]'")

from stlmission.fly.batch import fly_batch, fly_plan_flights
from stlmission.fly.flat import flat_outputs
from stlmission.fly.flight import FlightOptions, fly_drone, fly_plan
from stlmission.fly.vehicle import builtin_vehicle
from stlmission.fly.wind import ConstantAir, WindSpec, wind_models
from stlmission.kernel.artefacts import (
    load_document,
    make_document,
    make_provenance,
    write_document,
)
from stlmission.maths.dynamics import Waypoints, velocities_from_positions
from stlmission.report import evaluate_clauses
from tests.report.handmade import handmade_plan

RATE_HZ = 100.0


def _grid(duration_s: float) -> np.ndarray:
    return np.arange(round(duration_s * RATE_HZ) + 1) / RATE_HZ


def _hover(duration_s: float, at: tuple[float, float, float] = (0.0, 0.0, 1.0)) -> Waypoints:
    p = np.tile(np.array(at), (round(duration_s) + 1, 1))
    return Waypoints(1.0, 0.0, p, np.zeros_like(p))


def _straight_leg(length_m: float) -> Waypoints:
    """Rest at x = 0 for 1 s, a two-segment rest-to-rest leg along x, rest for 4 s."""
    # From rest, Δ_0 = 8L/15 gives v_1 = L/T and Δ_1 = −Δ_0 brings it back to rest at L.
    x = [0.0, 0.0, 8.0 * length_m / 15.0, length_m] + [length_m] * 4
    p = np.column_stack([x, np.zeros(len(x)), np.ones(len(x))])
    v = velocities_from_positions(p, np.zeros(3), 1.0)
    assert np.allclose(v[3:], 0.0)
    return Waypoints(1.0, 0.0, p, v)


@pytest.mark.parametrize("controller", ["se3", "dob"])
def test_hover_is_an_exact_equilibrium(controller: str) -> None:
    vehicle = builtin_vehicle("crazyflie")
    w = _hover(3.0)
    status, p, v, q = fly_drone(
        vehicle, flat_outputs(w, _grid(3.0)), ConstantAir(np.zeros(3)), controller=controller
    )
    assert status == "complete"
    assert np.max(np.abs(p - [0.0, 0.0, 1.0])) < 1e-9 and np.max(np.abs(v)) < 1e-9
    assert np.allclose(q, [0.0, 0.0, 0.0, 1.0], atol=1e-9)


def test_se3_hover_in_constant_wind_drifts_by_drag_over_position_gain() -> None:
    # Steady state of the SE(3) loop: k_p e = drag / m, with the rotor H-force
    # n k_d ω_h W the only drag of the Crazyflie model (c_D = 0): e = n k_d ω_h W / (m k_p).
    vehicle = builtin_vehicle("crazyflie")
    wind = 1.0
    params = vehicle.params
    expected = 4 * params["k_d"] * vehicle.hover_rotor_speed * wind / (params["mass"] * 6.5)
    w = _hover(8.0)
    status, p, _, _ = fly_drone(
        vehicle,
        flat_outputs(w, _grid(8.0)),
        ConstantAir(np.array([wind, 0.0, 0.0])),
        controller="se3",
    )
    assert status == "complete"
    assert p[-1, 0] == pytest.approx(expected, rel=0.03)  # blown downwind (+x)
    assert abs(p[-1, 1]) < 1e-3 and abs(p[-1, 2] - 1.0) < 5e-3


def test_se3_straight_leg_stays_on_its_line_lags_then_settles_on_the_target() -> None:
    vehicle = builtin_vehicle("crazyflie")
    w = _straight_leg(0.5)
    t = _grid(w.end_time_s)
    flat = flat_outputs(w, t)
    status, p, _, _ = fly_drone(vehicle, flat, ConstantAir(np.zeros(3)), controller="se3")
    assert status == "complete"
    # The motion is along x only: y stays 0 by symmetry, z within millimetres (tilt
    # costs vertical thrust until the controller answers).
    assert np.max(np.abs(p[:, 1])) < 1e-6
    assert np.max(np.abs(p[:, 2] - 1.0)) < 5e-3
    error = p[:, 0] - flat.p[:, 0]
    accelerating = (t > 1.0) & (t < 1.5)
    assert np.all(error[accelerating][10:] < 0.0)  # motor lag: behind the reference
    assert 1e-3 < np.max(np.abs(error)) < 0.05
    assert abs(p[-1, 0] - 0.5) < 1e-3  # settled on the target after 4 s of hold


def test_fixed_step_rk4_matches_rotorpys_adaptive_step() -> None:
    vehicle = builtin_vehicle("crazyflie")
    w = _straight_leg(1.0)
    flat = flat_outputs(w, _grid(4.0))
    _, p4, v4, _ = fly_drone(vehicle, flat, ConstantAir(np.zeros(3)), "rk4")
    _, p45, v45, _ = fly_drone(vehicle, flat, ConstantAir(np.zeros(3)), "rk45")
    assert np.max(np.abs(p4 - p45)) < 1e-4
    assert np.max(np.abs(v4 - v45)) < 1e-3


def test_gusts_are_deterministic_under_a_seed() -> None:
    vehicle = builtin_vehicle("crazyflie")
    flat = flat_outputs(_hover(2.0), _grid(2.0))
    spec = WindSpec("dryden", (1.0, 0.0, 0.0), 0.5)

    def flight(seed: int) -> np.ndarray:
        wind = wind_models(spec, 1, 1.0, 1.0 / RATE_HZ, seed)[0]
        return fly_drone(vehicle, flat, wind)[1]

    first = flight(3)
    assert np.array_equal(first, flight(3))
    assert not np.allclose(first, flight(4))
    assert np.max(np.abs(first[:, :2])) > 1e-3  # the gusts did push


def test_flown_robustness_is_the_report_machinery_on_the_flown_trace() -> None:
    plan = handmade_plan()
    result = fly_plan(plan, builtin_vehicle("crazyflie"), FlightOptions())
    planned, _ = evaluate_clauses(plan)
    assert result.planned_robustness == planned.robustness
    assert [c.name for c in result.clauses] == [c.name for c in planned.clauses]
    # uav2 hovers exactly: its clauses are flown as planned.
    hover = result.drones[1]
    assert hover.name == "uav2" and hover.tracking.max_m < 1e-9
    for clause in result.clauses:
        if clause.drone == "uav2" and clause.kind != "separation":
            assert clause.flown == pytest.approx(clause.planned, abs=1e-9)
    # Robustness of these predicates is 1-Lipschitz in position: tracking cannot cost
    # more margin than the largest tracking error.
    moving = result.drones[0]
    assert 0 < moving.tracking.max_m < 0.05
    assert result.flown_robustness >= result.planned_robustness - moving.tracking.max_m - 1e-9
    assert result.satisfied and result.within_margin
    # The batched port of rotorpy (the margin study's) gives the same flight.
    (batched,) = fly_plan_flights(plan, builtin_vehicle("crazyflie"), [FlightOptions()])
    assert batched.flown_robustness == pytest.approx(result.flown_robustness, abs=1e-9)
    assert np.max(np.abs(batched.drones[0].p - moving.p)) < 1e-9


@pytest.mark.parametrize(
    ("name", "controller"),
    [("crazyflie", "se3"), ("hummingbird", "se3"), ("crazyflie", "dob"), ("inspection", "dob")],
)
def test_batched_flights_are_rotorpys_flight_for_flight(name: str, controller: str) -> None:
    vehicle = builtin_vehicle(name)
    flat = flat_outputs(_straight_leg(0.5), _grid(3.0))
    spec = WindSpec("dryden", (2.0, 1.0, 0.0), 0.7)
    seeds = [0, 1, 2]
    statuses, p, v, q = fly_batch(
        vehicle, flat, [wind_models(spec, 1, 1.0, 1.0 / RATE_HZ, s)[0] for s in seeds], controller
    )
    for b, seed in enumerate(seeds):
        wind = wind_models(spec, 1, 1.0, 0.01, seed)[0]
        status, p1, v1, q1 = fly_drone(vehicle, flat, wind, controller=controller)
        assert statuses[b] == status == "complete"
        assert np.max(np.abs(p[b] - p1)) < 1e-9 and np.max(np.abs(v[b] - v1)) < 1e-9
        assert np.max(np.abs(q[b] - q1)) < 1e-9


def _write_plan(path: Path) -> Path:
    plan = handmade_plan()
    write_document(make_document("plan", plan.to_dict(), make_provenance("refine")), path)
    return path


def test_cli_flight_below_the_margin_exits_4_satisfied_but_not_within(tmp_path: Path, cli) -> None:  # type: ignore[no-untyped-def]
    """0 <= flown ρ < ζ: exit 4, "satisfied but not within margin" in the text, flight.json
    and --json, the worst clause named (#30: it used to exit 0, "satisfies the spec")."""
    plan = tmp_path / "plan.json"
    doc = make_document("plan", handmade_plan(offset_m=0.17).to_dict(), make_provenance("refine"))
    write_document(doc, plan)  # separation 0.03 m < ζ 0.05
    out = tmp_path / "flight.json"
    run = cli("fly", str(plan), "-o", str(out), "--json")
    assert run.returncode == 4, run.stderr
    data = json.loads(out.read_text())
    assert 0 <= data["flown_robustness"] < data["robustness_threshold"] == 0.05
    assert data["satisfied"] is True and data["within_margin"] is False
    (sep,) = [c for c in data["clauses"] if c["name"] == "separation_uav1_uav2"]
    assert sep["satisfied"] is True and sep["within_margin"] is False
    for c in data["clauses"]:  # both words in one sense, clause by clause
        flown = c["flown_robustness"]
        assert c["satisfied"] == (flown is None or flown >= 0)
        assert c["within_margin"] == (flown is None or flown >= 0.05)
    summary = json.loads(run.stdout)
    assert summary["exit_code"] == 4 and summary["satisfied"] and not summary["within_margin"]
    assert "): satisfied but not within margin; flown robustness" in run.stderr
    last = run.stderr.strip().splitlines()[-1]
    assert last.startswith("stlmission: error: the flight is satisfied but not within margin: ")
    assert "worst clause separation_uav1_uav2" in last


def test_cli_flies_a_plan_and_writes_a_valid_flight(tmp_path: Path, cli) -> None:  # type: ignore[no-untyped-def]
    plan = _write_plan(tmp_path / "plan.json")
    out = tmp_path / "flight.json"
    args = ["fly", str(plan), "-o", str(out), "--wind", "dryden:1,0.3", "--seed", "5"]
    run = cli(*args, "--plots", str(tmp_path / "figs"))
    assert run.returncode == 0, run.stderr
    assert (
        "flight on crazyflie, controller dob (wind dryden:1,0.3,0, seed 5): satisfied and "
        "within margin" in run.stderr
    )
    doc = load_document(out, "flight")
    data = doc.data
    assert data["provenance"]["seed"] == 5
    assert data["provenance"]["options"]["vehicle"] == "crazyflie"
    drone = data["drones"][0]
    n = len(drone["samples"]["t"])
    assert n == round(20.0 * RATE_HZ) + 1 and len(drone["samples"]["q"]) == n
    assert drone["tracking"]["max_m"] == pytest.approx(max(drone["samples"]["error_m"]))
    assert data["flown_robustness"] == min(  # the formula is the conjunction of its clauses
        c["flown_robustness"] for c in data["clauses"] if c["flown_robustness"] is not None
    )
    assert sorted(p.name for p in (tmp_path / "figs").iterdir()) == [
        "flight_error.png",
        "flight_paths.png",
        "flight_robustness.png",
    ]
    again = tmp_path / "again.json"
    assert cli(*args[:3], str(again), *args[4:]).returncode == 0
    strip = lambda d: {k: v for k, v in d.items() if k != "timings"}  # noqa: E731
    assert strip(json.loads(again.read_text())) == strip(json.loads(out.read_text()))
    assert cli("validate", str(plan), str(out)).returncode == 0


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--vehicle", "jumbo"], "unknown vehicle 'jumbo'"),
        (["--wind", "dryden:fast,1"], "--wind: expected numbers"),
        (["--wind", "gale:3"], "--wind: expected none, constant"),
        (["--seed", "-1"], "--seed: expected an integer >= 0"),
        (["--rate-hz", "1"], "--rate-hz: expected a rate in [10, 2000] Hz"),
        (["--integrator", "euler"], "--integrator: expected one of rk4, rk45"),
        (["--controller", "pid"], "--controller: expected one of dob, se3"),
    ],
)
def test_cli_bad_inputs_exit_2_with_one_line(tmp_path: Path, cli, args, message) -> None:  # type: ignore[no-untyped-def]
    plan = _write_plan(tmp_path / "plan.json")
    run = cli("fly", str(plan), "-o", str(tmp_path / "f.json"), *args)
    assert run.returncode == 2
    assert message in run.stderr and len(run.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "f.json").exists()


def test_cli_refuses_a_vehicle_too_weak_for_the_limits(tmp_path: Path, cli) -> None:  # type: ignore[no-untyped-def]
    plan = handmade_plan(accel_limit_x=5.0)  # 5 m/s² sideways needs 29° of tilt
    path = tmp_path / "plan.json"
    write_document(make_document("plan", plan.to_dict(), make_provenance("refine")), path)
    run = cli("fly", str(path), "-o", str(tmp_path / "f.json"))
    assert run.returncode == 3
    assert "drone uav1: its acceleration limits need" in run.stderr
    assert "the crazyflie allows 20°" in run.stderr


def test_margin_study_quick_mode_writes_its_table(tmp_path: Path) -> None:
    import csv
    import os
    import subprocess
    import sys

    from tests.conftest import ROOT

    plan = _write_plan(tmp_path / "plan.json")
    out = tmp_path / "study"
    run = subprocess.run(
        [
            sys.executable,
            str(ROOT / "scripts" / "fly_margin.py"),
            "--quick",
            "--plan",
            str(plan),
            "--out",
            str(out),
        ],
        capture_output=True,
        text=True,
        check=False,
        env={**os.environ, "MPLBACKEND": "Agg"},
    )
    assert run.returncode == 0, run.stderr
    assert "| mean wind m/s | gust σ m/s | flights |" in run.stdout
    rows = list(csv.DictReader((out / "flights.csv").read_text().splitlines()))
    assert len(rows) == 4 and {r["seed"] for r in rows} == {"0", "1"}
    cells = list(csv.DictReader((out / "cells.csv").read_text().splitlines()))
    assert [float(c["mean_mps"]) for c in cells] == [0.0, 2.0]
    assert all(0.0 <= float(c["success_rate"]) <= 1.0 for c in cells)
    assert (out / "success_vs_wind.png").stat().st_size > 10_000
