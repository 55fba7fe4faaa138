"""Benchmark stlmission: shipped missions, a fleet x task scaling sweep, exact STL
robustness against rtamt and the allocation MILP in exact vs default mode (not a test).

Sections (``--only`` picks some; default all):

missions
    Every shipped mission (missions/*.yaml) through targets -> allocate -> refine ->
    report -> plot, in process through :mod:`stlmission.application.stages`, exactly as
    ``stlmission run`` does. Wall time per stage (median of ``--runs``; the missions are
    run round-robin so a change in the machine's load hits all of them alike), the
    robustness of the MILP's initial guess and of the refined plan, the allocation's
    makespan and the report's mission duration. ``x mockup``: total time over
    ``mockup_2uav``'s, measured in the same run.
sweep
    Generated NREL-5MW missions: D drones (2, 4, 8, 10) x n tasks (10, 40, 100: pylon
    targets at several heights and azimuths 90-270 deg plus up to 11 blade sides). Each
    cell runs in a child process with a wall-clock budget (``--cell-timeout``); a cell is
    skipped when a smaller one (fewer drones or fewer tasks) ran over ``--cell-budget``
    or timed out, and once the sweep has used ``--sweep-budget``. Infeasible (exit 3 in
    the CLI) and unsatisfied (exit 4) cells are recorded, not fatal. ``x 2x10``: total
    time over the 2 x 10 cell's. Per cell: every stage's wall time, refine's CPU time and
    IPOPT iterations, ρ of the initial guess and of the plan; below the table, the fitted
    growth exponent of refine time (wall and CPU) in drones x samples.
stl
    :mod:`benchmarks.bench_stl`'s mission-like formula and random trace: stlmission's exact
    robustness vs rtamt's discrete-time offline monitor, same formula and raw signals.
run
    ``stlmission run <--run-mission> -o <tmp> --no-plots --no-fly`` (default nrel5mw_3uav;
    ``--no-fly`` only where the timed stlmission has it), as a user plans it, ``--runs``
    times: the whole command's wall and CPU time (user + system of the child, from
    ``os.wait4``), and per stage (``startup`` = interpreter and imports
    up to the mission loaded, then targets, allocate, refine, report) the wall and CPU
    time of a second child that runs :func:`stlmission.application.stages.run_stages` exactly as
    the command does. Medians, min and max; also ``stlmission --help`` (median of 5).
    As an installed package runs: the children run without ``PYTHONDONTWRITEBYTECODE``
    and after one untimed run, so modules load from their compiled ``__pycache__``
    (compiling stlmission from source costs ~0.5 s of CPU per run; ``--run-from-source``
    keeps the caller's setting and skips the warm-up run). Not part of the default set
    (``--only run``).
milp
    The allocation MILP alone (:func:`benchmarks.bench_allocate.milp_run`) on the sweep
    scenes' task graphs, default mode (subtour repair) vs exact mode (lazy cuts), both
    objectives, under ``--milp-time-limit``.

Prints the machine, then a table per section, and writes ``bench.json`` (everything,
every run) and one CSV per section into ``--out`` (default ``bench_out/``).

    python -m benchmarks.bench                 # full: about 30 min on 2 cores
    python -m benchmarks.bench --quick         # smoke run: a few minutes
    python -m benchmarks.bench --only stl milp --runs 5
    python -m benchmarks.bench --only run      # issue 16's 5 s target
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import yaml

from benchmarks import bench_allocate, bench_stl
from benchmarks.harness import (
    MISSIONS,
    fmt,
    load_average,
    machine_info,
    median,
    pct,
    print_machine,
    print_table,
    run_child,
    timed,
    warm_imports,
    write_csv,
)

#: This module in a child process (a sweep cell, the run section's stage timing).
SELF = (sys.executable, "-m", "benchmarks.bench")
SECTIONS = ("missions", "sweep", "stl", "milp", "run")
DEFAULT_SECTIONS = ("missions", "sweep", "stl", "milp")
RUN_STAGES = ("startup", "targets", "allocate", "refine", "report")
STAGES = ("targets", "allocate", "refine", "report", "plot")

# -- one pipeline run ----------------------------------------------------------------


def run_pipeline(mission_path: Path, plots: bool = True) -> dict[str, Any]:
    """Run every stage on ``mission_path`` in process; never raises for a planning
    outcome: infeasible / unsatisfied / report-failed are recorded in ``status``."""
    from stlmission.application.stages import (
        allocate_stage,
        refine_stage,
        report_stage,
        targets_stage,
    )
    from stlmission.kernel.errors import InfeasibleError, StlMissionError
    from stlmission.model.mission_parsing import load_mission

    out: dict[str, Any] = {"status": "ok", "times": {}, "cpu": {}}
    times, cpu = out["times"], out["cpu"]

    @contextlib.contextmanager
    def stage(name: str) -> Iterator[None]:
        began, began_cpu = time.perf_counter(), time.process_time()
        yield
        times[name] = time.perf_counter() - began
        cpu[name] = time.process_time() - began_cpu

    try:
        with stage("targets"):
            scene, tdoc = targets_stage(load_mission(mission_path))
        tasks = scene.mission
        out["tasks"] = (len(tasks.pylon.targets) if tasks.pylon else 0) + (
            len(tasks.blades.scans) if tasks.blades else 0
        )
        out["drones"] = len(scene.mission.fleet)
        dt = scene.mission.solver.sample_period_s
        # Samples x drones: the size the refinement NLP grows with.
        out["drone_samples"] = out["drones"] * (round(scene.mission.horizon_s / dt) + 1)
        with stage("allocate"):
            alloc, adoc = allocate_stage(scene, tdoc)
        out["makespan_s"] = alloc.makespan_s
        out["milp_status"] = alloc.milp.status
        out["milp_gap"] = alloc.milp.gap
        out["milp_s"] = alloc.timings.get("milp_s")
        with stage("refine"):
            plan, pdoc = refine_stage(alloc, adoc)
        out["initial_robustness"] = plan.initial_robustness
        out["robustness"] = plan.robustness
        out["plan_satisfied"] = plan.passed  # within margin, solver converged
        out["ipopt_status"] = plan.solver.status
        out["ipopt_iterations"] = plan.solver.iterations
        with stage("report"):
            report, _ = report_stage(plan, pdoc)
        out["report_robustness"] = report.robustness
        out["duration_s"] = report.durations.overall_s
        out["satisfied"] = report.passed  # within margin and every check passed
        if plots:
            from stlmission.plots import make_figures

            with stage("plot"), tempfile.TemporaryDirectory() as figures:
                make_figures(plan, figures)
        if not plan.passed:
            out["status"] = "unsatisfied"
            out["reason"] = plan.reason
        elif not report.passed:
            out["status"] = "report-failed"
            out["reason"] = report.reason
    except InfeasibleError as exc:
        out["status"] = "infeasible"
        out["reason"] = str(exc)
    except StlMissionError as exc:
        out["status"] = f"error(exit {exc.exit_code})"
        out["reason"] = str(exc)
    times["total"] = sum(times.values())
    cpu["total"] = sum(cpu.values())
    return out


def summarise(runs: list[dict[str, Any]]) -> dict[str, Any]:
    """Medians of the numbers of ``runs``; the status of the last run, or 'mixed'."""
    keys = ("makespan_s", "duration_s", "initial_robustness", "robustness", "milp_gap")
    summary: dict[str, Any] = {
        "runs": len(runs),
        "times": {s: median([r["times"].get(s) for r in runs]) for s in (*STAGES, "total")},
        "cpu": {s: median([r.get("cpu", {}).get(s) for r in runs]) for s in (*STAGES, "total")},
    }
    for key in keys:
        summary[key] = median([r.get(key) for r in runs])
        vals = {r.get(key) for r in runs if r.get(key) is not None}
        if key in ("robustness", "makespan_s") and len(vals) > 1:
            summary[f"{key}_range"] = [min(vals), max(vals)]
    statuses = {r["status"] for r in runs}
    summary["status"] = statuses.pop() if len(statuses) == 1 else "mixed"
    for key in (
        "milp_status", "ipopt_status", "ipopt_iterations", "reason", "satisfied", "tasks",
        "drones", "drone_samples", "nlp",
    ):  # fmt: skip
        summary[key] = runs[-1].get(key)
    times = [r["times"]["total"] for r in runs]
    summary["total_min_s"], summary["total_max_s"] = min(times), max(times)
    return summary


# -- section: missions ---------------------------------------------------------------


def bench_missions(runs: int) -> tuple[list[dict[str, Any]], dict[str, Any]]:
    paths = sorted(MISSIONS.glob("*.yaml"))
    raw: dict[str, list[dict[str, Any]]] = {p.stem: [] for p in paths}
    for i in range(runs):
        for p in paths:
            print(f"  [missions] run {i + 1}/{runs}: {p.stem} ...", file=sys.stderr, flush=True)
            raw[p.stem].append(run_pipeline(p))
    rows = []
    for name, results in raw.items():
        s = summarise(results)
        rows.append({"mission": name, **s})
    base = next((r["times"]["total"] for r in rows if r["mission"] == "mockup_2uav"), None)
    for r in rows:
        r["x_mockup"] = r["times"]["total"] / base if base else None
    return rows, raw


def print_missions(rows: list[dict[str, Any]]) -> None:
    cols = [
        ("mission", 24), ("D", 2), ("n", 3), *[(f"{s}_s", 10) for s in STAGES],
        ("total_s", 8), ("x mockup", 8), ("rho_milp", 9), ("rho_nlp", 8), ("makespan", 8),
        ("duration", 8), ("status", 13),
    ]  # fmt: skip
    table = []
    for r in rows:
        t = r["times"]
        table.append(
            [
                f"{r['mission']:<24}", fmt(r.get("drones"), "d", 2), fmt(r.get("tasks"), "d", 3),
                *[fmt(t.get(s), ".2f", 10) for s in STAGES], fmt(t["total"], ".1f"),
                fmt(r["x_mockup"], ".2f"), fmt(r.get("initial_robustness"), ".4f", 9),
                fmt(r.get("robustness"), ".4f"), fmt(r.get("makespan_s"), ".1f"),
                fmt(r.get("duration_s"), ".1f"), f"{r['status']:>13}",
            ]
        )  # fmt: skip
    runs = rows[0]["runs"] if rows else 0
    print_table(
        f"shipped missions: wall time per stage, median of {runs} run(s); robustness after "
        "the MILP guess (rho_milp) and after the NLP (rho_nlp); makespan = allocation, "
        "duration = report",
        cols,
        table,
    )
    for r in rows:
        extra = []
        if r["status"] != "ok" and r.get("reason"):
            extra.append(f"{r['status']}: {r['reason']}")
        if "robustness_range" in r:
            extra.append(f"robustness varied across runs: {r['robustness_range']}")
        if "makespan_s_range" in r:
            extra.append(f"makespan varied across runs: {r['makespan_s_range']}")
        for e in extra:
            print(f"  {r['mission']}: {e}")


# -- section: sweep ------------------------------------------------------------------

#: Blade sides that can be scanned with the rotor parked in a Y (blade 1's suction side
#: faces the tower and is left out, as in missions/nrel5mw_6uav_large.yaml).
BLADE_SIDES = [
    (2, "pressure"), (3, "pressure"), (1, "pressure"), (2, "leading"), (3, "leading"),
    (1, "leading"), (2, "trailing"), (3, "trailing"), (1, "trailing"), (2, "suction"),
    (3, "suction"),
]  # fmt: skip
#: The shipped NREL-5MW mission's three airframes, cycled over the fleet.
AIRFRAMES = [
    ([8.0, 8.0, 4.0], [3.0, 3.0, 2.0]),
    ([6.0, 6.0, 3.0], [2.5, 2.5, 1.5]),
    ([5.0, 5.0, 3.0], [2.0, 2.0, 1.5]),
]
PYLON_DWELL_S = 5.0
BLADE_DWELL_S = 40.0


def sweep_mission(drones: int, tasks: int, separation_m: float = 5.0) -> dict[str, Any]:
    """An NREL-5MW mission with ``drones`` drones and ``tasks`` tasks (as a dict).

    Tasks: ``min(11, tasks // 4)`` blade sides, the rest pylon targets picked evenly
    from a grid of 10 heights (10-73 m) x 10 azimuths (90-270 deg, the side away from
    the hanging blade 1). Homes along y = -45 m, 2.5 x separation apart at least. The
    horizon is 1.5 x a crude per-drone work estimate, rounded up to 10 s.
    """
    base = yaml.safe_load((MISSIONS / "nrel5mw_3uav.yaml").read_text())
    n_blades = min(len(BLADE_SIDES), tasks // 4)
    n_pylons = tasks - n_blades
    grid = [(10.0 + 7.0 * i, 90.0 + 20.0 * j) for i in range(10) for j in range(10)]
    if n_pylons > len(grid):
        raise ValueError(f"at most {len(grid) + len(BLADE_SIDES)} tasks")
    picks = sorted({round(k * (len(grid) - 1) / max(n_pylons - 1, 1)) for k in range(n_pylons)})
    spacing = max(2.5 * separation_m, 80.0 / max(drones - 1, 1))
    xs = [spacing * (k - (drones - 1) / 2) for k in range(drones)]
    fleet = []
    for k in range(drones):
        v, a = AIRFRAMES[k % len(AIRFRAMES)]
        fleet.append(
            {
                "name": f"uav{k + 1}",
                "home_m": [round(xs[k], 3), -45.0, 2.0],
                "max_velocity_mps": list(v),
                "max_acceleration_mps2": list(a),
            }
        )
    half_width = max(100.0, abs(xs[0]) + 20.0)
    work = n_pylons * (PYLON_DWELL_S + 6.0) + n_blades * (BLADE_DWELL_S + 25.0)
    horizon = 10 * math.ceil(1.5 * (work / drones + 80.0) / 10)
    base.update(
        name=f"sweep_{drones}uav_{tasks}tasks",
        horizon_s=float(horizon),
        workspace={
            "min_m": [-half_width, -100.0, 0.0],
            "max_m": [half_width, 100.0, 160.0],
        },
        fleet=fleet,
    )
    base["tasks"]["pylon"]["dwell_s"] = PYLON_DWELL_S
    base["tasks"]["pylon"]["targets"] = [
        {"height_m": grid[i][0], "azimuth_deg": grid[i][1]} for i in picks
    ]
    base["tasks"]["blades"]["dwell_s"] = BLADE_DWELL_S
    base["tasks"]["blades"]["scans"] = [{"blade": b, "side": s} for b, s in BLADE_SIDES[:n_blades]]
    base["safety"]["separation_m"] = separation_m
    assert len(base["tasks"]["pylon"]["targets"]) == n_pylons
    return base


def write_sweep_mission(folder: Path, drones: int, tasks: int) -> Path:
    path = folder / f"sweep_{drones}x{tasks}.yaml"
    path.write_text(yaml.safe_dump(sweep_mission(drones, tasks), sort_keys=False))
    return path


def run_cell(path: Path, timeout_s: float) -> dict[str, Any]:
    """One pipeline run (no plots) of ``path`` in a child process, killed at the timeout."""
    with tempfile.TemporaryDirectory() as tmp:
        result = Path(tmp) / "cell.json"
        cmd = [*SELF, "--cell", str(path), str(result)]
        began = time.perf_counter()
        try:
            proc = subprocess.run(
                cmd, capture_output=True, text=True, timeout=timeout_s, check=False
            )
        except subprocess.TimeoutExpired:
            return {"status": "timeout", "times": {"total": time.perf_counter() - began}}
        if proc.returncode != 0 or not result.exists():
            tail = (proc.stderr or "").strip().splitlines()[-1:] or ["no output"]
            return {
                "status": f"crash(rc {proc.returncode})",
                "reason": tail[0],
                "times": {"total": time.perf_counter() - began},
            }
        out: dict[str, Any] = json.loads(result.read_text())
        out["wall_s"] = time.perf_counter() - began
        return out


def bench_sweep(
    drones_list: list[int],
    tasks_list: list[int],
    runs: int,
    cell_budget_s: float,
    cell_timeout_s: float,
    sweep_budget_s: float,
    repeat_under_s: float,
    folder: Path,
) -> tuple[list[dict[str, Any]], dict[str, Any]]:
    began = time.perf_counter()
    done: dict[tuple[int, int], dict[str, Any]] = {}
    raw: dict[str, list[dict[str, Any]]] = {}
    rows = []
    for tasks in tasks_list:
        for drones in drones_list:
            key = f"{drones}x{tasks}"
            path = write_sweep_mission(folder, drones, tasks)
            mission = yaml.safe_load(path.read_text())
            row: dict[str, Any] = {
                "cell": key,
                "drones": drones,
                "tasks": tasks,
                "horizon_s": mission["horizon_s"],
            }
            blocker = next(
                (
                    f"{d}x{n} {r['status']} in {r['times']['total']:.0f} s"
                    for (d, n), r in done.items()
                    if d <= drones and n <= tasks and (d, n) != (drones, tasks)
                    and (r["status"] in ("timeout", "skipped")
                         or r["times"]["total"] > cell_budget_s)
                ),
                None,
            )  # fmt: skip
            elapsed = time.perf_counter() - began
            if blocker is None and elapsed > sweep_budget_s:
                blocker = f"sweep budget {sweep_budget_s:.0f} s used"
            if blocker is not None:
                row.update(status="skipped", reason=blocker, runs=0, times={"total": 0.0})
                done[(drones, tasks)] = row
                rows.append(row)
                print(f"  [sweep] {key}: skipped ({blocker})", file=sys.stderr, flush=True)
                continue
            results = []
            for i in range(runs):
                print(
                    f"  [sweep] {key} run {i + 1}/{runs} (horizon {mission['horizon_s']:g} s) ...",
                    file=sys.stderr,
                    flush=True,
                )
                results.append(run_cell(path, cell_timeout_s))
                last = results[-1]
                print(
                    f"  [sweep] {key}: {last['status']} in {last['times']['total']:.1f} s",
                    file=sys.stderr,
                    flush=True,
                )
                # Only quick cells are repeated: one slow run is its own median.
                if last["status"] in ("timeout",) or last["times"]["total"] > repeat_under_s:
                    break
            raw[key] = results
            s = summarise(results)
            row.update(s)
            done[(drones, tasks)] = row
            rows.append(row)
    base = done.get((drones_list[0], tasks_list[0]))
    base_t = base["times"]["total"] if base and base["status"] != "skipped" else None
    for r in rows:
        r["x_base"] = r["times"]["total"] / base_t if base_t and r["status"] != "skipped" else None
    return rows, raw


def print_sweep(rows: list[dict[str, Any]], base_cell: str) -> None:
    cols = [
        ("D x n", 7), ("horizon", 7), ("D*samples", 9), ("runs", 4), ("targ_s", 7),
        ("alloc_s", 8), ("refine_s", 8), ("ref_cpu", 8), ("iters", 5), ("nlp_vars", 8),
        ("nlp_rows", 8), ("jac_nnz", 8), ("hess_nnz", 8), ("report_s", 8),
        ("total_s", 8), (f"x {base_cell}", 7), ("milp", 10), ("gap", 7),
        ("rho_milp", 9), ("rho_nlp", 8), ("makespan", 8), ("duration", 8), ("status", 13),
    ]  # fmt: skip
    table = []
    for r in rows:
        t = r["times"]
        skipped = r["status"] == "skipped"
        gap = r.get("milp_gap")
        table.append(
            [
                f"{r['cell']:<7}", fmt(r["horizon_s"], ".0f", 7),
                fmt(r.get("drone_samples"), "d", 9), fmt(r.get("runs"), "d", 4),
                fmt(None if skipped else t.get("targets"), ".2f", 7),
                fmt(None if skipped else t.get("allocate")),
                fmt(None if skipped else t.get("refine")),
                fmt(None if skipped else r.get("cpu", {}).get("refine")),
                fmt(r.get("ipopt_iterations"), "d", 5),
                *(fmt((r.get("nlp") or {}).get(k), "d", 8)
                  for k in ("variables", "rows", "jac_nnz", "hess_nnz")),
                fmt(None if skipped else t.get("report")),
                fmt(None if skipped else t.get("total"), ".1f"),
                fmt(r.get("x_base"), ".2f", 7), fmt(r.get("milp_status"), "", 10),
                pct(gap, ".1f", 7),
                fmt(r.get("initial_robustness"), ".4f", 9), fmt(r.get("robustness"), ".4f"),
                fmt(r.get("makespan_s"), ".1f"), fmt(r.get("duration_s"), ".1f"),
                f"{r['status']:>13}",
            ]
        )  # fmt: skip
    print_table(
        "scaling sweep: generated NREL-5MW missions, D drones x n tasks (no plots; median of "
        "the runs, slow cells run once)",
        cols,
        table,
    )
    for r in rows:
        if r["status"] != "ok" and r.get("reason"):
            print(f"  {r['cell']}: {r['status']}: {r['reason']}")
    for clock in ("times", "cpu"):
        fit = growth_exponent(rows, clock)
        if fit is not None:
            exponent, cells = fit
            what = "wall" if clock == "times" else "CPU"
            print(f"  refine {what} time ~ (drones x samples)^{exponent:.2f} "
                  f"(least squares in log-log over {cells} cells)")  # fmt: skip
    fit = growth_exponent(rows, "cpu", per_iteration=True)
    if fit is not None:
        print(f"  refine CPU time per IPOPT iteration ~ (drones x samples)^{fit[0]:.2f} "
              f"(the rest of the growth is in the iteration counts)")  # fmt: skip


def growth_exponent(
    rows: list[dict[str, Any]], clock: str = "cpu", per_iteration: bool = False
) -> tuple[float, int] | None:
    """Slope of log(refine time) against log(drones x samples) over the cells that ran
    (``clock``: ``"times"`` for wall, ``"cpu"``), and how many cells it used; ``None``
    with fewer than two distinct sizes. ``per_iteration``: of refine time over the
    cell's IPOPT iterations (the cost of one iteration, rounds' builds included)."""
    points = [
        (
            math.log(r["drone_samples"]),
            math.log(r[clock]["refine"] / (r["ipopt_iterations"] if per_iteration else 1)),
        )
        for r in rows
        if r["status"] != "skipped"
        and r.get("drone_samples")
        and (r.get(clock) or {}).get("refine")
        and (not per_iteration or r.get("ipopt_iterations"))
    ]
    xs = [x for x, _ in points]
    if len(set(xs)) < 2:
        return None
    mx, my = statistics.fmean(xs), statistics.fmean(y for _, y in points)
    slope = sum((x - mx) * (y - my) for x, y in points) / sum((x - mx) ** 2 for x in xs)
    return slope, len(points)


# -- section: stl --------------------------------------------------------------------


def bench_stl_section(sizes: list[int], repeats: int, rt_repeats: int) -> list[dict[str, Any]]:
    from stlmission.maths.stl import parse, robustness

    try:
        import rtamt
    except ImportError:
        rtamt = None
    rows = []
    for n in sizes:
        print(f"  [stl] {n} samples ...", file=sys.stderr, flush=True)
        ours_text, rt_text, env, trace, data = bench_stl.build_problem(n)
        formula = parse(ours_text)
        nodes = sum(1 for _ in formula.subformulas())
        ours_value, ours_t = timed(lambda f=formula, t=trace, e=env: robustness(f, t, e), repeats)
        row: dict[str, Any] = {
            "samples": n,
            "nodes": nodes,
            "ours_s": ours_t,
            "ours_runs": repeats,
            "robustness": ours_value,
        }
        if rtamt is not None:
            spec = rtamt.StlDiscreteTimeSpecification()
            for key in data:
                if key != "time":
                    spec.declare_var(key, "float")
            spec.set_sampling_period(round(bench_stl.DT * 1000), "ms", 0.1)
            spec.spec = rt_text
            spec.parse()

            def run_rtamt(s: Any = spec, d: dict[str, Any] = data) -> float:
                return float(s.evaluate(d)[0][1])

            rt_value, rt_t = timed(run_rtamt, rt_repeats)
            row.update(
                rtamt_s=rt_t,
                rtamt_runs=rt_repeats,
                rtamt_robustness=rt_value,
                agree=abs(ours_value - rt_value) <= 1e-9,
                ratio=rt_t / ours_t,
            )
        rows.append(row)
    return rows


def print_stl(rows: list[dict[str, Any]]) -> None:
    cols = [
        ("samples", 8), ("nodes", 6), ("ours_s", 9), ("runs", 4), ("rtamt_s", 9),
        ("runs", 4), ("rtamt/ours", 10), ("robustness", 14), ("agree", 6),
    ]  # fmt: skip
    table = [
        [
            f"{r['samples']:<8d}", fmt(r["nodes"], "d", 6), fmt(r["ours_s"], ".4f", 9),
            fmt(r["ours_runs"], "d", 4), fmt(r.get("rtamt_s"), ".4f", 9),
            fmt(r.get("rtamt_runs"), "d", 4), fmt(r.get("ratio"), ".1f", 10),
            fmt(r["robustness"], ".10g", 14), fmt(str(r.get("agree", "-")), "", 6),
        ]
        for r in rows
    ]  # fmt: skip
    print_table(
        "exact STL robustness vs rtamt (benchmarks/bench_stl.py's formula: 3 drones, 20 "
        "obstacles, 15 tasks; same raw signals; parse excluded; median times)",
        cols,
        table,
    )


# -- section: milp -------------------------------------------------------------------


def bench_milp_section(
    scenes: list[tuple[int, int]], repeats: int, time_limit_s: float, folder: Path
) -> list[dict[str, Any]]:
    from stlmission.allocation.graph import build_task_graph
    from stlmission.application.stages import targets_stage
    from stlmission.kernel.errors import StlMissionError
    from stlmission.model.mission_parsing import load_mission

    rows: list[dict[str, Any]] = []
    for drones, tasks in scenes:
        path = write_sweep_mission(folder, drones, tasks)
        scene, _ = targets_stage(load_mission(path))
        graph = build_task_graph(scene, scene.mission.solver.grid)
        for objective in ("makespan", "total"):
            for exact in (False, True):
                mode = "exact" if exact else "default"
                print(
                    f"  [milp] {drones}x{tasks} {objective} {mode} ...", file=sys.stderr, flush=True
                )
                reps = repeats if not exact else max(1, repeats // 3)
                row: dict[str, Any] = {
                    "scene": f"{drones}x{tasks}",
                    "drones": drones,
                    "tasks": tasks,
                    "nodes": len(graph.nodes),
                    "objective": objective,
                    "mode": mode,
                    "runs": reps,
                }
                began = time.perf_counter()
                try:
                    t, out = bench_allocate.milp_run(
                        graph, objective, exact, time_limit_s, reps, "highspy"
                    )
                except StlMissionError as exc:
                    # E.g. exact mode finding no incumbent within the limit: a result.
                    row.update(
                        time_s=(time.perf_counter() - began) / reps,
                        status="no solution",
                        reason=str(exc),
                        value=None,
                        gap=None,
                        subtours_repaired=None,
                        cuts=None,
                    )
                else:
                    row.update(
                        time_s=t,
                        status=out.status,
                        proven_optimal=out.proven_optimal,
                        value=out.objective_value,
                        bound=out.bound if math.isfinite(out.bound) else None,
                        gap=out.gap if math.isfinite(out.gap) else None,
                        subtours_repaired=out.subtours_repaired,
                        cuts=out.cuts_added,
                        solves=out.solves,
                    )
                rows.append(row)
            default_row, exact_row = rows[-2], rows[-1]
            exact_row["x_default_time"] = exact_row["time_s"] / default_row["time_s"]
            if exact_row["value"] is not None and default_row["value"] is not None:
                exact_row["value_vs_default"] = exact_row["value"] / default_row["value"]
    return rows


def print_milp(rows: list[dict[str, Any]], time_limit_s: float) -> None:
    cols = [
        ("scene", 6), ("nodes", 5), ("objective", 9), ("mode", 7), ("time_s", 8), ("runs", 4),
        ("t/default", 9), ("status", 11), ("value", 10), ("v/default", 9), ("gap", 8),
        ("subt", 4), ("cuts", 5),
    ]  # fmt: skip
    table = []
    for r in rows:
        gap = r["gap"]
        table.append(
            [
                f"{r['scene']:<6}", fmt(r["nodes"], "d", 5), f"{r['objective']:>9}",
                f"{r['mode']:>7}", fmt(r["time_s"], ".2f"), fmt(r["runs"], "d", 4),
                fmt(r.get("x_default_time"), ".2f", 9), f"{r['status']:>11}",
                fmt(r["value"], ".2f", 10), fmt(r.get("value_vs_default"), ".4f", 9),
                pct(gap, ".2f", 8),
                fmt(r["subtours_repaired"], "d", 4), fmt(r["cuts"], "d", 5),
            ]
        )  # fmt: skip
    print_table(
        f"allocation MILP on the sweep scenes: default (subtour repair) vs exact (lazy cuts), "
        f"HiGHS, time limit {time_limit_s:g} s; value in s (makespan or total)",
        cols,
        table,
    )
    for r in rows:
        if r.get("reason"):
            print(f"  {r['scene']} {r['objective']} {r['mode']}: {r['status']}: {r['reason']}")


# -- main ----------------------------------------------------------------------------


# -- section: run ---------------------------------------------------------------------


def _timed_child(command: list[str], env: dict[str, str] | None = None) -> tuple[int, float, float]:
    """Run ``command``; its exit code, wall time and CPU time (user + system) in s."""
    done = run_child(command, env)
    return done.exit_code, done.wall_s, done.cpu_s


def _planning_only(cli: list[str], env: dict[str, str]) -> list[str]:
    """``--no-fly`` when the timed ``stlmission`` has it: a mission's flight section would
    otherwise fly its 59 flights inside the timed run (older checkouts have neither)."""
    shown = subprocess.run(
        [*cli, "run", "--help"], env=env, capture_output=True, text=True, check=False
    )
    return ["--no-fly"] if "--no-fly" in shown.stdout else []


def bench_run(mission: Path, runs: int, folder: Path, from_source: bool = False) -> dict[str, Any]:
    """The ``run`` section: see the module docstring."""
    cli = [sys.executable, "-m", "stlmission"]
    env = dict(os.environ)
    options = ["--no-plots", *_planning_only(cli, env)]
    if not from_source:
        env.pop("PYTHONDONTWRITEBYTECODE", None)
        warm = folder / "warm-up"
        warm.mkdir(parents=True, exist_ok=True)
        _timed_child([*cli, "run", str(mission), "-o", str(warm), *options], env)
    totals: list[dict[str, float]] = []
    stages: list[dict[str, Any]] = []
    for i in range(runs):
        out = folder / f"run_{i}"
        out.mkdir(parents=True, exist_ok=True)
        command = [*cli, "run", str(mission), "-o", str(out), *options]
        code, wall, cpu = _timed_child(command, env)
        totals.append({"exit": code, "wall": wall, "cpu": cpu})
        result = folder / f"run_{i}.json"
        child = [
            sys.executable,
            "-m",
            __spec__.name,
            "--run-child",
            str(mission),
            str(out),
            str(result),
        ]
        code, wall, cpu = _timed_child([*child, repr(time.time())], env)
        row = json.loads(result.read_text()) if code == 0 else {}
        row.update(exit=code, child_wall=wall, child_cpu=cpu)
        stages.append(row)
        print(f"  run {i + 1}/{runs}: {totals[-1]['wall']:.2f} s wall, "
              f"{totals[-1]['cpu']:.2f} s CPU (exit {totals[-1]['exit']})", flush=True)  # fmt: skip
    helps = [_timed_child([*cli, "--help"], env) for _ in range(5)]
    return {
        "mission": mission.name,
        "from_source": from_source,
        "load_average": load_average(),
        "total": totals,
        "stages": stages,
        "help_wall_s": [h[1] for h in helps],
    }


def print_run(result: dict[str, Any]) -> None:
    def stat(values: list[float]) -> str:
        return f"{median(values):7.2f} {min(values):7.2f} {max(values):7.2f}"

    rows = [
        [f"{'run (whole command)':22s}", stat([t["wall"] for t in result["total"]]),
         stat([t["cpu"] for t in result["total"]])],
    ]  # fmt: skip
    for name in RUN_STAGES:
        runs = [r for r in result["stages"] if name in r.get("wall", {})]
        cpus = [r["cpu"][name] for r in runs if name in r["cpu"]]
        if runs:
            rows.append([f"  {name:20s}", stat([r["wall"][name] for r in runs]),
                         stat(cpus) if cpus else f"{'-':>7s}"])  # fmt: skip
    source = ", modules compiled from source" if result["from_source"] else ""
    print_table(
        f"stlmission run {result['mission']} --no-plots ({len(result['total'])} runs{source})",
        [("step", 22), ("wall med/min/max (s)", 23), ("CPU med/min/max (s)", 23)],
        rows,
    )
    helps = result["help_wall_s"]
    print(f"stlmission --help: {median(helps):.3f} s wall (median of {len(helps)})")


def _run_child(mission: str, folder: str, result: str, launched: str) -> int:
    """Child of the ``run`` section: ``run_stages`` as ``stlmission run`` calls it, with
    the wall and CPU time of the startup (interpreter and imports, from ``launched``, the
    parent's clock when it started this process) and of every stage."""
    from stlmission.application.stages import run_stages
    from stlmission.model.mission_parsing import load_mission

    wall = {"startup": time.time() - float(launched)}
    cpu = {"startup": time.process_time()}
    run = run_stages(load_mission(mission), Path(folder))
    wall.update(run.stage_times_s)
    cpu.update(getattr(run, "stage_cpu_s", {}))  # stlmission before 2026-12: wall only
    Path(result).write_text(json.dumps({"wall": wall, "cpu": cpu}))
    return 0


@contextlib.contextmanager
def nlp_size_probe() -> Iterator[dict[str, int]]:
    """Record the size of the largest refinement NLP built inside the block.

    Yields a dict that, on exit, holds ``variables``, ``rows``, ``jac_nnz``,
    ``hess_nnz`` (upper triangle, the affine rows left out) of the largest IPOPT solver
    the refinement built, and ``builds`` (how many it built), from the library's record
    of its builds (:func:`stlmission.refinement.ipopt.observe_solver_builds`). These
    sizes grow ~linearly with drones x samples; MUMPS' fill-in (factor entries, front
    sizes) does not, see ``print_sweep``.
    """
    from stlmission.refinement.ipopt import observe_solver_builds

    sizes: dict[str, int] = {"builds": 0}
    with observe_solver_builds() as builds:
        yield sizes
    sizes["builds"] = len(builds)
    for build in builds:  # the last of equally large ones, as they were built
        if build.variables >= sizes.get("variables", -1):
            sizes.update(variables=build.variables, rows=build.rows, jac_nnz=build.jac_nnz)
            if build.hess_nnz is not None:
                sizes["hess_nnz"] = build.hess_nnz


def _cell_main(mission: str, result: str) -> int:
    """Child-process entry of one sweep cell (``--cell MISSION RESULT``)."""
    import logging

    logging.disable(logging.CRITICAL)
    warm_imports()
    with nlp_size_probe() as sizes:
        out = run_pipeline(Path(mission), plots=False)
    out["nlp"] = sizes
    Path(result).write_text(json.dumps(out))
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description=(__doc__ or "").splitlines()[0],
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--runs", type=int, default=3, help="runs per mission/cell (median)")
    parser.add_argument("--quick", action="store_true", help="one run, small sweep (smoke test)")
    parser.add_argument("--only", nargs="+", choices=SECTIONS, help="sections to run")
    parser.add_argument("--out", default="bench_out", help="folder for bench.json and CSVs")
    parser.add_argument(
        "--cell-budget",
        type=float,
        default=240.0,
        help="skip sweep cells bigger than one slower than this (s)",
    )
    parser.add_argument(
        "--cell-timeout", type=float, default=600.0, help="kill a sweep cell run after this (s)"
    )
    parser.add_argument(
        "--sweep-budget",
        type=float,
        default=900.0,
        help="start no sweep cell after this much sweep time (s)",
    )
    parser.add_argument(
        "--milp-time-limit",
        type=float,
        default=15.0,
        help="MILP time limit in the milp section (s)",
    )
    parser.add_argument(
        "--run-mission",
        default=str(MISSIONS / "nrel5mw_3uav.yaml"),
        help="mission of the run section",
    )
    parser.add_argument(
        "--run-from-source",
        action="store_true",
        help="run section: keep PYTHONDONTWRITEBYTECODE, no warm-up run",
    )
    parser.add_argument("--cell", nargs=2, help=argparse.SUPPRESS)  # child process
    parser.add_argument("--run-child", nargs=4, help=argparse.SUPPRESS)  # child process
    args = parser.parse_args(argv)  # fmt: skip
    if args.cell:
        return _cell_main(*args.cell)
    if args.run_child:
        return _run_child(*args.run_child)
    if args.runs < 1:
        parser.error("--runs must be >= 1")

    import logging

    logging.disable(logging.CRITICAL)  # the stages' progress lines are not benchmark output
    sections = args.only or list(DEFAULT_SECTIONS)
    runs = 1 if args.quick else args.runs
    drones_list = [2, 4] if args.quick else [2, 4, 8, 10]
    tasks_list = [10] if args.quick else [10, 40, 100]
    out_dir = Path(args.out)
    out_dir.mkdir(parents=True, exist_ok=True)
    info = machine_info()
    print_machine(info)
    began = time.perf_counter()
    if sections != ["run"]:  # the run section measures the imports: nothing warmed
        warm_imports()
        print(f"(imports of casadi, cvxpy, matplotlib, trimesh done before timing: "
              f"{time.perf_counter() - began:.1f} s)")  # fmt: skip
    result: dict[str, Any] = {"machine": info, "quick": args.quick, "runs": runs}

    def section(name: str, fn: Callable[[], None]) -> None:
        if name in sections:
            start = time.perf_counter()
            try:
                fn()
            except Exception as exc:  # one broken section must not lose the others
                import traceback

                traceback.print_exc()
                result.setdefault("errors", {})[name] = repr(exc)
                print(f"({name}: FAILED: {exc!r})", flush=True)
            result.setdefault("section_wall_s", {})[name] = time.perf_counter() - start
            print(f"({name}: {time.perf_counter() - start:.0f} s wall)", flush=True)
            (out_dir / "bench.json").write_text(json.dumps(result, indent=1, default=str))

    def missions() -> None:
        rows, raw = bench_missions(runs)
        result["missions"] = {"summary": rows, "runs": raw}
        print_missions(rows)
        write_csv(out_dir / "missions.csv", [_flat(r) for r in rows])

    tmp = tempfile.TemporaryDirectory(prefix="stlmission-bench-")
    folder = Path(tmp.name)

    def sweep() -> None:
        rows, raw = bench_sweep(
            drones_list,
            tasks_list,
            runs,
            args.cell_budget,
            args.cell_timeout,
            args.sweep_budget,
            repeat_under_s=45.0,
            folder=folder,
        )
        fits = {c: growth_exponent(rows, c) for c in ("times", "cpu")}
        result["sweep"] = {"summary": rows, "runs": raw, "refine_growth_exponent": fits}
        print_sweep(rows, f"{drones_list[0]}x{tasks_list[0]}")
        write_csv(out_dir / "sweep.csv", [_flat(r) for r in rows])

    def stl() -> None:
        sizes = [1000] if args.quick else [1000, 10_000]
        rows = bench_stl_section(sizes, repeats=max(runs, 3), rt_repeats=runs)
        result["stl"] = rows
        print_stl(rows)
        write_csv(out_dir / "stl.csv", rows)

    def milp() -> None:
        scenes = [(2, 10), (4, 10)] if args.quick else [(2, 10), (4, 10), (8, 10), (2, 40),
                                                         (4, 40), (8, 40)]  # fmt: skip
        limit = min(args.milp_time_limit, 10.0) if args.quick else args.milp_time_limit
        rows = bench_milp_section(scenes, runs, limit, folder)
        result["milp"] = rows
        print_milp(rows, limit)
        write_csv(out_dir / "milp.csv", rows)

    def run() -> None:
        row = bench_run(Path(args.run_mission), runs, folder, args.run_from_source)
        result["run"] = row
        print_run(row)
        per_run = [
            {"run": i, **t, **{f"{k}_wall_s": v for k, v in r.get("wall", {}).items()},
             **{f"{k}_cpu_s": v for k, v in r.get("cpu", {}).items()}}
            for i, (t, r) in enumerate(zip(row["total"], row["stages"]))
        ]  # fmt: skip
        write_csv(out_dir / "run.csv", per_run)

    try:
        section("run", run)
        section("missions", missions)
        section("sweep", sweep)
        section("stl", stl)
        section("milp", milp)
    finally:
        tmp.cleanup()
    result["load_average_end"] = load_average()
    result["wall_s"] = time.perf_counter() - began
    (out_dir / "bench.json").write_text(json.dumps(result, indent=1, default=str))
    load = result["load_average_end"]
    print()
    if load:
        print(f"load average at end: {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}")
    print(f"total wall time {result['wall_s']:.0f} s; results in {out_dir}/ "
          f"(bench.json, {', '.join(s + '.csv' for s in sections)})")  # fmt: skip
    return 0


def _flat(row: dict[str, Any]) -> dict[str, Any]:
    """A CSV row: the per-stage times as ``<stage>_s`` columns."""
    flat = {k: v for k, v in row.items() if k != "times"}
    flat.pop("cpu", None)
    for key, value in (flat.pop("nlp", None) or {}).items():
        flat[f"nlp_{key}"] = value
    for stage, t in row.get("times", {}).items():
        flat[f"{stage}_s"] = t
    for stage, t in row.get("cpu", {}).items():
        flat[f"{stage}_cpu_s"] = t
    return flat


if __name__ == "__main__":
    from stlmission.cli import single_threaded_blas

    single_threaded_blas()  # as stlmission does, before numpy is imported
    raise SystemExit(main())
