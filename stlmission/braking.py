r"""Braking within a drone's limits, and the clearance of a stretch of flight to boxes.

While a replan is computed (its *latency*, from the trigger :math:`t` to the new plan's
start :math:`t_r`) a drone keeps flying its old plan. If that stretch comes closer than
ζ to an obstacle the old plan did not know about, the simulation makes the drone brake
instead, straight along its velocity, from its state :math:`(p_0, v_0)` at :math:`t_b`:

.. math::

    t_{stop} = \max_j \frac{|v_{0,j}|}{c\, a_{max,j}}, \qquad
    a = -\frac{v_0}{t_{stop}}, \qquad
    p(t) = p_0 + v_0 s + \tfrac12 a s^2,\; v(t) = v_0 + a s,
    \quad s = \min(t - t_b, t_{stop}),

with :math:`c` = :data:`stlmission.dynamics.VELOCITY_STEP_FACTOR` (≈ 0.65, the average
deceleration the motion primitives can follow, as the replan's braking-time estimate
assumes), then holds :math:`p_0 + \tfrac12 v_0 t_{stop}` at rest. Per axis
:math:`|a_j| \le c\,a_{max,j}`, so the tracking loop follows it within its limits. The
replan then starts from the braking state at :math:`t_r`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class BrakeReference:
    """Straight-line braking from ``(position, velocity)`` at ``start_s`` (module docs)."""

    start_s: float
    position: FloatArray
    velocity: FloatArray
    stop_s: float

    @classmethod
    def from_state(
        cls, start_s: float, position: FloatArray, velocity: FloatArray, max_accel: FloatArray
    ) -> BrakeReference:
        from stlmission.dynamics import VELOCITY_STEP_FACTOR

        p = np.asarray(position, dtype=float).copy()
        v = np.asarray(velocity, dtype=float).copy()
        stop = float(np.max(np.abs(v) / (VELOCITY_STEP_FACTOR * np.asarray(max_accel))))
        return cls(start_s, p, v, stop)

    @property
    def rest_position(self) -> FloatArray:
        return self.position + 0.5 * self.velocity * self.stop_s

    def at(self, times: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Reference position, velocity and acceleration, each ``(len(times), 3)``."""
        s = np.clip(np.asarray(times, dtype=float) - self.start_s, 0.0, self.stop_s)[:, None]
        a = -self.velocity / self.stop_s if self.stop_s > 0 else np.zeros(3)
        braking = (np.asarray(times, dtype=float) - self.start_s < self.stop_s)[:, None]
        p = self.position + self.velocity * s + 0.5 * a * s**2
        v = self.velocity + a * s
        return p, v, np.where(braking, a, 0.0)

    def to_dict(self) -> dict[str, object]:
        return {
            "from_s": self.start_s,
            "stop_s": self.start_s + self.stop_s,
            "position_m": self.position.tolist(),
            "velocity_mps": self.velocity.tolist(),
            "rest_position_m": self.rest_position.tolist(),
        }


def box_clearance(points: FloatArray, lo: FloatArray, hi: FloatArray) -> float:
    """Least robustness of "outside the box" over ``points`` (n, 3): the distance
    outside along the best axis, negative inside (as the STL ``OutBox``)."""
    points = np.asarray(points, dtype=float).reshape(-1, 3)
    outside = np.maximum(np.asarray(lo) - points, points - np.asarray(hi))
    return float(np.min(np.max(outside, axis=1))) if len(points) else float("inf")
