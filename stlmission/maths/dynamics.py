r"""Minimum-jerk motion primitives between waypoints (per drone, per axis).

Waypoints are ``segment_time_s`` = :math:`T` apart, with position :math:`p_k`, velocity
:math:`v_k` and zero acceleration at each. Inside segment :math:`k`, with
:math:`\tau = t/T \in [0, 1]` and :math:`\Delta_k = p_{k+1} - p_k - T v_k`, the
minimum-jerk primitive with zero end accelerations (Mueller, Hehn, D'Andrea 2015) is

.. math::

    p(t) &= p_k + v_k t + \Delta_k (2.5\tau^3 - 1.875\tau^4 + 0.375\tau^5) \\
    v(t) &= v_k + (\Delta_k / T)(7.5\tau^2 - 7.5\tau^3 + 1.875\tau^4) \\
    a(t) &= (7.5 \Delta_k / T^2)\, \tau (1 - \tau)(2 - \tau)

so :math:`v_{k+1} = v_k + \tfrac{15}{8}\Delta_k / T`: the waypoint dynamics are linear.
The acceleration keeps one sign in a segment, so the velocity is monotone and
:math:`|v| \le v_{max}` holds on the whole segment iff it holds at both waypoints; the
peak :math:`|a|` is :math:`\tfrac{5}{\sqrt 3}|\Delta_k|/T^2` at
:math:`\tau = 1 - 1/\sqrt 3`, so :math:`|a| \le a_{max}` is the linear constraint
:math:`|\Delta_k| \le a_{max} T^2 \sqrt 3 / 5`. Both are exact, not conservative.

Everything here is numpy (and scipy.sparse): :func:`sampling_matrices` is the one
definition of the primitive on a sample :class:`Grid`, which the optimiser turns into
CasADi constants.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from stlmission.kernel._types import FloatArray, Vec3
from stlmission.kernel.artefacts.codec import JsonCodec

if TYPE_CHECKING:
    from scipy.sparse import csc_matrix as SparseMatrix


#: |Δ_k| <= ACCEL_DELTA_FACTOR * a_max * T**2 is the exact acceleration bound.
ACCEL_DELTA_FACTOR = math.sqrt(3.0) / 5.0
#: v_{k+1} - v_k = VELOCITY_GAIN * Δ_k / T.
VELOCITY_GAIN = 15.0 / 8.0
#: |v_{k+1} - v_k| <= VELOCITY_STEP_FACTOR * a_max * T (the acceleration bound, restated).
VELOCITY_STEP_FACTOR = VELOCITY_GAIN * ACCEL_DELTA_FACTOR
#: Default fine re-sampling rate of the report's independent checks and the plots (Hz).
DEFAULT_RATE_HZ = 100.0


def shape_coefficients(tau: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """The primitive's shape functions at normalised times ``tau`` in [0, 1].

    Returns ``(s, ds, dds)`` with :math:`p = p_k + v_k t + \\Delta_k s(\\tau)`,
    :math:`v = v_k + \\Delta_k\\, ds(\\tau) / T`, :math:`a = \\Delta_k\\, dds(\\tau) / T^2`.
    """
    tau = np.asarray(tau, dtype=float)
    s = 2.5 * tau**3 - 1.875 * tau**4 + 0.375 * tau**5
    ds = 7.5 * tau**2 - 7.5 * tau**3 + 1.875 * tau**4
    dds = 7.5 * tau * (1.0 - tau) * (2.0 - tau)
    return s, ds, dds


@dataclass(frozen=True)
class Limits(JsonCodec):
    """Symmetric per-axis limits: ``|v_j| <= max_velocity_mps[j]``, same for a."""

    max_velocity_mps: Vec3
    max_acceleration_mps2: Vec3

    def __post_init__(self) -> None:
        if not all(v > 0 for v in self.max_velocity_mps):
            raise ValueError("Expected max_velocity_mps > 0.")
        if not all(a > 0 for a in self.max_acceleration_mps2):
            raise ValueError("Expected max_acceleration_mps2 > 0.")

    @property
    def velocity(self) -> FloatArray:
        """``max_velocity_mps`` as a float array (3,)."""
        return np.asarray(self.max_velocity_mps, dtype=float)

    @property
    def acceleration(self) -> FloatArray:
        """``max_acceleration_mps2`` as a float array (3,)."""
        return np.asarray(self.max_acceleration_mps2, dtype=float)


@dataclass(frozen=True)
class Samples:
    """A trajectory sampled at times ``t`` (n,), with p, v, a of shape (n, 3)."""

    t: FloatArray
    p: FloatArray
    v: FloatArray
    a: FloatArray


@dataclass(frozen=True, eq=False)
class Waypoints(JsonCodec):
    """A drone's trajectory: waypoints every ``segment_time_s`` from ``start_time_s``.

    ``positions`` and ``velocities`` have shape (N+1, 3); the velocities must follow the
    primitive's linear dynamics (:meth:`dynamics_residual` measures how well they do).
    """

    segment_time_s: float
    start_time_s: float
    positions: FloatArray
    velocities: FloatArray

    def __post_init__(self) -> None:
        if not self.segment_time_s > 0:
            raise ValueError("Expected segment_time_s > 0.")
        p = np.asarray(self.positions, dtype=float)
        v = np.asarray(self.velocities, dtype=float)
        if p.ndim != 2 or p.shape[1] != 3 or p.shape[0] < 2 or v.shape != p.shape:
            raise ValueError("Expected positions and velocities of one shape (N+1, 3), N >= 1.")
        if not (np.isfinite(p).all() and np.isfinite(v).all()):
            raise ValueError("Expected finite positions and velocities.")
        object.__setattr__(self, "positions", p)
        object.__setattr__(self, "velocities", v)

    @property
    def segments(self) -> int:
        return int(self.positions.shape[0] - 1)

    @property
    def end_time_s(self) -> float:
        return self.start_time_s + self.segments * self.segment_time_s

    @property
    def deltas(self) -> FloatArray:
        """Δ_k = p_{k+1} - p_k - T v_k, shape (N, 3)."""
        T = self.segment_time_s
        return self.positions[1:] - self.positions[:-1] - T * self.velocities[:-1]

    def dynamics_residual(self) -> float:
        """max |v_{k+1} - v_k - (15/8) Δ_k / T|: zero for a consistent trajectory."""
        T = self.segment_time_s
        predicted = self.velocities[:-1] + VELOCITY_GAIN * self.deltas / T
        return float(np.max(np.abs(self.velocities[1:] - predicted)))

    def evaluate(self, times: FloatArray) -> Samples:
        """Position, velocity and acceleration at absolute ``times`` (clamped to the span)."""
        T = self.segment_time_s
        t = np.clip(np.asarray(times, dtype=float), self.start_time_s, self.end_time_s)
        rel = (t - self.start_time_s) / T
        k = np.minimum(np.floor(rel).astype(int), self.segments - 1)
        tau = rel - k
        s, ds, dds = shape_coefficients(tau)
        delta = self.deltas[k]
        pk, vk = self.positions[k], self.velocities[k]
        local = (tau * T)[:, None]
        p = pk + vk * local + delta * s[:, None]
        v = vk + delta * (ds / T)[:, None]
        a = delta * (dds / T**2)[:, None]
        return Samples(t, p, v, a)

    def sample(self, period_s: float) -> Samples:
        """Samples every ``period_s`` from start to end, both included."""
        return self.evaluate(period_times(self.start_time_s, self.end_time_s, period_s))

    def cell_polynomials(self, per_segment: int) -> FloatArray:
        r"""The position on each of the ``per_segment`` cells of every segment as a
        quintic in the cell's own time :math:`u \in [0, 1]`: ascending coefficients,
        shape (N·per_segment, 3, 6).

        On segment k the position is the quintic :math:`p_k + T v_k \tau + \Delta_k
        (2.5\tau^3 - 1.875\tau^4 + 0.375\tau^5)` in :math:`\tau`; cell j of m has
        :math:`\tau = (j + u)/m`, and :math:`\tau^i` expands binomially in u.
        """
        from math import comb

        m = int(per_segment)
        T = self.segment_time_s
        delta = self.deltas
        tau_coef = np.zeros((self.segments, 3, 6))
        tau_coef[:, :, 0] = self.positions[:-1]
        tau_coef[:, :, 1] = T * self.velocities[:-1]
        for i, c in ((3, 2.5), (4, -1.875), (5, 0.375)):
            tau_coef[:, :, i] = c * delta
        # shift[j, i, l]: the u^l coefficient of ((j + u)/m)^i.
        shift = np.zeros((m, 6, 6))
        for j in range(m):
            for i in range(6):
                for ell in range(i + 1):
                    shift[j, i, ell] = comb(i, ell) * float(j) ** (i - ell) / m**i
        cells = np.einsum("kai,jil->kjal", tau_coef, shift)
        result: FloatArray = cells.reshape(self.segments * m, 3, 6)
        return result

    def peak_abs_acceleration(self) -> FloatArray:
        """Exact per-axis peak |a| over the whole trajectory, shape (3,)."""
        T = self.segment_time_s
        peak: FloatArray = np.max(np.abs(self.deltas), axis=0) / (ACCEL_DELTA_FACTOR * T**2)
        return peak

    def peak_abs_velocity(self) -> FloatArray:
        """Exact per-axis peak |v| (attained at waypoints: v is monotone per segment)."""
        peak: FloatArray = np.max(np.abs(self.velocities), axis=0)
        return peak


def velocities_from_positions(
    positions: FloatArray, initial_velocity: FloatArray, segment_time_s: float
) -> FloatArray:
    """Velocities implied by the dynamics for given waypoint positions and v_0."""
    T = segment_time_s
    p = np.asarray(positions, dtype=float)
    v = np.empty_like(p)
    v[0] = initial_velocity
    for k in range(p.shape[0] - 1):
        delta = p[k + 1] - p[k] - T * v[k]
        v[k + 1] = v[k] + VELOCITY_GAIN * delta / T
    return v


def rest_to_rest_time_s(distance_m: float, max_velocity_mps: float, max_accel_mps2: float) -> float:
    """The design brief's lower bound on a rest-to-rest leg's duration.

    max(15 L / (8 v_max), sqrt(10 L / (sqrt(3) a_max))): the first from the velocity
    bound, the second from the acceleration bound of a single primitive of length L.
    """
    if distance_m <= 0:
        return 0.0
    return max(
        VELOCITY_GAIN * distance_m / max_velocity_mps,
        math.sqrt(10.0 * distance_m / (math.sqrt(3.0) * max_accel_mps2)),
    )


def trapezoid_time_s(distance_m: float, max_velocity_mps: float, max_accel_mps2: float) -> float:
    """Duration of an accelerate-cruise-brake leg at waypoint-level limits.

    Between waypoints the velocity may change by at most
    ``VELOCITY_STEP_FACTOR * a_max * T``, i.e. an average acceleration of
    ``VELOCITY_STEP_FACTOR * a_max`` (≈ 0.65 a_max): the peak inside a segment is higher
    than the mean. With that effective acceleration the trapezoidal profile time is a
    realistic flight-time estimate for these primitives (not a bound).
    """
    if distance_m <= 0:
        return 0.0
    a = VELOCITY_STEP_FACTOR * max_accel_mps2
    v = max_velocity_mps
    if distance_m >= v * v / a:
        return distance_m / v + v / a
    return 2.0 * math.sqrt(distance_m / a)


def directional_limits(direction: FloatArray, limits: Limits) -> tuple[float, float]:
    """Speed and acceleration limits along a unit ``direction`` under per-axis limits."""
    u = np.abs(np.asarray(direction, dtype=float))
    norm = float(np.linalg.norm(u))
    if norm == 0:
        return float(min(limits.max_velocity_mps)), float(min(limits.max_acceleration_mps2))
    u = u / norm
    with np.errstate(divide="ignore"):
        v = np.min(np.where(u > 1e-12, np.asarray(limits.max_velocity_mps) / u, np.inf))
        a = np.min(np.where(u > 1e-12, np.asarray(limits.max_acceleration_mps2) / u, np.inf))
    return float(v), float(a)


def leg_time_s(start: FloatArray, end: FloatArray, limits: Limits) -> float:
    """Flight-time estimate of a straight rest-to-rest leg under per-axis limits."""
    delta = np.asarray(end, dtype=float) - np.asarray(start, dtype=float)
    distance = float(np.linalg.norm(delta))
    if distance == 0:
        return 0.0
    v, a = directional_limits(delta / distance, limits)
    return trapezoid_time_s(distance, v, a)


# --------------------------------------------------------------------------- heading
#
# The yaw is a fourth flat output on the same primitive (stlmission.camera.heading
# documents it for readers of plan.json).


@dataclass(frozen=True)
class HeadingSamples:
    """Yaw (rad), yaw rate (rad/s) and yaw acceleration (rad/s²) at times ``t``."""

    t: FloatArray
    yaw: FloatArray
    rate: FloatArray
    acceleration: FloatArray


@dataclass(frozen=True, eq=False)
class Heading(JsonCodec):
    """A drone's planned yaw: waypoints every ``segment_time_s`` from ``start_time_s``
    (the drone's position waypoint times); see the module docstring.

    Raises
    ------
    ValueError
        Arrays of different or too short length, non-finite values, or a rate that does
        not follow the primitive's dynamics (to 1e-6 rad/s).
    """

    segment_time_s: float
    start_time_s: float
    yaw_rad: FloatArray
    yaw_rate_radps: FloatArray

    def __post_init__(self) -> None:
        if not self.segment_time_s > 0:
            raise ValueError("Expected segment_time_s > 0.")
        psi = np.asarray(self.yaw_rad, dtype=float).reshape(-1)
        rate = np.asarray(self.yaw_rate_radps, dtype=float).reshape(-1)
        if psi.shape != rate.shape or psi.size < 2:
            raise ValueError("Expected yaw_rad and yaw_rate_radps of one length N+1 >= 2.")
        if not (np.isfinite(psi).all() and np.isfinite(rate).all()):
            raise ValueError("Expected finite yaw_rad and yaw_rate_radps.")
        object.__setattr__(self, "yaw_rad", psi)
        object.__setattr__(self, "yaw_rate_radps", rate)

    @property
    def segments(self) -> int:
        return int(self.yaw_rad.size - 1)

    @property
    def end_time_s(self) -> float:
        return self.start_time_s + self.segments * self.segment_time_s

    @property
    def deltas(self) -> FloatArray:
        """Δ_k = ψ_{k+1} − ψ_k − T ω_k."""
        T = self.segment_time_s
        result: FloatArray = self.yaw_rad[1:] - self.yaw_rad[:-1] - T * self.yaw_rate_radps[:-1]
        return result

    def dynamics_residual(self) -> float:
        """max |ω_{k+1} − ω_k − (15/8) Δ_k / T|: zero for a consistent heading."""
        predicted = self.yaw_rate_radps[:-1] + VELOCITY_GAIN * self.deltas / self.segment_time_s
        return float(np.max(np.abs(self.yaw_rate_radps[1:] - predicted)))

    def peak_rate(self) -> float:
        """Exact peak |ψ̇| over the whole heading (at a waypoint)."""
        return float(np.max(np.abs(self.yaw_rate_radps)))

    def peak_rates(self, t0: FloatArray, t1: FloatArray) -> FloatArray:
        r"""Exact peak :math:`|\dot\psi|` on each interval :math:`[t_0, t_1]`.

        On a segment :math:`\dot\psi = \omega_k + \Delta_k\,ds(\tau)/T` with
        :math:`dds = 7.5\,\tau(1-\tau)(2-\tau) \ge 0` on [0, 1]: the rate is monotone
        there, so its peak on an interval is at an end or at a waypoint inside
        (:math:`|\omega_j|`); outside the span it is 0.
        """
        a = np.asarray(t0, dtype=float).reshape(-1)
        b = np.asarray(t1, dtype=float).reshape(-1)
        peak = np.maximum(np.abs(self.evaluate(a).rate), np.abs(self.evaluate(b).rate))
        knots = self.start_time_s + self.segment_time_s * np.arange(self.segments + 1)
        first = np.searchsorted(knots, a, side="right")
        last = np.searchsorted(knots, b, side="left")
        for i in np.flatnonzero(last > first):
            inner = np.abs(self.yaw_rate_radps[first[i] : last[i]]).max()
            peak[i] = max(peak[i], float(inner))
        result: FloatArray = peak
        return result

    def peak_acceleration(self) -> float:
        """Exact peak |ψ̈| over the whole heading."""
        T = self.segment_time_s
        return float(np.max(np.abs(self.deltas)) / (ACCEL_DELTA_FACTOR * T**2))

    def evaluate(self, times: FloatArray) -> HeadingSamples:
        """Yaw, rate and acceleration at absolute ``times`` (held constant outside the
        span: the drone waits before its start and stays after its end)."""
        T = self.segment_time_s
        t_in = np.asarray(times, dtype=float).reshape(-1)
        t = np.clip(t_in, self.start_time_s, self.end_time_s)
        rel = (t - self.start_time_s) / T
        k = np.minimum(np.floor(rel).astype(int), self.segments - 1)
        tau = rel - k
        s, ds, dds = shape_coefficients(tau)
        delta = self.deltas[k]
        yaw = self.yaw_rad[k] + self.yaw_rate_radps[k] * tau * T + delta * s
        rate = self.yaw_rate_radps[k] + delta * ds / T
        acc = delta * dds / T**2
        outside = (t_in < self.start_time_s) | (t_in > self.end_time_s)
        rate = np.where(outside, 0.0, rate)
        acc = np.where(outside, 0.0, acc)
        return HeadingSamples(t_in, yaw, rate, acc)


# --------------------------------------------------------------------------- time grids
#
# Every uniform time grid a trajectory is sampled on is built here: the plan's trace
# grid (period_times, Grid.times), the re-sampling of the checks and plots
# (rate_times, through the end) and the export's (rate_times, on the rate's grid).


def period_times(start_s: float, end_s: float, period_s: float) -> FloatArray:
    """``start + i·period`` for ``i = 0 .. round((end − start) / period)``: both ends
    included when the span is a multiple of the period (the plan's trace grid)."""
    count = round((end_s - start_s) / period_s)
    times: FloatArray = start_s + period_s * np.arange(count + 1, dtype=float)
    return times


def rate_times(start_s: float, end_s: float, rate_hz: float, *, through_end: bool) -> FloatArray:
    """``start + i / rate`` (``i / rate``, not a running sum: no drift over long missions).

    ``through_end``: at least two samples, enough to reach ``end_s``, the last one moved
    to ``end_s`` exactly whatever the rate (the re-sampling of the checks). Otherwise
    ``i = 0 .. floor((end − start)·rate)``: the grid is the rate's, and the end time is
    included only if it falls on it (to 1e-9 of a period, so float noise does not drop
    it; the export's grid).
    """
    if through_end:
        count = max(1, math.ceil((end_s - start_s) * rate_hz - 1e-9))
        t: FloatArray = start_s + np.arange(count + 1) / rate_hz
        t[-1] = end_s
        return t
    count = math.floor((end_s - start_s) * rate_hz + 1e-9) + 1
    times: FloatArray = start_s + np.arange(count, dtype=float) / rate_hz
    return times


@dataclass(frozen=True)
class Grid:
    """``per_segment`` samples per segment of ``segment_time_s``: a trajectory's sample
    grid, ``period_s = segment_time_s / per_segment`` apart, on the waypoints.

    Raises
    ------
    ValueError
        ``segment_time_s`` not a finite number > 0, or ``per_segment`` not an int >= 1.
    """

    segment_time_s: float
    per_segment: int

    def __post_init__(self) -> None:
        if not (math.isfinite(self.segment_time_s) and self.segment_time_s > 0):
            raise ValueError(f"Expected segment_time_s > 0, got {self.segment_time_s}.")
        if isinstance(self.per_segment, bool) or not isinstance(self.per_segment, int | np.integer):
            raise ValueError(f"Expected an integer per_segment, got {self.per_segment!r}.")
        if self.per_segment < 1:
            raise ValueError(f"Expected per_segment >= 1, got {self.per_segment}.")

    @classmethod
    def of_period(cls, segment_time_s: float, period_s: float) -> Grid:
        """The grid of a sample period that divides the segment time (to 1e-9).

        Raises
        ------
        ValueError
            ``period_s`` not > 0, or ``segment_time_s`` not a multiple of it.
        """
        if not (math.isfinite(period_s) and period_s > 0):
            raise ValueError(f"Expected period_s > 0, got {period_s}.")
        ratio = segment_time_s / period_s
        if abs(ratio - round(ratio)) > 1e-9:
            raise ValueError(
                f"Expected segment_time_s = {segment_time_s:g} s to be a multiple of "
                f"period_s = {period_s:g} s."
            )
        return cls(segment_time_s, round(ratio))

    @property
    def period_s(self) -> float:
        """Time between samples (s)."""
        return self.segment_time_s / self.per_segment

    @property
    def rate_hz(self) -> float:
        """Samples per second."""
        return 1.0 / self.period_s

    def times(self, start_s: float, segments: int) -> FloatArray:
        """The ``segments · per_segment + 1`` sample times of ``segments`` segments from
        ``start_s``, both ends included."""
        return period_times(start_s, start_s + segments * self.segment_time_s, self.period_s)

    def between(self, start_s: float, end_s: float) -> FloatArray:
        """The grid's times ``start + i·period_s`` from ``start_s`` to ``end_s`` (a span
        that need not be whole segments: the simulation's step grid from a plan's start)."""
        return period_times(start_s, end_s, self.period_s)


def sampling_matrices(grid: Grid, segments: int) -> tuple[SparseMatrix, ...]:
    """Sparse maps from waypoints to samples: ``S = Ap @ P + Av @ V``, ``W = Bp @ P + Bv @ V``.

    The one definition of the primitive sampled on a grid (refine converts them to CasADi
    constants, the checks use them as they are). S and W are the positions and
    velocities at the ``segments·per_segment + 1`` times ``grid.times(start, segments)``
    (any start). Inside segment k at :math:`\\tau`, with
    :math:`\\Delta = p_{k+1} - p_k - T v_k`:
    :math:`p = p_k(1 - s) + p_{k+1}s + v_k T(\\tau - s)` and
    :math:`v = v_k(1 - s') + (p_{k+1} - p_k)s'/T` where :math:`s' = ds/d\\tau`.

    Returns
    -------
    tuple
        ``(Ap, Av, Bp, Bv)``, scipy CSC matrices of shape ``(segments·per_segment + 1,
        segments + 1)``.
    """
    import scipy.sparse as sp

    T, per_segment = grid.segment_time_s, grid.per_segment
    n = segments * per_segment + 1
    tau = np.arange(per_segment) / per_segment
    s, ds, _ = shape_coefficients(tau)
    k = np.repeat(np.arange(segments), per_segment)
    j = np.tile(np.arange(per_segment), segments)
    i = k * per_segment + j
    zero = np.zeros(i.size)
    # Two entries per sample (columns k and k + 1), then the last sample at the end.
    rows = np.concatenate([i, i, [n - 1]])
    cols = np.concatenate([k, k + 1, [segments]])
    ap = np.concatenate([1.0 - s[j], s[j], [1.0]])
    av = np.concatenate([T * (tau[j] - s[j]), zero, [0.0]])
    bp = np.concatenate([-ds[j] / T, ds[j] / T, [0.0]])
    bv = np.concatenate([1.0 - ds[j], zero, [1.0]])
    shape = (n, segments + 1)

    def build(values: FloatArray) -> SparseMatrix:
        return sp.csc_matrix((values, (rows, cols)), shape=shape)

    return build(ap), build(av), build(bp), build(bv)


def delta_rows(segments: int, segment_time_s: float) -> tuple[SparseMatrix, SparseMatrix]:
    """The primitive's linear rows ``Δ = Dp @ P + Dv @ V``, :math:`\\Delta_k = p_{k+1} -
    p_k - T v_k`, shape ``(segments, segments + 1)`` each.

    The waypoint dynamics are ``V[1:] = V[:-1] + VELOCITY_GAIN / T · Δ`` and the exact
    acceleration bound is ``|Δ| <= ACCEL_DELTA_FACTOR · a_max · T²`` (module docs).
    """
    import scipy.sparse as sp

    k = np.arange(segments)
    rows = np.concatenate([k, k])
    shape = (segments, segments + 1)
    dp = sp.csc_matrix(
        (
            np.concatenate([-np.ones(segments), np.ones(segments)]),
            (rows, np.concatenate([k, k + 1])),
        ),
        shape=shape,
    )
    dv = sp.csc_matrix((np.full(segments, -segment_time_s), (k, k)), shape=shape)
    return dp, dv


# --------------------------------------------------------------------------- fine samples
