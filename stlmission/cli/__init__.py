"""The ``stlmission`` command line: a thin typer layer over the library.

Each command parses its options, loads its inputs, calls one library function and writes
its artefact. Errors are turned into one line on stderr and a documented exit code here
and nowhere else (:func:`stlmission.kernel.errors.exit_code_for`). Heavy libraries (casadi,
cvxpy, trimesh, matplotlib) are imported inside the commands, so ``--help`` is instant.

Layout: :mod:`~stlmission.cli.base` (the app, global options, error mapping),
:mod:`~stlmission.cli.planning` (validate, spec, targets, mesh, allocate, refine, run),
:mod:`~stlmission.cli.checking` (report, plot, export), :mod:`~stlmission.cli.flying`
(replan, simulate, fly), :mod:`~stlmission.cli.farming` (farm). The stages themselves
are in :mod:`stlmission.application.stages`.
"""

from __future__ import annotations

import os
import sys

from stlmission.cli.base import app, guarded, hoist_global_options, log, usage_message

# The command modules register their commands on ``app``; ``--help`` lists them in this
# order.
# isort: off
from stlmission.cli import planning  # noqa: F401
from stlmission.cli import checking  # noqa: F401
from stlmission.cli import flying  # noqa: F401
from stlmission.cli import farming  # noqa: F401

# isort: on

__all__ = [
    "BLAS_THREAD_VARIABLES",
    "app",
    "guarded",
    "invoke",
    "log",
    "main",
    "single_threaded_blas",
]

#: Thread-count variables of the BLAS/OpenMP runtimes numpy, scipy and IPOPT's MUMPS use.
BLAS_THREAD_VARIABLES = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")


def main() -> None:
    """Console entry point.

    Linear algebra runs on one thread unless the caller sets these variables: OpenBLAS
    splits its work by thread count, which changes the last digits of a plan (seen
    between 1 and 2 threads), and an artefact must be the same bytes for the same inputs
    on any machine. Our matrices are small, so the extra threads gained little anyway.
    The variables must be set before numpy is first imported, hence here.
    """
    single_threaded_blas()
    sys.exit(invoke(sys.argv[1:]))


def invoke(argv: list[str]) -> int:
    """Run the command line on ``argv``; return the exit code.

    Global options may follow the subcommand (:func:`hoist_global_options`). A usage
    error (unknown option, a value of the wrong type or not among the choices) is one
    line on stderr and exit 2, like every other bad input.
    """
    import typer

    try:
        from typer._click.exceptions import UsageError
    except ImportError:  # typer before it vendored click
        from click.exceptions import UsageError  # type: ignore[no-redef,import-not-found]

    args = hoist_global_options(argv)
    command = typer.main.get_command(app)
    try:
        code = command.main(args=args, prog_name="stlmission", standalone_mode=False)
    except UsageError as exc:
        if not args:  # no arguments: the help, as a usage error
            print(exc.format_message(), file=sys.stderr)
        else:
            print(f"stlmission: error: {usage_message(exc, args)}", file=sys.stderr)
        return 2
    except typer.Abort:
        print("stlmission: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # help piped into head
        from stlmission.kernel._files import silence_stdout

        silence_stdout()
        return 5
    return code if isinstance(code, int) else 0


def single_threaded_blas() -> None:
    """Run linear algebra on one thread unless the caller set the thread variables.

    What :func:`main` does before numpy is imported; the benchmark and acceptance
    scripts, which plan in their own process, call it first too, so they measure and
    produce what ``stlmission`` does (with OpenBLAS's default of a thread per core, its
    idle worker spun on the second core: refine's CPU time was up to 1.7x its wall time).
    """
    for name in BLAS_THREAD_VARIABLES:
        os.environ.setdefault(name, "1")
