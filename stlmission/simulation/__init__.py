r"""Closed-loop execution of a plan on a disturbed model, with online monitoring and
event-triggered replanning (``stlmission simulate``).

Tracking model
--------------
Each drone tracks its reference :math:`(p_r, v_r, a_r)(t)` (the plan's motion
primitives) per axis with a PD law and feed-forward, saturated at the drone's
acceleration limit, under a wind-like acceleration disturbance :math:`w`:

.. math::

    u &= a_r + \omega^2 (p_r - p) + 2\zeta\omega (v_r - v), \\
    \ddot p &= \operatorname{sat}_{[-a_{max}, a_{max}]}(u) + w,

with natural frequency :math:`\omega` (``natural_frequency_radps``) and damping
:math:`\zeta` (``damping_ratio``). It is integrated with step :math:`h` (``step_s``) by
:math:`v^+ = v + h\ddot p,\; p^+ = p + h v + \tfrac12 h^2 \ddot p`, with the
feed-forward :math:`a_r` taken at the middle of the step. Without
disturbance and saturation the tracking error :math:`e = p - p_r` obeys
:math:`\ddot e + 2\zeta\omega\dot e + \omega^2 e = 0`, which is what the monitor uses to
predict the future.

This is the default plant, ``point-mass``. With ``plant`` (``--plant rotorpy``) the
drones are rotorpy's quadrotors under its SE(3) controller instead, tracking the flat
outputs of the same references with the step ``stlmission fly`` uses, in the air's
``--wind``, with the disturbance below added to their acceleration; the monitor then
predicts with the controller's own position gains (:mod:`stlmission.simulation.plant`).

Disturbance
-----------
:math:`w = \bar w(t) + g`, where :math:`\bar w` is the mean wind acceleration
(``mean_mps2``) and :math:`g` per axis an Ornstein–Uhlenbeck gust with stationary
standard deviation :math:`\sigma` (``gust_std_mps2``) and correlation time
:math:`\tau` (``correlation_time_s``), sampled exactly on the step grid:

.. math::

    g_{k+1} = \phi\, g_k + \sigma \sqrt{1 - \phi^2}\; \xi_k, \qquad
    \phi = e^{-h/\tau}, \quad \xi_k \sim \mathcal N(0, I),

from a seeded ``numpy.random.Generator`` (PCG64). Every drone draws its :math:`\xi_k`
at every step, lost or not, so a run with and without replanning sees the same wind.
A ``gust`` event replaces :math:`\bar w` and :math:`\sigma` for its duration.

Monitoring and triggers
-----------------------
Every ``monitor_period_s`` (on the sample grid) the *predicted robustness*
:math:`\hat\rho` of the current plan is computed: the plan's own formula (its
remaining-horizon spec from its start :math:`t_p`, plus "stay out" of every obstacle
that appeared since, from its appearance) on the trace made of the flown samples up to
now and, after now, the reference plus the predicted error
:math:`e(t) = [1\;0]\, e^{A (t - t_c)} [e; \dot e](t_c)`,
:math:`A = \begin{bmatrix}0 & 1\\ -\omega^2 & -2\zeta\omega\end{bmatrix}` (a held drone
stays where it is until its delay ends). A replan is triggered when

* a drone is lost (``lost``), an obstacle appears (``obstacle``, ``obstacle_on_path``)
  or a task is added (``pylon_task``): at once;
* a drone has been held by a delay for more than ``delay_s``: at once;
* :math:`\hat\rho < \zeta_{trig}` (``robustness_below_m``, default the mission's ζ),
  at most once every ``min_interval_s`` (which throttles only this trigger);

and at most ``max_replans`` times. All the triggers of one step are answered by one
replan. The replan (:func:`stlmission.replanning.policy.assured_replan`: retried below ζ,
adopted below it only with a warning) is computed from the state predicted
``latency_s`` ahead, rounded up to the segment grid (:math:`t_r`); the drones follow the
old plan until :math:`t_r`, then the new one. A scripted event arriving while a replan
is being computed (before its :math:`t_r`) is merged into it: the computation restarts
with everything known and its :math:`t_r` is counted from the new trigger; the first
one is recorded as ``superseded``. Before replanning, each drone's stretch until
:math:`t_r`, and a stop from the state it reaches there, are predicted; if they come
closer than ζ to an obstacle the current plan does not know, the drone brakes now, with
the gentlest response that keeps ζ, else the one keeping the most clearance
(:mod:`stlmission.maths.braking`), and the replan starts from the braking state. Warnings
(a replan below ζ, a drone braking, a failed replan) go to ``warn`` at once and into
the result. Done tasks are those whose clause holds on the samples flown so far. With
``replanning`` off, triggers are still recorded but nothing is done.

Final robustness
----------------
The exact robustness of the *flown* trace (samples every ``sample_period_s`` from the
first plan's start :math:`t_s` to :math:`T_N`) for the conjunction of:

* every clause of the original mission formula (``build_spec`` of the first plan's
  scene), except that a drone lost at :math:`t_l` has its workspace, obstacle and
  separation clauses over :math:`[t_s, t_l]` only and no home clause, and tasks declared
  impossible by a replan are left out;
* for each obstacle that appeared at :math:`t_o`, "every drone out of it" over
  :math:`[t_o, T_N]` (or until the drone was lost);
* for each task added at :math:`t_a` (and not impossible), "some drone does it"
  within :math:`[t_a, T_N - T_{ins}]`.

A lost drone's samples after :math:`t_l` are put far outside the workspace, so it can
fulfil nothing after it was lost. ``final.satisfied`` is this robustness ``>= 0``,
``final.within_margin`` this robustness ``>= final.robustness_threshold`` (ζ, the
plan's). ``final.endurance`` measures each drone's airborne time on the flown samples
(:func:`stlmission.model.endurance.fleet_airborne`, a drone lost excluded); a drone back
home for good only after its ``endurance_s`` makes the flight neither satisfied nor
within margin, and the verdict names it. ``simulate`` exits 0 only within margin.

Scenario file (YAML; every field checked, unknown keys are errors)::

    format_version: "1.0"              # optional
    name: lost_drone                   # required
    mission: mockup_2uav               # optional: refuse plans of another mission
    description: "..."                 # optional
    seed: 1                            # default seed (--seed overrides)
    step_s: 0.05                       # integration step; divides sample_period_s
    tracking: {natural_frequency_radps: 2.0, damping_ratio: 0.9}
    wind: {mean_mps2: [0, 0, 0], gust_std_mps2: [0.05, 0.05, 0.02], correlation_time_s: 3.0}
    triggers:
      delay_s: 2.0                     # replan when a drone is held longer than this
      robustness_below_m: 0.05         # default: the mission's robustness_threshold
      monitor_period_s: 2.0            # default: two segments
      min_interval_s: 5.0              # between robustness-triggered replans
      max_replans: 5
      latency_s: 1.0                   # default: one segment
    replan: {max_iterations: 300, tolerance: 1.0e-4, max_rounds: 2, prune_fraction: 0.04}
    events:                            # the replan event items, with a time
      - {time_s: 20, type: lost, drone: uav2}
      - {time_s: 20, type: delay, drone: uav1, duration_s: 15}
      - {time_s: 20, type: obstacle, name: crane, min_m: [..], max_m: [..]}
      - {time_s: 20, type: obstacle_on_path, name: crane, drone: uav1, at_time_s: 24,
         half_size_m: 0.2}            # a cube where uav1's current plan is at 24 s
      - {time_s: 20, type: pylon_task, name: extra, centre_m: [..], half_size_m: 0.25, dwell_s: 3}
      - {time_s: 20, type: gust, duration_s: 10, mean_mps2: [..], std_mps2: [..]}
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np

from stlmission.kernel._types import FloatArray
from stlmission.kernel.errors import ScenarioError
from stlmission.model.endurance import fleet_airborne
from stlmission.model.plan import Plan
from stlmission.simulation.closed_loop import ClosedLoop
from stlmission.simulation.plant import RotorpyOptions
from stlmission.simulation.results import (
    FINAL_DESCRIPTION,
    ReplanRecord,
    SimulationResult,
    SimulationWarning,
    TriggerRecord,
)
from stlmission.simulation.scenario import (
    Gust,
    ObstacleOnPath,
    Scenario,
    ScriptedEvent,
    Tracking,
    Triggers,
    Wind,
    check_scenario,
    load_scenario,
    scenario_from_dict,
)
from stlmission.simulation.state import LOST_OFFSET_M

Progress = Callable[[str], None]


__all__ = [
    "FINAL_DESCRIPTION",
    "LOST_OFFSET_M",
    "Gust",
    "ObstacleOnPath",
    "ReplanRecord",
    "Scenario",
    "ScenarioError",
    "ScriptedEvent",
    "SimulationResult",
    "SimulationWarning",
    "Tracking",
    "TriggerRecord",
    "Triggers",
    "Wind",
    "check_scenario",
    "load_scenario",
    "scenario_from_dict",
    "simulate",
]


def simulate(
    plan: Plan,
    scenario: Scenario,
    *,
    seed: int | None = None,
    replanning: bool = True,
    progress: Progress | None = None,
    source: str = "<scenario>",
    warn: Progress | None = None,
    plant: RotorpyOptions | None = None,
) -> SimulationResult:
    """Fly ``plan`` through ``scenario`` (see the module docs).

    Parameters
    ----------
    plan
        The plan to execute (a replanned plan starts at its own start time).
    scenario
        Disturbances, scripted events and trigger settings.
    seed
        Seed of the gusts' random generator (default: the scenario's).
    replanning
        ``False`` records triggers but never replans (the baseline to compare with).
    progress
        Called with a line per event, trigger and replan.
    warn
        Called at once with each warning (a replan adopted below ζ, a drone braking
        during a replan's latency, a failed replan, a drone out of control), also kept
        in the result.
    plant
        ``None``: the point mass; else fly rotorpy's quadrotors
        (:mod:`stlmission.simulation.plant`).

    Raises
    ------
    ScenarioError
        The scenario does not fit the plan.
    InfeasibleError
        The rotorpy vehicle cannot deliver what a drone's limits or plan need.
    """
    began = time.perf_counter()
    step = check_scenario(plan, scenario, source)
    seed = scenario.seed if seed is None else seed
    grid = plan.scene.mission.solver.grid  # the plans' grid, passed down from here
    loop = ClosedLoop(plan, scenario, seed, replanning, step, progress, warn, plant, grid=grid)
    loop.run()
    total, clauses = loop.monitor.final()
    state, replans = loop.state, loop.replanner.replans
    P, V = state.flown()
    times: FloatArray = state.t_start + state.dt * np.arange(P.shape[0], dtype=float)
    timings = {"total_s": time.perf_counter() - began}
    for i, r in enumerate(replans, start=1):
        timings[f"replan_{i}_s"] = r.wall_s
        for j, a in enumerate(r.attempts, start=1):
            timings[f"replan_{i}_attempt_{j}_s"] = a.wall_s
    return SimulationResult(
        mission=plan.scene.mission.name,
        scenario=scenario,
        seed=seed,
        replanning=replanning,
        step_s=state.h,
        sample_period_s=state.dt,
        times=times,
        positions={n: P[:, i] for i, n in enumerate(state.names)},
        velocities={n: V[:, i] for i, n in enumerate(state.names)},
        lost_at=dict(state.lost_at),
        events=tuple(state.fired),
        triggers=tuple(loop.replanner.triggers),
        replans=tuple(replans),
        final_robustness=total,
        final_clauses=clauses,
        excluded_tasks=tuple(sorted(state.impossible)),
        timings=timings,
        threshold=plan.threshold,
        endurance=fleet_airborne(
            plan.scene.mission,
            times,
            {n: P[:, i] for i, n in enumerate(state.names) if n not in state.lost_at},
        ),
        warnings=tuple(state.warnings),
        plant=state.plant.to_dict(),
        monitored=tuple(loop.triggers.monitored),
        first_plan=plan,
    )
