"""``stlmission validate``: schema checks of inputs, provenance checks of chains, and
the limits no plan may break (each drone's endurance)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from stlmission.allocation import check_feasible
from stlmission.application.api import plan_of
from stlmission.application.farm import check_farm_plan
from stlmission.geometry import extract_scene
from stlmission.kernel.artefacts import Document, canonical_sha256, load_document
from stlmission.kernel.errors import (
    ArtefactError,
    InfeasibleError,
    InputError,
    StlMissionError,
    UnsatisfiedError,
    naming_file,
)
from stlmission.model.farm import is_farm_data
from stlmission.model.farm_parsing import parse_farm
from stlmission.model.mission import Mission
from stlmission.model.mission_parsing import mission_from_dict, read_yaml_input
from stlmission.report import endurance_checks
from stlmission.spec import build_spec


def _is_mission(path: str) -> bool:
    return Path(path).suffix.lower() in (".yaml", ".yml")


@dataclass(frozen=True)
class FileCheck:
    """The verdict on one file of ``stlmission validate``.

    ``message`` is what was found (``ok (plan 1.5, linked to ...)``) or the one-line
    error; ``error`` the exception, kept for its exit code (2 for a bad file, 3 for a
    mission proven infeasible, 4 for a plan that breaks a drone's endurance).
    """

    path: str
    ok: bool
    message: str
    error: StlMissionError | None = None


def check_files(paths: list[str]) -> list[FileCheck]:
    """Validate each file, going on after a bad one; one :class:`FileCheck` per file.

    Mission files (``.yaml``/``.yml``) are loaded as missions, everything else as an
    artefact. When several artefacts are given, each one whose provenance names an input
    of the kind of an earlier file must record that file's hash: a plan made from
    another allocation than the one given next to it is an error. A plan is also
    re-checked against each drone's ``endurance_s`` (:func:`check_endurance`).
    """
    results = []
    seen: dict[str, tuple[str, str]] = {}  # kind -> (path, canonical sha256)
    for path in paths:
        try:
            results.append(FileCheck(path, True, _check_one(path, seen)))
        except (InputError, InfeasibleError, UnsatisfiedError) as exc:
            results.append(FileCheck(path, False, str(exc), exc))
    return results


def validate_files(paths: list[str]) -> list[str]:
    """Validate each file (see :func:`check_files`); return one line per file.

    Raises
    ------
    InputError
        The first invalid file or broken link.
    """
    lines = []
    for check in check_files(paths):
        if check.error is not None:
            raise check.error
        lines.append(f"{check.path}: {check.message}")
    return lines


def _check_one(path: str, seen: dict[str, tuple[str, str]]) -> str:
    if _is_mission(path):
        data = read_yaml_input(path)
        if is_farm_data(data[0]):
            farm = parse_farm(*data)
            seen["farm"] = (path, canonical_sha256(farm.to_dict()))
            return (
                f"ok (farm {farm.name!r}, {len(farm.turbines)} turbines, {len(farm.fleet)} drones)"
            )
        mission = mission_from_dict(*data)
        check_mission_spec(mission, path)
        seen["mission"] = (path, canonical_sha256(mission.to_dict()))
        return f"ok (mission {mission.name!r}, {len(mission.fleet)} drones)"
    doc = load_document(path)
    for role, digest in doc.provenance["inputs"].items():
        if role in seen and seen[role][1] != digest:
            expected = seen[role][1]
            raise ArtefactError(
                f"{path}: $.provenance.inputs.{role}: was made from another {role} "
                f"than {seen[role][0]} (hash {digest[:12]}... != {expected[:12]}...)"
            )
    seen[doc.kind] = (path, doc.sha256)
    linked = [r for r in doc.provenance["inputs"] if r in seen and r != doc.kind]
    suffix = f", linked to {', '.join(seen[r][0] for r in linked)}" if linked else ""
    if doc.kind == "plan":
        suffix += check_endurance(doc, path)
    if doc.kind == "farm_plan":
        clauses = check_farm_plan(path)
        verdict = (
            "within margin" if doc.data["certificate"]["within_margin"] else "NOT within margin"
        )
        suffix += (
            f", {len(doc.data['sorties'])} sorties' plans and reports checked, "
            f"{len(clauses)} farm clauses re-derived, {verdict}"
        )
    return f"ok ({doc.kind} {doc.schema_version}{suffix})"


def check_endurance(doc: Document, path: str) -> str:
    """Each drone's airborne time on the plan (100 Hz, box membership, as ``report``
    measures it) against its ``endurance_s``; the text to add to the file's line.

    Raises
    ------
    UnsatisfiedError
        A drone is not back home for good by its endurance: exit 4, naming the drone and
        the overrun.
    """
    measured = endurance_checks(plan_of(doc, path))
    broken = [a.text() for a in measured if not a.passed]
    if broken:
        raise UnsatisfiedError(f"{path}: endurance: {'; '.join(broken)}")
    return f", endurance within limits for {len(measured)} drone(s)" if measured else ""


def check_mission_spec(mission: Mission, source: str) -> None:
    """What can be checked of a mission's specification without solving.

    Every ``extra_clauses`` entry parses (checked on loading, errors give the clause
    index, line and column); here the scene is extracted (geometry only), the
    specification built with :func:`stlmission.spec.build_spec`, which checks that
    each clause names only drones of the fleet and regions the specification defines,
    and what allocation proves before it searches is checked
    (:func:`stlmission.allocation.check_feasible`).

    Raises
    ------
    SpecError
        ``file: extra_clauses[i]...`` for the first bad clause.
    GeometryError
        The structure cannot be extracted.
    InfeasibleError
        A scan or target cannot keep its clearance from the other parts (``targets``
        refuses it the same way), or the horizon is provably too short for a task or
        for the fleet (``allocate`` refuses it the same way).
    """
    # Each clause was parsed (within the limits) when the mission was loaded.
    try:
        scene = extract_scene(mission)
        build_spec(scene)
        check_feasible(scene)
    except (InfeasibleError, InputError) as exc:
        raise naming_file(exc, source) from None
