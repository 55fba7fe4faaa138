"""Benchmark the STL semantics on a shipped plan, today against an earlier commit.

Plans ``--mission`` (default ``missions/nrel5mw_3uav.yaml``) into ``--out`` unless its plan
is there, then times on that plan's certified formula (:func:`stlmission.spec.plan_spec`)
and its trace: the exact robustness (:func:`stlmission.maths.stl.robustness`), the
certificate between samples (:func:`stlmission.spec.certify`) and printing the formula
(``to_text``), each the median CPU time (of the process: less sensitive to the machine's
load than wall time) of ``--repeats`` calls in one process. Processes of today's
code and of the package at ``--baseline`` (default ``7ed7ba6``, extracted with ``git
archive``) alternate ``--rounds`` times (the machine's load hits both alike); prints the
medians over the rounds, today's over the baseline's, and whether both give the same
values (robustness, certified bound, length of the text).

    nice python -m benchmarks.stl_semantics                    # nrel5mw_3uav, 6 x 11 runs
    nice python -m benchmarks.stl_semantics --rounds 2 --repeats 3 \\
        --mission missions/mockup_2uav.yaml
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import tempfile
from pathlib import Path

from benchmarks.harness import (
    MISSIONS,
    ROOT,
    load_average,
    median,
    package_at,
    plan_of,
    python_with,
    ratio,
    repeat,
)

MEASURES = ("exact", "certify", "text")


def measure(plan_path: str, repeats: int) -> dict[str, float]:
    """Median CPU seconds of each measure on the plan at ``plan_path``, and its value."""
    from stlmission.application.stages import load_plan_input
    from stlmission.maths.stl import robustness
    from stlmission.spec import certify, plan_spec, plan_trace

    _, plan = load_plan_input(plan_path)
    spec, trace = plan_spec(plan), plan_trace(plan)
    trajectories = {d.name: d.waypoints for d in plan.drones}
    headings = {d.name: d.heading for d in plan.drones if d.heading is not None}

    def certified() -> float:
        # A camera plan's pointing clauses need its headings, as the plan's certificate.
        period = plan.sample_period_s
        return certify(spec, trajectories, period, headings, plan.scene, plan.windows).continuous

    calls = {
        "exact": lambda: robustness(spec.formula, trace, spec.environment),
        "certify": certified,
        "text": lambda: len(spec.formula.to_text()),
    }
    found: dict[str, float] = {}
    for name, call in calls.items():
        runs = repeat(call, repeats)
        found[name] = statistics.median(r.cpu_s for r in runs)
        found[f"{name}_value"] = runs[-1].value
    return found


def _child(package: Path, plan: Path, repeats: int) -> dict[str, float]:
    command, env = python_with(package, "-m", "benchmarks.stl_semantics", "--child")
    done = subprocess.run(
        ["nice", *command, str(plan), str(repeats)],
        env=env,
        capture_output=True,
        text=True,
        check=True,
    )
    found: dict[str, float] = json.loads(done.stdout)
    return found


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--mission", default=str(MISSIONS / "nrel5mw_3uav.yaml"))
    parser.add_argument("--baseline", default="7ed7ba6", help="git commit of the baseline")
    parser.add_argument("--rounds", type=int, default=6)
    parser.add_argument("--repeats", type=int, default=11)
    parser.add_argument("--out", default="stl_semantics_out")
    parser.add_argument("--child", nargs=2, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.child:
        print(json.dumps(measure(args.child[0], int(args.child[1]))))
        return 0
    if args.rounds < 1 or args.repeats < 1:
        parser.error("--rounds and --repeats must be >= 1")
    plan = plan_of(args.mission, args.out).resolve()
    before = load_average()
    runs: dict[str, list[dict[str, float]]] = {"baseline": [], "today": []}
    with tempfile.TemporaryDirectory() as tmp:
        sides = {"baseline": package_at(args.baseline, Path(tmp)), "today": ROOT}
        for r in range(args.rounds):
            for side, package in sides.items():
                runs[side].append(_child(package, plan, args.repeats))
                print(f"  round {r + 1} {side}: exact {runs[side][-1]['exact']:.4f} s", flush=True)
    print(
        f"{plan}: CPU time, medians over {args.rounds} rounds of the median of "
        f"{args.repeats} calls, today against {args.baseline}"
    )
    for name in MEASURES:
        base = median(run[name] for run in runs["baseline"])
        today = median(run[name] for run in runs["today"])
        print(
            f"  {name:8s} baseline {1e3 * (base or 0):9.2f} ms  today {1e3 * (today or 0):9.2f} ms"
            f"  today / baseline {ratio(today, base):.3f}"
        )
    same = all(
        run[key] == runs["baseline"][0][key]
        for side in runs.values()
        for run in side
        for key in ("exact_value", "certify_value", "text_value")
    )
    print(f"  same values on both sides: {same}")
    print(f"  load average before {before}, after {load_average()}")
    return 0 if same else 1


if __name__ == "__main__":
    raise SystemExit(main())
