"""Mission durations from the fine re-sampling: arrival home, task, transit and idle time
(see :mod:`stlmission.report` for the rules).
"""

from __future__ import annotations

import numpy as np

from stlmission.maths.dynamics import DEFAULT_RATE_HZ
from stlmission.model.plan import FineSamples, Plan, fine_samples
from stlmission.report.results import DroneDuration, Durations, TaskTime

#: Below this speed a drone outside its task windows counts as idle (m/s).
IDLE_SPEED_MPS = 0.05


def _durations(plan: Plan, fine: FineSamples) -> Durations:
    mission = plan.scene.mission
    half = mission.home_half_size_m
    step = np.diff(fine.t, append=fine.t[-1])  # sample i stands for [t_i, t_{i+1})
    per_drone = []
    for d in plan.drones:
        s = fine.drones[d.name]
        start = d.waypoints.start_time_s
        windows = [w for w in plan.windows if w.drone == d.name]
        task_time = float(sum(w.end_s - w.start_s for w in windows))
        try:
            home = np.asarray(mission.drone(d.name).home_m)
        except KeyError:
            home = None
        arrival: float | None = None
        if home is not None:
            inside = np.all(np.abs(s.p - home) <= half + 1e-9, axis=1)
            if inside[-1]:
                outside = np.flatnonzero(~inside)
                arrival = float(fine.t[outside[-1] + 1]) if len(outside) else float(fine.t[0])
        end = arrival if arrival is not None else float(fine.t[-1])
        active = (fine.t >= start) & (fine.t < end)
        in_task = np.zeros(len(fine.t), dtype=bool)
        for w in windows:
            in_task |= (fine.t >= w.start_s) & (fine.t < w.end_s)
        slow = np.linalg.norm(s.v, axis=1) < IDLE_SPEED_MPS
        idle = float(step[active & ~in_task & slow].sum())
        transit = float(step[active & ~in_task & ~slow].sum())
        distance = float(np.linalg.norm(np.diff(s.p, axis=0), axis=1).sum())
        per_drone.append(
            DroneDuration(
                drone=d.name,
                start_s=start,
                arrival_home_s=arrival,
                duration_s=None if arrival is None else arrival - start,
                distance_m=distance,
                tasks=len(windows),
                task_time_s=task_time,
                transit_time_s=transit,
                idle_time_s=idle,
            )
        )
    arrivals = [x.arrival_home_s for x in per_drone]
    overall = (
        None
        if any(a is None for a in arrivals)
        else max(a for a in arrivals if a is not None) - min(x.start_s for x in per_drone)
    )
    tasks = tuple(
        TaskTime(w.task, w.kind, w.drone, w.start_s, w.end_s, w.end_s - w.start_s)
        for w in sorted(plan.windows, key=lambda w: (w.start_s, w.drone, w.task))
    )
    return Durations(mission.horizon_s, overall, tuple(per_drone), tasks)


def mission_durations(plan: Plan, rate_hz: float = DEFAULT_RATE_HZ) -> Durations:
    """Durations of ``plan`` alone (see the module docstring for the rules)."""
    return _durations(plan, fine_samples(plan, rate_hz))


# --------------------------------------------------------------------------- report
