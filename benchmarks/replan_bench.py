"""Time one replan per scenario: the first event each scenario's simulation answers.

Usage: ``python -m benchmarks.replan_bench PLAN.json SCENARIO.yaml... [--whole]
[--repeat N] [--profile DIR]``

The simulation is flown up to its first replan (the library's
:func:`~stlmission.replanning.policy.observe_replans` stops it there), whose event is
then replanned alone (``stlmission.replanning.replan``, the scenario's settings) ``N``
times (default 3)
with the solvers already imported, as in a simulation. Prints per scenario the median
CPU and wall time, the path taken (``local``: only the drones the event touches
re-planned; ``shifted``: the old plan delayed, only its start refined; ``whole``: every
drone), the stage split of the median run, the certified
robustness and the verdict. ``--whole`` re-plans every drone (no local replan);
``--profile DIR`` writes one cProfile file per scenario (``DIR/<scenario>.prof``, one
extra run).
"""

from __future__ import annotations

import inspect
import statistics
import sys
from pathlib import Path
from typing import Any

from benchmarks import harness


class _Captured(Exception):
    pass


def _path(result: Any) -> str:
    """The path an older replan (no ``path``) took: local if it ran no whole re-plan."""
    return "whole" if "refine_s" in result.timings else "local"


def _option(argv: list[str], name: str) -> str | None:
    if name not in argv:
        return None
    i = argv.index(name)
    if i + 1 >= len(argv):
        print(f"error: {name} needs a value", file=sys.stderr)
        sys.exit(2)
    return argv[i + 1]


def main(argv: list[str]) -> None:
    repeat_arg, profile_arg = _option(argv, "--repeat"), _option(argv, "--profile")
    values = {repeat_arg, profile_arg}
    paths = [a for a in argv if not a.startswith("--") and a not in values]
    if "--help" in argv or "-h" in argv or len(paths) < 2:
        print(__doc__.strip())
        sys.exit(0 if "--help" in argv or "-h" in argv else 2)
    repeat = int(repeat_arg or 3)
    if repeat < 1:
        print("error: --repeat must be >= 1", file=sys.stderr)
        sys.exit(2)
    import casadi  # noqa: F401 - loaded in a simulation before its first replan
    import cvxpy  # noqa: F401

    import stlmission.replanning.policy as policy
    from stlmission.kernel.artefacts import load_document
    from stlmission.model.plan import Plan
    from stlmission.replanning import replan
    from stlmission.simulation import load_scenario, simulate

    whole = "--whole" in argv
    # An older replan (a baseline checkout) has no ``begun``: then none is passed.
    resumes = "begun" in inspect.signature(replan).parameters
    doc = load_document(paths[0], "plan")
    plan = Plan.from_dict(doc.data, "plan")

    def capture(event: Any, settings: Any, begun: tuple[str, ...]) -> None:
        raise _Captured(event, settings, begun)  # stops the simulation at its first replan

    for path in paths[1:]:
        scenario = load_scenario(path)
        try:
            with policy.observe_replans(capture):
                simulate(plan, scenario)
            print(f"{scenario.name}: no replan")
            continue
        except _Captured as found:
            event, settings, begun = found.args
        options: dict[str, Any] = {"local": not whole, **({"begun": begun} if resumes else {})}
        runs = harness.repeat(
            lambda e=event, s=settings, o=options: replan(plan, e, s, **o), repeat
        )
        runs.sort(key=lambda r: r.cpu_s)
        cpu, result = runs[len(runs) // 2].cpu_s, runs[len(runs) // 2].value
        wall = statistics.median(r.wall_s for r in runs)
        split = ", ".join(f"{k} {v:.2f}" for k, v in result.timings.items())
        resumed = getattr(result, "resumed", ())
        split += f"; resumed {', '.join(resumed) or 'none'} (of {len(begun)} begun)"
        path_taken = getattr(result, "path", None) or _path(result)
        print(
            f"{scenario.name} (t = {event.time_s:g} s): median of {repeat}: cpu {cpu:.2f} s, "
            f"wall {wall:.2f} s, path {path_taken}, robustness {result.plan.robustness:.4f}, "
            f"satisfied {result.satisfied} [{split}]",
            flush=True,
        )
        if profile_arg:
            import cProfile

            Path(profile_arg).mkdir(parents=True, exist_ok=True)
            profiler = cProfile.Profile()
            profiler.runcall(replan, plan, event, settings, **options)
            profiler.dump_stats(str(Path(profile_arg) / f"{scenario.name}.prof"))


if __name__ == "__main__":
    from stlmission.cli import single_threaded_blas

    single_threaded_blas()  # as stlmission does, before numpy is imported
    main(sys.argv[1:])
