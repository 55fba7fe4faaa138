r"""The home tail of a whole replan: left out of the NLP, certified with it.

After its scheduled return :math:`t_0 + R_d` a drone only holds at home: on the NREL
scenarios a quarter of the remaining samples. A whole replan
(:func:`stlmission.replanning.solve.replan`) therefore

1. fixes every drone's waypoints from :func:`rest_times`, its return plus the home
   clause's hold :math:`T_{hold}` (time to settle in its home box), at home at rest
   (:attr:`stlmission.refinement.RefineProblem.tails`; IPOPT leaves fixed
   variables out);
2. ends the NLP's horizon at the latest of these times (:func:`cut_segments`): on
   :math:`[t_0, t_{cut}]` every home clause still starts at its drone's return, as
   :math:`t_{cut} - T_{hold}` is after every return;
3. continues each refined trajectory at home at rest to :math:`T_N`
   (:func:`extended_plan`), which is a trajectory of the motion primitives since each
   ends at home at rest, and certifies the plan on the exact robustness of the full
   remaining formula over :math:`[t_0, T_N]`, as refine would.

The tail adds only constant terms (at home, at rest) to the formula, so the certificate
differs from the truncated NLP's only by them; a plan below ζ is reported as such and
the replan policy retries (:mod:`stlmission.replanning.policy`).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterable, Mapping

import numpy as np

from stlmission.maths.dynamics import Grid, Waypoints
from stlmission.model.labels import TaskWindow
from stlmission.model.mission import Mission
from stlmission.model.plan import DronePlan, Plan
from stlmission.model.scene import Scene
from stlmission.refinement import with_overruns
from stlmission.replanning.remaining import RemainingRoute, remaining_segments
from stlmission.spec import Certificate, MissionSpec, certify, fixed_spec


def rest_times(mission: Mission, t0: float, routes: Iterable[RemainingRoute]) -> dict[str, float]:
    """Per drone, the mission time from which it rests at home: its return plus the
    home hold."""
    return {r.drone: t0 + r.route.return_s + mission.home_hold_s for r in routes}


def cut_segments(mission: Mission, t0: float, rests: Mapping[str, float], grid: Grid) -> int:
    """Segments of the NLP's horizon from ``t0``: up to the grid time at or after the
    latest of ``rests`` (:func:`rest_times`), at most the remaining horizon's."""
    full = remaining_segments(mission.horizon_s, t0, grid)
    latest = max(rests.values(), default=mission.horizon_s)
    needed = math.ceil((latest - t0) / grid.segment_time_s - 1e-9)
    return max(1, min(full, needed))


def cut_scene(scene: Scene, end_s: float) -> Scene:
    """``scene`` with its mission's horizon ending at ``end_s``."""
    mission = dataclasses.replace(scene.mission, horizon_s=end_s)
    return dataclasses.replace(scene, mission=mission)


def home_rest(
    home: tuple[float, float, float], start_s: float, end_s: float, T: float
) -> Waypoints:
    """At ``home`` at rest from ``start_s`` to ``end_s`` (at least one segment), waypoints
    ``T`` apart."""
    n = max(1, math.ceil((end_s - start_s) / T - 1e-9))
    return Waypoints(T, start_s, np.tile(np.asarray(home, float), (n + 1, 1)), np.zeros((n + 1, 3)))


def tail_from(waypoints: Waypoints, start_s: float) -> Waypoints:
    """``waypoints`` from the waypoint at ``start_s`` (on its grid) on."""
    k = round((start_s - waypoints.start_time_s) / waypoints.segment_time_s)
    return Waypoints(
        waypoints.segment_time_s,
        waypoints.start_time_s + k * waypoints.segment_time_s,
        waypoints.positions[k:],
        waypoints.velocities[k:],
    )


def joined(head: Waypoints, tail: Waypoints) -> Waypoints:
    """``head`` continued by ``tail`` after its end (on one grid).

    Raises
    ------
    ValueError
        ``tail`` does not span ``head``'s end, or their waypoints there differ.
    """
    T = head.segment_time_s
    k = round((head.end_time_s - tail.start_time_s) / T)
    if not 0 <= k <= tail.segments or abs(tail.segment_time_s - T) > 1e-12:
        raise ValueError("Expected a tail spanning the end of the trajectory, on its grid.")
    gap = np.abs(head.positions[-1] - tail.positions[k]).max()
    gap = max(gap, np.abs(head.velocities[-1] - tail.velocities[k]).max())
    if gap > 1e-6:
        raise ValueError(f"Expected the trajectory to end on its tail (off by {gap:.3g}).")
    positions = np.vstack([head.positions, tail.positions[k + 1 :]])
    velocities = np.vstack([head.velocities, tail.velocities[k + 1 :]])
    return Waypoints(T, head.start_time_s, positions, velocities)


def certified_plan(
    refined: Plan,
    scene: Scene,
    windows: tuple[TaskWindow, ...],
    returns: Mapping[str, float],
    trajectories: Mapping[str, Waypoints],
    t0: float,
    grid: Grid,
) -> Plan:
    """``refined`` (solved on a cut horizon or a part of the problem) as the plan of
    ``trajectories`` with ``windows`` over ``scene``'s remaining horizon, certified on
    the exact robustness of ``scene``'s remaining formula from ``t0`` with the windows
    and ``returns`` fixed into it, as refine certifies its plans."""
    spec, found, below = certificate(scene, windows, returns, t0, grid, trajectories)
    drones = tuple(DronePlan(d.name, d.limits, trajectories[d.name]) for d in refined.drones)
    solver = refined.solver
    reason = None
    if not solver.success:
        reason = refined.reason or f"IPOPT did not converge ({solver.status})"
    elif below is not None:
        reason = below
    return dataclasses.replace(
        refined,
        scene=scene,
        formula=spec.formula.to_text(),
        regions=spec.environment,
        windows=windows,
        drones=drones,
        robustness=found.continuous,
        sampled_robustness=found.sampled,
        reason=reason,
        clauses=spec.labels(),
    )


def certificate(
    scene: Scene,
    windows: tuple[TaskWindow, ...],
    returns: Mapping[str, float],
    t0: float,
    grid: Grid,
    trajectories: Mapping[str, Waypoints],
) -> tuple[MissionSpec, Certificate, str | None]:
    """The remaining formula of ``scene`` from ``t0`` with ``windows`` and ``returns``
    fixed into it, the :class:`~stlmission.spec.Certificate` of ``trajectories`` on it
    (between samples and at them), and why that is below ζ (the worst clause, and the
    overrun of each broken endurance) or ``None`` if it is not."""
    spec = fixed_spec(scene, windows, returns, t0, grid=grid)
    found = certify(spec, trajectories, grid.period_s)
    below = found.shortfall(scene.mission.robustness_threshold)
    return spec, found, with_overruns(below, scene, found.clauses, trajectories)
