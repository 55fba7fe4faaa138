"""Time one replan per scenario: the first event each scenario's simulation answers.

Usage: ``python scripts/replan_bench.py PLAN.json SCENARIO.yaml... [--whole]``

The simulation is flown up to its first replan, whose event is then replanned alone
(``stlmission.replanning.replan``, the scenario's settings) with the solvers already
imported, as in a simulation. Prints wall and CPU time, the stage split, the certified
robustness and the verdict; ``--whole`` re-plans every drone (no local replan).
"""

from __future__ import annotations

import resource
import sys
import time
from typing import Any


class _Captured(Exception):
    pass


def _cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def main(argv: list[str]) -> None:
    paths = [a for a in argv if not a.startswith("--")]
    if "--help" in argv or "-h" in argv or len(paths) < 2:
        print(__doc__.strip())
        sys.exit(0 if "--help" in argv or "-h" in argv else 2)
    import casadi  # noqa: F401 - loaded in a simulation before its first replan
    import cvxpy  # noqa: F401

    import stlmission.replan_policy as policy
    from stlmission.artefacts import load_document
    from stlmission.plan import Plan
    from stlmission.replanning import replan
    from stlmission.simulation import load_scenario, simulate

    whole = "--whole" in argv
    doc = load_document(paths[0], "plan")
    plan = Plan.from_dict(doc.data, "plan")

    def capture(_plan: Any, event: Any, settings: Any = None, *args: Any, **kw: Any) -> Any:
        raise _Captured(event, settings)

    real = policy.assured_replan
    for path in paths[1:]:
        scenario = load_scenario(path)
        policy.assured_replan = capture  # type: ignore[assignment]
        try:
            simulate(plan, scenario)
            print(f"{scenario.name}: no replan")
            continue
        except _Captured as found:
            event, settings = found.args
        finally:
            policy.assured_replan = real
        wall, cpu = time.perf_counter(), _cpu()
        result = replan(plan, event, settings, local=not whole)
        wall, cpu = time.perf_counter() - wall, _cpu() - cpu
        split = ", ".join(f"{k} {v:.2f}" for k, v in result.timings.items())
        print(
            f"{scenario.name} (t = {event.time_s:g} s): wall {wall:.2f} s, cpu {cpu:.2f} s, "
            f"robustness {result.plan.robustness:.4f}, satisfied {result.satisfied} [{split}]"
        )


if __name__ == "__main__":
    main(sys.argv[1:])
