"""The export entry point: check every option, build every file's text, then write
them atomically (``stlmission export``).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

from stlmission.export.csv import _check_frame, _check_rate, format_csv, sample_trajectory
from stlmission.export.geodesy import GeodeticOrigin
from stlmission.export.qgc import QgcOptions, format_qgc, qgc_plan
from stlmission.kernel._files import check_output_name
from stlmission.kernel.artefacts.io import write_text_atomic
from stlmission.kernel.errors import InputError
from stlmission.model.plan import Plan

ExportFormat = Literal["csv", "qgc"]

FORMATS: tuple[str, ...] = ("csv", "qgc")
_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")


@dataclass(frozen=True)
class ExportedFile:
    """One written file: the drone, its path and how many rows or mission items."""

    drone: str
    path: Path
    count: int


@dataclass(frozen=True)
class ExportResult:
    format: str
    folder: Path
    files: tuple[ExportedFile, ...]

    def summary(self) -> str:
        unit = "rows" if self.format == "csv" else "mission items"
        parts = ", ".join(f"{f.path.name} ({f.count} {unit})" for f in self.files)
        return f"exported {len(self.files)} {self.format} file(s) to {self.folder}: {parts}"


def export_plan(
    plan: Plan,
    fmt: str,
    folder: str | Path,
    *,
    rate_hz: float = 20.0,
    frame: str = "enu",
    origin: GeodeticOrigin | None = None,
    heading_deg: float = 0.0,
    qgc: QgcOptions | None = None,
) -> ExportResult:
    """Write ``<drone>.csv`` or ``<drone>.plan`` for every drone of ``plan`` into ``folder``.

    Every option is checked and every file's text built before anything is written, so
    bad input leaves no file (and no folder); each file is then written atomically.
    ``frame`` applies to ``csv`` only (a ``.plan`` is geodetic); ``origin`` is required
    for ``qgc`` and, for ``csv``, only recorded in the comment line.

    Raises
    ------
    InputError
        Unknown format or frame, a bad rate, heading or origin, a missing origin for
        ``qgc``, a drone name unfit for a file name, or ``folder`` being a file.
    """
    if fmt not in FORMATS:
        raise InputError(f"--format: expected one of {', '.join(FORMATS)}, got {fmt!r}")
    _check_frame(frame)
    _check_rate(rate_hz)
    if not math.isfinite(heading_deg):
        raise InputError("--heading: expected a finite number of degrees")
    if fmt == "qgc" and origin is None:
        raise InputError("--origin LAT,LON,ALT_M is required for --format qgc")
    for d in plan.drones:
        # Names come from an input file and become file names: no path tricks.
        if not _NAME.match(d.name):
            raise InputError(f"drone name {d.name!r} is not an identifier; cannot name a file")

    check_output_name(folder)
    out = Path(folder)
    if out.exists() and not out.is_dir():
        raise InputError(f"{out}: exists and is not a folder")

    texts: list[tuple[str, str, int]] = []
    for d in plan.drones:
        if fmt == "csv":
            table = sample_trajectory(d, rate_hz, frame, heading_deg)  # type: ignore[arg-type]
            texts.append((d.name, format_csv(table, origin), int(table.t.shape[0])))
        else:
            assert origin is not None
            doc = qgc_plan(plan, d.name, origin, heading_deg, qgc)
            texts.append((d.name, format_qgc(doc), len(doc["mission"]["items"])))

    out.mkdir(parents=True, exist_ok=True)
    suffix = ".csv" if fmt == "csv" else ".plan"
    files = []
    for name, text, count in texts:
        path = out / f"{name}{suffix}"
        write_text_atomic(text, path)
        files.append(ExportedFile(name, path, count))
    return ExportResult(fmt, out, tuple(files))
