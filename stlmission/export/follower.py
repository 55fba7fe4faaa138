r"""A model of how an autopilot flies a waypoint mission, for the export's certificate.

The vehicle is a point mass whose commanded acceleration is limited per axis by the
drone's acceleration limits (the autopilot's acceleration settings, e.g. PX4's
``MPC_ACC_HOR``/``MPC_ACC_UP_MAX``, set to them). Towards the active waypoint
:math:`w_i`, the velocity setpoint follows the leg's line from the previous waypoint
(straight at :math:`w_i` once past it, or after the last waypoint):

.. math::

    v_{sp} = u \, \min\!\left(s_i,\ \sqrt{c_i^2 + 2\beta\, a_u\, d}\right) + k\, e

with :math:`u` the leg's direction, :math:`d` the distance left along it,
:math:`\beta` = :data:`BRAKING`, :math:`e`
the cross-track error (to the line, gain :math:`k` = :data:`CROSS_TRACK_GAIN`),
:math:`s_i` the leg's speed (the mission's ``DO_CHANGE_SPEED``, at most the
drone's speed limit along :math:`u`), :math:`a_u` the acceleration limit along
:math:`u` (:func:`stlmission.maths.dynamics.directional_limits`) and :math:`c_i` the speed
at which the waypoint is passed (:func:`corner_speeds`): 0 at a hold, the last
waypoint and a reversal; :math:`s_i\,(1 + \cos\theta_i)/2` at a turn by
:math:`\theta_i`, so a straight pass keeps its speed (the next leg's speed is then
taken up at the acceleration limit; a corner speed that depends only on the leg that
ends there lets the speeds be chosen leg by leg,
:func:`stlmission.export.mission_items._calibrate`). The acceleration tracks
:math:`(v_{sp} - v)/\delta t`, clipped to the per-axis limits; velocity and position
are integrated every ``dt_s``. A waypoint is reached when the vehicle is within its
acceptance radius (a sphere: set the autopilot's altitude acceptance, PX4
``NAV_MC_ALT_RAD``, to at most the same), or, for a waypoint without a hold that is not
the last, when it crosses the plane through the waypoint across the leg (track
following, as ArduPilot's navigation); a waypoint with a hold is then held for its
hold time (the vehicle keeps converging on it) before the next. After the last
waypoint the vehicle hovers there; a landing descends vertically at
``LAND_SPEED_MPS``. This is a model of a waypoint follower, not of a particular
autopilot's code: the certificate says what a follower of this kind flies.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from stlmission.kernel._types import FloatArray
from stlmission.maths.dynamics import Limits

#: Integration step of the follower (s).
FOLLOWER_DT_S = 0.01
#: Gain of the cross-track correction (1/s): the line is regained in about 1/gain.
CROSS_TRACK_GAIN = 2.0
#: Fraction of the acceleration limit the braking curve plans with: the rest is left to
#: the cross-track correction and the axes' own limits.
BRAKING = 0.7
#: Descent speed of a landing (PX4's MPC_LAND_SPEED default).
LAND_SPEED_MPS = 0.7


@dataclass(frozen=True, eq=False)
class MissionPoint:
    """A waypoint as the autopilot reads it: position (mission frame), the speed of the
    leg that ends here, its hold and acceptance radius."""

    position_m: FloatArray
    speed_mps: float
    hold_s: float
    acceptance_radius_m: float


@dataclass(frozen=True, eq=False)
class FollowedPath:
    """The follower's trajectory: ``t`` (n,), ``p``, ``v`` (n, 3); ``reached_s`` the time
    each waypoint was reached (NaN if never, before ``end_s``)."""

    t: FloatArray
    p: FloatArray
    v: FloatArray
    reached_s: FloatArray

    def at(self, times: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Position and velocity at ``times`` (linear between steps, held outside)."""

        def interp(x: FloatArray) -> FloatArray:
            return np.stack([np.interp(times, self.t, x[:, j]) for j in range(3)], axis=1)

        return interp(self.p), interp(self.v)


def corner_speeds(
    positions: FloatArray, speeds: Sequence[float], holds: Sequence[float]
) -> FloatArray:
    """The speed each waypoint is passed at (see the module docs); ``speeds[i]`` is the
    speed of the leg that ends at waypoint ``i``."""
    n = len(positions)
    out = np.zeros(n)
    for i in range(n - 1):
        if holds[i] > 0.0 or i == 0:
            continue
        a, b = positions[i] - positions[i - 1], positions[i + 1] - positions[i]
        la, lb = float(np.linalg.norm(a)), float(np.linalg.norm(b))
        if la == 0.0 or lb == 0.0:
            continue
        cos = float(a @ b) / (la * lb)
        out[i] = speeds[i] * max(0.0, (1.0 + cos) / 2.0)
    return out


@dataclass
class FollowerState:
    """The follower between steps: time, position, velocity, the active waypoint and
    since when it has been held (None: not reached yet)."""

    t: float
    pos: list[float]
    vel: list[float]
    index: int = 0
    held_since: float | None = None
    moved: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def copy(self) -> FollowerState:
        return FollowerState(
            self.t, list(self.pos), list(self.vel), self.index, self.held_since, self.moved
        )


class Follower:
    """The follower of ``points`` (see the module docs), stepped by :meth:`run`.

    Plain floats in the loop: numpy's per-call cost dominates on 3-vectors.
    """

    def __init__(
        self,
        points: Sequence[MissionPoint],
        limits: Limits,
        origin_m: FloatArray | Sequence[float],
        *,
        lands: bool = False,
        land_z_m: float = 0.0,
        dt_s: float = FOLLOWER_DT_S,
    ) -> None:
        self.points = points
        self.a_max = [float(x) for x in limits.max_acceleration_mps2]
        self.v_max = [float(x) for x in limits.max_velocity_mps]
        self.lands, self.land_z, self.dt = lands, float(land_z_m), dt_s
        self.targets = [[float(x) for x in w.position_m] for w in points]
        self.origin = [float(x) for x in origin_m]
        self.speeds = [float(w.speed_mps) for w in points]
        self.update_corners()

    def _passed(self, i: int, ox: float, oy: float, oz: float) -> bool:
        """A pass-through waypoint (no hold, not the last) is also reached once the
        vehicle crosses the plane through it across the leg (track-following
        navigation, as ArduPilot's)."""
        if i == 0 or i == len(self.points) - 1 or self.points[i].hold_s > 0.0:
            return False
        a, b = self.targets[i - 1], self.targets[i]
        lx, ly, lz = b[0] - a[0], b[1] - a[1], b[2] - a[2]
        return lx * ox + ly * oy + lz * oz <= 0.0

    def _setpoint(
        self,
        i: int,
        pos: list[float],
        target: list[float],
        ox: float,
        oy: float,
        oz: float,
        dist: float,
        speed: float,
        corner: float,
    ) -> tuple[float, float, float]:
        """The velocity setpoint: along the leg's line with a cross-track correction, or
        straight at the target after the last waypoint or past the target."""
        if dist <= 1e-9:
            return (0.0, 0.0, 0.0)
        n = len(self.points)
        if i < n:
            a = self.targets[i - 1] if i > 0 else self.origin
            lx, ly, lz = target[0] - a[0], target[1] - a[1], target[2] - a[2]
            length = math.sqrt(lx * lx + ly * ly + lz * lz)
            if length > 1e-9:
                u = (lx / length, ly / length, lz / length)
                along = ox * u[0] + oy * u[1] + oz * u[2]
                if along > 0.0:
                    v_lim, a_lim = _limits_along(u, self.v_max, self.a_max)
                    mag = min(
                        speed, v_lim, math.sqrt(corner * corner + 2.0 * BRAKING * a_lim * along)
                    )
                    k = CROSS_TRACK_GAIN
                    return (
                        u[0] * mag + k * (ox - along * u[0]),
                        u[1] * mag + k * (oy - along * u[1]),
                        u[2] * mag + k * (oz - along * u[2]),
                    )
        u = (ox / dist, oy / dist, oz / dist)
        v_lim, a_lim = _limits_along(u, self.v_max, self.a_max)
        if i >= n and self.lands and abs(u[2]) > 0.99:
            speed = min(speed, LAND_SPEED_MPS)
        mag = min(speed, v_lim, math.sqrt(corner * corner + 2.0 * BRAKING * a_lim * dist))
        return (u[0] * mag, u[1] * mag, u[2] * mag)

    def update_corners(self) -> None:
        """Recompute the corner speeds after a change of ``speeds``."""
        self.corners = corner_speeds(
            np.array(self.targets).reshape(-1, 3), self.speeds, [w.hold_s for w in self.points]
        ).tolist()

    def run(
        self,
        state: FollowerState,
        end_s: float,
        *,
        until_reached: int | None = None,
        until_index: int | None = None,
        record: list[tuple[float, list[float], list[float]]] | None = None,
        reached: list[float] | None = None,
    ) -> FollowerState:
        """Step ``state`` (in place) until ``end_s``, or until waypoint ``until_reached``
        is reached, or the active waypoint becomes ``until_index``."""
        points, dt = self.points, self.dt
        a_max, v_max = self.a_max, self.v_max
        pos, vel = state.pos, state.vel
        n = len(points)
        while state.t <= end_s + 1e-9:
            i = state.index
            if until_index is not None and i >= until_index:
                break
            if record is not None:
                record.append((state.t, list(pos), list(vel)))
            corner = 0.0
            if i < n:
                target, speed, corner = self.targets[i], self.speeds[i], self.corners[i]
            else:
                target = self.targets[-1] if n else list(pos)
                speed = min(v_max)
                if self.lands:
                    target = [target[0], target[1], self.land_z]
            ox, oy, oz = target[0] - pos[0], target[1] - pos[1], target[2] - pos[2]
            dist = math.sqrt(ox * ox + oy * oy + oz * oz)
            if i < n and (
                _swept_distance(state.moved, ox, oy, oz) <= points[i].acceptance_radius_m
                or self._passed(i, ox, oy, oz)
            ):
                if state.held_since is None:
                    state.held_since = state.t
                    if reached is not None:
                        reached[i] = state.t
                    if until_reached == i:
                        break
                if state.t - state.held_since >= points[i].hold_s - 1e-9:
                    state.index, state.held_since = i + 1, None
            v_sp = self._setpoint(i, pos, target, ox, oy, oz, dist, speed, corner)
            for j in range(3):
                acc = min(max((v_sp[j] - vel[j]) / dt, -a_max[j]), a_max[j])
                vel[j] = min(max(vel[j] + acc * dt, -v_max[j]), v_max[j])
                pos[j] += vel[j] * dt
            state.moved = (vel[0] * dt, vel[1] * dt, vel[2] * dt)
            state.t += dt
        return state


def _limits_along(
    u: Sequence[float], v_max: list[float], a_max: list[float]
) -> tuple[float, float]:
    v = min(v_max[j] / abs(u[j]) for j in range(3) if abs(u[j]) > 1e-12)
    a = min(a_max[j] / abs(u[j]) for j in range(3) if abs(u[j]) > 1e-12)
    return v, a


def _swept_distance(moved: tuple[float, float, float], ox: float, oy: float, oz: float) -> float:
    """Distance from the target (at offset ``o`` from the position) to the last step's
    segment (``moved`` long, ending at the position): a fast step cannot jump over a
    small acceptance sphere."""
    mx, my, mz = moved
    m2 = mx * mx + my * my + mz * mz
    # Points of the step: position - s * moved, s in [0, 1].
    s = 0.0 if m2 == 0.0 else min(1.0, max(0.0, -(ox * mx + oy * my + oz * mz) / m2))
    dx, dy, dz = ox + s * mx, oy + s * my, oz + s * mz
    return math.sqrt(dx * dx + dy * dy + dz * dz)


def follow(
    points: Sequence[MissionPoint],
    start_m: FloatArray,
    start_velocity_mps: FloatArray,
    t0_s: float,
    end_s: float,
    limits: Limits,
    *,
    lands: bool = False,
    land_z_m: float = 0.0,
    dt_s: float = FOLLOWER_DT_S,
) -> FollowedPath:
    """Fly ``points`` from ``start_m`` at ``t0_s`` until ``end_s`` (see the module docs)."""
    follower = Follower(points, limits, start_m, lands=lands, land_z_m=land_z_m, dt_s=dt_s)
    state = FollowerState(t0_s, [float(x) for x in start_m], [float(x) for x in start_velocity_mps])
    record: list[tuple[float, list[float], list[float]]] = []
    reached = [math.nan] * len(points)
    follower.run(state, end_s, record=record, reached=reached)
    t = np.array([r[0] for r in record])
    return FollowedPath(
        t,
        np.array([r[1] for r in record]).reshape(-1, 3),
        np.array([r[2] for r in record]).reshape(-1, 3),
        np.array(reached),
    )
