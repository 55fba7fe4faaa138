"""The controller table of docs/flight.md: stock SE(3) against ``dob`` on one plan and wind.

Plans ``--mission`` (default ``missions/mockup_2uav.yaml``) into ``--out`` unless the plan is
there, flies the same ``--flights`` seeded flights (Dryden ``--wind`` towards each of
``--headings`` in turn, as ``stlmission margin``) with each controller of ``--controllers``
and prints a markdown table: flights that keep ρ >= 0 and ρ >= ζ, the largest tracking
error and the median over flights of each flight's RMS error, and per clause kind the
largest loss (planned − flown robustness, any clause of that kind, any flight) and the
mean loss (over the clauses of that kind and the flights).

    nice python scripts/controller_table.py --vehicle crazyflie --wind dryden:2,0.5
    nice python scripts/controller_table.py --mission missions/nrel5mw_3uav.yaml \\
        --vehicle inspection --wind dryden:8,1.5 --flights 10
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
from collections import defaultdict
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--mission", default=str(ROOT / "missions" / "mockup_2uav.yaml"))
    parser.add_argument("--vehicle", default="crazyflie")
    parser.add_argument("--wind", default="dryden:2,0.5")
    parser.add_argument("--headings", default="0,90")
    parser.add_argument("--flights", type=int, default=10)
    parser.add_argument("--controllers", default="se3,dob")
    parser.add_argument("--jobs", type=int, default=1)
    parser.add_argument("--out", default="controller_table_out")
    args = parser.parse_args()

    from stlmission.cli import single_threaded_blas
    from stlmission.fly.margin import measure_margin, parse_envelope
    from stlmission.fly.vehicle import load_vehicle
    from stlmission.kernel.artefacts import load_document
    from stlmission.model.plan import Plan

    single_threaded_blas()
    folder = Path(args.out) / Path(args.mission).stem
    path = folder / "plan.json"
    if not path.exists():
        command = [sys.executable, "-m", "stlmission", "-q", "run", args.mission]
        subprocess.run([*command, "-o", str(folder), "--no-plots"], check=True)
    plan = Plan.from_dict(load_document(path, "plan").data, str(path))
    vehicle = load_vehicle(args.vehicle)
    envelope = parse_envelope(args.wind, args.headings)
    rows = []
    kinds: list[str] = []
    for controller in args.controllers.split(","):
        r = measure_margin(plan, vehicle, envelope, args.flights, controller, jobs=args.jobs)
        worst: dict[str, float] = defaultdict(lambda: -float("inf"))
        means: dict[str, list[float]] = defaultdict(list)
        for c in r.clauses:
            worst[c.kind] = max(worst[c.kind], c.max_loss_m)
            means[c.kind].append(c.mean_loss_m)
            if c.kind not in kinds:
                kinds.append(c.kind)
        rms = statistics.median(f.rms_tracking_error_m for f in r.flights)
        rows.append((controller, r, rms, worst, means))
    print(
        f"{plan.scene.mission.name} (planned ρ {rows[0][1].planned_robustness:.4g}, ζ "
        f"{plan.threshold:g}) on {vehicle.name}, {envelope.text()}, {args.flights} flights"
    )
    header = ["controller", "ρ ≥ 0", "ρ ≥ ζ", "lowest ρ", "max err (m)", "RMS err (m)"]
    header += [f"{k} loss max / mean (m)" for k in kinds]
    print("| " + " | ".join(header) + " |")
    print("|" + "---|" * len(header))
    for controller, r, rms, worst, means in rows:
        lowest = min(f.flown_robustness for f in r.flights)
        cells = [
            controller,
            f"{r.passes}/{len(r.flights)}",
            f"{r.within_margin_count}/{len(r.flights)}",
            f"{lowest:.4g}",
            f"{r.max_tracking_error_m:.3g}",
            f"{rms:.3g}",
        ]
        cells += [
            f"{worst[k]:.3g} / {statistics.mean(means[k]):.3g}" if k in worst else "–"
            for k in kinds
        ]
        print("| " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
