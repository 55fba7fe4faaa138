"""A camera plan's yaw leaves the planner: exported as planned, flown as planned."""

from __future__ import annotations

import numpy as np
import pytest

from stlmission.camera.photos import yaw_of_quaternions
from stlmission.export import sample_trajectory, yaw_source
from stlmission.export.frames import YAW_PLANNED, ExportFrame
from stlmission.fly.flight import FlightOptions, fly_plan
from stlmission.fly.vehicle import builtin_vehicle
from stlmission.model.plan import Plan


@pytest.mark.parametrize("heading_deg", [0.0, 30.0])
def test_the_export_carries_the_planned_yaw(plan: Plan, heading_deg: float) -> None:
    assert yaw_source(plan) == YAW_PLANNED
    frame = ExportFrame(heading_deg=heading_deg)
    for drone in plan.drones:
        assert drone.heading is not None
        table = sample_trajectory(plan, drone.name, 50.0, "enu", frame)
        planned = drone.heading.evaluate(table.t)
        assert np.allclose(table.yaw, planned.yaw + np.radians(heading_deg), atol=1e-9)
        assert np.allclose(table.yaw_rate, planned.rate, atol=1e-9)


@pytest.mark.slow
def test_fly_tracks_the_planned_yaw(plan: Plan) -> None:
    """rotorpy's SE(3) flight follows the heading: the flown body yaw stays within a few
    degrees of the plan (it would drift by the whole planned turn if yaw were held)."""
    result = fly_plan(plan, builtin_vehicle("crazyflie"), FlightOptions())
    for flight in result.drones:
        heading = plan.drone(flight.name).heading
        assert heading is not None
        planned = heading.evaluate(flight.t).yaw
        flown = yaw_of_quaternions(flight.q)
        error = np.angle(np.exp(1j * (flown - planned)))
        turn = float(np.ptp(planned))
        assert turn > np.radians(20.0)  # the plan does turn the camera
        assert np.abs(error).max() < np.radians(5.0)
