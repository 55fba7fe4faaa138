"""CSV export: a drone's exact trajectory re-sampled at a fixed rate, one row per sample
(see :mod:`stlmission.export`).

One header row and then numbers only, so ``pandas.read_csv(path)``,
``numpy.loadtxt(path, delimiter=",", skiprows=1)`` and :class:`csv.DictReader` read it
with their defaults. What the numbers mean (frame, origin, the drone's launch point,
the geodetic origin, where the yaw comes from) is in the export report written beside
the files (``export-report.json``), not in the CSV.

A camera plan's photos go in a companion file per drone, ``<drone>.photos.csv``
(:data:`PHOTO_COLUMNS`): one row per photo at its exact planned time, in the same axes
and about the same origin as the trajectory file. A companion file rather than a column
of the trajectory rows because photos do not fall on the rows' grid: a flag column would
move each photo to the nearest row (up to half a row period, 2.5 cm at 0.5 m/s and 20 Hz),
and the trajectory file stays purely numeric and unchanged.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

from stlmission.export.frames import ExportFrame
from stlmission.export.geodesy import enu_to_ned
from stlmission.export.polynomial import plan_polynomial
from stlmission.kernel._types import FloatArray
from stlmission.kernel.errors import InputError
from stlmission.maths.dynamics import rate_times
from stlmission.model.plan import Plan

Axes = Literal["enu", "ned"]

FRAMES: tuple[str, ...] = ("enu", "ned")

#: CSV columns, and the fixed number of decimals of every value (1 µm, 1 µs, 1 µrad).
CSV_COLUMNS = ("t", "x", "y", "z", "vx", "vy", "vz", "ax", "ay", "az", "yaw", "yaw_rate")
CSV_DECIMALS = 6
MAX_RATE_HZ = 1000.0

#: Photo file columns: the photo's index in plan.json ``photos``, its time, the camera
#: position, the drone's yaw, the gimbal pitch (rad, + up, 0 level) and the task.
PHOTO_COLUMNS = ("photo", "t", "x", "y", "z", "yaw", "gimbal_pitch", "task")
PHOTO_SUFFIX = ".photos.csv"


@dataclass(frozen=True, eq=False)
class TrajectoryTable:
    """One drone's trajectory sampled at ``rate_hz`` on ``axes`` about ``frame``'s origin.

    ``t`` (n,) in seconds on the plan's clock (0 is the synchronised start); ``p``,
    ``v``, ``a``, ``j`` (n, 3); ``yaw`` and ``yaw_rate`` (n,), radians in ``axes``.
    """

    drone: str
    axes: Axes
    rate_hz: float
    t: FloatArray
    p: FloatArray
    v: FloatArray
    a: FloatArray
    j: FloatArray
    yaw: FloatArray
    yaw_rate: FloatArray


def sample_times(start_s: float, end_s: float, rate_hz: float) -> FloatArray:
    """``start + i / rate`` for ``i = 0 .. floor((end - start) * rate)``.

    The grid is the rate's, from the trajectory start; the end time is included only if
    it falls on the grid (to 1e-9 of a period, so float noise does not drop it):
    :func:`stlmission.maths.dynamics.rate_times`.
    """
    return rate_times(start_s, end_s, rate_hz, through_end=False)


def sample_trajectory(
    plan: Plan,
    drone: str,
    rate_hz: float = 20.0,
    axes: str = "enu",
    frame: ExportFrame | None = None,
) -> TrajectoryTable:
    """Sample ``drone``'s motion primitives at ``rate_hz`` on ``axes`` about the export
    origin, with jerk and yaw, from the exact polynomial (:mod:`~stlmission.export.polynomial`).

    NED yaw is :math:`\\pi/2 - \\psi_{ENU}` wrapped to :math:`(-\\pi, \\pi]`, its rate
    :math:`-\\dot\\psi_{ENU}`.
    """
    _check_rate(rate_hz)
    _check_frame(axes)
    frame = frame or ExportFrame()
    wp = plan.drone(drone).waypoints
    t = sample_times(wp.start_time_s, wp.end_time_s, rate_hz)
    poly = plan_polynomial(plan, drone, frame)
    p, v, a, j = (poly.evaluate(t - wp.start_time_s, d) for d in range(4))
    yaw, yaw_rate = p[:, 3], v[:, 3]
    pos, vel, acc, jerk = (x[:, :3] for x in (p, v, a, j))
    if axes == "ned":
        pos, vel, acc, jerk = (enu_to_ned(x) for x in (pos, vel, acc, jerk))
        yaw = np.angle(np.exp(1j * (np.pi / 2 - yaw)))
        yaw_rate = -yaw_rate
    return TrajectoryTable(drone, axes, rate_hz, t, pos, vel, acc, jerk, yaw, yaw_rate)  # type: ignore[arg-type]


@dataclass(frozen=True, eq=False)
class PhotoTable:
    """One drone's photos on ``axes`` about the export origin: ``photo`` (n,) their
    indices in :attr:`Plan.photos`, ``t`` (n,) s, ``p`` (n, 3), ``yaw`` and
    ``gimbal_pitch`` (n,) rad, ``task`` (n,) the task each photo is taken for."""

    drone: str
    axes: Axes
    photo: tuple[int, ...]
    t: FloatArray
    p: FloatArray
    yaw: FloatArray
    gimbal_pitch: FloatArray
    task: tuple[str, ...]


def photo_table(
    plan: Plan, drone: str, axes: str = "enu", frame: ExportFrame | None = None
) -> PhotoTable:
    """``drone``'s photos of ``plan`` in the axes and frame of its trajectory CSV
    (:func:`sample_trajectory`): positions about the export origin, the yaw turned by
    the frame's heading (and to NED's :math:`\\pi/2 - \\psi`, wrapped, for ``ned``);
    the gimbal pitch is about the horizontal, the same in every frame."""
    _check_frame(axes)
    frame = frame or ExportFrame()
    chosen = [(i, ph) for i, ph in enumerate(plan.photos) if ph.drone == drone]
    t = np.array([ph.time_s for _, ph in chosen], dtype=float)
    local = np.array([ph.position_m for _, ph in chosen], dtype=float).reshape(-1, 3)
    pos = frame.to_enu(plan, drone, local)
    yaw = np.array([ph.yaw_rad for _, ph in chosen], dtype=float) + np.radians(frame.heading_deg)
    if axes == "ned":
        pos = enu_to_ned(pos)
        yaw = np.angle(np.exp(1j * (np.pi / 2 - yaw)))
    pitch = np.array([ph.gimbal_pitch_rad for _, ph in chosen], dtype=float)
    indices = tuple(i for i, _ in chosen)
    tasks = tuple(ph.task for _, ph in chosen)
    return PhotoTable(drone, axes, indices, t, pos, yaw, pitch, tasks)  # type: ignore[arg-type]


def format_photos(table: PhotoTable) -> str:
    """The CSV text of ``table``: a header row, then one row per photo (a drone without
    photos: the header only)."""
    numbers = [table.t, *table.p.T, table.yaw, table.gimbal_pitch]
    cells = [fixed(c, CSV_DECIMALS) for c in numbers]
    lines = [",".join(PHOTO_COLUMNS)]
    for i, index in enumerate(table.photo):
        lines.append(",".join([str(index), *(c[i] for c in cells), table.task[i]]))
    return "\n".join(lines) + "\n"


def fixed(values: FloatArray, decimals: int) -> list[str]:
    """``values`` with ``decimals`` fixed decimals, never ``-0.000…``."""
    text = [f"{v:.{decimals}f}" for v in np.asarray(values, dtype=float).tolist()]
    zero = f"{0.0:.{decimals}f}"
    # "-0.000000" would make equal trajectories differ by bytes.
    return [zero if s == "-" + zero else s for s in text]


def format_csv(table: TrajectoryTable) -> str:
    """The CSV text of ``table``: a header row, then one row per sample."""
    columns = [table.t, *table.p.T, *table.v.T, *table.a.T, table.yaw, table.yaw_rate]
    cells = [fixed(c, CSV_DECIMALS) for c in columns]
    lines = [",".join(CSV_COLUMNS)]
    lines.extend(",".join(row) for row in zip(*cells, strict=True))
    return "\n".join(lines) + "\n"


def _check_rate(rate_hz: float) -> None:
    if not (math.isfinite(rate_hz) and 0 < rate_hz <= MAX_RATE_HZ):
        raise InputError(f"rate_hz: expected a number in (0, {MAX_RATE_HZ:g}], got {rate_hz:g}")


def _check_frame(frame: str) -> None:
    if frame not in FRAMES:
        raise InputError(f"frame: expected one of {', '.join(FRAMES)}, got {frame!r}")
