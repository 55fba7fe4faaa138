"""The farm command: a whole day of sorties over many turbines."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from stlmission.cli.base import app, guarded, log


@app.command()
@guarded
def farm(
    mission: Annotated[str, typer.Argument(help="The farm YAML file.")],
    output: Annotated[str, typer.Option("-o", "--output", help="Folder for every artefact.")],
    jobs: Annotated[
        int, typer.Option("--jobs", "-j", min=1, help="Sorties planned at once (processes).")
    ] = 1,
    plots: Annotated[bool, typer.Option("--plots/--no-plots", help="Draw the figures.")] = True,
    after: Annotated[
        str | None,
        typer.Option(
            "--after", help="Replan the rest of this farm_plan.json's day (with --event)."
        ),
    ] = None,
    event: Annotated[
        str | None,
        typer.Option("--event", help="Event YAML: time, and lost_drone or late_sortie + delay_s."),
    ] = None,
    schedule_only: Annotated[
        bool,
        typer.Option(
            "--schedule-only",
            help="Step 1: only the sorties and the day's schedule (OUTDIR/farm_schedule.json).",
        ),
    ] = False,
    sortie: Annotated[
        str | None,
        typer.Option(
            "--sortie", help="Step 2: plan this sortie of OUTDIR/farm_schedule.json only."
        ),
    ] = None,
    assemble: Annotated[
        bool,
        typer.Option(
            "--assemble", help="Step 3: the farm plan from OUTDIR's schedule and sorties."
        ),
    ] = False,
) -> None:
    """Plan a wind farm's day of battery sorties, each certified.

    Sorties per drone (battery swaps at the stations), every sortie planned and
    certified as a mission, and the farm's own clauses; writes
    farm_plan.json, sorties/<name>/{targets,allocation,plan,report}.json and figures/
    (gantt.png, map.png) into OUTDIR.

    Exit code 0 when every sortie and farm clause holds within margin, 4 when not
    (every artefact is still written), 3 when the farm is infeasible (a task beyond one
    battery, a day too short). Example: stlmission farm missions/farms/nrel5mw_farm10.yaml
    -o out/ --jobs 2

    With --after OUT/farm_plan.json --event EVENT.yaml: the rest of that day after a lost
    drone or a late sortie (sorties that took off before the event are kept; the others
    are scheduled again, and planned again when given to another drone).

    In steps, as a workflow manager's jobs (docs/farm.md): --schedule-only, then
    --sortie NAME for every sortie (in parallel; exit 4 when that sortie is not within
    margin), then --assemble: the same artefacts as one run.
    """
    from stlmission.application.farm import (
        draw_farm_figures,
        farm_plan_document,
        plan_farm,
        replan_farm,
    )
    from stlmission.application.farm_steps import (
        SCHEDULE_FILE,
        assemble_farm,
        plan_sortie,
        schedule_document,
        sortie_names,
    )
    from stlmission.application.stages import save_document
    from stlmission.kernel._files import folder_lock, prepare_output_folder
    from stlmission.kernel.artefacts import load_document
    from stlmission.kernel.errors import InputError, UnsatisfiedError
    from stlmission.model.farm_parsing import load_farm, load_farm_event

    if (after is None) != (event is None):
        raise InputError("--after and --event: expected both or neither")
    if sum((schedule_only, sortie is not None, assemble, after is not None)) > 1:
        raise InputError("--schedule-only, --sortie, --assemble, --after: expected one at most")
    loaded = load_farm(mission)
    folder = prepare_output_folder(output)
    if sortie is not None:
        if sortie not in sortie_names(folder / SCHEDULE_FILE):
            raise InputError(f"--sortie {sortie}: not a sortie of {folder / SCHEDULE_FILE}")
        # Sorties are planned at once into one folder: each job locks its own.
        target = prepare_output_folder(folder / "sorties" / sortie)
        with folder_lock(target, "farm"):
            result = plan_sortie(loaded, folder, sortie)
        rho = "n/a" if result.robustness_m is None else f"{result.robustness_m:.4g}"
        log(f"[farm] sortie {sortie}: robustness {rho} m, artefacts in {target}/")
        if not result.within_margin:
            raise UnsatisfiedError(f"sortie {sortie} is not within its margin: see its report")
        return
    with folder_lock(folder, "farm"):
        if schedule_only:
            doc = schedule_document(loaded, jobs=jobs, say=log)
            save_document(doc, folder / SCHEDULE_FILE)
            log(f"{len(doc.data['sorties'])} sorties scheduled in {folder / SCHEDULE_FILE}")
            return
        if assemble:
            plan = assemble_farm(loaded, folder, jobs=jobs, say=log)
            save_document(farm_plan_document(plan), folder / "farm_plan.json")
        elif after is not None and event is not None:
            names = tuple(s["name"] for s in load_document(after, "farm_plan").data["sorties"])
            happened = load_farm_event(event, loaded, names)
            plan, old = replan_farm(loaded, Path(after), happened, folder, jobs=jobs, say=log)
            save_document(farm_plan_document(plan, old), folder / "farm_plan.json")
        else:
            plan = plan_farm(loaded, folder, jobs=jobs, say=log)
            save_document(farm_plan_document(plan), folder / "farm_plan.json")
        if plots:
            draw_farm_figures(plan, folder)
        for line in plan.table():
            log(line)
        times = ", ".join(f"{k} {v:.1f} s" for k, v in plan.timings.items())
        log(f"{plan.summary()}")
        log(f"artefacts in {folder}/ ({times})")
        if not plan.within_margin:
            raise UnsatisfiedError("the farm plan is not within its margin: see farm_plan.json")
