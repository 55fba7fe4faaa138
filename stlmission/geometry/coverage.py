"""Did each planned sweep inspect its blade side? An independent check on the mesh.

For every blade scan of a plan, the drone that does it is sampled at ``rate_hz`` over its
scan window ``[start, start + dwell]`` (the primitive itself, not the optimiser's
samples), and measured against the blade's *mesh* with trimesh proximity queries, using
nothing of the planner's scan path or tube:

* **distance**: the distance from the drone to the blade surface, its min and max over
  the window, against ``standoff ± tolerance``;
* **span covered**: the span coordinate ``σ = (p − root)·b`` of the samples (the blade
  axis found by segmentation); the sweep covers the window ``[s0, s1]`` when its samples
  reach at or below s0 and at or above s1 (the trajectory is continuous);
* **side**: the nearest surface point ``q`` of each sample; the drone is on the side
  when ``(p − q)/‖p − q‖`` is within ``SIDE_ANGLE_DEG`` of the side's outward normal
  (:func:`~stlmission.geometry.turbine.side_normal`);
* **edge** (leading and trailing scans): ``q`` must lie in the last ``EDGE_FRACTION`` of
  the section's chord at the right end: the blunt nose for the leading edge, the other
  end for the trailing edge (the nose found geometrically,
  :mod:`stlmission.geometry.edges`; on sections too symmetric to tell, e.g. the
  parametric ellipses, the end that faces the side's normal).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import trimesh

from stlmission.geometry.edges import section_nose
from stlmission.geometry.structure_model import BladeGeometry, StructureModel
from stlmission.geometry.turbine import side_normal
from stlmission.model.plan import fine_samples

SIDE_ANGLE_DEG = 60.0
EDGE_FRACTION = 0.15
#: Span stations per metre at which the chord ends are found (interpolated in between).
_CHORD_STATIONS = 41


@dataclass(frozen=True)
class SideCoverage:
    """What the drone doing one scan did, measured on the mesh."""

    scan: str
    blade: int
    side: str
    drone: str
    samples: int
    min_distance_m: float
    max_distance_m: float
    standoff_m: float
    tolerance_m: float
    span_window_m: tuple[float, float]
    span_reached_m: tuple[float, float]
    on_side_fraction: float
    on_edge_fraction: float | None

    @property
    def covered_fraction(self) -> float:
        """Fraction of the span window between the lowest and highest span reached."""
        s0, s1 = self.span_window_m
        lo, hi = max(s0, self.span_reached_m[0]), min(s1, self.span_reached_m[1])
        return max(0.0, hi - lo) / (s1 - s0)

    @property
    def in_band(self) -> bool:
        low = self.standoff_m - self.tolerance_m - 1e-6
        return low <= self.min_distance_m and self.max_distance_m <= (
            self.standoff_m + self.tolerance_m + 1e-6
        )

    @property
    def passed(self) -> bool:
        s0, s1 = self.span_window_m
        covers = self.span_reached_m[0] <= s0 + 1e-6 and self.span_reached_m[1] >= s1 - 1e-6
        edge_ok = self.on_edge_fraction is None or self.on_edge_fraction == 1.0
        return self.in_band and covers and self.on_side_fraction == 1.0 and edge_ok

    def row(self) -> str:
        edge = "-" if self.on_edge_fraction is None else f"{100 * self.on_edge_fraction:.0f} %"
        return (
            f"{self.scan:<18} {self.drone:<5} d {self.min_distance_m:7.3f} .. "
            f"{self.max_distance_m:7.3f} m (band {self.standoff_m - self.tolerance_m:g}.."
            f"{self.standoff_m + self.tolerance_m:g})  span {self.span_reached_m[0]:7.2f} .. "
            f"{self.span_reached_m[1]:7.2f} m of {self.span_window_m[0]:g}.."
            f"{self.span_window_m[1]:g}"
            f" ({100 * self.covered_fraction:.1f} %)  side {100 * self.on_side_fraction:.0f} %"
            f"  edge {edge}  {'ok' if self.passed else 'FAIL'}"
        )


def _chord_ends(
    blade: BladeGeometry, spans: np.ndarray, normal: np.ndarray, side: str
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per span station: the unit chord direction pointing to the scanned edge, the
    edge's coordinate along it and the chord length (sections relative to A(s))."""
    from trimesh.intersections import mesh_plane

    directions, ends, chords = [], [], []
    for s in spans:
        origin = blade.root + s * blade.direction
        pts = mesh_plane(blade.mesh, blade.direction, origin).reshape(-1, 3) - origin
        inplane = pts - np.outer(pts @ blade.direction, blade.direction)
        e = np.linalg.svd(inplane - inplane.mean(axis=0), full_matrices=False)[2][0]
        e = e if e @ normal >= 0 else -e  # towards the side's normal
        nose = section_nose(blade, float(s), e)  # +1: nose towards e
        if (side == "leading" and nose < 0) or (side == "trailing" and nose > 0):
            e = -e
        t = inplane @ e
        directions.append(e)
        ends.append(float(t.max()))
        chords.append(float(t.max() - t.min()))
    return np.array(directions), np.array(ends), np.array(chords)


def scan_coverage(
    plan: Any, model: StructureModel, rate_hz: float = 100.0
) -> tuple[SideCoverage, ...]:
    """Measure every scan of ``plan`` on the blades of ``model`` (see the module docstring)."""
    fine = fine_samples(plan, rate_hz)
    scene = plan.scene
    windows = {w.task: w for w in plan.windows}
    out = []
    for scan in scene.scans:
        w = windows.get(scan.name)
        if w is None:
            continue
        blade = model.blades[scan.blade - 1]
        mask = (fine.t >= w.start_s - 1e-9) & (fine.t <= w.start_s + scan.dwell_s + 1e-9)
        p = fine.drones[w.drone].p[mask]
        query = trimesh.proximity.ProximityQuery(blade.mesh)
        q, d, _ = query.on_surface(p)
        sigma = (p - blade.root) @ blade.direction
        v = side_normal(model.rotor_axis, blade.direction, scan.side, model.rotation)
        away = (p - q) / np.maximum(d, 1e-12)[:, None]
        on_side = float(np.mean(away @ v >= np.cos(np.radians(SIDE_ANGLE_DEG))))
        edge: float | None = None
        if scan.side in ("leading", "trailing"):
            spans = np.linspace(
                max(sigma.min(), 1e-3), min(sigma.max(), blade.length * 0.999), _CHORD_STATIONS
            )
            dirs, ends, chords = _chord_ends(blade, spans, v, scan.side)
            j = np.clip(np.searchsorted(spans, sigma), 0, len(spans) - 1)
            rel = q - (blade.root + np.outer(sigma, blade.direction))
            along = np.einsum("ij,ij->i", rel, dirs[j])
            edge = float(np.mean(along >= ends[j] - EDGE_FRACTION * chords[j]))
        s0 = scene.mission.blades.span_start_m
        s1 = scene.mission.blades.span_end_m
        out.append(
            SideCoverage(
                scan.name,
                scan.blade,
                scan.side,
                w.drone,
                int(mask.sum()),
                float(d.min()),
                float(d.max()),
                scan.standoff_m,
                scan.tolerance_m,
                (float(s0), float(s1)),
                (float(sigma.min()), float(sigma.max())),
                on_side,
                edge,
            )
        )
    return tuple(out)
