"""Writing output files so that none is ever left half-written, and checking targets first.

Every file the package writes (trajectories, pictures, pages, meshes, benchmark
results and databases) goes to a temporary path beside its target first,
``.<name>.<pid>.tmp<suffix>``, and replaces the target only once it is
complete; on any failure, and on SIGINT or SIGTERM (which the command line
turns into exceptions), the temporary file is removed. A process killed with
SIGKILL cannot clean up: the next write of the same target, and
:func:`remove_stale_temporaries` (``kat bench --resume``), remove temporary
files whose process no longer exists.

:func:`check_target` lets a command refuse an output path before it does its
work (an existing folder, a missing or unwritable folder, an unknown format).
"""

from __future__ import annotations

import contextlib
import glob
import os
import re
import signal
import threading
from collections.abc import Iterator, Sequence
from pathlib import Path
from types import FrameType
from typing import NoReturn

from .errors import KATError

__all__ = [
    "Terminated",
    "check_target",
    "remove_stale_temporaries",
    "replacing",
    "temporary_path",
    "terminate_as_exception",
    "write_atomic",
]


_TEMPORARY = re.compile(r"^\.(?P<name>.+)\.(?P<pid>\d+)\.tmp(?:\.[^.]*)?$")


class Terminated(BaseException):
    """SIGTERM, raised in the main thread inside :func:`terminate_as_exception` so ``finally`` blocks run."""


def _raise_terminated(signum: int, frame: FrameType | None) -> NoReturn:
    raise Terminated


@contextlib.contextmanager
def terminate_as_exception() -> Iterator[None]:
    """Within the block, SIGTERM raises :class:`Terminated` (as SIGINT raises ``KeyboardInterrupt``).

    Python's default for SIGTERM ends the process at once, leaving temporary
    files behind; as an exception it unwinds through :func:`replacing`, which
    removes them. Outside the main thread (where signals cannot be handled)
    the block runs unchanged.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGTERM, _raise_terminated)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def temporary_path(path: Path) -> Path:
    """The temporary file of ``path`` for this process: ``.<name>.<pid>.tmp<suffix>`` in the same folder."""
    return path.with_name(f".{path.name}.{os.getpid()}.tmp{path.suffix}")


def _alive(pid: int) -> bool:
    """Whether a process with this id exists (it may belong to another user)."""
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _remove_if_stale(tmp: Path) -> bool:
    match = _TEMPORARY.match(tmp.name)
    if match is None or _alive(int(match["pid"])):
        return False
    tmp.unlink(missing_ok=True)
    return True


def remove_stale_temporaries(folder: Path, recursive: bool = False) -> list[Path]:
    """Remove the temporary files in ``folder`` (and below when ``recursive``) whose writer is dead.

    Returns
    -------
    list of Path
        The files removed.
    """
    pattern = "**/.*.tmp*" if recursive else ".*.tmp*"
    return [tmp for tmp in folder.glob(pattern) if tmp.is_file() and _remove_if_stale(tmp)]


@contextlib.contextmanager
def replacing(path: Path) -> Iterator[Path]:
    """A temporary path beside ``path`` (same suffix); on success it replaces ``path``.

    The temporary file does not exist when the block starts; the block creates
    it (``savefig``, ``sqlite3.connect``, ``write_text``, ...). Temporary files
    of the same target left by dead processes are removed first.
    """
    for old in path.parent.glob(glob.escape(f".{path.name}.") + "*.tmp*"):
        _remove_if_stale(old)
    tmp = temporary_path(path)
    tmp.unlink(missing_ok=True)
    try:
        yield tmp
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def write_atomic(path: Path, data: str | bytes) -> None:
    """Write text or bytes to ``path`` through :func:`replacing`."""
    with replacing(path) as tmp:
        if isinstance(data, bytes):
            tmp.write_bytes(data)
        else:
            tmp.write_text(data)


def check_target(path: Path, flag: str, formats: Sequence[str] | None = None, kind: str = "file") -> None:
    """Refuse an output path before any work is done; nothing is left behind.

    Parameters
    ----------
    path : Path
        The file a command will write.
    flag : str
        The command-line flag that named it, for the message (``--out``).
    formats : sequence of str, optional
        Allowed extensions without the dot (``("png", "pdf")``), compared in lower case.
    kind : str
        What the file is, for the message ("unknown mesh format").

    Raises
    ------
    KATError
        One line naming the flag and the path: the path is a folder, its folder
        does not exist or cannot be written to (a temporary file is created
        and removed to find out), the file exists and cannot be replaced, or
        the extension is not one of ``formats``.
    """
    path = Path(path)
    if path.is_dir():
        raise KATError(f"{flag} {path}: is a folder; give a file name")
    if formats is not None and path.suffix.lower().lstrip(".") not in formats:
        allowed = ", ".join("." + f for f in formats)
        shown = repr(path.suffix) if path.suffix else "no extension"
        raise KATError(f"{flag} {path}: unknown {kind} format ({shown}); use one of {allowed}")
    folder = path.parent
    if not folder.is_dir():
        raise KATError(f"{flag} {path}: the folder {folder} does not exist")
    if path.exists() and not os.access(path, os.W_OK):
        raise KATError(f"{flag} {path}: the file exists and cannot be replaced")
    probe = temporary_path(path)
    try:
        fd = os.open(probe, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o600)
    except FileExistsError:
        return  # our own temporary of this target: the folder is writable
    except OSError as exc:
        raise KATError(f"{flag} {path}: cannot write in the folder {folder}: {exc.strerror or exc}") from None
    os.close(fd)
    probe.unlink(missing_ok=True)
