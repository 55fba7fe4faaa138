r"""Initial-guess trajectories: one LP per drone over the whole horizon.

Waypoints :math:`p_k, v_k` at :math:`t_k = kT`, :math:`k = 0..N`, :math:`N = T_N/T`,
with :math:`\Delta_k = p_{k+1} - p_k - T v_k` (per axis, see :mod:`stlmission.maths.dynamics`):

.. math::

    \min\; & \textstyle\sum_k \|\Delta_k\|_1 + \lambda \sum_k \|v_k\|_1 \\
    \text{s.t.}\; & v_{k+1} = v_k + \tfrac{15}{8}\Delta_k / T,
        \quad p_0 = \text{home},\; v_0 = 0 \\
    & |v_k| \le v_{max},\quad |\Delta_k| \le a_{max} T^2 \sqrt3 / 5
        \quad\text{(exact bounds of the primitive, per axis)} \\
    & \underline P_k \le p_k \le \overline P_k,\quad \underline V_k \le v_k \le \overline V_k

where the boxes :math:`[\underline P_k, \overline P_k]` are the workspace intersected with

* during a pylon window: the cube of half the target box's half-size around its centre;
* during a scan window: a cube of half-size :math:`\varepsilon / (2\sqrt3)` (so within
  half the tolerance) around the point of the scan line interpolated linearly in time,
  with the velocity within a small box around the sweep velocity
  :math:`(\text{exit} - \text{entry}) / W` whose norm stays below the maximum scan speed;
* at a via-point's scheduled time (rounded to the grid): a box of half-size
  ``PIN_FRACTION`` × workspace diagonal on the via-point's outer side of the obstacle
  boxes it rounds, so the guess goes around the structure;
* from the return time on: half the home box, at rest (:math:`v_k = 0`).

:math:`\lambda = 10^{-3} T` only breaks ties in favour of hovering. The bounds are
tightened by a relative ``1e-6`` so that the solver's feasibility tolerance can never push
the guess over the limits; the velocities are then recomputed from the positions with the
exact dynamics (the recursion :math:`v_{k+1} = -\tfrac78 v_k + \tfrac{15}{8}(p_{k+1}-p_k)/T`
is stable, so solver round-off does not grow).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from stlmission.allocation.graph import ROUTE_INFLATION
from stlmission.allocation.guess_lp import build_guess_lp, solve_guess_lp
from stlmission.allocation.schedule import Route
from stlmission.kernel._types import FloatArray
from stlmission.maths.dynamics import (
    ACCEL_DELTA_FACTOR,
    Grid,
    Waypoints,
    velocities_from_positions,
)
from stlmission.model.mission import Drone
from stlmission.model.scene import Scene

#: Half-size of a via-point's pin box, as a fraction of the workspace diagonal.
PIN_FRACTION = 0.01
#: Relative tightening of the limits against solver tolerances.
TIGHTEN = 1e-6


class GuessInfeasible(Exception):
    """The LP has no solution for this schedule (the caller stretches and retries)."""


def _pin_box(
    point: FloatArray, half: float, lo: FloatArray, hi: FloatArray, reach: float
) -> tuple[FloatArray, FloatArray]:
    """A box of half-size ``half`` at ``point``, cut to the outer side of every obstacle
    box within ``reach`` (on each axis where the point is outside that box)."""
    blo, bhi = point - half, point + half
    if len(lo):
        gap = np.maximum(np.maximum(lo - point, point - hi), 0.0).max(axis=1)
        for q in np.flatnonzero(gap <= reach):
            below = point <= lo[q]
            above = point >= hi[q]
            bhi = np.where(below, np.minimum(bhi, point), bhi)
            blo = np.where(above, np.maximum(blo, point), blo)
    return blo, bhi


def guess_bounds(
    scene: Scene, drone: Drone, route: Route, grid: Grid
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Per-waypoint position and velocity boxes (N+1, 3) of one drone's LP, waypoints
    ``grid.segment_time_s`` apart over the mission's horizon."""
    mission = scene.mission
    T = grid.segment_time_s
    N = round(mission.horizon_s / T)
    t = Grid(T, 1).times(0.0, N)
    ws_lo = np.asarray(mission.workspace.lo, dtype=float)
    ws_hi = np.asarray(mission.workspace.hi, dtype=float)
    vmax = drone.limits.velocity * (1 - TIGHTEN)
    P_lo = np.tile(ws_lo, (N + 1, 1))
    P_hi = np.tile(ws_hi, (N + 1, 1))
    V_lo = np.tile(-vmax, (N + 1, 1))
    V_hi = np.tile(vmax, (N + 1, 1))
    home = np.asarray(drone.home_m, dtype=float)

    def clamp(k: int | NDArray[np.int64], lo: FloatArray, hi: FloatArray) -> None:
        P_lo[k] = np.maximum(P_lo[k], lo)
        P_hi[k] = np.minimum(P_hi[k], hi)

    pylons = {p.name: p for p in scene.pylons}
    scans = {s.name: s for s in scene.scans}
    tol = 1e-9
    for visit in route.visits:
        ks = np.flatnonzero((t >= visit.start_s - tol) & (t <= visit.end_s + tol))
        if visit.kind == "pylon":
            p = pylons[visit.task]
            centre = np.asarray(p.centre_m, dtype=float)
            half = 0.25 * (np.asarray(p.hi) - np.asarray(p.lo))
            clamp(ks, centre - half, centre + half)
        else:
            s = scans[visit.task]
            a, b = np.asarray(s.start_m, dtype=float), np.asarray(s.end_m, dtype=float)
            if visit.reversed:
                a, b = b, a
            duration = visit.end_s - visit.start_s
            frac = (t[ks] - visit.start_s) / duration
            line = a[None, :] + frac[:, None] * (b - a)[None, :]
            half = s.tolerance_m / (2 * math.sqrt(3))
            clamp(ks, line - half, line + half)
            v_ref = (b - a) / duration
            speed = float(np.linalg.norm(v_ref))
            slack = max(0.0, min(0.25 * speed, (s.max_scan_speed_mps - speed) / math.sqrt(3)))
            slack = max(slack, 1e-6) if speed < s.max_scan_speed_mps else 0.0
            V_lo[ks] = np.maximum(V_lo[ks], v_ref - slack)
            V_hi[ks] = np.minimum(V_hi[ks], v_ref + slack)
    lo = np.asarray([o.lo for o in scene.obstacles], dtype=float).reshape(-1, 3)
    hi = np.asarray([o.hi for o in scene.obstacles], dtype=float).reshape(-1, 3)
    pin = PIN_FRACTION * float(np.linalg.norm(ws_hi - ws_lo))
    reach = 2 * ROUTE_INFLATION * mission.safety.obstacle_margin_m + 1e-6
    for leg in route.legs:
        for point, when in zip(leg.via_m, leg.via_s):
            k = min(N, round(when / T))
            blo, bhi = _pin_box(np.asarray(point, dtype=float), pin, lo, hi, reach)
            clamp(k, blo, bhi)
    k_home = min(N, math.ceil(route.return_s / T - 1e-9))
    half_home = 0.5 * mission.home_half_size_m
    clamp(np.arange(k_home, N + 1), home - half_home, home + half_home)
    V_lo[k_home:] = 0.0
    V_hi[k_home:] = 0.0
    P_lo[0] = P_hi[0] = home
    V_lo[0] = V_hi[0] = 0.0
    return P_lo, P_hi, V_lo, V_hi


def solve_guess(scene: Scene, drone: Drone, route: Route, grid: Grid) -> Waypoints:
    """The LP's trajectory for one drone, waypoints ``grid.segment_time_s`` apart.

    Raises
    ------
    GuessInfeasible
        The boxes are inconsistent or the LP has no solution.
    """
    bounds = guess_bounds(scene, drone, route, grid)
    return bounded_trajectory(drone, grid.segment_time_s, 0.0, bounds, np.zeros(3))


def bounded_trajectory(
    drone: Drone,
    segment_time_s: float,
    start_time_s: float,
    bounds: tuple[FloatArray, FloatArray, FloatArray, FloatArray],
    start_velocity: FloatArray,
) -> Waypoints:
    """The least-effort waypoints inside per-waypoint position/velocity ``bounds``.

    The LP: minimise Σ|Δ_k| + 1e-3·T·Σ|v_k| under the exact primitive dynamics and
    acceleration bound (tightened by ``TIGHTEN``), with ``p_k ∈ [P_lo_k, P_hi_k]`` and
    ``v_k ∈ [V_lo_k, V_hi_k]``. Shared by allocation (from home at rest) and replanning
    (from a drone's current state).

    Raises
    ------
    GuessInfeasible
        The bounds are inconsistent or the LP has no solution.
    """
    T = segment_time_s
    P_lo, P_hi, V_lo, V_hi = bounds
    if (P_lo > P_hi + 1e-12).any() or (V_lo > V_hi + 1e-12).any():
        k = int(np.flatnonzero(((P_lo > P_hi) | (V_lo > V_hi)).any(axis=1))[0])
        t = start_time_s + k * T
        raise GuessInfeasible(f"the regions required at t = {t:g} s do not intersect")
    amax = drone.limits.acceleration
    dmax = ACCEL_DELTA_FACTOR * amax * T**2 * (1 - TIGHTEN)
    status, solution = solve_guess_lp(build_guess_lp(T, dmax, bounds))
    if solution is None:
        raise GuessInfeasible(f"the initial-guess LP of {drone.name} is {status}")
    positions = solution
    positions[0] = 0.5 * (P_lo[0] + P_hi[0])  # the fixed start, without LP round-off
    velocities = velocities_from_positions(positions, start_velocity, T)
    return Waypoints(T, start_time_s, positions, velocities)
