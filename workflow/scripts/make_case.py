"""Write one study case's mission YAML: a base mission with another fleet size, another
drone separation Γ_dis (``safety.separation_m``) and, optionally, another deadline, margin
ζ, standoff or scan speed.

    python make_case.py BASE.yaml OUT.yaml --drones N --separation S [--horizon T]
                        [--home-spacing D] [--home-y Y] [--home-z Z] [--workspace-margin M]
                        [--margin ZETA] [--standoff D] [--scan-speed V]

The fleet cycles over the base mission's airframes (uav1, uav2, uav3, uav1, ...: same
per-axis limits), named uav1..uavN, with homes on the line y = ``--home-y``, z =
``--home-z`` (defaults -45 m and 2 m: the NREL-5MW missions), centred on x = 0 and
``--home-spacing`` apart (default 25 m, the same for every case so that only the fleet
size and Γ_dis change; it must be at least 2 x the separation). The workspace is widened
in x, if needed, to ``--workspace-margin`` (default 20 m) beyond the outermost home.
``--margin`` sets ``robustness_threshold``, ``--standoff`` the ``standoff_m`` of the pylon
targets and the blade scans, ``--scan-speed`` the blade scans' ``max_scan_speed_mps``.
Everything else, tasks included, is the base mission's. Loaded and written with
yaml.safe_load / yaml.safe_dump, written atomically (a temporary file, then a rename).
"""

from __future__ import annotations

import argparse
import copy
import sys
from pathlib import Path

import yaml

from stlmission.kernel.artefacts.io import write_text_atomic


def make_case(
    base: dict,
    drones: int,
    separation_m: float,
    horizon_s: float | None,
    spacing_m: float,
    home_yz_m: tuple[float, float] = (-45.0, 2.0),
    workspace_margin_m: float = 20.0,
    *,
    margin_m: float | None = None,
    standoff_m: float | None = None,
    scan_speed_mps: float | None = None,
) -> dict:
    if drones < 1:
        raise ValueError("--drones must be >= 1")
    if not separation_m > 0:
        raise ValueError("--separation must be > 0")
    if spacing_m < 2 * separation_m:
        raise ValueError(
            f"--home-spacing {spacing_m:g} m is less than 2 x the separation {separation_m:g} m"
        )
    mission = copy.deepcopy(base)
    airframes = base["fleet"]
    fleet = []
    for k in range(drones):
        frame = airframes[k % len(airframes)]
        drone = {
            "name": f"uav{k + 1}",
            "home_m": [round(spacing_m * (k - (drones - 1) / 2), 6), *home_yz_m],
            "max_velocity_mps": list(frame["max_velocity_mps"]),
            "max_acceleration_mps2": list(frame["max_acceleration_mps2"]),
        }
        if "endurance_s" in frame:
            drone["endurance_s"] = frame["endurance_s"]
        fleet.append(drone)
    half_width = max(
        abs(fleet[0]["home_m"][0]) + workspace_margin_m, -base["workspace"]["min_m"][0]
    )
    mission["workspace"]["min_m"][0] = min(base["workspace"]["min_m"][0], -half_width)
    mission["workspace"]["max_m"][0] = max(base["workspace"]["max_m"][0], half_width)
    mission["fleet"] = fleet
    mission["name"] = f"{base.get('name', 'mission')}_{drones}uav_sep{separation_m:g}m"
    mission.setdefault("safety", {})["separation_m"] = float(separation_m)
    if horizon_s is not None:
        mission["horizon_s"] = float(horizon_s)
    tasks = mission.get("tasks", {})
    for flag, value, wanted in (
        ("--margin", margin_m, True),
        ("--standoff", standoff_m, "pylon" in tasks or "blades" in tasks),
        ("--scan-speed", scan_speed_mps, "blades" in tasks),
    ):
        if value is not None and not (value > 0 and wanted):
            raise ValueError(f"{flag} {value:g}: expected > 0 and a base mission with such tasks")
    if margin_m is not None:
        mission["robustness_threshold"] = float(margin_m)
    if standoff_m is not None:
        for kind in ("pylon", "blades"):
            if kind in tasks:
                tasks[kind]["standoff_m"] = float(standoff_m)
    if scan_speed_mps is not None:
        tasks["blades"]["max_scan_speed_mps"] = float(scan_speed_mps)
    return mission


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("base")
    parser.add_argument("out")
    parser.add_argument("--drones", type=int, required=True)
    parser.add_argument("--separation", type=float, required=True, help="Γ_dis in metres")
    parser.add_argument("--horizon", type=float, default=None, help="horizon_s (default: base)")
    parser.add_argument("--home-spacing", type=float, default=25.0, help="metres between homes")
    parser.add_argument("--home-y", type=float, default=-45.0, help="y of the homes, metres")
    parser.add_argument("--home-z", type=float, default=2.0, help="z of the homes, metres")
    parser.add_argument(
        "--workspace-margin", type=float, default=20.0, help="x margin beyond the outer homes"
    )
    parser.add_argument("--margin", type=float, default=None, help="ζ, metres")
    parser.add_argument("--standoff", type=float, default=None, help="standoff_m of the tasks")
    parser.add_argument("--scan-speed", type=float, default=None, help="max_scan_speed_mps")
    args = parser.parse_args(argv)
    base = yaml.safe_load(Path(args.base).read_text())
    try:
        mission = make_case(
            base,
            args.drones,
            args.separation,
            args.horizon,
            args.home_spacing,
            (args.home_y, args.home_z),
            args.workspace_margin,
            margin_m=args.margin,
            standoff_m=args.standoff,
            scan_speed_mps=args.scan_speed,
        )
    except ValueError as exc:
        parser.error(str(exc))
    text = (
        f"# Generated by workflow/scripts/make_case.py from {args.base}: "
        f"{args.drones} drones, separation {args.separation:g} m. Do not edit.\n"
        + yaml.safe_dump(mission, sort_keys=False)
    )
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    write_text_atomic(text, out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
