"""The library's entry points where no public function of the right shape existed.

:mod:`stlmission` re-exports these next to the stage functions of the modules
(``load_mission``, ``extract_scene``, ``allocate``, ``make_report``, ``replan``,
``simulate``, ``export_plan``, ``fly_plan``). Everything here is a thin layer over the
same code the command line runs.

The functions pass results in memory. The command line (and :mod:`stlmission.application.stages`)
instead reads each stage's result back from its rounded artefact, so a chain run here
can differ from ``stlmission run`` in the last digits; write and read the artefacts
(:func:`load_plan`) where bit-for-bit agreement with the command line matters.
"""

from __future__ import annotations

from pathlib import Path

from stlmission.allocation import Allocation
from stlmission.application.stages import load_plan as load_plan_document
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
        IPOPT and refinement settings; default: the mission's ``solver`` section.
    progress
        Called with a line per round and IPOPT iteration.

    Returns
    -------
    Plan
        Always a plan; ``plan.satisfied`` and ``plan.reason`` say whether it meets the
        robustness threshold.
    """
    mission = allocation.scene.mission
    settings = settings or RefineSettings(
        max_iterations=mission.solver.max_iterations, smoothing=mission.solver.smoothing
    )
    return refine_problem(problem_from_allocation(allocation), settings, progress)


def load_plan(path: str | Path) -> Plan:
    """Read and validate the plan artefact at ``path`` (``plan.json``).

    A mesh mission's folder is set to where its mesh file is found (the current folder,
    the plan's folder or the one above), as the command line does.

    Raises
    ------
    ArtefactError
        Not a valid plan artefact; the message names the JSON path of the first error.
    """
    return load_plan_document(str(path))[1]
