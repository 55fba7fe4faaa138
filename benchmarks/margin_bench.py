"""Benchmark of the margin study: N seeded flights of a plan, batched, wall and CPU time.

Plans ``--mission`` (default ``missions/nrel5mw_3uav.yaml``) with ``stlmission run`` unless
``--plan`` is given, then runs :func:`stlmission.fly.margin.measure_margin` ``--repeat``
times with the default controller and once per repeat with rotorpy's stock SE(3) (the
baseline of the same run), and prints the medians, their ratio, the flights that kept
ρ >= 0 and the machine's load average before and after (the figures are only
comparable on a quiet machine).

    nice python -m benchmarks.margin_bench                   # nrel5mw_3uav, 59 flights
    nice python -m benchmarks.margin_bench --flights 10 --repeat 1 --wind dryden:2,0.5 \\
        --mission missions/mockup_2uav.yaml --vehicle crazyflie
"""

from __future__ import annotations

import argparse
import statistics
from pathlib import Path

from benchmarks.harness import MISSIONS, load_average, measure, plan_of, ratio


def _load() -> str:
    return " ".join(f"{x:.2f}" for x in load_average() or [])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--mission", default=str(MISSIONS / "nrel5mw_3uav.yaml"))
    parser.add_argument("--plan", help="a plan.json instead of planning --mission")
    parser.add_argument("--vehicle", default="inspection")
    parser.add_argument("--wind", default="dryden:8,1.5")
    parser.add_argument("--headings", default="0,90")
    parser.add_argument("--flights", type=int, default=59)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--no-baseline", action="store_true", help="skip the se3 runs")
    parser.add_argument("--out", default="margin_bench_out")
    args = parser.parse_args()

    from stlmission.cli import single_threaded_blas
    from stlmission.fly.margin import measure_margin, parse_envelope
    from stlmission.fly.vehicle import load_vehicle
    from stlmission.kernel.artefacts import load_document
    from stlmission.model.plan import Plan

    single_threaded_blas()
    path = Path(args.plan) if args.plan else plan_of(args.mission, args.out)
    plan = Plan.from_dict(load_document(path, "plan").data, str(path))
    vehicle = load_vehicle(args.vehicle)
    envelope = parse_envelope(args.wind, args.headings)
    print(f"plan {path}, {vehicle.name}, {envelope.text()}, {args.flights} flights")
    print(f"load average before: {_load()}")
    controllers = ["dob"] if args.no_baseline else ["dob", "se3"]
    times: dict[str, list[tuple[float, float]]] = {c: [] for c in controllers}
    for r in range(args.repeat):
        for controller in controllers:
            run = measure(
                lambda c=controller: measure_margin(plan, vehicle, envelope, args.flights, c)
            )
            result, wall, cpu = run.value, run.wall_s, run.cpu_s
            times[controller].append((wall, cpu))
            print(
                f"  run {r + 1} {controller}: {wall:.1f} s wall, {cpu:.1f} s CPU; "
                f"{result.passes}/{args.flights} keep ρ >= 0, worst clause "
                f"{result.worst_clause}, max tracking error {result.max_tracking_error_m:.3f} m",
                flush=True,
            )
    print(f"load average after: {_load()}")
    for controller, runs in times.items():
        wall = statistics.median(w for w, _ in runs)
        cpu = statistics.median(c for _, c in runs)
        print(f"median {controller}: {wall:.1f} s wall, {cpu:.1f} s CPU ({len(runs)} runs)")
    if "se3" in times:
        dob = statistics.median(c for _, c in times["dob"])
        se3 = statistics.median(c for _, c in times["se3"])
        print(f"CPU ratio dob / se3: {ratio(dob, se3):.2f}")


if __name__ == "__main__":
    main()
