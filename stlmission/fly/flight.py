r"""Fly a plan on rotorpy's multirotor model: ``stlmission fly``.

Every drone of the plan is flown, independently, by rotorpy's rigid-body quadrotor
(rotor thrust and yaw torque, rotor H-force drag, parasitic body drag, first-order
motor lag, wind through the airspeed) under a flight controller commanding motor
speeds (``controller``: ``dob``, :mod:`stlmission.fly.control`, by default; ``se3``,
rotorpy's stock SE(3) geometric controller, Lee, Leok, McClamroch 2010), tracking the
flat outputs of the drone's minimum-jerk primitive (:mod:`stlmission.fly.flat`).

Loop
----
On the grid :math:`t_i = t_0 + i h`, :math:`h = 1/` ``rate_hz``, from the plan's
earliest start to its latest end (the grid of ``report``'s 100 Hz checks): the wind of
step :math:`i` is written into the state, the controller computes motor-speed
commands from the state and the flat outputs at :math:`t_i`, and the vehicle is
integrated over :math:`[t_i, t_{i+1}]` with the command held (zero-order hold, as in
rotorpy's own ``simulate``). The integrator is rotorpy's vehicle ODE
(``Multirotor._s_dot_fn``) with classic RK4 on ``ceil(2h/τ_m)`` sub-steps (``rk4``,
the default, about 1.7× faster in one run) or rotorpy's own ``Multirotor.step``
(``rk45``: scipy's adaptive RK45 per step); the tests cross-check the two. A drone
starts on its first waypoint, level, rotors at hover speed. A drone whose position error exceeds
:data:`DIVERGED_M` or whose state stops being finite is stopped there and marked
``diverged`` (its remaining samples hold its last state).

Robustness
----------
The flown positions and velocities are sampled on the plan's own grid
(``sample_period_s``, linear interpolation between flight samples, exact when the
period is a multiple of :math:`h`), and the plan's full formula is evaluated on them,
clause by clause, with :func:`stlmission.report.evaluate_clauses`: the same code and
semantics as the planned robustness it is reported beside. The flight is *satisfied*
when the flown robustness is >= 0 and no drone diverged; it is *within margin* when the
flown robustness is still >= ζ (:mod:`stlmission.model.verdict`; each clause of
flight.json has both words in the same senses); ``fly`` exits 0 only within margin.
The planned robustness minus the flown one is the share of the margin that tracking ate.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from stlmission.camera.coverage import TaskCoverage, plan_coverage
from stlmission.camera.photos import flown_photos, yaw_of_quaternions
from stlmission.fly.control import CONTROLLERS, TrackingController, gains_for
from stlmission.fly.flat import FlatOutputs, flat_outputs
from stlmission.fly.vehicle import Vehicle, check_demand, check_limits
from stlmission.fly.wind import WindSpec, wind_models
from stlmission.kernel._types import FloatArray, Vec3
from stlmission.kernel.artefacts.codec import JsonCodec, JsonWritten, meta
from stlmission.kernel.progress import finished, status
from stlmission.maths.stl import Trace
from stlmission.model.aiming import gimbal_pitch
from stlmission.model.plan import DronePlan, Plan, fine_samples
from stlmission.model.verdict import compared, verdict
from stlmission.report import ClauseEvaluation, evaluate_clauses
from stlmission.spec import plan_trace

#: A drone further than this from its reference (m) is out of control (rotorpy's limit).
DIVERGED_M = 20.0
INTEGRATORS = ("rk4", "rk45")


@dataclass(frozen=True)
class FlightOptions:
    """How to fly: sample/control rate, wind, its seed, integrator, controller."""

    rate_hz: float = 100.0
    wind: WindSpec = field(default_factory=lambda: WindSpec("none"))
    seed: int = 0
    integrator: str = "rk4"
    controller: str = "dob"

    def __post_init__(self) -> None:
        if not (math.isfinite(self.rate_hz) and 10.0 <= self.rate_hz <= 2000.0):
            raise ValueError("Expected 10 <= rate_hz <= 2000.")
        if self.seed < 0:
            raise ValueError("Expected seed >= 0.")
        if self.integrator not in INTEGRATORS:
            raise ValueError(f"Expected integrator in {INTEGRATORS}.")
        if self.controller not in CONTROLLERS:
            raise ValueError(f"Expected controller in {CONTROLLERS}.")


@dataclass(frozen=True)
class Tracking(JsonCodec):
    """Position tracking error |p_flown − p_ref| of one drone (m)."""

    max_m: float
    rms_m: float
    max_time_s: float
    planned_at_max_m: Vec3
    flown_at_max_m: Vec3


_SAMPLE = meta(group="samples")


@dataclass(frozen=True, eq=False)
class DroneFlight(JsonCodec):
    """One drone's flight: states on the grid ``t`` and its tracking error.

    In flight.json the states are under ``samples``; the reference is not written.
    """

    name: str
    status: str
    t: FloatArray = field(metadata=_SAMPLE)
    p: FloatArray = field(metadata=_SAMPLE)
    v: FloatArray = field(metadata=_SAMPLE)
    q: FloatArray = field(metadata=_SAMPLE)
    reference: FloatArray = field(metadata=meta(skip=True))
    error_m: FloatArray = field(metadata=_SAMPLE)
    tracking: Tracking
    peak_tilt_deg: float


@dataclass(frozen=True)
class ClauseFlight(JsonCodec):
    """A clause's exact robustness, planned and flown (``None``: ±∞); ``satisfied``:
    flown >= 0, ``within_margin``: flown >= ζ (before flight 1.2 ``satisfied`` meant
    that)."""

    name: str
    kind: str
    drone: str | None
    planned: float | None = field(metadata=meta(key="planned_robustness"))
    flown: float | None = field(metadata=meta(key="flown_robustness"))
    satisfied: bool
    worst_time_s: float
    within_margin: bool


def _finite_or_none(value: float, owner: object) -> float | None:
    return float(value) if math.isfinite(value) else None


_FINITE = meta(encode=_finite_or_none)


def _empty(value: Any, owner: Any) -> bool:
    return not value


@dataclass(frozen=True, eq=False)
class FlightResult(JsonWritten):
    """What ``fly`` produced: the body of ``flight.json``, written by the artefact codec
    (not read back). The options' keys (``wind``, ``seed``, ``rate_hz``,
    ``integrator``, ``controller``) are written at the top level, with the controller's
    gains (``null`` for rotorpy's SE(3)); an infinite robustness as ``null``.
    """

    mission: str
    vehicle: Vehicle
    options: FlightOptions = field(metadata=meta(inline=True))
    threshold: float = field(metadata=meta(key="robustness_threshold"))
    planned_robustness: float = field(metadata=_FINITE)
    flown_robustness: float = field(metadata=_FINITE)
    clauses: tuple[ClauseFlight, ...]
    drones: tuple[DroneFlight, ...]
    notes: tuple[str, ...] = ()
    timings: dict[str, float] = field(default_factory=dict)
    #: Per task, the surface the flown photos resolve (:mod:`stlmission.camera.coverage`).
    coverage: tuple[TaskCoverage, ...] = field(default=(), metadata=meta(omit_if=_empty))

    #: Written after the fields, ignored on reading.
    __json_derived__ = ("controller_gains", "satisfied", "within_margin", "max_tracking_error_m")

    @property
    def controller_gains(self) -> dict[str, Any] | None:
        """The gains of :class:`~stlmission.fly.control.TrackingController` that flew the
        drones; ``None`` for rotorpy's SE(3) (its gains are rotorpy's)."""
        if self.options.controller != "dob":
            return None
        return gains_for(self.vehicle).to_dict()

    @property
    def diverged(self) -> tuple[str, ...]:
        return tuple(d.name for d in self.drones if d.status != "complete")

    @property
    def satisfied(self) -> bool:
        """The flown trajectory satisfies the specification (robustness >= 0)."""
        return bool(self.flown_robustness >= 0.0 and not self.diverged)

    @property
    def within_margin(self) -> bool:
        """The flown robustness is still at least ζ."""
        return bool(self.flown_robustness >= self.threshold and not self.diverged)

    @property
    def max_tracking_error_m(self) -> float:
        return max(d.tracking.max_m for d in self.drones)

    def verdict(self) -> str:
        """'satisfied and within margin', 'satisfied but not within margin' or 'NOT
        satisfied' (:mod:`stlmission.model.verdict`)."""
        return verdict(self.satisfied, self.within_margin)

    def failure(self) -> str | None:
        """Why the flight is not within margin, naming the worst clause (``None``: it is)."""
        if self.within_margin:
            return None
        if self.diverged:
            because = f"diverged: {', '.join(self.diverged)}"
        else:
            because = f"flown {compared(self.flown_robustness, self.threshold)}"
        finite = [c for c in self.clauses if c.flown is not None and not c.within_margin]
        if finite:
            worst = min(finite, key=lambda c: c.flown if c.flown is not None else 0.0)
            who = f", {worst.drone}" if worst.drone else ""
            because += f"; worst clause {worst.name} ({worst.kind}{who}) at {worst.flown:.4g}"
        return f"the flight is {self.verdict()}: {because}"

    def summary(self) -> str:
        worst = max(self.drones, key=lambda d: d.tracking.max_m)
        text = (
            f"flight on {self.vehicle.name}, controller {self.options.controller} (wind "
            f"{self.options.wind.text()}, seed "
            f"{self.options.seed}): {self.verdict()}; flown robustness "
            f"{self.flown_robustness:.4g} (planned {self.planned_robustness:.4g}, ζ "
            f"{self.threshold:g}); max tracking error {worst.tracking.max_m:.3g} m "
            f"({worst.name} at t = {worst.tracking.max_time_s:.2f} s)"
        )
        if self.diverged:
            text += f"; diverged: {', '.join(self.diverged)}"
        if self.coverage:
            worst_cover = min(self.coverage, key=lambda c: c.covered_fraction)
            text += (
                f"; flown coverage ≥ {100 * worst_cover.covered_fraction:.1f} % "
                f"(least: {worst_cover.task})"
            )
        return text


# ------------------------------------------------------------------ one drone


def _substeps(step_s: float, vehicle: Vehicle) -> int:
    return max(1, math.ceil(2.0 * step_s / float(vehicle.params["tau_m"]) - 1e-9))


def _rk4_step(
    model: Any,
    state: dict[str, Any],
    control: dict[str, Any],
    h: float,
    m: int,
    accel: FloatArray | None = None,
) -> Any:
    """rotorpy's vehicle ODE over ``h`` with the command held, RK4 on ``m`` sub-steps.

    ``accel`` (m/s², world frame), when given, is added to the vehicle's acceleration:
    an external disturbance (``simulate``'s scenario wind) on top of rotorpy's forces.
    """
    from rotorpy.vehicles.multirotor import Multirotor

    cmd = np.clip(
        model.get_cmd_motor_speeds(state, control), model.rotor_speed_min, model.rotor_speed_max
    )

    def f(s: FloatArray) -> FloatArray:
        d = model._s_dot_fn(0.0, s, cmd)
        if accel is not None:
            d[3:6] += accel
        return np.asarray(d)

    s = Multirotor._pack_state(state)
    dt = h / m
    for _ in range(m):
        k1 = f(s)
        k2 = f(s + 0.5 * dt * k1)
        k3 = f(s + 0.5 * dt * k2)
        k4 = f(s + dt * k3)
        s = s + dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    new = {k: np.array(v) for k, v in Multirotor._unpack_state(s).items()}
    new["q"] = new["q"] / np.linalg.norm(new["q"])
    new["rotor_speeds"] = np.clip(new["rotor_speeds"], model.rotor_speed_min, model.rotor_speed_max)
    return new


def _tilt_of(q: FloatArray) -> FloatArray:
    """Angle (deg) between the body z axis and the vertical, for quaternions [x, y, z, w]."""
    x, y = q[:, 0], q[:, 1]
    cos_tilt = np.clip(1.0 - 2.0 * (x**2 + y**2), -1.0, 1.0)
    return np.asarray(np.degrees(np.arccos(cos_tilt)), dtype=float)


class Quadrotor:
    """One vehicle of rotorpy's flown by a controller of :data:`CONTROLLERS`
    (:mod:`stlmission.fly.control`): the step ``fly`` and ``simulate --plant rotorpy`` share.

    It starts at ``position`` with ``velocity``, level, rotors at hover speed. Each
    :meth:`step` writes the wind into the state, computes the controller's motor-speed
    command from the state and the flat outputs, and integrates the vehicle over ``h``
    with the command held (see the module docs).
    """

    def __init__(
        self,
        vehicle: Vehicle,
        position: FloatArray,
        velocity: FloatArray,
        integrator: str = "rk4",
        controller: str = "dob",
    ) -> None:
        from rotorpy.controllers.quadrotor_control import SE3Control
        from rotorpy.vehicles.multirotor import Multirotor

        if integrator not in INTEGRATORS:
            raise ValueError(f"Expected integrator in {INTEGRATORS}.")
        if controller not in CONTROLLERS:
            raise ValueError(f"Expected controller in {CONTROLLERS}.")
        self.vehicle = vehicle
        self.integrator = integrator
        self.controller_name = controller
        self.state: dict[str, Any] = {
            "x": np.array(position, dtype=float),
            "v": np.array(velocity, dtype=float),
            "q": np.array([0.0, 0.0, 0.0, 1.0]),
            "w": np.zeros(3),
            "wind": np.zeros(3),
            "rotor_speeds": np.full(4, vehicle.hover_rotor_speed),
        }
        self.model = Multirotor(
            vehicle.params, initial_state=self.state, control_abstraction="cmd_motor_speeds"
        )
        self.se3 = SE3Control(vehicle.params)
        self.tracker = TrackingController(vehicle, 1) if controller == "dob" else None
        self._substeps: tuple[float, int] = (math.nan, 1)

    @property
    def position_gains(self) -> tuple[FloatArray, FloatArray]:
        """The controller's position loop gains (k_p, k_d) per axis."""
        if self.tracker is not None:
            return self.tracker.kp.copy(), self.tracker.kd.copy()
        return np.asarray(self.se3.kp_pos), np.asarray(self.se3.kd_pos)

    def lost_control(self, reference: FloatArray) -> bool:
        """The state is not finite or further than :data:`DIVERGED_M` from ``reference``."""
        finite = all(np.isfinite(self.state[k]).all() for k in ("x", "v", "q", "w"))
        return not finite or bool(np.linalg.norm(self.state["x"] - reference) > DIVERGED_M)

    def step(
        self,
        t: float,
        flat: dict[str, Any],
        wind_mps: FloatArray,
        h: float,
        accel: FloatArray | None = None,
    ) -> None:
        """Fly ``h`` seconds from ``t`` tracking ``flat`` (rotorpy's ``flat_output``) in
        air moving at ``wind_mps``, with an extra acceleration ``accel`` (rk4 only)."""
        self.state["wind"] = np.asarray(wind_mps, dtype=float)
        if self.tracker is None:
            control = self.se3.update(t, self.state, flat)
        else:
            s = self.state
            speeds = self.tracker.command(
                s["x"][:, None],
                s["v"][:, None],
                s["q"][:, None],
                s["w"][:, None],
                s["rotor_speeds"][:, None],
                flat,
                h,
            )
            control = {"cmd_motor_speeds": speeds[:, 0]}
        if self.integrator == "rk45":
            if accel is not None:
                raise ValueError("Expected accel=None with the rk45 integrator.")
            self.state = self.model.step(self.state, control, h)
            return
        if self._substeps[0] != h:
            self._substeps = (h, _substeps(h, self.vehicle))
        self.state = _rk4_step(self.model, self.state, control, h, self._substeps[1], accel)


def fly_drone(
    vehicle: Vehicle,
    flat: FlatOutputs,
    wind: Any,
    integrator: str = "rk4",
    controller: str = "dob",
) -> tuple[str, FloatArray, FloatArray, FloatArray]:
    """Fly one drone along ``flat`` (on its grid); returns status, p, v, q (n × 3/4).

    ``wind`` follows rotorpy's wind interface and is called once per step.
    """
    n = flat.t.shape[0]
    quad = Quadrotor(vehicle, flat.p[0], flat.v[0], integrator, controller)
    p = np.empty((n, 3))
    v = np.empty((n, 3))
    q = np.empty((n, 4))
    status = "complete"
    last = 0
    for i in range(n):
        state = quad.state
        p[i], v[i], q[i] = state["x"], state["v"], state["q"]
        last = i
        if quad.lost_control(flat.p[i]):
            status = f"diverged at t = {flat.t[i]:.2f} s"
            break
        if i == n - 1:
            break
        h = float(flat.t[i + 1] - flat.t[i])
        air = np.asarray(wind.update(float(flat.t[i]), state["x"]), dtype=float)
        quad.step(float(flat.t[i]), flat.at(i), air, h)
    if last < n - 1:
        good = last - 1 if last > 0 else 0
        p[last:], v[last:], q[last:] = p[good], v[good], q[good]
    return status, p, v, q


# ------------------------------------------------------------------ the plan


def _tracking(t: FloatArray, ref: FloatArray, p: FloatArray) -> tuple[FloatArray, Tracking]:
    error = np.linalg.norm(p - ref, axis=1)
    i = int(np.argmax(error))
    tracking = Tracking(
        float(error[i]),
        float(np.sqrt(np.mean(error**2))),
        float(t[i]),
        (float(ref[i, 0]), float(ref[i, 1]), float(ref[i, 2])),
        (float(p[i, 0]), float(p[i, 1]), float(p[i, 2])),
    )
    return error, tracking


def _flown_trace(plan: Plan, flights: tuple[DroneFlight, ...]) -> Any:
    """The flown states on the plan's own sample grid (what the formula is defined on)."""
    planned = plan_trace(plan)
    times = planned.t0 + planned.dt * np.arange(planned.n_samples)

    def resample(t: FloatArray, x: FloatArray) -> FloatArray:
        return np.stack([np.interp(times, t, x[:, j]) for j in range(3)], axis=1)

    positions = {f.name: resample(f.t, f.p) for f in flights}
    headings = {}
    for f in flights:
        if plan.drone(f.name).heading is None:
            continue
        w = plan.drone(f.name).waypoints
        # The camera turns with the body; the gimbal aims from the flown position.
        yaw = np.interp(times, f.t, yaw_of_quaternions(f.q))
        pitch = gimbal_pitch(
            plan.scene,
            plan.windows,
            f.name,
            positions[f.name],
            times,
            (w.start_time_s, w.end_time_s),
        )
        headings[f.name] = np.column_stack([yaw, pitch])
    return Trace(
        dt=planned.dt,
        positions=positions,
        velocities={f.name: resample(f.t, f.v) for f in flights},
        t0=planned.t0,
        headings=headings,
    )


def check_vehicle(plan: Plan, vehicle: Vehicle, wind: WindSpec, rate_hz: float) -> None:
    """Refuse the flight if a drone's limits or plan need more than the vehicle has."""
    fine = fine_samples(plan, rate_hz)
    for drone in plan.drones:
        check_limits(drone.name, drone.limits, vehicle)
        s = fine.drones[drone.name]
        check_demand(drone.name, s.t, s.v, s.a, vehicle, np.asarray(wind.mean_mps))


def _mean_altitude(plan: Plan) -> float:
    return float(np.mean([d.waypoints.positions[:, 2].mean() for d in plan.drones]))


def _fly_one(
    drone: DronePlan, t: FloatArray, vehicle: Vehicle, wind: Any, options: FlightOptions
) -> DroneFlight:
    flat = flat_outputs(drone.waypoints, t, drone.heading)
    status, p, v, q = fly_drone(vehicle, flat, wind, options.integrator, options.controller)
    error, tracking = _tracking(t, flat.p, p)
    tilt = float(np.max(_tilt_of(q)))
    return DroneFlight(drone.name, status, t, p, v, q, flat.p, error, tracking, tilt)


def fly_plan(
    plan: Plan,
    vehicle: Vehicle,
    options: FlightOptions | None = None,
    progress: Any = None,
) -> FlightResult:
    """Fly every drone of ``plan`` on ``vehicle`` and evaluate the flown robustness.

    Raises
    ------
    InfeasibleError
        A drone's limits or plan need more thrust or tilt than the vehicle delivers.
    """
    options = options or FlightOptions()
    started = time.perf_counter()
    check_vehicle(plan, vehicle, options.wind, options.rate_hz)
    t = fine_samples(plan, options.rate_hz).t
    winds = wind_models(
        options.wind, len(plan.drones), _mean_altitude(plan), 1.0 / options.rate_hz, options.seed
    )
    flights = []
    timings: dict[str, float] = {}
    for i, (drone, wind) in enumerate(zip(plan.drones, winds)):
        count = f"drone {i + 1} of {len(plan.drones)}"
        status(progress, "fly", f"{drone.name} ({count}, {t[-1]:g} s)", i / len(plan.drones))
        t0 = time.perf_counter()
        flights.append(_fly_one(drone, t, vehicle, wind, options))
        timings[f"fly_{drone.name}_s"] = time.perf_counter() - t0
        if progress is not None:
            progress(
                f"  {drone.name}: {flights[-1].status}, max error "
                f"{flights[-1].tracking.max_m:.3g} m"
            )
    finished(progress, "fly")
    timings["total_s"] = time.perf_counter() - started
    return flight_result(plan, vehicle, options, tuple(flights), timings)


def flight_result(
    plan: Plan,
    vehicle: Vehicle,
    options: FlightOptions,
    flights: tuple[DroneFlight, ...],
    timings: dict[str, float],
    planned: tuple[ClauseEvaluation, list[str]] | None = None,
) -> FlightResult:
    """Score flown drones: the plan's formula, clause by clause, planned and flown
    (``planned``: the plan's own :func:`~stlmission.report.evaluate_clauses`, when
    already known: it is the same for every flight of a plan)."""
    planned_eval, notes = planned if planned is not None else evaluate_clauses(plan)
    flown, _ = evaluate_clauses(plan, trace=_flown_trace(plan, flights))
    coverage: tuple[TaskCoverage, ...] = ()
    if plan.photos:
        started = time.perf_counter()
        coverage = plan_coverage(plan, flown_photos(plan, flights))
        timings = {**timings, "coverage_s": time.perf_counter() - started}
    clauses = tuple(
        ClauseFlight(
            f.name,
            f.kind,
            f.drone,
            p.robustness,
            f.robustness,
            f.satisfied,
            f.worst_time_s,
            bool(f.within_margin),
        )
        for p, f in zip(planned_eval.clauses, flown.clauses)
    )
    return FlightResult(
        mission=plan.scene.mission.name,
        vehicle=vehicle,
        options=options,
        threshold=plan.threshold,
        planned_robustness=planned_eval.robustness,
        flown_robustness=flown.robustness,
        clauses=clauses,
        drones=flights,
        notes=tuple(notes),
        timings=timings,
        coverage=coverage,
    )
