"""The coverage figure: every blade side unrolled, span × across, coloured by best GSD.

One panel per blade scan: each surface sample (:mod:`stlmission.camera.coverage`) at its
span coordinate σ = (x − root)·b and its coordinate across the side,
(x − root)·(b × v) (v the side's outward normal: the chord direction for the pressure
and suction sides, the thickness direction for the edges), coloured by the best ground
sampling distance any photo achieves there; samples no photo resolves (holes) are red
crosses. The title gives the covered fraction.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from stlmission.camera.coverage import TaskCoverage


def coverage_figure(plan: Any, coverage: Sequence[TaskCoverage]) -> Figure:
    """The figure of the module docstring (``coverage`` from :func:`plan_coverage`)."""
    import math

    from matplotlib.figure import Figure

    scans = {s.name: s for s in plan.scene.scans}
    rows = [c for c in coverage if c.task in scans]
    cols = min(3, max(1, len(rows)))
    lines = max(1, math.ceil(len(rows) / cols))
    fig = Figure(figsize=(4.2 * cols, 2.6 * lines), layout="constrained")
    top = max((c.required_gsd_mm for c in rows), default=1.0)
    image = None
    for i, c in enumerate(rows):
        ax = fig.add_subplot(lines, cols, i + 1)
        scan = scans[c.task]
        path = scan.path()
        b, root = np.asarray(path.direction), np.asarray(path.origin)
        across = np.cross(b, np.asarray(scan.side_normal))
        rel = c.surface.points - root
        span, side = rel @ b, rel @ across
        seen = np.isfinite(c.best_gsd_mm)
        image = ax.scatter(
            span[seen], side[seen], c=c.best_gsd_mm[seen], s=3, cmap="viridis", vmin=0, vmax=top
        )
        ax.scatter(span[~seen], side[~seen], marker="x", s=8, color="red", linewidths=0.6)
        ax.set_title(f"{c.task}: {100 * c.covered_fraction:.1f} % ({c.drone})")
        ax.set_xlabel("span (m)")
        ax.set_ylabel("across (m)")
    if image is not None:
        fig.colorbar(image, ax=fig.axes, label="best GSD (mm/px); red ×: not resolved")
    return fig
