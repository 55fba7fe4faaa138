"""The parts the figures are drawn with: style, colours, the structure and tasks in a
view, time axes, and writing PNG files.

Shared by :mod:`stlmission.plots` (a plan), :mod:`stlmission.fly.plots` (a flight) and
:mod:`stlmission.simulation.plots` (a simulation), so every figure draws the structure,
the named tasks and the deadline the same way.
"""

from __future__ import annotations

import os
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from stlmission.kernel._files import make_temp, prepare_output_folder, remove_stale_temps
from stlmission.kernel.errors import EnvironmentFailure, GeometryError
from stlmission.model.plan import Plan, fine_samples
from stlmission.report import mission_durations, structure_mesh_of

if TYPE_CHECKING:
    import trimesh
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure


#: Resolution of raster output; a figure of w × h inches is (w·DPI) × (h·DPI) pixels.
DPI = 120
#: Most triangles drawn for the structure: more only slow the drawing down.
MAX_MESH_FACES = 6000
_KIND_ORDER = ("workspace", "obstacles", "separation", "pylon", "scan", "home", "extra")
_KIND_COLOURS = {"pylon": "#2ca02c", "scan": "#9467bd"}
_RC: dict[Any, Any] = {
    "font.family": "DejaVu Sans",
    "font.size": 9.0,
    "axes.titlesize": 10.0,
    "axes.labelsize": 9.0,
    "legend.fontsize": 8.0,
    "xtick.labelsize": 8.0,
    "ytick.labelsize": 8.0,
    "figure.dpi": DPI,
    "savefig.dpi": DPI,
    "axes.grid": True,
    "grid.alpha": 0.3,
    "svg.hashsalt": "stlmission",
    "svg.fonttype": "path",
    "pdf.fonttype": 42,
}


@contextmanager
def _style() -> Iterator[None]:
    import matplotlib

    with matplotlib.rc_context(_RC):
        yield


def _figure(width_in: float, height_in: float) -> Figure:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width_in, height_in), dpi=DPI, layout="constrained")
    FigureCanvasAgg(fig)  # headless: the figure draws with Agg whatever the environment
    return fig


def drone_colours(plan: Plan) -> dict[str, Any]:
    """One fixed colour per drone, in fleet order."""
    from matplotlib import colormaps

    cmap = colormaps["tab10"]
    return {d.name: cmap(i % 10) for i, d in enumerate(plan.drones)}


def _box_edges(lo: Sequence[float], hi: Sequence[float]) -> list[list[tuple[float, float, float]]]:
    x0, y0, z0 = lo
    x1, y1, z1 = hi
    corners = [(x, y, z) for x in (x0, x1) for y in (y0, y1) for z in (z0, z1)]
    edges = []
    for i, a in enumerate(corners):
        for b in corners[i + 1 :]:
            if sum(u != v for u, v in zip(a, b)) == 1:
                edges.append([a, b])
    return edges


def _mesh_triangles(mesh: trimesh.Trimesh | None) -> np.ndarray | None:
    if mesh is None:
        return None
    triangles = np.asarray(mesh.triangles, dtype=float)
    if len(triangles) > MAX_MESH_FACES:
        # Every k-th face: deterministic, and dense enough to read the shape.
        triangles = triangles[:: int(np.ceil(len(triangles) / MAX_MESH_FACES))]
    return triangles


def _try_mesh(plan: Plan, mesh: trimesh.Trimesh | None, mesh_path: str | Path | None) -> Any:
    if mesh is not None:
        return mesh

    try:
        return structure_mesh_of(plan, mesh_path)
    except GeometryError:
        if mesh_path is not None:
            raise
        return None


def _trajectory_samples(plan: Plan, rate_hz: float) -> Any:

    return fine_samples(plan, rate_hz)


def _bounds(
    plan: Plan, mesh_triangles: np.ndarray | None, fine: Any
) -> tuple[np.ndarray, np.ndarray]:
    points = [s.p for s in fine.drones.values()]
    for o in plan.scene.obstacles:
        points.append(np.array([o.lo, o.hi]))
    if mesh_triangles is not None:
        points.append(mesh_triangles.reshape(-1, 3))
    stacked = np.concatenate(points)
    lo, hi = stacked.min(axis=0), stacked.max(axis=0)
    pad = 0.05 * float(np.max(hi - lo)) + 1e-9
    return lo - pad, hi + pad


def mission_end_s(plan: Plan, rate_hz: float = 20.0) -> float:
    """When the last drone is back home (the horizon if one never is)."""
    overall = mission_durations(plan, rate_hz).overall_s
    return plan.scene.mission.horizon_s if overall is None else overall


def time_axis(ax: Axes, plan: Plan, end_s: float) -> bool:
    """Time axis to the mission's end, the deadline marked.

    A mission that ends well before its deadline (below 80 % of it) is drawn to its end
    with a margin, and the deadline named at the axis' right edge; else to the deadline,
    drawn as a dashed line. Returns whether the deadline is drawn as that line.
    """
    horizon = plan.scene.mission.horizon_s
    if end_s >= 0.8 * horizon:
        ax.set_xlim(0.0, horizon * 1.03)
        ax.axvline(horizon, color="#d62728", linestyle="--", linewidth=1.2, gid="deadline")
        return True
    ax.set_xlim(0.0, end_s * 1.08)
    ax.annotate(
        f"deadline {horizon:g} s →",
        xy=(1.0, 1.0),
        xycoords="axes fraction",
        xytext=(-2, 2),
        textcoords="offset points",
        ha="right",
        va="bottom",
        color="#d62728",
        fontsize=8,
        gid="deadline",
    )
    return False


_LABEL_BOX = {"boxstyle": "round,pad=0.15", "facecolor": "white", "alpha": 0.7, "linewidth": 0}


def _label_tasks_2d(ax: Axes, plan: Plan, i: int, j: int) -> None:
    """Each pylon target and scan named beside its drawing in the (i, j) view."""
    for t in plan.scene.pylons:
        ax.annotate(
            t.name,
            (t.centre_m[i], t.hi[j]),
            xytext=(0, 2),
            textcoords="offset points",
            ha="center",
            va="bottom",
            fontsize=7,
            color="#1a6e1a",
            bbox=_LABEL_BOX,
            zorder=6,
            gid=f"label:{t.name}",
        )
    for k, s in enumerate(plan.scene.scans):
        # Scans of one side of every blade line up in some views: stagger their names.
        middle = [0.5 * (a + b) for a, b in zip(s.start_m, s.end_m)]
        ax.annotate(
            s.name,
            (middle[i], middle[j]),
            xytext=(3, 3 + 9 * (k % 3)),
            textcoords="offset points",
            ha="left",
            va="bottom",
            fontsize=7,
            color="#5b3a8c",
            bbox=_LABEL_BOX,
            zorder=6,
            gid=f"label:{s.name}",
        )


def draw_scene_2d(ax: Axes, plan: Plan, triangles: np.ndarray | None, i: int, j: int) -> None:
    """The structure, obstacle boxes, pylon targets and scan lines, projected on axes
    ``(i, j)`` (0 = x, 1 = y, 2 = z), each task named beside it."""
    from matplotlib.collections import PolyCollection
    from matplotlib.patches import Rectangle

    scene = plan.scene
    if triangles is not None:
        ax.add_collection(
            PolyCollection(
                list(triangles[:, :, [i, j]]),
                facecolor="0.78",
                edgecolor="none",
                label="structure",
                zorder=1,
            )
        )
    for k, o in enumerate(scene.obstacles):
        ax.add_patch(
            Rectangle(
                (o.lo[i], o.lo[j]),
                o.hi[i] - o.lo[i],
                o.hi[j] - o.lo[j],
                fill=False,
                edgecolor="#d62728",
                alpha=0.35,
                linewidth=0.6,
                label="obstacle boxes" if k == 0 else None,
                zorder=2,
            )
        )
    for k, t in enumerate(scene.pylons):
        ax.add_patch(
            Rectangle(
                (t.lo[i], t.lo[j]),
                t.hi[i] - t.lo[i],
                t.hi[j] - t.lo[j],
                fill=False,
                edgecolor="#2ca02c",
                linewidth=1.2,
                label="pylon targets" if k == 0 else None,
                zorder=3,
            )
        )
    for k, s in enumerate(scene.scans):
        ax.plot(
            [s.start_m[i], s.end_m[i]],
            [s.start_m[j], s.end_m[j]],
            color="#9467bd",
            linestyle="--",
            linewidth=1.2,
            label="scan lines" if k == 0 else None,
            zorder=3,
        )
    _label_tasks_2d(ax, plan, i, j)


def write_png_figures(figures: dict[str, Figure], folder: Path) -> list[Path]:
    """Write each figure as ``<stem>.png`` into ``folder`` (created); returns the paths.

    Each file goes to a temporary name first and is renamed into place.
    """
    prepare_output_folder(folder, "--plots")
    written = []
    for stem, fig in figures.items():
        target = folder / f"{stem}.png"
        remove_stale_temps(folder, target.name)
        fd, tmp = make_temp(folder, target.name)
        os.close(fd)
        try:
            fig.savefig(tmp, format="png", dpi=DPI, metadata={"Software": "stlmission"})
            os.replace(tmp, target)
        except OSError as exc:
            raise EnvironmentFailure(f"{target}: cannot write: {exc.strerror}") from None
        finally:
            Path(tmp).unlink(missing_ok=True)
        written.append(target)
    return written
