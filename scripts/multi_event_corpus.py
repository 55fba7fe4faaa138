"""Fly the multi-event scenario corpus and print its table (issue 21; not a test).

Plans the shipped mock-up mission once, then simulates every scenario of
``scenarios/mockup_2uav/multi_event/`` with replanning on (and, with ``--baseline``,
off), in process through :func:`stlmission.simulation.simulate`, exactly as
``stlmission simulate`` does. Per scenario it prints the replans (trigger time ->
start time, the triggers each answers, its certified robustness and wall time; a
superseded replan, merged into the next one, is marked ``merged``), the drones that
braked during a latency, the warnings, the flown robustness and whether every adopted
replan reached ζ or came with a warning. Wall times depend on the machine's load: the
simulated outcome does not (the latency model is in mission time).

    /work/venv311/bin/python scripts/multi_event_corpus.py
    /work/venv311/bin/python scripts/multi_event_corpus.py --only two_obstacles --json out.json
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
CORPUS = ROOT / "scenarios" / "mockup_2uav" / "multi_event"


def _plan() -> Any:
    from stlmission.application.stages import allocate_stage, refine_stage, targets_stage
    from stlmission.model.mission_parsing import load_mission

    scene, targets = targets_stage(load_mission(ROOT / "missions" / "mockup_2uav.yaml"))
    allocation, allocation_doc = allocate_stage(scene, targets)
    plan, _ = refine_stage(allocation, allocation_doc)
    return plan


def row(name: str, result: Any, zeta: float) -> dict[str, Any]:
    """One table row: what the operator would want to know about the run."""
    replans = []
    for r in result.replans:
        replans.append(
            {
                "trigger_s": r.trigger_time_s,
                "start_s": r.start_time_s,
                "reasons": list(r.reasons),
                "robustness": r.robustness_after,
                "wall_s": r.wall_s,
                "attempts": len(r.attempts),
                "merged": r.superseded,
                "warning": r.warning is not None,
                "braking": sorted(r.braking),
                "error": r.error,
            }
        )
    adopted = [r for r in result.replans if r.error is None and not r.superseded]
    silent = [
        r
        for r in adopted
        if r.robustness_after is not None and r.robustness_after < zeta and r.warning is None
    ]
    return {
        "scenario": name,
        "replans": replans,
        "flown_robustness": result.final_robustness,
        "satisfied": result.satisfied,
        "impossible": list(result.excluded_tasks),
        "warnings": [w.message for w in result.warnings],
        "no_silent_below_zeta": not silent,
    }


def _format(r: dict[str, Any]) -> str:
    parts = []
    for p in r["replans"]:
        rho = "failed" if p["robustness"] is None else f"{p['robustness']:.4f}"
        tags = ("merged " if p["merged"] else "") + ("WARN " if p["warning"] else "")
        tags += f"brake {','.join(p['braking'])} " if p["braking"] else ""
        parts.append(
            f"{p['trigger_s']:g}->{p['start_s']:g}s {'+'.join(p['reasons'])} "
            f"rho {rho} {p['wall_s']:.1f}s x{p['attempts']} {tags}".rstrip()
        )
    return (
        f"{r['scenario']:<28} {len(r['replans']):>2}  {r['flown_robustness']:>8.4f}  "
        f"{'yes' if r['satisfied'] else 'NO ':<4} {','.join(r['impossible']) or '-':<10} "
        f"{'ok' if r['no_silent_below_zeta'] else 'SILENT'}  " + "; ".join(parts)
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--only", nargs="*", help="scenario names (default: all)")
    parser.add_argument("--baseline", action="store_true", help="also fly without replanning")
    parser.add_argument("--json", type=Path, help="write every row here")
    args = parser.parse_args(argv)

    from stlmission.simulation import load_scenario, simulate

    began = time.perf_counter()
    plan = _plan()
    print(f"mock-up plan: robustness {plan.robustness:.4f} ({time.perf_counter() - began:.1f} s)")
    zeta = plan.threshold
    files = sorted(CORPUS.glob("*.yaml"))
    if args.only:
        files = [f for f in files if f.stem in args.only]
    print(f"{'scenario':<28} {'n':>2}  {'flown rho':>8}  sat  impossible  zeta  replans")
    rows = []
    for path in files:
        scenario = load_scenario(path)
        result = simulate(plan, scenario, source=str(path))
        rows.append(row(path.stem, result, zeta))
        print(_format(rows[-1]), flush=True)
        if args.baseline:
            base = simulate(plan, scenario, replanning=False, source=str(path))
            print(f"{'  without replanning':<28}     {base.final_robustness:>8.4f}")
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1), encoding="utf-8")
    bad = [r["scenario"] for r in rows if not r["no_silent_below_zeta"]]
    bad += [r["scenario"] for r in rows if not r["satisfied"]]
    print(f"total {time.perf_counter() - began:.0f} s; problems: {', '.join(bad) or 'none'}")
    return 1 if bad else 0


if __name__ == "__main__":
    from stlmission.cli import single_threaded_blas

    single_threaded_blas()  # as stlmission does, before numpy is imported
    sys.exit(main())
