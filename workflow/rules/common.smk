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
