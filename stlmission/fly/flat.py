r"""Flat outputs of a drone's plan: position and its derivatives up to snap, analytically.

A multirotor is differentially flat in position and yaw: the SE(3) controller tracks
:math:`(p, \dot p, \ddot p, p^{(3)}, p^{(4)}, \psi, \dot\psi)`. Inside segment
:math:`k` of the minimum-jerk primitive (:mod:`stlmission.maths.dynamics`), with
:math:`\tau = (t - t_k)/T`,

.. math::

    a(t) &= \frac{7.5\,\Delta_k}{T^2}\,(2\tau - 3\tau^2 + \tau^3), \\
    j(t) &= \frac{7.5\,\Delta_k}{T^3}\,(2 - 6\tau + 3\tau^2), \\
    s(t) &= \frac{7.5\,\Delta_k}{T^4}\,(6\tau - 6).

Acceleration is continuous (zero at every waypoint); jerk and snap jump at waypoints
(the primitive is minimum-*jerk*), so at a waypoint the values of the segment that
starts there are returned. Outside the drone's span it holds its first/last waypoint:
derivatives are zero. Yaw and its rate come from the plan's heading
(:class:`~stlmission.maths.dynamics.Heading`, a camera mission), else yaw is held at 0.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from stlmission.kernel._types import FloatArray
from stlmission.maths.dynamics import Heading, Waypoints


@dataclass(frozen=True)
class FlatOutputs:
    """Flat outputs at times ``t`` (n,): p, v, a, jerk, snap of shape (n, 3), yaw (n,)
    and its rate (n,; zeros if not given)."""

    t: FloatArray
    p: FloatArray
    v: FloatArray
    a: FloatArray
    jerk: FloatArray
    snap: FloatArray
    yaw: FloatArray
    yaw_dot: FloatArray | None = None

    def yaw_rate(self, index: int) -> float:
        """The reference yaw rate at sample ``index`` (rad/s; 0 when the plan has none)."""
        return 0.0 if self.yaw_dot is None else float(self.yaw_dot[index])

    def at(self, index: int) -> dict[str, object]:
        """Sample ``index`` as rotorpy's ``flat_output`` dictionary."""
        return {
            "x": self.p[index],
            "x_dot": self.v[index],
            "x_ddot": self.a[index],
            "x_dddot": self.jerk[index],
            "x_ddddot": self.snap[index],
            "yaw": float(self.yaw[index]),
            "yaw_dot": self.yaw_rate(index),
        }


def flat_outputs(
    waypoints: Waypoints, times: FloatArray, heading: Heading | None = None
) -> FlatOutputs:
    """The primitive's flat outputs at absolute ``times`` (see the module docstring)."""
    t = np.asarray(times, dtype=float)
    samples = waypoints.evaluate(t)
    T = waypoints.segment_time_s
    inside = (t >= waypoints.start_time_s) & (t < waypoints.end_time_s)
    rel = (np.clip(t, waypoints.start_time_s, waypoints.end_time_s) - waypoints.start_time_s) / T
    k = np.minimum(np.floor(rel).astype(int), waypoints.segments - 1)
    tau = rel - k
    delta = waypoints.deltas[k]
    jerk_shape = 7.5 * (2.0 - 6.0 * tau + 3.0 * tau**2) / T**3
    snap_shape = 7.5 * (6.0 * tau - 6.0) / T**4
    jerk = np.where(inside[:, None], delta * jerk_shape[:, None], 0.0)
    snap = np.where(inside[:, None], delta * snap_shape[:, None], 0.0)
    outside = ~inside
    v = samples.v.copy()
    a = samples.a.copy()
    # Holding before the start / after the end: at rest (the evaluation clamps positions).
    v[outside & (t < waypoints.start_time_s)] = 0.0
    v[outside & (t > waypoints.end_time_s)] = 0.0
    a[outside] = 0.0
    if heading is None:
        return FlatOutputs(t, samples.p, v, a, jerk, snap, np.zeros(t.shape))
    yaw = heading.evaluate(t)
    return FlatOutputs(t, samples.p, v, a, jerk, snap, yaw.yaw, yaw.rate)
