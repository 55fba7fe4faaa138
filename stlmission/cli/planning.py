"""Planning commands: validate, spec, targets, mesh, allocate, refine and run."""

from __future__ import annotations

import sys
from typing import Annotated

import typer

from stlmission.cli.base import (
    InputPath,
    OutputPath,
    _check_time_limit,
    _progress,
    _save,
    app,
    guarded,
    log,
)


@app.command()
@guarded
def validate(
    files: Annotated[
        list[str], typer.Argument(help="Mission YAML files and JSON artefacts to check.")
    ],
) -> None:
    """Check mission files and artefacts against their schemas, and that a chain belongs
    together (each artefact's recorded input hash matches the file given before it).

    Example: stlmission validate out/targets.json out/allocation.json out/plan.json
    """
    from stlmission.validation import validate_files

    for line in validate_files(files):
        log(line)


@app.command()
@guarded
def schema(
    name: Annotated[
        str,
        typer.Argument(
            help="mission, event or scenario (input files), or an artefact kind: targets, "
            "allocation, plan, report, simulation, flight."
        ),
    ],
    fmt: Annotated[
        str,
        typer.Option(
            "--format", help="json: the JSON Schema; markdown: the reference page in docs/."
        ),
    ] = "json",
) -> None:
    """Print the JSON Schema of an input file or an artefact, or the Markdown reference
    of an input file. Editors that read JSON Schema (the YAML language server) then
    complete and check mission files: see docs/mission-reference.md.

    Example: stlmission schema mission > mission.schema.json
    """
    from stlmission.artefacts import dumps
    from stlmission.artefacts.documents import KINDS, artefact_schema
    from stlmission.errors import InputError
    from stlmission.schemas import INPUT_SCHEMAS, input_schema, reference_markdown

    if fmt not in ("json", "markdown"):
        raise InputError(f"--format: expected json or markdown, got {fmt!r}")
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
        str, typer.Option("--format", help="text: the formula; json: its tree and regions.")
    ] = "text",
    clauses: Annotated[bool, typer.Option("--clauses", help="One named clause per line.")] = False,
) -> None:
    """Print the mission's STL formula (seed formula (1) plus blade-sweep and scan-speed
    clauses and the mission's extra clauses).

    The text parses back with the same grammar (see the README), so anyone can re-check a
    plan against it. Example: stlmission spec missions/mockup_2uav.yaml --clauses
    """
    from stlmission.artefacts import dumps
    from stlmission.errors import InputError
    from stlmission.pipeline import load_scene
    from stlmission.spec import build_spec, formula_tree

    if fmt not in ("text", "json"):
        raise InputError(f"--format: expected text or json, got {fmt!r}")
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
    """Extract obstacles, pylon targets and blade scan tasks from the mission's structure
    (parametric turbine or mesh file) into targets.json.

    Example: stlmission targets missions/mockup_2uav.yaml -o out/targets.json
    """
    from stlmission.geometry import scan_axis_angles_deg
    from stlmission.mission import load_mission
    from stlmission.pipeline import targets_stage

    scene, doc = targets_stage(load_mission(mission))
    _save(doc, output)
    log(scene.summary())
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
    """Write the mission's structure as a mesh file with one part per node (.glb keeps
    the part names tower, nacelle, hub, blade_1...; .stl and .ply do not).

    Example: stlmission mesh missions/nrel5mw_3uav.yaml -o turbine.glb
    """
    from stlmission.geometry import write_structure_mesh
    from stlmission.mission import load_mission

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
        str | None,
        typer.Option(
            "--objective", help="makespan | total (default: the mission's solver setting)."
        ),
    ] = None,
    time_limit: Annotated[
        float | None,
        typer.Option("--time-limit", help="Wall-clock limit of the --exact MILP, seconds."),
    ] = None,
) -> None:
    """Allocate tasks to drones (PyVRP, deterministic; --exact adds the MILP), schedule
    their windows and build initial-guess trajectories into allocation.json.

    Example: stlmission allocate out/targets.json -o out/allocation.json --exact
    """
    from stlmission.artefacts import load_document
    from stlmission.errors import InputError
    from stlmission.pipeline import allocate_stage
    from stlmission.scene import Scene

    if objective is not None and objective not in ("makespan", "total"):
        raise InputError(f"--objective: expected makespan or total, got {objective!r}")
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
        str, typer.Option("--hessian", help="exact | limited-memory (IPOPT's L-BFGS).")
    ] = "exact",
    time_limit: Annotated[
        float | None,
        typer.Option(
            "--time-limit",
            help="Wall-clock limit of the optimisation (s); when reached the iterate is "
            "written, satisfied: false, exit 4.",
        ),
    ] = None,
) -> None:
    """Optimise every drone's trajectory for the STL robustness of the allocated mission,
    then certify the exact robustness of the full formula into plan.json.

    Exit code 4 (the plan is still written, "satisfied": false) when the robustness is
    below the mission's robustness_threshold or IPOPT did not converge.
    Example: stlmission refine out/allocation.json -o out/plan.json
    """
    from stlmission.allocation import Allocation
    from stlmission.artefacts import load_document
    from stlmission.errors import InputError, UnsatisfiedError
    from stlmission.pipeline import refine_stage
    from stlmission.refinement import RefineSettings

    if hessian not in ("exact", "limited-memory"):
        raise InputError(f"--hessian: expected exact or limited-memory, got {hessian!r}")
    if max_iterations is not None and max_iterations < 1:
        raise InputError(f"--max-iterations: expected an integer >= 1, got {max_iterations}")
    _check_time_limit(time_limit)
    doc = load_document(allocation_file, "allocation")
    alloc = Allocation.from_dict(doc.data, allocation_file)
    solver = alloc.scene.mission.solver
    settings = RefineSettings(
        max_iterations=max_iterations or solver.max_iterations,
        smoothing=solver.smoothing,
        hessian=hessian,
        time_limit_s=time_limit,
    )
    plan, plan_doc = refine_stage(alloc, doc, settings, _progress())
    _save(plan_doc, output)
    log(plan.summary())
    if not plan.satisfied:
        raise UnsatisfiedError(plan.reason or "the plan does not satisfy its specification")


@app.command()
@guarded
def run(
    mission: Annotated[str, typer.Argument(help="The mission YAML file.")],
    output: Annotated[str, typer.Option("-o", "--output", help="Folder for every artefact.")],
    exact: Annotated[
        bool, typer.Option("--exact", help="Allocate with lazy subtour cuts (proven optimal).")
    ] = False,
    plots: Annotated[bool, typer.Option("--plots/--no-plots", help="Draw the figures.")] = True,
    time_limit: Annotated[
        float | None,
        typer.Option("--time-limit", help="Wall-clock limit of refine (s), as in refine."),
    ] = None,
) -> None:
    """Plan a mission end to end: targets, allocate, refine, report and plot, writing
    targets.json, allocation.json, plan.json, report.json and figures/ into OUTDIR.

    Exit code 0 when the plan satisfies its spec and passes every independent check, 4
    when not (every artefact is still written), 3 when the mission is infeasible.
    Example: stlmission run missions/mockup_2uav.yaml -o out/
    """
    from stlmission._files import folder_lock, prepare_output_folder
    from stlmission.errors import UnsatisfiedError
    from stlmission.mission import load_mission
    from stlmission.pipeline import run_stages

    _check_time_limit(time_limit)
    loaded = load_mission(mission)
    folder = prepare_output_folder(output)
    with folder_lock(folder, "run"):
        result = run_stages(
            loaded, folder, exact=exact, plots=plots, time_limit_s=time_limit, progress=_progress()
        )
        if not result.report.satisfied:
            raise UnsatisfiedError(
                result.report.reason or "the plan does not satisfy its specification"
            )
