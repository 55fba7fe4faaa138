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
        clause = clauses[f"pointing_{task}"]
        assert clause.sampled_robustness == pytest.approx(expected, abs=1e-9)
        assert clause.robustness is not None and clause.robustness <= expected + 1e-9
        checked += 1
    assert checked == len(plan.scene.task_names)


def test_heading_validates_itself() -> None:
    with pytest.raises(ValueError, match="one length"):
        Heading(1.0, 0.0, np.zeros(3), np.zeros(2))
    with pytest.raises(ValueError, match="finite"):
        Heading(1.0, 0.0, np.array([0.0, np.nan]), np.zeros(2))


def _dense_pointing(plan: Plan, headings: dict[str, Heading], per_cell: int = 24) -> dict:
    """Each pointing clause's robustness on a grid ``per_cell`` times finer than the
    samples, from the primitive, the heading and the geometric gimbal pitch, written
    here from the scene's numbers."""
    windows = {w.task: w for w in plan.windows}
    out = {}
    for task in plan.scene.task_names:
        w = windows[task]
        drone = plan.drone(w.drone)
        camera = plan.scene.mission.camera_of(w.drone)
        imaging = plan.scene.mission.imaging_of(task)
        assert camera is not None and imaging is not None
        dwell = next(x.dwell_s for x in (*plan.scene.pylons, *plan.scene.scans) if x.name == task)
        cells = round(dwell / plan.sample_period_s)
        t = w.start_s + np.linspace(0.0, dwell, cells * per_cell + 1)
        p = drone.waypoints.evaluate(t).p
        yaw = headings[w.drone].evaluate(t).yaw
        worst = 0.0
        for k in range(t.size):
            v = _aim_point(plan, task, p[k]) - p[k]
            pitch = np.clip(np.arctan2(v[2], np.hypot(v[0], v[1])), *camera.pitch_range_rad)
            c = np.array(
                [np.cos(pitch) * np.cos(yaw[k]), np.cos(pitch) * np.sin(yaw[k]), np.sin(pitch)]
            )
            miss = np.linalg.norm(np.cross(v, c)) if v @ c > 0 else np.linalg.norm(v)
            worst = max(worst, float(miss))
        out[f"pointing_{task}"] = imaging.pointing_tolerance_m - worst
    return out


def _certificate(plan: Plan, headings: dict[str, Heading]):  # type: ignore[no-untyped-def]
    from stlmission.certificate import certified_spec
    from stlmission.spec import certify

    trajectories = {d.name: d.waypoints for d in plan.drones}
    spec = certified_spec(plan)
    return certify(spec, trajectories, plan.sample_period_s, headings, plan.scene, plan.windows)


def test_pointing_clauses_are_bounded_between_samples(plan: Plan) -> None:
    """The certified pointing robustness is a lower bound of the robustness on a grid
    24 times finer than the samples, and the plan's robustness is the certificate's."""
    headings = {d.name: d.heading for d in plan.drones if d.heading is not None}
    found = _certificate(plan, headings)
    dense = _dense_pointing(plan, headings)
    pointing = {c.clause.name: c for c in found.clauses if c.clause.kind == "pointing"}
    assert set(pointing) == set(dense)
    for name, c in pointing.items():
        assert c.continuous <= dense[name] + 1e-9
        assert c.sampled >= dense[name] - 1e-9  # the samples are on the dense grid
        assert c.continuous >= dense[name] - 0.05  # sound, and not uselessly loose
    assert plan.robustness == pytest.approx(found.continuous, abs=1e-9)


def _wild(heading: Heading, seed: int) -> Heading:
    """A heading through random yaws (±1 rad about the plan's) on the same waypoints:
    the rates follow the primitive's dynamics from rest."""
    rng = np.random.default_rng(seed)
    psi = heading.yaw_rad + rng.uniform(-1.0, 1.0, heading.yaw_rad.size)
    T = heading.segment_time_s
    omega = np.zeros_like(psi)
    for k in range(psi.size - 1):
        delta = psi[k + 1] - psi[k] - T * omega[k]
        omega[k + 1] = omega[k] + 1.875 * delta / T
    return Heading(T, heading.start_time_s, psi, omega)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_pointing_bound_holds_for_a_fast_turning_camera(plan: Plan, seed: int) -> None:
    """Fast yaw (rates far above the camera's limits): the bound between samples must
    still stay below the densely resampled robustness."""
    headings = {
        d.name: _wild(d.heading, seed + 10 * i)
        for i, d in enumerate(plan.drones)
        if d.heading is not None
    }
    found = _certificate(plan, headings)
    dense = _dense_pointing(plan, headings)
    for c in found.clauses:
        if c.clause.kind == "pointing":
            assert c.continuous <= dense[c.clause.name] + 1e-9
