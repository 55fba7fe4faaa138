"""The one exception hierarchy of stlmission, and the exit code of each error.

Every error a user can cause or meet derives from :class:`StlMissionError`. The CLI maps
an exception to its process exit code through :func:`exit_code_for` and nowhere else, so
the table below (also in the README) is the single source of truth.

=====  ==========================================================================
code   meaning
=====  ==========================================================================
0      success; for ``refine``/``report``/``run``: the plan satisfies its spec
1      internal error (a bug: please report it with ``--debug`` output)
2      usage or bad input: malformed YAML/JSON, schema violation, bad formula text
3      infeasible, and proven so: the mission cannot be planned (a lower bound
       beyond the deadline, a task no drone can do within its limit, target
       inside the structure, the MILP's proof); never for a heuristic that failed
4      not satisfied: planned, but a clause (endurance included) is below zeta,
       the artefact still written and marked ``"satisfied": false``; or no plan
       found although none is proven impossible (e.g. no initial guess fits the
       schedule), the message naming what is needed
5      environment: a file cannot be read or written for a reason outside the
       input (permission denied, read-only filesystem, disk full, closed pipe)
=====  ==========================================================================

An input that would exhaust the machine (nesting too deep, a number too large, a
formula or sample grid too big) is refused by an explicit limit with exit 2 before any
work is done; only real bugs give exit 1.
"""

from __future__ import annotations

from typing import TypeVar

EXIT_OK = 0
EXIT_INTERNAL = 1
EXIT_BAD_INPUT = 2
EXIT_INFEASIBLE = 3
EXIT_UNSATISFIED = 4
EXIT_ENVIRONMENT = 5


class StlMissionError(Exception):
    """Base class of every error stlmission raises on purpose.

    The message is one line, meant for a user: which file, which field, what was
    expected.
    """

    exit_code = EXIT_INTERNAL


class InputError(StlMissionError):
    """Bad input: a file that does not parse, or content that is not valid."""

    exit_code = EXIT_BAD_INPUT


class MissionError(InputError):
    """The mission YAML file is malformed or describes an invalid mission."""


class ArtefactError(InputError):
    """A JSON artefact is malformed, of the wrong kind or version, or inconsistent."""


class SpecError(InputError):
    """An STL formula is malformed, or cannot be evaluated on the given trace."""


class GeometryError(InputError):
    """A mesh does not load, or the structure it describes is unusable."""


class EventError(InputError):
    """An event or scenario file is malformed, or does not fit the plan."""


class ScenarioError(EventError):
    """A scenario file is malformed or does not fit the plan."""


class InfeasibleError(StlMissionError):
    """The mission provably cannot be planned as specified (a bound, a geometric fact or
    the MILP's proof; a heuristic that finds nothing raises :class:`UnsatisfiedError`)."""

    exit_code = EXIT_INFEASIBLE


class UnsatisfiedError(StlMissionError):
    """A plan was produced but does not satisfy its specification, or none was found
    although none is proven impossible."""

    exit_code = EXIT_UNSATISFIED


class EnvironmentFailure(StlMissionError):
    """The machine, not the input, stops the command.

    A file that cannot be read or written for a reason outside the input itself
    (permission denied, a read-only filesystem, a full disk, a reader that closed its
    pipe), or an optional extra that is not installed (rotorpy for ``fly`` and
    ``simulate --plant rotorpy``): the input may be fine, the machine is not.
    """

    exit_code = EXIT_ENVIRONMENT


StlMissionErrorT = TypeVar("StlMissionErrorT", bound="StlMissionError")


def naming_file(error: StlMissionErrorT, source: str | None) -> StlMissionErrorT:
    """``error`` with its message prefixed by ``source``, unless it names that file already.

    The geometry and the specification name the field (``tasks.blades.scans[2]: ...``); a
    stage that knows which file the field is in adds it, so the user knows where to look.
    """
    if not source or str(error).startswith(source):
        return error
    return type(error)(f"{source}: {error}")


def describe_os_error(error: OSError) -> str:
    """One line for an ``OSError``: the file it concerns and the system's reason."""
    reason = error.strerror or type(error).__name__
    if isinstance(error, BrokenPipeError):
        return "the output pipe was closed by its reader (broken pipe)"
    where = f"{error.filename}: " if error.filename is not None else ""
    return f"{where}{reason} [errno {error.errno}]" if error.errno else f"{where}{reason}"


def exit_code_for(error: BaseException) -> int:
    """Return the process exit code for ``error`` (1 for anything unexpected).

    An ``OSError`` that no reader turned into an :class:`InputError` (a missing file is
    bad input, exit 2) is an environment failure, exit 5: every I/O error not caught at
    its source is mapped here, and only here.
    """
    if isinstance(error, StlMissionError):
        return error.exit_code
    if isinstance(error, (OSError, MemoryError)):
        return EXIT_ENVIRONMENT
    return EXIT_INTERNAL
