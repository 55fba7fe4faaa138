"""Margin study: how much wind a plan's robustness margin ζ absorbs when flown on rotorpy.

For one plan (by default ``missions/mockup_2uav.yaml`` planned by ``stlmission run``),
every cell of mean wind speed × gust intensity is flown with ``--seeds`` seeds of
Dryden gusts (``stlmission.fly``: rotorpy vehicle and ``--controller``, 100 Hz; the
seeds of a cell flown together by :mod:`stlmission.fly.batch`, rotorpy's model
vectorised, which the tests check against rotorpy flight for flight), and
for each flight the exact robustness of the plan's full formula on the flown
trajectory is recorded. Per cell it prints the success rate (flown robustness >= 0:
the flown trajectory satisfies the specification), the rate still within ζ, the
flown-robustness median and 5th percentile and the tracking error, then, per
intensity, the lowest mean wind at which the success rate is below 95 %.

Writes ``flights.csv`` (one row per flight), ``cells.csv`` (one row per cell) and
``success_vs_wind.png`` into ``--out``.

    /work/venv311/bin/python scripts/fly_margin.py --quick        # 2 cells x 2 seeds
    /work/venv311/bin/python scripts/fly_margin.py --cells 0:0.5,1:0.5,2:0.5,3:0.5  # README
    /work/venv311/bin/python scripts/fly_margin.py --plan out/plan.json --vehicle inspection
"""

from __future__ import annotations

import argparse
import csv
import itertools
import math
import platform
import subprocess
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
FIELDS = (
    "mean_mps",
    "intensity_mps",
    "seed",
    "flown_robustness",
    "planned_robustness",
    "satisfied",
    "within_margin",
    "max_error_m",
    "rms_error_m",
    "wall_s",
)


def _plan_path(args: argparse.Namespace) -> Path:
    if args.plan:
        return Path(args.plan)
    folder = Path(args.out) / "plan"
    plan = folder / "plan.json"
    if not plan.exists():
        command = [
            sys.executable,
            "-m",
            "stlmission",
            "-q",
            "run",
            args.mission,
            "-o",
            str(folder),
            "--no-plots",
            "--no-fly",
        ]
        subprocess.run(command, check=True)
    return plan


_PLAN: Any = None


def _fly_cell(task: tuple[str, str, str, float, float, float, int]) -> list[dict[str, Any]]:
    """Every seed of one cell, batched (in a worker; the plan is loaded once per worker)."""
    global _PLAN
    from stlmission.fly.batch import fly_plan_flights
    from stlmission.fly.flight import FlightOptions
    from stlmission.fly.vehicle import load_vehicle
    from stlmission.fly.wind import parse_wind
    from stlmission.kernel.artefacts import load_document
    from stlmission.model.plan import Plan

    plan_path, vehicle_name, controller, heading, mean, intensity, seeds = task
    if _PLAN is None:
        _PLAN = Plan.from_dict(load_document(plan_path, "plan").data, plan_path)
    wind = parse_wind(f"dryden:{mean},{intensity},{heading}")
    started = time.perf_counter()
    results = fly_plan_flights(
        _PLAN,
        load_vehicle(vehicle_name),
        [FlightOptions(wind=wind, controller=controller, seed=s) for s in range(seeds)],
    )
    wall = (time.perf_counter() - started) / seeds
    return [
        {
            "mean_mps": mean,
            "intensity_mps": intensity,
            "seed": result.options.seed,
            "flown_robustness": result.flown_robustness,
            "planned_robustness": result.planned_robustness,
            "satisfied": int(result.satisfied),
            "within_margin": int(result.within_margin),
            "max_error_m": result.max_tracking_error_m,
            "rms_error_m": max(d.tracking.rms_m for d in result.drones),
            "wall_s": wall,
        }
        for result in results
    ]


def _cells(rows: list[dict[str, Any]], zeta: float) -> list[dict[str, Any]]:
    out = []
    keys = sorted({(r["mean_mps"], r["intensity_mps"]) for r in rows})
    for mean, intensity in keys:
        cell = [r for r in rows if (r["mean_mps"], r["intensity_mps"]) == (mean, intensity)]
        rho = np.array([r["flown_robustness"] for r in cell])
        err = np.array([r["max_error_m"] for r in cell])
        out.append(
            {
                "mean_mps": mean,
                "intensity_mps": intensity,
                "flights": len(cell),
                "success_rate": float(np.mean([r["satisfied"] for r in cell])),
                "within_zeta_rate": float(np.mean([r["within_margin"] for r in cell])),
                "rho_median": float(np.median(rho)),
                "rho_p05": float(np.percentile(rho, 5)),
                "max_error_median_m": float(np.median(err)),
                "max_error_p95_m": float(np.percentile(err, 95)),
                "zeta": zeta,
            }
        )
    return out


def _write_csv(path: Path, rows: list[dict[str, Any]]) -> None:
    with path.open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=list(rows[0]))
        writer.writeheader()
        for row in rows:
            writer.writerow({k: f"{v:.6g}" if isinstance(v, float) else v for k, v in row.items()})


def _figure(
    cells: list[dict[str, Any]], rows: list[dict[str, Any]], path: Path, title: str
) -> None:
    from matplotlib.figure import Figure

    fig = Figure(figsize=(10, 4), dpi=120)
    ax, bx = fig.subplots(1, 2)
    for intensity in sorted({c["intensity_mps"] for c in cells}):
        mine = [c for c in cells if c["intensity_mps"] == intensity]
        means = [c["mean_mps"] for c in mine]
        line = ax.plot(
            means, [c["success_rate"] for c in mine], "o-", label=f"ρ ≥ 0, gust σ {intensity:g} m/s"
        )[0]
        ax.plot(
            means,
            [c["within_zeta_rate"] for c in mine],
            "s--",
            color=line.get_color(),
            label=f"ρ ≥ ζ, gust σ {intensity:g} m/s",
        )
        for c in mine:
            rho = [
                r["flown_robustness"]
                for r in rows
                if (r["mean_mps"], r["intensity_mps"]) == (c["mean_mps"], intensity)
            ]
            bx.scatter(
                np.full(len(rho), c["mean_mps"]) + 0.05 * intensity,
                rho,
                s=8,
                color=line.get_color(),
                alpha=0.5,
            )
    ax.axhline(0.95, color="grey", lw=0.8, ls=":")
    ax.set_xlabel("mean wind (m/s)")
    ax.set_ylabel("fraction of flights")
    ax.set_ylim(-0.02, 1.02)
    ax.legend(fontsize=7)
    ax.set_title("success rate vs wind")
    zeta = cells[0]["zeta"]
    bx.axhline(0.0, color="red", lw=0.8)
    bx.axhline(zeta, color="green", lw=0.8, ls="--")
    bx.set_xlabel("mean wind (m/s)")
    bx.set_ylabel("flown robustness (m)")
    bx.set_title("flown robustness per flight")
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--mission", default=str(ROOT / "missions" / "mockup_2uav.yaml"))
    parser.add_argument("--plan", help="fly this plan.json instead of planning --mission")
    parser.add_argument("--vehicle", default="crazyflie")
    parser.add_argument("--controller", default="dob", help="dob or se3")
    parser.add_argument("--means", default="0,1,2,3,4", help="mean wind speeds, m/s")
    parser.add_argument("--intensities", default="0.5,1.0", help="gust σ, m/s")
    parser.add_argument(
        "--heading-deg",
        type=float,
        default=90.0,
        help="direction the wind blows towards, deg from +x",
    )
    parser.add_argument(
        "--cells", help="explicit MEAN:INTENSITY,... cells instead of --means x --intensities"
    )
    parser.add_argument("--seeds", type=int, default=20, help="seeds a cell")
    parser.add_argument("--jobs", type=int, default=1)
    parser.add_argument("--quick", action="store_true", help="2 cells x 2 seeds (smoke run)")
    parser.add_argument("--out", default="fly_margin_out")
    args = parser.parse_args()
    means = [float(x) for x in args.means.split(",")]
    intensities = [float(x) for x in args.intensities.split(",")]
    seeds = args.seeds
    pairs = list(itertools.product(means, intensities))
    if args.cells:
        pairs = [(float(c.split(":")[0]), float(c.split(":")[1])) for c in args.cells.split(",")]
    if args.quick:
        pairs, seeds = [(0.0, 0.5), (2.0, 0.5)], 2
    means = sorted({m for m, _ in pairs})
    intensities = sorted({i for _, i in pairs})
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    plan = str(_plan_path(args))
    print(
        f"machine: {platform.processor() or platform.machine()}, python "
        f"{platform.python_version()}, jobs {args.jobs}"
    )
    print(
        f"plan {plan}, vehicle {args.vehicle}, wind heading {args.heading_deg:g} deg, "
        f"{len(pairs)} cells x {seeds} seeds"
    )
    tasks = [
        (plan, args.vehicle, args.controller, args.heading_deg, m, i, seeds) for (m, i) in pairs
    ]
    started = time.perf_counter()
    rows: list[dict[str, Any]] = []
    # Rows are appended as cells finish, so an interrupted study keeps what it flew.
    with (
        ProcessPoolExecutor(max_workers=max(1, args.jobs)) as pool,
        (out / "flights.csv").open("w", newline="") as handle,
    ):
        writer = csv.DictWriter(handle, fieldnames=list(FIELDS))
        writer.writeheader()
        for cell in pool.map(_fly_cell, tasks):
            rows.extend(cell)
            for row in cell:
                writer.writerow(
                    {k: f"{v:.6g}" if isinstance(v, float) else v for k, v in row.items()}
                )
            handle.flush()
            rho = [r["flown_robustness"] for r in cell]
            print(
                f"  cell mean {cell[0]['mean_mps']:g} m/s, σ {cell[0]['intensity_mps']:g} m/s: "
                f"{sum(r['satisfied'] for r in cell)}/{len(cell)} satisfied, ρ min "
                f"{min(rho):.4f}",
                flush=True,
            )
    from stlmission.kernel.artefacts import load_document

    plan_data = load_document(plan, "plan").data
    zeta = float(plan_data["robustness_threshold"])
    mission = plan_data["scene"]["mission"]["name"]
    cells = _cells(rows, zeta)
    _write_csv(out / "cells.csv", cells)
    _figure(
        cells,
        rows,
        out / "success_vs_wind.png",
        f"{mission}: {args.vehicle}, Dryden gusts towards {args.heading_deg:g}°, "
        f"{seeds} seeds a cell",
    )
    print(
        f"\n{len(rows)} flights in {time.perf_counter() - started:.0f} s "
        f"({np.median([r['wall_s'] for r in rows]):.2f} s a flight, batched); ζ = {zeta:g} m"
    )
    print(
        "| mean wind m/s | gust σ m/s | flights | ρ ≥ 0 | ρ ≥ ζ | ρ median | ρ 5 % | "
        "max err median m | max err 95 % m |"
    )
    print("|---|---|---|---|---|---|---|---|---|")
    for c in cells:
        print(
            f"| {c['mean_mps']:g} | {c['intensity_mps']:g} | {c['flights']} | "
            f"{100 * c['success_rate']:.0f} % | {100 * c['within_zeta_rate']:.0f} % | "
            f"{c['rho_median']:.3f} | {c['rho_p05']:.3f} | {c['max_error_median_m']:.3f} | "
            f"{c['max_error_p95_m']:.3f} |"
        )
    for intensity in intensities:
        mine = [c for c in cells if c["intensity_mps"] == intensity]
        below = [c["mean_mps"] for c in mine if c["success_rate"] < 0.95]
        ok = [c["mean_mps"] for c in mine if c["success_rate"] >= 0.95]
        first = min(below) if below else math.inf
        text = f"{first:g} m/s" if below else f"never within {max(means):g} m/s"
        held = [m for m in ok if m < first]
        upto = f">= 95 % up to {max(held):g} m/s" if held else "no lower cell at >= 95 %"
        print(f"gust σ {intensity:g} m/s: success rate below 95 % from mean wind {text} ({upto})")


if __name__ == "__main__":
    main()
