"""Benchmark ``stlmission farm`` as a user runs it (not a test).

Runs ``stlmission farm FARM -o <tmp> --no-plots --jobs J`` for each ``--jobs`` value,
``--runs`` times, round-robin (a change in the machine's load hits every setting
alike), and prints per setting the median, min and max wall time, the CPU time of the
command and its children (``os.wait4``), the farm's verdict and the load average when
each run started; then the median wall time of every setting over that of the first.
The farm plans of all runs must be the same bytes (the command is deterministic
whatever ``--jobs``); the script says so or fails.

    python -m benchmarks.farm_bench missions/farms/nrel5mw_farm10.yaml --jobs 1 2 --runs 3
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
from pathlib import Path

from benchmarks.harness import ratio, run_child


def _run(farm: str, jobs: int, folder: Path) -> dict[str, object]:
    load = os.getloadavg()[0]
    command = [sys.executable, "-m", "stlmission", "farm", farm, "-o", str(folder), "--no-plots"]
    done = run_child([*command, "--jobs", str(jobs)], capture_stderr=True)
    code, err = done.exit_code, done.stderr
    if code not in (0, 4):
        raise SystemExit(f"stlmission farm --jobs {jobs} exited {code}:\n{err}")
    body = json.loads((folder / "farm_plan.json").read_text())
    return {
        "wall_s": done.wall_s,
        "cpu_s": done.cpu_s,
        "exit": code,
        "load": load,
        "bytes": (folder / "farm_plan.json").read_bytes(),
        "makespan_s": body["allocation"]["makespan_s"],
        "lower_bound_s": body["allocation"]["lower_bound_s"],
        "robustness_m": body["certificate"]["robustness_m"],
        "within_margin": body["certificate"]["within_margin"],
        "sorties": len(body["sorties"]),
        "summary": err.strip().splitlines()[-2] if err.strip() else "",
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("farm")
    parser.add_argument("--jobs", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--runs", type=int, default=3)
    args = parser.parse_args()
    print(f"{os.cpu_count()} cores; {args.farm}; --jobs {args.jobs}; {args.runs} runs each")
    results: dict[int, list[dict[str, object]]] = {j: [] for j in args.jobs}
    with tempfile.TemporaryDirectory() as tmp:
        for run in range(args.runs):
            for jobs in args.jobs:
                out = _run(args.farm, jobs, Path(tmp) / f"j{jobs}_r{run}")
                results[jobs].append(out)
                print(
                    f"  run {run + 1} --jobs {jobs}: {out['wall_s']:.1f} s wall, "
                    f"{out['cpu_s']:.1f} s CPU (load {out['load']:.1f})",
                    flush=True,
                )
    first = results[args.jobs[0]][0]
    same = all(r["bytes"] == first["bytes"] for rs in results.values() for r in rs)
    print(
        f"{first['sorties']} sorties, makespan {first['makespan_s']:.0f} s, lower bound "
        f"{first['lower_bound_s']:.0f} s, robustness {first['robustness_m']}, within margin "
        f"{first['within_margin']}; farm plans byte-identical over every run: {same}"
    )
    base = statistics.median(float(r["wall_s"]) for r in results[args.jobs[0]])  # type: ignore[arg-type]
    print("jobs  wall median (min-max) s   CPU median s   x first")
    for jobs, runs in results.items():
        walls = [float(r["wall_s"]) for r in runs]  # type: ignore[arg-type]
        cpus = [float(r["cpu_s"]) for r in runs]  # type: ignore[arg-type]
        median = statistics.median(walls)
        print(
            f"{jobs:4}  {median:8.1f} ({min(walls):.1f}-{max(walls):.1f})"
            f"   {statistics.median(cpus):10.1f}   {ratio(median, base):6.2f}"
        )
    if not same:
        raise SystemExit("the farm plans differ between runs")


if __name__ == "__main__":
    main()
