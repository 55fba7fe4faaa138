"""The planned heading: exact limits between samples, pointing certified independently."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from stlmission.camera.heading import heading_at
from stlmission.kernel.artefacts import dumps
from stlmission.maths.dynamics import Heading
from stlmission.model.plan import Plan
from stlmission.report import make_report


def test_every_drone_has_a_heading_and_the_plan_is_satisfied(plan: Plan) -> None:
    assert plan.passed, plan.reason
    assert all(d.heading is not None for d in plan.drones)
    kinds = [c.kind for c in plan.clauses]
    assert kinds.count("pointing") == len(plan.scene.task_names)


def test_yaw_limits_hold_at_200_hz(plan: Plan) -> None:
    for drone in plan.drones:
        camera = plan.scene.mission.camera_of(drone.name)
        assert camera is not None and drone.heading is not None
        w = drone.waypoints
        t = np.arange(w.start_time_s, w.end_time_s, 1 / 200)
        h = heading_at(plan, drone.name, t)
        assert np.abs(h.rate).max() <= camera.max_yaw_rate_radps * (1 + 1e-6)
        assert np.abs(h.acceleration).max() <= camera.max_yaw_acceleration_radps2 * (1 + 1e-6)
        # The exact peaks bound the dense samples, and the primitive is what it says:
        # rate and acceleration are the derivatives of the yaw (central differences).
        assert np.abs(h.acceleration).max() <= drone.heading.peak_acceleration() * (1 + 1e-9)
        dt = 1 / 200
        assert np.allclose(np.gradient(h.yaw, dt)[1:-1], h.rate[1:-1], atol=1e-3)
        assert np.allclose(np.gradient(h.rate, dt)[1:-1], h.acceleration[1:-1], atol=2e-2)
        assert drone.heading.dynamics_residual() < 1e-7


def test_heading_at_gives_zeros_without_a_camera(plan: Plan) -> None:
    drones = tuple(dataclasses.replace(d, heading=None) for d in plan.drones)
    bare = dataclasses.replace(plan, drones=drones)
    h = heading_at(bare, "uav1", np.array([0.0, 10.0, 20.0]))
    assert not h.yaw.any() and not h.rate.any() and not h.acceleration.any()


def test_heading_round_trips_through_plan_json(plan: Plan) -> None:
    data = json.loads(dumps(plan.to_dict()))
    drone = data["drones"][0]
    assert set(drone["heading"]) == {"segment_time_s", "start_time_s", "yaw_rad", "yaw_rate_radps"}
    assert len(drone["samples"]["yaw_rad"]) == len(drone["samples"]["t"])
    again = Plan.from_dict(data)
    assert again.drones[0].heading is not None
    assert np.allclose(again.drones[0].heading.yaw_rad, plan.drones[0].heading.yaw_rad)  # type: ignore[union-attr]


def _aim_point(plan: Plan, task: str, p: np.ndarray) -> np.ndarray:
    """The inspected surface point for position p, written from the scene's numbers."""
    scene = plan.scene
    for t in scene.pylons:
        if t.name == task:
            assert t.surface_m is not None
            return np.array([t.surface_m[0], t.surface_m[1], p[2]])
    scan = next(s for s in scene.scans if s.name == task)
    u = np.array(scan.span_direction)
    sigma = float((p - np.array(scan.span_origin_m)) @ u)
    points = np.array(scan.path_m) - scan.standoff_m * np.array(scan.side_normal)
    return np.array([np.interp(sigma, scan.path_spans_m, points[:, j]) for j in range(3)])


def test_pointing_clauses_equal_an_independent_evaluation(plan: Plan) -> None:
    """The report's pointing clauses against the miss distance computed here from the
    plan.json samples (yaw, gimbal pitch) and the scene's numbers."""
    data = json.loads(dumps(plan.to_dict()))
    samples = {d["name"]: d["samples"] for d in data["drones"]}
    report = make_report(plan)
    clauses = {c.name: c for c in report.clauses}
    windows = {w.task: w for w in plan.windows}
    checked = 0
    for task in plan.scene.task_names:
        w = windows[task]
        s = samples[w.drone]
        imaging = plan.scene.mission.imaging_of(task)
        assert imaging is not None
        t = np.array(s["t"])
        dwell = next(x.dwell_s for x in (*plan.scene.pylons, *plan.scene.scans) if x.name == task)
        inside = (t >= w.start_s - 1e-9) & (t <= w.start_s + dwell + 1e-9)
        worst = -np.inf
        for i in np.flatnonzero(inside):
            p = np.array(s["p"][i])
            yaw, pitch = s["yaw_rad"][i], s["gimbal_pitch_rad"][i]
            c = np.array([np.cos(pitch) * np.cos(yaw), np.cos(pitch) * np.sin(yaw), np.sin(pitch)])
            v = _aim_point(plan, task, p) - p
            miss = np.linalg.norm(np.cross(v, c)) if v @ c > 0 else np.linalg.norm(v)
            worst = max(worst, miss)
        expected = imaging.pointing_tolerance_m - worst
        assert clauses[f"pointing_{task}"].robustness == pytest.approx(expected, abs=1e-9)
        checked += 1
    assert checked == len(plan.scene.task_names)


def test_heading_validates_itself() -> None:
    with pytest.raises(ValueError, match="one length"):
        Heading(1.0, 0.0, np.zeros(3), np.zeros(2))
    with pytest.raises(ValueError, match="finite"):
        Heading(1.0, 0.0, np.array([0.0, np.nan]), np.zeros(2))


def test_pointing_clauses_are_certified_at_the_samples_only(plan: Plan) -> None:
    """aim has no bound between samples: the certificate takes the pointing clauses'
    sampled value, bounds every other clause between samples, and the report says so."""
    from stlmission.certificate import certified_spec
    from stlmission.spec import MissionSpec, certify

    spec = certified_spec(plan)
    trajectories = {d.name: d.waypoints for d in plan.drones}
    headings = {d.name: d.heading for d in plan.drones if d.heading is not None}
    found = certify(spec, trajectories, plan.sample_period_s, headings, plan.scene, plan.windows)
    pointing = [c for c in found.clauses if c.clause.kind == "pointing"]
    assert pointing and found.sampled_only == tuple(c.clause.name for c in pointing)
    assert all(c.continuous == c.sampled for c in pointing)
    others = MissionSpec(tuple(c for c in spec.clauses if c.kind != "pointing"), spec.environment)
    rest = certify(others, trajectories, plan.sample_period_s)
    assert not rest.sampled_only
    expected = min(rest.continuous, *(c.sampled for c in pointing))
    assert found.continuous == pytest.approx(expected, abs=1e-12)
    assert plan.robustness == pytest.approx(found.continuous, abs=1e-9)
    report = make_report(plan)
    assert any("certified at the samples only" in n for n in report.notes)
