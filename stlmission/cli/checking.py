"""Commands on a plan: report (independent re-check), plot and export."""

from __future__ import annotations

import sys
from typing import Annotated

import typer

from stlmission.cli.base import (
    InputPath,
    OutputPath,
    _save,
    app,
    guarded,
    log,
)

# -- command: report / plot


@app.command()
@guarded
def report(
    plan: InputPath,
    output: OutputPath = "-",
    fmt: Annotated[
        str,
        typer.Option(
            "--format",
            help="json: report.json to -o; text|markdown: a summary table, to stdout with "
            "'-o -', else to stderr next to the JSON file.",
        ),
    ] = "json",
    mesh: Annotated[
        str | None,
        typer.Option(
            "--mesh", help="Structure mesh file (metres, world frame) for the clearance check."
        ),
    ] = None,
    rate_hz: Annotated[
        float, typer.Option("--rate-hz", help="Fine re-sampling rate of the checks (Hz).")
    ] = 100.0,
) -> None:
    """Re-check a plan: exact robustness per clause, limits, separation and clearances.

    Exit code 0 if the plan satisfies its spec and every check passes, 4 if not (the
    report is written first). Example: stlmission report plan.json -o report.json
    --format markdown
    """
    from stlmission.artefacts.io import write_text_atomic
    from stlmission.errors import InputError, UnsatisfiedError
    from stlmission.pipeline import load_plan, report_stage
    from stlmission.report import REPORT_FORMATS, render

    if fmt not in REPORT_FORMATS:
        raise InputError(f"--format: expected one of {', '.join(REPORT_FORMATS)}, got {fmt!r}")
    if not rate_hz > 0:
        raise InputError(f"--rate-hz: expected a rate > 0, got {rate_hz:g}")
    doc, loaded = load_plan(plan)
    result, report_doc = report_stage(
        loaded, doc, rate_hz=rate_hz, mesh_path=mesh, source="<stdin>" if plan == "-" else plan
    )
    if fmt != "json" and output == "-":
        write_text_atomic(render(result, fmt), "-")
    else:
        _save(report_doc, output)
        if fmt != "json":
            print(render(result, fmt), file=sys.stderr, end="", flush=True)
        else:
            log(result.summary())
    if not result.satisfied:
        raise UnsatisfiedError(result.reason or "the plan does not satisfy its specification")


@app.command()
@guarded
def plot(
    plan: InputPath,
    output: Annotated[str, typer.Option("-o", "--output", help="Folder for the figures.")],
    fmt: Annotated[str, typer.Option("--format", help="png, svg or pdf.")] = "png",
    mesh: Annotated[
        str | None,
        typer.Option("--mesh", help="Structure mesh file (metres, world frame) to draw."),
    ] = None,
) -> None:
    """Draw a plan: 3-D and top/side views, robustness per clause, Gantt chart, and
    speed/acceleration against limits. Example: stlmission plot plan.json -o figures/
    """
    from stlmission.errors import InputError
    from stlmission.pipeline import load_plan
    from stlmission.plots import FIGURE_FORMATS, make_figures

    if fmt not in FIGURE_FORMATS:
        raise InputError(f"--format: expected one of {', '.join(FIGURE_FORMATS)}, got {fmt!r}")
    from stlmission._files import prepare_output_folder

    _, loaded = load_plan(plan)
    folder = prepare_output_folder(output)
    for path in make_figures(loaded, folder, fmt, mesh_path=mesh):
        log(f"wrote {path}")


# -- command: export


def _export_number(option: str, text: str | None) -> float | None:
    """Parse a numeric option here, so a typo gives our one-line message and exit 2."""
    from stlmission.errors import InputError

    if text is None:
        return None
    try:
        return float(text)
    except ValueError:
        raise InputError(f"{option}: expected a number, got {text!r}") from None


@app.command()
@guarded
def export(
    plan: InputPath,
    output: Annotated[str, typer.Option("-o", "--output", help="Output folder (created).")],
    format: Annotated[
        str,
        typer.Option(
            "--format",
            "-f",
            help="csv (timed trajectory), poly (Crazyflie/Crazyswarm2 polynomials), px4 "
            "(offboard TrajectorySetpoint rows) or qgc (QGroundControl .plan).",
        ),
    ] = "csv",
    rate_hz: Annotated[str, typer.Option("--rate-hz", help="csv/px4 row rate, Hz.")] = "20",
    frame: Annotated[str, typer.Option("--frame", help="csv axes: enu or ned.")] = "enu",
    relative_to: Annotated[
        str,
        typer.Option(
            "--relative-to",
            help="Origin of csv/poly/px4 coordinates: launch (each drone's launch point, "
            "below its home) or mission (the mission frame).",
        ),
    ] = "launch",
    origin: Annotated[
        str | None,
        typer.Option("--origin", help="WGS-84 LAT,LON,ALT_M of the mission origin (qgc)."),
    ] = None,
    heading: Annotated[
        str,
        typer.Option("--heading", help="Degrees from east to the mission x axis, towards north."),
    ] = "0",
    tolerance_m: Annotated[
        str, typer.Option("--tolerance-m", help="qgc: max path deviation of waypoints, m.")
    ] = "0.1",
    takeoff_alt_m: Annotated[
        str, typer.Option("--takeoff-alt-m", help="qgc: minimum takeoff altitude, m.")
    ] = "1.0",
    home_z_m: Annotated[
        str | None,
        typer.Option(
            "--home-z-m", help="Local z of the launch points (default: the workspace floor)."
        ),
    ] = None,
    firmware: Annotated[
        str, typer.Option("--firmware", help="qgc: px4, ardupilot or generic.")
    ] = "px4",
    acceptance_radius_m: Annotated[
        str | None,
        typer.Option(
            "--acceptance-radius-m",
            help="qgc: one acceptance radius for every waypoint, m (default: half the margin "
            "of the region each serves); refused where larger than that margin.",
        ),
    ] = None,
    start_utc: Annotated[
        str | None,
        typer.Option(
            "--start-utc",
            help="qgc: HH:MM:SS UTC of the synchronised start (a NAV_DELAY after take-off).",
        ),
    ] = None,
) -> None:
    """Export flight plans, one file per drone, and certify them: the files are read back,
    flown through a model of their consumer and scored by the plan's full specification
    (printed per clause, written to export-report.json beside the files).

    Exit 0 if the exported mission keeps the spec within its margin, 4 if not (the files
    and the report are written first). Example: stlmission export out/plan.json --format
    px4 --rate-hz 50 -o px4/
    """
    from stlmission.errors import UnsatisfiedError
    from stlmission.export import GeodeticOrigin, QgcOptions, export_plan
    from stlmission.pipeline import load_plan

    rate = _export_number("--rate-hz", rate_hz)
    head = _export_number("--heading", heading)
    tol = _export_number("--tolerance-m", tolerance_m)
    takeoff = _export_number("--takeoff-alt-m", takeoff_alt_m)
    ground = _export_number("--home-z-m", home_z_m)
    assert rate is not None and head is not None and tol is not None and takeoff is not None
    geo = GeodeticOrigin.parse(origin) if origin is not None else None
    options = QgcOptions(
        tolerance_m=tol,
        acceptance_radius_m=_export_number("--acceptance-radius-m", acceptance_radius_m),
        takeoff_alt_m=takeoff,
        home_z_m=ground,
        firmware=firmware,
        start_utc=start_utc,
    )
    doc, loaded = load_plan(plan)
    result = export_plan(
        loaded,
        format,
        output,
        rate_hz=rate,
        frame=frame,
        origin=geo,
        heading_deg=head,
        relative_to=relative_to,
        ground_z_m=ground,
        qgc=options,
        plan_document=doc,
        source="<stdin>" if plan == "-" else plan,
    )
    log(result.summary())
    report = result.report
    if report is None:
        return
    log(report.summary())
    for line in report.clause_lines():
        log(line)
    log(f"export report: {result.report_path}")
    if not report.within_margin:
        raise UnsatisfiedError(
            f"the exported mission does not keep its specification: {report.advice}"
        )
