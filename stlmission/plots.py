"""Figures of a plan: ``stlmission plot``.

Five figures, each built by a function that returns a :class:`matplotlib.figure.Figure`
(so tests can inspect the artists) and written by :func:`make_figures`:

* ``trajectories_3d``: the structure mesh (light grey), obstacle boxes (light red
  wireframes), pylon target boxes (green), blade scan lines (purple, dashed), and each
  drone's trajectory in its own colour with start (circle) and home (square) markers;
* ``trajectories_views``: the same seen from the top (x–y) and the sides (x–z, y–z);
* ``robustness``: each clause's robustness over time (:func:`~stlmission.report.
  clause_profiles`), one panel per clause kind, with the 0 and ζ lines;
* ``gantt``: one bar per task window and drone, the flight span of each drone, and the
  deadline ``horizon_s``;

every view names each pylon target and scan beside it (the names of the Gantt chart and
the report), and every time axis runs to the mission's end with the deadline marked
(:func:`time_axis`);
* ``dynamics``: per drone, per-axis |v_j| and |a_j| from a fine re-sampling of the
  primitive against the drone's limits, task windows shaded;
* ``coverage`` (a plan with photos): every blade side unrolled, coloured by the best
  ground sampling distance, holes marked (:mod:`stlmission.camera.figures`).

Figures are drawn with the Agg canvas on :class:`~matplotlib.figure.Figure` objects
(never pyplot, so nothing global changes), inside an ``rc_context`` that fixes fonts,
sizes and DPI: the same plan always gives images of the same pixel size.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from contextlib import suppress
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from stlmission.camera.coverage import plan_coverage
from stlmission.camera.figures import coverage_figure
from stlmission.kernel._files import make_temp, remove_stale_temps
from stlmission.kernel.errors import EnvironmentFailure, GeometryError, InputError
from stlmission.model.plan import Plan
from stlmission.plot_parts import (
    _KIND_COLOURS,
    _KIND_ORDER,
    DPI,
    _bounds,
    _box_edges,
    _figure,
    _mesh_triangles,
    _style,
    _trajectory_samples,
    _try_mesh,
    draw_scene_2d,
    drone_colours,
    mission_end_s,
    time_axis,
    write_png_figures,
)
from stlmission.report import ClauseProfile, clause_profiles, mission_durations

if TYPE_CHECKING:
    import trimesh
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure


FIGURE_FORMATS = ("png", "svg", "pdf")

__all__ = [
    "DPI",
    "FIGURE_FORMATS",
    "build_figures",
    "draw_scene_2d",
    "drone_colours",
    "dynamics_figure",
    "gantt_figure",
    "make_figures",
    "mission_end_s",
    "robustness_figure",
    "time_axis",
    "trajectory_figure",
    "views_figure",
    "write_png_figures",
]


def trajectory_figure(
    plan: Plan, mesh: trimesh.Trimesh | None = None, *, rate_hz: float = 20.0
) -> Figure:
    """3-D view of structure, obstacles, targets, scan lines and trajectories.

    Each drone's trajectory is one line with ``gid == "trajectory:<drone>"``.
    """
    from mpl_toolkits.mplot3d.art3d import (  # type: ignore[import-untyped]
        Line3DCollection,
        Poly3DCollection,
    )

    with _style():
        fig = _figure(8.0, 7.0)
        ax = fig.add_subplot(projection="3d")
        fine = _trajectory_samples(plan, rate_hz)
        triangles = _mesh_triangles(mesh)
        if triangles is not None:
            ax.add_collection3d(
                Poly3DCollection(
                    triangles, facecolor="0.65", edgecolor="none", alpha=0.35, label="structure"
                )
            )
        scene = plan.scene
        if scene.obstacles:
            edges = [e for o in scene.obstacles for e in _box_edges(o.lo, o.hi)]
            ax.add_collection3d(
                Line3DCollection(
                    edges, colors="#d62728", linewidths=0.5, alpha=0.3, label="obstacle boxes"
                )
            )
        if scene.pylons:
            edges = [e for t in scene.pylons for e in _box_edges(t.lo, t.hi)]
            ax.add_collection3d(
                Line3DCollection(edges, colors="#2ca02c", linewidths=1.0, label="pylon targets")
            )
        for i, s in enumerate(scene.scans):
            line = np.array([s.start_m, s.end_m])
            ax.plot(
                line[:, 0],
                line[:, 1],
                line[:, 2],
                color="#9467bd",
                linestyle="--",
                linewidth=1.2,
                label="scan lines" if i == 0 else None,
            )
        for t in scene.pylons:
            ax.text(*t.hi, t.name, fontsize=7, color="#1a6e1a", gid=f"label:{t.name}")
        for s in scene.scans:
            middle = [0.5 * (a + b) for a, b in zip(s.start_m, s.end_m)]
            ax.text(*middle, s.name, fontsize=7, color="#5b3a8c", gid=f"label:{s.name}")
        colours = drone_colours(plan)
        for d in plan.drones:
            p = fine.drones[d.name].p
            colour = colours[d.name]
            ax.plot(
                p[:, 0],
                p[:, 1],
                p[:, 2],
                color=colour,
                linewidth=1.6,
                label=d.name,
                gid=f"trajectory:{d.name}",
            )
            # Start and end are often both home: a ring around a square shows both.
            ax.scatter(
                *p[0],
                facecolors="none",
                edgecolors=[colour],
                marker="o",
                s=110,
                linewidths=1.5,
                depthshade=False,
            )
            ax.scatter(
                *p[-1],
                color=colour,
                marker="s",
                s=28,
                depthshade=False,
                edgecolors="black",
                linewidths=0.5,
            )
        lo, hi = _bounds(plan, triangles, fine)
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
        ax.set_zlim(lo[2], hi[2])
        ax.set_box_aspect(tuple(hi - lo))
        ax.view_init(elev=22, azim=-60)
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
        ax.set_zlabel("z (m)")
        ax.set_title(f"{scene.mission.name}: trajectories (○ start, □ end)")
        ax.legend(loc="upper left", ncols=2)
    return fig


def views_figure(
    plan: Plan, mesh: trimesh.Trimesh | None = None, *, rate_hz: float = 20.0
) -> Figure:
    """Top (x–y) and side (x–z, y–z) views; one trajectory line per drone and panel."""
    with _style():
        fig = _figure(15.0, 5.6)
        axes = fig.subplots(1, 3)
        fine = _trajectory_samples(plan, rate_hz)
        triangles = _mesh_triangles(mesh)
        lo, hi = _bounds(plan, triangles, fine)
        colours = drone_colours(plan)
        names = "xyz"
        titles = ("top view (x–y)", "side view (x–z)", "side view (y–z)")
        scene = plan.scene
        for ax, (i, j), title in zip(axes, ((0, 1), (0, 2), (1, 2)), titles):
            draw_scene_2d(ax, plan, triangles, i, j)
            for d in plan.drones:
                p = fine.drones[d.name].p
                c = colours[d.name]
                ax.plot(
                    p[:, i],
                    p[:, j],
                    color=c,
                    linewidth=1.4,
                    label=d.name,
                    zorder=4,
                    gid=f"trajectory:{d.name}",
                )
                ax.plot(
                    p[0, i],
                    p[0, j],
                    marker="o",
                    markersize=10,
                    markerfacecolor="none",
                    markeredgecolor=c,
                    markeredgewidth=1.5,
                    zorder=5,
                )
                ax.plot(p[-1, i], p[-1, j], marker="s", color=c, markeredgecolor="black", zorder=5)
            ax.set_xlim(lo[i], hi[i])
            ax.set_ylim(lo[j], hi[j])
            ax.set_aspect("equal", adjustable="box")
            ax.set_xlabel(f"{names[i]} (m)")
            ax.set_ylabel(f"{names[j]} (m)")
            ax.set_title(title)
        axes[0].legend(loc="best")
        fig.suptitle(f"{scene.mission.name}: trajectories (○ start, □ end)")
    return fig


def robustness_figure(plan: Plan, profiles: Sequence[ClauseProfile] | None = None) -> Figure:
    """Robustness of each clause over time, one panel per clause kind.

    Each clause is one line with ``gid == "clause:<name>"``; the 0 and ζ lines are
    drawn in every panel.
    """
    if profiles is None:
        profiles = clause_profiles(plan)
    kinds = [k for k in _KIND_ORDER if any(p.kind == k for p in profiles)]
    kinds += sorted({p.kind for p in profiles} - set(kinds))
    with _style():
        fig = _figure(11.0, 1.0 + 2.3 * max(1, len(kinds)))
        axes = fig.subplots(max(1, len(kinds)), 1, sharex=True, squeeze=False)[:, 0]
        for ax, kind in zip(axes, kinds):
            mine = [p for p in profiles if p.kind == kind]
            for p in mine:
                ax.plot(
                    p.times,
                    p.values,
                    linewidth=1.1,
                    gid=f"clause:{p.name}",
                    label=f"{p.name} (ρ = {p.robustness:.3g})",
                )
            ax.axhline(0.0, color="black", linewidth=0.9)
            ax.axhline(
                plan.threshold,
                color="0.25",
                linestyle="-.",
                linewidth=1.0,
                label=f"ζ = {plan.threshold:g}",
            )
            finite = np.concatenate(
                [p.values[np.isfinite(p.values)] for p in mine] or [np.zeros(1)]
            )
            top = max(float(finite.max(initial=0.0)), plan.threshold)
            # A clause far from satisfied (a task not yet near) dwarfs the interesting
            # part around 0 and ζ: clip the bottom at a few times the top, and always
            # show both reference lines.
            bottom = min(max(float(finite.min(initial=0.0)), -3.0 * max(top, 0.1)), 0.0)
            span = max(top - bottom, 0.1)
            ax.set_ylim(bottom - 0.08 * span, top + 0.08 * span)
            ax.set_ylabel("robustness (m)")
            ax.set_title(f"{kind} clauses")
            ax.legend(loc="center left", bbox_to_anchor=(1.01, 0.5), ncols=1 + len(mine) // 9)
        end = mission_end_s(plan)
        for ax in axes:
            time_axis(ax, plan, end)
        axes[-1].set_xlabel("time (s)")
        fig.suptitle(f"{plan.scene.mission.name}: robustness per clause over time")
    return fig


def gantt_figure(plan: Plan, *, rate_hz: float = 20.0) -> Figure:
    """Task windows per drone over time, with each drone's flight span and the deadline.

    Each task window is one bar with ``gid == "task:<task>"``.
    """
    from matplotlib.patches import Patch

    durations = {d.drone: d for d in mission_durations(plan, rate_hz).drones}
    names = [d.name for d in plan.drones]
    horizon = plan.scene.mission.horizon_s
    with _style():
        fig = _figure(11.0, 1.6 + 0.7 * len(names))
        ax = fig.add_subplot()
        for row, name in enumerate(names):
            dur = durations[name]
            end = dur.arrival_home_s if dur.arrival_home_s is not None else horizon
            ax.hlines(row, dur.start_s, end, color="0.6", linewidth=2.0, zorder=1)
            ax.plot(end, row, marker="s", color="0.4", zorder=2)
        for w in plan.windows:
            row = names.index(w.drone) if w.drone in names else len(names)
            colour = _KIND_COLOURS.get(w.kind, "#1f77b4")
            ax.barh(
                row,
                w.end_s - w.start_s,
                left=w.start_s,
                height=0.5,
                color=colour,
                edgecolor="black",
                linewidth=0.5,
                gid=f"task:{w.task}",
                zorder=3,
            )
            ax.text(
                0.5 * (w.start_s + w.end_s),
                row,
                w.task,
                ha="center",
                va="center",
                fontsize=7,
                color="white",
                rotation=0,
                zorder=4,
            )
        deadline_line = time_axis(ax, plan, mission_end_s(plan, rate_hz))
        ax.set_yticks(range(len(names)), names)
        ax.set_ylim(len(names) - 0.4, -0.6)
        ax.set_xlabel("time (s)")
        ax.set_title(f"{plan.scene.mission.name}: tasks per drone")
        handles: list[Any] = [Patch(color=c, label=k) for k, c in _KIND_COLOURS.items()]
        handles.append(
            ax.plot([], [], color="0.6", linewidth=2.0, marker="s", label="flight (□ home)")[0]
        )
        if deadline_line:
            deadline = f"deadline {horizon:g} s"
            handles.append(ax.plot([], [], color="#d62728", linestyle="--", label=deadline)[0])
        ax.legend(handles=handles, loc="lower right", ncols=4)
    return fig


def dynamics_figure(plan: Plan, *, rate_hz: float = 100.0) -> Figure:
    """Per-axis |v_j| and |a_j| of each drone against its limits (dashed)."""
    fine = _trajectory_samples(plan, rate_hz)
    axis_colours = ("#1f77b4", "#ff7f0e", "#2ca02c")
    with _style():
        fig = _figure(12.0, 0.8 + 2.6 * len(plan.drones))
        axes = fig.subplots(len(plan.drones), 2, sharex=True, squeeze=False)
        for row, d in enumerate(plan.drones):
            s = fine.drones[d.name]
            panels: tuple[tuple[Axes, np.ndarray, tuple[float, ...], str], ...] = (
                (axes[row, 0], s.v, d.limits.max_velocity_mps, "|v| (m/s)"),
                (axes[row, 1], s.a, d.limits.max_acceleration_mps2, "|a| (m/s²)"),
            )
            for ax, values, limits, label in panels:
                for w in plan.windows:
                    if w.drone == d.name:
                        ax.axvspan(w.start_s, w.end_s, color="0.9", zorder=0)
                for j, axis in enumerate("xyz"):
                    ax.plot(
                        fine.t,
                        np.abs(values[:, j]),
                        color=axis_colours[j],
                        linewidth=1.0,
                        label=f"{axis}",
                    )
                    ax.axhline(
                        limits[j],
                        color=axis_colours[j],
                        linestyle="--",
                        linewidth=0.9,
                        label=f"limit {axis} {limits[j]:g}",
                    )
                ax.set_ylim(0.0, 1.12 * max(limits))
                ax.set_ylabel(label)
                ax.set_title(f"{d.name}: {label.split(' ')[0]} per axis (tasks shaded)")
                ax.legend(loc="upper right", ncols=2)
        end = mission_end_s(plan)
        for ax in axes.flat:
            time_axis(ax, plan, end)
        axes[-1, 0].set_xlabel("time (s)")
        axes[-1, 1].set_xlabel("time (s)")
        fig.suptitle(f"{plan.scene.mission.name}: speed and acceleration against limits")
    return fig


def build_figures(
    plan: Plan,
    *,
    mesh: trimesh.Trimesh | None = None,
    mesh_path: str | Path | None = None,
    rate_hz: float = 100.0,
) -> dict[str, Figure]:
    """Every figure of :func:`make_figures`, by file stem, without writing anything."""
    structure = _try_mesh(plan, mesh, mesh_path)
    figures = {
        "trajectories_3d": trajectory_figure(plan, structure),
        "trajectories_views": views_figure(plan, structure),
        "robustness": robustness_figure(plan),
        "gantt": gantt_figure(plan),
        "dynamics": dynamics_figure(plan, rate_hz=rate_hz),
    }
    if plan.photos and plan.scene.scans:
        # Drawn where the mission's own mesh file is found (the segmented structure).
        with suppress(GeometryError):
            figures["coverage"] = coverage_figure(plan, plan_coverage(plan))
    return figures


def make_figures(
    plan: Plan,
    out_dir: str | Path,
    fmt: str = "png",
    *,
    mesh: trimesh.Trimesh | None = None,
    mesh_path: str | Path | None = None,
    rate_hz: float = 100.0,
) -> list[Path]:
    """Draw every figure of ``plan`` into the existing folder ``out_dir``.

    All figures are rendered to temporary files in ``out_dir`` first and renamed into
    place only when every one has been written, so a failure leaves no partial files.

    Returns
    -------
    list of Path
        The files written, in a fixed order.
    """
    if fmt not in FIGURE_FORMATS:
        raise ValueError(f"Expected a format in {FIGURE_FORMATS}, got {fmt!r}.")
    folder = Path(out_dir)
    if not folder.is_dir():
        raise InputError(f"{folder}: the folder does not exist")
    figures = build_figures(plan, mesh=mesh, mesh_path=mesh_path, rate_hz=rate_hz)
    # Dates in the metadata would make the files differ from run to run.
    choices: dict[str, dict[str, Any]] = {
        "png": {"Software": "stlmission"},
        "svg": {"Date": None},
        "pdf": {"CreationDate": None, "ModDate": None},
    }
    metadata = choices[fmt]
    pending: list[tuple[str, Path]] = []
    try:
        with _style():
            for stem, fig in figures.items():
                # Named and moded as the JSON artefacts' temp files (0644 under umask 022;
                # a killed run's leftovers are removed by the next one).
                remove_stale_temps(folder, f"{stem}.{fmt}")
                fd, tmp = make_temp(folder, f"{stem}.{fmt}")
                os.close(fd)
                pending.append((tmp, folder / f"{stem}.{fmt}"))
                fig.savefig(tmp, format=fmt, dpi=DPI, metadata=metadata)
        for tmp, target in pending:
            try:
                os.replace(tmp, target)
            except OSError as exc:
                raise EnvironmentFailure(f"{target}: cannot write: {exc.strerror}") from None
    finally:
        for tmp, _ in pending:
            Path(tmp).unlink(missing_ok=True)
    return [target for _, target in pending]
