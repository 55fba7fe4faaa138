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
    """
    from stlmission.application.farm import (
        draw_farm_figures,
        farm_plan_document,
        plan_farm,
        replan_farm,
    )
    from stlmission.application.stages import save_document
    from stlmission.kernel._files import folder_lock, prepare_output_folder
    from stlmission.kernel.artefacts import load_document
    from stlmission.kernel.errors import InputError, UnsatisfiedError
    from stlmission.model.farm_parsing import load_farm, load_farm_event

    if (after is None) != (event is None):
        raise InputError("--after and --event: expected both or neither")
    loaded = load_farm(mission)
    folder = prepare_output_folder(output)
    with folder_lock(folder, "farm"):
        if after is not None and event is not None:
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
