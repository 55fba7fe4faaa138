r"""The farm's certificate: what no single sortie's certificate can see.

Every sortie carries its own certificate (its report: the whole formula of its one-drone
mission, its turbine and the neighbours in its scene). The farm adds, as named clauses:

* ``separation(a, b)``: two sorties in the air at the same time,
  :math:`\min_t \|p_a(t) - p_b(t)\| - \Gamma` over their common time. Sorties whose
  swept boxes (inflated by :math:`\Gamma`) do not meet share no airspace: the gap
  between the boxes bounds the clause from below and no trajectory is sampled (no
  coupling rows); others are sampled at ``rate_hz`` and the bound between samples
  subtracts :math:`(v_a + v_b) h / 2` (:math:`v` the norm of a drone's velocity limit,
  :math:`h` the sample spacing).
* ``parked(a, d)``: sortie ``a`` against drone ``d`` standing on its pad (before,
  between and after its own sorties), the same way.
* ``clear(a, t)``: sortie ``a`` against turbine ``t``'s obstacle boxes when ``t`` is not
  in the sortie's scene: the distance to the boxes, minus the same speed bound.
* the schedule's own clauses, in seconds: ``battery(a)`` (usable battery minus the
  sortie's time slot), ``swap(d, k)`` (time between landing and the next take-off minus
  the swap), ``crews(station)`` (crews minus the most swaps at once, as a count),
  ``airspace(t)`` (least time between two sorties at the same turbine), ``window``
  (time left in the day's window after the last landing; no take-off before it opens).

The farm is satisfied when every sortie is and every clause here is >= 0; within margin
when every sortie is within its margin too.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from stlmission.farm.sorties import Schedule, ScheduledSortie, TurbineSorties, retime
from stlmission.kernel.artefacts.codec import JsonCodec
from stlmission.model.farm import FarmMission
from stlmission.model.plan import Plan
from stlmission.model.scene import Obstacle

#: Sample rate of the cross-sortie clauses (the bound between samples is subtracted).
RATE_HZ = 20.0
#: Most separation repairs (a sortie moved after another) before giving up.
MAX_REPAIRS = 50

Say = Callable[[str], None]


@dataclass(frozen=True)
class FarmClause(JsonCodec):
    """One clause of the farm's certificate: its margin (metres for geometric clauses,
    seconds or a count for the schedule's) and whether it holds."""

    name: str
    kind: str
    margin: float
    unit: str
    holds: bool
    sampled: bool = False


@dataclass(frozen=True)
class Track:
    """A sortie's trajectory in the day's time: samples and its drone's speed bound."""

    sortie: ScheduledSortie
    times_s: np.ndarray
    positions_m: np.ndarray
    speed_mps: float


def track_of(sortie: ScheduledSortie, plan: Plan, rate_hz: float = RATE_HZ) -> Track:
    """The sortie's planned trajectory sampled at ``rate_hz`` in the day's time."""
    drone = plan.drones[0]
    local = np.arange(0.0, sortie.duration_s + 1e-9, 1.0 / rate_hz)
    local = np.append(local[local < sortie.duration_s], sortie.duration_s)
    positions = np.asarray(drone.waypoints.evaluate(local).p, dtype=float)
    speed = float(np.linalg.norm(drone.limits.max_velocity_mps))
    return Track(sortie, sortie.start_s + local, positions, speed)


def _box_gap(a: np.ndarray, b: np.ndarray) -> float:
    """Distance between the boxes of two point sets."""
    lo_a, hi_a, lo_b, hi_b = a.min(0), a.max(0), b.min(0), b.max(0)
    gaps = np.maximum(0.0, np.maximum(lo_b - hi_a, lo_a - hi_b))
    return float(np.linalg.norm(gaps))


def _separation(a: Track, b: Track, separation: float, spacing: float) -> tuple[float, bool]:
    lo = max(a.times_s[0], b.times_s[0])
    hi = min(a.times_s[-1], b.times_s[-1])
    ma = (a.times_s >= lo) & (a.times_s <= hi)
    mb = (b.times_s >= lo) & (b.times_s <= hi)
    pa, pb = a.positions_m[ma], b.positions_m[mb]
    gap = _box_gap(pa, pb)
    if gap > separation:
        return gap - separation, False
    times = a.times_s[ma]
    # b on a's sample times (both sampled at the same rate from their own starts).
    qb = np.column_stack([np.interp(times, b.times_s, b.positions_m[:, i]) for i in range(3)])
    interp_error = b.speed_mps * spacing / 2  # linear interpolation of b between its samples
    distance = np.linalg.norm(pa - qb, axis=1).min()
    return float(
        distance - separation - (a.speed_mps + b.speed_mps) * spacing / 2 - interp_error
    ), True


def _parked(
    a: Track, pad: np.ndarray, away: list[tuple[float, float]], separation: float, spacing: float
) -> tuple[float, bool]:
    """Sortie ``a`` against a drone standing at ``pad`` whenever it is not ``away``."""
    mask = np.ones(len(a.times_s), dtype=bool)
    for lo, hi in away:
        mask &= ~((a.times_s >= lo) & (a.times_s <= hi))
    if not mask.any():
        return math.inf, False
    points = a.positions_m[mask]
    gap = _box_gap(points, pad[None])
    if gap > separation:
        return gap - separation, False
    distance = np.linalg.norm(points - pad, axis=1).min()
    return float(distance - separation - a.speed_mps * spacing / 2), True


def _box_distance(points: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> float:
    return float(
        np.linalg.norm(np.maximum(0.0, np.maximum(lo - points, points - hi)), axis=1).min()
    )


def farm_clauses(
    farm: FarmMission,
    tracks: list[Track],
    neighbours: dict[str, tuple[str, ...]],
    obstacles: dict[str, tuple[Obstacle, ...]],
    rate_hz: float = RATE_HZ,
) -> tuple[FarmClause, ...]:
    """Every clause of the farm's certificate (module docstring), in a fixed order."""
    spacing = 1.0 / rate_hz
    gamma = farm.safety.separation_m
    out: list[FarmClause] = []
    for i, a in enumerate(tracks):
        for b in tracks[i + 1 :]:
            if a.sortie.end_s <= b.sortie.start_s or b.sortie.end_s <= a.sortie.start_s:
                continue
            margin, sampled = _separation(a, b, gamma, spacing)
            name = f"separation({a.sortie.name}, {b.sortie.name})"
            out.append(FarmClause(name, "separation", margin, "m", margin >= 0, sampled))
    flights: dict[str, list[tuple[float, float]]] = {d.name: [] for d in farm.fleet}
    for t in tracks:
        flights[t.sortie.drone].append((t.sortie.start_s, t.sortie.end_s))
    for a in tracks:
        for drone in farm.fleet:
            if drone.name == a.sortie.drone:
                continue
            pad = np.asarray(farm.pad_of(drone), dtype=float)
            margin, sampled = _parked(a, pad, flights[drone.name], gamma, spacing)
            if math.isfinite(margin):
                name = f"parked({a.sortie.name}, {drone.name})"
                out.append(FarmClause(name, "parked", margin, "m", margin >= 0, sampled))
    for a in tracks:
        skip = {a.sortie.turbine, *neighbours[a.sortie.name]}
        for turbine in farm.turbines:
            if turbine.name in skip:
                continue
            boxes = obstacles[turbine.name]
            lo = np.array([b.lo for b in boxes])
            hi = np.array([b.hi for b in boxes])
            gap = _box_gap(a.positions_m, np.vstack([lo, hi]))
            if gap > 0:
                margin = gap
            else:
                margin = min(_box_distance(a.positions_m, lo[k], hi[k]) for k in range(len(boxes)))
                margin -= a.speed_mps * spacing / 2
            name = f"clear({a.sortie.name}, {turbine.name})"
            out.append(FarmClause(name, "clearance", margin, "m", margin >= 0, gap <= 0))
    out.extend(schedule_clauses(farm, [t.sortie for t in tracks]))
    return tuple(out)


def schedule_clauses(farm: FarmMission, sorties: list[ScheduledSortie]) -> list[FarmClause]:
    """The schedule's own clauses: battery per sortie, swaps, crews, airspace, window."""
    out: list[FarmClause] = []
    drones = {d.name: d for d in farm.fleet}
    for s in sorties:
        margin = drones[s.drone].battery.usable_s - s.duration_s
        out.append(FarmClause(f"battery({s.name})", "battery", margin, "s", margin >= -1e-9))
    for drone in farm.fleet:
        own = sorted((s for s in sorties if s.drone == drone.name), key=lambda s: s.start_s)
        swap = farm.station(drone.station).swap_s
        for prev, nxt in itertools.pairwise(own):
            if nxt.swap_start_s is None:
                margin = -swap
            else:
                margin = min(nxt.swap_start_s - prev.end_s, nxt.start_s - nxt.swap_start_s - swap)
            out.append(
                FarmClause(f"swap({drone.name}, {nxt.name})", "swap", margin, "s", margin >= -1e-9)
            )
    for station in farm.stations:
        swaps = [
            (s.swap_start_s, s.swap_start_s + station.swap_s)
            for s in sorties
            if s.station == station.name and s.swap_start_s is not None
        ]
        most = max((sum(1 for a, b in swaps if a <= t < b) for t, _ in swaps), default=0)
        margin = float(station.capacity - most)
        out.append(FarmClause(f"crews({station.name})", "crews", margin, "swaps", margin >= 0))
    for turbine in farm.turbines:
        here = sorted((s for s in sorties if s.turbine == turbine.name), key=lambda s: s.start_s)
        if len(here) > 1:
            margin = min(b.start_s - a.end_s for a, b in itertools.pairwise(here))
            out.append(
                FarmClause(f"airspace({turbine.name})", "airspace", margin, "s", margin >= -1e-9)
            )
    early = min(s.start_s for s in sorties) - farm.window.start_s
    margin = farm.window.end_s - max(s.end_s for s in sorties)
    holds = margin >= -1e-9 and early >= -1e-9
    out.append(FarmClause("window", "window", margin, "s", holds))
    return out


def separate(
    farm: FarmMission,
    per_turbine: tuple[TurbineSorties, ...],
    day: Schedule,
    plans: dict[str, Plan],
    near: dict[str, tuple[str, ...]],
    obstacles: dict[str, tuple[Obstacle, ...]],
    say: Say | None = None,
    *,
    booked: tuple[ScheduledSortie, ...] = (),
    opens: dict[str, float] | None = None,
) -> tuple[Schedule, tuple[FarmClause, ...], tuple[str, ...]]:
    """The farm's clauses of ``day`` with its sorties' ``plans``; while two sorties in the
    air come closer than the separation, the later one starts when the earlier ends (the
    drones and order kept, :func:`~stlmission.farm.sorties.retime`), up to
    :data:`MAX_REPAIRS` times. ``booked`` sorties (flown before a replan) never move.
    Returns the day, its clauses and the repairs made."""
    say = say or (lambda line: None)
    repairs: list[str] = []
    not_before: dict[str, float] = {}
    while True:
        tracks = [track_of(s, plans[s.name]) for s in day.sorties]
        clauses = farm_clauses(farm, tracks, near, obstacles)
        starts = {s.name: s for s in day.sorties}
        fixed = {s.name for s in booked}
        broken = []
        for c in clauses:
            if c.kind == "separation" and not c.holds:
                pair = [starts[n.strip()] for n in c.name[len("separation(") : -1].split(",")]
                if not all(p.name in fixed for p in pair):
                    broken.append((c, pair))
        if not broken or len(repairs) >= MAX_REPAIRS:
            return day, clauses, tuple(repairs)
        first, pair = broken[0]
        early, late = sorted(pair, key=lambda s: (s.name not in fixed, s.start_s, s.name))
        not_before[late.name] = early.end_s
        repairs.append(f"{late.name} starts after {early.name} ends ({first.margin:.2f} m)")
        say(f"[farm] separation repair: {repairs[-1]}")
        day = retime(farm, per_turbine, day, not_before, booked=booked, opens=opens)
