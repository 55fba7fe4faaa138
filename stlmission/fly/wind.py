r"""Wind for ``stlmission fly``: ``none``, ``constant:VX,VY,VZ`` or ``dryden:MEAN,INTENSITY``.

The wind is an air velocity (m/s, world frame) that rotorpy's vehicle turns into body
and rotor drag through its airspeed. Wind objects follow rotorpy's wind interface
(``update(t, position) -> (3,)``).

Dryden gusts
------------
``dryden:MEAN,INTENSITY[,HEADING_DEG]``: a mean wind of ``MEAN`` m/s blowing towards
``HEADING_DEG`` (degrees from +x towards +y, default 0) plus turbulence with the
Dryden longitudinal spectrum on each axis,
:math:`\Phi(\omega) = \sigma^2 \frac{2L}{\pi V} \frac{1}{1 + (L\omega/V)^2}`, which is
an Ornstein–Uhlenbeck process of standard deviation :math:`\sigma` and correlation
time :math:`L/V`, sampled exactly on the simulation grid:
:math:`g_{k+1} = \phi g_k + \sigma\sqrt{1-\phi^2}\,\xi_k`, :math:`\phi = e^{-hV/L}`,
started in its stationary distribution. Scales and intensities follow the
MIL-F-8785C low-altitude model at the altitude :math:`h` of the flight (ft inside the
formulae): :math:`L_z = h`, :math:`L_x = L_y = h / (0.177 + 0.000823 h)^{1.2}`,
:math:`\sigma_x = \sigma_y =` ``INTENSITY``, :math:`\sigma_z = \sigma_x (0.177 +
0.000823 h)^{0.4}`; :math:`V = \max(\text{MEAN}, 1)` m/s (frozen turbulence carried by
the mean wind). The lateral and vertical Dryden components have a second-order
spectrum; using the first-order (longitudinal) form on every axis is a simplification.

rotorpy's own ``DrydenGust`` is not used: it needs torch, draws from numpy's global
random state, and its noise variance depends on the step. Each drone gets its own
independent gust stream (``numpy.random.SeedSequence(seed).spawn``, PCG64), so a flight
is reproducible from its seed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from stlmission.kernel._types import FloatArray
from stlmission.kernel.artefacts.codec import JsonCodec
from stlmission.kernel.errors import InputError

WIND_KINDS = ("none", "constant", "dryden")
_FT_PER_M = 3.281


@dataclass(frozen=True)
class WindSpec(JsonCodec):
    """A parsed ``--wind``: kind, mean air velocity (m/s) and horizontal gust σ (m/s).

    Written (by the artefact codec) with its ``--wind`` text as ``spec``.
    """

    kind: str
    mean_mps: tuple[float, float, float] = (0.0, 0.0, 0.0)
    intensity_mps: float = 0.0

    #: Written after the fields, ignored on reading.
    __json_derived__ = ("spec",)

    def __post_init__(self) -> None:
        if self.kind not in WIND_KINDS:
            raise ValueError(f"Expected kind in {WIND_KINDS}.")
        if not self.intensity_mps >= 0:
            raise ValueError("Expected intensity_mps >= 0.")
        if not all(math.isfinite(v) for v in self.mean_mps):
            raise ValueError("Expected a finite mean wind.")

    @property
    def mean_speed_mps(self) -> float:
        return float(np.linalg.norm(self.mean_mps))

    def text(self) -> str:
        """The spec back as ``--wind`` text."""
        if self.kind == "none":
            return "none"
        if self.kind == "constant":
            return "constant:" + ",".join(f"{v:g}" for v in self.mean_mps)
        heading = math.degrees(math.atan2(self.mean_mps[1], self.mean_mps[0]))
        return f"dryden:{self.mean_speed_mps:g},{self.intensity_mps:g},{heading:g}"

    @property
    def spec(self) -> str:
        """The ``--wind`` text (:meth:`text`)."""
        return self.text()


def parse_wind(text: str) -> WindSpec:
    """Parse ``--wind`` text (see the module docstring).

    Raises
    ------
    InputError
        Unknown kind, wrong number of values, a value that is not a number, a negative
        intensity or mean speed.
    """
    kind, _, rest = text.strip().partition(":")
    kind = kind.lower()
    expected = "none, constant:VX,VY,VZ or dryden:MEAN,INTENSITY[,HEADING_DEG]"
    if kind == "none" and not rest:
        return WindSpec("none")
    if kind not in ("constant", "dryden"):
        raise InputError(f"--wind: expected {expected}, got {text!r}")
    try:
        values = [float(v) for v in rest.split(",")]
    except ValueError:
        raise InputError(f"--wind: expected numbers in {text!r} ({expected})") from None
    if not all(math.isfinite(v) for v in values):
        raise InputError(f"--wind: expected finite numbers, got {text!r}")
    if kind == "constant":
        if len(values) != 3:
            raise InputError(f"--wind: constant needs VX,VY,VZ (3 numbers), got {text!r}")
        return WindSpec("constant", (values[0], values[1], values[2]))
    if len(values) not in (2, 3):
        raise InputError(f"--wind: dryden needs MEAN,INTENSITY[,HEADING_DEG], got {text!r}")
    mean, intensity = values[0], values[1]
    if mean < 0 or intensity < 0:
        raise InputError(f"--wind: dryden MEAN and INTENSITY must be >= 0, got {text!r}")
    heading = math.radians(values[2]) if len(values) == 3 else 0.0
    direction = (mean * math.cos(heading), mean * math.sin(heading), 0.0)
    return WindSpec("dryden", direction, intensity)


class ConstantAir:
    """A wind that does not change (rotorpy wind interface)."""

    def __init__(self, velocity_mps: FloatArray) -> None:
        self.velocity = np.asarray(velocity_mps, dtype=float).copy()

    def update(self, t: float, position: FloatArray) -> FloatArray:
        return self.velocity.copy()

    def series(self, steps: int) -> FloatArray:
        """The next ``steps`` values of :meth:`update`, (steps, 3)."""
        return np.tile(self.velocity, (steps, 1))


class DrydenAir:
    """Mean wind plus exact first-order Dryden gusts on a fixed step (rotorpy interface).

    ``update`` advances the gust by one step ``step_s`` per call (the simulation calls
    it once per step, like rotorpy's ``DrydenGust``).
    """

    def __init__(
        self,
        spec: WindSpec,
        altitude_m: float,
        step_s: float,
        rng: np.random.Generator,
    ) -> None:
        h_ft = max(altitude_m, 1.0) * _FT_PER_M
        ratio = 0.177 + 0.000823 * h_ft
        lz = h_ft / _FT_PER_M
        lxy = h_ft / ratio**1.2 / _FT_PER_M
        sigma_xy = spec.intensity_mps
        self.sigma = np.array([sigma_xy, sigma_xy, sigma_xy * ratio**0.4])
        airspeed = max(spec.mean_speed_mps, 1.0)
        self.phi = np.exp(-step_s * airspeed / np.array([lxy, lxy, lz]))
        self.mean = np.asarray(spec.mean_mps, dtype=float)
        self.rng = rng
        self.gust = self.sigma * rng.standard_normal(3)

    def update(self, t: float, position: FloatArray) -> FloatArray:
        out = self.mean + self.gust
        noise = self.rng.standard_normal(3)
        self.gust = self.phi * self.gust + self.sigma * np.sqrt(1.0 - self.phi**2) * noise
        return out

    def series(self, steps: int) -> FloatArray:
        """The next ``steps`` values of :meth:`update` at once, (steps, 3).

        The same draws (a PCG64 stream gives the same normals in one call as in many)
        through the same recursion, run as a linear filter: equal to ``steps`` calls of
        :meth:`update` to rounding.
        """
        from scipy.signal import lfilter

        noise = self.rng.standard_normal((steps, 3))
        scale = self.sigma * np.sqrt(1.0 - self.phi**2)
        gust = np.empty((steps, 3))
        for j in range(3):
            # g_k = phi g_{k-1} + scale n_{k-1}, g_0 = the current gust.
            drive = np.concatenate([[self.gust[j]], scale[j] * noise[:-1, j]])
            gust[:, j] = lfilter([1.0], [1.0, -self.phi[j]], drive)
        self.gust = self.phi * gust[-1] + scale * noise[-1]
        return np.asarray(self.mean + gust, dtype=float)


def wind_models(
    spec: WindSpec, drones: int, altitude_m: float, step_s: float, seed: int
) -> list[ConstantAir | DrydenAir]:
    """One wind object per drone, independent gust streams from ``seed``."""
    if spec.kind != "dryden":
        return [ConstantAir(np.asarray(spec.mean_mps)) for _ in range(drones)]
    streams = np.random.SeedSequence(seed).spawn(drones)
    return [
        DrydenAir(spec, altitude_m, step_s, np.random.Generator(np.random.PCG64(s)))
        for s in streams
    ]
