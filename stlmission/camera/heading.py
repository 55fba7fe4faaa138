r"""The heading (yaw) of a drone: a fourth flat output on the minimum-jerk primitive.

Yaw :math:`\psi` (radians, about +z from +x, counter-clockwise seen from above: the ENU
convention rotorpy and PX4's local frame in ENU use) has waypoints every
``segment_time_s`` with angle :math:`\psi_k`, rate :math:`\omega_k` and zero angular
acceleration, and inside segment k the same primitive as each position axis
(:mod:`stlmission.maths.dynamics`), with :math:`\tau = t/T` and
:math:`\Delta_k = \psi_{k+1} - \psi_k - T\omega_k`:

.. math::

    \psi(t) = \psi_k + \omega_k t + \Delta_k s(\tau), \quad
    \dot\psi(t) = \omega_k + \Delta_k s'(\tau)/T, \quad
    \ddot\psi(t) = \Delta_k s''(\tau)/T^2,

so :math:`\omega_{k+1} = \omega_k + \tfrac{15}{8}\Delta_k/T`, the rate is monotone in a
segment and its peak is at a waypoint, and the peak acceleration is
:math:`\tfrac{5}{\sqrt3}|\Delta_k|/T^2`: the limits :math:`|\dot\psi| \le \omega_{max}`,
:math:`|\ddot\psi| \le \alpha_{max}` hold between samples exactly when
:math:`|\omega_k| \le \omega_{max}` and :math:`|\Delta_k| \le \alpha_{max}T^2\sqrt3/5`.
The angle is not wrapped: it is continuous over the whole flight (a controller wraps it).

How to read it from plan.json: ``drones[i].heading`` = ``{segment_time_s, start_time_s,
yaw_rad, yaw_rate_radps}`` (N+1 values each, the drone's waypoint times), evaluated with
the formulas above (:meth:`Heading.evaluate`); ``drones[i].samples`` also carries
``yaw_rad`` and ``gimbal_pitch_rad`` at every sample. In Python,
:func:`heading_at` gives yaw, rate and acceleration at any times, zeros for a plan
without a camera.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from stlmission.kernel._types import FloatArray
from stlmission.maths.dynamics import Heading, HeadingSamples

__all__ = ["Heading", "HeadingSamples", "heading_at"]


def heading_at(plan: Any, drone: str, times: FloatArray) -> HeadingSamples:
    """The planned yaw (rad), yaw rate (rad/s) and yaw acceleration (rad/s²) of ``drone``
    at absolute mission ``times``: the exporter's and the flight controller's reference.

    A plan without a camera (no ``heading``) plans no yaw: zeros.

    Raises
    ------
    KeyError
        ``drone`` is not in the plan.
    """
    t = np.asarray(times, dtype=float).reshape(-1)
    heading = plan.drone(drone).heading
    if heading is None:
        zero = np.zeros_like(t)
        return HeadingSamples(t, zero, zero.copy(), zero.copy())
    return heading.evaluate(t)
