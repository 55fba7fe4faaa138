"""``simulate --plant rotorpy``: the closed loop flown on rotorpy's quadrotor.

A hover and a straight out-and-back with no event stay on the plan; a shipped scenario
replans from the flown state; same seed, same artefact; the point mass is unchanged;
without rotorpy the option says how to install it.
"""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from stlmission.kernel.artefacts.documents import SCHEMA_VERSIONS
from stlmission.kernel.errors import EnvironmentFailure, InputError
from stlmission.simulation import Scenario, Wind, simulate
from stlmission.simulation.plant import plant_options
from tests.report.handmade import handmade_plan

pytest.importorskip("rotorpy", reason="the fly extra is not installed: pip install '.[fly]'")

from stlmission.fly.flight import fly_plan
from stlmission.fly.vehicle import builtin_vehicle


def _rotorpy(wind: str = "none", vehicle: str = "crazyflie", controller: str = "dob") -> Any:
    return plant_options("rotorpy", vehicle, wind, None, controller)


def test_hover_and_straight_leg_stay_on_the_plan_without_events() -> None:
    plan = handmade_plan()
    result = simulate(plan, Scenario(name="calm"), plant=_rotorpy())
    assert not result.triggers and not result.replans and not result.warnings
    errors = {e["drone"]: e for e in result.plant["tracking_error"]}
    for d in plan.drones:
        reference = d.waypoints.evaluate(result.times).p
        gap = np.max(np.linalg.norm(result.positions[d.name] - reference, axis=1))
        assert gap <= errors[d.name]["max_m"] + 1e-12
    # uav2 hovers: rotorpy's hover is an equilibrium of the loop, exactly.
    assert errors["uav2"]["max_m"] < 1e-9
    # uav1's 0.5 m/s legs: the Crazyflie lags, by a few centimetres at most.
    assert 1e-3 < errors["uav1"]["max_m"] < 0.05
    # With no event and no disturbance the plant flies exactly what ``fly`` flies.
    flight = fly_plan(plan, builtin_vehicle("crazyflie"))
    for d in flight.drones:
        on_grid = np.searchsorted(d.t, result.times - 1e-9)
        assert np.allclose(d.t[on_grid], result.times, atol=1e-9)
        assert np.allclose(d.p[on_grid], result.positions[d.name], atol=1e-8)
        assert errors[d.name]["max_m"] == pytest.approx(d.tracking.max_m, abs=1e-8)
    assert result.final_robustness == pytest.approx(plan.robustness, abs=0.03)
    assert result.satisfied
    assert result.plant["model"] == "rotorpy" and result.plant["control_step_s"] == 0.01
    # The monitor predicts with the controller's horizontal gains (the Crazyflie set's 10, 5).
    assert result.plant["tracking"]["natural_frequency_radps"] == pytest.approx(10.0**0.5)
    assert result.plant["controller"] == "dob"


@pytest.mark.slow  # a minute or more of rotorpy flight: CI's slow suite
def test_scenario_disturbance_pushes_the_quadrotor_as_it_pushes_the_point_mass() -> None:
    # A constant 0.2 m/s² push along x: the PD loops (point mass, stock SE(3)) settle at
    # push / k_p; the disturbance observer of the default controller takes it out.
    plan = handmade_plan()
    scenario = Scenario(name="push", wind=Wind(mean_mps2=(0.2, 0.0, 0.0)))
    flown = simulate(plan, scenario, plant=_rotorpy(controller="se3"))
    point = simulate(plan, scenario)
    home = np.array(plan.drone("uav2").waypoints.positions[0])
    for result, kp in ((flown, 6.5), (point, scenario.tracking.kp)):
        drift = result.positions["uav2"][-1] - home
        assert drift[0] == pytest.approx(0.2 / kp, rel=0.05)
        assert abs(drift[1]) < 1e-6
    observed = simulate(plan, scenario, plant=_rotorpy())
    assert np.linalg.norm(observed.positions["uav2"][-1] - home) < 0.02 * 0.2 / 6.5


def _write_plan(path: Path, **kwargs: Any) -> Path:
    from stlmission.kernel.artefacts import make_document, make_provenance, write_document

    plan = handmade_plan(**kwargs)
    write_document(make_document("plan", plan.to_dict(), make_provenance("refine")), path)
    return path


@pytest.mark.slow  # a minute or more of rotorpy flight: CI's slow suite
def test_cli_rotorpy_plant_is_deterministic_under_a_seed(tmp_path: Path, cli: Any) -> None:
    plan = _write_plan(tmp_path / "plan.json")
    docs = []
    for i, seed in enumerate((3, 3, 4)):
        out = tmp_path / f"sim{i}.json"
        args = ["--plant", "rotorpy", "--wind", "dryden:1,0.5", "--seed", str(seed)]
        run = cli("simulate", str(plan), "-o", str(out), *args)
        assert run.returncode == 0, run.stderr
        assert "on rotorpy's crazyflie in wind dryden:1,0.5,0, max tracking error" in run.stderr
        assert cli("validate", str(out)).returncode == 0
        docs.append(json.loads(out.read_text()))
    first, again, other = ({k: v for k, v in d.items() if k != "timings"} for d in docs)
    assert first == again
    assert first["drones"] != other["drones"]
    assert first["schema_version"] == SCHEMA_VERSIONS["simulation"]
    assert first["plant"]["seed"] == 3 and first["plant"]["wind"]["kind"] == "dryden"
    assert first["provenance"]["options"]["plant"] == "rotorpy"
    assert "rotorpy" in first["provenance"]["solvers"]


def test_cli_refuses_a_vehicle_too_weak_for_the_plan(tmp_path: Path, cli: Any) -> None:
    plan = _write_plan(tmp_path / "plan.json", accel_limit_x=5.0)
    out = tmp_path / "sim.json"
    run = cli("simulate", str(plan), "-o", str(out), "--plant", "rotorpy")
    assert run.returncode == 3
    assert "drone uav1: its acceleration limits need" in run.stderr and not out.exists()
    run = cli("simulate", str(plan), "-o", str(out), "--vehicle", "crazyflie")
    assert run.returncode == 2
    assert "--vehicle: only with --plant rotorpy" in run.stderr and not out.exists()


def test_plant_options_are_checked() -> None:
    assert plant_options("point-mass", None, None, None) is None
    with pytest.raises(InputError, match=r"plant: expected one of point-mass, rotorpy"):
        plant_options("gazebo", None, None, None)
    with pytest.raises(InputError, match=r"`vehicle`, `wind`: only with `plant` rotorpy"):
        plant_options("point-mass", "crazyflie", "none", None)
    with pytest.raises(InputError, match=r"rate_hz: expected a rate in \[10, 2000\] Hz"):
        plant_options("rotorpy", None, None, 5.0)
    with pytest.raises(InputError, match=r"wind: expected"):
        plant_options("rotorpy", None, "hurricane", None)


def test_without_rotorpy_the_rotorpy_plant_says_how_to_install_it(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    real = importlib.util.find_spec
    monkeypatch.setattr(
        importlib.util,
        "find_spec",
        lambda name, *a: None if name.split(".")[0] == "rotorpy" else real(name, *a),
    )
    with pytest.raises(
        EnvironmentFailure, match=r"pip install -c constraints.txt '\.\[fly\]'"
    ) as caught:
        plant_options("rotorpy", None, None, None)
    assert caught.value.exit_code == 5  # the same as ``fly``


def test_without_rotorpy_simulate_says_how_to_install_it_and_exits_5(tmp_path: Path) -> None:
    import subprocess
    import sys

    plan = _write_plan(tmp_path / "plan.json")
    code = (
        "import sys, importlib.util\n"
        "real = importlib.util.find_spec\n"
        "importlib.util.find_spec = (\n"
        "    lambda name, *a: None if name.split('.')[0] == 'rotorpy' else real(name, *a))\n"
        "from stlmission.cli import main\n"
        f"sys.argv = ['stlmission', 'simulate', {str(plan)!r}, '-o', 'x.json', '--plant', "
        "'rotorpy']\n"
        "main()\n"
    )
    run = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=False, cwd=tmp_path
    )
    assert run.returncode == 5
    assert "pip install -c constraints.txt '.[fly]'" in run.stderr and "Traceback" not in run.stderr
    assert not (tmp_path / "x.json").exists()
