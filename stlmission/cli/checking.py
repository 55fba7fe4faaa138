"""Commands on a plan: report (independent re-check), plot and export."""

from __future__ import annotations

import sys
from typing import Annotated, Literal

import typer

from stlmission.cli.base import (
    InputPath,
    JsonOption,
    OutputPath,
    _Options,
    _save,
    app,
    display,
    emit_json,
    guarded,
    log,
    verdict_summary,
    want_json,
)
from stlmission.kernel.progress import status

# -- command: report / plot


@app.command()
@guarded
def report(
    plan: InputPath,
    output: OutputPath = "-",
    fmt: Annotated[
        Literal["json", "text", "markdown"],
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
    junit: Annotated[
        str | None,
        typer.Option(
            "--junit", help="Also write a JUnit XML file: one test case per clause and check."
        ),
    ] = None,
    as_json: JsonOption = False,
) -> None:
    """Re-check a plan: robustness per clause, every limit.

    The exact robustness of every clause, the dynamic limits, separation and clearances,
    on a fine re-sampling.

    Exit 0 if the plan is within margin (robustness >= ζ) and every check passes, 4 if
    not, naming the clause (the report is written first).
    Example: stlmission report plan.json -o report.json --format markdown
    """
    from stlmission.application.stages import load_plan_input, report_stage
    from stlmission.kernel.artefacts.io import write_text_atomic
    from stlmission.kernel.errors import InputError, UnsatisfiedError
    from stlmission.report import render

    want_json("report", as_json, output)
    if as_json and fmt != "json":
        raise InputError("--json and --format text|markdown both print on stdout: give one")
    if not rate_hz > 0:
        raise InputError(f"--rate-hz: expected a rate > 0, got {rate_hz:g}")
    doc, loaded = load_plan_input(plan)
    with display() as progress:
        status(progress, "report", "re-checking the plan on the fine samples")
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
    if junit is not None:
        from stlmission.application.junit import report_cases, write_junit

        write_junit(junit, f"stlmission report {result.mission}", report_cases(result))
    if as_json:
        artefacts = {"report": output} | ({"junit": junit} if junit is not None else {})
        emit_json(
            verdict_summary(
                "report",
                passed=result.passed,
                satisfied=result.satisfied,
                within_margin=result.passed,
                robustness=result.robustness,
                threshold=result.threshold,
                reason=result.reason,
                artefacts=artefacts,
            )
        )
        _Options.json_command = None
    if not result.passed:
        raise UnsatisfiedError(result.failure())


@app.command()
@guarded
def plot(
    plan: InputPath,
    output: Annotated[str, typer.Option("-o", "--output", help="Folder for the figures.")],
    fmt: Annotated[
        Literal["png", "svg", "pdf"], typer.Option("--format", help="Figure file format.")
    ] = "png",
    mesh: Annotated[
        str | None,
        typer.Option("--mesh", help="Structure mesh file (metres, world frame) to draw."),
    ] = None,
) -> None:
    """Draw a plan: views, robustness per clause, Gantt chart, limits.

    The 3-D, top and side views with the structure, tasks and paths; the robustness of
    each clause; a Gantt chart of the tasks; speed and acceleration against the limits.
    Example: stlmission plot plan.json -o figures/
    """
    from stlmission.application.api import load_plan
    from stlmission.kernel._files import prepare_output_folder
    from stlmission.plots import make_figures

    loaded = load_plan(plan)
    folder = prepare_output_folder(output)
    with display() as progress:
        status(progress, "plot", f"drawing the figures into {folder}")
        written = make_figures(loaded, folder, fmt, mesh_path=mesh)
    for path in written:
        log(f"wrote {path}")


# -- command: export


@app.command()
@guarded
def export(
    plan: InputPath,
    output: Annotated[str, typer.Option("-o", "--output", help="Output folder (created).")],
    format: Annotated[
        Literal["csv", "poly", "px4", "qgc", "wpml"],
        typer.Option(
            "--format",
            "-f",
            help="csv: timed trajectory; poly: Crazyflie/Crazyswarm2 polynomials; px4: "
            "offboard TrajectorySetpoint rows; qgc: QGroundControl .plan; wpml: DJI .kmz.",
        ),
    ] = "csv",
    rate_hz: Annotated[float, typer.Option("--rate-hz", help="csv/px4 row rate, Hz.")] = 20.0,
    frame: Annotated[Literal["enu", "ned"], typer.Option("--frame", help="csv axes.")] = "enu",
    relative_to: Annotated[
        Literal["launch", "mission"],
        typer.Option(
            "--relative-to",
            help="Origin of csv/poly/px4 coordinates: each drone's launch point (below its "
            "home) or the mission frame.",
        ),
    ] = "launch",
    origin: Annotated[
        str | None,
        typer.Option("--origin", help="WGS-84 LAT,LON,ALT_M of the mission origin (qgc, wpml)."),
    ] = None,
    heading: Annotated[
        float,
        typer.Option("--heading", help="Degrees from east to the mission x axis, towards north."),
    ] = 0.0,
    tolerance_m: Annotated[
        float,
        typer.Option("--tolerance-m", help="qgc/wpml: max path deviation of waypoints, m."),
    ] = 0.1,
    takeoff_alt_m: Annotated[
        float, typer.Option("--takeoff-alt-m", help="qgc/wpml: minimum takeoff altitude, m.")
    ] = 1.0,
    home_z_m: Annotated[
        float | None,
        typer.Option(
            "--home-z-m", help="Local z of the launch points (default: the workspace floor)."
        ),
    ] = None,
    firmware: Annotated[
        Literal["px4", "ardupilot", "generic"], typer.Option("--firmware", help="qgc: autopilot.")
    ] = "px4",
    acceptance_radius_m: Annotated[
        float | None,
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
    dji_drone: Annotated[
        Literal["m350", "m300"], typer.Option("--dji-drone", help="wpml: the aircraft.")
    ] = "m350",
    dji_payload: Annotated[
        Literal["h20", "h20t", "h20n", "psdk"],
        typer.Option("--dji-payload", help="wpml: the camera."),
    ] = "h20t",
) -> None:
    """Export flight files per drone and certify them.

    One file per drone (CSV, Crazyflie polynomials, PX4 setpoints, a QGroundControl
    .plan or a DJI WPML .kmz), read back, flown through a model of its consumer and
    scored by the plan's full specification: printed per clause and written to
    export-report.json beside the files. Exit 0 if the exported mission keeps the spec
    within its margin, 4 if not (the files and the report are written first). Example:
    stlmission export out/plan.json --format px4 --rate-hz 50 -o px4/
    """
    from stlmission.application.stages import load_plan_input
    from stlmission.export import GeodeticOrigin, QgcOptions, WpmlOptions, export_plan
    from stlmission.kernel.errors import UnsatisfiedError

    geo = GeodeticOrigin.parse(origin) if origin is not None else None
    options = QgcOptions(
        tolerance_m=tolerance_m,
        acceptance_radius_m=acceptance_radius_m,
        takeoff_alt_m=takeoff_alt_m,
        home_z_m=home_z_m,
        firmware=firmware,
        start_utc=start_utc,
    )
    doc, loaded = load_plan_input(plan)
    result = export_plan(
        loaded,
        format,
        output,
        rate_hz=rate_hz,
        frame=frame,
        origin=geo,
        heading_deg=heading,
        relative_to=relative_to,
        ground_z_m=home_z_m,
        qgc=options,
        wpml=WpmlOptions(dji_drone, dji_payload),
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
