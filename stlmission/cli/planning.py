"""Planning commands: validate, spec, targets, mesh, allocate, refine and run."""

from __future__ import annotations

import sys
from typing import Annotated, Literal

import typer

from stlmission.cli.base import (
    InputPath,
    JsonOption,
    OutputPath,
    _check_time_limit,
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


@app.command()
@guarded
def validate(
    files: Annotated[
        list[str], typer.Argument(help="Mission YAML files and JSON artefacts to check.")
    ],
    junit: Annotated[
        str | None,
        typer.Option("--junit", help="Also write a JUnit XML file, one test case per file."),
    ] = None,
    as_json: JsonOption = False,
) -> None:
    """Check mission files and artefacts, and the links of a chain.

    Each file is checked against its schema; each artefact's recorded input hash must
    match the file given before it; a mission's geometry is extracted and its
    specification built; a plan is re-checked against each drone's endurance. Every file
    is checked; the exit code is the first bad file's: 2 bad input, 3 a mission proven
    infeasible (a scan or target that cannot keep its clearance, a horizon too short for
    a task or for the fleet's lower bound), 4 a plan that breaks an endurance.
    Example: stlmission validate out/targets.json out/allocation.json out/plan.json
    """
    from stlmission.application.junit import validation_cases, write_junit
    from stlmission.application.validation import check_files

    want_json("validate", as_json)
    checks = check_files(files)
    for check in checks:
        if check.ok:
            log(f"{check.path}: {check.message}")
    if junit is not None:
        write_junit(junit, "stlmission validate", validation_cases(checks))
    failed = [c.error for c in checks if c.error is not None]
    if as_json:
        from stlmission.kernel.errors import exit_code_for

        code = exit_code_for(failed[0]) if failed else 0
        emit_json(
            {
                "command": "validate",
                "verdict": "fail" if failed else "pass",
                "exit_code": code,
                "files": [{"path": c.path, "ok": c.ok, "message": c.message} for c in checks],
                "artefacts": {"junit": junit} if junit is not None else {},
            }
        )
        if failed:
            print(f"stlmission: error: {failed[0]}", file=sys.stderr)
            raise typer.Exit(code)
    if failed:
        raise failed[0]


@app.command()
@guarded
def schema(
    name: Annotated[
        str,
        typer.Argument(
            help="mission, event, scenario or farm (input files), or an artefact kind: targets, "
            "allocation, plan, report, simulation, flight, farm_plan, farm_schedule."
        ),
    ],
    fmt: Annotated[
        Literal["json", "markdown"],
        typer.Option(
            "--format", help="json: the JSON Schema; markdown: the reference page in docs/."
        ),
    ] = "json",
) -> None:
    """Print the JSON Schema of an input file or an artefact.

    With --format markdown: the reference page of an input file in docs/. Editors that
    read JSON Schema (the YAML language server) then complete and check mission files:
    see docs/mission-reference.md.

    Example: stlmission schema mission > mission.schema.json
    """
    from stlmission.kernel.artefacts import dumps
    from stlmission.kernel.artefacts.documents import KINDS, artefact_schema
    from stlmission.kernel.errors import InputError
    from stlmission.kernel.schemas import INPUT_SCHEMAS, input_schema, reference_markdown

    if name not in INPUT_SCHEMAS + KINDS:
        raise InputError(f"no schema {name!r}: expected one of {', '.join(INPUT_SCHEMAS + KINDS)}")
    if fmt == "markdown":
        if name not in INPUT_SCHEMAS:
            raise InputError(f"--format markdown: only for {', '.join(INPUT_SCHEMAS)}")
        sys.stdout.write(reference_markdown(name))
    else:
        sys.stdout.write(
            dumps(input_schema(name) if name in INPUT_SCHEMAS else artefact_schema(name))
        )


# -- command: spec (STL formula of a mission)


@app.command()
@guarded
def spec(
    source: Annotated[
        str, typer.Argument(help="A mission YAML, or targets/allocation/plan JSON ('-': stdin).")
    ],
    fmt: Annotated[
        Literal["text", "json"],
        typer.Option("--format", help="text: the formula; json: its tree and regions."),
    ] = "text",
    clauses: Annotated[bool, typer.Option("--clauses", help="One named clause per line.")] = False,
) -> None:
    """Print the mission's STL formula.

    The seed paper's formula (1) plus the blade-sweep and scan-speed clauses and the
    mission's extra clauses. The text parses back with the same grammar
    (docs/specification.md), so anyone can re-check a
    plan against it. Example: stlmission spec missions/mockup_2uav.yaml --clauses
    """
    from stlmission.application.stages import load_scene
    from stlmission.kernel.artefacts import dumps
    from stlmission.spec import build_spec, formula_tree

    mission_spec = build_spec(load_scene(source))
    if fmt == "json":
        tree = {
            "clauses": [
                {
                    "name": c.name,
                    "kind": c.kind,
                    "drone": c.drone,
                    "weight": c.weight,
                    "formula": formula_tree(c.formula),
                }
                for c in mission_spec.clauses
            ],
            "regions": mission_spec.regions_dict(),
        }
        sys.stdout.write(dumps(tree))
    elif clauses:
        for c in mission_spec.clauses:
            print(f"{c.name}: {c.formula}")
    else:
        print(mission_spec.formula)


# -- command: targets / mesh (geometry)


@app.command()
@guarded
def targets(
    mission: InputPath,
    output: OutputPath = "-",
) -> None:
    """Extract obstacles, pylon targets and blade scans.

    From the mission's structure (parametric turbine or mesh file), into targets.json.

    Example: stlmission targets missions/mockup_2uav.yaml -o out/targets.json
    """
    from stlmission.application.stages import targets_stage
    from stlmission.geometry import scan_axis_angles_deg
    from stlmission.model.mission_parsing import load_mission

    loaded = load_mission(mission)
    with display() as progress:
        status(progress, "targets", "loading the structure, extracting the tasks")
        scene, doc = targets_stage(loaded)
    _save(doc, output)
    log(scene.summary())
    for warning in scene.warnings:
        log(f"warning: {warning}")
    for name, angle in scan_axis_angles_deg(scene).items():
        log(f"  {name}: scan line {angle:.2f} deg off the blade axis", level=2)


@app.command()
@guarded
def mesh(
    mission: InputPath,
    output: Annotated[
        str, typer.Option("-o", "--output", help="Mesh file; the suffix sets the format.")
    ],
) -> None:
    """Write the mission's structure as a mesh file.

    One part per node: .glb keeps the part names tower, nacelle, hub, blade_1...;
    .stl and .ply do not.

    Example: stlmission mesh missions/nrel5mw_3uav.yaml -o turbine.glb
    """
    from stlmission.geometry import write_structure_mesh
    from stlmission.model.mission_parsing import load_mission

    model = write_structure_mesh(load_mission(mission), output)
    log(f"{output}: {len(model.parts)} parts ({', '.join(model.parts)}), {model.method}")


# -- command: allocate


@app.command()
@guarded
def allocate(
    targets_file: InputPath,
    output: OutputPath = "-",
    exact: Annotated[
        bool,
        typer.Option(
            "--exact", help="Then the MILP (lazy subtour cuts): optimality proof or bound."
        ),
    ] = False,
    objective: Annotated[
        Literal["makespan", "total"] | None,
        typer.Option("--objective", help="What to minimise (default: the mission's setting)."),
    ] = None,
    time_limit: Annotated[
        float | None,
        typer.Option("--time-limit", help="Wall-clock limit of the --exact MILP, seconds."),
    ] = None,
) -> None:
    """Allocate tasks to drones into allocation.json.

    PyVRP (deterministic; --exact adds the MILP), then each task's time window and the
    initial-guess trajectories.

    Example: stlmission allocate out/targets.json -o out/allocation.json --exact
    """
    from stlmission.application.stages import allocate_stage
    from stlmission.kernel.artefacts import load_document
    from stlmission.kernel.errors import InputError
    from stlmission.model.scene import Scene

    if time_limit is not None and not time_limit > 0:
        raise InputError(f"--time-limit: expected a positive number of seconds, got {time_limit}")
    doc = load_document(targets_file, "targets")
    scene = Scene.from_dict(doc.data, targets_file)
    alloc, out = allocate_stage(
        scene, doc, objective=objective, exact=exact, time_limit_s=time_limit
    )
    _save(out, output)
    log(alloc.summary())


# -- command: refine / run


@app.command()
@guarded
def refine(
    allocation_file: InputPath,
    output: OutputPath = "-",
    max_iterations: Annotated[
        int | None, typer.Option("--max-iterations", help="IPOPT iterations per round.")
    ] = None,
    hessian: Annotated[
        Literal["exact", "limited-memory"],
        typer.Option("--hessian", help="exact, or limited-memory (IPOPT's L-BFGS)."),
    ] = "exact",
    time_limit: Annotated[
        float | None,
        typer.Option(
            "--time-limit",
            help="Wall-clock limit of the optimisation (s); when reached the iterate is "
            "written, exit 4.",
        ),
    ] = None,
) -> None:
    """Optimise the trajectories and certify them into plan.json.

    Every drone's trajectory is optimised for the STL robustness of the allocated
    mission, then the exact robustness of the full formula is certified.

    Exit 0 when the plan is within margin (robustness >= the mission's
    robustness_threshold ζ); 4 (the plan is still written) when it is not, naming the
    clause, or IPOPT did not converge.
    Example: stlmission refine out/allocation.json -o out/plan.json
    """
    from stlmission.allocation import Allocation
    from stlmission.application.stages import refine_stage
    from stlmission.kernel.artefacts import load_document
    from stlmission.kernel.errors import InputError, UnsatisfiedError
    from stlmission.refinement import RefineSettings

    if max_iterations is not None and max_iterations < 1:
        raise InputError(f"--max-iterations: expected an integer >= 1, got {max_iterations}")
    _check_time_limit(time_limit)
    doc = load_document(allocation_file, "allocation")
    alloc = Allocation.from_dict(doc.data, allocation_file)
    overrides = {"max_iterations": max_iterations} if max_iterations is not None else {}
    settings = RefineSettings.from_mission(
        alloc.scene.mission, hessian=hessian, time_limit_s=time_limit, **overrides
    )
    with display() as progress:
        plan, plan_doc = refine_stage(alloc, doc, settings, progress)
    _save(plan_doc, output)
    log(plan.summary())
    if not plan.passed:
        raise UnsatisfiedError(plan.failure())


@app.command()
@guarded
def run(
    mission: Annotated[str, typer.Argument(help="The mission YAML file.")],
    output: Annotated[str, typer.Option("-o", "--output", help="Folder for every artefact.")],
    exact: Annotated[
        bool,
        typer.Option(
            "--exact",
            help="Also solve the allocation MILP (lazy subtour cuts): it proves the tours "
            "optimal when it finishes within solver.allocation_time_limit_s, else reports "
            "the gap to its bound.",
        ),
    ] = False,
    plots: Annotated[
        str | None,
        typer.Option(
            "--plots", metavar="DIR", help="Folder for the figures (default: OUTDIR/figures)."
        ),
    ] = None,
    no_plots: Annotated[bool, typer.Option("--no-plots", help="Draw no figures.")] = False,
    time_limit: Annotated[
        float | None,
        typer.Option("--time-limit", help="Wall-clock limit of refine (s), as in refine."),
    ] = None,
    no_fly: Annotated[
        bool,
        typer.Option(
            "--no-fly",
            help="Plan without the mission's flight loop (no flights, no re-plans); the "
            "report's notes say the flight section was not flown.",
        ),
    ] = False,
    as_json: JsonOption = False,
) -> None:
    """Plan a mission end to end, every artefact and figure.

    Runs targets, allocate, refine, report and plot; writes targets.json,
    allocation.json, plan.json, report.json and figures/ into OUTDIR. Exit 0 when the
    plan is within margin (robustness >= ζ) and passes every independent check, 4 when
    not, naming the clause (every artefact is still written), 3 when the mission is
    proven infeasible. With a mission flight section each plan is flown in its wind
    envelope and re-planned with the measured losses until every flight keeps ζ; exit 4
    when it cannot (docs/flight.md); --no-fly plans it without flying.
    Example: stlmission run missions/mockup_2uav.yaml -o out/
    """
    from pathlib import Path

    from stlmission.application.stages import run_stages
    from stlmission.kernel._files import folder_lock, prepare_output_folder
    from stlmission.kernel.errors import InputError, UnsatisfiedError
    from stlmission.model.mission_parsing import load_mission

    want_json("run", as_json)
    if no_plots and plots is not None:
        raise InputError("--plots and --no-plots: give one of them")
    _check_time_limit(time_limit)
    loaded = load_mission(mission)
    folder = prepare_output_folder(output)
    figures = None if no_plots else Path(plots) if plots is not None else folder / "figures"
    with folder_lock(folder, "run"), display() as progress:
        result = run_stages(
            loaded,
            folder,
            exact=exact,
            figures=figures,
            time_limit_s=time_limit,
            progress=progress,
            fly=not no_fly,
        )
        report = result.report
        if as_json:
            names = ("targets", "allocation", "plan", "report")
            artefacts = {name: str(folder / f"{name}.json") for name in names}
            if figures is not None:
                artefacts["figures"] = str(figures)
            emit_json(
                verdict_summary(
                    "run",
                    passed=report.passed and (report.flight is None or report.flight.kept),
                    satisfied=report.satisfied,
                    within_margin=report.passed,
                    robustness=report.robustness,
                    threshold=report.threshold,
                    reason=report.reason or (report.flight.reason if report.flight else None),
                    artefacts=artefacts,
                )
            )
            _Options.json_command = None  # the summary is out; an exit 4 adds none
        if not report.passed:
            raise UnsatisfiedError(report.failure())
        if report.flight is not None and not report.flight.kept:
            raise UnsatisfiedError(report.flight.reason or "the flown plan does not keep ζ")
