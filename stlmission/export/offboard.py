r"""PX4 offboard setpoints: one ``px4_msgs/TrajectorySetpoint`` per row, at a fixed rate.

Columns are the message's fields, arrays flattened with their index::

    timestamp,position[0],position[1],position[2],velocity[0],...,acceleration[0],...,
    jerk[0],jerk[1],jerk[2],yaw,yawspeed

in the message's units and frame: NED metres about the export origin (by default the
drone's launch point, where PX4's local frame starts when the vehicle arms there; see
:mod:`stlmission.export.frames`), m/s, m/s², m/s³ (jerk: PX4 logs it only), yaw in
radians in :math:`(-\pi, \pi]` from north towards east, yawspeed in rad/s about the
NED z axis. ``timestamp`` is in integer microseconds **since the synchronised start**
(the plan's :math:`t = 0`): the node that streams the file adds the time at which
every drone starts, the same for all. Positions have 7 decimals (0.1 µm); the message
itself is float32, which resolves 15 µm at 128 m from the origin.

The streaming node should publish every row at its timestamp; a node that publishes
faster interpolates between rows. The export's certificate models that interpolation
as the quintic Hermite interpolant of (p, v, a) at both rows
(:func:`hermite_positions`), which is exact for the plan's quintic primitive when the
rows fall on its segment boundaries (rates that are multiples of
``1 / segment_time_s``).
"""

from __future__ import annotations

import numpy as np

from stlmission.export.between import Pieces
from stlmission.export.csv import TrajectoryTable, fixed
from stlmission.kernel._types import FloatArray
from stlmission.kernel.errors import InputError

FIELDS = ("position", "velocity", "acceleration", "jerk")
HEADER = ("timestamp", *(f"{f}[{i}]" for f in FIELDS for i in range(3)), "yaw", "yawspeed")
DECIMALS = 7


def format_offboard(table: TrajectoryTable) -> str:
    """The setpoint CSV text of a NED ``table`` (from :func:`~.csv.sample_trajectory`)."""
    if table.axes != "ned":
        raise ValueError("Expected a NED table.")
    micros = [str(round(t * 1e6)) for t in table.t.tolist()]
    columns = [*table.p.T, *table.v.T, *table.a.T, *table.j.T, table.yaw, table.yaw_rate]
    cells = [micros, *(fixed(c, DECIMALS) for c in columns)]
    lines = [",".join(HEADER)]
    lines.extend(",".join(row) for row in zip(*cells, strict=True))
    return "\n".join(lines) + "\n"


def read_offboard(text: str, source: str) -> dict[str, FloatArray]:
    """The columns of a setpoint CSV: ``t`` (s), ``p``, ``v``, ``a`` (n, 3), ``yaw``.

    Raises
    ------
    InputError
        Not the header of :data:`HEADER`, or a row that is not numbers.
    """
    lines = [line for line in text.splitlines() if line.strip()]
    if not lines or tuple(lines[0].split(",")) != HEADER:
        raise InputError(f"{source}: line 1: expected the TrajectorySetpoint header timestamp,...")
    try:
        data = np.array([[float(c) for c in line.split(",")] for line in lines[1:]], dtype=float)
    except ValueError:
        raise InputError(f"{source}: expected numbers after the header") from None
    if data.ndim != 2 or data.shape[1] != len(HEADER) or data.shape[0] < 2:
        raise InputError(f"{source}: expected at least two rows of {len(HEADER)} numbers")
    return {
        "t": data[:, 0] * 1e-6,
        "p": data[:, 1:4],
        "v": data[:, 4:7],
        "a": data[:, 7:10],
        "yaw": data[:, 13],
    }


def hermite_pieces(t: FloatArray, p: FloatArray, v: FloatArray, a: FloatArray) -> Pieces:
    r"""The quintic Hermite interpolant of the rows as polynomial pieces, one per row
    interval: on :math:`[t_i, t_{i+1}]` of length :math:`h`, with :math:`s = (\tau -
    t_i)/h`, the quintic matching :math:`p, \dot p, \ddot p` at both ends."""
    h = np.diff(t)[:, None]
    p0, v0, a0 = p[:-1], v[:-1] * h, a[:-1] * h**2
    p1, v1, a1 = p[1:], v[1:] * h, a[1:] * h**2
    # Coefficients of the quintic in s (standard Hermite basis on [0, 1]).
    c3 = 10 * (p1 - p0) - 6 * v0 - 4 * v1 - 1.5 * a0 + 0.5 * a1
    c4 = -15 * (p1 - p0) + 8 * v0 + 7 * v1 + 1.5 * a0 - a1
    c5 = 6 * (p1 - p0) - 3 * v0 - 3 * v1 - 0.5 * a0 + 0.5 * a1
    in_s = np.stack([p0, v0, 0.5 * a0, c3, c4, c5], axis=2)  # (P, 3, 6)
    scale = h[:, :, None] ** -np.arange(6)  # s^j = (tau / h)^j
    return Pieces(np.asarray(t[:-1], dtype=float), h[:, 0], in_s * scale)


def hermite_positions(
    t: FloatArray, p: FloatArray, v: FloatArray, a: FloatArray, times: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Position and velocity at ``times`` of the quintic Hermite interpolant of the rows
    (:func:`hermite_pieces`; clamped outside the rows)."""
    return hermite_pieces(t, p, v, a).at(times)
