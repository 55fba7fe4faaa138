"""Collect the study's cases and flights into one CSV, and draw the study figures.

    python collect.py csv OUT.csv [--root DIR] --cases CASE_DIR... [--flights STATUS...]
        one row per case folder (kind "plan") and per flight status file (kind "flight");
        with --root, a row's case is the folder's path under DIR and its mission the
        first part of that path
    python collect.py figure IN.csv OUT.png [--mission M] [--horizon T] [--cases CASE...]
        robustness (whole formula and separation clauses) and mission duration vs fleet
        size, one line per Γ_dis, for the plans of one mission and deadline
    python collect.py flights IN.csv OUT.png [--mission M] [--horizon T] [--cases CASE...]
        the flown robustness and the share of satisfied flights vs fleet size, one line
        per wind level (median over seeds and Γ_dis, min-max band)

A case folder holds mission.yaml and, per stage, ``<stage>.status`` (one line: stage,
exit code or ``skipped``, wall seconds; see run_stage.sh) next to the stage's artefact.
The case's ``status`` column is ``ok`` (report exit 0), ``unsatisfied`` (refine or
report exit 4: the plan was written but misses its spec or a check),
``infeasible`` (exit 3: e.g. a drone cannot be home by horizon_s) or
``skipped/missing`` (a stage never ran). Numbers come from the artefacts (allocation:
makespan and MILP; plan: robustness after the MILP guess and after the NLP, refine
time from its ``timings``; report: exact robustness, mission duration, minimum
separation, the robustness of the separation clauses alone and the clause that sets the
robustness, ``binding_clause``), so a CSV cell is empty when the stage that makes it did not run.

With the study's ``margin`` set, ``margin.status`` and ``margin.json`` (``stlmission
margin``: N seeded rotorpy flights of the plan) add the ``margin_*`` columns: flights,
how many satisfied the spec and kept ζ, the least flown robustness, the clause that lost
most and the scenario bound of the failure probability.

A flight is ``flights/<wind>_seed<k>.status`` in its case folder (the same format, stage
``simulate``) next to the simulation JSON; its ``status`` is ``ok`` (exit 0: the flown
trace is within margin, robustness >= ζ), ``unsatisfied`` (exit 4: below ζ;
``flown_satisfied`` says whether it is still >= 0), ``infeasible`` (exit 3) or
``skipped`` (no plan to fly), and its numbers come from the simulation's ``final`` and
``replans``.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import statistics
import sys
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import yaml

STAGES = ("targets", "allocate", "refine", "report")
ARTEFACT = {"allocate": "allocation.json", "refine": "plan.json", "report": "report.json"}
COLUMNS = [
    "kind", "case", "mission", "drones", "separation_m", "horizon_s", "margin_m", "standoff_m",
    "scan_speed_mps", "wind", "seed",
    "status", "reason", "makespan_s",
    "duration_s", "initial_robustness", "robustness", "report_robustness", "satisfied",
    "min_separation_m", "separation_robustness", "binding_clause", "milp_status", "milp_gap",
    "milp_s", "refine_s", "ipopt_status", "ipopt_iterations", "targets_wall_s",
    "allocate_wall_s", "refine_wall_s", "report_wall_s", "flown_robustness",
    "flown_satisfied", "replans", "triggers", "excluded_tasks", "flown_binding_clause",
    "simulate_wall_s", "margin_flights", "margin_satisfied", "margin_within",
    "margin_min_flown_robustness", "margin_worst_clause", "margin_failure_bound", "margin_wall_s",
]  # fmt: skip


def _read_status(path: Path) -> tuple[str, float | None]:
    if not path.exists():
        return "missing", None
    parts = path.read_text().split()
    code = parts[1] if len(parts) > 1 else "missing"
    wall = float(parts[2]) if code != "skipped" and len(parts) > 2 else None
    return code, wall


def _status(folder: Path, stage: str) -> tuple[str, float | None]:
    return _read_status(folder / f"{stage}.status")


def _last_line(log: Path) -> str:
    lines = (
        [ln.strip() for ln in log.read_text().splitlines() if ln.strip()] if log.exists() else []
    )
    text = lines[-1] if lines else ""
    return text.removeprefix("stlmission: error: ")


def _reason(folder: Path, stage: str) -> str:
    return _last_line(folder / f"{stage}.log")


def _case_keys(folder: Path, root: Path | None) -> dict[str, Any]:
    mission = yaml.safe_load((folder / "mission.yaml").read_text())
    name = folder.name
    if root is not None:
        name = folder.resolve().relative_to(root.resolve()).as_posix()
    return {
        "case": name,
        "mission": name.split("/")[0] if root is not None else mission.get("name", ""),
        "drones": len(mission["fleet"]),
        "separation_m": mission["safety"]["separation_m"],
        "horizon_s": mission["horizon_s"],
        "margin_m": mission.get("robustness_threshold"),
        "standoff_m": _task_value(mission, "standoff_m"),
        "scan_speed_mps": _task_value(mission, "max_scan_speed_mps", ("blades",)),
    }


def _task_value(
    mission: dict[str, Any], key: str, kinds: Sequence[str] = ("blades", "pylon")
) -> Any:
    """The tasks' ``key`` (the blade scans' first, then the pylon targets')."""
    tasks = mission.get("tasks") or {}
    return next((tasks[k][key] for k in kinds if key in (tasks.get(k) or {})), None)


def _load(folder: Path, stage: str) -> dict[str, Any] | None:
    path = folder / ARTEFACT[stage]
    return json.loads(path.read_text()) if path.exists() else None


def case_row(folder: Path, root: Path | None = None) -> dict[str, Any]:
    """The plan row of one case folder."""
    row: dict[str, Any] = {"kind": "plan", **_case_keys(folder, root)}
    codes = {}
    for stage in STAGES:
        code, wall = _status(folder, stage)
        codes[stage] = code
        row[f"{stage}_wall_s"] = wall
    if any(c == "3" for c in codes.values()):
        row["status"] = "infeasible"
        row["reason"] = _reason(folder, next(s for s in STAGES if codes[s] == "3"))
    elif codes["report"] == "0":
        row["status"] = "ok"
    elif codes["refine"] == "4" or codes["report"] == "4":
        row["status"] = "unsatisfied"
        row["reason"] = _reason(folder, "refine" if codes["refine"] == "4" else "report")
    else:
        row["status"] = "skipped/missing"
    alloc = _load(folder, "allocate") if codes["allocate"] in ("0", "4") else None
    if alloc:
        milp = alloc["milp"]
        row.update(
            makespan_s=alloc["makespan_s"],
            milp_status=milp["status"],
            milp_gap=milp["gap"],
            milp_s=alloc["timings"].get("milp_s"),
        )
    plan = _load(folder, "refine") if codes["refine"] in ("0", "4") else None
    if plan:
        row.update(
            initial_robustness=plan["initial_robustness"],
            robustness=plan["robustness"],
            refine_s=plan["timings"].get("total_s"),
            ipopt_status=plan["solver"]["status"],
            ipopt_iterations=plan["solver"]["iterations"],
        )
    report = _load(folder, "report") if codes["report"] in ("0", "4") else None
    if report:
        row.update(
            report_robustness=report["robustness"],
            satisfied=report["satisfied"],
            duration_s=report["durations"]["overall_s"],
            min_separation_m=report["checks"]["separation"]["min_m"],
        )
        clauses = [c for c in report["clauses"] if c["robustness"] is not None]
        seps = [c["robustness"] for c in clauses if c["kind"] == "separation"]
        row["separation_robustness"] = min(seps) if seps else None
        if clauses:
            row["binding_clause"] = min(clauses, key=lambda c: c["robustness"])["name"]
    margin_code, wall = _status(folder, "margin")
    if margin_code in ("0", "4"):
        study = json.loads((folder / "margin.json").read_text())
        flown = [f["flown_robustness"] for f in study["flights"]]
        row.update(
            margin_flights=len(flown),
            margin_satisfied=sum(f["satisfied"] for f in study["flights"]),
            margin_within=study["within_margin_count"],
            margin_min_flown_robustness=min(flown) if flown else None,
            margin_worst_clause=study["worst_clause"],
            margin_failure_bound=study["bound"]["failure_probability_at_most"],
            margin_wall_s=wall,
        )
    return row


FLIGHT_STATUS = {"0": "ok", "3": "infeasible", "4": "unsatisfied", "skipped": "skipped"}


def flight_row(status: Path, root: Path | None = None) -> dict[str, Any]:
    """The row of one flight, ``CASE/flights/<wind>_seed<k>.status``."""
    wind, _, seed = status.name.removesuffix(".status").rpartition("_seed")
    row: dict[str, Any] = {
        "kind": "flight",
        **_case_keys(status.parent.parent, root),
        "wind": wind,
        "seed": seed,
    }
    code, wall = _read_status(status)
    row["status"] = FLIGHT_STATUS.get(code, "missing")
    row["simulate_wall_s"] = wall
    if code == "skipped":
        # Name the cause: the case's own failure, not "upstream refine skipped".
        plan = case_row(status.parent.parent, root)
        row["reason"] = f"no plan to fly: case {plan['status']}" + (
            f" ({plan['reason']})" if plan.get("reason") else ""
        )
    elif code != "0":
        row["reason"] = _last_line(status.with_suffix(".log"))
    sim_path = status.with_suffix(".json")
    if code in ("0", "4") and sim_path.exists():
        sim = json.loads(sim_path.read_text())
        final = sim["final"]
        clauses = [c for c in final.get("clauses", []) if c["robustness"] is not None]
        row.update(
            flown_robustness=final["robustness"],
            flown_satisfied=final["satisfied"],
            replans=len(sim["replans"]),
            triggers=len(sim["triggers"]),
            excluded_tasks=len(final.get("excluded_tasks", [])),
            flown_binding_clause=(
                min(clauses, key=lambda c: c["robustness"])["name"] if clauses else None
            ),
        )
    return row


def _write_atomic(path: Path, write: Any) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=path.suffix)
    os.close(fd)
    try:
        write(tmp)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def write_csv(
    out: Path, folders: Sequence[Path], flights: Sequence[Path] = (), root: Path | None = None
) -> list[dict[str, Any]]:
    """Write one row per case folder, then one per flight status file; return the rows."""
    plans = sorted(
        (case_row(f, root) for f in folders),
        key=lambda r: (r["mission"], r["horizon_s"], r["separation_m"], r["drones"]),
    )
    flown = sorted(
        (flight_row(f, root) for f in flights),
        key=lambda r: (r["mission"], r["horizon_s"], r["separation_m"], r["drones"], r["wind"],
                       int(r["seed"]) if r["seed"].isdigit() else 0),
    )  # fmt: skip
    rows = plans + flown

    def write(tmp: str) -> None:
        with open(tmp, "w", newline="") as fh:
            writer = csv.DictWriter(fh, fieldnames=COLUMNS, extrasaction="ignore")
            writer.writeheader()
            writer.writerows(rows)

    _write_atomic(out, write)
    return rows


def _num(text: str) -> float:
    return float(text) if text not in ("", None) else math.nan


def _rows(
    csv_path: Path,
    kind: str,
    mission: str | None,
    horizon: str | None,
    cases: Sequence[str] | None = None,
) -> list[dict]:
    """The CSV's rows of one kind, for one mission and deadline and of the ``cases``
    named (None: every one)."""
    with open(csv_path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    return [
        r
        for r in rows
        if r.get("kind", "plan") == kind
        and (mission is None or r.get("mission") == mission)
        and (horizon is None or float(r["horizon_s"]) == float(horizon))
        and (cases is None or r["case"] in cases)
    ]


def draw_figure(
    csv_path: Path,
    out: Path,
    mission: str | None = None,
    horizon: str | None = None,
    cases: Sequence[str] | None = None,
) -> None:
    """The plans of one mission and deadline: robustness, separation margin, duration."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = _rows(csv_path, "plan", mission, horizon, cases)
    if not rows:
        raise SystemExit(f"{csv_path}: no plan rows for mission {mission} horizon {horizon}")
    title = mission or rows[0].get("mission") or "study"
    seps = sorted({float(r["separation_m"]) for r in rows})
    fig, (ax_r, ax_s, ax_d) = plt.subplots(1, 3, figsize=(14, 4.4), constrained_layout=True)
    # Cases often coincide (same duration): a marker and size per Γ_dis keeps every line
    # visible under the next one.
    styles = [("o", 10), ("s", 8), ("^", 6.5), ("D", 4.5), ("v", 3.5)]
    failed: list[str] = []
    for k, sep in enumerate(seps):
        marker, size = styles[k % len(styles)]
        mine = sorted((r for r in rows if float(r["separation_m"]) == sep),
                      key=lambda r: int(r["drones"]))  # fmt: skip
        n = [int(r["drones"]) for r in mine]
        label = f"Γ_dis = {sep:g} m"
        style = {"marker": marker, "ms": size, "label": label}
        (line,) = ax_r.plot(n, [_num(r["report_robustness"]) for r in mine], **style)
        colour = line.get_color()
        dense = [_num(r["min_separation_m"]) - sep for r in mine]
        ax_s.plot(n, dense, color=colour, **style)
        ax_s.plot(n, [_num(r["separation_robustness"]) for r in mine], color=colour, ls="--",
                  lw=1, marker=marker, ms=size / 2, alpha=0.6)  # fmt: skip
        ax_d.plot(n, [_num(r["duration_s"]) for r in mine], color=colour, **style)
        for r, x in zip(mine, n):
            if r["status"] == "ok":
                continue
            failed.append(
                f"{r['case']}: {r['status']}" + (f" ({r['reason']})" if r["reason"] else "")
            )
            # Cross out the cases that did not come out ok, where they have a value.
            for ax, y in ((ax_r, _num(r["report_robustness"])), (ax_d, _num(r["duration_s"])),
                          (ax_s, _num(r["min_separation_m"]) - sep)):  # fmt: skip
                if not math.isnan(y):
                    ax.plot(x, y, marker="x", ms=12, mew=2, color="black")
    binding = sorted({r["binding_clause"] for r in rows if r.get("binding_clause")})
    ax_r.set_title("whole mission formula (report)", fontsize=10)
    ax_r.set_ylabel("exact robustness [m]")
    # Whole-formula values differ by micrometres: no offset axis that blows that up.
    rhos = [v for v in (_num(r["report_robustness"]) for r in rows) if not math.isnan(v)]
    if rhos:
        ax_r.set_ylim(min(0.0, 1.2 * min(rhos)), 1.25 * max(max(rhos), 0.0) + 0.05)
    ax_r.ticklabel_format(axis="y", useOffset=False)
    if failed:
        ax_d.annotate("not ok:\n" + "\n".join(failed), (0.98, 0.84), xycoords="axes fraction",
                      ha="right", va="top", fontsize=6.5, wrap=True)  # fmt: skip
    if binding:
        ax_r.annotate("set by: " + ", ".join(binding), (0.02, 0.02), xycoords="axes fraction",
                      fontsize=7, color="dimgrey")  # fmt: skip
    ax_s.set_title("separation margin min dist - Γ_dis: dense re-check (solid),\n"
                   "STL separation clauses at the samples (dashed)", fontsize=9)  # fmt: skip
    ax_s.set_ylabel("margin [m]")
    ax_s.axhline(0.0, color="black", lw=0.8)
    ax_d.set_title("mission duration (last drone home to stay)", fontsize=10)
    ax_d.set_ylabel("duration [s]")
    horizons = {float(r["horizon_s"]) for r in rows if r.get("horizon_s")}
    for h in horizons:
        ax_d.axhline(h, color="grey", ls="--", lw=1)
        ax_d.annotate(f"horizon_s = {h:g} s", (0.98, h), xycoords=("axes fraction", "data"),
                      ha="right", va="top", fontsize=8, color="grey")  # fmt: skip
    ax_d.set_ylim(0, 1.08 * max(horizons) if horizons else None)
    fleets = sorted({int(r["drones"]) for r in rows})
    for ax in (ax_r, ax_s, ax_d):
        ax.set_xlabel("fleet size (drones)")
        ax.set_xticks(fleets)
        ax.grid(alpha=0.3)
    ax_r.legend(fontsize=8, loc="upper right")
    ax_s.legend(fontsize=8, loc="best")
    ax_d.legend(fontsize=8, loc="lower left")
    fig.suptitle(f"{title}: fleet size and drone separation Γ_dis"
                 " (x: case not satisfied)", fontsize=11)  # fmt: skip
    _write_atomic(out, lambda tmp: fig.savefig(tmp, dpi=120, format=out.suffix.lstrip(".")))
    plt.close(fig)


def draw_flights(
    csv_path: Path,
    out: Path,
    mission: str | None = None,
    horizon: str | None = None,
    cases: Sequence[str] | None = None,
) -> None:
    """The flights of one mission and deadline: flown robustness (median over seeds and
    Γ_dis, min-max band) and the share of flights satisfied, vs fleet size, per wind."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = _rows(csv_path, "flight", mission, horizon, cases)
    if not rows:
        raise SystemExit(f"{csv_path}: no flight rows for mission {mission} horizon {horizon}")
    title = mission or rows[0].get("mission") or "study"
    fig, (ax_r, ax_s) = plt.subplots(1, 2, figsize=(11, 4.2), constrained_layout=True)
    fleets = sorted({int(r["drones"]) for r in rows})
    for wind in sorted({r["wind"] for r in rows}):
        mine = [r for r in rows if r["wind"] == wind]
        xs, med, lo, hi, share = [], [], [], [], []
        for n in fleets:
            flown = [r for r in mine if int(r["drones"]) == n]
            rho = [v for v in (_num(r["flown_robustness"]) for r in flown) if not math.isnan(v)]
            if not flown:
                continue
            xs.append(n)
            med.append(statistics.median(rho) if rho else math.nan)
            lo.append(min(rho) if rho else math.nan)
            hi.append(max(rho) if rho else math.nan)
            # Skipped flights (no plan) count as not satisfied: the case failed before.
            share.append(sum(r["status"] == "ok" for r in flown) / len(flown))
        (line,) = ax_r.plot(xs, med, marker="o", label=f"wind {wind}")
        ax_r.fill_between(xs, lo, hi, color=line.get_color(), alpha=0.2)
        ax_s.plot(xs, share, marker="o", color=line.get_color(), label=f"wind {wind}")
    seeds = len({r["seed"] for r in rows})
    ax_r.set_title(f"flown robustness (median, min-max over {seeds} seeds and every Γ_dis)",
                   fontsize=9)  # fmt: skip
    ax_r.set_ylabel("exact robustness of the flown trace [m]")
    ax_r.axhline(0.0, color="black", lw=0.8)
    ax_s.set_title("flights whose flown trace satisfies the spec", fontsize=10)
    ax_s.set_ylabel("share of flights")
    ax_s.set_ylim(-0.05, 1.05)
    for ax in (ax_r, ax_s):
        ax.set_xlabel("fleet size (drones)")
        ax.set_xticks(fleets)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc="best")
    fig.suptitle(f"{title}: Monte-Carlo flights (stlmission simulate)", fontsize=11)
    _write_atomic(out, lambda tmp: fig.savefig(tmp, dpi=120, format=out.suffix.lstrip(".")))
    plt.close(fig)


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    p_csv = sub.add_parser("csv", help="collect the CSV")
    p_csv.add_argument("out")
    p_csv.add_argument("--root", default=None, help="the study's output folder")
    p_csv.add_argument("--cases", nargs="+", required=True, help="case folders")
    p_csv.add_argument("--flights", nargs="*", default=[], help="flight status files")
    for name in ("figure", "flights"):
        p_fig = sub.add_parser(name, help=f"draw the {name} figure")
        p_fig.add_argument("csv")
        p_fig.add_argument("out")
        p_fig.add_argument("--mission", default=None)
        p_fig.add_argument("--horizon", default=None)
        p_fig.add_argument("--cases", nargs="+", default=None, help="only these cases")
    args = parser.parse_args(argv)
    if args.command == "csv":
        root = Path(args.root) if args.root else None
        rows = write_csv(
            Path(args.out), [Path(a) for a in args.cases], [Path(a) for a in args.flights], root
        )
        counts: dict[str, int] = {}
        for r in rows:
            key = f"{r['kind']} {r['status']}"
            counts[key] = counts.get(key, 0) + 1
        summary = ", ".join(f"{v} {k}" for k, v in sorted(counts.items()))
        print(f"{args.out}: {len(rows)} rows ({summary})", file=sys.stderr)
        return 0
    draw = draw_figure if args.command == "figure" else draw_flights
    draw(Path(args.csv), Path(args.out), args.mission, args.horizon, args.cases)
    print(f"{args.out}: written", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
