# Shared by the rules: the checked config (workflow/scripts/study_config.py), the CLI,
# the helper scripts and the per-job resource estimates.

import re
import shlex
import sys
from pathlib import Path

ROOT = Path(workflow.basedir).parent
SCRIPTS = Path(workflow.basedir) / "scripts"
sys.path.insert(0, str(SCRIPTS))
from study_config import StudyConfigError, load_study, memory_mb, runtime_minutes  # noqa: E402


def config_source():
    """Where the config came from, for its error messages."""
    names = ["config/config.yaml"]
    for path in workflow.config_settings.configfiles:
        try:
            names.append(str(Path(path).resolve().relative_to(ROOT)))
        except ValueError:
            names.append(str(path))
    if workflow.config_settings.config:
        names.append("--config")
    return " + ".join(names)


try:
    STUDY = load_study(config, config_source(), ROOT)
except StudyConfigError as error:  # the one line that says what to fix, no traceback
    raise WorkflowError(str(error)) from None
OUT = str(STUDY.out)
CLI = STUDY.cli
PYTHON = STUDY.python or sys.executable
STAGE = f"sh {shlex.quote(str(SCRIPTS / 'run_stage.sh'))}"
# The software every job needs, for `--software-deployment-method conda` on a cluster
# (docs/studies.md); without it, jobs run the `stlmission` on PATH (or the config's).
ENV = "../envs/stlmission.yaml"
CASE = f"{OUT}/{{case}}"
GROUPS = STUDY.groups()
FLIGHTS = [f"{OUT}/{c.path}/flights/{w.name}_seed{s}.status" for c, w, s in STUDY.flights()]
MARGINS = [f"{OUT}/{c.path}/margin.status" for c in STUDY.cases] if STUDY.margin else []
STUDY_OUTPUTS = [
    f"{OUT}/results.csv",
    *(f"{OUT}/figures/{g}.png" for g in GROUPS),
    *((f"{OUT}/figures/{g}_flights.png" for g in GROUPS) if STUDY.winds else ()),
]


def case_of(wc):
    return STUDY.case(wc.case)


def options(stage):
    return lambda wc: shlex.join(STUDY.options[stage])


def res(stage):
    """mem_mb and runtime (minutes) of one stage of the job's case; a retry (--retries,
    e.g. after a cluster killed the job for time) asks for twice as much."""
    flights = STUDY.margin.flights if STUDY.margin else 0
    return {
        "mem_mb": lambda wc, attempt: memory_mb(stage, case_of(wc)) * attempt,
        "runtime": lambda wc, attempt: runtime_minutes(stage, case_of(wc), flights=flights)
        * attempt,
    }


# --------------------------------------------------------------------------- farms

import functools
import json

from stlmission.kernel.errors import InputError
from stlmission.model.farm_parsing import load_farm
from study_config import (
    farm_memory_mb,
    farm_minutes as _farm_minutes,
    sortie_memory_mb as _sortie_memory_mb,
    sortie_minutes as _sortie_minutes,
)

FARM_OUT = str(STUDY.farm_out)
FARM = f"{FARM_OUT}/{{farm}}"
try:  # every farm file checked before any job: one line naming its field
    FARMS = {name: load_farm(str(path)) for name, path in STUDY.farms.items()}
except InputError as error:
    raise WorkflowError(str(error)) from None
FARM_OUTPUTS = [f"{FARM_OUT}/{name}/validate.xml" for name in FARMS]


def farm_threads(name):
    return min(STUDY.farm_threads, len(FARMS[name].turbines))


@functools.lru_cache(maxsize=None)
def _schedule(path, mtime):
    """The sorties of a farm_schedule.json (name -> tasks, slot, neighbours)."""
    data = json.loads(Path(path).read_text())
    return {s["name"]: s for s in data["sorties"]}


def schedule_of(farm):
    """The sorties of the farm's schedule once its checkpoint ran, else None."""
    path = Path(FARM_OUT) / farm / "farm_schedule.json"
    return _schedule(str(path), path.stat().st_mtime) if path.exists() else None


def sortie_files(wc, leaf):
    """Every sortie's ``leaf`` artefact: known once the farm's schedule exists."""
    checkpoints.farm_schedule.get(farm=wc.farm)  # until it has run: the DAG waits for it
    return [f"{FARM_OUT}/{wc.farm}/sorties/{name}/{leaf}" for name in schedule_of(wc.farm)]


def farm_minutes(step, farm, threads):
    sorties = len(schedule_of(farm) or ()) or len(FARMS[farm].turbines)
    return _farm_minutes(step, len(FARMS[farm].turbines), sorties, threads)


def _sortie_size(farm, sortie):
    s = schedule_of(farm)[sortie]
    return len(s["tasks"]), s["duration_s"], FARMS[farm].solver.sample_period_s


def sortie_minutes(farm, sortie):
    near = len(schedule_of(farm)[sortie]["neighbours"])
    return _sortie_minutes(*_sortie_size(farm, sortie), near)


def sortie_memory_mb(farm, sortie):
    return _sortie_memory_mb(*_sortie_size(farm, sortie))
