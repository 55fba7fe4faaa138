"""The command line's shared parts: the typer app, global options, error mapping, logging.

Every command module (:mod:`~stlmission.cli.planning`, :mod:`~stlmission.cli.checking`,
:mod:`~stlmission.cli.flying`) registers its commands on :data:`app`.
"""

from __future__ import annotations

import contextlib
import functools
import sys
import typing
from collections.abc import Callable
from pathlib import Path
from typing import Annotated, Any, TypeVar

import typer

from stlmission.cli.progress import Display
from stlmission.kernel._version import __version__
from stlmission.kernel.errors import describe_os_error, exit_code_for

F = TypeVar("F", bound=Callable[..., Any])

app = typer.Typer(
    name="stlmission",
    help=(
        "Plan cooperative multi-drone inspection missions from Signal Temporal Logic "
        "specifications.\n\n"
        "Pipeline: targets -> allocate -> refine -> report -> plot, each stage reading "
        "the previous stage's JSON artefact; 'run' does it all. Use '-' for stdin/stdout. "
        "Exit codes: 0 ok (within margin, robustness >= ζ), 1 internal error, 2 bad input, "
        "3 infeasible (proven), 4 not within margin (the clause named), 5 environment "
        "(I/O, permissions, disk full, broken pipe)."
    ),
    no_args_is_help=True,
    # Shell completion (docs/cli.md): stlmission --install-completion.
    add_completion=True,
    # Plain help: rich markup would eat text in brackets ("pip install '.[fly]'").
    rich_markup_mode=None,
    pretty_exceptions_enable=False,
)

#: The global options, accepted after the subcommand too (:func:`hoist_global_options`).
GLOBAL_FLAGS = frozenset({"-v", "-vv", "-vvv", "--verbose", "-q", "--quiet", "--debug"})


def hoist_global_options(argv: list[str]) -> list[str]:
    """``argv`` with the global flags found after the subcommand moved before it.

    ``stlmission run m.yaml -o out/ -q`` then means ``stlmission -q run m.yaml -o out/``.
    No command has an option of these names, and none takes a value that starts with
    ``-v``/``-q``, so the move is unambiguous; ``--`` ends it (what follows is data).
    """
    try:
        end = argv.index("--")
    except ValueError:
        end = len(argv)
    head = [a for a in argv[:end] if a in GLOBAL_FLAGS]
    rest = [a for a in argv[:end] if a not in GLOBAL_FLAGS]
    return head + rest + argv[end:]


def usage_message(error: Any, args: list[str]) -> str:
    """One line for a usage error of the typer/click layer: ``--opt: expected ..., got X``."""
    message = error.format_message()
    param = getattr(error, "param", None)
    option = param.opts[0] if param is not None and getattr(param, "opts", None) else None
    if option is None:
        return message.rstrip(".")
    text = message.split(": ", 1)[1] if message.startswith("Invalid value for") else message
    text = text.removeprefix("Value error, ").rstrip(".")
    if "valid number" in text:
        text = "expected a number"
    elif "valid integer" in text:
        text = "expected an integer"
    elif " is not one of " in text:
        given, choices = text.split(" is not one of ", 1)
        return f"{option}: expected one of {choices.replace(chr(39), '')}, got {given}"
    given = _value_of(option, param, args)
    return f"{option}: {text}" + (f", got {given!r}" if given is not None else "")


def _value_of(option: str, param: Any, args: list[str]) -> str | None:
    """The text given to ``option`` (any of its names) in ``args``, if found."""
    names = set(param.opts) | set(getattr(param, "secondary_opts", ()))
    for i, arg in enumerate(args):
        name, _, value = arg.partition("=")
        if name in names and value:
            return value
        if arg in names and i + 1 < len(args):
            return args[i + 1]
    return None


class _Options:
    """Global options, set by the callback for the command that follows."""

    debug = False
    verbosity = 1
    #: The command prints a JSON summary on stdout (``--json``), also on failure.
    json_command: str | None = None


def log(message: str, level: int = 1) -> None:
    """Progress and summaries go to stderr, so stdout stays clean for artefacts."""
    if _Options.verbosity >= level:
        print(message, file=sys.stderr, flush=True)


def guarded(command: F) -> F:
    """Map every error of ``command`` to one line on stderr and its exit code."""

    @functools.wraps(command)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            return command(*args, **kwargs)
        except typer.Exit:
            raise
        except KeyboardInterrupt:
            print("stlmission: interrupted", file=sys.stderr)
            raise typer.Exit(130) from None
        except Exception as exc:
            if _Options.debug:
                raise
            code = exit_code_for(exc)
            if isinstance(exc, BrokenPipeError):
                from stlmission.kernel._files import silence_stdout

                silence_stdout()  # or the interpreter's last flush fails again, noisily
            if code == 1:
                message = f"internal error: {type(exc).__name__}: {exc} (rerun with --debug)"
            elif isinstance(exc, (OSError, MemoryError)):
                message = describe_os_error(exc) if isinstance(exc, OSError) else "out of memory"
            else:
                message = _in_flags(str(exc), command)
            print(f"stlmission: error: {message}", file=sys.stderr)
            if _Options.json_command is not None and not isinstance(exc, BrokenPipeError):
                failure = {"verdict": "error", "exit_code": code, "error": message}
                emit_json({"command": _Options.json_command, **failure})
            raise typer.Exit(code) from None

    return wrapper  # type: ignore[return-value]


def _in_flags(message: str, command: Callable[..., Any]) -> str:
    """The library names an argument (``rate_hz: expected ...``); the user typed its flag.

    A message that starts with the name of one of ``command``'s options gets that
    option's long flag instead (``--rate-hz: expected ...``).
    """
    name, sep, rest = message.partition(": ")
    if not sep or not name.isidentifier():
        return message
    hint = typing.get_type_hints(command, include_extras=True).get(name)
    for info in getattr(hint, "__metadata__", ()):
        if isinstance(info, typer.models.OptionInfo):
            flags = [d for d in info.param_decls or () if d.startswith("--")]
            return f"{flags[0] if flags else '--' + name.replace('_', '-')}: {rest}"
    return message


@app.callback(invoke_without_command=True)
def main_options(
    ctx: typer.Context,
    version: Annotated[
        bool,
        typer.Option(
            "--version",
            help="Print the version (with -v: also Python's and the numeric libraries').",
        ),
    ] = False,
    debug: Annotated[bool, typer.Option("--debug", help="Show tracebacks of errors.")] = False,
    verbose: Annotated[int, typer.Option("-v", "--verbose", count=True, help="More output.")] = 0,
    quiet: Annotated[bool, typer.Option("-q", "--quiet", help="Only errors on stderr.")] = False,
) -> None:
    """Global options."""
    _Options.debug = debug
    _Options.verbosity = 0 if quiet else 1 + verbose
    if version:
        print(f"stlmission {__version__}")
        if verbose:
            from stlmission.kernel.artefacts.documents import library_versions

            for name, installed in library_versions().items():
                print(f"  {name} {installed}")
        raise typer.Exit()
    if ctx.invoked_subcommand is None:
        print("stlmission: error: missing command (see 'stlmission --help')", file=sys.stderr)
        raise typer.Exit(2)


InputPath = Annotated[str, typer.Argument(help="Input file, or '-' for stdin.")]
OutputPath = Annotated[str, typer.Option("-o", "--output", help="Output file, or '-' for stdout.")]


def _save(document: Any, path: str | Path) -> None:
    """Write a validated artefact atomically (``-``: stdout)."""
    from stlmission.application.stages import save_document

    save_document(document, path)


def _check_time_limit(time_limit: float | None) -> None:
    from stlmission.kernel.errors import InputError

    if time_limit is not None and not 0 < time_limit < float("inf"):
        raise InputError(f"--time-limit: expected a positive number of seconds, got {time_limit}")


JsonOption = Annotated[
    bool,
    typer.Option(
        "--json",
        help="Print a machine-readable summary on stdout (verdict, robustness, exit code, "
        "artefact paths), also when the command fails.",
    ),
]


def want_json(command: str, wanted: bool, output: str | None = None) -> bool:
    """Record that ``command`` prints a JSON summary; it needs stdout to itself."""
    from stlmission.kernel.errors import InputError

    if not wanted:
        return False
    _Options.json_command = command
    if output == "-":
        raise InputError("--json prints the summary on stdout: write the artefact with -o FILE")
    return True


def emit_json(summary: dict[str, Any]) -> None:
    """Print a summary (see :func:`want_json`) as one JSON document on stdout."""
    from stlmission.kernel.artefacts import dumps

    sys.stdout.write(dumps(summary))
    sys.stdout.flush()


def verdict_summary(
    command: str,
    *,
    passed: bool,
    satisfied: bool,
    within_margin: bool,
    robustness: float | None,
    threshold: float | None,
    reason: str | None,
    artefacts: dict[str, str],
) -> dict[str, Any]:
    """The ``--json`` summary of a command that certifies something (exit 0 or 4):
    ``satisfied`` (robustness >= 0) and ``within_margin`` (>= ζ) as in its artefact."""
    from stlmission.kernel.errors import EXIT_OK, EXIT_UNSATISFIED

    return {
        "command": command,
        "verdict": "pass" if passed else "fail",
        "exit_code": EXIT_OK if passed else EXIT_UNSATISFIED,
        "robustness": robustness,
        "threshold": threshold,
        "satisfied": satisfied,
        "within_margin": within_margin,
        "reason": None if passed else reason,
        "artefacts": {k: str(v) for k, v in artefacts.items()},
    }


def display(lines_level: int = 1) -> contextlib.AbstractContextManager[Display | None]:
    """The progress display of a command (``None`` with ``-q``), closed on leaving.

    Log lines show from verbosity ``lines_level`` on, the live status from 1.
    """
    if _Options.verbosity == 0:
        return contextlib.nullcontext()
    return Display(_Options.verbosity, lines_level)
