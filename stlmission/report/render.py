"""The report as text or Markdown tables (``stlmission report --format text|markdown``)."""

from __future__ import annotations

from collections.abc import Iterator

from stlmission.model.verdict import verdict
from stlmission.report.checks import LIMIT_RTOL
from stlmission.report.results import Report

REPORT_FORMATS = ("json", "text", "markdown")


def _fmt(value: float | None, digits: int = 4) -> str:
    return "—" if value is None else f"{value:.{digits}g}"


def _mark(ok: bool) -> str:
    return "✓" if ok else "✗"


def _tables(report: Report) -> Iterator[tuple[str, list[str], list[list[str]]]]:
    yield (
        "Clauses",
        ["clause", "kind", "drone", "robustness (m)", "at samples (m)", "worst t (s)", "ok"],
        [
            [
                c.name,
                c.kind,
                ", ".join(c.drones) or (c.drone or "—"),
                _fmt(c.robustness),
                _fmt(c.sampled_robustness),
                f"{c.worst_time_s:.2f}",
                _mark(c.satisfied),
            ]
            for c in report.clauses
        ],
    )
    rows = []
    for d in report.checks.dynamics:
        vmax = max(
            max(p, e) / lim
            for p, e, lim in zip(d.peak_velocity_mps, d.exact_peak_velocity_mps, d.max_velocity_mps)
        )
        amax = max(
            max(p, e) / lim
            for p, e, lim in zip(
                d.peak_acceleration_mps2, d.exact_peak_acceleration_mps2, d.max_acceleration_mps2
            )
        )
        peaks_v = "/".join(f"{v:.3g}" for v in d.exact_peak_velocity_mps)
        limits_v = "/".join(f"{v:g}" for v in d.max_velocity_mps)
        peaks_a = "/".join(f"{v:.3g}" for v in d.exact_peak_acceleration_mps2)
        limits_a = "/".join(f"{v:g}" for v in d.max_acceleration_mps2)
        rows.append(
            [
                f"velocity {d.drone} (x/y/z)",
                f"{peaks_v} m/s",
                f"≤ {limits_v}",
                f"{100 * vmax:.0f}% of limit",
                _mark(vmax <= 1 + LIMIT_RTOL),
            ]
        )
        rows.append(
            [
                f"acceleration {d.drone} (x/y/z)",
                f"{peaks_a} m/s²",
                f"≤ {limits_a}",
                f"{100 * amax:.0f}% of limit",
                _mark(amax <= 1 + LIMIT_RTOL),
            ]
        )
    for c in report.checks.distances:
        who = "–".join(c.drones)
        where = "" if c.time_s is None else f"{who} at {c.time_s:.2f} s"
        if c.against and c.against not in ("structure", "workspace"):
            where += f" ({c.against})"
        label = {
            "obstacles": "obstacle box clearance",
            "structure": "structure clearance",
            "workspace": "workspace margin",
            "separation": "separation",
        }[c.name]
        value = "—" if c.min_m is None else f"{c.min_m:.4g} m"
        rows.append([label, value, f"≥ {c.required_m:g} m", where, _mark(c.passed)])
    for a in report.checks.endurance:
        home = "not home at the end" if a.home_s is None else f"home for good at {a.home_s:.2f} s"
        rows.append(
            [
                f"endurance {a.drone} (airborne)",
                "—" if a.airborne_s is None else f"{a.airborne_s:.4g} s",
                f"≤ {a.endurance_s:g} s",
                home,
                _mark(a.passed),
            ]
        )
    yield (
        f"Checks (re-sampled at {report.checks.rate_hz:g} Hz)",
        ["check", "value", "limit", "where", "ok"],
        rows,
    )
    dur = report.durations
    yield (
        "Durations",
        [
            "drone",
            "home at (s)",
            "duration (s)",
            "distance (m)",
            "tasks",
            "task (s)",
            "transit (s)",
            "idle (s)",
        ],
        [
            [
                d.drone,
                _fmt(d.arrival_home_s),
                _fmt(d.duration_s),
                f"{d.distance_m:.4g}",
                str(d.tasks),
                f"{d.task_time_s:.4g}",
                f"{d.transit_time_s:.4g}",
                f"{d.idle_time_s:.4g}",
            ]
            for d in dur.drones
        ],
    )


def _coverage_table(report: Report) -> Iterator[tuple[str, list[str], list[list[str]]]]:
    if not report.coverage:
        return
    yield (
        "Coverage (photos on the structure mesh)",
        ["task", "drone", "covered", "area (m²)", "median GSD (mm)", "photos", "overlap", "ok"],
        [
            [
                c.task,
                c.drone,
                f"{100 * c.covered_fraction:.1f} % (≥ {100 * c.required_fraction:g})",
                f"{c.area_m2:.4g}",
                f"{_fmt(c.median_gsd_mm, 3)} (≤ {c.required_gsd_mm:g})",
                str(c.photos),
                _fmt(c.min_forward_overlap, 2),
                _mark(c.passed),
            ]
            for c in report.coverage
        ],
    )


def _headline(report: Report) -> list[str]:
    within = report.satisfied if report.within_margin is None else report.within_margin
    said = verdict(report.satisfied, within)
    claim = report.plan_claim.get("robustness")
    solver = report.solver
    lines = [
        f"Mission {report.mission}: {said}",
        f"Robustness {_fmt(report.robustness)} m between samples, "
        f"{_fmt(report.sampled_robustness)} m at the samples (threshold ζ = "
        f"{report.threshold:g}; the plan claimed {_fmt(claim)}); solver "
        f"{solver.get('name')} {solver.get('status')} after "
        f"{solver.get('iterations')} iterations",
        f"Mission duration {_fmt(report.durations.overall_s)} s of the horizon "
        f"{report.durations.horizon_s:g} s",
    ]
    if report.reason:
        lines.append(f"Reason: {report.reason}")
    lines.extend(f"Note: {n}" for n in report.notes)
    return lines


def format_text(report: Report) -> str:
    """A plain-text summary with aligned tables."""
    out = _headline(report)
    for title, header, rows in (*_tables(report), *_coverage_table(report)):
        widths = [max(len(r[i]) for r in [header, *rows]) for i in range(len(header))]
        out += ["", title]
        for row in [header, *rows]:
            out.append("  " + "  ".join(cell.ljust(w) for cell, w in zip(row, widths)).rstrip())
    return "\n".join(out) + "\n"


def format_markdown(report: Report) -> str:
    """A Markdown summary (pipe tables) to paste into a review."""
    head = _headline(report)
    out = [f"## {head[0]}", "", *(f"- {line}" for line in head[1:])]
    for title, header, rows in (*_tables(report), *_coverage_table(report)):
        out += [
            "",
            f"### {title}",
            "",
            "| " + " | ".join(header) + " |",
            "|" + "|".join("---" for _ in header) + "|",
        ]
        out += ["| " + " | ".join(cell.replace("|", "\\|") for cell in row) + " |" for row in rows]
    return "\n".join(out) + "\n"


def render(report: Report, fmt: str) -> str:
    """The report as ``text`` or ``markdown``."""
    if fmt == "text":
        return format_text(report)
    if fmt == "markdown":
        return format_markdown(report)
    raise ValueError(f"Expected text or markdown, got {fmt!r}.")
