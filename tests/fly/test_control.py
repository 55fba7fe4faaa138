"""The flight controller (``--controller dob``) against analytic expectations: a steady
wind's bias removed within the settling time, the observer's estimate equal to the model's
drag, a cruise leg without the stock controller's drag lag, an orbit of the analytic
steady-state error of SE(3) control and a fraction of it with the new one."""

from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip("rotorpy", reason="the fly extra is not installed: pip install '.[fly]'")

from stlmission.fly.batch import fly_batch
from stlmission.fly.control import Gains, gains_for
from stlmission.fly.flat import FlatOutputs, flat_outputs
from stlmission.fly.flight import Quadrotor
from stlmission.fly.vehicle import builtin_vehicle
from stlmission.fly.wind import ConstantAir
from stlmission.maths.dynamics import Waypoints

RATE_HZ = 100.0


def _grid(duration_s: float) -> np.ndarray:
    return np.arange(round(duration_s * RATE_HZ) + 1) / RATE_HZ


def _hover(duration_s: float) -> Waypoints:
    p = np.tile(np.array([0.0, 0.0, 1.0]), (round(duration_s) + 1, 1))
    return Waypoints(1.0, 0.0, p, np.zeros_like(p))


@pytest.mark.parametrize(("name", "wind"), [("crazyflie", 2.0), ("inspection", 8.0)])
def test_a_steady_wind_bias_is_gone_within_the_settling_time(name: str, wind: float) -> None:
    vehicle = builtin_vehicle(name)
    gains = gains_for(vehicle)
    duration = math.ceil(2.0 * gains.settling_time_s) + 1.0
    flat = flat_outputs(_hover(duration), _grid(duration))
    air = ConstantAir(np.array([0.0, wind, 0.0]))
    quad = Quadrotor(vehicle, flat.p[0], flat.v[0], controller="dob")
    errors = []
    for i in range(flat.t.shape[0] - 1):
        errors.append(float(np.linalg.norm(quad.state["x"] - flat.p[i])))
        quad.step(float(flat.t[i]), flat.at(i), air.update(0.0, flat.p[i]), 0.01)
    errors_a = np.array(errors)
    settled = flat.t[:-1] >= gains.settling_time_s
    # The stock loop's steady bias is drag / k_p: the new one removes it.
    bias = np.linalg.norm(vehicle.drag_accel(np.array([0.0, -wind, 0.0]))) / 6.5
    assert errors_a.max() < bias
    assert errors_a[settled].max() < 0.02 * bias and errors_a[-1] < 1e-3
    # The observer's estimate is the drag of the wind the model does not know about (the
    # level-body model: the vehicle leans into the wind, which changes its drag by a few %).
    expected = vehicle.drag_accel(np.array([0.0, -wind, 0.0]))[0]
    assert quad.tracker is not None
    assert np.allclose(quad.tracker.disturbance[0], expected, atol=0.15 * np.linalg.norm(expected))


def _cruise(speed: float, cruise_s: float) -> Waypoints:
    """Rest, accelerate over two segments, cruise along x at ``speed``, stop, rest."""
    T = 1.0
    # Waypoints speed * T apart at speed while cruising: those segments are linear.
    x = [0.0, 0.0, 0.5 * speed * T]
    x += [x[-1] + speed * T * (k + 1) for k in range(int(cruise_s))]
    x += [x[-1] + 0.5 * speed * T] + [x[-1] + 0.5 * speed * T] * 4
    p = np.column_stack([x, np.zeros(len(x)), np.ones(len(x))])
    v = np.zeros_like(p)
    v[2:-5, 0] = speed
    return Waypoints(T, 0.0, p, v)


@pytest.mark.parametrize("name", ["crazyflie", "inspection"])
def test_cruise_leg_without_the_drag_lag(name: str) -> None:
    vehicle = builtin_vehicle(name)
    speed = 1.0
    w = _cruise(speed, 8.0)
    assert np.allclose(w.velocities[:, 1:], 0.0)
    t = _grid(w.end_time_s)
    flat = flat_outputs(w, t)
    winds = [ConstantAir(np.zeros(3))]
    _, p_se3, _, _ = fly_batch(vehicle, flat, winds, "se3")
    _, p_dob, _, _ = fly_batch(vehicle, flat, [ConstantAir(np.zeros(3))], "dob")
    cruising = (t > 7.0) & (t < 10.0)
    assert np.allclose(flat.v[cruising, 0], speed)
    # SE(3): steady lag drag(v) / k_p behind the reference along x.
    lag = -vehicle.drag_accel(np.array([speed, 0.0, 0.0]))[0, 0] / 6.5
    behind = flat.p[cruising, 0] - p_se3[0, cruising, 0]
    assert behind.mean() == pytest.approx(lag, rel=0.1)
    error = np.linalg.norm(p_dob[0] - flat.p, axis=1)
    assert error[cruising].max() < 0.05 * lag
    assert np.abs(p_dob[0, :, 1]).max() < 1e-6  # on its line
    assert np.linalg.norm(p_dob[0, -1] - flat.p[-1]) < 1e-3  # settled on the end


def _orbit(radius: float, speed: float, duration: float) -> FlatOutputs:
    """Analytic flat outputs of a constant-speed horizontal circle at 1 m height."""
    t = _grid(duration)
    w = speed / radius
    c, s = np.cos(w * t), np.sin(w * t)
    z = np.zeros_like(t)

    def circle(k: int) -> np.ndarray:
        # k-th derivative of r (cos wt, sin wt).
        amp = radius * w**k
        phase = k * math.pi / 2.0
        return np.column_stack(
            [amp * np.cos(w * t + phase), amp * np.sin(w * t + phase), z + (1.0 if k == 0 else 0.0)]
        )

    assert np.allclose(circle(0)[:, 0], radius * c) and np.allclose(circle(0)[:, 1], radius * s)
    return FlatOutputs(t, circle(0), circle(1), circle(2), circle(3), circle(4), np.zeros_like(t))


@pytest.mark.parametrize(
    ("name", "radius", "speed"), [("crazyflie", 1.0, 1.0), ("inspection", 5.0, 3.0)]
)
def test_orbit_keeps_its_radius_and_height(name: str, radius: float, speed: float) -> None:
    vehicle = builtin_vehicle(name)
    flat = _orbit(radius, speed, 16.0)
    _, p_se3, _, _ = fly_batch(vehicle, flat, [ConstantAir(np.zeros(3))], "se3")
    _, p_dob, _, _ = fly_batch(vehicle, flat, [ConstantAir(np.zeros(3))], "dob")
    late = flat.t > 10.0  # the start (level, on the circle at speed) has settled
    # The reference's centripetal acceleration v²/r is fed forward: the flown circle has
    # the planned radius and height, at the planned phase (error is phase lag + radius).
    radii = np.linalg.norm(p_dob[0, late, :2], axis=1)
    assert np.abs(radii - radius).max() < 0.01 * radius
    assert np.abs(p_dob[0, late, 2] - 1.0).max() < 1e-3
    e_dob = np.linalg.norm(p_dob[0, late] - flat.p[late], axis=1)
    e_se3 = np.linalg.norm(p_se3[0, late] - flat.p[late], axis=1)
    # SE(3) lags by its drag over k_p; drag feed-forward and the observer remove most.
    drag = np.linalg.norm(vehicle.drag_accel(np.array([speed, 0.0, 0.0])))
    assert e_se3.mean() > 0.1 * drag / 6.5
    assert e_dob.max() < 0.3 * e_se3.mean()


def test_gains_are_validated_and_settle() -> None:
    with pytest.raises(ValueError, match="positive finite gains"):
        Gains((1.0, 1.0, -1.0), (1.0, 1.0, 1.0), 1.0, 1.0, 1.0)
    with pytest.raises(ValueError, match="observer_rad_s >= 0"):
        Gains((1.0, 1.0, 1.0), (1.0, 1.0, 1.0), -1.0, 1.0, 1.0)
    # Critically damped (ω 2), no observer: e = (1 - (1 + ωt) e^{-ωt}) / k_p is within 2 %
    # of its final value from (1 + ωt) e^{-ωt} = 0.02, ωt = 5.8339.
    gains = Gains((4.0, 4.0, 4.0), (4.0, 4.0, 4.0), 0.0, 1.0, 1.0)
    assert gains.settling_time_s == pytest.approx(5.8339 / 2.0, abs=2e-3)


def test_column_maps_are_the_matrix_product_and_the_same_for_every_batch() -> None:
    from stlmission.fly.control import ColumnMap, rotation

    rng = np.random.default_rng(4)
    for shape in ((9, 16), (3, 3), (1, 4), (4, 3)):
        A = rng.standard_normal(shape) * (rng.random(shape) > 0.3)
        X = rng.standard_normal((shape[1], 40))
        product = ColumnMap(A)(X)
        assert np.allclose(product, A @ X, rtol=0, atol=1e-13)
        # A column's value does not depend on the columns beside it (BLAS's does).
        assert np.array_equal(product[:, 7:8], ColumnMap(A)(X[:, 7:8]))
        assert np.array_equal(product[:, 3:11], ColumnMap(A)(X[:, 3:11]))
    q = rng.standard_normal((4, 5))
    from scipy.spatial.transform import Rotation

    expected = Rotation.from_quat(q.T).as_matrix()  # scipy normalises, as rotation does
    assert np.allclose(rotation(q).transpose(2, 0, 1), expected, atol=1e-14)
