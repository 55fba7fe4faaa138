"""Safe reading and writing of user-named files.

Inputs are read only from regular files (or ``-``, stdin): a FIFO, a device such as
``/dev/zero`` or a socket is refused without blocking, and no input may exceed
:data:`MAX_INPUT_BYTES`. Outputs are written by rename only onto a regular file or a new
path; an existing FIFO, device or other special file (``-o /dev/null``) is written into
as a stream, never replaced. Temporary files are named ``.<name>.<pid>.<random>.tmp``
so that the leftovers of a killed process can be recognised and removed by the next
write. Every failure is an :class:`~stlmission.kernel.errors.InputError` (the user named
something unusable, exit 2) or an :class:`~stlmission.kernel.errors.EnvironmentFailure`
(permission denied, full disk, closed pipe: exit 5), with the file in the message.
"""

from __future__ import annotations

import contextlib
import os
import re
import stat
import sys
import tempfile
from collections.abc import Iterator
from pathlib import Path

from stlmission.kernel.errors import EnvironmentFailure, InputError, describe_os_error

#: Largest input file read, in bytes (the largest shipped plan.json is a few MB).
MAX_INPUT_BYTES = 256 * 1024 * 1024
LOCK_NAME = ".stlmission.lock"


def _env_error(path: str | Path, action: str, exc: OSError) -> EnvironmentFailure:
    reason = exc.strerror or type(exc).__name__
    if isinstance(exc, BrokenPipeError):
        return EnvironmentFailure(describe_os_error(exc))
    return EnvironmentFailure(f"{path}: cannot {action}: {reason} [errno {exc.errno}]")


def read_input_bytes(path: str | Path) -> bytes:
    """The bytes of the regular file ``path`` (``-``: stdin), at most MAX_INPUT_BYTES.

    The file is opened non-blocking and checked with ``fstat`` on the open descriptor, so
    a FIFO never blocks and there is no window between the check and the read.
    """
    if str(path) == "-":
        data: bytes = sys.stdin.buffer.read(MAX_INPUT_BYTES + 1)
        return _bounded(data, "<stdin>")
    if str(path) == "":
        raise InputError("expected a file name or '-', got an empty string")
    flags = os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_CLOEXEC", 0)
    try:
        fd = os.open(path, flags)
    except FileNotFoundError:
        raise InputError(f"{path}: no such file") from None
    except IsADirectoryError:
        raise InputError(f"{path}: is a folder, expected a file") from None
    except OSError as exc:
        raise _env_error(path, "read", exc) from None
    mode = os.fstat(fd).st_mode
    if not stat.S_ISREG(mode):
        os.close(fd)
        if stat.S_ISDIR(mode):
            raise InputError(f"{path}: is a folder, expected a file")
        raise InputError(f"{path}: is a {_kind(mode)}, expected a regular file (or '-')")
    with os.fdopen(fd, "rb") as handle:
        try:
            return _bounded(handle.read(MAX_INPUT_BYTES + 1), str(path))
        except OSError as exc:
            raise _env_error(path, "read", exc) from None


def _bounded(data: bytes, name: str) -> bytes:
    if len(data) > MAX_INPUT_BYTES:
        raise InputError(f"{name}: larger than the limit of {MAX_INPUT_BYTES // 2**20} MiB")
    return data


def _kind(mode: int) -> str:
    if stat.S_ISFIFO(mode):
        return "FIFO (named pipe)"
    if stat.S_ISCHR(mode):
        return "character device"
    if stat.S_ISBLK(mode):
        return "block device"
    if stat.S_ISSOCK(mode):
        return "socket"
    return "special file"


def read_input_text(path: str | Path) -> str:
    """The UTF-8 text of ``path`` (see :func:`read_input_bytes`)."""
    data = read_input_bytes(path)
    name = "<stdin>" if str(path) == "-" else str(path)
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data[: exc.start].count(b"\n") + 1
        raise InputError(
            f"{name}:{line}: not UTF-8 text (byte 0x{data[exc.start]:02x} at offset {exc.start})"
        ) from None


# --------------------------------------------------------------------------- writing


def write_stdout(text: str) -> None:
    """Stream ``text`` to stdout; a closed pipe is an environment failure."""
    try:
        sys.stdout.write(text)
        sys.stdout.flush()
    except BrokenPipeError as exc:
        silence_stdout()
        raise EnvironmentFailure(describe_os_error(exc)) from None
    except OSError as exc:
        raise _env_error("<stdout>", "write", exc) from None


def silence_stdout() -> None:
    """Point stdout at /dev/null, so the interpreter's final flush of a closed pipe is quiet."""
    with contextlib.suppress(OSError, ValueError):
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)


def check_output_name(path: str | Path, option: str = "-o") -> None:
    """Refuse an empty output name (``-o ''`` would otherwise mean the current folder)."""
    if str(path) == "":
        raise InputError(f"{option}: expected a file or folder name, got an empty string")


def write_output(data: str | bytes, path: str | Path) -> None:
    """Write ``data`` to ``path``: atomically by rename, or streamed (see the module docs).

    Raises
    ------
    InputError
        ``path`` is empty or an existing folder, or its folder does not exist.
    EnvironmentFailure
        The folder is not writable, the disk is full, the pipe was closed...
    """
    if str(path) == "-":
        write_stdout(data if isinstance(data, str) else data.decode("utf-8"))
        return
    check_output_name(path)
    target = Path(path)
    if target.is_symlink():
        target = Path(os.path.realpath(target))  # write through the link, keep the link
    try:
        mode = target.stat().st_mode
    except FileNotFoundError:
        mode = None
    except OSError as exc:
        raise _env_error(target, "write", exc) from None
    if mode is not None and stat.S_ISDIR(mode):
        raise InputError(f"{path}: is a folder; -o names the output file here (or '-')")
    if mode is not None and not stat.S_ISREG(mode):
        _stream_into(data, target)
        return
    folder = target.parent if str(target.parent) else Path(".")
    if not folder.is_dir():
        raise InputError(f"{target}: the folder {folder} does not exist")
    remove_stale_temps(folder, target.name)
    fd, tmp = make_temp(folder, target.name)
    try:
        with os.fdopen(fd, "wb") as handle:
            handle.write(data.encode("utf-8") if isinstance(data, str) else data)
        os.replace(tmp, target)
    except OSError as exc:
        Path(tmp).unlink(missing_ok=True)
        raise _env_error(target, "write", exc) from None
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _stream_into(data: str | bytes, target: Path) -> None:
    """Write into an existing special file (device, FIFO) without replacing it."""
    try:
        with open(target, "wb") as handle:
            handle.write(data.encode("utf-8") if isinstance(data, str) else data)
    except OSError as exc:
        raise _env_error(target, "write", exc) from None


def make_temp(folder: Path, name: str, suffix: str = ".tmp") -> tuple[int, str]:
    """A new temporary file for ``folder/name``, with the mode a plain ``open`` would give.

    ``mkstemp`` creates files 0600; artefacts and figures must get the user's usual mode.
    """
    try:
        fd, tmp = tempfile.mkstemp(dir=folder, prefix=f".{name}.{os.getpid()}.", suffix=suffix)
    except OSError as exc:
        raise _env_error(folder / name, "write", exc) from None
    os.chmod(tmp, 0o666 & ~_umask())
    return fd, tmp


def remove_stale_temps(folder: Path, name: str) -> list[Path]:
    """Remove ``.<name>.<pid>.*.tmp`` files of ``folder`` whose process no longer runs."""
    pattern = re.compile(rf"^\.{re.escape(name)}\.(\d+)\.[A-Za-z0-9_]+(\.[a-z]+)?\.tmp$")
    removed: list[Path] = []
    try:
        entries = list(os.scandir(folder))
    except OSError:
        return removed
    for entry in entries:
        match = pattern.match(entry.name)
        if match and not _alive(int(match.group(1))) and entry.is_file(follow_symlinks=False):
            with contextlib.suppress(OSError):
                os.unlink(entry.path)
                removed.append(Path(entry.path))
    return removed


def _alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:  # exists, owned by someone else
        return True
    return True


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


# --------------------------------------------------------------------------- folders


def prepare_output_folder(path: str | Path, option: str = "-o") -> Path:
    """Create the output folder ``path`` (parents too); refuse a file or an empty name."""
    check_output_name(path, option)
    folder = Path(path)
    if folder.exists() and not folder.is_dir():
        raise InputError(f"{path}: exists and is not a folder")
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise _env_error(folder, "create the folder", exc) from None
    return folder


@contextlib.contextmanager
def folder_lock(folder: Path, command: str) -> Iterator[None]:
    """Hold an advisory lock on ``folder`` (``flock`` of ``folder/.stlmission.lock``).

    A second ``run`` into the same folder fails at once (exit 2) naming the process that
    holds it, instead of both writing and leaving a mixed chain. The lock file stays (removing
    it would race with a process about to lock it); the lock dies with its process.
    """
    import fcntl

    path = folder / LOCK_NAME
    try:
        fd = os.open(path, os.O_RDWR | os.O_CREAT | getattr(os, "O_CLOEXEC", 0), 0o644)
    except OSError as exc:
        raise _env_error(path, "create the lock file", exc) from None
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(fd, 200, 0).decode("utf-8", "replace").strip() or "unknown"
            raise InputError(
                f"{folder}: another stlmission process is writing into this folder "
                f"({holder}); wait for it to finish or choose another -o"
            ) from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"pid {os.getpid()}, stlmission {command}\n".encode(), 0)
        yield
    finally:
        os.close(fd)  # closing releases the lock
