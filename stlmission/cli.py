"""The ``stlmission`` command line: a thin typer layer over the library.

Each command parses its options, loads its inputs, calls one library function and writes
its artefact. Errors are turned into one line on stderr and a documented exit code here
and nowhere else (:func:`stlmission.errors.exit_code_for`). Heavy libraries (casadi,
cvxpy, trimesh, matplotlib) are imported inside the commands, so ``--help`` is instant.
"""

from __future__ import annotations

import functools
import os
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Annotated, Any, TypeVar

import typer

from stlmission import __version__
from stlmission.errors import describe_os_error, exit_code_for

F = TypeVar("F", bound=Callable[..., Any])

app = typer.Typer(
    name="stlmission",
    help=(
        "Plan cooperative multi-drone inspection missions from Signal Temporal Logic "
        "specifications.\n\n"
        "Pipeline: targets -> allocate -> refine -> report -> plot, each stage reading "
        "the previous stage's JSON artefact; 'run' does it all. Use '-' for stdin/stdout. "
        "Exit codes: 0 ok, 1 internal error, 2 bad input, 3 infeasible, 4 spec not satisfied, "
        "5 environment (I/O, permissions, disk full, broken pipe)."
    ),
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)


class _Options:
    """Global options, set by the callback for the command that follows."""

    debug = False
    verbosity = 1


def log(message: str, level: int = 1) -> None:
    """Progress and summaries go to stderr, so stdout stays clean for artefacts."""
    if _Options.verbosity >= level:
        print(message, file=sys.stderr, flush=True)


def guarded(command: F) -> F:
    """Map every error of ``command`` to one line on stderr and its exit code."""

    @functools.wraps(command)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            return command(*args, **kwargs)
        except typer.Exit:
            raise
        except KeyboardInterrupt:
            print("stlmission: interrupted", file=sys.stderr)
            raise typer.Exit(130) from None
        except Exception as exc:
            if _Options.debug:
                raise
            code = exit_code_for(exc)
            if isinstance(exc, BrokenPipeError):
                from stlmission._files import silence_stdout

                silence_stdout()  # or the interpreter's last flush fails again, noisily
            if code == 1:
                message = f"internal error: {type(exc).__name__}: {exc} (rerun with --debug)"
            elif isinstance(exc, (OSError, MemoryError)):
                message = describe_os_error(exc) if isinstance(exc, OSError) else "out of memory"
            else:
                message = str(exc)
            print(f"stlmission: error: {message}", file=sys.stderr)
            raise typer.Exit(code) from None

    return wrapper  # type: ignore[return-value]


@app.callback(invoke_without_command=True)
def main_options(
    ctx: typer.Context,
    version: Annotated[
        bool,
        typer.Option(
            "--version",
            help="Print the version (with -v: also Python's and the numeric libraries').",
        ),
    ] = False,
    debug: Annotated[bool, typer.Option("--debug", help="Show tracebacks of errors.")] = False,
    verbose: Annotated[int, typer.Option("-v", "--verbose", count=True, help="More output.")] = 0,
    quiet: Annotated[bool, typer.Option("-q", "--quiet", help="Only errors on stderr.")] = False,
) -> None:
    """Global options."""
    _Options.debug = debug
    _Options.verbosity = 0 if quiet else 1 + verbose
    if version:
        print(f"stlmission {__version__}")
        if verbose:
            from stlmission.artefacts.documents import library_versions

            for name, installed in library_versions().items():
                print(f"  {name} {installed}")
        raise typer.Exit()
    if ctx.invoked_subcommand is None:
        print("stlmission: error: missing command (see 'stlmission --help')", file=sys.stderr)
        raise typer.Exit(2)


InputPath = Annotated[str, typer.Argument(help="Input file, or '-' for stdin.")]
OutputPath = Annotated[str, typer.Option("-o", "--output", help="Output file, or '-' for stdout.")]


def _save(document: Any, path: str | Path) -> None:
    """Write a validated artefact atomically (``-``: stdout)."""
    from stlmission.artefacts import dumps
    from stlmission.artefacts.io import write_text_atomic

    write_text_atomic(dumps(document.data), path)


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


# -- command: spec (STL formula of a mission)


def _load_scene(path: str) -> Any:
    """A scene from a mission YAML (extracting its targets) or from any later artefact."""
    from stlmission.artefacts import load_document
    from stlmission.scene import Scene

    if path != "-" and Path(path).suffix.lower() in (".yaml", ".yml"):
        from stlmission.geometry import extract_scene
        from stlmission.mission import load_mission

        return extract_scene(load_mission(path))
    doc = load_document(path)
    body = doc.data if doc.kind == "targets" else doc.data.get("scene")
    if body is None:
        from stlmission.errors import ArtefactError

        raise ArtefactError(f"{path}: a {doc.kind} artefact holds no scene")
    return Scene.from_dict(body, path)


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
    from stlmission.spec import build_spec, formula_tree

    if fmt not in ("text", "json"):
        raise InputError(f"--format: expected text or json, got {fmt!r}")
    mission_spec = build_spec(_load_scene(source))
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
    from stlmission.refine import RefineSettings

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


def _check_time_limit(time_limit: float | None) -> None:
    from stlmission.errors import InputError

    if time_limit is not None and not 0 < time_limit < float("inf"):
        raise InputError(f"--time-limit: expected a positive number of seconds, got {time_limit}")


def _progress() -> Callable[[str], None] | None:
    return (lambda line: log(line)) if _Options.verbosity >= 1 else None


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
    from stlmission.mission import load_mission

    _check_time_limit(time_limit)
    loaded = load_mission(mission)
    folder = prepare_output_folder(output)
    with folder_lock(folder, "run"):
        _run_chain(loaded, folder, exact=exact, plots=plots, time_limit=time_limit)


def _run_chain(
    loaded: Any, folder: Path, *, exact: bool, plots: bool, time_limit: float | None
) -> None:
    """The stages of ``run``, once the output folder is locked."""
    import time

    from stlmission.errors import UnsatisfiedError
    from stlmission.pipeline import allocate_stage, refine_stage, report_stage, targets_stage

    times: dict[str, float] = {}

    def stage(name: str, started: float) -> None:
        times[name] = time.perf_counter() - started
        log(f"[{name}] done in {times[name]:.1f} s")

    started = time.perf_counter()
    scene, targets_doc = targets_stage(loaded)
    _save(targets_doc, folder / "targets.json")
    stage("targets", started)
    log(f"  {scene.summary()}")
    started = time.perf_counter()
    alloc, alloc_doc = allocate_stage(scene, targets_doc, exact=exact)
    _save(alloc_doc, folder / "allocation.json")
    stage("allocate", started)
    log(f"  {alloc.summary()}")
    started = time.perf_counter()
    settings = None
    if time_limit is not None:
        from stlmission.refine import RefineSettings

        solver = loaded.solver
        settings = RefineSettings(
            max_iterations=solver.max_iterations,
            smoothing=solver.smoothing,
            time_limit_s=time_limit,
        )
    plan, plan_doc = refine_stage(alloc, alloc_doc, settings, progress=_progress())
    _save(plan_doc, folder / "plan.json")
    stage("refine", started)
    started = time.perf_counter()
    result, report_doc = report_stage(plan, plan_doc)
    _save(report_doc, folder / "report.json")
    stage("report", started)
    if plots:
        from stlmission.plots import make_figures

        started = time.perf_counter()
        figures = folder / "figures"
        figures.mkdir(exist_ok=True)
        make_figures(plan, figures)
        stage("plot", started)
    log(f"{plan.summary()}")
    log(f"report: {result.summary()}")
    log(f"artefacts in {folder}/ (total {sum(times.values()):.1f} s)")
    if not result.satisfied:
        raise UnsatisfiedError(result.reason or "the plan does not satisfy its specification")


# -- command: report / plot


def _load_plan(path: str) -> tuple[Any, Any]:
    """The plan artefact at ``path`` and its typed Plan."""
    from stlmission.api import with_mesh_folder
    from stlmission.artefacts import load_document
    from stlmission.errors import ArtefactError
    from stlmission.plan import Plan

    doc = load_document(path, "plan")
    try:
        plan = Plan.from_dict(doc.data, path)
    except (KeyError, ValueError) as exc:
        raise ArtefactError(f"{path}: not a usable plan: {exc}") from None
    return doc, with_mesh_folder(plan, path)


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
    from stlmission.pipeline import report_stage
    from stlmission.report import REPORT_FORMATS, render

    if fmt not in REPORT_FORMATS:
        raise InputError(f"--format: expected one of {', '.join(REPORT_FORMATS)}, got {fmt!r}")
    if not rate_hz > 0:
        raise InputError(f"--rate-hz: expected a rate > 0, got {rate_hz:g}")
    doc, loaded = _load_plan(plan)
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
    from stlmission.plots import FIGURE_FORMATS, make_figures

    if fmt not in FIGURE_FORMATS:
        raise InputError(f"--format: expected one of {', '.join(FIGURE_FORMATS)}, got {fmt!r}")
    from stlmission._files import prepare_output_folder

    _, loaded = _load_plan(plan)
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
        str, typer.Option("--format", "-f", help="csv (timed trajectory) or qgc (.plan).")
    ] = "csv",
    rate_hz: Annotated[str, typer.Option("--rate-hz", help="CSV sample rate, Hz.")] = "20",
    frame: Annotated[str, typer.Option("--frame", help="CSV frame: enu or ned.")] = "enu",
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
        typer.Option("--home-z-m", help="qgc: local z of the launch point (default: start z)."),
    ] = None,
    firmware: Annotated[
        str, typer.Option("--firmware", help="qgc: px4, ardupilot or generic.")
    ] = "px4",
) -> None:
    """Export flight plans: one CSV trajectory or QGroundControl .plan per drone.

    Example: stlmission export out/plan.json --format qgc --origin 47.39,8.54,488 -o qgc/
    """
    from stlmission.export import GeodeticOrigin, QgcOptions, export_plan

    rate = _export_number("--rate-hz", rate_hz)
    head = _export_number("--heading", heading)
    tol = _export_number("--tolerance-m", tolerance_m)
    takeoff = _export_number("--takeoff-alt-m", takeoff_alt_m)
    assert rate is not None and head is not None and tol is not None and takeoff is not None
    geo = GeodeticOrigin.parse(origin) if origin is not None else None
    options = QgcOptions(
        tolerance_m=tol,
        takeoff_alt_m=takeoff,
        home_z_m=_export_number("--home-z-m", home_z_m),
        firmware=firmware,
    )
    result = export_plan(
        _load_plan(plan)[1],
        format,
        output,
        rate_hz=rate,
        frame=frame,
        origin=geo,
        heading_deg=head,
        qgc=options,
    )
    log(result.summary())


# -- command: replan / simulate


@app.command()
@guarded
def replan(
    plan: InputPath,
    event: Annotated[str, typer.Option("--event", help="Event YAML file (see docs).")],
    output: OutputPath,
) -> None:
    """Continue a plan after an event: re-allocate the unfinished tasks among the drones
    still flying, from their current states, and re-optimise the time left.

    Exit 4 (plan still written) when some tasks cannot be done any more or the new plan
    misses the threshold. Example: stlmission replan plan.json --event e.yaml -o plan2.json
    """
    from stlmission.errors import UnsatisfiedError
    from stlmission.replan import load_event, replan_stage

    doc, loaded = _load_plan(plan)
    parsed = load_event(event)
    progress = log if _Options.verbosity >= 2 else None
    result, new_doc = replan_stage(doc, loaded, parsed, progress=progress, source=event)
    _save(new_doc, output)
    log(result.summary())
    if result.info.get("warning"):
        log(result.info["warning"]["message"])
    if result.impossible:
        raise UnsatisfiedError(
            "the remaining mission cannot be satisfied: cannot be done: "
            + "; ".join(f"{k} ({v})" for k, v in result.impossible.items())
            + f"; plan for the rest written to {output}"
        )
    if not result.plan.satisfied:
        raise UnsatisfiedError(result.plan.reason or "the new plan does not satisfy its spec")


@app.command()
@guarded
def simulate(
    plan: InputPath,
    output: OutputPath,
    events: Annotated[
        str | None, typer.Option("--events", help="Scenario YAML: disturbances, events, triggers.")
    ] = None,
    seed: Annotated[
        int | None, typer.Option("--seed", help="Seed of the wind gusts (default: scenario's).")
    ] = None,
    no_replan: Annotated[
        bool, typer.Option("--no-replan", help="Record triggers but never replan (baseline).")
    ] = False,
) -> None:
    """Fly a plan on a disturbed closed-loop model, monitor its robustness online and
    replan on triggers. Exit 4 when the flown trace violates the spec (artefact still
    written). Example: stlmission simulate plan.json --events scenarios/x.yaml -o sim.json
    """
    from stlmission.errors import InputError, UnsatisfiedError
    from stlmission.simulate import Scenario, load_scenario, simulate_stage

    if seed is not None and seed < 0:
        raise InputError(f"--seed: expected an integer >= 0, got {seed}")
    doc, loaded = _load_plan(plan)
    scenario = load_scenario(events) if events is not None else Scenario(name="nominal")
    result, sim_doc = simulate_stage(
        doc,
        loaded,
        scenario,
        seed=seed,
        replanning=not no_replan,
        progress=log if _Options.verbosity >= 2 else None,
        source=events or "<scenario>",
        warn=log,
    )
    _save(sim_doc, output)
    log(result.summary())
    if not result.satisfied:
        raise UnsatisfiedError(
            f"the flown trace violates the specification (robustness "
            f"{result.final_robustness:.4g}); see {output}"
        )


# -- command: fly (the plan on a rotorpy multirotor model)


@app.command()
@guarded
def fly(
    plan: InputPath,
    output: OutputPath,
    vehicle: Annotated[
        str,
        typer.Option(
            "--vehicle", help="crazyflie, hummingbird, inspection, or a parameter YAML file."
        ),
    ] = "crazyflie",
    wind: Annotated[
        str,
        typer.Option(
            "--wind", help="none, constant:VX,VY,VZ or dryden:MEAN,INTENSITY[,HEADING_DEG] (m/s)."
        ),
    ] = "none",
    seed: Annotated[int, typer.Option("--seed", help="Seed of the wind gusts.")] = 0,
    rate_hz: Annotated[
        float, typer.Option("--rate-hz", help="Control, simulation and sample rate (Hz).")
    ] = 100.0,
    integrator: Annotated[
        str, typer.Option("--integrator", help="rk4 (fixed step) or rk45 (rotorpy's own step).")
    ] = "rk4",
    plots: Annotated[
        str | None,
        typer.Option("--plots", help="Folder for figures: planned vs flown, error, robustness."),
    ] = None,
) -> None:
    """Fly every drone of a plan on rotorpy's quadrotor model with its SE(3) controller,
    in wind, and evaluate the exact robustness of the plan's formula on the flown
    trajectory. Needs the fly extra (pip install '.[fly]').

    Exit 3 when a drone's limits need more thrust or tilt than the vehicle has, 4 when
    the flown trajectory violates the spec (artefact still written).
    Example: stlmission fly plan.json --wind dryden:2,0.5 --seed 1 -o flight.json
    """
    from stlmission.errors import InputError, UnsatisfiedError
    from stlmission.fly import require_rotorpy

    require_rotorpy()
    from stlmission.fly.flight import INTEGRATORS, FlightOptions, fly_stage
    from stlmission.fly.vehicle import load_vehicle
    from stlmission.fly.wind import parse_wind

    if seed < 0:
        raise InputError(f"--seed: expected an integer >= 0, got {seed}")
    if not 10.0 <= rate_hz <= 2000.0:
        raise InputError(f"--rate-hz: expected a rate in [10, 2000] Hz, got {rate_hz:g}")
    if integrator not in INTEGRATORS:
        raise InputError(
            f"--integrator: expected one of {', '.join(INTEGRATORS)}, got {integrator!r}"
        )
    options = FlightOptions(rate_hz, parse_wind(wind), seed, integrator)
    chosen = load_vehicle(vehicle)
    doc, loaded = _load_plan(plan)
    progress = log if _Options.verbosity >= 2 else None
    result, flight_doc = fly_stage(doc, loaded, chosen, options, progress)
    _save(flight_doc, output)
    log(result.summary())
    if plots is not None:
        from stlmission.fly.plots import make_flight_figures

        for path in make_flight_figures(loaded, result, Path(plots)):
            log(f"wrote {path}")
    if not result.satisfied:
        raise UnsatisfiedError(
            f"the flown trajectory violates the specification (robustness "
            f"{result.flown_robustness:.4g}); see {output}"
        )


#: Thread-count variables of the BLAS/OpenMP runtimes numpy, scipy and IPOPT's MUMPS use.
BLAS_THREAD_VARIABLES = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")


def main() -> None:
    """Console entry point.

    Linear algebra runs on one thread unless the caller sets these variables: OpenBLAS
    splits its work by thread count, which changes the last digits of a plan (seen
    between 1 and 2 threads), and an artefact must be the same bytes for the same inputs
    on any machine. Our matrices are small, so the extra threads gained little anyway.
    The variables must be set before numpy is first imported, hence here.
    """
    for name in BLAS_THREAD_VARIABLES:
        os.environ.setdefault(name, "1")
    app()


if __name__ == "__main__":  # pragma: no cover
    main()
