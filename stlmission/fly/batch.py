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
the same object flies both paths. Every drone of every flight is one column of one
(20, B) state (each tracks its drone's reference), and each wind's whole series is
drawn up front. A step is a few dozen numpy calls whatever B is: the fixed linear maps
(rotation from the quaternion, ω × r_k, the rotor moments, inertia) are
:class:`~stlmission.fly.control.ColumnMap` products, which also make a flight's
numbers independent of the flights that share its batch. ``tests/fly`` checks that it
reproduces :func:`~stlmission.fly.flight.fly_drone` flight for flight to 1e-9 m with
either controller.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from stlmission.fly.control import (
    ColumnMap,
    TrackingController,
    attitude_error,
    columns,
    cross,
    desired_attitude,
    dot,
    rotation,
)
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
from stlmission.report import evaluate_clauses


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
        self._linear_maps()

    # ------------------------------------------------------------------ controller

    def command(
        self, x: FloatArray, v: FloatArray, q: FloatArray, w: FloatArray, flat: dict[str, Any]
    ) -> FloatArray:
        """SE3Control.update's motor speeds (4, B) for state columns and the flat
        outputs of one time (as :meth:`TrackingController.command`)."""
        f_des = self.ctrl_mass * (
            -self.kp_pos[:, None] * (x - columns(flat["x"]))
            - self.kd_pos[:, None] * (v - columns(flat["x_dot"]))
            + columns(flat["x_ddot"])
            + np.array([[0.0], [0.0], [self.g]])
        )
        R = rotation(q)
        u1 = dot(f_des, R[:, 2])
        yaw = np.asarray(flat["yaw"], dtype=float)
        att_err, _ = attitude_error(desired_attitude(f_des, yaw), R)
        w_err = w.copy()
        w_err[2] -= np.asarray(flat["yaw_dot"], dtype=float)
        Iw = self._ctrl_inertia(w)
        u2 = self._ctrl_inertia(-self.kp_att * att_err - self.kd_att * w_err) + cross(w, Iw)
        thrusts = self._tm_to_f(np.concatenate([u1[None, :], u2]))
        speeds = thrusts / self.ctrl_k_eta
        return np.asarray(np.sign(speeds) * np.sqrt(np.abs(speeds)), dtype=float)

    # ------------------------------------------------------------------ dynamics

    def _linear_maps(self) -> None:
        r"""The fixed linear and bilinear maps of the dynamics as small matrices, so
        one step costs a few dozen numpy calls on (k, B) arrays whatever B is.

        With :math:`q\omega = q \otimes \omega` (12 rows), :math:`\dot q = M_q\, q\omega`
        (rotorpy's :math:`\tfrac12 G(q)^T \omega`); :math:`\omega \times r_k` for the
        four rotors is :math:`M_\omega\, \omega` (12 rows); the moment
        :math:`\sum_k r_k \times f_k` is :math:`M_f\, f` (f: 12 rows).
        """
        # q_dot = 0.5 G^T w, G = [[q3, q2, -q1, -q0], [-q2, q3, q0, -q1], [q1, -q0, q3, -q2]]
        # as (sign, index of q) per entry.
        G = (
            ((1, 3), (1, 2), (-1, 1), (-1, 0)),
            ((-1, 2), (1, 3), (1, 0), (-1, 1)),
            ((1, 1), (-1, 0), (1, 3), (-1, 2)),
        )
        quat = np.zeros((4, 4, 3))  # q_dot_c = sum_{a, r} quat[c, a, r] q_a w_r
        for r, row in enumerate(G):
            for c, (sign, a) in enumerate(row):
                quat[c, a, r] = 0.5 * sign
        self.quat_map = ColumnMap(quat.reshape(4, 12))

        def hat(r: FloatArray) -> FloatArray:
            return np.array([[0.0, -r[2], r[1]], [r[2], 0.0, -r[0]], [-r[1], r[0], 0.0]])

        # w x r_k = -hat(r_k) w; r_k x f_k = hat(r_k) f_k.
        self.omega_map = ColumnMap(np.concatenate([-hat(r) for r in self.rotors]))  # (12, 3)
        self.force_map = ColumnMap(np.concatenate([hat(r) for r in self.rotors], axis=1))
        self.yaw_map = ColumnMap((self.rotor_dir * self.k_m)[None, :])  # (1, 4)
        self._inertia = ColumnMap(self.inertia)
        self._inv_inertia = ColumnMap(self.inv_inertia)
        self._ctrl_inertia = ColumnMap(self.ctrl_inertia)
        self._tm_to_f = ColumnMap(self.tm_to_f)

    def derivative(self, s: FloatArray, cmd: FloatArray) -> FloatArray:
        """Multirotor._s_dot_fn over the batch: s (20, B), rows x, v, q, w, wind, rotor
        speeds; cmd (4, B)."""
        B = s.shape[1]
        v, q, w, rotor = s[3:6], s[6:10], s[10:13], s[16:20]
        out = np.empty_like(s)
        out[0:3] = v
        out[6:10] = self.quat_map((q[:, None, :] * w[None, :, :]).reshape(12, B))
        R = rotation(q)
        airspeed = np.add.reduce(
            R * (v - s[13:16])[:, None, :], axis=0
        )  # R^T (v - wind), body frame
        # Local airspeed at each rotor: airspeed + w x r_k, (4, 3, B).
        local = airspeed[None, :, :] + self.omega_map(w).reshape(4, 3, B)
        squared = rotor * rotor
        if self.aero:
            force = (-rotor[:, None, :] * self.rotor_drag[None, :, None]) * local
            force[:, 2] += self.k_eta * squared
            if self.k_h:
                force[:, 2] += self.k_h * (local[:, 0] ** 2 + local[:, 1] ** 2)
            speed = np.sqrt(np.add.reduce(airspeed * airspeed, axis=0))
            total_body = np.add.reduce(force, axis=0) - speed * self.drag[:, None] * airspeed
        else:
            force = np.zeros((4, 3, B))
            force[:, 2] = self.k_eta * squared
            total_body = np.add.reduce(force, axis=0)
        moment = self.force_map(force.reshape(12, B))
        moment[2] += self.yaw_map(squared)[0]
        if self.aero and self.k_flap:
            moment[0] -= self.k_flap * np.add.reduce(rotor * local[:, 1], axis=0)
            moment[1] += self.k_flap * np.add.reduce(rotor * local[:, 0], axis=0)
        out[3:6] = np.add.reduce(R * total_body[None, :, :], axis=1) / self.mass
        out[5] -= self.g
        Iw = self._inertia(w)
        gyro = np.empty((3, B))
        gyro[0] = w[1] * Iw[2] - w[2] * Iw[1]
        gyro[1] = w[2] * Iw[0] - w[0] * Iw[2]
        gyro[2] = w[0] * Iw[1] - w[1] * Iw[0]
        out[10:13] = self._inv_inertia(moment - gyro)
        out[13:16] = 0.0
        out[16:20] = (cmd - rotor) / self.tau_m
        return out


def _stacked(flats: list[FlatOutputs], owner: FloatArray) -> dict[str, FloatArray]:
    """Every member's reference as rotorpy's ``flat_output`` keys, (n, 3, B) or (n, B)."""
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
    out = {k: v[:, owner] for k, v in out.items()}
    return {
        k: np.ascontiguousarray(v.transpose(0, 2, 1) if v.ndim == 3 else v) for k, v in out.items()
    }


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
    air = np.stack([w.series(max(n - 1, 1)) for w in winds], axis=2)  # (n - 1, 3, B)
    s = np.zeros((20, B))  # one column per flight (quad.derivative's layout)
    s[0:3] = np.stack([f.p[0] for f in flats])[owner].T
    s[3:6] = np.stack([f.v[0] for f in flats])[owner].T
    s[9] = 1.0
    s[16:20] = vehicle.hover_rotor_speed
    # Recorded time-major, (n, k, B), and turned into (B, n, k) at the end.
    p, v, q = np.empty((n, 3, B)), np.empty((n, 3, B)), np.empty((n, 4, B))
    status = ["complete"] * B
    alive = np.ones(B, dtype=bool)
    lost_at = np.full(B, n)
    substeps = _substeps(float(t[1] - t[0]) if n > 1 else 1.0, vehicle)
    refs = _stacked(flats, owner)
    for i in range(n):
        ref = {k: val[i] for k, val in refs.items()}
        p[i], v[i], q[i] = s[0:3], s[3:6], s[6:10]
        finite = np.isfinite(s[:13]).all(axis=0)
        far = np.sqrt(np.add.reduce((s[0:3] - ref["x"]) ** 2, axis=0)) > DIVERGED_M
        for b in np.flatnonzero(alive & (~finite | far)):
            status[b] = f"diverged at t = {t[i]:.2f} s"
            alive[b] = False
            lost_at[b] = i
            s[:, b] = np.nan_to_num(s[:, b])  # no longer recorded; keep the arithmetic finite
            s[6:10, b] = (0.0, 0.0, 0.0, 1.0)
        if i == n - 1 or not alive.any():
            break
        h = float(t[i + 1] - t[i])
        s[13:16] = air[i]
        if tracker is None:
            cmd = quad.command(s[0:3], s[3:6], s[6:10], s[10:13], ref)
        else:
            cmd = tracker.command(s[0:3], s[3:6], s[6:10], s[10:13], s[16:20], ref, h)
        cmd = np.minimum(np.maximum(cmd, quad.speed_min), quad.speed_max)
        dt = h / substeps
        for _ in range(substeps):
            k1 = quad.derivative(s, cmd)
            k2 = quad.derivative(s + 0.5 * dt * k1, cmd)
            k3 = quad.derivative(s + 0.5 * dt * k2, cmd)
            k4 = quad.derivative(s + dt * k3, cmd)
            s = s + dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        s[6:10] /= np.sqrt(np.add.reduce(s[6:10] * s[6:10], axis=0))
        s[16:20] = np.minimum(np.maximum(s[16:20], quad.speed_min), quad.speed_max)
    p, v, q = (np.ascontiguousarray(a.transpose(2, 0, 1)) for a in (p, v, q))
    # A lost flight holds its last good sample from where it was lost.
    for b in np.flatnonzero(~alive):
        lost = int(lost_at[b])
        good = lost - 1 if lost > 0 else 0
        p[b, lost:], v[b, lost:], q[b, lost:] = p[b, good], v[b, good], q[b, good]
    return status, p, v, q


def fly_plan_flights(
    plan: Plan, vehicle: Vehicle, flights: Sequence[FlightOptions]
) -> list[FlightResult]:
    """:func:`~stlmission.fly.flight.fly_plan` for every options in ``flights`` (each
    its own wind and seed; one rate and controller), every drone of every flight in one
    batch: the same results, faster.

    Raises
    ------
    InfeasibleError
        A drone's limits or plan need more thrust or tilt than the vehicle delivers in
        one of the winds.
    """
    import time

    if not flights:
        return []
    rate_hz, controller = flights[0].rate_hz, flights[0].controller
    if any(o.rate_hz != rate_hz or o.controller != controller for o in flights):
        raise ValueError("Expected one rate_hz and one controller for all flights.")
    started = time.perf_counter()
    for wind in dict.fromkeys(o.wind for o in flights):
        check_vehicle(plan, vehicle, wind, rate_hz)
    t = fine_samples(plan, rate_hz).t
    step = 1.0 / rate_hz
    altitude = _mean_altitude(plan)
    D = len(plan.drones)
    flats = [flat_outputs(drone.waypoints, t, drone.heading) for drone in plan.drones]
    # Every drone of every flight in one batch: member b is drone b % D of flight b // D.
    winds = [w for o in flights for w in wind_models(o.wind, D, altitude, step, o.seed)]
    owners = [j for _ in flights for j in range(D)]
    statuses, p, v, q = fly_batch(vehicle, flats, winds, controller, owners)
    per_flight: list[list[DroneFlight]] = [[] for _ in flights]
    for b, j in enumerate(owners):
        error, tracking = _tracking(t, flats[j].p, p[b])
        tilt = float(np.max(_tilt_of(q[b])))
        per_flight[b // D].append(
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
    planned = evaluate_clauses(plan)
    elapsed = (time.perf_counter() - started) / len(flights)
    return [
        flight_result(plan, vehicle, options, tuple(drones), {"total_s": elapsed}, planned)
        for options, drones in zip(flights, per_flight)
    ]
