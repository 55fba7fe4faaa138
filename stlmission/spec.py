r"""The mission's STL specification, built from a scene.

The formula follows the seed paper's formula (1), clause by clause, with the additions
of the design brief (§6). With :math:`\mathcal D` the drones, :math:`T_N` the horizon:

.. math::

    \varphi = \bigwedge_{d} \square_{[0,T_N]} \mathrm{in\_ws}(d)
      \wedge \bigwedge_{d} \square_{[0,T_N]} \bigwedge_{o} \mathrm{out\_box}(d, o)
      \wedge \bigwedge_{d < m} \square_{[0,T_N]} \lVert p_d - p_m \rVert \ge \Gamma_{dis}
      \wedge \bigwedge_{q} \lozenge_{[0,T_N-T_{ins}]} \bigvee_d \square_{[0,T_{ins}]}
            \mathrm{in\_box}(d, \mathrm{tr}_q)
      \wedge \bigwedge_{q} \lozenge_{[0,T_N-T_{bla}]} \bigvee_d \mathrm{scan}_q(d)
      \wedge \bigwedge_{d} \square_{[T_N-T_{hold},T_N]} \mathrm{in\_box}(d, \mathrm{hm}_d)

where a blade scan by drone d is (span window :math:`[s^0_q, s^1_q]`, either direction)

.. math::

    \mathrm{scan}_q(d) = \square_{[0,T_{bla}]}\big(\mathrm{tube}(d, P_q, \rho_q)
        \wedge \tau\,(v_{scan} - \lVert v_d \rVert) \ge 0\big)
        \wedge \big((\sigma_q(p_d) \le s^0_q \wedge \lozenge_{[T_{bla},T_{bla}]}
        \sigma_q(p_d) \ge s^1_q) \vee (\sigma_q(p_d) \ge s^1_q \wedge
        \lozenge_{[T_{bla},T_{bla}]} \sigma_q(p_d) \le s^0_q)\big)

with :math:`\sigma_q(p) = (p - o_q)\cdot u_q` the span coordinate along the blade axis
(root :math:`o_q`, direction :math:`u_q`) and :math:`P_q` the scan path: points at the
standoff :math:`\Gamma_{bla}` from the scanned side, measured on the mesh, at span
stations (:class:`~stlmission.model.scene.BladeScanTask`). The drone stays within
:math:`\rho_q` of the path at its own span station, so (the distance to a surface being
1-Lipschitz) its distance to the blade is within :math:`\Gamma_{bla} \pm (\rho_q +
\delta_q)`, where :math:`\delta_q` is the path's largest measured deviation from the
standoff and :math:`\rho_q = \varepsilon - \delta_q` (ε the tolerance): the band
:math:`\Gamma_{bla} \pm \varepsilon` holds. It starts at or before one end of the span
window and ends at or beyond the other, so it covers the whole window whatever the
blade's orientation. The speed term is in metres: the speed margin times
:math:`\tau` = the plans' ``segment_time_s`` (:func:`spec_grid`), the distance a drone at
the speed limit moves in one segment beyond a drone at the scan speed; every clause's
robustness, and so ζ, is then a distance in metres.

The home clause differs from the seed's
:math:`\lozenge_{[1,T_N]}\mathrm{hm} \wedge \square_{[1,T_N-1]}(\mathrm{hm} \Rightarrow
\bigcirc \mathrm{hm})`: read literally, that forces a drone still inside its home box at
t = 1 s (which a drone starting at rest usually is) to stay home for good. We require
instead that every drone is back home for the final ``tasks.home_hold_s`` seconds.

Once an allocation is fixed (:func:`fixed_spec`), each ◇/∨ over drones and start times
collapses to the allocated drone and window, and the home clause becomes "once home,
stay home": from the drone's scheduled return :math:`t^{ret}_d` (or
:math:`T_N-T_{hold}` if earlier) to :math:`T_N` it stays in its home box,

.. math::

    \square_{[\min(t^{ret}_d,\,T_N-T_{hold}),\,T_N]} \mathrm{in\_box}(d, \mathrm{hm}_d),

which implies the mission's clause, as every fixed clause does: refine optimises and
certifies the fixed spec, plan.json carries it, and the report checks it.

A drone with ``endurance_s`` :math:`E_d` also has the clause
:math:`\square_{[E_d,T_N]} \mathrm{in\_box}(d, \mathrm{hm}_d)` (mission time; drones
take off at the mission start): back home for good by :math:`E_d`, so airborne at most
:math:`E_d` (:mod:`stlmission.model.endurance` says why this form); the same clause in the
mission spec and the fixed one.

User clauses (``extra_clauses`` in the mission) are parsed and conjoined; task weights
(``weights``) become the weights of the top-level conjunction (weighted STL), every
other clause weighing 1.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from stlmission.kernel.artefacts.codec import encode
from stlmission.kernel.errors import SpecError
from stlmission.maths.dynamics import Grid
from stlmission.maths.stl import (
    Always,
    And,
    Box,
    Compare,
    Dist,
    Environment,
    Eventually,
    Formula,
    InBox,
    Interval,
    LinExpr,
    Or,
    OutBox,
    Segment,
    Signal,
    Speed,
    Trace,
    Tube,
    conj,
    parse,
    robustness,
)
from stlmission.maths.stl.continuous import PiecewiseTrace, continuous_clauses
from stlmission.maths.stl.formula import SignalVar
from stlmission.maths.stl.polynomials import norm_range, poly_der
from stlmission.maths.stl.weights import gamma, normalized
from stlmission.model.aiming import (
    aim_paths,
    camera_headings,
    pitch_rate_bounds,
    pointing_formulas,
)
from stlmission.model.endurance import endurance_formula
from stlmission.model.labels import ClauseKind, ClauseLabel, TaskWindow
from stlmission.model.scene import BladeScanTask, Scene

WORKSPACE = "workspace"
#: The pointing clauses' bound between samples is taken on cells this many times
#: shorter than the plan's sample period: the Lipschitz bound's slack shrinks with the
#: cell (about 1 cm on the camera mock-up at 0.5 s samples, tenths of a metre on whole cells).
POINTING_SUBDIVISION = 32


@dataclass(frozen=True)
class Clause:
    """One named top-level clause of the mission formula.

    ``drone`` is the drone the clause is about (``None`` for task clauses, which any
    drone may fulfil, and for user clauses; the allocated drone once the allocation is
    fixed). ``from_s`` is set on the home clauses of a :func:`fixed_spec`: the mission
    time from which the drone must stay home.
    """

    name: str
    kind: ClauseKind
    drone: str | None
    formula: Formula
    weight: float = 1.0
    from_s: float | None = None


@dataclass(frozen=True)
class MissionSpec:
    """The mission formula as named clauses, with the regions they refer to."""

    clauses: tuple[Clause, ...]
    environment: Environment

    @property
    def formula(self) -> Formula:
        """The full formula: the (weighted, if any weight differs from 1) conjunction."""
        formulas = tuple(c.formula for c in self.clauses)
        weights = tuple(c.weight for c in self.clauses)
        if len(formulas) == 1:
            return formulas[0]
        if all(w == 1.0 for w in weights):
            return And(formulas)
        return And(formulas, weights)

    def labels(self) -> tuple[ClauseLabel, ...]:
        """Every clause's :class:`ClauseLabel`, in formula order (plan.json ``clauses``)."""
        return tuple(ClauseLabel(c.name, c.kind, c.drone, c.from_s) for c in self.clauses)

    def separations(self) -> dict[frozenset[str], float]:
        """The separation clauses, ``G dist(d, e) >= r``, as ``{{d, e}: r}``: what the
        refinement's separation rows and their pruning (:mod:`stlmission.refinement.safety`)
        are built from.

        Raises
        ------
        SpecError
            A separation clause is not of that form.
        """
        found: dict[frozenset[str], float] = {}
        for c in self.clauses:
            if c.kind is not ClauseKind.SEPARATION:
                continue
            keep = c.formula.child if isinstance(c.formula, Always) else None
            if not (isinstance(keep, Dist) and keep.op in (">=", ">")):
                raise SpecError(f"clause {c.name}: expected G dist(d, e) >= r, got {c.formula}")
            found[frozenset((keep.drone1, keep.drone2))] = keep.bound
        return found

    def clause(self, name: str) -> Clause:
        for c in self.clauses:
            if c.name == name:
                return c
        raise KeyError(name)

    def regions_dict(self) -> dict[str, Any]:
        """The environment as plain JSON (``regions`` of plan.json), written by the
        artefact codec as :attr:`stlmission.model.plan.Plan.regions` is."""
        out: dict[str, Any] = encode(self.environment)
        return out


def home_box_name(drone: str) -> str:
    return f"home_{drone}"


def scan_region_names(scan: str) -> tuple[str, str, str, str]:
    """Names of a scan's region box, end boxes A and B, and axis segment."""
    return (f"{scan}_region", f"{scan}_a", f"{scan}_b", f"{scan}_axis")


def scan_side_threshold(scan: BladeScanTask) -> float:
    """c_q of the side half-space n·p >= c_q: halfway between the axis and the scan line."""
    n = np.asarray(scan.side_normal)
    axis_mid = 0.5 * (np.asarray(scan.axis_start_m) + np.asarray(scan.axis_end_m))
    offset = 0.5 * (min(scan.radius_start_m, scan.radius_end_m) + scan.standoff_m)
    return float(n @ axis_mid + offset)


def scan_path_name(scan: str) -> str:
    """Name of a scan's path region."""
    return f"{scan}_path"


def scan_body(scan: BladeScanTask, drone: str, time_constant_s: float = 1.0) -> Formula:
    """The per-sample condition of a scan: near the path, and under the scan speed."""
    return conj(
        Tube(drone, scan_path_name(scan.name), scan.tube_radius()),
        Speed(drone, "<=", scan.max_scan_speed_mps, time_constant_s),
    )


def _span_is(scan: BladeScanTask, drone: str, op: str, value: float) -> Formula:
    """``σ_q(p_d) op value`` as a linear predicate (rounded, so that the printed formula
    reads "y(uav1) >= 12.5", not "6.1e-17*x(uav1) + y(uav1) >= 12.500000000000002")."""
    path = scan.path()
    axes: tuple[SignalVar, ...] = ("x", "y", "z")
    u = [round(float(c), 9) for c in path.direction]
    offset = sum(c * o for c, o in zip(u, path.origin))
    lhs = LinExpr(tuple((c, Signal(drone, v)) for c, v in zip(u, axes) if c))
    return Compare(lhs, op, LinExpr((), round(value + offset, 6)))  # type: ignore[arg-type]


def scan_ends(scan: BladeScanTask, drone: str, reversed_: bool) -> tuple[Formula, Formula]:
    """The conditions at the first and last sample of a sweep (forward: start at or
    before the span window's start, end at or beyond its end)."""
    s0, s1 = scan.span_window()
    before, beyond = _span_is(scan, drone, "<=", s0), _span_is(scan, drone, ">=", s1)
    if reversed_:
        return _span_is(scan, drone, ">=", s1), _span_is(scan, drone, "<=", s0)
    return before, beyond


def scan_by(scan: BladeScanTask, drone: str, time_constant_s: float = 1.0) -> Formula:
    """``scan_q(d)`` of the module docstring, evaluated at the scan's start time."""
    hold = Interval(0.0, scan.dwell_s)
    at_end = Interval(scan.dwell_s, scan.dwell_s)
    sweeps = []
    for reversed_ in (False, True):
        first, last = scan_ends(scan, drone, reversed_)
        sweeps.append(And((first, Eventually(at_end, last))))
    return And((Always(hold, scan_body(scan, drone, time_constant_s)), Or(tuple(sweeps))))


def _any_drone(formulas: list[Formula]) -> Formula:
    return formulas[0] if len(formulas) == 1 else Or(tuple(formulas))


def build_environment(scene: Scene) -> Environment:
    """Every named region of the mission formula."""
    m = scene.mission
    boxes: dict[str, Box] = {WORKSPACE: Box(m.workspace.lo, m.workspace.hi)}
    h = m.home_half_size_m
    for d in m.fleet:
        home = np.asarray(d.home_m)
        boxes[home_box_name(d.name)] = Box(tuple(home - h), tuple(home + h))
    for o in scene.obstacles:
        boxes[o.name] = Box(o.lo, o.hi)
    for t in scene.pylons:
        boxes[t.name] = Box(t.lo, t.hi)
    segments: dict[str, Segment] = {}
    for s in scene.scans:
        region, end_a, end_b, axis = scan_region_names(s.name)
        boxes[region] = Box(s.lo, s.hi)
        eps = s.tolerance_m
        for name, point in ((end_a, s.start_m), (end_b, s.end_m)):
            p = np.asarray(point)
            boxes[name] = Box(tuple(p - eps), tuple(p + eps))
        # The side's half-extent is negative where a pre-bent blade's section lies wholly
        # on the other side of its straight axis; the (informative) segment keeps >= 0.
        radii = max(0.0, s.radius_start_m), max(0.0, s.radius_end_m)
        segments[axis] = Segment(s.axis_start_m, s.axis_end_m, *radii)
    paths = {scan_path_name(s.name): s.path() for s in scene.scans}
    paths.update(aim_paths(scene))
    return Environment(boxes=boxes, segments=segments, paths=paths)


def spec_grid(scene: Scene, grid: Grid | None) -> Grid:
    """``grid``, or for callers that hold none the mission's ``SolverSettings.grid``."""
    return grid if grid is not None else scene.mission.solver.grid


def build_spec(scene: Scene, start_time_s: float = 0.0, *, grid: Grid | None = None) -> MissionSpec:
    """The full mission specification of ``scene`` (with its ◇ and ∨ over drones).

    Parameters
    ----------
    scene
        The inspection problem.
    start_time_s
        Mission time :math:`t_0` at which the formula is evaluated (replanning). Its
        intervals are then relative to :math:`t_0` and end at the deadline:
        :math:`T_N` becomes :math:`T_N - t_0` above (clipped at 0 where an interval
        would start before :math:`t_0`). User clauses are written in mission time and
        are taken as they are, so a remaining-horizon scene should not carry them.
    grid
        The plans' grid; its ``segment_time_s`` is the scans' speed time constant
        :math:`\tau`. ``None``: :func:`spec_grid`.

    Raises
    ------
    SpecError
        An extra clause does not parse, or names an unknown drone or region.
    """
    m = scene.mission
    tau = spec_grid(scene, grid).segment_time_s
    drones = [d.name for d in m.fleet]
    horizon = m.horizon_s - start_time_s
    whole = Interval(0.0, horizon)
    clauses: list[Clause] = []
    for d in drones:
        clauses.append(
            Clause(f"workspace_{d}", ClauseKind.WORKSPACE, d, Always(whole, InBox(d, WORKSPACE)))
        )
        if scene.obstacles:
            avoid = conj(*(OutBox(d, o.name) for o in scene.obstacles))
            clauses.append(Clause(f"obstacles_{d}", ClauseKind.OBSTACLES, d, Always(whole, avoid)))
    for i, d in enumerate(drones):
        for e in drones[i + 1 :]:
            keep = Dist(d, e, ">=", m.safety.separation_m)
            clauses.append(
                Clause(f"separation_{d}_{e}", ClauseKind.SEPARATION, d, Always(whole, keep))
            )
    for t in scene.pylons:
        visit = _any_drone([Always(Interval(0.0, t.dwell_s), InBox(d, t.name)) for d in drones])
        clauses.append(
            Clause(
                t.name,
                ClauseKind.PYLON,
                None,
                Eventually(Interval(0.0, horizon - t.dwell_s), visit),
                m.weights.get(t.name, 1.0),
            )
        )
    for s in scene.scans:
        done = _any_drone([scan_by(s, d, tau) for d in drones])
        clauses.append(
            Clause(
                s.name,
                ClauseKind.SCAN,
                None,
                Eventually(Interval(0.0, horizon - s.dwell_s), done),
                m.weights.get(s.name, 1.0),
            )
        )
    final = Interval(max(0.0, horizon - m.home_hold_s), horizon)
    for d in drones:
        home = Always(final, InBox(d, home_box_name(d)))
        clauses.append(Clause(f"home_{d}", ClauseKind.HOME, d, home))
    clauses += endurance_clauses(scene, start_time_s)
    environment = build_environment(scene)
    for i, text in enumerate(m.extra_clauses):
        formula = parse(text, source=f"extra_clauses[{i}]")
        _check_names(formula, drones, environment, f"extra_clauses[{i}]")
        clauses.append(Clause(f"extra_{i + 1}", ClauseKind.EXTRA, None, formula))
    return MissionSpec(tuple(clauses), environment)


def endurance_clauses(scene: Scene, start_time_s: float = 0.0) -> list[Clause]:
    """The endurance clause of every drone with an ``endurance_s``
    (:func:`stlmission.model.endurance.endurance_formula`, take-off at the mission start);
    ``from_s`` is the mission time from which the drone must stay home. The same clause
    in the mission spec and the fixed one: it names no task, so no allocation changes it.
    """
    m = scene.mission
    out = []
    for d in m.fleet:
        if d.endurance_s is None:
            continue
        formula = endurance_formula(
            d.name,
            home_box_name(d.name),
            d.endurance_s,
            horizon_s=m.horizon_s,
            start_time_s=start_time_s,
        )
        from_s = max(start_time_s, min(d.endurance_s, m.horizon_s))
        out.append(
            Clause(f"endurance_{d.name}", ClauseKind.ENDURANCE, d.name, formula, 1.0, from_s)
        )
    return out


def fixed_spec(
    scene: Scene,
    windows: Iterable[TaskWindow],
    returns: Mapping[str, float],
    start_time_s: float = 0.0,
    *,
    grid: Grid | None = None,
) -> MissionSpec:
    """The mission spec with an allocation fixed into it (see the module docstring).

    A pure step on :func:`build_spec`: each task clause with a window becomes the
    allocated drone's visit or sweep at the window's start (``□`` over the dwell; a scan
    in the window's direction), and each drone in ``returns`` must stay home from its
    scheduled return on (the home clause's ``from_s``). Tasks without a window and
    drones without a return keep the mission's clause; every other clause is unchanged.
    Every fixed clause implies the mission's clause of the same name.

    Parameters
    ----------
    scene
        The inspection problem.
    windows
        The allocated task windows (:class:`~stlmission.model.labels.TaskWindow`, mission time).
    returns
        Drone name → scheduled return home (mission time, e.g. a route's ``return_s``).
    start_time_s, grid
        As in :func:`build_spec`.

    Raises
    ------
    SpecError
        A window names an unknown task or drone or the wrong kind, a task has two
        windows, a window lies outside its task's ◇ interval, or a return is not finite.
    """
    grid = spec_grid(scene, grid)
    base = build_spec(scene, start_time_s, grid=grid)
    m = scene.mission
    drones = {d.name for d in m.fleet}
    tasks: dict[str, Any] = {t.name: t for t in scene.pylons} | {s.name: s for s in scene.scans}
    by_task: dict[str, TaskWindow] = {}
    for given in windows:
        where = f"window of {given.task!r}"
        if given.task not in tasks:
            raise SpecError(f"{where}: not a task of the scene")
        if given.drone not in drones:
            raise SpecError(f"{where}: unknown drone {given.drone!r}")
        if given.task in by_task:
            raise SpecError(f"{where}: the task has two windows")
        by_task[given.task] = given
    horizon = m.horizon_s - start_time_s
    clauses: list[Clause] = []
    for c in base.clauses:
        w = by_task.get(c.name) if c.kind.is_task else None
        if w is not None:
            task = tasks[c.name]
            if w.kind != c.kind:
                raise SpecError(f"window of {w.task!r}: kind {w.kind!r}, the task is a {c.kind}")
            start = w.start_s - start_time_s
            if not -1e-9 <= start <= horizon - task.dwell_s + 1e-9:
                raise SpecError(
                    f"window of {w.task!r}: starts at {w.start_s:g} s, outside "
                    f"[{start_time_s:g}, {m.horizon_s - task.dwell_s:g}] s"
                )
            formula = _fixed_task(task, w.drone, max(0.0, start), w.reversed, grid)
            clauses.append(dataclasses.replace(c, drone=w.drone, formula=formula))
        elif c.kind is ClauseKind.HOME and c.drone is not None and c.drone in returns:
            d = c.drone
            back = float(returns[d])
            if not math.isfinite(back):
                raise SpecError(f"return of {d!r}: {back} is not a time")
            from_s = max(start_time_s, min(back, m.horizon_s - m.home_hold_s))
            stay = Interval(from_s - start_time_s, horizon)
            home = Always(stay, InBox(d, home_box_name(d)))
            clauses.append(dataclasses.replace(c, formula=home, from_s=from_s))
        else:
            clauses.append(c)
    return MissionSpec(tuple(clauses), base.environment)


def _fixed_task(task: Any, drone: str, start: float, reversed_: bool, grid: Grid) -> Formula:
    """A task done by ``drone`` from ``start`` (relative to the spec's t0): the collapsed
    ◇/∨ of :func:`build_spec`, flat so that each part is a □ of predicates."""
    window = Interval(start, start + task.dwell_s)
    if not isinstance(task, BladeScanTask):
        return Always(window, InBox(drone, task.name))
    first, last = scan_ends(task, drone, reversed_)
    end = Interval(window.hi, window.hi)
    body = scan_body(task, drone, grid.segment_time_s)
    return And((Always(window, body), Always(Interval(start, start), first), Always(end, last)))


def with_pointing(
    spec: MissionSpec, scene: Scene, windows: Iterable[TaskWindow], start_time_s: float = 0.0
) -> MissionSpec:
    r"""``spec`` with a pointing clause per task window of a camera mission, after the
    other clauses: the drone's camera aims within the task's ``pointing_tolerance_m``
    of its aim point over the dwell, :math:`\square_{[t_q, t_q + T_q]}
    \mathrm{aim}(d, A_q, r_q)` (:class:`~stlmission.maths.stl.formula.Aim`, in metres).
    """
    pointing = tuple(
        Clause(f"pointing_{w.task}", ClauseKind.POINTING, w.drone, formula)
        for w, formula in pointing_formulas(scene, windows, start_time_s)
    )
    return MissionSpec(spec.clauses + pointing, spec.environment) if pointing else spec


def plans_camera(plan: Any) -> bool:
    """Whether ``plan`` is certified with its camera: a camera mission's plan whose every
    drone carries its heading, except a replan's (the heading is planned with the first
    plan only; a replan in memory has no ``replan`` section yet, and no heading)."""
    return bool(
        plan.scene.mission.has_camera
        and plan.replan is None
        and plan.drones
        and all(d.heading is not None for d in plan.drones)
    )


def plan_spec(plan: Any, grid: Grid | None = None) -> MissionSpec:
    """The spec a :class:`~stlmission.model.plan.Plan` was certified against (on ``grid``, see
    :func:`build_spec`), rebuilt from its scene, windows and clause labels: the
    :func:`fixed_spec` for plans that carry ``clauses`` (schema 1.5), the mission spec for
    older ones. Not cross-checked against the plan's formula:
    :func:`stlmission.certificate.certified_spec` does that.

    Raises
    ------
    SpecError
        As :func:`fixed_spec`, for a plan whose windows do not fit its scene.
    """
    start = min((d.waypoints.start_time_s for d in plan.drones), default=0.0)
    if not plan.clauses:
        return build_spec(plan.scene, start, grid=grid)
    returns = {
        c.drone: c.from_s
        for c in plan.clauses
        if c.kind is ClauseKind.HOME and c.drone is not None and c.from_s is not None
    }
    spec = fixed_spec(plan.scene, plan.windows, returns, start, grid=grid)
    return with_pointing(spec, plan.scene, plan.windows, start) if plans_camera(plan) else spec


def _check_names(formula: Formula, drones: list[str], env: Environment, where: str) -> None:

    for node in formula.subformulas():
        names: tuple[str, ...] = ()
        drones_of = getattr(node, "drones", None)
        if callable(drones_of):
            names = drones_of()
        for name in names:
            if name not in drones:
                raise SpecError(f"{where}: unknown drone {name!r} (drones: {', '.join(drones)})")
        for attr, table in (("box", env.boxes), ("segment", env.segments), ("path", env.paths)):
            value = getattr(node, attr, None)
            if isinstance(value, str) and value not in table:
                raise SpecError(
                    f"{where}: unknown {attr} {value!r} (known: {', '.join(sorted(table))})"
                )


def trace_of(
    trajectories: dict[str, Any],
    period_s: float,
    headings: Mapping[str, Any] | None = None,
    scene: Scene | None = None,
    windows: Iterable[TaskWindow] = (),
) -> Any:
    """The STL trace of drone trajectories (name → :class:`~stlmission.maths.dynamics.Waypoints`)
    sampled every ``period_s`` from their common start time.

    With ``headings`` (name → :class:`~stlmission.maths.dynamics.Heading`), ``scene`` and
    ``windows`` it carries the camera headings (:func:`~stlmission.model.aiming.camera_headings`).
    """
    samples = {name: w.sample(period_s) for name, w in trajectories.items()}
    first = next(iter(trajectories.values()))
    return Trace(
        dt=period_s,
        positions={n: s.p for n, s in samples.items()},
        velocities={n: s.v for n, s in samples.items()},
        t0=first.start_time_s,
        headings=camera_headings(scene, windows, trajectories, samples, headings or {}),
    )


def piecewise_trace_of(
    trajectories: dict[str, Any],
    period_s: float,
    headings: Mapping[str, Any] | None = None,
    scene: Scene | None = None,
    windows: Iterable[TaskWindow] = (),
) -> Any:
    """The :class:`~stlmission.maths.stl.continuous.PiecewiseTrace` of drone trajectories: the
    samples of :func:`trace_of` (with the camera headings, as there), each sample cell's
    quintic (the primitive between samples) and, for drones with a heading, each cell's
    bounds of the yaw rate (exact, :meth:`~stlmission.maths.dynamics.Heading.peak_rates`)
    and the gimbal pitch rate (:func:`~stlmission.model.aiming.pitch_rate_bounds`), for
    the certificate between samples."""
    windows = tuple(windows)
    samples = trace_of(trajectories, period_s, headings, scene, windows)
    polys = {}
    for name, w in trajectories.items():
        per_segment = round(w.segment_time_s / period_s)
        polys[name] = w.cell_polynomials(per_segment)
    rates = {}
    t = samples.times()
    for name, h in (headings or {}).items():
        _, speeds = norm_range(poly_der(polys[name]) / period_s)
        pitch = pitch_rate_bounds(scene, windows, name, t, samples.position(name), speeds)
        rates[name] = np.column_stack([h.peak_rates(t[:-1], t[1:]), pitch])
    return PiecewiseTrace(samples, polys, rates)


def plan_trace(plan: Any) -> Any:
    """The STL trace of a :class:`~stlmission.model.plan.Plan` on its own sample grid, with the
    camera headings of the drones that have one."""
    headings = {d.name: d.heading for d in plan.drones if d.heading is not None}
    return trace_of(
        {d.name: d.waypoints for d in plan.drones},
        plan.sample_period_s,
        headings,
        plan.scene,
        plan.windows,
    )


@dataclass(frozen=True)
class ClauseValue:
    """The exact robustness of one clause at the start of a trace."""

    clause: Clause
    robustness: float


def evaluate_clauses(spec: MissionSpec, trace: Any) -> tuple[ClauseValue, ...]:
    """Exact robustness of every clause (unweighted) at the start of ``trace``."""
    return tuple(
        ClauseValue(c, float(robustness(c.formula, trace, spec.environment))) for c in spec.clauses
    )


@dataclass(frozen=True)
class ClauseCertificate:
    """One clause's robustness at the samples and between them (the certified one)."""

    clause: Clause
    sampled: float
    continuous: float


@dataclass(frozen=True)
class Certificate:
    """The robustness of trajectories on a spec: the full formula's at the samples
    (``sampled``) and on the continuous trajectory (``continuous``, the certified lower
    bound of :mod:`stlmission.maths.stl.continuous`), and each clause's."""

    sampled: float
    continuous: float
    clauses: tuple[ClauseCertificate, ...]

    def worst(self) -> ClauseCertificate:
        """The clause with the smallest continuous robustness."""
        return min(self.clauses, key=lambda c: c.continuous)

    def shortfall(self, threshold: float) -> str | None:
        """Why the plan is not within ``threshold``: the worst clause, and whether the
        samples hide it; ``None`` when it is."""
        if self.continuous >= threshold:
            return None
        worst = self.worst()
        who = f" ({worst.clause.drone})" if worst.clause.drone else ""
        hidden = (
            f" between samples ({worst.sampled:.4g} at the samples)"
            if worst.sampled >= threshold
            else ""
        )
        return (
            f"robustness {self.continuous:.4g} is below the threshold {threshold:g}: clause "
            f"{worst.clause.name}{who} at {worst.continuous:.4g}{hidden}"
        )


def certify(
    spec: MissionSpec,
    trajectories: Mapping[str, Any],
    period_s: float,
    headings: Mapping[str, Any] | None = None,
    scene: Scene | None = None,
    windows: Iterable[TaskWindow] = (),
) -> Certificate:
    r"""The :class:`Certificate` of drone trajectories (name →
    :class:`~stlmission.maths.dynamics.Waypoints`) on ``spec``, sampled every ``period_s``; a
    camera mission's ``headings``, ``scene`` and ``windows`` as :func:`piecewise_trace_of`.

    The pointing clauses are bounded between samples by the Lipschitz bound of ``aim``
    (:mod:`stlmission.maths.stl.continuous`) on a trace :data:`POINTING_SUBDIVISION`
    times finer than ``period_s`` (the same continuous trajectory and heading: only the
    bound's cells are shorter); every other clause on ``period_s``. ``continuous`` is
    the smallest clause bound.

    Raises
    ------
    SpecError
        The formula's horizon exceeds the trajectories.
    """
    windows = tuple(windows)
    trace = piecewise_trace_of(dict(trajectories), period_s, headings, scene, windows)
    env = spec.environment
    sampled = evaluate_clauses(spec, trace.samples)
    pointing = tuple(c for c in spec.clauses if c.kind is ClauseKind.POINTING)
    others = tuple(c for c in spec.clauses if c.kind is not ClauseKind.POINTING)
    between = _between(others, trace, env)
    if pointing:
        fine = period_s / POINTING_SUBDIVISION
        fine_trace = piecewise_trace_of(dict(trajectories), fine, headings, scene, windows)
        between.update(_between(pointing, fine_trace, env))
    clauses = tuple(
        ClauseCertificate(v.clause, v.robustness, between[v.clause.name]) for v in sampled
    )
    continuous = _conjunction(spec.formula, [c.continuous for c in clauses])
    return Certificate(float(robustness(spec.formula, trace.samples, env)), continuous, clauses)


def _conjunction(formula: Formula, bounds: list[float]) -> float:
    """The root ``&`` of the clause bounds, with its weights (each γ(ω, ·) is increasing,
    so it maps a lower bound to a lower bound), as :func:`continuous_clauses` combines
    them: a weighted mission's certificate is never above its weighted robustness."""
    if not bounds:
        return math.inf
    if isinstance(formula, And) and formula.weights is not None:
        omegas = normalized(formula.weights)
        return min(float(gamma(float(w), np.asarray([b]))[0]) for w, b in zip(omegas, bounds))
    return min(bounds)


def _between(clauses: tuple[Clause, ...], trace: Any, env: Environment) -> dict[str, float]:
    """Each clause's bound between samples on ``trace``, by name."""
    if not clauses:
        return {}
    value, per_clause = continuous_clauses(MissionSpec(clauses, env).formula, trace, env)
    if len(per_clause) != len(clauses):  # a one-clause spec is not an And
        per_clause = (value,)
    return {c.name: float(v) for c, v in zip(clauses, per_clause, strict=True)}


def formula_tree(formula: Formula) -> Any:
    """The formula as a JSON-ready tree: ``{"op": <node class>, <fields>...}``."""

    def encode(value: Any) -> Any:
        if isinstance(value, Formula) or dataclasses.is_dataclass(value):
            out: dict[str, Any] = {"op": type(value).__name__}
            for f in dataclasses.fields(value):  # type: ignore[arg-type]
                item = getattr(value, f.name)
                if item is not None:
                    out[f.name] = encode(item)
            return out
        if isinstance(value, tuple):
            return [encode(v) for v in value]
        return value

    return encode(formula)
