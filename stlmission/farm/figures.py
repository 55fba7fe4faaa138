"""The day at a glance: a Gantt chart of drones x sorties x turbines with the battery
swaps, and a map of the farm with every sortie's path."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from stlmission.farm.results import FarmPlan
from stlmission.model.plan import Plan


def farm_figures(plan: FarmPlan, plans: dict[str, Plan], figures: Path) -> list[Path]:
    """Write ``gantt.png`` and ``map.png`` into ``figures``; ``plans`` are the sorties'
    plans by name."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    farm = plan.farm
    colours = plt.get_cmap("tab20")
    turbine_colour = {t.name: colours(i % 20) for i, t in enumerate(farm.turbines)}
    drones = [d.name for d in farm.fleet]
    t0 = farm.window.start_s
    fig, ax = plt.subplots(figsize=(12, 1.0 + 0.6 * len(drones)))
    for r in plan.sorties:
        s = r.sortie
        row = drones.index(s.drone)
        edge = "black" if r.within_margin else "red"
        ax.barh(
            row,
            s.duration_s / 60,
            left=(s.start_s - t0) / 60,
            color=turbine_colour[s.turbine],
            edgecolor=edge,
        )
        ax.text(
            (s.start_s - t0 + s.duration_s / 2) / 60,
            row,
            s.turbine,
            ha="center",
            va="center",
            fontsize=7,
        )
        if s.swap_start_s is not None:
            swap = farm.station(s.station).swap_s
            ax.barh(
                row,
                swap / 60,
                left=(s.swap_start_s - t0) / 60,
                color="0.6",
                hatch="//",
                edgecolor="0.3",
                height=0.4,
            )
    ax.set_yticks(range(len(drones)), drones)
    ax.invert_yaxis()
    ax.set_xlabel(f"minutes after the window opens ({farm.window.start_s / 3600:05.2f} h)")
    ax.set_title(
        f"{farm.name}: {len(plan.sorties)} sorties, makespan {plan.schedule.makespan_s / 60:.1f} "
        f"min (lower bound {plan.schedule.lower_bound_s / 60:.1f}); grey: battery swaps"
    )
    fig.tight_layout()
    gantt = figures / "gantt.png"
    fig.savefig(gantt, dpi=120)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(9, 7))
    for t in farm.turbines:
        x, y, _ = t.position_m
        ax.plot(x, y, "^", color=turbine_colour[t.name], markersize=10, markeredgecolor="k")
        ax.annotate(t.name, (x, y), textcoords="offset points", xytext=(6, 6), fontsize=8)
    for station in farm.stations:
        pads = np.array(station.pads_m)
        ax.plot(pads[:, 0], pads[:, 1], "ks", markersize=5)
        ax.annotate(
            station.name,
            tuple(pads[0, :2]),
            textcoords="offset points",
            xytext=(6, -12),
            fontsize=8,
        )
    for r in plan.sorties:
        wp = plans[r.sortie.name].drones[0].waypoints
        times = np.linspace(0.0, wp.end_time_s, 400)
        p = np.asarray(wp.evaluate(times).p)
        ax.plot(p[:, 0], p[:, 1], "-", color=turbine_colour[r.sortie.turbine], linewidth=0.8)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(f"{farm.name}: every sortie's path (top view)")
    fig.tight_layout()
    farm_map = figures / "map.png"
    fig.savefig(farm_map, dpi=120)
    plt.close(fig)
    return [gantt, farm_map]
