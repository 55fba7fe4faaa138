"""Benchmark of the margin study against the code of an earlier commit: CPU, wall, results.

Plans ``--mission`` (default ``missions/nrel5mw_3uav.yaml``) into ``--out`` unless the plan is
there, then runs :func:`stlmission.fly.margin.measure_margin` (``--flights`` 59, Dryden
``--wind``, ``--headings``, ``inspection``, ``dob``) ``--repeat`` times each with

* the old path: the package as it was at ``--baseline`` (default ``7ed7ba6``: one batch per
  heading, BLAS matmuls, the (B, 20) state layout), extracted with ``git archive`` into a
  temporary folder and run from there;
* today's path in one process (``jobs=1``: every flight in one batch) and in ``--jobs``
  processes (default 2);

each study in its own ``nice`` subprocess (CPU = the subprocess and its workers). Prints the
medians, the ratios against the old path, the largest difference of every flight's flown
robustness and of every clause's worst flown robustness from the old path and between the
two ``jobs`` (0 expected there), and the load average before and after (figures are only
comparable on a quiet machine).

    nice python -m benchmarks.margin_speed_bench                     # NREL, 59 flights, 3 repeats
    nice python -m benchmarks.margin_speed_bench --repeat 1 --flights 4 \\
        --mission missions/mockup_2uav.yaml --vehicle crazyflie --wind dryden:2,0.5
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
from pathlib import Path
from typing import Any

from benchmarks.harness import (
    MISSIONS,
    ROOT,
    load_average,
    package_at,
    plan_of,
    ratio,
    run_child,
)

# Runs one study in a fresh interpreter and writes what it found; `jobs` only where the
# code has it (the baseline does not).
_DRIVER = """
import json, sys
from stlmission.cli import single_threaded_blas
single_threaded_blas()
from stlmission.fly.margin import measure_margin, parse_envelope
from stlmission.fly.vehicle import load_vehicle
from stlmission.kernel.artefacts import load_document
from stlmission.model.plan import Plan
plan_path, vehicle, wind, headings, flights, jobs, out = sys.argv[1:]
plan = Plan.from_dict(load_document(plan_path, "plan").data, plan_path)
extra = {} if jobs == "-" else {"jobs": int(jobs)}
r = measure_margin(plan, load_vehicle(vehicle), parse_envelope(wind, headings), int(flights),
                   **extra)
json.dump({
    "flights": [f.flown_robustness for f in r.flights],
    "errors": [f.max_tracking_error_m for f in r.flights],
    "clauses": {c.name: c.worst_flown_robustness for c in r.clauses},
    "passes": r.passes,
    "per_heading": {f"{h:g}": [sum(f.satisfied for f in r.flights[j::len(r.envelope.headings_deg)]),
                               len(r.flights[j::len(r.envelope.headings_deg)])]
                    for j, h in enumerate(r.envelope.headings_deg)},
    "failed": [[f.flight, f.heading_deg, f.flown_robustness, f.max_tracking_error_m]
               for f in r.flights if not f.satisfied],
    "summary": r.summary(),
}, open(out, "w"))
"""


def _study(path: Path, plan: Path, args: argparse.Namespace, jobs: str) -> tuple[float, float, Any]:
    with tempfile.NamedTemporaryFile(suffix=".json", delete=False) as handle:
        out = Path(handle.name)
    env = {**os.environ, "PYTHONPATH": str(path)}
    command = ["nice", sys.executable, "-c", _DRIVER, str(plan), args.vehicle, args.wind]
    command += [args.headings, str(args.flights), jobs, str(out)]
    done = run_child(command, env, capture_stderr=True, cwd=path)  # CPU: with its workers
    if done.exit_code != 0:
        raise SystemExit(f"the study of {path} exited {done.exit_code}:\n{done.stderr}")
    found = json.loads(out.read_text())
    out.unlink()
    return done.wall_s, done.cpu_s, found


def _difference(a: Any, b: Any) -> float:
    flights = max(abs(x - y) for x, y in zip(a["flights"], b["flights"]))
    clauses = max(abs(a["clauses"][k] - b["clauses"][k]) for k in a["clauses"])
    return max(flights, clauses)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--mission", default=str(MISSIONS / "nrel5mw_3uav.yaml"))
    parser.add_argument("--vehicle", default="inspection")
    parser.add_argument("--wind", default="dryden:8,1.5")
    parser.add_argument("--headings", default="0,90")
    parser.add_argument("--flights", type=int, default=59)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--baseline", default="7ed7ba6", help="git commit of the old path")
    parser.add_argument("--out", default="margin_speed_bench_out")
    args = parser.parse_args()

    plan = plan_of(args.mission, args.out).resolve()
    load_before = load_average()
    runs: dict[str, list[tuple[float, float]]] = {}
    found: dict[str, Any] = {}
    with tempfile.TemporaryDirectory() as tmp:
        old = package_at(args.baseline, Path(tmp))
        variants = {
            f"old ({args.baseline}, a batch per heading)": (old, "-"),
            "today, jobs=1 (one batch)": (ROOT, "1"),
            f"today, jobs={args.jobs}": (ROOT, str(args.jobs)),
        }
        for r in range(args.repeat):
            for name, (path, jobs) in variants.items():
                wall, cpu, found[name] = _study(path, plan, args, jobs)
                runs.setdefault(name, []).append((wall, cpu))
                print(f"  run {r + 1} {name}: {wall:.1f} s wall, {cpu:.1f} s CPU", flush=True)
    print(
        f"{args.flights} flights of {plan} on {args.vehicle}, {args.wind} towards "
        f"{args.headings}, {args.repeat} repeats"
    )
    names = list(variants)
    base_wall = statistics.median(w for w, _ in runs[names[0]])
    base_cpu = statistics.median(c for _, c in runs[names[0]])
    for name in names:
        wall = statistics.median(w for w, _ in runs[name])
        cpu = statistics.median(c for _, c in runs[name])
        print(
            f"  {name:40s} median {wall:6.1f} s wall ({ratio(base_wall, wall):.2f}x), "
            f"{cpu:6.1f} s CPU ({ratio(base_cpu, cpu):.2f}x)"
        )
    today = found[names[1]]
    print(f"  {today['summary']}")
    print(f"  flights keeping ρ >= 0 per heading: {today['per_heading']}; not: {today['failed']}")
    print(
        f"  largest difference from the old path (flown robustness of a flight or a clause's "
        f"worst): {_difference(found[names[0]], found[names[1]]):.2e} m; jobs=1 vs "
        f"jobs={args.jobs}: {_difference(found[names[1]], found[names[2]]):.2e} m"
    )
    print(f"  load average before {load_before}, after {load_average()}")


if __name__ == "__main__":
    main()
