"""JUnit XML of a report's clauses and checks and of ``validate``'s files, for CI systems.

JUnit XML is the test-report format most CI systems read (GitLab, Jenkins, GitHub
actions' test reporters): ``report --junit FILE`` writes one test case per clause and per
independent check, ``validate --junit FILE`` one per file, so the CI job shows which
clause or artefact failed, with the message.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

from stlmission.application.validation import FileCheck
from stlmission.kernel.artefacts.io import write_text_atomic
from stlmission.report.results import DistanceCheck, Report


@dataclass(frozen=True)
class JUnitCase:
    """One test case: ``failure`` is ``None`` when it passed, else the message."""

    name: str
    classname: str
    failure: str | None = None

    def __post_init__(self) -> None:
        if not self.name or not self.classname:
            raise ValueError("Expected a non-empty name and classname.")


def junit_xml(suite: str, cases: list[JUnitCase]) -> str:
    """The JUnit XML text of one test suite."""
    failures = sum(c.failure is not None for c in cases)
    root = ET.Element("testsuites", tests=str(len(cases)), failures=str(failures))
    node = ET.SubElement(
        root, "testsuite", name=suite, tests=str(len(cases)), failures=str(failures), errors="0"
    )
    for case in cases:
        element = ET.SubElement(node, "testcase", name=case.name, classname=case.classname)
        if case.failure is not None:
            ET.SubElement(element, "failure", message=case.failure).text = case.failure
    ET.indent(root)
    return ET.tostring(root, encoding="unicode", xml_declaration=True) + "\n"


def write_junit(path: str | Path, suite: str, cases: list[JUnitCase]) -> None:
    """Write :func:`junit_xml` atomically to ``path``."""
    write_text_atomic(junit_xml(suite, cases), path)


def _number(value: float | None) -> str:
    return "n/a" if value is None or not math.isfinite(value) else f"{value:.4g}"


def _vector(values: tuple[float, ...]) -> str:
    return "[" + ", ".join(f"{v:.4g}" for v in values) + "]"


def _distance_failure(check: DistanceCheck) -> str | None:
    if check.passed:
        return None
    where = f" at t = {check.time_s:g} s" if check.time_s is not None else ""
    who = f" ({', '.join(check.drones)}" + (f" / {check.against}" if check.against else "") + ")"
    return f"{check.name}: {_number(check.min_m)} m < required {check.required_m:g} m{where}{who}"


def report_cases(report: Report) -> list[JUnitCase]:
    """One case for the verdict, one per clause, one per independent check."""
    mission = report.mission
    cases = [
        JUnitCase(
            "verdict",
            mission,
            None
            if report.passed
            else f"{report.verdict()}: robustness {_number(report.robustness)} (ζ "
            f"{report.threshold:g}): {report.reason}",
        )
    ]
    for clause in report.clauses:
        failure = None
        if not clause.within_margin:
            bound = "0" if not clause.satisfied else f"ζ {report.threshold:g}"
            failure = (
                f"clause {clause.name}: robustness {_number(clause.robustness)} m < {bound}, "
                f"worst at t = {clause.worst_time_s:g} s"
            )
        cases.append(JUnitCase(clause.name, f"{mission}.clauses", failure))
    for dynamics in report.checks.dynamics:
        failure = None
        if not dynamics.passed:
            failure = (
                f"{dynamics.drone}: peak |v| {_vector(dynamics.exact_peak_velocity_mps)} m/s "
                f"(limits {_vector(dynamics.max_velocity_mps)}), peak |a| "
                f"{_vector(dynamics.exact_peak_acceleration_mps2)} m/s² (limits "
                f"{_vector(dynamics.max_acceleration_mps2)}), continuity residual "
                f"{dynamics.continuity_residual_mps:.3g} m/s"
            )
        cases.append(JUnitCase(f"dynamics_{dynamics.drone}", f"{mission}.checks", failure))
    for distance in report.checks.distances:
        cases.append(JUnitCase(distance.name, f"{mission}.checks", _distance_failure(distance)))
    return cases


def validation_cases(checks: list[FileCheck]) -> list[JUnitCase]:
    """One case per validated file, named by its path."""
    return [JUnitCase(c.path, "validate", None if c.ok else c.message) for c in checks]
