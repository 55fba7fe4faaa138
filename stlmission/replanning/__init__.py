r"""Event-triggered replanning: continue a plan from the drones' current states.

An *event* (:mod:`stlmission.model.events`) says what is known at mission time :math:`t_0`:
every flying drone's position and velocity, which tasks are already done, and what
happened (a drone is lost or delayed, an obstacle box appeared, a pylon task was added).
:func:`replan` then solves the *remaining* problem over :math:`[t_0, T_N]`:

1. **Remaining scene.** The plan's scene with the lost drones removed from the fleet,
   the done tasks removed, the new obstacle boxes and tasks added, and no user clauses
   (they are written in mission time; the simulation checks them on the flown trace).
2. **Re-allocation** from the current states. Per flying drone :math:`d` the task graph
   of :mod:`stlmission.allocation.graph` is built on the points *start* :math:`s_d`
   (its current position), the task end points and *home* :math:`h_d`; the allocator
   of ``stlmission allocate`` (:func:`stlmission.allocation.heuristic.solve_routing`,
   makespan objective, started from the old plan's remaining order) runs on the
   schedule's grid-rounded times of the weights

   .. math::

       w_{0j|d} = a_d + \tau_d(s_d \to \mathrm{entry}_j) + W_j, \qquad
       w_{i0|d} = \tau_d(\mathrm{exit}_i \to h_d), \qquad
       w_{ij|d} \text{ as in the graph,}

   where :math:`a_d` is the time the drone is still held (a delay) plus the time to
   brake from its current velocity, :math:`\max_j |v_{0,j}| / (0.65\,a_{max,j})`.
   The tours are timed on the segment grid from :math:`t_0` (windows start at
   :math:`t_0 + kT`) exactly as :mod:`stlmission.allocation.schedule` does from 0.
3. **What cannot be done.** Every drone must be home by :math:`T_N - T_{hold}` (the
   home clause holds it there for the last :math:`T_{hold}` seconds). A task that no
   drone can reach, do and get home from in time is dropped first; then, while a tour
   is late, the task of the latest drone whose removal saves it the most time is
   dropped and the allocator re-run. Dropped tasks are reported as impossible; the plan is
   built for the rest (and marked not satisfied).
4. **Initial guess**: the allocation's LP (:func:`stlmission.allocation.guess.guess_bounds`)
   on the shifted time axis :math:`t - t_0`, with waypoint 0 fixed to the current state
   and, for a delayed drone, every waypoint until the end of its delay fixed at its
   position at rest.
5. **Refinement** (:func:`stlmission.refinement.refine`) of the remaining-horizon problem
   (``start_time_s`` = :math:`t_0`, the spec of :func:`stlmission.spec.build_spec`
   with ``start_time_s``), with looser settings than a full solve
   (:class:`ReplanSettings`): the remaining horizon is shorter and a replan must be
   fast.

A delayed drone is held where it is, at rest, for ``duration_s`` from :math:`t_0`; its
reported velocity is ignored.

**Local first.** Before steps 2-5 on the whole remaining problem, :func:`replan` tries
to re-plan only the drones the event touches (held, a task in progress that cannot be
resumed from :math:`t_0` (:func:`stlmission.replanning.warm.remainder_task`), an old
trajectory that the new state or obstacle invalidates, the taker of a lost drone's
tasks), with the other drones kept on their old trajectory continued from their
measured state (:mod:`stlmission.replanning.warm`). That plan is adopted if the exact
robustness of the full remaining formula reaches ζ. Otherwise, when the event only
perturbed the states (a gust: nothing lost, held or added), the old plan is **delayed**
by the least common delay that lets every drone reach its first remaining task, and
only each drone's part before it joins its delayed old trajectory is refined
(:mod:`stlmission.replanning.shifted`), adopted if it reaches ζ in the same
certificate. Otherwise the whole remaining problem is solved as above, its NLP ending
when the last drone rests at home (:mod:`stlmission.replanning.tail`).

Steps 1-3 are in :mod:`stlmission.replanning.remaining`, the local replan in
:mod:`stlmission.replanning.warm`, the delayed one in
:mod:`stlmission.replanning.shifted`, steps 4-5 in :mod:`stlmission.replanning.whole`,
the order of the attempts and the artefact in :mod:`stlmission.replanning.solve`; the
events and their file format in :mod:`stlmission.model.events`.
"""

from stlmission.replanning.remaining import (
    RemainingAllocation,
    RemainingRoute,
    allocate_remaining,
    blocked_tasks,
    remaining_scene,
)
from stlmission.replanning.settings import ReplanSettings
from stlmission.replanning.solve import ReplanResult, replan

__all__ = [
    "RemainingAllocation",
    "RemainingRoute",
    "ReplanResult",
    "ReplanSettings",
    "allocate_remaining",
    "blocked_tasks",
    "remaining_scene",
    "replan",
]
