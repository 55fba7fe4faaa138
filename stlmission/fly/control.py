r"""The flight controller ``fly`` uses by default: what real autopilots add to SE(3) control.

rotorpy's stock ``SE3Control`` (Lee, Leok, McClamroch 2010) is a position PD loop with
acceleration feed-forward: it has no model of drag, no integral action and no
angular-rate feed-forward, so a steady wind leaves a steady position error (about
3.8 cm per m/s of airspeed on the Crazyflie) and every jerk of the reference waits for
the attitude loop. :class:`TrackingController` (``--controller dob``) keeps the geometric
structure and adds the three pieces a flown autopilot has (Faessler et al. 2018 for
the drag model, Mellinger & Kumar 2011 for the rate feed-forward, disturbance
observers as in Tal & Karaman's INDI or PX4's integrator):

Rotor-drag feed-forward
    the vehicle model's drag at the *reference* velocity in still air,
    :math:`a_D(\dot p_r)` (:meth:`~stlmission.fly.vehicle.Vehicle.drag_accel`: rotor
    H-force at hover rotor speed plus parasitic drag), is cancelled ahead of time.
Disturbance observer
    every acceleration the model does not explain — wind, the drag model's error,
    gusts — is estimated from the measured velocity and the thrust of the measured rotor
    speeds (what INDI measures):
    :math:`\dot v = f_T R e_3 - g e_3 + a_D(v) + d`, with the observer

    .. math::

        \dot{\hat v} &= f_T R e_3 - g e_3 + a_D(v) + \hat d + 2\omega_o (v - \hat v), \
        \dot{\hat d} &= \omega_o^2 (v - \hat v),

    whose estimation error obeys :math:`\ddot{\tilde d} + 2\omega_o \dot{\tilde d} +
    \omega_o^2 \tilde d = \ddot d`: a constant disturbance is estimated exactly, so a
    steady wind leaves no steady position error (integral action).
Thrust and attitude
    :math:`F = m(\ddot p_r + K_p e_p + K_d e_v + g e_3 - a_D(\dot p_r) - \hat d)`,
    :math:`e_p = p_r - p`; thrust :math:`u_1 = F \cdot R e_3`; desired attitude from
    :math:`b_3 = F/|F|` and the reference yaw :math:`\psi_r` as in SE(3) control.
Jerk → body-rate feed-forward
    the reference jerk :math:`j_r` turns the thrust direction at
    :math:`h_\omega = \frac{m}{u_1}(j_r - (b_3 \cdot j_r) b_3)`, so the desired body
    rates are :math:`\omega_r = (-h_\omega \cdot b_2,\ h_\omega \cdot b_1,\
    \dot\psi_r\, e_3 \cdot b_3)`; the attitude loop tracks them:
    :math:`M = J(-k_R e_R - k_\omega (\omega - R^T R_d \omega_r)) + \omega \times J\omega`.

The observer is integrated with the control step (explicit Euler on the innovation,
the model's prediction with the command just applied). Everything is numpy over a batch
axis, so the same object flies one drone inside rotorpy's own vehicle
(:class:`stlmission.fly.flight.Quadrotor`) and many in the batched port
(:mod:`stlmission.fly.batch`); the tests check the two agree.

Gains (:func:`gains_for`, per vehicle set)
------------------------------------------
``crazyflie``
    :math:`K_p = (10, 10, 15)`, :math:`K_d = (5, 5, 8)`, :math:`\omega_o = 4` rad/s,
    attitude :math:`k_R = 400`, :math:`k_\omega = 40`: rotorpy's 310/57 leave a slow
    attitude pole at ~6 rad/s (0.16 s of lag); 400/40 is a double pole at 20 rad/s, and
    :math:`k_\omega > \tau_m k_R` (40 > 0.072 · 400) keeps it stable with the motor lag
    (Routh on :math:`\tau_m s^3 + s^2 + k_\omega s + k_R`).
``hummingbird``
    :math:`K_p = (12, 12, 18)`, :math:`K_d = (6, 6, 9)`, :math:`\omega_o = 5` rad/s,
    rotorpy's attitude gains (544/46.6; its motors are fast, 5 ms).
``inspection`` and parameter files
    :math:`K_p = (6.5, 6.5, 15)`, :math:`K_d = (4.5, 4.5, 9)`, :math:`\omega_o = 3` rad/s,
    the set's attitude gains.

Like flown autopilots, the commanded tilt is clipped to the vehicle's ``max_tilt_deg``
and a moment the rotors cannot give is shortened, thrust kept (mixer desaturation).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from stlmission.fly.vehicle import GRAVITY_MPS2, Vehicle
from stlmission.kernel._types import FloatArray
from stlmission.kernel.artefacts.codec import JsonCodec
from stlmission.kernel.errors import InputError
from stlmission.model.mission import FLIGHT_CONTROLLERS

#: ``--controller`` choices: this module's controller, rotorpy's stock SE(3).
CONTROLLERS = FLIGHT_CONTROLLERS


def check_controller(name: str) -> None:
    """Raise :class:`~stlmission.kernel.errors.InputError` for a name not in :data:`CONTROLLERS`."""
    if name not in CONTROLLERS:
        raise InputError(f"controller: expected one of {', '.join(CONTROLLERS)}, got {name!r}")


@dataclass(frozen=True)
class Gains(JsonCodec):
    """Gains of :class:`TrackingController` (see the module docstring)."""

    kp_pos: tuple[float, float, float]
    kd_pos: tuple[float, float, float]
    observer_rad_s: float
    kp_att: float
    kd_att: float

    def __post_init__(self) -> None:
        values = (*self.kp_pos, *self.kd_pos, self.kp_att, self.kd_att)
        if not all(math.isfinite(v) and v > 0 for v in values):
            raise ValueError("Expected positive finite gains.")
        if not (math.isfinite(self.observer_rad_s) and self.observer_rad_s >= 0):
            raise ValueError("Expected observer_rad_s >= 0.")

    @property
    def settling_time_s(self) -> float:
        r"""When a step of constant disturbance stops moving the horizontal position by
        more than 2 % of its peak, in the loop's linear model (s).

        The model is :math:`\ddot e + k_d \dot e + k_p e = \tilde d` with the observer's
        error :math:`\dot{\tilde v} = \tilde d - 2\omega_o \tilde v`,
        :math:`\dot{\tilde d} = -\omega_o^2 \tilde v`, :math:`\tilde d(0) = 1`
        (attitude and motor lags left out); integrated exactly (matrix exponential).
        """
        return _settling_time(self.kp_pos[0], self.kd_pos[0], self.observer_rad_s)


@functools.lru_cache(maxsize=32)
def _settling_time(kp: float, kd: float, observer: float) -> float:
    from scipy.linalg import expm

    A = np.array(
        [
            [0.0, 1.0, 0.0, 0.0],
            [-kp, -kd, 0.0, 1.0],
            [0.0, 0.0, -2.0 * observer, 1.0],
            [0.0, 0.0, -(observer**2), 0.0],
        ]
    )
    if observer == 0.0:  # no observer: the disturbance stays, e settles on 1 / k_p
        A[3, 3] = 0.0
    step = 1e-3
    phi = expm(A * step)
    x = np.array([0.0, 0.0, 0.0, 1.0])
    e = np.empty(60_000)
    for k in range(e.shape[0]):
        e[k] = x[0]
        x = phi @ x
    final = e[-1]
    outside = np.flatnonzero(np.abs(e - final) > 0.02 * np.max(np.abs(e)))
    return float((outside[-1] + 1) * step) if outside.size else 0.0


def gains_for(vehicle: Vehicle) -> Gains:
    """The documented gains of a vehicle set (module docstring)."""
    p = vehicle.params
    if vehicle.name == "crazyflie":
        return Gains((10.0, 10.0, 15.0), (5.0, 5.0, 8.0), 4.0, 400.0, 40.0)
    if vehicle.name == "hummingbird":
        return Gains(
            (12.0, 12.0, 18.0), (6.0, 6.0, 9.0), 5.0, float(p["kp_att"]), float(p["kd_att"])
        )
    return Gains(
        (6.5, 6.5, 15.0),
        (4.5, 4.5, 9.0),
        3.0,
        float(p.get("kp_att", 310.0)),
        float(p.get("kd_att", 57.0)),
    )


class ColumnMap:
    """``X ↦ A X`` for a fixed small matrix A (m, k) on columns X (k, B), with the same
    arithmetic for every column: each row's nonzeros gathered, scaled and summed in a
    fixed order. BLAS kernels change with B (gemv for one column, edge kernels), so a
    flight would differ in its last bits with the batch it is flown in; this way a
    flight's numbers do not depend on which flights share its batch."""

    def __init__(self, A: FloatArray) -> None:
        A = np.atleast_2d(np.asarray(A, dtype=float))
        rows = [np.flatnonzero(row) for row in A]
        width = max(1, max(len(r) for r in rows))
        # Term k of every row first: the terms are added one after the other, elementwise
        # (numpy's own reductions pick their order by the array's shape).
        self.index = np.zeros((width, A.shape[0]), dtype=np.intp)
        self.coefficient = np.zeros((width, A.shape[0], 1))
        for i, r in enumerate(rows):
            self.index[: len(r), i] = r
            self.coefficient[: len(r), i, 0] = A[i, r]

    def __call__(self, X: FloatArray) -> FloatArray:
        terms = X[self.index] * self.coefficient
        out = terms[0]
        for term in terms[1:]:
            out += term
        return np.asarray(out)


def _rotation_map() -> FloatArray:
    """M (9, 16) with R_ij |q|^2 = sum_ab M[3i + j, 4a + b] q_a q_b, q = [x, y, z, w]."""
    x, y, z, w = range(4)
    terms = {
        (0, 0): ((w, w, 1), (x, x, 1), (y, y, -1), (z, z, -1)),
        (1, 1): ((w, w, 1), (x, x, -1), (y, y, 1), (z, z, -1)),
        (2, 2): ((w, w, 1), (x, x, -1), (y, y, -1), (z, z, 1)),
        (0, 1): ((x, y, 2), (z, w, -2)),
        (0, 2): ((x, z, 2), (y, w, 2)),
        (1, 0): ((x, y, 2), (z, w, 2)),
        (1, 2): ((y, z, 2), (x, w, -2)),
        (2, 0): ((x, z, 2), (y, w, -2)),
        (2, 1): ((y, z, 2), (x, w, 2)),
    }
    out = np.zeros((3, 3, 4, 4))
    for (i, j), entries in terms.items():
        for a, b, c in entries:
            out[i, j, a, b] = c
    return out.reshape(9, 16)


_ROTATION = ColumnMap(_rotation_map())


def rotation(q: FloatArray) -> FloatArray:
    r"""Rotation matrices (3, 3, B) of quaternion columns q (4, B), [x, y, z, w].

    The homogeneous form :math:`R(q) = M (q \otimes q) / |q|^2` is the rotation of the
    normalised quaternion (as scipy normalises) in four numpy calls: the flights call
    this ~10^5 times on small batches, where the number of calls, not the arithmetic,
    is the cost.
    """
    B = q.shape[1]
    qq = (q[:, None, :] * q[None, :, :]).reshape(16, B)
    norm2 = qq[0] + qq[5] + qq[10] + qq[15]
    return np.asarray((_ROTATION(qq) / norm2).reshape(3, 3, B))


def cross(a: FloatArray, b: FloatArray) -> FloatArray:
    """Column-wise cross product of (3, B) arrays (``numpy.cross`` without its overhead)."""
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    out[0] = a[1] * b[2] - a[2] * b[1]
    out[1] = a[2] * b[0] - a[0] * b[2]
    out[2] = a[0] * b[1] - a[1] * b[0]
    return out


def dot(a: FloatArray, b: FloatArray) -> FloatArray:
    """Column-wise dot product of (3, B) arrays."""
    return np.asarray(np.add.reduce(a * b, axis=0))


def _unit(x: FloatArray) -> FloatArray:
    return np.asarray(x / np.sqrt(dot(x, x)))


def desired_attitude(force: FloatArray, yaw: FloatArray) -> FloatArray:
    """SE(3) control's desired attitude (3, 3, B), columns b1, b2, b3: b3 along the
    force (3, B), b1 towards the yaw (B,) in the plane normal to it."""
    b3 = _unit(force)
    cos, sin = np.cos(yaw), np.sin(yaw)
    R = np.empty((3, 3, *force.shape[1:]))
    # b3 x (cos ψ, sin ψ, 0), written out: the zero component adds nothing.
    b2 = R[:, 1]
    b2[0] = -b3[2] * sin
    b2[1] = b3[2] * cos
    b2[2] = b3[0] * sin - b3[1] * cos
    b2 /= np.sqrt(dot(b2, b2))
    R[:, 0] = cross(b2, b3)
    R[:, 2] = b3
    return R


def attitude_error(R_des: FloatArray, R: FloatArray) -> tuple[FloatArray, FloatArray]:
    r"""SE(3) control's attitude error :math:`e_R = \tfrac12 (R_d^T R - R^T R_d)^\vee`
    (3, B), and :math:`R_d^T R` (3, 3, B)."""
    M = np.add.reduce(R_des[:, :, None, :] * R[:, None, :, :], axis=0)
    error = np.empty(R.shape[1:])
    error[0] = M[2, 1] - M[1, 2]
    error[1] = M[0, 2] - M[2, 0]
    error[2] = M[1, 0] - M[0, 1]
    return 0.5 * error, M


def columns(value: object) -> FloatArray:
    """A reference of one time as columns: (3,) for every member as (3, 1), or (3, B)."""
    return np.asarray(value, dtype=float).reshape(3, -1)


def allocation(params: dict[str, Any]) -> FloatArray:
    """Rotor thrusts from (thrust, moment): the inverse of rotorpy's ``f_to_TM``."""
    k = params["k_m"] / params["k_eta"]
    rows = [np.ones(4)]
    arms = np.array(
        [np.cross(params["rotor_pos"][key], [0.0, 0.0, 1.0]) for key in params["rotor_pos"]]
    )
    rows += [arms[:, 0], arms[:, 1], k * np.asarray(params["rotor_directions"], dtype=float)]
    return np.asarray(np.linalg.inv(np.vstack(rows)), dtype=float)


class TrackingController:
    r"""The controller of the module docstring over a batch of ``batch`` vehicles.

    States and references are columns, (k, B). It carries the observer's state
    (:math:`\hat v`, :math:`\hat d`) between calls of :meth:`command`; one object per
    flown batch, called once per control step ``h``.
    """

    def __init__(self, vehicle: Vehicle, batch: int, gains: Gains | None = None) -> None:
        p = vehicle.params
        self.vehicle = vehicle
        self.gains = gains or gains_for(vehicle)
        self.mass = float(p["mass"])
        self.inertia = np.array(
            [
                [p["Ixx"], p.get("Ixy", 0.0), p.get("Ixz", 0.0)],
                [p.get("Ixy", 0.0), p["Iyy"], p.get("Iyz", 0.0)],
                [p.get("Ixz", 0.0), p.get("Iyz", 0.0), p["Izz"]],
            ],
            dtype=float,
        )
        self.k_eta = float(p["k_eta"])
        self.tm_to_f = allocation(p)
        self._inertia = ColumnMap(self.inertia)
        self._moments = ColumnMap(self.tm_to_f[:, 1:])
        self.f_max = self.k_eta * float(p["rotor_speed_max"]) ** 2
        self.max_tan_tilt = math.tan(math.radians(vehicle.max_tilt_deg))
        self.kp = np.asarray(self.gains.kp_pos, dtype=float)
        self.kd = np.asarray(self.gains.kd_pos, dtype=float)
        self.v_hat: FloatArray | None = None
        self.d_hat = np.zeros((3, batch))

    def _tilt_limited(self, acc: FloatArray) -> FloatArray:
        """The commanded specific force (3, B) with its tilt clipped to the vehicle's
        limit (the horizontal part scaled down, the vertical kept), as position
        controllers do."""
        horizontal = np.sqrt(acc[0] * acc[0] + acc[1] * acc[1])
        vertical = np.maximum(acc[2], 0.1 * GRAVITY_MPS2)
        limit = vertical * self.max_tan_tilt
        scale = np.where(horizontal > limit, limit / np.maximum(horizontal, 1e-12), 1.0)
        out = np.empty_like(acc)
        out[0] = acc[0] * scale
        out[1] = acc[1] * scale
        out[2] = vertical
        return out

    def _desaturated(self, u1: FloatArray, u2: FloatArray) -> FloatArray:
        """Rotor thrusts (4, B) of thrust ``u1`` (B,) and moments ``u2`` (3, B), the
        moments scaled down by the largest λ ∈ [0, 1] that keeps every rotor in
        [0, f_max] (thrust kept, the attitude loop's demand shortened rather than
        clipped rotor by rotor)."""
        base = np.minimum(np.maximum(self.tm_to_f[:, 0:1] * u1[None, :], 0.0), self.f_max)
        moment = self._moments(u2)
        divisor = np.where(moment == 0, 1.0, moment)
        room = np.where(
            moment > 0, (self.f_max - base) / divisor, np.where(moment < 0, -base / divisor, 1.0)
        )
        lam = np.minimum(np.maximum(np.minimum.reduce(room, axis=0), 0.0), 1.0)
        return np.asarray(base + lam[None, :] * moment, dtype=float)

    @property
    def disturbance(self) -> FloatArray:
        r"""The observer's estimate :math:`\hat d` (B, 3), m/s²."""
        return np.asarray(self.d_hat.T)

    def _observe(
        self, v: FloatArray, R: FloatArray, rotor: FloatArray, h: float
    ) -> tuple[FloatArray, FloatArray]:
        r"""Innovation update of :math:`\hat d`; returns the model's acceleration and
        the innovation gain term, for the prediction of :math:`\hat v` over the step."""
        if self.v_hat is None:
            self.v_hat = np.array(v, dtype=float)
        w_o = self.gains.observer_rad_s
        innovation = v - self.v_hat
        self.d_hat = self.d_hat + h * w_o**2 * innovation
        thrust = self.k_eta * np.add.reduce(rotor * rotor, axis=0) / self.mass
        model = thrust * R[:, 2] + self.vehicle.drag_accel(v, axis=0)
        model[2] -= GRAVITY_MPS2
        return model, 2.0 * w_o * innovation

    def command(
        self,
        x: FloatArray,
        v: FloatArray,
        q: FloatArray,
        w: FloatArray,
        rotor: FloatArray,
        flat: dict[str, Any],
        h: float,
    ) -> FloatArray:
        """Motor-speed commands (4, B) for state columns x, v, w (3, B), q (4, B), rotor
        speeds (4, B) and the flat outputs of one time (``flat``: rotorpy's
        ``flat_output`` keys, each (3,) or (3, B); yaw scalars or (B,)), then the
        observer's prediction over the step ``h`` that follows."""
        R = rotation(q)
        model, correction = self._observe(v, R, rotor, h)
        p_r, v_r = columns(flat["x"]), columns(flat["x_dot"])
        a_r, jerk = columns(flat["x_ddot"]), columns(flat["x_dddot"])
        drag_ff = self.vehicle.drag_accel(v_r, axis=0)
        kp, kd = self.kp[:, None], self.kd[:, None]
        acc = a_r + kp * (p_r - x) + kd * (v_r - v) - drag_ff - self.d_hat
        acc[2] += GRAVITY_MPS2
        force = self.mass * self._tilt_limited(acc)
        u1 = dot(force, R[:, 2])
        R_des = desired_attitude(force, np.asarray(flat["yaw"], dtype=float))
        b1, b2, b3 = R_des[:, 0], R_des[:, 1], R_des[:, 2]
        # Body rates that turn the thrust direction with the reference jerk.
        collective = np.sqrt(dot(force, force))
        h_w = (self.mass / collective) * (jerk - dot(b3, jerk) * b3)
        w_ref = np.empty_like(x)
        w_ref[0] = -dot(h_w, b2)
        w_ref[1] = dot(h_w, b1)
        w_ref[2] = np.asarray(flat["yaw_dot"], dtype=float) * b3[2]
        att_err, M = attitude_error(R_des, R)
        w_des = np.add.reduce(M * w_ref[:, None, :], axis=0)  # R^T R_des ω_r = M^T ω_r
        g = self.gains
        Iw = self._inertia(w)
        u2 = self._inertia(-g.kp_att * att_err - g.kd_att * (w - w_des)) + cross(w, Iw)
        speeds = self._desaturated(u1, u2) / self.k_eta
        assert self.v_hat is not None
        self.v_hat = self.v_hat + h * (model + self.d_hat + correction)
        return np.asarray(np.sign(speeds) * np.sqrt(np.abs(speeds)), dtype=float)
