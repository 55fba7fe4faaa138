"""Benchmark of the batched flight loop (stlmission.fly.batch.fly_batch): CPU per step.

Flies the first ``--seconds`` of every drone of a plan (default: ``missions/nrel5mw_3uav.yaml``
planned into ``--out`` if absent) for ``--seeds`` gust seeds at once on ``--vehicle``
(Dryden ``--wind``, the default ``dob`` controller), ``--repeat`` times, with today's
``rotation``/``cross`` and, as the baseline of the same run, with the earlier ones
(nested ``np.stack``, kept below); prints the CPU medians per flight-second, their ratio,
the largest difference of the flown positions and the machine's load average.

    nice python scripts/fly_step_bench.py                      # NREL, 30 seeds, 20 s
    nice python scripts/fly_step_bench.py --seeds 2 --seconds 10 --repeat 2
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parent.parent


def _stack_rotation(q: Any) -> Any:
    q = q / np.linalg.norm(q, axis=1, keepdims=True)
    x, y, z, w = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
            np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
            np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1),
        ],
        axis=1,
    )


def _stack_cross(a: Any, b: Any) -> Any:
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--mission", default=str(ROOT / "missions" / "nrel5mw_3uav.yaml"))
    parser.add_argument("--vehicle", default="inspection")
    parser.add_argument("--wind", default="dryden:8,1.5")
    parser.add_argument("--seeds", type=int, default=30)
    parser.add_argument("--seconds", type=float, default=20.0)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--out", default="fly_step_bench_out")
    args = parser.parse_args()

    from stlmission.cli import single_threaded_blas
    from stlmission.fly import batch, control
    from stlmission.fly.flat import flat_outputs
    from stlmission.fly.flight import _mean_altitude
    from stlmission.fly.vehicle import load_vehicle
    from stlmission.fly.wind import parse_wind, wind_models
    from stlmission.kernel.artefacts import load_document
    from stlmission.model.plan import Plan, fine_samples

    single_threaded_blas()
    folder = Path(args.out) / Path(args.mission).stem
    path = folder / "plan.json"
    if not path.exists():
        command = [sys.executable, "-m", "stlmission", "-q", "run", args.mission]
        subprocess.run([*command, "-o", str(folder), "--no-plots", "--no-fly"], check=True)
    plan = Plan.from_dict(load_document(path, "plan").data, str(path))
    vehicle = load_vehicle(args.vehicle)
    wind = parse_wind(args.wind)
    t = fine_samples(plan, 100.0).t
    t = t[t <= t[0] + args.seconds]
    flats = [flat_outputs(d.waypoints, t) for d in plan.drones]
    D = len(flats)
    owners = [j for _ in range(args.seeds) for j in range(D)]

    def fly() -> tuple[float, Any]:
        altitude = _mean_altitude(plan)
        winds = [w for s in range(args.seeds) for w in wind_models(wind, D, altitude, 0.01, s)]
        started = time.process_time()
        _, p, _, _ = batch.fly_batch(vehicle, flats, winds, "dob", owners)
        return time.process_time() - started, p

    variants = {
        "today": (control.rotation, control.cross),
        "np.stack (baseline)": (_stack_rotation, _stack_cross),
    }
    cpu: dict[str, list[float]] = {name: [] for name in variants}
    positions: dict[str, Any] = {}
    load_before = os.getloadavg()
    for _ in range(args.repeat):
        for name, (rot, cr) in variants.items():
            for module in (control, batch):
                module.rotation, module.cross = rot, cr  # type: ignore[attr-defined]
            seconds, positions[name] = fly()
            cpu[name].append(seconds)
    control.rotation, control.cross = variants["today"]  # type: ignore[attr-defined]
    batch.rotation, batch.cross = variants["today"]  # type: ignore[attr-defined]
    flight_seconds = args.seeds * (t[-1] - t[0])
    print(
        f"{plan.scene.mission.name}: {args.seeds} seeds x {D} drones x {t[-1] - t[0]:.0f} s "
        f"({len(t)} steps), {args.vehicle}, {args.wind}, {args.repeat} repeats"
    )
    for name, values in cpu.items():
        median = statistics.median(values)
        print(
            f"  {name:20s} CPU median {median:7.2f} s  ({median / flight_seconds * 300:.2f} s "
            f"per 300 s flight of {D} drones)"
        )
    ratio = statistics.median(cpu["np.stack (baseline)"]) / statistics.median(cpu["today"])
    difference = float(np.nanmax(np.abs(positions["today"] - positions["np.stack (baseline)"])))
    print(f"  speed-up {ratio:.2f}x; largest position difference {difference:.2e} m")
    print(f"  load average before {load_before}, after {os.getloadavg()}")


if __name__ == "__main__":
    main()
