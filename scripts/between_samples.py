"""Sampled against continuous robustness of plans, with a dense cross-check.

For each plan.json given: the exact robustness at its samples, the certificate between
samples (stlmission.maths.stl.continuous), the formula re-evaluated at 20 Hz and 1 kHz on the
primitive (independent of the certificate), and the certificate's time (median of
``--repeat`` runs).

    python scripts/between_samples.py out/*/plan.json
"""

from __future__ import annotations

import argparse
import statistics
import time

from stlmission.cli import single_threaded_blas


def main() -> None:
    from stlmission.application.api import load_plan
    from stlmission.certificate import certified_spec
    from stlmission.maths.stl import robustness
    from stlmission.spec import certify, trace_of

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("plans", nargs="+")
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    print("| plan | sampled ρ (m) | continuous ρ (m) | 20 Hz (m) | 1 kHz (m) | certificate (s) |")
    print("|---|---|---|---|---|---|")
    for path in args.plans:
        plan = load_plan(path)
        spec = certified_spec(plan, path)
        traj = {d.name: d.waypoints for d in plan.drones}
        camera = (  # a camera plan's headings, scene and windows, for its pointing clauses
            {d.name: d.heading for d in plan.drones if d.heading is not None},
            plan.scene,
            plan.windows,
        )
        times = []
        for _ in range(args.repeat):
            started = time.perf_counter()
            found = certify(spec, traj, plan.sample_period_s, *camera)
            times.append(time.perf_counter() - started)
        dense = [
            robustness(spec.formula, trace_of(traj, period, *camera), spec.environment)
            for period in (0.05, 0.001)
        ]
        print(
            f"| {plan.scene.mission.name} | {found.sampled:.4f} | {found.continuous:.4f} | "
            f"{dense[0]:.4f} | {dense[1]:.4f} | {statistics.median(times):.2f} |"
        )


if __name__ == "__main__":
    single_threaded_blas()
    main()
