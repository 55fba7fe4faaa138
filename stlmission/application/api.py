"""The library's entry points where no public function of the right shape existed.

:mod:`stlmission` re-exports these next to the stage functions of the modules
(``load_mission``, ``extract_scene``, ``allocate``, ``make_report``, ``replan``,
``simulate``, ``export_plan``, ``fly_plan``). The command line's stages
(:mod:`stlmission.application.stages`) call these too.

The functions pass results in memory. The command line instead reads each stage's
result back from its rounded artefact, so a chain run here can differ from
``stlmission run`` in the last digits; write and read the artefacts (:func:`load_plan`)
where bit-for-bit agreement with the command line matters.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

from stlmission.allocation import Allocation
from stlmission.geometry.mesh_file import locate_mesh_folder
from stlmission.kernel.artefacts import Document, load_document
from stlmission.kernel.errors import ArtefactError
from stlmission.model.mission import MeshStructure
from stlmission.model.plan import Plan
from stlmission.refinement import Progress, RefineSettings, problem_from_allocation
from stlmission.refinement import refine as refine_problem


def refine(
    allocation: Allocation,
    settings: RefineSettings | None = None,
    progress: Progress | None = None,
) -> Plan:
    """Optimise the trajectories of an allocation and certify them (``stlmission refine``).

    Parameters
    ----------
    allocation
        The result of :func:`stlmission.allocate`: its task windows, initial guesses and
        scene.
    settings
        IPOPT and refinement settings; default
        :meth:`RefineSettings.from_mission <stlmission.refinement.RefineSettings.from_mission>`.
    progress
        Called with a line per round and IPOPT iteration.

    Returns
    -------
    Plan
        Always a plan; ``plan.satisfied`` and ``plan.reason`` say whether it meets the
        robustness threshold.
    """
    return refine_problem(problem_from_allocation(allocation), settings, progress)


def load_plan(path: str | Path) -> Plan:
    """Read and validate the plan artefact at ``path`` (``plan.json``; ``-``: stdin).

    A mesh mission's folder is set to where its mesh file is found (the current folder,
    the plan's folder or the one above), as the command line does.

    Raises
    ------
    ArtefactError
        Not a valid plan artefact; the message names the JSON path of the first error.
    """
    return plan_of(load_document(str(path), "plan"), str(path))


def plan_of(document: Document, path: str) -> Plan:
    """The typed plan of a plan artefact read from ``path`` (see :func:`load_plan`)."""
    try:
        plan = Plan.from_dict(document.data, path)
    except (KeyError, ValueError) as exc:
        raise ArtefactError(f"{path}: not a usable plan: {exc}") from None
    return _with_mesh_folder(plan, path)


def _with_mesh_folder(plan: Plan, path: str) -> Plan:
    """The plan with its mesh mission's folder set: where the mesh file (recorded by its
    sha256) is found, trying the current folder, the plan's folder and the one above."""
    if not isinstance(plan.scene.mission.structure, MeshStructure):
        return plan
    here = Path(path).resolve().parent if path != "-" else Path.cwd()
    folder = locate_mesh_folder(plan.scene, [".", str(here), str(here.parent)])
    if folder is None:
        return plan
    mission = dataclasses.replace(plan.scene.mission, base_dir=folder)
    return dataclasses.replace(plan, scene=dataclasses.replace(plan.scene, mission=mission))
