r"""Braking within a drone's limits, and the clearance of a stretch of flight to boxes.

While a replan is computed (its *latency*, from the trigger :math:`t` to the new plan's
start :math:`t_r`) a drone keeps flying its old plan. That is kept only if it is safe
with respect to every obstacle the old plan did not know: the stretch until
:math:`t_r` **and** a stop from the state predicted at :math:`t_r` (the straight-line
braking below at :math:`c\,a_{max}`, the least the replan can do) must keep the
clearance ζ. Checking the stretch alone is not enough: a drone may reach :math:`t_r`
outside the margin but too fast and too close for any plan starting there to stop in
time (on the mock-up, 0.1 m from a new box at 0.7 m/s).

Otherwise the drone brakes from its state :math:`(p_0, v_0)` at :math:`t_b = t`, with
the gentlest of these responses that keeps ζ (on the flown stretch until it is at rest),
and if none does, with the one that keeps the most clearance:

1. **straight at** :math:`c\,a_{max}`, along its velocity, every axis stopping together:

   .. math::

       t_{stop} = \max_j \frac{|v_{0,j}|}{c\, a_{max,j}}, \qquad a = -\frac{v_0}{t_{stop}},

   with :math:`c` = :data:`stlmission.maths.dynamics.VELOCITY_STEP_FACTOR` (≈ 0.65, the
   average deceleration the motion primitives can follow, as the replan's braking-time
   estimate assumes), which leaves the tracking loop authority for gusts;
2. **at the full per-axis limit**: every axis :math:`j` at :math:`a_{max,j}` until its
   own stop :math:`t_{stop,j} = |v_{0,j}| / a_{max,j}`, the shortest stop on every axis
   (:math:`|v_{0,j}|^2 / 2a_{max,j}`; no command can stop the drone on a shorter
   distance on any axis), at the price of no authority left for disturbances.

Per axis, with :math:`a_j = -v_{0,j} / t_{stop,j}` and :math:`s_j = \min(t - t_b, t_{stop,j})`,

.. math::

    p_j(t) = p_{0,j} + v_{0,j} s_j + \tfrac12 a_j s_j^2, \qquad v_j(t) = v_{0,j} + a_j s_j,

then at rest at :math:`p_0 + \tfrac12 v_0 \odot t_{stop}`. The replan then starts from
the braking state at :math:`t_r`. When even the best response keeps less than ζ (an
obstacle that appears closer than the drone's stopping distance), the warning says so
and gives the clearance that is physically possible; evasive manoeuvres (accelerating
sideways) are left to the replan.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from stlmission.kernel._types import FloatArray
from stlmission.maths.dynamics import VELOCITY_STEP_FACTOR

#: Speeds below this (m/s) are taken as zero: a measured velocity of 1e-300 is noise,
#: and dividing such subnormal numbers by each other loses the acceleration's value.
REST_SPEED_MPS = 1e-12


def _at_rest_below_noise(velocity: FloatArray) -> FloatArray:
    v = np.asarray(velocity, dtype=float).copy()
    v[np.abs(v) < REST_SPEED_MPS] = 0.0
    return v


@dataclass(frozen=True, eq=False)
class BrakeReference:
    """Braking from ``(position, velocity)`` at ``start_s``, each axis ``j`` stopping
    after ``axis_stop_s[j]`` (module docs); ``stop_s`` is the last axis's stop."""

    start_s: float
    position: FloatArray
    velocity: FloatArray
    axis_stop_s: FloatArray
    mode: str = "straight"

    @property
    def stop_s(self) -> float:
        return float(np.max(self.axis_stop_s)) if self.axis_stop_s.size else 0.0

    @classmethod
    def from_state(
        cls, start_s: float, position: FloatArray, velocity: FloatArray, max_accel: FloatArray
    ) -> BrakeReference:
        """Straight along the velocity at :math:`c\\,a_{max}` per axis (response 1)."""
        p = np.asarray(position, dtype=float).copy()
        v = _at_rest_below_noise(velocity)
        stop = float(np.max(np.abs(v) / (VELOCITY_STEP_FACTOR * np.asarray(max_accel))))
        return cls(start_s, p, v, np.full(3, stop), "straight")

    @classmethod
    def full_limit(
        cls, start_s: float, position: FloatArray, velocity: FloatArray, max_accel: FloatArray
    ) -> BrakeReference:
        """Every axis at its full limit :math:`a_{max,j}` until it stops (response 2)."""
        p = np.asarray(position, dtype=float).copy()
        v = _at_rest_below_noise(velocity)
        return cls(start_s, p, v, np.abs(v) / np.asarray(max_accel, dtype=float), "full limit")

    @property
    def rest_position(self) -> FloatArray:
        return self.position + 0.5 * self.velocity * self.axis_stop_s

    @property
    def description(self) -> str:
        """How it brakes, for the operator's warning."""
        if self.mode == "straight":
            return "straight along its velocity at 0.65 a_max"
        return "at the full limit on every axis"

    def at(self, times: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Reference position, velocity and acceleration, each ``(len(times), 3)``."""
        elapsed = np.asarray(times, dtype=float)[:, None] - self.start_s
        s = np.clip(elapsed, 0.0, self.axis_stop_s[None, :])
        stops = np.where(self.axis_stop_s > 0, self.axis_stop_s, 1.0)
        a = np.where(self.axis_stop_s > 0, -self.velocity / stops, 0.0)
        braking = elapsed < self.axis_stop_s[None, :]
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


def choose_braking(
    start_s: float,
    position: FloatArray,
    velocity: FloatArray,
    max_accel: FloatArray,
    stretch: FloatArray,
    velocity_at_replan: FloatArray,
    boxes: list[tuple[FloatArray, FloatArray]],
    zeta: float,
    step_s: float,
) -> tuple[BrakeReference, float, float] | None:
    """The braking response of the module docs, or ``None`` if flying on is safe (or no
    response keeps more clearance than flying on).

    Parameters
    ----------
    start_s, position, velocity
        The drone's measured state now.
    stretch
        Its predicted positions (n, 3) flying the old plan at the steps until the
        replan's start, the last one at the start, where ``velocity_at_replan`` holds.
    boxes
        ``(lo, hi)`` of the obstacles the old plan does not know.

    Returns
    -------
    (brake, flying, kept)
        The response, the clearance of flying on (and stopping at the replan's start)
        and the clearance the response keeps until at rest, in metres.
    """
    stretch = np.asarray(stretch, dtype=float).reshape(-1, 3)
    t_r = start_s + step_s * len(stretch)

    def clearance(points: FloatArray) -> float:
        return min(box_clearance(points, lo, hi) for lo, hi in boxes)

    def until_rest(brake: BrakeReference) -> FloatArray:
        n = max(1, int(np.ceil(brake.stop_s / step_s - 1e-9)))
        return brake.at(brake.start_s + step_s * np.arange(0, n + 1, dtype=float))[0]

    # Flying on is safe only if the replan can still stop from the state at its start.
    after = BrakeReference.from_state(t_r, stretch[-1], velocity_at_replan, max_accel)
    flying = min(clearance(np.vstack([position, stretch])), clearance(until_rest(after)))
    if flying >= zeta:
        return None
    candidates = [
        make(start_s, position, velocity, max_accel)
        for make in (BrakeReference.from_state, BrakeReference.full_limit)
    ]
    kept = [clearance(until_rest(b)) for b in candidates]
    safe = [j for j, c in enumerate(kept) if c >= zeta]
    best = safe[0] if safe else int(np.argmax(kept))
    if kept[best] <= flying:
        return None
    return candidates[best], flying, kept[best]
