"""Sampled multi-drone traces that exact robustness is evaluated on."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType

import numpy as np
from numpy.typing import ArrayLike

from stlmission.kernel._types import FloatArray
from stlmission.kernel.errors import SpecError


def _as_states(name: str, what: str, value: ArrayLike, width: int = 3) -> FloatArray:
    try:
        array = np.array(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise SpecError(f"{what} of drone '{name}' must be a numeric array") from None
    if array.ndim != 2 or array.shape[1] != width:
        raise SpecError(f"{what} of drone '{name}' must have shape (n, {width}), got {array.shape}")
    if not np.isfinite(array).all():
        raise SpecError(f"{what} of drone '{name}' contain non-finite values")
    array.setflags(write=False)
    return array


@dataclass(frozen=True, eq=False)
class Trace:
    """Positions (m) and velocities (m/s) of named drones, sampled every ``dt`` seconds.

    Parameters
    ----------
    dt : float
        Sample period in seconds (> 0).
    positions : mapping drone name -> array (n, 3)
    velocities : mapping drone name -> array (n, 3), optional
        Needed only by predicates on velocity (``vx``..``vz``, ``speed``).
    t0 : float
        Time of the first sample in seconds.
    headings : mapping drone name -> array (n, 2), optional
        Camera yaw ψ and gimbal pitch θ (rad) of each sample; needed only by ``aim``.

    Sample i is at time ``t0 + i·dt``; all drones share the same n >= 1 samples. Arrays
    are copied to read-only float64.
    """

    dt: float
    positions: Mapping[str, FloatArray]
    velocities: Mapping[str, FloatArray] = field(default_factory=dict)
    t0: float = 0.0
    headings: Mapping[str, FloatArray] = field(default_factory=dict)

    def __post_init__(self) -> None:
        dt = float(self.dt)
        if not math.isfinite(dt) or dt <= 0:
            raise SpecError(f"trace sample period must be > 0 and finite, got {self.dt}")
        t0 = float(self.t0)
        if not math.isfinite(t0):
            raise SpecError(f"trace start time must be finite, got {self.t0}")
        positions = {k: _as_states(k, "positions", v) for k, v in dict(self.positions).items()}
        velocities = {k: _as_states(k, "velocities", v) for k, v in dict(self.velocities).items()}
        headings = {k: _as_states(k, "headings", v, 2) for k, v in dict(self.headings).items()}
        if not positions:
            raise SpecError("trace has no drones")
        lengths = {a.shape[0] for a in positions.values()} | {
            a.shape[0] for a in (*velocities.values(), *headings.values())
        }
        if len(lengths) != 1:
            raise SpecError(f"trace drones have different sample counts {sorted(lengths)}")
        if lengths == {0}:
            raise SpecError("trace has no samples")
        unknown = sorted((set(velocities) | set(headings)) - set(positions))
        if unknown:
            raise SpecError(
                f"trace has velocities or headings but no positions for drone '{unknown[0]}'"
            )
        object.__setattr__(self, "dt", dt)
        object.__setattr__(self, "t0", t0)
        object.__setattr__(self, "positions", MappingProxyType(positions))
        object.__setattr__(self, "velocities", MappingProxyType(velocities))
        object.__setattr__(self, "headings", MappingProxyType(headings))

    @property
    def n_samples(self) -> int:
        """Number of samples n."""
        return int(next(iter(self.positions.values())).shape[0])

    @property
    def duration_s(self) -> float:
        """Time from the first to the last sample, ``(n − 1)·dt``."""
        return (self.n_samples - 1) * self.dt

    def times(self, count: int | None = None) -> FloatArray:
        """Return the times of the first ``count`` samples (all samples by default)."""
        n = self.n_samples if count is None else count
        return self.t0 + self.dt * np.arange(n, dtype=np.float64)

    def position(self, drone: str) -> FloatArray:
        """Return the (n, 3) positions of ``drone``."""
        try:
            return self.positions[drone]
        except KeyError:
            raise SpecError(f"trace has no drone '{drone}'") from None

    def velocity(self, drone: str) -> FloatArray:
        """Return the (n, 3) velocities of ``drone``."""
        if drone not in self.positions:
            raise SpecError(f"trace has no drone '{drone}'")
        try:
            return self.velocities[drone]
        except KeyError:
            raise SpecError(f"trace has no velocities for drone '{drone}'") from None

    def heading(self, drone: str) -> FloatArray:
        """Return the (n, 2) camera headings (yaw, gimbal pitch; rad) of ``drone``."""
        if drone not in self.positions:
            raise SpecError(f"trace has no drone '{drone}'")
        try:
            return self.headings[drone]
        except KeyError:
            raise SpecError(
                f"trace has no camera heading for drone '{drone}' (an aim predicate needs it)"
            ) from None
