"""The farm command: a whole day of sorties over many turbines."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from stlmission.cli.base import app, guarded, log

if TYPE_CHECKING:
    from stlmission.farm.planning import FarmPlan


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
    from stlmission._files import folder_lock, prepare_output_folder
    from stlmission.errors import InputError, UnsatisfiedError
    from stlmission.farm.parsing import load_farm
    from stlmission.farm.planning import farm_plan_document, plan_farm
    from stlmission.pipeline import save_document

    if (after is None) != (event is None):
        raise InputError("--after and --event: expected both or neither")
    loaded = load_farm(mission)
    folder = prepare_output_folder(output)
    with folder_lock(folder, "farm"):
        if after is not None and event is not None:
            from stlmission.artefacts import load_document
            from stlmission.farm.replan import load_farm_event, replan_farm

            names = tuple(s["name"] for s in load_document(after, "farm_plan").data["sorties"])
            happened = load_farm_event(event, loaded, names)
            plan, old = replan_farm(loaded, Path(after), happened, folder, jobs=jobs, say=log)
            save_document(farm_plan_document(plan, old), folder / "farm_plan.json")
        else:
            plan = plan_farm(loaded, folder, jobs=jobs, say=log)
            save_document(farm_plan_document(plan), folder / "farm_plan.json")
        if plots:
            from stlmission.farm.figures import farm_figures

            figures = folder / "figures"
            figures.mkdir(exist_ok=True)
            farm_figures(plan, folder, figures)
        for line in plan_table(plan):
            log(line)
        times = ", ".join(f"{k} {v:.1f} s" for k, v in plan.timings.items())
        log(f"{plan.summary()}")
        log(f"artefacts in {folder}/ ({times})")
        if not plan.within_margin:
            raise UnsatisfiedError("the farm plan is not within its margin: see farm_plan.json")


def plan_table(plan: FarmPlan) -> list[str]:
    """The report per turbine and per sortie, as lines."""
    from stlmission.farm.mission import clock

    lines = ["sortie       drone  turbine  start     end       slot   robustness  verdict"]
    for r in plan.sorties:
        s = r.sortie
        rho = "n/a" if r.robustness_m is None else f"{r.robustness_m:.4f}"
        verdict = (
            "within margin"
            if r.within_margin
            else ("satisfied" if r.satisfied else "NOT satisfied")
        )
        lines.append(
            f"{s.name:12} {s.drone:6} {s.turbine:8} {clock(s.start_s)}  {clock(s.end_s)}  "
            f"{s.duration_s:5.0f}  {rho:>10}  {verdict}"
        )
    lines.append("turbine  sorties  start     end       robustness")
    for t in plan.farm.turbines:
        own = [r for r in plan.sorties if r.sortie.turbine == t.name]
        values = [r.robustness_m for r in own if r.robustness_m is not None]
        rho = f"{min(values):.4f}" if len(values) == len(own) else "n/a"
        lines.append(
            f"{t.name:8} {len(own):7}  {clock(min(r.sortie.start_s for r in own))}  "
            f"{clock(max(r.sortie.end_s for r in own))}  {rho:>10}"
        )
    return lines
