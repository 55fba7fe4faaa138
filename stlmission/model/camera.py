"""The camera of a mission's drones and what each task's photos must achieve.

Both are sections of the mission file (:mod:`stlmission.model.mission`): ``camera`` (the
fleet's, or a drone's own) and ``tasks.pylon.imaging`` / ``tasks.blades.imaging``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any

from stlmission.kernel._types import Vec3
from stlmission.kernel.artefacts.codec import JsonCodec
from stlmission.model._checks import FieldError, _positive


@dataclass(frozen=True)
class Camera:
    r"""A drone's camera on its gimbal (the fleet default, or one drone's own).

    The sensor is given by its size (``sensor_size_mm``, width × height) or by the field
    of view (``field_of_view_deg``, horizontal × vertical, then the size is
    :math:`2 f \tan(\mathrm{fov}/2)`), never both. The image's width is horizontal
    (no gimbal roll): the optical axis is the body's heading (yaw ψ about +z from +x)
    tilted by the gimbal pitch θ (positive up) within ``gimbal_pitch_range_deg``.
    ``min_trigger_interval_s`` is the fastest the camera takes photos; the yaw limits are
    symmetric bounds on the heading's rate and acceleration (exact, see
    :mod:`stlmission.camera.heading`). The ground sampling distance of a pixel at range
    D on a surface seen at incidence i is :math:`D\,p/(f\cos i)` to first order, with
    the pixel pitch :math:`p` = sensor width / horizontal pixels.
    """

    resolution_px: tuple[int, int]
    focal_length_mm: float
    gimbal_pitch_range_deg: tuple[float, float]
    min_trigger_interval_s: float
    max_yaw_rate_degps: float
    max_yaw_acceleration_degps2: float
    sensor_size_mm: tuple[float, float] | None = None
    field_of_view_deg: tuple[float, float] | None = None
    model: str | None = None

    def __post_init__(self) -> None:
        _positive(self, "focal_length_mm", "min_trigger_interval_s")
        _positive(self, "max_yaw_rate_degps", "max_yaw_acceleration_degps2")
        if len(self.resolution_px) != 2 or not all(
            isinstance(n, int) and not isinstance(n, bool) and n >= 1 for n in self.resolution_px
        ):
            raise FieldError("resolution_px", "Expected resolution_px = [width, height] >= 1.")
        if (self.sensor_size_mm is None) == (self.field_of_view_deg is None):
            raise FieldError(
                "sensor_size_mm", "Expected exactly one of sensor_size_mm or field_of_view_deg."
            )
        if self.sensor_size_mm is not None:
            _positive(self, "sensor_size_mm")
        if self.field_of_view_deg is not None:
            _positive(self, "field_of_view_deg")
            if max(self.field_of_view_deg) >= 180:
                raise FieldError("field_of_view_deg", "Expected field_of_view_deg < 180.")
        lo, hi = self.gimbal_pitch_range_deg
        if not (math.isfinite(lo) and math.isfinite(hi) and -90 <= lo <= hi <= 90):
            raise FieldError(
                "gimbal_pitch_range_deg", "Expected -90 <= gimbal_pitch_range_deg[0] <= [1] <= 90."
            )

    @property
    def sensor_mm(self) -> tuple[float, float]:
        """Sensor width and height (mm), given or from the field of view."""
        if self.sensor_size_mm is not None:
            return self.sensor_size_mm
        assert self.field_of_view_deg is not None
        w, h = (
            2 * self.focal_length_mm * math.tan(math.radians(a) / 2) for a in self.field_of_view_deg
        )
        return (w, h)

    @property
    def half_fov_tan(self) -> tuple[float, float]:
        """tan of the half fields of view (horizontal, vertical)."""
        w, h = self.sensor_mm
        return (w / (2 * self.focal_length_mm), h / (2 * self.focal_length_mm))

    @property
    def pixel_angle_rad(self) -> float:
        """The angle one pixel subtends on the axis (pixel pitch / focal length), the
        larger of the two axes' (square pixels give equal ones)."""
        w, h = self.sensor_mm
        return max(w / self.resolution_px[0], h / self.resolution_px[1]) / self.focal_length_mm

    @property
    def pitch_range_rad(self) -> tuple[float, float]:
        lo, hi = self.gimbal_pitch_range_deg
        return (math.radians(lo), math.radians(hi))

    @property
    def max_yaw_rate_radps(self) -> float:
        return math.radians(self.max_yaw_rate_degps)

    @property
    def max_yaw_acceleration_radps2(self) -> float:
        return math.radians(self.max_yaw_acceleration_degps2)

    def to_dict(self) -> dict[str, Any]:
        return {
            f.name: _plain(getattr(self, f.name))
            for f in fields(self)
            if getattr(self, f.name) is not None
        }


@dataclass(frozen=True)
class Imaging:
    """What the photos of a task must achieve (``tasks.pylon.imaging``, ``tasks.blades.imaging``).

    Every surface point of the task (a blade side's faces in the span window, a pylon
    target's patch of radius ``patch_radius_m`` around its aim point) must be seen by a
    photo at a ground sampling distance of at most ``max_gsd_mm`` (mm per pixel) and an
    incidence of at most ``max_incidence_deg``; successive photos of a scan overlap by
    ``forward_overlap`` (a fraction of the footprint along the track); the optical axis
    passes within ``pointing_tolerance_m`` of the aim point during the task (the pointing
    clause, a margin in metres). ``report`` measures the fraction of each task's surface
    so seen on the real mesh and fails a plan below ``min_coverage``
    (:mod:`stlmission.camera.coverage`).
    """

    max_gsd_mm: float
    forward_overlap: float
    max_incidence_deg: float
    pointing_tolerance_m: float
    patch_radius_m: float = 1.0
    min_coverage: float = 0.95

    def __post_init__(self) -> None:
        _positive(self, "max_gsd_mm", "max_incidence_deg", "pointing_tolerance_m", "patch_radius_m")
        if not (math.isfinite(self.forward_overlap) and 0 <= self.forward_overlap < 1):
            raise FieldError("forward_overlap", "Expected 0 <= forward_overlap < 1.")
        if not (math.isfinite(self.min_coverage) and 0 < self.min_coverage <= 1):
            raise FieldError("min_coverage", "Expected 0 < min_coverage <= 1.")
        if self.max_incidence_deg >= 90:
            raise FieldError("max_incidence_deg", "Expected max_incidence_deg < 90.")

    def to_dict(self) -> dict[str, Any]:
        return {f.name: getattr(self, f.name) for f in fields(self)}


@dataclass(frozen=True)
class Photo(JsonCodec):
    """One photo: who takes it for which task, when, and the camera's pose."""

    drone: str
    task: str
    time_s: float
    position_m: Vec3
    yaw_rad: float
    gimbal_pitch_rad: float


def _plain(value: Any) -> Any:
    return list(value) if isinstance(value, tuple) else value
