"""Flat outputs of the primitive (exact derivatives), wind parsing and vehicle checks.

Nothing here needs rotorpy: the vehicle checks use the derived inspection set and
parameter YAML files.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from stlmission.fly.flat import flat_outputs
from stlmission.fly.vehicle import (
    GRAVITY_MPS2,
    THRUST_RESERVE,
    builtin_vehicle,
    check_demand,
    check_limits,
    load_vehicle,
)
from stlmission.fly.wind import DrydenAir, WindSpec, parse_wind, wind_models
from stlmission.kernel.errors import InfeasibleError, InputError
from stlmission.maths.dynamics import Limits, Waypoints, velocities_from_positions

positions = st.lists(st.tuples(*[st.floats(-3.0, 3.0) for _ in range(3)]), min_size=3, max_size=6)


def _waypoints(points: list[tuple[float, float, float]], T: float = 0.8) -> Waypoints:
    p = np.array(points)
    return Waypoints(T, 1.0, p, velocities_from_positions(p, np.zeros(3), T))


@settings(max_examples=30, deadline=None)
@given(positions, st.floats(0.5, 2.0))
def test_derivatives_match_central_differences_inside_segments(points, T):  # type: ignore[no-untyped-def]
    w = _waypoints(points, T)
    # Times strictly inside segments (jerk and snap jump at waypoints).
    tau = np.array([0.13, 0.37, 0.5, 0.71, 0.88])
    t = np.concatenate([w.start_time_s + (k + tau) * T for k in range(w.segments)])
    h = 1e-4
    f, fp, fm = flat_outputs(w, t), flat_outputs(w, t + h), flat_outputs(w, t - h)
    scale = 1.0 + np.max(np.abs(w.deltas)) / T**4
    for name, lower in (("v", "p"), ("a", "v"), ("jerk", "a"), ("snap", "jerk")):
        numeric = (getattr(fp, lower) - getattr(fm, lower)) / (2 * h)
        assert np.allclose(getattr(f, name), numeric, atol=1e-5 * scale), name


def test_jerk_and_snap_of_one_rest_to_rest_segment_are_the_closed_form() -> None:
    # One segment from rest at 0 to rest at L = 15/8 ... with v_1 = 0 needs two segments;
    # use Δ directly: p(t) = Δ (10τ³ − 15τ⁴ + 6τ⁵)/4 for one segment from rest.
    T, L = 2.0, 1.2
    p = np.array([[0.0, 0.0, 1.0], [L, 0.0, 1.0]])
    w = Waypoints(T, 0.0, p, velocities_from_positions(p, np.zeros(3), T))
    t = np.array([0.0, 0.5, 1.0, 1.5])
    tau = t / T
    f = flat_outputs(w, t)
    assert np.allclose(f.jerk[:, 0], 7.5 * L / T**3 * (2 - 6 * tau + 3 * tau**2))
    assert np.allclose(f.snap[:, 0], 7.5 * L / T**4 * (6 * tau - 6))
    assert np.allclose(f.jerk[:, 1:], 0.0) and np.allclose(f.snap[:, 1:], 0.0)


def test_outside_the_span_the_drone_holds_at_rest() -> None:
    w = _waypoints([(0, 0, 1), (1, 0, 1), (1, 1, 1)])
    f = flat_outputs(w, np.array([0.0, 0.5, w.end_time_s + 1.0]))
    assert np.allclose(f.p[:2], [0, 0, 1]) and np.allclose(f.p[2], w.positions[-1])
    for arr in (f.v, f.a, f.jerk, f.snap):
        assert np.allclose(arr, 0.0)
    assert f.at(0)["yaw"] == 0.0 and set(f.at(0)) >= {"x", "x_dot", "x_ddddot", "yaw_dot"}


@pytest.mark.parametrize(
    ("text", "kind", "mean", "sigma"),
    [
        ("none", "none", (0, 0, 0), 0.0),
        ("constant:1,-2,0.5", "constant", (1, -2, 0.5), 0.0),
        ("dryden:3,0.5", "dryden", (3, 0, 0), 0.5),
        ("dryden:2,1,90", "dryden", (0, 2, 0), 1.0),
    ],
)
def test_wind_specs_parse(text: str, kind: str, mean: tuple[float, ...], sigma: float) -> None:
    spec = parse_wind(text)
    assert spec.kind == kind and spec.intensity_mps == sigma
    assert np.allclose(spec.mean_mps, mean, atol=1e-12)
    assert parse_wind(spec.text()).mean_mps == pytest.approx(spec.mean_mps, abs=1e-9)


@pytest.mark.parametrize(
    "text",
    ["breeze", "constant:1,2", "constant:a,b,c", "dryden:1", "dryden:-1,0.5", "dryden:1,-0.5",
     "dryden:1,2,3,4", "constant:nan,0,0", "none:1"],
)  # fmt: skip
def test_malformed_wind_specs_are_refused(text: str) -> None:
    with pytest.raises(InputError, match="--wind"):
        parse_wind(text)


def test_dryden_gusts_have_the_asked_std_and_correlation_and_follow_the_seed() -> None:
    spec = WindSpec("dryden", (2.0, 0.0, 0.0), 0.8)
    step = 0.05
    air = DrydenAir(spec, 5.0, step, np.random.Generator(np.random.PCG64(1)))
    samples = np.array([air.update(0.0, np.zeros(3)) for _ in range(40000)])
    gust = samples - np.array(spec.mean_mps)
    assert np.std(gust[:, 0]) == pytest.approx(0.8, rel=0.08)
    assert np.std(gust[:, 2]) == pytest.approx(air.sigma[2], rel=0.08)
    lag1 = np.corrcoef(gust[:-1, 0], gust[1:, 0])[0, 1]
    assert lag1 == pytest.approx(air.phi[0], abs=0.02)
    a, b = wind_models(spec, 2, 5.0, step, seed=7), wind_models(spec, 2, 5.0, step, seed=7)
    first = [a[0].update(0, np.zeros(3)) for _ in range(5)]
    assert np.array_equal(first, [b[0].update(0, np.zeros(3)) for _ in range(5)])
    assert not np.array_equal(first, [a[1].update(0, np.zeros(3)) for _ in range(5)])


def test_limits_beyond_the_vehicle_are_refused_with_the_figures() -> None:
    vehicle = builtin_vehicle("inspection")
    check_limits("ok", Limits((8, 8, 4), (3, 3, 2)), vehicle)
    with pytest.raises(InfeasibleError, match=r"drone big: .* of tilt, the inspection allows 35°"):
        check_limits("big", Limits((8, 8, 4), (6, 6, 2)), vehicle)
    # Vertical acceleration so large that the thrust runs out before the tilt does.
    room = (1 - THRUST_RESERVE) * vehicle.thrust_to_weight * GRAVITY_MPS2 - GRAVITY_MPS2
    with pytest.raises(InfeasibleError, match=r"g of thrust, the inspection delivers 2.20 g"):
        check_limits("up", Limits((8, 8, 4), (0.1, 0.1, room + 0.5)), vehicle)


def test_plan_demand_counts_drag_at_the_airspeed() -> None:
    vehicle = builtin_vehicle("inspection")
    t = np.zeros(1)
    v = np.array([[12.0, 0.0, 0.0]])
    a = np.zeros((1, 3))
    check_demand("calm", t, v, a, vehicle, np.zeros(3))
    drag = -float(vehicle.drag_accel(v)[0, 0])
    tilt = math.degrees(math.atan(drag / GRAVITY_MPS2))
    assert 15.0 < tilt < 35.0  # cruising at 12 m/s tilts the vehicle into the airflow
    with pytest.raises(InfeasibleError, match=r"drone headwind: its plan needs .* tilt at t = 0"):
        check_demand("headwind", t, v, a, vehicle, np.array([-8.0, 0.0, 0.0]))


def test_vehicle_files_load_and_bad_ones_say_what_is_wrong(tmp_path: Path) -> None:
    good = tmp_path / "quad.yaml"
    good.write_text(
        "name: test_quad\nmax_tilt_deg: 25\nmass: 1.0\nIxx: 0.01\nIyy: 0.01\nIzz: 0.02\n"
        "num_rotors: 4\nrotor_pos: {r1: [0.1, 0.1, 0], r2: [0.1, -0.1, 0], r3: [-0.1, -0.1, 0],"
        " r4: [-0.1, 0.1, 0]}\nrotor_directions: [1, -1, 1, -1]\nk_eta: 1.0e-5\nk_m: 2.0e-7\n"
        "tau_m: 0.02\nrotor_speed_min: 0\nrotor_speed_max: 1000\n"
    )
    vehicle = load_vehicle(str(good))
    assert vehicle.name == "test_quad" and vehicle.thrust_to_weight == pytest.approx(
        4 * 1e-5 * 1000**2 / 9.81
    )
    bad = tmp_path / "bad.yaml"
    bad.write_text(good.read_text().replace("max_tilt_deg: 25\n", ""))
    with pytest.raises(InputError, match=r"bad\.yaml: max_tilt_deg: expected a number"):
        load_vehicle(str(bad))
    bad.write_text(good.read_text().replace("k_eta: 1.0e-5\n", ""))
    with pytest.raises(InputError, match=r"bad.yaml: not a usable vehicle: .*k_eta"):
        load_vehicle(str(bad))
    with pytest.raises(InputError, match="cannot read the vehicle file"):
        load_vehicle(str(tmp_path / "missing.yaml"))
    with pytest.raises(InputError, match=r"unknown vehicle 'jumbo'; expected one of crazyflie"):
        load_vehicle("jumbo")


def test_without_rotorpy_fly_says_how_to_install_it_and_exits_5(tmp_path: Path) -> None:
    import subprocess
    import sys

    # A meta-path finder that hides rotorpy, then the CLI as a user would run it.
    code = (
        "import sys\n"
        "class Hide:\n"
        "    def find_spec(self, name, path=None, target=None):\n"
        "        if name == 'rotorpy' or name.startswith('rotorpy.'):\n"
        "            raise ModuleNotFoundError(name)\n"
        "sys.meta_path.insert(0, Hide())\n"
        "import importlib.util\n"
        "importlib.util.find_spec = lambda name, *a: None if name == 'rotorpy' else 1\n"
        "from stlmission.cli import main\n"
        f"sys.argv = ['stlmission', 'fly', {str(tmp_path / 'plan.json')!r}, '-o', 'x.json']\n"
        "main()\n"
    )
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=False)
    assert run.returncode == 5
    assert "pip install -c constraints.txt '.[fly]'" in run.stderr and "Traceback" not in run.stderr


def test_importing_the_cli_does_not_import_rotorpy() -> None:
    import subprocess
    import sys

    code = "import sys, stlmission.cli, stlmission.fly\nprint('rotorpy' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
