"""Figures of a simulation: ``stlmission simulate --plots DIR``.

* ``simulation_paths``: top (x–y) and side (x–z) views of the structure and tasks, each
  drone's first plan (dashed) and flown path (solid, same colour), the obstacles that
  appeared (red, named), where a drone was lost (×) and where each replan took over (●);
* ``simulation_timeline``: above, per drone, the first plan's task windows, the flight
  until the drone was lost, the events and the replans (trigger ▲ → start ●); below, the
  monitor's predicted robustness ρ̂ over time with ζ and 0, each replan's certified
  robustness at its start, and the flown trace's final robustness.

Drawn headless with the style of :mod:`stlmission.plots`; time axes end with the mission
and mark its deadline (:func:`stlmission.plots.time_axis`).
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from stlmission.model.events import DelayedDrone, LostDrone, NewObstacle, NewPylon
from stlmission.model.plan import Plan, fine_samples
from stlmission.plot_parts import (
    _KIND_COLOURS,
    _figure,
    _mesh_triangles,
    _style,
    _try_mesh,
    draw_scene_2d,
    drone_colours,
    mission_end_s,
    time_axis,
    write_png_figures,
)
from stlmission.simulation.results import SimulationResult

if TYPE_CHECKING:
    from matplotlib.figure import Figure


_EVENT_COLOURS = {
    "lost": "black",
    "delay": "#8c564b",
    "obstacle": "#d62728",
    "pylon_task": "#2ca02c",
    "gust": "#17becf",
}


def _first_plan(result: SimulationResult) -> Plan:
    if result.first_plan is None:
        raise ValueError("Expected a simulation result that keeps its first plan.")
    return result.first_plan


def _sample_at(result: SimulationResult, name: str, t: float) -> np.ndarray:
    k = int(np.clip(np.searchsorted(result.times, t - 1e-9), 0, len(result.times) - 1))
    position: np.ndarray = result.positions[name][k]
    return position


def paths_figure(result: SimulationResult) -> Figure:
    """Planned and flown paths with what happened on the way, top and side views."""
    from matplotlib.patches import Rectangle

    plan = _first_plan(result)
    colours = drone_colours(plan)
    planned = fine_samples(plan, 20.0)
    triangles = _mesh_triangles(_try_mesh(plan, None, None))
    fig = _figure(12.0, 5.5)
    axes = fig.subplots(1, 2)
    for ax, (i, j, title) in zip(axes, ((0, 1, "top view (x–y)"), (0, 2, "side view (x–z)"))):
        draw_scene_2d(ax, plan, triangles, i, j)
        for name, flown in result.positions.items():
            c = colours[name]
            ref = planned.drones[name].p
            ax.plot(ref[:, i], ref[:, j], "--", color=c, lw=1.0, label=f"{name} planned")
            lost = result.lost_at.get(name)
            upto = len(result.times) if lost is None else int(np.searchsorted(result.times, lost))
            ax.plot(
                flown[: upto + 1, i],
                flown[: upto + 1, j],
                "-",
                color=c,
                lw=1.3,
                label=f"{name} flown",
                gid=f"flown:{name}",
                zorder=4,
            )
            if lost is not None:
                p = _sample_at(result, name, lost)
                ax.plot(p[i], p[j], "X", color="black", ms=9, zorder=6, gid=f"lost:{name}")
                ax.annotate(
                    f"{name} lost at {lost:g} s",
                    (p[i], p[j]),
                    xytext=(5, -10),
                    textcoords="offset points",
                    fontsize=7,
                )
        for record in result.replans:
            if record.plan is None or record.superseded:
                continue
            for name in result.positions:
                if name in record.lost_drones:
                    continue
                p = _sample_at(result, name, record.start_time_s)
                ax.plot(p[i], p[j], "o", color=colours[name], mec="black", ms=6, zorder=6)
        for event in result.events:
            what = event.what
            if isinstance(what, NewObstacle):
                ax.add_patch(
                    Rectangle(
                        (what.lo[i], what.lo[j]),
                        what.hi[i] - what.lo[i],
                        what.hi[j] - what.lo[j],
                        facecolor="#d62728",
                        alpha=0.35,
                        edgecolor="#d62728",
                        zorder=5,
                        gid=f"new_obstacle:{what.name}",
                    )
                )
                ax.annotate(
                    f"{what.name} ({event.time_s:g} s)",
                    (what.hi[i], what.hi[j]),
                    fontsize=7,
                    color="#a01010",
                )
            elif isinstance(what, NewPylon):
                c = what.centre_m
                ax.plot(c[i], c[j], "s", color="#2ca02c", mfc="none", ms=8, zorder=5)
                ax.annotate(
                    f"{what.name} (added {event.time_s:g} s)",
                    (c[i], c[j]),
                    fontsize=7,
                    color="#1a6e1a",
                )
        ax.set_xlabel("xyz"[i] + " (m)")
        ax.set_ylabel("xyz"[j] + " (m)")
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_title(title)
    axes[0].legend(loc="best", fontsize=7)
    verdict = result.verdict()
    fig.suptitle(
        f"{result.mission}, scenario {result.scenario.name!r}: first plan vs flown "
        f"(● a replan takes over; flown trace {verdict}, ρ = {result.final_robustness:.3g})"
    )
    return fig


def timeline_figure(result: SimulationResult) -> Figure:
    """Tasks, events and replans per drone over time, above the monitored robustness."""
    plan = _first_plan(result)
    names = list(result.positions)
    horizon = plan.scene.mission.horizon_s
    fig = _figure(12.0, 3.0 + 0.6 * len(names) + 3.0)
    top, bottom = fig.subplots(
        2, 1, sharex=True, gridspec_kw={"height_ratios": [1.0 + 0.4 * len(names), 2.0]}
    )
    # The windows flown: the first plan's until the first adopted replan starts, then
    # each adopted replan's from its start (pale: the first plan's that were replaced).
    adopted = [r for r in result.replans if r.plan is not None and not r.superseded]
    starts = [r.start_time_s for r in adopted] + [np.inf]
    stages = [(plan, 0.0, starts[0])] + [
        (r.plan, r.start_time_s, starts[i + 1]) for i, r in enumerate(adopted) if r.plan
    ]
    for row, name in enumerate(names):
        lost = result.lost_at.get(name)
        top.hlines(row, 0.0, horizon if lost is None else lost, color="0.6", lw=2.0, zorder=1)
        for w in plan.windows:
            if w.drone == name and w.end_s > starts[0]:
                top.barh(
                    row,
                    w.end_s - w.start_s,
                    left=w.start_s,
                    height=0.4,
                    alpha=0.15,
                    color=_KIND_COLOURS.get(w.kind, "#1f77b4"),
                    zorder=2,
                )
        for stage_plan, begin, until in stages:
            for w in stage_plan.windows:
                if w.drone != name or not begin - 1e-9 <= w.start_s < until:
                    continue
                top.barh(
                    row,
                    w.end_s - w.start_s,
                    left=w.start_s,
                    height=0.4,
                    alpha=0.8,
                    color=_KIND_COLOURS.get(w.kind, "#1f77b4"),
                    zorder=2,
                    gid=f"window:{w.task}",
                )
                top.text(
                    0.5 * (w.start_s + w.end_s),
                    row - 0.3,
                    w.task,
                    ha="center",
                    va="bottom",
                    fontsize=6,
                    clip_on=True,
                )
    for event in result.events:
        what = event.what
        kind = getattr(type(what), "__json_tag__", ("type", type(what).__name__.lower()))[1]
        colour = _EVENT_COLOURS.get(kind, "0.3")
        top.axvline(event.time_s, color=colour, lw=1.0, ls=":", zorder=3, gid="event")
        bottom.axvline(event.time_s, color=colour, lw=1.0, ls=":", zorder=1)
        who = what.drone if isinstance(what, LostDrone | DelayedDrone) else None
        y = names.index(who) if who in names else -0.5
        label = f"{kind}" + (f" {who}" if who else "")
        top.annotate(
            label,
            (event.time_s, y),
            xytext=(2, 6),
            textcoords="offset points",
            fontsize=7,
            color=colour,
            rotation=30,
        )
    for record in result.replans:
        y = len(names) - 0.4
        style = "0.5" if record.superseded or record.plan is None else "black"
        top.annotate(
            "",
            xy=(record.start_time_s, y),
            xytext=(record.trigger_time_s, y),
            arrowprops={"arrowstyle": "->", "color": style},
        )
        top.plot(record.trigger_time_s, y, "^", color=style, ms=6, gid="replan")
        top.plot(record.start_time_s, y, "o", color=style, ms=5)
    top.set_yticks([*range(len(names)), len(names) - 0.4], [*names, "replans"])
    top.set_ylim(len(names) - 0.1, -0.9)
    top.set_title(f"{result.mission}, scenario {result.scenario.name!r}: tasks, events, replans")
    _robustness_panel(bottom, result, plan.threshold)
    ends = [mission_end_s(r.plan) for r in result.replans if r.plan is not None]
    end = max([mission_end_s(plan), *ends])
    for ax in (top, bottom):
        time_axis(ax, plan, min(horizon, end))
    return fig


def _robustness_panel(bottom: Any, result: SimulationResult, threshold: float) -> None:
    """The monitor's ρ̂ over time, the triggers, each replan's certified robustness at its
    start, ζ, 0 and the flown trace's final robustness."""
    adopted = [r for r in result.replans if r.plan is not None and not r.superseded]
    values = [rho for _, rho in result.monitored]
    certified = [(r.start_time_s, r.robustness_after) for r in adopted]
    finite = [
        v
        for v in [*values, *(v for _, v in certified), result.final_robustness]
        if v is not None and np.isfinite(v)
    ]
    high = max([threshold, *finite])
    # A drone just lost predicts a far negative ρ̂: clip as the robustness figure does,
    # and draw what is below at the bottom edge.
    low = min(max(min([0.0, *finite]), -3.0 * max(high, 0.1)), 0.0)
    span = max(high - low, 0.1)
    bottom.set_ylim(low - 0.08 * span, high + 0.08 * span)
    if result.monitored:
        t, rho = np.array(result.monitored).T
        bottom.step(
            t,
            np.maximum(rho, low),
            where="post",
            color="#1f77b4",
            lw=1.2,
            gid="monitor",
            label="predicted robustness ρ̂ (monitor)",
        )
    for trigger in result.triggers:
        rho_hat = trigger.predicted_robustness
        value = low if rho_hat is None or not np.isfinite(rho_hat) else max(rho_hat, low)
        bottom.plot(trigger.time_s, value, "^", color="#ff7f0e", ms=6, gid="trigger")
    if certified:
        bottom.plot(
            [t for t, _ in certified],
            [v for _, v in certified],
            "o",
            color="black",
            label="replan: certified robustness",
            zorder=4,
        )
    bottom.axhline(threshold, color="0.25", ls="-.", lw=1.0, label=f"ζ = {threshold:g}")
    bottom.axhline(0.0, color="black", lw=0.9)
    bottom.axhline(
        result.final_robustness,
        color="#9467bd",
        ls="--",
        lw=1.0,
        label=f"flown trace: ρ = {result.final_robustness:.3g}",
    )
    bottom.set_ylabel("robustness (m)")
    bottom.set_xlabel("time (s)")
    bottom.legend(loc="best", fontsize=7)


def make_simulation_figures(result: SimulationResult, folder: Path) -> list[Path]:
    """Write the figures as PNG into ``folder`` (created); returns their paths."""
    with _style():
        figures = {
            "simulation_paths": paths_figure(result),
            "simulation_timeline": timeline_figure(result),
        }
        return write_png_figures(figures, folder)
