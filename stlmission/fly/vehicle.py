r"""Multirotor parameter sets for ``stlmission fly``, and what each can deliver.

A :class:`Vehicle` is a rotorpy parameter dictionary (``quad_params``: mass, inertia,
rotor geometry, thrust/torque/drag coefficients, motor time constant, attitude gains)
plus the one number rotorpy does not model, the largest tilt the flight controller
accepts (``max_tilt_deg``). Built-in sets:

``crazyflie``
    rotorpy's Crazyflie 2.x (30 g, thrust-to-weight ≈ 1.95). Tilt limit 20°: the
    roll/pitch limit of the Crazyflie firmware's position controller. For missions
    sized for a lab arena (``missions/mockup_2uav.yaml``).
``hummingbird``
    rotorpy's AscTec Hummingbird (0.5 kg, thrust-to-weight ≈ 10). Tilt limit 30°
    (assumed; a typical position-mode limit). A lab vehicle: it passes the checks of
    the NREL plans (26° peak tilt with drag, from its large rotor drag ``k_d``), but
    nobody inspects a 126 m rotor with it; use ``inspection`` there.
``inspection``
    A derived parameter set of an industrial inspection quadrotor of the DJI
    Matrice 300 class, for the NREL missions (``missions/nrel5mw_*.yaml``). It is *not*
    an identified model: mass 6.3 kg and wheelbase 0.895 m are the published figures of
    that class; the rest are assumptions stated next to each value below (inertia from
    a box body plus point-mass motors, thrust-to-weight 2.2, rotor drag scaled so that
    the H-force per unit thrust per unit airspeed is 0.015 s/m, below the
    Crazyflie's 0.025 and the Hummingbird's 0.045 s/m, a flat-plate frontal drag area
    of 0.2 m²), tilt limit 35°.

A YAML file can give any other set: the rotorpy keys (see
``rotorpy/vehicles/crazyflie_params.py``) plus ``name`` and ``max_tilt_deg``; rotor
positions as ``rotor_pos: {r1: [x, y, z], ...}``.

Capability
----------
A drone's limits ask, per axis, for :math:`|a_j| \le a_{max,j}`. With
:math:`a_h = \sqrt{a_{max,x}^2 + a_{max,y}^2}` the mass-specific thrust needed at the
corner of the acceleration box is :math:`f = \sqrt{a_h^2 + (g + a_{max,z})^2}` and the
tilt :math:`\theta = \operatorname{atan}(a_h / (g - a_{max,z}))` (braking a descent
while accelerating sideways). :func:`check_limits` refuses a drone when
:math:`f > (1 - r) T_{max}/m` (``r`` = :data:`THRUST_RESERVE`, the share of thrust kept
for the tracking controller) or :math:`\theta > \theta_{max}`. :func:`check_demand`
does the same along the plan's own reference, adding the drag the vehicle meets at
its airspeed :math:`u = v_{ref} - w_{mean}`: per unit mass
:math:`-(n k_d \omega_h + c_{D,j} |u|)\,u_j / m` on axis :math:`j` (rotor
"H-force" at hover rotor speed :math:`\omega_h` plus parasitic drag, body axes taken
level).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from stlmission.kernel.artefacts.codec import JsonWritten, meta
from stlmission.kernel.errors import InfeasibleError, InputError
from stlmission.maths.dynamics import Limits
from stlmission.model.mission import FLIGHT_VEHICLES

GRAVITY_MPS2 = 9.81
#: Share of the maximum thrust kept free for the tracking controller's feedback.
THRUST_RESERVE = 0.2
BUILTIN_VEHICLES = FLIGHT_VEHICLES
_REQUIRED_KEYS = (
    "mass",
    "Ixx",
    "Iyy",
    "Izz",
    "num_rotors",
    "rotor_pos",
    "rotor_directions",
    "k_eta",
    "k_m",
    "tau_m",
    "rotor_speed_min",
    "rotor_speed_max",
)
_OPTIONAL_ZERO = ("Ixy", "Iyz", "Ixz", "c_Dx", "c_Dy", "c_Dz", "k_d", "k_z", "k_h", "k_flap")


def _inspection_params() -> dict[str, Any]:
    """The derived inspection-class quadrotor (see the module docstring)."""
    mass = 6.3  # kg, DJI Matrice 300 RTK class with battery, no payload (published)
    arm = 0.895 / 2.0  # m, half the published 895 mm wheelbase
    motor_mass = 0.3  # kg per motor + propeller (assumed)
    body = mass - 4 * motor_mass  # a 0.4 x 0.4 x 0.2 m box (assumed)
    offset = arm / math.sqrt(2.0)
    ixx = 4 * motor_mass * offset**2 + body * (0.4**2 + 0.2**2) / 12.0
    izz = 4 * motor_mass * arm**2 + body * (0.4**2 + 0.4**2) / 12.0
    max_rotor_speed = 628.0  # rad/s, 6000 rpm (assumed for 21-inch propellers)
    k_eta = 2.2 * mass * GRAVITY_MPS2 / 4.0 / max_rotor_speed**2  # thrust-to-weight 2.2
    hover_speed = math.sqrt(mass * GRAVITY_MPS2 / 4.0 / k_eta)
    k_d = 0.015 * (mass * GRAVITY_MPS2 / 4.0) / hover_speed  # H-force 0.015 s/m of thrust
    return {
        "mass": mass,
        "Ixx": ixx,
        "Iyy": ixx,
        "Izz": izz,
        "Ixy": 0.0,
        "Iyz": 0.0,
        "Ixz": 0.0,
        "num_rotors": 4,
        "rotor_pos": {
            "r1": offset * np.array([1.0, 1.0, 0.0]),
            "r2": offset * np.array([1.0, -1.0, 0.0]),
            "r3": offset * np.array([-1.0, -1.0, 0.0]),
            "r4": offset * np.array([-1.0, 1.0, 0.0]),
        },
        "rotor_directions": np.array([1, -1, 1, -1]),
        "rI": np.zeros(3),
        "c_Dx": 0.12,  # N/(m/s)^2: 0.5 * 1.225 kg/m^3 * Cd 1.0 * 0.2 m^2 (assumed)
        "c_Dy": 0.12,
        "c_Dz": 0.25,  # top area ~0.4 m^2 (assumed)
        "k_eta": k_eta,
        "k_m": 0.016 * k_eta,  # torque/thrust ratio 0.016 m (assumed, large props)
        "k_d": k_d,
        "k_z": k_d,
        "k_h": 0.0,
        "k_flap": 0.0,
        "tau_m": 0.04,  # s, motor time constant (assumed; Crazyflie 0.072, Hummingbird 0.005)
        "rotor_speed_min": 0.0,
        "rotor_speed_max": max_rotor_speed,
        "motor_noise_std": 0.0,
        "kp_att": 310.0,  # attitude gains of rotorpy's Crazyflie set (similar motor lag)
        "kd_att": 57.0,
    }


@dataclass(frozen=True, eq=False)
class Vehicle(JsonWritten):
    """A multirotor model: rotorpy ``quad_params`` plus the tilt limit.

    ``source`` says where the numbers come from (a built-in name or a file). flight.json
    records a summary (written by the artefact codec): the name, source, tilt limit and
    the derived mass, thrust and motor time constant, not the parameters.
    """

    name: str
    params: dict[str, Any] = field(metadata=meta(skip=True))
    max_tilt_deg: float
    source: str

    #: The summary's derived values, written after the fields.
    __json_derived__ = ("mass_kg", "max_thrust_n", "thrust_to_weight", "motor_time_constant_s")

    def __post_init__(self) -> None:
        if not 0.0 < self.max_tilt_deg < 90.0:
            raise ValueError("Expected 0 < max_tilt_deg < 90.")
        missing = [k for k in _REQUIRED_KEYS if k not in self.params]
        if missing:
            raise ValueError(f"Expected vehicle parameters {', '.join(missing)}.")
        if not (self.params["mass"] > 0 and self.params["k_eta"] > 0):
            raise ValueError("Expected mass > 0 and k_eta > 0.")
        if not self.params["rotor_speed_max"] > self.params["rotor_speed_min"] >= 0:
            raise ValueError("Expected rotor_speed_max > rotor_speed_min >= 0.")
        if not self.params["tau_m"] > 0:
            raise ValueError("Expected tau_m > 0.")
        if self.params["num_rotors"] != 4 or len(self.params["rotor_pos"]) != 4:
            raise ValueError("Expected a quadrotor: num_rotors 4, four rotor_pos entries.")

    @property
    def mass_kg(self) -> float:
        return float(self.params["mass"])

    @property
    def max_thrust_n(self) -> float:
        p = self.params
        return float(p["num_rotors"] * p["k_eta"] * p["rotor_speed_max"] ** 2)

    @property
    def thrust_to_weight(self) -> float:
        return self.max_thrust_n / (self.mass_kg * GRAVITY_MPS2)

    @property
    def hover_rotor_speed(self) -> float:
        p = self.params
        return math.sqrt(self.mass_kg * GRAVITY_MPS2 / (p["num_rotors"] * p["k_eta"]))

    @functools.cached_property
    def _drag_coefficients(self) -> tuple[float, np.ndarray]:
        """Rotor H-force per unit airspeed at hover rotor speed, and c_D per axis."""
        p = self.params
        rotor = p["num_rotors"] * p.get("k_d", 0.0) * self.hover_rotor_speed
        return rotor, np.array([p.get("c_Dx", 0.0), p.get("c_Dy", 0.0), p.get("c_Dz", 0.0)])

    def drag_accel(self, airspeed: np.ndarray, axis: int = 1) -> np.ndarray:
        """Drag acceleration (m/s²) of the level vehicle at ``airspeed`` rows (m/s), or
        columns (3, B) with ``axis=0``.

        Rotor H-force at hover rotor speed plus parasitic drag with the body axes
        taken level (x, y, z coefficients per world axis); it opposes the airspeed.
        """
        rotor, parasitic = self._drag_coefficients
        u = np.asarray(airspeed, dtype=float)
        if axis == 1:
            u = np.atleast_2d(u)
            parasitic = parasitic[None, :]
        else:
            parasitic = parasitic[:, None]
        speed = np.sqrt(np.add.reduce(u * u, axis=axis, keepdims=True))
        out: np.ndarray = -(rotor + parasitic * speed) * u / self.mass_kg
        return out

    @property
    def motor_time_constant_s(self) -> float:
        """The motors' first-order lag τ_m (s)."""
        return float(self.params["tau_m"])


def builtin_vehicle(name: str) -> Vehicle:
    """One of :data:`BUILTIN_VEHICLES` (rotorpy imported here, for its parameter files)."""
    if name == "crazyflie":
        from rotorpy.vehicles.crazyflie_params import quad_params as cf

        return Vehicle("crazyflie", dict(cf), 20.0, "rotorpy.vehicles.crazyflie_params")
    if name == "hummingbird":
        from rotorpy.vehicles.hummingbird_params import quad_params as hb

        return Vehicle("hummingbird", dict(hb), 30.0, "rotorpy.vehicles.hummingbird_params")
    if name == "inspection":
        return Vehicle("inspection", _inspection_params(), 35.0, "stlmission.fly.vehicle")
    raise InputError(
        f"vehicle: unknown vehicle {name!r}; expected one of {', '.join(BUILTIN_VEHICLES)} "
        "or a parameter YAML file"
    )


def load_vehicle(spec: str) -> Vehicle:
    """A built-in vehicle by name, or a parameter set from a YAML file ``spec``."""
    if spec in BUILTIN_VEHICLES or not spec.lower().endswith((".yaml", ".yml")):
        return builtin_vehicle(spec)
    import yaml

    path = Path(spec)
    try:
        data = yaml.safe_load(path.read_text())
    except OSError as exc:
        raise InputError(f"{spec}: cannot read the vehicle file: {exc.strerror}") from None
    except yaml.YAMLError as exc:
        raise InputError(f"{spec}: not valid YAML: {exc}") from None
    if not isinstance(data, dict):
        raise InputError(f"{spec}: expected a mapping of vehicle parameters")
    params = dict(data)
    name = str(params.pop("name", path.stem))
    tilt = params.pop("max_tilt_deg", None)
    if not isinstance(tilt, int | float):
        raise InputError(f"{spec}: max_tilt_deg: expected a number of degrees")
    for key in _OPTIONAL_ZERO:
        params.setdefault(key, 0.0)
    try:
        params["rotor_pos"] = {
            str(k): np.asarray(v, dtype=float).reshape(3) for k, v in params["rotor_pos"].items()
        }
        params["rotor_directions"] = np.asarray(params["rotor_directions"], dtype=float)
        params.setdefault("rI", np.zeros(3))
        return Vehicle(name, params, float(tilt), str(path))
    except (KeyError, AttributeError, TypeError, ValueError) as exc:
        raise InputError(f"{spec}: not a usable vehicle: {exc}") from None


def _tilt_deg(force: np.ndarray) -> np.ndarray:
    """Angle between each specific-force row and the vertical, degrees."""
    horizontal = np.linalg.norm(force[:, :2], axis=1)
    return np.degrees(np.arctan2(horizontal, force[:, 2]))


def check_limits(drone: str, limits: Limits, vehicle: Vehicle) -> None:
    """Refuse a drone whose acceleration limits the vehicle cannot deliver.

    Raises
    ------
    InfeasibleError
        The thrust or the tilt needed at the corner of the acceleration box exceeds the
        vehicle's (the message names the drone, the need and the vehicle's figure).
    """
    ax, ay, az = limits.max_acceleration_mps2
    a_h = math.hypot(ax, ay)
    available = (1.0 - THRUST_RESERVE) * vehicle.max_thrust_n / vehicle.mass_kg
    needed = math.hypot(a_h, GRAVITY_MPS2 + az)
    if needed > available:
        raise InfeasibleError(
            f"drone {drone}: its acceleration limits need {needed / GRAVITY_MPS2:.2f} g of "
            f"thrust, the {vehicle.name} delivers {vehicle.thrust_to_weight:.2f} g "
            f"({100 * THRUST_RESERVE:.0f} % kept for control); use a stronger vehicle or "
            "lower the drone's limits"
        )
    if az >= GRAVITY_MPS2:
        raise InfeasibleError(f"drone {drone}: max z acceleration {az:g} m/s² exceeds gravity")
    tilt = math.degrees(math.atan2(a_h, GRAVITY_MPS2 - az))
    if tilt > vehicle.max_tilt_deg:
        raise InfeasibleError(
            f"drone {drone}: its acceleration limits need {tilt:.1f}° of tilt, the "
            f"{vehicle.name} allows {vehicle.max_tilt_deg:g}°; lower the drone's limits"
        )


def check_demand(
    drone: str,
    times: np.ndarray,
    velocity: np.ndarray,
    acceleration: np.ndarray,
    vehicle: Vehicle,
    mean_wind_mps: np.ndarray,
) -> None:
    """Refuse a drone whose reference needs more tilt or thrust than the vehicle has,
    counting drag at its airspeed in the mean wind (see the module docstring)."""
    airspeed = velocity - np.asarray(mean_wind_mps, dtype=float)[None, :]
    # The thrust must give the reference acceleration, hold gravity and cancel the drag.
    force = acceleration - vehicle.drag_accel(airspeed)
    force[:, 2] += GRAVITY_MPS2
    tilt = _tilt_deg(force)
    worst = int(np.argmax(tilt))
    if tilt[worst] > vehicle.max_tilt_deg:
        raise InfeasibleError(
            f"drone {drone}: its plan needs {tilt[worst]:.1f}° of tilt at t = "
            f"{times[worst]:.2f} s (speed {np.linalg.norm(velocity[worst]):.2f} m/s, drag "
            f"included), the {vehicle.name} allows {vehicle.max_tilt_deg:g}°"
        )
    thrust = np.linalg.norm(force, axis=1)
    worst = int(np.argmax(thrust))
    available = (1.0 - THRUST_RESERVE) * vehicle.max_thrust_n / vehicle.mass_kg
    if thrust[worst] > available:
        raise InfeasibleError(
            f"drone {drone}: its plan needs {thrust[worst] / GRAVITY_MPS2:.2f} g of thrust "
            f"at t = {times[worst]:.2f} s (drag included), the {vehicle.name} delivers "
            f"{vehicle.thrust_to_weight:.2f} g ({100 * THRUST_RESERVE:.0f} % kept for control)"
        )
