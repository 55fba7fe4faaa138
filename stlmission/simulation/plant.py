r"""What flies the drones in ``simulate``: the plant, stepped once per simulation step.

The closed loop (:mod:`stlmission.simulation.closed_loop`) decides, at every step
:math:`[t, t + h)`, what each flying drone tracks — its current plan, a hold at the
position where a delay caught it, or a braking reference — as a :class:`Guide`, draws
the scenario's disturbance acceleration (mean wind plus the seeded gust, m/s²), and
asks the plant to advance the drones' flown positions and velocities by :math:`h`.
The monitor, the triggers and the replans only ever see those flown states.

``point-mass`` (:class:`PointMassPlant`, the default)
    The saturated PD loop with feed-forward of the package docs
    (:mod:`stlmission.simulation`), integrated exactly as before the plant interface
    existed: same arithmetic, same ``simulation.json`` numbers.
``rotorpy`` (:class:`RotorpyPlant`, ``--plant rotorpy``)
    Every drone is rotorpy's quadrotor (rigid body, rotor thrust and drag, parasitic
    drag, motor lag) under the flight controller (``--controller``, default ``dob``:
    :mod:`stlmission.fly.control`; ``se3``: rotorpy's stock SE(3)) tracking the guide's flat
    outputs (:mod:`stlmission.fly.flat`: analytic up to snap for a plan; at rest for a
    hold; constant deceleration, zero jerk and snap, for a brake), with the very step
    ``stlmission fly`` uses (:class:`stlmission.fly.flight.Quadrotor`). The controller
    runs at ``rate_hz``: each simulation step is split into
    :math:`n = \lceil h \cdot \text{rate\_hz} \rceil` control steps of :math:`h/n`.
    The air moves with ``--wind`` (:mod:`stlmission.fly.wind`, one seeded gust stream
    per drone, acting through the airspeed and drag); the scenario's disturbance
    acceleration of the step is added to the vehicle's acceleration on top (so a
    scenario's ``gust`` events act on this plant too). Each drone starts on its first
    reference state, level, rotors at hover speed, and keeps its attitude and rotor
    speeds across replans. A drone whose state stops being finite or ends further than
    :data:`stlmission.fly.flight.DIVERGED_M` from its guide is out of control: the
    simulation treats it as lost from then on (a ``diverged`` warning, and the replan a
    loss triggers).

The monitor predicts a drone's future with the error dynamics
:math:`\ddot e + k_d \dot e + k_p e = 0` (:attr:`Plant.tracking`): the scenario's
``tracking`` gains for the point mass; for rotorpy, the controller's own horizontal
position gains (SE(3): :math:`k_p = 6.5`, :math:`k_d = 4`; ``dob``: its vehicle set's,
:func:`stlmission.fly.control.gains_for`) on every axis, a slower model than the
vertical loop, so a prediction that errs on the cautious side.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from stlmission.fly import require_rotorpy
from stlmission.fly.control import check_controller
from stlmission.fly.flat import FlatOutputs, flat_outputs
from stlmission.fly.flight import Quadrotor, _mean_altitude, check_vehicle
from stlmission.fly.vehicle import Vehicle, load_vehicle
from stlmission.fly.wind import WindSpec, parse_wind, wind_models
from stlmission.kernel._types import FloatArray
from stlmission.kernel.errors import InputError
from stlmission.maths.braking import BrakeReference
from stlmission.maths.dynamics import Waypoints
from stlmission.model.plan import Plan
from stlmission.simulation.scenario import Tracking

PLANTS = ("point-mass", "rotorpy")


# ------------------------------------------------------------------ what is tracked


@dataclass(frozen=True, eq=False)
class Guide:
    """What one drone tracks during one step from ``t``.

    ``p``, ``v`` are the reference at ``t`` and ``a`` its acceleration at the middle of
    the step (what the point mass integrates); ``flat(times)`` gives the flat outputs at
    any times inside the step (what the SE(3) controller tracks).
    """

    p: FloatArray
    v: FloatArray
    a: FloatArray
    flat: Callable[[FloatArray], FlatOutputs]


def plan_flat(waypoints: Waypoints) -> Callable[[FloatArray], FlatOutputs]:
    """The primitive's analytic flat outputs (:func:`stlmission.fly.flat.flat_outputs`)."""
    return lambda times: flat_outputs(waypoints, times)


def hold_flat(position: FloatArray) -> Callable[[FloatArray], FlatOutputs]:
    """At rest at ``position``."""

    def flat(times: FloatArray) -> FlatOutputs:
        n = times.shape[0]
        zeros = np.zeros((n, 3))
        p = np.tile(np.asarray(position, dtype=float), (n, 1))
        return FlatOutputs(times, p, zeros, zeros, zeros, zeros, np.zeros(n))

    return flat


def brake_flat(brake: BrakeReference) -> Callable[[FloatArray], FlatOutputs]:
    """Braking at constant deceleration per axis: jerk and snap zero between its kinks."""

    def flat(times: FloatArray) -> FlatOutputs:
        p, v, a = brake.at(times)
        zeros = np.zeros_like(p)
        return FlatOutputs(times, p, v, a, zeros, zeros, np.zeros(times.shape[0]))

    return flat


# ------------------------------------------------------------------ the interface


class Plant(Protocol):
    """Advances the flown states of the flying drones by one simulation step."""

    @property
    def tracking(self) -> Tracking:
        """Gains of the error model the monitor predicts with."""

    def advance(
        self,
        t: float,
        guides: dict[int, Guide],
        p: FloatArray,
        v: FloatArray,
        mean: FloatArray,
        gust: FloatArray,
    ) -> list[int]:
        """Step drones ``guides`` (by index) in place in ``p``, ``v`` (D × 3) from ``t``
        under the disturbance acceleration ``mean + gust[i]``; return the drones that
        lost control during the step."""

    def to_dict(self) -> dict[str, Any]:
        """What ``simulation.json`` records under ``plant``."""


class PointMassPlant:
    """The saturated PD loop with feed-forward (see the package docs)."""

    def __init__(self, tracking: Tracking, max_accel: FloatArray, step_s: float) -> None:
        self._tracking = tracking
        self.amax = max_accel
        self.h = step_s

    @property
    def tracking(self) -> Tracking:
        return self._tracking

    def advance(
        self,
        t: float,
        guides: dict[int, Guide],
        p: FloatArray,
        v: FloatArray,
        mean: FloatArray,
        gust: FloatArray,
    ) -> list[int]:
        kp, kd, h = self._tracking.kp, self._tracking.kd, self.h
        for i, g in guides.items():
            u = g.a + kp * (g.p - p[i]) + kd * (g.v - v[i])
            acc = np.clip(u, -self.amax[i], self.amax[i]) + mean + gust[i]
            p[i] = p[i] + h * v[i] + 0.5 * h**2 * acc
            v[i] = v[i] + h * acc
        return []

    def to_dict(self) -> dict[str, Any]:
        return {"model": "point-mass", "tracking": self._tracking.to_dict()}


# ------------------------------------------------------------------ rotorpy


@dataclass(frozen=True, eq=False)
class RotorpyOptions:
    """``--plant rotorpy``: the vehicle, the air's wind and the controller's rate."""

    vehicle: Vehicle
    wind: WindSpec
    rate_hz: float = 100.0
    controller: str = "dob"


@dataclass
class _Errors:
    """Running tracking error |p − p_guide| of one drone, at every control step."""

    max_m: float = 0.0
    max_time_s: float = 0.0
    sum_sq: float = 0.0
    count: int = 0
    diverged_at_s: float | None = None

    def add(self, t: float, error: float) -> None:
        if error > self.max_m:
            self.max_m, self.max_time_s = error, t
        self.sum_sq += error * error
        self.count += 1


@dataclass(eq=False)
class RotorpyPlant:
    """rotorpy's quadrotors under the SE(3) controller (see the module docs)."""

    options: RotorpyOptions
    names: list[str]
    step_s: float
    seed: int
    quads: list[Any]
    winds: list[Any]
    errors: list[_Errors] = field(default_factory=list)

    @classmethod
    def start(
        cls,
        options: RotorpyOptions,
        plan: Plan,
        positions: FloatArray,
        velocities: FloatArray,
        step_s: float,
        seed: int,
    ) -> RotorpyPlant:
        """Check the vehicle can fly ``plan`` and put one quadrotor on each start state.

        Raises
        ------
        InfeasibleError
            A drone's limits or plan need more thrust or tilt than the vehicle delivers.
        """
        check_vehicle(plan, options.vehicle, options.wind, options.rate_hz)
        names = [d.name for d in plan.drones]
        n = cls.control_steps(step_s, options.rate_hz)
        winds = wind_models(options.wind, len(names), _mean_altitude(plan), step_s / n, seed)
        quads = [
            Quadrotor(options.vehicle, positions[i], velocities[i], controller=options.controller)
            for i in range(len(names))
        ]
        return cls(options, names, step_s, seed, quads, winds, [_Errors() for _ in names])

    @staticmethod
    def control_steps(step_s: float, rate_hz: float) -> int:
        """Control steps in one simulation step: ``ceil(step_s * rate_hz)``."""
        return max(1, math.ceil(step_s * rate_hz - 1e-9))

    @property
    def tracking(self) -> Tracking:
        kp, kd = self.quads[0].position_gains
        omega = math.sqrt(float(kp[0]))
        return Tracking(omega, float(kd[0]) / (2.0 * omega))

    def advance(
        self,
        t: float,
        guides: dict[int, Guide],
        p: FloatArray,
        v: FloatArray,
        mean: FloatArray,
        gust: FloatArray,
    ) -> list[int]:
        n = self.control_steps(self.step_s, self.options.rate_hz)
        hc = self.step_s / n
        times: FloatArray = t + hc * np.arange(n, dtype=float)
        lost = []
        for i, guide in guides.items():
            quad, errors = self.quads[i], self.errors[i]
            flat = guide.flat(times)
            accel = np.asarray(mean + gust[i], dtype=float)
            for j in range(n):
                x = quad.state["x"]
                errors.add(float(times[j]), float(np.linalg.norm(x - flat.p[j])))
                if quad.lost_control(flat.p[j]):
                    errors.diverged_at_s = float(times[j])
                    lost.append(i)
                    break
                air = self.winds[i].update(float(times[j]), x)
                quad.step(float(times[j]), flat.at(j), air, hc, accel)
            else:
                if quad.lost_control(guide.flat(np.array([t + self.step_s])).p[0]):
                    errors.diverged_at_s = t + self.step_s
                    lost.append(i)
                    continue
                p[i], v[i] = quad.state["x"], quad.state["v"]
        return lost

    @property
    def max_tracking_error_m(self) -> float:
        return max(e.max_m for e in self.errors)

    def to_dict(self) -> dict[str, Any]:
        n = self.control_steps(self.step_s, self.options.rate_hz)
        return {
            "model": "rotorpy",
            "vehicle": self.options.vehicle.to_dict(),
            "wind": self.options.wind.to_dict(),
            "seed": self.seed,
            "rate_hz": self.options.rate_hz,
            "control_step_s": self.step_s / n,
            "controller": self.options.controller,
            "tracking": self.tracking.to_dict(),
            "tracking_error": [
                {
                    "drone": name,
                    "max_m": e.max_m,
                    "max_time_s": e.max_time_s,
                    "rms_m": math.sqrt(e.sum_sq / e.count) if e.count else 0.0,
                    "diverged_at_s": e.diverged_at_s,
                }
                for name, e in zip(self.names, self.errors)
            ],
        }


# ------------------------------------------------------------------ choosing one


def rotorpy_options(
    vehicle: str, wind: str, rate_hz: float, controller: str = "dob"
) -> RotorpyOptions:
    """``--plant rotorpy``'s options from the command line's text.

    Raises
    ------
    InputError
        rotorpy is not installed (with the install hint), an unknown vehicle or file,
        bad ``--wind`` text, a rate outside [10, 2000] Hz, an unknown ``--controller``.
    """
    require_rotorpy()

    check_controller(controller)

    if not (math.isfinite(rate_hz) and 10.0 <= rate_hz <= 2000.0):
        raise InputError(f"--rate-hz: expected a rate in [10, 2000] Hz, got {rate_hz:g}")
    return RotorpyOptions(load_vehicle(vehicle), parse_wind(wind), rate_hz, controller)


def plant_options(
    plant: str,
    vehicle: str | None,
    wind: str | None,
    rate_hz: float | None,
    controller: str | None = None,
) -> RotorpyOptions | None:
    """``simulate``'s ``--plant`` and its options: ``None`` for the point mass.

    Raises
    ------
    InputError
        An unknown plant; ``--vehicle``, ``--wind`` or ``--rate-hz`` with the point mass
        (they have no meaning there); see :func:`rotorpy_options`.
    """
    if plant not in PLANTS:
        raise InputError(f"--plant: expected one of {', '.join(PLANTS)}, got {plant!r}")
    if plant == "point-mass":
        given = [
            name
            for name, value in (
                ("--vehicle", vehicle),
                ("--wind", wind),
                ("--rate-hz", rate_hz),
                ("--controller", controller),
            )
            if value is not None
        ]
        if given:
            raise InputError(f"{', '.join(given)}: only with --plant rotorpy")
        return None
    return rotorpy_options(
        vehicle or "crazyflie",
        wind or "none",
        100.0 if rate_hz is None else rate_hz,
        controller or "dob",
    )
