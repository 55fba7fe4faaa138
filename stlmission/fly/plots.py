"""Figures of a flight: ``stlmission fly --plots DIR``.

* ``flight_paths``: per view (top x–y, side x–z), the structure, obstacles and named
  tasks, each drone's planned path (dashed) and flown path (solid, same colour), the
  point of its largest tracking error marked;
* ``flight_error``: each drone's tracking error |p_flown − p_ref| over time, with ζ;
* ``flight_robustness``: each clause's exact robustness, planned beside flown, with the
  0 and ζ lines.

Drawn headless with the style of :mod:`stlmission.plots` (fixed fonts, sizes, DPI).
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from stlmission.fly.flight import FlightResult
from stlmission.model.plan import Plan
from stlmission.plot_parts import (
    _figure,
    _mesh_triangles,
    _style,
    _try_mesh,
    draw_scene_2d,
    drone_colours,
    write_png_figures,
)

if TYPE_CHECKING:
    from matplotlib.figure import Figure


def paths_figure(plan: Plan, result: FlightResult) -> Figure:
    """Planned and flown paths over the structure, obstacles and tasks, top and side."""
    colours = drone_colours(plan)
    triangles = _mesh_triangles(_try_mesh(plan, None, None))
    fig = _figure(12.0, 5.5)
    axes = fig.subplots(1, 2)
    for ax, (i, j, label) in zip(axes, ((0, 1, "top view (x–y)"), (0, 2, "side view (x–z)"))):
        draw_scene_2d(ax, plan, triangles, i, j)
        for flight in result.drones:
            c = colours[flight.name]
            ax.plot(
                flight.reference[:, i],
                flight.reference[:, j],
                "--",
                color=c,
                lw=1.0,
                label=f"{flight.name} planned",
                zorder=4,
            )
            ax.plot(
                flight.p[:, i],
                flight.p[:, j],
                "-",
                color=c,
                lw=0.8,
                alpha=0.8,
                label=f"{flight.name} flown",
                zorder=4,
            )
            k = int(np.argmax(flight.error_m))
            ax.plot(flight.p[k, i], flight.p[k, j], "x", color=c, ms=7, zorder=5)
        ax.set_xlabel("xyz"[i] + " (m)")
        ax.set_ylabel("xyz"[j] + " (m)")
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_title(label)
    axes[0].legend(loc="best", fontsize=7)
    fig.suptitle(
        f"planned vs flown ({result.vehicle.name}, wind {result.options.wind.text()}; "
        "x: largest tracking error)"
    )
    return fig


def error_figure(plan: Plan, result: FlightResult) -> Figure:

    colours = drone_colours(plan)
    fig = _figure(8.0, 3.5)
    ax = fig.subplots()
    for flight in result.drones:
        ax.plot(
            flight.t,
            flight.error_m,
            color=colours[flight.name],
            lw=0.9,
            label=f"{flight.name}: max {flight.tracking.max_m:.3g} m, "
            f"RMS {flight.tracking.rms_m:.3g} m",
        )
    ax.axhline(
        result.threshold, color="green", ls="--", lw=0.8, label=f"ζ = {result.threshold:g} m"
    )
    ax.set_xlabel("time (s)")
    ax.set_ylabel("|p flown − p planned| (m)")
    ax.set_title("tracking error")
    ax.legend(loc="best")
    return fig


def robustness_figure(result: FlightResult) -> Figure:

    fig = _figure(max(6.0, 0.5 * len(result.clauses) + 2.0), 4.0)
    ax = fig.subplots()
    x = np.arange(len(result.clauses))

    def value(v: float | None) -> float:
        return np.nan if v is None else v

    planned = [value(c.planned) for c in result.clauses]
    flown = [value(c.flown) for c in result.clauses]
    ax.bar(
        x - 0.2,
        planned,
        0.4,
        label=f"planned (ρ = {result.planned_robustness:.3g})",
        color="#1f77b4",
    )
    ax.bar(x + 0.2, flown, 0.4, label=f"flown (ρ = {result.flown_robustness:.3g})", color="#ff7f0e")
    ax.axhline(0.0, color="red", lw=0.8)
    ax.axhline(result.threshold, color="green", ls="--", lw=0.8, label="ζ")
    ax.set_xticks(x, [c.name for c in result.clauses], rotation=60, ha="right")
    ax.set_ylabel("exact robustness (m)")
    ax.set_title("robustness per clause, planned vs flown")
    ax.legend(loc="best")
    return fig


def make_flight_figures(plan: Plan, result: FlightResult, folder: Path) -> list[Path]:
    """Write the three figures as PNG into ``folder`` (created); returns their paths.

    Each file is written to a temporary name and renamed into place.
    """
    with _style():
        figures: dict[str, Any] = {
            "flight_paths": paths_figure(plan, result),
            "flight_error": error_figure(plan, result),
            "flight_robustness": robustness_figure(result),
        }
        return write_png_figures(figures, folder)
