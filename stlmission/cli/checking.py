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
    emit_json,
    guarded,
    log,
    verdict_summary,
    want_json,
)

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

    Exit 0 if the plan satisfies its spec and every check passes, 4 if not (the report
    is written first). Example: stlmission report plan.json -o report.json --format
    markdown
    """
    from stlmission.artefacts.io import write_text_atomic
    from stlmission.errors import InputError, UnsatisfiedError
    from stlmission.pipeline import load_plan, report_stage
    from stlmission.report import render

    want_json("report", as_json, output)
    if as_json and fmt != "json":
        raise InputError("--json and --format text|markdown both print on stdout: give one")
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
    if junit is not None:
        from stlmission.junit import report_cases, write_junit

        write_junit(junit, f"stlmission report {result.mission}", report_cases(result))
    if as_json:
        artefacts = {"report": output} | ({"junit": junit} if junit is not None else {})
        emit_json(
            verdict_summary(
                "report",
                passed=result.satisfied,
                robustness=result.robustness,
                threshold=result.threshold,
                reason=result.reason,
                artefacts=artefacts,
            )
        )
        _Options.json_command = None
    if not result.satisfied:
        raise UnsatisfiedError(result.reason or "the plan does not satisfy its specification")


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
    from stlmission._files import prepare_output_folder
    from stlmission.pipeline import load_plan
    from stlmission.plots import make_figures

    _, loaded = load_plan(plan)
    folder = prepare_output_folder(output)
    for path in make_figures(loaded, folder, fmt, mesh_path=mesh):
        log(f"wrote {path}")


# -- command: export


@app.command()
@guarded
def export(
    plan: InputPath,
    output: Annotated[str, typer.Option("-o", "--output", help="Output folder (created).")],
    format: Annotated[
        Literal["csv", "qgc"],
        typer.Option("--format", "-f", help="csv: timed trajectory; qgc: QGroundControl .plan."),
    ] = "csv",
    rate_hz: Annotated[float, typer.Option("--rate-hz", help="CSV sample rate, Hz.")] = 20.0,
    frame: Annotated[Literal["enu", "ned"], typer.Option("--frame", help="CSV frame.")] = "enu",
    origin: Annotated[
        str | None,
        typer.Option("--origin", help="WGS-84 LAT,LON,ALT_M of the mission origin (qgc)."),
    ] = None,
    heading: Annotated[
        float,
        typer.Option("--heading", help="Degrees from east to the mission x axis, towards north."),
    ] = 0.0,
    tolerance_m: Annotated[
        float, typer.Option("--tolerance-m", help="qgc: max path deviation of waypoints, m.")
    ] = 0.1,
    takeoff_alt_m: Annotated[
        float, typer.Option("--takeoff-alt-m", help="qgc: minimum takeoff altitude, m.")
    ] = 1.0,
    home_z_m: Annotated[
        float | None,
        typer.Option("--home-z-m", help="qgc: local z of the launch point (default: start z)."),
    ] = None,
    firmware: Annotated[
        Literal["px4", "ardupilot", "generic"], typer.Option("--firmware", help="qgc: autopilot.")
    ] = "px4",
) -> None:
    """Export flight plans (CSV, QGroundControl) per drone.

    One CSV trajectory or QGroundControl .plan per drone.

    Example: stlmission export out/plan.json --format qgc --origin 47.39,8.54,488 -o qgc/
    """
    from stlmission.export import GeodeticOrigin, QgcOptions, export_plan
    from stlmission.pipeline import load_plan

    geo = GeodeticOrigin.parse(origin) if origin is not None else None
    options = QgcOptions(
        tolerance_m=tolerance_m, takeoff_alt_m=takeoff_alt_m, home_z_m=home_z_m, firmware=firmware
    )
    result = export_plan(
        load_plan(plan)[1],
        format,
        output,
        rate_hz=rate_hz,
        frame=frame,
        origin=geo,
        heading_deg=heading,
        qgc=options,
    )
    log(result.summary())
