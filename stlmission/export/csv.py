"""CSV export: a drone's exact trajectory re-sampled at a fixed rate, one row per sample
(see :mod:`stlmission.export`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

from stlmission.export.geodesy import GeodeticOrigin, enu_to_ned, local_to_enu
from stlmission.kernel._types import FloatArray
from stlmission.kernel._version import __version__
from stlmission.kernel.errors import InputError
from stlmission.maths.dynamics import rate_times
from stlmission.model.plan import DronePlan

Frame = Literal["enu", "ned"]

FRAMES: tuple[str, ...] = ("enu", "ned")

#: CSV columns, and the fixed number of decimals of every value (1 µm, 1 µs).
CSV_COLUMNS = ("t", "x", "y", "z", "vx", "vy", "vz", "ax", "ay", "az")
CSV_DECIMALS = 6
MAX_RATE_HZ = 1000.0


@dataclass(frozen=True, eq=False)
class TrajectoryTable:
    """One drone's trajectory sampled at ``rate_hz`` in ``frame``.

    ``t`` (n,) in seconds on the plan's clock; ``p``, ``v``, ``a`` (n, 3).
    """

    drone: str
    frame: Frame
    heading_deg: float
    rate_hz: float
    t: FloatArray
    p: FloatArray
    v: FloatArray
    a: FloatArray


def sample_times(start_s: float, end_s: float, rate_hz: float) -> FloatArray:
    """``start + i / rate`` for ``i = 0 .. floor((end - start) * rate)``.

    The grid is the rate's, from the trajectory start; the end time is included only if
    it falls on the grid (to 1e-9 of a period, so float noise does not drop it):
    :func:`stlmission.maths.dynamics.rate_times`.
    """
    return rate_times(start_s, end_s, rate_hz, through_end=False)


def sample_trajectory(
    drone: DronePlan, rate_hz: float = 20.0, frame: Frame = "enu", heading_deg: float = 0.0
) -> TrajectoryTable:
    """Re-sample ``drone``'s motion primitives at ``rate_hz`` into ``frame``."""
    _check_rate(rate_hz)
    _check_frame(frame)
    wp = drone.waypoints
    samples = wp.evaluate(sample_times(wp.start_time_s, wp.end_time_s, rate_hz))
    p, v, a = (local_to_enu(x, heading_deg) for x in (samples.p, samples.v, samples.a))
    if frame == "ned":
        p, v, a = enu_to_ned(p), enu_to_ned(v), enu_to_ned(a)
    return TrajectoryTable(drone.name, frame, heading_deg, rate_hz, samples.t, p, v, a)


def _frame_text(frame: Frame, heading_deg: float) -> str:
    # No commas: the comment line must stay one field for CSV readers that keep it.
    if frame == "enu":
        axes = "frame=ENU (x east; y north; z up)"
    else:
        axes = "frame=NED (x north; y east; z down; converted from the mission ENU frame)"
    if heading_deg != 0.0:
        axes += f"; mission x axis rotated {heading_deg:g} deg from east towards north"
    else:
        axes += "; mission frame taken as ENU"
    return axes


def _fixed(values: FloatArray, decimals: int) -> list[str]:
    text = [f"{v:.{decimals}f}" for v in values.tolist()]
    zero = f"{0.0:.{decimals}f}"
    # "-0.000000" would make equal trajectories differ by bytes.
    return [zero if s == "-" + zero else s for s in text]


def format_csv(table: TrajectoryTable, origin: GeodeticOrigin | None = None) -> str:
    """The CSV text of ``table``: one comment line, a header line, then the rows.

    Read it with ``numpy.loadtxt(path, delimiter=",", skiprows=2)``,
    ``pandas.read_csv(path, comment="#")``, or the csv module after skipping lines that
    start with ``#``.
    """
    where = ""
    if origin is not None:
        where = (
            f"; origin lat={origin.lat_deg:.10f} lon={origin.lon_deg:.10f} "
            f"alt={origin.alt_m:.4f} m (WGS-84)"
        )
    comment = (
        f"# stlmission {__version__} plan export; drone={table.drone}; "
        f"{_frame_text(table.frame, table.heading_deg)}{where}; "
        f"metres m/s m/s^2 and seconds; rate={table.rate_hz:g} Hz; "
        "minimum-jerk primitives re-sampled"
    )
    columns = [table.t, *table.p.T, *table.v.T, *table.a.T]
    cells = [_fixed(np.asarray(c, dtype=float), CSV_DECIMALS) for c in columns]
    lines = [comment, ",".join(CSV_COLUMNS)]
    lines.extend(",".join(row) for row in zip(*cells, strict=True))
    return "\n".join(lines) + "\n"


def _check_rate(rate_hz: float) -> None:
    if not (math.isfinite(rate_hz) and 0 < rate_hz <= MAX_RATE_HZ):
        raise InputError(f"--rate-hz: expected a number in (0, {MAX_RATE_HZ:g}], got {rate_hz:g}")


def _check_frame(frame: str) -> None:
    if frame not in FRAMES:
        raise InputError(f"--frame: expected one of {', '.join(FRAMES)}, got {frame!r}")
