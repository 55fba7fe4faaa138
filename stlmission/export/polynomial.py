r"""Piecewise-polynomial export: the Crazyflie / Crazyswarm2 ``uav_trajectory`` CSV.

One row per motion-primitive segment ("piece"): its duration, then the eight
coefficients :math:`c_0 \dots c_7` of :math:`x(t) = \sum_j c_j t^j` in the piece's
local time :math:`t \in [0, T]`, for x, y, z and yaw in turn. Header::

    Duration,x^0,...,x^7,y^0,...,y^7,z^0,...,z^7,yaw^0,...,yaw^7

The minimum-jerk primitive (:mod:`stlmission.maths.dynamics`) *is* such a polynomial: with
:math:`\Delta_k = p_{k+1} - p_k - T v_k`,

.. math::

    c_0 = p_k, \quad c_1 = v_k, \quad c_2 = 0, \quad c_3 = \tfrac{5}{2}\Delta_k/T^3, \quad
    c_4 = -\tfrac{15}{8}\Delta_k/T^4, \quad c_5 = \tfrac{3}{8}\Delta_k/T^5, \quad
    c_6 = c_7 = 0,

so the file is the plan's trajectory exactly; coefficients are written as the
shortest decimal that reads back to the same double. Positions are ENU metres about
the export's origin (:mod:`stlmission.export.frames`); yaw in radians from east,
counter-clockwise. The firmware
stores coefficients as float32 (about 7 significant digits): that rounding happens
on upload, outside the file.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from stlmission.export.frames import ExportFrame
from stlmission.kernel._types import FloatArray
from stlmission.kernel.errors import InputError
from stlmission.model.plan import Plan

DEGREE = 7
AXES = ("x", "y", "z", "yaw")
HEADER = ("Duration", *(f"{a}^{j}" for a in AXES for j in range(DEGREE + 1)))


@dataclass(frozen=True, eq=False)
class PiecewisePolynomial:
    """Pieces of duration ``durations`` (n,) with coefficients (n, 4, 8): axis x, y, z,
    yaw; power 0..7 of the piece's local time. Time 0 is the drone's trajectory start."""

    durations: FloatArray
    coefficients: FloatArray

    def __post_init__(self) -> None:
        if self.coefficients.shape != (len(self.durations), len(AXES), DEGREE + 1):
            raise ValueError("Expected coefficients of shape (pieces, 4, 8).")
        if not np.all(self.durations > 0):
            raise ValueError("Expected durations > 0.")

    @property
    def duration_s(self) -> float:
        return float(np.sum(self.durations))

    def evaluate(self, times: FloatArray, derivative: int = 0) -> FloatArray:
        """The ``derivative``-th derivative of (x, y, z, yaw) at ``times`` (clamped), (n, 4)."""
        starts = np.concatenate([[0.0], np.cumsum(self.durations)[:-1]])
        t = np.clip(np.asarray(times, dtype=float), 0.0, self.duration_s)
        k = np.clip(np.searchsorted(starts, t, side="right") - 1, 0, len(starts) - 1)
        local = t - starts[k]
        c = self.coefficients[k]  # (n, 4, 8)
        out = np.zeros((len(t), len(AXES)))
        for j in range(derivative, DEGREE + 1):
            factor = np.prod(np.arange(j - derivative + 1, j + 1)) if derivative else 1.0
            out += factor * c[:, :, j] * local[:, None] ** (j - derivative)
        return out


def plan_polynomial(plan: Plan, drone: str, frame: ExportFrame) -> PiecewisePolynomial:
    """The drone's trajectory as pieces in the export frame (ENU about its origin)."""
    wp = plan.drone(drone).waypoints
    T = wp.segment_time_s
    n = wp.segments
    delta = frame.rotate_enu(wp.deltas)
    coefficients = np.zeros((n, len(AXES), DEGREE + 1))
    coefficients[:, :3, 0] = frame.to_enu(plan, drone, wp.positions[:-1])
    coefficients[:, :3, 1] = frame.rotate_enu(wp.velocities[:-1])
    coefficients[:, :3, 3] = 2.5 * delta / T**3
    coefficients[:, :3, 4] = -1.875 * delta / T**4
    coefficients[:, :3, 5] = 0.375 * delta / T**5
    coefficients[:, 3, 0] = np.radians(frame.heading_deg)
    heading = plan.drone(drone).heading
    if heading is not None:  # the same primitive on the same segments (frames.yaw_source)
        coefficients[:, 3, 0] += heading.yaw_rad[:-1]
        coefficients[:, 3, 1] = heading.yaw_rate_radps[:-1]
        for power, factor in ((3, 2.5), (4, -1.875), (5, 0.375)):
            coefficients[:, 3, power] = factor * heading.deltas / T**power
    return PiecewisePolynomial(np.full(n, T), coefficients)


def _number(value: float) -> str:
    text = repr(float(value))
    return "0" if text in ("0.0", "-0.0") else text


def format_polynomial(poly: PiecewisePolynomial) -> str:
    """The ``uav_trajectory`` CSV text (one header row, one row per piece)."""
    lines = [",".join(HEADER)]
    for duration, c in zip(poly.durations, poly.coefficients, strict=True):
        lines.append(",".join([_number(duration), *(_number(x) for x in c.reshape(-1))]))
    return "\n".join(lines) + "\n"


def read_polynomial(text: str, source: str) -> PiecewisePolynomial:
    """Parse a ``uav_trajectory`` CSV written by :func:`format_polynomial`.

    Raises
    ------
    InputError
        The header is not the format's, or a row has the wrong number of numbers.
    """
    rows = [line for line in text.splitlines() if line.strip()]
    if not rows or tuple(c.strip() for c in rows[0].split(",")) != HEADER:
        raise InputError(f"{source}: line 1: expected the uav_trajectory header Duration,x^0,...")
    values = []
    for i, line in enumerate(rows[1:], start=2):
        cells = line.split(",")
        if len(cells) != len(HEADER):
            raise InputError(f"{source}: line {i}: expected {len(HEADER)} numbers")
        try:
            values.append([float(c) for c in cells])
        except ValueError:
            raise InputError(f"{source}: line {i}: expected numbers") from None
    data = np.array(values, dtype=float).reshape(-1, len(HEADER))
    return PiecewisePolynomial(data[:, 0], data[:, 1:].reshape(-1, len(AXES), DEGREE + 1))
