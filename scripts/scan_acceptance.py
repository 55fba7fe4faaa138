"""Blade-scan acceptance of issue #18: every requested side swept over its whole span
window, on the right side and edge, at standoff ± tolerance from the real surface at
every 100 Hz sample.

Plans the NREL 5-MW (parametric, ``missions/nrel5mw_3uav.yaml``), the IEA 15-MW as the
parametric model and the IEA 15-MW mesh (``missions/iea15_mesh_4uav.yaml``), each with
the rotor yawed to 0° and to 75° (homes turned with the rotor, workspace widened to a
square), then measures every sweep on the structure's mesh with
:func:`stlmission.geometry.coverage.scan_coverage` (independent of the planner's scan
path and tube) and prints one row per side. The mesh mission parks its rotor
(``structure.mesh.rotor_azimuth_deg``); the parametric IEA model is parked at the same
azimuth, and for the mesh the azimuth of each blade's tip vertex on the measured
(parked) mesh is printed, so the park itself is checked on the mesh too::

    python scripts/scan_acceptance.py            # all six cases (several minutes)
    python scripts/scan_acceptance.py --only iea_mesh_0
"""

from __future__ import annotations

import argparse
import copy
import math
import time
from pathlib import Path
from typing import Any

import yaml

ROOT = Path(__file__).resolve().parents[1]
MISSIONS = ROOT / "missions"

#: The IEA 15-MW reference turbine as the parametric model (IEA-15-240-RWT: hub 150 m,
#: 117 m blades with 5.2 m root and 5.77 m maximum chord at 27 m, tower Ø 10 → 6.5 m,
#: hub 10 m upwind of the tower axis; the nacelle box as in the mesh).
IEA_PARAMETRIC = {
    "position_m": [0.0, 0.0, 0.0],
    "hub_height_m": 150.0,
    "tower_base_radius_m": 5.0,
    "tower_top_radius_m": 3.25,
    "nacelle_size_m": [20.0, 8.0, 8.0],
    "overhang_m": 10.0,
    "hub_radius_m": 3.97,
    "blade_count": 3,
    "blade_length_m": 117.0,
    "blade_root_chord_m": 5.2,
    "blade_max_chord_m": 5.77,
    "blade_max_chord_span_m": 27.0,
    "blade_tip_chord_m": 0.5,
    "blade_thickness_ratio": 0.3,
    "rotor_azimuth_deg": 0.0,
    "rotation": "clockwise",
}


def _turned(data: dict[str, Any], from_deg: float, to_deg: float, half_width: float) -> None:
    """Turn the homes about the tower axis (at the origin) with the rotor; widen the
    workspace to a square of ``half_width``."""
    a = math.radians(to_deg - from_deg)
    c, s = math.cos(a), math.sin(a)
    for drone in data["fleet"]:
        x, y, z = drone["home_m"]
        drone["home_m"] = [round(c * x - s * y, 6), round(s * x + c * y, 6), z]
    data["workspace"]["min_m"][:2] = [-half_width, -half_width]
    data["workspace"]["max_m"][:2] = [half_width, half_width]


def cases() -> dict[str, tuple[dict[str, Any], str]]:
    """Name → (mission data, base folder)."""
    nrel = yaml.safe_load((MISSIONS / "nrel5mw_3uav.yaml").read_text())
    iea = yaml.safe_load((MISSIONS / "iea15_mesh_4uav.yaml").read_text())
    out: dict[str, tuple[dict[str, Any], str]] = {}
    for yaw in (0.0, 75.0):
        d = copy.deepcopy(nrel)
        base_yaw = d["structure"]["turbine"]["yaw_deg"]
        d["structure"]["turbine"]["yaw_deg"] = yaw
        _turned(d, base_yaw, yaw, 100.0)
        out[f"nrel_parametric_{yaw:g}"] = (d, str(MISSIONS))
        # The mesh's rotor faces −x: yaw 0 there is heading 180°.
        d = copy.deepcopy(iea)
        azimuth = iea["structure"]["mesh"].get("rotor_azimuth_deg", 0.0)
        d["structure"] = {
            "turbine": dict(IEA_PARAMETRIC, yaw_deg=180.0 + yaw, rotor_azimuth_deg=azimuth)
        }
        _turned(d, 0.0, yaw, 140.0)
        out[f"iea_parametric_{yaw:g}"] = (d, str(MISSIONS))
        d = copy.deepcopy(iea)
        d["structure"]["mesh"]["yaw_deg"] = yaw
        _turned(d, 0.0, yaw, 140.0)
        out[f"iea_mesh_{yaw:g}"] = (d, str(MISSIONS))
    return out


def run(name: str, data: dict[str, Any], base: str) -> None:
    from stlmission.allocation import allocate
    from stlmission.geometry import extract_scene, load_structure
    from stlmission.geometry.coverage import scan_coverage
    from stlmission.model.mission_parsing import mission_from_dict
    from stlmission.refinement import problem_from_allocation, refine

    started = time.perf_counter()
    mission = mission_from_dict(data, f"<{name}>", base)
    scene = extract_scene(mission)
    plan = refine(problem_from_allocation(allocate(scene)))
    model = load_structure(mission)
    rows = scan_coverage(plan, model)
    status = plan.verdict() + ("" if plan.reason is None else f" ({plan.reason})")
    print(
        f"\n## {name}: plan {status}, robustness {plan.robustness:.4g} m "
        f"(zeta {plan.threshold:g}), {time.perf_counter() - started:.0f} s"
    )
    if model.method != "parametric":
        print("  " + _tip_azimuths(model, data["structure"]["mesh"].get("rotor_azimuth_deg")))
    for row in rows:
        print("  " + row.row())
    print(f"  {sum(r.passed for r in rows)}/{len(rows)} sides pass", flush=True)


def _tip_azimuths(model: Any, asked: float | None) -> str:
    """Each blade's tip azimuth on the mesh: the vertex farthest from the rotor axis,
    from straight down, counter-clockwise seen from upwind (as ``rotor_azimuth_deg``)."""
    import numpy as np

    n = np.asarray(model.rotor_axis, float)
    lateral = np.cross([0.0, 0.0, 1.0], n)
    lateral /= np.linalg.norm(lateral)
    out = []
    for blade in model.blades:
        rel = blade.mesh.vertices - model.hub_centre
        rel = rel - np.outer(rel @ n, n)
        tip = rel[np.argmax(np.linalg.norm(rel, axis=1))]
        angle = math.degrees(math.atan2(float(tip @ lateral), float(-tip[2])))
        out.append(f"blade {blade.number} {angle:.2f}°")
    return f"rotor (asked: blade 1 at {asked}°), tips at " + ", ".join(out)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--only", action="append", help="case name (repeatable)")
    args = parser.parse_args()
    for name, (data, base) in cases().items():
        if args.only and name not in args.only:
            continue
        run(name, data, base)


if __name__ == "__main__":
    from stlmission.cli import single_threaded_blas

    single_threaded_blas()  # as stlmission does, before numpy is imported
    main()
