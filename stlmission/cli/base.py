"""The command line's shared parts: the typer app, global options, error mapping, logging.

Every command module (:mod:`~stlmission.cli.planning`, :mod:`~stlmission.cli.checking`,
:mod:`~stlmission.cli.flying`) registers its commands on :data:`app`.
"""

from __future__ import annotations

import functools
import sys
import typing
from collections.abc import Callable
from pathlib import Path
from typing import Annotated, Any, TypeVar

import typer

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
        "Exit codes: 0 ok, 1 internal error, 2 bad input, 3 infeasible, 4 spec not satisfied, "
        "5 environment (I/O, permissions, disk full, broken pipe)."
    ),
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)


class _Options:
    """Global options, set by the callback for the command that follows."""

    debug = False
    verbosity = 1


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


def _progress() -> Callable[[str], None] | None:
    return (lambda line: log(line)) if _Options.verbosity >= 1 else None
