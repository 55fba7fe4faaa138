r"""Many flights at once: rotorpy's vehicle and the flight controllers, vectorised.

The margin study flies the same reference under many gust seeds. rotorpy's
``Multirotor`` and ``SE3Control`` work on one vehicle at a time (about 1 ms a step here,
mostly Python overhead); rotorpy's batched classes need torch. This module is a numpy
transcription of exactly those two pieces — ``Multirotor._s_dot_fn`` /
``compute_body_wrench`` (aero on, no ground) and ``SE3Control.update`` — over a batch
axis, with every constant (inertia, drag matrices, rotor geometry, allocation matrix,
gains) read from rotorpy's own objects, and the same loop as
:func:`stlmission.fly.flight.fly_drone` (zero-order hold, RK4 sub-steps, quaternion
renormalised, rotor speeds clipped). The default controller
(:class:`stlmission.fly.control.TrackingController`) is numpy over a batch already:
the same object flies both paths. Every drone of every seed is one member of one batch
(each member tracks its drone's reference), and each wind's whole series is drawn up
front. ``tests/fly`` checks that it reproduces :func:`~stlmission.fly.flight.fly_drone`
flight for flight to 1e-9 m with either controller.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from stlmission.fly.control import TrackingController, cross, rotation
from stlmission.fly.flat import FlatOutputs, flat_outputs
from stlmission.fly.flight import (
    DIVERGED_M,
    DroneFlight,
    FlightOptions,
    FlightResult,
    _mean_altitude,
    _substeps,
    _tilt_of,
    _tracking,
    check_vehicle,
    flight_result,
)
from stlmission.fly.vehicle import Vehicle
from stlmission.fly.wind import wind_models
from stlmission.kernel._types import FloatArray
from stlmission.model.plan import Plan, fine_samples


class BatchedQuadrotor:
    """rotorpy's quadrotor model and SE(3) controller over a batch of B flights."""

    def __init__(self, vehicle: Vehicle) -> None:
        from rotorpy.controllers.quadrotor_control import SE3Control
        from rotorpy.vehicles.multirotor import Multirotor

        model = Multirotor(vehicle.params, control_abstraction="cmd_motor_speeds")
        ctrl = SE3Control(vehicle.params)
        self.mass = float(model.mass)
        self.g = float(model.g)
        self.inertia = np.asarray(model.inertia, dtype=float)
        self.inv_inertia = np.asarray(model.inv_inertia, dtype=float)
        self.drag = np.diag(model.drag_matrix).astype(float)
        self.rotor_drag = np.diag(model.rotor_drag_matrix).astype(float)
        self.rotors = np.asarray(model.rotor_geometry, dtype=float)  # (4, 3)
        self.rotor_dir = np.asarray(model.rotor_dir, dtype=float)
        self.k_eta, self.k_m, self.k_h = float(model.k_eta), float(model.k_m), float(model.k_h)
        self.k_flap = float(model.k_flap)
        self.tau_m = float(model.tau_m)
        self.speed_min = float(model.rotor_speed_min)
        self.speed_max = float(model.rotor_speed_max)
        self.aero = bool(model.aero)
        self.kp_pos, self.kd_pos = np.asarray(ctrl.kp_pos), np.asarray(ctrl.kd_pos)
        self.kp_att, self.kd_att = float(ctrl.kp_att), float(ctrl.kd_att)
        self.ctrl_inertia = np.asarray(ctrl.inertia, dtype=float)
        self.tm_to_f = np.asarray(ctrl.TM_to_f, dtype=float)
        self.ctrl_k_eta = float(ctrl.k_eta)
        self.ctrl_mass = float(ctrl.mass)

    # ------------------------------------------------------------------ controller

    def command(
        self, x: FloatArray, v: FloatArray, q: FloatArray, w: FloatArray, flat: dict[str, Any]
    ) -> FloatArray:
        """SE3Control.update's motor speeds (B, 4) for the flat outputs of one time."""
        pos_err = x - flat["x"]
        dpos_err = v - flat["x_dot"]
        f_des = self.ctrl_mass * (
            -self.kp_pos * pos_err
            - self.kd_pos * dpos_err
            + flat["x_ddot"]
            + np.array([0.0, 0.0, self.g])
        )
        R = rotation(q)
        u1 = np.einsum("bi,bi->b", f_des, R[:, :, 2])
        b3 = f_des / np.linalg.norm(f_des, axis=1, keepdims=True)
        yaw = np.broadcast_to(np.asarray(flat["yaw"], dtype=float), u1.shape)
        c1 = np.stack([np.cos(yaw), np.sin(yaw), np.zeros_like(yaw)], axis=1)
        b2 = cross(b3, c1)
        b2 = b2 / np.linalg.norm(b2, axis=1, keepdims=True)
        b1 = cross(b2, b3)
        R_des = np.stack([b1, b2, b3], axis=2)  # columns b1, b2, b3
        S = 0.5 * (np.einsum("bji,bjk->bik", R_des, R) - np.einsum("bji,bjk->bik", R, R_des))
        att_err = np.stack([-S[:, 1, 2], S[:, 0, 2], -S[:, 0, 1]], axis=1)
        yaw_dot = np.broadcast_to(np.asarray(flat["yaw_dot"], dtype=float), u1.shape)
        w_err = w - np.stack([np.zeros_like(yaw_dot), np.zeros_like(yaw_dot), yaw_dot], axis=1)
        Iw = w @ self.ctrl_inertia.T
        u2 = (-self.kp_att * att_err - self.kd_att * w_err) @ self.ctrl_inertia.T + cross(w, Iw)
        TM = np.concatenate([u1[:, None], u2], axis=1)
        thrusts = TM @ self.tm_to_f.T
        speeds = thrusts / self.ctrl_k_eta
        return np.asarray(np.sign(speeds) * np.sqrt(np.abs(speeds)), dtype=float)

    # ------------------------------------------------------------------ dynamics

    def derivative(self, s: FloatArray, cmd: FloatArray) -> FloatArray:
        """Multirotor._s_dot_fn over the batch: s (B, 20) = x, v, q, w, wind, rotor speeds."""
        v, q, w, wind, rotor = s[:, 3:6], s[:, 6:10], s[:, 10:13], s[:, 13:16], s[:, 16:20]
        R = rotation(q)
        out = np.zeros_like(s)
        out[:, 0:3] = v
        q0, q1, q2, q3 = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
        wx, wy, wz = w[:, 0], w[:, 1], w[:, 2]
        # quat_dot = 0.5 G^T ω with rotorpy's G (Graf).
        out[:, 6] = 0.5 * (q3 * wx - q2 * wy + q1 * wz)
        out[:, 7] = 0.5 * (q2 * wx + q3 * wy - q0 * wz)
        out[:, 8] = 0.5 * (-q1 * wx + q0 * wy + q3 * wz)
        out[:, 9] = 0.5 * (-q0 * wx - q1 * wy - q2 * wz)
        airspeed = np.einsum("bji,bj->bi", R, v - wind)  # body frame
        # Local airspeed at each rotor: airspeed + ω × r_k, shape (B, 4, 3).
        local = airspeed[:, None, :] + cross(w[:, None, :], self.rotors[None, :, :])
        force = np.zeros((s.shape[0], 4, 3))
        force[:, :, 2] = self.k_eta * rotor**2
        moment_extra = np.zeros((s.shape[0], 3))
        if self.aero:
            speed = np.linalg.norm(airspeed, axis=1, keepdims=True)
            drag = -speed * self.drag * airspeed
            force += -rotor[:, :, None] * self.rotor_drag * local
            flap = np.stack([local[:, :, 1], -local[:, :, 0], np.zeros_like(rotor)], axis=2)
            moment_extra += np.sum(-self.k_flap * rotor[:, :, None] * flap, axis=1)
            force[:, :, 2] += self.k_h * (local[:, :, 0] ** 2 + local[:, :, 1] ** 2)
        else:
            drag = np.zeros_like(airspeed)
        moment = np.sum(cross(self.rotors[None, :, :], force), axis=1)
        moment[:, 2] += np.sum(self.rotor_dir * self.k_m * rotor**2, axis=1)
        moment += moment_extra
        total_body = np.sum(force, axis=1) + drag
        total = np.einsum("bij,bj->bi", R, total_body)
        out[:, 3:6] = (total + np.array([0.0, 0.0, -self.mass * self.g])) / self.mass
        Iw = w @ self.inertia.T
        out[:, 10:13] = (moment - cross(w, Iw)) @ self.inv_inertia.T
        out[:, 16:20] = (cmd - rotor) / self.tau_m
        return out


def _stacked(flats: list[FlatOutputs], owner: FloatArray) -> dict[str, FloatArray]:
    """Every member's reference as rotorpy's ``flat_output`` keys, (n, B, 3) or (n, B)."""
    n = flats[0].t.shape[0]
    rates = [np.zeros(n) if f.yaw_dot is None else f.yaw_dot for f in flats]
    out = {
        "x": np.stack([f.p for f in flats], axis=1),
        "x_dot": np.stack([f.v for f in flats], axis=1),
        "x_ddot": np.stack([f.a for f in flats], axis=1),
        "x_dddot": np.stack([f.jerk for f in flats], axis=1),
        "yaw": np.stack([f.yaw for f in flats], axis=1),
        "yaw_dot": np.stack(rates, axis=1),
    }
    return {k: v[:, owner] for k, v in out.items()}


def fly_batch(
    vehicle: Vehicle,
    flat: FlatOutputs | list[FlatOutputs],
    winds: list[Any],
    controller: str = "dob",
    owners: list[int] | None = None,
) -> tuple[list[str], FloatArray, FloatArray, FloatArray]:
    """Fly ``len(winds)`` flights at once (see the module docstring).

    Flight ``b`` tracks ``flat`` (one reference for all), or ``flat[owners[b]]`` when
    ``flat`` is a list of references on one time grid (``owners`` defaults to
    ``range(len(winds))``). The winds give their whole series up front
    (``series(steps)``). Returns per-flight statuses and p, v (B, n, 3), q (B, n, 4).
    """
    flats = flat if isinstance(flat, list) else [flat]
    owner = np.asarray(
        owners
        if owners is not None
        else ([0] * len(winds) if len(flats) == 1 else range(len(winds))),
        dtype=int,
    )
    t = flats[0].t
    quad = BatchedQuadrotor(vehicle)
    B, n = len(winds), t.shape[0]
    tracker = TrackingController(vehicle, B) if controller == "dob" else None
    air = np.stack([w.series(max(n - 1, 1)) for w in winds], axis=1)  # (n - 1, B, 3)
    s = np.zeros((B, 20))
    s[:, 0:3] = np.stack([f.p[0] for f in flats])[owner]
    s[:, 3:6] = np.stack([f.v[0] for f in flats])[owner]
    s[:, 9] = 1.0
    s[:, 16:20] = vehicle.hover_rotor_speed
    p, v, q = np.empty((B, n, 3)), np.empty((B, n, 3)), np.empty((B, n, 4))
    status = ["complete"] * B
    alive = np.ones(B, dtype=bool)
    lost_at = np.full(B, n)
    substeps = _substeps(float(t[1] - t[0]) if n > 1 else 1.0, vehicle)
    refs = _stacked(flats, owner)
    for i in range(n):
        ref = {k: val[i] for k, val in refs.items()}
        p[:, i], v[:, i], q[:, i] = s[:, 0:3], s[:, 3:6], s[:, 6:10]
        finite = np.isfinite(s[:, :13]).all(axis=1)
        far = np.linalg.norm(s[:, 0:3] - ref["x"], axis=1) > DIVERGED_M
        for b in np.flatnonzero(alive & (~finite | far)):
            status[b] = f"diverged at t = {t[i]:.2f} s"
            alive[b] = False
            lost_at[b] = i
            s[b] = np.nan_to_num(s[b])  # no longer recorded; keep the batch's arithmetic finite
            s[b, 6:10] = (0.0, 0.0, 0.0, 1.0)
        if i == n - 1 or not alive.any():
            break
        h = float(t[i + 1] - t[i])
        s[:, 13:16] = air[i]
        if tracker is None:
            cmd = quad.command(s[:, 0:3], s[:, 3:6], s[:, 6:10], s[:, 10:13], ref)
        else:
            cmd = tracker.command(
                s[:, 0:3], s[:, 3:6], s[:, 6:10], s[:, 10:13], s[:, 16:20], ref, h
            )
        cmd = np.clip(cmd, quad.speed_min, quad.speed_max)
        dt = h / substeps
        for _ in range(substeps):
            k1 = quad.derivative(s, cmd)
            k2 = quad.derivative(s + 0.5 * dt * k1, cmd)
            k3 = quad.derivative(s + 0.5 * dt * k2, cmd)
            k4 = quad.derivative(s + dt * k3, cmd)
            s = s + dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        s[:, 6:10] /= np.linalg.norm(s[:, 6:10], axis=1, keepdims=True)
        s[:, 16:20] = np.clip(s[:, 16:20], quad.speed_min, quad.speed_max)
    # A lost flight holds its last good sample from where it was lost.
    for b in np.flatnonzero(~alive):
        lost = int(lost_at[b])
        good = lost - 1 if lost > 0 else 0
        p[b, lost:], v[b, lost:], q[b, lost:] = p[b, good], v[b, good], q[b, good]
    return status, p, v, q


def fly_plan_seeds(
    plan: Plan, vehicle: Vehicle, options: FlightOptions, seeds: list[int]
) -> list[FlightResult]:
    """:func:`~stlmission.fly.flight.fly_plan` for every seed in ``seeds`` (the other
    options fixed), each drone's flights batched; the same results, faster."""
    import dataclasses
    import time

    started = time.perf_counter()
    check_vehicle(plan, vehicle, options.wind, options.rate_hz)
    t = fine_samples(plan, options.rate_hz).t
    step = 1.0 / options.rate_hz
    altitude = _mean_altitude(plan)
    D = len(plan.drones)
    streams = [wind_models(options.wind, D, altitude, step, seed) for seed in seeds]
    flats = [flat_outputs(drone.waypoints, t, drone.heading) for drone in plan.drones]
    # Every drone of every seed in one batch: flight b is drone b % D of seed b // D.
    winds = [winds[j] for winds in streams for j in range(D)]
    owners = [j for _ in seeds for j in range(D)]
    statuses, p, v, q = fly_batch(vehicle, flats, winds, options.controller, owners)
    per_seed: list[list[DroneFlight]] = [[] for _ in seeds]
    for b, j in enumerate(owners):
        error, tracking = _tracking(t, flats[j].p, p[b])
        tilt = float(np.max(_tilt_of(q[b])))
        per_seed[b // D].append(
            DroneFlight(
                plan.drones[j].name,
                statuses[b],
                t,
                p[b],
                v[b],
                q[b],
                flats[j].p,
                error,
                tracking,
                tilt,
            )
        )
    elapsed = (time.perf_counter() - started) / max(1, len(seeds))
    return [
        flight_result(
            plan,
            vehicle,
            dataclasses.replace(options, seed=seed),
            tuple(flights),
            {"total_s": elapsed},
        )
        for seed, flights in zip(seeds, per_seed)
    ]
